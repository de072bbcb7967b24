//! Scenes of textured planar patches, each rigidly moving with a constant velocity twist.
//!
//! # Patch frame and texture placement
//!
//! A patch has its own frame `p`, at pose `w_m_p` in the world frame `w`. The patch lies in
//! the plane `z_p = 0`, centred on the origin of `p`. Its texture is laid with `s` (texture
//! columns) along `+x_p` and `t` (texture rows, top to bottom of the texture image) along
//! `+y_p`; a texture of `W × H` texels covers `width × height` metres, so the patch point
//! `(X, Y, 0)` reads the texture at
//!
//! ```text
//! s = X W / width + (W - 1) / 2,    t = Y H / height + (H - 1) / 2
//! ```
//!
//! (texel centres at integers, see [`super::texture`]): the patch corner `(-width/2,
//! -height/2)` is the outer corner `(-0.5, -0.5)` of texel `(0, 0)`. A camera whose frame
//! equals `p` shifted back along `-z_p` (`c_m_p` a pure translation `(0, 0, Z)`) sees the
//! texture upright and unmirrored: image `x` right = `+x_p`, image `y` down = `+y_p`. Both
//! faces are visible; from the `+z_p` side the texture appears mirrored.
//!
//! A [`Extent::Rectangle`] patch ends at its edges; an [`Extent::Infinite`] plane repeats its
//! texture, one copy every `width × height` metres, the copy at the origin placed as above.

use std::sync::Arc;

use nalgebra::Isometry3;

use crate::error::{finite, positive, Error, Result};
use crate::pose::{exponential_map, Twist};

use super::texture::{Addressing, Texture};

/// How far a patch extends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Extent {
    /// A finite rectangle of the patch's `width × height`.
    Rectangle,
    /// An infinite plane, its texture repeated every `width × height`.
    Infinite,
}

impl Extent {
    /// How the texture is addressed outside its first copy.
    pub fn addressing(self) -> Addressing {
        match self {
            Extent::Rectangle => Addressing::Clamp,
            Extent::Infinite => Addressing::Repeat,
        }
    }
}

/// A textured planar patch: texture, extent, physical size, pose and velocity.
#[derive(Debug, Clone)]
pub struct Patch {
    texture: Arc<Texture>,
    extent: Extent,
    width: f64,
    height: f64,
    w_m_p: Isometry3<f64>,
    velocity: Twist,
}

impl Patch {
    /// A finite rectangle `width × height` (metres) at pose `w_m_p`, at rest.
    pub fn rectangle(texture: Arc<Texture>, width: f64, height: f64, w_m_p: Isometry3<f64>) -> Result<Self> {
        Self::new(texture, Extent::Rectangle, width, height, w_m_p)
    }

    /// An infinite plane at pose `w_m_p`, its texture repeated every `tile_width ×
    /// tile_height` metres, at rest.
    pub fn infinite_plane(
        texture: Arc<Texture>,
        tile_width: f64,
        tile_height: f64,
        w_m_p: Isometry3<f64>,
    ) -> Result<Self> {
        Self::new(texture, Extent::Infinite, tile_width, tile_height, w_m_p)
    }

    /// A patch from all its parts, at rest. Refuses non-positive sizes and non-finite poses.
    pub fn new(
        texture: Arc<Texture>,
        extent: Extent,
        width: f64,
        height: f64,
        w_m_p: Isometry3<f64>,
    ) -> Result<Self> {
        positive("patch width", width)?;
        positive("patch height", height)?;
        check_pose("patch pose w_m_p", &w_m_p)?;
        Ok(Self { texture, extent, width, height, w_m_p, velocity: Twist::zero() })
    }

    /// The same patch moving with the constant velocity twist `velocity`, expressed in the
    /// patch frame: `w_m_p(t) = w_m_p(0) exp(velocity t)` ([`exponential_map`]).
    pub fn with_velocity(mut self, velocity: Twist) -> Result<Self> {
        if !velocity.is_finite() {
            return Err(Error::InvalidParameter {
                name: "patch velocity",
                value: f64::NAN,
                allowed: "a finite twist",
            });
        }
        self.velocity = velocity;
        Ok(self)
    }

    /// The texture.
    pub fn texture(&self) -> &Arc<Texture> {
        &self.texture
    }
    /// Rectangle or infinite plane.
    pub fn extent(&self) -> Extent {
        self.extent
    }
    /// Width (metres) of the rectangle, or of one texture copy on an infinite plane.
    pub fn width(&self) -> f64 {
        self.width
    }
    /// Height (metres) of the rectangle, or of one texture copy on an infinite plane.
    pub fn height(&self) -> f64 {
        self.height
    }
    /// Pose at time 0, `w_m_p(0)`.
    pub fn pose(&self) -> &Isometry3<f64> {
        &self.w_m_p
    }
    /// Velocity twist in the patch frame.
    pub fn velocity(&self) -> &Twist {
        &self.velocity
    }
    /// Pose at time `t` (seconds): `w_m_p(t) = w_m_p(0) exp(velocity t)`.
    pub fn pose_at(&self, t: f64) -> Isometry3<f64> {
        if t == 0.0 {
            self.w_m_p
        } else {
            self.w_m_p * exponential_map(&self.velocity, t)
        }
    }
}

/// A scene: textured patches in the world frame.
///
/// Two ways to move patches: give each a velocity ([`Patch::with_velocity`]) and render at a
/// time `t`, or set poses from outside ([`Scene::set_pose`], [`Scene::advance`]) and render
/// at time 0.
///
/// ```
/// use std::sync::Arc;
/// use nalgebra::{Isometry3, Vector3};
/// use vservo::pose::Twist;
/// use vservo::render::{Patch, Scene, Texture};
/// let tex = Arc::new(Texture::noise(1, 64, 2.0, 40.0).unwrap());
/// let mut scene = Scene::new();
/// let target = scene.push(
///     Patch::rectangle(tex, 0.2, 0.2, Isometry3::translation(0.0, 0.0, 1.0)).unwrap()
///         .with_velocity(Twist::new(Vector3::new(0.1, 0.0, 0.0), Vector3::zeros())).unwrap(),
/// );
/// assert!((scene.pose_at(target, 2.0).unwrap().translation.x - 0.2).abs() < 1e-12);
/// scene.advance(1.0).unwrap();
/// assert!((scene.patches()[target].pose().translation.x - 0.1).abs() < 1e-12);
/// ```
#[derive(Debug, Clone, Default)]
pub struct Scene {
    patches: Vec<Patch>,
}

impl Scene {
    /// An empty scene.
    pub fn new() -> Self {
        Self::default()
    }
    /// Adds a patch and returns its index (the label the renderer gives its pixels is
    /// `index + 1`).
    pub fn push(&mut self, patch: Patch) -> usize {
        self.patches.push(patch);
        self.patches.len() - 1
    }
    /// The patches, in the order they were added.
    pub fn patches(&self) -> &[Patch] {
        &self.patches
    }
    /// Number of patches.
    pub fn len(&self) -> usize {
        self.patches.len()
    }
    /// Whether the scene has no patch.
    pub fn is_empty(&self) -> bool {
        self.patches.is_empty()
    }
    /// Pose of patch `index` at time `t`.
    pub fn pose_at(&self, index: usize, t: f64) -> Result<Isometry3<f64>> {
        finite("time", t)?;
        Ok(self.patch(index)?.pose_at(t))
    }
    /// Sets the pose (at time 0) of patch `index`.
    pub fn set_pose(&mut self, index: usize, w_m_p: Isometry3<f64>) -> Result<()> {
        check_pose("patch pose w_m_p", &w_m_p)?;
        self.patch(index)?;
        self.patches[index].w_m_p = w_m_p;
        Ok(())
    }
    /// Sets the velocity of patch `index`.
    pub fn set_velocity(&mut self, index: usize, velocity: Twist) -> Result<()> {
        let p = self.patch(index)?.clone().with_velocity(velocity)?;
        self.patches[index] = p;
        Ok(())
    }
    /// Moves every patch by its velocity during `dt`: `w_m_p ← w_m_p exp(velocity dt)`.
    pub fn advance(&mut self, dt: f64) -> Result<()> {
        finite("time step", dt)?;
        for p in &mut self.patches {
            p.w_m_p = p.pose_at(dt);
        }
        Ok(())
    }

    fn patch(&self, index: usize) -> Result<&Patch> {
        self.patches.get(index).ok_or_else(|| Error::SizeMismatch {
            what: "patch index",
            expected: format!("< {}", self.patches.len()),
            got: index.to_string(),
        })
    }
}

/// Refuses a pose with a non-finite component.
pub(crate) fn check_pose(name: &'static str, m: &Isometry3<f64>) -> Result<()> {
    let t = &m.translation.vector;
    let q = m.rotation.coords;
    if t.iter().chain(q.iter()).all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(Error::InvalidParameter { name, value: f64::NAN, allowed: "a pose with finite components" })
    }
}

/// The benchmark scene, the image-based scenarios' typical one: a textured background plane
/// 2 m ahead (procedural noise repeated every metre) and a 0.3 m textured target rectangle
/// 1 m ahead, tilted. Shared by the criterion bench, `vservo bench` and the instruction-count
/// example, so they all time the same work.
pub fn benchmark_scene() -> Result<Scene> {
    let background = Arc::new(Texture::noise(1, 256, 2.0, 40.0)?);
    let target = Arc::new(Texture::noise(2, 128, 1.5, 50.0)?);
    let mut scene = Scene::new();
    scene.push(Patch::infinite_plane(background, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 2.0))?);
    let w_m_t =
        Isometry3::new(nalgebra::Vector3::new(0.05, -0.02, 1.0), nalgebra::Vector3::new(0.5, 0.2, 0.1));
    scene.push(Patch::rectangle(target, 0.3, 0.3, w_m_t)?);
    Ok(scene)
}

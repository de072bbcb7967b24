//! Scene files: a camera and textured planar patches, in TOML, turned into a
//! [`vservo::render::Scene`] and the camera's intrinsics. Used by `vservo render`, and meant
//! for the image-based scenarios (a scenario file can point at a scene file, or embed the
//! same tables and call [`build_scene`]).
//!
//! ```toml
//! background = 128          # gray level of rays that hit nothing (0-255)
//!
//! [camera]                  # pinhole, pixels; u0, v0 default to the image centre
//! width = 256
//! height = 256
//! px = 300.0                # focal length in pixels; py defaults to px
//!
//! [[patch]]
//! kind = "plane"            # "rectangle" (finite) or "plane" (infinite, texture repeated)
//! width = 1.0               # metres: the rectangle, or one texture copy on a plane
//! height = 1.0
//! position = [0.0, 0.0, 2.0]    # patch centre in the world frame, metres
//! theta_u = [0.0, 0.0, 0.0]     # patch orientation, rotation vector θu (radians)
//! texture = { seed = 1, scale = 2.0 }   # procedural noise; or { file = "wall.png" }
//! velocity = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0]  # optional twist (v, ω) in the patch frame
//! ```
//!
//! The patch frame: texture columns along `+x`, rows (top to bottom) along `+y`, normal `+z`;
//! a camera with the same orientation, behind it, sees the texture upright. Texture files
//! are relative to the scene file's directory.

use std::path::Path;
use std::sync::Arc;

use nalgebra::Vector3;
use serde::Deserialize;
use vservo::camera::CameraIntrinsics;
use vservo::pose::{pose_from_translation_theta_u, Twist};
use vservo::render::{Extent, Patch, Scene, Texture};

use crate::error::{CliError, CliResult};
use crate::imageio::read_gray;
use crate::scenario::{check_range, parse_located};

/// A scene file as written.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// Gray level (0-255) of pixels that see no patch.
    #[serde(default = "default_background")]
    pub background: f64,
    /// The camera.
    pub camera: CameraSpec,
    /// The patches, nearest-hit wins.
    #[serde(default, rename = "patch")]
    pub patches: Vec<PatchSpec>,
}

fn default_background() -> f64 {
    128.0
}

/// `[camera]`: image size and pinhole intrinsics in pixels.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// Focal length along `u`, pixels.
    pub px: f64,
    /// Focal length along `v`, pixels (default `px`).
    pub py: Option<f64>,
    /// Principal point column (default `(width - 1) / 2`).
    pub u0: Option<f64>,
    /// Principal point row (default `(height - 1) / 2`).
    pub v0: Option<f64>,
}

/// A finite rectangle or an infinite plane.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum PatchKind {
    /// A finite rectangle.
    Rectangle,
    /// An infinite plane, its texture repeated.
    Plane,
}

/// `[[patch]]`: one textured patch.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PatchSpec {
    /// Rectangle or plane.
    pub kind: PatchKind,
    /// Width in metres (of the rectangle, or of one texture copy).
    pub width: f64,
    /// Height in metres.
    pub height: f64,
    /// Centre in the world frame, metres.
    pub position: [f64; 3],
    /// Orientation in the world frame, rotation vector θu, radians.
    #[serde(default)]
    pub theta_u: [f64; 3],
    /// The texture.
    pub texture: TextureSpec,
    /// Velocity twist `(vx, vy, vz, ωx, ωy, ωz)` in the patch frame (m/s, rad/s).
    #[serde(default)]
    pub velocity: Option<[f64; 6]>,
}

/// `texture = { ... }`: an image file, or the procedural noise.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TextureSpec {
    /// Image file (any format the `image` crate reads, converted to gray), relative to the
    /// scene file. Excludes the procedural keys.
    pub file: Option<String>,
    /// Procedural noise seed (default: the patch's index).
    pub seed: Option<u64>,
    /// Procedural noise correlation length, texels (default 2).
    pub scale: Option<f64>,
    /// Procedural texture side, texels (default 256).
    pub size: Option<usize>,
    /// Procedural noise standard deviation, gray levels (default 40).
    pub contrast: Option<f64>,
}

/// A scene ready to render: the camera, the background level, and the patches.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The camera's intrinsics and image size.
    pub intrinsics: CameraIntrinsics,
    /// Gray level of pixels that see no patch.
    pub background: f64,
    /// The patches, in file order (patch `i` has label `i + 1`).
    pub scene: Scene,
}

/// Reads and builds a scene file. Errors name the file (and line and column for syntax and
/// unknown keys, the key for out-of-range values, the texture file for unreadable images);
/// all are input errors (exit code 2).
pub fn load_scene(path: &Path) -> CliResult<LoadedScene> {
    let text =
        std::fs::read_to_string(path).map_err(|e| CliError::input(path, format!("cannot read: {e}")))?;
    let source = path.display().to_string();
    let spec: SceneSpec = parse_located(&text, &source)?;
    build_scene(&spec, &source, path.parent().unwrap_or(Path::new(".")))
}

/// Builds the library scene from a parsed spec; `source` names the file in errors and
/// `base_dir` resolves texture files.
pub fn build_scene(spec: &SceneSpec, source: &str, base_dir: &Path) -> CliResult<LoadedScene> {
    let bad = |e: vservo::Error| CliError::input(source, e);
    let background = check_range(source, "background", spec.background, 0.0, 255.0)?;
    let c = &spec.camera;
    check_range(source, "camera.width", f64::from(c.width), 1.0, 16384.0)?;
    check_range(source, "camera.height", f64::from(c.height), 1.0, 16384.0)?;
    let px = check_range(source, "camera.px", c.px, 1e-6, 1e7)?;
    let py = check_range(source, "camera.py", c.py.unwrap_or(px), 1e-6, 1e7)?;
    // The principal point must fall inside the image: one outside it means the image size
    // and the intrinsics describe different cameras.
    let (w, h) = (f64::from(c.width), f64::from(c.height));
    let u0 = check_range(source, "camera.u0", c.u0.unwrap_or((w - 1.0) / 2.0), -0.5, w - 0.5)?;
    let v0 = check_range(source, "camera.v0", c.v0.unwrap_or((h - 1.0) / 2.0), -0.5, h - 0.5)?;
    let intrinsics = CameraIntrinsics::new(px, py, u0, v0, c.width, c.height).map_err(bad)?;

    let mut scene = Scene::new();
    for (i, p) in spec.patches.iter().enumerate() {
        let key = |k: &str| format!("patch[{i}].{k}");
        let width = check_range(source, &key("width"), p.width, 1e-9, 1e6)?;
        let height = check_range(source, &key("height"), p.height, 1e-9, 1e6)?;
        for (n, x) in p.position.iter().enumerate() {
            check_range(source, &key(&format!("position[{n}]")), *x, -1e6, 1e6)?;
        }
        for (n, x) in p.theta_u.iter().enumerate() {
            check_range(source, &key(&format!("theta_u[{n}]")), *x, -100.0, 100.0)?;
        }
        let texture = Arc::new(load_texture(&p.texture, i, source, base_dir)?);
        let w_m_p = pose_from_translation_theta_u(Vector3::from(p.position), Vector3::from(p.theta_u));
        let extent = match p.kind {
            PatchKind::Rectangle => Extent::Rectangle,
            PatchKind::Plane => Extent::Infinite,
        };
        let mut patch = Patch::new(texture, extent, width, height, w_m_p).map_err(bad)?;
        if let Some(v) = p.velocity {
            for (n, x) in v.iter().enumerate() {
                check_range(source, &key(&format!("velocity[{n}]")), *x, -1e3, 1e3)?;
            }
            let twist = Twist::new(Vector3::new(v[0], v[1], v[2]), Vector3::new(v[3], v[4], v[5]));
            patch = patch.with_velocity(twist).map_err(bad)?;
        }
        scene.push(patch);
    }
    Ok(LoadedScene { intrinsics, background, scene })
}

fn load_texture(t: &TextureSpec, index: usize, source: &str, base_dir: &Path) -> CliResult<Texture> {
    let key = |k: &str| format!("patch[{index}].texture.{k}");
    if let Some(file) = &t.file {
        if t.seed.is_some() || t.scale.is_some() || t.size.is_some() || t.contrast.is_some() {
            return Err(CliError::input(
                source,
                format!("{}: `file` excludes the procedural keys seed, scale, size, contrast", key("file")),
            ));
        }
        let path = base_dir.join(file);
        let image = read_gray(&path).map_err(|e| CliError::input(source, format!("{}: {e}", key("file"))))?;
        return Texture::from_image(&image)
            .map_err(|e| CliError::input(source, format!("{} ({}): {e}", key("file"), path.display())));
    }
    let size = check_range(source, &key("size"), t.size.unwrap_or(256) as f64, 1.0, 4096.0)? as usize;
    let scale = check_range(source, &key("scale"), t.scale.unwrap_or(2.0), 0.3, size as f64)?;
    let contrast = check_range(source, &key("contrast"), t.contrast.unwrap_or(40.0), 1.0, 128.0)?;
    Texture::noise(t.seed.unwrap_or(index as u64), size, scale, contrast)
        .map_err(|e| CliError::input(source, e))
}

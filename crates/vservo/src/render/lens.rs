//! The image a calibrated camera with lens distortion takes of a [`Scene`]: plumb_bob,
//! rational_polynomial and equidistant (fisheye) lenses ([`crate::lens`]), by resampling
//! pinhole renders.
//!
//! ```text
//! d(u, v) = undistort_ray(K⁻¹ (u, v, 1))       the ray of output pixel (u, v), once (Newton)
//! f = argmax_f (c_R_fᵀ d)_z                    the cube face that sees it best (6 faces of
//!                                              90°, front, right, left, down, up, back)
//! q = (F x_f / z_f + u0_f, F y_f / z_f + v0_f), (x_f, y_f, z_f) = c_R_fᵀ d
//! I(u, v) = bilinear(I_f, q)                   I_f the pinhole render of face f, posed
//!                                              w_m_c · c_R_f, focal F
//! ```
//!
//! A pinhole image cannot hold a field of view of 180° or more, a cube of them can: a
//! face is rendered only when some output pixel's ray falls in it, and only over the
//! bounding box of those pixels (its principal point moved), so a lens of moderate field
//! renders one face little bigger than its own image. The faces' focal length `F` is the
//! camera's larger one by default: near the axis one face pixel is one output pixel; where
//! the lens compresses the image (barrel, fisheye periphery) an output pixel covers several
//! face pixels, which the faces' own mipmapping has not filtered (the bilinear resampling
//! aliases a little there; [`LensRenderer::with_face_focal`] trades speed for it).
//!
//! Output pixels whose ray the lens model does not give (beyond the fold of a strong
//! barrel model, outside a fisheye's image circle) are the background. The sensor noise is
//! added to the output pixels, after the resampling, as [`super::Renderer`] adds it.

use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::camera::{CameraIntrinsics, PixelPoint};
use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::lens::CalibratedCamera;

use super::noise::NoiseStream;
use super::renderer::{FrameInfo, RenderSettings, Renderer};
use super::scene::Scene;

/// No face sees this pixel.
const NONE: u8 = u8::MAX;

/// One cube face: its orientation in the camera frame, and the renderer of its used box.
#[derive(Debug, Clone)]
struct Face {
    c_r_f: Rotation3<f64>,
    renderer: Renderer,
}

/// Renders scenes through a [`CalibratedCamera`] (see the module for the method).
///
/// ```
/// use std::sync::Arc;
/// use nalgebra::Isometry3;
/// use vservo::camera::{CameraIntrinsics, NormalizedPoint};
/// use vservo::lens::{CalibratedCamera, LensDistortion};
/// use vservo::render::{LensRenderer, Patch, RenderSettings, Scene, Texture};
/// let tex = Arc::new(Texture::noise(1, 64, 2.0, 40.0)?);
/// let mut scene = Scene::new();
/// scene.push(Patch::infinite_plane(tex, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 2.0))?);
/// let k = CameraIntrinsics::centred(60.0, 128, 96)?;
/// let fisheye = LensDistortion::from_model("equidistant", &[0.0; 4])?;
/// let mut renderer = LensRenderer::new(CalibratedCamera::new(k, fisheye), RenderSettings::default())?;
/// renderer.render(&scene, &Isometry3::identity(), 0.0)?;
/// assert_eq!(renderer.image().dimensions(), (128, 96));
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone)]
pub struct LensRenderer {
    camera: CalibratedCamera,
    settings: RenderSettings,
    faces: Vec<Face>,
    /// Per output pixel: the index in `faces` (or [`NONE`]) and the face pixel.
    lookup: Vec<(u8, f32, f32)>,
    image: GrayImage,
    noise: NoiseStream,
    normals: Vec<f32>,
}

/// The six faces' orientations `c_R_f`: front, right, left, down, up, back (a face looks
/// along its own `+z`).
fn face_rotations() -> [Rotation3<f64>; 6] {
    let half = std::f64::consts::FRAC_PI_2;
    [
        Rotation3::identity(),
        Rotation3::from_axis_angle(&Vector3::y_axis(), half),
        Rotation3::from_axis_angle(&Vector3::y_axis(), -half),
        Rotation3::from_axis_angle(&Vector3::x_axis(), -half),
        Rotation3::from_axis_angle(&Vector3::x_axis(), half),
        Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::PI),
    ]
}

impl LensRenderer {
    /// A renderer for `camera`, faces at the camera's larger focal length. Refuses the
    /// settings [`Renderer::new`] refuses, and depth or label buffers (not resampled).
    pub fn new(camera: CalibratedCamera, settings: RenderSettings) -> Result<Self> {
        let k = camera.intrinsics();
        Self::with_face_focal(camera, settings, k.px().max(k.py()))
    }

    /// A renderer whose cube faces have the focal length `face_focal` (pixels; more than
    /// the camera's filters a compressing lens better, at the cost of bigger faces).
    pub fn with_face_focal(
        camera: CalibratedCamera,
        settings: RenderSettings,
        face_focal: f64,
    ) -> Result<Self> {
        if settings.depth || settings.labels {
            return Err(Error::InvalidParameter {
                name: "lens renderer depth or label buffer",
                value: 1.0,
                allowed: "off: only the gray image is resampled through a lens",
            });
        }
        if !(face_focal.is_finite() && face_focal > 0.0 && face_focal <= 1e5) {
            return Err(Error::InvalidParameter {
                name: "cube face focal length (pixels)",
                value: face_focal,
                allowed: "positive, at most 100000",
            });
        }
        let k = *camera.intrinsics();
        let (w, h) = (k.width() as usize, k.height() as usize);
        let rotations = face_rotations();
        // The face and the centred face coordinates (F x/z, F y/z) of every pixel's ray.
        let mut raw = Vec::with_capacity(w * h);
        let mut boxes = [(f64::MAX, f64::MAX, f64::MIN, f64::MIN); 6];
        for v in 0..h {
            for u in 0..w {
                let Ok(ray) = camera.pixel_to_ray(PixelPoint::new(u as f64, v as f64)) else {
                    raw.push((NONE, 0.0, 0.0));
                    continue;
                };
                let (face, local) = rotations
                    .iter()
                    .map(|r| r.inverse() * ray)
                    .enumerate()
                    .max_by(|a, b| a.1.z.total_cmp(&b.1.z))
                    .expect("six faces");
                let (x, y) = (face_focal * local.x / local.z, face_focal * local.y / local.z);
                let b = &mut boxes[face];
                *b = (b.0.min(x), b.1.min(y), b.2.max(x), b.3.max(y));
                raw.push((face as u8, x, y));
            }
        }
        // Each used face's render covers its box, one pixel of margin for the bilinear reads.
        let mut faces = Vec::new();
        let mut index = [NONE; 6];
        let mut offsets = [(0.0, 0.0); 6];
        let face_settings = RenderSettings { noise_sigma: 0.0, ..settings };
        for (f, &(x0, y0, x1, y1)) in boxes.iter().enumerate() {
            if x0 > x1 {
                continue;
            }
            let (u0, v0) = (1.0 - x0.floor(), 1.0 - y0.floor());
            let (fw, fh) = ((x1.ceil() + u0 + 2.0) as u32, (y1.ceil() + v0 + 2.0) as u32);
            let intrinsics = CameraIntrinsics::new(face_focal, face_focal, u0, v0, fw, fh)?;
            index[f] = faces.len() as u8;
            offsets[f] = (u0, v0);
            faces.push(Face { c_r_f: rotations[f], renderer: Renderer::new(intrinsics, face_settings)? });
        }
        let lookup = raw
            .into_iter()
            .map(|(f, x, y)| match f {
                NONE => (NONE, 0.0, 0.0),
                f => {
                    let (u0, v0) = offsets[usize::from(f)];
                    (index[usize::from(f)], (x + u0) as f32, (y + v0) as f32)
                }
            })
            .collect();
        Renderer::new(k, settings)?; // the settings' own checks
        Ok(Self {
            camera,
            settings,
            faces,
            lookup,
            image: GrayImage::new(w, h),
            noise: NoiseStream::new(settings.noise_seed),
            normals: vec![0.0; w],
        })
    }

    /// The camera.
    pub fn camera(&self) -> &CalibratedCamera {
        &self.camera
    }
    /// How many cube faces a frame renders (1 for a lens of moderate field).
    pub fn face_count(&self) -> usize {
        self.faces.len()
    }
    /// The sizes (pixels) of the faces' renders, in the order they are rendered.
    pub fn face_sizes(&self) -> Vec<(u32, u32)> {
        self.faces
            .iter()
            .map(|f| (f.renderer.intrinsics().width(), f.renderer.intrinsics().height()))
            .collect()
    }
    /// Restarts the noise stream from `seed`.
    pub fn reseed(&mut self, seed: u64) {
        self.noise = NoiseStream::new(seed);
    }
    /// The last rendered image.
    pub fn image(&self) -> &GrayImage {
        &self.image
    }

    /// Renders `scene` at `time` from a camera at pose `w_m_c` (as [`Renderer::render`]),
    /// through the lens. [`FrameInfo::covered_pixels`] counts the output pixels whose face
    /// pixel saw a patch at its nearest face pixel.
    pub fn render(&mut self, scene: &Scene, w_m_c: &Isometry3<f64>, time: f64) -> Result<FrameInfo> {
        let mut coverage = Vec::with_capacity(self.faces.len());
        for face in &mut self.faces {
            let rotation = UnitQuaternion::from_rotation_matrix(&face.c_r_f);
            let w_m_f = w_m_c * Isometry3::from_parts(Translation3::identity(), rotation);
            face.renderer.render(scene, &w_m_f, time)?;
            coverage.push(
                face.renderer.image().as_slice().iter().any(|&g| f64::from(g) != self.settings.background),
            );
        }
        let (w, h) = self.image.dimensions();
        let background = self.settings.background as f32;
        let sigma = self.settings.noise_sigma as f32;
        let mut covered = 0usize;
        for v in 0..h {
            if sigma > 0.0 {
                self.noise.standard_normals(&mut self.normals);
            }
            let lookup = &self.lookup[v * w..(v + 1) * w];
            let row = self.image.row_mut(v);
            for (u, (o, &(f, x, y))) in row.iter_mut().zip(lookup).enumerate() {
                let value = if f == NONE {
                    background
                } else {
                    let face = self.faces[usize::from(f)].renderer.image();
                    if coverage[usize::from(f)] {
                        covered += 1;
                    }
                    bilinear(face, x, y)
                };
                let noisy = if sigma > 0.0 { value + sigma * self.normals[u] } else { value };
                *o = (noisy + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
        Ok(FrameInfo { covered_pixels: covered })
    }
}

/// Bilinear sample of `image` at `(x, y)` (pixel centres at integers), clamped inside.
fn bilinear(image: &GrayImage, x: f32, y: f32) -> f32 {
    let (w, h) = image.dimensions();
    let x = x.clamp(0.0, (w - 1) as f32 - 1e-3);
    let y = y.clamp(0.0, (h - 1) as f32 - 1e-3);
    let (x0, y0) = (x as usize, y as usize);
    let (fx, fy) = (x - x0 as f32, y - y0 as f32);
    let data = image.as_slice();
    let i = y0 * w + x0;
    let (p00, p01) = (f32::from(data[i]), f32::from(data[i + 1]));
    let (p10, p11) = (f32::from(data[i + w]), f32::from(data[i + w + 1]));
    let top = p00 + fx * (p01 - p00);
    let bottom = p10 + fx * (p11 - p10);
    top + fy * (bottom - top)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::NormalizedPoint;
    use crate::lens::LensDistortion;
    use crate::render::{Patch, Texture};
    use std::sync::Arc;

    /// `c_R_f` as a matrix.
    fn face_matrix(f: usize) -> nalgebra::Matrix3<f64> {
        *face_rotations()[f].matrix()
    }

    #[test]
    fn faces_look_along_the_six_axes() {
        // Down is +y in the camera frame, up -y.
        let expected =
            [Vector3::z(), Vector3::x(), -Vector3::x(), Vector3::y(), -Vector3::y(), -Vector3::z()];
        for (f, e) in expected.iter().enumerate() {
            assert!((face_matrix(f) * Vector3::z() - e).norm() < 1e-12, "face {f}");
        }
    }

    /// A bright dot on a dark plane lands where the lens model says it does.
    #[test]
    fn a_dot_lands_where_the_lens_puts_it() {
        let dot = Arc::new(
            Texture::from_image(&GrayImage::from_fn(32, 32, |s, t| {
                let d2 = (s as f64 - 15.5).powi(2) + (t as f64 - 15.5).powi(2);
                (250.0 * (-d2 / 18.0).exp()) as u8
            }))
            .unwrap(),
        );
        for (lens, centre) in [
            (
                LensDistortion::from_model("plumb_bob", &[-0.3, 0.1, 0.001, -0.002, 0.0]).unwrap(),
                (0.35, -0.2),
            ),
            (LensDistortion::from_model("equidistant", &[-0.01, 0.002, 0.0, 0.0]).unwrap(), (1.2, 0.4)),
        ] {
            let k = CameraIntrinsics::centred(150.0, 320, 240).unwrap();
            let camera = CalibratedCamera::new(k, lens);
            let mut scene = Scene::new();
            // The dot's plane faces the camera along its ray, 2 m away.
            let ray = Vector3::new(centre.0, centre.1, 1.0).normalize();
            let rotation = UnitQuaternion::rotation_between(&Vector3::z(), &ray).unwrap();
            let pose = Isometry3::from_parts(Translation3::from(2.0 * ray), rotation);
            scene.push(Patch::rectangle(dot.clone(), 0.2, 0.2, pose).unwrap());
            let mut renderer = LensRenderer::new(camera, RenderSettings::default()).unwrap();
            renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
            let expected = camera.to_pixel(NormalizedPoint::new(centre.0, centre.1)).unwrap();
            let image = renderer.image();
            let ((cu, cv), sum) = image.intensity_centroid().expect("a lit image");
            assert!(sum > 1000.0, "{lens:?}: the dot is seen");
            assert!(
                (cu - expected.u).abs() < 0.3 && (cv - expected.v).abs() < 0.3,
                "{lens:?}: centroid ({cu:.3}, {cv:.3}), the lens says {expected:?}"
            );
        }
    }

    #[test]
    fn a_wide_fisheye_renders_several_faces_and_its_corners_are_background() {
        // 200° across the width: equidistant, θ = r_d, f = 160 / (100°).
        let focal = 160.0 / 100f64.to_radians();
        let k = CameraIntrinsics::centred(focal, 320, 320).unwrap();
        let camera = CalibratedCamera::new(k, LensDistortion::from_model("equidistant", &[0.0; 4]).unwrap());
        let settings = RenderSettings { background: 9.0, ..RenderSettings::default() };
        let mut renderer = LensRenderer::new(camera, settings).unwrap();
        assert_eq!(renderer.face_count(), 6, "{:?}", renderer.face_sizes());
        let scene = Scene::new();
        renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
        assert_eq!(renderer.image().at(0, 0), 9);
        assert!(LensRenderer::new(camera, RenderSettings { depth: true, ..settings }).is_err());
        assert!(LensRenderer::with_face_focal(camera, settings, f64::NAN).is_err());
    }
}

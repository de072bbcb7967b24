//! Pinhole camera: intrinsics, pixel and normalized image coordinates, projection.
//!
//! Frames follow the field's convention: the camera frame `c` has `z` along the optical
//! axis, `x` to the right and `y` down in the image. A pose `c_m_o` (ViSP's `cMo`) maps
//! coordinates in frame `o` to coordinates in frame `c`.

use nalgebra::{Isometry3, Point3};

use crate::error::{finite, positive, Error, Result};

/// A point in normalized image coordinates, `x = X/Z`, `y = Y/Z` (no unit).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NormalizedPoint {
    /// Horizontal coordinate, positive to the right.
    pub x: f64,
    /// Vertical coordinate, positive downwards.
    pub y: f64,
}

impl NormalizedPoint {
    /// A normalized point from its two coordinates.
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }
}

/// A point in pixel coordinates: `u` the column, `v` the row, pixel centres at integers.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PixelPoint {
    /// Column, in pixels.
    pub u: f64,
    /// Row, in pixels.
    pub v: f64,
}

impl PixelPoint {
    /// A pixel point from its column and row.
    pub const fn new(u: f64, v: f64) -> Self {
        Self { u, v }
    }
}

/// Intrinsic parameters of a pinhole camera without distortion, with its image size.
///
/// `u = u0 + px x`, `v = v0 + py y`, with `px`, `py` the focal length in pixels.
///
/// ```
/// use vservo::camera::{CameraIntrinsics, NormalizedPoint};
/// let cam = CameraIntrinsics::new(500.0, 500.0, 128.0, 128.0, 256, 256).unwrap();
/// let pixel = cam.to_pixel(NormalizedPoint::new(0.1, -0.2));
/// assert_eq!((pixel.u, pixel.v), (178.0, 28.0));
/// assert_eq!(cam.to_normalized(pixel), NormalizedPoint::new(0.1, -0.2));
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraIntrinsics {
    px: f64,
    py: f64,
    u0: f64,
    v0: f64,
    width: u32,
    height: u32,
}

impl CameraIntrinsics {
    /// Intrinsics from focal lengths in pixels, principal point, and image size.
    ///
    /// Refuses non-finite or non-positive focal lengths, a zero image size, and a
    /// principal point that is not finite.
    pub fn new(px: f64, py: f64, u0: f64, v0: f64, width: u32, height: u32) -> Result<Self> {
        positive("focal length px", px)?;
        positive("focal length py", py)?;
        finite("principal point u0", u0)?;
        finite("principal point v0", v0)?;
        if width == 0 || height == 0 {
            return Err(Error::InvalidParameter {
                name: "image size",
                value: f64::from(width.min(height)),
                allowed: "width and height >= 1",
            });
        }
        Ok(Self { px, py, u0, v0, width, height })
    }

    /// Square pixels, principal point at the image centre (`(w-1)/2`, `(h-1)/2`).
    pub fn centred(focal_px: f64, width: u32, height: u32) -> Result<Self> {
        Self::new(
            focal_px,
            focal_px,
            (f64::from(width) - 1.0) / 2.0,
            (f64::from(height) - 1.0) / 2.0,
            width,
            height,
        )
    }

    /// Focal length along `u`, in pixels.
    pub fn px(&self) -> f64 {
        self.px
    }
    /// Focal length along `v`, in pixels.
    pub fn py(&self) -> f64 {
        self.py
    }
    /// Principal point column.
    pub fn u0(&self) -> f64 {
        self.u0
    }
    /// Principal point row.
    pub fn v0(&self) -> f64 {
        self.v0
    }
    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// Normalized to pixel coordinates.
    pub fn to_pixel(&self, p: NormalizedPoint) -> PixelPoint {
        PixelPoint::new(self.u0 + self.px * p.x, self.v0 + self.py * p.y)
    }

    /// Pixel to normalized coordinates.
    pub fn to_normalized(&self, p: PixelPoint) -> NormalizedPoint {
        NormalizedPoint::new((p.u - self.u0) / self.px, (p.v - self.v0) / self.py)
    }

    /// Whether a pixel point lies inside the image, pixel centres at integers
    /// (so the image spans `[-0.5, width - 0.5]` along `u`).
    pub fn contains(&self, p: PixelPoint) -> bool {
        p.u >= -0.5
            && p.v >= -0.5
            && p.u <= f64::from(self.width) - 0.5
            && p.v <= f64::from(self.height) - 0.5
    }
}

/// Projects a point given in frame `o` into a camera at pose `c_m_o`.
///
/// Returns the normalized point and its depth `Z` in the camera frame, or
/// [`Error::BehindCamera`] when `Z <= 0` (a point there has no image).
///
/// ```
/// use nalgebra::{Isometry3, Point3, Vector3};
/// use vservo::camera::project;
/// let c_m_o = Isometry3::translation(0.1, 0.2, 2.0);
/// let (p, depth) = project(&c_m_o, &Point3::origin()).unwrap();
/// assert!((p.x - 0.05).abs() < 1e-15 && (p.y - 0.1).abs() < 1e-15 && depth == 2.0);
/// ```
pub fn project(c_m_o: &Isometry3<f64>, point_o: &Point3<f64>) -> Result<(NormalizedPoint, f64)> {
    let pc = c_m_o * point_o;
    project_camera_point(&pc)
}

/// Projects a point already expressed in the camera frame.
pub fn project_camera_point(pc: &Point3<f64>) -> Result<(NormalizedPoint, f64)> {
    if pc.z.is_nan() || pc.z <= 0.0 {
        return Err(Error::BehindCamera { depth: pc.z });
    }
    Ok((NormalizedPoint::new(pc.x / pc.z, pc.y / pc.z), pc.z))
}

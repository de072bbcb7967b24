//! Lens distortion: where a real lens puts the image of a point that a pinhole camera would
//! put at the normalized point `(x, y)`, and back.
//!
//! The models are OpenCV's and ROS's (`camera_info`'s `distortion_model`), with their
//! coefficients in the same order:
//!
//! - **plumb_bob** (`k1, k2, p1, p2, k3`), Brown–Conrady radial and tangential:
//!   with `r² = x² + y²`, `radial = 1 + k1 r² + k2 r⁴ + k3 r⁶`,
//!   `x_d = x · radial + 2 p1 x y + p2 (r² + 2 x²)`,
//!   `y_d = y · radial + p1 (r² + 2 y²) + 2 p2 x y`;
//! - **rational_polynomial** (`k1, k2, p1, p2, k3, k4, k5, k6`): the same with
//!   `radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶)`;
//! - **equidistant** (fisheye, `k1, k2, k3, k4`, OpenCV's `cv::fisheye`): with
//!   `r = √(x² + y²)` and `θ = atan r` the angle of the ray to the optical axis,
//!   `θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)` and `(x_d, y_d) = (θ_d / r) (x, y)`.
//!
//! The distorted point goes to pixels through the camera matrix as a pinhole point does
//! (`u = u0 + px x_d`, `v = v0 + py y_d`, [`CameraIntrinsics::to_pixel`]).
//!
//! Undistortion inverts the model numerically: Newton's method on `distort(x) = x_d` with
//! the model's Jacobian (radial-tangential), or on the scalar `θ_d(θ)` (equidistant), at
//! most [`MAX_ITERATIONS`] steps; a point where it does not converge to
//! [`TOLERANCE`] — beyond where the model folds back on itself — is an error, not a guess.

use crate::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};

/// Most Newton steps of an undistortion.
pub const MAX_ITERATIONS: usize = 30;
/// Largest residual `|distort(x) - x_d|` (normalized units) accepted by an undistortion:
/// 10⁻¹² is a micro-pixel at a focal length of 10⁶ pixels.
pub const TOLERANCE: f64 = 1e-12;

/// What went wrong with a lens model.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum LensError {
    /// A distortion model this module does not know, or the wrong number of coefficients.
    #[error("distortion model {model:?} with {count} coefficients: {expected}")]
    BadModel {
        /// The model's name.
        model: String,
        /// How many coefficients were given.
        count: usize,
        /// What is accepted.
        expected: &'static str,
    },
    /// A coefficient that is not finite.
    #[error("distortion coefficient {index} is {value}, not a finite number")]
    NotFinite {
        /// Its index in the model's order.
        index: usize,
        /// Its value.
        value: f64,
    },
    /// The undistortion did not converge: the point is outside the region where the model
    /// is one-to-one.
    #[error(
        "undistortion of ({x:.6}, {y:.6}) did not converge in {iterations} steps (residual {residual:.3e}): \
         the point is outside the region where the lens model is one-to-one"
    )]
    NoConvergence {
        /// The distorted normalized point.
        x: f64,
        /// The distorted normalized point.
        y: f64,
        /// Steps taken.
        iterations: usize,
        /// The last residual.
        residual: f64,
    },
    /// A point that a model cannot distort (the equidistant model of a ray at or beyond
    /// 90° from the axis, a rational model's denominator at zero).
    #[error("the point ({x}, {y}) is outside the lens model's domain")]
    OutOfDomain {
        /// Normalized x.
        x: f64,
        /// Normalized y.
        y: f64,
    },
}

/// A lens distortion model and its coefficients (see the module for the equations).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LensDistortion {
    /// No distortion: the pinhole camera.
    None,
    /// Radial (`k1, k2, k3`) and tangential (`p1, p2`).
    PlumbBob {
        /// Radial coefficients.
        k: [f64; 3],
        /// Tangential coefficients.
        p: [f64; 2],
    },
    /// Rational radial (`k1..k3` over `k4..k6`) and tangential (`p1, p2`).
    RationalPolynomial {
        /// Radial coefficients `k1..k6`.
        k: [f64; 6],
        /// Tangential coefficients.
        p: [f64; 2],
    },
    /// Equidistant fisheye (`k1..k4`).
    Equidistant {
        /// The coefficients of `θ_d(θ)`.
        k: [f64; 4],
    },
}

impl LensDistortion {
    /// The model of a ROS `distortion_model` name (`plumb_bob`, `rational_polynomial`,
    /// `equidistant`; also OpenCV's `fisheye`, and `none`) with its coefficients in ROS's
    /// order (`D = [k1, k2, p1, p2, k3, ...]`; equidistant `[k1, k2, k3, k4]`). plumb_bob
    /// takes 4 or 5 coefficients (`k3 = 0` when 4); rational_polynomial 8 (more, as
    /// OpenCV's thin-prism and tilt terms, only when those are zero); all zero or none is
    /// [`LensDistortion::None`].
    ///
    /// ```
    /// use vservo::lens::LensDistortion;
    /// let lens = LensDistortion::from_model("plumb_bob", &[-0.2, 0.05, 0.001, -0.002, 0.0])?;
    /// assert!(matches!(lens, LensDistortion::PlumbBob { .. }));
    /// assert!(LensDistortion::from_model("plumb_bob", &[0.1, 0.2]).is_err());
    /// # Ok::<(), vservo::lens::LensError>(())
    /// ```
    pub fn from_model(model: &str, d: &[f64]) -> Result<Self, LensError> {
        if let Some((index, &value)) = d.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(LensError::NotFinite { index, value });
        }
        let bad = |expected| LensError::BadModel { model: model.to_string(), count: d.len(), expected };
        let zero = d.iter().all(|&v| v == 0.0);
        let lens = match model.to_ascii_lowercase().as_str() {
            "" | "none" if zero => LensDistortion::None,
            "plumb_bob" | "radtan" => match d.len() {
                0 => LensDistortion::None,
                4 | 5 => LensDistortion::PlumbBob {
                    k: [d[0], d[1], d.get(4).copied().unwrap_or(0.0)],
                    p: [d[2], d[3]],
                },
                _ => return Err(bad("plumb_bob takes 5 coefficients (k1, k2, p1, p2, k3), or 4")),
            },
            "rational_polynomial" => {
                if d.len() < 8 || d[8..].iter().any(|&v| v != 0.0) {
                    return Err(bad(
                        "rational_polynomial takes 8 coefficients (k1, k2, p1, p2, k3, k4, k5, k6)",
                    ));
                }
                LensDistortion::RationalPolynomial {
                    k: [d[0], d[1], d[4], d[5], d[6], d[7]],
                    p: [d[2], d[3]],
                }
            }
            "equidistant" | "fisheye" => match d.len() {
                4 => LensDistortion::Equidistant { k: [d[0], d[1], d[2], d[3]] },
                _ => return Err(bad("equidistant takes 4 coefficients (k1, k2, k3, k4)")),
            },
            _ => return Err(bad("one of plumb_bob, rational_polynomial, equidistant (fisheye), none")),
        };
        Ok(if zero && !matches!(lens, LensDistortion::Equidistant { .. }) {
            LensDistortion::None
        } else {
            lens
        })
    }

    /// The model's ROS name.
    pub fn model_name(&self) -> &'static str {
        match self {
            LensDistortion::None => "none",
            LensDistortion::PlumbBob { .. } => "plumb_bob",
            LensDistortion::RationalPolynomial { .. } => "rational_polynomial",
            LensDistortion::Equidistant { .. } => "equidistant",
        }
    }

    /// Where the lens puts the pinhole point `p` (normalized, distorted).
    pub fn distort(&self, p: NormalizedPoint) -> Result<NormalizedPoint, LensError> {
        let (x, y) = (p.x, p.y);
        match *self {
            LensDistortion::None => Ok(p),
            LensDistortion::PlumbBob { k, p: t } => {
                let r2 = x * x + y * y;
                let radial = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                Ok(radial_tangential(x, y, r2, radial, t))
            }
            LensDistortion::RationalPolynomial { k, p: t } => {
                let r2 = x * x + y * y;
                let den = 1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5]));
                if den.abs() < 1e-300 {
                    return Err(LensError::OutOfDomain { x, y });
                }
                let radial = (1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]))) / den;
                Ok(radial_tangential(x, y, r2, radial, t))
            }
            LensDistortion::Equidistant { k } => {
                if !(x.is_finite() && y.is_finite()) {
                    return Err(LensError::OutOfDomain { x, y });
                }
                let r = x.hypot(y);
                let theta = r.atan();
                let scale = if r < 1e-12 { 1.0 } else { theta_d(theta, &k) / r };
                Ok(NormalizedPoint::new(x * scale, y * scale))
            }
        }
    }

    /// The Jacobian `∂(x_d, y_d) / ∂(x, y)` of [`distort`](Self::distort) at `p`, row-major
    /// `[[∂x_d/∂x, ∂x_d/∂y], [∂y_d/∂x, ∂y_d/∂y]]`.
    pub fn jacobian(&self, p: NormalizedPoint) -> Result<[[f64; 2]; 2], LensError> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        // radial(r²) and its derivative d radial / d(r²).
        let (radial, dradial, t) = match *self {
            LensDistortion::None => return Ok([[1.0, 0.0], [0.0, 1.0]]),
            LensDistortion::PlumbBob { k, p } => {
                let radial = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                let d = k[0] + r2 * (2.0 * k[1] + 3.0 * r2 * k[2]);
                (radial, d, p)
            }
            LensDistortion::RationalPolynomial { k, p } => {
                let num = 1.0 + r2 * (k[0] + r2 * (k[1] + r2 * k[2]));
                let den = 1.0 + r2 * (k[3] + r2 * (k[4] + r2 * k[5]));
                if den.abs() < 1e-300 {
                    return Err(LensError::OutOfDomain { x, y });
                }
                let dnum = k[0] + r2 * (2.0 * k[1] + 3.0 * r2 * k[2]);
                let dden = k[3] + r2 * (2.0 * k[4] + 3.0 * r2 * k[5]);
                (num / den, (dnum * den - num * dden) / (den * den), p)
            }
            LensDistortion::Equidistant { k } => {
                // (x_d, y_d) = s(r) (x, y), s = θ_d / r: J = s I + (s'(r) / r) (x, y)ᵀ(x, y).
                let r = x.hypot(y);
                if r < 1e-9 {
                    return Ok([[1.0, 0.0], [0.0, 1.0]]);
                }
                let theta = r.atan();
                let s = theta_d(theta, &k) / r;
                let ds = (theta_d_prime(theta, &k) / (1.0 + r * r) - s) / r;
                let c = ds / r;
                return Ok([[s + c * x * x, c * x * y], [c * x * y, s + c * y * y]]);
            }
        };
        // x_d = x radial + 2 p1 x y + p2 (r² + 2x²); ∂r²/∂x = 2x.
        let dxx = radial + 2.0 * x * x * dradial + 2.0 * t[0] * y + 6.0 * t[1] * x;
        let dxy = 2.0 * x * y * dradial + 2.0 * t[0] * x + 2.0 * t[1] * y;
        let dyx = 2.0 * x * y * dradial + 2.0 * t[0] * x + 2.0 * t[1] * y;
        let dyy = radial + 2.0 * y * y * dradial + 6.0 * t[0] * y + 2.0 * t[1] * x;
        Ok([[dxx, dxy], [dyx, dyy]])
    }

    /// The pinhole point whose image through the lens is `pd`: the inverse of
    /// [`distort`](Self::distort), by Newton's method (see the module).
    pub fn undistort(&self, pd: NormalizedPoint) -> Result<NormalizedPoint, LensError> {
        let (xd, yd) = (pd.x, pd.y);
        if !(xd.is_finite() && yd.is_finite()) {
            return Err(LensError::OutOfDomain { x: xd, y: yd });
        }
        match *self {
            LensDistortion::None => Ok(pd),
            LensDistortion::Equidistant { k } => {
                // Solve θ_d(θ) = r_d for θ in [0, π/2), then r = tan θ along the same direction.
                let rd = xd.hypot(yd);
                if rd < 1e-15 {
                    return Ok(pd);
                }
                let theta = solve_theta(xd, yd, rd, &k, std::f64::consts::FRAC_PI_2)?;
                let scale = theta.tan() / rd;
                Ok(NormalizedPoint::new(xd * scale, yd * scale))
            }
            _ => {
                let mut p = pd;
                let mut residual = f64::INFINITY;
                for i in 0..MAX_ITERATIONS {
                    let d = self.distort(p)?;
                    let (ex, ey) = (d.x - xd, d.y - yd);
                    residual = ex.hypot(ey);
                    if residual <= TOLERANCE {
                        return Ok(p);
                    }
                    let j = self.jacobian(p)?;
                    let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
                    // A fold (det <= 0): the model is not one-to-one here.
                    if !(det > 0.0 && det.is_finite()) {
                        return Err(LensError::NoConvergence { x: xd, y: yd, iterations: i, residual });
                    }
                    p.x -= (j[1][1] * ex - j[0][1] * ey) / det;
                    p.y -= (-j[1][0] * ex + j[0][0] * ey) / det;
                }
                Err(LensError::NoConvergence { x: xd, y: yd, iterations: MAX_ITERATIONS, residual })
            }
        }
    }
}

impl LensDistortion {
    /// Where the lens puts the ray of direction `ray` (camera frame, any positive length):
    /// the distorted normalized point. The radial-tangential models see only rays in front
    /// of the camera (`z > 0`, through the pinhole point `(x/z, y/z)`); the equidistant model
    /// sees any ray short of straight behind, from its angle to the axis
    /// `θ = atan2(√(x² + y²), z)` in `[0, π)`, so a fisheye of more than 180° is described.
    pub fn distort_ray(&self, ray: &nalgebra::Vector3<f64>) -> Result<NormalizedPoint, LensError> {
        let (x, y, z) = (ray.x, ray.y, ray.z);
        if !(x.is_finite() && y.is_finite() && z.is_finite()) {
            return Err(LensError::OutOfDomain { x, y });
        }
        match *self {
            LensDistortion::Equidistant { k } => {
                let r = x.hypot(y);
                if r < 1e-12 * z.abs() || r == 0.0 {
                    if z > 0.0 {
                        return Ok(NormalizedPoint::new(0.0, 0.0));
                    }
                    return Err(LensError::OutOfDomain { x, y });
                }
                let theta = r.atan2(z);
                let scale = theta_d(theta, &k) / r;
                Ok(NormalizedPoint::new(x * scale, y * scale))
            }
            _ => {
                if z <= 0.0 {
                    return Err(LensError::OutOfDomain { x, y });
                }
                self.distort(NormalizedPoint::new(x / z, y / z))
            }
        }
    }

    /// The unit ray (camera frame) whose image through the lens is the distorted normalized
    /// point `pd`: the inverse of [`distort_ray`](Self::distort_ray). Equidistant rays reach
    /// up to (not including) π from the axis; the other models' rays are in front.
    pub fn undistort_ray(&self, pd: NormalizedPoint) -> Result<nalgebra::Vector3<f64>, LensError> {
        match *self {
            LensDistortion::Equidistant { k } => {
                let (xd, yd) = (pd.x, pd.y);
                if !(xd.is_finite() && yd.is_finite()) {
                    return Err(LensError::OutOfDomain { x: xd, y: yd });
                }
                let rd = xd.hypot(yd);
                if rd < 1e-15 {
                    return Ok(nalgebra::Vector3::new(0.0, 0.0, 1.0));
                }
                let theta = solve_theta(xd, yd, rd, &k, std::f64::consts::PI)?;
                let (s, c) = theta.sin_cos();
                Ok(nalgebra::Vector3::new(s * xd / rd, s * yd / rd, c))
            }
            _ => {
                let p = self.undistort(pd)?;
                Ok(nalgebra::Vector3::new(p.x, p.y, 1.0).normalize())
            }
        }
    }
}

/// Newton's method on `θ_d(θ) = r_d` from `θ = min(r_d, 1.5)`, for `θ` in `[0, max)`: the
/// equidistant model's angle of the ray imaged at distorted radius `rd` (of the point
/// `(xd, yd)`, named in the error).
fn solve_theta(xd: f64, yd: f64, rd: f64, k: &[f64; 4], max: f64) -> Result<f64, LensError> {
    let mut theta = rd.min(1.5);
    let mut residual = f64::INFINITY;
    for i in 0..MAX_ITERATIONS {
        residual = theta_d(theta, k) - rd;
        if residual.abs() <= TOLERANCE {
            if !(0.0..max).contains(&theta) {
                break;
            }
            return Ok(theta);
        }
        let slope = theta_d_prime(theta, k);
        if slope <= 0.0 || !slope.is_finite() {
            return Err(LensError::NoConvergence { x: xd, y: yd, iterations: i, residual: residual.abs() });
        }
        theta -= residual / slope;
    }
    Err(LensError::NoConvergence { x: xd, y: yd, iterations: MAX_ITERATIONS, residual: residual.abs() })
}

fn radial_tangential(x: f64, y: f64, r2: f64, radial: f64, p: [f64; 2]) -> NormalizedPoint {
    NormalizedPoint::new(
        x * radial + 2.0 * p[0] * x * y + p[1] * (r2 + 2.0 * x * x),
        y * radial + p[0] * (r2 + 2.0 * y * y) + 2.0 * p[1] * x * y,
    )
}

/// `θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸)`.
fn theta_d(theta: f64, k: &[f64; 4]) -> f64 {
    let t2 = theta * theta;
    theta * (1.0 + t2 * (k[0] + t2 * (k[1] + t2 * (k[2] + t2 * k[3]))))
}

/// `dθ_d / dθ = 1 + 3 k1 θ² + 5 k2 θ⁴ + 7 k3 θ⁶ + 9 k4 θ⁸`.
fn theta_d_prime(theta: f64, k: &[f64; 4]) -> f64 {
    let t2 = theta * theta;
    1.0 + t2 * (3.0 * k[0] + t2 * (5.0 * k[1] + t2 * (7.0 * k[2] + t2 * 9.0 * k[3])))
}

/// A calibrated camera: the pinhole intrinsics (camera matrix `K` and image size) and the
/// lens distortion. Image pixels are distorted; the tracker's centre and the control law
/// work in the undistorted normalized coordinates this camera gives back.
///
/// ```
/// use vservo::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};
/// use vservo::lens::{CalibratedCamera, LensDistortion};
/// let k = CameraIntrinsics::new(500.0, 500.0, 320.0, 240.0, 640, 480)?;
/// let lens = LensDistortion::from_model("plumb_bob", &[-0.25, 0.08, 0.0, 0.0, 0.0])?;
/// let camera = CalibratedCamera::new(k, lens);
/// let pixel = camera.to_pixel(NormalizedPoint::new(0.3, 0.2))?;
/// // Barrel distortion pulls the image of an off-axis point towards the centre.
/// assert!(pixel.u < 320.0 + 500.0 * 0.3);
/// let back = camera.to_normalized(pixel)?;
/// assert!((back.x - 0.3).abs() < 1e-9 && (back.y - 0.2).abs() < 1e-9);
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibratedCamera {
    intrinsics: CameraIntrinsics,
    distortion: LensDistortion,
}

impl CalibratedCamera {
    /// A camera from its intrinsics and its lens.
    pub fn new(intrinsics: CameraIntrinsics, distortion: LensDistortion) -> Self {
        Self { intrinsics, distortion }
    }

    /// The pinhole intrinsics (`K` and the image size).
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }

    /// The lens.
    pub fn distortion(&self) -> &LensDistortion {
        &self.distortion
    }

    /// The image pixel of a pinhole normalized point: distorted, then through `K`.
    pub fn to_pixel(&self, p: NormalizedPoint) -> Result<PixelPoint, LensError> {
        Ok(self.intrinsics.to_pixel(self.distortion.distort(p)?))
    }

    /// The undistorted normalized point of an image pixel: through `K⁻¹`, then undistorted.
    pub fn to_normalized(&self, pixel: PixelPoint) -> Result<NormalizedPoint, LensError> {
        self.distortion.undistort(self.intrinsics.to_normalized(pixel))
    }

    /// The image pixel of a ray (camera frame): [`LensDistortion::distort_ray`], then `K`.
    pub fn ray_to_pixel(&self, ray: &nalgebra::Vector3<f64>) -> Result<PixelPoint, LensError> {
        Ok(self.intrinsics.to_pixel(self.distortion.distort_ray(ray)?))
    }

    /// The unit ray (camera frame) seen at an image pixel: `K⁻¹`, then
    /// [`LensDistortion::undistort_ray`].
    pub fn pixel_to_ray(&self, pixel: PixelPoint) -> Result<nalgebra::Vector3<f64>, LensError> {
        self.distortion.undistort_ray(self.intrinsics.to_normalized(pixel))
    }

    /// The angle (radians) between the optical axis and the ray of the image's edge pixel
    /// on the principal point's row (`far_side`: the last column's outer edge, else the
    /// first column's), or of the last point inward from it whose ray the lens model gives (a
    /// lens whose model folds before the image's edge): half the horizontal field of view on
    /// that side. `vertical` takes the principal point's column and the rows instead.
    pub fn half_field_of_view(&self, vertical: bool, far_side: bool) -> f64 {
        let k = &self.intrinsics;
        let edge = |side: u32| if far_side { f64::from(side) - 0.5 } else { -0.5 };
        let target = if vertical {
            PixelPoint::new(k.u0(), edge(k.height()))
        } else {
            PixelPoint::new(edge(k.width()), k.v0())
        };
        self.angle_towards(target)
    }

    /// The largest angle (radians) to the optical axis of the rays of the image's four
    /// outer corners (each, as [`half_field_of_view`](Self::half_field_of_view), the last
    /// point towards it whose ray the model gives): no image pixel sees a ray beyond it.
    pub fn max_ray_angle(&self) -> f64 {
        let (w, h) = (f64::from(self.intrinsics.width()), f64::from(self.intrinsics.height()));
        [(-0.5, -0.5), (w - 0.5, -0.5), (-0.5, h - 0.5), (w - 0.5, h - 0.5)]
            .iter()
            .map(|&(u, v)| self.angle_towards(PixelPoint::new(u, v)))
            .fold(0.0, f64::max)
    }

    /// The angle of the ray at `target`, or (bisecting from the principal point) of the last
    /// point towards it whose ray the model gives.
    fn angle_towards(&self, target: PixelPoint) -> f64 {
        let k = &self.intrinsics;
        let pixel =
            |t: f64| PixelPoint::new(k.u0() + t * (target.u - k.u0()), k.v0() + t * (target.v - k.v0()));
        let angle = |t: f64| self.pixel_to_ray(pixel(t)).ok().map(|r| r.z.clamp(-1.0, 1.0).acos());
        if let Some(a) = angle(1.0) {
            return a;
        }
        let (mut inside, mut outside) = (0.0, 1.0);
        for _ in 0..50 {
            let t = 0.5 * (inside + outside);
            if angle(t).is_some() {
                inside = t;
            } else {
                outside = t;
            }
        }
        angle(inside).unwrap_or(0.0)
    }

    /// Where a pinhole camera with the same `K` would have seen what is at `pixel`: the
    /// undistorted point in pixels (`K · undistort(K⁻¹ pixel)`).
    pub fn undistort_pixel(&self, pixel: PixelPoint) -> Result<PixelPoint, LensError> {
        Ok(self.intrinsics.to_pixel(self.to_normalized(pixel)?))
    }

    /// Takes a tracker's update (made by a [`crate::tracking::Tracker`] on the distorted
    /// frames with this camera's `K`) to undistorted coordinates: the centre
    /// `s = undistort(K⁻¹ s_d)` (and its pixels through `K`), and the image velocities by the
    /// inverse Jacobian of the lens at `s`, `ṡ = J(s)⁻¹ ṡ_d` — to first order, as the
    /// velocities are measured over one frame. The support, the motion model and the
    /// areas stay in the frame's (distorted) pixels. See
    /// [`undistort_track_update_over`](Self::undistort_track_update_over) for the centre of
    /// an extended object.
    pub fn undistort_track_update(&self, update: &mut crate::tracking::TrackUpdate) -> Result<(), LensError> {
        self.undistort_track_update_over(update, None)
    }

    /// As [`undistort_track_update`](Self::undistort_track_update), and, given the tracker's
    /// support `(mask, scale)` (a mask pixel `i` at frame pixel `(i + ½) scale − ½`; scale 1
    /// for a tracker on the frames themselves), the centre moved by the lens's bend over the
    /// support, [`support_centroid_offset`](Self::support_centroid_offset): the tracker's
    /// centre is a centre of gravity in the distorted frame, and the undistortion of a
    /// region's centre of gravity is not the centre of gravity of the undistorted region
    /// (by a second-order term in the region's size, most of a pixel for a 60-pixel object
    /// off the axis of a barrel lens).
    pub fn undistort_track_update_over(
        &self,
        update: &mut crate::tracking::TrackUpdate,
        support: Option<(&crate::detection::SupportMask, f64)>,
    ) -> Result<(), LensError> {
        if self.distortion == LensDistortion::None {
            return Ok(());
        }
        let Some(centre) = update.centre else { return Ok(()) };
        let mut s = self.to_normalized(centre)?;
        if let Some((mask, scale)) = support {
            let offset = self.support_centroid_offset(mask, scale)?;
            s.x += offset.x;
            s.y += offset.y;
        }
        let j = self.distortion.jacobian(s)?;
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let inverse = |v: nalgebra::Vector2<f64>| {
            nalgebra::Vector2::new(
                (j[1][1] * v.x - j[0][1] * v.y) / det,
                (-j[1][0] * v.x + j[0][0] * v.y) / det,
            )
        };
        update.centre = Some(self.intrinsics.to_pixel(s));
        update.centre_normalized = Some(s);
        update.image_velocity = update.image_velocity.map(inverse);
        update.object_motion = update.object_motion.map(inverse);
        update.object_motion_filtered = update.object_motion_filtered.map(inverse);
        Ok(())
    }
}

impl CalibratedCamera {
    /// Most support pixels [`support_centroid_offset`](Self::support_centroid_offset)
    /// undistorts (a larger support is subsampled on a regular grid).
    pub const CENTROID_PIXELS: usize = 4096;

    /// `Δ = c_u − undistort(K⁻¹ c_d)` (normalized): the support's centre of gravity `c_u`
    /// in the lens model's own undistorted domain, less the undistortion of its centre of
    /// gravity `c_d` in the frame. The domain is where the model is defined:
    ///
    /// - radial-tangential models (plumb_bob, rational_polynomial): the normalized image
    ///   plane, each pixel `p` at `undistort(K⁻¹ p)` weighted by its area there `1 / det J`
    ///   — exact for a planar object parallel to the image plane (whose pinhole image is an
    ///   affine image of it);
    /// - equidistant (fisheye): the sphere of ray directions, each pixel's unit ray weighted
    ///   by its solid angle `sin θ / (r_d θ_d'(θ))` per unit of distorted area, the mean ray
    ///   normalized — exact for a disc facing the camera at any angle (its image on the
    ///   sphere is a circle), where the image plane's centre of gravity is far off at the
    ///   wide angles a fisheye sees.
    ///
    /// Zero for the pinhole camera and an empty support. `scale` places mask pixel `i` at
    /// frame pixel `(i + ½) scale − ½`. At most [`Self::CENTROID_PIXELS`] pixels are
    /// undistorted, on a regular grid over the mask.
    pub fn support_centroid_offset(
        &self,
        mask: &crate::detection::SupportMask,
        scale: f64,
    ) -> Result<nalgebra::Vector2<f64>, LensError> {
        if self.distortion == LensDistortion::None {
            return Ok(nalgebra::Vector2::zeros());
        }
        let count = mask.as_slice().iter().filter(|&&b| b).count();
        if count == 0 {
            return Ok(nalgebra::Vector2::zeros());
        }
        let stride = ((count as f64 / Self::CENTROID_PIXELS as f64).sqrt().ceil() as usize).max(1);
        let (mut du, mut dv, mut n) = (0.0, 0.0, 0usize);
        let (mut ux, mut uy, mut area) = (0.0, 0.0, 0.0);
        let mut sphere = nalgebra::Vector3::zeros();
        for v in (0..mask.height()).step_by(stride) {
            for (u, _) in mask.row(v).iter().enumerate().step_by(stride).filter(|(_, &b)| b) {
                let pixel = PixelPoint::new((u as f64 + 0.5) * scale - 0.5, (v as f64 + 0.5) * scale - 0.5);
                du += pixel.u;
                dv += pixel.v;
                n += 1;
                if let LensDistortion::Equidistant { k } = self.distortion {
                    let d = self.intrinsics.to_normalized(pixel);
                    let ray = self.distortion.undistort_ray(d)?;
                    let rd = d.x.hypot(d.y);
                    let theta = ray.z.clamp(-1.0, 1.0).acos();
                    // dΩ / dA_d = sin θ / (r_d θ_d'(θ)), → 1 on the axis.
                    let weight = if rd < 1e-9 { 1.0 } else { theta.sin() / (rd * theta_d_prime(theta, &k)) };
                    sphere += weight * ray;
                } else {
                    let s = self.to_normalized(pixel)?;
                    let j = self.distortion.jacobian(s)?;
                    let weight = 1.0 / (j[0][0] * j[1][1] - j[0][1] * j[1][0]);
                    ux += weight * s.x;
                    uy += weight * s.y;
                    area += weight;
                }
            }
        }
        if n == 0 {
            return Ok(nalgebra::Vector2::zeros());
        }
        let centre = self.to_normalized(PixelPoint::new(du / n as f64, dv / n as f64))?;
        let (cx, cy) = if matches!(self.distortion, LensDistortion::Equidistant { .. }) {
            if sphere.z <= 1e-9 {
                // The mean ray at or behind 90°: no pinhole point; keep the frame's centre.
                return Ok(nalgebra::Vector2::zeros());
            }
            (sphere.x / sphere.z, sphere.y / sphere.z)
        } else {
            (ux / area, uy / area)
        };
        Ok(nalgebra::Vector2::new(cx - centre.x, cy - centre.y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn plumb_bob() -> LensDistortion {
        LensDistortion::from_model("plumb_bob", &[-0.28, 0.07, 0.0012, -0.0008, 0.01]).unwrap()
    }
    fn rational() -> LensDistortion {
        LensDistortion::from_model("rational_polynomial", &[0.5, -0.1, 0.001, 0.002, 0.01, 0.8, 0.02, 0.001])
            .unwrap()
    }
    fn fisheye() -> LensDistortion {
        LensDistortion::from_model("equidistant", &[-0.013, 0.012, -0.006, 0.001]).unwrap()
    }

    /// Reference values from OpenCV 5.1.0 (opencv-contrib-python-headless, pip), computed
    /// once by:
    ///
    /// ```text
    /// import numpy as np, cv2
    /// pts = np.array([[[0.1, -0.05]], [[0.3, 0.2]], [[-0.45, 0.35]]])
    /// K = np.eye(3)
    /// d5 = np.array([-0.28, 0.07, 0.0012, -0.0008, 0.01])
    /// d8 = np.array([0.5, -0.1, 0.001, 0.002, 0.01, 0.8, 0.02, 0.001])
    /// obj = np.concatenate([pts[:, 0], np.ones((3, 1))], axis=1).reshape(-1, 1, 3)
    /// cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, d5)[0]
    /// cv2.projectPoints(obj, np.zeros(3), np.zeros(3), K, d8)[0]
    /// cv2.fisheye.distortPoints(pts, K, np.array([-0.013, 0.012, -0.006, 0.001]))
    /// ```
    const POINTS: [(f64, f64); 3] = [(0.1, -0.05), (0.3, 0.2), (-0.45, 0.35)];
    const OPENCV_PLUMB_BOB: [(f64, f64); 3] = [
        (0.09961309570312502, -0.049796547851562505),
        (0.28933749099999995, 0.19311699400000001),
        (-0.4134936640625, 0.3217939609375),
    ];
    const OPENCV_RATIONAL: [(f64, f64); 3] = [
        (0.09968185933129295, -0.04981592966564648),
        (0.2895998928723048, 0.19302326191486985),
        (-0.409683867139653, 0.31947356333084115),
    ];
    const OPENCV_FISHEYE: [(f64, f64); 3] = [
        (0.09957056400114496, -0.04978528200057248),
        (0.2875268621612755, 0.19168457477418369),
        (-0.4078717767239001, 0.317233604118589),
    ];

    #[test]
    fn distortion_matches_opencv() {
        for (lens, expected) in
            [(plumb_bob(), OPENCV_PLUMB_BOB), (rational(), OPENCV_RATIONAL), (fisheye(), OPENCV_FISHEYE)]
        {
            for (&(x, y), &(ex, ey)) in POINTS.iter().zip(&expected) {
                let d = lens.distort(NormalizedPoint::new(x, y)).unwrap();
                assert!((d.x - ex).abs() < 1e-12 && (d.y - ey).abs() < 1e-12, "{lens:?} ({x}, {y}): {d:?}");
            }
        }
    }

    #[test]
    fn jacobians_match_finite_differences() {
        let h = 1e-6;
        for lens in [plumb_bob(), rational(), fisheye()] {
            for &(x, y) in &POINTS {
                let j = lens.jacobian(NormalizedPoint::new(x, y)).unwrap();
                let f = |x: f64, y: f64| lens.distort(NormalizedPoint::new(x, y)).unwrap();
                let (a, b) = (f(x + h, y), f(x - h, y));
                let (c, d) = (f(x, y + h), f(x, y - h));
                let numeric = [
                    [(a.x - b.x) / (2.0 * h), (c.x - d.x) / (2.0 * h)],
                    [(a.y - b.y) / (2.0 * h), (c.y - d.y) / (2.0 * h)],
                ];
                for r in 0..2 {
                    for col in 0..2 {
                        assert!(
                            (j[r][col] - numeric[r][col]).abs() < 1e-8,
                            "{lens:?} at ({x}, {y}): {j:?} vs {numeric:?}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn folded_points_are_errors_not_guesses() {
        // Strong barrel distortion folds back beyond r ≈ 1.1: x_d(r) = r (1 - 0.28 r²)
        // peaks at x_d ≈ 0.726.
        let lens = LensDistortion::from_model("plumb_bob", &[-0.28, 0.0, 0.0, 0.0, 0.0]).unwrap();
        assert!(matches!(
            lens.undistort(NormalizedPoint::new(0.9, 0.0)),
            Err(LensError::NoConvergence { .. })
        ));
        assert!(lens.undistort(NormalizedPoint::new(0.7, 0.0)).is_ok());
        assert!(lens.undistort(NormalizedPoint::new(f64::NAN, 0.0)).is_err());
        assert!(LensDistortion::from_model("kannala", &[0.0; 4]).is_err());
        assert!(LensDistortion::from_model("equidistant", &[0.0; 5]).is_err());
        assert!(LensDistortion::from_model("plumb_bob", &[f64::NAN, 0.0, 0.0, 0.0, 0.0]).is_err());
        assert_eq!(LensDistortion::from_model("plumb_bob", &[0.0; 5]).unwrap(), LensDistortion::None);
    }

    #[test]
    fn half_fields_of_view_come_from_the_edge_rays() {
        // An ideal 180° equidistant fisheye across 640 pixels: θ = r_d, f = 320 / (π/2).
        let focal = 320.0 / std::f64::consts::FRAC_PI_2;
        let k = CameraIntrinsics::new(focal, focal, 319.5, 239.5, 640, 480).unwrap();
        let camera = CalibratedCamera::new(k, LensDistortion::from_model("equidistant", &[0.0; 4]).unwrap());
        assert!((camera.half_field_of_view(false, true) - 320.0 / focal).abs() < 1e-9);
        assert!((camera.half_field_of_view(true, false) - 240.0 / focal).abs() < 1e-9);
        assert!((camera.max_ray_angle() - 400.0 / focal).abs() < 1e-9, "{}", camera.max_ray_angle());
        // Strong barrel folds before the edge: the last point that undistorts.
        let lens = LensDistortion::from_model("plumb_bob", &[-0.28, 0.0, 0.0, 0.0, 0.0]).unwrap();
        let k = CameraIntrinsics::new(200.0, 200.0, 319.5, 239.5, 640, 480).unwrap();
        let folded = CalibratedCamera::new(k, lens).half_field_of_view(false, true);
        // x_d(r) = r (1 - 0.28 r²) peaks at r = 1/√0.84.
        assert!((folded - (1.0 / 0.84f64.sqrt()).atan()).abs() < 5e-3, "{}", folded.to_degrees());
    }

    #[test]
    fn fisheye_reaches_beyond_45_degrees() {
        // θ = 80°: a pinhole camera would need x = tan 80° ≈ 5.67.
        let lens = fisheye();
        let x = 80f64.to_radians().tan();
        let d = lens.distort(NormalizedPoint::new(x, 0.0)).unwrap();
        assert!(d.x < 1.5, "{d:?}");
        let back = lens.undistort(d).unwrap();
        assert!((back.x - x).abs() < 1e-9 * x, "{back:?}");
    }

    proptest! {
        #[test]
        fn undistort_inverts_distort(x in -0.6f64..0.6, y in -0.45f64..0.45, model in 0usize..3) {
            let lens = [plumb_bob(), rational(), fisheye()][model];
            let p = NormalizedPoint::new(x, y);
            let d = lens.distort(p).unwrap();
            let back = lens.undistort(d).unwrap();
            prop_assert!((back.x - x).abs() < 1e-10 && (back.y - y).abs() < 1e-10, "{:?} {:?} -> {:?} -> {:?}", lens, p, d, back);
        }

        #[test]
        fn undistort_ray_inverts_distort_ray(theta in 0.0f64..2.6, phi in -3.2f64..3.2, model in 0usize..3) {
            // Pinhole models see rays in front (θ < 35° here, inside their one-to-one
            // region); the fisheye up to 149°.
            let lens = [plumb_bob(), rational(), fisheye()][model];
            let theta = if model < 2 { theta * 0.23 } else { theta };
            let ray = nalgebra::Vector3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            let d = lens.distort_ray(&(2.5 * ray)).unwrap();
            let back = lens.undistort_ray(d).unwrap();
            prop_assert!((back - ray).norm() < 1e-9, "{:?} {:?} -> {:?} -> {:?}", lens, ray, d, back);
        }

        #[test]
        fn arbitrary_points_and_coefficients_never_panic(x in -1e3f64..1e3, y in -1e3f64..1e3,
                                                         d in proptest::collection::vec(-10f64..10.0, 8)) {
            for lens in [
                LensDistortion::from_model("plumb_bob", &d[..5]).unwrap(),
                LensDistortion::from_model("rational_polynomial", &d).unwrap(),
                LensDistortion::from_model("equidistant", &d[..4]).unwrap(),
            ] {
                if let Ok(p) = lens.undistort(NormalizedPoint::new(x, y)) {
                    // A converged answer is an answer: it distorts back to the point.
                    let back = lens.distort(p).unwrap();
                    prop_assert!((back.x - x).abs() < 1e-6 * (1.0 + x.abs()) && (back.y - y).abs() < 1e-6 * (1.0 + y.abs()));
                }
            }
        }
    }
}

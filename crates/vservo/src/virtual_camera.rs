//! A virtual pan-tilt camera inside a real, still one: a perspective view that turns about
//! the real camera's optical centre, cut out of each frame by a homography
//! ([`VirtualPanTilt`]), and the loop that steers it onto a tracked object
//! ([`ElectronicPanTilt`]).
//!
//! Conventions (camera frames as in [`crate::camera`]: `x` right, `y` down, `z` forward):
//!
//! ```text
//! R(pan, tilt) = R_y(pan) R_x(tilt)      the view's orientation in the input camera's frame
//!                                        (pan about the input's y axis, then tilt about the
//!                                        panned x axis, like a pan-tilt head); pan > 0 turns
//!                                        the view right, tilt > 0 turns it up
//! X_view = Rᵀ X_input                    a point's coordinates in the two frames
//! H = K_view Rᵀ K_in⁻¹                   input pixels → view pixels (homogeneous)
//! H⁻¹ = K_in R K_view⁻¹                  view pixels → input pixels
//! K = [f 0 u0; 0 f v0; 0 0 1],  f = (w / 2) / tan(hfov / 2),  (u0, v0) = ((w-1)/2, (h-1)/2)
//! ```
//!
//! An input camera with lens distortion ([`VirtualPanTilt::with_input_camera`], a
//! [`CalibratedCamera`]: plumb_bob, rational_polynomial or an equidistant fisheye) is no
//! homography: each view pixel's ray is carried into the input and through its lens,
//!
//! ```text
//! p_in = K_in · distort_ray(R K_view⁻¹ p_view)     view pixels → input (image) pixels
//! ```
//!
//! and `H` above then maps the input's *undistorted* pixels `K_in · undistort(K_in⁻¹ p)` (those
//! of the pinhole camera of the same `K`) to the view. The reach grows with the lens's field
//! of view: half the input's field, from the rays of its edges, less half the view's.
//!
//! The view's body rates for joint rates `(ṗan, ṫilt)` are
//! `ω = (ṫilt, ṗan cos tilt, -ṗan sin tilt)`, so the rotation `(ωx, ωy)` a control law
//! commands is integrated as `ṫilt = ωx`, `ṗan = ωy / cos tilt`.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};
use crate::control::image_motion::VelocityTrackingLaw;
use crate::error::{finite, positive, Error, Result};
use crate::follow::law_rotation;
pub use crate::follow::ViewState;
use crate::image::GrayImage;
use crate::lens::{CalibratedCamera, LensDistortion};
use crate::tracking::{InitialRegion, TrackState, TrackUpdate, Tracker, TrackerConfig};

/// Side (pixels) under which no pyramid level is made.
const MIN_LEVEL_SIDE: usize = 2;
/// View pixels that share one level of detail (the mapping's scale varies slowly).
const SPAN: usize = 16;

/// The geometry of a [`VirtualPanTilt`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VirtualPanTiltConfig {
    /// Input image size (pixels).
    pub input_size: (usize, usize),
    /// Input horizontal field of view (degrees); the principal point is the image centre.
    /// Not used by [`VirtualPanTilt::with_input_camera`], whose calibration gives `K`.
    pub input_hfov_deg: f64,
    /// View image size (pixels).
    pub view_size: (usize, usize),
    /// View horizontal field of view (degrees).
    pub view_hfov_deg: f64,
    /// Gray level of view pixels whose ray leaves the input.
    pub outside_gray: u8,
}

impl Default for VirtualPanTiltConfig {
    /// 1920×1080 at 60° in, 640×480 at 30° out, gray 128 outside.
    fn default() -> Self {
        Self {
            input_size: (1920, 1080),
            input_hfov_deg: 60.0,
            view_size: (640, 480),
            view_hfov_deg: 30.0,
            outside_gray: 128,
        }
    }
}

/// Intrinsics from an image size and a horizontal field of view, principal point centred.
fn intrinsics(what: &'static str, size: (usize, usize), hfov_deg: f64) -> Result<CameraIntrinsics> {
    if !(hfov_deg.is_finite() && hfov_deg > 0.0 && hfov_deg < 179.0) {
        return Err(Error::InvalidParameter {
            name: what,
            value: hfov_deg,
            allowed: "between 0 and 179 degrees",
        });
    }
    let (w, h) = size;
    if !(MIN_LEVEL_SIDE..=65_536).contains(&w) || !(MIN_LEVEL_SIDE..=65_536).contains(&h) {
        return Err(Error::SizeMismatch {
            what: "virtual camera image (each side 2 to 65536 pixels)",
            expected: "2x2 to 65536x65536".into(),
            got: format!("{w}x{h}"),
        });
    }
    let focal = 0.5 * w as f64 / (0.5 * hfov_deg.to_radians()).tan();
    CameraIntrinsics::centred(focal, w as u32, h as u32)
}

/// The matrix `K`.
fn k_matrix(c: &CameraIntrinsics) -> Matrix3<f64> {
    Matrix3::new(c.px(), 0.0, c.u0(), 0.0, c.py(), c.v0(), 0.0, 0.0, 1.0)
}

/// The matrix `K⁻¹`.
fn k_inverse(c: &CameraIntrinsics) -> Matrix3<f64> {
    Matrix3::new(1.0 / c.px(), 0.0, -c.u0() / c.px(), 0.0, 1.0 / c.py(), -c.v0() / c.py(), 0.0, 0.0, 1.0)
}

/// `R(pan, tilt) = R_y(pan) R_x(tilt)` (see the module's conventions).
pub fn view_rotation(pan: f64, tilt: f64) -> Matrix3<f64> {
    let (sp, cp) = pan.sin_cos();
    let (st, ct) = tilt.sin_cos();
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    // R_x(tilt) z = (0, -sin tilt, cos tilt): tilt > 0 turns the optical axis up (towards -y).
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, ct, -st, 0.0, st, ct);
    ry * rx
}

/// Applies a homography to a pixel; `None` when the point maps to or behind infinity
/// (homogeneous scale not positive).
fn apply(h: &Matrix3<f64>, p: PixelPoint) -> Option<PixelPoint> {
    let q = h * Vector3::new(p.u, p.v, 1.0);
    (q.z > 1e-12).then(|| PixelPoint::new(q.x / q.z, q.y / q.z))
}

/// The Jacobian of the map `p ↦ π(M p̃)` at `p` (`π(q) = (q1/q3, q2/q3)`):
/// `J = [M₀₀ - x M₂₀, M₀₁ - x M₂₁; M₁₀ - y M₂₀, M₁₁ - y M₂₁] / q3`.
fn homography_jacobian(m: &Matrix3<f64>, p: Vector2<f64>) -> Option<Matrix2<f64>> {
    let q = m * Vector3::new(p.x, p.y, 1.0);
    if q.z <= 1e-12 {
        return None;
    }
    let (x, y) = (q.x / q.z, q.y / q.z);
    Some(
        Matrix2::new(
            m[(0, 0)] - x * m[(2, 0)],
            m[(0, 1)] - x * m[(2, 1)],
            m[(1, 0)] - y * m[(2, 0)],
            m[(1, 1)] - y * m[(2, 1)],
        ) / q.z,
    )
}

/// A Gaussian-like pyramid of 8-bit images: level `l + 1` is level `l` filtered by the
/// binomial `[1 3 3 1] / 8` in both directions and subsampled by 2, so its pixel `i` sits at
/// `2 i + 0.5` of level `l` and a level-0 coordinate `x` is `(x + 0.5) / 2^l - 0.5` at level
/// `l`. The 4-tap binomial passes `cos³(π f)` of a frequency `f` (cycles/pixel): 0.35 at
/// the halved image's Nyquist frequency, 3 % at 0.4.
#[derive(Debug, Clone, Default)]
struct U8Pyramid {
    /// Levels 1.. (level 0 is the caller's image).
    levels: Vec<GrayImage>,
    count: usize,
    rows: Vec<u16>,
}

impl U8Pyramid {
    /// Builds levels 1..`levels` of `image` (fewer when a side would drop under 2 pixels).
    #[inline(always)]
    fn build(&mut self, image: &GrayImage, levels: usize) {
        self.count = 0;
        let (mut w, mut h) = image.dimensions();
        for l in 1..levels {
            let (nw, nh) = (w.div_ceil(2), h.div_ceil(2));
            if nw < MIN_LEVEL_SIDE || nh < MIN_LEVEL_SIDE || w < 2 || h < 2 {
                break;
            }
            if self.levels.len() < l {
                self.levels.push(GrayImage::new(nw, nh));
            }
            if self.levels[l - 1].dimensions() != (nw, nh) {
                self.levels[l - 1] = GrayImage::new(nw, nh);
            }
            let (before, after) = self.levels.split_at_mut(l - 1);
            let source = if l == 1 { image } else { &before[l - 2] };
            reduce(source, &mut after[0], &mut self.rows);
            self.count = l;
            (w, h) = (nw, nh);
        }
    }

    /// Level `l` (0 the image itself).
    fn level<'a>(&'a self, image: &'a GrayImage, l: usize) -> &'a GrayImage {
        if l == 0 {
            image
        } else {
            &self.levels[l - 1]
        }
    }
}

/// One reduction: `[1 3 3 1] / 8` horizontally (into four `u16` rows), then vertically, rounded.
#[inline(always)]
fn reduce(src: &GrayImage, dst: &mut GrayImage, rows: &mut Vec<u16>) {
    let (w, h) = src.dimensions();
    let (nw, nh) = dst.dimensions();
    rows.clear();
    rows.resize(4 * nw, 0);
    // Horizontal pass of source row `v` (clamped) into slot `v mod 4`.
    let horizontal = |v: usize, out: &mut [u16]| {
        let r = src.row(v.min(h - 1));
        let at = |i: isize| u16::from(r[i.clamp(0, w as isize - 1) as usize]);
        // Interior columns, where 2i-1 ≥ 0 and 2i+2 < w: no clamping.
        let interior_end = if w >= 3 { (w - 3) / 2 + 1 } else { 0 };
        for (i, o) in out.iter_mut().enumerate().take(interior_end.min(nw)).skip(1) {
            let j = 2 * i;
            *o = u16::from(r[j - 1]) + 3 * (u16::from(r[j]) + u16::from(r[j + 1])) + u16::from(r[j + 2]);
        }
        for i in (0..1.min(nw)).chain(interior_end.max(1)..nw) {
            let j = 2 * i as isize;
            out[i] = at(j - 1) + 3 * (at(j) + at(j + 1)) + at(j + 2);
        }
    };
    let mut filled = [usize::MAX; 4];
    for vo in 0..nh {
        let base = 2 * vo as isize;
        let src_rows = [base - 1, base, base + 1, base + 2].map(|v| v.clamp(0, h as isize - 1) as usize);
        for &v in &src_rows {
            if filled[v % 4] != v {
                horizontal(v, &mut rows[(v % 4) * nw..(v % 4 + 1) * nw]);
                filled[v % 4] = v;
            }
        }
        let [a, b, c, d] = src_rows.map(|v| &rows[(v % 4) * nw..(v % 4 + 1) * nw]);
        for (i, o) in dst.row_mut(vo).iter_mut().enumerate() {
            // 64 · 255 fits u16; +32 rounds the division by 64.
            let s = a[i] + 3 * (b[i] + c[i]) + d[i];
            *o = ((u32::from(s) + 32) >> 6) as u8;
        }
    }
}

/// Bilinear sampling of one pyramid level at level-0 coordinates.
struct Sampler<'a> {
    data: &'a [u8],
    width: usize,
    /// Level-0 to level coordinates: `x_l = x scale + offset`.
    scale: f32,
    offset: f32,
    /// Largest coordinates that keep the 2×2 neighbourhood inside the level.
    x_max: f32,
    y_max: f32,
}

impl<'a> Sampler<'a> {
    fn new(level: &'a GrayImage, scale: f32) -> Self {
        let (w, h) = level.dimensions();
        // Just under the last pixel: the 2x2 neighbourhood's origin stays at most w - 2 and
        // the weight of the last pixel is 0.999 (sides are at least 2 pixels).
        Self {
            data: level.as_slice(),
            width: w,
            scale,
            offset: 0.5 * scale - 0.5,
            x_max: (w - 1) as f32 - 1e-3,
            y_max: (h - 1) as f32 - 1e-3,
        }
    }

    /// Level `(x scale + offset, y scale + offset)`, clamped to the level, bilinearly, for a
    /// span of points.
    #[inline(always)]
    fn sample_span(&self, xs: &[f32; SPAN], ys: &[f32; SPAN], out: &mut [f32; SPAN]) {
        let (mut index, mut fx, mut fy) = ([0usize; SPAN], [0f32; SPAN], [0f32; SPAN]);
        for k in 0..SPAN {
            let x = (xs[k] * self.scale + self.offset).clamp(0.0, self.x_max);
            let y = (ys[k] * self.scale + self.offset).clamp(0.0, self.y_max);
            // Non-negative and below the side: the truncation is the floor.
            let (x0, y0) = (x as i32, y as i32);
            fx[k] = x - x0 as f32;
            fy[k] = y - y0 as f32;
            index[k] = y0 as usize * self.width + x0 as usize;
        }
        let (mut p00, mut p01, mut p10, mut p11) = ([0f32; SPAN], [0f32; SPAN], [0f32; SPAN], [0f32; SPAN]);
        for k in 0..SPAN {
            let i = index[k];
            let (top, bottom) = (&self.data[i..i + 2], &self.data[i + self.width..i + self.width + 2]);
            p00[k] = f32::from(top[0]);
            p01[k] = f32::from(top[1]);
            p10[k] = f32::from(bottom[0]);
            p11[k] = f32::from(bottom[1]);
        }
        for k in 0..SPAN {
            let t = p00[k] + fx[k] * (p01[k] - p00[k]);
            let b = p10[k] + fx[k] * (p11[k] - p10[k]);
            out[k] = t + fy[k] * (b - t);
        }
    }
}

/// A virtual perspective camera turning about a real camera's optical centre: the view of
/// the real camera's frame a camera of the view's intrinsics would see if it were rotated
/// by [`view_rotation`]`(pan, tilt)` (see the module's conventions).
///
/// ```
/// use vservo::camera::PixelPoint;
/// use vservo::virtual_camera::{VirtualPanTilt, VirtualPanTiltConfig};
/// let mut view = VirtualPanTilt::new(VirtualPanTiltConfig::default()).unwrap();
/// // Looking straight ahead, the input's centre is the view's centre.
/// let c = view.input_to_view(PixelPoint::new(959.5, 539.5)).unwrap();
/// assert!((c.u - 319.5).abs() < 1e-9 && (c.v - 239.5).abs() < 1e-9);
/// // Turned right, a point right of the input's centre comes to the view's centre.
/// view.set_orientation(10f64.to_radians(), 0.0).unwrap();
/// let p = view.view_to_input(PixelPoint::new(319.5, 239.5)).unwrap();
/// assert!(p.u > 959.5 + 100.0);
/// ```
#[derive(Debug, Clone)]
pub struct VirtualPanTilt {
    config: VirtualPanTiltConfig,
    input: CameraIntrinsics,
    /// The input's lens, when it distorts.
    lens: Option<CalibratedCamera>,
    /// The largest angle to the axis of a ray an input pixel sees (lens only).
    max_input_angle: f64,
    view: CameraIntrinsics,
    pan: f64,
    tilt: f64,
    pan_limit: f64,
    tilt_limit: f64,
    homography: Matrix3<f64>,
    inverse: Matrix3<f64>,
    /// `R K_view⁻¹`: view pixels to rays in the input's frame.
    view_rays: Matrix3<f64>,
    pyramid: U8Pyramid,
    /// Pyramid levels every resampling builds at least (level 0 included).
    keep_levels: usize,
}

impl VirtualPanTilt {
    /// A view looking straight ahead. Refuses fields of view outside `(0°, 179°)`, sides
    /// under 2 pixels, and a view wider (horizontally or vertically) than the input.
    pub fn new(config: VirtualPanTiltConfig) -> Result<Self> {
        let input =
            intrinsics("input horizontal field of view (degrees)", config.input_size, config.input_hfov_deg)?;
        let half_fov = |side: u32, focal: f64| (0.5 * f64::from(side) / focal).atan();
        let limits = (half_fov(input.width(), input.px()), half_fov(input.height(), input.py()));
        Self::build(config, input, None, limits)
    }

    /// A view of an input taken by a calibrated camera (`K` and lens; see the module): the
    /// configuration's `input_hfov_deg` is not used, `input_size` must be the camera's
    /// image size. The input's half fields of view, for the limits, are the angles of the
    /// rays of its edges on the principal point's row and column (the narrower side).
    /// Refuses what [`new`](Self::new) refuses and a camera of another size.
    ///
    /// ```
    /// use vservo::camera::CameraIntrinsics;
    /// use vservo::lens::{CalibratedCamera, LensDistortion};
    /// use vservo::virtual_camera::{VirtualPanTilt, VirtualPanTiltConfig};
    /// // A 180° equidistant fisheye (θ = r_d): a pinhole input of this focal length
    /// // would reach ±27°, this one ±75°.
    /// let focal = 320.0 / std::f64::consts::FRAC_PI_2;
    /// let k = CameraIntrinsics::centred(focal, 640, 640)?;
    /// let fisheye = CalibratedCamera::new(k, LensDistortion::from_model("equidistant", &[0.0; 4])?);
    /// let config = VirtualPanTiltConfig { input_size: (640, 640), view_size: (320, 240), view_hfov_deg: 30.0, ..Default::default() };
    /// let view = VirtualPanTilt::with_input_camera(config, fisheye)?;
    /// assert!((view.pan_limit().to_degrees() - 75.0).abs() < 0.1);
    /// # Ok::<(), Box<dyn std::error::Error>>(())
    /// ```
    pub fn with_input_camera(config: VirtualPanTiltConfig, camera: CalibratedCamera) -> Result<Self> {
        let input = *camera.intrinsics();
        let (w, h) = config.input_size;
        if (input.width() as usize, input.height() as usize) != (w, h) {
            return Err(Error::SizeMismatch {
                what: "virtual camera input (the calibration's image size)",
                expected: format!("{w}x{h}"),
                got: format!("{}x{}", input.width(), input.height()),
            });
        }
        let side = |vertical: bool| {
            camera.half_field_of_view(vertical, false).min(camera.half_field_of_view(vertical, true))
        };
        let limits = (side(false), side(true));
        let lens = (*camera.distortion() != LensDistortion::None).then_some(camera);
        Self::build(config, input, lens, limits)
    }

    /// The view of `input` (and its `lens`) whose half fields of view are `input_half`
    /// (horizontal, vertical; radians).
    fn build(
        config: VirtualPanTiltConfig,
        input: CameraIntrinsics,
        lens: Option<CalibratedCamera>,
        input_half: (f64, f64),
    ) -> Result<Self> {
        let view =
            intrinsics("view horizontal field of view (degrees)", config.view_size, config.view_hfov_deg)?;
        let half_fov = |side: u32, focal: f64| (0.5 * f64::from(side) / focal).atan();
        let pan_limit = input_half.0 - half_fov(view.width(), view.px());
        let tilt_limit = input_half.1 - half_fov(view.height(), view.py());
        if pan_limit < 0.0 || tilt_limit < 0.0 {
            return Err(Error::InvalidParameter {
                name: "view field of view (degrees, horizontal or vertical)",
                value: config.view_hfov_deg,
                allowed: "no wider than the input's in either direction",
            });
        }
        let max_input_angle = lens.map_or(std::f64::consts::FRAC_PI_2, |c| c.max_ray_angle());
        let mut out = Self {
            config,
            input,
            lens,
            max_input_angle,
            view,
            pan: 0.0,
            tilt: 0.0,
            pan_limit,
            tilt_limit,
            homography: Matrix3::identity(),
            inverse: Matrix3::identity(),
            view_rays: Matrix3::identity(),
            pyramid: U8Pyramid::default(),
            keep_levels: 1,
        };
        out.set_orientation(0.0, 0.0)?;
        Ok(out)
    }

    /// The geometry.
    pub fn config(&self) -> &VirtualPanTiltConfig {
        &self.config
    }
    /// The input camera's intrinsics (from its field of view, or its calibration's `K`).
    pub fn input_camera(&self) -> &CameraIntrinsics {
        &self.input
    }
    /// The input camera's lens, when it distorts ([`with_input_camera`](Self::with_input_camera)).
    pub fn input_lens(&self) -> Option<&CalibratedCamera> {
        self.lens.as_ref()
    }
    /// The view's intrinsics.
    pub fn view_camera(&self) -> &CameraIntrinsics {
        &self.view
    }
    /// Pan (radians).
    pub fn pan(&self) -> f64 {
        self.pan
    }
    /// Tilt (radians).
    pub fn tilt(&self) -> f64 {
        self.tilt
    }
    /// The largest |pan| (radians) that keeps the view's horizontal field inside the
    /// input's: `atan(w_in / 2 f_in) - atan(w_view / 2 f_view)`, half the difference of the
    /// horizontal fields of view.
    pub fn pan_limit(&self) -> f64 {
        self.pan_limit
    }
    /// The largest |tilt| (radians): half the difference of the vertical fields of view.
    /// (At both limits at once the view's corners can leave the input slightly; those
    /// pixels get [`VirtualPanTiltConfig::outside_gray`].)
    pub fn tilt_limit(&self) -> f64 {
        self.tilt_limit
    }

    /// Turns the view to `(pan, tilt)` (radians, unclamped: any finite angles below 90°;
    /// see [`pan_limit`](Self::pan_limit) for those that keep it inside the input).
    pub fn set_orientation(&mut self, pan: f64, tilt: f64) -> Result<()> {
        for (name, a) in [("pan (radians)", pan), ("tilt (radians)", tilt)] {
            if !(a.is_finite() && a.abs() < 0.5 * std::f64::consts::PI) {
                return Err(Error::InvalidParameter { name, value: a, allowed: "finite, below 90 degrees" });
            }
        }
        self.pan = pan;
        self.tilt = tilt;
        let r = view_rotation(pan, tilt);
        self.homography = k_matrix(&self.view) * r.transpose() * k_inverse(&self.input);
        self.inverse = k_matrix(&self.input) * r * k_inverse(&self.view);
        self.view_rays = r * k_inverse(&self.view);
        Ok(())
    }

    /// Makes every [`resample`](Self::resample) build at least `levels` pyramid levels
    /// (level 0 the input), for callers that use them ([`pyramid_level`](Self::pyramid_level)).
    pub fn keep_pyramid_levels(&mut self, levels: usize) {
        self.keep_levels = levels.max(1);
    }

    /// Level `level` of the pyramid the last [`resample`](Self::resample) built from
    /// `input` (level 0 is `input` itself); `None` if it was not built. Pixel `i` of level
    /// `l` sits at `(i + 0.5) 2^l - 0.5` of the input.
    pub fn pyramid_level<'a>(&'a self, input: &'a GrayImage, level: usize) -> Option<&'a GrayImage> {
        (level <= self.pyramid.count).then(|| self.pyramid.level(input, level))
    }

    /// The orientation `(pan, tilt)` (radians) that brings the input point `s` (normalized)
    /// to the view's centre, unclamped: the view's optical axis `R(pan, tilt) z =
    /// (cos tilt sin pan, -sin tilt, cos tilt cos pan)` along `(x, y, 1)`, so
    /// `pan = atan x`, `tilt = atan2(-y, √(x² + 1))`.
    pub fn orientation_towards(s: NormalizedPoint) -> (f64, f64) {
        (s.x.atan(), (-s.y).atan2(s.x.hypot(1.0)))
    }

    /// Where the input point `s` (normalized) is beyond the view's reach: for pan and for
    /// tilt, `+1` when centring it would need an angle past the positive limit, `-1` past the
    /// negative one, `0` within reach.
    pub fn beyond_reach(&self, s: NormalizedPoint) -> (i8, i8) {
        let (pan, tilt) = Self::orientation_towards(s);
        let side = |wanted: f64, limit: f64| {
            if wanted > limit {
                1
            } else if wanted < -limit {
                -1
            } else {
                0
            }
        };
        (side(pan, self.pan_limit), side(tilt, self.tilt_limit))
    }

    /// Whether the input point `s` (normalized) is beyond the view's reach on a side where
    /// the view is at its limit: centring it would need a pan or tilt past the limit the
    /// view is clamped at.
    pub fn at_limit_towards(&self, s: NormalizedPoint) -> bool {
        let (pan_side, tilt_side) = self.beyond_reach(s);
        // The clamp sets the angle to the limit exactly; the margin absorbs rounding only.
        let at = |side: i8, angle: f64, limit: f64| side != 0 && f64::from(side) * angle >= limit - 1e-9;
        at(pan_side, self.pan, self.pan_limit) || at(tilt_side, self.tilt, self.tilt_limit)
    }

    /// `R(pan, tilt)`, the view's orientation in the input camera's frame.
    pub fn rotation(&self) -> Matrix3<f64> {
        view_rotation(self.pan, self.tilt)
    }
    /// `H = K_view Rᵀ K_in⁻¹`: input pixels to view pixels (homogeneous); with a lens, the
    /// input's undistorted pixels (see the module).
    pub fn homography(&self) -> &Matrix3<f64> {
        &self.homography
    }
    /// `H⁻¹ = K_in R K_view⁻¹`: view pixels to input pixels (undistorted, with a lens).
    pub fn inverse_homography(&self) -> &Matrix3<f64> {
        &self.inverse
    }
    /// An input (image) pixel's place in the view (`None` for a ray at or behind the view's
    /// image plane's horizon, or a pixel the input's lens model does not give a ray for).
    pub fn input_to_view(&self, p: PixelPoint) -> Option<PixelPoint> {
        match &self.lens {
            None => apply(&self.homography, p),
            Some(camera) => {
                let ray = camera.pixel_to_ray(p).ok()?;
                let q = k_matrix(&self.view) * self.rotation().transpose() * ray;
                (q.z > 1e-12).then(|| PixelPoint::new(q.x / q.z, q.y / q.z))
            }
        }
    }
    /// A view pixel's place in the input (image) pixels (`None` behind the input camera, or
    /// beyond what its lens sees).
    pub fn view_to_input(&self, p: PixelPoint) -> Option<PixelPoint> {
        match &self.lens {
            None => apply(&self.inverse, p),
            Some(camera) => {
                let ray = self.view_rays * Vector3::new(p.u, p.v, 1.0);
                self.lens_pixel(camera, &ray)
            }
        }
    }

    /// The input pixel of a ray (input frame) through the lens, `None` beyond the largest
    /// angle an input pixel sees (where a folding model would give a wrong pixel).
    fn lens_pixel(&self, camera: &CalibratedCamera, ray: &Vector3<f64>) -> Option<PixelPoint> {
        let angle = (ray.z / ray.norm()).clamp(-1.0, 1.0).acos();
        // NaN (a zero ray) is refused with the angles beyond.
        if angle.is_nan() || angle > self.max_input_angle + 1e-9 {
            return None;
        }
        camera.ray_to_pixel(ray).ok()
    }
    /// An input point (normalized) in the view's normalized coordinates,
    /// `π(Rᵀ (x, y, 1))`, and the Jacobian of that map there (to carry image velocities:
    /// `ṡ_view = J ṡ_input` for a still view).
    pub fn normalized_to_view(&self, s: NormalizedPoint) -> Option<(NormalizedPoint, Matrix2<f64>)> {
        let rt = self.rotation().transpose();
        let q = rt * Vector3::new(s.x, s.y, 1.0);
        let j = homography_jacobian(&rt, Vector2::new(s.x, s.y))?;
        Some((NormalizedPoint::new(q.x / q.z, q.y / q.z), j))
    }

    /// The level of detail at view pixel `(u, v)`: `log2` of the footprint's longer side,
    /// the larger column norm of the Jacobian of `H⁻¹` (input pixels per view pixel).
    fn level_of_detail(&self, u: f64, v: f64) -> f64 {
        match homography_jacobian(&self.inverse, Vector2::new(u, v)) {
            Some(j) => {
                let scale = j.column(0).norm().max(j.column(1).norm());
                scale.max(1e-9).log2()
            }
            None => 0.0,
        }
    }

    /// Renders the view of `input` into `out`, without aliasing.
    ///
    /// ```text
    /// p_in = H⁻¹ p_view                              (each view pixel, inverse-mapped)
    /// ρ = max(‖∂p_in/∂u‖, ‖∂p_in/∂v‖),  λ = log2 ρ   (the local scale; one λ per 16 pixels)
    /// I_view(p) = (1 - f) I_l(p_in) + f I_{l+1}(p_in),   l = ⌊λ⌋, f = λ - l   (trilinear)
    /// ```
    ///
    /// `I_l` is level `l` of a binomial pyramid of the input (built here, once a frame, only
    /// as deep as the view needs) sampled bilinearly; `λ ≤ 0` (magnification) is bilinear
    /// on the input. Pixels whose ray leaves the input get the outside gray. Refuses an
    /// input or output of another size than the configured ones.
    pub fn resample(&mut self, input: &GrayImage, out: &mut GrayImage) -> Result<()> {
        let (iw, ih) = self.config.input_size;
        let (vw, vh) = self.config.view_size;
        input.check_size("virtual camera input", iw, ih)?;
        out.check_size("virtual camera view", vw, vh)?;
        if self.lens.is_some() {
            self.render_lens(input, out);
            return Ok(());
        }
        #[cfg(target_arch = "x86_64")]
        if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
            // SAFETY: the CPU has AVX2 and FMA (checked just above).
            unsafe { self.render_avx2(input, out) };
            return Ok(());
        }
        self.render(input, out);
        Ok(())
    }

    /// [`render`](Self::render) compiled for AVX2 and FMA: the same code, wider vectors
    /// (the gathers stay scalar).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn render_avx2(&mut self, input: &GrayImage, out: &mut GrayImage) {
        self.render(input, out);
    }

    /// The body of [`resample`](Self::resample), sizes checked.
    #[inline(always)]
    fn render(&mut self, input: &GrayImage, out: &mut GrayImage) {
        let (iw, ih) = self.config.input_size;
        let (vw, vh) = self.config.view_size;
        // The deepest level the view needs: its largest scale is at a corner or the centre.
        let corners =
            [(0.0, 0.0), (vw as f64 - 1.0, 0.0), (0.0, vh as f64 - 1.0), (vw as f64 - 1.0, vh as f64 - 1.0)];
        let centre = (0.5 * (vw as f64 - 1.0), 0.5 * (vh as f64 - 1.0));
        let max_lod = corners
            .iter()
            .chain(std::iter::once(&centre))
            .map(|&(u, v)| self.level_of_detail(u, v))
            .fold(0.0f64, f64::max);
        self.pyramid.build(input, (max_lod.ceil() as usize + 2).max(self.keep_levels));
        let top = self.pyramid.count; // deepest level available
        let m = self.inverse.map(|x| x as f32);
        let gray = self.config.outside_gray;
        let (x_max, y_max) = (iw as f32 - 0.5, ih as f32 - 0.5);
        let inv_scale: Vec<f32> = (0..=top).map(|l| 1.0 / (1u32 << l) as f32).collect();
        for v in 0..vh {
            let row = out.row_mut(v);
            let vf = v as f32;
            // Homogeneous input point at u = 0 of this row, and its step along u.
            let (bx, by, bz) =
                (m[(0, 1)] * vf + m[(0, 2)], m[(1, 1)] * vf + m[(1, 2)], m[(2, 1)] * vf + m[(2, 2)]);
            let (dx, dy, dz) = (m[(0, 0)], m[(1, 0)], m[(2, 0)]);
            for start in (0..vw).step_by(SPAN) {
                let end = (start + SPAN).min(vw);
                let lod =
                    self.level_of_detail(0.5 * (start + end - 1) as f64, v as f64).clamp(0.0, top as f64);
                let l = (lod.floor() as usize).min(top);
                let f = (lod - l as f64) as f32;
                let fine = Sampler::new(self.pyramid.level(input, l), inv_scale[l]);
                let coarse =
                    Sampler::new(self.pyramid.level(input, (l + 1).min(top)), inv_scale[(l + 1).min(top)]);
                let blend = f > 1e-3 && l < top;
                // Structure of arrays, each pass a loop the compiler vectorises (but the
                // gathers): coordinates, then each level's samples, then the blend.
                let n = end - start;
                let (mut xs, mut ys, mut inside) = ([0f32; SPAN], [0f32; SPAN], [false; SPAN]);
                for k in 0..SPAN {
                    let uf = (start + k) as f32;
                    let z = bz + dz * uf;
                    let iz = 1.0 / z;
                    let x = (bx + dx * uf) * iz;
                    let y = (by + dy * uf) * iz;
                    xs[k] = x;
                    ys[k] = y;
                    inside[k] = z > 0.0 && x >= -0.5 && x <= x_max && y >= -0.5 && y <= y_max;
                }
                let mut values = [0f32; SPAN];
                fine.sample_span(&xs, &ys, &mut values);
                if blend {
                    let mut coarse_values = [0f32; SPAN];
                    coarse.sample_span(&xs, &ys, &mut coarse_values);
                    for (a, b) in values.iter_mut().zip(&coarse_values) {
                        *a += f * (b - *a);
                    }
                }
                for ((o, &value), &ok) in row[start..end].iter_mut().zip(&values[..n]).zip(&inside[..n]) {
                    *o = if ok { (value + 0.5) as u8 } else { gray };
                }
            }
        }
    }
}

impl VirtualPanTilt {
    /// [`resample`](Self::resample) through the input's lens: each view pixel's input pixel
    /// by [`view_to_input`](Self::view_to_input) (no homography), the level of detail from
    /// the mapped pixel's neighbours (one a span), then the same trilinear sampling.
    fn render_lens(&mut self, input: &GrayImage, out: &mut GrayImage) {
        let (vw, vh) = self.config.view_size;
        let (w1, h1) = (vw as f64 - 1.0, vh as f64 - 1.0);
        // The deepest level the view needs: corners, edge middles, centre.
        let samples = [
            (0.0, 0.0),
            (w1, 0.0),
            (0.0, h1),
            (w1, h1),
            (0.5 * w1, 0.5 * h1),
            (0.5 * w1, 0.0),
            (0.0, 0.5 * h1),
            (w1, 0.5 * h1),
            (0.5 * w1, h1),
        ];
        let max_lod = samples.iter().map(|&(u, v)| self.lens_level_of_detail(u, v)).fold(0.0f64, f64::max);
        self.pyramid.build(input, (max_lod.ceil() as usize + 2).max(self.keep_levels));
        let this = &*self;
        let (iw, ih) = this.config.input_size;
        let (x_max, y_max) = (iw as f64 - 0.5, ih as f64 - 0.5);
        let top = this.pyramid.count;
        let gray = this.config.outside_gray;
        let inv_scale: Vec<f32> = (0..=top).map(|l| 1.0 / (1u32 << l) as f32).collect();
        for v in 0..vh {
            let row = out.row_mut(v);
            for start in (0..vw).step_by(SPAN) {
                let end = (start + SPAN).min(vw);
                let lod = this
                    .lens_level_of_detail(0.5 * (start + end - 1) as f64, v as f64)
                    .clamp(0.0, top as f64);
                let l = (lod.floor() as usize).min(top);
                let f = (lod - l as f64) as f32;
                let (mut xs, mut ys, mut inside) = ([0f32; SPAN], [0f32; SPAN], [false; SPAN]);
                for k in 0..end - start {
                    if let Some(p) = this.view_to_input(PixelPoint::new((start + k) as f64, v as f64)) {
                        xs[k] = p.u as f32;
                        ys[k] = p.v as f32;
                        inside[k] = p.u >= -0.5 && p.v >= -0.5 && p.u <= x_max && p.v <= y_max;
                    }
                }
                let fine = Sampler::new(this.pyramid.level(input, l), inv_scale[l]);
                let mut values = [0f32; SPAN];
                fine.sample_span(&xs, &ys, &mut values);
                if f > 1e-3 && l < top {
                    let coarse = Sampler::new(this.pyramid.level(input, l + 1), inv_scale[l + 1]);
                    let mut coarse_values = [0f32; SPAN];
                    coarse.sample_span(&xs, &ys, &mut coarse_values);
                    for (a, b) in values.iter_mut().zip(&coarse_values) {
                        *a += f * (b - *a);
                    }
                }
                for ((o, &value), &ok) in row[start..end].iter_mut().zip(&values).zip(&inside) {
                    *o = if ok { (value + 0.5) as u8 } else { gray };
                }
            }
        }
    }

    /// The level of detail at view pixel `(u, v)` through the lens: `log2` of the longer of
    /// the input steps of the view pixel's right and lower neighbours.
    fn lens_level_of_detail(&self, u: f64, v: f64) -> f64 {
        let map = |u: f64, v: f64| self.view_to_input(PixelPoint::new(u, v));
        match (map(u, v), map(u + 1.0, v), map(u, v + 1.0)) {
            (Some(p), Some(a), Some(b)) => {
                let scale = (a.u - p.u).hypot(a.v - p.v).max((b.u - p.u).hypot(b.v - p.v));
                scale.max(1e-9).log2()
            }
            _ => 0.0,
        }
    }
}

/// The options of an [`ElectronicPanTilt`].
#[derive(Debug, Clone, PartialEq)]
pub struct ElectronicPanTiltConfig {
    /// The view's geometry.
    pub camera: VirtualPanTiltConfig,
    /// The tracker (on the input frames, whose camera is still), with its pixel sizes those
    /// of the level it works on ([`crate::video_tracking::video_tracker_config`] scales them)
    /// but its initial rectangle and detection window in input pixels.
    pub tracker: TrackerConfig,
    /// Gain `λ` (1/s) of the velocity law.
    pub lambda: f64,
    /// The pyramid level the tracker works on (0: the input; 1: half its size, a quarter of
    /// the pixels, ...): a quarter of the tracking cost a level. An initial rectangle and a
    /// detection window are given in input pixels; an initial mask is refused above level 0.
    pub tracking_level: usize,
}

impl Default for ElectronicPanTiltConfig {
    /// The default view, the default tracker on the input itself, `λ = 2`.
    fn default() -> Self {
        Self {
            camera: VirtualPanTiltConfig::default(),
            tracker: TrackerConfig::default(),
            lambda: 2.0,
            tracking_level: 0,
        }
    }
}

/// What one [`ElectronicPanTilt::update`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ElectronicPanTiltUpdate {
    /// The tracker's result on the input frame, its centre in input pixels (with a lens,
    /// undistorted: `K_in · undistort(K_in⁻¹ c)`, and its normalized centre and velocities
    /// undistorted).
    pub track: TrackUpdate,
    /// Pan (radians) the view image of this frame was rendered at.
    pub pan: f64,
    /// Tilt (radians) the view image of this frame was rendered at.
    pub tilt: f64,
    /// `H` of this frame's view (input pixels → view pixels).
    pub homography: Matrix3<f64>,
    /// The object's centre in this frame's view (pixels), while tracking.
    pub view_centre: Option<PixelPoint>,
    /// The rotation `(ωx, ωy)` (rad/s) commanded for the next interval (zero while not
    /// tracking: the view holds still).
    pub rotation: Vector2<f64>,
    /// What the view did: [`ViewState::AtLimit`] while it is clamped at a pan or tilt limit
    /// and the object's centre is beyond that limit (see
    /// [`VirtualPanTilt::orientation_towards`]): the object is out of the view's reach, and
    /// may be out of the view.
    pub view_state: ViewState,
}

/// The electronic pan-tilt loop: a [`Tracker`] on the still input frames, a
/// [`VirtualPanTilt`] cut out of them, and the velocity law of Crétual & Chaumette steering
/// the view onto the object.
///
/// ```text
/// at frame k (time t_k):
///   (pan, tilt) += (ωy / cos tilt, ωx) · (t_k - t_{k-1})      the previous command, held
///   view_k = resample(I_k) at (pan, tilt);  tracker on level l of I_k's pyramid (still
///                                            camera: ŵ = 0), its centre back in input pixels
///   s = π(Rᵀ s_in)                                         the centre in the view (normalized)
///   ∂ŝ/∂t_view = J(s_in) ∂ŝ/∂t_in                           J the Jacobian of s_in ↦ s
///   ω = -λ L⁻¹(s) s - L⁻¹(s) ∂ŝ/∂t_view                     (VelocityTrackingLaw, law_rotation)
///   (pan*, tilt*) = (atan x, atan2(-y, √(x² + 1)))          the orientation centring s_in = (x, y)
///   |pan*| > pan_limit: the pan rate does not turn away from that limit (the view waits
///   there until the object is back within reach); the same for tilt
///   pan, tilt clamped to ±pan_limit, ±tilt_limit
///   state: AtLimit while tracking with the view at a limit and the object beyond it
/// ```
///
/// The command is integrated at the next frame over the real interval, so the view of a
/// frame is rendered where the view was when the frame was taken, as a real head would be.
///
/// With a calibrated input ([`ElectronicPanTilt::with_input_camera`]), `s_in` is the
/// tracker's centre undistorted (its centre of gravity over the support taken in the lens
/// model's undistorted domain, [`CalibratedCamera::undistort_track_update_over`]) and the
/// view is resampled through the lens.
#[derive(Debug, Clone)]
pub struct ElectronicPanTilt {
    view: VirtualPanTilt,
    tracker: Tracker,
    law: VelocityTrackingLaw,
    image: GrayImage,
    command: Vector2<f64>,
    last_time: Option<f64>,
    /// The pyramid level the tracker works on.
    level: usize,
    /// The input's lens, when it distorts: the tracker's centre is undistorted with it.
    lens: Option<CalibratedCamera>,
}

impl ElectronicPanTilt {
    /// The loop, looking straight ahead. Refuses a bad geometry, tracker or gain.
    pub fn new(config: ElectronicPanTiltConfig) -> Result<Self> {
        Self::build(config, None)
    }

    /// The loop on the frames of a calibrated camera (`K` and lens, for example a fisheye):
    /// the view resampled through the lens ([`VirtualPanTilt::with_input_camera`]), the
    /// tracker on the input's (distorted) pixels with its `K`, and its centre and
    /// velocities undistorted ([`CalibratedCamera::undistort_track_update`]) before the law,
    /// which works in undistorted normalized coordinates. Refuses what [`new`](Self::new)
    /// refuses and a camera of another size than the configured input.
    pub fn with_input_camera(config: ElectronicPanTiltConfig, camera: CalibratedCamera) -> Result<Self> {
        Self::build(config, Some(camera))
    }

    fn build(config: ElectronicPanTiltConfig, camera: Option<CalibratedCamera>) -> Result<Self> {
        let mut view = match camera {
            Some(c) => VirtualPanTilt::with_input_camera(config.camera, c)?,
            None => VirtualPanTilt::new(config.camera)?,
        };
        let lens = view.input_lens().copied();
        let level = config.tracking_level;
        let (iw, ih) = config.camera.input_size;
        let scale = 2f64.powi(level as i32);
        let (lw, lh) = (iw.div_ceil(1 << level.min(16)), ih.div_ceil(1 << level.min(16)));
        if level > 8 || lw < 16 || lh < 16 {
            return Err(Error::InvalidParameter {
                name: "tracking level",
                value: level as f64,
                allowed: "at most 8, with both sides of the level at least 16 pixels",
            });
        }
        view.keep_pyramid_levels(level + 1);
        // The level's camera: focal / 2^l, principal point (u0 + 1/2) / 2^l - 1/2.
        let input = view.input_camera();
        let camera = CameraIntrinsics::new(
            input.px() / scale,
            input.py() / scale,
            (input.u0() + 0.5) / scale - 0.5,
            (input.v0() + 0.5) / scale - 0.5,
            lw as u32,
            lh as u32,
        )?;
        let mut tracker_config = config.tracker;
        tracker_config.initial_region = match tracker_config.initial_region {
            Some(InitialRegion::Rectangle { u, v, width, height }) if level > 0 => {
                let (u1, v1) = ((u + width) as f64 / scale, (v + height) as f64 / scale);
                let (u0, v0) = ((u as f64 / scale) as usize, (v as f64 / scale) as usize);
                Some(InitialRegion::Rectangle {
                    u: u0,
                    v: v0,
                    width: (u1.ceil() as usize).saturating_sub(u0).max(1),
                    height: (v1.ceil() as usize).saturating_sub(v0).max(1),
                })
            }
            Some(InitialRegion::Mask(_)) if level > 0 => {
                return Err(Error::InvalidParameter {
                    name: "tracking level (with an initial mask)",
                    value: level as f64,
                    allowed: "0: a mask is given at the input's size",
                })
            }
            other => other,
        };
        // The detection window, given in input pixels as the initial rectangle is.
        tracker_config.detection_window = tracker_config.detection_window.map(|(u, v, width, height)| {
            let (u0, v0) = ((u as f64 / scale) as usize, (v as f64 / scale) as usize);
            let (u1, v1) =
                (((u + width) as f64 / scale).ceil() as usize, ((v + height) as f64 / scale).ceil() as usize);
            (u0, v0, u1.saturating_sub(u0).max(1), v1.saturating_sub(v0).max(1))
        });
        let tracker = Tracker::new(camera, tracker_config)?;
        let law = VelocityTrackingLaw::new(positive("lambda", config.lambda)?, None)?;
        let (w, h) = config.camera.view_size;
        Ok(Self {
            view,
            tracker,
            law,
            image: GrayImage::new(w, h),
            command: Vector2::zeros(),
            last_time: None,
            level,
            lens,
        })
    }

    /// The virtual camera.
    pub fn view(&self) -> &VirtualPanTilt {
        &self.view
    }
    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }
    /// The view image of the last frame.
    pub fn view_image(&self) -> &GrayImage {
        &self.image
    }

    /// Feeds one input frame (of the configured size, time stamps increasing): moves the
    /// view by the last command, renders it, tracks, and commands the next motion.
    pub fn update(&mut self, frame: &GrayImage, time: f64) -> Result<ElectronicPanTiltUpdate> {
        finite("time stamp", time)?;
        let (iw, ih) = self.view.config().input_size;
        frame.check_size("electronic pan-tilt frame", iw, ih)?;
        if let Some(t0) = self.last_time {
            if time <= t0 {
                return Err(Error::InvalidParameter {
                    name: "time stamp",
                    value: time,
                    allowed: "later than the previous frame's",
                });
            }
            let dt = time - t0;
            let tilt = self.view.tilt();
            let pan = self.view.pan() + self.command.y / tilt.cos() * dt;
            let tilt = tilt + self.command.x * dt;
            let (pl, tl) = (self.view.pan_limit(), self.view.tilt_limit());
            self.view.set_orientation(pan.clamp(-pl, pl), tilt.clamp(-tl, tl))?;
        }
        self.view.resample(frame, &mut self.image)?;
        let level = self.view.pyramid_level(frame, self.level).ok_or_else(|| Error::SizeMismatch {
            what: "tracking pyramid level",
            expected: format!("level {}", self.level),
            got: "a shallower pyramid".into(),
        })?;
        let mut track = self.tracker.update(level, time, Vector2::zeros())?;
        self.last_time = Some(time);
        // Back to input pixels (normalized coordinates do not depend on the level).
        let scale = f64::from(1u32 << self.level);
        track.centre =
            track.centre.map(|c| PixelPoint::new((c.u + 0.5) * scale - 0.5, (c.v + 0.5) * scale - 0.5));
        if let Some(camera) = &self.lens {
            // The centre in undistorted input pixels (those H maps) and normalized coordinates.
            let support = self.tracker.support().map(|m| (m, scale));
            camera.undistort_track_update_over(&mut track, support).map_err(|e| Error::OutOfView {
                detail: format!("the tracked centre at frame time {time} s: {e}"),
            })?;
        }
        let view_centre = match (&track.state, track.centre, track.centre_normalized) {
            (TrackState::Tracking, Some(c), Some(_)) => apply(self.view.homography(), c),
            _ => None,
        };
        let view = &self.view;
        self.command = law_rotation(&self.law, &track, |s_in| view.normalized_to_view(s_in))?;
        if let (TrackState::Tracking, Some(s)) = (&track.state, track.centre_normalized) {
            // Beyond reach on a side, the view waits at that limit: the law's feed-forward of
            // an object turning back would take it off the limit before the object is back
            // within reach. (The pan rate has the sign of ωy, cos tilt > 0; the tilt rate is ωx.)
            let (pan_side, tilt_side) = view.beyond_reach(s);
            if f64::from(pan_side) * self.command.y < 0.0 {
                self.command.y = 0.0;
            }
            if f64::from(tilt_side) * self.command.x < 0.0 {
                self.command.x = 0.0;
            }
        }
        let view_state = match (&track.state, track.centre_normalized) {
            (TrackState::Tracking, Some(s)) if view.at_limit_towards(s) => ViewState::AtLimit,
            (TrackState::Tracking, _) => ViewState::Following,
            _ => ViewState::Holding,
        };
        Ok(ElectronicPanTiltUpdate {
            track,
            pan: self.view.pan(),
            tilt: self.view.tilt(),
            homography: *self.view.homography(),
            view_centre,
            rotation: self.command,
            view_state,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> VirtualPanTiltConfig {
        VirtualPanTiltConfig {
            input_size: (480, 270),
            input_hfov_deg: 60.0,
            view_size: (160, 120),
            view_hfov_deg: 30.0,
            outside_gray: 7,
        }
    }

    #[test]
    fn homography_and_inverse_compose_to_identity() {
        let mut v = VirtualPanTilt::new(VirtualPanTiltConfig::default()).unwrap();
        v.set_orientation(0.2, -0.1).unwrap();
        let i = v.homography() * v.inverse_homography();
        assert!((i - Matrix3::identity()).abs().max() < 1e-12, "{i}");
        let p = PixelPoint::new(1234.5, 321.0);
        let back = v.view_to_input(v.input_to_view(p).unwrap()).unwrap();
        assert!((back.u - p.u).abs() < 1e-9 && (back.v - p.v).abs() < 1e-9);
    }

    #[test]
    fn pan_right_brings_right_points_to_the_centre() {
        let mut v = VirtualPanTilt::new(small()).unwrap();
        let pan = 0.1f64;
        v.set_orientation(pan, 0.0).unwrap();
        let c = v.view_to_input(PixelPoint::new(79.5, 59.5)).unwrap();
        let f = v.input_camera().px();
        assert!((c.u - (239.5 + f * pan.tan())).abs() < 1e-9 && (c.v - 134.5).abs() < 1e-9);
        v.set_orientation(0.0, 0.1).unwrap();
        let c = v.view_to_input(PixelPoint::new(79.5, 59.5)).unwrap();
        assert!(c.v < 134.5 - 10.0, "tilt > 0 looks up: {c:?}");
    }

    #[test]
    fn normalized_jacobian_matches_finite_differences() {
        let mut v = VirtualPanTilt::new(small()).unwrap();
        v.set_orientation(0.15, -0.08).unwrap();
        let s = NormalizedPoint::new(0.2, -0.1);
        let (p, j) = v.normalized_to_view(s).unwrap();
        let e = 1e-6;
        let (px, _) = v.normalized_to_view(NormalizedPoint::new(s.x + e, s.y)).unwrap();
        let (py, _) = v.normalized_to_view(NormalizedPoint::new(s.x, s.y + e)).unwrap();
        let fd = Matrix2::new((px.x - p.x) / e, (py.x - p.x) / e, (px.y - p.y) / e, (py.y - p.y) / e);
        assert!((fd - j).abs().max() < 1e-5, "{fd} vs {j}");
    }

    #[test]
    fn a_bright_spot_lands_where_h_says() {
        let mut v = VirtualPanTilt::new(small()).unwrap();
        v.set_orientation(0.12, 0.05).unwrap();
        let spot = PixelPoint::new(300.0, 110.0);
        let input = GrayImage::from_fn(480, 270, |u, vv| {
            let d2 = (u as f64 - spot.u).powi(2) + (vv as f64 - spot.v).powi(2);
            (200.0 * (-d2 / 8.0).exp()) as u8
        });
        let mut out = GrayImage::new(160, 120);
        v.resample(&input, &mut out).unwrap();
        let expected = v.input_to_view(spot).unwrap();
        let ((cu, cv), _) = out.intensity_centroid().expect("the spot is in the view");
        assert!(
            (cu - expected.u).abs() < 0.3 && (cv - expected.v).abs() < 0.3,
            "({cu}, {cv}) vs {expected:?}"
        );
    }

    #[test]
    fn out_of_input_pixels_are_the_set_gray_and_sizes_are_checked() {
        let mut config = small();
        config.view_hfov_deg = 40.0;
        let mut v = VirtualPanTilt::new(config).unwrap();
        v.set_orientation(0.4, 0.0).unwrap();
        let input = GrayImage::filled(480, 270, 200);
        let mut out = GrayImage::new(160, 120);
        v.resample(&input, &mut out).unwrap();
        assert_eq!(out.at(159, 60), 7);
        assert_eq!(out.at(0, 60), 200);
        assert!(v.resample(&GrayImage::new(10, 10), &mut out).is_err());
        assert!(v.resample(&input, &mut GrayImage::new(10, 10)).is_err());
        assert!(v.set_orientation(f64::NAN, 0.0).is_err());
        config.view_hfov_deg = 70.0;
        assert!(VirtualPanTilt::new(config).is_err());
        config.view_hfov_deg = f64::INFINITY;
        assert!(VirtualPanTilt::new(config).is_err());
        config.view_hfov_deg = 30.0;
        config.view_size = (1, 100);
        assert!(VirtualPanTilt::new(config).is_err());
    }

    #[test]
    fn limits_are_half_the_field_of_view_differences() {
        let v = VirtualPanTilt::new(VirtualPanTiltConfig::default()).unwrap();
        assert!((v.pan_limit().to_degrees() - 15.0).abs() < 1e-9);
        let vfov_in = 2.0 * (540.0 / v.input_camera().py()).atan();
        let vfov_view = 2.0 * (240.0 / v.view_camera().py()).atan();
        assert!((v.tilt_limit() - 0.5 * (vfov_in - vfov_view)).abs() < 1e-12);
    }
}

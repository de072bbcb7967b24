//! The renderer: the 8-bit gray image a pinhole camera takes of a [`Scene`].
//!
//! # Per pixel
//!
//! The ray through the centre of pixel `(u, v)` (integers, as in [`crate::camera`]) meets the
//! plane of patch `p` where the plane-induced homography says. With `c_m_p = (R, t)`, `r1`,
//! `r2` the first two columns of `R`, `K` the intrinsic matrix and `A` the patch-to-texel map
//! of [`super::scene`]:
//!
//! ```text
//! G = K [r1 r2 t],   M = A G⁻¹,   (a0, a1, a2) = M (u, v, 1)
//! s = a0 / a2,   t = a1 / a2,   Z = 1 / a2
//! ```
//!
//! (`G (X, Y, 1) = Z (u, v, 1)` for a plane point seen at depth `Z`). A patch is hit when
//! `a2 > 0` (in front of the camera) and, for a rectangle, `(s, t)` is inside
//! `[-0.5, W-0.5] × [-0.5, H-0.5]`; the nearest hit (largest `a2`) wins. A patch whose plane
//! contains the optical centre (`G` singular) is seen edge-on and covers no pixel.
//!
//! # Filtering: trilinear mipmapping with the footprint from ray differentials
//!
//! The texture-coordinate Jacobian of the pixel, exact from the homography,
//!
//! ```text
//! ∂s/∂u = (M00 - s M20) / a2,  ∂s/∂v = (M01 - s M21) / a2,
//! ∂t/∂u = (M10 - t M20) / a2,  ∂t/∂v = (M11 - t M21) / a2,
//! ```
//!
//! gives the pixel's footprint `ρ = max(|∂(s,t)/∂u|, |∂(s,t)/∂v|)` in texels and the level of
//! detail `λ = log2 ρ`. The sample blends the bilinear samples of mipmap levels `⌊λ⌋` and
//! `⌊λ⌋ + 1` ([`super::Texture::sample_trilinear`]); when the texture is magnified (`ρ ≤ 1`) that is
//! plain bilinear interpolation of the source.
//!
//! Why mipmaps and not supersampling: the cost is a fixed 8 texel reads a pixel whatever the
//! minification (supersampling needs `ρ²` samples a pixel to stop aliasing, so a receding
//! plane would get ever slower, or alias again past its sample count); the box pyramid keeps
//! the mean gray level exactly, so a minified texture does not shimmer; and magnified
//! textures, the usual case in servoing close to a target, stay exactly bilinear, which keeps
//! the geometry checks sharp. The price: the isotropic footprint (the larger axis) blurs a
//! plane seen at a grazing angle more than needed along its short axis.
//!
//! The silhouette of a rectangle is point-sampled (no edge antialiasing): a pixel belongs
//! to the patch its centre's ray hits.
//!
//! # Speed
//!
//! The formulas above are evaluated for every pixel, but by runs: each row's pixels won by
//! one patch are sampled in blocks of 256 pixels through loops the compiler vectorises
//! (`super::span`): texture coordinates in `f32` after taking out whole texture periods
//! in `f64`, the footprint from numerators that are constant or linear along a row,
//! `λ` by a bit-level `log2` (within 0.005 of a level), the mipmap levels shared by a run of
//! pixels with one `⌊λ⌋`, and only the texel reads scalar. A pixel differs from the
//! per-pixel evaluation (libm `log2`, [`super::Texture::sample_trilinear`]) by at most one
//! gray level, a few pixels in a thousand (a test checks it). The bench scene
//! ([`super::benchmark_scene`]) renders at about 79 instructions a pixel at 256×256
//! (trilinear throughout) and 44 at 640×480 (mostly magnified), against 275 and 170 for
//! the per-pixel loop this replaced; the texel reads (8 a trilinear pixel) and their
//! interpolation are about half of it.
//!
//! The row loop and the sampler are also compiled for AVX2 and AVX-512 and chosen at run
//! time (as the motion estimator's passes): the same Rust code, and Rust never fuses a
//! multiplication and an addition, so every instruction set gives the same bits (a test
//! compares them). The sensor noise is made a row at a time (`super::noise`: the same
//! samples, in the same order, as a `StandardNormal` draw a pixel) and added in a
//! vectorised loop.

use nalgebra::{Isometry3, Matrix3};

use crate::camera::CameraIntrinsics;
use crate::error::{finite, Error, Result};
use crate::image::{GrayImage, GrayImageF32, Image};
use crate::motion::estimator::Isa;

use super::noise::NoiseStream;
use super::scene::{check_pose, Extent, Scene};
use super::span::{run_length, sample_span, SpanScratch};
use super::texture::{Addressing, Texture};

/// How textures are filtered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum TextureFilter {
    /// Trilinear mipmapping, footprint from the ray differentials (the default).
    #[default]
    Trilinear,
    /// Bilinear interpolation of the source only: aliases when minified. For comparisons.
    Bilinear,
}

/// Settings of a [`Renderer`], checked by [`Renderer::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSettings {
    /// Gray level (0-255) of pixels whose ray hits no patch.
    pub background: f64,
    /// Standard deviation of the additive Gaussian sensor noise, in gray levels (0: none).
    pub noise_sigma: f64,
    /// Seed of the noise (ChaCha8); each frame continues the stream, see [`Renderer::reseed`].
    pub noise_seed: u64,
    /// Texture filtering.
    pub filter: TextureFilter,
    /// Whether to fill the per-pixel depth buffer ([`Renderer::depth`]).
    pub depth: bool,
    /// Whether to fill the per-pixel patch-label buffer ([`Renderer::labels`]).
    pub labels: bool,
}

impl Default for RenderSettings {
    /// Background 0, no noise, seed 0, trilinear, no depth, no labels.
    fn default() -> Self {
        Self {
            background: 0.0,
            noise_sigma: 0.0,
            noise_seed: 0,
            filter: TextureFilter::Trilinear,
            depth: false,
            labels: false,
        }
    }
}

/// What a frame contained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameInfo {
    /// Number of pixels whose ray hit a patch (0: the image is all background).
    pub covered_pixels: usize,
}

/// Per-frame geometry of one patch: its pixel-to-texel homography.
#[derive(Debug, Clone, Copy)]
struct PatchView {
    patch: usize,
    m: [f64; 9],
    s_max: f64,
    t_max: f64,
    infinite: bool,
    addressing: Addressing,
    /// `M (0, v, 1)` for the current row.
    row: [f64; 3],
}

/// Renders scenes into buffers it owns and reuses: no allocation per frame once the scene's
/// patch count has been seen.
///
/// ```
/// use std::sync::Arc;
/// use nalgebra::Isometry3;
/// use vservo::camera::CameraIntrinsics;
/// use vservo::render::{Patch, RenderSettings, Renderer, Scene, Texture};
/// let tex = Arc::new(Texture::noise(1, 128, 2.0, 40.0).unwrap());
/// let mut scene = Scene::new();
/// scene.push(Patch::infinite_plane(tex, 1.0, 1.0, Isometry3::translation(0.0, 0.0, 2.0)).unwrap());
/// let cam = CameraIntrinsics::centred(300.0, 128, 96).unwrap();
/// let settings = RenderSettings { depth: true, ..RenderSettings::default() };
/// let mut renderer = Renderer::new(cam, settings).unwrap();
/// let w_m_c = Isometry3::identity(); // camera at the world origin, looking along +z
/// let info = renderer.render(&scene, &w_m_c, 0.0).unwrap();
/// assert_eq!(info.covered_pixels, 128 * 96);
/// assert_eq!(renderer.depth().unwrap().at(64, 48), 2.0);
/// assert_eq!(renderer.image().dimensions(), (128, 96));
/// ```
#[derive(Debug, Clone)]
pub struct Renderer {
    intrinsics: CameraIntrinsics,
    settings: RenderSettings,
    image: GrayImage,
    depth: Option<GrayImageF32>,
    labels: Option<Image<u16>>,
    views: Vec<PatchView>,
    scratch: RowScratch,
    noise: NoiseStream,
}

impl Renderer {
    /// A renderer for a camera and settings. Refuses a background outside 0-255, a
    /// negative or non-finite noise level, and an image wider than `2^31 - 1` pixels.
    pub fn new(intrinsics: CameraIntrinsics, settings: RenderSettings) -> Result<Self> {
        let bg = finite("background gray level", settings.background)?;
        if !(0.0..=255.0).contains(&bg) {
            return Err(Error::InvalidParameter {
                name: "background gray level",
                value: bg,
                allowed: "0 to 255",
            });
        }
        let sigma = finite("noise sigma", settings.noise_sigma)?;
        if sigma < 0.0 {
            return Err(Error::InvalidParameter {
                name: "noise sigma",
                value: sigma,
                allowed: ">= 0 gray levels",
            });
        }
        // The pixel loops count columns in i32 (vectorisable conversions).
        if intrinsics.width() > MAX_WIDTH {
            return Err(Error::SizeMismatch {
                what: "rendered image width",
                expected: format!("at most {MAX_WIDTH} pixels"),
                got: intrinsics.width().to_string(),
            });
        }
        let (w, h) = (intrinsics.width() as usize, intrinsics.height() as usize);
        Ok(Self {
            intrinsics,
            settings,
            image: GrayImage::new(w, h),
            depth: settings.depth.then(|| GrayImageF32::new(w, h)),
            labels: settings.labels.then(|| Image::new(w, h)),
            views: Vec::new(),
            scratch: RowScratch::default(),
            noise: NoiseStream::new(settings.noise_seed),
        })
    }

    /// The camera.
    pub fn intrinsics(&self) -> &CameraIntrinsics {
        &self.intrinsics
    }
    /// The settings.
    pub fn settings(&self) -> &RenderSettings {
        &self.settings
    }
    /// Restarts the noise stream from `seed` (e.g. one seed a frame for reproducible frames).
    pub fn reseed(&mut self, seed: u64) {
        self.noise = NoiseStream::new(seed);
    }
    /// The last rendered image.
    pub fn image(&self) -> &GrayImage {
        &self.image
    }
    /// The last frame's depth `Z` (metres, along the optical axis) per pixel,
    /// `f32::INFINITY` where no patch was hit; `None` unless [`RenderSettings::depth`].
    pub fn depth(&self) -> Option<&GrayImageF32> {
        self.depth.as_ref()
    }
    /// The last frame's label per pixel: `index + 1` of the patch hit ([`Scene::push`]'s
    /// index), 0 where none was; `None` unless [`RenderSettings::labels`].
    pub fn labels(&self) -> Option<&Image<u16>> {
        self.labels.as_ref()
    }

    /// Renders `scene` at time `time` (patch poses [`Scene::pose_at`]) from a camera at pose
    /// `w_m_c` (the camera frame in the world frame; the camera looks along its `+z`).
    ///
    /// Errors: a non-finite pose or time, more than 65535 patches (labels are `u16`). A
    /// camera that sees no patch (all behind it, edge-on or out of view) is not an error: the
    /// image is the background level (plus noise), depth infinite, labels 0, and
    /// [`FrameInfo::covered_pixels`] is 0.
    pub fn render(&mut self, scene: &Scene, w_m_c: &Isometry3<f64>, time: f64) -> Result<FrameInfo> {
        check_pose("camera pose w_m_c", w_m_c)?;
        finite("time", time)?;
        if scene.len() > usize::from(u16::MAX) {
            return Err(Error::SizeMismatch {
                what: "scene patch count",
                expected: "at most 65535".into(),
                got: scene.len().to_string(),
            });
        }
        let c_m_w = w_m_c.inverse();
        let k = Matrix3::new(
            self.intrinsics.px(),
            0.0,
            self.intrinsics.u0(),
            0.0,
            self.intrinsics.py(),
            self.intrinsics.v0(),
            0.0,
            0.0,
            1.0,
        );
        self.views.clear();
        for (index, patch) in scene.patches().iter().enumerate() {
            let c_m_p = c_m_w * patch.pose_at(time);
            let r = c_m_p.rotation.to_rotation_matrix();
            let mut g = Matrix3::zeros();
            g.set_column(0, &r.matrix().column(0));
            g.set_column(1, &r.matrix().column(1));
            g.set_column(2, &c_m_p.translation.vector);
            let g = k * g;
            // Edge-on (the plane contains the optical centre): no pixel sees the face.
            let Some(g_inv) = g.try_inverse() else { continue };
            let (tw, th) = (patch.texture().width() as f64, patch.texture().height() as f64);
            let a = Matrix3::new(
                tw / patch.width(),
                0.0,
                0.5 * (tw - 1.0),
                0.0,
                th / patch.height(),
                0.5 * (th - 1.0),
                0.0,
                0.0,
                1.0,
            );
            let m = a * g_inv;
            if !m.iter().all(|x| x.is_finite()) {
                continue;
            }
            self.views.push(PatchView {
                patch: index,
                m: [
                    m[(0, 0)],
                    m[(0, 1)],
                    m[(0, 2)],
                    m[(1, 0)],
                    m[(1, 1)],
                    m[(1, 2)],
                    m[(2, 0)],
                    m[(2, 1)],
                    m[(2, 2)],
                ],
                s_max: tw - 0.5,
                t_max: th - 0.5,
                infinite: patch.extent() == Extent::Infinite,
                addressing: patch.extent().addressing(),
                row: [0.0; 3],
            });
        }
        let isa = Isa::detect();
        Ok(match isa {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx2Fma` is only ever produced by `Isa::detect` on a processor
            // that has AVX2 and FMA.
            Isa::Avx2Fma => unsafe { self.fill_avx2(scene, isa) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Isa::Avx512` is only ever produced by `Isa::detect` on a processor
            // that has the features `fill_avx512` enables.
            Isa::Avx512 => unsafe { self.fill_avx512(scene, isa) },
            _ => self.fill(scene, isa),
        })
    }

    /// Renders like [`Renderer::render`] and copies the image into `out`, which must have
    /// the camera's size ([`Error::SizeMismatch`] otherwise).
    pub fn render_into(
        &mut self,
        scene: &Scene,
        w_m_c: &Isometry3<f64>,
        time: f64,
        out: &mut GrayImage,
    ) -> Result<FrameInfo> {
        out.check_size("render target", self.image.width(), self.image.height())?;
        let info = self.render(scene, w_m_c, time)?;
        out.as_mut_slice().copy_from_slice(self.image.as_slice());
        Ok(info)
    }

    /// The pixel loop, a row at a time: each patch's interval of hit pixels from its
    /// homography (once a row, not a hit test a pixel), the nearest patch per pixel (a
    /// comparison only where an earlier patch's interval overlaps), then each run of pixels
    /// won by one patch sampled by [`sample_span`], specialised to its addressing and
    /// filter, and last noise and the 8-bit conversion.
    ///
    /// Built for the instruction set `isa` (as [`sample_span`]): the same Rust code, so the
    /// same bits.
    #[inline(always)]
    fn fill(&mut self, scene: &Scene, isa: Isa) -> FrameInfo {
        let Self { settings, image, depth, labels, views, noise: stream, scratch, .. } = self;
        let (w, h) = (image.width(), image.height());
        let background = settings.background as f32;
        let sigma = settings.noise_sigma as f32;
        let trilinear = settings.filter == TextureFilter::Trilinear;
        let patches = scene.patches();
        scratch.resize(w);
        let RowScratch { winner, value, noise, span } = scratch;
        let mut covered = 0;
        for v in 0..h {
            let vf = v as f64;
            winner.fill(NO_PATCH);
            // Bounds of the pixels some earlier patch covers on this row: outside them the
            // patch wins without a comparison (most pixels, when patches barely overlap).
            let mut claimed: Option<(usize, usize)> = None;
            for index in 0..views.len() {
                let (earlier, rest) = views.split_at_mut(index);
                let view = &mut rest[0];
                let m = &view.m;
                view.row = [m[1] * vf + m[2], m[4] * vf + m[5], m[7] * vf + m[8]];
                let (lo, hi) = view.row_interval(w);
                if lo >= hi {
                    continue;
                }
                let index = index as u32;
                match claimed {
                    None => {
                        winner[lo..hi].fill(index);
                        claimed = Some((lo, hi));
                    }
                    Some((a, b)) => {
                        winner[lo..hi.min(a).max(lo)].fill(index);
                        winner[lo.max(b).min(hi)..hi].fill(index);
                        contest(view, index, lo.max(a)..hi.min(b), earlier, winner);
                        claimed = Some((a.min(lo), b.max(hi)));
                    }
                }
            }
            let mut u = 0;
            while u < w {
                let index = winner[u];
                let end = u + run_length(&winner[u..], index);
                if index == NO_PATCH {
                    value[u..end].fill(background);
                } else {
                    covered += end - u;
                    let view = &views[index as usize];
                    let texture = patches[view.patch].texture();
                    view.sample(isa, texture, trilinear, u, &mut value[u..end], span);
                }
                u = end;
            }
            if let Some(d) = depth.as_mut() {
                for (u, (d, &win)) in (0..).zip(d.row_mut(v).iter_mut().zip(winner.iter())) {
                    *d = match views.get(win as usize) {
                        Some(view) => (1.0 / view.inverse_depth(u)) as f32,
                        None => f32::INFINITY,
                    };
                }
            }
            if let Some(l) = labels.as_mut() {
                for (l, &win) in l.row_mut(v).iter_mut().zip(winner.iter()) {
                    *l = if win == NO_PATCH { 0 } else { (views[win as usize].patch + 1) as u16 };
                }
            }
            let out_row = image.row_mut(v);
            if sigma > 0.0 {
                // The row's noise first, in pixel order (the same samples as a draw a
                // pixel, made in bulk: `super::noise`), so that the sum and rounding below
                // vectorise.
                stream.standard_normals(noise);
                for ((out, &x), &n) in out_row.iter_mut().zip(value.iter()).zip(noise.iter()) {
                    *out = to_gray(x + sigma * n);
                }
            } else {
                for (out, &x) in out_row.iter_mut().zip(value.iter()) {
                    *out = to_gray(x);
                }
            }
        }
        FrameInfo { covered_pixels: covered }
    }
}

impl Renderer {
    /// [`Renderer::fill`] compiled with AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn fill_avx2(&mut self, scene: &Scene, isa: Isa) -> FrameInfo {
        self.fill(scene, isa)
    }

    /// [`Renderer::fill`] compiled with AVX-512.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
    unsafe fn fill_avx512(&mut self, scene: &Scene, isa: Isa) -> FrameInfo {
        self.fill(scene, isa)
    }
}

/// The pixels `range` of the current row go to `view` (index `index`) where it is nearer
/// (larger `q = 1 / Z`) than the winner so far among `earlier` views; ties stay with the
/// earlier patch.
#[inline]
fn contest(
    view: &PatchView,
    index: u32,
    range: std::ops::Range<usize>,
    earlier: &[PatchView],
    winner: &mut [u32],
) {
    let (lo, hi) = (range.start, range.end.max(range.start));
    for (u, win) in (lo as i32..).zip(&mut winner[lo..hi]) {
        let best = earlier.get(*win as usize).map_or(0.0, |e| e.inverse_depth(u));
        if view.inverse_depth(u) > best {
            *win = index;
        }
    }
}

/// `x` rounded half up and clamped to 0-255 (NaN gives 0): `⌊x + 1/2⌋`, the float-to-int
/// conversion done by adding `1.5 · 2^23` (the integer lands in the low mantissa bits) so
/// that the loop vectorises, then one down where that rounded up.
#[inline(always)]
fn to_gray(x: f32) -> u8 {
    const MAGIC: f32 = 12_582_912.0;
    let y = x + 0.5;
    let y = if y > 0.0 { y } else { 0.0 };
    let y = if y < 255.0 { y } else { 255.0 };
    let r = y + MAGIC;
    let nearest = r.to_bits().wrapping_sub(MAGIC.to_bits()) as i32;
    (nearest - i32::from(r - MAGIC > y)) as u8
}

/// Widest image [`Renderer::new`] accepts (columns are counted in `i32`).
const MAX_WIDTH: u32 = i32::MAX as u32;

/// `winner` of a pixel no patch covers.
const NO_PATCH: u32 = u32::MAX;

/// Row buffers of [`Renderer::fill`], kept between frames.
#[derive(Debug, Clone, Default)]
struct RowScratch {
    /// Index in `views` of the nearest patch per pixel, [`NO_PATCH`] if none.
    winner: Vec<u32>,
    /// Gray level per pixel before noise and rounding.
    value: Vec<f32>,
    /// The row's standard normal noise samples, in pixel order.
    noise: Vec<f32>,
    /// The block arrays of [`sample_span`] (boxed: a few kilobytes).
    span: Box<SpanScratch>,
}

impl RowScratch {
    fn resize(&mut self, w: usize) {
        self.winner.resize(w, NO_PATCH);
        self.value.resize(w, 0.0);
        self.noise.resize(w, 0.0);
    }
}

impl PatchView {
    /// The texture samples of the pixels `u0..u0 + out.len()` of the current row (all of
    /// them seeing this patch), by [`sample_span`] specialised to the addressing and filter.
    #[inline]
    fn sample(
        &self,
        isa: Isa,
        texture: &Texture,
        trilinear: bool,
        u0: usize,
        out: &mut [f32],
        span: &mut SpanScratch,
    ) {
        let (m, row) = (&self.m, self.row);
        match (self.addressing, trilinear) {
            (Addressing::Clamp, true) => sample_span::<false, true>(isa, m, row, texture, u0, out, span),
            (Addressing::Clamp, false) => sample_span::<false, false>(isa, m, row, texture, u0, out, span),
            (Addressing::Repeat, true) => sample_span::<true, true>(isa, m, row, texture, u0, out, span),
            (Addressing::Repeat, false) => sample_span::<true, false>(isa, m, row, texture, u0, out, span),
        }
    }

    /// `q = a2 = 1 / Z` at column `u` of the current row (an i32 column, w <= MAX_WIDTH: its
    /// conversion vectorises).
    #[inline(always)]
    fn inverse_depth(&self, u: i32) -> f64 {
        self.row[2] + self.m[6] * f64::from(u)
    }

    /// Whether pixel `u` of the current row sees this patch (`a2 > 0` and, for a rectangle,
    /// `(s, t)` inside it): the exact per-pixel test that [`PatchView::row_interval`] solves.
    #[inline]
    fn hits(&self, u: usize) -> bool {
        let uf = u as f64;
        let m = &self.m;
        let q = self.row[2] + m[6] * uf;
        if q <= 0.0 {
            return false;
        }
        if self.infinite {
            return true;
        }
        let a0 = self.row[0] + m[0] * uf;
        let a1 = self.row[1] + m[3] * uf;
        // s = a0 / q in [-0.5, s_max] without dividing (q > 0).
        let half = -0.5 * q;
        a0 >= half && a0 <= self.s_max * q && a1 >= half && a1 <= self.t_max * q
    }

    /// The pixels `lo..hi` of the current row that see this patch. Every condition of
    /// [`PatchView::hits`] is linear in `u` along a row (`c + d u ≥ 0`), so the set is an
    /// interval; it is solved in floating point, then its ends are settled by the exact
    /// per-pixel test so that rounding cannot move the silhouette.
    fn row_interval(&self, w: usize) -> (usize, usize) {
        let [r0, r1, r2] = self.row;
        let m = &self.m;
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        let mut limit = |c: f64, d: f64| {
            if d > 0.0 {
                lo = lo.max(-c / d);
            } else if d < 0.0 {
                hi = hi.min(-c / d);
            } else if c < 0.0 {
                hi = f64::NEG_INFINITY;
            }
        };
        limit(r2, m[6]);
        if !self.infinite {
            limit(r0 + 0.5 * r2, m[0] + 0.5 * m[6]);
            limit(self.s_max * r2 - r0, self.s_max * m[6] - m[0]);
            limit(r1 + 0.5 * r2, m[3] + 0.5 * m[6]);
            limit(self.t_max * r2 - r1, self.t_max * m[6] - m[3]);
        }
        // Also catches a NaN bound.
        if lo.partial_cmp(&hi).is_none_or(|o| o == std::cmp::Ordering::Greater) {
            return (0, 0);
        }
        // A candidate range one pixel wider than the solution (saturating casts), clamped to
        // the row, then shrunk and grown to where the exact test changes.
        let wi = w as i64;
        let mut a = ((lo as i64).saturating_sub(1)).clamp(0, wi) as usize;
        let mut b = ((hi as i64).saturating_add(2)).clamp(0, wi) as usize;
        while a < b && !self.hits(a) {
            a += 1;
        }
        while b > a && !self.hits(b - 1) {
            b -= 1;
        }
        if a == b {
            return (0, 0);
        }
        while a > 0 && self.hits(a - 1) {
            a -= 1;
        }
        while b < w && self.hits(b) {
            b += 1;
        }
        (a, b)
    }
}

#[cfg(test)]
mod tests {
    use std::sync::Arc;

    use nalgebra::{Isometry3, Vector3};

    use super::*;
    use crate::render::{benchmark_scene, Patch, Texture};

    /// The straightforward renderer of the same filter, a pixel at a time: the nearest hit by
    /// the exact test, `(s, t)` by two divisions, the footprint from the four Jacobian
    /// entries, `λ = log2 ρ` by libm, and [`Texture::sample_trilinear`] (or the bilinear
    /// sample). Gray levels before rounding.
    fn reference(
        renderer: &mut Renderer,
        scene: &Scene,
        w_m_c: &Isometry3<f64>,
    ) -> (Vec<f64>, Vec<f32>, Vec<u16>) {
        renderer.render(scene, w_m_c, 0.0).unwrap();
        let (w, h) = (renderer.image.width(), renderer.image.height());
        let trilinear = renderer.settings.filter == TextureFilter::Trilinear;
        let mut out = vec![renderer.settings.background; w * h];
        let mut depth = vec![f32::INFINITY; w * h];
        let mut labels = vec![0u16; w * h];
        let views = &mut renderer.views;
        for v in 0..h {
            let vf = v as f64;
            for view in views.iter_mut() {
                let m = view.m;
                view.row = [m[1] * vf + m[2], m[4] * vf + m[5], m[7] * vf + m[8]];
            }
            for u in 0..w {
                let uf = u as f64;
                let q_of = |view: &PatchView| view.row[2] + view.m[6] * uf;
                let Some(view) =
                    views.iter().filter(|view| view.hits(u)).fold(None, |best: Option<&PatchView>, view| {
                        match best {
                            Some(b) if q_of(b) >= q_of(view) => Some(b),
                            _ => Some(view),
                        }
                    })
                else {
                    continue;
                };
                let m = &view.m;
                let q = q_of(view);
                let s = (m[0] * uf + m[1] * vf + m[2]) / q;
                let t = (m[3] * uf + m[4] * vf + m[5]) / q;
                let texture = scene.patches()[view.patch].texture();
                let value = if trilinear {
                    let (dsdu, dtdu) = ((m[0] - s * m[6]) / q, (m[3] - t * m[6]) / q);
                    let (dsdv, dtdv) = ((m[1] - s * m[7]) / q, (m[4] - t * m[7]) / q);
                    let rho = dsdu.hypot(dtdu).max(dsdv.hypot(dtdv));
                    texture.sample_trilinear(s, t, rho.log2() as f32, view.addressing)
                } else {
                    texture.sample_bilinear(0, s, t, view.addressing)
                };
                out[v * w + u] = f64::from(value);
                depth[v * w + u] = (1.0 / q) as f32;
                labels[v * w + u] = view.patch as u16 + 1;
            }
        }
        (out, depth, labels)
    }

    /// Largest and mean absolute difference, in gray levels, between the rendered image and
    /// the reference (rounded like the renderer).
    fn compare(
        settings: RenderSettings,
        cam: CameraIntrinsics,
        scene: &Scene,
        w_m_c: &Isometry3<f64>,
    ) -> (u8, f64) {
        let settings = RenderSettings { depth: true, labels: true, ..settings };
        let mut renderer = Renderer::new(cam, settings).unwrap();
        let (expected, depth, labels) = reference(&mut renderer, scene, w_m_c);
        renderer.render(scene, w_m_c, 0.0).unwrap();
        // Depth and labels: the same numbers, not only close.
        assert_eq!(renderer.labels().unwrap().as_slice(), &labels[..]);
        assert_eq!(renderer.depth().unwrap().as_slice(), &depth[..]);
        // Every case shows both patches, so the nearest-patch choice is exercised.
        assert!(labels.contains(&1) && labels.contains(&2));
        let diffs: Vec<u8> = renderer
            .image()
            .as_slice()
            .iter()
            .zip(&expected)
            .map(|(&p, &e)| p.abs_diff((e + 0.5).clamp(0.0, 255.0) as u8))
            .collect();
        let mean = diffs.iter().map(|&d| f64::from(d)).sum::<f64>() / diffs.len() as f64;
        (diffs.iter().copied().max().unwrap(), mean)
    }

    /// The grazing scene of `block_sampler_matches_the_per_pixel_reference`: an infinite
    /// plane with a non-square texture up to its horizon and a clamped rectangle across it.
    fn grazing_scene() -> (Scene, Isometry3<f64>) {
        let odd = GrayImageF32::from_fn(100, 37, |u, v| ((u * 7 + v * 13) % 41) as f32 * 6.0 + 3.3);
        let odd = Arc::new(Texture::from_f32(odd).unwrap());
        let noise = Arc::new(Texture::noise(5, 64, 1.0, 60.0).unwrap());
        let mut grazing = Scene::new();
        let floor = Isometry3::new(Vector3::new(0.3, 0.0, 3.0), Vector3::new(1.35, 0.0, 0.0));
        grazing.push(Patch::infinite_plane(odd, 0.2, 0.3, floor).unwrap());
        let card = Isometry3::new(Vector3::new(-0.1, 0.05, 1.5), Vector3::new(0.3, -0.9, 0.2));
        grazing.push(Patch::rectangle(noise, 0.5, 0.4, card).unwrap());
        (grazing, Isometry3::new(Vector3::new(0.0, 0.0, 0.0), Vector3::new(0.05, 0.1, 0.4)))
    }

    /// The texture samples (bit patterns, before rounding) of every pixel that sees each
    /// patch, row by row, with the sampler built for `isa`.
    fn samples_with(renderer: &mut Renderer, scene: &Scene, isa: Isa) -> Vec<u32> {
        let (w, h) = (renderer.image.width(), renderer.image.height());
        let trilinear = renderer.settings.filter == TextureFilter::Trilinear;
        let mut span = Box::<SpanScratch>::default();
        let mut bits = Vec::new();
        for v in 0..h {
            let vf = v as f64;
            for view in renderer.views.iter_mut() {
                let m = view.m;
                view.row = [m[1] * vf + m[2], m[4] * vf + m[5], m[7] * vf + m[8]];
                let (lo, hi) = view.row_interval(w);
                let mut out = vec![0f32; hi.saturating_sub(lo)];
                let texture = scene.patches()[view.patch].texture();
                view.sample(isa, texture, trilinear, lo, &mut out, &mut span);
                bits.extend(out.iter().map(|x| x.to_bits()));
            }
        }
        bits
    }

    #[test]
    fn every_instruction_set_samples_the_same_bits() {
        let isas: Vec<Isa> =
            [Isa::Avx2Fma, Isa::Avx512].into_iter().filter(|&isa| isa <= Isa::detect()).collect();
        println!("instruction sets compared with the baseline: {isas:?}");
        let bench = benchmark_scene().unwrap();
        let bench_pose = Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.0));
        let (grazing, rolled) = grazing_scene();
        let trilinear = RenderSettings::default();
        let bilinear = RenderSettings { filter: TextureFilter::Bilinear, ..trilinear };
        let cases = [
            (trilinear, CameraIntrinsics::centred(300.0, 256, 256).unwrap(), &bench, bench_pose),
            (trilinear, CameraIntrinsics::centred(600.0, 640, 480).unwrap(), &bench, bench_pose),
            (trilinear, CameraIntrinsics::centred(250.0, 200, 150).unwrap(), &grazing, rolled),
            (bilinear, CameraIntrinsics::centred(250.0, 200, 150).unwrap(), &grazing, rolled),
        ];
        for (k, (settings, cam, scene, pose)) in cases.into_iter().enumerate() {
            let mut renderer = Renderer::new(cam, settings).unwrap();
            renderer.render(scene, &pose, 0.0).unwrap();
            let baseline = samples_with(&mut renderer, scene, Isa::Baseline);
            assert!(baseline.len() > 10_000, "case {k}: {} samples", baseline.len());
            for &isa in &isas {
                assert!(samples_with(&mut renderer, scene, isa) == baseline, "case {k}: {isa:?} differs");
            }
        }
    }

    #[test]
    fn noisy_frames_are_the_per_pixel_draws_of_the_seeded_stream() {
        use rand::SeedableRng;
        use rand_chacha::ChaCha8Rng;
        use rand_distr::{Distribution, StandardNormal};
        // No patch: every pixel is the background plus its noise, in raster order, frame
        // after frame, and again from the start after a reseed.
        let (background, sigma, seed) = (100.3, 7.5, 9);
        let settings =
            RenderSettings { background, noise_sigma: sigma, noise_seed: seed, ..Default::default() };
        let mut renderer =
            Renderer::new(CameraIntrinsics::centred(100.0, 67, 50).unwrap(), settings).unwrap();
        let scene = Scene::new();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        for frame in 0..12 {
            if frame == 8 {
                renderer.reseed(seed + 1);
                rng = ChaCha8Rng::seed_from_u64(seed + 1);
            }
            renderer.render(&scene, &Isometry3::identity(), 0.0).unwrap();
            let expected: Vec<u8> = (0..67 * 50)
                .map(|_| {
                    let n: f32 = StandardNormal.sample(&mut rng);
                    to_gray(background as f32 + sigma as f32 * n)
                })
                .collect();
            assert_eq!(renderer.image().as_slice(), &expected[..], "frame {frame}");
        }
    }

    #[test]
    fn gray_conversion_rounds_half_up_and_clamps() {
        let mut x = -3.0f32;
        while x < 260.0 {
            assert_eq!(to_gray(x), (x + 0.5).clamp(0.0, 255.0) as u8, "{x}");
            x += 0.125 + 1e-4;
        }
        for x in [-0.5, 0.5, 1.5, 2.5, 127.5, 254.5, 254.49998, 255.0, 1e30, f32::INFINITY] {
            assert_eq!(to_gray(x), (x + 0.5).clamp(0.0, 255.0) as u8, "{x}");
        }
        assert_eq!((to_gray(f32::NAN), to_gray(f32::NEG_INFINITY)), (0, 0));
    }

    #[test]
    fn block_sampler_matches_the_per_pixel_reference() {
        let settings = RenderSettings { background: 128.0, ..RenderSettings::default() };
        let bench = benchmark_scene().unwrap();
        let bench_pose = Isometry3::new(Vector3::new(0.01, 0.0, 0.0), Vector3::new(0.0, 0.02, 0.0));
        // A non-square, non-power-of-two texture on a plane seen at a grazing angle up to its
        // horizon (every level of detail, repeat far from the origin), rolled so that the
        // footprint's v-derivative matters, and a clamped rectangle across it.
        let (grazing, rolled) = grazing_scene();
        let cases = [
            (settings, CameraIntrinsics::centred(300.0, 256, 256).unwrap(), &bench, bench_pose),
            (settings, CameraIntrinsics::centred(600.0, 640, 480).unwrap(), &bench, bench_pose),
            (settings, CameraIntrinsics::centred(250.0, 200, 150).unwrap(), &grazing, rolled),
            (
                RenderSettings { filter: TextureFilter::Bilinear, ..settings },
                CameraIntrinsics::centred(250.0, 200, 150).unwrap(),
                &grazing,
                rolled,
            ),
        ];
        for (k, (settings, cam, scene, pose)) in cases.into_iter().enumerate() {
            let (max, mean) = compare(settings, cam, scene, &pose);
            println!("case {k}: max {max}, mean {mean:.4} gray levels");
            assert!(max <= 1, "case {k}: max difference {max}");
            // Off by one level at most one pixel in 20 (the level of detail's fast log2 and
            // the f32 coordinates move a few roundings across a half level).
            assert!(mean < 0.05, "case {k}: mean difference {mean}");
        }
    }
}

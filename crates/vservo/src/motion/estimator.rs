//! The robust multiresolution estimator: coarse-to-fine, incremental (Gauss-Newton on
//! increments), iteratively re-weighted least squares with Tukey's biweight.

use nalgebra::{SMatrix, SVector, SymmetricEigen};

use crate::error::{Error, Result};
use crate::image::{GrayImage, GrayImageF32};
use crate::motion::model::{MotionModel, MotionModelKind};
use crate::motion::pyramid::{Level, Pyramid, PyramidSource};
use crate::motion::{interpolation_bias, MotionFailure};

/// Default number of pyramid levels: 5, so a translation of 48 px is 3 px at the coarsest
/// level, well inside the capture range of a Gauss-Newton step (4 levels reach about 32 px).
pub const DEFAULT_LEVELS: usize = 5;

/// Most pyramid levels (the bound `MotionConfig::validate` allows).
const MAX_LEVELS: usize = 16;
/// Tukey's constant for 95% efficiency under Gaussian noise, in units of the robust scale.
const TUKEY_K: f64 = 4.685;
/// Half-width of the integer-shift search at the coarsest level, level pixels.
const SEARCH_RADIUS: isize = 4;
/// Convergence tolerance at the coarser levels, level pixels.
const COARSE_TOLERANCE: f64 = 0.05;
/// Support pixels needed per estimated parameter.
const PIXELS_PER_PARAMETER: usize = 5;
/// Lanes of the f32 accumulators (two SSE registers per accumulator on baseline x86-64, one
/// AVX2 register); 16 (one AVX-512 register) in the AVX-512 build.
const LANES: usize = 8;
/// Accumulators: 3 gradient pairs × 5 powers of x, 2 gradient-one pairs × 3, one-one,
/// 2 gradient-residual pairs × 3, one-residual (the gradient-one pairs and the one-residual
/// only with `ζ`).
const ACCUMULATORS: usize = 29;
/// Moment channels: gx gx, gx gy, gy gy, gx 1, gy 1, 1 1, gx e, gy e, 1 e.
const CHANNELS: usize = 9;
/// Added before truncating a displacement to an integer, so truncation is a floor (for
/// displacements above -4096 px).
const FLOOR_OFFSET: f32 = 4096.0;
/// Target size of the residual sample whose median gives the robust scale.
const SCALE_SAMPLE: usize = 4096;

/// Options of the estimator.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionConfig {
    /// The model to estimate.
    pub model: MotionModelKind,
    /// Estimate a global intensity offset `ζ` too (from the first stage on).
    pub illumination: bool,
    /// Pyramid levels (fewer are used when the images or the support are small).
    pub levels: usize,
    /// The model's origin in pixels; `None`: the support's centre of gravity.
    pub origin: Option<[f64; 2]>,
    /// Floor of Tukey's cut-off `c`, in gray levels (`c = max(floor, 4.685 · 1.4826 · MAD)`).
    pub scale_floor: f64,
    /// Ceiling of Tukey's cut-off, in gray levels (`∞`: none). A caller that knows the noise
    /// (a tracker that has seen the last frames) caps the scale so that a large share of
    /// outliers (an occluder over 40 % of the support) cannot inflate it and be accepted.
    pub scale_ceiling: f64,
    /// Gauss-Newton increments per level and stage, at most.
    pub max_passes: usize,
    /// Convergence at level 0: the increment moves no corner of the support's bounding box
    /// by more than this, in pixels (0.05 level pixels at the coarser levels). The
    /// increment is applied even so: the error left is far smaller than the last increment.
    pub tolerance: f64,
    /// Smallest mean squared gradient along the weakest direction, (gray levels / px)², over
    /// the weighted support at level 0; below it the estimate fails as texture-less.
    pub min_texture: f64,
    /// Remove from the estimate the bias that bilinear interpolation of image 2 puts into
    /// it (up to ±0.01 px a frame, towards half pixels; see `motion/interpolation_bias.rs`).
    pub interpolation_bias_correction: bool,
}

impl Default for MotionConfig {
    fn default() -> Self {
        Self {
            model: MotionModelKind::Affine,
            illumination: false,
            levels: DEFAULT_LEVELS,
            origin: None,
            scale_floor: 5.0,
            scale_ceiling: f64::INFINITY,
            max_passes: 10,
            tolerance: 0.02,
            min_texture: 0.5,
            interpolation_bias_correction: true,
        }
    }
}

impl MotionConfig {
    /// The default options for `model`.
    pub fn new(model: MotionModelKind) -> Self {
        Self { model, ..Self::default() }
    }

    fn validate(&self) -> Result<()> {
        let bad = |name, value: f64, allowed| Err(Error::InvalidParameter { name, value, allowed });
        if self.levels == 0 || self.levels > MAX_LEVELS {
            return bad("levels", self.levels as f64, "1 to 16");
        }
        if self.max_passes == 0 {
            return bad("max_passes", 0.0, "at least 1");
        }
        if !(self.scale_floor.is_finite() && self.scale_floor > 0.0) {
            return bad("scale_floor", self.scale_floor, "a finite number > 0");
        }
        if self.scale_ceiling.is_nan() || self.scale_ceiling < self.scale_floor {
            return bad("scale_ceiling", self.scale_ceiling, "at least the scale floor (or infinite)");
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return bad("tolerance", self.tolerance, "a finite number > 0");
        }
        if !(self.min_texture.is_finite() && self.min_texture >= 0.0) {
            return bad("min_texture", self.min_texture, "a finite number >= 0");
        }
        if let Some(o) = self.origin {
            for v in o {
                crate::error::finite("origin", v)?;
            }
        }
        Ok(())
    }
}

/// The result of an estimate (the weight map stays in the estimator:
/// [`MotionEstimator::weights`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionEstimate {
    model: MotionModel,
    illumination: f64,
    support_share: f64,
    conditioning: f64,
    gradient_energy: f64,
    scale: f64,
    converged: bool,
    passes: usize,
    levels: usize,
    /// Gauss-Newton increments per level (index 0 = full resolution), all stages.
    level_passes: [u16; MAX_LEVELS],
}

impl MotionEstimate {
    /// The motion at level 0 (full resolution), about its origin.
    pub fn model(&self) -> &MotionModel {
        &self.model
    }
    /// The intensity offset `ζ` (gray levels) with `I2(p + w(p)) + ζ ≈ I1(p)`; 0 when not
    /// estimated.
    pub fn illumination(&self) -> f64 {
        self.illumination
    }
    /// Share of the support's pixels whose final weight is over 0.2.
    pub fn support_share(&self) -> f64 {
        self.support_share
    }
    /// Reciprocal condition number (0 singular … 1 ideal) of the final normal matrix,
    /// Jacobi-scaled, in coordinates normalised by the support's half-size.
    pub fn conditioning(&self) -> f64 {
        self.conditioning
    }
    /// Mean squared gradient along the weakest direction over the weighted support,
    /// (gray levels / px)²: the texture the translation rests on.
    pub fn gradient_energy(&self) -> f64 {
        self.gradient_energy
    }
    /// Final Tukey cut-off, gray levels.
    pub fn scale(&self) -> f64 {
        self.scale
    }
    /// Whether the last level met the tolerance within `max_passes` increments.
    pub fn converged(&self) -> bool {
        self.converged
    }
    /// Gauss-Newton increments done, all levels together.
    pub fn passes(&self) -> usize {
        self.passes
    }
    /// Pyramid levels used.
    pub fn levels(&self) -> usize {
        self.levels
    }
    /// Gauss-Newton increments done at pyramid level `level` (0 = full resolution; both
    /// stages at the coarsest level; 0 for a level not used). Deterministic for given
    /// images and options, unlike the time: what a guard against slow convergence counts.
    pub fn passes_at_level(&self, level: usize) -> usize {
        self.level_passes.get(level).map_or(0, |&p| usize::from(p))
    }
}

/// Per-row scratch of the fused pass (L1-resident).
#[derive(Debug, Clone, Default)]
struct RowScratch {
    residual: Vec<f32>,
    gx: Vec<f32>,
    gy: Vec<f32>,
    valid: Vec<f32>,
    weight: Vec<f32>,
    x: Vec<f32>,
    /// `u - xc` in level pixels (not normalised), for the displaced positions.
    xs: Vec<f32>,
    fx: Vec<f32>,
    fy: Vec<f32>,
    index: Vec<u32>,
    ones: Vec<u8>,
}

/// Sums of one pass: `moments[channel][x power][y power]` of the weighted products.
#[derive(Debug, Clone, Copy)]
struct PassSums {
    moments: [[[f64; 5]; 5]; CHANNELS],
    valid: f64,
    high: f64,
}

/// Support of one level: mask (empty = every pixel), pixel count, and the box of its
/// pixels `[umin, vmin, umax, vmax]` (`None`: no pixel), outside which a pass does no work.
#[derive(Debug, Clone, Default)]
struct LevelSupport {
    mask: Vec<u8>,
    count: usize,
    span: Option<[usize; 4]>,
}

/// Count, box and coordinate sums `(Σu, Σv)` (in row-major order) of the set pixels of a
/// `w`-wide mask. Each row is scanned only from its first to its last set pixel.
fn mask_extent(mask: &[u8], w: usize) -> (usize, Option<[usize; 4]>, f64, f64) {
    let (mut count, mut span, mut sum_u, mut sum_v) = (0, None::<[usize; 4]>, 0.0, 0.0);
    for (v, row) in mask.chunks_exact(w.max(1)).enumerate() {
        // An empty row (most of them) is skipped after one vectorised pass.
        if row.iter().fold(0, |a, &m| a | m) == 0 {
            continue;
        }
        let Some(first) = row.iter().position(|&m| m != 0) else { continue };
        let last = row.iter().rposition(|&m| m != 0).unwrap_or(first);
        // Integer sums (vectorised), the same numbers as adding u and v as f64 a pixel:
        // every partial sum is an integer below 2^53, exact either way.
        let (mut row_count, mut row_sum) = (0usize, 0usize);
        for (u, &m) in row.iter().enumerate().take(last + 1).skip(first) {
            let set = usize::from(m != 0);
            row_count += set;
            row_sum += set * u;
        }
        sum_u += row_sum as f64;
        sum_v += (v * row_count) as f64;
        count += row_count;
        span = Some(match span {
            None => [first, v, last, v],
            Some([a, b, c, _]) => [a.min(first), b, c.max(last), v],
        });
    }
    (count, span, sum_u, sum_v)
}

/// The estimator: options plus every buffer it needs (pyramids, masks, scratch, weight
/// map), so repeated estimates allocate nothing once the sizes are known.
///
/// For a sequence, [`estimate_next`](Self::estimate_next) reuses the previous image 2's
/// pyramid as the new image 1's.
///
/// The fused pass and the pyramids run in the widest instruction set the processor has
/// (AVX-512, AVX2 with FMA, or the compile target's baseline), chosen at run time; the
/// results agree to rounding. The environment variable `VSERVO_SIMD=baseline` (or `avx2`)
/// caps it, e.g. for valgrind, which does not decode every AVX2 instruction.
#[derive(Debug, Clone)]
pub struct MotionEstimator {
    config: MotionConfig,
    pyramid1: Pyramid,
    pyramid2: Pyramid,
    has_previous: bool,
    supports: Vec<LevelSupport>,
    row: RowScratch,
    sample: Vec<f32>,
    search: Vec<(i32, i32, f32)>,
    weights: GrayImageF32,
    /// The box `[umin, vmin, umax, vmax]` of `weights` that may hold non-zero weights (the
    /// last level-0 support's); zero everywhere else.
    weights_span: Option<[usize; 4]>,
    isa: Isa,
    /// Row buffers of the interpolation-bias correction.
    bias: interpolation_bias::BiasScratch,
}

/// What one level-0 coordinate system needs: origin and normalisation at a level.
#[derive(Debug, Clone, Copy)]
struct Frame {
    origin: [f64; 2],
    /// Half-size of the support's bounding box (coordinates are divided by it).
    half_size: f64,
    /// Bounding box corners relative to the origin, `[xmin, xmax, ymin, ymax]`.
    bbox: [f64; 4],
}

impl Frame {
    fn at_level(&self, level: usize) -> Frame {
        let s = 0.5f64.powi(level as i32);
        Frame {
            origin: [self.origin[0] * s, self.origin[1] * s],
            half_size: (self.half_size * s).max(1.0),
            bbox: self.bbox.map(|b| b * s),
        }
    }
}

impl MotionEstimator {
    /// An estimator with `config` (checked).
    pub fn new(config: MotionConfig) -> Result<Self> {
        config.validate()?;
        Ok(Self {
            config,
            pyramid1: Pyramid::new(),
            pyramid2: Pyramid::new(),
            has_previous: false,
            supports: Vec::new(),
            row: RowScratch::default(),
            sample: Vec::with_capacity(2 * SCALE_SAMPLE),
            search: Vec::new(),
            weights: GrayImageF32::new(0, 0),
            weights_span: None,
            isa: Isa::detect(),
            bias: interpolation_bias::BiasScratch::default(),
        })
    }

    /// The options.
    pub fn config(&self) -> &MotionConfig {
        &self.config
    }

    /// Sets the ceiling of Tukey's cut-off for the next estimates (see
    /// [`MotionConfig::scale_ceiling`]); refuses NaN or a ceiling under the floor.
    pub fn set_scale_ceiling(&mut self, ceiling: f64) -> Result<()> {
        if ceiling.is_nan() || ceiling < self.config.scale_floor {
            return Err(Error::InvalidParameter {
                name: "scale_ceiling",
                value: ceiling,
                allowed: "at least the scale floor (or infinite)",
            });
        }
        self.config.scale_ceiling = ceiling;
        Ok(())
    }

    /// The final weights of the last successful estimate, one per pixel of image 1, in
    /// `[0, 1]`: low where the pixel does not follow the estimated motion, 0 outside the
    /// support or where the displaced point leaves image 2.
    pub fn weights(&self) -> &GrayImageF32 {
        &self.weights
    }

    /// Estimates the motion from `image1` to `image2` over `support` (pixels where the
    /// mask is non-zero; `None`: the whole image), starting from `warm_start` (any origin
    /// or kind; `None`: zero motion). Both pyramids are built.
    ///
    /// Errors: images of different sizes or smaller than 8x8, a mask of the wrong size,
    /// and the typed failures of [`MotionFailure`] (in [`Error::Motion`]).
    pub fn estimate<S: PyramidSource>(
        &mut self,
        image1: &S,
        image2: &S,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        let (w, h) = image1.dimensions();
        let (w2, h2) = image2.dimensions();
        if (w, h) != (w2, h2) {
            return Err(Error::SizeMismatch {
                what: "second image",
                expected: format!("{w}x{h}"),
                got: format!("{w2}x{h2}"),
            });
        }
        self.has_previous = false;
        self.pyramid1.build(image1, self.config.levels)?;
        self.pyramid2.build(image2, self.config.levels)?;
        self.has_previous = true;
        self.run(support, warm_start)
    }

    /// Estimates the motion from the previous call's image 2 to `image2`, reusing its
    /// pyramid (one pyramid built instead of two). Fails if there was no previous image
    /// or the size changed.
    pub fn estimate_next<S: PyramidSource>(
        &mut self,
        image2: &S,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        if !self.has_previous {
            return Err(Error::Estimation("estimate_next needs a previous image".into()));
        }
        let previous = self.pyramid2.level_dimensions(0);
        if previous != Some(image2.dimensions()) {
            let (w, h) = previous.unwrap_or((0, 0));
            let (w2, h2) = image2.dimensions();
            return Err(Error::SizeMismatch {
                what: "next image",
                expected: format!("{w}x{h}"),
                got: format!("{w2}x{h2}"),
            });
        }
        std::mem::swap(&mut self.pyramid1, &mut self.pyramid2);
        self.has_previous = false;
        self.pyramid2.build(image2, self.config.levels)?;
        self.has_previous = true;
        self.run(support, warm_start)
    }

    /// Builds the support of every level; returns the level-0 frame.
    fn prepare_support(&mut self, support: Option<&GrayImage>, levels: usize) -> Result<Frame> {
        let (w, h) = self.pyramid1.level_dimensions(0).unwrap_or((0, 0));
        if self.supports.len() < levels {
            self.supports.resize_with(levels, LevelSupport::default);
        }
        let (sum_u, sum_v, count, umin, umax, vmin, vmax);
        match support {
            None => {
                for (l, s) in self.supports.iter_mut().enumerate().take(levels) {
                    let (lw, lh) = self.pyramid1.level_dimensions(l).unwrap_or((0, 0));
                    s.mask.clear();
                    s.count = lw * lh;
                    s.span = (lw * lh > 0).then(|| [0, 0, lw - 1, lh - 1]);
                }
                count = w * h;
                sum_u = (w as f64 - 1.0) / 2.0 * count as f64;
                sum_v = (h as f64 - 1.0) / 2.0 * count as f64;
                (umin, umax, vmin, vmax) = (0, w - 1, 0, h - 1);
            }
            Some(mask) => {
                mask.check_size("support mask", w, h)?;
                let s0 = &mut self.supports[0];
                s0.mask.clear();
                s0.mask.extend(mask.as_slice().iter().map(|&m| u8::from(m != 0)));
                let span;
                (count, span, sum_u, sum_v) = mask_extent(&s0.mask, w);
                [umin, vmin, umax, vmax] = span.unwrap_or([0; 4]);
                s0.count = count;
                s0.span = span;
                for l in 1..levels {
                    let (pw, _) = self.pyramid1.level_dimensions(l - 1).unwrap_or((0, 0));
                    let (lw, lh) = self.pyramid1.level_dimensions(l).unwrap_or((0, 0));
                    let (lower, upper) = self.supports.split_at_mut(l);
                    let (finer, s) = (&lower[l - 1], &mut upper[0]);
                    // Every other pixel of every other row of the finer level.
                    s.mask.clear();
                    for b in 0..lh {
                        let src = &finer.mask[2 * b * pw..];
                        s.mask.extend((0..lw).map(|a| src[2 * a]));
                    }
                    (s.count, s.span, _, _) = mask_extent(&s.mask, lw);
                }
            }
        }
        let needed = self.needed(self.config.model);
        if count < needed {
            return Err(Error::Motion(MotionFailure::TooLittleSupport { pixels: count, needed }));
        }
        let origin = self.config.origin.unwrap_or([sum_u / count as f64, sum_v / count as f64]);
        let bbox = [
            umin as f64 - origin[0],
            umax as f64 - origin[0],
            vmin as f64 - origin[1],
            vmax as f64 - origin[1],
        ];
        let half_size = (0.5 * (umax - umin).max(vmax - vmin) as f64).max(1.0);
        Ok(Frame { origin, half_size, bbox })
    }

    fn needed(&self, kind: MotionModelKind) -> usize {
        PIXELS_PER_PARAMETER * (kind.parameter_count() + usize::from(self.config.illumination))
    }

    fn run(
        &mut self,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        let result = self.run_levels(support, warm_start);
        if result.is_err() {
            self.weights.as_mut_slice().fill(0.0);
            self.weights_span = None;
        }
        result
    }

    fn run_levels(
        &mut self,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        if let Some(m) = warm_start {
            if !m.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "warm start",
                    value: f64::NAN,
                    allowed: "finite parameters",
                });
            }
        }
        let levels = self.pyramid1.level_count().min(self.pyramid2.level_count());
        let frame0 = self.prepare_support(support, levels)?;
        let kind = self.config.model;
        let needed = self.needed(kind);
        // Coarsest level with enough support for the model.
        let coarsest = (0..levels).rev().find(|&l| self.supports[l].count >= needed).unwrap_or(0);
        let (w0, h0) = self.pyramid1.level_dimensions(0).unwrap_or((0, 0));
        // Every level-0 pass writes every row of the weight map, so it is not cleared here
        // (that would be one more write of the image); a failed estimate clears it.
        if self.weights.dimensions() != (w0, h0) {
            self.weights = GrayImageF32::new(w0, h0);
            self.weights_span = None;
        }
        // The level-0 passes write the weights in the support's box only: the last
        // support's box is cleared first where it differs.
        let span0 = self.supports[0].span;
        if self.weights_span != span0 {
            if let Some([u0, v0, u1, v1]) = self.weights_span {
                for row in self.weights.as_mut_slice().chunks_exact_mut(w0).take(v1 + 1).skip(v0) {
                    row[u0..=u1].fill(0.0);
                }
            }
            self.weights_span = span0;
        }

        // θ at the current level, about the level's origin.
        let start = warm_start
            .map(|m| m.with_origin(frame0.origin).with_kind(kind))
            .unwrap_or_else(|| MotionModel::zero(kind, frame0.origin));
        let mut theta = start.at_level(coarsest as i32).params();
        let mut zeta = 0.0;
        if self.config.illumination {
            zeta = self.mean_difference(coarsest);
        }
        // Widen the capture range: the best integer shift within ±SEARCH_RADIUS pixels of
        // the start at the coarsest level (±64 px at level 0 with 5 levels).
        if coarsest > 0 {
            let (tu, tv) = self.coarse_search(coarsest, &frame0.at_level(coarsest), &theta, zeta);
            theta[0] += tu;
            theta[1] += tv;
        }
        // Plain least squares until a first residual sample exists (within the ceiling).
        let mut cutoff = 1.0e6f64.min(self.config.scale_ceiling);
        let mut passes = 0;
        let mut level_passes = [0u16; MAX_LEVELS];
        let mut converged = false;
        let mut last = None;
        let mut high_count = 0.0;

        for level in (0..=coarsest).rev() {
            let frame = frame0.at_level(level);
            let allowed = match level {
                0 | 1 => MotionModelKind::Quadratic,
                2 => MotionModelKind::Affine,
                _ => MotionModelKind::Constant,
            };
            let active = lesser(kind, allowed);
            let stages: &[MotionModelKind] = if level == coarsest && active != MotionModelKind::Constant {
                &[MotionModelKind::Constant, active][..]
            } else {
                std::slice::from_ref(&active)
            };
            let stages: Vec<MotionModelKind> = stages.to_vec();
            // At level 1 the estimate is taken to the full resolution's tolerance (half of it
            // in level-1 pixels), so that the first full-resolution increment is usually below
            // the tolerance and one full-resolution pass ends the estimate: a level-1 pass
            // costs a quarter of a level-0 one (issue 22: 2 to 3 level-0 passes on photos).
            let tolerance = match level {
                0 => self.config.tolerance,
                1 => COARSE_TOLERANCE.min(0.5 * self.config.tolerance),
                _ => COARSE_TOLERANCE,
            };
            for (si, &stage) in stages.iter().enumerate() {
                let final_stage = level == 0 && si + 1 == stages.len();
                converged = false;
                for _ in 0..self.config.max_passes {
                    let sums = self.pass(level, stage, &frame, &theta, zeta, cutoff, level == 0);
                    passes += 1;
                    level_passes[level] = level_passes[level].saturating_add(1);
                    let needed_now = self.needed(stage);
                    if (sums.valid as usize) < needed_now {
                        return Err(Error::Motion(MotionFailure::Divergence {
                            level,
                            detail: format!("only {} support pixels left inside image 2", sums.valid),
                        }));
                    }
                    high_count = sums.high;
                    // The next pass's cut-off from this pass's residuals (MAD by selection).
                    if let Some(mad) = median_abs(&mut self.sample) {
                        cutoff = (TUKEY_K * 1.4826 * mad)
                            .max(self.config.scale_floor)
                            .min(self.config.scale_ceiling);
                    }
                    let (h, g) = normal_equations(&sums, stage, self.config.illumination);
                    let weight_sum = sums.moments[5][0][0];
                    let energy = translation_energy(&h, weight_sum);
                    if energy <= 1e-6 || (final_stage && energy < self.config.min_texture) {
                        return Err(Error::Motion(MotionFailure::TooLittleTexture {
                            gradient_energy: energy,
                            threshold: if final_stage { self.config.min_texture } else { 1e-6 },
                        }));
                    }
                    let delta = solve(&h, &g).ok_or(Error::Motion(MotionFailure::TooLittleTexture {
                        gradient_energy: energy,
                        threshold: 1e-6,
                    }))?;
                    last = Some((h, energy));
                    let s = frame.half_size;
                    let scale = [1.0, 1.0, s, s, s, s, s * s, s * s];
                    for k in 0..8 {
                        theta[k] += delta[k] / scale[k];
                    }
                    if self.config.illumination {
                        zeta += delta[8];
                    }
                    let change = corner_displacement(&delta, &frame);
                    let (lw, lh) = self.pyramid1.level_dimensions(level).unwrap_or((1, 1));
                    let limit = 0.75 * lw.max(lh) as f64;
                    let reach = corner_displacement_params(&theta, &frame);
                    if !(theta.iter().all(|t| t.is_finite()) && zeta.is_finite()) || reach > limit {
                        return Err(Error::Motion(MotionFailure::Divergence {
                            level,
                            detail: format!("displacement of {reach:.1} px at a corner of the support"),
                        }));
                    }
                    if change < tolerance {
                        converged = true;
                        break;
                    }
                }
            }
            if level > 0 {
                let m = MotionModel::new(kind, frame.origin, theta).at_level(-1);
                theta = m.params();
                cutoff = (1.25 * cutoff).min(1.0e6).min(self.config.scale_ceiling);
            }
        }
        let (h, energy) = last.ok_or_else(|| Error::Estimation("no pass was run".into()))?;
        if self.config.interpolation_bias_correction {
            // The bias the interpolation put in, -H⁻¹ Σ w J ε with the last pass's H (see
            // `interpolation_bias`), taken out.
            if let Some(span) = self.supports[0].span {
                let estimate = MotionModel::new(kind, frame0.origin, theta);
                let level1 = self.pyramid1.level(0);
                let weights = self.weights.as_slice();
                let illumination = self.config.illumination;
                let moments = interpolation_bias::interpolation_error_moments(
                    level1,
                    weights,
                    span,
                    &estimate,
                    illumination,
                    self.isa,
                    &mut self.bias,
                );
                if let Some(bias) = solve(&h, &moments) {
                    let s = frame0.half_size;
                    let scale = [1.0, 1.0, s, s, s, s, s * s, s * s];
                    for k in 0..kind.parameter_count() {
                        theta[k] -= bias[k] / scale[k];
                    }
                }
            }
        }
        Ok(MotionEstimate {
            model: MotionModel::new(kind, frame0.origin, theta),
            illumination: zeta,
            support_share: high_count / self.supports[0].count.max(1) as f64,
            conditioning: reciprocal_condition(&h),
            gradient_energy: energy,
            scale: cutoff,
            converged,
            passes,
            levels: coarsest + 1,
            level_passes,
        })
    }

    /// The integer shift `(tu, tv)` in `[-R, R]²` added to the start's translation that
    /// minimises the mean truncated absolute difference `min(|I2(p + w(p) + t) + ζ - I1(p)|,
    /// 32)` over the support at `level` (nearest-pixel samples; shifts that keep less than
    /// half the support inside image 2 are skipped). Cheap: the coarsest level is tiny.
    fn coarse_search(&mut self, level: usize, frame: &Frame, theta: &[f64; 8], zeta: f64) -> (f64, f64) {
        let a = self.pyramid1.level(level);
        let b = self.pyramid2.level(level);
        let (w, h) = (a.width as i32, a.height as i32);
        let mask = &self.supports[level].mask;
        let model = MotionModel::new(MotionModelKind::Quadratic, frame.origin, *theta);
        // Nearest displaced pixel of every support pixel, once; then each shift is a scan.
        self.search.clear();
        for v in 0..h {
            for u in 0..w {
                let i = (v * w + u) as usize;
                if mask.is_empty() || mask[i] != 0 {
                    let (dx, dy) = model.displacement(f64::from(u), f64::from(v));
                    let (qu, qv) = ((f64::from(u) + dx + 0.5).floor(), (f64::from(v) + dy + 0.5).floor());
                    let (qu, qv) = (qu.clamp(-1e6, 1e6) as i32, qv.clamp(-1e6, 1e6) as i32);
                    self.search.push((qu, qv, a.image[i] - zeta as f32));
                }
            }
        }
        let total = self.search.len();
        let r = SEARCH_RADIUS as i32;
        let mut best = (f32::INFINITY, 0, 0);
        for tv in -r..=r {
            for tu in -r..=r {
                let (mut sum, mut n) = (0.0f32, 0usize);
                for &(qu, qv, i1) in &self.search {
                    let (qu, qv) = (qu + tu, qv + tv);
                    if qu >= 0 && qv >= 0 && qu < w && qv < h {
                        sum += (b.image[(qv * w + qu) as usize] - i1).abs().min(32.0);
                        n += 1;
                    }
                }
                if 2 * n >= total && n > 0 {
                    // Prefer smaller shifts on ties (flat or periodic texture).
                    let cost = sum / n as f32 + 1e-3 * (tu.abs() + tv.abs()) as f32;
                    if cost < best.0 {
                        best = (cost, tu, tv);
                    }
                }
            }
        }
        (f64::from(best.1), f64::from(best.2))
    }

    /// Mean of `I1 - I2` over the support at `level`: the starting `ζ`.
    fn mean_difference(&self, level: usize) -> f64 {
        let a = self.pyramid1.level(level);
        let b = self.pyramid2.level(level);
        let mask = &self.supports[level].mask;
        let (mut sum, mut n) = (0.0f64, 0usize);
        for (i, (&p, &q)) in a.image.iter().zip(&b.image).enumerate() {
            if mask.is_empty() || mask[i] != 0 {
                sum += f64::from(p - q);
                n += 1;
            }
        }
        if n > 0 {
            sum / n as f64
        } else {
            0.0
        }
    }

    /// One fused pass at `level`: warp image 2 by `theta`, residual, Tukey weight and
    /// accumulation of the normal equations' moments, row by row.
    #[allow(clippy::too_many_arguments)]
    fn pass(
        &mut self,
        level: usize,
        stage: MotionModelKind,
        frame: &Frame,
        theta: &[f64; 8],
        zeta: f64,
        cutoff: f64,
        record: bool,
    ) -> PassSums {
        let l1 = self.pyramid1.level(level);
        let l2 = self.pyramid2.level(level);
        let support = &self.supports[level];
        let weights = if record { Some(self.weights.as_mut_slice()) } else { None };
        // Outside the support's box no pixel counts: no row, no column is computed there.
        let [u0, v0, u1, v1] = support.span.unwrap_or([0, 0, 0, 0]);
        let (rows, columns) = if support.span.is_some() { (v0..v1 + 1, u0..u1 + 1) } else { (0..0, 0..0) };
        let input = PassInput {
            image1: l1,
            image2: l2,
            mask: &support.mask,
            rows,
            columns,
            theta: theta.map(|t| t as f32),
            origin: [frame.origin[0] as f32, frame.origin[1] as f32],
            inv_half_size: (1.0 / frame.half_size) as f32,
            zeta: zeta as f32,
            inv_cutoff2: (1.0 / (cutoff * cutoff)) as f32,
            illumination: self.config.illumination,
        };
        self.sample.clear();
        let (row, sample) = (&mut self.row, &mut self.sample);
        match stage {
            // The constant stage runs the affine kernel: its moments are a superset, summed in
            // the same order, and the compiler vectorises that kernel well, not the P = 0 one
            // (measured 1.45x slower at 640x480).
            MotionModelKind::Constant | MotionModelKind::Affine => {
                dispatch_pass::<2>(self.isa, &input, row, sample, weights)
            }
            MotionModelKind::Quadratic => dispatch_pass::<4>(self.isa, &input, row, sample, weights),
        }
    }
}

/// The simpler of two models.
fn lesser(a: MotionModelKind, b: MotionModelKind) -> MotionModelKind {
    if a.parameter_count() <= b.parameter_count() {
        a
    } else {
        b
    }
}

/// The instruction set the fused pass and the pyramids are compiled for: the same Rust code,
/// built again with AVX2 and FMA enabled (8 lanes in one register, 16 registers, fused
/// multiply-adds) and with AVX-512 (16 lanes, 32 registers), the widest the processor has
/// chosen at run time; baseline x86-64 (SSE2) otherwise. Ordered from narrowest to widest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub(crate) enum Isa {
    /// Whatever the compile target guarantees (SSE2 on x86-64).
    Baseline,
    /// AVX2 + FMA (x86-64 only, detected at run time).
    Avx2Fma,
    /// AVX-512 (F, VL, BW, DQ) with AVX2 and FMA (x86-64 only, detected at run time).
    Avx512,
}

impl Isa {
    /// The widest instruction set this processor has, capped by the environment variable
    /// `VSERVO_SIMD` (`baseline` or `avx2`) when it is set: for tools that cannot run every
    /// instruction (valgrind 3.19 stops at some AVX2 ones) and for comparisons. Read once.
    pub(crate) fn detect() -> Isa {
        static CHOSEN: std::sync::OnceLock<Isa> = std::sync::OnceLock::new();
        *CHOSEN.get_or_init(|| {
            let cap = match std::env::var("VSERVO_SIMD").as_deref() {
                Ok("baseline") => Isa::Baseline,
                Ok("avx2") => Isa::Avx2Fma,
                _ => Isa::Avx512,
            };
            Isa::processor().min(cap)
        })
    }

    /// The widest instruction set this processor has.
    fn processor() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            let avx2 = std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma");
            let avx512 = std::is_x86_feature_detected!("avx512f")
                && std::is_x86_feature_detected!("avx512vl")
                && std::is_x86_feature_detected!("avx512bw")
                && std::is_x86_feature_detected!("avx512dq");
            if avx2 && avx512 {
                return Isa::Avx512;
            }
            if avx2 {
                return Isa::Avx2Fma;
            }
        }
        Isa::Baseline
    }
}

/// The fused pass for the instruction set `isa` (which must have been detected).
fn dispatch_pass<const P: usize>(
    isa: Isa,
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    match (isa, input.illumination) {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` is only ever produced by `Isa::detect` on a processor that
        // has both features.
        (Isa::Avx2Fma, true) => unsafe { fused_pass_avx2::<P, true>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        (Isa::Avx2Fma, false) => unsafe { fused_pass_avx2::<P, false>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only ever produced by `Isa::detect` on a processor that
        // has the features `fused_pass_avx512` enables.
        (Isa::Avx512, true) => unsafe { fused_pass_avx512::<P, true>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        (Isa::Avx512, false) => unsafe { fused_pass_avx512::<P, false>(input, row, sample, weights) },
        (_, true) => fused_pass::<P, false, true, LANES>(input, row, sample, weights),
        (_, false) => fused_pass::<P, false, false, LANES>(input, row, sample, weights),
    }
}

/// [`fused_pass`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fused_pass_avx2<const P: usize, const ILLUMINATION: bool>(
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    fused_pass::<P, true, ILLUMINATION, LANES>(input, row, sample, weights)
}

/// [`fused_pass`] compiled with AVX-512 (16 lanes, 32 registers: the accumulators fit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn fused_pass_avx512<const P: usize, const ILLUMINATION: bool>(
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    fused_pass::<P, true, ILLUMINATION, { 2 * LANES }>(input, row, sample, weights)
}

struct PassInput<'a> {
    image1: &'a Level,
    image2: &'a Level,
    mask: &'a [u8],
    /// The rows and columns holding every pixel of the support (the support's box): the
    /// pass computes only those, its sums unchanged (other pixels count with weight 0).
    rows: std::ops::Range<usize>,
    columns: std::ops::Range<usize>,
    theta: [f32; 8],
    origin: [f32; 2],
    inv_half_size: f32,
    zeta: f32,
    inv_cutoff2: f32,
    /// Whether `ζ` is estimated (its moments are accumulated).
    illumination: bool,
}

/// The fused pass for a model whose normal equations need powers of `x` up to `P` (2
/// constant and affine, 4 quadratic; 0 would do for constant). Per row: the displaced
/// positions (vectorised: integer corner, fractions, validity); the gather, bilinear samples
/// of `I2` at `p + w_θ(p)` giving the residual `e = I2(p + w_θ(p)) + ζ - I1(p)` into
/// L1-resident row buffers (AVX2 gathers, or plain loads for runs of neighbouring samples,
/// when `AVX2`); the gradient, computed on the fly from `I1`'s rows (vectorised; `∇I1(p)`
/// stands for `∇I2(p + w_θ(p))`, equal at the solution by brightness constancy, so the fixed
/// point is the same and no gradient image is stored or gathered); then a branch-free loop
/// the compiler vectorises: Tukey weight `w = (1 - (e/c)²)²` for `|e| < c`, and the weighted
/// products `w g_i g_j x^a` accumulated in `L` `f32` lanes (fused multiply-adds when
/// `AVX2`; the `ζ` moments only when `ILLUMINATION`); each row's sums go to `f64` moments
/// with the row's powers of `y`, so no precision is lost over the image.
#[allow(clippy::needless_range_loop)]
#[inline(always)]
fn fused_pass<const P: usize, const AVX2: bool, const ILLUMINATION: bool, const L: usize>(
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    mut weights: Option<&mut [f32]>,
) -> PassSums {
    let (w, h) = (input.image1.width, input.image1.height);
    let img1 = &input.image1.image;
    let img2 = &input.image2.image;
    for buf in [&mut row.residual, &mut row.gx, &mut row.gy, &mut row.valid, &mut row.weight, &mut row.x] {
        buf.resize(w, 0.0);
    }
    row.ones.resize(w, 1);
    row.fx.resize(w, 0.0);
    row.xs.resize(w, 0.0);
    row.fy.resize(w, 0.0);
    row.index.resize(w, 0);
    let [ox, oy] = input.origin;
    for (i, x) in row.x.iter_mut().enumerate() {
        *x = (i as f32 - ox) * input.inv_half_size;
    }
    for (i, x) in row.xs.iter_mut().enumerate() {
        *x = i as f32 - ox;
    }
    let [c1, c2, a1, a2, a3, a4, q1, q2] = input.theta;
    let stride = ((w * h) as f64 / SCALE_SAMPLE as f64).sqrt().floor().max(1.0) as usize;
    let mut sums = PassSums { moments: [[[0.0; 5]; 5]; CHANNELS], valid: 0.0, high: 0.0 };
    let half = P / 2;
    // The chunks of L pixels holding the support's columns (on the grid of the whole row, so
    // every pixel falls in the same lane as in a pass over the whole row: the same sums), and
    // the pixels they cover.
    let (u_lo, u_hi) = (input.columns.start, input.columns.end.min(w));
    let chunks = w / L;
    let (chunk_lo, chunk_hi) = (u_lo / L, u_hi.div_ceil(L));
    let (k0, k1) = (chunk_lo * L, (chunk_hi * L).min(w));
    for v in input.rows.start..input.rows.end.min(h) {
        let y = v as f32 - oy;
        // dx = ax + x (bx + q1 x), dy = cy + x dyx along the row.
        let ax = c1 + a2 * y;
        let bx = a1 + q2 * y;
        let cy = c2 + a4 * y + q2 * y * y;
        let dyx = a3 + q1 * y;
        let mask_row = if input.mask.is_empty() { &row.ones[..] } else { &input.mask[v * w..(v + 1) * w] };
        let img1_row = &img1[v * w..(v + 1) * w];
        // (a) Displaced positions, vectorised: integer corner, fractions, validity.
        let (wi, hi, vi) = (w as i32, h as i32, v as i32);
        let positions = row.index[k0..k1]
            .iter_mut()
            .zip(&mut row.fx[k0..k1])
            .zip(&mut row.fy[k0..k1])
            .zip(&mut row.valid[k0..k1]);
        let columns = row.xs[k0..k1].iter().zip(&mask_row[k0..k1]);
        let mut valid_count = 0u32;
        for (i, ((((index, fxo), fyo), valid), (&x, &mk))) in (k0..).zip(positions.zip(columns)) {
            let dx = ax + x * (bx + q1 * x);
            let dy = cy + x * dyx;
            let tu = floor_to_int(dx);
            let tv = floor_to_int(dy);
            let iu = i as i32 + tu;
            let iv = vi + tv;
            let ok = (mk != 0) & (iu >= 0) & (iv >= 0) & (iu + 1 < wi) & (iv + 1 < hi);
            *fxo = dx - tu as f32;
            *fyo = dy - tv as f32;
            *index = if ok { (iv * wi + iu) as u32 } else { 0 };
            *valid = if ok { 1.0 } else { 0.0 };
            valid_count += u32::from(ok);
        }
        sums.valid += f64::from(valid_count);
        // (b) The gather: bilinear sample of I2 and the residual (invalid pixels read pixel
        // 0 and are zeroed).
        let rows = GatherRow {
            image2: img2,
            width: w,
            index: &row.index[k0..k1],
            fx: &row.fx[k0..k1],
            fy: &row.fy[k0..k1],
            valid: &row.valid[k0..k1],
            image1: &img1_row[k0..k1],
            zeta: input.zeta,
        };
        let residual = &mut row.residual[k0..k1];
        #[cfg(target_arch = "x86_64")]
        if AVX2 {
            // SAFETY: `AVX2` is true only in `fused_pass_avx2` and `fused_pass_avx512`,
            // called only when the processor has AVX2 and FMA (see `dispatch_pass`).
            unsafe { gather_residuals_avx2(&rows, residual) };
        } else {
            gather_residuals(&rows, residual);
        }
        #[cfg(not(target_arch = "x86_64"))]
        gather_residuals(&rows, residual);
        gradient_row(img1, w, h, v, k0..k1, &mut row.gx, &mut row.gy);

        let mut acc = [[0.0f32; L]; ACCUMULATORS];
        let inv_c2 = input.inv_cutoff2;
        for c in chunk_lo..chunk_hi.min(chunks) {
            let r = c * L..(c + 1) * L;
            let e: &[f32; L] = row.residual[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let m: &[f32; L] = row.valid[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let gx: &[f32; L] = row.gx[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let gy: &[f32; L] = row.gy[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let xs: &[f32; L] = row.x[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let wt = accumulate_lanes::<P, ILLUMINATION, AVX2, L>(&mut acc, e, m, gx, gy, xs, inv_c2);
            row.weight[r].copy_from_slice(&wt);
        }
        // The tail: one chunk whose lanes past the row's end are invalid (zero weight).
        let tail = chunks * L;
        if tail < w && chunk_hi > chunks {
            let lanes = |a: &[f32]| {
                let mut l = [0.0; L];
                l[..w - tail].copy_from_slice(&a[tail..w]);
                l
            };
            let wt = accumulate_lanes::<P, ILLUMINATION, AVX2, L>(
                &mut acc,
                &lanes(&row.residual),
                &lanes(&row.valid),
                &lanes(&row.gx),
                &lanes(&row.gy),
                &lanes(&row.x),
                inv_c2,
            );
            row.weight[tail..w].copy_from_slice(&wt[..w - tail]);
        }
        if let Some(wm) = weights.as_deref_mut() {
            // Outside the support's columns the weights are 0 (the caller cleared them).
            wm[v * w + u_lo..v * w + u_hi].copy_from_slice(&row.weight[u_lo..u_hi]);
            // Only the recorded (level-0) passes need the count of weights over 0.2.
            sums.high += row.weight[u_lo..u_hi].iter().map(|&x| u32::from(x > 0.2)).sum::<u32>() as f64;
        }
        if v % stride == 0 {
            let offset = (v / stride) % stride;
            // The sampled columns `offset + k stride` inside the support's.
            let first =
                if u_lo <= offset { offset } else { offset + (u_lo - offset).div_ceil(stride) * stride };
            for i in (first..u_hi).step_by(stride) {
                if row.valid[i] > 0.0 {
                    sample.push(row.residual[i].abs());
                }
            }
        }

        // Row sums to f64 moments with the row's powers of y, only those the normal
        // equations read: total degree (x power + y power) up to P for the gradient pairs,
        // P / 2 for the gradient-one and gradient-residual ones, 0 for the others.
        let yn = (y * input.inv_half_size) as f64;
        let yp = [1.0, yn, yn * yn, yn * yn * yn, yn * yn * yn * yn];
        let mut add = |channel: usize, xpow: usize, degree: usize, lanes: &[f32; L]| {
            let value = lane_total(lanes);
            for (m, &y) in sums.moments[channel][xpow].iter_mut().zip(&yp).take(degree - xpow + 1) {
                *m += value * y;
            }
        };
        for k in 0..3 {
            for a in 0..=P {
                add(k, a, P, &acc[k * (P + 1) + a]);
            }
        }
        let base = 3 * (P + 1);
        for k in 0..2 {
            for a in 0..=half {
                if ILLUMINATION {
                    add(3 + k, a, half, &acc[base + k * (half + 1) + a]);
                }
                add(6 + k, a, half, &acc[base + 2 * (half + 1) + 1 + k * (half + 1) + a]);
            }
        }
        let base2 = base + 4 * (half + 1) + 1;
        add(5, 0, 0, &acc[base + 2 * (half + 1)]);
        if ILLUMINATION {
            add(8, 0, 0, &acc[base2]);
        }
    }
    sums
}

/// Sum of the lanes, pairwise in `f32` (vectorisable; each lane holds one row's partial
/// sum, so the few extra roundings are negligible), then in `f64`.
#[inline(always)]
fn lane_total<const L: usize>(lanes: &[f32; L]) -> f64 {
    const { assert!(L.is_power_of_two()) };
    let mut v = *lanes;
    let mut width = L;
    while width > 2 {
        width /= 2;
        for i in 0..width {
            v[i] += v[i + width];
        }
    }
    v[..width].iter().map(|&x| f64::from(x)).sum()
}

/// `floor(d)` for a displacement `d` in pixels, branch-free and vectorisable; values under
/// -4095 (or NaN) give -4095 and values over 10⁷ give 10⁷, far outside any image, where
/// the pixel drops out.
#[inline(always)]
#[allow(clippy::manual_clamp)] // `clamp` keeps NaN, which the conversion must not see
fn floor_to_int(d: f32) -> i32 {
    // `max`/`min` return the other operand for NaN, so the sum lies in [1, 10⁷ + 4096]: a
    // positive finite number whose truncation is its floor.
    let t = d.max(1.0 - FLOOR_OFFSET).min(1.0e7) + FLOOR_OFFSET;
    // SAFETY: `t` is finite and in [1, 10⁷ + 4096], inside i32's range.
    (unsafe { t.to_int_unchecked::<i32>() }) - FLOOR_OFFSET as i32
}

/// One row's inputs to the gather: image 2 (`width` wide), per pixel the index of the
/// top-left sample and the bilinear fractions, validity (1 or 0; invalid pixels have index
/// 0), the row of image 1 and `ζ`. Every index satisfies `index + width + 1 < image2.len()`.
struct GatherRow<'a> {
    image2: &'a [f32],
    width: usize,
    index: &'a [u32],
    fx: &'a [f32],
    fy: &'a [f32],
    valid: &'a [f32],
    image1: &'a [f32],
    zeta: f32,
}

/// Residuals `e = valid · (I2(p + w(p)) + ζ - I1(p))` of a row, bilinear samples of `I2`.
#[inline(always)]
fn gather_residuals(g: &GatherRow<'_>, residual: &mut [f32]) {
    let w = g.width;
    // Clamping the index (a no-op for valid input) lets the compiler drop the bounds checks.
    let last = g.image2.len().saturating_sub(w + 2);
    let samples = residual.iter_mut().zip(g.index).zip(g.fx).zip(g.fy);
    for ((((res, &k), &fx), &fy), (&m, &i1)) in samples.zip(g.valid.iter().zip(g.image1)) {
        let k = (k as usize).min(last);
        let top = &g.image2[k..k + 2];
        let bottom = &g.image2[k + w..k + w + 2];
        let t = top[0] + fx * (top[1] - top[0]);
        let b = bottom[0] + fx * (bottom[1] - bottom[0]);
        *res = m * (t + fy * (b - t) + g.zeta - i1);
    }
}

/// [`gather_residuals`] with AVX2's gather instructions, 8 pixels at a time (the tail by
/// the scalar code). Agrees with it to rounding (FMA).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn gather_residuals_avx2(g: &GatherRow<'_>, residual: &mut [f32]) {
    use std::arch::x86_64::*;
    let w = g.width;
    let n = residual.len().min(g.index.len());
    assert!(g.fx.len() >= n && g.fy.len() >= n && g.valid.len() >= n && g.image1.len() >= n);
    // The gathers read image2[k], [k + 1], [k + w], [k + w + 1]: in bounds by the
    // invariant of `GatherRow`, checked here for the largest index of the row.
    let max_index = g.index[..n].iter().copied().max().unwrap_or(0) as usize;
    assert!(max_index + w + 1 < g.image2.len() && g.image2.len() < i32::MAX as usize);
    let chunks = n / 8;
    let base = g.image2.as_ptr();
    let (one, stride) = (_mm256_set1_epi32(1), _mm256_set1_epi32(w as i32));
    let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let zeta = _mm256_set1_ps(g.zeta);
    for c in 0..chunks {
        let o = c * 8;
        // SAFETY: o + 8 <= n, within every row slice (asserted above); the gathered
        // indices are in bounds (asserted above).
        let k = _mm256_loadu_si256(g.index.as_ptr().add(o) as *const __m256i);
        // Under a smooth motion the 8 samples are usually 8 neighbouring pixels (same
        // integer displacement): then 4 plain loads replace the 4 gathers.
        let k0 = *g.index.get_unchecked(o) as usize;
        let run = _mm256_add_epi32(_mm256_set1_epi32(k0 as i32), lanes);
        let (p00, p01, p10, p11) = if _mm256_movemask_epi8(_mm256_cmpeq_epi32(k, run)) == -1 {
            // The 8 indices are k0 … k0 + 7, all in bounds (asserted above).
            let p = base.add(k0);
            (
                _mm256_loadu_ps(p),
                _mm256_loadu_ps(p.add(1)),
                _mm256_loadu_ps(p.add(w)),
                _mm256_loadu_ps(p.add(w + 1)),
            )
        } else {
            let k1 = _mm256_add_epi32(k, one);
            let kw = _mm256_add_epi32(k, stride);
            let kw1 = _mm256_add_epi32(kw, one);
            (
                _mm256_i32gather_ps::<4>(base, k),
                _mm256_i32gather_ps::<4>(base, k1),
                _mm256_i32gather_ps::<4>(base, kw),
                _mm256_i32gather_ps::<4>(base, kw1),
            )
        };
        let fx = _mm256_loadu_ps(g.fx.as_ptr().add(o));
        let fy = _mm256_loadu_ps(g.fy.as_ptr().add(o));
        let t = _mm256_fmadd_ps(fx, _mm256_sub_ps(p01, p00), p00);
        let b = _mm256_fmadd_ps(fx, _mm256_sub_ps(p11, p10), p10);
        let s = _mm256_fmadd_ps(fy, _mm256_sub_ps(b, t), t);
        let i1 = _mm256_loadu_ps(g.image1.as_ptr().add(o));
        let m = _mm256_loadu_ps(g.valid.as_ptr().add(o));
        let e = _mm256_mul_ps(m, _mm256_sub_ps(_mm256_add_ps(s, zeta), i1));
        _mm256_storeu_ps(residual.as_mut_ptr().add(o), e);
    }
    let tail = chunks * 8;
    let rest = GatherRow {
        index: &g.index[tail..n],
        fx: &g.fx[tail..n],
        fy: &g.fy[tail..n],
        valid: &g.valid[tail..n],
        image1: &g.image1[tail..n],
        ..*g
    };
    gather_residuals(&rest, &mut residual[tail..n]);
}

/// Row `v` of the gradient of `img` (`w × h`, both at least 8): the 5-tap central
/// difference `(8 (I[+1] - I[-1]) - (I[+2] - I[-2])) / 12` (4th-order exact, so Gauss-Newton
/// steps do not overshoot on fine texture as with the 3-tap one, whose response falls to
/// 76% at 0.2 cycle/px), 3-tap and then one-sided nearer the borders.
#[inline(always)]
fn gradient_row(
    img: &[f32],
    w: usize,
    h: usize,
    v: usize,
    span: std::ops::Range<usize>,
    gx: &mut [f32],
    gy: &mut [f32],
) {
    // Only the columns of `span`; each is computed as in the whole row.
    let (a, b) = (span.start, span.end.min(w));
    if a >= b {
        return;
    }
    let row = |k: usize| &img[k * w..(k + 1) * w];
    let r = row(v);
    let (ia, ib) = (a.max(2), b.min(w - 2));
    if ia < ib {
        let inner = r[ia - 2..].iter().zip(&r[ia - 1..]).zip(&r[ia + 1..]).zip(&r[ia + 2..]);
        for (o, (((&a, &b), &c), &d)) in gx[ia..ib].iter_mut().zip(inner) {
            *o = (8.0 * (c - b) - (d - a)) * (1.0 / 12.0);
        }
    }
    for (j, value) in [
        (0, r[1] - r[0]),
        (1, 0.5 * (r[2] - r[0])),
        (w - 2, 0.5 * (r[w - 1] - r[w - 3])),
        (w - 1, r[w - 1] - r[w - 2]),
    ] {
        if (a..b).contains(&j) {
            gx[j] = value;
        }
    }
    if v >= 2 && v + 2 < h {
        let (m2, m1, p1, p2) = (&row(v - 2)[a..b], &row(v - 1)[a..b], &row(v + 1)[a..b], &row(v + 2)[a..b]);
        for (o, (((&a, &b), &c), &d)) in gy[a..b].iter_mut().zip(m2.iter().zip(m1).zip(p1).zip(p2)) {
            *o = (8.0 * (c - b) - (d - a)) * (1.0 / 12.0);
        }
    } else {
        let (lo, hi, k) = match v {
            0 => (0, 1, 1.0),
            _ if v == h - 1 => (h - 2, h - 1, 1.0),
            _ => (v - 1, v + 1, 0.5),
        };
        for (o, (&p, &q)) in gy[a..b].iter_mut().zip(row(lo)[a..b].iter().zip(&row(hi)[a..b])) {
            *o = k * (q - p);
        }
    }
}

/// One chunk of `L` pixels: Tukey weights and the weighted products accumulated per
/// lane. Every statement is an elementwise loop over the lanes, which the compiler turns
/// into vector instructions (`f32` lanes; the row sums go to `f64`). Returns the weights.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane-indexed loops are what vectorises
fn accumulate_lanes<const P: usize, const ILLUMINATION: bool, const FMA: bool, const L: usize>(
    acc: &mut [[f32; L]; ACCUMULATORS],
    e: &[f32; L],
    m: &[f32; L],
    gx: &[f32; L],
    gy: &[f32; L],
    x: &[f32; L],
    inv_c2: f32,
) -> [f32; L] {
    let half = P / 2;
    let mut wt = [0.0f32; L];
    for l in 0..L {
        // (1 - t)² for t < 1, else 0, without a branch (so the lanes vectorise).
        let r = (1.0 - e[l] * e[l] * inv_c2).max(0.0);
        wt[l] = r * r * m[l];
    }
    let mut wgx = [0.0f32; L];
    let mut wgy = [0.0f32; L];
    for l in 0..L {
        wgx[l] = wt[l] * gx[l];
        wgy[l] = wt[l] * gy[l];
    }
    // Powers of x, only those the model needs.
    let mut xp = [[1.0f32; L]; 5];
    for a in 1..=P {
        for l in 0..L {
            xp[a][l] = xp[a - 1][l] * x[l];
        }
    }
    let mut pairs = [[0.0f32; L]; 3];
    for l in 0..L {
        pairs[0][l] = wgx[l] * gx[l];
        pairs[1][l] = wgx[l] * gy[l];
        pairs[2][l] = wgy[l] * gy[l];
    }
    for (k, pk) in pairs.iter().enumerate() {
        for a in 0..=P {
            let slot = &mut acc[k * (P + 1) + a];
            for l in 0..L {
                slot[l] = madd::<FMA>(pk[l], xp[a][l], slot[l]);
            }
        }
    }
    let base = 3 * (P + 1);
    let mut res = [[0.0f32; L]; 2];
    for l in 0..L {
        res[0][l] = wgx[l] * e[l];
        res[1][l] = wgy[l] * e[l];
    }
    for (k, (ones, rk)) in [wgx, wgy].iter().zip(&res).enumerate() {
        for a in 0..=half {
            let s1 = base + k * (half + 1) + a;
            let s2 = base + 2 * (half + 1) + 1 + k * (half + 1) + a;
            for l in 0..L {
                if ILLUMINATION {
                    acc[s1][l] = madd::<FMA>(ones[l], xp[a][l], acc[s1][l]);
                }
                acc[s2][l] = madd::<FMA>(rk[l], xp[a][l], acc[s2][l]);
            }
        }
    }
    let base2 = base + 4 * (half + 1) + 1;
    for l in 0..L {
        acc[base + 2 * (half + 1)][l] += wt[l];
        if ILLUMINATION {
            acc[base2][l] += wt[l] * e[l];
        }
    }
    wt
}

/// `a b + c`, fused (one rounding, one instruction) when `FMA` (only in code compiled with
/// the FMA feature: elsewhere `mul_add` is a slow library call).
#[inline(always)]
fn madd<const FMA: bool>(a: f32, b: f32, c: f32) -> f32 {
    if FMA {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// Basis of each parameter in normalised coordinates: terms `(channel, x power, y power)`
/// with channel 0 = `∂I/∂u`, 1 = `∂I/∂v`, 2 = 1 (the offset `ζ`). Parameter order
/// `c1, c2, a1, a2, a3, a4, q1, q2, ζ`.
const BASIS: [&[(usize, usize, usize)]; 9] = [
    &[(0, 0, 0)],
    &[(1, 0, 0)],
    &[(0, 1, 0)],
    &[(0, 0, 1)],
    &[(1, 1, 0)],
    &[(1, 0, 1)],
    &[(0, 2, 0), (1, 1, 1)],
    &[(0, 1, 1), (1, 0, 2)],
    &[(2, 0, 0)],
];

/// Moment channel of the product of two basis channels.
fn pair_channel(a: usize, b: usize) -> usize {
    match (a.min(b), a.max(b)) {
        (0, 0) => 0,
        (0, 1) => 1,
        (1, 1) => 2,
        (0, 2) => 3,
        (1, 2) => 4,
        _ => 5,
    }
}

type Normal = (SMatrix<f64, 9, 9>, SVector<f64, 9>);

/// The normal equations `H Δ = -g` of the linearised weighted residual
/// `r = ∇I2 · w_Δθ(p) + Δζ + e(p)` from the moments: `H_jk = Σ w φ_j φ_k`,
/// `g_j = Σ w φ_j e`. Parameters the stage does not estimate get identity rows.
fn normal_equations(sums: &PassSums, stage: MotionModelKind, illumination: bool) -> Normal {
    let n = stage.parameter_count();
    let active = |j: usize| j < n || (j == 8 && illumination);
    let mut h = SMatrix::<f64, 9, 9>::identity();
    let mut g = SVector::<f64, 9>::zeros();
    let m = &sums.moments;
    for j in (0..9).filter(|&j| active(j)) {
        for k in (j..9).filter(|&k| active(k)) {
            let mut s = 0.0;
            for &(cj, aj, bj) in BASIS[j] {
                for &(ck, ak, bk) in BASIS[k] {
                    s += m[pair_channel(cj, ck)][aj + ak][bj + bk];
                }
            }
            h[(j, k)] = s;
            h[(k, j)] = s;
        }
        g[j] = BASIS[j].iter().map(|&(c, a, b)| m[6 + c][a][b]).sum();
    }
    (h, g)
}

/// Solves `H Δ = -g` by Cholesky with a tiny ridge (relative to the diagonal) that keeps
/// `H` regular.
fn solve(h: &SMatrix<f64, 9, 9>, g: &SVector<f64, 9>) -> Option<SVector<f64, 9>> {
    let mut hr = *h;
    let trace = (0..9).map(|i| h[(i, i)]).sum::<f64>();
    for i in 0..9 {
        hr[(i, i)] += 1e-9 * h[(i, i)] + 1e-12 * trace;
    }
    let delta = hr.cholesky()?.solve(&(-g));
    delta.iter().all(|d| d.is_finite()).then_some(delta)
}

/// Smallest eigenvalue of the translation block of `H`, per unit weight.
fn translation_energy(h: &SMatrix<f64, 9, 9>, weight_sum: f64) -> f64 {
    if weight_sum <= 0.0 {
        return 0.0;
    }
    let (a, b, c) = (h[(0, 0)], h[(0, 1)], h[(1, 1)]);
    let tr = a + c;
    let det = a * c - b * b;
    let disc = (tr * tr - 4.0 * det).max(0.0).sqrt();
    (0.5 * (tr - disc)).max(0.0) / weight_sum
}

/// `λ_min / λ_max` of the Jacobi-scaled `H` (identity rows of unused parameters do not
/// change it: a unit-diagonal matrix has `λ_min ≤ 1 ≤ λ_max`).
fn reciprocal_condition(h: &SMatrix<f64, 9, 9>) -> f64 {
    let d = SVector::<f64, 9>::from_fn(|i, _| 1.0 / h[(i, i)].max(1e-300).sqrt());
    let scaled = SMatrix::<f64, 9, 9>::from_fn(|i, j| h[(i, j)] * d[i] * d[j]);
    let eig = SymmetricEigen::new(scaled).eigenvalues;
    let max = eig.max();
    if max > 0.0 {
        (eig.min() / max).max(0.0)
    } else {
        0.0
    }
}

/// Largest displacement, in level pixels, of the bounding box corners under the increment
/// `delta` (normalised parameters).
fn corner_displacement(delta: &SVector<f64, 9>, frame: &Frame) -> f64 {
    let s = frame.half_size;
    let p = [
        delta[0],
        delta[1],
        delta[2] / s,
        delta[3] / s,
        delta[4] / s,
        delta[5] / s,
        delta[6] / (s * s),
        delta[7] / (s * s),
    ];
    corner_displacement_params(&p, frame)
}

/// Largest displacement, in level pixels, of the bounding box corners under `params`.
fn corner_displacement_params(p: &[f64; 8], frame: &Frame) -> f64 {
    let m = MotionModel::new(MotionModelKind::Quadratic, [0.0, 0.0], *p);
    let [x0, x1, y0, y1] = frame.bbox;
    [(x0, y0), (x0, y1), (x1, y0), (x1, y1)]
        .iter()
        .map(|&(x, y)| {
            let (dx, dy) = m.displacement(x, y);
            dx.hypot(dy)
        })
        .fold(0.0, f64::max)
}

/// Median of the values by selection (not sorting); `None` for an empty sample.
fn median_abs(sample: &mut [f32]) -> Option<f64> {
    if sample.is_empty() {
        return None;
    }
    let mid = sample.len() / 2;
    let (_, m, _) = sample.select_nth_unstable_by(mid, f32::total_cmp);
    Some(f64::from(*m))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The integer row sums of `mask_extent` are the per-pixel `f64` sums, to the bit.
    #[test]
    fn mask_extent_equals_the_per_pixel_sums() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (w, h, density) in [(256, 256, 0.3), (640, 480, 0.02), (7, 5, 0.9), (33, 9, 0.0)] {
            let mask: Vec<u8> =
                (0..w * h).map(|_| u8::from(rng.gen_bool(density)) * rng.gen_range(1..=255)).collect();
            let (mut count, mut sum_u, mut sum_v) = (0, 0.0, 0.0);
            let mut span: Option<[usize; 4]> = None;
            for (i, _) in mask.iter().enumerate().filter(|(_, &m)| m != 0) {
                let (u, v) = (i % w, i / w);
                (count, sum_u, sum_v) = (count + 1, sum_u + u as f64, sum_v + v as f64);
                span =
                    Some(span.map_or([u, v, u, v], |[a, b, c, d]| [a.min(u), b.min(v), c.max(u), d.max(v)]));
            }
            let (n, extent, su, sv) = mask_extent(&mask, w);
            assert_eq!(
                (n, extent, su.to_bits(), sv.to_bits()),
                (count, span, sum_u.to_bits(), sum_v.to_bits())
            );
        }
    }

    #[test]
    fn gradient_of_a_ramp_is_exact() {
        let (w, h) = (12, 9);
        let img: Vec<f32> = (0..w * h).map(|i| 3.0 * (i % w) as f32 - 2.0 * (i / w) as f32).collect();
        let (mut gx, mut gy) = (vec![0.0; w], vec![0.0; w]);
        for v in 0..h {
            gradient_row(&img, w, h, v, 0..w, &mut gx, &mut gy);
            assert!(gx.iter().all(|&g| (g - 3.0).abs() < 1e-5), "{gx:?}");
            assert!(gy.iter().all(|&g| (g + 2.0).abs() < 1e-5), "{gy:?}");
        }
    }

    /// A span of a row's gradient is bit for bit that part of the whole row's.
    #[test]
    fn gradient_spans_equal_the_whole_row() {
        use rand::{Rng, SeedableRng};
        let (w, h) = (21, 9);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let img: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..255.0)).collect();
        for v in 0..h {
            let (mut gx, mut gy) = (vec![0.0; w], vec![0.0; w]);
            gradient_row(&img, w, h, v, 0..w, &mut gx, &mut gy);
            for (a, b) in [(0, 1), (0, 3), (1, 2), (2, 19), (5, 9), (17, 21), (20, 21), (3, 3)] {
                let (mut sx, mut sy) = (vec![f32::NAN; w], vec![f32::NAN; w]);
                gradient_row(&img, w, h, v, a..b, &mut sx, &mut sy);
                for j in 0..w {
                    if (a..b).contains(&j) {
                        assert_eq!((sx[j].to_bits(), sy[j].to_bits()), (gx[j].to_bits(), gy[j].to_bits()));
                    } else {
                        assert!(sx[j].is_nan() && sy[j].is_nan(), "{a}..{b} wrote column {j}");
                    }
                }
            }
        }
    }

    /// A pass over the support's box gives the sums, the weights and the residual sample
    /// of a pass over every pixel, bit for bit, in every instruction set, for supports
    /// against the image's edges and inside, with widths that leave a tail.
    #[test]
    fn a_pass_over_the_support_box_equals_the_whole_image_pass() {
        let isas = match Isa::detect() {
            Isa::Baseline => vec![Isa::Baseline],
            Isa::Avx2Fma => vec![Isa::Baseline, Isa::Avx2Fma],
            Isa::Avx512 => vec![Isa::Baseline, Isa::Avx2Fma, Isa::Avx512],
        };
        for (w, h) in [(203, 157), (64, 48)] {
            let (i1, i2) = crate::motion::synthetic::similarity_pair(w, h, true);
            let (mut p1, mut p2) = (Pyramid::new(), Pyramid::new());
            p1.build(&i1, 1).unwrap();
            p2.build(&i2, 1).unwrap();
            let boxes = [
                (0, 0, w - 1, h - 1),
                (0, 0, 20, 9),
                (w - 30, h - 12, w - 1, h - 1),
                (37, 5, 61, 40),
                (9, 3, 9, 3),
            ];
            for (u0, v0, u1, v1) in boxes {
                // A disc in the box, so the box's rows and columns hold pixels off the support.
                let (cu, cv) = (0.5 * (u0 + u1) as f64, 0.5 * (v0 + v1) as f64);
                let r = 0.5 * ((u1 - u0).max(v1 - v0) as f64) + 0.5;
                let mask: Vec<u8> = (0..w * h)
                    .map(|i| {
                        let (u, v) = (i % w, i / w);
                        let inside = (u0..=u1).contains(&u) && (v0..=v1).contains(&v);
                        u8::from(inside && ((u as f64 - cu).hypot(v as f64 - cv) <= r))
                    })
                    .collect();
                let (_, span, _, _) = mask_extent(&mask, w);
                let [a0, b0, a1, b1] = span.unwrap();
                for isa in &isas {
                    for quadratic in [false, true] {
                        let run = |rows: std::ops::Range<usize>, columns: std::ops::Range<usize>| {
                            let input = PassInput {
                                image1: p1.level(0),
                                image2: p2.level(0),
                                mask: &mask,
                                rows,
                                columns,
                                theta: [1.3, -0.7, 0.02, -0.01, 0.015, 0.03, 0.001, -0.002],
                                origin: [cu as f32, cv as f32],
                                inv_half_size: 1.0 / r as f32,
                                zeta: 0.0,
                                inv_cutoff2: 1.0 / 400.0,
                                illumination: quadratic,
                            };
                            let mut row = RowScratch::default();
                            let mut sample = Vec::new();
                            let mut weights = vec![0.0f32; w * h];
                            let sums = if quadratic {
                                dispatch_pass::<4>(*isa, &input, &mut row, &mut sample, Some(&mut weights))
                            } else {
                                dispatch_pass::<2>(*isa, &input, &mut row, &mut sample, Some(&mut weights))
                            };
                            sample.sort_by(f32::total_cmp);
                            (sums, sample, weights)
                        };
                        let (whole, whole_sample, whole_weights) = run(0..h, 0..w);
                        let (boxed, boxed_sample, boxed_weights) = run(b0..b1 + 1, a0..a1 + 1);
                        let bits = |s: &PassSums| {
                            let mut b: Vec<u64> =
                                s.moments.iter().flatten().flatten().map(|m| m.to_bits()).collect();
                            b.extend([s.valid.to_bits(), s.high.to_bits()]);
                            b
                        };
                        assert_eq!(bits(&whole), bits(&boxed), "{w}x{h} {span:?} {isa:?}");
                        // Not a vacuous comparison: support pixels inside image 2, and (but for the
                        // one-pixel support, whose residual may pass the cut-off) weight.
                        assert!(whole.valid > 0.0 && (u1 == u0 || whole.moments[5][0][0] > 0.0));
                        assert_eq!(whole_sample, boxed_sample, "{w}x{h} {span:?} {isa:?}");
                        assert_eq!(whole_weights, boxed_weights, "{w}x{h} {span:?} {isa:?}");
                    }
                }
            }
        }
    }

    /// The weight map of an estimate over a support equals that of the estimator used fresh
    /// after estimates over other supports (the last support's box is cleared).
    #[test]
    fn weights_from_a_used_estimator_equal_a_fresh_one() {
        let (w, h) = (160, 120);
        let (i1, i2) = crate::motion::synthetic::similarity_pair(w, h, true);
        let support = |u0: usize, v0: usize, s: usize| {
            GrayImage::from_fn(w, h, |u, v| {
                if (u0..u0 + s).contains(&u) && (v0..v0 + s).contains(&v) {
                    255
                } else {
                    0
                }
            })
        };
        let mut used = MotionEstimator::new(MotionConfig::new(MotionModelKind::Affine)).unwrap();
        for (u0, v0, s) in [(10, 10, 60), (90, 50, 60), (40, 30, 30)] {
            let m = support(u0, v0, s);
            let mut fresh = MotionEstimator::new(MotionConfig::new(MotionModelKind::Affine)).unwrap();
            let a = fresh.estimate(&i1, &i2, Some(&m), None).unwrap();
            let b = used.estimate(&i1, &i2, Some(&m), None).unwrap();
            assert_eq!(a.model().params(), b.model().params());
            assert_eq!(fresh.weights().as_slice(), used.weights().as_slice(), "support at ({u0}, {v0})");
            let outside = used.weights().as_slice().iter().enumerate().filter(|(i, _)| m.as_slice()[*i] == 0);
            assert!(outside.clone().all(|(_, &x)| x == 0.0));
        }
    }

    /// The AVX2 build of the fused pass (where the processor has it) and the baseline one
    /// give the same estimate and weights up to rounding, on a width that leaves a tail.
    #[test]
    fn instruction_sets_agree() {
        let detected = Isa::detect();
        if detected == Isa::Baseline {
            eprintln!("note: no AVX2 + FMA on this processor, only the baseline path runs");
        }
        let (i1, i2) = crate::motion::synthetic::similarity_pair(203, 157, true);
        for kind in [MotionModelKind::Constant, MotionModelKind::Affine, MotionModelKind::Quadratic] {
            let run = |isa| {
                let mut e = MotionEstimator::new(MotionConfig::new(kind)).unwrap();
                e.isa = isa;
                let estimate = e.estimate(&i1, &i2, None, None).unwrap();
                (estimate, e.weights().clone())
            };
            let (a, wa) = run(Isa::Baseline);
            // Every build this processor can run (AVX-512 implies AVX2 + FMA here).
            let builds = match detected {
                Isa::Baseline => vec![],
                Isa::Avx2Fma => vec![Isa::Avx2Fma],
                Isa::Avx512 => vec![Isa::Avx2Fma, Isa::Avx512],
            };
            for isa in builds {
                let (b, wb) = run(isa);
                assert_eq!(a.passes(), b.passes(), "{kind:?} {isa:?}");
                for (u, v) in [(0.0, 0.0), (202.0, 0.0), (0.0, 156.0), (202.0, 156.0)] {
                    let (ax, ay) = a.model().displacement(u, v);
                    let (bx, by) = b.model().displacement(u, v);
                    let d = (ax - bx).hypot(ay - by);
                    assert!(d < 1e-4, "{kind:?} {isa:?} at ({u}, {v}): {ax} {ay} vs {bx} {by}");
                }
                let diff =
                    wa.as_slice().iter().zip(wb.as_slice()).map(|(p, q)| (p - q).abs()).fold(0.0, f32::max);
                assert!(diff < 1e-3, "{kind:?} {isa:?}: weights differ by {diff}");
            }
        }
    }

    /// Both gathers give the same residuals (to FMA rounding) on random positions.
    #[test]
    fn gathers_agree() {
        use rand::{Rng, SeedableRng};
        let (w, h, n) = (37, 11, 29);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(6);
        let image2: Vec<f32> = (0..w * h).map(|_| rng.gen_range(0.0..255.0)).collect();
        let image1: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..255.0)).collect();
        // Pixels 0..16 sample neighbouring pixels (the gathers' fast path), the others random
        // ones, some invalid.
        let valid: Vec<f32> = (0..n).map(|i| if i % 7 == 3 && i >= 16 { 0.0 } else { 1.0 }).collect();
        let index: Vec<u32> = (0..n)
            .map(|i| match i {
                0..16 => (40 + i) as u32,
                _ if valid[i] > 0.0 => rng.gen_range(0..((h - 1) * w - 1)) as u32,
                _ => 0,
            })
            .collect();
        let fx: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..1.0)).collect();
        let fy: Vec<f32> = (0..n).map(|_| rng.gen_range(0.0..1.0)).collect();
        let g = GatherRow {
            image2: &image2,
            width: w,
            index: &index,
            fx: &fx,
            fy: &fy,
            valid: &valid,
            image1: &image1,
            zeta: 3.5,
        };
        let mut plain = vec![0.0; n];
        gather_residuals(&g, &mut plain);
        // Known answer for one valid pixel.
        let (k, a, b) = (index[0] as usize, fx[0], fy[0]);
        let t = image2[k] * (1.0 - a) + image2[k + 1] * a;
        let d = image2[k + w] * (1.0 - a) + image2[k + w + 1] * a;
        assert!((plain[0] - (t * (1.0 - b) + d * b + 3.5 - image1[0])).abs() < 1e-3);
        assert_eq!(plain[24], 0.0);
        #[cfg(target_arch = "x86_64")]
        if Isa::detect() != Isa::Baseline {
            let mut fast = vec![0.0; n];
            // SAFETY: AVX2 and FMA were detected.
            unsafe { gather_residuals_avx2(&g, &mut fast) };
            for (p, q) in plain.iter().zip(&fast) {
                assert!((p - q).abs() < 1e-3, "{p} vs {q}");
            }
        }
    }

    #[test]
    fn floor_of_displacements() {
        for (d, f) in [(0.0, 0), (0.5, 0), (-0.5, -1), (-1.0, -1), (2.999, 2), (-4000.2, -4001)] {
            assert_eq!(floor_to_int(d), f, "{d}");
        }
        assert_eq!(floor_to_int(f32::NAN), -4095);
        assert_eq!(floor_to_int(-1e9), -4095);
        assert_eq!(floor_to_int(1e9), 10_000_000);
    }

    #[test]
    fn median_by_selection() {
        assert_eq!(median_abs(&mut []), None);
        assert_eq!(median_abs(&mut [5.0, 1.0, 3.0, 9.0, 2.0]), Some(3.0));
    }
}

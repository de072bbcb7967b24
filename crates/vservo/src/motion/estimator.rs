//! The robust multiresolution estimator: coarse-to-fine, incremental (Gauss-Newton on
//! increments), iteratively re-weighted least squares with Tukey's biweight (Odobez &
//! Bouthemy 1995; SPEC section 7, `RMR.md`). The public API and the pass loop: at each
//! level of the pyramids, from the coarsest (`levels.rs`), passes
//!
//! ```text
//! e(p) = I2(p + w_θ(p)) + ζ - I1(p)                     (gather.rs)
//! w(p) = ψ(e(p) / c_p) / (e(p) / c_p), Tukey's biweight  (robust_weights.rs)
//! c_p² = c² + (2 s)² |∇I1(p)|², s the last increment's size
//! H Δ = -g,  H = Σ w φ φᵀ,  g = Σ w φ e                  (normal_equations.rs)
//! θ ← θ + Δ
//! ```
//!
//! (one fused sweep of the support a pass, `fused_pass.rs`) until the increment moves no
//! corner of the support's box by more than the level's tolerance (`diagnostics.rs`); then
//! the bias of the bilinear interpolation is taken out once (`interpolation_bias.rs`).

use nalgebra::SMatrix;

use crate::error::{Error, Result};
use crate::image::{GrayImage, GrayImageF32};
use crate::motion::diagnostics::{
    corner_displacement, corner_displacement_params, reciprocal_condition, translation_energy,
};
use crate::motion::extrapolation::Extrapolation;
use crate::motion::fused_pass::{dispatch_pass, PassInput, PassSums, RowScratch};
pub(crate) use crate::motion::isa::Isa;
use crate::motion::levels::{
    coarse_search, level_tolerance, mean_difference, stages, to_finer_level, CoarseSearch, Frame,
};
use crate::motion::model::{MotionModel, MotionModelKind};
use crate::motion::normal_equations::{normal_equations, solve};
use crate::motion::pyramid::{Pyramid, PyramidSource};
use crate::motion::robust_weights::{
    finer_level_cutoff, initial_cutoff, median_abs, tukey_cutoff, Cutoff, MAD_TO_SIGMA, SCALE_SAMPLE,
};
use crate::motion::stopping_rule::{converged, resolvable_displacement};
use crate::motion::support::{build_supports, check_support, needed_pixels, LevelSupport};
use crate::motion::{interpolation_bias, MotionFailure};

/// Default number of pyramid levels: 5, so a translation of 48 px is 3 px at the coarsest
/// level, well inside the capture range of a Gauss-Newton step (4 levels reach about 32 px).
pub const DEFAULT_LEVELS: usize = 5;

/// Most pyramid levels (the bound `MotionConfig::validate` allows).
const MAX_LEVELS: usize = 16;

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
    /// by more than this, in pixels (0.05 level pixels at the coarser levels), or by less
    /// than the noise resolves there (`stopping_rule.rs`). The increment is applied even
    /// so: the error left is far smaller than the last increment.
    pub tolerance: f64,
    /// Smallest mean squared gradient along the weakest direction, (gray levels / px)², over
    /// the weighted support at level 0; below it the estimate fails as texture-less.
    pub min_texture: f64,
    /// Remove from the estimate the bias that bilinear interpolation of image 2 puts into
    /// it (up to ±0.01 px a frame, towards half pixels; see `motion/interpolation_bias.rs`).
    pub interpolation_bias_correction: bool,
    /// Lengthen a level's increments by Aitken extrapolation when they shrink geometrically
    /// (`motion/extrapolation.rs`). Off by default: it saves a few passes on the photo pairs
    /// (brick 640x480, level 2: 10 to 6), but it turned the tracker's `crossing` preset,
    /// tracked from detection, from 277 frames on target and 17 false (extrapolation
    /// switched off) to 139 on target and 128 false (BENCHMARKS.md, "The hard presets on
    /// the merged tree", issue 21/22). Kept as an option for whole images: on the photo
    /// pairs of `scripts/peers/ecc.py` at 640x480 it saves up to 1.1 level-0 pass
    /// equivalents (a level-l pass counting 4^-l: hubble 3.09 to 1.96, brick 2.65 to 2.15,
    /// grass 1.77 to 1.84), about a fifth of the time (BENCHMARKS.md, issue 22 round 3).
    /// The video tracker's configuration (`video_tracking.rs`) turns it on: on the
    /// pedestrians clip `vtest.avi` its track keeps 780 of 795 frames against 634 without.
    pub extrapolation: bool,
    /// Widen each pixel's Tukey cut-off by its gradient times twice the last increment,
    /// `c_p² = c² + (2 s)² |∇I1(p)|²` (`motion/robust_weights.rs`), while the increments
    /// shrink: the textured pixels, whose residuals hold the motion's error, are then not
    /// left out before the estimate has converged. On the photo pairs of
    /// `scripts/peers/ecc.py` it takes the most passes per level from 2 6 10 1 3 to
    /// 2 3 5 1 3 (level 0 first), at the same end-point errors (BENCHMARKS.md, issue 22
    /// round 4). Off by default: it changes what the tracker's robust weights let in while
    /// the motion is still unknown, and turned the tracker's `crossing` preset, started on
    /// the true box, from 279 frames on target and 17 false to 171 and 116 (from its own
    /// detection it went from 153 and 131 to 277 and 17). `vservo motion` and the bench's
    /// whole-image cases turn it on.
    pub cutoff_widening: bool,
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
            extrapolation: false,
            cutoff_widening: false,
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

/// The estimator: options plus every buffer it needs (pyramids, masks, scratch, weight
/// map), so repeated estimates allocate nothing once the sizes are known.
///
/// For a sequence, [`estimate_next`](Self::estimate_next) reuses the previous image 2's
/// pyramid as the new image 1's; [`estimate_against`](Self::estimate_against) keeps image 1's
/// pyramid for a new image 2, and [`estimate_again`](Self::estimate_again) both (another
/// support or start on the same pair): only the pyramids of new images are built.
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
    search: CoarseSearch,
    weights: GrayImageF32,
    /// The box `[umin, vmin, umax, vmax]` of `weights` that may hold non-zero weights (the
    /// last level-0 support's); zero everywhere else.
    weights_span: Option<[usize; 4]>,
    isa: Isa,
    /// Row buffers of the interpolation-bias correction.
    bias: interpolation_bias::BiasScratch,
}

/// What the passes carry from one to the next, and from a level to the next finer one.
#[derive(Debug, Clone)]
struct Iterate {
    /// θ at the current level, about the level's origin.
    theta: [f64; 8],
    /// The intensity offset `ζ`, gray levels.
    zeta: f64,
    /// The next pass's Tukey cut-off, gray levels.
    cutoff: f64,
    /// The spread `s` of the motion still unknown, level pixels: the last increment's
    /// largest displacement of a corner of the support's box (0 before the first), which
    /// widens each pixel's cut-off (`robust_weights.rs`); 0 for the rest of the estimate
    /// once the increments grew twice in a row within a stage.
    spread: f64,
    /// The current stage's last increment (as `spread`), `None` before its first, and
    /// whether it was larger than the one before it.
    stage_change: Option<(f64, bool)>,
    /// Whether the cut-offs are still widened: until two increments in a row are each
    /// larger than the one before, in the same stage. One larger increment follows a step
    /// cut short (brick 640x480, level 2: 0.67 then 1.05 level pixels, then 0.13); two in a
    /// row are outliers drawing the estimate away, their pixels let in by the widening
    /// (`independent_patch_is_rejected`, coffee: 0.030, 0.032, 0.036 … and 0.19 px off).
    widening: bool,
    passes: usize,
    level_passes: [u16; MAX_LEVELS],
    /// Whether the current level's last stage met its tolerance.
    converged: bool,
    /// The last pass's normal matrix and translation energy.
    last: Option<(SMatrix<f64, 9, 9>, f64)>,
    /// The last pass's count of weights over 0.2.
    high_count: f64,
}

impl Iterate {
    /// The spread after an increment of `change` level pixels: `change` while widening, which
    /// ends for the rest of the estimate at the second increment in a row that is larger than
    /// the one before it in the same stage.
    fn update_spread(&mut self, change: f64) {
        let grew = self.stage_change.map(|(last, grew)| (change >= last, grew));
        self.widening &= grew.is_none_or(|(now, before)| !(now && before));
        self.stage_change = Some((change, grew.is_some_and(|(now, _)| now)));
        self.spread = if self.widening { change } else { 0.0 };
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
            search: CoarseSearch::default(),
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
        self.check_next_size(image2)?;
        std::mem::swap(&mut self.pyramid1, &mut self.pyramid2);
        self.run_on_new_image2(image2, support, warm_start)
    }

    /// Estimates the motion again between the last call's two images, over `support` and
    /// from `warm_start`, on the pyramids already built (none built): for a second estimate
    /// of the same pair with another support, scale ceiling or start, as a tracker makes
    /// when it leaves occluded pixels out. Fails if no estimate has built both pyramids yet.
    pub fn estimate_again(
        &mut self,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        if !self.has_previous {
            return Err(Error::Estimation("estimate_again needs a previous pair of images".into()));
        }
        self.run(support, warm_start)
    }

    /// Estimates the motion from the last call's image 1 to a new `image2`, reusing image 1's
    /// pyramid (one pyramid built instead of two): for one reference image against several
    /// others. Fails if there was no previous image or the size changed.
    pub fn estimate_against<S: PyramidSource>(
        &mut self,
        image2: &S,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        self.check_next_size(image2)?;
        self.run_on_new_image2(image2, support, warm_start)
    }

    /// Builds image 2's pyramid from `image2` and estimates on it with the image 1 pyramid
    /// in place. `has_previous` is false while the build may fail half-way, so that a failed
    /// build is not taken for a pair by `estimate_again` or `estimate_next`.
    fn run_on_new_image2<S: PyramidSource>(
        &mut self,
        image2: &S,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        self.has_previous = false;
        self.pyramid2.build(image2, self.config.levels)?;
        self.has_previous = true;
        self.run(support, warm_start)
    }

    /// Fails unless a previous call built the pyramids, of `image`'s size.
    fn check_next_size<S: PyramidSource>(&self, image: &S) -> Result<()> {
        if !self.has_previous {
            return Err(Error::Estimation("estimate_next needs a previous image".into()));
        }
        let previous = self.pyramid2.level_dimensions(0);
        if previous != Some(image.dimensions()) {
            let (w, h) = previous.unwrap_or((0, 0));
            let (w2, h2) = image.dimensions();
            return Err(Error::SizeMismatch {
                what: "next image",
                expected: format!("{w}x{h}"),
                got: format!("{w2}x{h2}"),
            });
        }
        Ok(())
    }

    /// The level-0 frame of the support: its pixels at every level built, checked against
    /// the model's needs, and the origin (the configured one or its centre of gravity).
    fn prepare_support(&mut self, support: Option<&GrayImage>, levels: usize) -> Result<Frame> {
        let extent = build_supports(&mut self.supports, &self.pyramid1, support, levels)?;
        check_support(extent.count, self.needed(self.config.model))?;
        let count = extent.count as f64;
        let origin = self.config.origin.unwrap_or([extent.sum_u / count, extent.sum_v / count]);
        Ok(Frame::new(origin, extent.span))
    }

    fn needed(&self, kind: MotionModelKind) -> usize {
        needed_pixels(kind, self.config.illumination)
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

    /// The coarse-to-fine estimate: supports, weight map, start, every level's passes, then
    /// the interpolation-bias correction.
    fn run_levels(
        &mut self,
        support: Option<&GrayImage>,
        warm_start: Option<&MotionModel>,
    ) -> Result<MotionEstimate> {
        if warm_start.is_some_and(|m| !m.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "warm start",
                value: f64::NAN,
                allowed: "finite parameters",
            });
        }
        let levels = self.pyramid1.level_count().min(self.pyramid2.level_count());
        let frame0 = self.prepare_support(support, levels)?;
        let needed = self.needed(self.config.model);
        // Coarsest level with enough support for the model.
        let coarsest = (0..levels).rev().find(|&l| self.supports[l].count >= needed).unwrap_or(0);
        self.prepare_weights();
        let mut it = self.start(warm_start, &frame0, coarsest);
        for level in (0..=coarsest).rev() {
            self.run_level(level, coarsest, &frame0, &mut it)?;
        }
        let (h, energy) = it.last.ok_or_else(|| Error::Estimation("no pass was run".into()))?;
        if self.config.interpolation_bias_correction {
            self.remove_interpolation_bias(&h, &frame0, &mut it.theta);
        }
        Ok(MotionEstimate {
            model: MotionModel::new(self.config.model, frame0.origin, it.theta),
            illumination: it.zeta,
            support_share: it.high_count / self.supports[0].count.max(1) as f64,
            conditioning: reciprocal_condition(&h),
            gradient_energy: energy,
            scale: it.cutoff,
            converged: it.converged,
            passes: it.passes,
            levels: coarsest + 1,
            level_passes: it.level_passes,
        })
    }

    /// Sizes the weight map to level 0 and clears the last support's box where the new
    /// support's differs.
    fn prepare_weights(&mut self) {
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
    }

    /// The state before the first pass: the warm start (or zero motion) at the coarsest
    /// level, moved by the coarse search, the starting `ζ`, and plain least squares until a
    /// first residual sample exists (within the ceiling).
    fn start(&mut self, warm_start: Option<&MotionModel>, frame0: &Frame, coarsest: usize) -> Iterate {
        let kind = self.config.model;
        let start = warm_start
            .map(|m| m.with_origin(frame0.origin).with_kind(kind))
            .unwrap_or_else(|| MotionModel::zero(kind, frame0.origin));
        let mut theta = start.at_level(coarsest as i32).params();
        let (a, b) = (self.pyramid1.level(coarsest), self.pyramid2.level(coarsest));
        let mask = &self.supports[coarsest].mask;
        let zeta = if self.config.illumination { mean_difference(a, b, mask) } else { 0.0 };
        // Widen the capture range: the best integer shift within ±SEARCH_RADIUS pixels of
        // the start at the coarsest level (±64 px at level 0 with 5 levels).
        if coarsest > 0 {
            let frame = frame0.at_level(coarsest);
            let (tu, tv) = coarse_search(a, b, mask, &frame, &theta, zeta, &mut self.search);
            theta[0] += tu;
            theta[1] += tv;
        }
        Iterate {
            theta,
            zeta,
            cutoff: initial_cutoff(self.config.scale_ceiling),
            spread: 0.0,
            stage_change: None,
            widening: self.config.cutoff_widening,
            passes: 0,
            level_passes: [0; MAX_LEVELS],
            converged: false,
            last: None,
            high_count: 0.0,
        }
    }

    /// The passes of one level, stage by stage, until the increment is below the level's
    /// tolerance or what the noise resolves (`stopping_rule.rs`), or `max_passes`; then the estimate and the cut-off carried to the finer level.
    fn run_level(&mut self, level: usize, coarsest: usize, frame0: &Frame, it: &mut Iterate) -> Result<()> {
        let frame = frame0.at_level(level);
        let stages = stages(self.config.model, level, coarsest);
        let tolerance = level_tolerance(level, self.config.tolerance);
        for (si, &stage) in stages.iter().enumerate() {
            let final_stage = level == 0 && si + 1 == stages.len();
            it.converged = false;
            it.stage_change = None;
            let mut extrapolation = Extrapolation::default();
            for _ in 0..self.config.max_passes {
                let (change, resolvable) =
                    self.increment(level, stage, &frame, final_stage, &mut extrapolation, it)?;
                if converged(change, tolerance, resolvable) {
                    it.converged = true;
                    break;
                }
            }
        }
        if level > 0 {
            it.theta = to_finer_level(self.config.model, &frame, &it.theta);
            it.cutoff = finer_level_cutoff(it.cutoff, self.config.scale_ceiling);
            // The same displacement is twice as many pixels at the finer level.
            it.spread *= 2.0;
        }
        Ok(())
    }

    /// One Gauss-Newton increment of `stage` at `level`: the fused pass, the next pass's
    /// cut-off from its residuals, the normal equations solved and the increment applied
    /// (even when it ends the level: the error left is far smaller than the last increment).
    /// Returns the increment's largest displacement of a corner of the support's box and the
    /// largest standard deviation the noise leaves there (`stopping_rule.rs`), level pixels.
    /// Errors: the support left image 2, too little texture, divergence.
    fn increment(
        &mut self,
        level: usize,
        stage: MotionModelKind,
        frame: &Frame,
        final_stage: bool,
        extrapolation: &mut Extrapolation,
        it: &mut Iterate,
    ) -> Result<(f64, Option<f64>)> {
        let sums = self.pass(level, stage, frame, it, level == 0);
        it.passes += 1;
        it.level_passes[level] = it.level_passes[level].saturating_add(1);
        let needed_now = self.needed(stage);
        if (sums.valid as usize) < needed_now {
            return Err(Error::Motion(MotionFailure::Divergence {
                level,
                detail: format!("only {} support pixels left inside image 2", sums.valid),
            }));
        }
        it.high_count = sums.high;
        // The next pass's cut-off from this pass's residuals (MAD by selection).
        let mad = median_abs(&mut self.sample);
        if let Some(mad) = mad {
            it.cutoff = tukey_cutoff(mad, self.config.scale_floor, self.config.scale_ceiling);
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
        let sigma = mad.map(|m| MAD_TO_SIGMA * m);
        let parameters = stage.parameter_count();
        let resolvable = sigma.and_then(|sigma| resolvable_displacement(&h, sigma, parameters, frame));
        it.last = Some((h, energy));
        let delta = if self.config.extrapolation { delta * extrapolation.factor(&delta) } else { delta };
        let scale = frame.parameter_scale();
        for k in 0..8 {
            it.theta[k] += delta[k] / scale[k];
        }
        if self.config.illumination {
            it.zeta += delta[8];
        }
        let change = corner_displacement(&delta, frame);
        it.update_spread(change);
        let (lw, lh) = self.pyramid1.level_dimensions(level).unwrap_or((1, 1));
        let limit = 0.75 * lw.max(lh) as f64;
        let reach = corner_displacement_params(&it.theta, frame);
        if !(it.theta.iter().all(|t| t.is_finite()) && it.zeta.is_finite()) || reach > limit {
            return Err(Error::Motion(MotionFailure::Divergence {
                level,
                detail: format!("displacement of {reach:.1} px at a corner of the support"),
            }));
        }
        Ok((change, resolvable))
    }

    /// Takes out of `theta` the bias the interpolation put in, `-H⁻¹ Σ w J ε` with the last
    /// pass's `H` (see `interpolation_bias`).
    fn remove_interpolation_bias(&mut self, h: &SMatrix<f64, 9, 9>, frame0: &Frame, theta: &mut [f64; 8]) {
        let Some(span) = self.supports[0].span else { return };
        let kind = self.config.model;
        let estimate = MotionModel::new(kind, frame0.origin, *theta);
        let moments = interpolation_bias::interpolation_error_moments(
            self.pyramid1.level(0),
            self.weights.as_slice(),
            span,
            &estimate,
            self.config.illumination,
            self.isa,
            &mut self.bias,
        );
        if let Some(bias) = solve(h, &moments) {
            let scale = frame0.parameter_scale();
            for k in 0..kind.parameter_count() {
                theta[k] -= bias[k] / scale[k];
            }
        }
    }

    /// One fused pass at `level`: warp image 2 by `it.theta`, residual, Tukey weight (cut-off
    /// `it.cutoff` widened by `it.spread`) and accumulation of the normal equations'
    /// moments, row by row.
    fn pass(
        &mut self,
        level: usize,
        stage: MotionModelKind,
        frame: &Frame,
        it: &Iterate,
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
            theta: it.theta.map(|t| t as f32),
            origin: [frame.origin[0] as f32, frame.origin[1] as f32],
            inv_half_size: (1.0 / frame.half_size) as f32,
            zeta: it.zeta as f32,
            cutoff: Cutoff::new(it.cutoff, it.spread),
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

#[cfg(test)]
mod tests {
    use super::*;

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
}

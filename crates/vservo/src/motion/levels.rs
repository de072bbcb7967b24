//! The coarse-to-fine schedule: which model each pyramid level estimates, its tolerance, the
//! start at the coarsest level, and the estimate carried from a level to the next finer one.
//! Level `l` has pixel coordinates `p_l = p_0 / 2^l`, so a model `d(p) = c + A (p - o) + …`
//! at level `l` is, at level `l - 1`,
//!
//! ```text
//! o_{l-1} = 2 o_l,   c_{l-1} = 2 c_l,   A_{l-1} = A_l,   Q_{l-1} = Q_l / 2
//! ```
//!
//! (`MotionModel::at_level`). At the coarsest level the start (zero motion or the warm start)
//! is first moved by the best integer shift within ±4 level pixels, and the constant model is
//! estimated before the full one.

use crate::motion::model::{MotionModel, MotionModelKind};
use crate::motion::pyramid::Level;

/// Half-width of the integer-shift search at the coarsest level, level pixels.
pub(super) const SEARCH_RADIUS: isize = 4;
/// Convergence tolerance at the coarser levels, level pixels.
pub(super) const COARSE_TOLERANCE: f64 = 0.05;

/// What one level-0 coordinate system needs: origin and normalisation at a level.
#[derive(Debug, Clone, Copy)]
pub(super) struct Frame {
    pub(super) origin: [f64; 2],
    /// Half-size of the support's bounding box (coordinates are divided by it).
    pub(super) half_size: f64,
    /// Bounding box corners relative to the origin, `[xmin, xmax, ymin, ymax]`.
    pub(super) bbox: [f64; 4],
}

impl Frame {
    /// The frame of a support with origin `origin` and box `[umin, vmin, umax, vmax]`.
    pub(super) fn new(origin: [f64; 2], [umin, vmin, umax, vmax]: [usize; 4]) -> Frame {
        let bbox = [
            umin as f64 - origin[0],
            umax as f64 - origin[0],
            vmin as f64 - origin[1],
            vmax as f64 - origin[1],
        ];
        let half_size = (0.5 * (umax - umin).max(vmax - vmin) as f64).max(1.0);
        Frame { origin, half_size, bbox }
    }

    /// The frame at pyramid level `level` of this level-0 frame.
    pub(super) fn at_level(&self, level: usize) -> Frame {
        let s = 0.5f64.powi(level as i32);
        Frame {
            origin: [self.origin[0] * s, self.origin[1] * s],
            half_size: (self.half_size * s).max(1.0),
            bbox: self.bbox.map(|b| b * s),
        }
    }
}

impl Frame {
    /// What the normalised parameters `c1, c2, a1…a4, q1, q2` are multiplied by to give the
    /// pixel ones: `1, 1, s, s, s, s, s², s²` with `s` the half-size (a normalised increment
    /// `Δ_k` is `Δ_k / scale_k` in pixels).
    pub(super) fn parameter_scale(&self) -> [f64; 8] {
        let s = self.half_size;
        [1.0, 1.0, s, s, s, s, s * s, s * s]
    }
}

/// The simpler of two models.
pub(super) fn lesser(a: MotionModelKind, b: MotionModelKind) -> MotionModelKind {
    if a.parameter_count() <= b.parameter_count() {
        a
    } else {
        b
    }
}

/// The stages at `level` for the model `kind`: the most complex model the level's resolution
/// supports (quadratic at levels 0 and 1, affine at 2, constant above), preceded at the
/// coarsest level by the constant model.
pub(super) fn stages(kind: MotionModelKind, level: usize, coarsest: usize) -> Vec<MotionModelKind> {
    let allowed = match level {
        0 | 1 => MotionModelKind::Quadratic,
        2 => MotionModelKind::Affine,
        _ => MotionModelKind::Constant,
    };
    let active = lesser(kind, allowed);
    if level == coarsest && active != MotionModelKind::Constant {
        vec![MotionModelKind::Constant, active]
    } else {
        vec![active]
    }
}

/// The convergence tolerance at `level`, level pixels, for the full resolution's `tolerance`.
/// At level 1 the estimate is taken to the full resolution's tolerance (half of it in
/// level-1 pixels), so that the first full-resolution increment is usually below the
/// tolerance and one full-resolution pass ends the estimate: a level-1 pass costs a quarter
/// of a level-0 one (issue 22: 2 to 3 level-0 passes on photos).
pub(super) fn level_tolerance(level: usize, tolerance: f64) -> f64 {
    match level {
        0 => tolerance,
        1 => COARSE_TOLERANCE.min(0.5 * tolerance),
        _ => COARSE_TOLERANCE,
    }
}

/// The parameters `theta` of `kind` about `frame`'s origin at a level, carried to the next
/// finer level (about its origin, twice the coordinates).
pub(super) fn to_finer_level(kind: MotionModelKind, frame: &Frame, theta: &[f64; 8]) -> [f64; 8] {
    MotionModel::new(kind, frame.origin, *theta).at_level(-1).params()
}

/// Buffers of [`coarse_search`], kept by the estimator so that repeated estimates allocate
/// nothing.
#[derive(Debug, Clone, Default)]
pub(super) struct CoarseSearch {
    /// Per support pixel whose nearest displaced pixel can fall in image 2 for some shift:
    /// that pixel's index in `padded` at the zero shift, less the offset of shift `(-R, -R)`,
    /// and `I1 - ζ` there.
    entries: Vec<(usize, f32)>,
    /// Image 2 with a border of `2 R` pixels of NaN (outside the image) on every side.
    padded: Vec<f32>,
}

/// The integer shift `(tu, tv)` in `[-R, R]²` added to the start's translation that
/// minimises the mean truncated absolute difference `min(|I2(p + w(p) + t) + ζ - I1(p)|,
/// 32)` over the support (`mask`, empty: every pixel) at the level of `a` (image 1) and `b`
/// (image 2) (nearest-pixel samples; shifts that keep less than half the support inside
/// image 2 are skipped). Cheap: the coarsest level is tiny; and image 2 is read from a copy
/// with a border of NaN, so each shift is a branch-free scan (a NaN sample is outside image
/// 2), summed in the same order as with a bounds test, to the same bits.
pub(super) fn coarse_search(
    a: &Level,
    b: &Level,
    mask: &[u8],
    frame: &Frame,
    theta: &[f64; 8],
    zeta: f64,
    search: &mut CoarseSearch,
) -> (f64, f64) {
    let (w, h) = (a.width as i32, a.height as i32);
    let r = SEARCH_RADIUS as i32;
    let (pw, ph) = (w + 4 * r, h + 4 * r);
    search.padded.clear();
    search.padded.resize((pw * ph) as usize, f32::NAN);
    for (v, row) in b.image.chunks_exact(b.width).enumerate() {
        let start = (v as i32 + 2 * r) * pw + 2 * r;
        search.padded[start as usize..start as usize + b.width].copy_from_slice(row);
    }
    let model = MotionModel::new(MotionModelKind::Quadratic, frame.origin, *theta);
    // Nearest displaced pixel of every support pixel, once; then each shift is a scan.
    search.entries.clear();
    let mut total = 0usize;
    for v in 0..h {
        for u in 0..w {
            let i = (v * w + u) as usize;
            if mask.is_empty() || mask[i] != 0 {
                total += 1;
                let (dx, dy) = model.displacement(f64::from(u), f64::from(v));
                let (qu, qv) = ((f64::from(u) + dx + 0.5).floor(), (f64::from(v) + dy + 0.5).floor());
                let (qu, qv) = (qu.clamp(-1e6, 1e6) as i32, qv.clamp(-1e6, 1e6) as i32);
                // Inside image 2 for some shift: within R pixels of it.
                if (-r..w + r).contains(&qu) && (-r..h + r).contains(&qv) {
                    search.entries.push((((qv + r) * pw + qu + r) as usize, a.image[i] - zeta as f32));
                }
            }
        }
    }
    let mut best = (f32::INFINITY, 0, 0);
    for tv in -r..=r {
        for tu in -r..=r {
            let shifted = &search.padded[((tv + r) * pw + tu + r) as usize..];
            let (mut sum, mut n) = (0.0f32, 0usize);
            for &(base, i1) in &search.entries {
                let x = shifted[base];
                let inside = !x.is_nan();
                sum += if inside { (x - i1).abs().min(32.0) } else { 0.0 };
                n += usize::from(inside);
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

/// Mean of `I1 - I2` over the support (`mask`, empty: every pixel) of a level: the starting `ζ`.
pub(super) fn mean_difference(a: &Level, b: &Level, mask: &[u8]) -> f64 {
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

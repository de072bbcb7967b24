//! The support: the pixels of image 1 the estimate is taken over (a mask, or the whole
//! image), at every level. A coarser level's mask keeps every other pixel of every other row
//! of the finer one's, `S_{l+1}(a, b) = S_l(2a, 2b)`; each level keeps its pixel count and the
//! box of its pixels, outside which a pass does no work. The model's origin defaults to the
//! level-0 support's centre of gravity `(Σu / n, Σv / n)`.

use crate::error::{Error, Result};
use crate::image::GrayImage;
use crate::motion::model::MotionModelKind;
use crate::motion::pyramid::Pyramid;

/// Support pixels needed per estimated parameter.
const PIXELS_PER_PARAMETER: usize = 5;

/// Support pixels needed to estimate `kind` (and `ζ` when `illumination`).
pub(super) fn needed_pixels(kind: MotionModelKind, illumination: bool) -> usize {
    PIXELS_PER_PARAMETER * (kind.parameter_count() + usize::from(illumination))
}

/// Support of one level: mask (empty = every pixel), pixel count, and the box of its
/// pixels `[umin, vmin, umax, vmax]` (`None`: no pixel), outside which a pass does no work.
#[derive(Debug, Clone, Default)]
pub(super) struct LevelSupport {
    pub(super) mask: Vec<u8>,
    pub(super) count: usize,
    pub(super) span: Option<[usize; 4]>,
}

/// The level-0 support's pixel count, coordinate sums `(Σu, Σv)` and box
/// `[umin, vmin, umax, vmax]` (zeros when empty).
#[derive(Debug, Clone, Copy)]
pub(super) struct SupportExtent {
    pub(super) count: usize,
    pub(super) sum_u: f64,
    pub(super) sum_v: f64,
    pub(super) span: [usize; 4],
}

/// Builds the support of the first `levels` levels of `pyramid` into `supports` from `mask`
/// (`None`: every pixel); returns the level-0 extent. Errors: a mask of the wrong size.
pub(super) fn build_supports(
    supports: &mut Vec<LevelSupport>,
    pyramid: &Pyramid,
    mask: Option<&GrayImage>,
    levels: usize,
) -> Result<SupportExtent> {
    let (w, h) = pyramid.level_dimensions(0).unwrap_or((0, 0));
    if supports.len() < levels {
        supports.resize_with(levels, LevelSupport::default);
    }
    match mask {
        None => {
            for (l, s) in supports.iter_mut().enumerate().take(levels) {
                let (lw, lh) = pyramid.level_dimensions(l).unwrap_or((0, 0));
                s.mask.clear();
                s.count = lw * lh;
                s.span = (lw * lh > 0).then(|| [0, 0, lw - 1, lh - 1]);
            }
            let count = w * h;
            Ok(SupportExtent {
                count,
                sum_u: (w as f64 - 1.0) / 2.0 * count as f64,
                sum_v: (h as f64 - 1.0) / 2.0 * count as f64,
                span: [0, 0, w - 1, h - 1],
            })
        }
        Some(mask) => {
            mask.check_size("support mask", w, h)?;
            let s0 = &mut supports[0];
            s0.mask.clear();
            s0.mask.extend(mask.as_slice().iter().map(|&m| u8::from(m != 0)));
            let (count, span, sum_u, sum_v) = mask_extent(&s0.mask, w);
            s0.count = count;
            s0.span = span;
            for l in 1..levels {
                subsample_support(supports, pyramid, l);
            }
            Ok(SupportExtent { count, sum_u, sum_v, span: span.unwrap_or([0; 4]) })
        }
    }
}

/// Level `l`'s support from level `l - 1`'s: every other pixel of every other row.
fn subsample_support(supports: &mut [LevelSupport], pyramid: &Pyramid, l: usize) {
    let (pw, _) = pyramid.level_dimensions(l - 1).unwrap_or((0, 0));
    let (lw, lh) = pyramid.level_dimensions(l).unwrap_or((0, 0));
    let (lower, upper) = supports.split_at_mut(l);
    let (finer, s) = (&lower[l - 1], &mut upper[0]);
    s.mask.clear();
    for b in 0..lh {
        let src = &finer.mask[2 * b * pw..];
        s.mask.extend((0..lw).map(|a| src[2 * a]));
    }
    (s.count, s.span, _, _) = mask_extent(&s.mask, lw);
}

/// An error for a support smaller than `needed` pixels.
pub(super) fn check_support(count: usize, needed: usize) -> Result<()> {
    if count < needed {
        return Err(Error::Motion(crate::motion::MotionFailure::TooLittleSupport { pixels: count, needed }));
    }
    Ok(())
}

/// Count, box and coordinate sums `(Σu, Σv)` (in row-major order) of the set pixels of a
/// `w`-wide mask. Each row is scanned only from its first to its last set pixel.
pub(super) fn mask_extent(mask: &[u8], w: usize) -> (usize, Option<[usize; 4]>, f64, f64) {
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
}

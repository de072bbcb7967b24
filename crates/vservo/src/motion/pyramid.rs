//! Gaussian pyramids for the motion estimator, built rows-first (every pass streams whole
//! rows, so the build is cache-friendly at any image size) into buffers that are reused
//! from one frame to the next.

use crate::error::{Error, Result};
use crate::image::{GrayImage, GrayImageF32};
use crate::motion::estimator::Isa;

/// Level 0's smoothing: a Gaussian of variance 1, radius 3 (`exp(-k²/2)`, normalised).
const GAUSS_1: [f32; 7] = {
    let w = [0.011_108_997, 0.135_335_28, 0.606_530_66, 1.0, 0.606_530_66, 0.135_335_28, 0.011_108_997];
    let s = 2.0 * (0.011_108_997 + 0.135_335_28 + 0.606_530_66) + 1.0;
    [w[0] / s, w[1] / s, w[2] / s, w[3] / s, w[4] / s, w[5] / s, w[6] / s]
};

/// The 5-tap low-pass filter applied before each halving.
const REDUCE: [f32; 5] = [0.05, 0.25, 0.4, 0.25, 0.05];

/// Smallest side a pyramid level may have.
pub const MIN_LEVEL_SIDE: usize = 8;

/// An image the pyramid can be built from: 8-bit or `f32` gray levels.
pub trait PyramidSource {
    /// `(width, height)`.
    fn dimensions(&self) -> (usize, usize);
    /// Row `v` converted to `f32` gray levels into `out` (of the image's width).
    fn row_f32(&self, v: usize, out: &mut [f32]);
}

impl PyramidSource for GrayImage {
    fn dimensions(&self) -> (usize, usize) {
        GrayImage::dimensions(self)
    }
    #[inline(always)]
    fn row_f32(&self, v: usize, out: &mut [f32]) {
        for (o, &p) in out.iter_mut().zip(self.row(v)) {
            *o = f32::from(p);
        }
    }
}

impl PyramidSource for GrayImageF32 {
    fn dimensions(&self) -> (usize, usize) {
        GrayImageF32::dimensions(self)
    }
    #[inline(always)]
    fn row_f32(&self, v: usize, out: &mut [f32]) {
        out.copy_from_slice(self.row(v));
    }
}

/// One level: the smoothed image.
#[derive(Debug, Clone, Default)]
pub(crate) struct Level {
    pub(crate) width: usize,
    pub(crate) height: usize,
    pub(crate) image: Vec<f32>,
}

/// A Gaussian pyramid: level 0 is the image smoothed by a Gaussian of variance 1, level
/// `l + 1` is level `l` filtered by `[0.05, 0.25, 0.4, 0.25, 0.05]` in both directions and
/// subsampled at the even pixels, so pixel `(u, v)` of level `l + 1` is pixel `(2u, 2v)` of
/// level `l`. Borders replicate the edge pixel. (Gradients are computed on the fly by the
/// estimator, which costs less than storing and reading them.)
///
/// ```
/// use vservo::image::GrayImage;
/// use vservo::motion::Pyramid;
/// let mut p = Pyramid::new();
/// p.build(&GrayImage::filled(100, 40, 7), 5).unwrap();
/// assert_eq!(p.level_count(), 3); // 100x40, 50x20, 25x10 (13x5 would be too small)
/// assert_eq!(p.level_dimensions(2), Some((25, 10)));
/// ```
#[derive(Debug, Clone, Default)]
pub struct Pyramid {
    levels: Vec<Level>,
    count: usize,
    row_in: Vec<f32>,
    scratch: Vec<f32>,
    row_in2: Vec<f32>,
    even: Vec<f32>,
    odd: Vec<f32>,
}

impl Pyramid {
    /// An empty pyramid; [`build`](Self::build) fills it.
    pub fn new() -> Self {
        Self::default()
    }

    /// Builds at most `levels` levels from `image` (fewer when a level would be smaller than
    /// 8 pixels on a side), reusing the buffers of the previous build.
    pub fn build(&mut self, image: &impl PyramidSource, levels: usize) -> Result<()> {
        let (w, h) = image.dimensions();
        if levels == 0 {
            return Err(Error::InvalidParameter {
                name: "pyramid levels",
                value: 0.0,
                allowed: "at least 1",
            });
        }
        if w < MIN_LEVEL_SIDE || h < MIN_LEVEL_SIDE {
            return Err(Error::SizeMismatch {
                what: "pyramid image",
                expected: format!("at least {MIN_LEVEL_SIDE}x{MIN_LEVEL_SIDE}"),
                got: format!("{w}x{h}"),
            });
        }
        let mut count = 1;
        let (mut lw, mut lh) = (w, h);
        while count < levels && lw.div_ceil(2) >= MIN_LEVEL_SIDE && lh.div_ceil(2) >= MIN_LEVEL_SIDE {
            lw = lw.div_ceil(2);
            lh = lh.div_ceil(2);
            count += 1;
        }
        if self.levels.len() < count {
            self.levels.resize_with(count, Level::default);
        }
        self.count = count;
        match Isa::detect() {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `detect` found AVX2 and FMA on this processor.
            Isa::Avx2Fma => unsafe { self.build_levels_avx2(image) },
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `detect` found AVX-512 (F, VL, BW, DQ), AVX2 and FMA.
            Isa::Avx512 => unsafe { self.build_levels_avx512(image) },
            _ => self.build_levels(image),
        }
        Ok(())
    }

    /// [`build_levels`](Self::build_levels) compiled with AVX2 and FMA (8-lane filters).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn build_levels_avx2(&mut self, image: &impl PyramidSource) {
        self.build_levels(image)
    }

    /// [`build_levels`](Self::build_levels) compiled with AVX-512 (16-lane filters).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
    unsafe fn build_levels_avx512(&mut self, image: &impl PyramidSource) {
        self.build_levels(image)
    }

    #[inline(always)]
    fn build_levels(&mut self, image: &impl PyramidSource) {
        let count = self.count;
        self.build_level0(image);
        for l in 2..count {
            let (lower, upper) = self.levels.split_at_mut(l);
            let (lower, upper) = (&lower[l - 1], &mut upper[0]);
            resize_reduced(lower, upper);
            for v2 in 0..upper.height {
                reduce_row(lower, upper, v2, &mut self.row_in, &mut self.even, &mut self.odd);
            }
        }
    }

    /// Level 0 and, interleaved with it, level 1: each row of level 1 is made as soon as the
    /// level-0 rows it needs exist, while they are still in cache.
    #[inline(always)]
    fn build_level0(&mut self, image: &impl PyramidSource) {
        let (w, h) = image.dimensions();
        let (level, upper) = self.levels.split_at_mut(1);
        let level = &mut level[0];
        level.width = w;
        level.height = h;
        level.image.resize(w * h, 0.0);
        let mut next = upper.first_mut().filter(|_| self.count > 1);
        if let Some(up) = next.as_deref_mut() {
            resize_reduced(level, up);
        }
        // Level-1 rows made so far.
        let mut reduced = 0;
        // The horizontal pass goes into a ring of RING rows (cache-resident at any width)
        // rather than a full-size scratch image, so each source row is read once and only
        // the output is written to memory; the vertical pass then takes its 7 rows from it.
        const RING: usize = 8;
        let r = GAUSS_1.len() / 2;
        self.scratch.resize(RING * w, 0.0);
        self.row_in.resize(w, 0.0);
        let mut filtered = 0; // source rows filtered so far
        for v in 0..h {
            while filtered < (v + r + 1).min(h) {
                image.row_f32(filtered, &mut self.row_in);
                let slot = filtered % RING;
                filter_row(&self.row_in, &mut self.scratch[slot * w..(slot + 1) * w], &GAUSS_1);
                filtered += 1;
            }
            let out = &mut level.image[v * w..(v + 1) * w];
            filter_column_ring(&self.scratch, w, h, v, RING, &GAUSS_1, out);
            if let Some(up) = next.as_deref_mut() {
                // Level-1 row v2 reads level-0 rows up to 2 v2 + 2 (clamped).
                while reduced < up.height && (2 * reduced + 2).min(h - 1) <= v {
                    reduce_row(level, up, reduced, &mut self.row_in2, &mut self.even, &mut self.odd);
                    reduced += 1;
                }
            }
        }
    }

    /// Number of levels built.
    pub fn level_count(&self) -> usize {
        self.count
    }

    /// `(width, height)` of level `level`, if built.
    pub fn level_dimensions(&self, level: usize) -> Option<(usize, usize)> {
        (level < self.count).then(|| (self.levels[level].width, self.levels[level].height))
    }

    /// A copy of level `level`'s smoothed image, if built.
    pub fn level_image(&self, level: usize) -> Option<GrayImageF32> {
        let l = self.levels.get(level).filter(|_| level < self.count)?;
        GrayImageF32::from_vec(l.width, l.height, l.image.clone()).ok()
    }

    pub(crate) fn level(&self, level: usize) -> &Level {
        &self.levels[level]
    }
}

/// `out[u] = Σ_j k[j] src[clamp(u + j - r)]` for a symmetric kernel: one vectorisable
/// pass over the interior (`k[r] s[u] + Σ_d k[r+d] (s[u-d] + s[u+d])`), clamped borders.
#[inline(always)]
fn filter_row<const K: usize>(src: &[f32], out: &mut [f32], k: &[f32; K]) {
    let n = src.len();
    let r = K / 2;
    let border = |u: usize| (0..K).map(|j| k[j] * src[(u + j).saturating_sub(r).min(n - 1)]).sum::<f32>();
    if n <= 2 * r {
        for (u, o) in out.iter_mut().enumerate() {
            *o = border(u);
        }
        return;
    }
    let m = n - 2 * r;
    let interior = &mut out[r..n - r];
    if K == 7 {
        // One pass over the row instead of one per tap pair (same sums, same order).
        let s = |d: usize| &src[d..d + m];
        let taps = s(0).iter().zip(s(1)).zip(s(2)).zip(s(3)).zip(s(4)).zip(s(5)).zip(s(6));
        for (o, ((((((&a3, &a2), &a1), &c), &b1), &b2), &b3)) in interior.iter_mut().zip(taps) {
            *o = k[r] * c + k[r + 1] * (a1 + b1) + k[r + 2] * (a2 + b2) + k[r + 3] * (a3 + b3);
        }
    } else {
        let c = &src[r..r + m];
        for (u, o) in interior.iter_mut().enumerate() {
            *o = k[r] * c[u];
        }
        for d in 1..=r {
            let (lo, hi) = (&src[r - d..r - d + m], &src[r + d..r + d + m]);
            for ((o, &a), &b) in interior.iter_mut().zip(lo).zip(hi) {
                *o += k[r + d] * (a + b);
            }
        }
    }
    for u in (0..r).chain(n - r..n) {
        out[u] = border(u);
    }
}

/// Row `v` of the vertical filter `k` over the rows of a ring buffer (source row `j` in
/// slot `j % ring`, borders replicated): a weighted sum of rows (symmetric kernel).
#[inline(always)]
fn filter_column_ring<const K: usize>(
    ring_rows: &[f32],
    w: usize,
    h: usize,
    v: usize,
    ring: usize,
    k: &[f32; K],
    out: &mut [f32],
) {
    let r = K / 2;
    let row = |j: isize| {
        let slot = (v as isize + j).clamp(0, h as isize - 1) as usize % ring;
        &ring_rows[slot * w..(slot + 1) * w]
    };
    if K == 7 {
        // One pass over the output row (same sums, same order).
        let taps = row(-3).iter().zip(row(-2)).zip(row(-1)).zip(row(0)).zip(row(1)).zip(row(2)).zip(row(3));
        for (o, ((((((&a3, &a2), &a1), &c), &b1), &b2), &b3)) in out.iter_mut().zip(taps) {
            *o = k[r] * c + k[r + 1] * (a1 + b1) + k[r + 2] * (a2 + b2) + k[r + 3] * (a3 + b3);
        }
        return;
    }
    for (o, &c) in out.iter_mut().zip(row(0)) {
        *o = k[r] * c;
    }
    for d in 1..=r {
        let (lo, hi) = (row(-(d as isize)), row(d as isize));
        for ((o, &a), &b) in out.iter_mut().zip(lo).zip(hi) {
            *o += k[r + d] * (a + b);
        }
    }
}

/// Sizes `upper` for the halving of `lower`.
fn resize_reduced(lower: &Level, upper: &mut Level) {
    upper.width = lower.width.div_ceil(2);
    upper.height = lower.height.div_ceil(2);
    upper.image.resize(upper.width * upper.height, 0.0);
}

/// Row `v2` of level `l + 1` from level `l`: the 5-tap filter vertically on level-`l` rows
/// `2 v2 - 2 … 2 v2 + 2` (replicated at the borders), then horizontally at the even columns
/// only. The filtered row is split into its even and odd columns (with one replicated
/// column on each side) so the horizontal sums run over contiguous, vectorisable arrays.
#[inline(always)]
fn reduce_row(
    lower: &Level,
    upper: &mut Level,
    v2: usize,
    row: &mut Vec<f32>,
    even: &mut Vec<f32>,
    odd: &mut Vec<f32>,
) {
    let (w, h) = (lower.width, lower.height);
    let w2 = upper.width;
    row.resize(w, 0.0);
    let k = REDUCE;
    let src = |j: isize| {
        let j = (2 * v2 as isize + j).clamp(0, h as isize - 1) as usize;
        &lower.image[j * w..(j + 1) * w]
    };
    let taps = src(-2).iter().zip(src(-1)).zip(src(0)).zip(src(1)).zip(src(2));
    for (o, ((((&a2, &a1), &c), &b1), &b2)) in row.iter_mut().zip(taps) {
        *o = k[2] * c + k[3] * (a1 + b1) + k[4] * (a2 + b2);
    }
    // even[j] = row[2 (j - 1)], odd[j] = row[2 (j - 1) + 1], columns clamped to the row.
    even.resize(w2 + 2, 0.0);
    odd.resize(w2 + 2, 0.0);
    let (first, last) = (row[0], row[w - 1]);
    even[0] = first;
    odd[0] = first;
    let pairs = row.chunks_exact(2);
    if let [single] = pairs.remainder() {
        even[w2] = *single;
        odd[w2] = last;
    }
    for ((e, o), pair) in even[1..].iter_mut().zip(&mut odd[1..]).zip(pairs) {
        *e = pair[0];
        *o = pair[1];
    }
    even[w2 + 1] = last;
    odd[w2 + 1] = last;
    // Output u reads columns 2u - 2 … 2u + 2: even[u], odd[u], even[u + 1], odd[u + 1],
    // even[u + 2].
    let out = &mut upper.image[v2 * w2..(v2 + 1) * w2];
    let cols = even.iter().zip(&odd[..]).zip(&even[1..]).zip(&odd[1..]).zip(&even[2..]);
    for (o, ((((&s0, &s1), &s2), &s3), &s4)) in out.iter_mut().zip(cols) {
        *o = k[2] * s2 + k[1] * (s1 + s3) + k[0] * (s0 + s4);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_preserve_constants_and_ramps() {
        let img = GrayImageF32::from_fn(40, 24, |u, v| 3.0 * u as f32 + 2.0 * v as f32 + 10.0);
        let mut p = Pyramid::new();
        p.build(&img, 3).unwrap();
        assert_eq!(p.level_count(), 2); // 40x24, 20x12 (10x6 too small)
                                        // Level 1 pixel (u, v) is level 0 pixel (2u, 2v): a ramp stays the same ramp away
                                        // from the borders (symmetric filters).
        let l1 = p.level(1);
        let at = |u: usize, v: usize| l1.image[v * l1.width + u];
        let expected = 3.0 * 2.0 * 8.0 + 2.0 * 2.0 * 5.0 + 10.0;
        assert!((at(8, 5) - expected).abs() < 1e-3, "{} vs {expected}", at(8, 5));
        let c = GrayImage::filled(30, 30, 77);
        p.build(&c, 5).unwrap();
        for l in 0..p.level_count() {
            assert!(p.level(l).image.iter().all(|&x| (x - 77.0).abs() < 1e-3));
        }
    }

    /// Straightforward separable filtering with clamped indices, one whole image at a time.
    fn reference_filter(img: &[f32], w: usize, h: usize, k: &[f32]) -> Vec<f32> {
        let r = (k.len() / 2) as isize;
        let at = |u: isize, v: isize, src: &[f32]| {
            src[v.clamp(0, h as isize - 1) as usize * w + u.clamp(0, w as isize - 1) as usize]
        };
        let horizontal: Vec<f32> = (0..w * h)
            .map(|i| {
                (0..k.len())
                    .map(|j| k[j] * at((i % w) as isize + j as isize - r, (i / w) as isize, img))
                    .sum()
            })
            .collect();
        (0..w * h)
            .map(|i| {
                (0..k.len())
                    .map(|j| k[j] * at((i % w) as isize, (i / w) as isize + j as isize - r, &horizontal))
                    .sum()
            })
            .collect()
    }

    /// Every level against the plain definition (Gaussian, then 5-tap filter and even-pixel
    /// subsampling), on odd and even sizes, both instruction sets when the processor has AVX2.
    #[test]
    fn levels_match_the_definition() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        for (w, h) in [(37, 29), (64, 40)] {
            let img = GrayImageF32::from_fn(w, h, |_, _| rng.gen_range(0.0..255.0));
            let mut expected = reference_filter(img.as_slice(), w, h, &GAUSS_1);
            let mut p = Pyramid::new();
            p.build(&img, 3).unwrap();
            let mut plain = Pyramid::new();
            plain.count = p.count;
            plain.levels.resize_with(p.count, Level::default);
            plain.build_levels(&img);
            let (mut lw, mut lh) = (w, h);
            for l in 0..p.level_count() {
                for pyramid in [&p, &plain] {
                    let got = &pyramid.level(l).image;
                    assert_eq!(got.len(), expected.len());
                    let err = got.iter().zip(&expected).map(|(a, b)| (a - b).abs()).fold(0.0, f32::max);
                    assert!(err < 1e-3, "{w}x{h} level {l}: {err}");
                }
                let filtered = reference_filter(&expected, lw, lh, &REDUCE);
                let (w2, h2) = (lw.div_ceil(2), lh.div_ceil(2));
                expected = (0..w2 * h2).map(|i| filtered[(i / w2) * 2 * lw + (i % w2) * 2]).collect();
                (lw, lh) = (w2, h2);
            }
        }
    }

    #[test]
    fn rejects_tiny_images() {
        assert!(Pyramid::new().build(&GrayImage::new(5, 50), 3).is_err());
        assert!(Pyramid::new().build(&GrayImage::new(50, 50), 0).is_err());
    }
}

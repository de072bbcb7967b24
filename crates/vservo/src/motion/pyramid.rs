//! Gaussian pyramids for the motion estimator, built rows-first (every pass streams whole
//! rows, so the build is cache-friendly at any image size) into buffers that are reused
//! from one frame to the next.

use crate::error::{Error, Result};
use crate::image::{GrayImage, GrayImageF32};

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
        self.build_level0(image);
        for l in 1..count {
            let (lower, upper) = self.levels.split_at_mut(l);
            reduce(&lower[l - 1], &mut upper[0], &mut self.row_in);
        }
        Ok(())
    }

    fn build_level0(&mut self, image: &impl PyramidSource) {
        let (w, h) = image.dimensions();
        let level = &mut self.levels[0];
        level.width = w;
        level.height = h;
        level.image.resize(w * h, 0.0);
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
    let c = &src[r..r + m];
    let interior = &mut out[r..n - r];
    for (u, o) in interior.iter_mut().enumerate() {
        *o = k[r] * c[u];
    }
    for d in 1..=r {
        let (lo, hi) = (&src[r - d..r - d + m], &src[r + d..r + d + m]);
        for ((o, &a), &b) in interior.iter_mut().zip(lo).zip(hi) {
            *o += k[r + d] * (a + b);
        }
    }
    for u in (0..r).chain(n - r..n) {
        out[u] = border(u);
    }
}

/// Row `v` of the vertical filtering of `src` (`w × h`) into `out`: a weighted sum of rows
/// (symmetric kernel, clamped rows), one streaming pass per tap pair.
fn filter_column_into<const K: usize>(
    src: &[f32],
    w: usize,
    h: usize,
    v: usize,
    k: &[f32; K],
    out: &mut [f32],
) {
    let r = K / 2;
    let row = |j: isize| {
        let j = (v as isize + j).clamp(0, h as isize - 1) as usize;
        &src[j * w..(j + 1) * w]
    };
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

/// Level `l + 1` from level `l`: 5-tap filter and even-pixel subsampling. Vertical first,
/// on the even rows only (streaming rows), then horizontal at the even columns only.
/// Row `v` of the vertical filter `k` over the rows of a ring buffer (source row `j` in
/// slot `j % ring`, borders replicated): the same sums, in the same order, as
/// [`filter_column_into`] over the whole image.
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

fn reduce(lower: &Level, upper: &mut Level, row: &mut Vec<f32>) {
    let (w, h) = (lower.width, lower.height);
    let (w2, h2) = (w.div_ceil(2), h.div_ceil(2));
    upper.width = w2;
    upper.height = h2;
    upper.image.resize(w2 * h2, 0.0);
    row.resize(w + 4, 0.0);
    let k = REDUCE;
    for v2 in 0..h2 {
        // Vertical pass into the padded row buffer (2 replicated pixels on each side).
        filter_column_into(&lower.image, w, h, 2 * v2, &REDUCE, &mut row[2..w + 2]);
        let (first, last) = (row[2], row[w + 1]);
        row[0] = first;
        row[1] = first;
        row[w + 2] = last;
        row[w + 3] = last;
        let out = &mut upper.image[v2 * w2..(v2 + 1) * w2];
        // Output u reads padded positions 2u .. 2u + 4.
        for (u, o) in out.iter_mut().enumerate() {
            let s = &row[2 * u..2 * u + 5];
            *o = k[2] * s[2] + k[1] * (s[1] + s[3]) + k[0] * (s[0] + s[4]);
        }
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

    #[test]
    fn rejects_tiny_images() {
        assert!(Pyramid::new().build(&GrayImage::new(5, 50), 3).is_err());
        assert!(Pyramid::new().build(&GrayImage::new(50, 50), 0).is_err());
    }
}

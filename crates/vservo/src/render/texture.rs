//! Gray textures with their mipmap pyramid, and the built-in procedural texture.
//!
//! # Texture coordinates
//!
//! A texture of `W × H` texels is addressed by continuous coordinates `(s, t)` in texels of
//! level 0: `s` along the columns (left to right in the source image), `t` along the rows
//! (top to bottom), **texel centres at integers**, like pixels in [`crate::camera`]. The
//! texture therefore covers `[-0.5, W - 0.5] × [-0.5, H - 0.5]`: its outer edge is at the
//! half-integers. Level `l` (width `W_l`) is addressed with `s_l = (s + 0.5) W_l / W - 0.5`,
//! so every level covers the same square; odd sizes drop their last row or column when
//! halved, which moves that level's content by at most half a texel of the level.

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::error::{positive, Error, Result};
use crate::image::{GrayImage, GrayImageF32};

/// Largest texture side, in texels (texel coordinates are sampled in 16.16 fixed point).
pub const MAX_SIZE: usize = 16384;

/// What a sample outside `[-0.5, W - 0.5]` reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Addressing {
    /// The nearest edge texel (finite patches: no bleeding of the opposite edge).
    Clamp,
    /// The texture repeats with period `W × H` (infinite planes, tiled).
    Repeat,
}

/// A gray texture (gray levels 0-255 as `f32`) with its mipmap pyramid.
///
/// Level 0 is the source; level `l + 1` is the 2×2 box average of level `l`, down to 1×1.
/// The box pyramid keeps the mean gray level at every level, which is what stops a
/// minified texture from shimmering (see [`super::renderer`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Texture {
    levels: Vec<GrayImageF32>,
    /// `(W_l / W, H_l / H)` per level.
    scales: Vec<(f64, f64)>,
    /// `(1 / W, 1 / H)`.
    inverse_size: (f64, f64),
    /// `(W, H)` as floats (integer-to-float conversions are not free in the pixel loop).
    size: (f64, f64),
    /// The levels with a border per addressing (`[clamp, repeat]`), for the renderer.
    padded: [Vec<PaddedLevel>; 2],
    /// `level_count - 1` as a float.
    max_lod: f32,
}

/// A mipmap level with a border of 1 texel before and 2 after on both axes, filled as the
/// addressing reads outside the level (edge texel or wrapped), so that a bilinear sample
/// reads 2×2 neighbours with neither clamping nor wrapping of indices.
#[derive(Debug, Clone, PartialEq)]
struct PaddedLevel {
    /// Row-major, `stride = W_l + 3` columns; texel `(x, y)` at `(y + 1) stride + x + 1`.
    data: Vec<f32>,
    /// `u32` so that `stride + 2` provably cannot overflow (fewer bounds checks).
    stride: u32,
    /// `W_l`, `H_l`.
    size: (i32, i32),
    /// `(W_l / W, H_l / H)`.
    scale: (f64, f64),
}

impl PaddedLevel {
    fn new(level: &GrayImageF32, scale: (f64, f64), addressing: Addressing) -> Self {
        let (w, h) = level.dimensions();
        let (wi, hi) = (w as isize, h as isize);
        let index = |x: isize, n: isize| match addressing {
            Addressing::Clamp => x.clamp(0, n - 1) as usize,
            Addressing::Repeat => x.rem_euclid(n) as usize,
        };
        let mut data = Vec::with_capacity((w + 3) * (h + 3));
        for y in -1..hi + 2 {
            for x in -1..wi + 2 {
                data.push(level.at(index(x, wi), index(y, hi)));
            }
        }
        Self { data, stride: (w + 3) as u32, size: (w as i32, h as i32), scale }
    }

    /// Bilinear sample at shifted level-0 coordinates (see [`bilinear`], same arithmetic).
    #[inline(always)]
    fn bilinear(&self, s: f64, t: f64) -> f32 {
        // to_fixed(x - 1/2) with the 1/2 folded into the magic constant (exact: its ulp is
        // 2^-16): one addition instead of two.
        let fs = ((s * self.scale.0 + (FIXED_MAGIC - 0.5)).to_bits() as u32) as i32;
        let ft = ((t * self.scale.1 + (FIXED_MAGIC - 0.5)).to_bits() as u32) as i32;
        // Wrapped or clamped coordinates put i in [-1, W_l]; the bound only guards rounding
        // (max/min rather than clamp, which checks its bounds' order at run time).
        let i = (fs >> 16).max(-1).min(self.size.0);
        let j = (ft >> 16).max(-1).min(self.size.1);
        const INV: f32 = 1.0 / 65536.0;
        let (a, b) = ((fs & 0xffff) as f32 * INV, (ft & 0xffff) as f32 * INV);
        let stride = self.stride as usize;
        let k = (j + 1) as usize * stride + (i + 1) as usize;
        let quad = &self.data[k..k + stride + 2];
        let top = quad[0] + a * (quad[1] - quad[0]);
        let bottom = quad[stride] + a * (quad[stride + 1] - quad[stride]);
        top + b * (bottom - top)
    }
}

impl Texture {
    /// A texture from an 8-bit gray image (decode files in the caller; the library reads none).
    ///
    /// Refuses an empty image.
    pub fn from_image(image: &GrayImage) -> Result<Self> {
        Self::from_f32(image.to_f32())
    }

    /// A texture from `f32` gray levels; refuses an empty image, one larger than
    /// [`MAX_SIZE`] on a side, or non-finite levels.
    pub fn from_f32(image: GrayImageF32) -> Result<Self> {
        let (w, h) = image.dimensions();
        if w == 0 || h == 0 || w > MAX_SIZE || h > MAX_SIZE {
            return Err(Error::SizeMismatch {
                what: "texture image",
                expected: format!("1x1 to {MAX_SIZE}x{MAX_SIZE}"),
                got: format!("{w}x{h}"),
            });
        }
        if let Some(&bad) = image.as_slice().iter().find(|p| !p.is_finite()) {
            return Err(Error::InvalidParameter {
                name: "texture gray level",
                value: f64::from(bad),
                allowed: "a finite number",
            });
        }
        let mut levels = vec![image];
        loop {
            let last = levels.last().expect("at least level 0");
            let (w, h) = last.dimensions();
            if w == 1 && h == 1 {
                break;
            }
            let next = downsample(last);
            levels.push(next);
        }
        let scales: Vec<(f64, f64)> =
            levels.iter().map(|l| (l.width() as f64 / w as f64, l.height() as f64 / h as f64)).collect();
        let padded = [Addressing::Clamp, Addressing::Repeat].map(|addressing| {
            levels.iter().zip(&scales).map(|(l, &scale)| PaddedLevel::new(l, scale, addressing)).collect()
        });
        Ok(Self {
            max_lod: (levels.len() - 1) as f32,
            padded,
            levels,
            scales,
            inverse_size: (1.0 / w as f64, 1.0 / h as f64),
            size: (w as f64, h as f64),
        })
    }

    /// The built-in procedural texture: seeded band-limited noise, `size × size` texels.
    ///
    /// White Gaussian noise (ChaCha8 from `seed`) filtered by a circular Gaussian of standard
    /// deviation `correlation` texels, then scaled to mean 128 and standard deviation
    /// `contrast` gray levels and clamped to 0-255. Its spectrum is the Gaussian
    /// `exp(-2 (π σ f)²)`: band-limited in practice (down 40 dB at `f = 0.55 / σ`). The
    /// filter wraps around, so the texture tiles without seams on an infinite plane.
    ///
    /// ```
    /// use vservo::render::Texture;
    /// let tex = Texture::noise(7, 64, 2.0, 40.0).unwrap();
    /// assert_eq!((tex.width(), tex.height(), tex.level_count()), (64, 64, 7));
    /// assert!((tex.mean() - 128.0).abs() < 2.0);
    /// ```
    pub fn noise(seed: u64, size: usize, correlation: f64, contrast: f64) -> Result<Self> {
        positive("noise correlation length", correlation)?;
        positive("noise contrast", contrast)?;
        if size == 0 || size > MAX_SIZE {
            return Err(Error::InvalidParameter {
                name: "noise texture size",
                value: size as f64,
                allowed: "1 to MAX_SIZE texels",
            });
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let white: Vec<f64> = (0..size * size).map(|_| StandardNormal.sample(&mut rng)).collect();
        let field = DMatrix::from_vec(size, size, white);
        let radius = (3.0 * correlation).ceil() as isize;
        let kernel: Vec<f64> =
            (-radius..=radius).map(|k| (-0.5 * (k as f64 / correlation).powi(2)).exp()).collect();
        let norm: f64 = kernel.iter().sum();
        let kernel: Vec<f64> = kernel.iter().map(|k| k / norm).collect();
        let n = size as isize;
        // Separable circular convolution: columns of the DMatrix first, then rows.
        let blur = |m: &DMatrix<f64>, along_rows: bool| {
            DMatrix::from_fn(size, size, |i, j| {
                kernel
                    .iter()
                    .enumerate()
                    .map(|(k, w)| {
                        let d = k as isize - radius;
                        if along_rows {
                            w * m[((i as isize + d).rem_euclid(n) as usize, j)]
                        } else {
                            w * m[(i, (j as isize + d).rem_euclid(n) as usize)]
                        }
                    })
                    .sum::<f64>()
            })
        };
        let smooth = blur(&blur(&field, true), false);
        let mean = smooth.mean();
        let var = smooth.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (size * size) as f64;
        let scale = if var > 0.0 { contrast / var.sqrt() } else { 0.0 };
        // DMatrix is column-major; (i, j) = (row, column).
        let image = GrayImageF32::from_fn(size, size, |u, v| {
            (128.0 + scale * (smooth[(v, u)] - mean)).clamp(0.0, 255.0) as f32
        });
        Self::from_f32(image)
    }

    /// Width of level 0, in texels.
    pub fn width(&self) -> usize {
        self.levels[0].width()
    }
    /// Height of level 0, in texels.
    pub fn height(&self) -> usize {
        self.levels[0].height()
    }
    /// Number of mipmap levels (level 0 to 1×1).
    pub fn level_count(&self) -> usize {
        self.levels.len()
    }
    /// Mipmap level `l` (0 is the source), or `None` past the last.
    pub fn level(&self, l: usize) -> Option<&GrayImageF32> {
        self.levels.get(l)
    }
    /// Mean gray level of the source (and, up to odd-size trimming, of every level).
    pub fn mean(&self) -> f64 {
        let d = self.levels[0].as_slice();
        d.iter().map(|&x| f64::from(x)).sum::<f64>() / d.len() as f64
    }

    /// Bilinear sample of level `level` (clamped to the last) at level-0 coordinates `(s, t)`.
    ///
    /// With `(s_l, t_l)` the level's coordinates, `i = ⌊s_l⌋`, `a = s_l - i` (same for `t`):
    /// `T = (1-a)(1-b) T[i,j] + a(1-b) T[i+1,j] + (1-a) b T[i,j+1] + a b T[i+1,j+1]`.
    /// The coordinates are rounded to 1/65536 texel (16.16 fixed point by a float addition
    /// instead of a floor or a float-to-int conversion: this is the renderer's innermost
    /// operation).
    #[inline]
    pub fn sample_bilinear(&self, level: usize, s: f64, t: f64, addressing: Addressing) -> f32 {
        let (s, t) = self.shifted(s, t, addressing);
        self.bilinear_shifted(level, s, t, addressing)
    }

    /// `(s + 1/2, t + 1/2)`, wrapped into `[0, W) × [0, H)` (repeat) or clamped to
    /// `[-1/2, W + 1/2]` (clamp), so the fixed-point conversion cannot overflow.
    #[inline(always)]
    fn shifted(&self, s: f64, t: f64, addressing: Addressing) -> (f64, f64) {
        let (s, t) = (s + 0.5, t + 0.5);
        let (w, h) = self.size;
        match addressing {
            Addressing::Clamp => (s.clamp(-0.5, w + 0.5), t.clamp(-0.5, h + 0.5)),
            Addressing::Repeat => (wrap(s, w, self.inverse_size.0), wrap(t, h, self.inverse_size.1)),
        }
    }

    #[inline(always)]
    fn bilinear_shifted(&self, level: usize, s: f64, t: f64, addressing: Addressing) -> f32 {
        let level = level.min(self.levels.len() - 1);
        bilinear(&self.levels[level], self.scales[level], s, t, addressing)
    }

    /// Trilinear sample: linear blend of the bilinear samples of levels `⌊lod⌋` and
    /// `⌊lod⌋ + 1`, `lod` clamped to `[0, level_count - 1]` (0 and below: pure bilinear).
    #[inline]
    pub fn sample_trilinear(&self, s: f64, t: f64, lod: f32, addressing: Addressing) -> f32 {
        match addressing {
            Addressing::Clamp => self.trilinear::<false>(s, t, lod),
            Addressing::Repeat => self.trilinear::<true>(s, t, lod),
        }
    }

    /// [`Texture::sample_trilinear`] with the addressing fixed at compile time (`REPEAT`).
    #[inline(always)]
    fn trilinear<const REPEAT: bool>(&self, s: f64, t: f64, lod: f32) -> f32 {
        let addressing = if REPEAT { Addressing::Repeat } else { Addressing::Clamp };
        let max = self.max_lod;
        let lod = if lod > 0.0 {
            if lod < max {
                lod
            } else {
                max
            }
        } else {
            0.0
        };
        // ⌊lod⌋ and its fraction (to 1/65536) without a float-to-int conversion: adding
        // 1.5 · 2^7 leaves round(65536 lod) in the low mantissa bits (0 <= lod < 64).
        let fixed = (lod + 192.0).to_bits() & 0x003f_ffff;
        let l0 = (fixed >> 16) as usize;
        let frac = (fixed & 0xffff) as f32 * (1.0 / 65536.0);
        let (s, t) = self.shifted(s, t, addressing);
        let padded = &self.padded[usize::from(REPEAT)];
        let a = padded[l0].bilinear(s, t);
        if frac == 0.0 {
            a
        } else {
            let b = padded[l0 + 1].bilinear(s, t);
            a + frac * (b - a)
        }
    }
}

/// One padded mipmap level as the block sampler of [`super::span`] reads it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct LevelView<'a> {
    /// Row-major texels with the border of [`PaddedLevel`]: texel `(x, y)` at
    /// `(y + 1) stride + x + 1`.
    pub data: &'a [f32],
    /// Columns of `data`, `W_l + 3`.
    pub stride: usize,
    /// `(W_l, H_l)` as floats.
    pub size: (f32, f32),
}

impl Texture {
    /// Padded level `level` (the last if past it) for the addressing `REPEAT`.
    #[inline]
    pub(crate) fn level_view<const REPEAT: bool>(&self, level: usize) -> LevelView<'_> {
        let levels = &self.padded[usize::from(REPEAT)];
        let l = &levels[level.min(levels.len() - 1)];
        LevelView { data: &l.data, stride: l.stride as usize, size: (l.size.0 as f32, l.size.1 as f32) }
    }

    /// `(W, H)` and `(1 / W, 1 / H)` of level 0.
    #[inline]
    pub(crate) fn size_and_inverse(&self) -> ((f64, f64), (f64, f64)) {
        (self.size, self.inverse_size)
    }

    /// The last level's index, `level_count - 1`, as a float.
    #[inline]
    pub(crate) fn max_lod(&self) -> f32 {
        self.max_lod
    }
}

/// The 2×2 box average of `img` (sizes halved, floor, at least 1).
fn downsample(img: &GrayImageF32) -> GrayImageF32 {
    let (w, h) = img.dimensions();
    let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
    GrayImageF32::from_fn(nw, nh, |i, j| {
        let (x0, x1) = ((2 * i).min(w - 1), (2 * i + 1).min(w - 1));
        let (y0, y1) = ((2 * j).min(h - 1), (2 * j + 1).min(h - 1));
        0.25 * (img.at(x0, y0) + img.at(x1, y0) + img.at(x0, y1) + img.at(x1, y1))
    })
}

/// `1.5 · 2^36`: `x + FIXED_MAGIC` for `|x| < 2^35` has `round(65536 x)` in the low 32 bits
/// of its representation (16.16 fixed point without the saturating float-to-int conversion).
const FIXED_MAGIC: f64 = 1.5 * (1u64 << 36) as f64;

/// `round(65536 x)` for `|x| < 2^15` (see [`FIXED_MAGIC`]).
#[inline(always)]
fn to_fixed(x: f64) -> i32 {
    (x + FIXED_MAGIC).to_bits() as u32 as i32
}

/// `1.5 · 2^52`: `(x + ROUND_MAGIC) - ROUND_MAGIC` is `x` rounded to an integer (`|x| < 2^51`).
const ROUND_MAGIC: f64 = 1.5 * (1u64 << 52) as f64;

/// Bilinear sample of one level at shifted level-0 coordinates `(s + 1/2, t + 1/2)`
/// (see [`Texture::shifted`]); `scale` is `(W_l / W, H_l / H)`.
#[inline(always)]
fn bilinear(img: &GrayImageF32, (sx, sy): (f64, f64), s: f64, t: f64, addressing: Addressing) -> f32 {
    let (w, h) = img.dimensions();
    // Level coordinates s_l = (s + 1/2) W_l / W - 1/2, in 16.16 fixed point (s is wrapped or
    // clamped, so |s_l| <= MAX_SIZE + 1); the arithmetic shift is the floor, negative values
    // included.
    let fs = to_fixed(s * sx - 0.5);
    let ft = to_fixed(t * sy - 0.5);
    let (i, j) = (fs >> 16, ft >> 16);
    const INV: f32 = 1.0 / 65536.0;
    let (a, b) = ((fs & 0xffff) as f32 * INV, (ft & 0xffff) as f32 * INV);
    let (wi, hi) = (w as i32, h as i32);
    let (x0, x1, y0, y1) = match addressing {
        Addressing::Clamp => {
            (i.clamp(0, wi - 1), (i + 1).clamp(0, wi - 1), j.clamp(0, hi - 1), (j + 1).clamp(0, hi - 1))
        }
        Addressing::Repeat => {
            // Wrapped coordinates put `i` in [-1, w - 1].
            let x0 = if i < 0 { i + wi } else { i.min(wi - 1) };
            let y0 = if j < 0 { j + hi } else { j.min(hi - 1) };
            let x1 = if x0 + 1 >= wi { 0 } else { x0 + 1 };
            let y1 = if y0 + 1 >= hi { 0 } else { y0 + 1 };
            (x0, x1, y0, y1)
        }
    };
    let data = img.as_slice();
    let (r0, r1) = (y0 as usize * w, y1 as usize * w);
    let (x0, x1) = (x0 as usize, x1 as usize);
    let top = data[r0 + x0] + a * (data[r0 + x1] - data[r0 + x0]);
    let bottom = data[r1 + x0] + a * (data[r1 + x1] - data[r1 + x0]);
    top + b * (bottom - top)
}

/// `s` brought into `[0, n)` (period `n`, `inv_n = 1 / n`); far-off values (beyond 2^51 periods)
/// end up anywhere in range, which only happens where the texture is minified to its mean.
#[inline(always)]
fn wrap(s: f64, n: f64, inv_n: f64) -> f64 {
    let k = s * inv_n;
    let mut i = (k + ROUND_MAGIC) - ROUND_MAGIC;
    if i > k {
        i -= 1.0;
    }
    let r = s - i * n;
    if (0.0..n).contains(&r) {
        r
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pyramid_keeps_the_mean_and_bilinear_hits_texel_centres() {
        let img = GrayImage::from_fn(16, 8, |u, v| ((u * 37 + v * 11) % 256) as u8);
        let tex = Texture::from_image(&img).unwrap();
        assert_eq!(tex.level_count(), 5); // 16x8, 8x4, 4x2, 2x1, 1x1
        for l in 0..tex.level_count() {
            let lvl = tex.level(l).unwrap();
            let m = lvl.as_slice().iter().map(|&x| f64::from(x)).sum::<f64>() / lvl.as_slice().len() as f64;
            assert!((m - tex.mean()).abs() < 1e-3, "level {l} mean {m} vs {}", tex.mean());
        }
        assert_eq!(tex.sample_bilinear(0, 3.0, 5.0, Addressing::Clamp), f32::from(img.at(3, 5)));
        let mid = tex.sample_bilinear(0, 3.5, 5.0, Addressing::Clamp);
        assert_eq!(mid, 0.5 * (f32::from(img.at(3, 5)) + f32::from(img.at(4, 5))));
        // Repeat wraps the last column onto the first.
        let wrap = tex.sample_bilinear(0, 15.5, 0.0, Addressing::Repeat);
        assert_eq!(wrap, 0.5 * (f32::from(img.at(15, 0)) + f32::from(img.at(0, 0))));
        // At the outer edge, clamp reads the edge texel.
        assert_eq!(tex.sample_bilinear(0, -0.5, 0.0, Addressing::Clamp), f32::from(img.at(0, 0)));
    }

    #[test]
    fn noise_is_seeded_and_band_limited() {
        let a = Texture::noise(3, 64, 2.0, 40.0).unwrap();
        let b = Texture::noise(3, 64, 2.0, 40.0).unwrap();
        let c = Texture::noise(4, 64, 2.0, 40.0).unwrap();
        assert_eq!(a, b);
        assert_ne!(a, c);
        let l0 = a.level(0).unwrap();
        // Neighbouring texels are strongly correlated (σ = 2 texels: ρ(1) = exp(-1/16) ≈ 0.94).
        let (mut num, mut den) = (0.0, 0.0);
        for v in 0..64 {
            for u in 0..64 {
                let x = f64::from(l0.at(u, v)) - 128.0;
                let y = f64::from(l0.at((u + 1) % 64, v)) - 128.0;
                num += x * y;
                den += x * x;
            }
        }
        assert!(num / den > 0.85, "lag-1 correlation {}", num / den);
        assert!(Texture::noise(3, 0, 2.0, 40.0).is_err());
        assert!(Texture::noise(3, 64, f64::NAN, 40.0).is_err());
    }
}

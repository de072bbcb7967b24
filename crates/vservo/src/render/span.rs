//! Texture sampling of a row span (the pixels of one image row that one patch wins), in
//! blocks of [`BLOCK`] pixels.
//!
//! Each block goes through short loops over fixed-size arrays, which the compiler
//! vectorises (SSE2 baseline: 4 `f32` lanes), with only the texel reads scalar:
//!
//! 1. **geometry** (`f32`, see [`Homography`]): normalised texture coordinates
//!    `x = (s + 1/2) / W = (x0 + x1 u) / (q0 + q1 u)` (one division a pixel), the whole
//!    texture periods of the block's first pixel taken out in `f64` first so that `f32` is
//!    accurate, reduced to `[0, 1]` (repeat); and the level of detail `λ = ½ log2 ρ²` from
//!    the exact ray-differential footprint ([`Footprint`]: numerators constant or linear
//!    along a row), unless a bound shows the whole block magnified;
//! 2. **runs of one level pair**: consecutive pixels with the same `⌊λ⌋` (the footprint
//!    varies slowly along a row, so runs are long) share their mipmap levels, so the level
//!    sizes are constants of the loops below;
//! 3. per run and level: the texel index of the 2×2 neighbourhood and the bilinear weights,
//!    a scalar **gather** of the two texel pairs, then the bilinear and trilinear
//!    **interpolation**, vectorised.
//!
//! The interpolation formulas and level coordinates are those of
//! [`Texture::sample_trilinear`]; the weights are `f32` instead of 16.16 fixed point and
//! the coordinates `f32` (see [`Homography`] for their error), so a pixel differs from the
//! per-pixel reference by at most one gray level (checked by the renderer's tests). The
//! bilinear-only filter keeps `f64` coordinates ([`exact_coordinates`]).

use super::texture::{LevelView, Texture};
use crate::motion::estimator::Isa;

/// Pixels a block: enough that the per-block overhead is small (a 256-pixel row is one
/// block; 128 costs 1.3 more instructions a pixel on the bench scene), small enough that
/// the block's arrays (about 18 KB) stay in L1.
const BLOCK: usize = 256;

/// `1.5 · 2^52`: `(x + ROUND_MAGIC) - ROUND_MAGIC` is `x` rounded to an integer (`|x| < 2^51`).
const ROUND_MAGIC: f64 = 1.5 * (1u64 << 52) as f64;

/// `1.5 · 2^23`: `x + ROUND_MAGIC_F32` is `x` rounded to an integer for `|x| < 2^22`, and
/// its bit pattern minus this constant's is that integer (a vectorisable float-to-int).
const ROUND_MAGIC_F32: f32 = 12_582_912.0;

/// Samples the texture for the pixels `u0..u0 + out.len()` of the row whose homography
/// terms are `row = M (0, v, 1)` (all of them see the patch), specialised to the
/// addressing (`REPEAT`) and the filter (`TRILINEAR`; otherwise bilinear on level 0), with
/// the loops compiled for the instruction set `isa` (which must come from [`Isa::detect`]).
///
/// The three builds are the same Rust code: Rust never contracts a multiplication and an
/// addition into an FMA, so the wider registers change the speed, not one bit of a sample
/// (a test checks it on every instruction set this processor has).
#[inline]
pub(super) fn sample_span<const REPEAT: bool, const TRILINEAR: bool>(
    isa: Isa,
    m: &[f64; 9],
    row: [f64; 3],
    texture: &Texture,
    u0: usize,
    out: &mut [f32],
    scratch: &mut SpanScratch,
) {
    match isa {
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx2Fma` is only ever produced by `Isa::detect` on a processor that
        // has AVX2 and FMA.
        Isa::Avx2Fma => unsafe { sample_span_avx2::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only ever produced by `Isa::detect` on a processor that
        // has the features `sample_span_avx512` enables.
        Isa::Avx512 => unsafe { sample_span_avx512::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch) },
        _ => sample_span_baseline::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch),
    }
}

/// [`sample_span_body`] for the compile target's instruction set (SSE2 on x86-64).
#[inline(never)]
fn sample_span_baseline<const REPEAT: bool, const TRILINEAR: bool>(
    m: &[f64; 9],
    row: [f64; 3],
    texture: &Texture,
    u0: usize,
    out: &mut [f32],
    scratch: &mut SpanScratch,
) {
    sample_span_body::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch)
}

/// [`sample_span_body`] compiled with AVX2 and FMA (8 lanes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn sample_span_avx2<const REPEAT: bool, const TRILINEAR: bool>(
    m: &[f64; 9],
    row: [f64; 3],
    texture: &Texture,
    u0: usize,
    out: &mut [f32],
    scratch: &mut SpanScratch,
) {
    sample_span_body::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch)
}

/// [`sample_span_body`] compiled with AVX-512 (16 lanes, 32 registers).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn sample_span_avx512<const REPEAT: bool, const TRILINEAR: bool>(
    m: &[f64; 9],
    row: [f64; 3],
    texture: &Texture,
    u0: usize,
    out: &mut [f32],
    scratch: &mut SpanScratch,
) {
    sample_span_body::<REPEAT, TRILINEAR>(m, row, texture, u0, out, scratch)
}

/// The body of [`sample_span`], inlined into each instruction set's build.
#[inline(always)]
fn sample_span_body<const REPEAT: bool, const TRILINEAR: bool>(
    m: &[f64; 9],
    row: [f64; 3],
    texture: &Texture,
    u0: usize,
    out: &mut [f32],
    scratch: &mut SpanScratch,
) {
    let max_lod = texture.max_lod();
    let level0 = texture.level_view::<REPEAT>(0);
    let (_, (inv_w, inv_h)) = texture.size_and_inverse();
    // Normalised coordinates x = (s + 1/2) / W, y = (t + 1/2) / H: the rows of M scaled
    // so that x = (x0 + x1 u) / (q0 + q1 u), likewise y.
    let [r0, r1, r2] = row;
    let x_row = ((r0 + 0.5 * r2) * inv_w, (m[0] + 0.5 * m[6]) * inv_w);
    let y_row = ((r1 + 0.5 * r2) * inv_h, (m[3] + 0.5 * m[6]) * inv_h);
    for (b, chunk) in out.chunks_mut(BLOCK).enumerate() {
        let n = chunk.len();
        let start = (u0 + b * BLOCK) as f64;
        if !TRILINEAR {
            let q = (r2 + m[6] * start, m[6]);
            let x = (x_row.0 + x_row.1 * start, x_row.1);
            let y = (y_row.0 + y_row.1 * start, y_row.1);
            exact_coordinates::<REPEAT>([x, y, q], &mut scratch.geometry, n);
            bilinear(&level0, &scratch.geometry, 0, chunk, &mut scratch.sample);
            continue;
        }
        let homography = Homography::new::<REPEAT>(x_row, y_row, (r2, m[6]), start);
        let footprint = Footprint::new(m, row, start);
        if footprint.magnified(r2 + m[6] * start, m[6], n) {
            coordinates::<REPEAT>(&homography, &mut scratch.geometry, n);
            bilinear(&level0, &scratch.geometry, 0, chunk, &mut scratch.sample);
            continue;
        }
        coordinates_and_level_of_detail::<REPEAT>(&homography, &footprint, max_lod, &mut scratch.geometry, n);
        let key = &scratch.geometry.key;
        let mut a = 0;
        while a < n {
            let level = key[a];
            let e = a + run_length(&key[a..n], level);
            let out = &mut chunk[a..e];
            if level < 0.0 {
                bilinear(&level0, &scratch.geometry, a, out, &mut scratch.sample);
            } else if level >= max_lod {
                let view = texture.level_view::<REPEAT>(level as usize);
                bilinear(&view, &scratch.geometry, a, out, &mut scratch.sample);
            } else {
                let lower = texture.level_view::<REPEAT>(level as usize);
                let upper = texture.level_view::<REPEAT>(level as usize + 1);
                let (g, w0, w1) = (&scratch.geometry, &mut scratch.sample, &mut scratch.upper);
                trilinear([lower, upper], level, g, a, out, w0, w1);
            }
            a = e;
        }
    }
}

/// How many leading elements of `values` equal `value`; 16 at a time without branches
/// first (the usual case is a whole block or row of one value).
#[inline(always)]
pub(super) fn run_length<T: Copy + PartialEq>(values: &[T], value: T) -> usize {
    let mut n = 0;
    for chunk in values.chunks_exact(16) {
        if chunk.iter().fold(true, |all, &x| all & (x == value)) {
            n += 16;
        } else {
            break;
        }
    }
    n + values[n..].iter().take_while(|&&x| x == value).count()
}

/// Per-pixel arrays of one block, kept by the renderer (not zeroed a block or a span).
#[derive(Debug, Clone)]
pub(super) struct SpanScratch {
    geometry: Geometry,
    sample: SampleScratch,
    /// The upper level's arrays of a trilinear run.
    upper: SampleScratch,
}

impl Default for SpanScratch {
    fn default() -> Self {
        Self {
            geometry: Geometry { x: [0.0; BLOCK], y: [0.0; BLOCK], lod: [0.0; BLOCK], key: [0.0; BLOCK] },
            sample: SampleScratch::new(),
            upper: SampleScratch::new(),
        }
    }
}

/// Steps 1 and 2 of a block: normalised coordinates, level of detail and run key.
#[derive(Debug, Clone)]
struct Geometry {
    x: [f32; BLOCK],
    y: [f32; BLOCK],
    lod: [f32; BLOCK],
    key: [f32; BLOCK],
}

/// Step 3's arrays.
#[derive(Debug, Clone)]
struct SampleScratch {
    index: [u32; BLOCK],
    ws: [f32; BLOCK],
    wt: [f32; BLOCK],
    top: [[f32; 2]; BLOCK],
    bottom: [[f32; 2]; BLOCK],
}

impl SampleScratch {
    fn new() -> Self {
        Self {
            index: [0; BLOCK],
            ws: [0.0; BLOCK],
            wt: [0.0; BLOCK],
            top: [[0.0; 2]; BLOCK],
            bottom: [[0.0; 2]; BLOCK],
        }
    }

    /// Pixel `k`'s bilinear sample from its gathered texels and weights (`k < BLOCK`):
    /// `T = top + b (bottom - top)`, `top = T00 + a (T01 - T00)`, `bottom = T10 + a (T11 - T10)`.
    #[inline(always)]
    fn interpolate(&self, k: usize) -> f32 {
        let [t0, t1] = self.top[k];
        let [b0, b1] = self.bottom[k];
        let upper = t0 + self.ws[k] * (t1 - t0);
        let lower = b0 + self.ws[k] * (b1 - b0);
        upper + self.wt[k] * (lower - upper)
    }
}

/// The normalised coordinates of a block's pixels as affine ratios in the pixel count `u`
/// from the block's first pixel, in `f32`: `x - n = (x0 - n q0 + (x1 - n q1) u) / (q0 + q1 u)`
/// with the integer `n` (repeat addressing) taken out in `f64` first.
///
/// Taking out the whole periods of the block's first pixel, `x0 - n q0`, before going to
/// `f32` keeps `x` small, so the `f32` ratio is accurate to a few `1e-7` (relative) of the
/// numerator's terms. A block that spans `P ≥ 1` periods has a footprint of about
/// `P W / BLOCK` texels, so it samples a level of about `BLOCK / P` texels a period, where the
/// error of a few `1e-7 P` periods is about `1e-5` texel; a block within one or two periods
/// (magnified or mildly minified, the usual case) is off by a few `1e-7 W` texels of level 0
/// (`0.002` texel for the largest texture, [`super::texture::MAX_SIZE`]).
struct Homography {
    x: (f32, f32),
    y: (f32, f32),
    q: (f32, f32),
}

impl Homography {
    fn new<const REPEAT: bool>(x: (f64, f64), y: (f64, f64), q: (f64, f64), start: f64) -> Self {
        let q0 = q.0 + q.1 * start;
        let (x0, y0) = (x.0 + x.1 * start, y.0 + y.1 * start);
        let (x0, y0) = if REPEAT {
            // Whole periods at the first pixel (0 if that is huge or not finite: then the block
            // is at the horizon, minified to the mean).
            // (By ROUND_MAGIC: f64::round is a libm call on SSE2.)
            let whole = |v: f64| {
                let ratio = v / q0;
                if ratio.abs() < 1e15 {
                    (ratio + ROUND_MAGIC) - ROUND_MAGIC
                } else {
                    0.0
                }
            };
            let (nx, ny) = (whole(x0), whole(y0));
            ((x0 - nx * q0, x.1 - nx * q.1), (y0 - ny * q0, y.1 - ny * q.1))
        } else {
            ((x0, x.1), (y0, y.1))
        };
        let f = |(a, b): (f64, f64)| (a as f32, b as f32);
        Self { x: f(x0), y: f(y0), q: f((q0, q.1)) }
    }

    /// `(x, y, 1 / a2)` of pixel `u` of the block, `x` and `y` reduced to `[0, 1]` (repeat).
    #[inline(always)]
    fn at<const REPEAT: bool>(&self, u: f32) -> (f32, f32, f32) {
        let inv = 1.0 / (self.q.0 + self.q.1 * u);
        let x = (self.x.0 + self.x.1 * u) * inv;
        let y = (self.y.0 + self.y.1 * u) * inv;
        if REPEAT {
            (fraction(x), fraction(y), inv)
        } else {
            (x, y, inv)
        }
    }
}

/// `x - ⌊x⌋` for `|x| < 2^22`, with `⌊x⌋ = round(x - 1/2)` by [`ROUND_MAGIC_F32`] (an
/// integer `x` may come out as 1 instead of 0: the same sample, the level's border
/// repeating the texture). Anything beyond, or not finite, comes out anywhere or NaN, which
/// the clamp of [`texel_indices`] brings back into the texture (only near the horizon of an
/// infinite plane, where the texture is minified to its mean anyway).
#[inline(always)]
fn fraction(x: f32) -> f32 {
    x - (((x - 0.5) + ROUND_MAGIC_F32) - ROUND_MAGIC_F32)
}

/// Step 1 of a bilinear-only block: the coordinates of its `n` pixels from the affine
/// numerators and denominator `[x, y, q]` (`(value at the first pixel, step)`) in `f64`, the
/// whole periods taken out pixel by pixel (rounding by [`ROUND_MAGIC`]), as exact as the
/// per-pixel path: without mipmaps a minified texture aliases, and the aliasing pattern
/// depends on every bit of the coordinates (the reason the bilinear filter exists is to
/// show that pattern).
#[inline(always)]
fn exact_coordinates<const REPEAT: bool>([x, y, q]: [(f64, f64); 3], g: &mut Geometry, n: usize) {
    let n = n.min(BLOCK);
    for k in 0..n {
        // An i32 counter: its conversion to f64 vectorises, a usize's does not on SSE2.
        let u = f64::from(k as i32);
        let inv = 1.0 / (q.0 + q.1 * u);
        let xk = (x.0 + x.1 * u) * inv;
        let yk = (y.0 + y.1 * u) * inv;
        let (xk, yk) = if REPEAT {
            (xk - ((xk + ROUND_MAGIC) - ROUND_MAGIC), yk - ((yk + ROUND_MAGIC) - ROUND_MAGIC))
        } else {
            (xk, yk)
        };
        let (xk, yk) = (xk as f32, yk as f32);
        g.x[k] = if REPEAT && xk < 0.0 { xk + 1.0 } else { xk };
        g.y[k] = if REPEAT && yk < 0.0 { yk + 1.0 } else { yk };
    }
}

/// Step 1 of a magnified block: the coordinates of its `n` pixels.
#[inline(always)]
fn coordinates<const REPEAT: bool>(h: &Homography, g: &mut Geometry, n: usize) {
    let n = n.min(BLOCK);
    for k in 0..n {
        let (x, y, _) = h.at::<REPEAT>(k as i32 as f32);
        g.x[k] = x;
        g.y[k] = y;
    }
}

/// The squared footprint's numerators along a row, from the block's first pixel (`u` counts
/// pixels from there): `ρ² = max(nu, |cv + dv u|²) / a2⁴`.
///
/// With `(a0, a1, a2) = M (u, v, 1)`, `∂s/∂u = (M00 a2 - M20 a0) / a2²`, whose numerator
/// `M00 r2 - M20 r0` (`r = M (0, v, 1)`) is the same for the whole row; likewise for `t`.
/// `∂s/∂v = (M01 a2 - M21 a0) / a2²` has the numerator `M01 r2 - M21 r0 + (M01 M20 - M21 M00) u`,
/// linear in `u`. So the footprint costs a few multiplications a pixel (in `f32`: relative
/// error about 1e-7 of the terms, far below the 0.005 of [`fast_log2`]).
struct Footprint {
    nu: f32,
    cv: (f32, f32),
    dv: (f32, f32),
}

impl Footprint {
    fn new(m: &[f64; 9], [r0, r1, r2]: [f64; 3], start: f64) -> Self {
        let dsu = m[0] * r2 - m[6] * r0;
        let dtu = m[3] * r2 - m[6] * r1;
        let dv = (m[1] * m[6] - m[7] * m[0], m[4] * m[6] - m[7] * m[3]);
        let cv = (m[1] * r2 - m[7] * r0 + dv.0 * start, m[4] * r2 - m[7] * r1 + dv.1 * start);
        Self {
            nu: (dsu * dsu + dtu * dtu) as f32,
            cv: (cv.0 as f32, cv.1 as f32),
            dv: (dv.0 as f32, dv.1 as f32),
        }
    }

    /// Whether every pixel `0..n` of the block is magnified (`ρ² ≤ 1`, so `λ = 0`: level 0
    /// alone), from `a2 = q0 + q1 u`: `|cv + dv u|²` is convex and `a2` (positive on the
    /// block) affine, so `ρ² ≤ max(nu, |cv|², |cv + dv (n-1)|²) / min(a2(0), a2(n-1))⁴`.
    /// The bound is taken below 0.99 to stay clear of the `f32` rounding of the per-pixel
    /// path, which then gives the same samples ([`fast_log2`] is at most 0 up to 1).
    fn magnified(&self, q0: f64, q1: f64, n: usize) -> bool {
        let last = n.saturating_sub(1) as f64;
        let nv = |u: f64| {
            let (a, b) = (
                f64::from(self.cv.0) + f64::from(self.dv.0) * u,
                f64::from(self.cv.1) + f64::from(self.dv.1) * u,
            );
            a * a + b * b
        };
        let q = q0.min(q0 + q1 * last);
        let bound = f64::from(self.nu).max(nv(0.0)).max(nv(last)) / (q * q * q * q);
        // NaN (a2 = 0 at the horizon, or overflow) is not magnified.
        bound <= 0.99
    }
}

/// Steps 1 and 2 of a trilinear block: the coordinates, the level of detail
/// `λ = ½ log2 ρ²` ([`fast_log2`], within 0.005 of a level) clamped to `[0, max_lod]`, and
/// the key of each pixel: `-1` when magnified (`λ = 0`: level 0 alone, exactly bilinear),
/// else `⌊λ⌋` (levels `⌊λ⌋` and `⌊λ⌋ + 1`, or the last level alone at `max_lod`), as a
/// float. `⌊λ⌋ = round(λ - 1/2)`: a tie may give `λ - 1` with the blend weight 1, the same
/// sample.
#[inline(always)]
fn coordinates_and_level_of_detail<const REPEAT: bool>(
    h: &Homography,
    f: &Footprint,
    max_lod: f32,
    g: &mut Geometry,
    n: usize,
) {
    const MAGIC: f32 = ROUND_MAGIC_F32;
    let n = n.min(BLOCK);
    for k in 0..n {
        let u = k as i32 as f32;
        let (x, y, inv) = h.at::<REPEAT>(u);
        g.x[k] = x;
        g.y[k] = y;
        let (vs, vt) = (f.cv.0 + f.dv.0 * u, f.cv.1 + f.dv.1 * u);
        let nv = vs * vs + vt * vt;
        let inv2 = inv * inv;
        let rho2 = (if nv > f.nu { nv } else { f.nu }) * inv2 * inv2;
        let lod = clamp32(0.5 * fast_log2(rho2), 0.0, max_lod);
        g.lod[k] = lod;
        g.key[k] = if lod > 0.0 { ((lod - 0.5) + MAGIC) - MAGIC } else { -1.0 };
    }
}

/// Texel indices and bilinear weights of one level for normalised coordinates `x`, `y`.
///
/// The level coordinate is `s_l = x W_l - 1/2` (texel centres at integers); the
/// neighbourhood's top-left texel is `⌊s_l⌋`, clamped to `[-1, W_l]` (only rounding, clamp
/// addressing's edges or a non-finite coordinate from a ray at the horizon get there; NaN
/// goes to -1), which the level's border makes a valid 2×2 read. `⌊s_l⌋ = round(s_l - 1/2)`
/// (a tie rounds down or up: the weight is then 1 or 0, the same sample).
#[inline(always)]
fn texel_indices(level: &LevelView, x: &[f32], y: &[f32], index: &mut [u32], ws: &mut [f32], wt: &mut [f32]) {
    if level.data.len() <= SMALL_LEVEL {
        texel_indices_for::<true>(level, x, y, index, ws, wt);
    } else {
        texel_indices_for::<false>(level, x, y, index, ws, wt);
    }
}

/// Padded levels of at most this many texels (`2^22`, up to about 2045 × 2045) get their
/// texel indices in `f32`, exact for integers below `2^24`, and converted by
/// [`ROUND_MAGIC_F32`] (exact below `2^22`): SSE2 has no packed 32-bit integer product.
const SMALL_LEVEL: usize = 1 << 22;

/// [`texel_indices`], the index in `f32` if `SMALL` (levels up to [`SMALL_LEVEL`]).
#[inline(always)]
fn texel_indices_for<const SMALL: bool>(
    level: &LevelView,
    x: &[f32],
    y: &[f32],
    index: &mut [u32],
    ws: &mut [f32],
    wt: &mut [f32],
) {
    let (wl, hl) = level.size;
    let stride = level.stride as i32;
    // Exact: stride <= MAX_SIZE + 3.
    let stride_f = stride as f32;
    let magic_bits = ROUND_MAGIC_F32.to_bits() as i32;
    let n = x.len().min(y.len()).min(index.len()).min(ws.len()).min(wt.len());
    for k in 0..n {
        let zs = clamp32(x[k] * wl - 1.0, -1.0, wl);
        let zt = clamp32(y[k] * hl - 1.0, -1.0, hl);
        let (rs, rt) = (zs + ROUND_MAGIC_F32, zt + ROUND_MAGIC_F32);
        // ⌊s_l⌋ and ⌊t_l⌋ as floats (exact integers).
        let (i_f, j_f) = (rs - ROUND_MAGIC_F32, rt - ROUND_MAGIC_F32);
        ws[k] = (zs - i_f) + 0.5;
        wt[k] = (zt - j_f) + 0.5;
        // Texel (i, j) of the level is at (j + 1) stride + i + 1 in the padded data.
        index[k] = if SMALL {
            // Every term is an integer below the level's size, 2^22: exact.
            let f = j_f * stride_f + (i_f + (stride_f + 1.0));
            ((f + ROUND_MAGIC_F32).to_bits() as i32 - magic_bits) as u32
        } else {
            let (i, j) = (rs.to_bits() as i32 - magic_bits, rt.to_bits() as i32 - magic_bits);
            ((j + 1) * stride + i + 1) as u32
        };
    }
}

/// The 2×2 texels at `index` (top-left) of `level`: the top and bottom pairs, each pair
/// adjacent in memory (one 64-bit read and write).
///
/// # Safety
///
/// Every index must satisfy `index + stride + 2 <= level.data.len()`, which
/// [`texel_indices`] guarantees for the same level (its clamp).
#[inline(always)]
unsafe fn gather(
    level: &LevelView,
    index: &[u32],
    top: &mut [[f32; 2]; BLOCK],
    bottom: &mut [[f32; 2]; BLOCK],
) {
    let stride = level.stride;
    let data = level.data;
    for ((&i, top), bottom) in index.iter().zip(top.iter_mut()).zip(bottom.iter_mut()) {
        let i = i as usize;
        debug_assert!(i + stride + 2 <= data.len());
        // SAFETY: i + stride + 1 < data.len() by the caller's contract.
        unsafe {
            *top = [*data.get_unchecked(i), *data.get_unchecked(i + 1)];
            *bottom = [*data.get_unchecked(i + stride), *data.get_unchecked(i + stride + 1)];
        }
    }
}

/// Bilinear samples of one level for the pixels `a..a + out.len()` of the block.
#[inline(always)]
fn bilinear(level: &LevelView, g: &Geometry, a: usize, out: &mut [f32], w: &mut SampleScratch) {
    let n = out.len().min(BLOCK - a.min(BLOCK));
    let (x, y) = (&g.x[a..a + n], &g.y[a..a + n]);
    texel_indices(level, x, y, &mut w.index[..n], &mut w.ws[..n], &mut w.wt[..n]);
    // SAFETY: texel_indices clamps the top-left texel to [-1, W_l] × [-1, H_l] (NaN to
    // -1), so index + stride + 1 <= (H_l + 2) stride + W_l + 2 < (H_l + 3) stride, the
    // length of a padded level (`PaddedLevel::new`).
    unsafe { gather(level, &w.index[..n], &mut w.top, &mut w.bottom) };
    for (k, out) in out[..n].iter_mut().enumerate().take(BLOCK) {
        *out = w.interpolate(k);
    }
}

/// Trilinear samples: bilinear on the levels `l0` and `l0 + 1`, blended by the fraction
/// `λ - l0`, for the pixels `a..a + out.len()` of the block (one interpolation loop for
/// both levels and the blend).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn trilinear(
    [lower, upper]: [LevelView; 2],
    l0: f32,
    g: &Geometry,
    a: usize,
    out: &mut [f32],
    w0: &mut SampleScratch,
    w1: &mut SampleScratch,
) {
    let n = out.len().min(BLOCK - a.min(BLOCK));
    let (x, y, lod) = (&g.x[a..a + n], &g.y[a..a + n], &g.lod[a..a + n]);
    for (level, w) in [(&lower, &mut *w0), (&upper, &mut *w1)] {
        texel_indices(level, x, y, &mut w.index[..n], &mut w.ws[..n], &mut w.wt[..n]);
        // SAFETY: as in `bilinear`.
        unsafe { gather(level, &w.index[..n], &mut w.top, &mut w.bottom) };
    }
    let (w0, w1) = (&*w0, &*w1);
    for (k, (out, &l)) in out[..n].iter_mut().zip(lod).enumerate().take(BLOCK) {
        let low = w0.interpolate(k);
        let high = w1.interpolate(k);
        *out = low + (l - l0) * (high - low);
    }
}

/// `x` clamped to `[lo, hi]` by comparisons (NaN gives `lo`; vectorises to min/max).
#[inline(always)]
fn clamp32(x: f32, lo: f32, hi: f32) -> f32 {
    let x = if x > lo { x } else { lo };
    if x < hi {
        x
    } else {
        hi
    }
}

/// `log2 x` for `x > 0` to within 0.005 (exponent plus a quadratic in the mantissa), enough
/// for a level of detail and four times cheaper than libm's. Bit operations only, so it
/// vectorises; `0` gives about -127, `+∞` and NaN about 128 (clamped by the caller).
#[inline(always)]
pub(super) fn fast_log2(x: f32) -> f32 {
    let bits = x.to_bits();
    let exponent = ((bits >> 23) & 0xff) as i32 as f32 - 127.0;
    let m = f32::from_bits((bits & 0x007f_ffff) | 0x3f80_0000) - 1.0; // mantissa - 1 in [0, 1)
                                                                      // Quadratic through (0, 0), (1, 1) closest to log2(1 + m) on [0, 1].
    exponent + m * (1.346_607 - 0.346_607 * m)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_block_found_magnified_has_level_of_detail_zero_at_every_pixel() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let (mut magnified, mut not) = (0, 0);
        for _ in 0..2000 {
            let m: [f64; 9] =
                std::array::from_fn(|_| rng.gen_range(-1.0..1.0) * 10f64.powf(rng.gen_range(-2.0..0.5)));
            let row: [f64; 3] =
                [rng.gen_range(-50.0..50.0), rng.gen_range(-50.0..50.0), rng.gen_range(0.5..3.0)];
            let m = [m[0], m[1], m[2], m[3], m[4], m[5], m[6] * 1e-3, m[7] * 1e-3, m[8]];
            let start = rng.gen_range(0.0..500.0);
            let f = Footprint::new(&m, row, start);
            let (q0, q1) = (row[2] + m[6] * start, m[6]);
            if (0..BLOCK).any(|u| q0 + q1 * u as f64 <= 0.0) {
                continue;
            }
            let h = Homography::new::<true>((0.0, 0.0), (0.0, 0.0), (row[2], m[6]), start);
            let mut g = Geometry { x: [0.0; BLOCK], y: [0.0; BLOCK], lod: [0.0; BLOCK], key: [0.0; BLOCK] };
            coordinates_and_level_of_detail::<true>(&h, &f, 8.0, &mut g, BLOCK);
            if f.magnified(q0, q1, BLOCK) {
                magnified += 1;
                assert!(g.lod.iter().all(|&l| l == 0.0) && g.key.iter().all(|&k| k == -1.0));
            } else {
                not += 1;
            }
        }
        assert!(magnified > 100 && not > 100, "{magnified} magnified, {not} not");
    }

    #[test]
    fn float_texel_indices_equal_the_integer_ones() {
        let texture =
            Texture::from_f32(crate::image::GrayImageF32::from_fn(37, 23, |u, v| (u + v) as f32)).unwrap();
        let mut specials = vec![f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1e30, 1e30, 0.0, 1.0];
        specials.extend((0..400).map(|k| -0.2 + 1.4 * k as f32 / 400.0));
        let n = specials.len().min(BLOCK);
        for shift in [0, 37, 101] {
            let x: Vec<f32> = (0..n).map(|k| specials[(k + shift) % specials.len()]).collect();
            let y: Vec<f32> = (0..n).map(|k| specials[(k * 7 + shift) % specials.len()]).collect();
            for l in 0..texture.level_count() {
                let level = texture.level_view::<true>(l);
                let mut a = ([0u32; BLOCK], [0f32; BLOCK], [0f32; BLOCK]);
                let mut b = a;
                texel_indices_for::<true>(&level, &x, &y, &mut a.0[..n], &mut a.1[..n], &mut a.2[..n]);
                texel_indices_for::<false>(&level, &x, &y, &mut b.0[..n], &mut b.1[..n], &mut b.2[..n]);
                assert_eq!(a.0, b.0, "level {l}");
                assert!(a.0[..n].iter().all(|&i| i as usize + level.stride + 2 <= level.data.len()));
            }
        }
    }

    #[test]
    fn fast_log2_is_close() {
        let mut worst: f32 = 0.0;
        let mut x = 1e-3f32;
        while x < 1e6 {
            worst = worst.max((fast_log2(x) - x.log2()).abs());
            x *= 1.013;
        }
        assert!(worst < 0.01, "worst {worst}");
    }
}

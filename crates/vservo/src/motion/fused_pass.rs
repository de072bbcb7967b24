//! The fused pass: one sweep of the support's rows that warps image 2 (`gather.rs`), forms
//! the residual and the gradient (`gradient.rs`), weighs each pixel (`robust_weights.rs`) and
//! accumulates the moments of the normal equations (`normal_equations.rs`),
//!
//! ```text
//! M[channel][a][b] = Σ w(e) · c(p) · x^a y^b,   c ∈ {gx gx, gx gy, gy gy, gx, gy, 1, gx e, gy e, e}
//! ```
//!
//! with `(x, y)` the pixel's coordinates about the origin over the support's half-size:
//! row by row into `f32` lanes (L1-resident row buffers), each row's lane sums into `f64`.

#[cfg(target_arch = "x86_64")]
use crate::motion::gather::gather_residuals_avx2;
use crate::motion::gather::{floor_to_int, gather_residuals, GatherRow};
use crate::motion::gradient::gradient_row;
use crate::motion::isa::Isa;
use crate::motion::pyramid::Level;
use crate::motion::robust_weights::{tukey_weights, Cutoff, WeightLanes, SCALE_SAMPLE};

/// Lanes of the f32 accumulators (two SSE registers per accumulator on baseline x86-64, one
/// AVX2 register); 16 (one AVX-512 register) in the AVX-512 build.
const LANES: usize = 8;
/// Accumulators: 3 gradient pairs × 5 powers of x, 2 gradient-one pairs × 3, one-one,
/// 2 gradient-residual pairs × 3, one-residual (the gradient-one pairs and the one-residual
/// only with `ζ`).
const ACCUMULATORS: usize = 29;
/// Moment channels: gx gx, gx gy, gy gy, gx 1, gy 1, 1 1, gx e, gy e, 1 e.
const CHANNELS: usize = 9;

/// Per-row scratch of the fused pass (L1-resident).
#[derive(Debug, Clone, Default)]
pub(super) struct RowScratch {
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
pub(super) struct PassSums {
    pub(super) moments: [[[f64; 5]; 5]; CHANNELS],
    /// Support pixels whose displaced point is inside image 2.
    pub(super) valid: f64,
    /// Pixels whose weight is over 0.2 (recorded passes only).
    pub(super) high: f64,
}

/// The fused pass for the instruction set `isa` (which must have been detected).
pub(super) fn dispatch_pass<const P: usize>(
    isa: Isa,
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    // The widened cut-offs in a build of their own, so that without them the pass is the
    // code it was before them (a division per pixel, and 3 % more instructions otherwise).
    if input.cutoff.spread2 > 0.0 {
        dispatch_widened::<P, true>(isa, input, row, sample, weights)
    } else {
        dispatch_widened::<P, false>(isa, input, row, sample, weights)
    }
}

/// [`dispatch_pass`] for the instruction set and `ζ`, with (`WIDEN`) or without widened
/// cut-offs.
fn dispatch_widened<const P: usize, const WIDEN: bool>(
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
        (Isa::Avx2Fma, true) => unsafe { fused_pass_avx2::<P, true, WIDEN>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        (Isa::Avx2Fma, false) => unsafe { fused_pass_avx2::<P, false, WIDEN>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: `Isa::Avx512` is only ever produced by `Isa::detect` on a processor that
        // has the features `fused_pass_avx512` enables.
        (Isa::Avx512, true) => unsafe { fused_pass_avx512::<P, true, WIDEN>(input, row, sample, weights) },
        #[cfg(target_arch = "x86_64")]
        // SAFETY: as above.
        (Isa::Avx512, false) => unsafe { fused_pass_avx512::<P, false, WIDEN>(input, row, sample, weights) },
        (_, true) => fused_pass::<P, false, true, LANES, WIDEN>(input, row, sample, weights),
        (_, false) => fused_pass::<P, false, false, LANES, WIDEN>(input, row, sample, weights),
    }
}

/// [`fused_pass`] compiled with AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fused_pass_avx2<const P: usize, const ILLUMINATION: bool, const WIDEN: bool>(
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    fused_pass::<P, true, ILLUMINATION, LANES, WIDEN>(input, row, sample, weights)
}

/// [`fused_pass`] compiled with AVX-512 (16 lanes, 32 registers: the accumulators fit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,avx512f,avx512vl,avx512bw,avx512dq")]
unsafe fn fused_pass_avx512<const P: usize, const ILLUMINATION: bool, const WIDEN: bool>(
    input: &PassInput<'_>,
    row: &mut RowScratch,
    sample: &mut Vec<f32>,
    weights: Option<&mut [f32]>,
) -> PassSums {
    fused_pass::<P, true, ILLUMINATION, { 2 * LANES }, WIDEN>(input, row, sample, weights)
}

pub(super) struct PassInput<'a> {
    pub(super) image1: &'a Level,
    pub(super) image2: &'a Level,
    pub(super) mask: &'a [u8],
    /// The rows and columns holding every pixel of the support (the support's box): the
    /// pass computes only those, its sums unchanged (other pixels count with weight 0).
    pub(super) rows: std::ops::Range<usize>,
    pub(super) columns: std::ops::Range<usize>,
    pub(super) theta: [f32; 8],
    pub(super) origin: [f32; 2],
    pub(super) inv_half_size: f32,
    pub(super) zeta: f32,
    /// Tukey's cut-off and its widening (`robust_weights.rs`).
    pub(super) cutoff: Cutoff,
    /// Whether `ζ` is estimated (its moments are accumulated).
    pub(super) illumination: bool,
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
fn fused_pass<
    const P: usize,
    const AVX2: bool,
    const ILLUMINATION: bool,
    const L: usize,
    const WIDEN: bool,
>(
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
        let cutoff = &input.cutoff;
        for c in chunk_lo..chunk_hi.min(chunks) {
            let r = c * L..(c + 1) * L;
            let e: &[f32; L] = row.residual[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let m: &[f32; L] = row.valid[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let gx: &[f32; L] = row.gx[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let gy: &[f32; L] = row.gy[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let xs: &[f32; L] = row.x[r.clone()].try_into().unwrap_or(&[0.0; L]);
            let wt = accumulate_lanes::<P, ILLUMINATION, AVX2, L, WIDEN>(&mut acc, e, m, gx, gy, xs, cutoff);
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
            let wt = accumulate_lanes::<P, ILLUMINATION, AVX2, L, WIDEN>(
                &mut acc,
                &lanes(&row.residual),
                &lanes(&row.valid),
                &lanes(&row.gx),
                &lanes(&row.gy),
                &lanes(&row.x),
                cutoff,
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

/// One chunk of `L` pixels: Tukey weights and the weighted products accumulated per
/// lane. Every statement is an elementwise loop over the lanes, which the compiler turns
/// into vector instructions (`f32` lanes; the row sums go to `f64`). Returns the weights.
#[inline(always)]
#[allow(clippy::needless_range_loop)] // lane-indexed loops are what vectorises
fn accumulate_lanes<
    const P: usize,
    const ILLUMINATION: bool,
    const FMA: bool,
    const L: usize,
    const WIDEN: bool,
>(
    acc: &mut [[f32; L]; ACCUMULATORS],
    e: &[f32; L],
    m: &[f32; L],
    gx: &[f32; L],
    gy: &[f32; L],
    x: &[f32; L],
    cutoff: &Cutoff,
) -> [f32; L] {
    let half = P / 2;
    let wt = tukey_weights::<L, WIDEN>(&WeightLanes { e, valid: m, gx, gy }, cutoff);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::pyramid::Pyramid;
    use crate::motion::support::mask_extent;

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
                                cutoff: Cutoff::new(20.0, if quadratic { 0.0 } else { 0.3 }),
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
}

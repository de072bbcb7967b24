//! The per-pixel evidence of [`EvidenceField`](super::support::EvidenceField), a row at a
//! time: `|c - b| - |c - a|`, with `c` the pixel of one frame, `a` the other frame where the
//! object's motion takes it and `b` where the background's does (bilinear). On AVX2 four
//! pixels go at once; the two paths give the same bits (the same IEEE operations, in the same
//! order, without fused multiply-adds; a test compares them).

use crate::image::GrayImage;
use crate::motion::MotionModel;

/// The frames and the object's motion one evidence row is read from.
pub(super) struct EvidenceInput<'a> {
    /// The frame whose pixels are compared (`c`).
    pub this: &'a GrayImage,
    /// The frame displaced by either motion (`a`, `b`); the size of `this`.
    pub other: &'a GrayImage,
    /// The object's motion.
    pub model: &'a MotionModel,
    /// `-1` to read `other` at `p - d` (forward), `+1` at `p + d`.
    pub sign: f64,
}

/// The evidence of the pixels `(u0 + k, v)` with `near[k]` set, into `out[k]` (the others,
/// and those whose displaced pixel leaves the image, are left as they are).
pub(super) fn evidence_row(
    input: &EvidenceInput,
    background: &impl Fn(f64, f64) -> (f64, f64),
    (u0, v): (usize, usize),
    near: &[bool],
    out: &mut [f32],
) {
    let done = vectorised_prefix(input, background, (u0, v), near, out);
    evidence_row_scalar(input, background, (u0 + done, v), &near[done..], &mut out[done..]);
}

/// The columns of the row done four at a time (none without AVX2).
fn vectorised_prefix(
    input: &EvidenceInput,
    background: &impl Fn(f64, f64) -> (f64, f64),
    (u0, v): (usize, usize),
    near: &[bool],
    out: &mut [f32],
) -> usize {
    #[cfg(target_arch = "x86_64")]
    if avx2() && input.this.dimensions() == input.other.dimensions() {
        // SAFETY: AVX2 was detected; the kernel reads pixels through checked slice indices.
        return unsafe { avx2::evidence_row(input, background, (u0, v), near, out) };
    }
    let _ = (input, background, u0, v, near, out);
    0
}

/// Whether this processor has AVX2, unless `VSERVO_SIMD=baseline` (read once).
fn avx2() -> bool {
    static CHOSEN: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    *CHOSEN.get_or_init(|| {
        let allowed = std::env::var("VSERVO_SIMD").as_deref() != Ok("baseline");
        #[cfg(target_arch = "x86_64")]
        let detected = std::is_x86_feature_detected!("avx2");
        #[cfg(not(target_arch = "x86_64"))]
        let detected = false;
        allowed && detected
    })
}

/// [`evidence_row`], a pixel at a time.
fn evidence_row_scalar(
    input: &EvidenceInput,
    background: &impl Fn(f64, f64) -> (f64, f64),
    (u0, v): (usize, usize),
    near: &[bool],
    out: &mut [f32],
) {
    for (k, (&is_near, e)) in near.iter().zip(out.iter_mut()).enumerate() {
        if is_near {
            if let Some(value) = evidence_at(input, background, u0 + k, v) {
                *e = value;
            }
        }
    }
}

/// The evidence of pixel `(u, v)`, if both displaced pixels are inside the image.
fn evidence_at(
    input: &EvidenceInput,
    background: &impl Fn(f64, f64) -> (f64, f64),
    u: usize,
    v: usize,
) -> Option<f32> {
    let (this, other, sign) = (input.this, input.other, input.sign);
    let c = f32::from(this.at(u, v));
    // Through i64: one instruction each (see `Image::bilinear`).
    let (x, y) = (u as i64 as f64, v as i64 as f64);
    let (ou, ov) = input.model.displacement(x, y);
    let (bu, bv) = background(x, y);
    let object = other.bilinear(x + sign * ou, y + sign * ov)?;
    // A still background (a still camera): the pixel itself, no interpolation (the same
    // value: bilinear at whole coordinates is the pixel).
    let still = if bu == 0.0 && bv == 0.0 {
        f32::from(other.at(u, v))
    } else {
        other.bilinear(x + sign * bu, y + sign * bv)?
    };
    Some((c - still).abs() - (c - object).abs())
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    use std::arch::x86_64::*;

    use super::EvidenceInput;

    /// The row's evidence four pixels at a time, as [`super::evidence_at`] computes it; the
    /// number of columns done (a multiple of 4). Needs `this` and `other` of one size.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn evidence_row(
        input: &EvidenceInput,
        background: &impl Fn(f64, f64) -> (f64, f64),
        (u0, v): (usize, usize),
        near: &[bool],
        out: &mut [f32],
    ) -> usize {
        let (w, h) = input.other.dimensions();
        let columns = near.len().min(out.len()).min(w.saturating_sub(u0)) / 4 * 4;
        let this_row = &input.this.as_slice()[v * w..(v + 1) * w];
        let [c1, c2, a1, a2, a3, a4, q1, q2] = input.model.params();
        let [o0, o1] = input.model.origin();
        let y = v as i64 as f64;
        let yy = y - o1;
        let row = RowTerms {
            y: _mm256_set1_pd(y),
            a2y: _mm256_set1_pd(a2 * yy),
            a4y: _mm256_set1_pd(a4 * yy),
            q2y: _mm256_set1_pd(q2 * yy),
            yy: _mm256_set1_pd(yy),
        };
        let sign = _mm256_set1_pd(input.sign);
        let image = Sampler::new(input.other.as_slice(), w, h);
        for k in (0..columns).step_by(4) {
            let lanes = &near[k..k + 4];
            if !lanes.iter().any(|&n| n) {
                continue;
            }
            let u = u0 + k;
            let x = _mm256_add_pd(_mm256_set1_pd(u as i64 as f64), _mm256_set_pd(3.0, 2.0, 1.0, 0.0));
            // The object's displacement, the terms in `MotionModel::displacement`'s order.
            let xx = _mm256_sub_pd(x, _mm256_set1_pd(o0));
            let qd = _mm256_add_pd(_mm256_mul_pd(_mm256_set1_pd(q1), xx), row.q2y);
            let mul = |c: f64, a: __m256d| _mm256_mul_pd(_mm256_set1_pd(c), a);
            let du = _mm256_add_pd(
                _mm256_add_pd(_mm256_add_pd(_mm256_set1_pd(c1), mul(a1, xx)), row.a2y),
                _mm256_mul_pd(qd, xx),
            );
            let dv = _mm256_add_pd(
                _mm256_add_pd(_mm256_add_pd(_mm256_set1_pd(c2), mul(a3, xx)), row.a4y),
                _mm256_mul_pd(qd, row.yy),
            );
            let (object_ok, object) = image.bilinear(
                _mm256_add_pd(x, _mm256_mul_pd(sign, du)),
                _mm256_add_pd(row.y, _mm256_mul_pd(sign, dv)),
            );
            let (bu, bv) = background_lanes(background, u, y);
            let (still_ok, still) = if bu == [0.0; 4] && bv == [0.0; 4] {
                // A still background: the pixels themselves (`evidence_at`'s shortcut).
                (0b1111, four_bytes(&image.data[v * w + u..]))
            } else {
                let load = |a: [f64; 4]| _mm256_loadu_pd(a.as_ptr());
                image.bilinear(
                    _mm256_add_pd(x, _mm256_mul_pd(sign, load(bu))),
                    _mm256_add_pd(row.y, _mm256_mul_pd(sign, load(bv))),
                )
            };
            let c = four_bytes(&this_row[u..]);
            let abs = |a: __m128| _mm_andnot_ps(_mm_set1_ps(-0.0), a);
            let diff = _mm_sub_ps(abs(_mm_sub_ps(c, still)), abs(_mm_sub_ps(c, object)));
            let mut values = [0f32; 4];
            _mm_storeu_ps(values.as_mut_ptr(), diff);
            let ok = object_ok & still_ok;
            for (lane, (&n, e)) in lanes.iter().zip(&mut out[k..k + 4]).enumerate() {
                if n && ok & (1 << lane) != 0 {
                    *e = values[lane];
                }
            }
        }
        columns
    }

    /// The terms of the displacement that hold along a row.
    struct RowTerms {
        y: __m256d,
        yy: __m256d,
        a2y: __m256d,
        a4y: __m256d,
        q2y: __m256d,
    }

    /// The background's displacement at the four pixels from `(u, y)` on: `(du, dv)`.
    #[inline(always)]
    fn background_lanes(
        background: &impl Fn(f64, f64) -> (f64, f64),
        u: usize,
        y: f64,
    ) -> ([f64; 4], [f64; 4]) {
        let x = u as i64 as f64;
        let d = [background(x, y), background(x + 1.0, y), background(x + 2.0, y), background(x + 3.0, y)];
        ([d[0].0, d[1].0, d[2].0, d[3].0], [d[0].1, d[1].1, d[2].1, d[3].1])
    }

    /// The first four bytes of `data` as floats.
    #[target_feature(enable = "avx2")]
    fn four_bytes(data: &[u8]) -> __m128 {
        let bytes = i32::from_le_bytes([data[0], data[1], data[2], data[3]]);
        _mm_cvtepi32_ps(_mm_cvtepu8_epi32(_mm_cvtsi32_si128(bytes)))
    }

    /// Bilinear samples of an 8-bit image, four at a time, as `Image::bilinear`.
    struct Sampler<'a> {
        data: &'a [u8],
        width: i32,
        last: (f64, f64),
    }

    impl<'a> Sampler<'a> {
        fn new(data: &'a [u8], w: usize, h: usize) -> Self {
            Self { data, width: w as i32, last: ((w - 1) as f64, (h - 1) as f64) }
        }

        /// The samples at `(x, y)`, and the bits of the lanes inside the image (the others'
        /// samples are meaningless).
        #[target_feature(enable = "avx2")]
        unsafe fn bilinear(&self, x: __m256d, y: __m256d) -> (i32, __m128) {
            let zero = _mm256_setzero_pd();
            let inside = _mm256_and_pd(
                _mm256_and_pd(_mm256_cmp_pd::<_CMP_GE_OQ>(x, zero), _mm256_cmp_pd::<_CMP_GE_OQ>(y, zero)),
                _mm256_and_pd(
                    _mm256_cmp_pd::<_CMP_LE_OQ>(x, _mm256_set1_pd(self.last.0)),
                    _mm256_cmp_pd::<_CMP_LE_OQ>(y, _mm256_set1_pd(self.last.1)),
                ),
            );
            let ok = _mm256_movemask_pd(inside);
            if ok == 0 {
                return (0, _mm_setzero_ps());
            }
            // Lanes outside read pixel (0, 0).
            let (x, y) = (_mm256_and_pd(x, inside), _mm256_and_pd(y, inside));
            // x, y ≥ 0: truncation is the floor.
            let (xt, yt) = (_mm256_cvttpd_epi32(x), _mm256_cvttpd_epi32(y));
            let fx = _mm256_cvtpd_ps(_mm256_sub_pd(x, _mm256_cvtepi32_pd(xt)));
            let fy = _mm256_cvtpd_ps(_mm256_sub_pd(y, _mm256_cvtepi32_pd(yt)));
            let one = _mm_set1_epi32(1);
            let x1 = _mm_min_epi32(_mm_add_epi32(xt, one), _mm_set1_epi32(self.last.0 as i32));
            let y1 = _mm_min_epi32(_mm_add_epi32(yt, one), _mm_set1_epi32(self.last.1 as i32));
            let width = _mm_set1_epi32(self.width);
            let (r0, r1) = (_mm_mullo_epi32(yt, width), _mm_mullo_epi32(y1, width));
            let (p00, p01, p10, p11) = match self.consecutive(xt, yt, r0, r1) {
                Some(pixels) => pixels,
                None => {
                    let at = |i: __m128i| self.bytes(i);
                    (
                        at(_mm_add_epi32(r0, xt)),
                        at(_mm_add_epi32(r0, x1)),
                        at(_mm_add_epi32(r1, xt)),
                        at(_mm_add_epi32(r1, x1)),
                    )
                }
            };
            let ones = _mm_set1_ps(1.0);
            let (gx, gy) = (_mm_sub_ps(ones, fx), _mm_sub_ps(ones, fy));
            let top = _mm_add_ps(_mm_mul_ps(p00, gx), _mm_mul_ps(p01, fx));
            let bottom = _mm_add_ps(_mm_mul_ps(p10, gx), _mm_mul_ps(p11, fx));
            (ok, _mm_add_ps(_mm_mul_ps(top, gy), _mm_mul_ps(bottom, fy)))
        }

        /// The four corners' pixels when the lanes fall on one row, in consecutive columns
        /// whose right neighbours are all inside (a translation's usual case): two runs of
        /// five pixels.
        #[target_feature(enable = "avx2")]
        fn consecutive(
            &self,
            xt: __m128i,
            yt: __m128i,
            r0: __m128i,
            r1: __m128i,
        ) -> Option<(__m128, __m128, __m128, __m128)> {
            let first = _mm_shuffle_epi32::<0>(xt);
            let steps = _mm_add_epi32(first, _mm_setr_epi32(0, 1, 2, 3));
            let same_row = _mm_cmpeq_epi32(yt, _mm_shuffle_epi32::<0>(yt));
            if _mm_movemask_epi8(_mm_and_si128(_mm_cmpeq_epi32(xt, steps), same_row)) != 0xffff {
                return None;
            }
            let x0 = _mm_cvtsi128_si32(xt);
            if x0 + 4 > self.width - 1 {
                return None;
            }
            let (a, b) = ((_mm_cvtsi128_si32(r0) + x0) as usize, (_mm_cvtsi128_si32(r1) + x0) as usize);
            let (top, bottom) = (&self.data[a..a + 5], &self.data[b..b + 5]);
            Some((four_bytes(top), four_bytes(&top[1..]), four_bytes(bottom), four_bytes(&bottom[1..])))
        }

        /// The pixels at indices `i` (each inside the image) as floats.
        #[target_feature(enable = "avx2")]
        fn bytes(&self, i: __m128i) -> __m128 {
            let mut index = [0i32; 4];
            // SAFETY: the store writes the array's four values.
            unsafe { _mm_storeu_si128(index.as_mut_ptr().cast(), i) };
            let at = |k: usize| i32::from(self.data[index[k] as usize]);
            _mm_cvtepi32_ps(_mm_setr_epi32(at(0), at(1), at(2), at(3)))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::MotionModelKind;

    /// A seeded textured image.
    fn texture(w: usize, h: usize, seed: u64) -> GrayImage {
        let mut state = seed;
        GrayImage::from_fn(w, h, |_, _| {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 56) as u8
        })
    }

    /// Both paths of every row of a field: the same bits, near the borders too.
    fn compare(input: &EvidenceInput, background: &impl Fn(f64, f64) -> (f64, f64)) -> usize {
        let (w, h) = input.this.dimensions();
        let near: Vec<bool> = (0..w).map(|u| u % 7 != 3).collect();
        let mut written = 0;
        for v in 0..h {
            for u0 in [0, 1, 5] {
                let (mut fast, mut slow) = (vec![0.5f32; w - u0], vec![0.5f32; w - u0]);
                evidence_row(input, background, (u0, v), &near[u0..], &mut fast);
                evidence_row_scalar(input, background, (u0, v), &near[u0..], &mut slow);
                for (k, (a, b)) in fast.iter().zip(&slow).enumerate() {
                    assert_eq!(a.to_bits(), b.to_bits(), "pixel ({}, {v}): {a} against {b}", u0 + k);
                }
                written += slow.iter().filter(|&&e| e != 0.5).count();
            }
        }
        written
    }

    #[test]
    fn four_at_a_time_gives_the_same_bits_as_one_at_a_time() {
        let (this, other) = (texture(37, 23, 1), texture(37, 23, 2));
        let models = [
            MotionModel::new(
                MotionModelKind::Constant,
                [0.0, 0.0],
                [1.37, -0.61, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            ),
            MotionModel::new(
                MotionModelKind::Affine,
                [18.2, 11.7],
                [-2.3, 1.1, 0.031, -0.017, 0.012, 0.045, 0.0, 0.0],
            ),
            MotionModel::new(
                MotionModelKind::Quadratic,
                [18.0, 11.0],
                [0.4, 0.9, 0.02, 0.01, -0.03, 0.02, 0.0013, -0.0021],
            ),
        ];
        let still = |_: f64, _: f64| (0.0, 0.0);
        let panning = |u: f64, v: f64| (0.7 + 0.01 * u, -0.3 + 0.02 * v);
        for model in &models {
            for sign in [-1.0, 1.0] {
                let input = EvidenceInput { this: &this, other: &other, model, sign };
                assert!(compare(&input, &still) > 1000);
                assert!(compare(&input, &panning) > 1000);
            }
        }
    }
}

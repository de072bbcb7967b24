//! Procedural band-limited textures for tests and benchmarks: a sum of random sinusoids is
//! a smooth function known everywhere, so an image warped by any motion can be sampled
//! exactly and the true motion of every pixel is known.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::image::{GrayImage, GrayImageF32};
use crate::motion::model::{MotionModel, MotionModelKind};

/// `T(u, v) = 128 + Σ_k A_k cos(2π (f_k · (u, v)) + φ_k)`, with random frequencies whose
/// norms are log-uniform in `[0.005, max_frequency]` cycles per pixel (equal power per
/// octave, like natural images, so coarse pyramid levels keep texture), random directions
/// and phases, equal amplitudes.
#[derive(Debug, Clone)]
pub struct SineTexture {
    components: Vec<[f64; 4]>,
}

impl SineTexture {
    /// A texture of `count` components (seeded), frequencies up to `max_frequency` cycles
    /// per pixel, standard deviation `contrast` gray levels around 128.
    pub fn new(seed: u64, count: usize, max_frequency: f64, contrast: f64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let amplitude = contrast * (2.0 / count.max(1) as f64).sqrt();
        let components = (0..count)
            .map(|_| {
                let f = (rng.gen_range(0.005f64.ln()..max_frequency.max(0.006).ln())).exp();
                let angle = rng.gen_range(0.0..std::f64::consts::PI);
                let phase = rng.gen_range(0.0..std::f64::consts::TAU);
                let tau = std::f64::consts::TAU;
                [tau * f * angle.cos(), tau * f * angle.sin(), phase, amplitude]
            })
            .collect();
        Self { components }
    }

    /// The texture's value at the (real) position `(u, v)`.
    pub fn value(&self, u: f64, v: f64) -> f64 {
        128.0 + self.components.iter().map(|c| c[3] * (c[0] * u + c[1] * v + c[2]).cos()).sum::<f64>()
    }

    /// A `width × height` image: with `motion = None` the texture itself (image 1); with a
    /// motion, image 2 of a pair in which the point at `p` of image 1 moves to
    /// `p + w(p)`, that is `I2(q) = T(p)` with `p + w(p) = q` solved by fixed-point iteration.
    pub fn render(&self, width: usize, height: usize, motion: Option<&MotionModel>) -> GrayImageF32 {
        match motion {
            None => self.render_with(width, height, |u, v| (u, v)),
            Some(m) => self.render_with(width, height, |u, v| invert(m, u, v)),
        }
    }

    /// A `width × height` image whose pixel `(u, v)` is `T(source(u, v))`.
    pub fn render_with(
        &self,
        width: usize,
        height: usize,
        source: impl Fn(f64, f64) -> (f64, f64),
    ) -> GrayImageF32 {
        GrayImageF32::from_fn(width, height, |u, v| {
            let (su, sv) = source(u as f64, v as f64);
            self.value(su, sv) as f32
        })
    }
}

/// The point `p` with `p + w(p) = q`.
pub fn invert(motion: &MotionModel, u: f64, v: f64) -> (f64, f64) {
    let (mut pu, mut pv) = (u, v);
    for _ in 0..30 {
        let (dx, dy) = motion.displacement(pu, pv);
        let (nu, nv) = (u - dx, v - dy);
        let done = (nu - pu).abs() + (nv - pv).abs() < 1e-12;
        (pu, pv) = (nu, nv);
        if done {
            break;
        }
    }
    (pu, pv)
}

/// Adds seeded Gaussian noise of standard deviation `sigma` gray levels.
pub fn add_noise(image: &mut GrayImageF32, sigma: f64, seed: u64) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let normal = Normal::new(0.0, sigma.max(0.0)).unwrap_or_else(|_| Normal::new(0.0, 0.0).unwrap());
    for p in image.as_mut_slice() {
        *p += normal.sample(&mut rng) as f32;
    }
}

/// The benchmark pair: a procedural texture moved by issue 6's small similarity
/// (t = (1.5, -1) px, 0.01 rad, scale 1.01 about the image centre), or by its translation
/// alone when `rotate_and_scale` is false, each image with Gaussian noise σ = 2, rounded to
/// 8 bits. Shared by the criterion benches, `vservo bench` and the CPU-time example, so they
/// all time the same work.
pub fn similarity_pair(
    width: usize,
    height: usize,
    rotate_and_scale: bool,
) -> (crate::image::GrayImage, crate::image::GrayImage) {
    use crate::motion::MotionModelKind;
    let (s, th) = if rotate_and_scale { (1.01f64, 0.01f64) } else { (1.0, 0.0) };
    let o = [(width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0];
    let truth = MotionModel::new(
        MotionModelKind::Affine,
        o,
        [1.5, -1.0, s * th.cos() - 1.0, -s * th.sin(), s * th.sin(), s * th.cos() - 1.0, 0.0, 0.0],
    );
    let t = SineTexture::new(11, 24, 0.2, 35.0);
    let mut a = t.render(width, height, None);
    add_noise(&mut a, 2.0, 1);
    let mut b = t.render(width, height, Some(&truth));
    add_noise(&mut b, 2.0, 2);
    (a.to_u8(), b.to_u8())
}

/// The known affine motion of the photo pairs, `d(p) = c + M (p - centre)` about the image
/// centre: `(c1, c2, a1, a2, a3, a4)` = (1.3, -0.8, 0.01, -0.012, 0.008, -0.005), a
/// translation of about 1.5 px with a rotation of about 0.01 rad and a scaling of 1 to 2 %.
/// `scripts/peers/ecc.py` uses the same.
pub fn photo_motion(w: usize, h: usize) -> MotionModel {
    let centre = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    MotionModel::new(MotionModelKind::Affine, centre, [1.3, -0.8, 0.01, -0.012, 0.008, -0.005, 0.0, 0.0])
}

/// A pair of `w × h` images of a photograph under [`photo_motion`]: the photo's luma `P`
/// (`sw × sh`) as a continuous image `T(x) = Σ_s P(s) G(s - x) / Σ_s G(s - x)` (Gaussian
/// `σ = 0.7` photo pixels, 7 taps), image 1 `T(o + k p)`, image 2 `T(o + k A⁻¹(p))` with
/// `A(p) = p + d(p)`, so `I2(p + d(p)) = I1(p)` exactly; `k = min(1, (sw - 24) / w,
/// (sh - 24) / h)` (a centred crop at the photo's scale when it is large enough, else the
/// photo magnified), `o` centring the view; then Gaussian noise `σ = 2` gray levels (seeds
/// 1 and 2) and rounding to 8 bits. `scripts/peers/ecc.py` builds its pairs the same way
/// (with numpy's noise).
pub fn photo_pair(photo: &GrayImage, w: usize, h: usize) -> (GrayImage, GrayImage) {
    let (sw, sh) = (photo.width(), photo.height());
    let k = (1.0f64).min((sw as f64 - 24.0) / w as f64).min((sh as f64 - 24.0) / h as f64);
    let (ou, ov) =
        ((sw as f64 - 1.0 - k * (w as f64 - 1.0)) / 2.0, (sh as f64 - 1.0 - k * (h as f64 - 1.0)) / 2.0);
    let sigma = 0.7f64;
    let data = photo.as_slice();
    let sample = |x: f64, y: f64| -> f32 {
        let (cx, cy) = (x.round() as i64, y.round() as i64);
        let g = |d: f64| (-d * d / (2.0 * sigma * sigma)).exp();
        let wx: [f64; 7] = std::array::from_fn(|i| g((cx + i as i64 - 3) as f64 - x));
        let wy: [f64; 7] = std::array::from_fn(|j| g((cy + j as i64 - 3) as f64 - y));
        let (mut acc, mut norm) = (0.0, 0.0);
        for (j, &gy) in wy.iter().enumerate() {
            let jj = (cy + j as i64 - 3).clamp(0, sh as i64 - 1) as usize;
            for (i, &gx) in wx.iter().enumerate() {
                let ii = (cx + i as i64 - 3).clamp(0, sw as i64 - 1) as usize;
                acc += gx * gy * f64::from(data[jj * sw + ii]);
                norm += gx * gy;
            }
        }
        (acc / norm) as f32
    };
    let truth = photo_motion(w, h);
    let mut a = GrayImageF32::from_fn(w, h, |u, v| sample(ou + k * u as f64, ov + k * v as f64));
    let mut b = GrayImageF32::from_fn(w, h, |u, v| {
        let (pu, pv) = invert(&truth, u as f64, v as f64);
        sample(ou + k * pu, ov + k * pv)
    });
    add_noise(&mut a, 2.0, 1);
    add_noise(&mut b, 2.0, 2);
    (a.to_u8(), b.to_u8())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::motion::model::MotionModelKind;

    #[test]
    fn warped_image_follows_the_motion() {
        let t = SineTexture::new(3, 20, 0.2, 30.0);
        let m = MotionModel::new(
            MotionModelKind::Affine,
            [20.0, 20.0],
            [1.5, -1.0, 0.01, -0.01, 0.01, 0.01, 0.0, 0.0],
        );
        let i2 = t.render(40, 40, Some(&m));
        let (dx, dy) = m.displacement(10.0, 12.0);
        // I2(p + w(p)) = T(p): check at a pixel of image 2 through the inverse.
        let (pu, pv) = invert(&m, 17.0, 25.0);
        let (ddx, ddy) = m.displacement(pu, pv);
        assert!((pu + ddx - 17.0).abs() < 1e-9 && (pv + ddy - 25.0).abs() < 1e-9);
        assert!((i2.at(17, 25) as f64 - t.value(pu, pv)).abs() < 1e-3);
        assert!(dx.is_finite() && dy.is_finite());
    }
}

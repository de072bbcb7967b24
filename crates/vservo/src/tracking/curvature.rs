//! The part of a camera rotation's image motion that the affine model's fit over the
//! support cannot hold, as a velocity at the object's centre.

use nalgebra::Vector2;

use crate::camera::{CameraIntrinsics, NormalizedPoint, PixelPoint};
use crate::detection::SupportMask;
use crate::image::GrayImage;

use super::support::for_each_set_pixel;

/// The velocity the affine model's fit misses at `s`, for a camera rotating at `ω` seen over
/// `support` (normalized, 1/s).
///
/// The rotation's field has quadratic terms, `ẋ = x y ωx - (1 + x²) ωy`,
/// `ẏ = (1 + y²) ωx - x y ωy`. The least-squares affine fit of a quadratic `q` over a region
/// with centre `c` and second central moments `σxx, σxy, σyy` (third moments negligible, as for
/// a square) is `q(c) + σ·(the quadratic's second derivative)/2 + ∇q(c)·(p - c)`, so at `s` it
/// misses `q(s) - fit(s)`:
///
/// ```text
/// Δx² = (sx - cx)² - σxx,   Δxy = (sx - cx)(sy - cy) - σxy,   Δy² = (sy - cy)² - σyy
/// Δẋ = Δxy ωx - Δx² ωy,     Δẏ = Δy² ωx - Δxy ωy
/// ```
///
/// Integrated, the fit's `-σxx ωy` is a bias of the position proportional to the angle the
/// camera turned (a 20 × 20 cm square at 1 m: about 0.6 px per radian).
pub fn rotation_curvature_correction(
    camera: &CameraIntrinsics,
    support: &SupportMask,
    s: NormalizedPoint,
    rotation: Vector2<f64>,
) -> Vector2<f64> {
    let (mut n, mut su, mut sv, mut suu, mut suv, mut svv) = (0usize, 0.0, 0.0, 0.0, 0.0, 0.0);
    for_each_set_pixel(support, |u, v| {
        let (u, v) = (u as f64, v as f64);
        n += 1;
        su += u;
        sv += v;
        suu += u * u;
        suv += u * v;
        svv += v * v;
    });
    if n == 0 {
        return Vector2::zeros();
    }
    let k = n as f64;
    let (cu, cv) = (su / k, sv / k);
    let (px, py) = (camera.px(), camera.py());
    let sxx = (suu / k - cu * cu) / (px * px);
    let sxy = (suv / k - cu * cv) / (px * py);
    let syy = (svv / k - cv * cv) / (py * py);
    let c = camera.to_normalized(PixelPoint::new(cu, cv));
    let (dx, dy) = (s.x - c.x, s.y - c.y);
    let (xx, xy, yy) = (dx * dx - sxx, dx * dy - sxy, dy * dy - syy);
    let (wx, wy) = (rotation.x, rotation.y);
    Vector2::new(xy * wx - xx * wy, yy * wx - xy * wy)
}

/// The velocity the affine fit misses at `s`, for a camera rotating at `ω`, as the motion
/// estimator's own fit misses it: its weights and the image's gradients included (normalized,
/// 1/s). `None` if the weighted fit is singular (no texture) or the weights are not of this
/// image.
///
/// The estimator fits the affine model to the brightness constancy constraint, pixel `p`
/// weighted by its robust weight `w(p)` and seen through its gradient `g(p) = ∇I(p)`. Fed the
/// rotation's quadratic field `q(p) = (xy ωx - x² ωy, y² ωx - xy ωy)` (its affine part is fitted
/// exactly), that fit is
///
/// ```text
/// θ = argmin Σ_support w(p) (g(p)ᵀ (A(p) θ - q(p)))²,     Δ = q(s) - A(s) θ
/// ```
///
/// with `A(p)` the affine basis. The moments of [`rotation_curvature_correction`] are this
/// fit's for a texture whose gradient energy is spread evenly over the support; a real texture
/// weighs its own pixels, and the difference is a bias of the position proportional to the
/// angle turned, the same at every seed of the noise.
#[allow(clippy::too_many_arguments)]
pub fn weighted_rotation_curvature_correction(
    camera: &CameraIntrinsics,
    image: &GrayImage,
    weights: &crate::image::GrayImageF32,
    support: &SupportMask,
    bbox: Option<[usize; 4]>,
    s: NormalizedPoint,
    rotation: Vector2<f64>,
) -> Option<Vector2<f64>> {
    use nalgebra::{Matrix6, Vector6};
    let (w, h) = image.dimensions();
    if weights.dimensions() != (w, h) || support.dimensions() != (w, h) || w < 5 || h < 5 {
        return None;
    }
    let [u0, v0, u1, v1] = bbox?;
    let (px, py, cu, cv) = (camera.px(), camera.py(), camera.u0(), camera.v0());
    let sp = camera.to_pixel(s);
    let at = |u: usize, v: usize| f64::from(image.at(u, v));
    let quadratic =
        |x: f64, y: f64| (x * y * rotation.x - x * x * rotation.y, y * y * rotation.x - x * y * rotation.y);
    // The lower triangle of the normal matrix only, which is all the Cholesky factorisation
    // reads; each entry summed as `(wt row_i) row_j`, the terms and order of `wt row rowᵀ`.
    let (mut normal, mut rhs) = ([[0f64; 6]; 6], [0f64; 6]);
    // The estimator's gradient: the 5-tap central difference, away from the image's rim.
    for v in v0.max(2)..=v1.min(h - 3) {
        for u in u0.max(2)..=u1.min(w - 3) {
            let wt = f64::from(weights.at(u, v));
            if !support.at(u, v) || wt <= 0.0 {
                continue;
            }
            let gx = (8.0 * (at(u + 1, v) - at(u - 1, v)) - (at(u + 2, v) - at(u - 2, v))) / 12.0;
            let gy = (8.0 * (at(u, v + 1) - at(u, v - 1)) - (at(u, v + 2) - at(u, v - 2))) / 12.0;
            // Offsets from s in pixels keep the system well scaled; the field in normalized units.
            let (du, dv) = (u as f64 - sp.u, v as f64 - sp.v);
            let row = [gx, gx * du, gx * dv, gy, gy * du, gy * dv];
            let (qx, qy) = quadratic((u as f64 - cu) / px, (v as f64 - cv) / py);
            for (i, normal) in normal.iter_mut().enumerate() {
                let a = wt * row[i];
                for (n, &r) in normal.iter_mut().zip(&row).take(i + 1) {
                    *n += a * r;
                }
            }
            let b = wt * (gx * qx + gy * qy);
            for (r, &x) in rhs.iter_mut().zip(&row) {
                *r += b * x;
            }
        }
    }
    let normal = Matrix6::from_fn(|i, j| if j <= i { normal[i][j] } else { 0.0 });
    let theta = normal.cholesky()?.solve(&Vector6::from(rhs));
    if !theta.iter().all(|t| t.is_finite()) {
        return None;
    }
    // The affine fit at s is its constant terms (the offsets are from s).
    let (qx, qy) = quadratic(s.x, s.y);
    Some(Vector2::new(qx - theta[0], qy - theta[3]))
}

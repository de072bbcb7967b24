//! The eigen-decomposition of a small real symmetric matrix, `A = V diag(λ) Vᵀ`, by the cyclic
//! Jacobi method.
//!
//! Why not `nalgebra::SymmetricEigen`: for some matrices (nalgebra issue #1109, open in 0.33)
//! it returns the right eigenvalues but pairs two of them with each other's eigenvectors. The
//! depth estimator's normal matrices, whose eigenvalues spread over eight decades, hit it: in
//! one noisy triangle run a 6×6 normal matrix came back with its weakest direction (the depth)
//! labelled as a well-measured one, `‖A v − λ v‖ = 4.5·10⁴` for `λ = 12.7`, and the reported
//! depth sigma fell sixty-fold between two frames. The matrix is kept in this module's tests.
//! Jacobi rotations cost more (68 M instructions in a triangle run against nalgebra's 46 M, see
//! BENCHMARKS.md), but each one is exact to rounding, and with a relative stopping test the
//! small eigenvalues of a positive definite matrix keep their relative accuracy (Demmel and
//! Veselić, 1992), which is what a covariance needs.

use nalgebra::{SMatrix, SVector};

/// Eigenvalues (unsorted) and the matching unit eigenvectors (columns).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SymmetricEigen<const N: usize> {
    /// `λ_i`.
    pub eigenvalues: SVector<f64, N>,
    /// `v_i` in column `i`: orthonormal.
    pub eigenvectors: SMatrix<f64, N, N>,
}

/// Sweeps after which the iteration stops even if not converged: a bound on the work, far
/// above what cyclic Jacobi's quadratic convergence needs (the 500 random 6×6 matrices of the
/// tests, eigenvalues over 12 decades, take 5 to 8 sweeps, the last finding nothing to do).
const MAX_SWEEPS: usize = 60;

impl<const N: usize> SymmetricEigen<N> {
    /// The decomposition of the symmetric part of `a`, `(a + aᵀ)/2`. A matrix with a NaN or
    /// infinite entry gives NaN eigenvalues (and the identity), without iterating.
    ///
    /// ```
    /// use nalgebra::Matrix3;
    /// use vservo::estimation::symmetric_eigen::SymmetricEigen;
    /// let a = Matrix3::new(2.0, 1.0, 0.0, 1.0, 2.0, 0.0, 0.0, 0.0, 5.0);
    /// let e = SymmetricEigen::new(&a);
    /// for i in 0..3 {
    ///     let v = e.eigenvectors.column(i);
    ///     assert!((a * v - v * e.eigenvalues[i]).norm() < 1e-12);
    /// }
    /// let mut l: Vec<f64> = e.eigenvalues.iter().copied().collect();
    /// l.sort_by(f64::total_cmp);
    /// assert!((l[0] - 1.0).abs() < 1e-12 && (l[1] - 3.0).abs() < 1e-12 && (l[2] - 5.0).abs() < 1e-12);
    /// ```
    pub fn new(a: &SMatrix<f64, N, N>) -> Self {
        let mut a = (a + a.transpose()) * 0.5;
        let mut v = SMatrix::<f64, N, N>::identity();
        if a.iter().any(|x| !x.is_finite()) {
            return Self { eigenvalues: SVector::repeat(f64::NAN), eigenvectors: v };
        }
        let scale = a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if scale > 0.0 {
            for _ in 0..MAX_SWEEPS {
                let mut off = 0.0;
                for p in 0..N {
                    for q in p + 1..N {
                        off += a[(p, q)] * a[(p, q)];
                    }
                }
                // Every element is set to zero once negligible (below), so this is the test
                // that all of them are.
                if off == 0.0 {
                    break;
                }
                let mut rotated = false;
                for p in 0..N {
                    for q in p + 1..N {
                        let apq = a[(p, q)];
                        // Negligible against both diagonal entries it couples: leave it (the
                        // relative-accuracy criterion of Demmel and Veselić).
                        if apq.abs() <= f64::EPSILON * (a[(p, p)].abs() * a[(q, q)].abs()).sqrt()
                            || apq.abs() <= f64::MIN_POSITIVE
                        {
                            a[(p, q)] = 0.0;
                            a[(q, p)] = 0.0;
                            continue;
                        }
                        rotated = true;
                        // The rotation that zeroes a_pq: t = tan θ, the smaller root of
                        // t² + 2 τ t - 1 = 0, τ = (a_qq - a_pp) / (2 a_pq).
                        let tau = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                        let t = tau.signum() / (tau.abs() + (1.0 + tau * tau).sqrt());
                        let c = 1.0 / (1.0 + t * t).sqrt();
                        let s = t * c;
                        for k in 0..N {
                            let (akp, akq) = (a[(k, p)], a[(k, q)]);
                            a[(k, p)] = c * akp - s * akq;
                            a[(k, q)] = s * akp + c * akq;
                        }
                        for k in 0..N {
                            let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                            a[(p, k)] = c * apk - s * aqk;
                            a[(q, k)] = s * apk + c * aqk;
                        }
                        a[(p, q)] = 0.0;
                        a[(q, p)] = 0.0;
                        for k in 0..N {
                            let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                            v[(k, p)] = c * vkp - s * vkq;
                            v[(k, q)] = s * vkp + c * vkq;
                        }
                    }
                }
                if !rotated {
                    break;
                }
            }
        }
        Self { eigenvalues: a.diagonal(), eigenvectors: v }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Matrix6;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn check<const N: usize>(a: &SMatrix<f64, N, N>, e: &SymmetricEigen<N>) {
        let norm = a.norm();
        let vtv = e.eigenvectors.transpose() * e.eigenvectors;
        assert!((vtv - SMatrix::<f64, N, N>::identity()).norm() < 1e-13, "not orthonormal: {vtv}");
        for i in 0..N {
            let v = e.eigenvectors.column(i);
            let r = (a * v - v * e.eigenvalues[i]).norm();
            assert!(r <= 1e-13 * norm, "pair {i}: ‖A v - λ v‖ = {r:e}, ‖A‖ = {norm:e}");
        }
    }

    /// The normal matrix of the depth estimator's run (seed 14 of the noisy triangle, 131
    /// frames) on which `nalgebra::SymmetricEigen` 0.33 swaps the eigenvectors of 12.7 and
    /// 45 392: its weakest direction is the depth, along the optical axis
    /// `z_c = (0.411, 0.812, -0.415)`.
    #[rustfmt::skip]
    fn swapped_by_nalgebra() -> Matrix6<f64> {
        Matrix6::from_column_slice(&[
            57702.39655356868, -16559.740614879844, 16362.822175644063, -2385769.018679396, -241718.15028434465, -625771.1227272374,
            -16559.740614879844, 51457.82046536788, 17138.737242764506, 249069.869553312, -3021179.371549289, -272654.01918483153,
            16362.822175644063, 17138.737242764506, 56253.12532917338, -607260.4849935704, 259829.16140459472, -2285305.8054001606,
            -2385769.018679396, 249069.869553312, -607260.4849935704, 239402153.24556595, 43857638.84766121, 80506015.78619756,
            -241718.15028434465, -3021179.371549289, 259829.16140459472, 43857638.84766121, 282026887.7344503, -48727876.81402527,
            -625771.1227272374, -272654.01918483153, -2285305.8054001606, 80506015.78619756, -48727876.81402527, 222877406.03642187,
        ])
    }

    #[test]
    fn the_matrix_nalgebra_gets_wrong_is_decomposed_exactly() {
        let a = swapped_by_nalgebra();
        let e = SymmetricEigen::new(&a);
        check(&a, &e);
        let i = e.eigenvalues.imin();
        assert!((e.eigenvalues[i] - 12.6997).abs() < 1e-3, "{}", e.eigenvalues[i]);
        // The weakest direction is the depth: its position part lies along the optical axis.
        let v = e.eigenvectors.column(i);
        let z_c = nalgebra::Vector3::new(0.41060951470386686, 0.8121438265914468, -0.414514452539422);
        let along = v.fixed_rows::<3>(0).dot(&z_c).abs();
        assert!(along > 0.99, "position part of the weakest direction · z_c = {along}");
    }

    #[test]
    fn random_symmetric_matrices_over_many_decades_are_decomposed_exactly() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for case in 0..500 {
            // A = Q diag(λ) Qᵀ with λ spread over up to 12 decades, some negative, some equal.
            let q = Matrix6::<f64>::from_fn(|_, _| rng.gen_range(-1.0..1.0)).qr().q();
            let mut l = SVector::<f64, 6>::from_fn(|_, _| 10f64.powf(rng.gen_range(-4.0..8.0)));
            if case % 5 == 0 {
                l[1] = l[0];
            }
            if case % 7 == 0 {
                l[2] = -l[2];
            }
            let a = q * Matrix6::from_diagonal(&l) * q.transpose();
            let e = SymmetricEigen::new(&a);
            check(&a, &e);
            let mut got: Vec<f64> = e.eigenvalues.iter().copied().collect();
            let mut want: Vec<f64> = l.iter().copied().collect();
            got.sort_by(f64::total_cmp);
            want.sort_by(f64::total_cmp);
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-9 * w.abs() + 1e-12 * a.norm(),
                    "case {case}: {got:?} vs {want:?}"
                );
            }
        }
    }

    #[test]
    fn a_non_finite_matrix_gives_nan_eigenvalues() {
        for bad in [f64::NAN, f64::INFINITY] {
            let mut a = Matrix6::<f64>::identity();
            a[(2, 4)] = bad;
            let e = SymmetricEigen::new(&a);
            assert!(e.eigenvalues.iter().all(|l| l.is_nan()), "{bad}: {}", e.eigenvalues);
            // What the depth estimator's solves test before using a decomposition.
            let lmax = e.eigenvalues.max();
            assert!(!(lmax.is_finite() && lmax > 0.0), "{bad}: λ_max = {lmax}");
        }
    }

    #[test]
    fn zero_and_diagonal_matrices_are_returned_as_they_are() {
        let e = SymmetricEigen::new(&Matrix6::<f64>::zeros());
        assert_eq!(e.eigenvalues, SVector::<f64, 6>::zeros());
        assert_eq!(e.eigenvectors, Matrix6::identity());
        let d = Matrix6::from_diagonal(&SVector::<f64, 6>::new(3.0, 1.0, 2.0, 6.0, 5.0, 4.0));
        let e = SymmetricEigen::new(&d);
        assert_eq!(e.eigenvalues, d.diagonal());
    }
}

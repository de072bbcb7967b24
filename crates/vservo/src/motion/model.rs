//! Parametric 2-D motion models in pixel coordinates about an origin (`RMR.md`), and their
//! normalized-coordinate form (SPEC section 5).

use crate::camera::CameraIntrinsics;

/// Which parametric model: how many parameters it has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MotionModelKind {
    /// Translation `(c1, c2)`: 2 parameters.
    Constant,
    /// Translation and a 2x2 linear part: 6 parameters.
    Affine,
    /// Affine plus the two quadratic terms of a planar scene's motion: 8 parameters.
    Quadratic,
}

impl MotionModelKind {
    /// Number of motion parameters (without the intensity offset).
    pub fn parameter_count(self) -> usize {
        match self {
            MotionModelKind::Constant => 2,
            MotionModelKind::Affine => 6,
            MotionModelKind::Quadratic => 8,
        }
    }

    /// The model's name as the CLI spells it (`constant`, `affine`, `quadratic`).
    pub fn name(self) -> &'static str {
        match self {
            MotionModelKind::Constant => "constant",
            MotionModelKind::Affine => "affine",
            MotionModelKind::Quadratic => "quadratic",
        }
    }

    /// The model named `name` (`constant`, `affine`, `quadratic`).
    pub fn from_name(name: &str) -> Option<Self> {
        match name {
            "constant" => Some(MotionModelKind::Constant),
            "affine" => Some(MotionModelKind::Affine),
            "quadratic" => Some(MotionModelKind::Quadratic),
            _ => None,
        }
    }
}

/// A 2-D parametric motion in pixel coordinates (`u` the column, `v` the row, pixel centres
/// at integers) about an origin `(xc, yc)`, `x = u - xc`, `y = v - yc`. A point at `(u, v)`
/// in image 1 moves to `(u + dx, v + dy)` in image 2:
///
/// ```text
/// constant : dx = c1                                  dy = c2
/// affine   : dx = c1 + a1 x + a2 y                    dy = c2 + a3 x + a4 y
/// quadratic: dx = c1 + a1 x + a2 y + q1 x² + q2 x y   dy = c2 + a3 x + a4 y + q1 x y + q2 y²
/// ```
///
/// Parameters are stored in the order `[c1, c2, a1, a2, a3, a4, q1, q2]`; the terms a model
/// does not have are 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionModel {
    kind: MotionModelKind,
    origin: [f64; 2],
    params: [f64; 8],
}

impl MotionModel {
    /// A model of `kind` about `origin` with `params = [c1, c2, a1, a2, a3, a4, q1, q2]`;
    /// the terms `kind` does not have are set to 0.
    pub fn new(kind: MotionModelKind, origin: [f64; 2], params: [f64; 8]) -> Self {
        let mut params = params;
        params[kind.parameter_count()..].iter_mut().for_each(|p| *p = 0.0);
        Self { kind, origin, params }
    }

    /// The zero motion of `kind` about `origin`.
    pub fn zero(kind: MotionModelKind, origin: [f64; 2]) -> Self {
        Self { kind, origin, params: [0.0; 8] }
    }

    /// The model's kind.
    pub fn kind(&self) -> MotionModelKind {
        self.kind
    }
    /// The origin `(xc, yc)` in pixels.
    pub fn origin(&self) -> [f64; 2] {
        self.origin
    }
    /// `[c1, c2, a1, a2, a3, a4, q1, q2]`.
    pub fn params(&self) -> [f64; 8] {
        self.params
    }
    /// The translation at the origin, `(c1, c2)`.
    pub fn translation(&self) -> (f64, f64) {
        (self.params[0], self.params[1])
    }

    /// Whether every parameter and the origin are finite.
    pub fn is_finite(&self) -> bool {
        self.params.iter().chain(&self.origin).all(|p| p.is_finite())
    }

    /// The displacement `(dx, dy)` of the point at pixel `(u, v)`.
    pub fn displacement(&self, u: f64, v: f64) -> (f64, f64) {
        let [c1, c2, a1, a2, a3, a4, q1, q2] = self.params;
        let x = u - self.origin[0];
        let y = v - self.origin[1];
        let qd = q1 * x + q2 * y;
        (c1 + a1 * x + a2 * y + qd * x, c2 + a3 * x + a4 * y + qd * y)
    }

    /// The same motion field expressed about another origin (exact: each model family is
    /// closed under a change of origin). With `x = x' + d`, the quadratic terms keep their
    /// values and feed the affine and constant terms.
    pub fn with_origin(&self, origin: [f64; 2]) -> Self {
        let [_, _, a1, a2, a3, a4, q1, q2] = self.params;
        // New origin's position in the old coordinates.
        let dxo = origin[0] - self.origin[0];
        let dyo = origin[1] - self.origin[1];
        let (c1, c2) = self.displacement(origin[0], origin[1]);
        // Jacobian of the field at the new origin gives the new linear part.
        let na1 = a1 + 2.0 * q1 * dxo + q2 * dyo;
        let na2 = a2 + q2 * dxo;
        let na3 = a3 + q1 * dyo;
        let na4 = a4 + q1 * dxo + 2.0 * q2 * dyo;
        Self { kind: self.kind, origin, params: [c1, c2, na1, na2, na3, na4, q1, q2] }
    }

    /// The same motion with another kind: higher terms are dropped or added as 0.
    pub fn with_kind(&self, kind: MotionModelKind) -> Self {
        Self::new(kind, self.origin, self.params)
    }

    /// The motion at the pyramid level `level` (pixel coordinates divided by `2^level`):
    /// translation and origin scale by `2^-level`, affine terms stay, quadratic terms scale
    /// by `2^level`.
    pub fn at_level(&self, level: i32) -> Self {
        let s = 2f64.powi(-level);
        let p = self.params;
        Self {
            kind: self.kind,
            origin: [self.origin[0] * s, self.origin[1] * s],
            params: [p[0] * s, p[1] * s, p[2], p[3], p[4], p[5], p[6] / s, p[7] / s],
        }
    }

    /// The model in SPEC section 5's normalized coordinates `x = (u - u0)/px`,
    /// `y = (v - v0)/py`: the displacement of normalized coordinates
    ///
    /// ```text
    /// x' = a1 + a2 x + a3 y + b1 x² + b2 x y,   y' = a4 + a5 x + a6 y + b1 x y + b2 y²
    /// ```
    ///
    /// obtained by moving the origin to the principal point `(u0, v0)` and then
    /// `a1 = c1/px, a2 = a1_pix, a3 = a2_pix py/px, a4 = c2/py, a5 = a3_pix px/py, a6 = a4_pix,
    /// b1 = q1 px, b2 = q2 py`.
    pub fn to_normalized(&self, intrinsics: &CameraIntrinsics) -> NormalizedMotion {
        let (px, py) = (intrinsics.px(), intrinsics.py());
        let m = self.with_origin([intrinsics.u0(), intrinsics.v0()]);
        let [c1, c2, a1, a2, a3, a4, q1, q2] = m.params;
        NormalizedMotion { a: [c1 / px, a1, a2 * py / px, c2 / py, a3 * px / py, a4], b: [q1 * px, q2 * py] }
    }

    /// The pixel model about `origin` of a normalized-coordinate motion (inverse of
    /// [`to_normalized`](Self::to_normalized)).
    pub fn from_normalized(
        kind: MotionModelKind,
        motion: &NormalizedMotion,
        intrinsics: &CameraIntrinsics,
        origin: [f64; 2],
    ) -> Self {
        let (px, py) = (intrinsics.px(), intrinsics.py());
        let [a1, a2, a3, a4, a5, a6] = motion.a;
        let [b1, b2] = motion.b;
        let at_principal = Self {
            kind,
            origin: [intrinsics.u0(), intrinsics.v0()],
            params: [a1 * px, a4 * py, a2, a3 * px / py, a5 * py / px, a6, b1 / px, b2 / py],
        };
        at_principal.with_origin(origin).with_kind(kind)
    }
}

/// SPEC section 5's motion parameters in normalized coordinates:
/// `a = [a1, …, a6]`, `b = [b1, b2]`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NormalizedMotion {
    /// `a1 … a6`.
    pub a: [f64; 6],
    /// `b1, b2`.
    pub b: [f64; 2],
}

#[cfg(test)]
mod tests {
    use super::*;

    fn quad() -> MotionModel {
        MotionModel::new(
            MotionModelKind::Quadratic,
            [100.0, 80.0],
            [1.5, -1.0, 0.01, -0.02, 0.015, 0.005, 2e-5, -3e-5],
        )
    }

    #[test]
    fn change_of_origin_keeps_the_field() {
        let m = quad();
        let n = m.with_origin([17.0, 203.5]);
        for &(u, v) in &[(0.0, 0.0), (250.0, 13.0), (-40.0, 300.0)] {
            let (a, b) = m.displacement(u, v);
            let (c, d) = n.displacement(u, v);
            assert!((a - c).abs() < 1e-10 && (b - d).abs() < 1e-10);
        }
    }

    #[test]
    fn levels_scale_the_field() {
        let m = quad();
        let l2 = m.at_level(2);
        let (a, b) = m.displacement(37.0, 59.0);
        let (c, d) = l2.displacement(37.0 / 4.0, 59.0 / 4.0);
        assert!((a / 4.0 - c).abs() < 1e-12 && (b / 4.0 - d).abs() < 1e-12);
        assert_eq!(l2.at_level(-2), m);
    }

    #[test]
    fn normalized_round_trip_and_field() {
        let k = CameraIntrinsics::new(800.0, 760.0, 320.0, 240.0, 640, 480).unwrap();
        let m = quad();
        let n = m.to_normalized(&k);
        // Check the normalized field against the pixel one at a point.
        let (u, v) = (400.0, 100.0);
        let (x, y) = ((u - 320.0) / 800.0, (v - 240.0) / 760.0);
        let [a1, a2, a3, a4, a5, a6] = n.a;
        let [b1, b2] = n.b;
        let dxn = a1 + a2 * x + a3 * y + b1 * x * x + b2 * x * y;
        let dyn_ = a4 + a5 * x + a6 * y + b1 * x * y + b2 * y * y;
        let (dx, dy) = m.displacement(u, v);
        assert!((dxn * 800.0 - dx).abs() < 1e-9 && (dyn_ * 760.0 - dy).abs() < 1e-9);
        let back = MotionModel::from_normalized(MotionModelKind::Quadratic, &n, &k, m.origin());
        for (p, q) in back.params().iter().zip(m.params()) {
            assert!((p - q).abs() < 1e-12 * (1.0 + q.abs()));
        }
    }
}

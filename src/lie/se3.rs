//! SE(3): spatial rigid motions, tangent vectors `[U; Ω]` (translation first), right
//! trivialisation (formulation.md §1.1). The planar scenes of the paper run on [`super::se2`];
//! SE(3) is provided, tested and ready for the spatial model.

use super::group::LieGroup;
use super::series;
use nalgebra::{Matrix3, Matrix4, Matrix6, Vector3, Vector6};

pub type Vec6 = Vector6<f64>;
pub type Mat6 = Matrix6<f64>;
type V3 = Vector3<f64>;
type M3 = Matrix3<f64>;

/// skew(a): `skew(a) b = a × b`.
pub fn skew(a: &V3) -> M3 {
    M3::new(0.0, -a.z, a.y, a.z, 0.0, -a.x, -a.y, a.x, 0.0)
}

fn split(h: &Vec6) -> (V3, V3) {
    (V3::new(h[0], h[1], h[2]), V3::new(h[3], h[4], h[5]))
}

fn blocks(a: &M3, b: &M3, c: &M3, d: &M3) -> Mat6 {
    let mut m = Mat6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(c);
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

/// An element of SE(3): rotation R and position x.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3 {
    pub r: M3,
    pub x: V3,
}

impl Se3 {
    pub fn to_matrix(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0).copy_from(&self.r);
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.x);
        m
    }
}

/// exp_SO3(Ω) = I + a Ω̃ + b Ω̃², a = sin φ/φ, b = (1-cos φ)/φ² (formulation.md §1.1; series for
/// φ < 1e-3).
pub fn so3_exp(w: &V3) -> M3 {
    let p = w.norm();
    let s = skew(w);
    M3::identity() + series::sinc(p) * s + series::cosc2(p) * s * s
}

/// Right Jacobian of exp_SO3, `Rᵀ dR = skew(T_SO3(Ω) dΩ)`: T_SO3(Ω) = I - b Ω̃ + c Ω̃²,
/// b = (1-cos φ)/φ², c = (φ-sin φ)/φ³ (formulation.md §1.1; series: b for φ < 1e-3, c for φ < 0.1).
pub fn so3_rjac(w: &V3) -> M3 {
    let p = w.norm();
    let s = skew(w);
    M3::identity() - series::cosc2(p) * s + series::sinc3(p) * s * s
}

/// Inverse right Jacobian of exp_SO3: T_SO3^{-1}(Ω) = I + ½ Ω̃ + k Ω̃²,
/// k = (1 - (φ/2)cot(φ/2))/φ² (formulation.md §1.1; series for φ < 1e-2; singular at φ = 2π).
pub fn so3_rjac_inv(w: &V3) -> M3 {
    let p = w.norm();
    let s = skew(w);
    M3::identity() + 0.5 * s + series::kcoef(p) * s * s
}

/// `exp_SO3(Ω) - I = a Ω̃ + b Ω̃²` without forming I: a rotation near the identity keeps the
/// digits of its small entries on the diagonal too (`-b (φ² - Ω_i²)`).
pub fn so3_expm1(w: &V3) -> M3 {
    let p = w.norm();
    let s = skew(w);
    series::sinc(p) * s + series::cosc2(p) * s * s
}

/// `T_SO3^{-1}(Ω0 + δ) - T_SO3^{-1}(Ω0)` from δ, without the cancellation of the difference
/// (formulation.md §1.1): with `Ω = Ω0 + δ`, `Ω̃² - Ω̃0² = δ̃ Ω̃ + Ω̃0 δ̃`, so the change is
/// `½ δ̃ + k(φ) (δ̃ Ω̃ + Ω̃0 δ̃) + (k(φ) - k(φ0)) Ω̃0²`, the change of k by
/// [`series::kcoef_change`].
pub fn so3_rjac_inv_change(w0: &V3, dw: &V3) -> M3 {
    let w = w0 + dw;
    let (s0, sd, s) = (skew(w0), skew(dw), skew(&w));
    // φ² - φ0² = δ·(2Ω0 + δ)
    let dk = series::kcoef_change(w0.norm(), dw.dot(&(2.0 * w0 + dw)));
    0.5 * sd + series::kcoef(w.norm()) * (sd * s + s0 * sd) + dk * s0 * s0
}

/// `T_SO3(Ω0 + δ) - T_SO3(Ω0)` from δ, as [`so3_rjac_inv_change`]:
/// `-b(φ) δ̃ - (b(φ) - b(φ0)) Ω̃0 + c(φ) (δ̃ Ω̃ + Ω̃0 δ̃) + (c(φ) - c(φ0)) Ω̃0²`.
pub fn so3_rjac_change(w0: &V3, dw: &V3) -> M3 {
    let w = w0 + dw;
    let (s0, sd, s) = (skew(w0), skew(dw), skew(&w));
    let (p, p0, dpsq) = (w.norm(), w0.norm(), dw.dot(&(2.0 * w0 + dw)));
    let (b, c) = (series::cosc2(p), series::sinc3(p));
    -b * sd - series::cosc2_change(p0, dpsq) * s0 + c * (sd * s + s0 * sd) + series::sinc3_change(p0, dpsq) * s0 * s0
}

/// Rotation vector of R in the ball |Ω| ≤ π (Shepperd's pivot, q0 ≥ 0).
pub fn so3_log(r: &M3) -> V3 {
    let tr = r.trace();
    let (q0, qv) = {
        let cands = [tr, r[(0, 0)], r[(1, 1)], r[(2, 2)]];
        let mut k = 0;
        for i in 1..4 {
            if cands[i] > cands[k] {
                k = i;
            }
        }
        let (q0, q1, q2, q3);
        if k == 0 {
            let t = (1.0 + tr).sqrt() * 2.0; // 4 q0
            q0 = 0.25 * t;
            q1 = (r[(2, 1)] - r[(1, 2)]) / t;
            q2 = (r[(0, 2)] - r[(2, 0)]) / t;
            q3 = (r[(1, 0)] - r[(0, 1)]) / t;
        } else {
            let (i, j, l) = match k {
                1 => (0, 1, 2),
                2 => (1, 2, 0),
                _ => (2, 0, 1),
            };
            let t = (1.0 + r[(i, i)] - r[(j, j)] - r[(l, l)]).sqrt() * 2.0; // 4 q_i
            let mut q = [0.0; 3];
            q[i] = 0.25 * t;
            q[j] = (r[(j, i)] + r[(i, j)]) / t;
            q[l] = (r[(l, i)] + r[(i, l)]) / t;
            q0 = (r[(l, j)] - r[(j, l)]) / t;
            q1 = q[0];
            q2 = q[1];
            q3 = q[2];
        }
        let qv = V3::new(q1, q2, q3);
        if q0 < 0.0 { (-q0, -qv) } else { (q0, qv) }
    };
    let n = qv.norm();
    if n < 1e-10 {
        2.0 * qv / q0
    } else {
        let phi = 2.0 * n.atan2(q0);
        qv * (phi / n)
    }
}

/// tilde (hat): R^6 -> se(3) as the 4x4 matrix `[Ω̃ U; 0 0]` (formulation.md §1.1).
pub fn hat(h: &Vec6) -> Matrix4<f64> {
    let (u, w) = split(h);
    let mut m = Matrix4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&skew(&w));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&u);
    m
}

pub fn vee(m: &Matrix4<f64>) -> Vec6 {
    Vec6::new(m[(0, 3)], m[(1, 3)], m[(2, 3)], m[(2, 1)], m[(0, 2)], m[(1, 0)])
}

/// ad_h = `[Ω̃ Ũ; 0 Ω̃]`, `ad_a b = vee([tilde a, tilde b])` ([P] (A.8)-(A.11), formulation.md §1.1).
pub fn ad(h: &Vec6) -> Mat6 {
    let (u, w) = split(h);
    let sw = skew(&w);
    blocks(&sw, &skew(&u), &M3::zeros(), &sw)
}

/// breve(w), w = [f; m]: `ad_xᵀ w = breve(w) x`.
pub fn breve(w: &Vec6) -> Mat6 {
    let (f, m) = split(w);
    let sf = skew(&f);
    blocks(&M3::zeros(), &sf, &sf, &skew(&m))
}

/// Ad_H = `[R  x̃R; 0 R]`, `Ad_H ξ = vee(H tilde(ξ) H^{-1})` (formulation.md §1.1).
pub fn adj(g: &Se3) -> Mat6 {
    blocks(&g.r, &(skew(&g.x) * g.r), &M3::zeros(), &g.r)
}

/// Right Jacobian of exp, the paper's T(h) ([P] (A.19)-(A.21)): `exp(h)^{-1} d exp(h) =
/// tilde(T(h) dh)`, `T(h) = [T_SO3(Ω) T_UΩ; 0 T_SO3(Ω)]` with T_UΩ of formulation.md §1.1 (its
/// series for φ < 1e-3, error O(φ⁴)).
pub fn rjac(h: &Vec6) -> Mat6 {
    let (u, w) = split(h);
    let p = w.norm();
    let su = skew(&u);
    let sw = skew(&w);
    let wu = w.dot(&u);
    let tuw = if p < 1e-3 {
        let p2 = p * p;
        -0.5 * (1.0 - p2 / 12.0) * su + (1.0 / 6.0 - p2 / 120.0) * (su * sw + sw * su) + wu * ((1.0 / 12.0 - p2 / 180.0) * sw - (1.0 / 60.0) * sw * sw)
    } else {
        let a = p.sin() / p;
        let b = 2.0 * (1.0 - p.cos()) / (p * p);
        let p2 = p * p;
        -(0.5 * b) * su + ((1.0 - a) / p2) * (su * sw + sw * su) + (wu / p2) * ((b - a) * sw + (0.5 * b - 3.0 * (1.0 - a) / p2) * sw * sw)
    };
    let t = so3_rjac(&w);
    blocks(&t, &tuw, &M3::zeros(), &t)
}

/// Taylor coefficients in φ² of f6 (`|B_2k|/(2k)!`, k = 1..8) and f8 of [`rjac_inv`]; the
/// ratio of successive terms tends to `(φ/2π)²`, so 8 terms are exact to round-off for φ < 0.3.
const F6_SERIES: [f64; 8] =
    [1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 1.0 / 1209600.0, 1.0 / 47900160.0, 691.0 / 1307674368000.0, 1.0 / 74724249600.0, 3617.0 / 10670622842880000.0];
const F8_SERIES: [f64; 8] = [
    1.0 / 360.0,
    1.0 / 7560.0,
    1.0 / 201600.0,
    1.0 / 5987520.0,
    691.0 / 130767436800.0,
    1.0 / 6227020800.0,
    3617.0 / 762187345920000.0,
    43867.0 / 319318388573184000.0,
];
/// Below this rotation [`rjac_inv`] sums the series: the closed form of f8 cancels to
/// `ε/φ⁶` relative (its term in T^{-1} to `ε |U|/φ³`, 3e-12 at φ = 0.01, |U| = 0.034).
const RJAC_INV_SERIES_BELOW: f64 = 0.3;

fn horner(c: &[f64], x: f64) -> f64 {
    c.iter().rev().fold(0.0, |acc, c| acc * x + c)
}

/// Inverse right Jacobian T(h)^{-1} = `[T_SO3^{-1} T^{-1}_UΩ; 0 T_SO3^{-1}]`,
/// `T^{-1}_UΩ = ½Ũ + f6 (ŨΩ̃ + Ω̃Ũ) + f8 (ΩᵀU) Ω̃²` with the corrected coefficient f6
/// (formulation.md §1.1; series for f6, f8 for φ < 0.3, [`F8_SERIES`]).
pub fn rjac_inv(h: &Vec6) -> Mat6 {
    let (u, w) = split(h);
    let p = w.norm();
    let su = skew(&u);
    let sw = skew(&w);
    let (f6, f8) = if p < RJAC_INV_SERIES_BELOW {
        let p2 = p * p;
        (horner(&F6_SERIES, p2), horner(&F8_SERIES, p2))
    } else {
        let s2 = (0.5 * p).sin();
        ((2.0 - p / (0.5 * p).tan()) / (2.0 * p * p), (p * p.sin() + 4.0 * p.cos() + p * p - 4.0) / (4.0 * p.powi(4) * s2 * s2))
    };
    let ti = so3_rjac_inv(&w);
    let tiuw = 0.5 * su + f6 * (su * sw + sw * su) + f8 * w.dot(&u) * sw * sw;
    blocks(&ti, &tiuw, &M3::zeros(), &ti)
}

/// SE(3) (formulation.md §1.1).
impl LieGroup for Se3 {
    type Tangent = Vec6;
    type Jac = Mat6;
    type Algebra = Matrix4<f64>;

    fn identity() -> Self {
        Se3 { r: M3::identity(), x: V3::zeros() }
    }

    /// `(R_a R_b, x_a + R_a x_b)`.
    fn compose(&self, o: &Se3) -> Se3 {
        Se3 { r: self.r * o.r, x: self.x + self.r * o.x }
    }

    /// `(Rᵀ, -Rᵀ x)`.
    fn inverse(&self) -> Se3 {
        let rt = self.r.transpose();
        Se3 { r: rt, x: -(rt * self.x) }
    }

    /// `self^{-1} ∘ other`, computed without forming the inverse.
    fn between(&self, o: &Se3) -> Se3 {
        let rt = self.r.transpose();
        Se3 { r: rt * o.r, x: rt * (o.x - self.x) }
    }

    /// exp(h) = `[exp_SO3(Ω)  T_SO3(Ω)ᵀ U; 0 1]` (formulation.md §1.1).
    fn exp(h: &Vec6) -> Se3 {
        let (u, w) = split(h);
        Se3 { r: so3_exp(&w), x: so3_rjac(&w).transpose() * u }
    }

    /// log via a Shepperd quaternion, `U = T_SO3^{-T}(Ω) x` (accurate near 0 and near π; |Ω| ≤ π;
    /// formulation.md §1.1).
    fn log(&self) -> Vec6 {
        let w = so3_log(&self.r);
        let u = so3_rjac_inv(&w).transpose() * self.x;
        Vec6::new(u.x, u.y, u.z, w.x, w.y, w.z)
    }

    fn adj(&self) -> Mat6 {
        adj(self)
    }

    fn ad(h: &Vec6) -> Mat6 {
        ad(h)
    }

    fn hat(h: &Vec6) -> Matrix4<f64> {
        hat(h)
    }

    fn vee(m: &Matrix4<f64>) -> Vec6 {
        vee(m)
    }

    fn rjac(h: &Vec6) -> Mat6 {
        rjac(h)
    }

    fn rjac_inv(h: &Vec6) -> Mat6 {
        rjac_inv(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn expm4(a: &Matrix4<f64>) -> Matrix4<f64> {
        let s = 8;
        let b = a / f64::from(1 << s);
        let mut term = Matrix4::identity();
        let mut sum = Matrix4::identity();
        for k in 1..20 {
            term = term * b / k as f64;
            sum += term;
        }
        for _ in 0..s {
            sum = sum * sum;
        }
        sum
    }

    fn h_with_angle(p: f64) -> Vec6 {
        let axis = V3::new(0.3, -0.5, 0.8).normalize();
        let w = axis * p;
        Vec6::new(0.4, -0.2, 0.9, w.x, w.y, w.z)
    }

    const ANGLES: [f64; 6] = [0.0, 1e-9, 1e-4, 1.0, 2.5, PI - 1e-6];

    #[test]
    fn exp_matches_matrix_exponential() {
        for &p in &ANGLES {
            let h = h_with_angle(p);
            let e = Se3::exp(&h).to_matrix();
            let r = expm4(&hat(&h));
            assert!((e - r).norm() < 1e-13, "φ = {p}");
        }
    }

    #[test]
    fn rjac_matches_central_differences_of_exp() {
        for &p in &ANGLES {
            let h = h_with_angle(p);
            let t = rjac(&h);
            let e = Se3::exp(&h);
            for j in 0..6 {
                let mut dh = Vec6::zeros();
                let eps = 1e-6;
                dh[j] = eps;
                let f = e.between(&Se3::exp(&(h + dh))).log();
                let b = e.between(&Se3::exp(&(h - dh))).log();
                let col = (f - b) / (2.0 * eps);
                assert!((col - t.column(j)).norm() < 1e-8, "φ = {p}, column {j}");
            }
        }
    }

    #[test]
    fn rjac_inv_and_adj_identities() {
        for &p in &ANGLES {
            let h = h_with_angle(p);
            assert!((rjac(&h) * rjac_inv(&h) - Mat6::identity()).norm() < 1e-12, "φ = {p}");
            // T(-x) = Ad_{exp(x)} T(x)
            let lhs = rjac(&(-h));
            let rhs = adj(&Se3::exp(&h)) * rjac(&h);
            assert!((lhs - rhs).norm() < 1e-12, "φ = {p}");
        }
        let g = Se3::exp(&h_with_angle(1.2));
        let xi = Vec6::new(0.1, 0.2, -0.3, 0.5, -0.1, 0.4);
        let m = g.to_matrix();
        let rhs = vee(&(m * hat(&xi) * m.try_inverse().unwrap()));
        assert!((adj(&g) * xi - rhs).norm() < 1e-13);
        let w = Vec6::new(1.0, -2.0, 0.5, 0.3, 0.7, -0.2);
        assert!((ad(&xi).transpose() * w - breve(&w) * xi).norm() < 1e-14);
    }

    /// The changes of `T_SO3^{-1}`, `T_SO3` and `exp_SO3 - I` are the plain differences where
    /// those are accurate, and linear in a tiny change (from 1e-9 to 1e-12: 1e-3 of it, to
    /// the second-order part's 1e-9) where the plain differences keep only `ε` of it, from
    /// any `Ω0` below the series' 0.3 rad (above, the coefficients' closed-form differences
    /// keep `ε/|δ|` of theirs: 3e-4 of a 1e-12 change at 0.8 rad).
    #[test]
    fn changes_of_the_rotation_operators_are_the_differences_without_cancellation() {
        let dir = V3::new(0.2, -0.7, 0.4);
        for &p0 in &[0.0, 1e-4, 0.05, 0.8, 2.5] {
            let w0 = V3::new(0.3, -0.5, 0.8).normalize() * p0;
            let dw = dir * 0.3;
            let plain_inv = so3_rjac_inv(&(w0 + dw)) - so3_rjac_inv(&w0);
            let plain = so3_rjac(&(w0 + dw)) - so3_rjac(&w0);
            assert!((so3_rjac_inv_change(&w0, &dw) - plain_inv).norm() < 1e-14, "φ0 = {p0}");
            assert!((so3_rjac_change(&w0, &dw) - plain).norm() < 1e-14, "φ0 = {p0}");
            assert!((so3_expm1(&(w0 + dw)) - (so3_exp(&(w0 + dw)) - M3::identity())).norm() < 1e-15);
            for (f, name) in [(so3_rjac_inv_change as fn(&V3, &V3) -> M3, "T^-1"), (so3_rjac_change, "T")].into_iter().filter(|_| p0 < 0.3) {
                let (big, small) = (f(&w0, &(dir * 1e-9)), f(&w0, &(dir * 1e-12)));
                let err = (big * 1e-3 - small).norm() / small.norm();
                assert!(err < 1e-8, "{name} at φ0 = {p0}: linear to {err:e}");
            }
        }
        // exp - I keeps the diagonal's second-order digits: -(φ² - Ω_i²)/2
        let w = V3::new(1e-9, 2e-9, -3e-9);
        let e = so3_expm1(&w);
        assert!((e[(0, 0)] + 0.5 * (w.norm_squared() - w.x * w.x)).abs() < 1e-33);
    }

    proptest! {
        #[test]
        fn log_exp_round_trip(u in proptest::array::uniform3(-2.0..2.0f64), ax in proptest::array::uniform3(-1.0..1.0f64), p in 0.0..(PI - 1e-6)) {
            let a = V3::new(ax[0], ax[1], ax[2]);
            prop_assume!(a.norm() > 1e-3);
            let w = a.normalize() * p;
            let h = Vec6::new(u[0], u[1], u[2], w.x, w.y, w.z);
            let back = Se3::exp(&h).log();
            prop_assert!((back - h).norm() < 1e-9 * (1.0 + h.norm()), "{} vs {}", back, h);
        }

        #[test]
        fn exp_log_round_trip(u in proptest::array::uniform3(-2.0..2.0f64), ax in proptest::array::uniform3(-1.0..1.0f64), p in 0.0..(PI - 1e-6)) {
            let a = V3::new(ax[0], ax[1], ax[2]);
            prop_assume!(a.norm() > 1e-3);
            let w = a.normalize() * p;
            let g = Se3::exp(&Vec6::new(u[0], u[1], u[2], w.x, w.y, w.z));
            let back = Se3::exp(&g.log());
            prop_assert!((back.to_matrix() - g.to_matrix()).norm() < 1e-12);
        }
    }
}

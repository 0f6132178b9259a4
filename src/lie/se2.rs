//! SE(2): planar rigid motions, tangent vectors ordered `[u1, u2, φ]` (translation first, as in
//! the paper's (A.10) and in manif/Sophus). Right trivialisation throughout: `H ∘ exp(h)`,
//! velocities `Ḣ = H tilde(v)` (formulation.md §0, §1.2).
//!
//! A node is stored as `(x, y, θ)` with θ an *unwrapped* real, i.e. on the universal cover of
//! SO(2): relative rotations are plain differences of angles, so no ±π branch cut exists anywhere
//! in the beam model (formulation.md §1.2, "node parametrisation").

use super::group::LieGroup;
use super::series;
use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

pub type Vec3 = Vector3<f64>;
pub type Mat3 = Matrix3<f64>;

/// J = [[0,-1],[1,0]]: rotation by +90°.
#[inline]
pub fn jmat() -> Matrix2<f64> {
    Matrix2::new(0.0, -1.0, 1.0, 0.0)
}

#[inline]
fn jv(a: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-a.y, a.x)
}

/// R(θ) = cos θ I + sin θ J.
#[inline]
pub fn rot(theta: f64) -> Matrix2<f64> {
    let (s, c) = theta.sin_cos();
    Matrix2::new(c, -s, s, c)
}

/// V(φ) = (sin φ/φ) I + ((1 - cos φ)/φ) J: translation part of exp.
#[inline]
pub fn v_mat(phi: f64) -> Matrix2<f64> {
    let a = series::sinc(phi);
    let b = series::cosc1(phi);
    Matrix2::new(a, -b, b, a)
}

/// V(φ)^{-1} = α(φ) I - (φ/2) J (singular at φ = ±2π).
#[inline]
pub fn v_inv(phi: f64) -> Matrix2<f64> {
    let a = series::alpha(phi);
    let h = 0.5 * phi;
    Matrix2::new(a, h, -h, a)
}

/// An element of SE(2) with an unwrapped angle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se2 {
    pub x: f64,
    pub y: f64,
    pub theta: f64,
}

impl Se2 {
    pub const IDENTITY: Se2 = Se2 { x: 0.0, y: 0.0, theta: 0.0 };

    pub fn new(x: f64, y: f64, theta: f64) -> Self {
        Se2 { x, y, theta }
    }

    pub fn translation(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    pub fn rotation(&self) -> Matrix2<f64> {
        rot(self.theta)
    }

    /// Homogeneous 3x3 matrix `[R x; 0 1]`.
    pub fn to_matrix(&self) -> Mat3 {
        let r = self.rotation();
        Mat3::new(r[(0, 0)], r[(0, 1)], self.x, r[(1, 0)], r[(1, 1)], self.y, 0.0, 0.0, 1.0)
    }
}

/// log of a homogeneous matrix (angle from atan2, in (-π, π]); for data given as matrices.
pub fn log_matrix(m: &Mat3) -> Vec3 {
    let theta = m[(1, 0)].atan2(m[(0, 0)]);
    Se2::new(m[(0, 2)], m[(1, 2)], theta).log()
}

/// tilde (hat): R^3 -> se(2) as a 3x3 matrix `[φJ u; 0 0]` (formulation.md §1.2).
pub fn hat(h: &Vec3) -> Mat3 {
    Mat3::new(0.0, -h[2], h[0], h[2], 0.0, h[1], 0.0, 0.0, 0.0)
}

/// vee: inverse of [`hat`].
pub fn vee(m: &Mat3) -> Vec3 {
    Vec3::new(m[(0, 2)], m[(1, 2)], m[(1, 0)])
}

/// ad_h = `[φJ  -Ju; 0 0]`, so that `ad_a b = vee([hat a, hat b])` (formulation.md §1.2).
pub fn ad(h: &Vec3) -> Mat3 {
    let p = h[2];
    Mat3::new(0.0, -p, h[1], p, 0.0, -h[0], 0.0, 0.0, 0.0)
}

/// breve(w), w = [f; m]: `ad_xᵀ w = breve(w) x`.
pub fn breve(w: &Vec3) -> Mat3 {
    // ad_xᵀ w = [ φ Jᵀ f ; (-J x_u)·f ] = [ φ J f ... ] written as a matrix acting on x.
    // Jᵀf = (f2, -f1); (-J x_u)·f = x_u·(J f)... with J f = (-f2, f1): -(Jx_u)·f = x_u·(Jf).
    Mat3::new(0.0, 0.0, w[1], 0.0, 0.0, -w[0], -w[1], w[0], 0.0)
}

/// Ad_H = `[R  -Jx; 0 1]`: `Ad_H ξ = vee(H hat(ξ) H^{-1})` (formulation.md §1.2).
pub fn adj(g: &Se2) -> Mat3 {
    let r = g.rotation();
    Mat3::new(r[(0, 0)], r[(0, 1)], g.y, r[(1, 0)], r[(1, 1)], -g.x, 0.0, 0.0, 1.0)
}

/// Ad_{exp(-h)}: transports a right-trivialised perturbation across an increment h
/// (formulation.md §4: δq_{n+1} = Ad_{exp(-x)} δq_n + T(x) δx).
pub fn adj_exp_neg(h: &Vec3) -> Mat3 {
    adj(&Se2::exp(&(-h)))
}

/// Right Jacobian of exp, the paper's tangent operator T(h): `exp(h)^{-1} d exp(h) = hat(T(h) dh)`
/// ([P] (A.19)-(A.21); formulation.md §1.2):
/// `T(h) = [ (sinφ/φ) I - ((1-cosφ)/φ) J,  ((φ-sinφ)/φ² I + ((1-cosφ)/φ²) J) u;  0  1 ]`.
/// Series for |φ| < 1e-3 (sinφ/φ, (1-cosφ)/φ, (1-cosφ)/φ²) and |φ| < 0.1 ((φ-sinφ)/φ²), see
/// [`series`].
pub fn rjac(h: &Vec3) -> Mat3 {
    let p = h[2];
    let a = series::sinc(p);
    let b = series::cosc1(p);
    let c = series::sinc2(p);
    let d = series::cosc2(p);
    // top-right: (c I + d J) u
    let tr0 = c * h[0] - d * h[1];
    let tr1 = d * h[0] + c * h[1];
    Mat3::new(a, b, tr0, -b, a, tr1, 0.0, 0.0, 1.0)
}

/// Inverse right Jacobian T(h)^{-1} = `[α I + (φ/2) J,  β u - ½ J u; 0 1]`, α = (φ/2) cot(φ/2),
/// β = (1-α)/φ (formulation.md §1.2; series for |φ| < 1e-2; singular at φ = ±2π).
pub fn rjac_inv(h: &Vec3) -> Mat3 {
    let p = h[2];
    let a = series::alpha(p);
    let b = series::beta(p);
    let u = Vector2::new(h[0], h[1]);
    let tr = b * u - 0.5 * jv(u);
    Mat3::new(a, -0.5 * p, tr.x, 0.5 * p, a, tr.y, 0.0, 0.0, 1.0)
}

/// G(d, σ) = ∂(T^{-T}(d) σ)/∂d: the Jacobian w.r.t. d of `rjac_inv(d)ᵀ σ`, the geometric part
/// of the element stiffness (formulation.md §2.4):
/// `G = [0_2x2, (α' I - ½ J) σ_U; (β σ_U + ½ J σ_U)ᵀ, β' (u·σ_U)]` (series for |φ| < 1e-2).
pub fn rjac_inv_tr_mul_jac(d: &Vec3, sigma: &Vec3) -> Mat3 {
    let p = d[2];
    let su = Vector2::new(sigma[0], sigma[1]);
    let u = Vector2::new(d[0], d[1]);
    let top = series::alpha_prime(p) * su - 0.5 * jv(su);
    let bot = series::beta(p) * su + 0.5 * jv(su);
    Mat3::new(0.0, 0.0, top.x, 0.0, 0.0, top.y, bot.x, bot.y, series::beta_prime(p) * u.dot(&su))
}

/// SE(2) with an unwrapped angle (formulation.md §1.2). `compose`, `inverse`, `between`, `exp` and
/// `log` act on `(x, y, θ)` directly, so the angle is never wrapped.
impl LieGroup for Se2 {
    type Tangent = Vec3;
    type Jac = Mat3;
    type Algebra = Mat3;

    fn identity() -> Self {
        Se2::IDENTITY
    }

    /// `self ∘ other`.
    fn compose(&self, other: &Se2) -> Se2 {
        let p = self.translation() + self.rotation() * other.translation();
        Se2::new(p.x, p.y, self.theta + other.theta)
    }

    /// `(-R(θ)ᵀ x, -θ)`.
    fn inverse(&self) -> Se2 {
        let p = -(self.rotation().transpose() * self.translation());
        Se2::new(p.x, p.y, -self.theta)
    }

    /// `self^{-1} ∘ other`, computed without forming the inverse.
    fn between(&self, other: &Se2) -> Se2 {
        let p = self.rotation().transpose() * (other.translation() - self.translation());
        Se2::new(p.x, p.y, other.theta - self.theta)
    }

    /// `exp(h) = [R(φ) V(φ)u; 0 1]` (formulation.md §1.2; V's series for |φ| < 1e-3); the angle of
    /// the result is exactly `h[2]` (unwrapped).
    fn exp(h: &Vec3) -> Se2 {
        let p = v_mat(h[2]) * Vector2::new(h[0], h[1]);
        Se2::new(p.x, p.y, h[2])
    }

    /// log of an unwrapped element, `(V(θ)^{-1} x, θ)` with `V^{-1} = α I - (θ/2) J`
    /// (formulation.md §1.2; α's series for |θ| < 1e-2): the rotation part is θ itself, valid
    /// for |θ| < 2π.
    fn log(&self) -> Vec3 {
        let u = v_inv(self.theta) * self.translation();
        Vec3::new(u.x, u.y, self.theta)
    }

    fn adj(&self) -> Mat3 {
        adj(self)
    }

    fn ad(h: &Vec3) -> Mat3 {
        ad(h)
    }

    fn hat(h: &Vec3) -> Mat3 {
        hat(h)
    }

    fn vee(m: &Mat3) -> Vec3 {
        vee(m)
    }

    fn rjac(h: &Vec3) -> Mat3 {
        rjac(h)
    }

    fn rjac_inv(h: &Vec3) -> Mat3 {
        rjac_inv(h)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn expm(a: &Mat3) -> Mat3 {
        // scaling and squaring with a 20-term Taylor series: reference only.
        let s = 8;
        let b = a / f64::from(1 << s);
        let mut term = Mat3::identity();
        let mut sum = Mat3::identity();
        for k in 1..20 {
            term = term * b / k as f64;
            sum += term;
        }
        for _ in 0..s {
            sum = sum * sum;
        }
        sum
    }

    fn rel(a: &Mat3, b: &Mat3) -> f64 {
        (a - b).norm() / (1.0 + b.norm())
    }

    const ANGLES: [f64; 8] = [0.0, 1e-9, -1e-4, 1e-4, 1.0, -2.0, std::f64::consts::PI - 1e-6, -(std::f64::consts::PI - 1e-6)];

    #[test]
    fn exp_matches_matrix_exponential() {
        for &p in &ANGLES {
            let h = Vec3::new(0.3, -0.7, p);
            assert!(rel(&Se2::exp(&h).to_matrix(), &expm(&hat(&h))) < 1e-14, "φ = {p}");
        }
    }

    #[test]
    fn rjac_matches_central_differences_of_exp() {
        for &p in &ANGLES {
            let h = Vec3::new(0.4, 0.25, p);
            let t = rjac(&h);
            let e = Se2::exp(&h);
            for j in 0..3 {
                let mut dh = Vec3::zeros();
                let eps = 1e-6;
                dh[j] = eps;
                // exp(h)^{-1} exp(h + dh) ≈ exp(T dh): recover with the log of the unwrapped relative element
                let fwd = e.between(&Se2::exp(&(h + dh))).log();
                let bwd = e.between(&Se2::exp(&(h - dh))).log();
                let col = (fwd - bwd) / (2.0 * eps);
                assert!((col - t.column(j)).norm() < 1e-8, "φ = {p}, column {j}: {col} vs {}", t.column(j));
            }
        }
    }

    #[test]
    fn rjac_inv_is_inverse() {
        for &p in &ANGLES {
            let h = Vec3::new(-1.3, 0.6, p);
            let prod = rjac(&h) * rjac_inv(&h);
            assert!((prod - Mat3::identity()).norm() < 1e-13, "φ = {p}");
        }
    }

    #[test]
    fn adj_and_ad_identities() {
        let g = Se2::new(0.3, -1.1, 0.8);
        let xi = Vec3::new(0.2, 0.5, -0.4);
        let m = g.to_matrix();
        let lhs = adj(&g) * xi;
        let rhs = vee(&(m * hat(&xi) * m.try_inverse().unwrap()));
        assert!((lhs - rhs).norm() < 1e-14);
        // Ad_{exp(x)} = expm(ad_x)
        let x = Vec3::new(0.7, -0.2, 1.3);
        assert!(rel(&adj(&Se2::exp(&x)), &expm(&ad(&x))) < 1e-13);
        // T(-x) = Ad_{exp(x)} T(x)
        assert!(rel(&rjac(&(-x)), &(adj(&Se2::exp(&x)) * rjac(&x))) < 1e-13);
        // ad_a b = vee([hat a, hat b]); ad_xᵀ w = breve(w) x
        let a = Vec3::new(0.1, 0.9, -0.3);
        let b = Vec3::new(-0.5, 0.2, 0.6);
        let br = hat(&a) * hat(&b) - hat(&b) * hat(&a);
        assert!((ad(&a) * b - vee(&br)).norm() < 1e-15);
        let w = Vec3::new(1.5, -0.4, 0.25);
        assert!((ad(&x).transpose() * w - breve(&w) * x).norm() < 1e-14);
    }

    #[test]
    fn rjac_inv_tr_mul_jac_matches_finite_differences() {
        let sigma = Vec3::new(3.0, -1.5, 0.7);
        for &p in &[1e-9, 1e-4, 0.3, 2.4, -3.1] {
            let d = Vec3::new(0.04, -0.01, p);
            let g = rjac_inv_tr_mul_jac(&d, &sigma);
            for j in 0..3 {
                let mut dd = Vec3::zeros();
                dd[j] = 1e-6;
                let f = |x: Vec3| rjac_inv(&x).transpose() * sigma;
                let col = (f(d + dd) - f(d - dd)) / 2e-6;
                assert!((col - g.column(j)).norm() < 1e-7, "φ = {p}, column {j}");
            }
        }
    }

    #[test]
    fn unwrapped_log_has_no_branch_cut() {
        // 4 rad and 2π - 0.1 rad relative rotations round-trip exactly through exp/log.
        for &p in &[4.0, -4.0, 2.0 * std::f64::consts::PI - 0.1] {
            let h = Vec3::new(0.3, 0.1, p);
            assert!((Se2::exp(&h).log() - h).norm() < 1e-12);
        }
    }

    proptest! {
        #[test]
        fn log_exp_round_trip(u1 in -3.0..3.0f64, u2 in -3.0..3.0f64, p in -(std::f64::consts::PI - 1e-6)..(std::f64::consts::PI - 1e-6)) {
            let h = Vec3::new(u1, u2, p);
            prop_assert!((Se2::exp(&h).log() - h).norm() < 1e-12 * (1.0 + h.norm()));
        }

        #[test]
        fn exp_log_round_trip_from_matrices(x in -3.0..3.0f64, y in -3.0..3.0f64, p in -(std::f64::consts::PI - 1e-6)..(std::f64::consts::PI - 1e-6)) {
            let m = Se2::new(x, y, p).to_matrix();
            let back = Se2::exp(&log_matrix(&m)).to_matrix();
            prop_assert!(rel(&back, &m) < 1e-13);
        }

        #[test]
        fn rjac_times_rjac_inv_is_identity(u1 in -3.0..3.0f64, u2 in -3.0..3.0f64, p in -(std::f64::consts::PI - 1e-6)..(std::f64::consts::PI - 1e-6)) {
            let h = Vec3::new(u1, u2, p);
            prop_assert!((rjac(&h) * rjac_inv(&h) - Mat3::identity()).norm() < 1e-12);
        }
    }
}

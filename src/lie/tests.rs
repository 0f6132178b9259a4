//! One check of every group's Jacobians, written once over [`LieGroup`]: each analytic matrix is
//! compared with central differences through `rplus`/`rminus` (manif's JacobianTester idea,
//! `(X ⊕ (h + δ)) ⊖ (X ⊕ h) ≈ J δ`), on a fixed list of tangents (identity, angles 1e-8 and
//! 1e-5, near π, large tangents) and on a seeded random set.

use super::LieGroup;
use super::se2::Se2;
use super::se3::Se3;
use super::vector::Rn;
use nalgebra::{SMatrix, SVector};
use proptest::strategy::Strategy;
use proptest::test_runner::{TestCaseError, TestRunner};
use std::f64::consts::PI;
use std::fmt::Debug;

/// Central-difference step: truncation ε² and round-off eps/ε both near 1e-11 relative.
const EPS: f64 = 1e-6;
/// Tolerance relative to `1 + |J|` (large tangents have entries of order 30).
const TOL: f64 = 1e-7;

type V<const N: usize> = SVector<f64, N>;
type M<const N: usize> = SMatrix<f64, N, N>;

/// `∂f/∂δ` at δ = 0 by central differences.
fn num_jac<const N: usize>(f: impl Fn(&V<N>) -> V<N>) -> M<N> {
    let mut j = M::<N>::zeros();
    for k in 0..N {
        let mut d = V::<N>::zeros();
        d[k] = EPS;
        j.set_column(k, &((f(&d) - f(&-d)) / (2.0 * EPS)));
    }
    j
}

fn close<const N: usize, const C: usize>(what: &str, got: &SMatrix<f64, N, C>, want: &SMatrix<f64, N, C>) -> Result<(), String> {
    let err = (got - want).norm();
    if err <= TOL * (1.0 + want.norm()) { Ok(()) } else { Err(format!("{what}: error {err:e}\n got {got}\n want {want}")) }
}

/// All checks at base point `x` and tangent `h`. `in_log_domain`: `log(exp(h)) = h` (false for
/// SE(3) rotations beyond π, where log returns the equivalent short rotation).
fn check<G, const N: usize>(x: &G, h: &V<N>, in_log_domain: bool) -> Result<(), String>
where
    G: LieGroup<Tangent = V<N>, Jac = M<N>> + Debug,
{
    let ctx = |e: String| format!("x = {x:?}, h = {h}: {e}");
    let y = x.rplus(h);
    let e = G::exp(h);
    // exp(h + δ) ≈ exp(h) ∘ exp(T(h) δ), seen from x
    let rjac = num_jac(|d| x.rplus(&(h + d)).rminus(&y));
    close("rjac", &rjac, &G::rjac(h)).map_err(ctx)?;
    close("rjac * rjac_inv", &(G::rjac(h) * G::rjac_inv(h)), &M::<N>::identity()).map_err(ctx)?;
    // exp(h + δ) ≈ exp(ljac(h) δ) ∘ exp(h)
    let ljac = num_jac(|d| G::exp(&(h + d)).compose(&e.inverse()).log());
    close("ljac", &ljac, &G::ljac(h)).map_err(ctx)?;
    close("ljac = Ad_exp(h) rjac", &G::ljac(h), &(e.adj() * G::rjac(h))).map_err(ctx)?;
    close("ljac * ljac_inv", &(G::ljac(h) * G::ljac_inv(h)), &M::<N>::identity()).map_err(ctx)?;
    // X ∘ exp(δ) ∘ X^{-1} = exp(Ad_X δ)
    let adj = num_jac(|d| x.rplus(d).compose(&x.inverse()).log());
    close("adj", &adj, &x.adj()).map_err(ctx)?;
    // d/dt Ad_{exp(t h)} at t = 0 is ad_h
    let ad = (G::exp(&(h * EPS)).adj() - G::exp(&(h * -EPS)).adj()) / (2.0 * EPS);
    close("ad", &ad, &G::ad(h)).map_err(ctx)?;
    close("vee(hat(h))", &G::vee(&G::hat(h)), h).map_err(ctx)?;
    // rplus_with_jac: y = x ⊕ h
    let (y2, j_y_x, j_y_h) = x.rplus_with_jac(h);
    close("rplus_with_jac: y", &y2.rminus(&y), &V::<N>::zeros()).map_err(ctx)?;
    close("j_y_x", &num_jac(|d| x.rplus(d).rplus(h).rminus(&y)), &j_y_x).map_err(ctx)?;
    close("j_y_h", &rjac, &j_y_h).map_err(ctx)?;
    // exp(log(exp h)) = exp h whatever the branch
    close("exp(log(exp h))", &G::exp(&e.log()).rminus(&e), &V::<N>::zeros()).map_err(ctx)?;
    if in_log_domain {
        close("log(exp h)", &e.log(), h).map_err(ctx)?;
        close("(x ⊕ h) ⊖ x", &y.rminus(x), h).map_err(ctx)?;
        // log(exp(h) ∘ exp(δ)) ≈ h + T(h)^{-1} δ
        close("rjac_inv", &num_jac(|d| y.rplus(d).rminus(x)), &G::rjac_inv(h)).map_err(ctx)?;
        // rminus_with_jac: d = y ⊖ x
        let (d, j_d_y, j_d_x) = y.rminus_with_jac(x);
        close("rminus_with_jac: d", &d, h).map_err(ctx)?;
        close("j_d_y", &num_jac(|dd| y.rplus(dd).rminus(x)), &j_d_y).map_err(ctx)?;
        close("j_d_x", &num_jac(|dd| y.rminus(&x.rplus(dd))), &j_d_x).map_err(ctx)?;
    }
    Ok(())
}

/// The fixed list for a group: each tangent at the identity and at `x0`.
fn check_list<G, const N: usize>(x0: &G, cases: &[(V<N>, bool)])
where
    G: LieGroup<Tangent = V<N>, Jac = M<N>> + Debug,
{
    for (h, in_domain) in cases {
        for x in [G::identity(), *x0] {
            if let Err(e) = check(&x, h, *in_domain) {
                panic!("{e}");
            }
        }
    }
}

/// The seeded set: base points `exp(a)` and tangents `h`, each coordinate uniform in ±`r`
/// (within the log's domain for every group).
fn check_seeded<G, const N: usize>(r: f64)
where
    G: LieGroup<Tangent = V<N>, Jac = M<N>> + Debug,
{
    let coords = || proptest::array::uniform::<_, N>(-r..r).prop_map(V::<N>::from);
    let mut runner = TestRunner::deterministic();
    runner.run(&(coords(), coords()), |(a, h)| check(&G::exp(&a), &h, true).map_err(TestCaseError::fail)).unwrap();
}

const ANGLES: [f64; 7] = [0.0, 1e-8, 1e-5, -1e-5, 1.0, PI - 1e-4, -(PI - 1e-4)];

fn se2_cases() -> Vec<(V<3>, bool)> {
    let mut c: Vec<_> = ANGLES.iter().map(|&p| (V::<3>::new(0.4, -0.3, p), true)).collect();
    c.push((V::<3>::zeros(), true));
    // large tangents: the unwrapped log is exact away from multiples of 2π
    c.push((V::<3>::new(30.0, 5.0, 20.0), true));
    c.push((V::<3>::new(-12.0, 7.0, -4.0), true));
    c
}

fn se3_cases() -> Vec<(V<6>, bool)> {
    let axis = nalgebra::Vector3::new(0.3, -0.5, 0.8).normalize();
    let with = |u: [f64; 3], p: f64| {
        let w = axis * p;
        V::<6>::new(u[0], u[1], u[2], w.x, w.y, w.z)
    };
    let mut c: Vec<_> = ANGLES.iter().map(|&p| (with([0.4, -0.2, 0.9], p), true)).collect();
    c.push((V::<6>::zeros(), true));
    // beyond π the log returns the short rotation
    c.push((with([30.0, 5.0, -12.0], 20.0), false));
    c.push((with([-2.0, 1.0, 3.0], 4.0), false));
    c
}

fn rn_cases() -> Vec<(V<4>, bool)> {
    let dir = V::<4>::new(1.0, -2.0, 0.5, 3.0);
    let mut c: Vec<_> = ANGLES.iter().map(|&p| (dir * p, true)).collect();
    c.push((V::<4>::new(30.0, 5.0, 20.0, -7.0), true));
    c
}

#[test]
fn se2_jacobians_on_fixed_list() {
    check_list(&Se2::new(0.7, -1.2, 2.1), &se2_cases());
}

#[test]
fn se3_jacobians_on_fixed_list() {
    let x0 = Se3::exp(&V::<6>::new(0.5, -1.0, 0.3, 0.9, -0.4, 1.7));
    check_list(&x0, &se3_cases());
}

#[test]
fn rn_jacobians_on_fixed_list() {
    check_list(&Rn(V::<4>::new(1.5, -0.5, 2.0, 0.25)), &rn_cases());
}

#[test]
fn se2_jacobians_on_seeded_set() {
    check_seeded::<Se2, 3>(3.0);
}

#[test]
fn se3_jacobians_on_seeded_set() {
    // |Ω| ≤ 1.7 √3 < π: inside the log's domain
    check_seeded::<Se3, 6>(1.7);
}

#[test]
fn rn_jacobians_on_seeded_set() {
    check_seeded::<Rn<4>, 4>(3.0);
}

/// SE(2) with `rjac` replaced by `ljac`: the checker must reject it.
#[derive(Clone, Copy, Debug)]
struct WrongRjac(Se2);

impl LieGroup for WrongRjac {
    type Tangent = V<3>;
    type Jac = M<3>;
    type Algebra = SMatrix<f64, 3, 3>;

    fn identity() -> Self {
        WrongRjac(Se2::identity())
    }
    fn compose(&self, other: &Self) -> Self {
        WrongRjac(self.0.compose(&other.0))
    }
    fn inverse(&self) -> Self {
        WrongRjac(self.0.inverse())
    }
    fn exp(h: &V<3>) -> Self {
        WrongRjac(Se2::exp(h))
    }
    fn log(&self) -> V<3> {
        self.0.log()
    }
    fn adj(&self) -> M<3> {
        self.0.adj()
    }
    fn ad(h: &V<3>) -> M<3> {
        Se2::ad(h)
    }
    fn hat(h: &V<3>) -> M<3> {
        Se2::hat(h)
    }
    fn vee(m: &M<3>) -> V<3> {
        Se2::vee(m)
    }
    fn rjac(h: &V<3>) -> M<3> {
        Se2::ljac(h)
    }
    fn rjac_inv(h: &V<3>) -> M<3> {
        Se2::ljac_inv(h)
    }
}

#[test]
fn checker_rejects_a_left_jacobian_given_as_right() {
    let err = check(&WrongRjac::identity(), &V::<3>::new(0.4, -0.3, 1.0), true).unwrap_err();
    assert!(err.contains("rjac"), "{err}");
}

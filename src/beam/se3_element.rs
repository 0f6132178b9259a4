//! The two-node SE(3) beam element of [P] §2.4 / [S14] (formulation.md §2.1-2.5):
//! interpolation `H(s) = H_A exp((s/l) d)`, `d = log(H_A^{-1} H_B)`, constant strain
//! `ε = (d - d0)/l`, exact strain energy `W = (1/2l)(d-d0)ᵀ K_c (d-d0)`, forces `g = Pᵀσ` and the
//! exact tangent (material + geometric), its constant mass and gyroscopic forces. Everything is
//! in the nodes' local frames, right-trivialised; element vectors are `[node A (6); node B (6)]`,
//! each `[translation; rotation]`.

use super::mass::MassKind;
use super::section::{SectionInertia3, SectionStiffness3};
use crate::lie::LieGroup;
use crate::lie::se3::{self, Mat6, Se3, Vec6};
use crate::model::NodalOp;
use nalgebra::{SMatrix, SVector};

pub type Vec12 = SVector<f64, 12>;
pub type Mat12 = SMatrix<f64, 12, 12>;
pub type Mat6x12 = SMatrix<f64, 6, 12>;

/// Relative configuration `d = log(H_A^{-1} H_B)` ([P] (26)); valid while the relative rotation
/// of the element stays below π (se3-pitfalls.md §2).
#[inline]
pub fn relative(a: &Se3, b: &Se3) -> Vec6 {
    a.between(b).log()
}

/// `P(d) = [-T^{-1}(-d), T^{-1}(d)]`: `δd = P [δh_A; δh_B]` (formulation.md §2.3).
pub fn strain_operator(d: &Vec6) -> Mat6x12 {
    let mut p = Mat6x12::zeros();
    p.fixed_view_mut::<6, 6>(0, 0).copy_from(&(-se3::rjac_inv(&(-d))));
    p.fixed_view_mut::<6, 6>(0, 6).copy_from(&se3::rjac_inv(d));
    p
}

/// Nodewise operator of an increment h, as the integrator's [`NodalOp`] asks for it:
/// `T(h)`, `T(h)^{-1}` or `Ad_{exp(-h)}` (formulation.md §1.1, §3-4).
pub fn nodal_operator(h: &Vec6, op: NodalOp) -> Mat6 {
    match op {
        NodalOp::Rjac => se3::rjac(h),
        NodalOp::RjacInv => se3::rjac_inv(h),
        NodalOp::AdjExpNeg => se3::adj(&Se3::exp(&(-h))),
    }
}

/// Bernoulli coefficients `c_k = B_k/k!` of `T^{-1}(x) = Σ_k c_k ad_x^k` for even k = 2..60
/// (`c_1 = 1/2`; the other odd ones vanish). Their ratio tends to `-1/(2π)²`, so 60 terms reach
/// round-off for element rotations up to about 3 rad.
const BERNOULLI_EVEN: [f64; 30] = [
    8.333333333333333e-2,
    -1.388888888888889e-3,
    3.306878306878307e-5,
    -8.267195767195768e-7,
    2.08767569878681e-8,
    -5.284190138687493e-10,
    1.3382536530684679e-11,
    -3.3896802963225827e-13,
    8.586062056277845e-15,
    -2.174868698558062e-16,
    5.5090028283602295e-18,
    -1.3954464685812522e-19,
    3.534707039629467e-21,
    -8.953517427037546e-23,
    2.267952452337683e-24,
    -5.744790668872202e-26,
    1.455172475614865e-27,
    -3.6859949406653103e-29,
    9.336734257095045e-31,
    -2.36502241570063e-32,
    5.990671762482134e-34,
    -1.5174548844682903e-35,
    3.843758125454189e-37,
    -9.736353072646691e-39,
    2.466247044200681e-40,
    -6.247076741820743e-42,
    1.5824030244644914e-43,
    -4.008273685948936e-45,
    1.0153075855569557e-46,
    -2.5718041582418717e-48,
];

fn max_abs(m: &Mat6) -> f64 {
    m.iter().fold(0.0f64, |a, v| a.max(v.abs()))
}

/// `G(d, σ) = ∂(T^{-T}(d) σ)/∂d` by the Bernoulli series of formulation.md §2.4. With
/// `A = ad_d`, `s_k = (Aᵀ)^k σ` and `D_k = ∂s_k/∂d`, `ad_xᵀ w = breve(w) x` gives the recursion
/// `D_k = breve(s_{k-1}) + Aᵀ D_{k-1}` (the double sum of §2.4, one product per term), and
/// `G = Σ_k c_k D_k`. Summed until a term falls below round-off of G.
pub fn tangent_inv_t_derivative(d: &Vec6, sigma: &Vec6) -> Mat6 {
    let at = se3::ad(d).transpose();
    let mut s = *sigma; // s_{k-1}
    let mut dk = se3::breve(&s); // D_1
    let mut g = 0.5 * dk;
    s = at * s;
    for (m, c) in BERNOULLI_EVEN.iter().enumerate() {
        // two steps of the recursion per even coefficient: k = 2m+2 (odd c_{2m+3} = 0 between)
        dk = se3::breve(&s) + at * dk;
        s = at * s;
        let term = *c * dk;
        g += term;
        if m >= 1 && max_abs(&term) <= 1e-17 * max_abs(&g) {
            break;
        }
        dk = se3::breve(&s) + at * dk;
        s = at * s;
    }
    g
}

/// An element's reference data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Se3Element {
    pub a: usize,
    pub b: usize,
    /// reference length `|d0_U|` (the arc length of the interpolated reference curve)
    pub l: f64,
    /// reference relative configuration `log(H_{0A}^{-1} H_{0B})`
    pub d0: Vec6,
}

impl Se3Element {
    pub fn new(a: usize, b: usize, ha: &Se3, hb: &Se3) -> Self {
        let d0 = relative(ha, hb);
        let l = d0.fixed_rows::<3>(0).norm();
        Se3Element { a, b, l, d0 }
    }

    /// Strain `ε = (d - d0)/l = [γ; κ]` ([P] (6)-(7)): axial and two shear strains, then twist
    /// and the two curvature changes.
    pub fn strain(&self, d: &Vec6) -> Vec6 {
        (d - self.d0) / self.l
    }

    /// Strain energy `W = (l/2) εᵀ K_c ε` ([P] (13), exact since ε is constant).
    pub fn energy(&self, k: &SectionStiffness3, d: &Vec6) -> f64 {
        self.energy_of_change(k, &(d - self.d0))
    }

    /// [`Self::energy`] from `d - d0` (which a caller may form more accurately than `d`).
    pub fn energy_of_change(&self, k: &SectionStiffness3, dd: &Vec6) -> f64 {
        let e = dd / self.l;
        0.5 * self.l * e.dot(&k.diag().component_mul(&e))
    }

    /// Internal forces `g = Pᵀ σ`, `σ = K_c ε` (formulation.md §2.3), and optionally the tangent
    /// `K = Pᵀ (K_c/l) P + [G(-d,σ); G(d,σ)] P` (§2.4; not symmetric away from equilibrium).
    pub fn forces(&self, k: &SectionStiffness3, d: &Vec6, tangent: Option<&mut Mat12>) -> Vec12 {
        self.forces_with_change(k, d, &(d - self.d0), tangent)
    }

    /// [`Self::forces`] with the strain taken from `dd = d - d0` (formed by the caller without
    /// the cancellation of `d - d0`: a tiny motion's strain is far below the round-off of `d`).
    pub fn forces_with_change(&self, k: &SectionStiffness3, d: &Vec6, dd: &Vec6, tangent: Option<&mut Mat12>) -> Vec12 {
        let sigma = k.diag().component_mul(&(dd / self.l));
        let p = strain_operator(d);
        let g = p.transpose() * sigma;
        if let Some(kt) = tangent {
            let kc = Mat6::from_diagonal(&(k.diag() / self.l));
            *kt = p.transpose() * kc * p;
            let ga = tangent_inv_t_derivative(&(-d), &sigma) * p;
            let gb = tangent_inv_t_derivative(d, &sigma) * p;
            let mut top = kt.fixed_view_mut::<6, 12>(0, 0);
            top += ga;
            let mut bottom = kt.fixed_view_mut::<6, 12>(6, 0);
            bottom += gb;
        }
        g
    }
}

/// Inertia force density `-ad_vᵀ M v` and its velocity derivative
/// `-(breve(M v) + ad_vᵀ M)` for a body with (local) inertia M moving with v (formulation.md
/// §2.5): `-ad_vᵀ M v = [ω × m v_U; ω × J ω]` for `M = diag(m I, J)`, the centripetal term and
/// Euler's gyroscopic torque.
#[inline]
pub fn gyroscopic_density(m: &Mat6, v: &Vec6) -> (Vec6, Mat6) {
    let mv = m * v;
    let adt = se3::ad(v).transpose();
    (-(adt * mv), -(se3::breve(&mv) + adt * m))
}

/// Most points any variant's rule needs.
const MAX_POINTS: usize = 4;

/// Constant element mass and its gyroscopic forces (formulation.md §2.5), for the same three
/// discretisations as the SE(2) element (see [`super::mass`]): every variant is a rule
/// `Σ_i w_i N_iᵀ (·) N_i` over velocity interpolations `v(s_i) = N_i v_e`:
/// - `Lumped` (default): `N = [I, 0]` and `[0, I]` at the end nodes with weights l/2, i.e.
///   `blkdiag((l/2) M_c, (l/2) M_c)` and nodal gyroscopic forces `-(l/2) ad_{v_k}ᵀ M_c v_k`;
/// - `ConsistentLinear`: `N = [(1-ξ) I, ξ I]`, 2-point Gauss (exact, cubic integrands);
/// - `FrozenExact`: `N = [Ad_{exp(-ξ d0)}, 0] + ξ T(ξ d0) P(d0)`, 4-point Gauss.
#[derive(Clone, Copy, Debug)]
pub struct Se3Inertia {
    pub mass: Mat12,
    mc: Mat6,
    points: [(f64, Mat6x12); MAX_POINTS],
    count: usize,
}

/// Gauss-Legendre rule on [0, 1] with 2 or 4 points.
fn gauss01(points: usize) -> ([f64; MAX_POINTS], [f64; MAX_POINTS]) {
    let (x, w): ([f64; 4], [f64; 4]) = match points {
        2 => {
            let a = 1.0 / 3f64.sqrt();
            ([-a, a, 0.0, 0.0], [1.0, 1.0, 0.0, 0.0])
        }
        4 => {
            let a = (3.0 / 7.0 - 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let b = (3.0 / 7.0 + 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let wa = (18.0 + 30f64.sqrt()) / 36.0;
            let wb = (18.0 - 30f64.sqrt()) / 36.0;
            ([-b, -a, a, b], [wb, wa, wa, wb])
        }
        _ => unreachable!("only 2- and 4-point rules are used"),
    };
    (x.map(|x| 0.5 * (x + 1.0)), w.map(|w| 0.5 * w))
}

fn linear_interpolation(xi: f64) -> Mat6x12 {
    let mut n = Mat6x12::zeros();
    for i in 0..6 {
        n[(i, i)] = 1.0 - xi;
        n[(i, i + 6)] = xi;
    }
    n
}

fn frozen_exact_interpolation(xi: f64, d0: &Vec6) -> Mat6x12 {
    let mut n = xi * se3::rjac(&(xi * d0)) * strain_operator(d0);
    let mut left = n.fixed_view_mut::<6, 6>(0, 0);
    left += se3::adj(&Se3::exp(&(-xi * d0)));
    n
}

impl Se3Inertia {
    pub fn new(kind: MassKind, e: &Se3Element, s: &SectionInertia3) -> Self {
        let mut points = [(0.0, Mat6x12::zeros()); MAX_POINTS];
        let count = match kind {
            MassKind::Lumped => {
                points[0] = (0.5 * e.l, linear_interpolation(0.0));
                points[1] = (0.5 * e.l, linear_interpolation(1.0));
                2
            }
            MassKind::ConsistentLinear => {
                let (x, w) = gauss01(2);
                for i in 0..2 {
                    points[i] = (w[i] * e.l, linear_interpolation(x[i]));
                }
                2
            }
            MassKind::FrozenExact => {
                let (x, w) = gauss01(4);
                for i in 0..4 {
                    points[i] = (w[i] * e.l, frozen_exact_interpolation(x[i], &e.d0));
                }
                4
            }
        };
        let mc = Mat6::from_diagonal(&s.diag());
        let mut mass = Mat12::zeros();
        for (w, n) in &points[..count] {
            mass += *w * n.transpose() * mc * n;
        }
        Se3Inertia { mass, mc, points, count }
    }

    /// Gyroscopic forces `-Σ w Nᵀ ad_vᵀ M_c v`, `v = N v_e`, and optionally their derivative
    /// `C = -Σ w Nᵀ (breve(M_c v) + ad_vᵀ M_c) N` (formulation.md §2.5). `v_eᵀ g = 0`.
    pub fn gyroscopic(&self, ve: &Vec12, c: Option<&mut Mat12>) -> Vec12 {
        let mut g = Vec12::zeros();
        let mut c = c;
        if let Some(c) = c.as_deref_mut() {
            c.fill(0.0);
        }
        for (w, n) in &self.points[..self.count] {
            let (gd, cd) = gyroscopic_density(&self.mc, &(n * ve));
            g += *w * n.transpose() * gd;
            if let Some(c) = c.as_deref_mut() {
                *c += *w * n.transpose() * cd * n;
            }
        }
        g
    }

    /// Kinetic energy `½ v_eᵀ M_e v_e` ([P] (15) with the discretised velocities).
    pub fn kinetic_energy(&self, ve: &Vec12) -> f64 {
        0.5 * ve.dot(&(self.mass * ve))
    }
}

#[cfg(test)]
mod tests;

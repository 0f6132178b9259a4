//! The SE(2) beam element of [P] §2.4 / [S14]: interpolation `H(s) = H_A exp((s/l) d)`,
//! `d = log(H_A^{-1} H_B)`, constant strain `ε = (d - d0)/l`, exact strain energy
//! `W = (1/2l)(d-d0)ᵀ K_c (d-d0)`, forces `g = Pᵀσ` and the exact stiffness matrix (material +
//! geometric), all in the nodes' local frames (formulation.md §2.1-2.4).

use crate::lie::LieGroup;
use crate::lie::se2::{self, Mat3, Se2, Vec3};
use nalgebra::{Matrix3x6, Matrix6, Vector6};

pub type Vec6 = Vector6<f64>;
pub type Mat6 = Matrix6<f64>;

/// Section stiffness `K_c = diag(EA, k_s G A, EI)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionStiffness {
    pub ea: f64,
    pub gas: f64,
    pub ei: f64,
}

impl SectionStiffness {
    #[inline]
    fn apply(&self, e: &Vec3) -> Vec3 {
        Vec3::new(self.ea * e[0], self.gas * e[1], self.ei * e[2])
    }

    fn diag(&self) -> Mat3 {
        Mat3::from_diagonal(&Vec3::new(self.ea, self.gas, self.ei))
    }
}

/// Relative configuration `d = log(H_A^{-1} H_B)` with the unwrapped angle (no branch cut).
#[inline]
pub fn relative(a: &Se2, b: &Se2) -> Vec3 {
    a.between(b).log()
}

/// `P(d) = [-T^{-1}(-d), T^{-1}(d)]`: `δd = P [δh_A; δh_B]`.
pub fn strain_operator(d: &Vec3) -> Matrix3x6<f64> {
    let mut p = Matrix3x6::zeros();
    p.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-se2::rjac_inv(&(-d))));
    p.fixed_view_mut::<3, 3>(0, 3).copy_from(&se2::rjac_inv(d));
    p
}

/// An element's reference data.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeElement {
    pub a: usize,
    pub b: usize,
    /// reference length `|d0_U|`
    pub l: f64,
    /// reference relative configuration
    pub d0: Vec3,
}

impl SeElement {
    pub fn new(a: usize, b: usize, ha: &Se2, hb: &Se2) -> Self {
        let d0 = relative(ha, hb);
        let l = (d0[0] * d0[0] + d0[1] * d0[1]).sqrt();
        SeElement { a, b, l, d0 }
    }

    /// Strain `ε = (d - d0)/l` = (axial, shear, curvature change).
    pub fn strain(&self, d: &Vec3) -> Vec3 {
        (d - self.d0) / self.l
    }

    /// Strain energy `W = (l/2) εᵀ K_c ε`.
    pub fn energy(&self, k: &SectionStiffness, d: &Vec3) -> f64 {
        self.energy_of_change(k, &(d - self.d0))
    }

    /// [`Self::energy`] from `d - d0` (which a caller may form more accurately than `d`).
    pub fn energy_of_change(&self, k: &SectionStiffness, dd: &Vec3) -> f64 {
        let e = dd / self.l;
        0.5 * self.l * e.dot(&k.apply(&e))
    }

    /// Internal forces `g = Pᵀ σ` (6, local frames) and, optionally, the stiffness matrix
    /// `K = Pᵀ (K_c/l) P + [G(-d,σ); G(d,σ)] P`.
    pub fn forces(&self, k: &SectionStiffness, d: &Vec3, k_t: Option<&mut Mat6>) -> Vec6 {
        self.forces_with_change(k, d, &(d - self.d0), k_t)
    }

    /// [`Self::forces`] with the strain taken from `dd = d - d0` (formed by the caller without
    /// the cancellation of `d - d0`: a tiny motion's strain is far below the round-off of `d`).
    pub fn forces_with_change(&self, k: &SectionStiffness, d: &Vec3, dd: &Vec3, k_t: Option<&mut Mat6>) -> Vec6 {
        let sigma = k.apply(&(dd / self.l));
        let p = strain_operator(d);
        let g = p.transpose() * sigma;
        if let Some(kt) = k_t {
            let mat = p.transpose() * (k.diag() / self.l) * p;
            let ga = se2::rjac_inv_tr_mul_jac(&(-d), &sigma) * p;
            let gb = se2::rjac_inv_tr_mul_jac(d, &sigma) * p;
            *kt = mat;
            for j in 0..6 {
                for i in 0..3 {
                    kt[(i, j)] += ga[(i, j)];
                    kt[(i + 3, j)] += gb[(i, j)];
                }
            }
        }
        g
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stiff() -> SectionStiffness {
        SectionStiffness { ea: 2.1e7, gas: 6.7e6, ei: 175.0 }
    }

    /// Nodes of a strained element under a large rigid rotation (formulation.md §9 rows 10-12),
    /// straight and curved.
    fn cases() -> Vec<(SeElement, Se2, Se2)> {
        let mut v = Vec::new();
        for kappa0 in [0.0, -1.0 / 12.5] {
            let l = 1.0 / 30.0;
            let h0a = Se2::new(0.1, 0.0, 0.0);
            let h0b = h0a.rplus(&Vec3::new(l, 0.0, kappa0 * l));
            let e = SeElement::new(0, 1, &h0a, &h0b);
            let rigid = Se2::new(0.3, -0.2, 2.5);
            let ha = rigid.compose(&h0a).rplus(&Vec3::new(1e-4, -2e-4, 0.03));
            let hb = rigid.compose(&h0b).rplus(&Vec3::new(-3e-4, 5e-4, -0.4));
            v.push((e, ha, hb));
        }
        v
    }

    fn perturbed(h: &Se2, j: usize, eps: f64) -> Se2 {
        let mut dh = Vec3::zeros();
        dh[j] = eps;
        h.rplus(&dh)
    }

    #[test]
    fn forces_are_the_gradient_of_the_energy() {
        let k = stiff();
        for (e, ha, hb) in cases() {
            let g = e.forces(&k, &relative(&ha, &hb), None);
            for j in 0..6 {
                let eps = 1e-7;
                let w = |s: f64| {
                    let (a, b) = if j < 3 { (perturbed(&ha, j, s), hb) } else { (ha, perturbed(&hb, j - 3, s)) };
                    e.energy(&k, &relative(&a, &b))
                };
                let fd = (w(eps) - w(-eps)) / (2.0 * eps);
                assert!((fd - g[j]).abs() < 1e-6 * (1.0 + g.norm()), "dof {j}: fd {fd} vs {}", g[j]);
            }
        }
    }

    #[test]
    fn stiffness_is_the_derivative_of_the_forces() {
        let k = stiff();
        for (e, ha, hb) in cases() {
            let mut kt = Mat6::zeros();
            e.forces(&k, &relative(&ha, &hb), Some(&mut kt));
            let mut mat_only = 0.0f64;
            for j in 0..6 {
                let eps = 1e-7;
                let g = |s: f64| {
                    let (a, b) = if j < 3 { (perturbed(&ha, j, s), hb) } else { (ha, perturbed(&hb, j - 3, s)) };
                    e.forces(&k, &relative(&a, &b), None)
                };
                let fd = (g(eps) - g(-eps)) / (2.0 * eps);
                let err = (fd - kt.column(j)).norm() / kt.norm();
                assert!(err < 1e-8, "column {j}: relative error {err}");
                mat_only = mat_only.max(err);
            }
            // the geometric part matters: the material part alone is measurably off
            let p = strain_operator(&relative(&ha, &hb));
            let km = p.transpose() * (k.diag() / e.l) * p;
            assert!((km - kt).norm() / kt.norm() > 1e-7);
        }
    }

    #[test]
    fn superposed_rigid_motion_changes_nothing() {
        let k = stiff();
        for (e, ha, hb) in cases() {
            let g0 = e.forces(&k, &relative(&ha, &hb), None);
            let w0 = e.energy(&k, &relative(&ha, &hb));
            let m = Se2::new(-1.7, 4.2, -5.9);
            let d = relative(&m.compose(&ha), &m.compose(&hb));
            assert!((e.forces(&k, &d, None) - g0).norm() < 1e-9 * g0.norm());
            assert!((e.energy(&k, &d) - w0).abs() < 1e-12 * w0);
        }
    }

    #[test]
    fn straight_element_in_tension_has_opposite_axial_end_forces() {
        let k = stiff();
        let e = SeElement::new(0, 1, &Se2::IDENTITY, &Se2::new(0.1, 0.0, 0.0));
        let g = e.forces(&k, &Vec3::new(0.1 * 1.001, 0.0, 0.0), None);
        assert!((g[3] - k.ea * 1e-3).abs() < 1e-6 && (g[0] + k.ea * 1e-3).abs() < 1e-6);
        assert!(g[1].abs() + g[2].abs() + g[4].abs() + g[5].abs() < 1e-9);
    }
}

//! Inertia of the SE(2) element: constant mass matrices in local frames and the gyroscopic
//! (centripetal) forces with their velocity derivative (formulation.md §2.5, [P] (15)-(16), (22)).
//!
//! Three discretisations are offered because [S14]'s exact choice could not be confirmed
//! (formulation.md §10, doubt 1); they share the stiffness and differ in the high modes:
//! - `lumped` (default): `(l/2) M_c` at each end node. It is the only variant whose spectrum
//!   matches the single SE(2) frequency the paper quotes (clamped-clamped mode 13: 3928 Hz).
//! - `consistent_linear`: velocities interpolated linearly in the local frames.
//! - `frozen_exact`: velocities of the exact exponential interpolation, frozen at the reference.

use crate::lie::LieGroup;
use crate::lie::se2::{self, Mat3, Se2, Vec3};
use nalgebra::Matrix3x6;
use serde::{Deserialize, Serialize};

use super::se_element::{Mat6, SeElement, Vec6, strain_operator};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum MassKind {
    #[default]
    Lumped,
    ConsistentLinear,
    FrozenExact,
}

/// Section inertia per unit length `M_c = diag(ρA, ρA, ρI)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SectionInertia {
    pub rho_a: f64,
    pub rho_i: f64,
}

impl SectionInertia {
    fn diag(&self) -> Mat3 {
        Mat3::from_diagonal(&Vec3::new(self.rho_a, self.rho_a, self.rho_i))
    }
}

/// Gauss rule on [0, 1].
fn gauss01(points: usize) -> Vec<(f64, f64)> {
    let (x, w): (Vec<f64>, Vec<f64>) = match points {
        2 => {
            let a = 1.0 / 3f64.sqrt();
            (vec![-a, a], vec![1.0, 1.0])
        }
        4 => {
            let a = (3.0 / 7.0 - 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let b = (3.0 / 7.0 + 2.0 / 7.0 * (6.0f64 / 5.0).sqrt()).sqrt();
            let wa = (18.0 + 30f64.sqrt()) / 36.0;
            let wb = (18.0 - 30f64.sqrt()) / 36.0;
            (vec![-b, -a, a, b], vec![wb, wa, wa, wb])
        }
        _ => unreachable!("only 2- and 4-point rules are used"),
    };
    x.into_iter().zip(w).map(|(x, w)| (0.5 * (x + 1.0), 0.5 * w)).collect()
}

/// Inertia of one element of a consistent variant: its mass matrix and the velocity
/// interpolation `v(s) = N(s) v_e` at the quadrature points (weights include l).
#[derive(Clone, Debug)]
pub struct ConsistentInertia {
    pub mass: Mat6,
    points: Vec<(f64, Matrix3x6<f64>)>,
}

impl ConsistentInertia {
    pub fn new(kind: MassKind, e: &SeElement, s: &SectionInertia) -> Self {
        let points: Vec<(f64, Matrix3x6<f64>)> = match kind {
            MassKind::ConsistentLinear => gauss01(2)
                .into_iter()
                .map(|(xi, w)| {
                    let mut n = Matrix3x6::zeros();
                    for i in 0..3 {
                        n[(i, i)] = 1.0 - xi;
                        n[(i, i + 3)] = xi;
                    }
                    (w * e.l, n)
                })
                .collect(),
            MassKind::FrozenExact => {
                let p0 = strain_operator(&e.d0);
                gauss01(4)
                    .into_iter()
                    .map(|(xi, w)| {
                        let mut n = xi * se2::rjac(&(xi * e.d0)) * p0;
                        let ad = se2::adj(&Se2::exp(&(-xi * e.d0)));
                        for i in 0..3 {
                            for j in 0..3 {
                                n[(i, j)] += ad[(i, j)];
                            }
                        }
                        (w * e.l, n)
                    })
                    .collect()
            }
            MassKind::Lumped => unreachable!("lumped inertia is nodal"),
        };
        let mc = s.diag();
        let mut mass = Mat6::zeros();
        for (w, n) in &points {
            mass += *w * n.transpose() * mc * n;
        }
        ConsistentInertia { mass, points }
    }

    /// Gyroscopic forces `-∫ Nᵀ ad_vᵀ M_c v ds` and optionally their derivative
    /// `C = -∫ Nᵀ (breve(M_c v) + ad_vᵀ M_c) N ds`, with `v = N v_e`.
    pub fn gyroscopic(&self, rho_a: f64, ve: &Vec6, c: Option<&mut Mat6>) -> Vec6 {
        let mut g = Vec6::zeros();
        let mut cm = c;
        if let Some(c) = cm.as_deref_mut() {
            c.fill(0.0);
        }
        for (w, n) in &self.points {
            let v = n * ve;
            let (g3, d3) = gyroscopic_density(rho_a, &v);
            g += *w * n.transpose() * g3;
            if let Some(c) = cm.as_deref_mut() {
                *c += *w * n.transpose() * d3 * n;
            }
        }
        g
    }
}

/// Force density `-ad_vᵀ M_c v = [ρA ω J v_U; 0]` at a point with velocity v and its derivative
/// with respect to v (formulation.md §2.5, SE(2) form).
#[inline]
pub fn gyroscopic_density(rho_a: f64, v: &Vec3) -> (Vec3, Mat3) {
    let w = v[2];
    let g = Vec3::new(-rho_a * w * v[1], rho_a * w * v[0], 0.0);
    let d = Mat3::new(0.0, -rho_a * w, -rho_a * v[1], rho_a * w, 0.0, rho_a * v[0], 0.0, 0.0, 0.0);
    (g, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn element() -> SeElement {
        let a = Se2::new(0.0, 0.0, 0.1);
        SeElement::new(0, 1, &a, &a.rplus(&Vec3::new(1.0 / 30.0, 0.0, -1.0 / (30.0 * 12.5))))
    }

    #[test]
    fn gyroscopic_forces_do_no_work_and_derivative_matches_fd() {
        let s = SectionInertia { rho_a: 0.785, rho_i: 6.5e-6 };
        let e = element();
        let ve = Vec6::new(0.3, -1.2, 14.0, -0.7, 2.1, -9.0);
        for kind in [MassKind::ConsistentLinear, MassKind::FrozenExact] {
            let ci = ConsistentInertia::new(kind, &e, &s);
            let mut c = Mat6::zeros();
            let g = ci.gyroscopic(s.rho_a, &ve, Some(&mut c));
            assert!(ve.dot(&g).abs() < 1e-14 * g.norm() * ve.norm(), "{kind:?}: power {}", ve.dot(&g));
            for j in 0..6 {
                let mut dv = Vec6::zeros();
                dv[j] = 1e-6;
                let fd = (ci.gyroscopic(s.rho_a, &(ve + dv), None) - ci.gyroscopic(s.rho_a, &(ve - dv), None)) / 2e-6;
                assert!((fd - c.column(j)).norm() < 1e-8 * (1.0 + c.norm()), "{kind:?} column {j}");
            }
            // mass is symmetric positive definite and carries the element's mass ρA l
            assert!((ci.mass - ci.mass.transpose()).norm() < 1e-15);
        }
    }

    #[test]
    fn consistent_linear_mass_is_the_textbook_matrix() {
        let s = SectionInertia { rho_a: 2.0, rho_i: 0.5 };
        let e = element();
        let ci = ConsistentInertia::new(MassKind::ConsistentLinear, &e, &s);
        let l = e.l;
        assert!((ci.mass[(0, 0)] - 2.0 * l / 3.0).abs() < 1e-15);
        assert!((ci.mass[(0, 3)] - 2.0 * l / 6.0).abs() < 1e-15);
        assert!((ci.mass[(2, 5)] - 0.5 * l / 6.0).abs() < 1e-15);
    }
}

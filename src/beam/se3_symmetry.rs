//! The axial symmetry of a straight SE(3) beam whose section bends and shears alike in both
//! directions (a square or circular section): turning the whole beam by θ about its axis,
//! `H_k → g H_k r^{-1}` with `g` the rotation about the axis line and `r` the rotation about
//! the section's axis 1, leaves every strain's energy and every velocity's kinetic energy
//! unchanged (the strains and body velocities turn by `Ad_r`, which the equal bending, shear
//! and rotary terms do not see) and maps the supports onto themselves. Every orbit of such a
//! beam then comes in a continuous family (a planar NNM in every plane through the axis), and
//! shooting needs a condition against the family's direction.
//!
//! Every reference frame lies on the axis with its axis 1 along it, so `H0_k^{-1} g H0_k = r`
//! and on the nodes' motions from the reference (`H_k = H0_k G_k`) the turn is the
//! conjugation `G_k → r G_k r^{-1}`, which keeps a small motion's digits.
//!
//! The generator at a state: `δq_k = Ad_{G_k^{-1}} ê₁ - ê₁` (right-trivialised increment of
//! `r G_k r^{-1}`; `Ad_{H_k^{-1}} ĝ - ê₁` in absolute frames) and `δv_k = ad_{ê₁} w_k` (the body
//! velocity turns as `Ad_r w`).

use super::se3_beam::{Motion, Se3Beam};
use crate::lie::LieGroup;
use crate::lie::se3::{Se3, Vec6, ad, adj};
use nalgebra::Vector3;

/// Relative tolerance of the equalities the symmetry needs (stiffness and inertia of the two
/// bending directions, alignment of the reference frames).
const SAME: f64 = 1e-12;

fn same(a: f64, b: f64) -> bool {
    (a - b).abs() <= SAME * a.abs().max(b.abs())
}

impl Se3Beam {
    /// The world twist `ĝ = [p₀ × d; d]` of the rotation about the beam's axis (through the
    /// first node `p₀`, along `d`), when the beam is symmetric under it: straight with every
    /// reference frame alike, and a section with equal bending stiffness, shear stiffness and
    /// rotary inertia in its two directions. `None` otherwise.
    pub fn axial_symmetry(&self) -> Option<Vec6> {
        let (k, i) = (&self.stiffness, &self.section_inertia);
        if !(same(k.ei2, k.ei3) && same(k.ga2, k.ga3) && same(i.rho_i2, i.rho_i3)) {
            return None;
        }
        // supports given as fixed components must turn into themselves: axes 2 and 3 alike
        let ends = [&self.dofs.node_dofs[0], &self.dofs.node_dofs[self.nodes() - 1]];
        if ends.iter().any(|d| d[1].is_some() != d[2].is_some() || d[4].is_some() != d[5].is_some()) {
            return None;
        }
        if !self.is_straight() {
            return None;
        }
        let h0 = self.reference_frame(0);
        let d = h0.r.column(0).into_owned();
        let p = h0.x;
        let twist = p.cross(&d);
        Some(Vec6::new(twist.x, twist.y, twist.z, d.x, d.y, d.z))
    }

    /// Every reference frame alike and on the line through the first along its axis 1 (to
    /// 1e-6 of the length), with no element offsets: the reference that turns about that axis
    /// into itself.
    pub fn is_straight(&self) -> bool {
        let h0 = self.reference_frame(0);
        let d = h0.r.column(0).into_owned();
        let scale = (self.reference_frame(self.nodes() - 1).x - h0.x).norm().max(f64::MIN_POSITIVE);
        self.offsets.iter().all(Option::is_none)
            && (1..self.nodes()).all(|j| {
                let h = self.reference_frame(j);
                let off = h.x - h0.x;
                (h.r - h0.r).abs().max() <= SAME.sqrt() && (off - off.dot(&d) * d).norm() <= SAME.sqrt() * scale
            })
    }

    /// The symmetry's generator at `(q, v)` over the free dofs, `[δq; δv]` (module doc);
    /// empty when the beam has none ([`Self::axial_symmetry`]).
    pub fn axial_generator(&self, q: &[f64], v: &[f64]) -> Vec<f64> {
        if self.axial_symmetry().is_none() {
            return Vec::new();
        }
        let n = self.ndof();
        let e1 = Vec6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let turn = ad(&e1);
        let mut out = vec![0.0; 2 * n];
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            // Ad_{G^{-1}} [0; e₁] - [0; e₁] = [(I + m)ᵀ (e₁ × u); mᵀ e₁] for G = (I + m, u)
            let g = Motion::of(q, k);
            let (mt, e) = (g.m.transpose(), Vector3::x());
            let (t, w) = (e.cross(&g.u) + mt * e.cross(&g.u), mt * e);
            let dq = Vec6::new(t.x, t.y, t.z, w.x, w.y, w.z);
            let dv = turn * self.node_vec(v, k);
            for (c, i) in d.iter().enumerate() {
                if let Some(i) = i {
                    out[*i] = dq[c];
                    out[n + *i] = dv[c];
                }
            }
        }
        out
    }
}

impl Se3Beam {
    /// `q_out = S_θ q`: every node `H_k → g_θ H_k r_θ^{-1}` (module doc); false, with `q_out`
    /// untouched, without the symmetry.
    pub fn axial_turn(&self, angle: f64, q: &[f64], q_out: &mut [f64]) -> bool {
        if self.axial_symmetry().is_none() {
            return false;
        }
        let r = Se3::exp(&Vec6::new(0.0, 0.0, 0.0, angle, 0.0, 0.0));
        for k in 0..self.nodes() {
            // r G r^{-1} (module doc): the conjugation of a motion by the pure rotation r^{-1}
            Motion::of(q, k).conjugated(&r.inverse()).write(q_out, k);
        }
        true
    }

    /// `out = Ad_{r_θ} x` nodewise over the free dofs: the turn of increments and of body
    /// velocities (`S(q ∘ exp(x)) = S(q) ∘ exp(Ad_r x)`). Fixed components stay fixed: `Ad_r`
    /// turns translations among themselves and rotations among themselves, and a support fixes
    /// all three of either.
    pub fn axial_turn_tangent(&self, angle: f64, x: &[f64], out: &mut [f64]) {
        let r = adj(&Se3::exp(&Vec6::new(0.0, 0.0, 0.0, angle, 0.0, 0.0)));
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            let y = r * self.node_vec(x, k);
            for (c, i) in d.iter().enumerate() {
                if let Some(i) = i {
                    out[*i] = y[c];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::geometry::Support;
    use crate::beam::mass::MassKind;
    use crate::beam::se3_beam::{Se3BeamParams, straight_frames};
    use crate::beam::section::{Material, Section};
    use nalgebra::Vector3;

    fn beam(width: f64, height: f64, start: Support, end: Support) -> Se3Beam {
        let material = Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 };
        let section = Section::rectangle(width, height);
        // an axis off the origin and oblique, so that ĝ has a moment part
        let nodes = straight_frames(Vector3::new(0.1, -0.2, 0.3), Vector3::new(1.0, 2.0, -0.5), Vector3::new(0.0, 0.0, 1.0), 1.0, 6).unwrap();
        Se3Beam::new(Se3BeamParams { nodes, offsets: Vec::new(), start: start.into(), end: end.into(), section, material, mass: MassKind::default() })
    }

    /// A deformed, moving state: every free dof perturbed.
    fn state(b: &Se3Beam) -> (Vec<f64>, Vec<f64>) {
        let n = b.ndof();
        let x: Vec<f64> = (0..n).map(|i| 0.02 * ((i as f64) * 1.3).sin()).collect();
        let mut q = vec![0.0; b.config_len()];
        b.retract(b.reference(), &x, &mut q);
        let v: Vec<f64> = (0..n).map(|i| 0.5 * ((i as f64) * 0.7).cos()).collect();
        (q, v)
    }

    fn turned(b: &Se3Beam, q: &[f64], theta: f64) -> Vec<f64> {
        let mut out = q.to_vec();
        assert!(b.axial_turn(theta, q, &mut out));
        out
    }

    /// `S(q ∘ exp(x)) = S(q) ∘ exp(Ad_r x)`, and a quarter turn four times is no turn.
    #[test]
    fn the_turn_of_an_increment_is_its_adjoint() {
        let b = beam(0.01, 0.01, Support::Pinned, Support::Free);
        let n = b.ndof();
        let (q, _) = state(&b);
        let x: Vec<f64> = (0..n).map(|i| 1e-3 * ((i as f64) * 2.1).cos()).collect();
        let mut moved = vec![0.0; q.len()];
        b.retract(&q, &x, &mut moved);
        let mut ax = vec![0.0; n];
        b.axial_turn_tangent(0.9, &x, &mut ax);
        let mut d = vec![0.0; n];
        b.difference(&turned(&b, &q, 0.9), &turned(&b, &moved, 0.9), &mut d);
        let worst = d.iter().zip(&ax).map(|(a, c)| (a - c).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-14, "{worst:e}");
        let mut four = q.clone();
        for _ in 0..4 {
            four = turned(&b, &four, std::f64::consts::FRAC_PI_2);
        }
        b.difference(&q, &four, &mut d);
        assert!(shooting_norm(&d) < 1e-14, "{:e}", shooting_norm(&d));
    }

    fn shooting_norm(x: &[f64]) -> f64 {
        x.iter().map(|v| v * v).sum::<f64>().sqrt()
    }

    #[test]
    fn a_square_beam_turned_about_its_axis_keeps_its_energies_and_supports() {
        let b = beam(0.01, 0.01, Support::Clamped, Support::Pinned);
        let (q, v) = state(&b);
        let turned_q = turned(&b, &q, 0.7);
        let rel = |a: f64, c: f64| (a - c).abs() / a.abs();
        assert!(rel(b.strain_energy(&q), b.strain_energy(&turned_q)) < 1e-11, "{} {}", b.strain_energy(&q), b.strain_energy(&turned_q));
        // the clamped node stays where it was: the turn maps the supports onto themselves
        let (h0, t0) = (b.node_frame(b.reference(), 0), b.node_frame(&turned(&b, b.reference(), 0.7), 0));
        assert!((h0.r - t0.r).abs().max() < 1e-14 && (h0.x - t0.x).norm() < 1e-15);
        // the body velocities turn by Ad_r: the kinetic energy is unchanged
        let mut turned_v = v.clone();
        let r = crate::lie::se3::adj(&Se3::exp(&Vec6::new(0.0, 0.0, 0.0, 0.7, 0.0, 0.0)));
        for (k, d) in b.dofs.node_dofs.iter().enumerate() {
            let w = r * b.node_vec(&v, k);
            for (c, i) in d.iter().enumerate() {
                if let Some(i) = i {
                    turned_v[*i] = w[c];
                }
            }
        }
        assert!(rel(b.kinetic_energy(&v), b.kinetic_energy(&turned_v)) < 1e-12);
        // a rectangle has no such symmetry
        assert!(beam(0.01, 0.005, Support::Clamped, Support::Free).axial_symmetry().is_none());
        assert!(beam(0.01, 0.005, Support::Clamped, Support::Free).axial_generator(&q, &v).is_empty());
    }

    #[test]
    fn the_generator_is_the_derivative_of_the_turn() {
        let b = beam(0.01, 0.01, Support::Clamped, Support::Free);
        let n = b.ndof();
        let (q, v) = state(&b);
        let generator = b.axial_generator(&q, &v);
        let eps = 1e-6;
        let mut fd = vec![0.0; n];
        b.difference(&turned(&b, &q, -eps), &turned(&b, &q, eps), &mut fd);
        let scale = generator[..n].iter().fold(0.0f64, |m, x| m.max(x.abs()));
        // difference(q(-ε), q(ε)) is the increment at q(-ε): 2ε δq to O(ε²)
        let worst = (0..n).map(|i| (fd[i] / (2.0 * eps) - generator[i]).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-8 * scale, "configuration part off by {worst} of {scale}");
        // velocity part: d/dθ of Ad_{exp(θ e1)} w at 0
        let e1 = Vec6::new(0.0, 0.0, 0.0, 1.0, 0.0, 0.0);
        let turn = |t: f64| crate::lie::se3::adj(&Se3::exp(&(t * e1)));
        for k in 0..b.nodes() {
            let w = b.node_vec(&v, k);
            let dw = (turn(eps) * w - turn(-eps) * w) / (2.0 * eps);
            for (c, i) in b.dofs.node_dofs[k].iter().enumerate() {
                if let Some(i) = i {
                    assert!((dw[c] - generator[n + *i]).abs() < 1e-8, "velocity part at node {k} component {c}: {} vs {}", dw[c], generator[n + *i]);
                }
            }
        }
    }
}

//! The assembled SE(2) beam: nodes on SE(2) (3 dofs each), fixed components removed, element
//! forces, stiffness matrices and inertia scattered into banded free-dof matrices. Implements [`Model`].

use super::geometry::{DofMap, Geometry, Support, scatter_matrix};
use super::mass::{ConsistentInertia, MassKind, SectionInertia, gyroscopic_density};
use super::se_element::{Mat6, SeElement, SectionStiffness, Vec6, relative};
use crate::lie::LieGroup;
use crate::lie::se2::{self, Mat3, Se2, Vec3};
use crate::linalg::BandMatrix;
use crate::model::{DofRole, Model, NodalBlocks, NodalOp};
use nalgebra::Vector2;

/// Physical description of a planar beam, already validated.
#[derive(Clone, Debug)]
pub struct BeamParams {
    pub geometry: Geometry,
    pub start: Support,
    pub end: Support,
    pub stiffness: SectionStiffness,
    pub inertia: SectionInertia,
    pub mass: MassKind,
}

#[derive(Clone, Debug)]
enum Inertia {
    /// nodal `diag(m_k, m_k, j_k)`
    Lumped(Vec<Vec3>),
    Consistent(Vec<ConsistentInertia>),
}

/// A geometrically exact planar beam on SE(2).
///
/// A configuration holds, per node, the translation *from the node's reference position* and
/// the absolute angle: `[x - X, y - Y, θ]`. Group operations on one node (retraction,
/// difference, adjoints) are blind to a fixed shift of the translation, so they act on these
/// components as on the node's frame; an element's relative frame adds its reference chord
/// `X_b - X_a` to the difference of its nodes' translations. No absolute coordinate (of order
/// the beam's length) is ever formed in the dynamics: its round-off, `ε |X|`, would otherwise be
/// the resolution of every motion, and an orbit of 1e-4 thickness could close only to about
/// 1e-8 of its amplitude (docs/method.md, "Tiny amplitudes").
#[derive(Clone, Debug)]
pub struct SeBeam {
    pub geometry: Geometry,
    pub dofs: DofMap,
    pub elements: Vec<SeElement>,
    pub stiffness: SectionStiffness,
    pub section_inertia: SectionInertia,
    inertia: Inertia,
    mass: BandMatrix,
    /// `[0, 0, Θ_k]` per node (module doc)
    reference: Vec<f64>,
    /// per element, the reference chord `X_b - X_a`
    chords: Vec<Vector2<f64>>,
    /// per element, that chord in the first node's reference frame, `R(Θ_a)ᵀ (X_b - X_a)`
    local_chords: Vec<Vector2<f64>>,
    kind: MassKind,
}

fn node(q: &[f64], k: usize) -> Se2 {
    Se2::new(q[3 * k], q[3 * k + 1], q[3 * k + 2])
}

fn set_node(q: &mut [f64], k: usize, h: &Se2) {
    q[3 * k] = h.x;
    q[3 * k + 1] = h.y;
    q[3 * k + 2] = h.theta;
}

impl SeBeam {
    pub fn new(p: BeamParams) -> Self {
        let nn = p.geometry.nodes.len();
        let dofs = DofMap::chain(nn, p.start, p.end);
        let elements: Vec<SeElement> = (0..nn - 1).map(|i| SeElement::new(i, i + 1, &p.geometry.nodes[i], &p.geometry.nodes[i + 1])).collect();
        let w = dofs.bandwidth();
        let mut mass = BandMatrix::zeros(dofs.n, w, w);
        let inertia = match p.mass {
            MassKind::Lumped => {
                let mut nodal = vec![Vec3::zeros(); nn];
                for e in &elements {
                    let m = 0.5 * e.l * Vec3::new(p.inertia.rho_a, p.inertia.rho_a, p.inertia.rho_i);
                    nodal[e.a] += m;
                    nodal[e.b] += m;
                }
                for (k, d) in dofs.node_dofs.iter().enumerate() {
                    for c in 0..3 {
                        if let Some(i) = d[c] {
                            mass.add(i, i, nodal[k][c]);
                        }
                    }
                }
                Inertia::Lumped(nodal)
            }
            kind => {
                let ci: Vec<ConsistentInertia> = elements.iter().map(|e| ConsistentInertia::new(kind, e, &p.inertia)).collect();
                for (e, c) in elements.iter().zip(&ci) {
                    scatter_matrix(&dofs.element(e.a, e.b), &c.mass, &mut mass);
                }
                Inertia::Consistent(ci)
            }
        };
        let mut reference = vec![0.0; 3 * nn];
        for (k, h) in p.geometry.nodes.iter().enumerate() {
            reference[3 * k + 2] = h.theta;
        }
        let chords: Vec<Vector2<f64>> = elements.iter().map(|e| p.geometry.nodes[e.b].translation() - p.geometry.nodes[e.a].translation()).collect();
        let local_chords = elements.iter().zip(&chords).map(|(e, c)| p.geometry.nodes[e.a].rotation().transpose() * c).collect();
        SeBeam {
            geometry: p.geometry,
            dofs,
            elements,
            stiffness: p.stiffness,
            section_inertia: p.inertia,
            inertia,
            mass,
            reference,
            chords,
            local_chords,
            kind: p.mass,
        }
    }

    pub fn mass_kind(&self) -> MassKind {
        self.kind
    }

    /// Nodal increment (3 components) of node k from a free-dof vector.
    #[inline]
    fn node_vec(&self, x: &[f64], k: usize) -> Vec3 {
        let d = &self.dofs.node_dofs[k];
        Vec3::new(d[0].map_or(0.0, |i| x[i]), d[1].map_or(0.0, |i| x[i]), d[2].map_or(0.0, |i| x[i]))
    }

    fn element_vec(&self, x: &[f64], e: &SeElement) -> Vec6 {
        let a = self.node_vec(x, e.a);
        let b = self.node_vec(x, e.b);
        Vec6::new(a[0], a[1], a[2], b[0], b[1], b[2])
    }

    /// Relative configuration `log(H_a^{-1} H_b)` of element `i` (module doc: its nodes'
    /// translation difference plus the reference chord, before anything absolute).
    #[inline]
    fn element_relative(&self, q: &[f64], i: usize) -> Vec3 {
        let e = &self.elements[i];
        let c = &self.chords[i];
        let b = Se2::new(q[3 * e.b] + c.x, q[3 * e.b + 1] + c.y, q[3 * e.b + 2]);
        relative(&node(q, e.a), &b)
    }

    /// Element `i`'s relative configuration `d` and its change from the reference, `d - d0`,
    /// formed from the changes themselves so that a tiny motion's strain keeps its digits (in
    /// `d - d0` directly the round-off of the chord, `ε l`, would be the smallest strain seen):
    /// with `p = R(θ_a)ᵀ (Δu + c)` the chord in the first node's frame, `p0` its reference and
    /// `d = [V⁻¹(φ) p; φ]`,
    /// `p - p0 = R(θ_a)ᵀ Δu + (R(δ_a)ᵀ - I) p0` (`δ_a = θ_a - Θ_a`) and
    /// `d - d0 = [V⁻¹(φ)(p - p0) + (V⁻¹(φ) - V⁻¹(φ0)) p0; φ - φ0]`.
    #[inline]
    fn element_change(&self, q: &[f64], i: usize) -> (Vec3, Vec3) {
        let e = &self.elements[i];
        let (a, b) = (3 * e.a, 3 * e.b);
        let p0 = self.local_chords[i];
        let du = Vector2::new(q[b] - q[a], q[b + 1] - q[a + 1]);
        let delta_a = q[a + 2] - self.reference[a + 2];
        let dphi = (q[b + 2] - self.reference[b + 2]) - delta_a;
        let (phi, phi0) = (q[b + 2] - q[a + 2], e.d0[2]);
        let (sd, h) = (delta_a.sin(), (0.5 * delta_a).sin());
        // R(δ)ᵀ - I = [[cos δ - 1, sin δ], [-sin δ, cos δ - 1]], cos δ - 1 = -2 sin²(δ/2)
        let cm1 = -2.0 * h * h;
        let dp = se2::rot(q[a + 2]).transpose() * du + Vector2::new(cm1 * p0.x + sd * p0.y, -sd * p0.x + cm1 * p0.y);
        let dalpha = crate::lie::series::alpha_change(phi0, phi);
        let vi = se2::v_inv(phi);
        let dt = vi * dp + Vector2::new(dalpha * p0.x + 0.5 * dphi * p0.y, -0.5 * dphi * p0.x + dalpha * p0.y);
        let dd = Vec3::new(dt.x, dt.y, dphi);
        (e.d0 + dd, dd)
    }

    /// Node k's frame in the plane (absolute: reference position plus translation).
    pub fn node_frame(&self, q: &[f64], k: usize) -> Se2 {
        let x0 = self.geometry.nodes[k].translation();
        Se2::new(x0.x + q[3 * k], x0.y + q[3 * k + 1], q[3 * k + 2])
    }

    /// Frame of the reference line at arc-length fraction `station` by the element's own
    /// exponential interpolation ([P] (25)), its translation from the reference position of
    /// the element's first node (so that two configurations' frames differ by the motion alone),
    /// and that node.
    fn frame_from_first_node(&self, q: &[f64], station: f64) -> (Se2, usize) {
        let ne = self.elements.len();
        let s = station.clamp(0.0, 1.0) * ne as f64;
        let i = (s.floor() as usize).min(ne - 1);
        let xi = s - i as f64;
        let a = self.elements[i].a;
        (node(q, a).rplus(&(xi * self.element_relative(q, i))), a)
    }

    /// Frame of the reference line at arc-length fraction `station` (absolute).
    pub fn frame_at(&self, q: &[f64], station: f64) -> Se2 {
        let (h, a) = self.frame_from_first_node(q, station);
        let x0 = self.geometry.nodes[a].translation();
        Se2::new(x0.x + h.x, x0.y + h.y, h.theta)
    }

    /// Elementwise strains `(axial, shear, curvature change)`.
    pub fn strains(&self, q: &[f64]) -> Vec<Vec3> {
        (0..self.elements.len()).map(|i| self.element_change(q, i).1 / self.elements[i].l).collect()
    }
}

fn scatter_vector(map: &[Option<usize>; 6], ge: &Vec6, g: &mut [f64]) {
    for (r, i) in map.iter().enumerate() {
        if let Some(i) = i {
            g[*i] += ge[r];
        }
    }
}

impl Model for SeBeam {
    fn ndof(&self) -> usize {
        self.dofs.n
    }

    fn half_bandwidth(&self) -> usize {
        self.dofs.bandwidth()
    }

    fn config_len(&self) -> usize {
        self.reference.len()
    }

    fn reference(&self) -> &[f64] {
        &self.reference
    }

    fn resolution(&self) -> f64 {
        self.elements.iter().fold(f64::INFINITY, |m, e| m.min(e.l))
    }

    fn absolute_to_model(&self, q: &mut [f64]) {
        for (k, h) in self.geometry.nodes.iter().enumerate() {
            q[3 * k] -= h.x;
            q[3 * k + 1] -= h.y;
        }
    }

    fn is_vector_space(&self) -> bool {
        false
    }

    fn retract(&self, q: &[f64], x: &[f64], out: &mut [f64]) {
        for k in 0..self.dofs.node_dofs.len() {
            let h = self.node_vec(x, k);
            set_node(out, k, &node(q, k).rplus(&h));
        }
    }

    fn difference(&self, qa: &[f64], qb: &[f64], out: &mut [f64]) {
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            if d.iter().all(Option::is_none) {
                continue;
            }
            let h = node(qa, k).between(&node(qb, k)).log();
            for c in 0..3 {
                if let Some(i) = d[c] {
                    out[i] = h[c];
                }
            }
        }
    }

    fn nodal(&self, x: &[f64], op: NodalOp, out: &mut NodalBlocks) {
        for k in 0..self.dofs.node_dofs.len() {
            let h = self.node_vec(x, k);
            let b = match op {
                NodalOp::Rjac => se2::rjac(&h),
                NodalOp::RjacInv => se2::rjac_inv(&h),
                NodalOp::AdjExpNeg => se2::adj_exp_neg(&h),
            };
            out.block_mut(k).copy_from_slice(b.as_slice());
        }
    }

    fn nodal_layout(&self) -> NodalBlocks {
        NodalBlocks::new(&self.dofs.node_dofs)
    }

    fn mass(&self) -> &BandMatrix {
        &self.mass
    }

    fn internal(&self, q: &[f64], g: &mut [f64], kt: Option<&mut BandMatrix>) {
        g.fill(0.0);
        let mut kt = kt;
        if let Some(k) = kt.as_deref_mut() {
            k.set_zero();
        }
        let mut ke = Mat6::zeros();
        for (i, e) in self.elements.iter().enumerate() {
            let (d, dd) = self.element_change(q, i);
            let map = self.dofs.element(e.a, e.b);
            let ge = e.forces_with_change(&self.stiffness, &d, &dd, kt.is_some().then_some(&mut ke));
            scatter_vector(&map, &ge, g);
            if let Some(k) = kt.as_deref_mut() {
                scatter_matrix(&map, &ke, k);
            }
        }
    }

    fn gyroscopic(&self, v: &[f64], g: &mut [f64], ct: Option<&mut BandMatrix>) -> bool {
        g.fill(0.0);
        let mut ct = ct;
        if let Some(c) = ct.as_deref_mut() {
            c.set_zero();
        }
        match &self.inertia {
            Inertia::Lumped(nodal) => {
                for (k, d) in self.dofs.node_dofs.iter().enumerate() {
                    if d.iter().all(Option::is_none) {
                        continue;
                    }
                    let vk = self.node_vec(v, k);
                    let (gk, ck): (Vec3, Mat3) = gyroscopic_density(nodal[k][0], &vk);
                    for r in 0..3 {
                        let Some(i) = d[r] else { continue };
                        g[i] += gk[r];
                        if let Some(c) = ct.as_deref_mut() {
                            for s in 0..3 {
                                if let Some(j) = d[s] {
                                    c.add(i, j, ck[(r, s)]);
                                }
                            }
                        }
                    }
                }
            }
            Inertia::Consistent(ci) => {
                let mut ce = Mat6::zeros();
                for (e, inertia) in self.elements.iter().zip(ci) {
                    let map = self.dofs.element(e.a, e.b);
                    let ve = self.element_vec(v, e);
                    let ge = inertia.gyroscopic(self.section_inertia.rho_a, &ve, ct.is_some().then_some(&mut ce));
                    scatter_vector(&map, &ge, g);
                    if let Some(c) = ct.as_deref_mut() {
                        scatter_matrix(&map, &ce, c);
                    }
                }
            }
        }
        true
    }

    fn strain_energy(&self, q: &[f64]) -> f64 {
        self.elements.iter().enumerate().map(|(i, e)| e.energy_of_change(&self.stiffness, &self.element_change(q, i).1)).sum()
    }

    fn half_turn(&self) -> Option<Vec<f64>> {
        self.geometry.is_straight().then(|| crate::model::half_turn_signs(&self.dof_roles()))
    }

    fn dof_roles(&self) -> Vec<DofRole> {
        self.dofs
            .owners()
            .into_iter()
            .map(|(_, c)| match c {
                0 => DofRole::Axial,
                1 => DofRole::Transverse,
                _ => DofRole::Rotation,
            })
            .collect()
    }

    fn displacement_at(&self, q: &[f64], station: f64) -> [f64; 2] {
        let (h, _) = self.frame_from_first_node(q, station);
        let (h0, _) = self.frame_from_first_node(&self.reference, station);
        [h.x - h0.x, h.y - h0.y]
    }

    fn node_positions(&self, q: &[f64]) -> Vec<[f64; 2]> {
        (0..self.geometry.nodes.len()).map(|k| self.node_frame(q, k)).map(|h| [h.x, h.y]).collect()
    }

    fn displaced(&self, phi: &[f64], amplitude: f64) -> Vec<f64> {
        let mut q = self.reference.clone();
        for k in 0..self.dofs.node_dofs.len() {
            let h = amplitude * self.node_vec(phi, k);
            let r0 = node(&self.reference, k).rotation();
            let du = r0 * nalgebra::Vector2::new(h[0], h[1]);
            q[3 * k] += du.x;
            q[3 * k + 1] += du.y;
            q[3 * k + 2] += h[2];
        }
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn paper_beam(start: Support, end: Support, rise: f64, mass: MassKind, ne: usize) -> SeBeam {
        let e = 2.1e11;
        let g = e / (2.0 * 1.3);
        let (a, i) = (1e-4, 1e-4 * 1e-4 / 12.0);
        let geometry = if rise > 0.0 { Geometry::arch(1.0, rise, ne) } else { Geometry::straight(1.0, ne) };
        SeBeam::new(BeamParams {
            geometry,
            start,
            end,
            stiffness: SectionStiffness { ea: e * a, gas: 5.0 / 6.0 * g * a, ei: e * i },
            inertia: SectionInertia { rho_a: 7850.0 * a, rho_i: 7850.0 * i },
            mass,
        })
    }

    fn deformed(b: &SeBeam) -> Vec<f64> {
        // a large, smooth deformation with rigid rotation beyond 1 rad at the tip
        let n = b.ndof();
        let x: Vec<f64> = (0..n).map(|i| 0.002 * ((i as f64) * 0.37).sin() + if i % 3 == 2 { 0.05 * (i / 3) as f64 } else { 0.0 }).collect();
        let mut q = vec![0.0; b.config_len()];
        b.retract(b.reference(), &x, &mut q);
        q
    }

    /// The change `d - d0` formed from the changes equals the plain difference where that is
    /// accurate (a large motion, straight and arched), and keeps its digits where the plain
    /// difference cannot: a smooth motion scaled from 1e-9 to 1e-12 scales its change by 1e-3
    /// to 1e-7 on the straight beam (the second-order part is 1e-9 of it), where the plain
    /// difference, whose round-off is `ε l` ≈ 3e-17 against a change of about 1e-13, misses by
    /// 1e-4. On the arch the nodes' angles are absolute (Θ up to 0.04 rad here), so the angle
    /// change keeps `ε Θ` ≈ 1e-17 of round-off: 7e-6 of a 1e-13 change (measured), 1e-10 of
    /// the 1e-7 rad of a 1e-4-thickness orbit.
    #[test]
    fn the_strain_change_is_the_plain_difference_and_stays_linear_in_a_tiny_motion() {
        for rise in [0.0, 0.01] {
            let b = paper_beam(Support::Free, Support::Free, rise, MassKind::Lumped, 8);
            let q = deformed(&b);
            for (i, e) in b.elements.iter().enumerate() {
                let plain = b.element_relative(&q, i);
                let (d, dd) = b.element_change(&q, i);
                assert!((d - plain).norm() < 1e-14 * plain.norm(), "rise {rise}, element {i}: {d} vs {plain}");
                assert!((dd - (plain - e.d0)).norm() < 1e-13 * (plain - e.d0).norm(), "rise {rise}, element {i}");
            }
            let n = b.ndof();
            let x: Vec<f64> = (0..n).map(|i| ((i as f64) * 0.37).sin()).collect();
            // per element: (the change formed from the changes, the plain difference)
            let at = |s: f64| {
                let xs: Vec<f64> = x.iter().map(|v| s * v).collect();
                let mut qs = vec![0.0; b.config_len()];
                b.retract(b.reference(), &xs, &mut qs);
                (0..b.elements.len()).map(|i| (b.element_change(&qs, i).1, b.element_relative(&qs, i) - b.elements[i].d0)).collect::<Vec<_>>()
            };
            let (big, small) = (at(1e-9), at(1e-12));
            let tolerance = if rise == 0.0 { 1e-7 } else { 2e-5 };
            let (mut worst, mut plain_worst) = (0.0f64, 0.0f64);
            for ((u, pu), (w, pw)) in big.iter().zip(&small) {
                worst = worst.max((u * 1e-3 - w).norm() / w.norm());
                plain_worst = plain_worst.max((pu * 1e-3 - pw).norm() / pw.norm());
            }
            assert!(worst < tolerance, "rise {rise}: the change is linear only to {worst:e}");
            assert!(plain_worst > 4.0 * worst, "rise {rise}: the plain difference kept its digits ({plain_worst:e} against {worst:e})");
        }
    }

    #[test]
    fn assembled_forces_are_the_energy_gradient_and_stiffness_their_derivative() {
        for (start, end, rise) in [(Support::Clamped, Support::Free, 0.0), (Support::Clamped, Support::Clamped, 0.01), (Support::Pinned, Support::Pinned, 0.0)]
        {
            let b = paper_beam(start, end, rise, MassKind::Lumped, 6);
            let n = b.ndof();
            let q = deformed(&b);
            let mut g = vec![0.0; n];
            let w = b.half_bandwidth();
            let mut k = BandMatrix::zeros(n, w, w);
            b.internal(&q, &mut g, Some(&mut k));
            let gn = g.iter().map(|v| v * v).sum::<f64>().sqrt();
            let kn = k.to_dense().iter().map(|v| v * v).sum::<f64>().sqrt();
            let mut qp = q.clone();
            for j in 0..n {
                let eps = 1e-7;
                let mut dx = vec![0.0; n];
                dx[j] = eps;
                b.retract(&q, &dx, &mut qp);
                let (wp, mut gp) = (b.strain_energy(&qp), vec![0.0; n]);
                b.internal(&qp, &mut gp, None);
                dx[j] = -eps;
                b.retract(&q, &dx, &mut qp);
                let (wm, mut gm) = (b.strain_energy(&qp), vec![0.0; n]);
                b.internal(&qp, &mut gm, None);
                let fd = (wp - wm) / (2.0 * eps);
                assert!((fd - g[j]).abs() < 1e-6 * gn, "{start:?}-{end:?} dof {j}: {fd} vs {}", g[j]);
                for i in 0..n {
                    let kij = (gp[i] - gm[i]) / (2.0 * eps);
                    assert!((kij - k.get(i, j)).abs() < 1e-7 * kn, "K[{i},{j}]: {kij} vs {}", k.get(i, j));
                }
            }
        }
    }

    #[test]
    fn assembled_gyroscopic_derivative_matches_fd_and_does_no_work() {
        for mass in [MassKind::Lumped, MassKind::ConsistentLinear, MassKind::FrozenExact] {
            let b = paper_beam(Support::Clamped, Support::Free, 0.0, mass, 5);
            let n = b.ndof();
            let v: Vec<f64> = (0..n).map(|i| ((i as f64) * 1.3).cos() * if i % 3 == 2 { 20.0 } else { 1.0 }).collect();
            let mut g = vec![0.0; n];
            let w = b.half_bandwidth();
            let mut c = BandMatrix::zeros(n, w, w);
            b.gyroscopic(&v, &mut g, Some(&mut c));
            let power: f64 = v.iter().zip(&g).map(|(a, b)| a * b).sum();
            let gn = g.iter().map(|x| x.abs()).sum::<f64>();
            assert!(power.abs() < 1e-13 * gn, "{mass:?}: power {power}");
            for j in 0..n {
                let mut vp = v.clone();
                vp[j] += 1e-6;
                let mut vm = v.clone();
                vm[j] -= 1e-6;
                let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
                b.gyroscopic(&vp, &mut gp, None);
                b.gyroscopic(&vm, &mut gm, None);
                for i in 0..n {
                    let fd = (gp[i] - gm[i]) / 2e-6;
                    assert!((fd - c.get(i, j)).abs() < 1e-7 * (1.0 + gn), "{mass:?} C[{i},{j}]");
                }
            }
        }
    }

    #[test]
    fn reference_states_are_stress_free() {
        for rise in [0.0, 0.01] {
            let b = paper_beam(Support::Clamped, Support::Clamped, rise, MassKind::Lumped, 30);
            let mut g = vec![0.0; b.ndof()];
            b.internal(b.reference(), &mut g, None);
            assert!(g.iter().all(|v| v.abs() < 1e-6), "rise {rise}: max force {}", g.iter().fold(0.0f64, |m, v| m.max(v.abs())));
            assert!(b.strain_energy(b.reference()) < 1e-20);
        }
    }

    #[test]
    fn superposed_rigid_motion_leaves_energy_and_forces_unchanged() {
        // Rigid motion of the whole (unsupported) beam: local-frame forces are invariant.
        let b = paper_beam(Support::Free, Support::Free, 0.01, MassKind::Lumped, 8);
        let q = deformed(&b);
        let rigid = Se2::new(2.0, -3.0, 2.2);
        let mut q2 = q.clone();
        for k in 0..q.len() / 3 {
            // the moved frame, back in translations from the reference position
            let moved = rigid.compose(&b.node_frame(&q, k));
            let x0 = b.geometry.nodes[k].translation();
            set_node(&mut q2, k, &Se2::new(moved.x - x0.x, moved.y - x0.y, moved.theta));
        }
        let (mut g1, mut g2) = (vec![0.0; b.ndof()], vec![0.0; b.ndof()]);
        b.internal(&q, &mut g1, None);
        b.internal(&q2, &mut g2, None);
        let scale = g1.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        assert!(g1.iter().zip(&g2).all(|(a, b)| (a - b).abs() < 1e-9 * scale));
        assert!((b.strain_energy(&q) - b.strain_energy(&q2)).abs() < 1e-11 * b.strain_energy(&q));
    }
}

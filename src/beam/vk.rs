//! The von Karman reference beam ([P] §4; formulation.md §6): Euler-Bernoulli kinematics,
//! linear axial and Hermite cubic transverse displacement, membrane strain
//! `ε_m = u' + ½ w'²`, bending strain `κ = w''`, consistent mass. It lives on R^n (the trivial
//! group: exp = +, T = Ad = I), so it runs through the same integrator, shooting and
//! continuation as the SE(2) beam.
//!
//! The membrane integration rule is a model option: `reduced` (1 Gauss point, the paper's
//! choice, Reddy's remedy against membrane locking) or `full` (5 points: exact, the integrands
//! are of degree 8). Forces, stiffness and energy always use the same rule; bending terms use 2
//! points (exact).
//!
//! The arch is built from straight chord elements between the arc's nodes, each rotated by its
//! chord angle ψ_e (formulation.md §6.3 option (a)); the reference state is stress free because
//! the strains are measured from it.

use super::geometry::{DofMap, Geometry, Support, scatter_matrix};
use crate::linalg::BandMatrix;
use crate::model::{DofRole, Model, NodalBlocks, NodalOp};
use nalgebra::{Matrix6, Vector6};

type V6 = Vector6<f64>;
type M6 = Matrix6<f64>;

/// Physical data of a von Karman beam.
#[derive(Clone, Debug)]
pub struct VkParams {
    pub geometry: Geometry,
    pub start: Support,
    pub end: Support,
    pub ea: f64,
    pub ei: f64,
    pub rho_a: f64,
    /// ρI for the optional rotary inertia (0: classical Euler-Bernoulli)
    pub rho_i: f64,
    /// Gauss points of the membrane terms: 1 (reduced) or 5 (full)
    pub membrane_points: usize,
}

#[derive(Clone, Debug)]
struct Element {
    a: usize,
    b: usize,
    l: f64,
    /// chord direction (cos ψ, sin ψ)
    c: f64,
    s: f64,
}

/// Gauss points and weights on [0, 1].
fn gauss(points: usize) -> Vec<(f64, f64)> {
    let (x, w): (Vec<f64>, Vec<f64>) = match points {
        1 => (vec![0.0], vec![2.0]),
        2 => {
            let a = 1.0 / 3f64.sqrt();
            (vec![-a, a], vec![1.0, 1.0])
        }
        3 => {
            let a = (0.6f64).sqrt();
            (vec![-a, 0.0, a], vec![5.0 / 9.0, 8.0 / 9.0, 5.0 / 9.0])
        }
        5 => {
            let a = (5.0 - 2.0 * (10.0f64 / 7.0).sqrt()).sqrt() / 3.0;
            let b = (5.0 + 2.0 * (10.0f64 / 7.0).sqrt()).sqrt() / 3.0;
            let wa = (322.0 + 13.0 * 70f64.sqrt()) / 900.0;
            let wb = (322.0 - 13.0 * 70f64.sqrt()) / 900.0;
            (vec![-b, -a, 0.0, a, b], vec![wb, wa, 128.0 / 225.0, wa, wb])
        }
        _ => unreachable!("membrane rules are 1, 3 or 5 points"),
    };
    x.into_iter().zip(w).map(|(x, w)| (0.5 * (x + 1.0), 0.5 * w)).collect()
}

/// Hermite shape functions, their x-derivatives and second derivatives at ξ (w-slots w1, θ1, w2, θ2).
fn hermite(xi: f64, l: f64) -> ([f64; 4], [f64; 4], [f64; 4]) {
    let (x2, x3) = (xi * xi, xi * xi * xi);
    let h = [1.0 - 3.0 * x2 + 2.0 * x3, l * (xi - 2.0 * x2 + x3), 3.0 * x2 - 2.0 * x3, l * (-x2 + x3)];
    let d = [(-6.0 * xi + 6.0 * x2) / l, 1.0 - 4.0 * xi + 3.0 * x2, (6.0 * xi - 6.0 * x2) / l, -2.0 * xi + 3.0 * x2];
    let dd = [(-6.0 + 12.0 * xi) / (l * l), (-4.0 + 6.0 * xi) / l, (6.0 - 12.0 * xi) / (l * l), (-2.0 + 6.0 * xi) / l];
    (h, d, dd)
}

const W_SLOTS: [usize; 4] = [1, 2, 4, 5];

/// A planar von Karman beam on R^n. Implements [`Model`].
#[derive(Clone, Debug)]
pub struct VkBeam {
    pub geometry: Geometry,
    pub dofs: DofMap,
    elements: Vec<Element>,
    ea: f64,
    ei: f64,
    membrane: Vec<(f64, f64)>,
    bending: Vec<(f64, f64)>,
    mass: BandMatrix,
    reference: Vec<f64>,
}

impl VkBeam {
    pub fn new(p: VkParams) -> Self {
        let nn = p.geometry.nodes.len();
        let dofs = DofMap::chain(nn, p.start, p.end);
        let elements: Vec<Element> = (0..nn - 1)
            .map(|i| {
                let (a, b) = (p.geometry.nodes[i], p.geometry.nodes[i + 1]);
                let (dx, dy) = (b.x - a.x, b.y - a.y);
                let l = dx.hypot(dy);
                Element { a: i, b: i + 1, l, c: dx / l, s: dy / l }
            })
            .collect();
        let w = dofs.bandwidth();
        let mut mass = BandMatrix::zeros(dofs.n, w, w);
        let mut beam = VkBeam {
            geometry: p.geometry,
            dofs,
            elements,
            ea: p.ea,
            ei: p.ei,
            membrane: gauss(p.membrane_points),
            bending: gauss(2),
            mass: BandMatrix::zeros(0, 0, 0),
            reference: vec![0.0; 3 * nn],
        };
        for e in &beam.elements {
            let me = element_mass(e.l, p.rho_a, p.rho_i);
            let t = rotation(e);
            let mg = t.transpose() * me * t;
            scatter_matrix(&beam.map(e), &mg, &mut mass);
        }
        beam.mass = mass;
        beam
    }

    fn map(&self, e: &Element) -> [Option<usize>; 6] {
        self.dofs.element(e.a, e.b)
    }

    /// Global element displacements `[u1, w1, θ1, u2, w2, θ2]` from a configuration.
    fn global(&self, q: &[f64], e: &Element) -> V6 {
        V6::new(q[3 * e.a], q[3 * e.a + 1], q[3 * e.a + 2], q[3 * e.b], q[3 * e.b + 1], q[3 * e.b + 2])
    }

    /// Local forces, stiffness matrix and energy of one element from its local displacements.
    pub fn element(&self, l: f64, ql: &V6, k_t: Option<&mut M6>) -> (V6, f64) {
        let mut f = V6::zeros();
        let mut wsum = 0.0;
        let mut k = k_t;
        if let Some(k) = k.as_deref_mut() {
            k.fill(0.0);
        }
        let wv = [ql[1], ql[2], ql[4], ql[5]];
        for &(xi, wg) in &self.membrane {
            let (_, d, _) = hermite(xi, l);
            let wp: f64 = (0..4).map(|i| d[i] * wv[i]).sum();
            let eps = (ql[3] - ql[0]) / l + 0.5 * wp * wp;
            let mut bm = V6::zeros();
            bm[0] = -1.0 / l;
            bm[3] = 1.0 / l;
            for i in 0..4 {
                bm[W_SLOTS[i]] = wp * d[i];
            }
            let dx = wg * l;
            f += dx * self.ea * eps * bm;
            wsum += dx * 0.5 * self.ea * eps * eps;
            if let Some(k) = k.as_deref_mut() {
                *k += dx * self.ea * bm * bm.transpose();
                for i in 0..4 {
                    for j in 0..4 {
                        k[(W_SLOTS[i], W_SLOTS[j])] += dx * self.ea * eps * d[i] * d[j];
                    }
                }
            }
        }
        for &(xi, wg) in &self.bending {
            let (_, _, dd) = hermite(xi, l);
            let kappa: f64 = (0..4).map(|i| dd[i] * wv[i]).sum();
            let dx = wg * l;
            for i in 0..4 {
                f[W_SLOTS[i]] += dx * self.ei * kappa * dd[i];
            }
            wsum += dx * 0.5 * self.ei * kappa * kappa;
            if let Some(k) = k.as_deref_mut() {
                for i in 0..4 {
                    for j in 0..4 {
                        k[(W_SLOTS[i], W_SLOTS[j])] += dx * self.ei * dd[i] * dd[j];
                    }
                }
            }
        }
        (f, wsum)
    }
}

/// `q_local = T q_global`: chord rotation of (u, w) at both nodes, θ unchanged.
fn rotation(e: &Element) -> M6 {
    let mut t = M6::zeros();
    for n in 0..2 {
        let o = 3 * n;
        t[(o, o)] = e.c;
        t[(o, o + 1)] = e.s;
        t[(o + 1, o)] = -e.s;
        t[(o + 1, o + 1)] = e.c;
        t[(o + 2, o + 2)] = 1.0;
    }
    t
}

/// Consistent mass: linear axial, Hermite transverse, optional rotary inertia ρI ∫H'ᵀH'.
fn element_mass(l: f64, rho_a: f64, rho_i: f64) -> M6 {
    let mut m = M6::zeros();
    let ma = rho_a * l / 6.0;
    m[(0, 0)] = 2.0 * ma;
    m[(3, 3)] = 2.0 * ma;
    m[(0, 3)] = ma;
    m[(3, 0)] = ma;
    let c = rho_a * l / 420.0;
    let hb = [
        [156.0, 22.0 * l, 54.0, -13.0 * l],
        [22.0 * l, 4.0 * l * l, 13.0 * l, -3.0 * l * l],
        [54.0, 13.0 * l, 156.0, -22.0 * l],
        [-13.0 * l, -3.0 * l * l, -22.0 * l, 4.0 * l * l],
    ];
    for i in 0..4 {
        for j in 0..4 {
            m[(W_SLOTS[i], W_SLOTS[j])] += c * hb[i][j];
        }
    }
    if rho_i > 0.0 {
        for &(xi, wg) in &gauss(3) {
            let (_, d, _) = hermite(xi, l);
            for i in 0..4 {
                for j in 0..4 {
                    m[(W_SLOTS[i], W_SLOTS[j])] += wg * l * rho_i * d[i] * d[j];
                }
            }
        }
    }
    m
}

impl Model for VkBeam {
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

    fn is_vector_space(&self) -> bool {
        true
    }

    fn retract(&self, q: &[f64], x: &[f64], out: &mut [f64]) {
        out.copy_from_slice(q);
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            for c in 0..3 {
                if let Some(i) = d[c] {
                    out[3 * k + c] += x[i];
                }
            }
        }
    }

    fn difference(&self, qa: &[f64], qb: &[f64], out: &mut [f64]) {
        for (k, d) in self.dofs.node_dofs.iter().enumerate() {
            for c in 0..3 {
                if let Some(i) = d[c] {
                    out[i] = qb[3 * k + c] - qa[3 * k + c];
                }
            }
        }
    }

    fn nodal(&self, _x: &[f64], _op: NodalOp, _out: &mut NodalBlocks) {}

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
        let mut kl = M6::zeros();
        for e in &self.elements {
            let t = rotation(e);
            let ql = t * self.global(q, e);
            let (fl, _) = self.element(e.l, &ql, kt.is_some().then_some(&mut kl));
            let fg = t.transpose() * fl;
            for (r, i) in self.map(e).iter().enumerate() {
                if let Some(i) = i {
                    g[*i] += fg[r];
                }
            }
            if let Some(k) = kt.as_deref_mut() {
                let kg = t.transpose() * kl * t;
                scatter_matrix(&self.map(e), &kg, k);
            }
        }
    }

    fn gyroscopic(&self, _v: &[f64], g: &mut [f64], ct: Option<&mut BandMatrix>) -> bool {
        g.fill(0.0);
        if let Some(c) = ct {
            c.set_zero();
        }
        false
    }

    fn strain_energy(&self, q: &[f64]) -> f64 {
        self.elements.iter().map(|e| self.element(e.l, &(rotation(e) * self.global(q, e)), None).1).sum()
    }

    fn half_turn(&self) -> Option<Vec<f64>> {
        self.geometry.is_straight().then(|| crate::model::half_turn_signs(&self.dof_roles()))
    }

    fn dof_roles(&self) -> Vec<DofRole> {
        self.dofs.owners().into_iter().map(|(_, c)| [DofRole::Axial, DofRole::Transverse, DofRole::Rotation][c]).collect()
    }

    fn displacement_at(&self, q: &[f64], station: f64) -> [f64; 2] {
        let ne = self.elements.len();
        let s = station.clamp(0.0, 1.0) * ne as f64;
        let i = (s.floor() as usize).min(ne - 1);
        let xi = s - i as f64;
        let e = &self.elements[i];
        let ql = rotation(e) * self.global(q, e);
        let (h, _, _) = hermite(xi, e.l);
        let u = (1.0 - xi) * ql[0] + xi * ql[3];
        let w: f64 = (0..4).map(|k| h[k] * ql[W_SLOTS[k]]).sum();
        [e.c * u - e.s * w, e.s * u + e.c * w]
    }

    fn node_positions(&self, q: &[f64]) -> Vec<[f64; 2]> {
        self.geometry.nodes.iter().enumerate().map(|(k, n)| [n.x + q[3 * k], n.y + q[3 * k + 1]]).collect()
    }

    fn displaced(&self, phi: &[f64], amplitude: f64) -> Vec<f64> {
        let mut q = self.reference.clone();
        let x: Vec<f64> = phi.iter().map(|p| amplitude * p).collect();
        self.retract(&self.reference, &x, &mut q);
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn beam(points: usize, ne: usize, rise: f64) -> VkBeam {
        let geometry = if rise > 0.0 { Geometry::arch(1.0, rise, ne) } else { Geometry::straight(1.0, ne) };
        VkBeam::new(VkParams {
            geometry,
            start: Support::Clamped,
            end: Support::Clamped,
            ea: 2.1e7,
            ei: 175.0,
            rho_a: 0.785,
            rho_i: 0.0,
            membrane_points: points,
        })
    }

    /// Forces are the gradient of the energy and the stiffness matrix their derivative, for the 1-, 3-
    /// and 5-point membrane rules (formulation.md §9 row 18).
    #[test]
    fn forces_and_stiffness_match_finite_differences_for_each_rule() {
        for points in [1, 3, 5] {
            for rise in [0.0, 0.01] {
                let b = beam(points, 5, rise);
                let n = b.ndof();
                let x: Vec<f64> = (0..n).map(|i| 0.004 * ((i as f64) * 0.9).sin() + if i % 3 == 2 { 0.02 * ((i as f64) * 0.4).cos() } else { 0.0 }).collect();
                let mut q = vec![0.0; b.config_len()];
                b.retract(b.reference(), &x, &mut q);
                let w = b.half_bandwidth();
                let (mut g, mut k) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
                b.internal(&q, &mut g, Some(&mut k));
                let gn = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let kn = k.to_dense().iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for j in 0..n {
                    let eps = 1e-7;
                    let (mut qp, mut qm) = (q.clone(), q.clone());
                    let mut dx = vec![0.0; n];
                    dx[j] = eps;
                    b.retract(&q, &dx, &mut qp);
                    dx[j] = -eps;
                    b.retract(&q, &dx, &mut qm);
                    let fd = (b.strain_energy(&qp) - b.strain_energy(&qm)) / (2.0 * eps);
                    assert!((fd - g[j]).abs() < 1e-6 * gn, "{points} points, dof {j}: {fd} vs {}", g[j]);
                    let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
                    b.internal(&qp, &mut gp, None);
                    b.internal(&qm, &mut gm, None);
                    for i in 0..n {
                        let fdk = (gp[i] - gm[i]) / (2.0 * eps);
                        assert!((fdk - k.get(i, j)).abs() < 1e-6 * kn, "{points} points K[{i},{j}]");
                    }
                }
            }
        }
    }

    #[test]
    fn reference_state_is_stress_free_straight_and_arch() {
        for rise in [0.0, 0.01] {
            let b = beam(1, 30, rise);
            let mut g = vec![0.0; b.ndof()];
            b.internal(b.reference(), &mut g, None);
            assert!(g.iter().all(|v| *v == 0.0));
            assert_eq!(b.strain_energy(b.reference()), 0.0);
        }
    }
}

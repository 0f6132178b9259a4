//! Static equilibrium of the SE(2) beam under dead end loads, by load-stepped Newton on the
//! group: `K_t(q) Δx = f_ext(q) - g_int(q)`, `q ← q ∘ exp(Δx)`.
//!
//! A dead global force F at a node has local components `R(θ)ᵀF`, which turn with the node, so
//! the exact Jacobian carries the load stiffness `∂(R(θ)ᵀF)/∂φ = -J R(θ)ᵀF`. The moment of a
//! planar dead couple is configuration independent.

use crate::beam::SeBeam;
use crate::lie::LieGroup;
use crate::lie::se2::{self, Se2, Vec3, rot};
use crate::linalg::{BandLu, BandMatrix};
use crate::model::Model;
use nalgebra::Vector2;

pub mod se3;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndLoad {
    pub force_n: [f64; 2],
    pub moment_nm: f64,
}

#[derive(Clone, Debug)]
pub struct StaticSolution {
    /// configuration of the beam ([`SeBeam`]: per node the translation from its reference
    /// position and the unwrapped angle)
    pub q: Vec<f64>,
    /// Newton iterations of each load step
    pub iterations: Vec<usize>,
}

impl StaticSolution {
    /// Per node, the frame `[x, y, θ]` in the plane (m, m, rad; θ unwrapped).
    pub fn frames(&self, beam: &SeBeam) -> Vec<[f64; 3]> {
        (0..beam.geometry.nodes.len()).map(|k| beam.node_frame(&self.q, k)).map(|h| [h.x, h.y, h.theta]).collect()
    }
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StaticError {
    #[error("Newton did not converge at load step {step} of {steps} (residual {residual:.3e} after {iterations} iterations)")]
    NoConvergence { step: usize, steps: usize, iterations: usize, residual: f64 },
    #[error("tangent stiffness is singular at load step {step}: {source}")]
    Singular { step: usize, source: crate::linalg::SingularMatrix },
    #[error("the loaded end node is fully clamped: an end load does no work there")]
    LoadOnFixedNode,
    #[error("eigenvalues of the tangent stiffness: {0}")]
    Eigen(String),
}

/// Static equilibrium under an end load: a cantilever (clamped start, free end) is solved in
/// its element strains ([`solve_cantilever_intrinsic`]), any other support in nodal unknowns
/// ([`solve_end_load_nodal`]).
pub fn solve_end_load(beam: &SeBeam, load: EndLoad, steps: usize) -> Result<StaticSolution, StaticError> {
    let n = beam.dofs.node_dofs.len();
    let clamped_root = beam.dofs.node_dofs[0].iter().all(Option::is_none);
    let free_rest = beam.dofs.node_dofs[1..].iter().all(|d| d.iter().all(Option::is_some));
    if n >= 2 && clamped_root && free_rest { solve_cantilever_intrinsic(beam, load, steps) } else { solve_end_load_nodal(beam, load, steps) }
}

/// A cantilever in intrinsic unknowns: the relative configurations `d_e` of its elements, with
/// `q_{e+1} = q_e ∘ exp(d_e)` from the clamped root. The strain energy is then exactly quadratic,
/// `W = Σ (1/2l)(d_e - d0_e)ᵀ K_c (d_e - d0_e)`, and the nodal chart's singularity at a relative
/// rotation of 2π (V(2π) = 0: one element closed into a circle) is gone. Equilibrium:
/// `K_c (d_e - d0_e)/l = (Ad_{g_e^{-1}} T(d_e))ᵀ w`, `g_e = q_{e+1}^{-1} q_tip`, w the end load in
/// the tip frame. A pure end moment makes this linear (one Newton step per increment); the
/// Jacobian of the load term is taken by central differences of that exact expression (dense:
/// O(n³) per iteration, meant for cantilevers of up to a few hundred elements).
pub fn solve_cantilever_intrinsic(beam: &SeBeam, load: EndLoad, steps: usize) -> Result<StaticSolution, StaticError> {
    let sys = Intrinsic { beam, load };
    let mut d: Vec<Vec3> = beam.elements.iter().map(|e| e.d0).collect();
    let mut iterations = Vec::with_capacity(steps);
    for step in 1..=steps {
        let s = step as f64 / steps as f64;
        let it = sys.newton(&mut d, s).map_err(|(iterations, residual)| StaticError::NoConvergence { step, steps, iterations, residual })?;
        iterations.push(it);
    }
    let q = sys.chain(&d);
    let mut out = vec![0.0; beam.config_len()];
    for (i, h) in q.iter().enumerate() {
        let x0 = beam.geometry.nodes[i].translation();
        out[3 * i] = h.x - x0.x;
        out[3 * i + 1] = h.y - x0.y;
        out[3 * i + 2] = h.theta;
    }
    Ok(StaticSolution { q: out, iterations })
}

/// The cantilever of [`solve_cantilever_intrinsic`] in its element unknowns `d_e`.
struct Intrinsic<'a> {
    beam: &'a SeBeam,
    load: EndLoad,
}

impl Intrinsic<'_> {
    /// The nodal frames `q_{e+1} = q_e ∘ exp(d_e)` from the clamped root.
    fn chain(&self, d: &[Vec3]) -> Vec<Se2> {
        let ne = self.beam.elements.len();
        let mut q = Vec::with_capacity(ne + 1);
        q.push(self.beam.geometry.nodes[0]);
        for e in 0..ne {
            let next = q[e].rplus(&d[e]);
            q.push(next);
        }
        q
    }

    /// Gradient of the potential at load level `s`: `K_c (d_e - d0_e)/l - (Ad_{g_e^{-1}} T(d_e))ᵀ w`.
    fn gradient(&self, d: &[Vec3], s: f64) -> Vec<f64> {
        let (els, k, load) = (&self.beam.elements, self.beam.stiffness, self.load);
        let ne = els.len();
        let q = self.chain(d);
        let tip: Se2 = q[ne];
        let fl = rot(tip.theta).transpose() * (s * Vector2::new(load.force_n[0], load.force_n[1]));
        let w = Vec3::new(fl.x, fl.y, s * load.moment_nm);
        let mut g = Vec::with_capacity(3 * ne);
        for e in 0..ne {
            let ge = q[e + 1].between(&tip);
            let a = se2::adj(&ge.inverse()) * se2::rjac(&d[e]);
            let strain = d[e] - els[e].d0;
            let sigma = Vec3::new(k.ea * strain[0], k.gas * strain[1], k.ei * strain[2]) / els[e].l;
            let r = sigma - a.transpose() * w;
            g.extend_from_slice(&[r[0], r[1], r[2]]);
        }
        g
    }

    /// Force scale of the residual test at load level `s`: the section forces and the load.
    fn force_scale(&self, d: &[Vec3], s: f64) -> f64 {
        let (els, k, load) = (&self.beam.elements, self.beam.stiffness, self.load);
        (0..els.len())
            .map(|e| {
                let st = (d[e] - els[e].d0) / els[e].l;
                (k.ea * st[0]).abs().max((k.gas * st[1]).abs()).max((k.ei * st[2]).abs())
            })
            .fold(s * load.moment_nm.abs().max(load.force_n[0].hypot(load.force_n[1])), f64::max)
    }

    /// Jacobian of [`Self::gradient`] by central differences of that exact expression (dense,
    /// column-major).
    fn jacobian(&self, d: &[Vec3], s: f64) -> Vec<f64> {
        let n = 3 * d.len();
        let mut jac = vec![0.0; n * n];
        for j in 0..n {
            let (e, c) = (j / 3, j % 3);
            let h = 1e-7 * (1.0 + d[e][c].abs());
            let mut dp = d.to_vec();
            dp[e][c] += h;
            let gp = self.gradient(&dp, s);
            let mut dm = d.to_vec();
            dm[e][c] -= h;
            let gm = self.gradient(&dm, s);
            for i in 0..n {
                jac[j * n + i] = (gp[i] - gm[i]) / (2.0 * h);
            }
        }
        jac
    }

    /// Newton at load level `s` from `d`; its iterations, or (iterations, residual) on failure.
    fn newton(&self, d: &mut [Vec3], s: f64) -> Result<usize, (usize, f64)> {
        let n = 3 * d.len();
        let mut it = 0;
        loop {
            let g = self.gradient(d, s);
            let scale = self.force_scale(d, s);
            let res = g.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            if !res.is_finite() {
                return Err((it, res));
            }
            if res <= 1e-10 * scale.max(1e-300) {
                return Ok(it);
            }
            if it == 60 {
                return Err((it, res));
            }
            let dx = crate::linalg::dense::solve_square(&self.jacobian(d, s), n, &g);
            if dx.iter().any(|v| !v.is_finite()) {
                return Err((it, res));
            }
            for (e, de) in d.iter_mut().enumerate() {
                for c in 0..3 {
                    de[c] -= dx[3 * e + c];
                }
            }
            it += 1;
            if dx.iter().fold(0.0f64, |m, v| m.max(v.abs())) < 1e-15 {
                return Ok(it);
            }
        }
    }
}

/// Load-stepped Newton in nodal unknowns, for any supports. An increment whose Newton
/// iteration fails is bisected (up to 10 times) before the solver gives up. Full Newton steps
/// are taken: a line search on the residual or on the potential energy rejects the very first
/// (linear) step of a large rotation, whose spurious axial stretch raises both, and stalls.
pub fn solve_end_load_nodal(beam: &SeBeam, load: EndLoad, steps: usize) -> Result<StaticSolution, StaticError> {
    let tip = beam.dofs.node_dofs.len() - 1;
    if beam.dofs.node_dofs[tip].iter().all(Option::is_none) {
        return Err(StaticError::LoadOnFixedNode);
    }
    let mut solver = Newton::new(beam, vec![NodeLoad { node: tip, force_n: load.force_n, moment_nm: load.moment_nm }]);
    let (q, iterations) = solver.march(beam.reference(), 0.0, 1.0, steps)?;
    Ok(StaticSolution { q, iterations })
}

/// Equilibrium under dead nodal `loads` scaled from level `from` to `to`, load-stepped in
/// `steps` increments (each bisected when its Newton iteration fails) from `q0`, which must
/// be the equilibrium at `from`. Returns the configuration and each increment's iterations.
pub fn march_loads(beam: &SeBeam, loads: Vec<NodeLoad>, q0: &[f64], from: f64, to: f64, steps: usize) -> Result<(Vec<f64>, Vec<usize>), StaticError> {
    Newton::new(beam, loads).march(q0, from, to, steps)
}

/// A dead load at one node: a global force and a planar couple.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeLoad {
    pub node: usize,
    pub force_n: [f64; 2],
    pub moment_nm: f64,
}

impl Newton<'_> {
    /// Load-stepped Newton from `q0` at load level `from` to level `to` in `steps` equal
    /// increments, each bisected (up to 10 times) when its Newton iteration fails. Returns the
    /// configuration and the iterations of each increment taken.
    fn march(&mut self, q0: &[f64], from: f64, to: f64, steps: usize) -> Result<(Vec<f64>, Vec<usize>), StaticError> {
        let mut q = q0.to_vec();
        let mut iterations = Vec::with_capacity(steps);
        let base = 1.0 / steps as f64;
        // (from 0 to 1 the levels are exactly the increments k/steps)
        let span = to - from;
        let mut lambda = 0.0;
        let mut dl = base;
        let mut step = 0;
        while lambda < 1.0 {
            let target = if lambda + dl > 1.0 - 1e-12 { 1.0 } else { lambda + dl };
            let level = from + span * target;
            match self.solve(&q, level) {
                Ok((qn, it)) => {
                    q = qn;
                    lambda = target;
                    step += 1;
                    iterations.push(it);
                    dl = (2.0 * dl).min(base);
                }
                Err(e) => {
                    dl *= 0.5;
                    if dl < base / 1024.0 {
                        return Err(match e {
                            StaticError::NoConvergence { iterations, residual, .. } => {
                                StaticError::NoConvergence { step: step + 1, steps, iterations, residual }
                            }
                            StaticError::Singular { source, .. } => StaticError::Singular { step: step + 1, source },
                            other => other,
                        });
                    }
                }
            }
        }
        Ok((q, iterations))
    }
}

/// Newton workspace for one load level.
struct Newton<'a> {
    beam: &'a SeBeam,
    loads: Vec<NodeLoad>,
    g: Vec<f64>,
    r: Vec<f64>,
    dx: Vec<f64>,
    k: BandMatrix,
    lu: BandLu,
}

impl<'a> Newton<'a> {
    fn new(beam: &'a SeBeam, loads: Vec<NodeLoad>) -> Self {
        let n = beam.ndof();
        let w = beam.half_bandwidth();
        Newton { beam, loads, g: vec![0.0; n], r: vec![0.0; n], dx: vec![0.0; n], k: BandMatrix::zeros(n, w, w), lu: BandLu::new(n, w, w) }
    }

    /// Residual `f_ext - g_int` at load level s (into `self.r`), with the stiffness matrix
    /// `∂(g_int - f_ext)/∂q` into `self.k` when asked; returns (max |r|, force scale).
    fn residual(&mut self, q: &[f64], s: f64, stiffness: bool) -> (f64, f64) {
        self.beam.internal(q, &mut self.g, stiffness.then_some(&mut self.k));
        let mut scale = 0.0f64;
        for (ri, gi) in self.r.iter_mut().zip(&self.g) {
            *ri = -gi;
            scale = scale.max(gi.abs());
        }
        for load in &self.loads {
            let dofs = self.beam.dofs.node_dofs[load.node];
            let f = Vector2::new(load.force_n[0], load.force_n[1]) * s;
            let fl = rot(q[3 * load.node + 2]).transpose() * f;
            let ext = [fl.x, fl.y, s * load.moment_nm];
            for c in 0..3 {
                if let Some(i) = dofs[c] {
                    self.r[i] += ext[c];
                    scale = scale.max(ext[c].abs());
                }
            }
            if stiffness {
                // load stiffness: ∂(R(θ)ᵀF)/∂φ = -J R(θ)ᵀF enters the Jacobian of (g - f_ext) as +J R(θ)ᵀF
                if let Some(jp) = dofs[2] {
                    let jf = [-fl.y, fl.x];
                    for c in 0..2 {
                        if let Some(i) = dofs[c] {
                            self.k.add(i, jp, jf[c]);
                        }
                    }
                }
            }
        }
        (self.r.iter().fold(0.0f64, |m, v| m.max(v.abs())), scale)
    }

    fn solve(&mut self, q0: &[f64], s: f64) -> Result<(Vec<f64>, usize), StaticError> {
        let mut q = q0.to_vec();
        let mut trial = q.clone();
        for it in 0..=60 {
            let (res, scale) = self.residual(&q, s, true);
            if !res.is_finite() {
                return Err(StaticError::NoConvergence { step: 0, steps: 0, iterations: it, residual: res });
            }
            if res <= 1e-10 * scale.max(1e-300) {
                return Ok((q, it));
            }
            if it == 60 {
                return Err(StaticError::NoConvergence { step: 0, steps: 0, iterations: it, residual: res });
            }
            self.lu.factor(&self.k).map_err(|source| StaticError::Singular { step: 0, source })?;
            self.dx.copy_from_slice(&self.r);
            self.lu.solve_in_place(&mut self.dx);
            // an increment at round-off level (1e-14 m or rad) means the residual is at its floor
            if self.dx.iter().fold(0.0f64, |m, v| m.max(v.abs())) < 1e-14 {
                return Ok((q, it));
            }
            self.beam.retract(&q, &self.dx, &mut trial);
            std::mem::swap(&mut q, &mut trial);
        }
        unreachable!("the loop returns by its last iteration")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::{BeamParams, Geometry, MassKind, SectionInertia, SectionStiffness, Support};
    use crate::lie::LieGroup;
    use std::f64::consts::PI;

    fn cantilever(ne: usize) -> SeBeam {
        let e = 2.1e11;
        let (a, i) = (1e-4, 1e-4 * 1e-4 / 12.0);
        SeBeam::new(BeamParams {
            geometry: Geometry::straight(1.0, ne),
            start: Support::Clamped,
            end: Support::Free,
            stiffness: SectionStiffness { ea: e * a, gas: 5.0 / 6.0 * e / 2.6 * a, ei: e * i },
            inertia: SectionInertia { rho_a: 0.785, rho_i: 7850.0 * i },
            mass: MassKind::Lumped,
        })
    }

    /// An end moment 2πEI/L rolls the cantilever into a closed circle: the tip returns to the
    /// root (the interpolation is exact for constant strain, so the nodes lie on the exact circle
    /// for any mesh).
    #[test]
    fn pure_bending_closes_the_circle() {
        for ne in [1, 10, 30] {
            let b = cantilever(ne);
            let m = 2.0 * PI * b.stiffness.ei / 1.0;
            let sol = solve_end_load(&b, EndLoad { force_n: [0.0, 0.0], moment_nm: m }, 40).unwrap();
            let frames = sol.frames(&b);
            let t = frames[ne];
            let gap = (t[0] * t[0] + t[1] * t[1]).sqrt();
            assert!(gap < 1e-8, "{ne} elements: tip {} {} (gap {gap:e})", t[0], t[1]);
            assert!((t[2] - 2.0 * PI).abs() < 1e-9, "tip rotation {}", t[2]);
            let r = 1.0 / (2.0 * PI);
            for &[x, y, _] in &frames {
                assert!(((x * x + (y - r) * (y - r)).sqrt() - r).abs() < 1e-9);
            }
        }
    }

    /// One element rolled by exactly 2πEI/L closes into the circle too: in intrinsic unknowns the
    /// nodal chart's singularity at 2π (V(2π) = 0) does not arise. The nodal solver is checked
    /// up to 0.99 of the circle against `exp((L, 0, 2πf))`.
    #[test]
    fn one_element_rolls_onto_the_exact_circle() {
        let b = cantilever(1);
        let sol = solve_end_load(&b, EndLoad { force_n: [0.0, 0.0], moment_nm: 2.0 * PI * b.stiffness.ei }, 40).unwrap();
        let t = sol.frames(&b)[1];
        let gap = t[0].hypot(t[1]);
        assert!(gap < 1e-8, "gap {gap:e}");
        assert!((t[2] - 2.0 * PI).abs() < 1e-9, "tip rotation {} ({:e} off)", t[2], t[2] - 2.0 * PI);
        for f in [0.5, 0.9, 0.99] {
            let m = f * 2.0 * PI * b.stiffness.ei;
            let sol = solve_end_load_nodal(&b, EndLoad { force_n: [0.0, 0.0], moment_nm: m }, 40).unwrap();
            let want = crate::lie::se2::Se2::exp(&crate::lie::se2::Vec3::new(1.0, 0.0, 2.0 * PI * f));
            let t = sol.frames(&b)[1];
            assert!((t[0] - want.x).abs() < 1e-9 && (t[1] - want.y).abs() < 1e-9, "f = {f}: {t:?} vs {want:?}");
        }
    }

    /// Both solvers agree on a large tip-load deflection (the nodal one on the cantilever too).
    #[test]
    fn nodal_and_intrinsic_solvers_agree() {
        let b = cantilever(10);
        let load = EndLoad { force_n: [0.0, -6.0 * b.stiffness.ei], moment_nm: 0.3 * b.stiffness.ei };
        let a = solve_cantilever_intrinsic(&b, load, 10).unwrap();
        let c = solve_end_load_nodal(&b, load, 10).unwrap();
        let diff = a.q.iter().zip(&c.q).fold(0.0f64, |m, (x, y)| m.max((x - y).abs()));
        assert!(diff < 1e-9, "max difference {diff:e}");
    }

    /// Mattiasson (1981) elastica, cantilever under a dead tip load P, k = PL²/EI.
    /// Values recomputed (elliptic integrals at 30 digits, two ODE solvers; 1e-13 agreement):
    /// (k, u/L, w/L, θ_tip). Mattiasson's table has these to 5 digits.
    const ELASTICA: [(f64, f64, f64, f64); 10] = [
        (1.0, 0.056433236, 0.30172077, 0.46135195),
        (2.0, 0.16064172, 0.49345748, 0.78174983),
        (3.0, 0.25442018, 0.60325344, 0.98601695),
        (4.0, 0.32894124, 0.66996418, 1.1212393),
        (5.0, 0.38762836, 0.71379152, 1.2153681),
        (6.0, 0.43458883, 0.74457115, 1.2836973),
        (7.0, 0.47292743, 0.76736910, 1.3349599),
        (8.0, 0.50482773, 0.78498237, 1.3744315),
        (9.0, 0.53182056, 0.79905553, 1.4054653),
        (10.0, 0.55499560, 0.81060902, 1.4302855),
    ];

    #[test]
    fn tip_load_matches_the_elastica_table() {
        let b = cantilever(30);
        for (k, u, w, th) in ELASTICA {
            let p = k * b.stiffness.ei;
            let sol = solve_end_load(&b, EndLoad { force_n: [0.0, -p], moment_nm: 0.0 }, 10).unwrap();
            let t = sol.frames(&b)[30];
            let (du, dw, dth) = (1.0 - t[0], -t[1], -t[2]);
            for (got, want, what) in [(du, u, "u/L"), (dw, w, "w/L"), (dth, th, "θ")] {
                let rel = (got - want).abs() / want;
                assert!(rel < 3e-3, "k = {k}: {what} = {got} vs {want} ({:.3}%)", 100.0 * rel);
            }
        }
    }
}

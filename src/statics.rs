//! Static equilibrium of the SE(2) beam under dead end loads, by load-stepped Newton on the
//! group: `K_t(q) Δx = f_ext(q) - g_int(q)`, `q ← q ∘ exp(Δx)`.
//!
//! A dead global force F at a node has local components `R(θ)ᵀF`, which turn with the node, so
//! the exact Jacobian carries the load stiffness `∂(R(θ)ᵀF)/∂φ = -J R(θ)ᵀF`. The moment of a
//! planar dead couple is configuration independent.

use crate::beam::SeBeam;
use crate::lie::se2::rot;
use crate::linalg::{BandLu, BandMatrix};
use crate::model::Model;
use nalgebra::Vector2;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EndLoad {
    pub force_n: [f64; 2],
    pub moment_nm: f64,
}

#[derive(Clone, Debug)]
pub struct StaticSolution {
    /// configuration, 3 numbers `(x, y, θ)` per node, θ unwrapped
    pub q: Vec<f64>,
    /// Newton iterations of each load step
    pub iterations: Vec<usize>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StaticError {
    #[error("Newton did not converge at load step {step} of {steps} (residual {residual:.3e} after {iterations} iterations)")]
    NoConvergence { step: usize, steps: usize, iterations: usize, residual: f64 },
    #[error("tangent stiffness is singular at load step {step}: {source}")]
    Singular { step: usize, source: crate::linalg::SingularMatrix },
    #[error("the loaded end node is fully clamped: an end load does no work there")]
    LoadOnFixedNode,
}

/// Applies `load` to the last node in `steps` equal increments. An increment whose Newton
/// iteration fails is bisected (up to 10 times) before the solver gives up. Full Newton steps
/// are taken: a line search on the residual or on the potential energy rejects the very first
/// (linear) step of a large rotation, whose spurious axial stretch raises both, and stalls.
pub fn solve_end_load(beam: &SeBeam, load: EndLoad, steps: usize) -> Result<StaticSolution, StaticError> {
    let tip = beam.dofs.node_dofs.len() - 1;
    if beam.dofs.node_dofs[tip].iter().all(Option::is_none) {
        return Err(StaticError::LoadOnFixedNode);
    }
    let mut solver = Newton::new(beam, load);
    let mut q = beam.reference().to_vec();
    let mut iterations = Vec::with_capacity(steps);
    let base = 1.0 / steps as f64;
    let mut lambda = 0.0;
    let mut dl = base;
    let mut step = 0;
    while lambda < 1.0 {
        let target = if lambda + dl > 1.0 - 1e-12 { 1.0 } else { lambda + dl };
        match solver.solve(&q, target) {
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
                        StaticError::NoConvergence { iterations, residual, .. } => StaticError::NoConvergence { step: step + 1, steps, iterations, residual },
                        StaticError::Singular { source, .. } => StaticError::Singular { step: step + 1, source },
                        other => other,
                    });
                }
            }
        }
    }
    Ok(StaticSolution { q, iterations })
}

/// Newton workspace for one load level.
struct Newton<'a> {
    beam: &'a SeBeam,
    load: EndLoad,
    tip: usize,
    g: Vec<f64>,
    r: Vec<f64>,
    dx: Vec<f64>,
    k: BandMatrix,
    lu: BandLu,
}

impl<'a> Newton<'a> {
    fn new(beam: &'a SeBeam, load: EndLoad) -> Self {
        let n = beam.ndof();
        let w = beam.half_bandwidth();
        Newton {
            beam,
            load,
            tip: beam.dofs.node_dofs.len() - 1,
            g: vec![0.0; n],
            r: vec![0.0; n],
            dx: vec![0.0; n],
            k: BandMatrix::zeros(n, w, w),
            lu: BandLu::new(n, w, w),
        }
    }

    /// Residual `f_ext - g_int` at load level s (into `self.r`), with the tangent of
    /// `g_int - f_ext` into `self.k` when asked; returns (max |r|, force scale).
    fn residual(&mut self, q: &[f64], s: f64, tangent: bool) -> (f64, f64) {
        let dofs = self.beam.dofs.node_dofs[self.tip];
        self.beam.internal(q, &mut self.g, tangent.then_some(&mut self.k));
        let f = Vector2::new(self.load.force_n[0], self.load.force_n[1]) * s;
        let fl = rot(q[3 * self.tip + 2]).transpose() * f;
        let ext = [fl.x, fl.y, s * self.load.moment_nm];
        let mut scale = 0.0f64;
        for (ri, gi) in self.r.iter_mut().zip(&self.g) {
            *ri = -gi;
            scale = scale.max(gi.abs());
        }
        for c in 0..3 {
            if let Some(i) = dofs[c] {
                self.r[i] += ext[c];
                scale = scale.max(ext[c].abs());
            }
        }
        if tangent {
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
        for ne in [10, 30] {
            let b = cantilever(ne);
            let m = 2.0 * PI * b.stiffness.ei / 1.0;
            let sol = solve_end_load(&b, EndLoad { force_n: [0.0, 0.0], moment_nm: m }, 40).unwrap();
            let t = &sol.q[3 * ne..3 * ne + 3];
            let gap = (t[0] * t[0] + t[1] * t[1]).sqrt();
            assert!(gap < 1e-8, "{ne} elements: tip {} {} (gap {gap:e})", t[0], t[1]);
            assert!((t[2] - 2.0 * PI).abs() < 1e-9, "tip rotation {}", t[2]);
            let r = 1.0 / (2.0 * PI);
            for k in 0..=ne {
                let (x, y) = (sol.q[3 * k], sol.q[3 * k + 1]);
                assert!(((x * x + (y - r) * (y - r)).sqrt() - r).abs() < 1e-9);
            }
        }
    }

    /// One element rolled by a fraction f of the full circle: its tip lies exactly on the
    /// circle, at `exp((L, 0, 2πf))`. At f = 1 the nodal chart itself is singular (V(2π) = 0:
    /// every axial strain maps to the same closed configuration), so one element is checked up
    /// to f = 0.99 (see the note on issue 2).
    #[test]
    fn one_element_rolls_onto_the_exact_circle() {
        let b = cantilever(1);
        for f in [0.5, 0.9, 0.99] {
            let m = f * 2.0 * PI * b.stiffness.ei;
            let sol = solve_end_load(&b, EndLoad { force_n: [0.0, 0.0], moment_nm: m }, 40).unwrap();
            let want = crate::lie::se2::Se2::exp(&crate::lie::se2::Vec3::new(1.0, 0.0, 2.0 * PI * f));
            let t = &sol.q[3..6];
            assert!((t[0] - want.x).abs() < 1e-9 && (t[1] - want.y).abs() < 1e-9, "f = {f}: {t:?} vs {want:?}");
        }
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
            let t = &sol.q[90..93];
            let (du, dw, dth) = (1.0 - t[0], -t[1], -t[2]);
            for (got, want, what) in [(du, u, "u/L"), (dw, w, "w/L"), (dth, th, "θ")] {
                let rel = (got - want).abs() / want;
                assert!(rel < 3e-3, "k = {k}: {what} = {got} vs {want} ({:.3}%)", 100.0 * rel);
            }
        }
    }
}

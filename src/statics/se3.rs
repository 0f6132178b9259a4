//! Static equilibrium of the SE(3) beam under dead end loads, by load-stepped Newton on the
//! group (`K_t Δh = f_ext - g_int`, `H ← H ∘ exp(Δh)` nodewise), with the lowest eigenvalue of
//! the tangent stiffness at every load step, so that a loss of stability is seen and located.
//!
//! A dead global force F and moment M at a node do the virtual work `F·δx + M·δθ` with
//! `δx = R δu`, `δθ = R δω`: their local components are `Rᵀ F` and `Rᵀ M`, which turn with the
//! node. With `R ← R exp(ω)`, `∂(Rᵀ v)/∂ω = [Rᵀ v]ₓ`, the load stiffness of the Jacobian of
//! `g_int - f_ext` (formulation.md §2.3 for the internal part).
//!
//! Stability: the symmetric part of the free-dof tangent `K_t` (symmetric at an equilibrium
//! under dead forces; a dead moment in 3D is not conservative) against the reference tangent
//! `K_0`, `sym(K_t) φ = λ K_0 φ`. λ is dimensionless, all ones in the unloaded reference, and
//! its lowest value falls to zero where the tangent turns singular (a bifurcation or a limit
//! point); along a path whose pre-buckling deformation is small, `λ_min ≈ 1 - s/s_cr` (the
//! linear buckling problem `(K_0 + s K_σ) φ = 0`). A beam with a mechanism (`K_0` singular)
//! is normalised by the diagonal of `K_0` instead.

use crate::beam::se3_beam::{Motion, Se3Beam};
use crate::lie::se3::so3_log;
use crate::linalg::dense::generalized_symmetric_eigen;
use crate::linalg::{BandLu, BandMatrix};
use nalgebra::{Matrix3, Vector3};

use super::StaticError;

/// A dead load at one node: global force and moment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NodeLoad3 {
    pub node: usize,
    pub force_n: Vector3<f64>,
    pub moment_nm: Vector3<f64>,
}

/// What normalises the tangent's eigenvalues ([module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Normalisation {
    /// `sym(K_t) φ = λ K_0 φ`: 1 in the reference
    ReferenceTangent,
    /// `sym(K_t) φ = λ diag(K_0) φ` (K_0 singular: a mechanism)
    ReferenceDiagonal,
}

/// One converged load step.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct LoadStep {
    /// share of the full load, in (0, 1]
    pub load_factor: f64,
    pub newton_iterations: usize,
    /// lowest eigenvalue of the normalised symmetric tangent ([`Normalisation`])
    pub lowest_eigenvalue: f64,
}

/// Where the lowest eigenvalue first changes sign.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Crossing {
    /// the load factor of the zero, located by the Illinois method on the load factor
    /// (each trial a Newton solve from the last positive step) to 1e-9
    pub load_factor: f64,
    /// the last step (1-based) before it and the first after it
    pub after_step: usize,
    pub before_step: usize,
}

#[derive(Clone, Debug)]
pub struct Solution3 {
    /// configuration, 12 numbers per node (position, rotation matrix by columns)
    pub q: Vec<f64>,
    pub steps: Vec<LoadStep>,
    pub normalisation: Normalisation,
    pub crossing: Option<Crossing>,
}

/// Equilibrium under dead nodal `loads`, applied in `steps` equal increments (each bisected,
/// up to 10 times, when its Newton iteration fails), with the lowest tangent eigenvalue of
/// every step and the first sign change located.
pub fn solve(beam: &Se3Beam, loads: &[NodeLoad3], steps: usize) -> Result<Solution3, StaticError> {
    if loads.iter().any(|l| beam.dofs.node_dofs[l.node].iter().all(Option::is_none)) {
        return Err(StaticError::LoadOnFixedNode);
    }
    let mut newton = Newton::new(beam, loads.to_vec());
    let (k0, normalisation) = newton.reference_metric();
    let mut q = beam.reference().to_vec();
    let mut out: Vec<LoadStep> = Vec::with_capacity(steps);
    let mut states: Vec<Vec<f64>> = Vec::new();
    let base = 1.0 / steps as f64;
    let (mut s, mut ds) = (0.0f64, base);
    while s < 1.0 {
        let target = if s + ds > 1.0 - 1e-12 { 1.0 } else { s + ds };
        match newton.solve(&q, target) {
            Ok((qn, it)) => {
                let lowest = newton.lowest_eigenvalue(&qn, target, &k0)?;
                q = qn;
                s = target;
                out.push(LoadStep { load_factor: s, newton_iterations: it, lowest_eigenvalue: lowest });
                states.push(q.clone());
                ds = (2.0 * ds).min(base);
            }
            Err(e) => {
                ds *= 0.5;
                if ds < base / 1024.0 {
                    return Err(match e {
                        StaticError::NoConvergence { iterations, residual, .. } => {
                            StaticError::NoConvergence { step: out.len() + 1, steps, iterations, residual }
                        }
                        StaticError::Singular { source, .. } => StaticError::Singular { step: out.len() + 1, source },
                        other => other,
                    });
                }
            }
        }
    }
    let crossing = locate(&mut newton, &k0, &out, &states)?;
    Ok(Solution3 { q, steps: out, normalisation, crossing })
}

/// The first sign change of the lowest eigenvalue between steps (the unloaded reference,
/// λ = 1 or positive, counts as step 0), refined by the Illinois method in the load factor.
fn locate(newton: &mut Newton, k0: &[f64], steps: &[LoadStep], states: &[Vec<f64>]) -> Result<Option<Crossing>, StaticError> {
    let Some(j) = steps.iter().position(|p| p.lowest_eigenvalue <= 0.0) else { return Ok(None) };
    let beam = newton.beam;
    let (mut sa, mut la, qa) = if j == 0 {
        (0.0, newton.lowest_eigenvalue(beam.reference(), 0.0, k0)?, beam.reference().to_vec())
    } else {
        (steps[j - 1].load_factor, steps[j - 1].lowest_eigenvalue, states[j - 1].clone())
    };
    let (mut sb, mut lb) = (steps[j].load_factor, steps[j].lowest_eigenvalue);
    let mut side = 0;
    for _ in 0..60 {
        if sb - sa <= 1e-9 || lb == 0.0 {
            break;
        }
        let s = sb - lb * (sb - sa) / (lb - la);
        let (q, _) = newton.solve(&qa, s)?;
        let l = newton.lowest_eigenvalue(&q, s, k0)?;
        if l > 0.0 {
            (sa, la) = (s, l);
            if side == -1 {
                lb *= 0.5;
            }
            side = -1;
        } else {
            (sb, lb) = (s, l);
            if side == 1 {
                la *= 0.5;
            }
            side = 1;
        }
    }
    let s = if lb == 0.0 { sb } else { sb - lb * (sb - sa) / (lb - la) };
    Ok(Some(Crossing { load_factor: s, after_step: j, before_step: j + 1 }))
}

/// Newton workspace at one load level.
struct Newton<'a> {
    beam: &'a Se3Beam,
    loads: Vec<NodeLoad3>,
    g: Vec<f64>,
    r: Vec<f64>,
    dx: Vec<f64>,
    k: BandMatrix,
    lu: BandLu,
}

impl<'a> Newton<'a> {
    fn new(beam: &'a Se3Beam, loads: Vec<NodeLoad3>) -> Self {
        let n = beam.ndof();
        let w = beam.half_bandwidth();
        Newton { beam, loads, g: vec![0.0; n], r: vec![0.0; n], dx: vec![0.0; n], k: BandMatrix::zeros(n, w, w), lu: BandLu::new(n, w, w) }
    }

    /// Residual `f_ext - g_int` at load level s into `self.r`, and with `stiffness` the
    /// Jacobian `∂(g_int - f_ext)/∂h` into `self.k`; returns (max |r|, force scale).
    fn residual(&mut self, q: &[f64], s: f64, stiffness: bool) -> (f64, f64) {
        self.beam.internal(q, &mut self.g, stiffness.then_some(&mut self.k));
        let mut scale = 0.0f64;
        for (ri, gi) in self.r.iter_mut().zip(&self.g) {
            *ri = -gi;
            scale = scale.max(gi.abs());
        }
        for load in &self.loads {
            let dofs = self.beam.dofs.node_dofs[load.node];
            let rt = self.beam.node_frame(q, load.node).r.transpose();
            let (f, m) = (rt * (s * load.force_n), rt * (s * load.moment_nm));
            for c in 0..6 {
                let v = if c < 3 { f[c] } else { m[c - 3] };
                if let Some(i) = dofs[c] {
                    self.r[i] += v;
                    scale = scale.max(v.abs());
                }
            }
            if stiffness {
                // -∂(Rᵀv)/∂ω = -[Rᵀv]ₓ, rows of the force (0..3) and of the moment (3..6)
                for (rows, v) in [(0, f), (3, m)] {
                    let hat = skew(&v);
                    for a in 0..3 {
                        let Some(i) = dofs[rows + a] else { continue };
                        for b in 0..3 {
                            if let Some(j) = dofs[3 + b] {
                                self.k.add(i, j, -hat[(a, b)]);
                            }
                        }
                    }
                }
            }
        }
        (self.r.iter().fold(0.0f64, |m, v| m.max(v.abs())), scale)
    }

    /// Newton at load level s from `q0`: the configuration and the iterations.
    fn solve(&mut self, q0: &[f64], s: f64) -> Result<(Vec<f64>, usize), StaticError> {
        let mut q = q0.to_vec();
        let mut trial = q.clone();
        for it in 0..=60 {
            let (res, scale) = self.residual(&q, s, true);
            if !res.is_finite() || it == 60 {
                return Err(StaticError::NoConvergence { step: 0, steps: 0, iterations: it, residual: res });
            }
            if res <= 1e-10 * scale.max(1e-300) {
                return Ok((q, it));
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
        Err(StaticError::NoConvergence { step: 0, steps: 0, iterations: 60, residual: f64::NAN })
    }

    /// The metric of the eigenproblem: `K_0` (dense), or its diagonal for a mechanism.
    fn reference_metric(&mut self) -> (Vec<f64>, Normalisation) {
        let n = self.beam.ndof();
        self.beam.internal(self.beam.reference(), &mut self.g, Some(&mut self.k));
        let k0 = self.k.to_dense();
        let mut ident = vec![0.0; n * n];
        for i in 0..n {
            ident[i * n + i] = 1.0;
        }
        if generalized_symmetric_eigen(&ident, &k0, n).is_ok() {
            return (k0, Normalisation::ReferenceTangent);
        }
        let mut d = vec![0.0; n * n];
        for i in 0..n {
            d[i * n + i] = k0[i * n + i];
        }
        (d, Normalisation::ReferenceDiagonal)
    }

    /// Lowest λ of `sym(K_t(q, s)) φ = λ K_0 φ`.
    fn lowest_eigenvalue(&mut self, q: &[f64], s: f64, k0: &[f64]) -> Result<f64, StaticError> {
        let n = self.beam.ndof();
        self.residual(q, s, true);
        let k = self.k.to_dense();
        let mut sym = vec![0.0; n * n];
        for j in 0..n {
            for i in 0..n {
                sym[j * n + i] = 0.5 * (k[j * n + i] + k[i * n + j]);
            }
        }
        let (vals, _) = generalized_symmetric_eigen(&sym, k0, n).map_err(|e| StaticError::Eigen(e.to_string()))?;
        Ok(vals.first().copied().unwrap_or(f64::NAN))
    }
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The pose of node k as `lienm static` reports it: position, the rotation vector of
/// `R R_0ᵀ` (global axes, the turn from the reference frame, below π) and `R` by columns
/// (the node's axes in global coordinates).
pub fn pose(beam: &Se3Beam, q: &[f64], k: usize) -> ([f64; 3], [f64; 3], [f64; 9]) {
    let h = beam.node_frame(q, k);
    // R R0ᵀ = R0 (I + m) R0ᵀ: its rotation vector is R0 log(I + m)
    let w = beam.reference_frame(k).r * so3_log(&Motion::of(q, k).to_se3().r);
    let mut r = [0.0; 9];
    r.copy_from_slice(h.r.as_slice());
    ([h.x.x, h.x.y, h.x.z], [w.x, w.y, w.z], r)
}

#[cfg(test)]
mod tests;

//! The Newton corrector of pseudo-arclength continuation ([P] (34)-(35), formulation.md §5.3)
//! and the finishing of a converged orbit into a [`BranchPoint`]: its full evaluation, branch
//! tangent ([P] (32)), monodromy, Floquet multipliers ([P] §3.3) and probe amplitudes.

use super::branch::{BranchPoint, Checkpoint};
use super::continuation::{Continuation, EngineError, Sink};
use super::harmonics::ModalRecorder;
use super::krylov::Deflation;
use super::shooting::{Evaluation, TapeSpan, norm};
use crate::floquet;
use crate::integrate::{Both, Columns, IntegrateError, Observer, ProbeRecorder, Silent, State};
use crate::linalg::dense::{LeastSquares, lstsq_min_norm};

/// A corrector iterate whose predecessor's residual is below this is expected to converge,
/// so it is integrated re-based and with all columns and recorders: when it converges it is
/// the orbit's full evaluation, saving one integration per point. A wrong guess costs the n
/// velocity columns (0.8 of an iteration with the n + 1 corrector columns), a missed one a
/// whole full evaluation (1.8), so the threshold leans to guessing. Measured on the
/// clamped-clamped NNM1 backbone (step 0.3): the second iterate's residual is 2e-6 to 4e-4
/// and the third's 1e-10 to 2e-8 (r₃ ≈ 0.05-0.6 r₂²). At 1e-5 most points take three
/// corrector integrations and a fourth, full one; at 3e-4 the third is the full one, and the
/// whole branch (264 points, full-period shooting) takes 46 s instead of 52 s.
const FULL_BELOW: f64 = 3e-4;

/// Directions one GMRES solve may use before the corrector takes its (inexact) result.
const MAX_DIRECTIONS: usize = 100;

/// A GMRES solve of the corrector that ends at [`MAX_DIRECTIONS`] more than this many times above
/// its tolerance replaces the attempt's preconditioner ([`super::continuation::KrylovState::replaced`]).
/// Measured at 120 elements on the cc NNM1 branch: 2.7 times on one ordinary step (the next
/// iterate converged), 800 and 2000 times at the first guesses of the two tongue jumps.
const REPLACE_ABOVE: f64 = 10.0;

/// A matrix-free attempt whose GMRES solves took more directions than this on average renews
/// the preconditioner: the converged orbit's own Jacobian (its n + 1 corrector columns)
/// preconditions its tangent and the next steps. A renewal costs as much as about 150
/// single-column directions at 120 and 240 elements; measured on the cc NNM1 job (256 steps,
/// 25 points at 240 elements, 40 at 120), 20 against 10 took 896 against 1090 ms per point at
/// 240 elements and 491 against 525 at 120 (40: 980 at 240). With the GMRES deflation
/// ([`Deflation`]), over 40 points at 240 elements: 14, 20 and 28 renewed 19, 10 and 6 times
/// for 4180, 3090 and 2800 directions' worth (a renewal as 155) and 22.8, 18.5 and 19.2 plain
/// periods a point (docs/method.md, "Renewing the preconditioner").
const RENEW_ABOVE: usize = 20;

/// GMRES tolerance of a matrix-free branch tangent (relative residual of the bordered system).
const TANGENT_TOLERANCE: f64 = 1e-10;

/// Matrix-free multipliers ([`Continuation::arnoldi_multipliers`]): the start block spans the
/// planes of this many lowest linear modes (2 perturbations each, 3 sweeps of 8 lanes), and
/// the Krylov space this many blocks (192 vectors). A multiplier off the circle in a Krein
/// collision is nearly defective: on the 40-element cc NNM1 branch its Ritz value matched the
/// direct one to 1e-6 with a residual of 5e-6 to 2e-4 (docs/method.md, "Where Arnoldi may
/// miss a multiplier").
const ARNOLDI_MODES: usize = 12;
const ARNOLDI_BLOCKS: usize = 8;

/// Blocks of Arnoldi on the half-period map `S Φ_{T/2}` of an orbit that is its own half turn
/// ([`super::Shooter::half_map_apply`]): each costs half a block on Φ.
const ARNOLDI_HALF_BLOCKS: usize = 8;

/// A Ritz value whose residual `|Φ x - μ x|_E` is below this is reported as a multiplier.
const RITZ_RESIDUAL: f64 = 1e-6;

/// A Ritz vector `x` along which Φ gains more energy than this over a period (`|Φ x|_E - 1`,
/// `|Φ x|_E² = |μ|² + residual²`) says the Krylov space holds growth its Ritz values have not
/// resolved: the point's multipliers are then evaluated in full. Measured on the cc NNM1 branch:
/// at most 1.0e-3 along stable orbits (20 elements with 4 blocks, 40 with 8), 3.7e-3 at the
/// 20-element orbit whose multiplier |μ| = 1.0095 (NNM15 with NNM35, modes the step does not
/// resolve) 4 blocks read as a Ritz value of modulus 0.9989 with residual 0.1. The test looks
/// along every Ritz vector, resolved or not (docs/method.md, "Where Arnoldi may miss a
/// multiplier").
const GAIN_ABOVE: f64 = 2e-3;

/// Where a corrector run starts from: the chart's base, the previous branch tangent (which
/// orients the new one) and the period scale of the unknowns.
pub(super) struct Chart<'a> {
    pub q_base: &'a [f64],
    /// the start velocity at the base (empty from rest)
    pub v_base: &'a [f64],
    pub previous_tangent: &'a [f64],
    pub t_ref: f64,
    /// orient the new tangent towards growing deformation instead of by the previous one
    /// (the first point, whose "previous tangent" is the start mode's border)
    pub orient_by_energy: bool,
}

/// A converged corrector run. `q_base` is already re-based on the orbit (`q_base ∘ exp(q̄)`);
/// `finished` is its full evaluation when the converging iterate was integrated as one.
pub(super) struct Converged {
    q_base: Vec<f64>,
    v_base: Vec<f64>,
    period: f64,
    iterations: usize,
    residual: f64,
    finished: Option<Finished>,
    /// what the matrix-free solves of the run learnt of the operator, for the orbit's tangent
    deflation: Deflation,
}

pub(super) enum Corrected {
    Converged(Box<Converged>),
    Failed,
    Cancelled,
}

/// The base of the chart the corrector works in: `q(0) = q ∘ exp(q̄)`, `v(0) = v + v̄` (`v`
/// empty from rest).
struct Base {
    q: Vec<f64>,
    v: Vec<f64>,
}

/// A converged orbit's full evaluation: all sensitivity columns at q̄ = 0 on its own base,
/// with the probe maxima and modal coordinates recorded along it.
struct Finished {
    ev: Evaluation,
    probes: Vec<(f64, f64)>,
    modal: Vec<Vec<f64>>,
}

/// Wraps an observer with the sink's cancellation.
struct Cancellable<'a> {
    sink: &'a dyn Sink,
    inner: &'a mut dyn Observer,
}

impl Observer for Cancellable<'_> {
    fn observe(&mut self, step: usize, t: f64, s: &State) {
        self.inner.observe(step, t, s);
    }
    fn cancelled(&self) -> bool {
        self.sink.cancelled()
    }
}

/// What one corrector iterate's integration gave.
enum Evaluated {
    /// the iterate at `q̄ ≠ 0` with the corrector's columns
    Corrector(Evaluation),
    /// the iterate at `q̄ ≠ 0`, its steps taped for the matrix-free solve
    Taped(Evaluation),
    /// the re-based iterate with all columns and recorders ([`FULL_BELOW`])
    Full(Finished),
}

impl Evaluated {
    fn evaluation(&self) -> &Evaluation {
        match self {
            Evaluated::Corrector(ev) | Evaluated::Taped(ev) => ev,
            Evaluated::Full(f) => &f.ev,
        }
    }
}

impl Continuation<'_> {
    /// The scale of unknown `j` in the bordered system: `ℓ` for `q̄`, `2π ℓ / T_ref` for `v̄`
    /// (so that a harmonic motion's displacement and velocity weigh alike in a step), `T_ref`
    /// for the period (the last); a rotation's divided by its dof weight (radians as lengths,
    /// [`super::shooting::Shooter::dof_weight`]).
    pub(super) fn unknown_scale(&self, j: usize, t_ref: f64) -> f64 {
        let (n, k) = (self.model.ndof(), self.shooter.unknowns());
        let l = self.problem.length_scale_m;
        let w = &self.shooter.dof_weight;
        if j < n {
            l / w[j]
        } else if j < k {
            std::f64::consts::TAU * l / t_ref / w[j - n]
        } else {
            t_ref
        }
    }

    /// `x` padded with zeros to the unknowns of the start state (a displacement `q̄` as
    /// `[q̄; 0]` for a moving start).
    pub(super) fn padded(&self, x: &[f64]) -> Vec<f64> {
        let mut out = x.to_vec();
        out.resize(self.shooter.unknowns(), 0.0);
        out
    }

    /// The phase rows ([`super::shooting::Shooter::phase_rows`]) at a base, as unit rows over
    /// the scaled unknowns (the period's entry 0).
    fn scaled_phase_rows(&mut self, q_base: &[f64], v_base: &[f64], t_ref: f64) -> Result<Vec<Vec<f64>>, IntegrateError> {
        let rows = self.shooter.phase_rows(q_base, v_base)?;
        Ok(rows
            .into_iter()
            .filter_map(|r| {
                let mut row: Vec<f64> = r.iter().enumerate().map(|(j, p)| p * self.unknown_scale(j, t_ref)).collect();
                let s = norm(&row);
                (s > 0.0 && s.is_finite()).then(|| {
                    row.iter_mut().for_each(|v| *v /= s);
                    row.push(0.0);
                    row
                })
            })
            .collect())
    }

    /// Scaled least-squares solve of the bordered system `[W J D; P; border] Δy = [W rhs;
    /// rhs_phase; b]` (W: rows of ψ_v times T_ref, all over ℓ; D = diag of
    /// [`Self::unknown_scale`]; P the scaled phase rows). Returns Δy. The residual has 2n rows
    /// `[ψ_q; ψ_v]`, or n rows `ψ_v` for half-period shooting.
    #[allow(clippy::too_many_arguments)]
    fn bordered(&self, jac: &[f64], phase: &[Vec<f64>], rhs_phase: &[f64], border: &[f64], rhs: &[f64], rhs_border: f64, t_ref: f64) -> Vec<f64> {
        let (a, rows, cols) = self.bordered_matrix(jac, phase, border, t_ref);
        let b = self.bordered_rhs(phase.len(), rhs_phase, rhs, rhs_border, t_ref);
        lstsq_min_norm(&a, rows, cols, &b, 1e-13).unwrap_or_else(|_| vec![f64::NAN; cols])
    }

    /// The weight of residual row `i` in the bordered system: `1/ℓ` for ψ_q, `T_ref/ℓ` for ψ_v,
    /// times the dof weight (radians as lengths, [`super::shooting::Shooter::dof_weight`]).
    fn row_weight(&self, i: usize, t_ref: f64) -> f64 {
        let (n, m) = (self.model.ndof(), self.shooter.rows());
        let l = self.problem.length_scale_m;
        let w = &self.shooter.dof_weight;
        // the first m - n rows are ψ_q (none for half periods), the rest ψ_v
        if i < m - n { w[i] / l } else { w[i - (m - n)] * t_ref / l }
    }

    /// The right-hand side `[W rhs; rhs_phase; b]` of [`Self::bordered`].
    fn bordered_rhs(&self, phases: usize, rhs_phase: &[f64], rhs: &[f64], rhs_border: f64, t_ref: f64) -> Vec<f64> {
        let m = self.shooter.rows();
        let rows = m + phases + 1;
        let mut b = vec![0.0; rows];
        for i in 0..m {
            b[i] = rhs[i] * self.row_weight(i, t_ref);
        }
        b[m..m + phases].copy_from_slice(rhs_phase);
        b[rows - 1] = rhs_border;
        b
    }

    /// The matrix-free solver's preconditioner from a Jacobian `jac` (its corrector columns):
    /// the bordered matrix of [`Self::bordered_matrix`] from rest (no phase rows), factored.
    pub(super) fn factored_bordered(&self, jac: &[f64], border: &[f64], t_ref: f64) -> LeastSquares {
        let (a, rows, cols) = self.bordered_matrix(jac, &[], border, t_ref);
        LeastSquares::new(&a, rows, cols)
    }

    /// The matrix `[W J D; P; border]` of [`Self::bordered`], column-major, with its shape.
    fn bordered_matrix(&self, jac: &[f64], phase: &[Vec<f64>], border: &[f64], t_ref: f64) -> (Vec<f64>, usize, usize) {
        let m = self.shooter.rows();
        let cols = self.shooter.unknowns() + 1;
        let rows = m + phase.len() + 1;
        let weight = |i: usize| self.row_weight(i, t_ref);
        let mut a = vec![0.0; rows * cols];
        for j in 0..cols {
            let dj = self.unknown_scale(j, t_ref);
            for i in 0..m {
                a[j * rows + i] = weight(i) * jac[j * m + i] * dj;
            }
            for (r, row) in phase.iter().enumerate() {
                a[j * rows + m + r] = row[j];
            }
            a[j * rows + rows - 1] = border[j];
        }
        (a, rows, cols)
    }

    /// The bordered system of [`Self::bordered`] (from rest: no phase rows) for the taped
    /// evaluation `ev` at `q̄ = qbar`, solved matrix-free: GMRES on `P⁺ A Δy = P⁺ b`, `P` the
    /// factored bordered matrix of the previous point ([`super::continuation::Preconditioner`]),
    /// to a relative residual `tol`. Returns Δy, the solve's directions and its final residual
    /// over `tol` (above 1: stopped at [`MAX_DIRECTIONS`]).
    #[allow(clippy::too_many_arguments)]
    fn bordered_krylov(
        &self,
        ev: &Evaluation,
        qbar: &[f64],
        pre: &LeastSquares,
        deflation: &mut Deflation,
        border: &[f64],
        rhs: &[f64],
        rhs_border: f64,
        t_ref: f64,
        tol: f64,
    ) -> (Vec<f64>, usize, f64) {
        let (n, k, m) = (self.model.ndof(), self.shooter.unknowns(), self.shooter.rows());
        let scale: Vec<f64> = (0..=k).map(|j| self.unknown_scale(j, t_ref)).collect();
        let weight: Vec<f64> = (0..m).map(|i| self.row_weight(i, t_ref)).collect();
        let mut op = self.shooter.operator(ev, qbar);
        let shooter = &self.shooter;
        let apply = |u: &[f64]| {
            let dq: Vec<f64> = (0..n).map(|j| scale[j] * u[j]).collect();
            let col = shooter.jvp(&mut op, &dq, scale[k] * u[k]);
            let mut au: Vec<f64> = col.iter().zip(&weight).map(|(c, w)| c * w).collect();
            au.push(border.iter().zip(u).map(|(b, x)| b * x).sum());
            let mut z = pre.solve(&au);
            deflation.apply(&mut z);
            z
        };
        let mut c = pre.solve(&self.bordered_rhs(0, &[], rhs, rhs_border, t_ref));
        deflation.apply(&mut c);
        let solved = super::krylov::gmres(apply, &c, tol, self.krylov.max_directions.unwrap_or(MAX_DIRECTIONS));
        tracing::debug!(directions = solved.directions, residual = solved.residual, tol, deflated = deflation.rank(), "corrector: GMRES");
        deflation.learn(&solved);
        if solved.residual > tol {
            tracing::debug!(directions = solved.directions, residual = solved.residual, tol, "corrector: GMRES stopped short of its tolerance");
        }
        (solved.x, solved.directions, solved.residual / tol)
    }

    /// Integrates one corrector iterate: re-based and in full when `full` (taped over the whole
    /// period when `taped`), else with the corrector's columns only (taped when `taped`).
    fn evaluate_iterate(&mut self, base: &mut Base, x: &mut [f64], period: f64, full: bool, taped: bool, sink: &dyn Sink) -> Result<Evaluated, IntegrateError> {
        if full {
            self.rebase(base, x);
            return self.evaluate_finished(base, period, taped, sink).map(Evaluated::Full);
        }
        let mut quiet = Silent;
        let mut obs = Cancellable { sink, inner: &mut quiet };
        if taped {
            return self.shooter.evaluate_taped(&base.q, x, period, TapeSpan::Shooting, &mut obs).map(Evaluated::Taped);
        }
        self.shooter.evaluate(&base.q, &base.v, x, period, Some(Columns::CORRECTOR), &mut obs).map(Evaluated::Corrector)
    }

    /// Newton corrector on (X, T) from `(x, period)` in `chart` (`X` = q̄, or `[q̄; v̄]` for a
    /// moving start), corrections orthogonal to `border` (scaled unknowns), [P] (34), and for
    /// a moving start the whole increment on the phase rows of the chart's base. An iterate
    /// expected to converge ([`FULL_BELOW`]) is first re-based (`q_base ← q_base ∘ exp(q̄)`,
    /// `v_base ← v_base + v̄`, `X ← 0`) and integrated in full. With a preconditioner (the
    /// matrix-free solver, [`super::LinearSolver::Krylov`]) every iterate is taped (a full one
    /// over the whole period, for the point's matrix-free finishing) and its correction solved
    /// by GMRES, except after a solve that stalled ([`REPLACE_ABOVE`]): that iterate is stepped
    /// directly and its Jacobian preconditions the rest of the run.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn correct(
        &mut self,
        chart: &Chart<'_>,
        mut x: Vec<f64>,
        mut period: f64,
        border: &[f64],
        seq: u64,
        pre: Option<&LeastSquares>,
        sink: &mut dyn Sink,
    ) -> Corrected {
        let k = self.shooter.unknowns();
        let mut base = Base { q: chart.q_base.to_vec(), v: chart.v_base.to_vec() };
        let phase = match self.scaled_phase_rows(chart.q_base, chart.v_base, chart.t_ref) {
            Ok(rows) => rows,
            Err(e) => {
                tracing::debug!(seq, error = %e, "corrector: no phase condition at the base");
                return Corrected::Failed;
            }
        };
        // the increment from the chart's base so far, scaled: the phase rows hold it on the
        // section (the predictor starts on it) across re-basing
        let mut total: Vec<f64> = (0..k).map(|j| x[j] / self.unknown_scale(j, chart.t_ref)).collect();
        let mut previous = f64::INFINITY;
        // Matrix-free: a GMRES solve that stalls far above its tolerance ([`REPLACE_ABOVE`])
        // says the preconditioner's orbit is too far from this one (a tongue jump's 2 % of
        // amplitude: 65-100 directions a solve, then stalled Newton steps). The next iterate is
        // then evaluated with its corrector columns, stepped directly, and its own Jacobian
        // preconditions the rest of the attempt.
        let mut own: Option<LeastSquares> = None;
        let mut replace = false;
        // the run's GMRES solves are on nearby operators: each deflates what the one before
        // learnt ([`Deflation`]), and the orbit's tangent what all of them did
        let mut deflation = Deflation::default();
        for it in 0..=self.params.max_iterations {
            let full = previous < FULL_BELOW && !replace;
            let pre_now = own.as_ref().or(pre);
            let evaluated = match self.evaluate_iterate(&mut base, &mut x, period, full, pre_now.is_some() && !replace, &*sink) {
                Ok(e) => e,
                Err(IntegrateError::Cancelled) => return Corrected::Cancelled,
                Err(e) => {
                    tracing::debug!(seq, iteration = it, error = %e, "corrector: integration failed");
                    return Corrected::Failed;
                }
            };
            let ev = evaluated.evaluation();
            let res = self.shooter.relative_residual(ev, period);
            sink.progress(seq, it, res);
            tracing::trace!(seq, iteration = it, residual = res, period, "corrector");
            self.best_residual = self.best_residual.min(res);
            if !res.is_finite() {
                return Corrected::Failed;
            }
            if res < self.params.tolerance {
                if !full {
                    self.rebase(&mut base, &mut x);
                }
                let finished = match evaluated {
                    Evaluated::Full(f) => Some(f),
                    Evaluated::Corrector(_) | Evaluated::Taped(_) => None,
                };
                let Base { q: q_base, v: v_base } = base;
                return Corrected::Converged(Box::new(Converged { q_base, v_base, period, iterations: it, residual: res, finished, deflation }));
            }
            if it == self.params.max_iterations {
                return Corrected::Failed;
            }
            let minus_psi: Vec<f64> = ev.psi.iter().map(|v| -v).collect();
            let off: Vec<f64> = phase.iter().map(|r| -r[..k].iter().zip(&total).map(|(a, b)| a * b).sum::<f64>()).collect();
            let dy = match pre_now {
                Some(pre) if ev.jacobian.is_none() => {
                    // an inexact Newton step (Eisenstat and Walker) with a forcing term of 1e-4
                    // of the residual, at most 1e-6: the tolerance is on the preconditioned
                    // residual, and with an earlier point's Jacobian as preconditioner
                    // ([`RENEW_ABOVE`]) 1e-2 of the residual, at most 1e-4, left the true one
                    // large enough for an extra corrector iteration at most points of the cc
                    // NNM1 branch (10 elements); with this one the direct solver's counts
                    let tol = (1e-4 * res).clamp(1e-12, 1e-6);
                    let (dy, directions, above) = self.bordered_krylov(ev, &x[..k], pre, &mut deflation, border, &minus_psi, 0.0, chart.t_ref, tol);
                    self.krylov.directions += directions;
                    self.krylov.solves += 1;
                    self.krylov.attempt_directions += directions;
                    self.krylov.attempt_solves += 1;
                    replace = above > REPLACE_ABOVE;
                    dy
                }
                _ => {
                    let jac = ev.jacobian.as_ref().expect("corrector columns");
                    if replace {
                        own = Some(self.factored_bordered(jac, border, chart.t_ref));
                        deflation = Deflation::default();
                        (replace, self.krylov.attempt_replaced) = (false, true);
                        self.krylov.replaced += 1;
                        tracing::debug!(seq, iteration = it, "corrector: the iterate's own Jacobian replaces the preconditioner");
                    }
                    self.bordered(jac, &phase, &off, border, &minus_psi, 0.0, chart.t_ref)
                }
            };
            if dy.iter().any(|v| !v.is_finite()) {
                return Corrected::Failed;
            }
            for j in 0..k {
                x[j] += self.unknown_scale(j, chart.t_ref) * dy[j];
                total[j] += dy[j];
            }
            period += chart.t_ref * dy[k];
            if !(period > 0.0) {
                return Corrected::Failed;
            }
            previous = res;
        }
        Corrected::Failed
    }

    /// `q_base ← q_base ∘ exp(q̄)` ([P] (42)), `v_base ← v_base + v̄` for a moving start; `X ← 0`.
    fn rebase(&self, base: &mut Base, x: &mut [f64]) {
        let n = self.model.ndof();
        let mut rebased = vec![0.0; base.q.len()];
        self.model.retract(&base.q, &x[..n], &mut rebased);
        base.q = rebased;
        for (v, dv) in base.v.iter_mut().zip(&x[n..]) {
            *v += dv;
        }
        x.fill(0.0);
    }

    /// One period from the base (at rest, or with its start velocity) with all sensitivity
    /// columns at X = 0, or taped for its monodromy (`taped`, from rest: its Jacobian is then
    /// `None`; [`TapeSpan::Monodromy`]), recording the probe maxima and the modal coordinates.
    /// The modes must be loaded.
    fn evaluate_finished(&mut self, base: &Base, period: f64, taped: bool, sink: &dyn Sink) -> Result<Finished, IntegrateError> {
        let zero = vec![0.0; self.shooter.unknowns()];
        let mut probes = ProbeRecorder::new(self.model, self.problem.probes.clone());
        let mut modal = ModalRecorder::with_projection(self.model, &self.modal_projection, self.modes.len());
        // the whole period recorded for Arnoldi on Φ (a test's choice), else the span it needs
        let span = if self.krylov.whole_period_arnoldi { TapeSpan::Period } else { TapeSpan::Monodromy };
        let ev = {
            let mut both = Both(&mut probes, &mut modal);
            let mut obs = Cancellable { sink, inner: &mut both };
            if taped {
                self.shooter.evaluate_taped(&base.q, &zero, period, span, &mut obs)?
            } else {
                self.shooter.evaluate(&base.q, &base.v, &zero, period, Some(Columns::ALL), &mut obs)?
            }
        };
        let mut samples = modal.samples();
        if self.shooter.options.whirl {
            // a quarter period's samples: the harmonic analysis of tongues needs the period
            samples.clear();
        }
        if self.shooter.options.half_period && !(taped && span == TapeSpan::Period) {
            // the second half retraces the first backwards: q(T - t) = q(t)
            let half = samples.len() - 1;
            for k in 1..=half {
                samples.push(samples[half - k].clone());
            }
        }
        // (the probe maxima over the first half are those over the period, for the same reason)
        Ok(Finished { ev, probes: probes.max, modal: samples })
    }

    /// Unit branch tangent at a re-based point from its full Jacobian (and its phase rows for
    /// a moving start), oriented by the previous tangent ([P] (32)).
    pub(super) fn branch_tangent(&self, jac: &[f64], phase: &[Vec<f64>], previous: &[f64], t_ref: f64) -> Vec<f64> {
        let mut p = self.bordered(jac, phase, &vec![0.0; phase.len()], previous, &vec![0.0; self.shooter.rows()], 1.0, t_ref);
        let s = norm(&p);
        for v in p.iter_mut() {
            *v /= s;
        }
        p
    }

    /// `tangent`, turned to point towards growing deformation from the reference at `q_base`.
    /// [0..0 1] as the first bordering row fixes dT > 0, which on a hardening branch points to
    /// lower energy (formulation.md §10, 6).
    fn orient_by_energy(&self, q_base: &[f64], tangent: &mut [f64]) {
        let n = self.model.ndof();
        let mut abs = vec![0.0; n];
        self.model.difference(self.model.reference(), q_base, &mut abs);
        let dot: f64 = abs.iter().zip(&tangent[..n]).map(|(a, b)| a * b).sum();
        if dot < 0.0 {
            for v in tangent.iter_mut() {
                *v = -*v;
            }
        }
    }

    /// Builds the point `seq` of a converged orbit after re-basing on it. Directly, its full
    /// evaluation (all sensitivity columns at q̄ = 0, made by the corrector or here) gives the
    /// Jacobian for the branch tangent, the monodromy and the probe amplitudes. Matrix-free
    /// (the Krylov solver), the orbit is taped over the whole period instead: the tangent
    /// comes from GMRES on the same bordered system, the multipliers from block Arnoldi
    /// ([`Self::arnoldi_multipliers`]), and the checkpoint names the orbit whose Jacobian
    /// preconditions the next steps: an earlier one, or this one when the attempt's GMRES
    /// solves went past [`RENEW_ABOVE`] directions (then its n + 1 corrector columns are
    /// evaluated first). Its special points are left for [`Self::classify`]; `Ok(None)` when
    /// cancelled.
    pub(super) fn finish_point(
        &mut self,
        seq: u64,
        c: Converged,
        chart: &Chart<'_>,
        step: f64,
        sink: &mut dyn Sink,
    ) -> Result<Option<BranchPoint>, EngineError> {
        self.modes()?;
        let Converged { q_base, v_base, period, iterations, residual, finished, mut deflation } = c;
        let base = Base { q: q_base, v: v_base };
        let mut factored = self.krylov.factored.take();
        if factored.is_some() && (self.krylov.attempt_replaced || self.krylov.attempt_directions > RENEW_ABOVE * self.krylov.attempt_solves) {
            // renewed: this orbit's own Jacobian (the n + 1 corrector columns) preconditions its
            // tangent and the steps after it; the point is still finished matrix-free
            let zero = vec![0.0; self.shooter.unknowns()];
            let mut quiet = Silent;
            let mut obs = Cancellable { sink: &*sink, inner: &mut quiet };
            let jac = match self.shooter.evaluate(&base.q, &base.v, &zero, period, Some(Columns::CORRECTOR), &mut obs) {
                Ok(ev) => ev.jacobian.expect("the corrector columns"),
                Err(IntegrateError::Cancelled) => {
                    self.krylov.factored = factored;
                    return Ok(None);
                }
                Err(e) => return Err(EngineError::Start(format!("the Jacobian of a converged orbit failed: {e}"))),
            };
            let pre = self.factored_bordered(&jac, chart.previous_tangent, chart.t_ref);
            factored = Some((base.q.clone(), period, chart.previous_tangent.to_vec(), chart.t_ref, pre));
            self.krylov.last = Some((base.q.clone(), period, jac));
            self.krylov.renewed += 1;
            // learnt against the preconditioner just replaced
            deflation = Deflation::default();
        }
        let matrix_free = factored.is_some();
        let evaluated = match finished {
            Some(f) if matrix_free == f.ev.jacobian.is_none() => Ok(f),
            _ => self.evaluate_finished(&base, period, matrix_free, &*sink),
        };
        let Some(Finished { mut ev, mut probes, mut modal }) = finished_or_cancelled(evaluated)? else {
            self.krylov.factored = factored;
            return Ok(None);
        };
        // matrix-free: the multipliers by Arnoldi, or, where a stable reading would rest on what
        // Arnoldi has not resolved, the point finished in full as a renewed one is
        let mut arnoldi = None;
        if let (None, Some(f)) = (ev.jacobian.as_ref(), &factored) {
            match self.arnoldi_multipliers(period)? {
                Ok(read) => arnoldi = Some((self.tangent_krylov(&ev, &f.4, &mut deflation, chart.previous_tangent, chart.t_ref), read)),
                Err(why) => {
                    tracing::debug!(seq, %why, "finish: Arnoldi left the stability unresolved; the multipliers from the full monodromy");
                    let Some(f) = finished_or_cancelled(self.evaluate_finished(&base, period, false, &*sink))? else {
                        self.krylov.factored = factored;
                        return Ok(None);
                    };
                    (ev, probes, modal) = (f.ev, f.probes, f.modal);
                    self.krylov.fallbacks += 1;
                }
            }
        }
        let Base { q: q_base, v: v_base } = base;
        let phase =
            self.scaled_phase_rows(&q_base, &v_base, chart.t_ref).map_err(|e| EngineError::Start(format!("phase condition at a converged orbit: {e}")))?;
        let (mut tangent, mu, stable, full_period_residual, preconditioner) = match (ev.jacobian.as_ref(), arnoldi) {
            (Some(jac), _) => {
                if self.shooter.krylov() {
                    // the next steps' preconditioner ([`Continuation::preconditioner`])
                    self.krylov.last = Some((q_base.clone(), period, jac.clone()));
                }
                let tangent = self.branch_tangent(jac, &phase, chart.previous_tangent, chart.t_ref);
                let (phi, full_period_residual) = self.shooter.monodromy_and_residual(&ev, period).map_or((None, None), |(phi, r)| (Some(phi), r));
                // the orbit's own pair at +1 and each symmetry's are left out (floquet::label:
                // round-off splits their Jordan blocks beyond the stability tolerance on fine
                // meshes; docs/method.md, "Floquet stability")
                let v_at = if v_base.is_empty() { vec![0.0; self.model.ndof()] } else { v_base.clone() };
                let symmetries = self.model.symmetry_generators(&q_base, &v_at).len();
                let flow =
                    floquet::flow_direction(self.model, &q_base, &v_at).map_err(|e| EngineError::Start(format!("the flow at a converged orbit: {e}")))?;
                let resolved = floquet::ResolvedModes::new(&self.modes, self.model.mass(), period, self.shooter.options.steps_per_period);
                let (mu, stable) = match phi {
                    Some(phi) => floquet::label(self.model, &phi, &resolved, &flow, symmetries, self.params.stability_tolerance)
                        .map_err(|e| EngineError::Modes(e.to_string()))?,
                    None => (Vec::new(), true),
                };
                (tangent, mu, stable, full_period_residual, None)
            }
            (None, Some((tangent, (mu, stable)))) => {
                self.krylov.finished += 1;
                let full_period_residual = self.shooter.options.half_period.then(|| self.shooter.whole_period_residual(&ev, period));
                let source = self.krylov.last.as_ref().map(|(q, t, _)| super::branch::PreconditionerBase { q_base: q.clone(), period_s: *t });
                (tangent, mu, stable, full_period_residual, source)
            }
            (None, None) => unreachable!("a taped finishing has its preconditioner and its Arnoldi reading"),
        };
        self.krylov.factored = factored;
        if chart.orient_by_energy {
            self.orient_by_energy(&q_base, &mut tangent);
        }
        let l = self.problem.length_scale_m;
        let point = BranchPoint {
            seq,
            period_s: period,
            frequency_hz: 1.0 / period,
            energy_j: self.model.strain_energy(&q_base) + if v_base.is_empty() { 0.0 } else { self.model.kinetic_energy(&v_base) },
            probes: probes.iter().map(|(t, a)| [t / l, a / l]).collect(),
            multipliers: mu.iter().map(|(re, im)| [*re, *im]).collect(),
            stable,
            iterations,
            // half-period shooting: the full-period residual it implies (same meaning)
            residual: full_period_residual.unwrap_or(residual),
            step,
            special: Vec::new(),
            checkpoint: Checkpoint {
                seq,
                q_base,
                v_base,
                period_s: period,
                tangent,
                step: 0.0,
                period_scale_s: chart.t_ref,
                tongue_share: 0.0,
                period_trend: 0.0,
                skipped: None,
                translations: Default::default(),
                preconditioner,
            },
        };
        self.last_modal = modal;
        Ok(Some(point))
    }

    /// The unit branch tangent at a re-based orbit taped over its whole period, by GMRES on
    /// the bordered system of [`Self::branch_tangent`] with the attempt's preconditioner.
    fn tangent_krylov(&mut self, ev: &Evaluation, pre: &LeastSquares, deflation: &mut Deflation, previous: &[f64], t_ref: f64) -> Vec<f64> {
        let zero = vec![0.0; self.shooter.unknowns()];
        let rhs = vec![0.0; self.shooter.rows()];
        let (mut p, directions, _) = self.bordered_krylov(ev, &zero, pre, deflation, previous, &rhs, 1.0, t_ref, TANGENT_TOLERANCE);
        self.krylov.tangent_directions += directions;
        let s = norm(&p);
        p.iter_mut().for_each(|v| *v /= s);
        p
    }

    /// The Floquet multipliers of the orbit last taped over its whole period, matrix-free
    /// ([`super::arnoldi`]): block Arnoldi on `z ↦ Φ z` from the planes of the lowest
    /// [`ARNOLDI_MODES`] linear modes, [`ARNOLDI_BLOCKS`] blocks. Returned: the two Ritz
    /// values nearest +1 among those the time step resolves (the orbit's own pair), every other
    /// Ritz value whose residual is within [`RITZ_RESIDUAL`], and every one outside the unit
    /// circle by more than the stability tolerance plus its residual (for a normal Φ a
    /// multiplier lies within the residual of a Ritz value). Stable when none whose Ritz vector
    /// the step resolves ([`floquet::RESOLVED_SHARE`]) lies outside the unit circle by more
    /// than the stability tolerance, as the direct test has it ([`floquet::label`]), except
    /// that of the orbit's pair those within the square root of their residual of +1 are left
    /// out: the pair is a Jordan block, whose Ritz values split by about that much.
    ///
    /// `None` when a stable reading would rest on what Arnoldi has not resolved
    /// ([`Unresolved`]): the caller then evaluates the multipliers in full.
    fn arnoldi_multipliers(&mut self, period: f64) -> Result<Result<Reading, Unresolved>, EngineError> {
        let model = self.model;
        let n = model.ndof();
        let k0 = self.krylov.stiffness.get_or_insert_with(|| {
            let w = model.half_bandwidth();
            let mut k = crate::linalg::BandMatrix::zeros(n, w, w);
            let mut g = vec![0.0; n];
            model.internal(model.reference(), &mut g, Some(&mut k));
            k
        });
        let mass = model.mass();
        let energy = |z: &[f64]| {
            let mut out = vec![0.0; 2 * n];
            k0.mul_vec_add(1.0, &z[..n], &mut out[..n]);
            mass.mul_vec_add(1.0, &z[n..], &mut out[n..]);
            out
        };
        // (φ/ω, 0) and (0, φ) of M-orthonormal modes are E-orthonormal
        let mut start = Vec::new();
        for md in self.modes.iter().take(ARNOLDI_MODES) {
            start.extend(md.shape.iter().map(|x| x / md.omega));
            start.extend(std::iter::repeat_n(0.0, n));
            start.extend(std::iter::repeat_n(0.0, n));
            start.extend_from_slice(&md.shape);
        }
        let resolved = floquet::ResolvedModes::new(&self.modes, mass, period, self.shooter.options.steps_per_period);
        let shooter = &self.shooter;
        // an orbit that is its own half turn at T/2: Arnoldi on the half-period map S Φ_{T/2},
        // whose eigenvalues' squares are the multipliers, at half the cost per block
        let half = shooter.mirrored() && !self.krylov.whole_period_arnoldi;
        let mut perturbations = 0;
        let apply = |z: &[f64], m: usize| {
            perturbations += m;
            if half { shooter.half_map_apply(z, m) } else { shooter.monodromy_apply(z, m) }
        };
        let blocks = self.krylov.arnoldi_blocks.unwrap_or(if half { ARNOLDI_HALF_BLOCKS } else { ARNOLDI_BLOCKS });
        let ritz = super::arnoldi::block_arnoldi(apply, energy, &start, 2 * n, blocks, resolved.columns()).map_err(|e| EngineError::Modes(e.to_string()))?;
        self.krylov.arnoldi_perturbations += perturbations;
        if half {
            self.krylov.half_maps += 1;
        }
        let tol = self.params.stability_tolerance;
        let from_one = |r: &super::arnoldi::Ritz| (r.mu.0 - 1.0).hypot(r.mu.1);
        // only Ritz vectors the time step resolves decide stability (floquet::RESOLVED_SHARE);
        // the others are stored as multipliers but say nothing of the beam
        let counts = |r: &super::arnoldi::Ritz| r.resolved >= floquet::RESOLVED_SHARE;
        let (mut by_distance, mut others): (Vec<_>, Vec<_>) = ritz.into_iter().partition(counts);
        by_distance.sort_by(|a, b| from_one(a).total_cmp(&from_one(b)));
        let near = by_distance.len().min(2);
        // the orbit's own pair is the two nearest +1 of the map Arnoldi ran on (the half map's
        // pair is at +1 too: S Φ_{T/2} keeps the flow's direction), and is left out of the test
        // where it is the Jordan block's split, whose disc is the root of its residuals
        let trivial = by_distance[..near].iter().take_while(|r| from_one(r) <= r.residual.sqrt()).count();
        let mut disc = by_distance[..near].iter().map(|r| r.residual.sqrt()).fold(0.0, f64::max);
        // |A x|_E - 1 along the Ritz vectors, `|A x|_E² = |ν|² + residual²` (the residual is
        // E-orthogonal to x); a gain g of the half map is (1 + g)² - 1 over the period
        let gain = by_distance[near..].iter().chain(&others).map(|r| (r.mu.0.hypot(r.mu.1).powi(2) + r.residual.powi(2)).sqrt() - 1.0).fold(0.0, f64::max);
        let gain = if half { (1.0 + gain).powi(2) - 1.0 } else { gain };
        if half {
            // the multipliers: a pair split by δ about +1 splits by 2δ once squared
            by_distance = by_distance.iter().map(|r| r.squared()).collect();
            by_distance[near..].sort_by(|a, b| from_one(a).total_cmp(&from_one(b)));
            others = others.iter().map(|r| r.squared()).collect();
            disc *= 2.0;
        }
        let (pair, rest) = by_distance.split_at(near);
        let modulus = |r: &super::arnoldi::Ritz| r.mu.0.hypot(r.mu.1);
        let outside = |r: &super::arnoldi::Ritz| modulus(r) > 1.0 + tol;
        let confirmed = |r: &super::arnoldi::Ritz| r.residual <= RITZ_RESIDUAL || modulus(r) - r.residual > 1.0 + tol;
        let mut found: Vec<super::arnoldi::Ritz> =
            rest.iter().chain(&others).copied().filter(|r| r.residual <= RITZ_RESIDUAL || (outside(r) && confirmed(r))).collect();
        found.sort_by(|a, b| modulus(b).total_cmp(&modulus(a)));
        let mu: Vec<(f64, f64)> = pair.iter().chain(&found).map(|r| r.mu).collect();
        let counted: Vec<(f64, f64)> = pair.iter().chain(found.iter().filter(|r| counts(r))).map(|r| r.mu).collect();
        let stable = floquet::stable(&counted, trivial, tol);
        // what a stable reading would leave unresolved: a Ritz value outside the circle within
        // its residual of it, a third value inside the disc in which the orbit's pair splits
        // (a K:1 tongue's pair at +1), or growth along a Ritz vector
        let unresolved = if let Some(r) = rest.iter().find(|r| outside(r) && !confirmed(r)) {
            Some(Unresolved::Outside { modulus: modulus(r), residual: r.residual })
        } else if let Some(r) = rest.first().filter(|r| from_one(r) <= disc) {
            Some(Unresolved::NearPair { distance: from_one(r), disc })
        } else if gain > GAIN_ABOVE {
            Some(Unresolved::Gain(gain))
        } else {
            None
        };
        tracing::debug!(
            ritz = by_distance.len() + others.len(),
            unresolved_modes = others.len(),
            found = found.len(),
            worst_residual = by_distance.iter().chain(&others).map(|r| r.residual).fold(0.0, f64::max),
            gain,
            stable,
            unresolved = unresolved.map(|u| u.to_string()).as_deref().unwrap_or("none"),
            "finish: Arnoldi multipliers"
        );
        match unresolved {
            Some(u) if stable => Ok(Err(u)),
            _ => Ok(Ok((mu, stable))),
        }
    }
}

/// A converged orbit's evaluation for [`Continuation::finish_point`]: `None` when cancelled (the
/// caller keeps its preconditioner and stops), an error when the integration failed.
fn finished_or_cancelled(evaluated: Result<Finished, IntegrateError>) -> Result<Option<Finished>, EngineError> {
    match evaluated {
        Ok(f) => Ok(Some(f)),
        Err(IntegrateError::Cancelled) => Ok(None),
        Err(e) => Err(EngineError::Start(format!("re-evaluation of a converged orbit failed: {e}"))),
    }
}

/// The multipliers a matrix-free point stores and whether they say it is stable.
type Reading = (Vec<(f64, f64)>, bool);

/// Why a matrix-free stable reading was not trusted ([`Continuation::arnoldi_multipliers`]).
#[derive(Clone, Copy, Debug)]
pub(super) enum Unresolved {
    /// a Ritz value outside the unit circle by more than the stability tolerance but within its
    /// residual (plus the tolerance) of it
    Outside { modulus: f64, residual: f64 },
    /// a Ritz value besides the orbit's pair within `disc`, the root of the pair's residuals, of +1
    NearPair { distance: f64, disc: f64 },
    /// `|Φ x|_E - 1` along a Ritz vector above [`GAIN_ABOVE`]
    Gain(f64),
}

impl std::fmt::Display for Unresolved {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unresolved::Outside { modulus, residual } => write!(f, "a Ritz value of modulus {modulus:.6} with residual {residual:.1e}"),
            Unresolved::NearPair { distance, disc } => write!(f, "a Ritz value {distance:.1e} from +1, inside the orbit's pair's disc {disc:.1e}"),
            Unresolved::Gain(g) => write!(f, "a Ritz vector gaining {g:.1e} of its energy norm"),
        }
    }
}

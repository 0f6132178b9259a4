//! Pseudo-arclength continuation of an NNM branch ([P] §3.1-3.2, formulation.md §5.2-5.6):
//! the driver. From each checkpoint a tangent predictor ([P] (32)-(33)) and the corrector of
//! [`super::corrector`] ([P] (34)-(35)), re-based on the last converged orbit after every point
//! ([P] (42)); the step grows or shrinks with the corrector's iteration count and is halved on
//! failure. Tongues are classified and jumped in [`super::tongues`].
//!
//! The engine is pure: no I/O, no clock, no randomness. Everything the next step needs is in
//! the [`Checkpoint`] emitted with each point, so a branch resumed from a stored checkpoint is
//! bit-identical to an uninterrupted one.

use super::branch::{BranchPoint, Checkpoint, Step, StopReason};
use super::corrector::{Chart, Corrected};
use super::params::{ContinuationParams, NnmProblem, Params, TonguePolicy};
use super::shooting::{Shooter, norm};
use super::tongues::Jump;
use crate::integrate::{Columns, IntegrateError};
use crate::linalg::dense::LeastSquares;
use crate::modal;
use crate::model::Model;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EngineError {
    #[error("the first orbit did not converge: {0}")]
    Start(String),
    #[error("linear modes: {0}")]
    Modes(String),
    #[error("mode {0} does not exist (the model has {1})")]
    NoSuchMode(usize, usize),
    #[error("sink refused a point: {0}")]
    Sink(String),
    #[error("checkpoint does not fit this model: {0}")]
    BadCheckpoint(String),
}

/// Where converged points go (the store, a plot, a progress bar).
pub trait Sink {
    fn accept(&mut self, point: &BranchPoint) -> Result<(), String>;
    /// Checked between time steps and between points.
    fn cancelled(&self) -> bool {
        false
    }
    /// Progress inside a point (corrector iteration k of the next point).
    fn progress(&mut self, _seq: u64, _iteration: usize, _residual: f64) {}
}

/// An observer that records nothing and stops an integration when the sink is cancelled.
pub(super) struct SinkCancel<'a>(pub &'a dyn Sink);

impl crate::integrate::Observer for SinkCancel<'_> {
    fn observe(&mut self, _: usize, _: f64, _: &crate::integrate::State) {}
    fn cancelled(&self) -> bool {
        self.0.cancelled()
    }
}

/// A sink that keeps every point in memory (benchmarks, the reproduction, examples).
#[derive(Default)]
pub struct Collect(pub Vec<BranchPoint>);

impl Sink for Collect {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.0.push(p.clone());
        Ok(())
    }
}

/// A step that fails down to the minimum step after some corrector iterate came within this
/// factor of the tolerance stops as [`StopReason::ResidualFloor`]: measured, the stagnating
/// residuals were 1-7 times the tolerance (clamped-clamped NNM2 deep in its 5:1 tongue).
const FLOOR_FACTOR: f64 = 10.0;

/// A converged orbit whose stored residual (for half-period shooting the full-period one it
/// implies) exceeds this many tolerances does not close over its period, and is not kept:
/// measured, every bundled and hard-case branch stores at most 2 tolerances. A guard for a
/// half period's residual that does not see what keeps the whole from closing.
pub(super) const CLOSURE_FACTOR: f64 = 1000.0;

/// One corrector run from a checkpoint's chart ([`Continuation::attempt`]).
pub(super) enum Attempt {
    /// converged, finished and classified (its `step` recorded, its next step not yet set)
    Point(Box<BranchPoint>),
    Failed,
    Cancelled,
}

/// `[u; 0] / |u|`, padded with zeros to `unknowns`: a corrector border that fixes the
/// unknowns' component along `u` and leaves the rest (a moving start's velocity, the period)
/// free.
pub(super) fn unit_border(u: &[f64], unknowns: usize) -> Vec<f64> {
    let s = norm(u);
    let mut b: Vec<f64> = u.iter().map(|v| v / s).collect();
    b.resize(unknowns + 1, 0.0);
    b
}

/// True when the step from `from` to `to` enters a tongue the run skips: from outside every
/// one, or from another (as [`Continuation::classify`] records them). After a jump that did not land the branch climbs the tongue it
/// missed, and may leave it straight into the next (the arch's NNM1 from its 4:1 tongue with
/// NNM3 into the 9:1 with NNM5). A checkpoint that does not record its tongue
/// ([`Checkpoint::skipped`]) counts as holding the same one.
pub(super) fn enters_skipped_tongue(from: &Checkpoint, to: &Checkpoint) -> bool {
    to.tongue_share > 0.0 && (from.tongue_share == 0.0 || from.skipped.is_some_and(|f| to.skipped != Some(f)))
}

/// The continuation of one branch: the shooting problem on its model, what the branch is
/// ([`NnmProblem`]), how it is stepped ([`ContinuationParams`]) and what it does at tongues
/// ([`TonguePolicy`]).
pub struct Continuation<'m> {
    pub model: &'m dyn Model,
    pub problem: NnmProblem,
    pub params: ContinuationParams,
    pub tongues: TonguePolicy,
    pub(super) shooter: Shooter<'m>,
    /// linear modes (for the start and for labelling interactions), loaded on first use
    pub(super) modes: Vec<modal::Mode>,
    /// `M φ_k` of the modes, for the modal coordinates of every finished orbit
    /// ([`super::harmonics::ModalRecorder::projection`]), made with them
    pub(super) modal_projection: Vec<f64>,
    /// modal coordinates over the last finished orbit
    pub(super) last_modal: Vec<Vec<f64>>,
    /// smallest relative residual any corrector iterate reached since it was last reset (the
    /// start of each step): tells a residual floor from a predictor that was too far off
    pub(super) best_residual: f64,
    /// the matrix-free solver's preconditioner and counts
    pub(super) krylov: KrylovState,
}

/// A factored preconditioner and what it was made from: `(q_base, period, border, t_ref, P)`
/// (`q_base`, `period`: the orbit whose Jacobian it is).
type Factored = (Vec<f64>, f64, Vec<f64>, f64, LeastSquares);

/// The preconditioner of matrix-free shooting: the bordered matrix of a full Jacobian, that of
/// the checkpoint's orbit or of the earlier one it names ([`Checkpoint::preconditioner`]),
/// factored. It is a function of the checkpoint alone (that orbit, the period scale and the
/// attempt's border), recomputed from them when not at hand, so that a resumed branch is
/// bit-identical to an uninterrupted one.
#[derive(Default)]
pub struct KrylovState {
    /// the last full Jacobian `(q_base, period, ∂ψ/∂(q̄, T))` and the orbit it is of
    pub(super) last: Option<(Vec<f64>, f64, Vec<f64>)>,
    /// the factored bordered matrix and what it was made from `(q_base, period, border, t_ref)`
    pub(super) factored: Option<Factored>,
    /// the reference stiffness `K_0` of the energy inner product (matrix-free multipliers)
    pub(super) stiffness: Option<crate::linalg::BandMatrix>,
    /// GMRES solves and the directions they used
    pub solves: usize,
    pub directions: usize,
    /// the same, since the current attempt began (they decide a refresh)
    pub(super) attempt_solves: usize,
    pub(super) attempt_directions: usize,
    /// whether the current attempt's corrector replaced its preconditioner: a GMRES solve
    /// stalled far above its tolerance (then the converged orbit's own Jacobian is renewed)
    pub(super) attempt_replaced: bool,
    /// Jacobians evaluated only for a preconditioner (a resumed branch's first step)
    pub refreshed: usize,
    /// corrector iterates whose own Jacobian replaced the preconditioner when GMRES stalled far
    /// above its tolerance (far from the preconditioner's orbit: tongue jumps)
    pub replaced: usize,
    /// points finished matrix-free, and those finished with a full evaluation to refresh the
    /// preconditioner
    pub finished: usize,
    pub renewed: usize,
    /// directions of the tangents' GMRES solves, and perturbations of the Arnoldi blocks
    pub tangent_directions: usize,
    pub arnoldi_perturbations: usize,
    /// points whose Arnoldi reading left the stability unresolved, finished with a full
    /// evaluation instead (all 2n multipliers; their Jacobian preconditions the next steps)
    pub fallbacks: usize,
    /// matrix-free points whose multipliers came from the half-period map (orbits that are
    /// their own half turn at T/2, [`super::Shooter::mirrored`])
    pub half_maps: usize,
    /// Directions per GMRES solve in place of the default (100): tests that make a solve stall
    pub(super) max_directions: Option<usize>,
    /// Arnoldi blocks in place of the default (8): tests that need a Krylov space smaller than
    /// the whole on a small mesh
    pub(super) arnoldi_blocks: Option<usize>,
    /// Arnoldi on the whole period's Φ even where the half-period map applies: tests of the
    /// fallbacks on Φ's Krylov space
    pub(super) whole_period_arnoldi: bool,
}

impl<'m> Continuation<'m> {
    pub fn new(shooter: Shooter<'m>, problem: NnmProblem, params: ContinuationParams, tongues: TonguePolicy) -> Self {
        let model = shooter.model;
        Continuation {
            model,
            problem,
            params,
            tongues,
            shooter,
            modes: Vec::new(),
            modal_projection: Vec::new(),
            last_modal: Vec::new(),
            best_residual: f64::INFINITY,
            krylov: KrylovState::default(),
        }
    }

    /// How close to rest the branch may come before it stops ([`StopReason::BackToRest`]): a
    /// tenth of the start orbit's distance from the reference, `|s φ|` (`s` scaling linear
    /// mode φ to `start_amplitude_m`), in the unknowns `log(q_ref⁻¹ q(0))`. A branch that
    /// turns back to rest (the arch's NNM1 past its 4:1 tongue) would otherwise go on, or
    /// through rest to the mirrored orbits, until the corrector meets the residual's round-off.
    pub fn rest_radius(&mut self) -> Result<f64, EngineError> {
        let index = self.problem.mode;
        let count = self.modes()?.len();
        let mode = self.modes.get(index - 1).ok_or(EngineError::NoSuchMode(index, count))?;
        let s = crate::simulate::transverse_scale(self.model, &mode.shape, self.problem.start_amplitude_m);
        Ok(0.1 * s.abs() * norm(&mode.shape))
    }

    /// True when the step from the orbit starting at `from` to the one at `to` came within
    /// `radius` of rest: the segment between their starts' distances from the reference passes
    /// that close to zero (a step may cross rest between two points).
    fn came_to_rest(&self, from: &[f64], to: &[f64], radius: f64) -> bool {
        let n = self.model.ndof();
        let (mut a, mut b) = (vec![0.0; n], vec![0.0; n]);
        self.model.difference(self.model.reference(), from, &mut a);
        self.model.difference(self.model.reference(), to, &mut b);
        let ab: Vec<f64> = b.iter().zip(&a).map(|(x, y)| x - y).collect();
        let len2: f64 = ab.iter().map(|x| x * x).sum();
        let t = if len2 > 0.0 { (-a.iter().zip(&ab).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0) } else { 0.0 };
        let closest: Vec<f64> = a.iter().zip(&ab).map(|(x, y)| x + t * y).collect();
        norm(&closest) < radius
    }

    /// The continuation of `params` on `model`.
    pub fn with_params(model: &'m dyn Model, params: Params) -> Self {
        let Params { problem, integrator, continuation, tongues } = params;
        Continuation::new(Shooter::new(model, &integrator), problem, continuation, tongues)
    }

    /// The matrix-free solver's counts so far: GMRES solves, the directions they used, and
    /// Jacobians evaluated only for a preconditioner.
    pub fn krylov_counts(&self) -> (usize, usize, usize) {
        (self.krylov.solves, self.krylov.directions, self.krylov.refreshed)
    }

    /// The matrix-free solver's state and counts (points finished matrix-free or renewed,
    /// tangent directions, Arnoldi perturbations).
    pub fn krylov_state(&self) -> &KrylovState {
        &self.krylov
    }

    /// The shooting problem the branch is traced on.
    pub fn shooter(&self) -> &Shooter<'m> {
        &self.shooter
    }

    pub(super) fn modes(&mut self) -> Result<&[modal::Mode], EngineError> {
        if self.modes.is_empty() {
            self.modes = modal::linear_modes(self.model).map_err(|e| EngineError::Modes(e.to_string()))?;
            self.modal_projection = super::harmonics::ModalRecorder::projection(self.model, &self.modes);
        }
        Ok(&self.modes)
    }

    /// One corrector run in the chart of `cp` from the predictor `(qbar, period)`, corrections
    /// orthogonal to `border`; a converged orbit is finished (tangent oriented by `cp`'s,
    /// monodromy, probes) and classified, with `step` recorded as the step that produced it.
    pub(super) fn attempt(
        &mut self,
        cp: &Checkpoint,
        qbar: Vec<f64>,
        period: f64,
        border: &[f64],
        step: f64,
        sink: &mut dyn Sink,
    ) -> Result<Attempt, EngineError> {
        if !(period > 0.0) {
            return Ok(Attempt::Failed);
        }
        let chart = Chart { q_base: &cp.q_base, v_base: &cp.v_base, previous_tangent: &cp.tangent, t_ref: cp.period_scale_s, orient_by_energy: false };
        let pre = match self.preconditioner(cp, border, sink) {
            Ok(pre) => pre,
            Err(IntegrateError::Cancelled) => return Ok(Attempt::Cancelled),
            Err(e) => return Err(EngineError::Start(format!("the preconditioner's evaluation at point {} failed: {e}", cp.seq))),
        };
        (self.krylov.attempt_solves, self.krylov.attempt_directions, self.krylov.attempt_replaced) = (0, 0, false);
        let corrected = self.correct(&chart, qbar, period, border, cp.seq + 1, pre.as_ref().map(|p| &p.4), sink);
        if self.shooter.krylov() {
            self.krylov.factored = pre;
        }
        match corrected {
            Corrected::Converged(c) => {
                let Some(mut p) = self.finish_point(cp.seq + 1, *c, &chart, step, sink)? else {
                    return Ok(Attempt::Cancelled);
                };
                if !self.closes(&p) {
                    tracing::debug!(seq = p.seq, residual = p.residual, "converged orbit does not close over its period");
                    return Ok(Attempt::Failed);
                }
                self.classify(&mut p, cp);
                Ok(Attempt::Point(Box::new(p)))
            }
            Corrected::Cancelled => Ok(Attempt::Cancelled),
            Corrected::Failed => Ok(Attempt::Failed),
        }
    }

    /// The factored preconditioner for attempts from `cp` bordered by `border`, taken out of
    /// the cache (the caller puts it back): made from the Jacobian of the orbit `cp` names
    /// ([`Checkpoint::preconditioner`], else its own) when that is the last one evaluated, else
    /// from a full evaluation there (after a resume). `None` for the direct solver.
    fn preconditioner(&mut self, cp: &Checkpoint, border: &[f64], sink: &dyn Sink) -> Result<Option<Factored>, IntegrateError> {
        if !self.shooter.krylov() {
            return Ok(None);
        }
        let t_ref = cp.period_scale_s;
        let (q_source, t_source) = match &cp.preconditioner {
            Some(p) => (&p.q_base, p.period_s),
            None => (&cp.q_base, cp.period_s),
        };
        if let Some(f) = self.krylov.factored.take()
            && f.0 == *q_source
            && f.1.to_bits() == t_source.to_bits()
            && f.2 == border
            && f.3.to_bits() == t_ref.to_bits()
        {
            return Ok(Some(f));
        }
        let jac = match self.krylov.last.take() {
            Some((q, t, jac)) if q == *q_source && t.to_bits() == t_source.to_bits() => {
                let jac_copy = jac.clone();
                self.krylov.last = Some((q, t, jac));
                jac_copy
            }
            _ => {
                // the columns of the finished point's evaluation (a fresh integration: the same
                // bits, every column's arithmetic being its own whatever the others)
                let zero = vec![0.0; self.shooter.unknowns()];
                let ev = self.shooter.evaluate(q_source, &[], &zero, t_source, Some(Columns::CORRECTOR), &mut SinkCancel(sink))?;
                self.krylov.refreshed += 1;
                let jac = ev.jacobian.expect("all columns");
                self.krylov.last = Some((q_source.clone(), t_source, jac.clone()));
                jac
            }
        };
        let pre = self.factored_bordered(&jac, border, t_ref);
        Ok(Some((q_source.clone(), t_source, border.to_vec(), t_ref, pre)))
    }

    /// A whirl goes round an axis of symmetry: refused on a model without one.
    pub(super) fn require_axial_symmetry(&self) -> Result<(), EngineError> {
        let model = self.model;
        if model.symmetry_generators(model.reference(), &vec![0.0; model.ndof()]).is_empty() {
            return Err(EngineError::Start("a whirl needs a model with an axial symmetry (a straight SE(3) beam whose section bends alike both ways)".into()));
        }
        Ok(())
    }

    /// The converged point `p` closes over its period ([`CLOSURE_FACTOR`]).
    pub(super) fn closes(&self, p: &BranchPoint) -> bool {
        p.residual <= CLOSURE_FACTOR * self.params.tolerance
    }

    /// The step after one that converged in `iterations`: scaled towards the target count by a
    /// factor in [1/2, 2], within the step bounds.
    pub(super) fn next_step(&self, step: f64, iterations: usize) -> f64 {
        let c = &self.params;
        let ratio = (c.target_iterations as f64 / iterations.max(1) as f64).clamp(0.5, 2.0);
        (step * ratio).clamp(c.min_step, c.max_step)
    }

    /// The first point: linear mode `mode` at the start amplitude, corrected orthogonally to
    /// the mode so that Newton cannot fall onto the trivial orbit (formulation.md §5.2). With a
    /// partner mode ([`NnmProblem::partner_mode`]) the start is moving: the partner's shape at
    /// the same amplitude as velocity, a quarter period behind. `Ok(None)` when cancelled.
    pub fn start(&mut self, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let model = self.model;
        let n = model.ndof();
        let k = self.shooter.unknowns();
        let count = self.modes()?.len();
        let mode = self.modes.get(self.problem.mode - 1).ok_or(EngineError::NoSuchMode(self.problem.mode, count))?.clone();
        let scale = crate::simulate::transverse_scale(model, &mode.shape, self.problem.start_amplitude_m);
        let q_start = model.displaced(&mode.shape, scale);
        let t_lin = 2.0 * std::f64::consts::PI / mode.omega;
        // the trapezoidal rule's linear period: T_h = T (π/N)/atan(π/N)
        let xs = std::f64::consts::PI / self.shooter.options.steps_per_period as f64;
        let period = t_lin * xs / xs.atan();
        if self.shooter.moving_start() {
            return self.start_moving(mode, q_start, period, t_lin, sink);
        }
        let mut qbar = vec![0.0; n];
        model.difference(model.reference(), &q_start, &mut qbar);
        // the first tangent is bordered by the mode, not by [0..0 1]: a nearly flat backbone
        // (the cantilever's dT/ds ~ 1e-6 at 0.1 thickness) has a tangent almost orthogonal to
        // the period axis, and fixing its period component to 1 makes the bordered system
        // singular to round-off
        let border = unit_border(&mode.shape, k);
        let reference = model.reference().to_vec();
        let chart = Chart { q_base: &reference, v_base: &[], previous_tangent: &border, t_ref: t_lin, orient_by_energy: true };
        let corrected = self.correct(&chart, qbar, period, &border, 0, None, sink);
        self.started(corrected, &chart, sink)
    }

    /// The first point of a moving start: the chart's base is the start state itself,
    /// `q = displaced(φ, a)`, `v = ω a' φ_partner` (`a'` giving the partner the same transverse
    /// amplitude), and the correction keeps its component along that state.
    fn start_moving(&mut self, mode: modal::Mode, q_start: Vec<f64>, period: f64, t_lin: f64, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let model = self.model;
        let n = model.ndof();
        if self.shooter.options.whirl {
            self.require_axial_symmetry()?;
        }
        let v_start: Vec<f64> = match self.problem.partner_mode {
            Some(p) => {
                let count = self.modes.len();
                let partner = self.modes.get(p - 1).ok_or(EngineError::NoSuchMode(p, count))?;
                let s = crate::simulate::transverse_scale(model, &partner.shape, self.problem.start_amplitude_m);
                partner.shape.iter().map(|x| mode.omega * s * x).collect()
            }
            None => vec![0.0; n],
        };
        match self.first_moving_orbit(&q_start, &v_start, period, t_lin, sink)? {
            Attempt::Point(p) => Ok(Some(*p)),
            Attempt::Cancelled => Ok(None),
            Attempt::Failed => Err(self.start_failed()),
        }
    }

    /// The first orbit of a branch that starts moving, from the state `(q_start, v_start)`:
    /// the chart's base is that state, and the correction keeps its component along the
    /// state's direction from the reference (scaled unknowns, period scale `t_ref`), so that
    /// Newton cannot fall onto rest. A converged orbit is point 0 with the initial step.
    pub(super) fn first_moving_orbit(
        &mut self,
        q_start: &[f64],
        v_start: &[f64],
        period: f64,
        t_ref: f64,
        sink: &mut dyn Sink,
    ) -> Result<Attempt, EngineError> {
        let model = self.model;
        let n = model.ndof();
        let k = self.shooter.unknowns();
        // the start state's direction from the reference, in scaled unknowns
        let mut dir = vec![0.0; k];
        model.difference(model.reference(), q_start, &mut dir[..n]);
        let l = self.problem.length_scale_m;
        let w = &self.shooter.dof_weight;
        for (d, w) in dir[..n].iter_mut().zip(w) {
            *d *= w;
        }
        for ((d, v), w) in dir[n..].iter_mut().zip(v_start).zip(w) {
            *d = v * t_ref / (std::f64::consts::TAU * l) * w;
        }
        let border = unit_border(&dir, k);
        let chart = Chart { q_base: q_start, v_base: v_start, previous_tangent: &border, t_ref, orient_by_energy: true };
        let corrected = self.correct(&chart, vec![0.0; k], period, &border, 0, None, sink);
        self.first_point(corrected, &chart, sink)
    }

    /// The first point from its corrector run.
    fn started(&mut self, corrected: Corrected, chart: &Chart<'_>, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        match self.first_point(corrected, chart, sink)? {
            Attempt::Point(p) => Ok(Some(*p)),
            Attempt::Cancelled => Ok(None),
            Attempt::Failed => Err(self.start_failed()),
        }
    }

    /// Point 0, with the initial step, from its corrector run.
    fn first_point(&mut self, corrected: Corrected, chart: &Chart<'_>, sink: &mut dyn Sink) -> Result<Attempt, EngineError> {
        match corrected {
            Corrected::Converged(c) => {
                let Some(mut p) = self.finish_point(0, *c, chart, 0.0, sink)? else {
                    return Ok(Attempt::Cancelled);
                };
                if !self.closes(&p) {
                    return Err(EngineError::Start(format!(
                        "the half-period corrector from linear mode {} converged, but over its full period the orbit closes only to a \
                         relative {:.1e} (tolerance {:.0e}): its half period's residual does not see what keeps the whole from \
                         closing; full-period shooting (integration.half_period = false) measures the closure itself",
                        self.problem.mode, p.residual, self.params.tolerance
                    )));
                }
                p.checkpoint.step = self.params.initial_step;
                Ok(Attempt::Point(Box::new(p)))
            }
            Corrected::Cancelled => Ok(Attempt::Cancelled),
            Corrected::Failed => Ok(Attempt::Failed),
        }
    }

    fn start_failed(&self) -> EngineError {
        EngineError::Start(format!(
            "shooting from linear mode {} at {} m did not converge in {} iterations",
            self.problem.mode, self.problem.start_amplitude_m, self.params.max_iterations
        ))
    }

    /// One continuation step from a checkpoint: predictor, corrector (halving the step on
    /// failure down to the minimum step), re-basing. A step that enters the neck of a tongue
    /// the run skips ([`TonguePolicy`]) is replaced by a jump over it; if no jump lands the
    /// branch follows the tongue (its points then keep a share above the threshold, so no second
    /// jump is tried until the branch is out of it or enters another skipped tongue).
    pub fn step_from(&mut self, cp: &Checkpoint, sink: &mut dyn Sink) -> Result<Step, EngineError> {
        let adopted = cp.adopted(self.model);
        let cp = adopted.as_ref();
        let n = self.model.ndof();
        let k = self.shooter.unknowns();
        let velocities = if self.shooter.moving_start() { n } else { 0 };
        if cp.q_base.len() != self.model.config_len() || cp.tangent.len() != k + 1 || cp.v_base.len() != velocities {
            return Err(EngineError::BadCheckpoint(format!(
                "{} coordinates, {} velocities and {} tangent components for a shooting problem of {}, {} and {}",
                cp.q_base.len(),
                cp.v_base.len(),
                cp.tangent.len(),
                self.model.config_len(),
                velocities,
                k + 1
            )));
        }
        self.modes()?;
        let t_ref = cp.period_scale_s;
        let mut z = cp.step;
        self.best_residual = f64::INFINITY;
        loop {
            if sink.cancelled() {
                return Ok(Step::Stop(StopReason::Cancelled));
            }
            let x: Vec<f64> = cp.tangent[..k].iter().enumerate().map(|(j, u)| z * self.unknown_scale(j, t_ref) * u).collect();
            let period = cp.period_s + z * t_ref * cp.tangent[k];
            match self.attempt(cp, x, period, &cp.tangent, z, sink)? {
                Attempt::Point(p) => return self.after_attempt(cp, *p, z, sink),
                Attempt::Cancelled => return Ok(Step::Stop(StopReason::Cancelled)),
                Attempt::Failed => {
                    z *= 0.5;
                    if z < self.params.min_step {
                        let floor = self.best_residual < FLOOR_FACTOR * self.params.tolerance;
                        return Ok(Step::Stop(if floor { StopReason::ResidualFloor } else { StopReason::MinStep }));
                    }
                }
            }
        }
    }

    /// A converged step `z` from `cp` to `p`: jumped over the tongue it entered
    /// ([`enters_skipped_tongue`]), when a jump lands, or kept with its next step set.
    fn after_attempt(&mut self, cp: &Checkpoint, mut p: BranchPoint, z: f64, sink: &mut dyn Sink) -> Result<Step, EngineError> {
        if enters_skipped_tongue(cp, &p.checkpoint) {
            let tongue = self.entered_tongue(p.frequency_hz);
            let label = tongue.label().unwrap_or_default();
            match self.jump(cp, &p, tongue, sink)? {
                Jump::Landed(q) => return Ok(Step::Point(q)),
                Jump::Cancelled => return Ok(Step::Stop(StopReason::Cancelled)),
                Jump::Missed => tracing::info!(seq = p.seq, tongue = label, "no tongue jump landed: following the tongue"),
            }
        }
        p.checkpoint.step = self.next_step(z, p.iterations);
        Ok(Step::Point(Box::new(p)))
    }

    /// Traces the branch from its start, or from `resume` (with `points_so_far` already
    /// stored), until a stopping rule fires. Every point goes to `sink` before the next is
    /// computed.
    pub fn run(&mut self, resume: Option<Checkpoint>, points_so_far: usize, sink: &mut dyn Sink) -> Result<StopReason, EngineError> {
        let mut count = points_so_far;
        let rest = self.rest_radius()?;
        let mut cp = match resume {
            Some(cp) => cp.adopted(self.model).into_owned(),
            None => {
                let Some(p) = self.start(sink)? else { return Ok(StopReason::Cancelled) };
                sink.accept(&p).map_err(EngineError::Sink)?;
                count += 1;
                if let Some(stop) = self.stop_after(&p, count) {
                    return Ok(stop);
                }
                p.checkpoint
            }
        };
        loop {
            if sink.cancelled() {
                return Ok(StopReason::Cancelled);
            }
            if count >= self.params.stops.max_points {
                return Ok(StopReason::MaxPoints);
            }
            match self.step_from(&cp, sink)? {
                Step::Point(p) => {
                    // a step through rest lands on the mirrored orbits (the same family half a
                    // period on): the branch ends before it, and that point is not stored
                    if self.came_to_rest(&cp.q_base, &p.checkpoint.q_base, rest) {
                        return Ok(StopReason::BackToRest);
                    }
                    sink.accept(&p).map_err(EngineError::Sink)?;
                    count += 1;
                    if let Some(stop) = self.stop_after(&p, count) {
                        return Ok(stop);
                    }
                    cp = p.checkpoint;
                }
                Step::Stop(stop) => return Ok(stop),
            }
        }
    }

    /// The first stop limit point `p`, the `count`-th of the branch, reaches.
    fn stop_after(&self, p: &BranchPoint, count: usize) -> Option<StopReason> {
        let s = &self.params.stops;
        if s.max_energy_j.is_some_and(|e| p.energy_j >= e) {
            Some(StopReason::MaxEnergy)
        } else if s.min_frequency_hz.is_some_and(|f| p.frequency_hz <= f) {
            Some(StopReason::MinFrequency)
        } else if s.max_frequency_hz.is_some_and(|f| p.frequency_hz >= f) {
            Some(StopReason::MaxFrequency)
        } else if s.max_probe_amplitude.is_some_and(|a| p.probes.first().is_some_and(|v| v[0] >= a)) {
            Some(StopReason::MaxProbeAmplitude)
        } else if count >= s.max_points {
            Some(StopReason::MaxPoints)
        } else {
            None
        }
    }
}

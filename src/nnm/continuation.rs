//! Pseudo-arclength continuation of an NNM branch ([P] §3.1-3.2, formulation.md §5.2-5.6):
//! tangent predictor ([P] (32)-(33)), corrector orthogonal to the tangent ([P] (34)-(35)),
//! re-basing on the last converged orbit after every point ([P] (42)), step control from the
//! corrector's iteration count, halving on failure.
//!
//! The engine is pure: no I/O, no clock, no randomness. Everything the next step needs is in
//! the [`Checkpoint`] emitted with each point, so a branch resumed from a stored checkpoint is
//! bit-identical to an uninterrupted one.

use super::shooting::{Evaluation, Shooter, norm};
use crate::floquet;
use super::harmonics::{ModalRecorder, harmonic_energies, interaction, octave_ratio, resolved_harmonics, unresolved_share};
use crate::integrate::{Both, Columns, IntegrateError, Observer, ProbeRecorder, Silent, State};
use crate::linalg::dense::lstsq_min_norm;
use crate::modal;
use crate::model::Model;
use serde::{Deserialize, Serialize};

/// Numbers of a continuation run (problem data lives in the model).
#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// linear mode the branch starts from (1-based)
    pub mode: usize,
    /// largest transverse displacement of the first orbit, m
    pub start_amplitude_m: f64,
    pub steps_per_period: usize,
    pub rho_inf: f64,
    /// length scale of the unknowns (the section thickness): steps are in these units
    pub length_scale_m: f64,
    pub max_points: usize,
    pub max_energy_j: Option<f64>,
    pub min_frequency_hz: Option<f64>,
    pub max_frequency_hz: Option<f64>,
    /// stop when the first probe's transverse amplitude reaches this (in length scales)
    pub max_probe_amplitude: Option<f64>,
    /// first pseudo-arclength step, in scaled units (q̄ / thickness, T / T_linear)
    pub initial_step: f64,
    pub min_step: f64,
    pub max_step: f64,
    /// corrector iterations the step control aims at
    pub target_iterations: usize,
    pub max_iterations: usize,
    /// relative shooting residual of formulation.md §5.4
    pub tolerance: f64,
    /// probe stations x/L
    pub probes: Vec<f64>,
    /// |μ| ≤ 1 + this counts as stable
    pub stability_tolerance: f64,
    /// threads for the sensitivity columns (1 or 2): the same bits either way
    pub threads: usize,
    /// jump over internal-resonance tongues whose harmonic is at least this (README "Tongues";
    /// [`Continuation::step_from`]); `None` follows every tongue
    pub skip_tongues_from_harmonic: Option<usize>,
    /// shoot over half the period ([`Shooter::half_period`]): the same orbits at half the cost
    pub half_period: bool,
    /// energy share of a secondary mode's harmonic from which an orbit counts as inside that
    /// interaction's tongue (fold labels, tongue skipping); [`TONGUE_SHARE`] by default
    pub tongue_share: f64,
    /// also jump over tongues whose content lies at harmonics the time step does not resolve
    /// ([`unresolved_share`] at least [`UNRESOLVED_SHARE`], [`octave_ratio`] at least
    /// [`UNRESOLVED_RATIO`]): interactions of the discrete orbit with modes the step cannot
    /// follow, which move when the step changes
    pub skip_unresolved_tongues: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            mode: 1,
            start_amplitude_m: 1e-4,
            steps_per_period: 256,
            rho_inf: 1.0,
            length_scale_m: 0.01,
            max_points: 400,
            max_energy_j: None,
            min_frequency_hz: None,
            max_frequency_hz: None,
            max_probe_amplitude: None,
            initial_step: 0.05,
            min_step: 1e-5,
            max_step: 0.5,
            target_iterations: 3,
            max_iterations: 8,
            tolerance: 1e-8,
            probes: vec![0.5],
            stability_tolerance: 1e-5,
            threads: 1,
            skip_tongues_from_harmonic: None,
            half_period: false,
            tongue_share: TONGUE_SHARE,
            skip_unresolved_tongues: false,
        }
    }
}

/// All the continuation needs to take its next step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// seq of the point this checkpoint belongs to
    pub seq: u64,
    /// converged `q_j(0)`: the base of the next chart
    pub q_base: Vec<f64>,
    pub period_s: f64,
    /// unit tangent `[u_q; λ]` in scaled unknowns (n + 1)
    pub tangent: Vec<f64>,
    /// step size for the next step (scaled units)
    pub step: f64,
    /// T of the linear mode (scale of the period unknown)
    pub period_scale_s: f64,
    /// energy share of what the point holds of the tongues the run skips (its strongest
    /// interaction at a skipped harmonic, [`Settings::skip_tongues_from_harmonic`], or its
    /// content at unresolved harmonics, [`Settings::skip_unresolved_tongues`]), 0 when under the
    /// rule's threshold or when the run skips none: a jump is tried only when a step crosses
    /// from 0 to above
    pub tongue_share: f64,
}

/// One converged orbit of the branch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BranchPoint {
    pub seq: u64,
    pub period_s: f64,
    pub frequency_hz: f64,
    /// total energy = strain energy at t = 0 (v(0) = 0)
    pub energy_j: f64,
    /// per probe: max over the orbit of |transverse|, |axial| displacement / length scale
    pub probes: Vec<[f64; 2]>,
    /// Floquet multipliers (re, im)
    pub multipliers: Vec<[f64; 2]>,
    pub stable: bool,
    /// corrector iterations of this point
    pub iterations: usize,
    /// relative shooting residual at convergence
    pub residual: f64,
    /// step that produced the point (0 for the first)
    pub step: f64,
    /// the branch turned back in frequency between the previous point and this one
    pub fold: bool,
    /// strongest internal resonance of the orbit, e.g. "5:1 with NNM3" (labelled at folds)
    pub interaction: Option<String>,
    /// energy share of the secondary mode at that harmonic
    pub interaction_share: f64,
    /// the tongue the branch jumped over to reach this point, e.g. "7:1 with NNM5"
    pub skipped: Option<String>,
    pub checkpoint: Checkpoint,
}

#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    MaxPoints,
    MaxEnergy,
    MinFrequency,
    MaxFrequency,
    MaxProbeAmplitude,
    /// the corrector failed down to the minimum step
    MinStep,
    /// the corrector failed down to the minimum step, but came within [`FLOOR_FACTOR`] of the
    /// tolerance: the residual's round-off floor (deep in a tongue, or back at rest) lies at
    /// the tolerance, which a looser `tolerance` would pass
    ResidualFloor,
    Cancelled,
}

impl StopReason {
    pub fn as_str(&self) -> &'static str {
        match self {
            StopReason::MaxPoints => "max_points",
            StopReason::MaxEnergy => "max_energy",
            StopReason::MinFrequency => "min_frequency",
            StopReason::MaxFrequency => "max_frequency",
            StopReason::MaxProbeAmplitude => "max_probe_amplitude",
            StopReason::MinStep => "min_step",
            StopReason::ResidualFloor => "residual_floor",
            StopReason::Cancelled => "cancelled",
        }
    }
}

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

enum Corrected {
    /// `q_base` is already re-based on the orbit (`q_base ∘ exp(q̄)`); `finished` is its full
    /// evaluation when the converging iterate was integrated as one
    Converged { q_base: Vec<f64>, period: f64, iterations: usize, residual: f64, finished: Option<Finished> },
    Failed,
    Cancelled,
}

/// A converged orbit's full evaluation: all sensitivity columns at q̄ = 0 on its own base,
/// with the probe maxima and modal coordinates recorded along it.
struct Finished {
    ev: Evaluation,
    probes: Vec<(f64, f64)>,
    modal: Vec<Vec<f64>>,
}

/// A corrector iterate whose predecessor's residual is below this is expected to converge,
/// so it is integrated re-based and with all columns and recorders: when it converges it is
/// the orbit's full evaluation, saving one integration per point. A wrong guess costs the n
/// velocity columns (0.8 of an iteration with the n + 1 corrector columns), a missed one a
/// whole full evaluation (1.8), so the threshold leans to guessing. Measured on the
/// clamped-clamped NNM1 backbone (step 0.3): the second iterate's residual is 2e-6 to 4e-4
/// and the third's 1e-10 to 2e-8 (r₃ ≈ 0.05-0.6 r₂²). At 1e-5 most points took three
/// corrector integrations and a fourth, full one; at 3e-4 the third is the full one, and the
/// whole branch (264 points) took 46 s instead of 52 s.
const FULL_BELOW: f64 = 3e-4;

/// A step that fails down to the minimum step after some corrector iterate came within this
/// factor of the tolerance stops as [`StopReason::ResidualFloor`]: measured, the stagnating
/// residuals were 1-7 times the tolerance (clamped-clamped NNM2 deep in its 5:1 tongue).
const FLOOR_FACTOR: f64 = 10.0;

/// Default energy share of a secondary mode's harmonic from which an orbit counts as inside
/// that interaction's tongue (labels at folds, tongue skipping; [`Settings::tongue_share`]).
pub const TONGUE_SHARE: f64 = 0.01;

/// Share of the modal energy at unresolved harmonics ([`unresolved_share`]) from which an orbit
/// counts as inside a tongue the time step cannot follow ([`Settings::skip_unresolved_tongues`]).
/// Far below [`TONGUE_SHARE`] because the content is a symptom, not the interaction's size:
/// measured on the cantilever's NNM2 (256 steps) it is 1.3e-12 at 48.59 Hz, 1.4e-9 at 47.93
/// Hz and 1.6e-8 at 47.79 Hz on the backbone, 3.5e-6 and 7e-5 at 47.72 and 47.71 Hz in the
/// neck, then 5e-3 at 47.70 Hz and 19 % at 47.73 Hz inside the tongue where NNM10 at harmonic
/// 33 and NNM14 at 63 grow. From 1 % on (47.70 Hz) a jump started inside the neck and missed;
/// from here it lands beyond, at 47.55 Hz. At larger amplitude the backbone's own content
/// passes 1e-6 (1.2e-6 at 46.74 Hz, 11.7 thicknesses): hence also [`UNRESOLVED_RATIO`].
pub const UNRESOLVED_SHARE: f64 = 1e-6;

/// [`octave_ratio`] from which content at unresolved harmonics counts as a tongue's (with
/// [`UNRESOLVED_SHARE`]): the spectrum no longer decays past the resolved harmonics, so the
/// content is a resonance's, not the tail of a smooth orbit or the leak of a tongue at resolved
/// harmonics (which `skip_tongues_from_harmonic` handles). Without it the cantilever's own
/// unresolved content (1.2e-6 at 46.74 Hz, ratio 0.02) would set the rule off on the backbone,
/// where a jump cannot land, and keep it set from there on (measured with the resolution at 8
/// steps per cycle: it set off at 46.56 Hz and blocked the next tongue's jump).
pub const UNRESOLVED_RATIO: f64 = 0.25;

/// A tongue jump tries these relative increases of the main mode's amplitude, in order.
const AMPLITUDE_JUMPS: [f64; 8] = [0.02, 0.03, 0.045, 0.07, 0.1, 0.15, 0.22, 0.33];

enum Jump {
    Landed(BranchPoint),
    Missed,
    Cancelled,
}

/// One corrector run from a checkpoint's chart ([`Continuation::attempt`]).
enum Attempt {
    /// converged, finished and classified (its `step` recorded, its next step not yet set)
    Point(BranchPoint),
    Failed,
    Cancelled,
}

/// `[u; 0] / |u|`: a corrector border that fixes the unknowns' component along `u` and leaves
/// the period free.
fn unit_border(u: &[f64]) -> Vec<f64> {
    let s = norm(u);
    u.iter().map(|v| v / s).chain([0.0]).collect()
}

/// The continuation of one branch on one model.
pub struct Continuation<'m> {
    pub model: &'m dyn Model,
    pub settings: Settings,
    shooter: Shooter<'m>,
    /// linear modes (for the start and for labelling interactions)
    modes: Vec<modal::Mode>,
    /// modal coordinates over the last finished orbit
    last_modal: Vec<Vec<f64>>,
    /// smallest relative residual any corrector iterate reached since it was last reset (the
    /// start of each step): tells a residual floor from a predictor that was too far off
    pub(super) best_residual: f64,
}

impl<'m> Continuation<'m> {
    pub fn new(model: &'m dyn Model, settings: Settings) -> Self {
        let mut shooter = Shooter::new(model, settings.steps_per_period, settings.rho_inf);
        shooter.stepper.threads = settings.threads;
        shooter.half_period = settings.half_period;
        Continuation { model, settings, shooter, modes: Vec::new(), last_modal: Vec::new(), best_residual: f64::INFINITY }
    }

    fn modes(&mut self) -> Result<&[modal::Mode], EngineError> {
        if self.modes.is_empty() {
            self.modes = modal::linear_modes(self.model).map_err(|e| EngineError::Modes(e.to_string()))?;
        }
        Ok(&self.modes)
    }

    /// Scaled least-squares solve of the bordered system `[W J D; border] Δy = [W rhs; b]`
    /// (W: rows of ψ_v times T_ref, all over ℓ; D = diag(ℓ.., T_ref)). Returns Δy. The
    /// residual has 2n rows `[ψ_q; ψ_v]`, or n rows `ψ_v` for half-period shooting.
    fn bordered(&self, jac: &[f64], border: &[f64], rhs: &[f64], rhs_border: f64, t_ref: f64) -> Vec<f64> {
        let n = self.model.ndof();
        let m = self.shooter.rows();
        let (rows, cols) = (m + 1, n + 1);
        let l = self.settings.length_scale_m;
        // the first m - n rows are ψ_q (none for half periods), the rest ψ_v
        let weight = |i: usize| if i < m - n { 1.0 / l } else { t_ref / l };
        let mut a = vec![0.0; rows * cols];
        for j in 0..cols {
            let dj = if j < n { l } else { t_ref };
            for i in 0..m {
                a[j * rows + i] = weight(i) * jac[j * m + i] * dj;
            }
            a[j * rows + m] = border[j];
        }
        let mut b = vec![0.0; rows];
        for i in 0..m {
            b[i] = rhs[i] * weight(i);
        }
        b[m] = rhs_border;
        lstsq_min_norm(&a, rows, cols, &b, 1e-13).unwrap_or_else(|_| vec![f64::NAN; cols])
    }

    /// Newton corrector on (q̄, T) from `(qbar, period)`, corrections orthogonal to `border`
    /// (scaled unknowns), [P] (34). An iterate expected to converge ([`FULL_BELOW`]) is first
    /// re-based (`q_base ← q_base ∘ exp(q̄)`, `q̄ ← 0`) and integrated in full.
    #[allow(clippy::too_many_arguments)]
    fn correct(&mut self, q_base: &[f64], mut qbar: Vec<f64>, mut period: f64, border: &[f64], t_ref: f64, seq: u64, sink: &mut dyn Sink) -> Corrected {
        let n = self.model.ndof();
        let l = self.settings.length_scale_m;
        let mut base = q_base.to_vec();
        let mut previous = f64::INFINITY;
        let integration_failed = |k: usize, e: &IntegrateError| {
            tracing::debug!(seq, iteration = k, error = %e, "corrector: integration failed");
            Corrected::Failed
        };
        for k in 0..=self.settings.max_iterations {
            let full = previous < FULL_BELOW;
            let (ev, finished) = if full {
                self.rebase(&mut base, &mut qbar);
                match self.evaluate_full(&base, period, &*sink) {
                    Ok(f) => (None, Some(f)),
                    Err(IntegrateError::Cancelled) => return Corrected::Cancelled,
                    Err(e @ IntegrateError::Step { .. }) => return integration_failed(k, &e),
                }
            } else {
                let mut quiet = Silent;
                let mut obs = Cancellable { sink: &*sink, inner: &mut quiet };
                match self.shooter.evaluate(&base, &qbar, period, Some(Columns::CORRECTOR), &mut obs) {
                    Ok(ev) => (Some(ev), None),
                    Err(IntegrateError::Cancelled) => return Corrected::Cancelled,
                    Err(e @ IntegrateError::Step { .. }) => return integration_failed(k, &e),
                }
            };
            let ev = ev.as_ref().unwrap_or_else(|| &finished.as_ref().expect("one of the two").ev);
            let res = self.shooter.relative_residual(ev, period);
            sink.progress(seq, k, res);
            tracing::trace!(seq, iteration = k, residual = res, period, "corrector");
            self.best_residual = self.best_residual.min(res);
            if !res.is_finite() {
                return Corrected::Failed;
            }
            if res < self.settings.tolerance {
                if !full {
                    self.rebase(&mut base, &mut qbar);
                }
                return Corrected::Converged { q_base: base, period, iterations: k, residual: res, finished };
            }
            if k == self.settings.max_iterations {
                return Corrected::Failed;
            }
            let minus_psi: Vec<f64> = ev.psi.iter().map(|v| -v).collect();
            let dy = self.bordered(ev.jacobian.as_ref().expect("corrector columns"), border, &minus_psi, 0.0, t_ref);
            if dy.iter().any(|v| !v.is_finite()) {
                return Corrected::Failed;
            }
            for i in 0..n {
                qbar[i] += l * dy[i];
            }
            period += t_ref * dy[n];
            if !(period > 0.0) {
                return Corrected::Failed;
            }
            previous = res;
        }
        Corrected::Failed
    }

    /// `base ← base ∘ exp(q̄)`, `q̄ ← 0` ([P] (42)).
    fn rebase(&self, base: &mut Vec<f64>, qbar: &mut [f64]) {
        let mut rebased = vec![0.0; base.len()];
        self.model.retract(base, qbar, &mut rebased);
        *base = rebased;
        qbar.fill(0.0);
    }

    /// One period from `q_base` at rest with all sensitivity columns at q̄ = 0, recording the
    /// probe maxima and the modal coordinates. The modes must be loaded.
    fn evaluate_full(&mut self, q_base: &[f64], period: f64, sink: &dyn Sink) -> Result<Finished, IntegrateError> {
        let zero = vec![0.0; self.model.ndof()];
        let mut probes = ProbeRecorder::new(self.model, self.settings.probes.clone());
        let mut modal = ModalRecorder::new(self.model, &self.modes);
        let ev = {
            let mut both = Both(&mut probes, &mut modal);
            let mut obs = Cancellable { sink, inner: &mut both };
            self.shooter.evaluate(q_base, &zero, period, Some(Columns::ALL), &mut obs)?
        };
        let mut samples = modal.samples;
        if self.settings.half_period {
            // the second half retraces the first backwards: q(T - t) = q(t)
            let half = samples.len() - 1;
            for k in 1..=half {
                samples.push(samples[half - k].clone());
            }
        }
        // (the probe maxima over the first half are those over the period, for the same reason)
        Ok(Finished { ev, probes: probes.max, modal: samples })
    }

    /// Unit tangent at a re-based point from its full Jacobian, oriented by the previous tangent
    /// ([P] (32)).
    fn tangent(&self, jac: &[f64], previous: &[f64], t_ref: f64) -> Vec<f64> {
        let mut p = self.bordered(jac, previous, &vec![0.0; self.shooter.rows()], 1.0, t_ref);
        let s = norm(&p);
        for v in p.iter_mut() {
            *v /= s;
        }
        p
    }

    /// Builds the point of a converged orbit after re-basing on it: its full evaluation (all
    /// sensitivity columns at q̄ = 0) gives the Jacobian for the tangent, the monodromy and the
    /// probe amplitudes. `finished` is that evaluation when the corrector already made it.
    #[allow(clippy::too_many_arguments)]
    fn finish_point(
        &mut self,
        seq: u64,
        q_base: Vec<f64>,
        period: f64,
        previous_tangent: &[f64],
        t_ref: f64,
        iterations: usize,
        residual: f64,
        step: f64,
        orient_by_energy: bool,
        finished: Option<Finished>,
        sink: &mut dyn Sink,
    ) -> Result<Option<(BranchPoint, Evaluation)>, EngineError> {
        let n = self.model.ndof();
        self.modes()?;
        let Finished { ev, probes, modal } = match finished {
            Some(f) => f,
            None => match self.evaluate_full(&q_base, period, &*sink) {
                Ok(f) => f,
                Err(IntegrateError::Cancelled) => return Ok(None),
                Err(e) => return Err(EngineError::Start(format!("re-evaluation of a converged orbit failed: {e}"))),
            },
        };
        let jac = ev.jacobian.clone().expect("all columns");
        let mut tangent = self.tangent(&jac, previous_tangent, t_ref);
        if orient_by_energy {
            // [0..0 1] as the first bordering row fixes dT > 0, which on a hardening branch points to
            // lower energy: orient towards growing deformation instead (formulation.md §10, 6).
            let mut abs = vec![0.0; n];
            self.model.difference(self.model.reference(), &q_base, &mut abs);
            let dot: f64 = abs.iter().zip(&tangent[..n]).map(|(a, b)| a * b).sum();
            if dot < 0.0 {
                for v in tangent.iter_mut() {
                    *v = -*v;
                }
            }
        }
        let (phi, full_period_residual) = self.shooter.monodromy_and_residual(&ev, period).map_or((None, None), |(phi, r)| (Some(phi), r));
        let mu = phi.map(|phi| floquet::multipliers(self.model, &phi)).transpose().map_err(|e| EngineError::Modes(e.to_string()))?.unwrap_or_default();
        let stable = mu.iter().all(|(re, im)| re.hypot(*im) <= 1.0 + self.settings.stability_tolerance);
        let l = self.settings.length_scale_m;
        let point = BranchPoint {
            seq,
            period_s: period,
            frequency_hz: 1.0 / period,
            energy_j: self.model.strain_energy(&q_base),
            probes: probes.iter().map(|(t, a)| [t / l, a / l]).collect(),
            multipliers: mu.iter().map(|(re, im)| [*re, *im]).collect(),
            stable,
            iterations,
            // half-period shooting: the full-period residual it implies (same meaning)
            residual: full_period_residual.unwrap_or(residual),
            step,
            fold: false,
            interaction: None,
            interaction_share: 0.0,
            skipped: None,
            checkpoint: Checkpoint { seq, q_base, period_s: period, tangent, step: 0.0, period_scale_s: t_ref, tongue_share: 0.0 },
        };
        self.last_modal = modal;
        Ok(Some((point, ev)))
    }

    /// Classifies the point just finished (its modal samples are in `last_modal`) against the
    /// checkpoint it was stepped from: a fold when the period component of the tangent changed
    /// sign, labelled with the orbit's strongest interaction ("5:1 with NNM3"). A fold whose
    /// strongest near-resonant content holds under [`Settings::tongue_share`] is a turning point of the
    /// backbone itself, not a tongue: it stays unlabelled. Also records the share of what the
    /// run skips ([`Checkpoint::tongue_share`]).
    fn classify(&self, p: &mut BranchPoint, from: &Checkpoint) {
        let s = &self.settings;
        let n = self.model.ndof();
        p.fold = (p.checkpoint.tangent[n] > 0.0) != (from.tangent[n] > 0.0);
        let Some(energies) = self.last_energies() else { return };
        if p.fold
            && let Some(i) = interaction(&energies, &self.modes, s.mode, p.frequency_hz, 2, s.steps_per_period).filter(|i| i.share >= s.tongue_share)
        {
            p.interaction = Some(i.label());
            p.interaction_share = i.share;
        }
        p.checkpoint.tongue_share = self.skippable(&energies, p.frequency_hz).map_or(0.0, |(_, share)| share);
    }

    /// [`harmonic_energies`] of the point just finished (`last_modal`); none from too few samples.
    fn last_energies(&self) -> Option<Vec<Vec<f64>>> {
        (self.last_modal.len() >= 8).then(|| harmonic_energies(&self.last_modal, &self.modes))
    }

    /// What the point just finished holds of the tongues the run skips, when at least
    /// [`Settings::tongue_share`]: its strongest interaction at a harmonic from
    /// [`Settings::skip_tongues_from_harmonic`] on, or with [`Settings::skip_unresolved_tongues`]
    /// its content at unresolved harmonics when at least [`UNRESOLVED_SHARE`] and past
    /// [`UNRESOLVED_RATIO`], whichever is larger; with the tongue's label. `energies`: its
    /// [`harmonic_energies`].
    fn skippable(&self, energies: &[Vec<f64>], frequency_hz: f64) -> Option<(String, f64)> {
        let s = &self.settings;
        let steps = s.steps_per_period;
        let mut best = s
            .skip_tongues_from_harmonic
            .and_then(|k| interaction(energies, &self.modes, s.mode, frequency_hz, k, steps))
            .filter(|i| i.share >= s.tongue_share)
            .map(|i| (i.label(), i.share));
        if s.skip_unresolved_tongues {
            let share = unresolved_share(energies, steps);
            if share >= UNRESOLVED_SHARE && octave_ratio(energies, steps) >= UNRESOLVED_RATIO && best.as_ref().is_none_or(|(_, b)| share > *b) {
                let from = resolved_harmonics(steps) + 1;
                let label = match interaction(energies, &self.modes, s.mode, frequency_hz, from, steps) {
                    Some(i) => format!("{} (unresolved)", i.label()),
                    None => format!("harmonics above {} (unresolved)", from - 1),
                };
                best = Some((label, share));
            }
        }
        best
    }

    /// One corrector run in the chart of `cp` from the predictor `(qbar, period)`, corrections
    /// orthogonal to `border`; a converged orbit is finished (tangent oriented by `cp`'s,
    /// monodromy, probes) and classified, with `step` recorded as the step that produced it.
    #[allow(clippy::too_many_arguments)]
    fn attempt(&mut self, cp: &Checkpoint, qbar: Vec<f64>, period: f64, border: &[f64], step: f64, sink: &mut dyn Sink) -> Result<Attempt, EngineError> {
        if !(period > 0.0) {
            return Ok(Attempt::Failed);
        }
        let t_ref = cp.period_scale_s;
        match self.correct(&cp.q_base, qbar, period, border, t_ref, cp.seq + 1, sink) {
            Corrected::Converged { q_base, period, iterations, residual, finished } => {
                let Some((mut p, _)) = self.finish_point(cp.seq + 1, q_base, period, &cp.tangent, t_ref, iterations, residual, step, false, finished, sink)? else {
                    return Ok(Attempt::Cancelled);
                };
                self.classify(&mut p, cp);
                Ok(Attempt::Point(p))
            }
            Corrected::Cancelled => Ok(Attempt::Cancelled),
            Corrected::Failed => Ok(Attempt::Failed),
        }
    }

    /// Jumps over the tongue whose neck the step from `cp` entered (at `entered`). Along the
    /// tangent the branch turns smoothly into the tongue, so a longer pseudo-arclength step
    /// only lands further up the tongue. The jump instead fixes the main mode's modal
    /// coordinate `a = φ_mainᵀ M q̄` at `(1 + f) a_cp` for the fractions f of
    /// [`AMPLITUDE_JUMPS`] (the corrector's border is `M φ_main`; the predictor adds `f a_cp φ`, or
    /// failing that moves along `cp`'s tangent until the main coordinate has grown by `f a_cp`,
    /// and extrapolates the period along the tangent). On a tongue the energy goes to the
    /// secondary mode while the main amplitude stalls, so a large enough `a` has no orbit on
    /// the tongue and the corrector finds the backbone beyond it. A landing counts when it is no
    /// fold, lies beyond `entered` in frequency, holds less of the skipped harmonics than
    /// `entered` (inside, the share only grows) and its tangent still grows the main mode.
    fn jump(&mut self, cp: &Checkpoint, entered: &BranchPoint, tongue: &str, sink: &mut dyn Sink) -> Result<Jump, EngineError> {
        let n = self.model.ndof();
        let (l, t_ref) = (self.settings.length_scale_m, cp.period_scale_s);
        // the direction the branch travels in frequency (dT < 0: rising) and in the main mode
        let rising = cp.tangent[n] < 0.0;
        let mut mphi = vec![0.0; n];
        self.model.mass().mul_t_vec_add(1.0, &self.modes[self.settings.mode - 1].shape, &mut mphi);
        // φ_mainᵀ M x: the main mode's coordinate of a displacement, or its growth along a tangent
        let modal = |x: &[f64]| -> f64 { mphi.iter().zip(&x[..n]).map(|(a, b)| a * b).sum() };
        let growth = modal(&cp.tangent);
        let mut d = vec![0.0; n];
        self.model.difference(self.model.reference(), &cp.q_base, &mut d);
        let a_cp = modal(&d);
        // dT/da along the tangent (a = l φᵀM u_q per unit of s)
        let dt_da = if growth.abs() > 1e-12 { t_ref * cp.tangent[n] / (l * growth) } else { 0.0 };
        let border = unit_border(&mphi);
        // the predictor's direction per unit of a: first the mode shape φ, then, if no landing,
        // along the tangent until the main coordinate has grown by da. The tangent carries the
        // axial shortening that goes with the main mode's growth, which φ lacks: on the
        // cantilever's NNM2 at 10 thicknesses every φ guess failed and the tangent's landed. But
        // where the step that entered the tongue started inside its neck the tangent already
        // points up the tongue (clamped-clamped NNM1, 7:1 at 117 Hz), and φ is what lands.
        let mut predictors = vec![("mode shape", self.modes[self.settings.mode - 1].shape.clone())];
        if growth.abs() > 1e-12 {
            predictors.push(("tangent", cp.tangent[..n].iter().map(|u| u / growth).collect()));
        }
        for (predictor, along) in &predictors {
            for fraction in AMPLITUDE_JUMPS {
                if sink.cancelled() {
                    return Ok(Jump::Cancelled);
                }
                let da = fraction * a_cp;
                let qbar: Vec<f64> = along.iter().map(|p| da * p).collect();
                let period = cp.period_s + da * dt_da;
                if !(period > 0.0) {
                    break;
                }
                // the jump's length in the scaled unknowns, recorded as the point's step
                let zj = (norm(&qbar).powi(2) / (l * l) + ((period - cp.period_s) / t_ref).powi(2)).sqrt();
                match self.attempt(cp, qbar, period, &border, zj, sink)? {
                    Attempt::Point(mut p) => {
                        let beyond = (p.frequency_hz > entered.frequency_hz) == rising;
                        let grows = modal(&p.checkpoint.tangent) * growth > 0.0;
                        let out = p.checkpoint.tongue_share < entered.checkpoint.tongue_share;
                        tracing::debug!(seq = p.seq, predictor, fraction, frequency_hz = p.frequency_hz, share = p.checkpoint.tongue_share, fold = p.fold, beyond, grows, "tongue jump");
                        if !p.fold && beyond && grows && out {
                            p.skipped = Some(tongue.to_string());
                            p.checkpoint.step = self.next_step(cp.step, p.iterations);
                            return Ok(Jump::Landed(p));
                        }
                    }
                    Attempt::Cancelled => return Ok(Jump::Cancelled),
                    Attempt::Failed => tracing::debug!(seq = cp.seq + 1, predictor, fraction, "tongue jump: corrector failed"),
                }
            }
        }
        Ok(Jump::Missed)
    }

    /// Branch switching onto another mode's tongue at `cp` (README "Tracing a narrow tongue"):
    /// the corrector fixes linear mode `mode`'s modal coordinate `φᵀ M q̄` at `amplitude_m` above
    /// `cp`'s orbit, from the predictor `amplitude_m φ`, with the period free. Near a K:1
    /// crossing ([`crate::floquet::mode_multiplier`]) the orbits with that coordinate are on the
    /// tongue that branches there, however narrow its neck. The point is numbered `seq` (the
    /// first of a new branch); `Ok(None)` when the corrector fails or is cancelled.
    pub fn switch_branch(&mut self, cp: &Checkpoint, mode: usize, amplitude_m: f64, seq: u64, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let n = self.model.ndof();
        let count = self.modes()?.len();
        let shape = self.modes.get(mode.wrapping_sub(1)).ok_or(EngineError::NoSuchMode(mode, count))?.shape.clone();
        let mut mphi = vec![0.0; n];
        self.model.mass().mul_t_vec_add(1.0, &shape, &mut mphi);
        let border = unit_border(&mphi);
        let qbar: Vec<f64> = shape.iter().map(|p| amplitude_m * p).collect();
        let z = norm(&qbar) / self.settings.length_scale_m;
        match self.attempt(cp, qbar, cp.period_s, &border, z, sink)? {
            Attempt::Point(mut p) => {
                // the first point of a new branch: no fold of its own; the branch goes on up
                // the tongue, where the switched mode's coordinate grows
                (p.seq, p.checkpoint.seq, p.checkpoint.step) = (seq, seq, cp.step);
                (p.fold, p.interaction, p.interaction_share) = (false, None, 0.0);
                let growth: f64 = border[..n].iter().zip(&p.checkpoint.tangent[..n]).map(|(a, b)| a * b).sum();
                if growth < 0.0 {
                    p.checkpoint.tangent.iter_mut().for_each(|v| *v = -*v);
                }
                Ok(Some(p))
            }
            Attempt::Failed | Attempt::Cancelled => Ok(None),
        }
    }

    fn next_step(&self, step: f64, iterations: usize) -> f64 {
        let s = &self.settings;
        let ratio = (s.target_iterations as f64 / iterations.max(1) as f64).clamp(0.5, 2.0);
        (step * ratio).clamp(s.min_step, s.max_step)
    }

    /// The first point: linear mode `mode` at the start amplitude, corrected orthogonally to
    /// the mode so that Newton cannot fall onto the trivial orbit (formulation.md §5.2).
    pub fn start(&mut self, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let model = self.model;
        let n = model.ndof();
        let count = self.modes()?.len();
        let mode = self.modes.get(self.settings.mode - 1).ok_or(EngineError::NoSuchMode(self.settings.mode, count))?.clone();
        let scale = crate::simulate::transverse_scale(model, &mode.shape, self.settings.start_amplitude_m);
        let q_start = model.displaced(&mode.shape, scale);
        let mut qbar = vec![0.0; n];
        model.difference(model.reference(), &q_start, &mut qbar);
        let t_lin = 2.0 * std::f64::consts::PI / mode.omega;
        // the trapezoidal rule's linear period: T_h = T (π/N)/atan(π/N)
        let x = std::f64::consts::PI / self.settings.steps_per_period as f64;
        let period = t_lin * x / x.atan();
        let border = unit_border(&mode.shape);
        let reference = model.reference().to_vec();
        match self.correct(&reference, qbar, period, &border, t_lin, 0, sink) {
            Corrected::Converged { q_base, period, iterations, residual, finished } => {
                // the first tangent is bordered by the mode, not by [0..0 1]: a nearly flat
                // backbone (the cantilever's dT/ds ~ 1e-6 at 0.1 thickness) has a tangent almost
                // orthogonal to the period axis, and fixing its period component to 1 made the
                // bordered system singular to round-off (from 512 steps on the predictor was garbage)
                let Some((mut p, _)) = self.finish_point(0, q_base, period, &border, t_lin, iterations, residual, 0.0, true, finished, sink)? else {
                    return Ok(None);
                };
                p.checkpoint.step = self.settings.initial_step;
                Ok(Some(p))
            }
            Corrected::Cancelled => Ok(None),
            Corrected::Failed => Err(EngineError::Start(format!(
                "shooting from linear mode {} at {} m did not converge in {} iterations",
                self.settings.mode, self.settings.start_amplitude_m, self.settings.max_iterations
            ))),
        }
    }

    /// One continuation step from a checkpoint: predictor, corrector (halving the step on
    /// failure), re-basing; a step that enters the neck of a tongue the run skips
    /// ([`Settings::skip_tongues_from_harmonic`]) is replaced by a jump over it (`jump`). `Ok(None)` when cancelled, `Err(MinStep)` or
    /// `Err(ResidualFloor)` as a stop.
    pub fn step_from(&mut self, cp: &Checkpoint, sink: &mut dyn Sink) -> Result<Result<Option<BranchPoint>, StopReason>, EngineError> {
        let n = self.model.ndof();
        if cp.q_base.len() != self.model.config_len() || cp.tangent.len() != n + 1 {
            return Err(EngineError::BadCheckpoint(format!("{} coordinates and {} tangent components for a model of {} and {}", cp.q_base.len(), cp.tangent.len(), self.model.config_len(), n + 1)));
        }
        self.modes()?;
        let l = self.settings.length_scale_m;
        let t_ref = cp.period_scale_s;
        let mut z = cp.step;
        self.best_residual = f64::INFINITY;
        loop {
            if sink.cancelled() {
                return Ok(Err(StopReason::Cancelled));
            }
            let qbar: Vec<f64> = cp.tangent[..n].iter().map(|u| z * l * u).collect();
            let period = cp.period_s + z * t_ref * cp.tangent[n];
            match self.attempt(cp, qbar, period, &cp.tangent, z, sink)? {
                Attempt::Point(mut p) => {
                    if cp.tongue_share == 0.0 && p.checkpoint.tongue_share > 0.0 {
                        // the step entered the neck of a tongue the run skips: jump over it, or
                        // follow it if no jump lands (its points then keep a share above
                        // the tongue share, so no second jump is tried until the branch is out)
                        let tongue = self.last_energies().and_then(|e| self.skippable(&e, p.frequency_hz)).map(|(label, _)| label).unwrap_or_default();
                        match self.jump(cp, &p, &tongue, sink)? {
                            Jump::Landed(q) => return Ok(Ok(Some(q))),
                            Jump::Cancelled => return Ok(Err(StopReason::Cancelled)),
                            Jump::Missed => tracing::info!(seq = p.seq, tongue, "no tongue jump landed: following the tongue"),
                        }
                    }
                    p.checkpoint.step = self.next_step(z, p.iterations);
                    return Ok(Ok(Some(p)));
                }
                Attempt::Cancelled => return Ok(Err(StopReason::Cancelled)),
                Attempt::Failed => {
                    z *= 0.5;
                    if z < self.settings.min_step {
                        let floor = self.best_residual < FLOOR_FACTOR * self.settings.tolerance;
                        return Ok(Err(if floor { StopReason::ResidualFloor } else { StopReason::MinStep }));
                    }
                }
            }
        }
    }

    /// Traces the branch from its start, or from `resume`, until a stopping rule fires.
    /// Every point goes to `sink` before the next is computed.
    pub fn run(&mut self, resume: Option<Checkpoint>, points_so_far: usize, sink: &mut dyn Sink) -> Result<StopReason, EngineError> {
        let mut count = points_so_far;
        let mut cp = match resume {
            Some(cp) => cp,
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
            if count >= self.settings.max_points {
                return Ok(StopReason::MaxPoints);
            }
            match self.step_from(&cp, sink)? {
                Ok(Some(p)) => {
                    sink.accept(&p).map_err(EngineError::Sink)?;
                    count += 1;
                    if let Some(stop) = self.stop_after(&p, count) {
                        return Ok(stop);
                    }
                    cp = p.checkpoint;
                }
                Ok(None) => return Ok(StopReason::Cancelled),
                Err(stop) => return Ok(stop),
            }
        }
    }

    fn stop_after(&self, p: &BranchPoint, count: usize) -> Option<StopReason> {
        let s = &self.settings;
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

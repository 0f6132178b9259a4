//! The numbers of a continuation run, kept apart by what they are about: the NNM problem
//! (which mode, from what amplitude, measured where), the integrator, the continuation's step
//! control and stops, and the tongue policy. Each has one `Default` (the documented defaults of
//! the job spec) and a `validate` that names the field it refuses; the spec layer
//! (`job::spec`) maps those names onto JSON paths.

/// A parameter out of its range: `field` is the struct field's name (e.g. `max_step`), with
/// the element's `index` for a list (`probes`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {message}")]
pub struct ParamError {
    pub field: &'static str,
    pub index: Option<usize>,
    pub message: String,
}

impl ParamError {
    fn new(field: &'static str, message: impl Into<String>) -> Self {
        ParamError { field, index: None, message: message.into() }
    }
}

/// Largest mode number a run may start from (the spec's cap; the model may have fewer).
pub const MAX_MODE: usize = 200;
/// Bounds of the steps per period a run may use.
pub const MIN_STEPS_PER_PERIOD: usize = 16;
pub const MAX_STEPS_PER_PERIOD: usize = 16384;
/// Largest number of points a run may ask for.
pub const MAX_POINTS: usize = 100_000;

/// Which NNM branch, from where, and what is measured along it.
#[derive(Clone, Debug, PartialEq)]
pub struct NnmProblem {
    /// linear mode the branch starts from (1-based)
    pub mode: usize,
    /// largest transverse displacement of the first orbit, m
    pub start_amplitude_m: f64,
    /// length scale of the unknowns (the section thickness): continuation steps and probe
    /// amplitudes are in these units
    pub length_scale_m: f64,
    /// probe stations x/L
    pub probes: Vec<f64>,
    /// a second linear mode started a quarter period behind the first (`mode + i partner`): the
    /// start of a whirling orbit, never at rest, from a degenerate pair (needs
    /// [`PhaseCondition::Poincare`])
    pub partner_mode: Option<usize>,
}

impl Default for NnmProblem {
    fn default() -> Self {
        NnmProblem { mode: 1, start_amplitude_m: 1e-4, length_scale_m: 0.01, probes: vec![0.5], partner_mode: None }
    }
}

impl NnmProblem {
    pub fn validate(&self) -> Result<(), ParamError> {
        within("mode", self.mode, 1, MAX_MODE)?;
        if let Some(k) = self.partner_mode {
            within("partner_mode", k, 1, MAX_MODE)?;
            if k == self.mode {
                return Err(ParamError::new("partner_mode", "must differ from mode"));
            }
        }
        positive("start_amplitude_m", self.start_amplitude_m)?;
        positive("length_scale_m", self.length_scale_m)?;
        if let Some((i, x)) = self.probes.iter().enumerate().find(|(_, x)| !(x.is_finite() && (0.0..=1.0).contains(*x))) {
            return Err(ParamError { index: Some(i), ..ParamError::new("probes", format!("must be in [0, 1], got {x}")) });
        }
        Ok(())
    }
}

/// Which instant of the orbit the shooting starts from: the condition that removes the free
/// time shift of a periodic orbit (docs/method.md, "Phase conditions").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum PhaseCondition {
    /// at rest, `v(0) = 0` ([P] (31)), imposed by leaving out the velocity unknowns: n + 1
    /// unknowns, and half-period shooting is possible. Every NNM with an instant of rest.
    #[default]
    Rest,
    /// `v(0)` free, the start's increment orthogonal to the flow at the previous orbit's
    /// start (a Poincaré section through it): 2n + 1 unknowns, for orbits never at rest
    /// (whirling). A model with a continuous symmetry also gets the increment orthogonal to
    /// its generators ([`crate::model::Model::symmetry_generators`]).
    Poincare,
}

/// How the corrector solves its linear systems (docs/method.md, "Newton-Krylov shooting").
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LinearSolver {
    /// the shooting Jacobian from n + 1 propagated sensitivity columns, solved densely
    #[default]
    Direct,
    /// matrix-free: each step's linearisation is recorded and GMRES asks for directional
    /// derivatives, preconditioned by the previous point's Jacobian (starts from rest only;
    /// other shooting problems stay direct)
    Krylov,
    /// [`Self::Krylov`] from [`KRYLOV_FROM_DOFS`] unknowns on, else [`Self::Direct`]
    Auto,
}

/// Where `auto` switches to Krylov: from this many degrees of freedom (BENCHMARKS.md,
/// "Newton-Krylov shooting").
pub const KRYLOV_FROM_DOFS: usize = 360;

impl LinearSolver {
    /// Whether a shooting problem of `ndof` unknowns is solved matrix-free.
    pub fn krylov_for(&self, ndof: usize) -> bool {
        match self {
            LinearSolver::Direct => false,
            LinearSolver::Krylov => true,
            LinearSolver::Auto => ndof >= KRYLOV_FROM_DOFS,
        }
    }
}

/// How one orbit is integrated and shot ([P] §3.1, formulation.md §4-5).
#[derive(Clone, Debug, PartialEq)]
pub struct IntegratorOptions {
    /// N_s equal steps per period
    pub steps_per_period: usize,
    /// spectral radius at infinite frequency; 1 = no numerical dissipation (needed for NNMs)
    pub rho_inf: f64,
    /// shoot over half the period (`Shooter`, docs/method.md): needs ρ∞ = 1 and an even N_s
    pub half_period: bool,
    /// threads for the sensitivity columns (1 or 2): the same bits either way
    pub threads: usize,
    pub phase: PhaseCondition,
    /// the orbit is a whirl, a relative equilibrium of a model with an axial symmetry: after a
    /// quarter period it is its start turned a quarter turn about the axis, so it is shot over
    /// T/4 to that image ([`crate::nnm::Shooter`], docs/method.md). Needs the Poincaré phase
    /// condition and steps per period divisible by 4.
    pub whirl: bool,
    pub linear_solver: LinearSolver,
}

impl Default for IntegratorOptions {
    fn default() -> Self {
        IntegratorOptions {
            steps_per_period: 256,
            rho_inf: 1.0,
            half_period: false,
            threads: 1,
            phase: PhaseCondition::Rest,
            whirl: false,
            linear_solver: LinearSolver::Direct,
        }
    }
}

impl IntegratorOptions {
    pub fn validate(&self) -> Result<(), ParamError> {
        within("steps_per_period", self.steps_per_period, MIN_STEPS_PER_PERIOD, MAX_STEPS_PER_PERIOD)?;
        let r = self.rho_inf;
        if !(r.is_finite() && (0.0..=1.0).contains(&r)) {
            return Err(ParamError::new("rho_inf", format!("must be in [0, 1], got {r}")));
        }
        if self.half_period && (r != 1.0 || !self.steps_per_period.is_multiple_of(2)) {
            return Err(ParamError::new("half_period", "needs rho_inf = 1 (a time-reversible step) and an even steps_per_period"));
        }
        if self.half_period && self.phase != PhaseCondition::Rest {
            return Err(ParamError::new("half_period", "needs the rest phase condition (a brake orbit is at rest at 0 and T/2)"));
        }
        if self.whirl && (self.phase != PhaseCondition::Poincare || !self.steps_per_period.is_multiple_of(4)) {
            return Err(ParamError::new("whirl", "needs the poincare phase condition (a whirl is never at rest) and steps_per_period divisible by 4"));
        }
        if self.linear_solver == LinearSolver::Krylov && self.phase != PhaseCondition::Rest {
            return Err(ParamError::new(
                "linear_solver",
                "krylov needs the rest phase condition (a moving start is solved directly; auto chooses direct there)",
            ));
        }
        within("threads", self.threads, 1, 2)
    }
}

/// When a branch ends: the first limit reached stops it (`StopReason`).
#[derive(Clone, Debug, PartialEq)]
pub struct Stops {
    pub max_points: usize,
    pub max_energy_j: Option<f64>,
    pub min_frequency_hz: Option<f64>,
    pub max_frequency_hz: Option<f64>,
    /// the first probe's transverse amplitude, in length scales
    pub max_probe_amplitude: Option<f64>,
}

impl Default for Stops {
    fn default() -> Self {
        Stops { max_points: 400, max_energy_j: None, min_frequency_hz: None, max_frequency_hz: None, max_probe_amplitude: None }
    }
}

impl Stops {
    pub fn validate(&self) -> Result<(), ParamError> {
        within("max_points", self.max_points, 1, MAX_POINTS)?;
        let limits = [
            ("max_energy_j", self.max_energy_j),
            ("min_frequency_hz", self.min_frequency_hz),
            ("max_frequency_hz", self.max_frequency_hz),
            ("max_probe_amplitude", self.max_probe_amplitude),
        ];
        for (field, v) in limits {
            if let Some(v) = v {
                positive(field, v)?;
            }
        }
        if let (Some(lo), Some(hi)) = (self.min_frequency_hz, self.max_frequency_hz)
            && lo >= hi
        {
            return Err(ParamError::new("min_frequency_hz", "must be below max_frequency_hz"));
        }
        Ok(())
    }
}

/// Pseudo-arclength step control and the corrector ([P] §3.2, formulation.md §5.2-5.6).
#[derive(Clone, Debug, PartialEq)]
pub struct ContinuationParams {
    /// first pseudo-arclength step, in scaled units (q̄ / length scale, T / T_linear)
    pub initial_step: f64,
    pub min_step: f64,
    pub max_step: f64,
    /// corrector iterations the step control aims at
    pub target_iterations: usize,
    /// corrector iterations before the step is halved
    pub max_iterations: usize,
    /// relative shooting residual at convergence (formulation.md §5.4)
    pub tolerance: f64,
    /// a Floquet multiplier with |μ| ≤ 1 + this counts as stable
    pub stability_tolerance: f64,
    pub stops: Stops,
}

impl Default for ContinuationParams {
    fn default() -> Self {
        ContinuationParams {
            initial_step: 0.05,
            min_step: 1e-5,
            max_step: 0.5,
            target_iterations: 3,
            max_iterations: 8,
            tolerance: 1e-8,
            stability_tolerance: 1e-5,
            stops: Stops::default(),
        }
    }
}

impl ContinuationParams {
    /// Checks the step control and the corrector; the stops are checked by [`Stops::validate`].
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("initial_step", self.initial_step)?;
        positive("min_step", self.min_step)?;
        positive("max_step", self.max_step)?;
        if !(self.min_step <= self.initial_step && self.initial_step <= self.max_step) {
            return Err(ParamError::new("initial_step", "must lie in [min_step, max_step]"));
        }
        within("target_iterations", self.target_iterations, 1, 20)?;
        within("max_iterations", self.max_iterations, 1, 50)?;
        let t = self.tolerance;
        if !(t.is_finite() && t > 0.0 && t < 1e-2) {
            return Err(ParamError::new("tolerance", format!("must be in (0, 1e-2), got {t}")));
        }
        positive("stability_tolerance", self.stability_tolerance)
    }
}

/// Default energy share of a secondary mode's harmonic from which an orbit counts as inside
/// that interaction's tongue ([`TonguePolicy::share`]).
pub const TONGUE_SHARE: f64 = 0.01;

/// What the continuation does at internal-resonance tongues (`nnm::tongues`,
/// docs/tongues.md): follow them, or jump over some.
#[derive(Clone, Debug, PartialEq)]
pub struct TonguePolicy {
    /// jump over tongues whose harmonic is at least this; `None` follows every tongue
    pub skip_from_harmonic: Option<usize>,
    /// energy share of a secondary mode's harmonic from which an orbit counts as inside that
    /// interaction's tongue (fold labels, tongue skipping)
    pub share: f64,
    /// also jump over tongues whose content lies at harmonics the time step does not resolve
    pub skip_unresolved: bool,
}

impl Default for TonguePolicy {
    fn default() -> Self {
        TonguePolicy { skip_from_harmonic: None, share: TONGUE_SHARE, skip_unresolved: false }
    }
}

impl TonguePolicy {
    pub fn validate(&self) -> Result<(), ParamError> {
        if !(self.share > 0.0 && self.share < 1.0) {
            return Err(ParamError::new("share", format!("must lie in (0, 1), got {}", self.share)));
        }
        if let Some(k) = self.skip_from_harmonic {
            within("skip_from_harmonic", k, 2, 1000)?;
        }
        Ok(())
    }

    /// Whether the run jumps over any tongue (and so must measure what each point holds of them).
    pub fn skips_any(&self) -> bool {
        self.skip_from_harmonic.is_some() || self.skip_unresolved
    }
}

/// The four parameter sets of a run together.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Params {
    pub problem: NnmProblem,
    pub integrator: IntegratorOptions,
    pub continuation: ContinuationParams,
    pub tongues: TonguePolicy,
}

impl Params {
    /// Each set's `validate`, and what they require of one another.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.problem.validate()?;
        self.integrator.validate()?;
        self.continuation.validate()?;
        self.continuation.stops.validate()?;
        self.tongues.validate()?;
        if self.problem.partner_mode.is_some() && self.integrator.phase != PhaseCondition::Poincare {
            return Err(ParamError::new("partner_mode", "a start that is never at rest needs the poincare phase condition"));
        }
        Ok(())
    }
}

fn positive(field: &'static str, v: f64) -> Result<(), ParamError> {
    if v.is_finite() && v > 0.0 { Ok(()) } else { Err(ParamError::new(field, format!("must be a finite number > 0, got {v}"))) }
}

fn within(field: &'static str, v: usize, lo: usize, hi: usize) -> Result<(), ParamError> {
    if (lo..=hi).contains(&v) { Ok(()) } else { Err(ParamError::new(field, format!("must be between {lo} and {hi}, got {v}"))) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_bad_values_name_their_field() {
        NnmProblem::default().validate().unwrap();
        IntegratorOptions::default().validate().unwrap();
        ContinuationParams::default().validate().unwrap();
        Stops::default().validate().unwrap();
        TonguePolicy::default().validate().unwrap();
        let field = |e: ParamError| e.field;
        assert_eq!(field(NnmProblem { mode: 0, ..Default::default() }.validate().unwrap_err()), "mode");
        assert_eq!(field(NnmProblem { probes: vec![1.5], ..Default::default() }.validate().unwrap_err()), "probes");
        assert_eq!(field(IntegratorOptions { rho_inf: 0.9, half_period: true, ..Default::default() }.validate().unwrap_err()), "half_period");
        assert_eq!(field(IntegratorOptions { threads: 3, ..Default::default() }.validate().unwrap_err()), "threads");
        let free = IntegratorOptions { half_period: true, phase: PhaseCondition::Poincare, ..Default::default() };
        assert_eq!(field(free.validate().unwrap_err()), "half_period");
        assert_eq!(field(IntegratorOptions { whirl: true, ..Default::default() }.validate().unwrap_err()), "whirl");
        let odd = IntegratorOptions { whirl: true, phase: PhaseCondition::Poincare, steps_per_period: 66, ..Default::default() };
        assert_eq!(field(odd.validate().unwrap_err()), "whirl");
        assert_eq!(field(NnmProblem { partner_mode: Some(1), ..Default::default() }.validate().unwrap_err()), "partner_mode");
        let whirl = Params { problem: NnmProblem { partner_mode: Some(2), ..Default::default() }, ..Default::default() };
        assert_eq!(field(whirl.validate().unwrap_err()), "partner_mode");
        assert_eq!(field(ContinuationParams { initial_step: 1.0, ..Default::default() }.validate().unwrap_err()), "initial_step");
        assert_eq!(field(ContinuationParams { tolerance: f64::NAN, ..Default::default() }.validate().unwrap_err()), "tolerance");
        let band = Stops { min_frequency_hz: Some(60.0), max_frequency_hz: Some(50.0), ..Default::default() };
        assert_eq!(field(band.validate().unwrap_err()), "min_frequency_hz");
        assert_eq!(field(Stops { max_energy_j: Some(-1.0), ..Default::default() }.validate().unwrap_err()), "max_energy_j");
        assert_eq!(field(TonguePolicy { share: 1.0, ..Default::default() }.validate().unwrap_err()), "share");
        assert_eq!(field(TonguePolicy { skip_from_harmonic: Some(1), ..Default::default() }.validate().unwrap_err()), "skip_from_harmonic");
    }
}

//! Free vibration from a linear mode (`lienm simulate`): the integrator's acceptance harness
//! and a quick look at a structure's nonlinear period before tracing its branch.

use crate::integrate::{self, IntegrateError, Observer, ProbeRecorder, State, Stepper};
use crate::modal::Mode;
use crate::model::Model;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct FreeVibration {
    /// mean time between successive maxima of the modal coordinate
    pub period_s: f64,
    /// 2π/ω of the linear mode
    pub linear_period_s: f64,
    /// period the trapezoidal rule gives a linear oscillator at this step, `π h / atan(ωh/2)`
    pub discrete_linear_period_s: f64,
    pub energy_j: f64,
    /// `(E(t_end) - E(0)) / E(0)` after whole periods: `t_end` is the `periods`-th maximum of
    /// the modal coordinate after the release (the release is one), where the motion has come
    /// back to the phase it started from. Between maxima the trapezoidal rule's bounded
    /// O((ωh)²) energy error oscillates with the motion (see `max_energy_deviation_rel`);
    /// sampled at the same phase it leaves only what accumulates, the drift.
    pub energy_drift_rel: f64,
    /// time of that maximum, s
    pub end_time_s: f64,
    /// largest `|E(t) - E(0)| / E(0)` seen
    pub max_energy_deviation_rel: f64,
    pub periods: usize,
    pub steps_per_period: usize,
    pub newton_iterations_per_step: f64,
    /// output steps the integrator could not take whole and split into substeps
    /// ([`integrate::step_subdivided`]), and the substeps they took
    pub subdivided_steps: usize,
    pub substeps: usize,
    /// converged (sub)steps the energy guard rejected and split ([`Run::step_energy_tol`])
    pub energy_rejected_steps: usize,
    /// substeps of the finest level ([`integrate::MAX_SUBDIVISION`]) kept although they broke
    /// the energy guard: the motion has components even they do not resolve, and
    /// `max_energy_deviation_rel` says what that costs
    pub unresolved_substeps: usize,
    /// per probe station: largest |transverse| and |axial| displacement over the run, m
    pub probes: Vec<ProbeMax>,
}

#[derive(Clone, Debug, Serialize)]
pub struct ProbeMax {
    pub x_over_length: f64,
    pub transverse_m: f64,
    pub axial_m: f64,
}

/// Scale factor that makes the largest transverse component of `phi` (in or out of the
/// reference plane) equal to `amplitude`.
pub fn transverse_scale(model: &dyn Model, phi: &[f64], amplitude: f64) -> f64 {
    let roles = model.dof_roles();
    let m = phi.iter().zip(&roles).filter(|(_, r)| r.is_transverse()).fold(0.0f64, |m, (p, _)| m.max(p.abs()));
    amplitude / m
}

struct Tracker<'a> {
    model: &'a dyn Model,
    mphi: Vec<f64>,
    e0: f64,
    max_dev: f64,
    last_rate: f64,
    /// η̈ = φᵀ M v̇ at the previous step
    last_accel: f64,
    maxima: Vec<f64>,
    /// energy interpolated at each maximum
    maxima_energy: Vec<f64>,
    /// energies of the last three states (oldest first)
    last_e: [f64; 3],
    h: f64,
    /// a sign change of η̇ sooner than this after the last maximum is not one (s)
    dead_time: f64,
}

impl Observer for Tracker<'_> {
    fn observe(&mut self, step: usize, t: f64, s: &State) {
        let e = integrate::energy(self.model, s);
        if step == 0 {
            self.e0 = e;
            self.last_e = [e; 3];
        }
        self.last_e = [self.last_e[1], self.last_e[2], e];
        self.max_dev = self.max_dev.max(((e - self.e0) / self.e0).abs());
        // η̇ = φᵀ M v: a + to - sign change is a maximum of the modal coordinate
        let rate: f64 = self.mphi.iter().zip(&s.v).map(|(a, b)| a * b).sum();
        let accel: f64 = self.mphi.iter().zip(&s.vdot).map(|(a, b)| a * b).sum();
        if step == 0 {
            self.maxima.push(0.0);
            self.maxima_energy.push(e);
        } else if self.last_rate > 0.0 && rate <= 0.0 && t - self.maxima[self.maxima.len() - 1] > self.dead_time {
            // root of the cubic Hermite interpolant of η̇ on the step (linear interpolation
            // would err by O(h²), the size of the trapezoidal period error being measured)
            let (r0, r1, d0, d1) = (self.last_rate, rate, self.h * self.last_accel, self.h * accel);
            let p = |u: f64| {
                let (u2, u3) = (u * u, u * u * u);
                (2.0 * u3 - 3.0 * u2 + 1.0) * r0 + (u3 - 2.0 * u2 + u) * d0 + (-2.0 * u3 + 3.0 * u2) * r1 + (u3 - u2) * d1
            };
            let (mut lo, mut hi) = (0.0, 1.0);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if p(mid) > 0.0 { lo = mid } else { hi = mid }
            }
            let u = 0.5 * (lo + hi);
            self.maxima.push(t - self.h + u * self.h);
            // E at the root: parabola through the last three energies (steps -2, -1, 0 in
            // units of h), at s = u - 1 (error O(h³) of an energy oscillating at 2ω)
            let [e2, e1, e0] = self.last_e;
            let x = u - 1.0;
            self.maxima_energy.push(e0 + x * (e0 - e2) / 2.0 + x * x * (e0 - 2.0 * e1 + e2) / 2.0);
        }
        self.last_rate = rate;
        self.last_accel = accel;
    }
}

/// Integrates `periods` periods of free vibration from mode `mode`, released at rest with its
/// largest transverse displacement equal to `amplitude_m`, with `steps_per_period` steps per
/// linear period. The run ends at the `periods`-th maximum of the modal coordinate (the
/// nonlinear period differs from the linear one), or after twice the linear duration.
pub fn free_vibration(
    model: &dyn Model,
    mode: &Mode,
    amplitude_m: f64,
    periods: usize,
    steps_per_period: usize,
    rho_inf: f64,
) -> Result<FreeVibration, IntegrateError> {
    free_vibration_with_probes(model, mode, amplitude_m, periods, steps_per_period, rho_inf, &[])
}

/// [`free_vibration`], also recording the largest displacements at `stations` (x/L).
pub fn free_vibration_with_probes(
    model: &dyn Model,
    mode: &Mode,
    amplitude_m: f64,
    periods: usize,
    steps_per_period: usize,
    rho_inf: f64,
    stations: &[f64],
) -> Result<FreeVibration, IntegrateError> {
    let q0 = model.displaced(&mode.shape, transverse_scale(model, &mode.shape, amplitude_m));
    free_vibration_from(model, &q0, mode, &Run::new(periods, steps_per_period, rho_inf), stations)
}

/// How long and how finely a free vibration is integrated.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Run {
    /// periods of the modal coordinate to follow
    pub periods: usize,
    /// steps per linear period of `mode`
    pub steps_per_period: usize,
    pub rho_inf: f64,
    /// largest change of the total energy one output step may make, relative to the energy at
    /// the release; a step that makes more is split ([`integrate::step_subdivided`]). `None`:
    /// steps are split only when they fail.
    pub step_energy_tol: Option<f64>,
}

impl Run {
    /// [`Run::step_energy_tol`] by default: 1e-3 of the release energy per step. A motion the
    /// step resolves changes the energy by `O((ωh)³)` per step (about 1e-6 at 256 steps per
    /// period), and even the stiff shear content of a clamped-clamped beam released from its
    /// scaled mode at one thickness stays below it (the guard leaves that run's bits as they
    /// are); a stiff wave stepped at `ωh ≫ 1` changes the energy by a good part of its own per
    /// step. Tighter is not better: a split step changes the step size, which costs the scheme
    /// its second order for that step, so 1e-4 already makes the same clamped-clamped run's
    /// energy error three times larger.
    pub const STEP_ENERGY_TOL: f64 = 1e-3;

    pub fn new(periods: usize, steps_per_period: usize, rho_inf: f64) -> Run {
        Run { periods, steps_per_period, rho_inf, step_energy_tol: Some(Run::STEP_ENERGY_TOL) }
    }
}

/// Free vibration released at rest from `q0`, measured by linear mode `mode`'s coordinate:
/// the run ends at its `periods`-th maximum, or after twice the linear duration. A maximum is
/// a + to - sign change of `η̇ = φᵀ M v` at least half a linear period after the last one: the
/// stiff waves of a violent release ripple η̇ and would otherwise count as maxima (the NNM's
/// own period stays within a factor 2 of the linear one on every branch lienm traces).
pub fn free_vibration_from(model: &dyn Model, q0: &[f64], mode: &Mode, run: &Run, stations: &[f64]) -> Result<FreeVibration, IntegrateError> {
    let Run { periods, steps_per_period, rho_inf, step_energy_tol } = *run;
    let n = model.ndof();
    let t_lin = 2.0 * std::f64::consts::PI / mode.omega;
    let h = t_lin / steps_per_period as f64;
    let mut mphi = vec![0.0; n];
    model.mass().mul_t_vec_add(1.0, &mode.shape, &mut mphi);
    let mut tracker = Tracker {
        model,
        mphi,
        e0: 0.0,
        max_dev: 0.0,
        last_rate: 0.0,
        last_accel: 0.0,
        maxima: Vec::new(),
        maxima_energy: Vec::new(),
        last_e: [0.0; 3],
        h,
        dead_time: 0.5 * t_lin,
    };
    let mut st = Stepper::new(model, rho_inf);
    let mut probes = ProbeRecorder::new(model, stations.to_vec());
    // the integrator's driver runs a fixed number of steps; this harness stops at a phase
    let max_steps = 2 * periods * steps_per_period;
    let fail = |step, source| IntegrateError::Step { step, steps: max_steps, source };
    let mut s = st.initial_state(q0, &vec![0.0; n]).map_err(|e| fail(0, e))?;
    tracker.observe(0, 0.0, &s);
    probes.observe(0, 0.0, &s);
    let (mut newton, mut k, mut subdivided, mut substeps, mut rejected, mut unresolved) = (0usize, 0usize, 0usize, 0usize, 0usize, 0usize);
    let mut rule = integrate::Subdivision { energy_guard: step_energy_tol.map(|tol| tol * tracker.e0.abs()), start_depth: 0 };
    while k < max_steps && tracker.maxima.len() <= periods {
        k += 1;
        let taken = integrate::step_subdivided(&mut st, &mut s, h, &rule).map_err(|(substeps, source)| IntegrateError::Subdivided {
            step: k,
            steps: max_steps,
            time_s: (k - 1) as f64 * h,
            substeps,
            source,
        })?;
        newton += taken.newton_iterations;
        rejected += taken.energy_rejected;
        unresolved += taken.over_guard;
        rule.follow(&taken);
        if taken.taken > 1 {
            (subdivided, substeps) = (subdivided + 1, substeps + taken.taken);
        }
        tracker.observe(k, k as f64 * h, &s);
        probes.observe(k, k as f64 * h, &s);
    }
    let mx = &tracker.maxima;
    let done = mx.len() > periods;
    let (period, t_end, e_end) =
        if done { (mx[periods] / periods as f64, mx[periods], tracker.maxima_energy[periods]) } else { (f64::NAN, k as f64 * h, integrate::energy(model, &s)) };
    Ok(FreeVibration {
        period_s: period,
        linear_period_s: t_lin,
        discrete_linear_period_s: std::f64::consts::PI * h / (mode.omega * h / 2.0).atan(),
        energy_j: tracker.e0,
        energy_drift_rel: (e_end - tracker.e0) / tracker.e0,
        end_time_s: t_end,
        max_energy_deviation_rel: tracker.max_dev,
        periods,
        steps_per_period,
        newton_iterations_per_step: newton as f64 / k.max(1) as f64,
        subdivided_steps: subdivided,
        substeps,
        energy_rejected_steps: rejected,
        unresolved_substeps: unresolved,
        probes: probes.stations.iter().zip(&probes.max).map(|(x, m)| ProbeMax { x_over_length: *x, transverse_m: m.0, axial_m: m.1 }).collect(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::job::{JobSpec, build};

    fn cantilever(steps: usize) -> (Box<dyn Model>, Mode) {
        let mut spec = JobSpec::from_json(include_str!("../jobs/cantilever-nnm1-se2.json")).unwrap();
        spec.integration.steps_per_period = steps;
        let model = build::model(&spec).unwrap();
        let mode = crate::modal::linear_modes(model.as_ref()).unwrap().swap_remove(0);
        (model, mode)
    }

    fn released_from_mode(model: &dyn Model, mode: &Mode, amplitude: f64, run: &Run) -> Result<FreeVibration, IntegrateError> {
        let q0 = model.displaced(&mode.shape, transverse_scale(model, &mode.shape, amplitude));
        free_vibration_from(model, &q0, mode, run, &[])
    }

    /// Released from its linear mode at 5 thicknesses (256 steps per period, no energy
    /// guard), the cantilever has steps that neither Newton iteration solves whole; split into
    /// halves they go through, and the motion runs its period. The split steps are counted.
    #[test]
    fn steps_the_integrator_cannot_take_whole_are_subdivided() {
        let (model, mode) = cantilever(256);
        let run = Run { step_energy_tol: None, ..Run::new(1, 256, 1.0) };
        let r = released_from_mode(model.as_ref(), &mode, 0.05, &run).unwrap();
        assert!(r.subdivided_steps > 0 && r.substeps >= 2 * r.subdivided_steps, "{} steps split into {}", r.subdivided_steps, r.substeps);
        assert_eq!(r.energy_rejected_steps, 0);
        assert!(r.max_energy_deviation_rel.is_finite());
        // each split step took at least two substeps and at most 2^MAX_SUBDIVISION
        assert!(r.substeps <= r.subdivided_steps << integrate::MAX_SUBDIVISION);
    }

    /// The same release at 512 steps per period: the scaled mode stretches the beam (97 % of
    /// its 30 J is axial), and the waves of that stretch, stepped at ωh ≫ 1, pump energy into
    /// the motion until a step fails even split 64 times, in the second period. The energy
    /// guard splits the steps that jump, and the energy stays within 5e-3 (measured over six
    /// periods: 5.0e-3).
    #[test]
    fn the_energy_guard_keeps_a_violent_release_bounded() {
        let (model, mode) = cantilever(512);
        let free = Run { step_energy_tol: None, ..Run::new(2, 512, 1.0) };
        match released_from_mode(model.as_ref(), &mode, 0.05, &free) {
            Err(IntegrateError::Subdivided { .. }) => {}
            Err(e) => panic!("unguarded: {e}"),
            Ok(r) => assert!(r.max_energy_deviation_rel > 0.5, "unguarded: {:e}", r.max_energy_deviation_rel),
        }
        let guarded = released_from_mode(model.as_ref(), &mode, 0.05, &Run::new(2, 512, 1.0)).unwrap();
        assert!(guarded.max_energy_deviation_rel < 5e-3, "guarded: {:e}", guarded.max_energy_deviation_rel);
        assert!(guarded.energy_rejected_steps > 0 && guarded.subdivided_steps > 0);
        // two periods of the modal coordinate, not two ripples of the axial waves on it
        assert!(guarded.period_s > 0.5 * guarded.linear_period_s, "period {} s", guarded.period_s);
    }

    /// At 20 thicknesses the scaled mode holds 7.4 kJ, 99.7 % of it axial: without the guard
    /// a step fails even split 64 times. With it the motion completes, and says that its
    /// finest substeps still do not resolve the waves, and what that costs.
    #[test]
    fn a_release_at_twenty_thicknesses_completes_and_says_what_it_did_not_resolve() {
        let (model, mode) = cantilever(512);
        let r = released_from_mode(model.as_ref(), &mode, 0.2, &Run::new(1, 512, 1.0)).unwrap();
        assert!(r.period_s.is_finite() && r.max_energy_deviation_rel.is_finite());
        assert!(r.subdivided_steps > 0 && r.unresolved_substeps > 0);
        assert!(r.max_energy_deviation_rel < 0.5, "{:e}", r.max_energy_deviation_rel);
    }

    /// A subdivided step is the same arithmetic as its substeps taken one by one.
    #[test]
    fn a_split_step_equals_its_halves_taken_in_turn() {
        let spec = JobSpec::from_json(include_str!("../jobs/cantilever-nnm1-se2.json")).unwrap();
        let model = build::model(&spec).unwrap();
        let m = model.as_ref();
        let modes = crate::modal::linear_modes(m).unwrap();
        let q0 = m.displaced(&modes[0].shape, transverse_scale(m, &modes[0].shape, 0.05));
        let h = 2.0 * std::f64::consts::PI / modes[0].omega / 256.0;
        let mut st = Stepper::new(m, 1.0);
        let mut s = st.initial_state(&q0, &vec![0.0; m.ndof()]).unwrap();
        // the first step that fails whole
        let mut trial = s.clone();
        while st.step(&mut trial, h).is_ok() {
            s = trial.clone();
        }
        let mut split = s.clone();
        let taken = integrate::step_subdivided(&mut Stepper::new(m, 1.0), &mut split, h, &integrate::Subdivision::default()).unwrap();
        assert!(taken.taken >= 2);
        if taken.taken == 2 {
            let mut by_hand = s.clone();
            let mut st2 = Stepper::new(m, 1.0);
            st2.step(&mut by_hand, 0.5 * h).unwrap();
            st2.step(&mut by_hand, 0.5 * h).unwrap();
            assert_eq!(by_hand, split);
        }
    }
}

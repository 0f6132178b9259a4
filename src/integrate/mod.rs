//! Time integration: the Lie group generalised-alpha step ([`gen_alpha`]), its direct
//! differentiation ([`sensitivity`]), and the driver that integrates one orbit of N_s equal
//! steps, optionally with sensitivities, reporting each state to an [`Observer`].

pub mod gen_alpha;
pub mod sensitivity;
pub mod tape;

pub use gen_alpha::{GenAlpha, NewtonControl, State, StepError, Stepper};
pub use sensitivity::{Columns, Sensitivity};
pub use tape::Tape;

/// Sees every state of an integration (step 0 = initial state); may ask to stop.
pub trait Observer {
    fn observe(&mut self, step: usize, t: f64, state: &State);
    /// Checked between steps: true stops the integration with [`IntegrateError::Cancelled`].
    fn cancelled(&self) -> bool {
        false
    }
}

/// An observer that records nothing.
pub struct Silent;

impl Observer for Silent {
    fn observe(&mut self, _: usize, _: f64, _: &State) {}
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IntegrateError {
    #[error("step {step} of {steps} failed: {source}")]
    Step { step: usize, steps: usize, source: StepError },
    /// a step that failed whole and in [`MAX_SUBDIVISION`] levels of halves
    #[error(
        "step {step} of {steps} (t = {time_s:.6e} s) failed even when split into {substeps} substeps: {source}; \
         the motion is too violent for this time step: use more steps per period, or a gentler release"
    )]
    Subdivided { step: usize, steps: usize, time_s: f64, substeps: usize, source: StepError },
    #[error("cancelled")]
    Cancelled,
}

/// Levels of halving [`step_subdivided`] may use: a step of h is tried whole, then as 2, 4,
/// ... up to 2^6 = 64 substeps. The stiff components that make a step fail (shear and axial
/// modes a violent release excites) are resolved once the substep is a few times below their
/// period; 64 puts 256 steps per period at 16384 substeps per period, past any mode a 30-element
/// beam has in its lowest few hundred.
pub const MAX_SUBDIVISION: u32 = 6;

/// What [`step_subdivided`] took to advance one output step.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Substeps {
    /// steps actually taken (1: the step succeeded whole)
    pub taken: usize,
    /// Newton iterations summed over them (rejected steps included)
    pub newton_iterations: usize,
    /// converged (sub)steps rejected by the energy guard and split
    pub energy_rejected: usize,
    /// deepest level of halving used (0: whole)
    pub deepest: u32,
    /// substeps at the last level kept although they change the energy by more than the guard
    pub over_guard: usize,
}

/// When [`step_subdivided`] splits a step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Subdivision {
    /// a converged step of `h` that changes the total energy by more than this (J) is split
    /// too; a substep of `h/2^k` is allowed `1/2^k` of it
    pub energy_guard: Option<f64>,
    /// levels of halving to take without trying the coarser steps first: a violent motion
    /// that needed level k at one step needs about as much at the next, and every rejected
    /// coarser attempt costs a converged Newton solve. [`Subdivision::follow`] sets it.
    pub start_depth: u32,
}

impl Subdivision {
    /// After a step that needed `taken.deepest` levels, start the next one level coarser, so
    /// that the depth comes back up as the motion calms.
    pub fn follow(&mut self, taken: &Substeps) {
        self.start_depth = taken.deepest.saturating_sub(1);
    }
}

/// Advances `s` by `h`; a step the time integrator cannot solve (its simplified and its damped
/// Newton iteration both fail) is replaced by two of `h/2`, recursively, up to
/// [`MAX_SUBDIVISION`] levels. On error `s` is unchanged and the error is the last failed
/// (smallest) step's. For free motion (`lienm simulate`): continuation keeps its own rule, a
/// failed integration halves the arclength step, and never subdivides (the sensitivities are
/// those of N equal steps).
///
/// With an energy guard ([`Subdivision::energy_guard`]) a step that converges but changes the
/// total energy by too much is split as well. The semi-discrete beam conserves energy, and the
/// trapezoidal rule's error on a resolved motion is bounded and oscillates by `O((ωh)³) E` per
/// step; a jump far above that is a stiff component (the axial and shear waves a violent
/// release excites) stepped at `ωh ≫ 1`, where the nonlinear scheme can pump energy into it
/// without bound. At the last level the step is kept whatever its energy change: the guard buys
/// accuracy, it never stops a motion.
pub fn step_subdivided(st: &mut Stepper, s: &mut State, h: f64, rule: &Subdivision) -> Result<Substeps, (usize, StepError)> {
    let guard = rule.energy_guard.map(|de| (energy(st.model, s), de));
    subdivide(st, s, h, 0, guard, rule.start_depth.min(MAX_SUBDIVISION))
}

/// `guard`: energy at the start of this (sub)step and the change it is allowed; levels above
/// `start` are split without a try.
fn subdivide(st: &mut Stepper, s: &mut State, h: f64, depth: u32, guard: Option<(f64, f64)>, start: u32) -> Result<Substeps, (usize, StepError)> {
    let (mut rejected, mut energy_rejected) = (0, 0);
    if depth >= start {
        // a failed step leaves `s` as it was; a rejected converged one must be undone
        let before = guard.is_some().then(|| s.clone());
        match st.step(s, h) {
            Ok(()) => {
                let over = guard.is_some_and(|(e0, de)| (energy(st.model, s) - e0).abs() > de);
                if !over || depth == MAX_SUBDIVISION {
                    let over_guard = usize::from(over);
                    return Ok(Substeps { taken: 1, newton_iterations: st.newton_iterations, energy_rejected: 0, deepest: depth, over_guard });
                }
                (rejected, energy_rejected) = (st.newton_iterations, 1);
                *s = before.expect("a guard keeps the start");
            }
            Err(e) if depth == MAX_SUBDIVISION => return Err((1 << depth, e)),
            Err(_) => {}
        }
    }
    // on a copy: if the second half fails, `s` must be left at the start of the step
    let mut trial = s.clone();
    let half = guard.map(|(e0, de)| (e0, 0.5 * de));
    let a = subdivide(st, &mut trial, 0.5 * h, depth + 1, half, start)?;
    let mid = half.map(|(_, de)| (energy(st.model, &trial), de));
    let b = subdivide(st, &mut trial, 0.5 * h, depth + 1, mid, start)?;
    *s = trial;
    Ok(Substeps {
        taken: a.taken + b.taken,
        newton_iterations: rejected + a.newton_iterations + b.newton_iterations,
        energy_rejected: energy_rejected + a.energy_rejected + b.energy_rejected,
        deepest: a.deepest.max(b.deepest),
        over_guard: a.over_guard + b.over_guard,
    })
}

/// End of an integration.
#[derive(Clone, Debug)]
pub struct Orbit {
    pub end: State,
    pub sensitivity: Option<Sensitivity>,
    /// Newton iterations summed over the steps
    pub newton_iterations: usize,
}

/// Integrates `steps` equal steps of `h = duration/steps` from `(q0, v0)`. With `sens =
/// Some((columns, q̄))` it also propagates the derivatives for `q0 = q_base exp(q̄)`, where the
/// period column is the derivative with respect to `duration` at fixed N_s.
pub fn integrate(
    st: &mut Stepper,
    q0: &[f64],
    v0: &[f64],
    duration: f64,
    steps: usize,
    sens: Option<(Columns, &[f64])>,
    observer: &mut dyn Observer,
) -> Result<Orbit, IntegrateError> {
    let h = duration / steps as f64;
    let fail = |step, source| IntegrateError::Step { step, steps, source };
    let mut s = st.initial_state(q0, v0).map_err(|e| fail(0, e))?;
    let damped_before = st.damped_steps;
    st.keep_linearisation = sens.is_some();
    let mut sensitivity = match sens {
        Some((cols, qbar)) => Some(Sensitivity::start(st, &s, qbar, cols).map_err(|e| fail(0, e))?),
        None => None,
    };
    observer.observe(0, 0.0, &s);
    let mut newton = 0;
    match sensitivity.as_mut() {
        Some(sv) if st.threads >= 2 => newton = two_threads(st, &mut s, sv, h, steps, observer)?,
        _ => {
            for k in 1..=steps {
                if observer.cancelled() {
                    return Err(IntegrateError::Cancelled);
                }
                st.step(&mut s, h).map_err(|e| fail(k, e))?;
                newton += st.newton_iterations;
                if let Some(sv) = sensitivity.as_mut() {
                    sv.propagate(st, &s, h, steps);
                }
                observer.observe(k, k as f64 * h, &s);
            }
        }
    }
    if let Some(sv) = sensitivity.as_mut() {
        sv.finish();
    }
    if st.damped_steps > damped_before {
        tracing::debug!(steps = st.damped_steps - damped_before, of = steps, "integration: damped fallback solved steps");
    }
    Ok(Orbit { end: s, sensitivity, newton_iterations: newton })
}

/// Integrates like [`integrate`] with sensitivities, but records each step's linearisation on
/// `tape` instead of propagating columns ([`Tape::apply`] propagates directions afterwards).
/// The steps are those of [`integrate`] with sensitivities, bit for bit (the stepper keeps its
/// linearisation at every converged state either way).
#[allow(clippy::too_many_arguments)]
pub fn integrate_taped(
    st: &mut Stepper,
    q0: &[f64],
    v0: &[f64],
    duration: f64,
    steps: usize,
    qbar: &[f64],
    tape: &mut Tape,
    observer: &mut dyn Observer,
) -> Result<Orbit, IntegrateError> {
    let h = duration / steps as f64;
    let fail = |step, source| IntegrateError::Step { step, steps, source };
    let mut s = st.initial_state(q0, v0).map_err(|e| fail(0, e))?;
    st.keep_linearisation = true;
    tape.begin(st, &s, qbar, h).map_err(|e| fail(0, e))?;
    observer.observe(0, 0.0, &s);
    let mut newton = 0;
    for k in 1..=steps {
        if observer.cancelled() {
            return Err(IntegrateError::Cancelled);
        }
        st.step(&mut s, h).map_err(|e| fail(k, e))?;
        newton += st.newton_iterations;
        tape.push(st, &s);
        observer.observe(k, k as f64 * h, &s);
    }
    Ok(Orbit { end: s, sensitivity: None, newton_iterations: newton })
}

/// Snapshots in flight between the stepping thread and the helper: the stepper may run this
/// many steps ahead of the helper's half of the columns.
const IN_FLIGHT: usize = 3;

/// The steps of [`integrate`] with the sensitivity chunks split over two threads. This thread
/// steps and propagates the first half; a scoped helper propagates the second half from a
/// snapshot of each step's linearisation, received over a channel (and sent back for reuse).
/// Every chunk goes through the same arithmetic as on one thread: the bits are identical.
fn two_threads(st: &mut Stepper, s: &mut State, sv: &mut Sensitivity, h: f64, steps: usize, observer: &mut dyn Observer) -> Result<usize, IntegrateError> {
    use sensitivity::{Linearisation, Snapshot, propagate_chunks};
    use std::sync::mpsc;
    let fail = |step, source| IntegrateError::Step { step, steps, source };
    let (mine, theirs, work, per) = sv.halves();
    let mut their_work = work.clone();
    std::thread::scope(|scope| {
        let (to_helper, from_main) = mpsc::sync_channel::<Box<Snapshot>>(IN_FLIGHT);
        let (to_main, from_helper) = mpsc::channel::<Box<Snapshot>>();
        let helper = scope.spawn(move || {
            for snap in from_main {
                propagate_chunks(theirs, &mut their_work, &snap.view(), h, steps, per);
                if to_main.send(snap).is_err() {
                    break;
                }
            }
        });
        let mut made = 0;
        let mut newton = 0;
        let mut run = || -> Result<(), IntegrateError> {
            for k in 1..=steps {
                if observer.cancelled() {
                    return Err(IntegrateError::Cancelled);
                }
                st.step(s, h).map_err(|e| fail(k, e))?;
                newton += st.newton_iterations;
                let snap = match from_helper.try_recv() {
                    Ok(mut snap) => {
                        snap.capture(st, s);
                        snap
                    }
                    Err(_) if made < IN_FLIGHT => {
                        made += 1;
                        Box::new(Snapshot::new(st, s))
                    }
                    Err(_) => {
                        let mut snap = from_helper.recv().expect("the helper returns every snapshot");
                        snap.capture(st, s);
                        snap
                    }
                };
                to_helper.send(snap).expect("the helper runs until the channel closes");
                propagate_chunks(mine, work, &Linearisation::of(st, s), h, steps, per);
                observer.observe(k, k as f64 * h, s);
            }
            Ok(())
        };
        let result = run();
        drop(to_helper);
        helper.join().expect("sensitivity helper thread");
        result.map(|()| newton)
    })
}

/// Total energy `½ vᵀ M v + W(q)` (conserved by the semi-discrete system).
pub fn energy(model: &dyn crate::model::Model, s: &State) -> f64 {
    model.kinetic_energy(&s.v) + model.strain_energy(&s.q)
}

#[cfg(test)]
mod tests;

/// Records, without storing states, the largest |transverse| and |axial| displacement of the
/// reference line at each probe station (global y and x, from the reference position).
pub struct ProbeRecorder<'a> {
    pub model: &'a dyn crate::model::Model,
    pub stations: Vec<f64>,
    /// per station: (max |dy|, max |dx|) in m
    pub max: Vec<(f64, f64)>,
}

impl<'a> ProbeRecorder<'a> {
    pub fn new(model: &'a dyn crate::model::Model, stations: Vec<f64>) -> Self {
        let max = vec![(0.0, 0.0); stations.len()];
        ProbeRecorder { model, stations, max }
    }
}

impl Observer for ProbeRecorder<'_> {
    fn observe(&mut self, _: usize, _: f64, s: &State) {
        for (st, m) in self.stations.iter().zip(self.max.iter_mut()) {
            let d = self.model.displacement_at(&s.q, *st);
            m.0 = m.0.max(d[1].abs());
            m.1 = m.1.max(d[0].abs());
        }
    }
}

/// Two observers in one.
pub struct Both<'a, 'b>(pub &'a mut dyn Observer, pub &'b mut dyn Observer);

impl Observer for Both<'_, '_> {
    fn observe(&mut self, step: usize, t: f64, s: &State) {
        self.0.observe(step, t, s);
        self.1.observe(step, t, s);
    }
    fn cancelled(&self) -> bool {
        self.0.cancelled() || self.1.cancelled()
    }
}

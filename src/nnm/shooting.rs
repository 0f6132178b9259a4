//! Shooting on the Lie group ([P] §3.2, formulation.md §5.1, §5.4).
//!
//! Unknowns `X = [q̄; v(0)]`, `q(0) = q_base ∘ exp(q̄)`; the phase condition `v(0) = 0` ([P] (31))
//! is imposed exactly by eliminating the velocity unknowns, so the corrector works on `(q̄, T)`:
//! n + 1 unknowns, and only the n + 1 corresponding sensitivity columns are propagated.
//! Periodicity is measured by the log map ([P] (40)):
//! `ψ = [log(q(0)^{-1} q(T)); v(T) - v(0)]`, with the exact Jacobian
//! `∂ψ/∂(q̄, T) = [T^{-1}(e) Q_N - T^{-1}(-e) Q_0; V_N]`, `e = log(q(0)^{-1} q(T))`.
//!
//! With [`PhaseCondition::Poincare`] the start velocity is an unknown too: `X = [q̄; v̄]`,
//! `v(0) = v_base + v̄`, and `∂ψ/∂v̄ = [T^{-1}(e) Q_N^v; V_N^v - I]` from the velocity columns; the
//! time shift is then fixed by a row of the corrector ([`Shooter::phase_rows`]).
//!
//! A whirl (`IntegratorOptions::whirl`) is a relative equilibrium of a model with an axial
//! symmetry `S_θ` ([`Model::turn`]): `x(t) = S_{2πt/T} x(0)`. It is shot over a quarter period
//! to its start's quarter-turned image, `ψ = [log((S q(0))^{-1} q(T/4)); v(T/4) - Ad_r v(0)]`,
//! whose Jacobian has `Ad_r Q_0`, `Ad_r V_0` where the plain one has `Q_0`, `V_0`. This also
//! singles the circular whirl out of the family of elliptic orbits its degenerate linear
//! modes span (all periodic in the linear limit, which makes the full-period system nearly
//! singular there). The monodromy is `(A Φ_{T/4})^4`, `A = Ad_r^{-1}` on every block.
//!
//! Half-period shooting (`IntegratorOptions::half_period`, docs/method.md): the ρ∞ = 1 step is time-reversible
//! (`integrate::tests::the_trapezoidal_step_is_time_reversible`), so an orbit at rest at t = 0
//! is periodic exactly when it is at rest again at T/2 (a brake orbit: the second half retraces
//! the first backwards). Then `ψ = v(T/2)` (n rows, Jacobian `V_{N/2}`), every integration is
//! N/2 steps, and the monodromy follows from the half-period one by reversibility,
//! `Φ_T = R Φ_{T/2}^{-1} R Φ_{T/2}`, `R = diag(I, -I)`.

use super::params::{IntegratorOptions, PhaseCondition};
use crate::integrate::{self, Columns, IntegrateError, Observer, Orbit, Sensitivity, Stepper, Tape};
use crate::model::{Model, NodalBlocks, NodalOp};

/// Everything a shooting evaluation returns.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// `q(0)` (configuration)
    pub q0: Vec<f64>,
    /// `v(0)` (zero at rest)
    pub v0: Vec<f64>,
    /// residual `[e; v(T) - v(0)]`, 2n, or `v(T/2)`, n, for half-period shooting
    pub psi: Vec<f64>,
    /// `∂ψ/∂(X, T)`, column-major `psi.len() x (unknowns + 1)` (when asked)
    pub jacobian: Option<Vec<f64>>,
    pub orbit: Orbit,
}

/// A shooting problem on one model: the integrator and how it shoots ([`IntegratorOptions`]).
pub struct Shooter<'m> {
    pub model: &'m dyn Model,
    pub stepper: Stepper<'m>,
    pub options: IntegratorOptions,
    /// the steps of the last [`Self::evaluate_taped`] (matrix-free shooting)
    tape: Tape,
    /// per dof, what turns it into a length: 1 for a translation, [`Model::rotation_length`]
    /// for a rotation; the residual's norms, the unknowns' scales and the rows' weights use it
    pub dof_weight: Vec<f64>,
    /// the signs of the model's half turn ([`Model::half_turn`]) for half-period shooting
    half_turn: Option<Vec<f64>>,
    /// the orbit last taped for its monodromy is its own half turn at T/2
    /// ([`Self::half_map_apply`])
    mirrored: bool,
    /// the last tape holds the whole period (else the shooting span)
    taped_period: bool,
}

/// What [`Shooter::evaluate_taped`] records.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TapeSpan {
    /// the shooting span: half the period for half-period shooting
    Shooting,
    /// the whole period, for the monodromy `Φ` ([`Shooter::monodromy_apply`])
    Period,
    /// what a converged orbit's matrix-free finishing needs: for half-period shooting the first
    /// half when the orbit is its own half turn at T/2 (its monodromy is then the square of the
    /// half-period map, [`Shooter::half_map_apply`]), else the whole period
    Monodromy,
}

/// An orbit is its own half turn half a period on when `q(T/2)` and `S q(0)` differ by at most
/// this fraction of `q(0)`'s distance from the reference (rotations weighed as lengths). The
/// corrector leaves a gap of the order of its tolerance (1e-8); an orbit off the symmetry (past a
/// bifurcation that breaks it) is off by the size of its asymmetric part.
const MIRROR_GAP: f64 = 1e-6;

/// The shooting Jacobian of one taped evaluation as an operator ([`Shooter::jvp`]): the
/// nodal maps of its start `q̄` and end `e`, and `∂ψ/∂T` once propagated.
pub struct ShotOperator {
    t_qbar: NodalBlocks,
    ti_e: NodalBlocks,
    ti_me: NodalBlocks,
    /// `∂ψ/∂T` (propagated with the first direction)
    period_column: Option<Vec<f64>>,
    /// directions propagated so far
    pub directions: usize,
    /// steps of the shooting span (half the recording of a whole period for half periods)
    span: usize,
}

impl<'m> Shooter<'m> {
    /// The shooter of `model` with `options` (validated by the caller:
    /// [`IntegratorOptions::validate`]).
    pub fn new(model: &'m dyn Model, options: &IntegratorOptions) -> Self {
        let mut stepper = Stepper::new(model, options.rho_inf);
        stepper.threads = options.threads;
        let mut tape = Tape::new(model.ndof(), model.is_vector_space());
        tape.threads = options.threads;
        let rotation = model.rotation_length();
        let dof_weight = model.dof_roles().iter().map(|r| if r.is_translation() { 1.0 } else { rotation }).collect();
        let half_turn = if options.half_period { model.half_turn() } else { None };
        Shooter { model, stepper, options: options.clone(), tape, dof_weight, half_turn, mirrored: false, taped_period: false }
    }

    /// Whether the corrector solves matrix-free ([`super::LinearSolver`]): asked for, and a
    /// start from rest (a moving start is always solved directly).
    pub fn krylov(&self) -> bool {
        self.options.linear_solver.krylov_for(self.model.ndof()) && !self.moving_start() && !self.options.whirl
    }

    /// [`Self::evaluate`] from rest without sensitivity columns, the steps' linearisations
    /// recorded for [`Self::jvp`] instead; the residual is the direct evaluation's bit for bit.
    /// With [`TapeSpan::Period`], half-period shooting integrates (and records) the whole period
    /// all the same, for the matrix-free monodromy ([`Self::monodromy_apply`]): its residual is
    /// then `v` at the half-period step of the same integration (the same steps, the same bits).
    /// With [`TapeSpan::Monodromy`] it records the first half, and the whole period only when
    /// the orbit is not its own half turn at T/2; the observer then sees the first half alone
    /// (by reversibility the second retraces it).
    pub fn evaluate_taped(
        &mut self,
        q_base: &[f64],
        x: &[f64],
        period: f64,
        span: TapeSpan,
        observer: &mut dyn Observer,
    ) -> Result<Evaluation, IntegrateError> {
        assert!(!self.moving_start() && !self.options.whirl, "matrix-free shooting starts from rest");
        let model = self.model;
        let n = model.ndof();
        let qbar = &x[..n];
        let mut q0 = vec![0.0; model.config_len()];
        model.retract(q_base, qbar, &mut q0);
        let v0 = vec![0.0; n];
        let steps = self.options.steps_per_period;
        let half = self.options.half_period;
        self.mirrored = false;
        self.taped_period = !half || span == TapeSpan::Period;
        if half && span != TapeSpan::Shooting {
            let mut quiet;
            let observer: &mut dyn Observer = if span == TapeSpan::Monodromy {
                // (0.5 T) / (N / 2) is T / N exactly: the steps of the whole period's first half
                let orbit = integrate::integrate_taped(&mut self.stepper, &q0, &v0, 0.5 * period, steps / 2, qbar, &mut self.tape, observer)?;
                if self.is_mirrored(&q0, &orbit.end.q) {
                    self.mirrored = true;
                    return Ok(Evaluation { q0, v0, psi: orbit.end.v.clone(), jacobian: None, orbit });
                }
                // not its own half turn: the whole period again, the observer having seen it
                self.taped_period = true;
                quiet = Quiet(observer);
                &mut quiet
            } else {
                observer
            };
            let mut at_half = AtStep { step: steps / 2, q: Vec::new(), v: Vec::new(), inner: observer };
            let orbit = integrate::integrate_taped(&mut self.stepper, &q0, &v0, period, steps, qbar, &mut self.tape, &mut at_half)?;
            self.mirrored = self.is_mirrored(&q0, &at_half.q);
            return Ok(Evaluation { q0, v0, psi: at_half.v, jacobian: None, orbit });
        }
        let (duration, steps) = if half { (0.5 * period, steps / 2) } else { (period, steps) };
        let orbit = integrate::integrate_taped(&mut self.stepper, &q0, &v0, duration, steps, qbar, &mut self.tape, observer)?;
        let psi = if half {
            orbit.end.v.clone()
        } else {
            let mut psi = vec![0.0; 2 * n];
            model.difference(&q0, &orbit.end.q, &mut psi[..n]);
            for i in 0..n {
                psi[n + i] = orbit.end.v[i] - v0[i];
            }
            psi
        };
        Ok(Evaluation { q0, v0, psi, jacobian: None, orbit })
    }

    /// The monodromy `Φ z` of the whole period last taped ([`Self::evaluate_taped`] with
    /// [`TapeSpan::Period`], or [`TapeSpan::Monodromy`] of an orbit that is not its own half
    /// turn, at `q̄ = 0`) for the `m` perturbations `z = [δq; δv]` (column-major `2n x m`,
    /// right-trivialised at the start, as the columns of [`Self::monodromy`]), by the
    /// recursion over the recorded steps: one sweep per 8 perturbations.
    pub fn monodromy_apply(&self, z: &[f64], m: usize) -> Vec<f64> {
        assert!(self.taped_period, "the monodromy needs the whole period taped");
        self.states_apply(z, m, self.tape.len(), None)
    }

    /// The derivatives of the state after the first `span` taped steps for the `m` start
    /// perturbations `z = [δq; δv]` (column-major `2n x m`, the same layout out), each
    /// component times `signs` when given (the half turn of [`Self::half_map_apply`]).
    fn states_apply(&self, z: &[f64], m: usize, span: usize, signs: Option<&[f64]>) -> Vec<f64> {
        let n = self.model.ndof();
        let (mut dq, mut dv) = (vec![0.0; n * m], vec![0.0; n * m]);
        for j in 0..m {
            dq[j * n..(j + 1) * n].copy_from_slice(&z[2 * j * n..(2 * j + 1) * n]);
            dv[j * n..(j + 1) * n].copy_from_slice(&z[(2 * j + 1) * n..(2 * j + 2) * n]);
        }
        let (qt, vt) = self.tape.apply(&dq, &dv, m, None, span);
        let mut out = vec![0.0; 2 * n * m];
        for j in 0..m {
            out[2 * j * n..(2 * j + 1) * n].copy_from_slice(&qt[j * n..(j + 1) * n]);
            out[(2 * j + 1) * n..(2 * j + 2) * n].copy_from_slice(&vt[j * n..(j + 1) * n]);
        }
        if let Some(s) = signs {
            for col in out.chunks_exact_mut(n) {
                col.iter_mut().zip(s).for_each(|(x, s)| *x *= s);
            }
        }
        out
    }

    /// Whether the orbit last taped for its monodromy ([`TapeSpan::Period`] or
    /// [`TapeSpan::Monodromy`], from rest) is its own half turn half a period on, `q(T/2) = S
    /// q(0)` ([`MIRROR_GAP`]): then [`Self::half_map_apply`] gives its monodromy's square root.
    pub fn mirrored(&self) -> bool {
        self.mirrored
    }

    fn is_mirrored(&self, q0: &[f64], q_half: &[f64]) -> bool {
        let Some(s) = &self.half_turn else { return false };
        let model = self.model;
        let n = model.ndof();
        let (mut d0, mut dh) = (vec![0.0; n], vec![0.0; n]);
        model.difference(model.reference(), q0, &mut d0);
        model.difference(model.reference(), q_half, &mut dh);
        let gap: Vec<f64> = dh.iter().zip(&d0).zip(s).map(|((h, d), s)| h - s * d).collect();
        let (gap, size) = (self.length_norm(&gap), self.length_norm(&d0));
        tracing::trace!(gap, size, "half turn at T/2");
        gap <= MIRROR_GAP * size
    }

    /// `S Φ_{T/2} z` for the `m` perturbations `z = [δq; δv]` (column-major `2n x m`, as
    /// [`Self::monodromy_apply`]) of the orbit last taped over its whole period, when it is its
    /// own half turn half a period on ([`Self::mirrored`]): the derivative of the half-period
    /// flow, turned back to the start by the model's half turn ([`Model::half_turn`]). The flow
    /// commutes with `S` and `x(T/2) = S x(0)`, so the second half's derivative is `S Φ_{T/2} S`
    /// and the monodromy `(S Φ_{T/2})²`: its multipliers are the squares of this map's
    /// eigenvalues, at half the recursion's cost per perturbation.
    pub fn half_map_apply(&self, z: &[f64], m: usize) -> Vec<f64> {
        let s = self.half_turn.as_ref().filter(|_| self.mirrored).expect("an orbit taped over its whole period that is its own half turn");
        self.states_apply(z, m, self.options.steps_per_period / 2, Some(s))
    }

    /// The relative residual of formulation.md §5.4 over the whole period of the evaluation
    /// `ev` last taped for its monodromy ([`TapeSpan::Period`] or [`TapeSpan::Monodromy`]): for
    /// half-period shooting the full-period residual it implies. Measured on the integrated
    /// second half where the whole period is taped; else (an orbit that is its own half turn)
    /// the first-order one of [`Self::monodromy_and_residual`], `z = Φ_{T/2}^{-1} [0; -2δ]`,
    /// with `Φ_{T/2}^{-1} = R S Φ_{T/2} S R` to first order in the gap `x(T/2) - S x(0)`
    /// (reversibility, `φ_{-t} = R φ_t R`, and the flow's commuting with `S`): one sweep of the
    /// half tape.
    pub fn whole_period_residual(&self, ev: &Evaluation, period: f64) -> f64 {
        let n = self.model.ndof();
        if self.taped_period {
            let mut e = vec![0.0; n];
            self.model.difference(&ev.q0, &ev.orbit.end.q, &mut e);
            let dv: Vec<f64> = ev.orbit.end.v.iter().zip(&ev.v0).map(|(a, b)| a - b).collect();
            return self.relative(&e, &dv, &ev.q0, period);
        }
        let s = self.half_turn.as_ref().filter(|_| self.mirrored).expect("a half tape of an orbit that is its own half turn");
        // S R [0; -2δ] = [0; 2 S δ]
        let mut w = vec![0.0; 2 * n];
        for i in 0..n {
            w[n + i] = 2.0 * s[i] * ev.psi[i];
        }
        let mut z = self.states_apply(&w, 1, self.options.steps_per_period / 2, Some(s));
        z[n..].iter_mut().for_each(|x| *x = -*x);
        self.relative(&z[..n], &z[n..], &ev.q0, period)
    }

    /// The Jacobian of the last taped evaluation `ev` (at `q̄ = qbar`) as an operator.
    pub fn operator(&self, ev: &Evaluation, qbar: &[f64]) -> ShotOperator {
        let model = self.model;
        let n = model.ndof();
        let (mut ti_e, mut ti_me, mut t_qbar) = (model.nodal_layout(), model.nodal_layout(), model.nodal_layout());
        if !model.is_vector_space() && !self.options.half_period {
            model.nodal(&qbar[..n], NodalOp::Rjac, &mut t_qbar);
            let e = &ev.psi[..n];
            let me: Vec<f64> = e.iter().map(|x| -x).collect();
            model.nodal(e, NodalOp::RjacInv, &mut ti_e);
            model.nodal(&me, NodalOp::RjacInv, &mut ti_me);
        }
        let span = if self.options.half_period { self.options.steps_per_period / 2 } else { self.options.steps_per_period };
        ShotOperator { t_qbar, ti_e, ti_me, period_column: None, directions: 0, span }
    }

    /// `∂ψ/∂(q̄, T) [dq; dt]` of the last taped evaluation (module doc): the direction's
    /// derivatives propagated over the recorded steps, and the columns' formulas of
    /// [`Self::evaluate`] applied to them. The first call also propagates `∂/∂T`.
    pub fn jvp(&self, op: &mut ShotOperator, dq: &[f64], dt: f64) -> Vec<f64> {
        let n = self.model.ndof();
        let first = op.period_column.is_none();
        let m = if first { 2 } else { 1 };
        let mut q = vec![0.0; n * m];
        q[..n].copy_from_slice(dq);
        let (qt, vt) = self.tape.apply(&q, &vec![0.0; n * m], m, first.then_some(1), op.span);
        op.directions += 1;
        if first {
            op.period_column = Some(self.psi_column(op, &qt[n..], &vt[n..], None));
        }
        let mut col = self.psi_column(op, &qt[..n], &vt[..n], Some(dq));
        let per = op.period_column.as_ref().expect("set above");
        for (c, p) in col.iter_mut().zip(per) {
            *c += dt * p;
        }
        col
    }

    /// `∂ψ` from the end derivatives `(Q, V)` of one direction, whose start increment is `dq`
    /// (`None`: the period's column): `V/2` for half periods (the period column's `∂/∂(T/2)`),
    /// else `[T^{-1}(e) Q - T^{-1}(-e) T(q̄) dq; V]`.
    fn psi_column(&self, op: &ShotOperator, qt: &[f64], vt: &[f64], dq: Option<&[f64]>) -> Vec<f64> {
        let model = self.model;
        let n = model.ndof();
        if self.options.half_period {
            let f = if dq.is_none() { 0.5 } else { 1.0 };
            return vt.iter().map(|v| f * v).collect();
        }
        let flat = model.is_vector_space();
        let mut col = vec![0.0; 2 * n];
        if flat {
            col[..n].copy_from_slice(qt);
        } else {
            op.ti_e.apply(qt, &mut col[..n]);
        }
        col[n..].copy_from_slice(vt);
        if let Some(dq) = dq {
            // minus the start's increment T^{-1}(-e) T(q̄) dq
            let mut tmp = dq.to_vec();
            if !flat {
                let mut q0col = vec![0.0; n];
                op.t_qbar.apply(dq, &mut q0col);
                op.ti_me.apply(&q0col, &mut tmp);
            }
            for i in 0..n {
                col[i] -= tmp[i];
            }
        }
        col
    }

    /// Rows of the residual: 2n, or n for half-period shooting.
    pub fn rows(&self) -> usize {
        if self.options.half_period { self.model.ndof() } else { 2 * self.model.ndof() }
    }

    /// True when the start velocity is an unknown ([`PhaseCondition::Poincare`]).
    pub fn moving_start(&self) -> bool {
        self.options.phase == PhaseCondition::Poincare
    }

    /// Unknowns of the start state: n (`q̄`), or 2n (`[q̄; v̄]`) for a moving start; the
    /// period is one more.
    pub fn unknowns(&self) -> usize {
        if self.moving_start() { 2 * self.model.ndof() } else { self.model.ndof() }
    }

    /// Integrates one period from `q_base ∘ exp(q̄)` with `v(0) = v_base + v̄` (`x = [q̄; v̄]`
    /// for a moving start; else `x = q̄`, at rest, and `v_base` is ignored). `columns`: `None`
    /// for the residual only, `Some(CORRECTOR)` for the Jacobian, `Some(ALL)` for the Jacobian
    /// and the monodromy (a moving start needs the velocity columns for its Jacobian: it
    /// always gets all of them).
    pub fn evaluate(
        &mut self,
        q_base: &[f64],
        v_base: &[f64],
        x: &[f64],
        period: f64,
        columns: Option<Columns>,
        observer: &mut dyn Observer,
    ) -> Result<Evaluation, IntegrateError> {
        let model = self.model;
        let n = model.ndof();
        let qbar = &x[..n];
        let mut q0 = vec![0.0; model.config_len()];
        model.retract(q_base, qbar, &mut q0);
        let moving = self.moving_start();
        // an empty v_base is a start from rest
        let v0: Vec<f64> = if moving { (0..n).map(|i| v_base.get(i).copied().unwrap_or(0.0) + x[n + i]).collect() } else { vec![0.0; n] };
        let columns = if moving { columns.map(|_| Columns::ALL) } else { columns };
        let steps = self.options.steps_per_period;
        if self.options.half_period {
            // N/2 steps of h = T/N
            let orbit = integrate::integrate(&mut self.stepper, &q0, &v0, 0.5 * period, steps / 2, columns.map(|c| (c, qbar)), observer)?;
            let psi = orbit.end.v.clone();
            let jacobian = orbit.sensitivity.as_ref().map(|s| half_period_jacobian(s, n));
            return Ok(Evaluation { q0, v0, psi, jacobian, orbit });
        }
        // the orbit's end is compared with its start, or with the start's quarter-turned image
        let angle = self.whirl_angle(&q0, &v0);
        let (target_q, target_v, duration, steps) = match angle {
            Some(angle) => {
                let mut tq = q0.clone();
                model.turn(angle, &q0, &mut tq);
                let mut tv = vec![0.0; n];
                model.turn_tangent(angle, &v0, &mut tv);
                (tq, tv, 0.25 * period, steps / 4)
            }
            None => (q0.clone(), v0.clone(), period, steps),
        };
        let orbit = integrate::integrate(&mut self.stepper, &q0, &v0, duration, steps, columns.map(|c| (c, qbar)), observer)?;
        let mut psi = vec![0.0; 2 * n];
        model.difference(&target_q, &orbit.end.q, &mut psi[..n]);
        for i in 0..n {
            psi[n + i] = orbit.end.v[i] - target_v[i];
        }
        let jacobian = orbit.sensitivity.as_ref().map(|s| self.full_period_jacobian(s, &psi[..n], qbar, angle));
        Ok(Evaluation { q0, v0, psi, jacobian, orbit })
    }

    /// The turn a whirl's quarter period ends at, from its start `(q, v)`: a quarter turn in
    /// the sense the start moves in (the sign of its momentum along the symmetry generator,
    /// `Gᵀ M v`); `None` when not shooting a whirl.
    pub fn whirl_angle(&self, q: &[f64], v: &[f64]) -> Option<f64> {
        if !self.options.whirl {
            return None;
        }
        let n = self.model.ndof();
        let g = self.model.symmetry_generators(q, v).into_iter().next()?;
        let mut mv = vec![0.0; n];
        self.model.mass().mul_vec_add(1.0, v, &mut mv);
        let sense: f64 = g[..n].iter().zip(&mv).map(|(a, b)| a * b).sum();
        Some(std::f64::consts::FRAC_PI_2.copysign(sense))
    }

    /// The corrector's rows besides the residual for a moving start at `(q_base, v_base)`, each
    /// a direction in the unknowns `[q̄; v̄]` the correction must be orthogonal to: the flow
    /// `[v; v̇]` there (a Poincaré section, which fixes the time shift) and the model's
    /// symmetry generators ([`Model::symmetry_generators`], which fix the orbit within its
    /// family). Empty at rest, where `v(0) = 0` fixes the time shift.
    pub fn phase_rows(&mut self, q_base: &[f64], v_base: &[f64]) -> Result<Vec<Vec<f64>>, IntegrateError> {
        if !self.moving_start() {
            return Ok(Vec::new());
        }
        let mut rows = Vec::new();
        // a whirl's flow is along its symmetry generator: one row fixes both
        if !self.options.whirl {
            let s = self.stepper.initial_state(q_base, v_base).map_err(|source| IntegrateError::Step { step: 0, steps: 0, source })?;
            rows.push(s.v.iter().chain(&s.vdot).copied().collect::<Vec<f64>>());
        }
        rows.extend(self.model.symmetry_generators(q_base, v_base));
        Ok(rows)
    }

    /// `∂ψ/∂(X, T)` (module doc): `[T^{-1}(e) Q_N - T^{-1}(-e) T(q̄); V_N]` for `q̄`, and for a
    /// moving start `[T^{-1}(e) Q_N^v; V_N^v - I]` for `v̄`; 2n x (unknowns + 1) column-major,
    /// from the sensitivities `s` of a full period (of a whirl's quarter, whose start terms
    /// are turned by `Ad_r`) and its `e = ψ_q`. On a vector space (von Karman) the T operators
    /// are the identity.
    fn full_period_jacobian(&self, s: &Sensitivity, e: &[f64], qbar: &[f64], turn: Option<f64>) -> Vec<f64> {
        let model = self.model;
        let n = model.ndof();
        let (inc, vel, per) = s.columns.offsets(n);
        let (inc, per) = (inc.expect("shooting needs the increment columns"), per.expect("shooting needs the period column"));
        let vel = if self.moving_start() { Some(vel.expect("a moving start needs the velocity columns")) } else { None };
        let k = self.unknowns();
        // ∂/∂T of a quarter period's end is a quarter of ∂/∂(duration)
        let per_factor = if turn.is_some() { 0.25 } else { 1.0 };
        let flat = model.is_vector_space();
        let (mut ti_e, mut ti_me, mut t_qbar) = (model.nodal_layout(), model.nodal_layout(), model.nodal_layout());
        if !flat {
            let me: Vec<f64> = e.iter().map(|x| -x).collect();
            model.nodal(e, NodalOp::RjacInv, &mut ti_e);
            model.nodal(&me, NodalOp::RjacInv, &mut ti_me);
            model.nodal(qbar, NodalOp::Rjac, &mut t_qbar);
        }
        let mut jac = vec![0.0; 2 * n * (k + 1)];
        let mut unit = vec![0.0; n];
        let mut q0col = vec![0.0; n];
        let mut turned = vec![0.0; n];
        let mut tmp = vec![0.0; n];
        for j in 0..=k {
            let src = match vel {
                _ if j < n => inc + j,
                Some(vel) if j < k => vel + j - n,
                _ => per,
            };
            let f = if j == k { per_factor } else { 1.0 };
            let qn = &s.q[src * n..(src + 1) * n];
            let vn = &s.v[src * n..(src + 1) * n];
            let col = &mut jac[j * 2 * n..(j + 1) * 2 * n];
            if j < k {
                // the start's derivative, turned for a whirl: Q_0 e_j = T(q̄) e_j for q̄, V_0 e_j = e_j for v̄
                unit.fill(0.0);
                unit[j % n] = 1.0;
                if j < n && !flat {
                    t_qbar.apply(&unit, &mut q0col);
                } else {
                    q0col.copy_from_slice(&unit);
                }
                match turn {
                    Some(a) => model.turn_tangent(a, &q0col, &mut turned),
                    None => turned.copy_from_slice(&q0col),
                }
            }
            if flat {
                col[..n].iter_mut().zip(qn).for_each(|(c, x)| *c = f * x);
            } else {
                ti_e.apply(qn, &mut col[..n]);
                if f != 1.0 {
                    col[..n].iter_mut().for_each(|c| *c *= f);
                }
            }
            col[n..].iter_mut().zip(vn).for_each(|(c, x)| *c = f * x);
            if j < n {
                // ψ_q = log((S q(0))^{-1} q(end)): minus the start's increment, T^{-1}(-e) S Q_0
                if flat {
                    for i in 0..n {
                        col[i] -= turned[i];
                    }
                } else {
                    ti_me.apply(&turned, &mut tmp);
                    for i in 0..n {
                        col[i] -= tmp[i];
                    }
                }
            } else if j < k {
                // ψ_v = v(end) - Ad_r v(0)
                for i in 0..n {
                    col[n + i] -= turned[i];
                }
            }
        }
        jac
    }

    /// The relative residual of formulation.md §5.4, usable after re-basing (q̄ small):
    /// `|ψ_q| / |q̄_abs| + |ψ_v| / (|q̄_abs| / T)`, `q̄_abs = log(q_ref^{-1} q(0))`; for
    /// half-period shooting `2 |v(T/2)| / (|q̄_abs| / T)` (see [`Self::monodromy_and_residual`]).
    pub fn relative_residual(&self, ev: &Evaluation, period: f64) -> f64 {
        if self.options.half_period {
            // the second half doubles a velocity error at T/2: the full-period ψ_v is ≈ 2 v(T/2)
            // ([`Self::monodromy_and_residual`]; for a linear mode exactly, |z_v| = 2|δ| |cos ωT/2|)
            return 2.0 * self.relative(&[], &ev.psi, &ev.q0, period);
        }
        let n = self.model.ndof();
        self.relative(&ev.psi[..n], &ev.psi[n..], &ev.q0, period)
    }

    /// The measure of formulation.md §5.4 of a residual `[ψ_q; ψ_v]` of the orbit from `q0`,
    /// each dof weighed as a length ([`Self::dof_weight`]).
    fn relative(&self, psi_q: &[f64], psi_v: &[f64], q0: &[f64], period: f64) -> f64 {
        let mut abs = vec![0.0; self.model.ndof()];
        self.model.difference(self.model.reference(), q0, &mut abs);
        let a = self.length_norm(&abs).max(1e-300);
        self.length_norm(psi_q) / a + self.length_norm(psi_v) * period / a
    }

    /// The 2-norm of per-dof quantities `x` weighed as lengths ([`Self::dof_weight`]); the
    /// plain norm where every weight is 1.
    pub fn length_norm(&self, x: &[f64]) -> f64 {
        x.iter().zip(&self.dof_weight).map(|(v, w)| (v * w) * (v * w)).sum::<f64>().sqrt()
    }

    /// `[Q; V]` (2n x 2n, column-major): the increment and velocity columns at the end of the
    /// integrated span (the whole period, or half of it).
    fn flow_derivative(&self, ev: &Evaluation) -> Option<Vec<f64>> {
        let n = self.model.ndof();
        let s = ev.orbit.sensitivity.as_ref()?;
        let (Some(inc), Some(vel), _) = s.columns.offsets(n) else { return None };
        let nn = 2 * n;
        let mut phi = vec![0.0; nn * nn];
        for j in 0..nn {
            let src = if j < n { inc + j } else { vel + j - n };
            phi[j * nn..j * nn + n].copy_from_slice(&s.q[src * n..(src + 1) * n]);
            phi[j * nn + n..(j + 1) * nn].copy_from_slice(&s.v[src * n..(src + 1) * n]);
        }
        Some(phi)
    }

    /// Monodromy `Φ = [Q_N; V_N]` (2n x 2n, column-major) of an evaluation with all columns at
    /// q̄ = 0 (after re-basing, where T(q̄) = I); for half-period shooting
    /// `R Φ_{T/2}^{-1} R Φ_{T/2}` (module doc).
    pub fn monodromy(&self, ev: &Evaluation) -> Option<Vec<f64>> {
        self.monodromy_and_residual(ev, 0.0).map(|(phi, _)| phi)
    }

    /// The monodromy ([`Self::monodromy`]) and, for half-period shooting, the full-period
    /// residual of formulation.md §5.4 that the half-period one implies, to first order in
    /// `δ = v(T/2)`: the second half then starts from `(q(T/2), δ)` instead of its mirror
    /// `(q(T/2), -δ)`, and by reversibility ends at `R (x_0 ⊕ z)`, `z = Φ_{T/2}^{-1} [0; -2δ]`,
    /// so `ψ_T = [z_q; -z_v]` (`None` for full-period shooting, whose residual is the
    /// relative one). Both come from one factorisation of `Φ_{T/2}`. `None` without all columns.
    pub fn monodromy_and_residual(&self, ev: &Evaluation, period: f64) -> Option<(Vec<f64>, Option<f64>)> {
        let mut phi = self.flow_derivative(ev)?;
        if let Some(angle) = self.whirl_angle(&ev.q0, &ev.v0) {
            // the quarter period's reduced map S^{-1} Φ_{T/4}: every block of its derivative
            // turned back by Ad_r^{-1}; four of them make the period (S^4 = I)
            let n = self.model.ndof();
            let nn = 2 * n;
            let mut back = vec![0.0; n];
            for col in phi.chunks_exact_mut(nn) {
                for half in col.chunks_exact_mut(n) {
                    self.model.turn_tangent(-angle, half, &mut back);
                    half.copy_from_slice(&back);
                }
            }
            let twice = crate::linalg::dense::matmul_square(&phi, &phi, nn);
            return Some((crate::linalg::dense::matmul_square(&twice, &twice, nn), None));
        }
        if !self.options.half_period {
            return Some((phi, None));
        }
        let nn = 2 * self.model.ndof();
        let n = nn / 2;
        // right-hand sides [R Φ, [0; -2δ]]: R Φ has its velocity rows negated
        let mut b = phi.clone();
        for j in 0..nn {
            b[j * nn + n..(j + 1) * nn].iter_mut().for_each(|x| *x = -*x);
        }
        b.resize(nn * (nn + 1), 0.0);
        for i in 0..n {
            b[nn * nn + n + i] = -2.0 * ev.psi[i];
        }
        let mut y = crate::linalg::dense::solve_square_many(&phi, nn, &b, nn + 1);
        let z = y.split_off(nn * nn);
        for j in 0..nn {
            y[j * nn + n..(j + 1) * nn].iter_mut().for_each(|x| *x = -*x);
        }
        Some((y, Some(self.relative(&z[..n], &z[n..], &ev.q0, period))))
    }
}

/// Passes only the cancellation of `inner` on: a second integration of a span `inner` has seen.
struct Quiet<'a>(&'a mut dyn Observer);

impl Observer for Quiet<'_> {
    fn observe(&mut self, _: usize, _: f64, _: &integrate::State) {}
    fn cancelled(&self) -> bool {
        self.0.cancelled()
    }
}

/// Passes every step to `inner`, keeping the state at step `step`.
struct AtStep<'a> {
    step: usize,
    q: Vec<f64>,
    v: Vec<f64>,
    inner: &'a mut dyn Observer,
}

impl Observer for AtStep<'_> {
    fn observe(&mut self, step: usize, t: f64, s: &integrate::State) {
        if step == self.step {
            self.q = s.q.clone();
            self.v = s.v.clone();
        }
        self.inner.observe(step, t, s);
    }
    fn cancelled(&self) -> bool {
        self.inner.cancelled()
    }
}

/// `∂v(T/2)/∂(q̄, T) = V_{N/2}`, n x (n + 1) column-major, from the sensitivities `s` of a half
/// period: the period column is ∂/∂(T/2), so ∂/∂T is half of it.
fn half_period_jacobian(s: &Sensitivity, n: usize) -> Vec<f64> {
    let (inc, _, per) = s.columns.offsets(n);
    let (inc, per) = (inc.expect("shooting needs the increment columns"), per.expect("shooting needs the period column"));
    let mut jac = vec![0.0; n * (n + 1)];
    for j in 0..=n {
        let (src, f) = if j < n { (inc + j, 1.0) } else { (per, 0.5) };
        for (a, b) in jac[j * n..(j + 1) * n].iter_mut().zip(&s.v[src * n..(src + 1) * n]) {
            *a = f * b;
        }
    }
    jac
}

pub fn norm(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum::<f64>().sqrt()
}

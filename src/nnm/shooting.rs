//! Shooting on the Lie group ([P] §3.2, formulation.md §5.1, §5.4).
//!
//! Unknowns `X = [q̄; v(0)]`, `q(0) = q_base ∘ exp(q̄)`; the phase condition `v(0) = 0` ([P] (31))
//! is imposed exactly by eliminating the velocity unknowns, so the corrector works on `(q̄, T)`:
//! n + 1 unknowns, and only the n + 1 corresponding sensitivity columns are propagated.
//! Periodicity is measured by the log map ([P] (40)):
//! `ψ = [log(q(0)^{-1} q(T)); v(T) - v(0)]`, with the exact Jacobian
//! `∂ψ/∂(q̄, T) = [T^{-1}(e) Q_N - T^{-1}(-e) Q_0; V_N]`, `e = log(q(0)^{-1} q(T))`.
//!
//! Half-period shooting (`IntegratorOptions::half_period`, docs/method.md): the ρ∞ = 1 step is time-reversible
//! (`integrate::tests::the_trapezoidal_step_is_time_reversible`), so an orbit at rest at t = 0
//! is periodic exactly when it is at rest again at T/2 (a brake orbit: the second half retraces
//! the first backwards). Then `ψ = v(T/2)` (n rows, Jacobian `V_{N/2}`), every integration is
//! N/2 steps, and the monodromy follows from the half-period one by reversibility,
//! `Φ_T = R Φ_{T/2}^{-1} R Φ_{T/2}`, `R = diag(I, -I)`.

use super::params::IntegratorOptions;
use crate::integrate::{self, Columns, IntegrateError, Observer, Orbit, Sensitivity, Stepper};
use crate::model::{Model, NodalOp};

/// Everything a shooting evaluation returns.
#[derive(Clone, Debug)]
pub struct Evaluation {
    /// `q(0)` (configuration)
    pub q0: Vec<f64>,
    /// residual `[e; v(T)]`, 2n, or `v(T/2)`, n, for half-period shooting
    pub psi: Vec<f64>,
    /// `∂ψ/∂(q̄, T)`, column-major `psi.len() x (n+1)` (when asked)
    pub jacobian: Option<Vec<f64>>,
    pub orbit: Orbit,
}

/// A shooting problem on one model: the integrator and how it shoots ([`IntegratorOptions`]).
pub struct Shooter<'m> {
    pub model: &'m dyn Model,
    pub stepper: Stepper<'m>,
    pub options: IntegratorOptions,
}

impl<'m> Shooter<'m> {
    /// The shooter of `model` with `options` (validated by the caller:
    /// [`IntegratorOptions::validate`]).
    pub fn new(model: &'m dyn Model, options: &IntegratorOptions) -> Self {
        let mut stepper = Stepper::new(model, options.rho_inf);
        stepper.threads = options.threads;
        Shooter { model, stepper, options: options.clone() }
    }

    /// Rows of the residual: 2n, or n for half-period shooting.
    pub fn rows(&self) -> usize {
        if self.options.half_period { self.model.ndof() } else { 2 * self.model.ndof() }
    }

    /// Integrates one period from `q_base ∘ exp(q̄)` at rest. `columns`: `None` for the residual
    /// only, `Some(CORRECTOR)` for the Jacobian, `Some(ALL)` for the Jacobian and the monodromy.
    pub fn evaluate(
        &mut self,
        q_base: &[f64],
        qbar: &[f64],
        period: f64,
        columns: Option<Columns>,
        observer: &mut dyn Observer,
    ) -> Result<Evaluation, IntegrateError> {
        let model = self.model;
        let n = model.ndof();
        let mut q0 = vec![0.0; model.config_len()];
        model.retract(q_base, qbar, &mut q0);
        let v0 = vec![0.0; n];
        let steps = self.options.steps_per_period;
        if self.options.half_period {
            // N/2 steps of h = T/N
            let orbit = integrate::integrate(&mut self.stepper, &q0, &v0, 0.5 * period, steps / 2, columns.map(|c| (c, qbar)), observer)?;
            let psi = orbit.end.v.clone();
            let jacobian = orbit.sensitivity.as_ref().map(|s| half_period_jacobian(s, n));
            return Ok(Evaluation { q0, psi, jacobian, orbit });
        }
        let orbit = integrate::integrate(&mut self.stepper, &q0, &v0, period, steps, columns.map(|c| (c, qbar)), observer)?;
        let mut psi = vec![0.0; 2 * n];
        model.difference(&q0, &orbit.end.q, &mut psi[..n]);
        psi[n..].copy_from_slice(&orbit.end.v);
        let jacobian = orbit.sensitivity.as_ref().map(|s| self.full_period_jacobian(s, &psi[..n], qbar));
        Ok(Evaluation { q0, psi, jacobian, orbit })
    }

    /// `∂ψ/∂(q̄, T) = [T^{-1}(e) Q_N - T^{-1}(-e) T(q̄); V_N]` (module doc), 2n x (n + 1)
    /// column-major, from the sensitivities `s` of a full period and its `e = ψ_q`. On a
    /// vector space (von Karman) the T operators are the identity.
    fn full_period_jacobian(&self, s: &Sensitivity, e: &[f64], qbar: &[f64]) -> Vec<f64> {
        let model = self.model;
        let n = model.ndof();
        let (inc, _, per) = s.columns.offsets(n);
        let (inc, per) = (inc.expect("shooting needs the increment columns"), per.expect("shooting needs the period column"));
        let flat = model.is_vector_space();
        let (mut ti_e, mut ti_me, mut t_qbar) = (model.nodal_layout(), model.nodal_layout(), model.nodal_layout());
        if !flat {
            let me: Vec<f64> = e.iter().map(|x| -x).collect();
            model.nodal(e, NodalOp::RjacInv, &mut ti_e);
            model.nodal(&me, NodalOp::RjacInv, &mut ti_me);
            model.nodal(qbar, NodalOp::Rjac, &mut t_qbar);
        }
        let mut jac = vec![0.0; 2 * n * (n + 1)];
        let mut unit = vec![0.0; n];
        let mut q0col = vec![0.0; n];
        let mut tmp = vec![0.0; n];
        for j in 0..=n {
            let src = if j < n { inc + j } else { per };
            let qn = &s.q[src * n..(src + 1) * n];
            let vn = &s.v[src * n..(src + 1) * n];
            let col = &mut jac[j * 2 * n..(j + 1) * 2 * n];
            if flat {
                col[..n].copy_from_slice(qn);
                if j < n {
                    col[j] -= 1.0;
                }
            } else {
                ti_e.apply(qn, &mut col[..n]);
                if j < n {
                    // Q_0 e_j = T(q̄) e_j
                    unit.fill(0.0);
                    unit[j] = 1.0;
                    t_qbar.apply(&unit, &mut q0col);
                    ti_me.apply(&q0col, &mut tmp);
                    for i in 0..n {
                        col[i] -= tmp[i];
                    }
                }
            }
            col[n..].copy_from_slice(vn);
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

    /// The measure of formulation.md §5.4 of a residual `[ψ_q; ψ_v]` of the orbit from `q0`.
    fn relative(&self, psi_q: &[f64], psi_v: &[f64], q0: &[f64], period: f64) -> f64 {
        let mut abs = vec![0.0; self.model.ndof()];
        self.model.difference(self.model.reference(), q0, &mut abs);
        let a = norm(&abs).max(1e-300);
        norm(psi_q) / a + norm(psi_v) * period / a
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
        let phi = self.flow_derivative(ev)?;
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

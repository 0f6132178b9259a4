//! One step of the Lie group generalised-alpha scheme ([P] (27)-(28), [B12]; formulation.md §3):
//!
//! ```text
//! q_{n+1} = q_n ∘ exp(x),   x = h v_n + h²(½-β) a_n + h²β a_{n+1}
//! v_{n+1} = v_n + h(1-γ) a_n + hγ a_{n+1}
//! (1-α_m) a_{n+1} + α_m a_n = (1-α_f) v̇_{n+1} + α_f v̇_n
//! M v̇_{n+1} + g_gyr(v_{n+1}) + g_int(q_{n+1}) = 0
//! ```
//!
//! solved by Newton on the increment x with the iteration matrix
//! `S_t = β' M + γ' C_t + K_t T(x)`, from the predictor `x⁰ = h v_n` (the
//! acceleration-extrapolating predictor diverges once stiff shear modes are excited).
//!
//! The Newton iteration is *simplified* (Hairer-Wanner IV.8): it keeps the factored `S_t` of
//! the previous step and refactors only when the observed contraction `θ = |Δx_k| / |Δx_{k-1}|`
//! is slow. Over one step `S_t` changes by O(h) relative, so θ ≈ 0.01-0.05 and a few residual
//! evaluations (no stiffness matrix, no factorisation) replace the 4 full iterations plus the
//! refactorisation a full Newton needs: the plain period is ~3x cheaper (BENCHMARKS.md). The
//! stopping test estimates the error left after the last correction, `θ/(1-θ) |Δx|`, instead of
//! asking for one more iteration. When sensitivities are propagated, `S_t` is refactored once at
//! the converged state anyway (the derivative recursion needs it exactly there), and that
//! factorisation is the next step's iteration matrix. Every integration starts by factoring
//! afresh, so an orbit's result never depends on what the stepper computed before (exact
//! resume).
//!
//! A step the simplified iteration cannot solve is solved again by a damped Newton iteration
//! (`Stepper::solve_damped`). Measured on the cantilever's NNM2 at 12 thicknesses, where the
//! orbit carries unresolved shear motion (rotation increments of 0.4 rad per step alternating
//! from node to node), the first correction from `h v_n` is 0.4 and the simplified iteration
//! diverges half-way through the orbit: without the fallback the branch stops there at
//! `min_step`.

use crate::linalg::{BandLu, BandMatrix, PackedLu, PackedRows};
use crate::model::{Model, NodalBlocks, NodalOp};

/// Parameters of the scheme from the spectral radius at infinite frequency ρ∞ (Chung-Hulbert
/// values in the Arnold-Brüls form). ρ∞ = 1 is the trapezoidal rule on the group: no
/// numerical dissipation, the only choice admitting exact periodic orbits.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GenAlpha {
    pub alpha_m: f64,
    pub alpha_f: f64,
    pub gamma: f64,
    pub beta: f64,
}

impl GenAlpha {
    pub fn new(rho_inf: f64) -> Self {
        let alpha_m = (2.0 * rho_inf - 1.0) / (rho_inf + 1.0);
        let alpha_f = rho_inf / (rho_inf + 1.0);
        let gamma = 0.5 + alpha_f - alpha_m;
        let beta = 0.25 * (gamma + 0.5) * (gamma + 0.5);
        GenAlpha { alpha_m, alpha_f, gamma, beta }
    }

    /// `β' = (1-α_m)/(h²β(1-α_f))`: ∂v̇_{n+1}/∂x.
    pub fn beta_prime(&self, h: f64) -> f64 {
        (1.0 - self.alpha_m) / (h * h * self.beta * (1.0 - self.alpha_f))
    }

    /// `γ' = γ/(hβ)`: ∂v_{n+1}/∂x.
    pub fn gamma_prime(&self, h: f64) -> f64 {
        self.gamma / (h * self.beta)
    }
}

/// State of the integrator: configuration, velocity, acceleration and pseudo-acceleration.
#[derive(Clone, Debug, PartialEq)]
pub struct State {
    pub q: Vec<f64>,
    pub v: Vec<f64>,
    pub vdot: Vec<f64>,
    pub a: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StepError {
    #[error("time step Newton did not converge in {iterations} iterations (last increment {increment:.3e}, relative {relative:.3e})")]
    NoConvergence { iterations: usize, increment: f64, relative: f64 },
    #[error("time step iteration matrix is singular: {0}")]
    Singular(#[from] crate::linalg::SingularMatrix),
    #[error("time step produced non-finite values")]
    NonFinite,
}

/// Newton controls of one step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NewtonControl {
    /// stop when the estimated error left, `θ/(1-θ) |Δx|∞` (`|Δx|∞` on the first iteration), is
    /// at most `rel_tol |x|∞`, or `|Δx|∞` is at the round-off floor `16 ε max(1, |q|∞)`
    pub rel_tol: f64,
    pub max_iterations: usize,
    /// refactor `S_t` at the current iterate when the contraction θ exceeds this
    pub refactor_above: f64,
}

impl Default for NewtonControl {
    fn default() -> Self {
        NewtonControl { rel_tol: 1e-12, max_iterations: 25, refactor_above: 0.2 }
    }
}

/// Iterations (residual evaluations) the damped fallback may spend on one step.
const DAMPED_ITERATIONS: usize = 60;
/// Smallest damping factor λ of the fallback before it gives up.
const MIN_DAMPING: f64 = 1.0 / 1024.0;

/// Workspace of a stepper: everything a step needs, allocated once.
pub struct Stepper<'m> {
    pub model: &'m dyn Model,
    pub scheme: GenAlpha,
    pub control: NewtonControl,
    n: usize,
    pub(crate) kt: BandMatrix,
    pub(crate) ct: BandMatrix,
    /// `kt`, `ct` and the factors `lu` at the converged state, packed for the sensitivity
    /// recursion (with `keep_linearisation`)
    pub(crate) kt_packed: PackedRows,
    pub(crate) ct_packed: PackedRows,
    pub(crate) lu_packed: PackedLu,
    pub(crate) st: BandMatrix,
    kt_t: BandMatrix,
    pub(crate) lu: BandLu,
    pub(crate) rjac: NodalBlocks,
    pub(crate) adj: NodalBlocks,
    g: Vec<f64>,
    gg: Vec<f64>,
    r: Vec<f64>,
    /// increment x of the last converged step
    pub(crate) x: Vec<f64>,
    q_next: Vec<f64>,
    v_new: Vec<f64>,
    vd_new: Vec<f64>,
    /// a_n of the last step (its a_{n+1} is in the state)
    pub(crate) a_prev: Vec<f64>,
    pub(crate) has_gyroscopic: bool,
    /// step size at which `lu` holds a factored `S_t` (NaN: none, e.g. after `initial_state`)
    lu_h: f64,
    /// set by the driver when sensitivities follow each step: `S_t`, `K_t`, `C_t`, `T(x)` and
    /// `Ad_{exp(-x)}` must then be left at the converged state
    pub(crate) keep_linearisation: bool,
    pub newton_iterations: usize,
    /// steps solved by the damped fallback ([`Stepper::solve_damped`]) since the stepper was made
    pub damped_steps: usize,
    /// threads for the sensitivity columns (1 or 2; see `integrate`): the results are the same
    pub threads: usize,
}

impl<'m> Stepper<'m> {
    pub fn new(model: &'m dyn Model, rho_inf: f64) -> Self {
        let n = model.ndof();
        let w = model.half_bandwidth();
        let band = || BandMatrix::zeros(n, w, w);
        Stepper {
            model,
            scheme: GenAlpha::new(rho_inf),
            control: NewtonControl::default(),
            n,
            kt: band(),
            ct: band(),
            kt_packed: PackedRows::default(),
            ct_packed: PackedRows::default(),
            lu_packed: PackedLu::default(),
            st: band(),
            kt_t: band(),
            lu: BandLu::new(n, w, w),
            rjac: model.nodal_layout(),
            adj: model.nodal_layout(),
            g: vec![0.0; n],
            gg: vec![0.0; n],
            r: vec![0.0; n],
            x: vec![0.0; n],
            q_next: vec![0.0; model.config_len()],
            v_new: vec![0.0; n],
            vd_new: vec![0.0; n],
            a_prev: vec![0.0; n],
            has_gyroscopic: true,
            lu_h: f64::NAN,
            keep_linearisation: false,
            newton_iterations: 0,
            damped_steps: 0,
            threads: 1,
        }
    }

    /// Consistent initial state: `M v̇_0 = -g_gyr(v_0) - g_int(q_0)`, `a_0 = v̇_0`.
    pub fn initial_state(&mut self, q0: &[f64], v0: &[f64]) -> Result<State, StepError> {
        let n = self.n;
        self.model.internal(q0, &mut self.g, None);
        self.model.gyroscopic(v0, &mut self.gg, None);
        let mut vdot: Vec<f64> = (0..n).map(|i| -self.g[i] - self.gg[i]).collect();
        // the mass factors replace any S_t: the first step factors afresh
        self.lu_h = f64::NAN;
        self.lu.factor(self.model.mass())?;
        self.lu.solve_in_place(&mut vdot);
        Ok(State { q: q0.to_vec(), v: v0.to_vec(), a: vdot.clone(), vdot })
    }

    /// Forms `S_t = β' M + γ' C_t + K_t T(x)` at the current (q_next, v_new) with the stiffness
    /// `K_t` and the gyroscopic derivative `C_t` assembled into `kt`, `ct`, and factors it.
    fn factor_iteration_matrix(&mut self, h: f64, bp: f64, gp: f64) -> Result<(), StepError> {
        let model = self.model;
        self.lu_h = f64::NAN;
        model.internal(&self.q_next, &mut self.g, Some(&mut self.kt));
        let has_gyr = model.gyroscopic(&self.v_new, &mut self.gg, Some(&mut self.ct));
        self.st.set_lincomb(bp, model.mass(), 0.0, model.mass());
        self.has_gyroscopic = has_gyr;
        if has_gyr {
            self.st.add_scaled(gp, &self.ct);
        }
        if model.is_vector_space() {
            self.st.add_scaled(1.0, &self.kt);
        } else {
            model.nodal(&self.x, NodalOp::Rjac, &mut self.rjac);
            self.rjac.band_times(&self.kt, &mut self.kt_t);
            self.st.add_scaled(1.0, &self.kt_t);
        }
        self.lu.factor(&self.st)?;
        self.lu_h = h;
        Ok(())
    }

    /// Internal and gyroscopic forces at the current (q_next, v_new), without `K_t`, `C_t`.
    fn forces(&mut self) {
        self.model.internal(&self.q_next, &mut self.g, None);
        self.model.gyroscopic(&self.v_new, &mut self.gg, None);
    }

    /// Predictor `x⁰ = h v_n`, with `a_{n+1}`, `v_{n+1}`, `v̇_{n+1}` from the linear relations.
    fn predict(&mut self, s: &State, h: f64) {
        let GenAlpha { alpha_m, alpha_f, gamma, beta } = self.scheme;
        for i in 0..self.n {
            self.x[i] = h * s.v[i];
            let an1 = -(0.5 - beta) * s.a[i] / beta;
            self.v_new[i] = s.v[i] + h * (1.0 - gamma) * s.a[i] + h * gamma * an1;
            self.vd_new[i] = ((1.0 - alpha_m) * an1 + alpha_m * s.a[i] - alpha_f * s.vdot[i]) / (1.0 - alpha_f);
        }
    }

    /// The Newton correction `Δx = -S_t^{-1} r`, `r = M v̇ + g_gyr(v) + g_int(q)`, at the
    /// current iterate, into `r`; `S_t` refactored there first when `refactor`. Returns `|Δx|∞`.
    fn newton_correction(&mut self, q: &[f64], refactor: bool, h: f64, bp: f64, gp: f64) -> Result<f64, StepError> {
        let n = self.n;
        self.model.retract(q, &self.x, &mut self.q_next);
        if refactor {
            self.factor_iteration_matrix(h, bp, gp)?;
        } else {
            self.forces();
        }
        for i in 0..n {
            self.r[i] = -(self.g[i] + self.gg[i]);
        }
        self.model.mass().mul_vec_add(-1.0, &self.vd_new, &mut self.r);
        self.lu.solve_in_place(&mut self.r);
        Ok(self.r.iter().fold(0.0f64, |m, e| m.max(e.abs())))
    }

    /// Round-off floor of an increment on configuration `q`: 16 ulp of its largest coordinate
    /// or of the model's [`Model::resolution`].
    fn floor(&self, q: &[f64]) -> f64 {
        16.0 * f64::EPSILON * q.iter().fold(self.model.resolution(), |m, v| m.max(v.abs()))
    }

    /// The simplified Newton iteration from the predictor (module doc); `it` counts its
    /// iterations, also when it fails.
    fn solve_simplified(&mut self, s: &State, h: f64, bp: f64, gp: f64, it: &mut usize) -> Result<(), StepError> {
        let n = self.n;
        let floor = self.floor(&s.q);
        let mut prev = f64::INFINITY;
        // S_t must be refactored before the next iteration (first step, new h, slow contraction)
        let mut refactor = self.lu_h != h;
        loop {
            let dnorm = self.newton_correction(&s.q, refactor, h, bp, gp)?;
            for i in 0..n {
                self.x[i] += self.r[i];
                self.v_new[i] += gp * self.r[i];
                self.vd_new[i] += bp * self.r[i];
            }
            *it += 1;
            let xnorm = self.x.iter().fold(0.0f64, |m, e| m.max(e.abs()));
            if !dnorm.is_finite() || !xnorm.is_finite() {
                return Err(StepError::NonFinite);
            }
            // error left after this correction: θ/(1-θ)|Δx| once θ is known (linear
            // convergence), |Δx| itself on the first iteration
            let theta = dnorm / prev;
            let left = if *it == 1 || theta >= 1.0 { dnorm } else { dnorm * theta / (1.0 - theta) };
            // converged; or at the round-off floor of the configuration (16 ulp of its largest
            // coordinate: at a turning point x → 0 and a purely relative test can never pass);
            // or stagnating at round-off (no longer halving, already tiny)
            if left <= self.control.rel_tol * xnorm || dnorm <= floor || (dnorm < 1e-11 * xnorm && theta > 0.5) {
                return Ok(());
            }
            if *it >= self.control.max_iterations {
                return Err(StepError::NoConvergence { iterations: *it, increment: dnorm, relative: dnorm / xnorm.max(1e-300) });
            }
            refactor = *it > 1 && theta > self.control.refactor_above;
            prev = dnorm;
        }
    }

    /// Newton's method with `S_t` refactored at every iterate and the step damped by the
    /// natural monotonicity test (Deuflhard, *Newton Methods for Nonlinear Problems*, §3.3):
    /// a trial `x + λΔx` is taken when the simplified correction there, `Δx̄ = -S_t(x)^{-1}
    /// r(x + λΔx)`, satisfies `|Δx̄| ≤ (1 - λ/4)|Δx|`; λ halves until it does, and doubles
    /// (up to 1) after each accepted iterate. The fallback for steps the simplified iteration
    /// cannot solve: at large amplitude the orbit carries stiff components (the trapezoidal
    /// rule's unresolved shear modes) whose share of the increment the predictor `h v_n` misses
    /// by far more than Newton's region of convergence. Returns its iterations (residual
    /// evaluations).
    fn solve_damped(&mut self, s: &State, h: f64, bp: f64, gp: f64) -> Result<usize, StepError> {
        let n = self.n;
        let floor = self.floor(&s.q);
        // the predictor, and v_{n+1}, v̇_{n+1} affine in x from it (a rare path: these copies
        // are its only allocations)
        let (x0, v0, vd0) = (self.x.clone(), self.v_new.clone(), self.vd_new.clone());
        let mut base = x0.clone();
        let mut dx = vec![0.0; n];
        let set = |st: &mut Self, base: &[f64], dx: &[f64], lambda: f64| {
            for i in 0..n {
                st.x[i] = base[i] + lambda * dx[i];
                st.v_new[i] = v0[i] + gp * (st.x[i] - x0[i]);
                st.vd_new[i] = vd0[i] + bp * (st.x[i] - x0[i]);
            }
        };
        let mut lambda = 1.0f64;
        let mut it = 0;
        let mut prev = f64::INFINITY;
        loop {
            let dnorm = self.newton_correction(&s.q, true, h, bp, gp)?;
            it += 1;
            if !dnorm.is_finite() {
                return Err(StepError::NonFinite);
            }
            dx.copy_from_slice(&self.r);
            let xnorm = base.iter().fold(0.0f64, |m, e| m.max(e.abs()));
            // the same tests as the simplified iteration, on a full Newton correction
            let theta = dnorm / prev;
            if dnorm <= self.control.rel_tol * xnorm || dnorm <= floor || (dnorm < 1e-11 * xnorm && theta > 0.5) {
                set(self, &base, &dx, 1.0);
                return Ok(it);
            }
            if it >= DAMPED_ITERATIONS {
                return Err(StepError::NoConvergence { iterations: it, increment: dnorm, relative: dnorm / xnorm.max(1e-300) });
            }
            loop {
                set(self, &base, &dx, lambda);
                let dbar = self.newton_correction(&s.q, false, h, bp, gp)?;
                it += 1;
                if dbar.is_finite() && dbar <= (1.0 - 0.25 * lambda) * dnorm {
                    break;
                }
                lambda *= 0.5;
                if lambda < MIN_DAMPING {
                    return Err(StepError::NoConvergence { iterations: it, increment: dnorm, relative: dnorm / xnorm.max(1e-300) });
                }
            }
            base.copy_from_slice(&self.x);
            lambda = (2.0 * lambda).min(1.0);
            prev = dnorm;
        }
    }

    /// Advances `s` by one step of size h. On error `s` is left unchanged: a step never
    /// returns a half-converged state.
    ///
    /// The simplified Newton iteration is tried first; if it fails (diverges, stalls, or meets
    /// a singular matrix) the step is solved again from the same predictor by the damped
    /// Newton iteration of [`Stepper::solve_damped`]. Where the first converges the second is
    /// never run, so every step it solves keeps the simplified iteration's bits; the fallback
    /// only solves steps the simplified iteration cannot.
    ///
    /// On success the stepper holds, for the sensitivity recursion, the converged increment x
    /// and the previous pseudo-acceleration a_n (in `a_prev`); with `keep_linearisation` also
    /// `K_t`, `C_t` at the converged state, the LU factors of `S_t` formed there,
    /// `Ad_{exp(-x)}` and `T(x)`.
    pub fn step(&mut self, s: &mut State, h: f64) -> Result<(), StepError> {
        let n = self.n;
        let GenAlpha { alpha_m, alpha_f, .. } = self.scheme;
        let bp = self.scheme.beta_prime(h);
        let gp = self.scheme.gamma_prime(h);
        let model = self.model;
        self.predict(s, h);
        let mut it = 0;
        if self.solve_simplified(s, h, bp, gp, &mut it).is_err() {
            self.predict(s, h);
            self.damped_steps += 1;
            it += self.solve_damped(s, h, bp, gp)?;
        }
        model.retract(&s.q, &self.x, &mut self.q_next);
        if self.keep_linearisation {
            // K_t, C_t and the factored S_t at the converged state, for the sensitivities
            self.factor_iteration_matrix(h, bp, gp)?;
            self.kt_packed.pack(&self.kt);
            if self.has_gyroscopic {
                self.ct_packed.pack(&self.ct);
            }
            self.lu_packed.pack(&self.lu);
            if !model.is_vector_space() {
                model.nodal(&self.x, NodalOp::AdjExpNeg, &mut self.adj);
            }
        }
        for i in 0..n {
            self.a_prev[i] = s.a[i];
            s.a[i] = ((1.0 - alpha_f) * self.vd_new[i] + alpha_f * s.vdot[i] - alpha_m * s.a[i]) / (1.0 - alpha_m);
        }
        std::mem::swap(&mut s.q, &mut self.q_next);
        s.v.copy_from_slice(&self.v_new);
        s.vdot.copy_from_slice(&self.vd_new);
        self.newton_iterations = it;
        Ok(())
    }
}

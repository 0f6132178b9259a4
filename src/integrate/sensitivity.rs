//! Direct differentiation of the converged generalised-alpha step ([P] (36), [SB14];
//! recursion of formulation.md §4). Perturbations are right-trivialised, `q → q exp(δq)`:
//!
//! ```text
//! r_a = (α_f V̇_n - α_m A_n)/(1-α_m)
//! x_p = h V_n + h²(½-β) A_n + h²β r_a,    v_p = V_n + h(1-γ) A_n + hγ r_a   (+ ∂/∂T terms)
//! S_t Y = -β' [ C_t v_p + K_t (Ad_{exp(-x)} Q_n + T(x) x_p) ]
//! V̇_{n+1} = Y,  V_{n+1} = (γ'/β') Y + v_p,  A_{n+1} = ((1-α_f)/(1-α_m)) Y + r_a
//! Q_{n+1} = Ad_{exp(-x)} Q_n + T(x) (x_p + Y/β')
//! ```
//!
//! `S_t` is the iteration matrix factored once at the converged state of the step
//! ([`Stepper::step`] leaves it factored), and is reused for every column.

use super::gen_alpha::{State, Stepper, StepError};
use crate::linalg::BandLu;
use crate::model::NodalOp;

/// Which derivative columns to propagate. The shooting corrector needs the increment columns
/// and the period column only (the phase condition fixes v(0) = 0); the velocity columns are
/// needed once per converged orbit, for the full monodromy matrix (Floquet multipliers).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Columns {
    /// ∂/∂q̄ of `q(0) = q_base exp(q̄)` (n columns)
    pub increment: bool,
    /// ∂/∂v(0) (n columns)
    pub velocity: bool,
    /// ∂/∂T with `h = T/N_s` (1 column)
    pub period: bool,
}

impl Columns {
    /// Everything: the full shooting Jacobian.
    pub const ALL: Columns = Columns { increment: true, velocity: true, period: true };
    /// What the corrector needs: n + 1 columns.
    pub const CORRECTOR: Columns = Columns { increment: true, velocity: false, period: true };

    pub fn count(&self, n: usize) -> usize {
        n * (self.increment as usize + self.velocity as usize) + self.period as usize
    }

    /// Column offsets `(increment, velocity, period)` within the propagated block.
    pub fn offsets(&self, n: usize) -> (Option<usize>, Option<usize>, Option<usize>) {
        let mut k = 0;
        let inc = self.increment.then(|| {
            k += n;
            k - n
        });
        let vel = self.velocity.then(|| {
            k += n;
            k - n
        });
        let per = self.period.then_some(k);
        (inc, vel, per)
    }
}

/// Propagated derivatives `Q, V, V̇, A` (each `n x m`).
///
/// While propagating they are stored by rows (row i, all m columns, contiguous), so that every
/// operation of the recursion is a long vectorisable loop over the columns; [`Self::finish`]
/// turns `q` and `v` column-major for the callers (the shooting Jacobian, the monodromy).
#[derive(Clone, Debug)]
pub struct Sensitivity {
    pub n: usize,
    pub m: usize,
    pub columns: Columns,
    /// `∂q(T)` column-major `n x m` after [`Self::finish`] (by rows before)
    pub q: Vec<f64>,
    /// `∂v(T)` column-major `n x m` after [`Self::finish`] (by rows before)
    pub v: Vec<f64>,
    vdot: Vec<f64>,
    a: Vec<f64>,
    work: Work,
}

/// Column-major `n x m` to rows (or back, with the dimensions swapped).
fn transpose(src: &[f64], rows: usize, cols: usize) -> Vec<f64> {
    let mut out = vec![0.0; rows * cols];
    for j in 0..cols {
        for i in 0..rows {
            out[i * cols + j] = src[j * rows + i];
        }
    }
    out
}

impl Sensitivity {
    /// Initial derivatives for `q(0) = q_base exp(q̄)`, `v(0) = v0`:
    /// `Q_0 = [T(q̄), 0, 0]`, `V_0 = [0, I, 0]`, `V̇_0 = A_0 = -M^{-1}(K_t Q_0 + C_t V_0)`.
    pub fn start(st: &mut Stepper, s0: &State, qbar: &[f64], columns: Columns) -> Result<Self, StepError> {
        let model = st.model;
        let n = model.ndof();
        let m = columns.count(n);
        let mut q = vec![0.0; n * m];
        let mut v = vec![0.0; n * m];
        let (inc, vel, _) = columns.offsets(n);
        let mut tan = model.nodal_layout();
        if !model.is_vector_space() {
            model.nodal(qbar, NodalOp::Tangent, &mut tan);
        }
        let mut e = vec![0.0; n];
        if let Some(o) = inc {
            for j in 0..n {
                e.fill(0.0);
                e[j] = 1.0;
                let col = &mut q[(o + j) * n..(o + j + 1) * n];
                if model.is_vector_space() {
                    col.copy_from_slice(&e);
                } else {
                    tan.apply(&e, col);
                }
            }
        }
        if let Some(o) = vel {
            for j in 0..n {
                v[(o + j) * n + j] = 1.0;
            }
        }
        // V̇_0 = -M^{-1} (K_t(q0) Q_0 + C_t(v0) V_0)
        let mut g = vec![0.0; n];
        model.internal(&s0.q, &mut g, Some(&mut st.kt));
        let has_gyr = model.gyroscopic(&s0.v, &mut g, Some(&mut st.ct));
        let mut vdot = vec![0.0; n * m];
        for j in 0..m {
            let out = &mut vdot[j * n..(j + 1) * n];
            st.kt.mul_vec_add(-1.0, &q[j * n..(j + 1) * n], out);
            if has_gyr {
                st.ct.mul_vec_add(-1.0, &v[j * n..(j + 1) * n], out);
            }
        }
        let mut mlu = BandLu::new(n, model.half_bandwidth(), model.half_bandwidth());
        mlu.factor(model.mass())?;
        mlu.solve_many_in_place(&mut vdot, m);
        let z = vec![0.0; n * m];
        let work = Work { xp: z.clone(), vp: z.clone(), w: z.clone(), y: z };
        let (q, v, vdot) = (transpose(&q, n, m), transpose(&v, n, m), transpose(&vdot, n, m));
        Ok(Sensitivity { n, m, columns, q, v, a: vdot.clone(), vdot, work })
    }

    /// Propagates all columns across the step `st` has just taken (state `s` after the step),
    /// of size h, with N_s = `steps` steps per period (∂h/∂T = 1/N_s).
    pub fn propagate(&mut self, st: &Stepper, s: &State, h: f64, steps: usize) {
        let (n, m) = (self.n, self.m);
        let sc = st.scheme;
        let (am, af, gamma, beta) = (sc.alpha_m, sc.alpha_f, sc.gamma, sc.beta);
        let bp = sc.beta_prime(h);
        let gp = sc.gamma_prime(h);
        let flat = st.model.is_vector_space();
        let (_, _, per) = self.columns.offsets(n);
        let dhdt = 1.0 / steps as f64;
        let Work { xp, vp, w, y } = &mut self.work;
        let (q, v, vd, a) = (&mut self.q, &mut self.v, &mut self.vdot, &mut self.a);
        // r_a = (α_f V̇ - α_m A)/(1-α_m) is kept in `a` (A_n is not needed after x_p, v_p)
        let (c_ra_vd, c_ra_a) = (af / (1.0 - am), -am / (1.0 - am));
        for k in 0..n * m {
            let ra = c_ra_vd * vd[k] + c_ra_a * a[k];
            xp[k] = h * v[k] + h * h * (0.5 - beta) * a[k] + h * h * beta * ra;
            vp[k] = v[k] + h * (1.0 - gamma) * a[k] + h * gamma * ra;
            a[k] = ra;
        }
        if let Some(p) = per {
            // ∂x/∂h = x/h + h(½-β) a_n + hβ a_{n+1};  ∂v/∂h = (1-γ) a_n + γ a_{n+1}
            for i in 0..n {
                let (an, an1) = (st.a_prev[i], s.a[i]);
                xp[i * m + p] += dhdt * (st.x[i] / h + h * (0.5 - beta) * an + h * beta * an1);
                vp[i * m + p] += dhdt * ((1.0 - gamma) * an + gamma * an1);
            }
        }
        // w = Ad_{exp(-x)} Q_n + T(x) x_p
        if flat {
            for k in 0..n * m {
                w[k] = q[k] + xp[k];
            }
        } else {
            st.adj.apply_rows(q, w, m, false);
            st.tan.apply_rows(xp, w, m, true);
        }
        // S_t Y = -β' (C_t v_p + K_t w)
        y.fill(0.0);
        st.kt.mul_rows_add(-bp, w, y, m);
        if st.has_gyroscopic {
            st.ct.mul_rows_add(-bp, vp, y, m);
        }
        st.lu.solve_rows_in_place(y, m);
        let (c_v, c_a) = (gp / bp, (1.0 - af) / (1.0 - am));
        for k in 0..n * m {
            let yk = y[k];
            vd[k] = yk;
            v[k] = c_v * yk + vp[k];
            a[k] += c_a * yk;
            // reuse x_p for Y/β'
            xp[k] = yk / bp;
        }
        // Q_{n+1} = w + T(x) Y/β'
        if flat {
            for k in 0..n * m {
                q[k] = w[k] + xp[k];
            }
        } else {
            std::mem::swap(q, w);
            st.tan.apply_rows(xp, q, m, true);
        }
    }

    /// Turns `q` and `v` column-major (once, after the last step).
    pub fn finish(&mut self) {
        self.q = transpose(&self.q, self.m, self.n);
        self.v = transpose(&self.v, self.m, self.n);
    }
}

/// Scratch of the recursion (`n x m` by rows each), allocated once.
#[derive(Clone, Debug)]
struct Work {
    xp: Vec<f64>,
    vp: Vec<f64>,
    w: Vec<f64>,
    y: Vec<f64>,
}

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

use super::gen_alpha::{GenAlpha, State, StepError, Stepper};
use crate::linalg::BandLu;
use crate::linalg::band::LANES;
use crate::linalg::{PackedLu, PackedRows};
use crate::model::NodalBlocks;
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
/// While propagating they are stored in chunks of [`LANES`] columns, row by row (row i of a
/// chunk is one `[f64; LANES]`): a chunk's four blocks and the scratch of the recursion fit in
/// the L1 cache, and every band and nodal product accumulates a row of the chunk in registers.
/// Propagating the columns one at a time ran loops of the band's width (11); whole rows of all
/// columns streamed ~6 MB per step through L2. [`Self::finish`] turns `q` and `v`
/// column-major for the callers (the shooting Jacobian, the monodromy).
#[derive(Clone, Debug)]
pub struct Sensitivity {
    pub n: usize,
    pub m: usize,
    pub columns: Columns,
    /// `∂q(T)` column-major `n x m`, filled by [`Self::finish`]
    pub q: Vec<f64>,
    /// `∂v(T)` column-major `n x m`, filled by [`Self::finish`]
    pub v: Vec<f64>,
    chunks: Vec<Chunk>,
    work: Work,
}

/// `Q, V, V̇, A` for one chunk of `L` columns (`n` rows each): [`LANES`], or 1 for the single
/// direction of a matrix-free Jacobian-vector product ([`super::Tape::apply`]), whose 8-lane
/// sweep would carry seven idle lanes.
#[derive(Clone, Debug)]
pub(crate) struct Chunk<const L: usize = LANES> {
    /// first column of the chunk
    pub(super) first: usize,
    pub(super) q: Vec<[f64; L]>,
    pub(super) v: Vec<[f64; L]>,
    pub(super) vdot: Vec<[f64; L]>,
    pub(super) a: Vec<[f64; L]>,
}

/// Column-major `n x m` into chunks of `L` columns (padded with zero columns).
pub(super) fn to_lanes<const L: usize>(src: &[f64], n: usize, first: usize, m: usize) -> Vec<[f64; L]> {
    let mut out = vec![[0.0; L]; n];
    for l in 0..L {
        let j = first + l;
        if j < m {
            for (i, row) in out.iter_mut().enumerate() {
                row[l] = src[j * n + i];
            }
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
        let mut rjac = model.nodal_layout();
        if !model.is_vector_space() {
            model.nodal(qbar, NodalOp::Rjac, &mut rjac);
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
                    rjac.apply(&e, col);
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
        let chunks = (0..m.div_ceil(LANES))
            .map(|c| {
                let first = c * LANES;
                let vd = to_lanes(&vdot, n, first, m);
                Chunk { first, q: to_lanes(&q, n, first, m), v: to_lanes(&v, n, first, m), a: vd.clone(), vdot: vd }
            })
            .collect();
        let work = Work::new(n);
        Ok(Sensitivity { n, m, columns, q: Vec::new(), v: Vec::new(), chunks, work })
    }

    /// Propagates all columns across the step `st` has just taken (state `s` after the step),
    /// of size h, with N_s = `steps` steps per period (∂h/∂T = 1/N_s).
    pub fn propagate(&mut self, st: &Stepper, s: &State, h: f64, steps: usize) {
        let lin = Linearisation::of(st, s);
        let (_, _, per) = self.columns.offsets(self.n);
        propagate_chunks(&mut self.chunks, &mut self.work, &lin, h, steps, per);
    }

    /// The chunks, split in two for two threads: the first part, for the thread that also
    /// takes the steps, holds 2/5 of them (at 30 elements a step's Newton costs about as much
    /// as two chunks).
    pub(crate) fn halves(&mut self) -> (&mut [Chunk], &mut [Chunk], &mut Work, Option<usize>) {
        let half = (self.chunks.len() * 2 / 5).max(1);
        let (_, _, per) = self.columns.offsets(self.n);
        let (a, b) = self.chunks.split_at_mut(half);
        (a, b, &mut self.work, per)
    }

    /// Fills the column-major `q` and `v` (once, after the last step).
    pub fn finish(&mut self) {
        let (n, m) = (self.n, self.m);
        self.q = vec![0.0; n * m];
        self.v = vec![0.0; n * m];
        for ch in &self.chunks {
            for l in 0..LANES.min(m - ch.first) {
                let j = ch.first + l;
                for i in 0..n {
                    self.q[j * n + i] = ch.q[i][l];
                    self.v[j * n + i] = ch.v[i][l];
                }
            }
        }
    }
}

/// What one converged step leaves for the recursion: the scheme, `K_t`, `C_t`, the factored
/// `S_t`, `T(x)`, `Ad_{exp(-x)}`, x, a_n and a_{n+1}; borrowed from the stepper, or from a
/// [`Snapshot`] of it for a second thread.
pub(crate) struct Linearisation<'a> {
    pub scheme: GenAlpha,
    pub flat: bool,
    pub has_gyroscopic: bool,
    pub kt: &'a PackedRows,
    pub ct: &'a PackedRows,
    pub lu: &'a PackedLu,
    pub rjac: &'a NodalBlocks,
    pub adj: &'a NodalBlocks,
    pub x: &'a [f64],
    pub a_prev: &'a [f64],
    pub a_next: &'a [f64],
}

impl<'a> Linearisation<'a> {
    pub fn of(st: &'a Stepper, s: &'a State) -> Self {
        Linearisation {
            scheme: st.scheme,
            flat: st.model.is_vector_space(),
            has_gyroscopic: st.has_gyroscopic,
            kt: &st.kt_packed,
            ct: &st.ct_packed,
            lu: &st.lu_packed,
            rjac: &st.rjac,
            adj: &st.adj,
            x: &st.x,
            a_prev: &st.a_prev,
            a_next: &s.a,
        }
    }
}

/// An owned copy of a step's [`Linearisation`], reused from step to step (no allocation after
/// the first).
pub(crate) struct Snapshot {
    scheme: GenAlpha,
    flat: bool,
    has_gyroscopic: bool,
    kt: PackedRows,
    ct: PackedRows,
    lu: PackedLu,
    rjac: NodalBlocks,
    adj: NodalBlocks,
    x: Vec<f64>,
    a_prev: Vec<f64>,
    a_next: Vec<f64>,
}

impl Snapshot {
    pub fn new(st: &Stepper, s: &State) -> Self {
        let l = Linearisation::of(st, s);
        Snapshot {
            scheme: l.scheme,
            flat: l.flat,
            has_gyroscopic: l.has_gyroscopic,
            kt: l.kt.clone(),
            ct: l.ct.clone(),
            lu: l.lu.clone(),
            rjac: l.rjac.clone(),
            adj: l.adj.clone(),
            x: l.x.to_vec(),
            a_prev: l.a_prev.to_vec(),
            a_next: l.a_next.to_vec(),
        }
    }

    pub fn capture(&mut self, st: &Stepper, s: &State) {
        let l = Linearisation::of(st, s);
        (self.scheme, self.flat, self.has_gyroscopic) = (l.scheme, l.flat, l.has_gyroscopic);
        self.kt.copy_from(l.kt);
        self.ct.copy_from(l.ct);
        self.lu.copy_from(l.lu);
        self.rjac.copy_from(l.rjac);
        self.adj.copy_from(l.adj);
        self.x.copy_from_slice(l.x);
        self.a_prev.copy_from_slice(l.a_prev);
        self.a_next.copy_from_slice(l.a_next);
    }

    /// Takes the step `st` has just taken without copying it: the buffers the stepper leaves
    /// for the recursion are exchanged for this snapshot's, which the stepper overwrites at
    /// its next step (a tape keeps every step, and copying each one cost as much as forming
    /// `S_t`).
    pub fn take(&mut self, st: &mut Stepper, s: &State) {
        (self.scheme, self.flat, self.has_gyroscopic) = (st.scheme, st.model.is_vector_space(), st.has_gyroscopic);
        std::mem::swap(&mut self.kt, &mut st.kt_packed);
        std::mem::swap(&mut self.ct, &mut st.ct_packed);
        std::mem::swap(&mut self.lu, &mut st.lu_packed);
        std::mem::swap(&mut self.rjac, &mut st.rjac);
        std::mem::swap(&mut self.adj, &mut st.adj);
        std::mem::swap(&mut self.x, &mut st.x);
        std::mem::swap(&mut self.a_prev, &mut st.a_prev);
        self.a_next.copy_from_slice(&s.a);
    }

    pub fn view(&self) -> Linearisation<'_> {
        Linearisation {
            scheme: self.scheme,
            flat: self.flat,
            has_gyroscopic: self.has_gyroscopic,
            kt: &self.kt,
            ct: &self.ct,
            lu: &self.lu,
            rjac: &self.rjac,
            adj: &self.adj,
            x: &self.x,
            a_prev: &self.a_prev,
            a_next: &self.a_next,
        }
    }
}

/// The recursion over one step for `chunks`; `per` is the period column, if propagated.
///
/// One function on purpose: it is the innermost loop of shooting (n + 1 or 2n + 1 columns per
/// step), and its stages (right-hand side, banded solve, group updates) work on the same
/// chunk while it is in L1; split into calls over whole columns each stage would stream the
/// chunks through memory again.
pub(crate) fn propagate_chunks<const L: usize>(chunks: &mut [Chunk<L>], work: &mut Work<L>, lin: &Linearisation<'_>, h: f64, steps: usize, per: Option<usize>) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above)
        unsafe { propagate_chunks_avx2(chunks, work, lin, h, steps, per) };
        return;
    }
    propagate_chunks_in(chunks, work, lin, h, steps, per);
}

/// [`propagate_chunks`] compiled for AVX2: four lanes per instruction instead of SSE2's two.
/// Without FMA, so that every product and sum is rounded as in the SSE2 build: the same bits on
/// every x86-64 machine, which exact resume across hosts needs.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn propagate_chunks_avx2<const L: usize>(chunks: &mut [Chunk<L>], work: &mut Work<L>, lin: &Linearisation<'_>, h: f64, steps: usize, per: Option<usize>) {
    propagate_chunks_in(chunks, work, lin, h, steps, per);
}

#[inline(always)]
fn propagate_chunks_in<const L: usize>(chunks: &mut [Chunk<L>], work: &mut Work<L>, lin: &Linearisation<'_>, h: f64, steps: usize, per: Option<usize>) {
    let n = lin.x.len();
    let sc = lin.scheme;
    let (am, af, gamma, beta) = (sc.alpha_m, sc.alpha_f, sc.gamma, sc.beta);
    let bp = sc.beta_prime(h);
    let gp = sc.gamma_prime(h);
    let flat = lin.flat;
    let dhdt = 1.0 / steps as f64;
    let (c_ra_vd, c_ra_a) = (af / (1.0 - am), -am / (1.0 - am));
    let (cx_v, cx_a, cx_r) = (h, h * h * (0.5 - beta), h * h * beta);
    let (cv_a, cv_r) = (h * (1.0 - gamma), h * gamma);
    let (c_v, c_a, c_x) = (gp / bp, (1.0 - af) / (1.0 - am), 1.0 / bp);
    let Work { xp, vp, w, y } = work;
    // slices, not `&mut Vec`s: the loops below must not reload the vectors' pointers after
    // every store (that aliasing doubt kept them scalar)
    let (xp, vp, w, y) = (&mut xp[..], &mut vp[..], &mut w[..], &mut y[..]);
    let trapezoidal = am == af;
    for ch in chunks.iter_mut() {
        let first = ch.first;
        let (q, v, vd, a) = (&mut ch.q[..], &mut ch.v[..], &mut ch.vdot[..], &mut ch.a[..]);
        if trapezoidal {
            // α_m = α_f (ρ∞ = 1): A = V̇ at every step (A_0 = V̇_0, and the filter
            // relation then gives r_a = 0, A_{n+1} = Y = V̇_{n+1}), bit for bit: `a` is
            // neither read nor written, and the results equal the general branch's
            for (((xpi, vpi), vi), vdi) in xp.iter_mut().zip(vp.iter_mut()).zip(v.iter()).zip(vd.iter()) {
                for l in 0..L {
                    xpi[l] = cx_v * vi[l] + cx_a * vdi[l];
                    vpi[l] = vi[l] + cv_a * vdi[l];
                }
            }
        } else {
            // r_a = (α_f V̇ - α_m A)/(1-α_m) is kept in `a` (A_n is not needed after x_p, v_p)
            for ((((xpi, vpi), ai), vi), vdi) in xp.iter_mut().zip(vp.iter_mut()).zip(a.iter_mut()).zip(v.iter()).zip(vd.iter()) {
                for l in 0..L {
                    let ra = c_ra_vd * vdi[l] + c_ra_a * ai[l];
                    xpi[l] = cx_v * vi[l] + cx_a * ai[l] + cx_r * ra;
                    vpi[l] = vi[l] + cv_a * ai[l] + cv_r * ra;
                    ai[l] = ra;
                }
            }
        }
        if let Some(p) = per.filter(|p| (first..first + L).contains(p)) {
            // ∂x/∂h = x/h + h(½-β) a_n + hβ a_{n+1};  ∂v/∂h = (1-γ) a_n + γ a_{n+1}
            let l = p - first;
            for i in 0..n {
                let (an, an1) = (lin.a_prev[i], lin.a_next[i]);
                xp[i][l] += dhdt * (lin.x[i] / h + h * (0.5 - beta) * an + h * beta * an1);
                vp[i][l] += dhdt * ((1.0 - gamma) * an + gamma * an1);
            }
        }
        // w = Ad_{exp(-x)} Q_n + T(x) x_p
        if flat {
            for ((wi, qi), xpi) in w.iter_mut().zip(q.iter()).zip(xp.iter()) {
                for l in 0..L {
                    wi[l] = qi[l] + xpi[l];
                }
            }
        } else {
            lin.adj.apply_lanes(q, w, false);
            lin.rjac.apply_lanes(xp, w, true);
        }
        // S_t Y = -β' (C_t v_p + K_t w)
        y.fill([0.0; L]);
        lin.kt.mul_lanes_add(-bp, w, y);
        if lin.has_gyroscopic {
            lin.ct.mul_lanes_add(-bp, vp, y);
        }
        lin.lu.solve_lanes_in_place(y);
        if trapezoidal {
            for ((((yi, vdi), vi), xpi), vpi) in y.iter().zip(vd.iter_mut()).zip(v.iter_mut()).zip(xp.iter_mut()).zip(vp.iter()) {
                for l in 0..L {
                    let yk = yi[l];
                    vdi[l] = yk;
                    vi[l] = c_v * yk + vpi[l];
                    xpi[l] = c_x * yk;
                }
            }
        } else {
            for (((((yi, vdi), vi), ai), xpi), vpi) in y.iter().zip(vd.iter_mut()).zip(v.iter_mut()).zip(a.iter_mut()).zip(xp.iter_mut()).zip(vp.iter()) {
                for l in 0..L {
                    let yk = yi[l];
                    vdi[l] = yk;
                    vi[l] = c_v * yk + vpi[l];
                    ai[l] += c_a * yk;
                    // reuse x_p for Y/β'
                    xpi[l] = c_x * yk;
                }
            }
        }
        // Q_{n+1} = w + T(x) Y/β'
        if flat {
            for ((qi, wi), xpi) in q.iter_mut().zip(w.iter()).zip(xp.iter()) {
                for l in 0..L {
                    qi[l] = wi[l] + xpi[l];
                }
            }
        } else {
            q.copy_from_slice(w);
            lin.rjac.apply_lanes(xp, q, true);
        }
    }
}

/// Scratch of the recursion for one chunk of `L` columns, allocated once (one per thread).
#[derive(Clone, Debug)]
pub(crate) struct Work<const L: usize = LANES> {
    xp: Vec<[f64; L]>,
    vp: Vec<[f64; L]>,
    w: Vec<[f64; L]>,
    y: Vec<[f64; L]>,
}

impl<const L: usize> Work<L> {
    pub(super) fn new(n: usize) -> Self {
        let z = vec![[0.0; L]; n];
        Work { xp: z.clone(), vp: z.clone(), w: z.clone(), y: z }
    }
}

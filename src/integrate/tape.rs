//! The linearisation of every step of one integration, kept so that directional derivatives
//! of the flow can be propagated afterwards, one direction at a time (matrix-free
//! Newton-Krylov shooting, docs/method.md).
//!
//! Each converged step leaves the factored `S_t`, `K_t`, `C_t`, `T(x)`, `Ad_{exp(-x)}` and its
//! accelerations ([`Snapshot`]); [`Tape::apply`] runs the recursion of [`super::sensitivity`]
//! over the stored steps for the given start derivatives. The arithmetic per column is that of
//! the direct sensitivities: a direction `e_j` gives column j of the direct Jacobian bit for bit.
//! One factorisation per step serves every direction of a Newton iteration.

use super::gen_alpha::{State, StepError, Stepper};
use super::sensitivity::{Chunk, Snapshot, Work, propagate_chunks, to_lanes};
use crate::linalg::band::LANES;
use crate::linalg::{BandLu, BandMatrix};
use crate::model::{NodalBlocks, NodalOp};

/// What the start derivatives need: `K_t(q_0)`, `C_t(v_0)`, `T(q̄)` and the factored mass.
struct Start {
    kt: BandMatrix,
    ct: BandMatrix,
    has_gyroscopic: bool,
    rjac: NodalBlocks,
    mass: BandLu,
}

/// The stored linearisations of one integration in steps of `h`.
pub struct Tape {
    n: usize,
    flat: bool,
    h: f64,
    start: Option<Start>,
    /// a pool: the first `len` hold this integration's steps, the rest are reused next time
    snaps: Vec<Snapshot>,
    len: usize,
    /// threads for the chunks of one sweep (1 or 2): the bits are the same
    pub threads: usize,
}

impl Tape {
    pub fn new(n: usize, flat: bool) -> Self {
        Tape { n, flat, h: 0.0, start: None, snaps: Vec::new(), len: 0, threads: 1 }
    }

    /// Starts a recording at the initial state `s0` of `q(0) = q_base exp(q̄)`; the same
    /// assembly as [`super::Sensitivity::start`].
    pub fn begin(&mut self, st: &mut Stepper, s0: &State, qbar: &[f64], h: f64) -> Result<(), StepError> {
        let model = st.model;
        let mut rjac = model.nodal_layout();
        if !self.flat {
            model.nodal(qbar, NodalOp::Rjac, &mut rjac);
        }
        let mut g = vec![0.0; self.n];
        model.internal(&s0.q, &mut g, Some(&mut st.kt));
        let has_gyroscopic = model.gyroscopic(&s0.v, &mut g, Some(&mut st.ct));
        let mass = match self.start.take() {
            Some(s) => s.mass,
            None => {
                let w = model.half_bandwidth();
                let mut lu = BandLu::new(self.n, w, w);
                lu.factor(model.mass())?;
                lu
            }
        };
        self.start = Some(Start { kt: st.kt.clone(), ct: st.ct.clone(), has_gyroscopic, rjac, mass });
        (self.h, self.len) = (h, 0);
        Ok(())
    }

    /// Records the step `st` has just taken (state `s` after it), taking the stepper's
    /// linearisation buffers in exchange for a pooled snapshot's ([`Snapshot::take`]).
    pub fn push(&mut self, st: &mut Stepper, s: &State) {
        if self.len < self.snaps.len() {
            self.snaps[self.len].take(st, s);
        } else {
            self.snaps.push(Snapshot::new(st, s));
        }
        self.len += 1;
    }

    /// Steps recorded.
    pub fn len(&self) -> usize {
        self.len
    }

    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// `(∂q, ∂v)` after the first `span` recorded steps, column-major `n x m`, of the `m`
    /// directions `(δq̄, δv(0))` given as column-major `dq`, `dv` (`n x m`); lane `per` (if any)
    /// also carries the derivative by the duration of those steps, as the period column of
    /// [`super::Columns`] does for an integration of `span` steps (give it zero start columns
    /// for it alone). A recording of a whole period serves half-period shooting with `span`
    /// half its steps.
    pub fn apply(&self, dq: &[f64], dv: &[f64], m: usize, per: Option<usize>, span: usize) -> (Vec<f64>, Vec<f64>) {
        assert!(span <= self.len, "{span} steps of a recording of {}", self.len);
        let n = self.n;
        let start = self.start.as_ref().expect("a recorded integration");
        // Q_0 = T(q̄) δq̄, V_0 = δv, V̇_0 = A_0 = -M^{-1} (K_t Q_0 + C_t V_0)
        let mut q = vec![0.0; n * m];
        for j in 0..m {
            let (src, dst) = (&dq[j * n..(j + 1) * n], &mut q[j * n..(j + 1) * n]);
            if self.flat { dst.copy_from_slice(src) } else { start.rjac.apply(src, dst) }
        }
        let mut vdot = vec![0.0; n * m];
        for j in 0..m {
            let out = &mut vdot[j * n..(j + 1) * n];
            start.kt.mul_vec_add(-1.0, &q[j * n..(j + 1) * n], out);
            if start.has_gyroscopic {
                start.ct.mul_vec_add(-1.0, &dv[j * n..(j + 1) * n], out);
            }
        }
        start.mass.solve_many_in_place(&mut vdot, m);
        // a GMRES direction is one column (two with the period's): chunks of its width, not of
        // 8 lanes with the rest idle (the same arithmetic per column: 8.3 ms against 13.4 per
        // direction over a period at 240 elements, examples/sweep_timing)
        match m {
            1 => self.sweep::<1>(&q, dv, &vdot, m, per, span),
            2 => self.sweep::<2>(&q, dv, &vdot, m, per, span),
            _ => self.sweep::<LANES>(&q, dv, &vdot, m, per, span),
        }
    }

    /// The recursion over the first `span` steps for the start columns `(q, dv, vdot)`
    /// (column-major `n x m`) in chunks of `L` columns.
    fn sweep<const L: usize>(&self, q: &[f64], dv: &[f64], vdot: &[f64], m: usize, per: Option<usize>, span: usize) -> (Vec<f64>, Vec<f64>) {
        let n = self.n;
        let mut chunks: Vec<Chunk<L>> = (0..m.div_ceil(L))
            .map(|c| {
                let first = c * L;
                let vd = to_lanes(vdot, n, first, m);
                Chunk { first, q: to_lanes(q, n, first, m), v: to_lanes(dv, n, first, m), a: vd.clone(), vdot: vd }
            })
            .collect();
        let propagate = |chunks: &mut [Chunk<L>]| {
            let mut work = Work::<L>::new(n);
            for snap in &self.snaps[..span] {
                propagate_chunks(chunks, &mut work, &snap.view(), self.h, span, per);
            }
        };
        if self.threads >= 2 && chunks.len() >= 2 {
            // the chunks are independent: a helper sweeps the second part (Arnoldi's blocks of
            // three 8-lane chunks: two here, one there), each chunk with the same arithmetic
            let half = chunks.len().div_ceil(2);
            let (mine, theirs) = chunks.split_at_mut(half);
            std::thread::scope(|scope| {
                scope.spawn(|| propagate(theirs));
                propagate(mine);
            });
        } else {
            propagate(&mut chunks);
        }
        let (mut qt, mut vt) = (vec![0.0; n * m], vec![0.0; n * m]);
        for ch in &chunks {
            for l in 0..L.min(m - ch.first) {
                let j = ch.first + l;
                for i in 0..n {
                    qt[j * n + i] = ch.q[i][l];
                    vt[j * n + i] = ch.v[i][l];
                }
            }
        }
        (qt, vt)
    }
}

//! Modal and harmonic content of an orbit, and the labels of internal resonances ("5:1 with
//! NNM3"): the displacement `d(t) = log(q_ref^{-1} q(t))` is projected on the M-orthonormal
//! linear modes, `η_k(t) = φ_kᵀ M d(t)`, and each `η_k` is split into harmonics of the orbit's
//! frequency by an FFT over the N_s samples of one period.

use crate::integrate::{Observer, State};
use crate::modal::Mode;
use crate::model::Model;
use rustfft::{FftPlanner, num_complex::Complex};
use serde::{Deserialize, Serialize};

/// Records the modal coordinates of every step of one period (N_s x modes numbers).
pub struct ModalRecorder<'a> {
    model: &'a dyn Model,
    /// `M φ_k` for the recorded modes
    mphi: Vec<Vec<f64>>,
    d: Vec<f64>,
    /// per step, the modal coordinates
    pub samples: Vec<Vec<f64>>,
}

impl<'a> ModalRecorder<'a> {
    pub fn new(model: &'a dyn Model, modes: &[Mode]) -> Self {
        let n = model.ndof();
        let mphi = modes
            .iter()
            .map(|m| {
                let mut v = vec![0.0; n];
                model.mass().mul_t_vec_add(1.0, &m.shape, &mut v);
                v
            })
            .collect();
        ModalRecorder { model, mphi, d: vec![0.0; n], samples: Vec::new() }
    }
}

impl Observer for ModalRecorder<'_> {
    fn observe(&mut self, step: usize, _t: f64, s: &State) {
        if step == 0 {
            self.samples.clear();
        }
        self.model.difference(self.model.reference(), &s.q, &mut self.d);
        self.samples.push(self.mphi.iter().map(|m| m.iter().zip(&self.d).map(|(a, b)| a * b).sum()).collect());
    }
}

/// The strongest internal resonance of an orbit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Interaction {
    /// 1-based linear mode that joins
    pub mode: usize,
    /// harmonic of the orbit's frequency it responds at
    pub harmonic: usize,
    /// its share of the orbit's modal energy (`½ ω_k² |c_kj|²` summed over all k, j)
    pub share: f64,
}

impl Interaction {
    pub fn label(&self) -> String {
        format!("{}:1 with NNM{}", self.harmonic, self.mode)
    }
}

/// Energy `½ ω_k² |c_kj|²` of each mode k at each harmonic j (j = 0 .. N/2) of one period.
pub fn harmonic_energies(samples: &[Vec<f64>], modes: &[Mode]) -> Vec<Vec<f64>> {
    // the last sample closes the period (it equals the first): drop it
    let ns = samples.len().saturating_sub(1);
    let mut planner = FftPlanner::<f64>::new();
    let fft = planner.plan_fft_forward(ns.max(1));
    modes
        .iter()
        .enumerate()
        .map(|(k, m)| {
            let mut buf: Vec<Complex<f64>> = samples[..ns].iter().map(|s| Complex::new(s[k], 0.0)).collect();
            fft.process(&mut buf);
            (0..=ns / 2)
                .map(|j| {
                    // one-sided amplitude of harmonic j
                    let c = buf[j].norm() / ns as f64 * if j == 0 { 1.0 } else { 2.0 };
                    0.5 * m.omega * m.omega * c * c
                })
                .collect()
        })
        .collect()
}

/// The interaction of an orbit of frequency `f` on the branch of mode `main` (1-based): the
/// (mode k ≠ main, harmonic j ≥ `min_harmonic`, at least 2) with the largest energy among
/// those near resonance, `|j f - f_k| < 0.2 f_k` (the linear f_k; the window absorbs the
/// modes' own hardening).
pub fn interaction(samples: &[Vec<f64>], modes: &[Mode], main: usize, f: f64, min_harmonic: usize) -> Option<Interaction> {
    if samples.len() < 8 {
        return None;
    }
    let e = harmonic_energies(samples, modes);
    let total: f64 = e.iter().flatten().sum();
    let mut best: Option<Interaction> = None;
    for (k, row) in e.iter().enumerate() {
        if k + 1 == main {
            continue;
        }
        for (j, &ej) in row.iter().enumerate().skip(min_harmonic.max(2)) {
            let fk = modes[k].frequency_hz;
            if ((j as f64) * f - fk).abs() < 0.2 * fk && best.as_ref().is_none_or(|b| ej / total > b.share) {
                best = Some(Interaction { mode: k + 1, harmonic: j, share: ej / total });
            }
        }
    }
    best
}

//! Modal and harmonic content of an orbit, and the labels of internal resonances ("5:1 with
//! NNM3"): the displacement `d(t) = log(q_ref^{-1} q(t))` is projected on the M-orthonormal
//! linear modes, `η_k(t) = φ_kᵀ M d(t)`, and each `η_k` is split into harmonics of the orbit's
//! frequency by an FFT over the N_s samples of one period.

use crate::integrate::{Observer, State};
use crate::modal::Mode;
use crate::model::Model;
use rustfft::{FftPlanner, num_complex::Complex};
use serde::{Deserialize, Serialize};
use std::borrow::Cow;

/// Records the modal coordinates of every step of one period (N_s x modes numbers).
pub struct ModalRecorder<'a> {
    model: &'a dyn Model,
    /// `M φ_k` for the recorded modes, column-major `n x modes` ([`ModalRecorder::projection`])
    mphi: Cow<'a, [f64]>,
    modes: usize,
    /// per step, the displacement `log(q_ref⁻¹ q)`, column-major `n x steps`
    displacements: Vec<f64>,
}

impl<'a> ModalRecorder<'a> {
    pub fn new(model: &'a dyn Model, modes: &[Mode]) -> Self {
        ModalRecorder { model, mphi: Cow::Owned(Self::projection(model, modes)), modes: modes.len(), displacements: Vec::new() }
    }

    /// A recorder with the `projection` of [`Self::projection`] for `modes` modes, made once
    /// for many orbits (at 240 elements, 717 products with the mass matrix per orbit).
    pub fn with_projection(model: &'a dyn Model, projection: &'a [f64], modes: usize) -> Self {
        assert_eq!(projection.len(), model.ndof() * modes, "a projection of {modes} modes");
        ModalRecorder { model, mphi: Cow::Borrowed(projection), modes, displacements: Vec::new() }
    }

    /// `M φ_k` for the `modes`, column-major `n x modes`.
    pub fn projection(model: &dyn Model, modes: &[Mode]) -> Vec<f64> {
        let n = model.ndof();
        let mut mphi = vec![0.0; n * modes.len()];
        for (m, out) in modes.iter().zip(mphi.chunks_exact_mut(n.max(1))) {
            model.mass().mul_t_vec_add(1.0, &m.shape, out);
        }
        mphi
    }

    /// Per step observed, the modal coordinates `φ_kᵀ M d`: one matrix product over the
    /// period instead of one per step (at 240 elements the 717 modes' projections of every step
    /// were an eighth of a matrix-free point).
    pub fn samples(&self) -> Vec<Vec<f64>> {
        let n = self.model.ndof();
        let steps = self.displacements.len() / n.max(1);
        if n == 0 || steps == 0 || self.modes == 0 {
            return vec![Vec::new(); steps];
        }
        let c = crate::linalg::dense::transpose_times(&self.mphi, &self.displacements, n, self.modes, steps);
        c.chunks_exact(self.modes).map(<[f64]>::to_vec).collect()
    }
}

impl Observer for ModalRecorder<'_> {
    fn observe(&mut self, step: usize, _t: f64, s: &State) {
        if step == 0 {
            self.displacements.clear();
        }
        let n = self.model.ndof();
        let at = self.displacements.len();
        self.displacements.resize(at + n, 0.0);
        self.model.difference(self.model.reference(), &s.q, &mut self.displacements[at..]);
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

/// The frequency at which the trapezoidal rule (ρ∞ = 1) carries a linear mode of frequency `f_k`
/// on orbits of frequency `f` with `steps` steps per period (h = 1/(steps f)): the rotation per
/// step `ω_num h = 2 atan(ω h / 2)`. A resolved mode keeps its frequency (`π f_k/(steps f)`
/// small); an unresolved one is seen below the step's Nyquist frequency, at
/// `steps f/π atan(π f_k/(steps f))`, and that is where the discrete orbit meets it.
pub fn discrete_frequency(f_k: f64, f: f64, steps: usize) -> f64 {
    let nf = steps as f64 * f;
    nf / std::f64::consts::PI * (std::f64::consts::PI * f_k / nf).atan()
}

/// Harmonics of an orbit with `steps` steps per period that the step resolves: at least
/// [`STEPS_PER_CYCLE`] steps per cycle.
pub fn resolved_harmonics(steps: usize) -> usize {
    steps / STEPS_PER_CYCLE
}

/// Steps per cycle from which a harmonic counts as resolved: at 16 the trapezoidal rule's
/// frequency error `(ωh)²/12` is 1.3 %, so a tongue with a mode met at a higher harmonic is
/// misplaced by more (the cantilever's 27:1 interaction with NNM9 at 256 steps, 9.5 steps per
/// cycle: NNM9 is seen at 1281 Hz instead of 1332 Hz, and the tongue 3.8 % low). At 8 that
/// tongue counted as resolved and held the branch at 46.56 Hz.
pub const STEPS_PER_CYCLE: usize = 16;

/// Share of an orbit's modal energy (`harmonic_energies`) at harmonics the time step does not
/// resolve (above [`resolved_harmonics`]), all modes together. A smooth orbit holds little
/// there; one caught in an interaction with a mode the step cannot follow holds percents
/// (cantilever NNM2 at 256 steps: 1.3e-12 at 48.59 Hz, 5e-3 at 47.70 Hz and 19 % at 47.73 Hz
/// on the tongue where NNM10 at harmonic 33 and NNM14 at 63 grow).
pub fn unresolved_share(energies: &[Vec<f64>], steps: usize) -> f64 {
    let total: f64 = energies.iter().flatten().sum();
    if !(total > 0.0) {
        return 0.0;
    }
    let from = resolved_harmonics(steps) + 1;
    energies.iter().map(|row| row.iter().skip(from).sum::<f64>()).sum::<f64>() / total
}

/// Energy in the octave above the resolved harmonics over that in the octave below, `(N/16,
/// N/8]` over `(N/32, N/16]` (all modes). A smooth orbit's spectrum decays with the harmonic
/// and the ratio is small (cantilever NNM2 at 256 steps: under 0.002 on the backbone from 48.6
/// to 47.8 Hz, 0.009-0.02 at 46.7-46.8 Hz); content that a resonance with an unresolved mode
/// puts there makes it large (0.23 in the neck of such a tongue at 47.72 Hz, 4.5 a point
/// further in, 215 inside).
pub fn octave_ratio(energies: &[Vec<f64>], steps: usize) -> f64 {
    let r = resolved_harmonics(steps);
    let band = |from: usize, to: usize| -> f64 { energies.iter().map(|row| row.iter().take(to + 1).skip(from + 1).sum::<f64>()).sum() };
    let below = band(r / 2, r);
    if below > 0.0 { band(r, 2 * r) / below } else { f64::INFINITY }
}

/// The interaction of an orbit of frequency `f` on the branch of mode `main` (1-based),
/// integrated with `steps` steps per period, from its [`harmonic_energies`]: the (mode k ≠
/// main, harmonic j ≥ `min_harmonic`,
/// at least 2) with the largest energy among those near resonance, `|j f - f_k| < 0.2 f_k`,
/// where f_k is the mode's linear frequency as the step carries it ([`discrete_frequency`]:
/// the same for resolved modes; the window absorbs the modes' own hardening).
pub fn interaction(e: &[Vec<f64>], modes: &[Mode], main: usize, f: f64, min_harmonic: usize, steps: usize) -> Option<Interaction> {
    let total: f64 = e.iter().flatten().sum();
    let mut best: Option<Interaction> = None;
    for (k, row) in e.iter().enumerate() {
        if k + 1 == main {
            continue;
        }
        let fk = discrete_frequency(modes[k].frequency_hz, f, steps);
        for (j, &ej) in row.iter().enumerate().skip(min_harmonic.max(2)) {
            if ((j as f64) * f - fk).abs() < 0.2 * fk && best.as_ref().is_none_or(|b| ej / total > b.share) {
                best = Some(Interaction { mode: k + 1, harmonic: j, share: ej / total });
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::modal::ModeKind;

    /// The trapezoidal rule's rotation per step for `ẍ = -ω² x`: the argument of the
    /// eigenvalues of its amplification matrix, measured against `discrete_frequency`.
    #[test]
    fn discrete_frequency_is_the_trapezoidal_rules_phase_per_step() {
        let (f, steps) = (48.0, 256);
        let h = 1.0 / (f * steps as f64);
        for f_k in [52.0, 1300.0, 3812.0, 25_000.0, 160_000.0] {
            let w = 2.0 * std::f64::consts::PI * f_k;
            // x_{n+1} = x_n + h v_n + h²/4 (a_n + a_{n+1}), v_{n+1} = v_n + h/2 (a_n + a_{n+1}),
            // a = -ω² x: one step from (1, 0) and from (0, 1) gives the matrix [[p, q], [r, s]]
            let step = |x: f64, v: f64| {
                let x1 = (x + h * v - 0.25 * h * h * w * w * x) / (1.0 + 0.25 * h * h * w * w);
                (x1, v - 0.5 * h * w * w * (x + x1))
            };
            let ((p, r), (q, s)) = (step(1.0, 0.0), step(0.0, 1.0));
            // det = 1 (no dissipation at ρ∞ = 1): eigenvalues e^{±iθ}, cos θ = trace / 2
            assert!((p * s - q * r - 1.0).abs() < 1e-12);
            let theta = (0.5 * (p + s)).clamp(-1.0, 1.0).acos();
            let measured = theta / (2.0 * std::f64::consts::PI * h);
            let formula = discrete_frequency(f_k, f, steps);
            assert!((measured - formula).abs() < 1e-9 * formula, "{f_k} Hz: {measured} against {formula}");
        }
        // resolved: the same frequency to (π f_k/(N f))²/3; unresolved: below Nyquist (N f / 2)
        let x = std::f64::consts::PI * 52.0 / (f * steps as f64);
        let lag = 1.0 - discrete_frequency(52.0, f, steps) / 52.0;
        assert!((lag / (x * x / 3.0) - 1.0).abs() < 0.01, "lag {lag:e}");
        let nyquist = 0.5 * f * steps as f64;
        assert!(discrete_frequency(160_000.0, f, steps) < nyquist && discrete_frequency(160_000.0, f, steps) > 0.9 * nyquist);
    }

    fn mode(index: usize, frequency_hz: f64) -> Mode {
        Mode { index, frequency_hz, kind: ModeKind::Bending, axial_fraction: 0.0, shape: vec![], omega: 2.0 * std::f64::consts::PI * frequency_hz }
    }

    /// Synthetic modal samples: mode 1 at harmonic 1, mode 2 at harmonic 24, whose energy
    /// `½ ω² c²` share is known; harmonic 24 is beyond the 16 that 256 steps resolve, and
    /// within the 32 of 512 steps.
    #[test]
    fn unresolved_share_counts_the_harmonics_above_the_steps_resolution() {
        let modes = [mode(1, 1.0), mode(2, 24.0)];
        let (c1, c2) = (1.0, 2e-3);
        let samples = |steps: usize| -> Vec<Vec<f64>> {
            (0..=steps)
                .map(|i| {
                    let t = i as f64 / steps as f64 * 2.0 * std::f64::consts::PI;
                    vec![c1 * t.cos(), c2 * (24.0 * t).cos()]
                })
                .collect()
        };
        let (e1, e2) = (0.5 * modes[0].omega.powi(2) * c1 * c1, 0.5 * modes[1].omega.powi(2) * c2 * c2);
        let expected = e2 / (e1 + e2);
        let share = unresolved_share(&harmonic_energies(&samples(256), &modes), 256);
        assert!((share - expected).abs() < 1e-12, "{share} against {expected}");
        assert_eq!(resolved_harmonics(256), 16);
        assert!(unresolved_share(&harmonic_energies(&samples(512), &modes), 512) < 1e-25);
        // all of the high content lies in the octave above the resolved harmonics (17..32)
        // (the octave below holds only the FFT's round-off)
        assert!(octave_ratio(&harmonic_energies(&samples(256), &modes), 256) > 1e20);
        // and it is labelled with the mode at its discrete frequency (24 Hz seen at 23.8)
        let i = interaction(&harmonic_energies(&samples(256), &modes), &modes, 1, 1.0, 2, 256).expect("an interaction");
        assert_eq!((i.mode, i.harmonic), (2, 24));
        assert!((i.share - expected).abs() < 1e-12);
    }
}

//! Internal-resonance tongues (docs/tongues.md): the classification of each point (a fold and
//! its interaction, what the point holds of the tongues the run skips), the skip rule, the jump
//! over a tongue, and branch switching onto another mode's tongue.
//!
//! A tongue is where the branch meets another mode `k` at harmonic `j` (`j f ≈ f_k`): the
//! secondary mode's share of the orbit's energy grows and the branch turns back in frequency.
//! [`TonguePolicy`] says which tongues a run follows and which it jumps over.

use super::branch::{BranchPoint, Checkpoint, SkippedTongue, SpecialKind, SpecialPoint};
use super::continuation::{Attempt, Continuation, EngineError, Sink, unit_border};
use super::harmonics::{harmonic_energies, interaction, octave_ratio, resolved_harmonics, unresolved_share};
use super::params::TonguePolicy;

/// Share of the modal energy at unresolved harmonics ([`unresolved_share`]) from which an orbit
/// counts as inside a tongue the time step cannot follow ([`TonguePolicy::skip_unresolved`]).
/// Far below the tongue share because the content is a symptom, not the interaction's size:
/// measured on the cantilever's NNM2 (256 steps) it is 1.3e-12 at 48.59 Hz, 1.4e-9 at 47.93
/// Hz and 1.6e-8 at 47.79 Hz on the backbone, 3.5e-6 and 7e-5 at 47.72 and 47.71 Hz in the
/// neck, then 5e-3 at 47.70 Hz and 19 % at 47.73 Hz inside the tongue where NNM10 at harmonic
/// 33 and NNM14 at 63 grow. A jump started from 1 % (47.70 Hz) starts inside the neck and
/// misses; from here it lands beyond, at 47.55 Hz. At larger amplitude the backbone's own
/// content passes 1e-6 (1.2e-6 at 46.74 Hz, 11.7 thicknesses): hence also [`UNRESOLVED_RATIO`].
pub const UNRESOLVED_SHARE: f64 = 1e-6;

/// [`octave_ratio`] from which content at unresolved harmonics counts as a tongue's (with
/// [`UNRESOLVED_SHARE`]): the spectrum no longer decays past the resolved harmonics, so the
/// content is a resonance's, not the tail of a smooth orbit or the leak of a tongue at resolved
/// harmonics (which `skip_from_harmonic` handles). Without it the cantilever's own unresolved
/// content (1.2e-6 at 46.74 Hz, ratio 0.02) would set the rule off on the backbone, where a
/// jump cannot land, and keep it set from there on.
pub const UNRESOLVED_RATIO: f64 = 0.25;

/// A tongue jump tries these relative increases of the main mode's amplitude, in order.
const AMPLITUDE_JUMPS: [f64; 8] = [0.02, 0.03, 0.045, 0.07, 0.1, 0.15, 0.22, 0.33];

/// A tongue jump's predictor direction ([`Continuation::jump_predictors`]).
#[derive(Clone, Copy, PartialEq, Eq)]
enum JumpPredictor {
    /// the main mode's shape φ, with its own period guess
    ModeShape,
    /// along the last tangent, its period with it
    Tangent,
}

impl JumpPredictor {
    fn name(self) -> &'static str {
        match self {
            JumpPredictor::ModeShape => "mode shape",
            JumpPredictor::Tangent => "tangent",
        }
    }
}

/// The end of a tongue jump.
pub(super) enum Jump {
    Landed(Box<BranchPoint>),
    Missed,
    Cancelled,
}

/// A tongue the run skips, as found in one orbit: what it is (a [`SpecialKind::TongueJump`]
/// to be), which it is, and the share of the orbit's energy it holds.
pub(super) struct Skippable {
    pub special: SpecialPoint,
    pub id: SkippedTongue,
    pub share: f64,
}

/// Whether a step of scaled length `step` from `from` to an orbit of period `period_s` turns
/// the period back (a fold), and the branch's trend after it ([`Checkpoint::period_trend`]).
/// A fold is where the period, having moved one way, moves the other: the frequency turns back
/// along the branch between `from` and the new point. The secants of the steps decide it, not
/// the sign of the tangent's period component: where the frequency barely moves that component
/// is smaller than its error (a near-singular shooting Jacobian: docs/method.md), while the
/// converged periods keep their differences. A change within the round-off of the period
/// itself says nothing: the trend carries over.
pub(super) fn period_turn(from: &Checkpoint, period_s: f64, step: f64) -> (bool, f64) {
    let dt = period_s - from.period_s;
    if !(dt.abs() > 64.0 * f64::EPSILON * from.period_s) || !(step > 0.0) {
        return (false, from.period_trend);
    }
    let fold = from.period_trend != 0.0 && (dt > 0.0) != (from.period_trend > 0.0);
    (fold, dt / (step * from.period_scale_s))
}

impl Continuation<'_> {
    /// Classifies the point just finished (its modal samples are in `last_modal`) against the
    /// checkpoint it was stepped from: a fold when the step moved the period the other way from
    /// the branch's trend ([`period_turn`]), with the orbit's strongest interaction ("5:1 with
    /// NNM3") when that holds at least [`TonguePolicy::share`] (a fold under it is a turning
    /// point of the backbone itself, not a tongue). Also records the period's trend and the
    /// share of what the run skips and which tongue it is ([`Checkpoint::period_trend`],
    /// [`Checkpoint::tongue_share`], [`Checkpoint::skipped`]).
    pub(super) fn classify(&self, p: &mut BranchPoint, from: &Checkpoint) {
        let k = self.shooter.unknowns();
        let (fold, trend) = period_turn(from, p.period_s, p.step);
        p.checkpoint.period_trend = trend;
        // the tangents' period components beside the secant: on a flat branch they are noise
        // (docs/method.md, "Folds and labels")
        tracing::debug!(seq = p.seq, from = from.tangent[k], to = p.checkpoint.tangent[k], trend, step = p.step, fold, "fold test");
        let energies = self.last_energies();
        if fold {
            let steps = self.shooter.options.steps_per_period;
            let strongest = energies.as_ref().and_then(|e| interaction(e, &self.modes, self.problem.mode, p.frequency_hz, 2, steps));
            p.special.push(SpecialPoint::fold(strongest.filter(|i| i.share >= self.tongues.share)));
        }
        let Some(energies) = energies else { return };
        let skipped = self.skippable(&energies, p.frequency_hz);
        p.checkpoint.tongue_share = skipped.as_ref().map_or(0.0, |s| s.share);
        p.checkpoint.skipped = skipped.map(|s| self.sticky(s.id, from));
    }

    /// The skipped tongue a point holds, as recorded: an interaction at a harmonic the time step
    /// does not resolve keeps the tongue of the point it was stepped from, if any. Such
    /// interactions take turns as the strongest while a branch climbs a resolved tongue (the
    /// arch's NNM1: 42:1 with NNM12 and 137:1 with NNM28 about the 9:1 with NNM5), and a
    /// tongue recorded anew at each turn would try a jump at each.
    fn sticky(&self, id: SkippedTongue, from: &Checkpoint) -> SkippedTongue {
        let resolved = resolved_harmonics(self.shooter.options.steps_per_period) as u32;
        match (id, from.skipped) {
            (SkippedTongue::Interaction { harmonic, .. }, Some(before)) if harmonic > resolved && from.tongue_share > 0.0 => before,
            _ => id,
        }
    }

    /// [`harmonic_energies`] of the point just finished (`last_modal`); none from too few samples.
    pub(super) fn last_energies(&self) -> Option<Vec<Vec<f64>>> {
        (self.last_modal.len() >= 8).then(|| harmonic_energies(&self.last_modal, &self.modes))
    }

    /// What an orbit holds of the tongues the run skips ([`TonguePolicy`]), when at least the
    /// tongue share: its strongest interaction at a harmonic from `skip_from_harmonic` on, or
    /// with `skip_unresolved` its content at unresolved harmonics when at least
    /// [`UNRESOLVED_SHARE`] and past [`UNRESOLVED_RATIO`], whichever is larger. `energies`: its
    /// [`harmonic_energies`].
    pub(super) fn skippable(&self, energies: &[Vec<f64>], frequency_hz: f64) -> Option<Skippable> {
        let TonguePolicy { skip_from_harmonic, share: threshold, skip_unresolved } = self.tongues;
        let (main, steps) = (self.problem.mode, self.shooter.options.steps_per_period);
        let jump = |interaction, unresolved_above| SpecialPoint { kind: SpecialKind::TongueJump, interaction, unresolved_above };
        let mut best =
            skip_from_harmonic.and_then(|k| interaction(energies, &self.modes, main, frequency_hz, k, steps)).filter(|i| i.share >= threshold).map(|i| {
                Skippable { share: i.share, id: SkippedTongue::Interaction { mode: i.mode as u32, harmonic: i.harmonic as u32 }, special: jump(Some(i), None) }
            });
        if skip_unresolved {
            let share = unresolved_share(energies, steps);
            if share >= UNRESOLVED_SHARE && octave_ratio(energies, steps) >= UNRESOLVED_RATIO && best.as_ref().is_none_or(|b| share > b.share) {
                let resolved = resolved_harmonics(steps);
                let strongest = interaction(energies, &self.modes, main, frequency_hz, resolved + 1, steps);
                best = Some(Skippable { share, id: SkippedTongue::Unresolved, special: jump(strongest, Some(resolved)) });
            }
        }
        best
    }

    /// The tongue the point just finished entered, for the label of a jump over it.
    pub(super) fn entered_tongue(&self, frequency_hz: f64) -> SpecialPoint {
        let found = self.last_energies().and_then(|e| self.skippable(&e, frequency_hz));
        found.map_or(SpecialPoint { kind: SpecialKind::TongueJump, interaction: None, unresolved_above: None }, |s| s.special)
    }

    /// Jumps over the tongue whose neck the step from `cp` entered (at `entered`). Along the
    /// tangent the branch turns smoothly into the tongue, so a longer pseudo-arclength step
    /// only lands further up the tongue. The jump instead fixes the main mode's modal
    /// coordinate `a = φ_mainᵀ M q̄` at `(1 + f) a_cp` for the fractions f of
    /// [`AMPLITUDE_JUMPS`] (the corrector's border is `M φ_main`; the predictor adds `f a_cp φ`,
    /// or failing that moves along `cp`'s tangent until the main coordinate has grown by
    /// `f a_cp`, and extrapolates the period along the tangent). On a tongue the energy goes to
    /// the secondary mode while the main amplitude stalls, so a large enough `a` has no orbit on
    /// the tongue and the corrector finds the backbone beyond it. A landing counts when it is no
    /// fold, lies beyond `entered` in frequency, holds less of the skipped harmonics than
    /// `entered` (inside, the share only grows) and its tangent, turned to grow the main mode,
    /// moves the frequency the way the branch travels (docs/tongues.md).
    pub(super) fn jump(&mut self, cp: &Checkpoint, entered: &BranchPoint, tongue: SpecialPoint, sink: &mut dyn Sink) -> Result<Jump, EngineError> {
        let (n, k) = (self.model.ndof(), self.shooter.unknowns());
        let (l, t_ref) = (self.problem.length_scale_m, cp.period_scale_s);
        // the direction the branch travels in frequency (dT < 0: rising; the period's trend,
        // else at a branch's first point the tangent's) and in the main mode
        let rising = if cp.period_trend != 0.0 { cp.period_trend < 0.0 } else { cp.tangent[k] < 0.0 };
        let mphi = self.mass_times_mode(self.problem.mode);
        // φ_mainᵀ M x: the main mode's coordinate of a displacement, or its growth along a tangent
        let modal = |x: &[f64]| -> f64 { mphi.iter().zip(&x[..n]).map(|(a, b)| a * b).sum() };
        let growth = modal(&cp.tangent);
        let mut d = vec![0.0; n];
        self.model.difference(self.model.reference(), &cp.q_base, &mut d);
        let a_cp = modal(&d);
        // dT/da along the tangent (a = l φᵀM u_q per unit of s)
        let dt_da = if growth.abs() > 1e-12 { t_ref * cp.tangent[k] / (l * growth) } else { 0.0 };
        // The mode shape's period guess: along the tangent when it grows the main amplitude |a|.
        // Where it does not, the step from `cp` started up the tongue and the tangent's slope is
        // the tongue's (clamped-clamped NNM1 at 120 elements, 11:1 with NNM7 at 132.6 Hz: the
        // wrong sign); the backbone's secant from rest in (a², f²) is used instead,
        // f² = f₀² + (f_cp² - f₀²)(a/a_cp)², which holds for a Duffing-like backbone and gives
        // the sign of a softening one. Held at the tongue's frequency, the guesses of that case
        // all failed.
        let tangent_guess = growth * a_cp > 0.0;
        let (f0, f_cp) = (self.modes[self.problem.mode - 1].frequency_hz, 1.0 / cp.period_s);
        let mode_shape_period = |fraction: f64| {
            if tangent_guess { cp.period_s + fraction * a_cp * dt_da } else { 1.0 / (f0 * f0 + (f_cp * f_cp - f0 * f0) * (1.0 + fraction).powi(2)).sqrt() }
        };
        let border = unit_border(&mphi, k);
        for (predictor, along) in self.jump_predictors(cp, growth) {
            for fraction in AMPLITUDE_JUMPS {
                if sink.cancelled() {
                    return Ok(Jump::Cancelled);
                }
                let da = fraction * a_cp;
                let qbar: Vec<f64> = self.padded(&along.iter().map(|p| da * p).collect::<Vec<f64>>());
                let period = match predictor {
                    JumpPredictor::ModeShape => mode_shape_period(fraction),
                    JumpPredictor::Tangent => cp.period_s + da * dt_da,
                };
                if !(period > 0.0) {
                    break;
                }
                // the jump's length in the scaled unknowns, recorded as the point's step
                let zj = (self.shooter.length_norm(&qbar).powi(2) / (l * l) + ((period - cp.period_s) / t_ref).powi(2)).sqrt();
                match self.attempt(cp, qbar, period, &border, zj, sink)? {
                    Attempt::Point(mut p) => {
                        let beyond = (p.frequency_hz > entered.frequency_hz) == rising;
                        // The landing's tangent is oriented as cp's was (the corrector's
                        // chart), which in a neck may already run up the tongue, against the
                        // main amplitude. Beyond the tongue the branch goes on where |a| grows:
                        // that orientation is the jump's.
                        if modal(&p.checkpoint.tangent) * a_cp < 0.0 {
                            p.checkpoint.tangent.iter_mut().for_each(|v| *v = -*v);
                        }
                        let out = p.checkpoint.tongue_share < entered.checkpoint.tongue_share;
                        let fold = p.is_fold();
                        // growing |a|, the landing's frequency must move the way the branch
                        // travels (the secants' trend: in a neck the sign of cp's tangent
                        // component is noise), else the next step returns into the tongue
                        let turned = (p.checkpoint.tangent[k] < 0.0) != rising;
                        tracing::debug!(
                            seq = p.seq,
                            predictor = predictor.name(),
                            fraction,
                            frequency_hz = p.frequency_hz,
                            share = p.checkpoint.tongue_share,
                            fold,
                            turned,
                            beyond,
                            "tongue jump"
                        );
                        if !fold && !turned && beyond && out {
                            p.special.push(tongue);
                            p.checkpoint.step = self.next_step(cp.step, p.iterations);
                            return Ok(Jump::Landed(p));
                        }
                    }
                    Attempt::Cancelled => return Ok(Jump::Cancelled),
                    Attempt::Failed => tracing::debug!(seq = cp.seq + 1, predictor = predictor.name(), fraction, period, "tongue jump: corrector failed"),
                }
            }
        }
        Ok(Jump::Missed)
    }

    /// The jump's predictor directions per unit of the main coordinate: first the mode shape φ,
    /// then along the tangent until the main coordinate has grown by one. The tangent carries the
    /// axial shortening that goes with the main mode's growth, which φ lacks: on the
    /// cantilever's NNM2 at 10 thicknesses every φ guess fails and the tangent's lands. But where
    /// the step that entered the tongue started inside its neck the tangent already points up the
    /// tongue (clamped-clamped NNM1, 7:1 at 117 Hz), and φ is what lands.
    fn jump_predictors(&self, cp: &Checkpoint, growth: f64) -> Vec<(JumpPredictor, Vec<f64>)> {
        let n = self.model.ndof();
        let mut predictors = vec![(JumpPredictor::ModeShape, self.modes[self.problem.mode - 1].shape.clone())];
        if growth.abs() > 1e-12 {
            predictors.push((JumpPredictor::Tangent, cp.tangent[..n].iter().map(|u| u / growth).collect()));
        }
        predictors
    }

    /// `M φ` of linear mode `mode` (1-based; the modes must be loaded).
    fn mass_times_mode(&self, mode: usize) -> Vec<f64> {
        let mut mphi = vec![0.0; self.model.ndof()];
        self.model.mass().mul_t_vec_add(1.0, &self.modes[mode - 1].shape, &mut mphi);
        mphi
    }

    /// Branch switching onto another mode's tongue at `cp` (docs/tongues.md): the corrector
    /// fixes linear mode `mode`'s modal coordinate `φᵀ M q̄` at `amplitude_m` above `cp`'s
    /// orbit, from the predictor `amplitude_m φ`, with the period free. Near a K:1 crossing
    /// ([`crate::floquet::mode_multiplier`]) the orbits with that coordinate are on the tongue
    /// that branches there, however narrow its neck. The point is numbered `seq` (the first of a
    /// new branch) and marked [`SpecialKind::BranchSwitch`]; `Ok(None)` when the corrector fails
    /// or is cancelled.
    pub fn switch_branch(&mut self, cp: &Checkpoint, mode: usize, amplitude_m: f64, seq: u64, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let adopted = cp.adopted(self.model);
        let cp = adopted.as_ref();
        let n = self.model.ndof();
        let k = self.shooter.unknowns();
        let count = self.modes()?.len();
        if !(1..=count).contains(&mode) {
            return Err(EngineError::NoSuchMode(mode, count));
        }
        let shape = self.modes[mode - 1].shape.clone();
        let border = unit_border(&self.mass_times_mode(mode), k);
        let qbar: Vec<f64> = self.padded(&shape.iter().map(|p| amplitude_m * p).collect::<Vec<f64>>());
        let z = self.shooter.length_norm(&qbar) / self.problem.length_scale_m;
        match self.attempt(cp, qbar, cp.period_s, &border, z, sink)? {
            Attempt::Point(mut p) => {
                // the first point of a new branch: no fold of its own; the branch goes on up
                // the tongue, where the switched mode's coordinate grows
                (p.seq, p.checkpoint.seq, p.checkpoint.step, p.checkpoint.period_trend) = (seq, seq, cp.step, 0.0);
                p.special = vec![SpecialPoint { kind: SpecialKind::BranchSwitch, interaction: None, unresolved_above: None }];
                let growth: f64 = border[..n].iter().zip(&p.checkpoint.tangent[..n]).map(|(a, b)| a * b).sum();
                if growth < 0.0 {
                    p.checkpoint.tangent.iter_mut().for_each(|v| *v = -*v);
                }
                Ok(Some(*p))
            }
            Attempt::Failed | Attempt::Cancelled => Ok(None),
        }
    }
}

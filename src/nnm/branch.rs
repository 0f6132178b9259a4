//! What a continuation produces: converged points with their special points as data, the
//! checkpoint each carries (everything the next step needs), and why a branch stopped.
//! Labels such as "5:1 with NNM3" are rendered from these values at the edges (store, CLI,
//! API, plots), never parsed back.

use super::harmonics::Interaction;
use serde::{Deserialize, Serialize};

/// All the continuation needs to take its next step.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// seq of the point this checkpoint belongs to
    pub seq: u64,
    /// converged `q_j(0)`: the base of the next chart
    pub q_base: Vec<f64>,
    /// converged `v_j(0)` of a moving start ([`super::PhaseCondition::Poincare`]); empty for
    /// orbits shot from rest
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub v_base: Vec<f64>,
    pub period_s: f64,
    /// unit branch tangent `[u_x; λ]` in scaled unknowns (unknowns + 1: `u_x` is `u_q`, or
    /// `[u_q; u_v]` for a moving start): the predictor's direction
    pub tangent: Vec<f64>,
    /// step size for the next step (scaled units)
    pub step: f64,
    /// T of the linear mode (scale of the period unknown)
    pub period_scale_s: f64,
    /// energy share of what the point holds of the tongues the run skips
    /// ([`super::tongues::Tongues::skippable`]), 0 when under the policy's threshold or when the
    /// run skips none: a jump is tried when a step crosses from 0 to above, or from one skipped
    /// tongue into another ([`Checkpoint::skipped`])
    pub tongue_share: f64,
    /// which way the period moves along the branch here: the scaled secant `ΔT / (T_ref Δs)`
    /// of the last step that changed it, 0 when no step has yet (a branch's first point, and
    /// checkpoints written before it was recorded). A step that moves the period the other way
    /// is a fold ([`super::tongues`]).
    #[serde(default)]
    pub period_trend: f64,
    /// which skipped tongue that share belongs to; `None` with a share of 0, and in checkpoints
    /// written before it was recorded
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub skipped: Option<SkippedTongue>,
    /// how `q_base` holds translations: what this build writes, or the absolute ones of a
    /// checkpoint written before ([`Checkpoint::adopted`])
    #[serde(default, skip_serializing_if = "Translations::is_current")]
    pub translations: Translations,
    /// the orbit whose full Jacobian preconditions the matrix-free solver's steps from here
    /// ([`super::LinearSolver::Krylov`]), when it is not this checkpoint's own orbit; `None`
    /// for this one, and always for the direct solver
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub preconditioner: Option<PreconditionerBase>,
}

/// Where a matrix-free preconditioner's Jacobian is evaluated: an earlier point's converged
/// orbit, from rest ([`Checkpoint::preconditioner`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreconditionerBase {
    pub q_base: Vec<f64>,
    pub period_s: f64,
}

/// The skipped tongue an orbit holds ([`Checkpoint::tongue_share`]): an interaction at a
/// harmonic from `skip_from_harmonic` on, or content at harmonics the time step does not
/// resolve (whose strongest interaction is not part of its identity: there it wanders from
/// orbit to orbit).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SkippedTongue {
    Interaction { mode: u32, harmonic: u32 },
    Unresolved,
}

/// How a checkpoint's configuration holds the nodes' translations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Translations {
    /// as the model holds them ([`crate::model::Model::reference`]: the SE(2) beam's
    /// translations from each node's reference position, the SE(3) beam's motions from each
    /// node's reference frame; store encodings `LNC6` to `LNC9`)
    #[default]
    AsModel,
    /// absolute: checkpoints written before the SE(2) beam held translations from the
    /// reference (store encodings `LNC1` to `LNC3`)
    Absolute,
    /// SE(2) translations from the reference, SE(3) frames absolute: checkpoints written
    /// before the SE(3) beam held motions from the reference (`LNC4`, `LNC5`)
    PlanarFromReference,
}

impl Translations {
    fn is_current(&self) -> bool {
        *self == Translations::AsModel
    }
}

impl Checkpoint {
    /// This checkpoint with its configuration in the layout `model` holds today
    /// ([`crate::model::Model::absolute_to_model`]); borrowed when it already is. A branch
    /// resumed from an older checkpoint goes on from the same orbit, not the same bits.
    pub fn adopted(&self, model: &dyn crate::model::Model) -> std::borrow::Cow<'_, Checkpoint> {
        match self.translations {
            Translations::AsModel => std::borrow::Cow::Borrowed(self),
            layout => {
                let mut cp = self.clone();
                if cp.q_base.len() == model.config_len() && model.absolute_in(layout) {
                    model.absolute_to_model(&mut cp.q_base);
                }
                cp.translations = Translations::AsModel;
                std::borrow::Cow::Owned(cp)
            }
        }
    }
}

/// What makes a point special.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpecialKind {
    /// the branch turned back in frequency between the previous point and this one
    Fold,
    /// the point was reached by jumping over a tongue the run skips
    TongueJump,
    /// the first point of a branch switched onto another mode's tongue
    BranchSwitch,
}

/// A special point of a branch, with the internal resonance it concerns.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpecialPoint {
    pub kind: SpecialKind,
    /// the interaction: the orbit's strongest at a fold (when it holds at least the tongue
    /// share; a fold without one is a turning point of the backbone itself), the skipped
    /// tongue's at a jump
    pub interaction: Option<Interaction>,
    /// `Some(r)`: the skipped content lies above harmonic `r`, which the time step does not
    /// resolve (the interaction, if any, is the strongest one there)
    pub unresolved_above: Option<usize>,
}

impl SpecialPoint {
    pub fn fold(interaction: Option<Interaction>) -> Self {
        SpecialPoint { kind: SpecialKind::Fold, interaction, unresolved_above: None }
    }

    /// The label of its interaction: "5:1 with NNM3", "35:1 with NNM10 (unresolved)",
    /// "harmonics above 16 (unresolved)"; `None` for a fold of the backbone itself.
    pub fn label(&self) -> Option<String> {
        match (&self.interaction, self.unresolved_above) {
            (Some(i), None) => Some(i.label()),
            (Some(i), Some(_)) => Some(format!("{} (unresolved)", i.label())),
            (None, Some(r)) => Some(format!("harmonics above {r} (unresolved)")),
            (None, None) => None,
        }
    }
}

/// One converged orbit of the branch.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BranchPoint {
    pub seq: u64,
    pub period_s: f64,
    pub frequency_hz: f64,
    /// total energy: strain and kinetic energy at t = 0 (only strain from rest)
    pub energy_j: f64,
    /// per probe: max over the orbit of |transverse|, |axial| displacement / length scale
    pub probes: Vec<[f64; 2]>,
    /// Floquet multipliers (re, im)
    pub multipliers: Vec<[f64; 2]>,
    pub stable: bool,
    /// corrector iterations of this point
    pub iterations: usize,
    /// relative shooting residual at convergence
    pub residual: f64,
    /// step that produced the point (0 for the first)
    pub step: f64,
    /// folds, tongue jumps, branch switches (at most one of each kind)
    pub special: Vec<SpecialPoint>,
    pub checkpoint: Checkpoint,
}

impl BranchPoint {
    /// The special point of this kind, if the point is one.
    pub fn special(&self, kind: SpecialKind) -> Option<&SpecialPoint> {
        self.special.iter().find(|s| s.kind == kind)
    }

    /// The branch turned back in frequency at this point.
    pub fn is_fold(&self) -> bool {
        self.special(SpecialKind::Fold).is_some()
    }

    /// The label of the interaction at a fold ("5:1 with NNM3"), as stored and plotted.
    pub fn fold_label(&self) -> Option<String> {
        self.special(SpecialKind::Fold).and_then(SpecialPoint::label)
    }

    /// The label of the tongue jumped over to reach this point, as stored and plotted.
    pub fn jump_label(&self) -> Option<String> {
        self.special(SpecialKind::TongueJump).map(|s| s.label().unwrap_or_default())
    }
}

/// Why a branch stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    MaxPoints,
    MaxEnergy,
    MinFrequency,
    MaxFrequency,
    MaxProbeAmplitude,
    /// the corrector failed down to the minimum step
    MinStep,
    /// the corrector failed down to the minimum step, but came within a factor of the
    /// tolerance: the residual's round-off floor (deep in a tongue, or back at rest) lies at
    /// the tolerance, which a looser `tolerance` would pass
    ResidualFloor,
    /// the branch came back to rest: a step passed within a tenth of the start orbit's
    /// distance from the reference ([`super::Continuation::rest_radius`])
    BackToRest,
    Cancelled,
}

impl StopReason {
    pub fn as_str(&self) -> &'static str {
        match self {
            StopReason::MaxPoints => "max_points",
            StopReason::MaxEnergy => "max_energy",
            StopReason::MinFrequency => "min_frequency",
            StopReason::MaxFrequency => "max_frequency",
            StopReason::MaxProbeAmplitude => "max_probe_amplitude",
            StopReason::MinStep => "min_step",
            StopReason::ResidualFloor => "residual_floor",
            StopReason::BackToRest => "back_to_rest",
            StopReason::Cancelled => "cancelled",
        }
    }
}

/// The outcome of one continuation step: a new point, or the reason the branch ends there.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    Point(Box<BranchPoint>),
    Stop(StopReason),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_render_the_stored_strings() {
        let i = Interaction { mode: 3, harmonic: 5, share: 0.2 };
        assert_eq!(SpecialPoint::fold(Some(i.clone())).label().as_deref(), Some("5:1 with NNM3"));
        assert_eq!(SpecialPoint::fold(None).label(), None);
        let jump = |interaction, unresolved_above| SpecialPoint { kind: SpecialKind::TongueJump, interaction, unresolved_above };
        assert_eq!(jump(Some(i), Some(16)).label().as_deref(), Some("5:1 with NNM3 (unresolved)"));
        assert_eq!(jump(None, Some(16)).label().as_deref(), Some("harmonics above 16 (unresolved)"));
    }
}

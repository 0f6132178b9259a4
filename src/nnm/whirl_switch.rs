//! Branch switching from a planar NNM onto the whirling family of a beam symmetric about its
//! axis (docs/method.md, "Switching onto the whirl").
//!
//! The planar NNM of a square section crosses no Floquet boundary towards the whirl: its
//! out-of-plane copy keeps a double multiplier at +1 at every amplitude (a Jordan block: the
//! planar orbit turned about the axis is periodic, and the angular momentum its neighbours
//! carry makes them precess). The two families meet along the precessing ellipses between
//! them, so the switch starts from the planar orbit with the out-of-plane motion added a quarter
//! period out of phase: its extreme configuration `q(0)` with, as start velocity, its own
//! velocity at `T/4` turned a quarter turn about the axis. In the linear limit that is the
//! circular whirl exactly (`a φ cos ωt + a φ' sin ωt`); the whirl's quarter-period shooting
//! ([`super::Shooter`]) then corrects it onto the circle.

use super::branch::{BranchPoint, Checkpoint, SpecialKind, SpecialPoint};
use super::continuation::{Attempt, Continuation, EngineError, Sink, SinkCancel};
use crate::integrate::{self, IntegrateError};

/// Two linear frequencies count as a degenerate pair within this relative difference (a
/// square section's pair agrees to round-off: 1e-12 on the 16-element cantilever).
const DEGENERATE: f64 = 1e-6;

impl Continuation<'_> {
    /// The first whirl from point `cp` of a planar branch traced from rest (module doc):
    /// `q(0)` is `cp`'s start, `v(0)` the planar orbit's velocity a quarter of `cp`'s period on,
    /// turned a quarter turn about the axis in the sense that gives it a positive component
    /// along linear mode `partner` (the planar mode's degenerate twin in the other plane), and
    /// the period `cp`'s. The shooter must shoot whirls; the point is numbered `seq` and marked
    /// [`SpecialKind::BranchSwitch`]; `Ok(None)` when the corrector fails or is cancelled.
    pub fn switch_to_whirl(&mut self, cp: &Checkpoint, partner: usize, seq: u64, sink: &mut dyn Sink) -> Result<Option<BranchPoint>, EngineError> {
        let adopted = cp.adopted(self.model);
        let cp = adopted.as_ref();
        let model = self.model;
        let n = model.ndof();
        if !self.shooter.options.whirl {
            return Err(EngineError::Start("switching onto a whirl needs the whirl's shooting (integration.whirl)".into()));
        }
        if cp.q_base.len() != model.config_len() {
            return Err(EngineError::BadCheckpoint(format!("{} coordinates for a model of {}", cp.q_base.len(), model.config_len())));
        }
        if cp.v_base.iter().any(|v| *v != 0.0) {
            return Err(EngineError::Start(format!("point {} is not an orbit from rest: a whirl is switched onto from a planar NNM", cp.seq)));
        }
        self.require_axial_symmetry()?;
        let count = self.modes()?.len();
        if !(1..=count).contains(&partner) {
            return Err(EngineError::NoSuchMode(partner, count));
        }
        let (f_main, f_partner) = (self.modes[self.problem.mode - 1].frequency_hz, self.modes[partner - 1].frequency_hz);
        if partner == self.problem.mode || (f_partner / f_main - 1.0).abs() > DEGENERATE {
            return Err(EngineError::Start(format!("mode {partner} ({f_partner} Hz) is not the degenerate twin of mode {} ({f_main} Hz)", self.problem.mode)));
        }
        let quarter = self.shooter.options.steps_per_period / 4;
        let rest = vec![0.0; n];
        let orbit = match integrate::integrate(&mut self.shooter.stepper, &cp.q_base, &rest, 0.25 * cp.period_s, quarter, None, &mut SinkCancel(&*sink)) {
            Ok(o) => o,
            Err(IntegrateError::Cancelled) => return Ok(None),
            Err(e) => return Err(EngineError::Start(format!("the planar orbit of point {} over a quarter period: {e}", cp.seq))),
        };
        let mut v_start = vec![0.0; n];
        model.turn_tangent(std::f64::consts::FRAC_PI_2, &orbit.end.v, &mut v_start);
        let mut mphi = vec![0.0; n];
        model.mass().mul_t_vec_add(1.0, &self.modes[partner - 1].shape, &mut mphi);
        if mphi.iter().zip(&v_start).map(|(a, b)| a * b).sum::<f64>() < 0.0 {
            model.turn_tangent(-std::f64::consts::FRAC_PI_2, &orbit.end.v, &mut v_start);
        }
        match self.first_moving_orbit(&cp.q_base, &v_start, cp.period_s, cp.period_scale_s, sink)? {
            Attempt::Point(mut p) => {
                (p.seq, p.checkpoint.seq) = (seq, seq);
                p.special = vec![SpecialPoint { kind: SpecialKind::BranchSwitch, interaction: None, unresolved_above: None }];
                Ok(Some(*p))
            }
            Attempt::Failed | Attempt::Cancelled => Ok(None),
        }
    }
}

//! The time history of a stored orbit, recomputed on request from its checkpoint (the store
//! keeps the initial state, not every time step).

use super::{JobSpec, build};
use crate::integrate::{self, Observer, State, Stepper};
use crate::nnm::Checkpoint;
use serde::Serialize;

#[derive(Clone, Debug, Serialize)]
pub struct ProbeHistory {
    pub x_over_length: f64,
    /// transverse (global y) displacement / thickness at each time
    pub transverse: Vec<f64>,
    /// axial (global x) displacement / thickness at each time
    pub axial: Vec<f64>,
}

#[derive(Clone, Debug, Serialize)]
pub struct History {
    pub period_s: f64,
    pub t_s: Vec<f64>,
    pub probes: Vec<ProbeHistory>,
    /// node positions (x, y) in m at each time
    #[serde(skip)]
    pub shapes: Vec<Vec<[f64; 2]>>,
}

struct Recorder<'a> {
    model: &'a dyn crate::model::Model,
    h: f64,
    out: History,
}

impl Observer for Recorder<'_> {
    fn observe(&mut self, _: usize, t: f64, s: &State) {
        self.out.t_s.push(t);
        for p in &mut self.out.probes {
            let d = self.model.displacement_at(&s.q, p.x_over_length);
            p.transverse.push(d[1] / self.h);
            p.axial.push(d[0] / self.h);
        }
        self.out.shapes.push(self.model.node_positions(&s.q));
    }
}

/// Integrates one period from the checkpoint's `q(0)` at rest.
pub fn orbit_history(spec: &JobSpec, cp: &Checkpoint) -> Result<History, String> {
    let model = build::model(spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let problem = build::params(spec, 1).problem;
    let h = problem.length_scale_m;
    let probes = problem.probes.iter().map(|&x| ProbeHistory { x_over_length: x, transverse: vec![], axial: vec![] }).collect();
    let mut rec = Recorder { model: m, h, out: History { period_s: cp.period_s, t_s: vec![], probes, shapes: vec![] } };
    replay(m, spec, cp, &mut rec)?;
    Ok(rec.out)
}

/// Integrates the checkpoint's orbit (one period from its `q(0)`, at rest or with its stored
/// start velocity, the spec's steps and ρ∞) on `m`, showing every state to `observer`.
pub fn replay(m: &dyn crate::model::Model, spec: &JobSpec, cp: &Checkpoint, observer: &mut dyn Observer) -> Result<(), String> {
    let adopted = cp.adopted(m);
    let cp = adopted.as_ref();
    if cp.q_base.len() != m.config_len() || !(cp.v_base.is_empty() || cp.v_base.len() == m.ndof()) {
        return Err("checkpoint does not fit the spec's model".into());
    }
    let options = build::params(spec, 1).integrator;
    let mut st = Stepper::new(m, options.rho_inf);
    let v0 = if cp.v_base.is_empty() { vec![0.0; m.ndof()] } else { cp.v_base.clone() };
    integrate::integrate(&mut st, &cp.q_base, &v0, cp.period_s, options.steps_per_period, None, observer).map_err(|e| e.to_string())?;
    Ok(())
}

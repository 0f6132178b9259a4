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
    /// SE(3): the displacement normal to the beam in the station's reference frame, along the
    /// section's axes 2 (in the plane) and 3 (out of it), / thickness: the probe's path in the
    /// cross-section plane (y-z for a beam along x); empty for the planar models
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub section: Vec<[f64; 2]>,
}

#[derive(Clone, Debug, Serialize)]
pub struct History {
    pub period_s: f64,
    pub t_s: Vec<f64>,
    pub probes: Vec<ProbeHistory>,
    /// node positions (x, y, z) in m at each time (z = 0 for the planar models)
    #[serde(skip)]
    pub shapes: Vec<Vec<[f64; 3]>>,
    /// the model moves in 3D (SE(3)): shapes in two projections, probes in the section plane
    #[serde(skip)]
    pub spatial: bool,
    /// arc length of each node along the reference line, m
    #[serde(skip)]
    pub arc_m: Vec<f64>,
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
            if self.out.spatial {
                let l = self.model.displacement_local_at(&s.q, p.x_over_length);
                p.section.push([l[1] / self.h, l[2] / self.h]);
            }
        }
        self.out.shapes.push(self.model.node_positions3(&s.q));
    }
}

/// Integrates one period from the checkpoint's `q(0)` at rest.
pub fn orbit_history(spec: &JobSpec, cp: &Checkpoint) -> Result<History, String> {
    let (spec, _) = build::resolve(spec, build::Purpose::Orbit).map_err(|e| e.to_string())?;
    let spec = &spec;
    let model = build::model(spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let problem = build::params(spec, 1).problem;
    let h = problem.length_scale_m;
    let probes = problem.probes.iter().map(|&x| ProbeHistory { x_over_length: x, transverse: vec![], axial: vec![], section: vec![] }).collect();
    let reference = m.node_positions3(m.reference());
    let mut arc_m = vec![0.0];
    for w in reference.windows(2) {
        let d = (0..3).map(|c| (w[1][c] - w[0][c]).powi(2)).sum::<f64>().sqrt();
        arc_m.push(arc_m.last().copied().unwrap_or(0.0) + d);
    }
    let out = History { period_s: cp.period_s, t_s: vec![], probes, shapes: vec![], spatial: m.is_spatial(), arc_m };
    let mut rec = Recorder { model: m, h, out };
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

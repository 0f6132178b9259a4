//! Acceptance tests of shooting and continuation (issue 4).

use super::*;
use crate::job::{JobSpec, build};
use crate::model::Model;

struct Collect {
    points: Vec<BranchPoint>,
}

impl Sink for Collect {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.points.push(p.clone());
        Ok(())
    }
}

fn cc_model(ne: usize, mass: &str) -> Box<dyn Model> {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = ne;
    spec.model.mass = serde_json::from_str(&format!("\"{mass}\"")).unwrap();
    build::model(&spec).unwrap()
}

/// Independent reference: `check_formulation.py` §7 (numpy) shoots the 6-element
/// clamped-clamped beam (consistent linear mass, 80 steps) from mode 1 scaled to a largest
/// component of 4 mm and converges to f = 58.294 Hz (linear 58.096 Hz) in 3 iterations.
#[test]
fn first_orbit_matches_the_python_reference() {
    let m = cc_model(6, "consistent_linear");
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let phi = &modes[0].shape;
    let pmax = phi.iter().fold(0.0f64, |a, v| a.max(v.abs()));
    // the reference scales φ so that its largest component (any dof) is 4 mm
    let transverse_max = phi.iter().zip(m.dof_roles()).filter(|(_, r)| *r == crate::model::DofRole::Transverse).fold(0.0f64, |a, (v, _)| a.max(v.abs()));
    let settings = Settings { start_amplitude_m: 0.004 * transverse_max / pmax, steps_per_period: 80, ..Settings::default() };
    let mut c = Continuation::new(m.as_ref(), settings);
    let mut sink = Collect { points: vec![] };
    let p = c.start(&mut sink).unwrap().unwrap();
    assert!((modes[0].frequency_hz - 58.096).abs() < 5e-4, "linear {}", modes[0].frequency_hz);
    assert!((p.frequency_hz - 58.294).abs() < 5e-4, "f = {} Hz", p.frequency_hz);
    assert!(p.iterations <= 4, "{} iterations", p.iterations);
    assert!(p.residual < 1e-8);
}

/// The clamped-clamped NNM1 branch hardens from the linear frequency; converged orbits have a
/// small residual; at low energy all multipliers are on the unit circle, two at +1.
#[test]
fn clamped_clamped_nnm1_hardens_from_the_linear_mode() {
    let m = cc_model(10, "lumped");
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let settings = Settings { steps_per_period: 128, max_points: 12, initial_step: 0.1, max_step: 0.4, ..Settings::default() };
    let mut c = Continuation::new(m.as_ref(), settings);
    let mut sink = Collect { points: vec![] };
    let stop = c.run(None, 0, &mut sink).unwrap();
    assert_eq!(stop, StopReason::MaxPoints);
    let pts = &sink.points;
    assert_eq!(pts.len(), 12);
    let f0 = modes[0].frequency_hz;
    assert!(((pts[0].frequency_hz - f0) / f0).abs() < 3e-3, "start {} vs linear {f0}", pts[0].frequency_hz);
    for w in pts.windows(2) {
        assert!(w[1].energy_j > w[0].energy_j, "energy must grow");
        assert!(w[1].frequency_hz > w[0].frequency_hz, "NNM1 hardens");
    }
    for p in pts {
        assert!(p.residual <= 1e-8);
        eprintln!("seq {} f {:.4} E {:.4e} amp {:.4} it {} z {:.3} stable {}", p.seq, p.frequency_hz, p.energy_j, p.probes[0][0], p.iterations, p.step, p.stable);
    }
    let mu = &pts[0].multipliers;
    let dev = mu.iter().map(|z| (z[0].hypot(z[1]) - 1.0).abs()).fold(0.0, f64::max);
    assert!(dev < 1e-6, "low-energy multipliers off the unit circle by {dev:e}");
    let mut near_one: Vec<f64> = mu.iter().map(|z| (z[0] - 1.0).hypot(z[1])).collect();
    near_one.sort_by(f64::total_cmp);
    assert!(near_one[1] < 1e-3, "two multipliers at +1: {:?}", &near_one[..3]);
}

//! Tests of shooting from a moving start ([`PhaseCondition::Poincare`]): its Jacobian against
//! finite differences, the rest backbone found again without assuming rest, and the whirling
//! NNM of a square cantilever, an orbit never at rest.

use super::tests::Collect;
use super::*;
use crate::integrate::{Columns, Silent};
use crate::job::{JobSpec, build};
use crate::model::Model;

/// The paper's cantilever (1 m, 10 mm steel) with a square 10 mm x 10 mm section on SE(3).
fn square_cantilever(elements: usize) -> Box<dyn Model> {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cantilever-nnm1-se2.json")).unwrap();
    spec.beam.elements = elements;
    spec.model.kind = crate::job::spec::ModelKind::Se3;
    (spec.beam.section.width_m, spec.beam.section.height_m) = (Some(0.01), Some(0.01));
    spec.validate().unwrap();
    build::model(&spec).unwrap()
}

fn clamped_clamped(elements: usize) -> Box<dyn Model> {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = elements;
    spec.model.mass = crate::beam::MassKind::Lumped;
    build::model(&spec).unwrap()
}

fn moving(steps: usize) -> IntegratorOptions {
    IntegratorOptions { steps_per_period: steps, phase: PhaseCondition::Poincare, ..IntegratorOptions::default() }
}

fn whirling(steps: usize) -> IntegratorOptions {
    IntegratorOptions { whirl: true, ..moving(steps) }
}

/// `∂ψ/∂(q̄, v̄, T)` of a moving start against fourth-order central differences of ψ, on the
/// square cantilever (6 elements, 36 dofs) from a state with both bending planes and torsion
/// displaced and moving, over a quarter of the linear period; and a whirl's (to the turned
/// start, over a quarter of that). Measured 3.9e-8 and 4.4e-8. The velocity columns take a
/// step of 1e-3 m/s (rad/s): ψ moves little per unit of start velocity, and smaller steps are
/// round-off bound (1e-5 gives 4e-6).
#[test]
fn the_moving_start_jacobian_matches_central_differences() {
    for options in [moving(40), whirling(40)] {
        let worst = moving_start_jacobian_error(options.clone());
        eprintln!("whirl {}: worst relative Jacobian error {worst:e}", options.whirl);
        assert!(worst < 1e-7, "whirl {}: worst relative error {worst:e}", options.whirl);
    }
}

fn moving_start_jacobian_error(options: IntegratorOptions) -> f64 {
    let m = square_cantilever(6);
    let n = m.ndof();
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let mut x = vec![0.0; 2 * n];
    for (k, a, b) in [(0, 0.01, 0.3), (1, 0.004, -0.5), (2, 0.002, 0.2)] {
        let s = crate::simulate::transverse_scale(m.as_ref(), &modes[k].shape, a);
        for i in 0..n {
            x[i] += s * modes[k].shape[i];
            x[n + i] += b * modes[k].omega * s * modes[k].shape[i];
        }
    }
    let period = 0.25 * 2.0 * std::f64::consts::PI / modes[0].omega;
    let mut shooter = Shooter::new(m.as_ref(), &options);
    shooter.stepper.control.rel_tol = 5e-14;
    let v_base = vec![0.0; n];
    let ev = shooter.evaluate(m.reference(), &v_base, &x, period, Some(Columns::CORRECTOR), &mut Silent).unwrap();
    let jac = ev.jacobian.unwrap();
    let rows = 2 * n;
    assert_eq!(jac.len(), rows * (2 * n + 1));
    let mut worst = 0.0f64;
    for j in 0..=2 * n {
        let eps = if j == 2 * n {
            1e-7
        } else if j < n {
            1e-6
        } else {
            1e-3
        };
        let mut psi = |k: f64| {
            let (mut xb, mut t) = (x.clone(), period);
            if j < 2 * n {
                xb[j] += k * eps
            } else {
                t += k * eps
            }
            shooter.evaluate(m.reference(), &v_base, &xb, t, None, &mut Silent).unwrap().psi
        };
        let p: Vec<Vec<f64>> = [1.0, -1.0, 2.0, -2.0].iter().map(|&k| psi(k)).collect();
        let col = &jac[j * rows..(j + 1) * rows];
        let w = |i: usize| if i < n { 1.0 } else { period };
        let fd = |i: usize| (8.0 * (p[0][i] - p[1][i]) - (p[2][i] - p[3][i])) / (12.0 * eps);
        let err = (0..rows).map(|i| (fd(i) - col[i]).abs() * w(i)).fold(0.0, f64::max);
        let scale = (0..rows).map(|i| col[i].abs() * w(i)).fold(0.0, f64::max);
        let r = err / scale;
        if r > 1e-7 {
            eprintln!("column {j} of {}: relative error {r:e}", 2 * n);
        }
        worst = worst.max(r);
    }
    worst
}

fn branch(m: &dyn Model, integrator: IntegratorOptions, partner: Option<usize>, amplitude: f64, max_points: usize, max_step: f64) -> Vec<BranchPoint> {
    let mut p = Params { integrator, ..Params::default() };
    p.problem.partner_mode = partner;
    p.problem.probes = vec![1.0];
    p.continuation.stops.max_points = max_points;
    p.continuation.stops.max_probe_amplitude = Some(amplitude);
    p.continuation.max_step = max_step;
    p.validate().unwrap();
    let mut sink = Collect { points: vec![] };
    Continuation::with_params(m, p).run(None, 0, &mut sink).unwrap();
    sink.points
}

/// Frequency of `points` at probe amplitude `amp`, by the quadratic through the three points
/// nearest it.
fn frequency_at(points: &[BranchPoint], amp: f64) -> f64 {
    let k = (1..points.len() - 1).min_by(|a, b| (points[*a].probes[0][0] - amp).abs().total_cmp(&(points[*b].probes[0][0] - amp).abs())).unwrap();
    super::tests::quadratic_frequency_at(points, k, amp)
}

/// Without assuming rest, shooting finds the same NNM: the clamped-clamped NNM1 backbone (10
/// elements, 64 steps, to 0.7 thickness at mid-span, below its first tongue) traced with the
/// Poincaré condition is made of rest orbits: each orbit's start velocity is small next to its
/// motion (measured at most 3.5e-6 of ω |q̄|, 1e-8 above 0.05 thickness: the section through
/// the previous start holds the start near rest), and its frequency is the rest backbone's at
/// its amplitude (by the quadratic through the nearest rest points, whose own error at this
/// spacing is about 1e-6: measured 2.2e-6).
#[test]
fn the_poincare_condition_finds_the_rest_backbone() {
    let m = clamped_clamped(10);
    let mut rest = Params { integrator: IntegratorOptions { steps_per_period: 64, ..IntegratorOptions::default() }, ..Params::default() };
    rest.continuation.stops.max_probe_amplitude = Some(0.75);
    rest.continuation.max_step = 0.3;
    let mut moving_params = rest.clone();
    moving_params.integrator = moving(64);
    moving_params.continuation.stops.max_probe_amplitude = Some(0.7);
    let run = |p: Params| {
        let mut sink = Collect { points: vec![] };
        Continuation::with_params(m.as_ref(), p).run(None, 0, &mut sink).unwrap();
        sink.points
    };
    let (a, b) = (run(rest), run(moving_params));
    assert!(b.last().unwrap().probes[0][0] > 0.7, "{} points to {}", b.len(), b.last().unwrap().probes[0][0]);
    let n = m.ndof();
    let (mut worst_f, mut worst_v) = (0.0f64, 0.0f64);
    for p in &b {
        worst_f = worst_f.max((p.frequency_hz / frequency_at(&a, p.probes[0][0]) - 1.0).abs());
        let mut d = vec![0.0; n];
        m.difference(m.reference(), &p.checkpoint.q_base, &mut d);
        let omega = 2.0 * std::f64::consts::PI * p.frequency_hz;
        worst_v = worst_v.max(shooting::norm(&p.checkpoint.v_base) / (omega * shooting::norm(&d)));
    }
    eprintln!("{} rest and {} Poincaré points: frequency {worst_f:e} off, start velocity {worst_v:e} of the motion's", a.len(), b.len());
    assert!(worst_v < 1e-5, "start velocity ratio {worst_v:e}");
    assert!(worst_f < 5e-6, "worst relative frequency difference {worst_f:e}");
}

/// The whirling NNM of a square cantilever (8 elements, 64 steps): started from its two
/// degenerate first bending modes a quarter period apart, the tip goes round a circle (radius
/// constant along the orbit), the energy of a small whirl is twice that of the planar orbit of
/// the same amplitude (kinetic and strain energy each that of a planar orbit at its extreme),
/// and the branch is traced to a tip radius of 2 thicknesses, the orbit staying circular
/// (measured: 13 points to 2.17 thicknesses, the radius constant to 8e-11) and stable.
#[test]
fn a_square_cantilever_whirls() {
    let m = square_cantilever(8);
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let f0 = modes[0].frequency_hz;
    assert!((modes[1].frequency_hz / f0 - 1.0).abs() < 1e-9, "a square section has a degenerate pair: {} {}", f0, modes[1].frequency_hz);
    let whirl = branch(m.as_ref(), whirling(64), Some(2), 2.0, 60, 2.0);
    let planar = branch(m.as_ref(), IntegratorOptions { steps_per_period: 64, ..IntegratorOptions::default() }, None, 0.05, 3, 0.3);
    let (w0, p0) = (&whirl[0], &planar[0]);
    let amp = |p: &BranchPoint| p.probes[0][0];
    let energy_ratio = (w0.energy_j / amp(w0).powi(2)) / (p0.energy_j / amp(p0).powi(2));
    eprintln!("first whirl: {:.6} Hz (linear {f0:.6}), energy ratio to planar {energy_ratio:.6}", w0.frequency_hz);
    assert!((energy_ratio - 2.0).abs() < 2e-3, "energy ratio {energy_ratio}");
    let top = whirl.last().unwrap();
    eprintln!("{} whirl points to {:.3} thicknesses: {:.5} Hz", whirl.len(), amp(top), top.frequency_hz);
    assert!(amp(top) > 2.0, "the whirl branch stopped at {}", amp(top));
    // the tip's distance from the axis along the last orbit
    let spec_steps = 64;
    let mut st = crate::integrate::Stepper::new(m.as_ref(), 1.0);
    let mut radii = Radii { m: m.as_ref(), r: vec![], station: 1.0 };
    crate::integrate::integrate(&mut st, &top.checkpoint.q_base, &top.checkpoint.v_base, top.period_s, spec_steps, None, &mut radii).unwrap();
    eprintln!("multipliers at the top: {:?}", top.multipliers.iter().map(|m| m[0].hypot(m[1])).fold(0.0f64, f64::max));
    let (lo, hi) = radii.r.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), r| (lo.min(*r), hi.max(*r)));
    eprintln!("tip radius along the last orbit: {lo:.9e} to {hi:.9e} m ({:e} relative)", 1.0 - lo / hi);
    assert!(lo > (1.0 - 1e-6) * hi, "not circular: {lo} to {hi}");
    for p in &whirl {
        assert!(p.residual < 1e-8 && p.checkpoint.v_base.len() == m.ndof());
    }
    // stable once the trivial multipliers (time and turn, energy and momentum) are left out
    let unstable: Vec<u64> = whirl.iter().filter(|p| !p.stable).map(|p| p.seq).collect();
    assert!(unstable.is_empty(), "unstable whirls at {unstable:?}");
}

/// The distance from the axis of the reference-line point at `station` along an orbit.
struct Radii<'a> {
    m: &'a dyn Model,
    r: Vec<f64>,
    station: f64,
}

impl crate::integrate::Observer for Radii<'_> {
    fn observe(&mut self, _step: usize, _t: f64, s: &crate::integrate::State) {
        let [_, a, b] = self.m.displacement_local_at(&s.q, self.station);
        self.r.push(a.hypot(b));
    }
}

/// The clamped-clamped beam with a square 10 mm section on SE(3).
fn square_clamped_clamped(elements: usize) -> Box<dyn Model> {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = elements;
    spec.model.kind = crate::job::spec::ModelKind::Se3;
    (spec.beam.section.width_m, spec.beam.section.height_m) = (Some(0.01), Some(0.01));
    spec.validate().unwrap();
    build::model(&spec).unwrap()
}

/// Least-squares slope of `f/f₀ - 1` against `a²` over the points below `a_max`.
fn shift_slope(points: &[BranchPoint], a_max: f64) -> f64 {
    let f0 = points[0].frequency_hz;
    let (mut sxy, mut sxx) = (0.0, 0.0);
    for p in points.iter().filter(|p| p.probes[0][0] < a_max) {
        let x = p.probes[0][0].powi(2);
        sxy += x * (p.frequency_hz / f0 - 1.0);
        sxx += x * x;
    }
    sxy / sxx
}

/// A clamped-clamped beam whirls too, traced to 2 thicknesses at mid-span (10 elements, 64
/// steps), its mid-span on a circle. Its hardening comes from the stretching of the axis, an
/// energy `∝ (∫ v'² + w'²)²` that sees the two bending planes as one radius: a one-mode model
/// (a Duffing oscillator isotropic in the plane of the section) puts the first-order frequency
/// shift of the circular orbit at 1/2 κ r², against 3/8 κ A² for the planar orbit, a ratio of
/// 4/3 at equal amplitude. Measured on the shifts below 0.15 thickness: 1.3271 (43 points to
/// 2.01 thicknesses at 105.37 Hz, the radius constant along the orbit to 4e-10).
#[test]
fn a_clamped_clamped_whirl_hardens_four_thirds_as_fast_as_the_planar_nnm() {
    let m = square_clamped_clamped(10);
    let mut whirl_params = Params { integrator: whirling(64), ..Params::default() };
    whirl_params.problem.partner_mode = Some(2);
    whirl_params.continuation.stops.max_probe_amplitude = Some(2.0);
    whirl_params.continuation.max_step = 1.0;
    let mut planar_params = Params { integrator: IntegratorOptions { steps_per_period: 64, ..IntegratorOptions::default() }, ..Params::default() };
    planar_params.continuation.stops.max_probe_amplitude = Some(0.2);
    planar_params.continuation.max_step = 0.1;
    let run = |p: Params| {
        let mut sink = Collect { points: vec![] };
        Continuation::with_params(m.as_ref(), p).run(None, 0, &mut sink).unwrap();
        sink.points
    };
    let whirl = run(whirl_params);
    let planar = run(planar_params);
    let top = whirl.last().unwrap();
    assert!(top.probes[0][0] > 2.0, "the whirl stopped at {} thicknesses", top.probes[0][0]);
    let (sw, sp) = (shift_slope(&whirl, 0.15), shift_slope(&planar, 0.15));
    eprintln!(
        "{} whirl points to {:.3} thicknesses, {:.4} Hz; shift slopes whirl {sw:e}, planar {sp:e}, ratio {:.5}",
        whirl.len(),
        top.probes[0][0],
        top.frequency_hz,
        sw / sp
    );
    assert!((sw / sp - 4.0 / 3.0).abs() < 0.02, "ratio of the shifts {}", sw / sp);
    let mut st = crate::integrate::Stepper::new(m.as_ref(), 1.0);
    let mut radii = Radii { m: m.as_ref(), r: vec![], station: 0.5 };
    crate::integrate::integrate(&mut st, &top.checkpoint.q_base, &top.checkpoint.v_base, top.period_s, 64, None, &mut radii).unwrap();
    let (lo, hi) = radii.r.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), r| (lo.min(*r), hi.max(*r)));
    eprintln!("mid-span radius along the last orbit: {lo:.9e} to {hi:.9e} m ({:e} relative)", 1.0 - lo / hi);
    assert!(lo > (1.0 - 1e-6) * hi, "not circular: {lo} to {hi}");
}

/// The largest |y| and |z| of the tip (local axes) and the smallest and largest speed of the
/// tip along an orbit.
struct TipPath<'a> {
    m: &'a dyn Model,
    y: f64,
    z: f64,
    last: Option<[f64; 3]>,
    speeds: Vec<f64>,
    h: f64,
}

impl crate::integrate::Observer for TipPath<'_> {
    fn observe(&mut self, _step: usize, _t: f64, s: &crate::integrate::State) {
        let d = self.m.displacement_local_at(&s.q, 1.0);
        (self.y, self.z) = (self.y.max(d[1].abs()), self.z.max(d[2].abs()));
        if let Some(p) = self.last {
            self.speeds.push(((d[0] - p[0]).powi(2) + (d[1] - p[1]).powi(2) + (d[2] - p[2]).powi(2)).sqrt() / self.h);
        }
        self.last = Some(d);
    }
}

/// Branch switching from the square cantilever's planar NNM onto its whirl (8 elements, 64
/// steps). The planar branch (mode 2, in the x-y plane, from rest) to 5 thicknesses keeps the
/// out-of-plane copy's multiplier pair at +1: mode 1's Floquet ratio is 1 (a Jordan block, split
/// by round-off) and four multipliers lie near +1, so no crossing marks where the whirl
/// branches. From its last point, the planar extreme with its own quarter-period velocity
/// turned a quarter turn about the axis converges to a whirl: the tip's out-of-plane amplitude
/// equals its in-plane one, its speed is constant (never at rest), the orbit closes to the
/// tolerance, its frequency is that of the whirl traced from the linear pair at the same radius,
/// and the switched branch goes on, circular, to a larger radius.
#[test]
fn a_planar_square_cantilever_nnm_switches_onto_its_whirl() {
    let m = square_cantilever(8);
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    assert!(m.out_of_plane_share(&modes[1].shape).unwrap() < 1e-8, "mode 2 bends in the x-y plane");
    let mut rest = Params { integrator: IntegratorOptions { steps_per_period: 64, half_period: true, ..IntegratorOptions::default() }, ..Params::default() };
    rest.problem.mode = 2;
    rest.problem.probes = vec![1.0];
    rest.continuation.stops.max_probe_amplitude = Some(5.0);
    rest.continuation.max_step = 2.0;
    let mut sink = Collect { points: vec![] };
    let mut planar_run = Continuation::with_params(m.as_ref(), rest.clone());
    planar_run.run(None, 0, &mut sink).unwrap();
    let top = sink.points.last().unwrap().clone();
    let amp = |p: &BranchPoint| p.probes[0][0];
    assert!(amp(&top) > 5.0, "the planar branch stopped at {}", amp(&top));
    // the planar orbit's out-of-plane copy: mode 1's multiplier stays at +1
    let mut shooter = Shooter::new(m.as_ref(), &rest.integrator);
    let ev = shooter.evaluate(&top.checkpoint.q_base, &[], &vec![0.0; m.ndof()], top.period_s, Some(Columns::ALL), &mut Silent).unwrap();
    let phi = shooter.monodromy(&ev).unwrap();
    let mu = crate::floquet::multipliers(m.as_ref(), &phi).unwrap();
    let near_one = mu.iter().filter(|(re, im)| (re - 1.0).hypot(*im) < 1e-2).count();
    let oop = crate::floquet::mode_multiplier(&phi, &mu, &modes[0].shape, m.mass(), modes[0].omega, modes[0].frequency_hz / top.frequency_hz);
    eprintln!(
        "planar top: {} points, {:.3} thicknesses, {:.6} Hz; {near_one} multipliers within 1e-2 of +1; mode 1 ratio {:.3e} - 1, multiplier {:?}",
        sink.points.len(),
        amp(&top),
        top.frequency_hz,
        oop.ratio - 1.0,
        oop.multiplier
    );
    assert_eq!(near_one, 4, "time shift, energy, turn and momentum: {mu:?}");
    let split = mu.iter().map(|(re, im)| (re - 1.0).hypot(*im)).filter(|d| *d < 1e-2).fold(0.0f64, f64::max);
    let largest = mu.iter().map(|(re, im)| re.hypot(*im)).fold(0.0f64, f64::max);
    eprintln!("four multipliers within {split:.1e} of +1, largest |μ| {largest:.9}");
    let flagged: Vec<u64> = sink.points.iter().filter(|p| !p.stable).map(|p| p.seq).collect();
    assert!(flagged.is_empty(), "planar orbits judged unstable: {flagged:?}");
    assert!((oop.ratio - 1.0).abs() < 1e-2 && oop.distance() < 1e-2, "mode 1 on the planar orbit: {oop:?}");
    // the switch, and three steps of the whirl
    let mut p = Params { integrator: whirling(64), ..rest };
    p.continuation.stops.max_points = 4;
    p.continuation.stops.max_probe_amplitude = None;
    p.validate().unwrap();
    let mut c = Continuation::with_params(m.as_ref(), p.clone());
    let mut sink = Collect { points: vec![] };
    let w0 = c.switch_to_whirl(&top.checkpoint, 1, 0, &mut sink).unwrap().expect("the switch converges");
    sink.accept(&w0).unwrap();
    c.run(Some(w0.checkpoint.clone()), 1, &mut sink).unwrap();
    let whirl = sink.points;
    let mut tip = TipPath { m: m.as_ref(), y: 0.0, z: 0.0, last: None, speeds: vec![], h: w0.period_s / 64.0 };
    let mut st = crate::integrate::Stepper::new(m.as_ref(), 1.0);
    crate::integrate::integrate(&mut st, &w0.checkpoint.q_base, &w0.checkpoint.v_base, w0.period_s, 64, None, &mut tip).unwrap();
    let (slow, fast) = tip.speeds.iter().fold((f64::INFINITY, 0.0f64), |(a, b), s| (a.min(*s), b.max(*s)));
    eprintln!(
        "switched: {:.6} Hz at {:.4} thicknesses, residual {:.1e}; tip |y| {:.6e} |z| {:.6e} m, speed {slow:.6e} to {fast:.6e} m/s; last {:.4} thicknesses, {:.6} Hz",
        w0.frequency_hz,
        amp(&w0),
        w0.residual,
        tip.y,
        tip.z,
        amp(whirl.last().unwrap()),
        whirl.last().unwrap().frequency_hz
    );
    assert!(w0.special.iter().any(|s| s.kind == SpecialKind::BranchSwitch));
    assert!(w0.residual < p.continuation.tolerance, "residual {}", w0.residual);
    assert!((tip.z / tip.y - 1.0).abs() < 1e-3, "out of plane {} against in plane {}", tip.z, tip.y);
    assert!(slow > 0.999 * fast, "the tip's speed {slow} to {fast}: not a whirl");
    assert_eq!(whirl.len(), 4);
    assert!(amp(whirl.last().unwrap()) > amp(&w0), "the switched branch grows");
    // on the whirl family: the frequency of the whirl traced from the linear pair at that radius
    let from_pair = branch(m.as_ref(), whirling(64), Some(2), amp(&w0) + 1.0, 60, 2.0);
    let f_pair = frequency_at(&from_pair, amp(&w0));
    eprintln!("whirl from the linear pair at {:.4} thicknesses: {f_pair:.6} Hz ({:e} off)", amp(&w0), w0.frequency_hz / f_pair - 1.0);
    assert!((w0.frequency_hz / f_pair - 1.0).abs() < 1e-6, "{} against {f_pair}", w0.frequency_hz);
    assert!(w0.frequency_hz > top.frequency_hz, "the whirl hardens faster than the planar NNM");
}

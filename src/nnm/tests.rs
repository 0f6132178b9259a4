//! Tests of shooting and continuation against reference values, invariants and exact resume.

use super::*;

/// The default parameters with `edit` applied.
fn with(mut p: Params, edit: impl FnOnce(&mut Params)) -> Params {
    edit(&mut p);
    p
}

impl Step {
    /// The step's point; panics with the stop reason otherwise.
    pub(super) fn point(self) -> BranchPoint {
        match self {
            Step::Point(p) => *p,
            Step::Stop(stop) => panic!("the step stopped: {stop:?}"),
        }
    }
}
use crate::job::{JobSpec, build};
use crate::model::Model;

pub(super) struct Collect {
    pub(super) points: Vec<BranchPoint>,
}

impl Sink for Collect {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        self.points.push(p.clone());
        Ok(())
    }
}

pub(super) fn cc_model(ne: usize, mass: &str) -> Box<dyn Model> {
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
    let params = with(Params::default(), |p| {
        p.problem.start_amplitude_m = 0.004 * transverse_max / pmax;
        p.integrator.steps_per_period = 80;
    });
    let mut c = Continuation::with_params(m.as_ref(), params);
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
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 128;
        p.continuation.stops.max_points = 12;
        p.continuation.initial_step = 0.1;
        p.continuation.max_step = 0.4;
    });
    let mut c = Continuation::with_params(m.as_ref(), params);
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
        eprintln!(
            "seq {} f {:.4} E {:.4e} amp {:.4} it {} z {:.3} stable {}",
            p.seq, p.frequency_hz, p.energy_j, p.probes[0][0], p.iterations, p.step, p.stable
        );
    }
    let mu = &pts[0].multipliers;
    let dev = mu.iter().map(|z| (z[0].hypot(z[1]) - 1.0).abs()).fold(0.0, f64::max);
    assert!(dev < 1e-6, "low-energy multipliers off the unit circle by {dev:e}");
    let mut near_one: Vec<f64> = mu.iter().map(|z| (z[0] - 1.0).hypot(z[1])).collect();
    near_one.sort_by(f64::total_cmp);
    assert!(near_one[1] < 1e-3, "two multipliers at +1: {:?}", &near_one[..3]);
}

pub(super) fn small_params(max_points: usize) -> Params {
    with(Params::default(), |p| {
        p.integrator.steps_per_period = 64;
        p.continuation.stops.max_points = max_points;
        p.continuation.initial_step = 0.1;
        p.continuation.max_step = 0.4;
    })
}

/// Resuming from a stored checkpoint gives bit-identical points: the engine carries no state
/// outside the checkpoint.
#[test]
fn resume_from_a_checkpoint_is_bit_identical() {
    assert_resume_is_bit_identical(small_params, 4, 8);
}

/// Traces `total` points of the 6-element beam whole, and again as `split` points, a stored
/// (encoded and decoded) checkpoint, and the rest resumed from it: the two are the same bits.
pub(super) fn assert_resume_is_bit_identical(params: impl Fn(usize) -> Params, split: usize, total: usize) {
    let m = cc_model(6, "lumped");
    let mut whole = Collect { points: vec![] };
    Continuation::with_params(m.as_ref(), params(total)).run(None, 0, &mut whole).unwrap();
    let mut first = Collect { points: vec![] };
    Continuation::with_params(m.as_ref(), params(split)).run(None, 0, &mut first).unwrap();
    let cp = crate::store::checkpoint::decode(&crate::store::checkpoint::encode(&first.points[split - 1].checkpoint)).unwrap();
    let mut rest = Collect { points: vec![] };
    Continuation::with_params(m.as_ref(), params(total)).run(Some(cp), split, &mut rest).unwrap();
    let joined: Vec<_> = first.points.iter().chain(&rest.points).collect();
    assert_eq!(joined.len(), total);
    for (a, b) in joined.iter().zip(&whole.points) {
        assert_eq!(crate::store::checkpoint::encode(&a.checkpoint), crate::store::checkpoint::encode(&b.checkpoint), "seq {}", a.seq);
        assert_eq!(a.frequency_hz.to_bits(), b.frequency_hz.to_bits());
        assert_eq!(**a, *b, "seq {}", a.seq);
    }
}

/// An orbit of 1e-4 thickness (1 µm on the 10 mm clamped-clamped beam) closes to a relative
/// residual of 1e-10 under both kinds of shooting: translations held from the reference and
/// strains formed from the changes leave the residual a floor of about 1e-11 at any amplitude
/// (docs/method.md, "Tiny amplitudes"; with absolute coordinates it was ∝ 1/a, 1.4e-9 at
/// 0.01 thickness).
#[test]
fn an_orbit_of_a_ten_thousandth_of_the_thickness_closes_to_1e_10() {
    let m = cc_model(10, "lumped");
    for half_period in [true, false] {
        let params = with(Params::default(), |p| {
            p.problem.start_amplitude_m = 1e-6;
            p.integrator.steps_per_period = 128;
            p.integrator.half_period = half_period;
            p.continuation.tolerance = 1e-10;
        });
        let mut c = Continuation::with_params(m.as_ref(), params);
        let p = c.start(&mut Collect { points: vec![] }).unwrap().unwrap();
        assert!(p.residual < 1e-10, "half period {half_period}: residual {:e}", p.residual);
        assert!(p.probes[0][0] > 0.0 && p.stable);
    }
}

/// An SE(3) orbit of 1 µm (1e-4 of the L-frame's 10 mm section, its NNM2 in plane, 4
/// elements an arm, 128 steps, half periods) closes to a relative residual of 1e-10: the
/// nodes' motions from their reference frames and the strains formed from them leave the
/// residual a floor far below that of absolute frames (docs/method.md, "Tiny amplitudes"; the
/// second arm's frames are turned, whose rotation entries of order 1 kept `ε` of round-off).
#[test]
fn an_se3_orbit_of_a_micrometre_closes_to_1e_10() {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/l-frame-nnm2-se3.json")).unwrap();
    spec.beam.elements = 8;
    spec.beam.members.iter_mut().for_each(|member| member.elements = 4);
    (spec.nnm.start_amplitude_m, spec.integration.steps_per_period, spec.continuation.tolerance) = (Some(1e-6), 128, 1e-10);
    spec.validate().unwrap();
    let m = build::model(&spec).unwrap();
    let params = build::params(&spec, 1);
    assert!(params.integrator.half_period && params.problem.mode == 2);
    let mut c = Continuation::with_params(m.as_ref(), params);
    let p = c.start(&mut Collect { points: vec![] }).unwrap().unwrap();
    eprintln!("L-frame NNM2 at 1 µm: residual {:e} after {} iterations", p.residual, p.iterations);
    assert!(p.residual < 1e-10, "residual {:e}", p.residual);
    assert!(p.probes[0][0] > 0.0 && p.stable);
}

/// A branch turned back to rest stops there, by name: from the 6th point of the
/// clamped-clamped NNM1 with its tangent reversed the steps (0.1 to 0.4 thicknesses) shrink the
/// orbit until one comes within a tenth of the start orbit's distance from rest or crosses it
/// (here the fourth step, onto the mirrored orbits, which is not stored), and the run ends with
/// `back_to_rest` instead of failing at the residual's round-off.
#[test]
fn a_branch_that_returns_to_rest_stops_as_back_to_rest() {
    let m = cc_model(6, "lumped");
    let mut sink = Collect { points: vec![] };
    let mut c = Continuation::with_params(m.as_ref(), small_params(6));
    assert_eq!(c.run(None, 0, &mut sink).unwrap(), StopReason::MaxPoints);
    let last = sink.points.last().unwrap();
    let (e_top, e_start) = (last.energy_j, sink.points[0].energy_j);
    let mut back = last.checkpoint.clone();
    back.tangent.iter_mut().for_each(|t| *t = -*t);
    let mut going_down = Continuation::with_params(m.as_ref(), small_params(40));
    let mut down = Collect { points: vec![] };
    assert_eq!(going_down.run(Some(back), 6, &mut down).unwrap(), StopReason::BackToRest);
    // it came down from above the start: every point it stored is a real orbit on the way
    let energies: Vec<f64> = down.points.iter().map(|p| p.energy_j).collect();
    assert!(!energies.is_empty() && energies.len() < 34, "{} points on the way down", energies.len());
    assert!(energies.windows(2).all(|w| w[1] < w[0]) && energies[0] < e_top, "{energies:?}");
    assert!(down.points.iter().all(|p| p.residual < 1e-8));
    assert!(e_start < e_top);
}

/// A corrector that fails halves the step; at the minimum step the branch stops with a
/// reason; a predictor so far off that the time integrator's Newton fails inside the orbit is
/// rejected like a corrector failure. Nothing panics.
#[test]
fn failures_halve_the_step_and_stop_cleanly_at_the_minimum() {
    let m = cc_model(6, "lumped");
    let mut sink = Collect { points: vec![] };
    let mut c = Continuation::with_params(m.as_ref(), small_params(3));
    c.run(None, 0, &mut sink).unwrap();
    let cp = sink.points.last().unwrap().checkpoint.clone();
    // a huge step: the orbit integration or the corrector fails until the step is small enough
    let mut huge = cp.clone();
    huge.step = 400.0;
    let p = c.step_from(&huge, &mut sink).unwrap().point();
    assert!(p.step < 400.0 && p.step >= 400.0 / 2f64.powi(20), "accepted step {}", p.step);
    assert!((p.step / 400.0).log2().fract().abs() < 1e-12, "a halving of 400: {}", p.step);
    // one corrector iteration allowed and a minimum step of 0.2: the step is halved from 0.5
    // to 0.25, fails again, and 0.125 is below the minimum
    let mut strict = Continuation::with_params(
        m.as_ref(),
        with(small_params(10), |p| {
            p.continuation.max_iterations = 1;
            p.continuation.tolerance = 1e-14;
            p.continuation.min_step = 0.2;
        }),
    );
    let mut start = cp.clone();
    start.step = 0.5;
    assert_eq!(strict.step_from(&start, &mut sink).unwrap(), Step::Stop(StopReason::MinStep));
    // a tolerance under the residual's round-off floor: the same failure is a residual floor
    // when some iterate came within 10x of the tolerance, and a plain minimum step otherwise
    // (the floor is measured first: an unreachable tolerance, the smallest residual reached;
    // 1.0e-11 on this 6-element beam)
    let at = |tolerance: f64| {
        Continuation::with_params(
            m.as_ref(),
            with(small_params(10), |p| {
                p.continuation.tolerance = tolerance;
                p.continuation.min_step = 0.2;
            }),
        )
    };
    let mut probe = at(1e-30);
    start.step = 0.3;
    assert_eq!(probe.step_from(&start, &mut sink).unwrap(), Step::Stop(StopReason::MinStep));
    let floor = probe.best_residual;
    assert!(floor > 1e-30 && floor < 1e-10, "floor {floor:e}");
    assert_eq!(at(floor / 3.0).step_from(&start, &mut sink).unwrap(), Step::Stop(StopReason::ResidualFloor));
    assert_eq!(at(floor / 100.0).step_from(&start, &mut sink).unwrap(), Step::Stop(StopReason::MinStep));
}

/// A long branch: hundreds of points on a coarse model, each converged, energy increasing.
#[test]
fn a_branch_of_several_hundred_points() {
    let m = cc_model(4, "lumped");
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 32;
        p.continuation.stops.max_points = 300;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 0.05;
    });
    let mut sink = Collect { points: vec![] };
    let stop = Continuation::with_params(m.as_ref(), params).run(None, 0, &mut sink).unwrap();
    assert_eq!(stop, StopReason::MaxPoints);
    assert_eq!(sink.points.len(), 300);
    for (i, p) in sink.points.iter().enumerate() {
        assert_eq!(p.seq, i as u64);
        assert!(p.residual < 1e-8);
    }
    let last = sink.points.last().unwrap();
    assert!(last.probes[0][0] > 2.0, "mid-span amplitude reached {} thicknesses", last.probes[0][0]);
    assert!(sink.points.windows(2).all(|w| w[1].energy_j > w[0].energy_j));
}

/// Independent reference for the small-amplitude backbone: the single-mode Galerkin model of
/// the clamped-clamped Euler-Bernoulli beam with axial stretching (Woinowsky-Krieger 1950;
/// Nayfeh & Mook 1979, §7): `w = a φ(x)`, `m ä + k a + k₃ a³ = 0` with `m = ρA∫φ²`,
/// `k = EI∫φ''²`, `k₃ = EA/(2L) (∫φ'²)²`, whose harmonic-balance backbone is
/// `(ω/ω₀)² = 1 + (3/4)(k₃/k) a²`. φ is the exact first clamped-clamped mode, max 1 at mid-span,
/// so a is the mid-span amplitude.
#[test]
fn clamped_clamped_backbone_slope_matches_the_galerkin_model() {
    // Galerkin coefficient by quadrature of the exact mode shape
    let bl = 4.730040744862704f64;
    let sigma = (bl.cosh() - bl.cos()) / (bl.sinh() - bl.sin());
    let (len, n) = (1.0f64, 20000);
    let phi = |x: f64| {
        let b = bl * x / len;
        (b.cosh() - b.cos()) - sigma * (b.sinh() - b.sin())
    };
    let d1 = |x: f64| {
        let b = bl * x / len;
        bl / len * ((b.sinh() + b.sin()) - sigma * (b.cosh() - b.cos()))
    };
    let d2 = |x: f64| {
        let b = bl * x / len;
        (bl / len).powi(2) * ((b.cosh() + b.cos()) - sigma * (b.sinh() + b.sin()))
    };
    let pmax = phi(0.5 * len);
    let (mut i1, mut i2) = (0.0, 0.0);
    for k in 0..n {
        let x = (k as f64 + 0.5) * len / n as f64;
        i1 += (d1(x) / pmax).powi(2) * len / n as f64;
        i2 += (d2(x) / pmax).powi(2) * len / n as f64;
    }
    let (e, a, i, h) = (2.1e11, 1e-4, 0.01f64.powi(4) / 12.0, 0.01);
    let k = e * i * i2;
    let k3 = e * a / (2.0 * len) * i1 * i1;
    let slope = 0.75 * k3 / k * h * h; // per (amplitude / thickness)²

    let m = cc_model(20, "lumped");
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 128;
        p.continuation.stops.max_points = 40;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 0.1;
    });
    let mut sink = Collect { points: vec![] };
    let mut c = Continuation::with_params(m.as_ref(), params);
    let mut samples = Vec::new();
    let p0 = c.start(&mut sink).unwrap().unwrap();
    let f0 = p0.frequency_hz;
    let mut cp = p0.checkpoint.clone();
    while samples.len() < 40 {
        let p = c.step_from(&cp, &mut sink).unwrap().point();
        let amp = p.probes[0][0];
        if amp > 0.3 {
            break;
        }
        if amp > 0.1 {
            samples.push(((p.frequency_hz / f0).powi(2) - 1.0) / (amp * amp));
        }
        cp = p.checkpoint;
    }
    assert!(samples.len() >= 3, "{} samples", samples.len());
    let measured = samples.iter().sum::<f64>() / samples.len() as f64;
    let rel = (measured - slope) / slope;
    eprintln!("backbone slope: lienm {measured:.5}, Galerkin {slope:.5} ({:+.2}%)", 100.0 * rel);
    assert!(rel.abs() < 0.05, "lienm {measured} vs Galerkin {slope}");
}

/// The 5:1 internal resonance of NNM1 with NNM3 on the clamped-clamped beam: the branch turns
/// back in frequency (two folds), the folds are labelled "5:1 with NNM3", and the branch comes
/// out of the tongue and continues to a mid-span amplitude of 3 thicknesses. (10 elements and
/// 64 steps keep the 600-point branch within a test's budget; the paper's 30-element run is
/// `jobs/cc-nnm1-se2.json`.)
#[test]
fn clamped_clamped_nnm1_crosses_the_5_to_1_tongue_with_nnm3() {
    let m = cc_model(10, "lumped");
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 64;
        p.continuation.stops.max_points = 800;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 0.1;
    });
    let mut c = Continuation::with_params(m.as_ref(), params);
    let mut sink = Collect { points: vec![] };
    let mut cp = c.start(&mut sink).unwrap().unwrap().checkpoint;
    let mut folds = Vec::new();
    let mut last = None;
    for _ in 0..800 {
        let p = c.step_from(&cp, &mut sink).unwrap().point();
        assert!(p.residual < 1e-8);
        if p.is_fold() {
            folds.push((p.seq, p.frequency_hz, p.fold_label()));
        }
        cp = p.checkpoint.clone();
        let done = p.probes[0][0] >= 3.0;
        last = Some(p);
        if done {
            break;
        }
    }
    let last = last.unwrap();
    eprintln!("folds {folds:?}; last point {} at {:.3} thicknesses, {:.2} Hz", last.seq, last.probes[0][0], last.frequency_hz);
    assert!(last.probes[0][0] >= 3.0, "stopped at {} thicknesses", last.probes[0][0]);
    assert!(folds.len() >= 2, "a tongue has two folds: {folds:?}");
    assert!(folds.iter().all(|f| f.2.as_deref() == Some("5:1 with NNM3")), "{folds:?}");
}

/// Tongue skipping on the branch of the previous test, skipping from harmonic 5: the step that
/// enters the 5:1 tongue's neck is replaced by a jump at a larger main-mode amplitude, which
/// lands on the backbone beyond the tongue (higher frequency, under 1 % of the energy in 5:1
/// content); the branch never folds and reaches 3 thicknesses in about half the points (267
/// against 502 when the tongue is traced). Resuming from the stored checkpoint before the
/// jump lands on the same bits.
#[test]
fn a_skipped_tongue_is_jumped_and_the_jump_resumes_exactly() {
    let m = cc_model(10, "lumped");
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 64;
        p.continuation.stops.max_points = 800;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 0.1;
        p.tongues.skip_from_harmonic = Some(5);
    });
    let mut c = Continuation::with_params(m.as_ref(), params.clone());
    let mut sink = Collect { points: vec![] };
    let first = c.start(&mut sink).unwrap().unwrap();
    let mut points = vec![first];
    while points.last().unwrap().probes[0][0] < 3.0 && points.len() < 800 {
        let p = c.step_from(&points.last().unwrap().checkpoint, &mut sink).unwrap().point();
        assert!(p.residual < 1e-8);
        points.push(p);
    }
    let last = points.last().unwrap();
    let jumps: Vec<&BranchPoint> = points.iter().filter(|p| p.jump_label().is_some()).collect();
    eprintln!(
        "{} points to {:.3} thicknesses; jumps {:?}",
        points.len(),
        last.probes[0][0],
        jumps.iter().map(|p| (p.seq, p.jump_label(), p.step, p.frequency_hz, p.checkpoint.tongue_share)).collect::<Vec<_>>()
    );
    assert!(last.probes[0][0] >= 3.0, "stopped at {} thicknesses", last.probes[0][0]);
    assert_eq!(jumps.len(), 1, "one tongue jumped");
    let landing = jumps[0];
    assert_eq!(landing.jump_label().as_deref(), Some("5:1 with NNM3"));
    let before = &points[landing.seq as usize - 1];
    assert!(landing.frequency_hz > before.frequency_hz && landing.checkpoint.tongue_share == 0.0);
    assert!(points.iter().all(|p| !p.is_fold()), "no fold: the tongue was not traced");
    assert!(points.len() < 400, "{} points: the jump should save the tongue's ~240", points.len());
    // exact resume across the jump: from the stored checkpoint of the point before it
    let cp = crate::store::checkpoint::decode(&crate::store::checkpoint::encode(&before.checkpoint)).unwrap();
    let again = Continuation::with_params(m.as_ref(), params).step_from(&cp, &mut Collect { points: vec![] }).unwrap().point();
    assert_eq!(crate::store::checkpoint::encode(&again.checkpoint), crate::store::checkpoint::encode(&landing.checkpoint));
    assert_eq!(again, *landing);
}

#[test]
fn a_jump_is_tried_on_entering_a_skipped_tongue_from_outside_or_from_another() {
    use super::branch::SkippedTongue;
    use super::continuation::enters_skipped_tongue;
    let cp = |share: f64, skipped: Option<SkippedTongue>| Checkpoint {
        seq: 0,
        q_base: vec![],
        v_base: vec![],
        period_s: 1.0,
        tangent: vec![],
        step: 0.1,
        period_scale_s: 1.0,
        tongue_share: share,
        period_trend: 0.0,
        skipped,
        translations: Default::default(),
        preconditioner: None,
    };
    let (four, nine) = (SkippedTongue::Interaction { mode: 3, harmonic: 4 }, SkippedTongue::Interaction { mode: 5, harmonic: 9 });
    let outside = cp(0.0, None);
    assert!(enters_skipped_tongue(&outside, &cp(0.02, Some(four))), "from outside");
    assert!(!enters_skipped_tongue(&outside, &outside), "still outside");
    assert!(!enters_skipped_tongue(&cp(0.02, Some(four)), &cp(0.05, Some(four))), "climbing the tongue a jump missed");
    assert!(enters_skipped_tongue(&cp(0.05, Some(four)), &cp(0.06, Some(nine))), "from one tongue into the next");
    assert!(enters_skipped_tongue(&cp(0.05, Some(four)), &cp(0.01, Some(SkippedTongue::Unresolved))), "into unresolved content");
    assert!(!enters_skipped_tongue(&cp(0.05, None), &cp(0.06, Some(nine))), "an older checkpoint names no tongue: the same one");
    assert!(!enters_skipped_tongue(&cp(0.05, Some(four)), &outside), "leaving");
}

/// A fold is the period turning back between steps, whatever the tangents' period components
/// say: on a flat branch those are noise (the 10 mm x 5 mm cantilever's: +6.5e-5 then -1.8e-6
/// against a secant of -3.4e-9, docs/method.md) and their signs flip without a fold.
#[test]
fn a_fold_is_where_the_period_turns_back_not_where_the_tangent_flips() {
    use super::tongues::period_turn;
    let at = |period_s: f64, trend: f64, lambda: f64| Checkpoint {
        seq: 0,
        q_base: vec![],
        v_base: vec![],
        period_s,
        tangent: vec![0.3, lambda],
        step: 0.1,
        period_scale_s: 0.25,
        tongue_share: 0.0,
        period_trend: trend,
        skipped: None,
        translations: Default::default(),
        preconditioner: None,
    };
    // the first step of a branch sets the trend and flags nothing
    let (fold, trend) = period_turn(&at(0.25, 0.0, 5.3e-4), 0.25 - 1e-9, 0.05);
    assert!(!fold && (trend / (-1e-9 / (0.05 * 0.25)) - 1.0).abs() < 1e-6, "{trend}");
    // a noisy tangent that flipped sign, the period still falling: no fold
    let (fold, trend) = period_turn(&at(0.25, -2e-9, 6.5e-5), 0.25 - 2e-10, 0.075);
    assert!(!fold && trend < 0.0, "{trend}");
    // the period rising after it fell: a fold, and the trend turns with it
    let (fold, trend) = period_turn(&at(0.25, -2e-9, -1e-6), 0.25 + 1e-12, 0.5);
    assert!(fold && trend > 0.0, "{trend}");
    // a change within the period's round-off says nothing: the trend carries over
    assert_eq!(period_turn(&at(0.25, -2e-9, -1e-6), 0.25 + 1e-17, 0.5), (false, -2e-9));
}

/// A beam of 1 µm (every length of `cc-nnm1-se2` times 1e-6) has the 1 m beam's first orbit at
/// a million times its frequency, and it closes over its full period: its rotations weigh as
/// µm ([`Model::rotation_length`]), not as a million times its translations.
#[test]
fn a_micrometre_beam_has_the_metre_beams_orbit_a_million_times_faster() {
    let metre = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    let mut micro = metre.clone();
    let (b, k) = (&mut micro.beam, 1e-6);
    b.length_m *= k;
    b.section.area_m2 *= k * k;
    b.section.second_moment_m4 *= k.powi(4);
    b.section.thickness_m *= k;
    let first = |spec: &JobSpec| {
        let model = build::model(spec).unwrap();
        assert_eq!(model.rotation_length(), spec.beam.length_m.log2().round().exp2());
        let p = build::continuation(spec, model.as_ref(), 1).start(&mut Collect { points: vec![] }).unwrap().unwrap();
        assert!(p.residual <= spec.continuation.tolerance, "full-period residual {:.1e}", p.residual);
        p.frequency_hz
    };
    let (f_metre, f_micro) = (first(&metre), first(&micro));
    assert!((f_micro / (f_metre / k) - 1.0).abs() < 1e-9, "{f_micro} Hz against {f_metre} Hz x 1e6");
}

/// A converged point is kept only when it closes over its period to [`CLOSURE_FACTOR`]
/// tolerances.
#[test]
fn an_orbit_that_does_not_close_over_its_full_period_is_not_kept() {
    let spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    let model = build::model(&spec).unwrap();
    let mut c = build::continuation(&spec, model.as_ref(), 1);
    let mut p = c.start(&mut Collect { points: vec![] }).unwrap().unwrap();
    let tol = spec.continuation.tolerance;
    assert!(c.closes(&p));
    p.residual = 999.0 * tol;
    assert!(c.closes(&p));
    p.residual = 1001.0 * tol;
    assert!(!c.closes(&p));
}

pub(super) fn model_of(text: &str, ne: usize, edit: impl Fn(&mut JobSpec)) -> Box<dyn Model> {
    let mut spec = JobSpec::from_json(text).unwrap();
    spec.beam.elements = ne;
    edit(&mut spec);
    build::model(&spec).unwrap()
}

/// Frequency at a given mid-span amplitude, by linear interpolation along a branch.
fn frequency_at(points: &[BranchPoint], amp: f64) -> f64 {
    for w in points.windows(2) {
        let (a0, a1) = (w[0].probes[0][0], w[1].probes[0][0]);
        if a0 <= amp && amp <= a1 {
            let t = (amp - a0) / (a1 - a0);
            return w[0].frequency_hz + t * (w[1].frequency_hz - w[0].frequency_hz);
        }
    }
    panic!("amplitude {amp} not reached (last {})", points.last().unwrap().probes[0][0]);
}

fn branch(m: &dyn Model, steps: usize, points: usize, max_step: f64) -> Vec<BranchPoint> {
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = steps;
        p.continuation.stops.max_points = points;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = max_step;
    });
    let mut sink = Collect { points: vec![] };
    Continuation::with_params(m, params).run(None, 0, &mut sink).unwrap();
    sink.points
}

/// Clamped-clamped NNM1: the von Karman and SE(2) backbones agree within 1 % (paper §4.1),
/// here up to half a thickness on 10 elements.
#[test]
fn von_karman_and_se2_backbones_agree_on_the_clamped_clamped_beam() {
    let se = model_of(include_str!("../../jobs/cc-nnm1-se2.json"), 10, |_| {});
    let vk = model_of(include_str!("../../jobs/cc-nnm1-vk.json"), 10, |_| {});
    let a = branch(se.as_ref(), 128, 40, 0.1);
    let b = branch(vk.as_ref(), 128, 40, 0.1);
    for amp in [0.1, 0.3, 0.5] {
        let (fs, fv) = (frequency_at(&a, amp), frequency_at(&b, amp));
        let f0 = a[0].frequency_hz;
        eprintln!("amplitude {amp}: SE(2) {fs:.4} Hz, von Karman {fv:.4} Hz");
        // compare the nonlinear shifts relative to each model's own linear frequency
        let (ss, sv) = (fs / f0 - 1.0, fv / b[0].frequency_hz - 1.0);
        assert!(((1.0 + ss) / (1.0 + sv) - 1.0).abs() < 0.01);
    }
}

/// Cantilever NNM1 with the von Karman model softens with the reduced membrane rule and
/// stiffens with the full rule (paper §4.5).
#[test]
fn von_karman_cantilever_softens_with_reduced_and_stiffens_with_full_integration() {
    for (rule, softens) in [("reduced", true), ("full", false)] {
        let m = model_of(include_str!("../../jobs/cantilever-nnm1-vk.json"), 10, |s| {
            s.model.membrane_quadrature = Some(serde_json::from_str(&format!("\"{rule}\"")).unwrap());
        });
        let pts = branch(m.as_ref(), 128, 30, 1.0);
        let (first, last) = (&pts[0], pts.last().unwrap());
        eprintln!("{rule}: {:.5} Hz -> {:.5} Hz at a tip amplitude of {:.2} thicknesses", first.frequency_hz, last.frequency_hz, last.probes[0][0]);
        assert!(last.probes[0][0] > 1.0);
        assert_eq!(last.frequency_hz < first.frequency_hz, softens, "{rule}");
    }
}

/// The first tangent of a nearly flat backbone is bordered by the mode. Cantilever NNM1 from
/// 0.1 thickness (dT/ds ~ 1e-6), 10 elements, 1024 steps: bordering it by the period axis
/// made the bordered system singular to round-off, and the first predictor landed at a
/// relative residual of ~90 (then min_step). Now the first steps converge at full length.
#[test]
fn first_step_on_a_flat_backbone_is_predicted_well() {
    let m = model_of(include_str!("../../jobs/cantilever-nnm1-se2.json"), 10, |_| {});
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = 1024;
        p.continuation.stops.max_points = 3;
        p.problem.start_amplitude_m = 1e-3;
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 1.0;
    });
    let mut sink = Collect { points: vec![] };
    Continuation::with_params(m.as_ref(), params).run(None, 0, &mut sink).unwrap();
    let p = &sink.points;
    assert_eq!(p.len(), 3);
    // no halving: each step was taken at the length the control asked for, in few iterations
    assert_eq!(p[1].step, 0.05, "first step halved to {}", p[1].step);
    assert!(p[1..].iter().all(|q| q.iterations <= 3), "{:?}", p.iter().map(|q| q.iterations).collect::<Vec<_>>());
    assert!(p[2].probes[0][0] > p[1].probes[0][0] && p[1].probes[0][0] > p[0].probes[0][0]);
}

/// Half-period shooting finds full-period orbits: the ρ∞ = 1 step is time-reversible, so an
/// orbit at rest at t = 0 and at T/2 is periodic. Clamped-clamped NNM1, 10 elements, 64 steps,
/// 12 points to 0.39 thickness. Each half-period orbit from 0.1 thickness on, integrated over
/// the whole period by full-period shooting, closes to a relative residual under the
/// tolerance, as the point reports from the half period; the multipliers of the monodromy
/// rebuilt by reversibility, `R Φ_{T/2}^{-1} R Φ_{T/2}`, are those of the full period's; the
/// first orbit is the full-period branch's first orbit.
#[test]
fn half_period_shooting_finds_full_period_orbits() {
    use crate::integrate::{Columns, Silent};
    let m = cc_model(10, "lumped");
    let params = |half_period| {
        with(Params::default(), |p| {
            p.integrator.steps_per_period = 64;
            p.continuation.stops.max_points = 12;
            p.continuation.initial_step = 0.1;
            p.continuation.max_step = 0.3;
            p.integrator.half_period = half_period;
        })
    };
    let trace = |half| {
        let mut sink = Collect { points: vec![] };
        Continuation::with_params(m.as_ref(), params(half)).run(None, 0, &mut sink).unwrap();
        sink.points
    };
    let (full, half) = (trace(false), trace(true));
    assert_eq!(half.len(), 12);
    assert!(half[11].probes[0][0] > 0.35, "reached {} thicknesses", half[11].probes[0][0]);
    assert!((full[0].frequency_hz - half[0].frequency_hz).abs() < 1e-9 * full[0].frequency_hz);
    let mut shooter = Shooter::new(m.as_ref(), &IntegratorOptions { steps_per_period: 64, ..Default::default() });
    let zero = vec![0.0; m.ndof()];
    for b in &half {
        let cp = &b.checkpoint;
        let ev = shooter.evaluate(&cp.q_base, &[], &zero, cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
        let res = shooter.relative_residual(&ev, cp.period_s);
        assert!(b.residual < 1e-8, "seq {}: reported {:e}", b.seq, b.residual);
        // Below 0.1 thickness the step Newton's tolerance (1e-12 of the increment) leaves the
        // flow itself uncertain at this level: the orbits of the first four points close to
        // 1.5e-10-3.6e-8 with the default step tolerance and to 5e-10-6e-8 with 1e-15, by either
        // kind of shooting alike. Above it the integrated residual is the reported one
        // (measured within 2-60 %, above a round-off floor of ~3e-11).
        if b.probes[0][0] >= 0.1 {
            assert!(res < 1e-8 && (res - b.residual).abs() < 0.6 * b.residual + 1e-10, "seq {}: reported {:e}, integrated {res:e}", b.seq, b.residual);
        }
        let mu = crate::floquet::multipliers(m.as_ref(), &shooter.monodromy(&ev).unwrap()).unwrap();
        // (the double multiplier at +1 is a Jordan block: perturbations of ε move it by √ε)
        for h in &b.multipliers {
            let d = mu.iter().map(|(re, im)| (h[0] - re).hypot(h[1] - im)).fold(f64::INFINITY, f64::min);
            assert!(d < 1e-5, "seq {}: multiplier {h:?} is {d:e} from the full-period ones", b.seq);
        }
    }
}

/// A half-period branch resumed from a stored checkpoint is bit-identical too.
#[test]
fn half_period_resume_is_bit_identical() {
    assert_resume_is_bit_identical(
        |points| {
            with(small_params(points), |p| {
                p.integrator.half_period = true;
            })
        },
        3,
        6,
    );
}

/// A tongue the time step cannot follow is jumped (`continuation.skip_unresolved_tongues`):
/// the cantilever's NNM2 (30 elements, 256 steps, half periods; the job now runs 384 steps,
/// the checkpoint was stored at 256) at 47.72 Hz, one point before
/// the neck of the tongue where NNM10 at harmonic 33 and NNM14 at 63 (four steps per cycle)
/// grow (the stored checkpoint of point 1030 of `jobs/cantilever-nnm2-se2.json`). Followed, the
/// next point stays above 47.7 Hz, where the softening stalled for 400 points; skipped, the
/// step lands beyond the tongue, below 47.6 Hz, as no fold, with the skipped tongue labelled
/// unresolved.
#[test]
fn a_tongue_the_time_step_cannot_resolve_is_jumped() {
    let spec = JobSpec::from_json(include_str!("../../jobs/cantilever-nnm2-se2.json")).unwrap();
    let model = build::model(&spec).unwrap();
    let cp = crate::store::checkpoint::decode(include_bytes!("../../tests/data/cantilever-nnm2-se2-point-1030.lnc")).unwrap();
    let params = with(build::params(&spec, 1), |p| {
        p.integrator.steps_per_period = 256;
    });
    assert!(params.tongues.skip_unresolved, "the job skips unresolved tongues");
    let next = |params: Params| Continuation::with_params(model.as_ref(), params).step_from(&cp, &mut Collect { points: vec![] }).unwrap().point();
    let followed = next(with(params.clone(), |p| {
        p.tongues.skip_unresolved = false;
    }));
    let jumped = next(params);
    eprintln!("followed: {:.4} Hz; jumped: {:.4} Hz, {:?}", followed.frequency_hz, jumped.frequency_hz, jumped.jump_label());
    assert!(followed.jump_label().is_none() && followed.frequency_hz > 47.7, "{:.4} Hz", followed.frequency_hz);
    assert!(jumped.jump_label().is_some_and(|s| s.ends_with("(unresolved)")), "{:?}", jumped.jump_label());
    assert!(jumped.frequency_hz < 47.6 && !jumped.is_fold() && jumped.residual < 1e-8, "{:.4} Hz, fold {}", jumped.frequency_hz, jumped.is_fold());
}

/// A jump from a checkpoint whose tangent already runs up the tongue: clamped-clamped NNM1 at
/// 120 elements (`jobs/cc-nnm1-se2.json` with 120 elements, the direct solver; its stored point
/// 498 at 132.617 Hz and 2.93 thicknesses, in the neck of the 11:1 tongue with NNM7, where the
/// frequency has crept up by 0.26 Hz over 12 points). There the tangent shrinks the main
/// amplitude, so its slope gives the wrong sign of the period's guess and its orientation points
/// the landing back into the tongue. The jump lands beyond the tongue (134.96 Hz, measured),
/// as no fold, labelled, with its tangent turned to grow the main amplitude and raise the
/// frequency; the next step goes on up the backbone.
#[test]
fn a_jump_from_inside_a_tongues_neck_lands_beyond_it_facing_up_the_backbone() {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = 120;
    let model = build::model(&spec).unwrap();
    let m = model.as_ref();
    let cp = crate::store::checkpoint::decode(include_bytes!("../../tests/data/cc-nnm1-se2-120-point-498.lnc")).unwrap();
    let params = with(build::params(&spec, 1), |p| {
        p.integrator.linear_solver = super::LinearSolver::Direct;
    });
    let mut c = Continuation::with_params(m, params);
    let k = c.shooter.unknowns();
    let landed = c.step_from(&cp, &mut Collect { points: vec![] }).unwrap().point();
    eprintln!("from {:.4} Hz: {:.4} Hz, {:?}, tangent dT {:e}", 1.0 / cp.period_s, landed.frequency_hz, landed.jump_label(), landed.checkpoint.tangent[k]);
    assert_eq!(landed.jump_label().as_deref(), Some("11:1 with NNM7"));
    assert!(landed.frequency_hz > 134.0 && !landed.is_fold() && landed.residual < 1e-8, "{:.4} Hz", landed.frequency_hz);
    assert!(landed.checkpoint.tangent[k] < 0.0, "the landing's tangent lowers the period");
    let next = c.step_from(&landed.checkpoint, &mut Collect { points: vec![] }).unwrap().point();
    eprintln!("next: {:.4} Hz, probe {:.4} thicknesses (landing {:.4})", next.frequency_hz, next.probes[0][0], landed.probes[0][0]);
    assert!(next.frequency_hz > landed.frequency_hz && next.probes[0][0] > landed.probes[0][0] && !next.is_fold());
}

/// `floquet::mode_multiplier` at low amplitude, where the orbit's modes are the linear ones:
/// each mode's ratio is its frequency as the time step sees it over the orbit's
/// (`harmonics::discrete_frequency`), and the pick is sure. Clamped-clamped NNM1 at 0.01
/// thickness, 10 elements, 128 steps: measured, the ratios of modes 2-8 lie 0 to 2.9e-5 above
/// the expected ones (relative 8e-6 at most) and the picks within 2.2e-7 of the block's
/// eigenvalue.
#[test]
fn a_modes_floquet_multiplier_gives_its_frequency_ratio_at_low_amplitude() {
    let m = cc_model(10, "lumped");
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let steps = 128;
    let mut c = Continuation::with_params(
        m.as_ref(),
        with(Params::default(), |p| {
            p.integrator.steps_per_period = steps;
        }),
    );
    let p = c.start(&mut Collect { points: vec![] }).unwrap().unwrap();
    let mut shooter = Shooter::new(m.as_ref(), &IntegratorOptions { steps_per_period: steps, ..Default::default() });
    for md in &modes[1..8] {
        let expected = super::harmonics::discrete_frequency(md.frequency_hz, p.frequency_hz, steps) / p.frequency_hz;
        let r = crate::job::crossings::mode_multiplier_at(&mut shooter, md, &p.checkpoint).unwrap();
        eprintln!("NNM{}: ratio {:.6} expected {expected:.6}, pick {:.1e} from the block", md.index, r.ratio, r.distance());
        assert!((r.ratio - expected).abs() < 1e-4 * expected, "NNM{}: {} vs {expected}", md.index, r.ratio);
        assert!(r.distance() < 1e-6, "NNM{}: pick {:e} from the block", md.index, r.distance());
        assert!((r.multiplier.0.hypot(r.multiplier.1) - 1.0).abs() < 1e-6);
    }
}

/// Branch switching at a Floquet crossing enters a tongue too narrow for the branch to step
/// into: the cantilever's NNM2 at 384 steps (`jobs/cantilever-nnm2-se2.json`, its stored point
/// 589 at 50.630 Hz), where NNM11's Floquet ratio passes 41. On the backbone NNM11 holds 1.6e-19
/// of the modal energy at harmonic 41; with its coordinate fixed 1e-5 m above the backbone's
/// the corrector converges at the same frequency on an orbit holding 7.3e-6 there, and the
/// continuation from it climbs in energy at constant frequency, with NNM11's share growing: the
/// 41:1 tongue of docs/tongues.md.
#[test]
fn branch_switching_at_a_floquet_crossing_enters_the_41_1_tongue() {
    let spec = JobSpec::from_json(include_str!("../../jobs/cantilever-nnm2-se2.json")).unwrap();
    let model = build::model(&spec).unwrap();
    let m = model.as_ref();
    let cp = crate::store::checkpoint::decode(include_bytes!("../../tests/data/cantilever-nnm2-se2-point-589.lnc")).unwrap();
    let params = build::params(&spec, 1);
    assert_eq!(params.integrator.steps_per_period, 384, "the checkpoint was stored at 384 steps");
    let modes = crate::modal::linear_modes(m).unwrap();
    let nnm11 = &modes[10];
    let f_cp = 1.0 / cp.period_s;
    // the crossing: NNM11's multiplier at +1, its ratio 41
    let mut shooter = Shooter::new(m, &params.integrator);
    let r = crate::job::crossings::mode_multiplier_at(&mut shooter, nnm11, &cp).unwrap();
    assert!((r.ratio - 41.0).abs() < 2e-3 && r.distance() < 2e-2, "ratio {} (pick {:e})", r.ratio, r.distance());
    // NNM11's share of the modal energy at harmonic 41
    let share = |cp: &Checkpoint| {
        let mut rec = super::harmonics::ModalRecorder::new(m, &modes);
        crate::job::history::replay(m, &spec, cp, &mut rec).unwrap();
        let e = super::harmonics::harmonic_energies(&rec.samples(), &modes);
        e[10][41] / e.iter().flatten().sum::<f64>()
    };
    let mut c = Continuation::with_params(
        m,
        with(params, |p| {
            p.tongues.skip_unresolved = false;
        }),
    );
    let mut sink = Collect { points: vec![] };
    let p = c.switch_branch(&cp, 11, 1e-5, cp.seq + 1, &mut sink).unwrap().expect("the corrector converges");
    let (s_cp, s_p) = (share(&cp), share(&p.checkpoint));
    eprintln!("backbone {f_cp:.5} Hz, share {s_cp:.2e}; switched {:.5} Hz, share {s_p:.2e}", p.frequency_hz);
    assert!(s_cp < 1e-15 && s_p > 1e-6, "shares {s_cp:e} -> {s_p:e}");
    assert!((p.frequency_hz - f_cp).abs() < 1e-3 && p.residual < 1e-8, "{} Hz", p.frequency_hz);
    let mut last = p;
    for _ in 0..3 {
        let q = c.step_from(&last.checkpoint, &mut sink).unwrap().point();
        let s = share(&q.checkpoint);
        eprintln!("{:.5} Hz, {:.4} J, share {s:.2e}", q.frequency_hz, q.energy_j);
        assert!(q.energy_j > last.energy_j && (q.frequency_hz - f_cp).abs() < 1e-2, "{} Hz, {} J", q.frequency_hz, q.energy_j);
        assert!(s > share(&last.checkpoint), "NNM11 grows on the tongue");
        last = q;
    }
}

/// The clamped-clamped scene of `cc-nnm1-se2.json` on SE(3): the same in-plane constants, and
/// explicit out-of-plane ones (`second_moment_out_m4` = 56.25 I, out-of-plane bending 1 at 7.5
/// times the in-plane one, clear of integer ratios with NNM1; J = 2 I) so that the in-plane
/// mode 1 is not degenerate (a square section's two bending planes are).
pub(super) fn se3_twin(ne: usize) -> Box<dyn Model> {
    model_of(include_str!("../../jobs/cc-nnm1-se2.json"), ne, |s| {
        s.model.kind = crate::job::spec::ModelKind::Se3;
        let i = s.beam.section.second_moment_m4;
        (s.beam.section.second_moment_out_m4, s.beam.section.torsion_constant_m4) = (Some(56.25 * i), Some(2.0 * i));
        s.validate().unwrap();
    })
}

/// Worst relative difference between the shooting Jacobian `∂ψ/∂(q̄, T)` (full period, its
/// `T^{-1}(±e)` terms included) and fourth-order central differences of ψ, away from any
/// periodic orbit.
fn shooting_jacobian_error(m: &dyn Model, q_base: &[f64], qbar: &[f64], period: f64, steps: usize) -> f64 {
    let n = m.ndof();
    let options = IntegratorOptions { steps_per_period: steps, ..IntegratorOptions::default() };
    let mut shooter = Shooter::new(m, &options);
    shooter.stepper.control.rel_tol = 5e-14;
    let ev = shooter.evaluate(q_base, &[], qbar, period, Some(crate::integrate::Columns::CORRECTOR), &mut crate::integrate::Silent).unwrap();
    let jac = ev.jacobian.unwrap();
    let rows = 2 * n;
    let mut worst = 0.0f64;
    for j in 0..=n {
        let eps = if j == n { 1e-7 } else { 1e-6 };
        let mut psi = |k: f64| {
            let (mut qb, mut t) = (qbar.to_vec(), period);
            if j < n {
                qb[j] += k * eps
            } else {
                t += k * eps
            }
            shooter.evaluate(q_base, &[], &qb, t, None, &mut crate::integrate::Silent).unwrap().psi
        };
        let p: Vec<Vec<f64>> = [1.0, -1.0, 2.0, -2.0].iter().map(|&k| psi(k)).collect();
        let col = &jac[j * rows..(j + 1) * rows];
        // v rows scaled by the period, as the corrector's relative residual weighs them
        let w = |i: usize| if i < n { 1.0 } else { period };
        let fd = |i: usize| (8.0 * (p[0][i] - p[1][i]) - (p[2][i] - p[3][i])) / (12.0 * eps);
        let err = (0..rows).map(|i| (fd(i) - col[i]).abs() * w(i)).fold(0.0, f64::max);
        let scale = (0..rows).map(|i| col[i].abs() * w(i)).fold(0.0, f64::max);
        worst = worst.max(err / scale);
    }
    worst
}

/// The SE(3) shooting Jacobian matches finite differences of the residual, as the SE(2) one
/// does on the same clamped-clamped beam (6 elements): q̄ is bending mode 1 at 1 thickness
/// plus, on SE(3), the first out-of-plane mode at 0.3, shot over a quarter of the linear period
/// (the orbit moves far from q(0), so `e` is large). Measured 1.9e-8 (SE(2)), 6.8e-9 (SE(3)).
#[test]
fn se3_shooting_jacobian_matches_central_differences() {
    for m in [cc_model(6, "lumped"), se3_twin(6)] {
        let n = m.ndof();
        let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
        let mut qbar = vec![0.0; n];
        for (kind, amplitude) in [(crate::modal::ModeKind::Bending, 0.01), (crate::modal::ModeKind::BendingOutOfPlane, 0.003)] {
            let Some(mode) = modes.iter().find(|md| md.kind == kind) else { continue };
            let scale = crate::simulate::transverse_scale(m.as_ref(), &mode.shape, amplitude);
            qbar.iter_mut().zip(&mode.shape).for_each(|(q, p)| *q += scale * p);
        }
        let period = 0.25 * 2.0 * std::f64::consts::PI / modes[0].omega;
        let worst = shooting_jacobian_error(m.as_ref(), m.reference(), &qbar, period, 40);
        eprintln!("{} dofs: worst relative shooting Jacobian error {worst:e}", n);
        assert!(worst < 1e-7, "{n} dofs: worst relative error {worst:e}");
    }
}

/// Largest out-of-plane coordinate of an SE(3) configuration: node z and the rotation
/// entries that couple z to x-y.
fn out_of_plane(q: &[f64]) -> f64 {
    q.chunks_exact(crate::beam::se3_beam::NODE_LEN).map(|c| [c[2], c[5], c[8], c[9], c[10]].iter().fold(0.0f64, |m, v| m.max(v.abs()))).fold(0.0, f64::max)
}

fn backbone(m: &dyn Model, steps: usize, amplitude: f64) -> Vec<BranchPoint> {
    let params = with(Params::default(), |p| {
        p.integrator.steps_per_period = steps;
        p.continuation.stops.max_points = 400;
        p.continuation.stops.max_probe_amplitude = Some(amplitude);
        p.continuation.initial_step = 0.05;
        p.continuation.max_step = 0.3;
    });
    let mut sink = Collect { points: vec![] };
    Continuation::with_params(m, params).run(None, 0, &mut sink).unwrap();
    sink.points
}

/// Frequency of `points` at amplitude `amp` by the quadratic through points k-1, k, k+1.
pub(super) fn quadratic_frequency_at(points: &[BranchPoint], k: usize, amp: f64) -> f64 {
    let (x, f) = (|i: usize| points[i].probes[0][0], |i: usize| points[i].frequency_hz);
    let (a, b, c) = (k - 1, k, k + 1);
    f(a) * (amp - x(b)) * (amp - x(c)) / ((x(a) - x(b)) * (x(a) - x(c)))
        + f(b) * (amp - x(a)) * (amp - x(c)) / ((x(b) - x(a)) * (x(b) - x(c)))
        + f(c) * (amp - x(a)) * (amp - x(b)) / ((x(c) - x(a)) * (x(c) - x(b)))
}

/// A planar scene on SE(3) has the SE(2) NNM1 backbone: clamped-clamped, 10 elements, 64
/// steps, to 3 thicknesses. Up to the first tongue (0.8 thickness) the two branches are the
/// same points (measured 4e-13 relative in frequency). The corrector then lands its jump over
/// a tongue 1e-6 thickness apart on the two models (within its tolerance, along the
/// backbone), so each SE(3) point is compared with the SE(2) backbone at its own amplitude:
/// the quadratic through the SE(2) points of the same and the neighbouring sequence numbers.
/// That interpolation is exact enough (measured 2.8e-10) where the backbone is smooth; it is
/// not across a tongue's neck, where the corrector needs more than 2 iterations (the 6 points
/// left out, up to 4e-8 there). The out-of-plane coordinates stay below 1e-19 m: nothing excites them
/// (the linear mode's out-of-plane components are round-off, and a planar state stays planar).
#[test]
fn planar_se3_backbone_is_the_se2_one() {
    let (se2, se3) = (cc_model(10, "lumped"), se3_twin(10));
    let (a, b) = (backbone(se2.as_ref(), 64, 3.0), backbone(se3.as_ref(), 64, 3.0));
    let top = b.last().unwrap().probes[0][0];
    eprintln!("{} SE(2) and {} SE(3) points, to {top:.3} thicknesses", a.len(), b.len());
    assert!(top > 3.0 && b.len() == a.len(), "SE(3): {} points to {top} thicknesses", b.len());
    let (mut worst, mut compared) = (0.0f64, 0);
    for k in 1..a.len() - 1 {
        if a[k].iterations.max(a[k + 1].iterations) > 2 {
            continue;
        }
        let f2 = quadratic_frequency_at(&a, k, b[k].probes[0][0]);
        worst = worst.max((b[k].frequency_hz / f2 - 1.0).abs());
        compared += 1;
    }
    let planar = b.iter().map(|p| out_of_plane(&p.checkpoint.q_base)).fold(0.0, f64::max);
    eprintln!("{compared} points compared: worst relative frequency difference {worst:e}; largest out-of-plane coordinate {planar:e}");
    assert!(compared + 8 >= a.len(), "only {compared} of {} points compared", a.len());
    assert!(worst < 1e-8, "worst relative frequency difference {worst:e}");
    assert!(planar < 1e-15, "out-of-plane coordinates reach {planar:e}");
}

/// The paper's shallow arch on SE(3) has the SE(2) NNM1 backbone: 10 elements, 64 steps, from
/// rest to 1 thickness at mid-span, down the softening part (measured: 20 points each, to 1.07
/// thicknesses at 69.24 Hz from 76.76; the same points, 2.3e-13 apart in frequency; the
/// out-of-plane coordinates stay below 1.5e-20 m). The SE(3) arch has the SE(2) arch's node frames turned about z, so its curved
/// elements have the same `d0`; its out-of-plane section is the stiff one of [`se3_twin`].
#[test]
fn the_arch_on_se3_has_the_se2_backbone() {
    let arch = include_str!("../../jobs/arch-nnm1-se2.json");
    let se2 = model_of(arch, 10, |_| {});
    let se3 = model_of(arch, 10, |s| {
        s.model.kind = crate::job::spec::ModelKind::Se3;
        let i = s.beam.section.second_moment_m4;
        (s.beam.section.second_moment_out_m4, s.beam.section.torsion_constant_m4) = (Some(56.25 * i), Some(2.0 * i));
        s.validate().unwrap();
    });
    let (f2, f3) = (crate::modal::linear_modes(se2.as_ref()).unwrap(), crate::modal::linear_modes(se3.as_ref()).unwrap());
    assert!((f3[0].frequency_hz / f2[0].frequency_hz - 1.0).abs() < 1e-10, "{} against {}", f3[0].frequency_hz, f2[0].frequency_hz);
    let (a, b) = (backbone(se2.as_ref(), 64, 1.0), backbone(se3.as_ref(), 64, 1.0));
    let top = b.last().unwrap();
    eprintln!(
        "{} SE(2) and {} SE(3) points, to {:.3} thicknesses at {:.4} Hz (linear {:.4})",
        a.len(),
        b.len(),
        top.probes[0][0],
        top.frequency_hz,
        f2[0].frequency_hz
    );
    assert!(top.probes[0][0] > 1.0 && top.frequency_hz < 0.99 * f2[0].frequency_hz, "the arch softens: {} Hz at {}", top.frequency_hz, top.probes[0][0]);
    assert_eq!(a.len(), b.len());
    let (mut same, mut worst) = (0.0f64, 0.0f64);
    for k in 1..a.len() - 1 {
        same = same.max((b[k].frequency_hz / a[k].frequency_hz - 1.0).abs());
        if a[k].iterations.max(a[k + 1].iterations) <= 2 {
            worst = worst.max((b[k].frequency_hz / quadratic_frequency_at(&a, k, b[k].probes[0][0]) - 1.0).abs());
        }
    }
    let planar = b.iter().map(|p| out_of_plane(&p.checkpoint.q_base)).fold(0.0, f64::max);
    eprintln!("pointwise {same:e}, at equal amplitude {worst:e}; largest out-of-plane coordinate {planar:e}");
    assert!(same < 1e-10, "worst relative frequency difference point by point {same:e}");
    assert!(worst < 1e-10, "worst relative frequency difference at equal amplitude {worst:e}");
    assert!(planar < 1e-15, "out-of-plane coordinates reach {planar:e}");
}

/// Cost of SE(3) against SE(2) on the same planar clamped-clamped beam (30 elements, 256
/// steps, mode 1 at one thickness): one plain period, and one corrector iteration (a period
/// with the n + 1 sensitivity columns). Prints the best of 3; run by hand with `--ignored`.
#[test]
#[ignore]
fn se3_against_se2_cost() {
    let time = |m: &dyn Model, columns: Option<crate::integrate::Columns>| {
        let modes = crate::modal::linear_modes(m).unwrap();
        let scale = crate::simulate::transverse_scale(m, &modes[0].shape, 0.01);
        let q0 = m.displaced(&modes[0].shape, scale);
        let mut qbar = vec![0.0; m.ndof()];
        m.difference(m.reference(), &q0, &mut qbar);
        let period = 2.0 * std::f64::consts::PI / modes[0].omega;
        let mut shooter = Shooter::new(m, &IntegratorOptions::default());
        (0..3)
            .map(|_| {
                let t = std::time::Instant::now();
                shooter.evaluate(m.reference(), &[], &qbar, period, columns, &mut crate::integrate::Silent).unwrap();
                t.elapsed().as_secs_f64()
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (se2, se3) = (cc_model(30, "lumped"), se3_twin(30));
    for (what, columns) in [("plain period", None), ("corrector iteration", Some(crate::integrate::Columns::CORRECTOR))] {
        let (a, b) = (time(se2.as_ref(), columns), time(se3.as_ref(), columns));
        eprintln!("{what}: SE(2) {:.1} ms ({} dofs), SE(3) {:.1} ms ({} dofs), ratio {:.2}", 1e3 * a, se2.ndof(), 1e3 * b, se3.ndof(), b / a);
    }
}

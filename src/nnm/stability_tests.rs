//! Tests of the stability label: which Floquet multipliers decide it
//! ([`crate::floquet::label`]).

use crate::floquet::{ResolvedModes, floquet_vectors, label, stable};
use crate::integrate::{Columns, Silent};
use crate::job::{JobSpec, build};

/// Two orbits of the 120-element clamped-clamped NNM1 branch (`jobs/cc-nnm1-se2.json`, 256
/// steps per period), stored by the direct solver. At point 104 (59.42 Hz) the monodromy's
/// largest multiplier, |μ| = 1.0033, has a Floquet vector carried by NNM77 and NNM222 (902 and
/// 2841 times the orbit's frequency: a third of a time step per own period and less), and
/// about a hundred more lie outside the circle, all in such modes: the scheme's multipliers,
/// not the beam's, and the orbit reads stable. (Converged again at 512 steps per period the same
/// orbit has none outside; at 1024 another one, 1.0007 at 2.37 rad: docs/method.md, "Floquet
/// stability".) At point 148 (60.14 Hz, inside the 5:1 tongue with NNM3) a weaker one, |μ| =
/// 1.00045, lies in NNM3's plane, and the orbit reads unstable.
#[test]
fn only_multipliers_the_time_step_resolves_decide_stability() {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = 120;
    let model = build::model(&spec).unwrap();
    let m = model.as_ref();
    let n = m.ndof();
    let mut shooter = build::shooter(&spec, m, 1);
    let steps = shooter.options.steps_per_period;
    let modes = crate::modal::linear_modes(m).unwrap();
    let cases: [(&[u8], bool); 2] =
        [(include_bytes!("../../tests/data/cc-nnm1-se2-120-point-104.lnc"), true), (include_bytes!("../../tests/data/cc-nnm1-se2-120-point-148.lnc"), false)];
    for (bytes, expected) in cases {
        let cp = crate::store::checkpoint::decode(bytes).unwrap();
        let ev = shooter.evaluate(&cp.q_base, &[], &vec![0.0; n], cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
        let phi = shooter.monodromy(&ev).unwrap();
        let resolved = ResolvedModes::new(&modes, m.mass(), cp.period_s, steps);
        let nnm3 = ResolvedModes::new(&modes[2..3], m.mass(), cp.period_s, steps);
        let (mu, vectors) = floquet_vectors(m, &phi).unwrap();
        let modulus = |i: usize| mu[i].0.hypot(mu[i].1);
        let x = |i: usize| &vectors[i * 2 * n..(i + 1) * 2 * n];
        let outside: Vec<usize> = (0..2 * n).filter(|&i| modulus(i) > 1.0 + 1e-5).collect();
        let top = outside.iter().copied().max_by(|&a, &b| modulus(a).total_cmp(&modulus(b))).unwrap();
        let counted: Vec<usize> = outside.iter().copied().filter(|&i| resolved.share(x(i)) >= crate::floquet::RESOLVED_SHARE).collect();
        let shares: Vec<f64> = outside.iter().map(|&i| resolved.share(x(i))).collect();
        eprintln!(
            "{:.4} Hz: {} multipliers outside, the largest {:.6} with {:.3} of its energy in resolved modes; {} counted, shares {:.3}-{:.3} among the others",
            1.0 / cp.period_s,
            outside.len(),
            modulus(top),
            resolved.share(x(top)),
            counted.len(),
            shares.iter().copied().filter(|s| *s < 0.5).fold(1.0f64, f64::min),
            shares.iter().copied().filter(|s| *s < 0.5).fold(0.0f64, f64::max)
        );
        assert!(!stable(&mu, 0, 1e-5), "every multiplier counted, the orbit reads unstable");
        // no Floquet vector is split between resolved and unresolved modes
        assert!(shares.iter().all(|&s| !(0.1..=0.9).contains(&s)), "{shares:?}");
        let flow = crate::floquet::flow_direction(m, &cp.q_base, &vec![0.0; n]).unwrap();
        let (_, read) = label(m, &phi, &resolved, &flow, 0, 1e-5).unwrap();
        assert_eq!(read, expected, "{:.4} Hz", 1.0 / cp.period_s);
        if expected {
            assert!(modulus(top) > 1.003 && resolved.share(x(top)) < 0.1, "|μ| = {:.6}", modulus(top));
            assert!(counted.is_empty());
        } else {
            let weakest = counted.iter().map(|&i| modulus(i)).fold(f64::INFINITY, f64::min);
            assert!(counted.iter().all(|&i| nnm3.share(x(i)) > 0.9), "the counted multipliers are NNM3's");
            assert!(weakest < 1.001, "a weaker instability than point 104's decides: |μ| = {weakest:.6}");
        }
    }
}

/// The orbit's own pair at +1 is left out of the test: at 240 elements round-off splits its
/// Jordan block beyond the stability tolerance. Point 61 of the clamped-clamped NNM1 branch at
/// 240 elements and 64 steps per period (56.54 Hz, traced matrix-free): its two multipliers
/// nearest +1 are NNM1's, at 1 ± 1.4e-5 (measured), and nothing else it resolves lies outside
/// the circle. (The split is round-off: along seq 40-72 of that branch it is below 1e-11 at
/// most orbits and 8e-7 to 1.4e-5 at a few; which ones changes with the order of the sums.)
#[test]
fn the_orbits_own_pair_at_plus_one_is_left_out_on_a_fine_mesh() {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = 240;
    spec.integration.steps_per_period = 64;
    let model = build::model(&spec).unwrap();
    let m = model.as_ref();
    let n = m.ndof();
    let mut shooter = build::shooter(&spec, m, 1);
    let modes = crate::modal::linear_modes(m).unwrap();
    let cp = crate::store::checkpoint::decode(include_bytes!("../../tests/data/cc-nnm1-se2-240-64-steps-point-61.lnc")).unwrap();
    let ev = shooter.evaluate(&cp.q_base, &[], &vec![0.0; n], cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
    let phi = shooter.monodromy(&ev).unwrap();
    let resolved = ResolvedModes::new(&modes, m.mass(), cp.period_s, 64);
    let (mu, vectors) = floquet_vectors(m, &phi).unwrap();
    let counted: Vec<(f64, f64)> =
        mu.iter().zip(vectors.chunks_exact(2 * n)).filter(|(_, x)| resolved.share(x) >= crate::floquet::RESOLVED_SHARE).map(|(z, _)| *z).collect();
    let mut by_distance = counted.clone();
    by_distance.sort_by(|a, b| (a.0 - 1.0).hypot(a.1).total_cmp(&(b.0 - 1.0).hypot(b.1)));
    let split = by_distance[..2].iter().map(|z| z.0.hypot(z.1)).fold(0.0f64, f64::max);
    eprintln!("the pair nearest +1: {:?}, {:?}", by_distance[0], by_distance[1]);
    assert!(split > 1.0 + 1e-5 && split < 1.0 + 1e-4, "the pair's larger modulus {split}");
    assert!(!stable(&counted, 0, 1e-5), "counted, the pair reads as an instability");
    assert!(stable(&counted, 2, 1e-5));
    let flow = crate::floquet::flow_direction(m, &cp.q_base, &vec![0.0; n]).unwrap();
    assert!(label(m, &phi, &resolved, &flow, 0, 1e-5).unwrap().1);
}

/// [`ResolvedModes::share`] on the planes of the linear modes of the 10-element clamped-clamped
/// beam (128 steps per period at its NNM1 frequency): 1 on a mode of at least 2 steps per own
/// period, 0 above, a half on an equal mix, whatever the phase.
#[test]
fn a_modes_plane_is_resolved_by_its_steps_per_period() {
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = 10;
    let model = build::model(&spec).unwrap();
    let m = model.as_ref();
    let n = m.ndof();
    let modes = crate::modal::linear_modes(m).unwrap();
    let period = 1.0 / modes[0].frequency_hz;
    let resolved = ResolvedModes::new(&modes, m.mass(), period, 128);
    // (φ/ω, 0) and (0, φ) are unit vectors of the energy norm
    let plane = |k: usize, (a, b): (f64, f64)| -> Vec<(f64, f64)> {
        let md = &modes[k];
        md.shape.iter().map(|x| (a * x / md.omega, 0.0)).chain(md.shape.iter().map(|x| (0.0, b * x))).collect()
    };
    let inside = modes.iter().rposition(|md| md.frequency_hz <= 64.0 / period).unwrap();
    assert!(inside >= 3 && inside + 1 < n, "modes 1-{} of {n} resolved", inside + 1);
    let (c, s) = (0.3f64.cos(), 0.3f64.sin());
    for k in [0, inside] {
        assert!((resolved.share(&plane(k, (c, s))) - 1.0).abs() < 1e-9, "mode {}", k + 1);
    }
    assert!(resolved.share(&plane(inside + 1, (c, s))).abs() < 1e-9, "mode {}", inside + 2);
    let half = std::f64::consts::FRAC_1_SQRT_2;
    let mix: Vec<(f64, f64)> = plane(1, (half, 0.0)).iter().zip(plane(n - 1, (0.0, half))).map(|(a, b)| (a.0 + b.0, a.1 + b.1)).collect();
    assert!((resolved.share(&mix) - 0.5).abs() < 1e-9, "{}", resolved.share(&mix));
}

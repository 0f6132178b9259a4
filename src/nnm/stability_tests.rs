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
        let (_, read) = label(m, &phi, &resolved, 0, 1e-5).unwrap();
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

//! The half-period map of an orbit that is its own half turn at T/2 ([`Model::half_turn`],
//! [`super::Shooter::half_map_apply`]): the models it holds for, the orbits it is used on, and
//! the multipliers it gives.

use super::krylov_tests::{direct_multipliers, through_the_tongue};
use super::tests::{Collect, cc_model, model_of};
use super::*;
use crate::integrate::Silent;
use crate::model::half_turned;

/// `max |a - b| / max |b|` over two slices of equal length.
fn relative(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter().zip(b).fold(0.0f64, |m, (x, y)| m.max((x - y).abs())) / scale
}

/// The half turn maps each straight beam onto itself: at a deformed configuration `q` (every
/// free dof moved), `g(S q) = s ⊙ g(q)`, `K(S q) = S K(q) S`, the same strain energy and `S M S
/// = M`, on the SE(2) and von Karman clamped-clamped beams and on the SE(3) cantilever of a
/// 10 x 5 mm section (unequal bending stiffnesses). The arch and the L-frame have none.
#[test]
fn the_half_turn_maps_each_straight_beam_onto_itself() {
    let straight: [(&str, &str); 3] = [
        ("se2 cc", include_str!("../../jobs/cc-nnm1-se2.json")),
        ("vk cc", include_str!("../../jobs/cc-nnm1-vk.json")),
        ("se3 rectangular cantilever", include_str!("../../jobs/rect-cantilever-nnm1-oop-se3.json")),
    ];
    for (name, spec) in straight {
        let m = model_of(spec, 6, |_| {});
        let n = m.ndof();
        let s = m.half_turn().unwrap_or_else(|| panic!("{name}: a straight beam has a half turn"));
        assert!(s.contains(&1.0) && s.contains(&-1.0), "{name}: {s:?}");
        let d: Vec<f64> = (0..n).map(|i| 2e-2 * (7.0 * i as f64 + 1.0).sin()).collect();
        let mut q = vec![0.0; m.config_len()];
        m.retract(m.reference(), &d, &mut q);
        let sq = half_turned(m.as_ref(), &q).unwrap();
        let w = m.half_bandwidth();
        let (mut g, mut gs) = (vec![0.0; n], vec![0.0; n]);
        let (mut k, mut ks) = (crate::linalg::BandMatrix::zeros(n, w, w), crate::linalg::BandMatrix::zeros(n, w, w));
        m.internal(&q, &mut g, Some(&mut k));
        m.internal(&sq, &mut gs, Some(&mut ks));
        let turned: Vec<f64> = g.iter().zip(&s).map(|(x, s)| s * x).collect();
        let force = relative(&gs, &turned);
        let (kd, ksd, md) = (k.to_dense(), ks.to_dense(), m.mass().to_dense());
        let conj = |a: &[f64]| (0..n * n).map(|e| s[e % n] * a[e] * s[e / n]).collect::<Vec<f64>>();
        let (stiffness, mass) = (relative(&ksd, &conj(&kd)), relative(&conj(&md), &md));
        let energy = (m.strain_energy(&sq) - m.strain_energy(&q)).abs() / m.strain_energy(&q);
        eprintln!("{name}: forces {force:e}, stiffness {stiffness:e}, mass {mass:e}, energy {energy:e}");
        assert!(force < 1e-12 && stiffness < 1e-12 && mass == 0.0 && energy < 1e-12, "{name}");
    }
    let curved: [(&str, &str); 3] = [
        ("se2 arch", include_str!("../../jobs/arch-nnm1-se2.json")),
        ("vk arch", include_str!("../../jobs/arch-nnm1-vk.json")),
        ("se3 L-frame", include_str!("../../jobs/l-frame-nnm1-se3.json")),
    ];
    for (name, spec) in curved {
        assert!(model_of(spec, 6, |_| {}).half_turn().is_none(), "{name} has no half turn");
    }
}

/// An orbit is its own half turn at T/2 only when it is: the clamped-clamped NNM1's first
/// orbit is, and the same start integrated over 0.8 of its period (not an orbit) is not; taped
/// for its monodromy, the latter is recorded over its whole period.
#[test]
fn only_an_orbit_that_is_its_own_half_turn_is_mirrored() {
    let m = cc_model(10, "lumped");
    let mut p = through_the_tongue(1);
    let mut c = Continuation::with_params(m.as_ref(), p.clone());
    let p0 = c.start(&mut Collect { points: vec![] }).unwrap().unwrap();
    let cp = &p0.checkpoint;
    let zero = vec![0.0; m.ndof()];
    let mut shooter = Shooter::new(m.as_ref(), &p.integrator);
    shooter.evaluate_taped(&cp.q_base, &zero, cp.period_s, TapeSpan::Period, &mut Silent).unwrap();
    assert!(shooter.mirrored(), "the converged orbit");
    let whole = shooter.evaluate_taped(&cp.q_base, &zero, 0.8 * cp.period_s, TapeSpan::Period, &mut Silent).unwrap();
    assert!(!shooter.mirrored(), "0.8 of a period");
    // taped for its monodromy, a start that is not its own half turn is taped over the whole
    // period again: the same residual and the same monodromy, bit for bit
    let z: Vec<f64> = (0..2 * m.ndof()).map(|i| ((i * 7) % 11) as f64 - 5.0).collect();
    let phi_z = shooter.monodromy_apply(&z, 1);
    let again = shooter.evaluate_taped(&cp.q_base, &zero, 0.8 * cp.period_s, TapeSpan::Monodromy, &mut Silent).unwrap();
    assert!(!shooter.mirrored(), "0.8 of a period, taped for its monodromy");
    assert_eq!(again.psi, whole.psi);
    assert_eq!(shooter.monodromy_apply(&z, 1), phi_z);
    // full-period shooting has no half-period map
    p.integrator.half_period = false;
    let mut whole = Shooter::new(m.as_ref(), &p.integrator);
    whole.evaluate_taped(&cp.q_base, &zero, cp.period_s, TapeSpan::Period, &mut Silent).unwrap();
    assert!(!whole.mirrored(), "full-period shooting");
}

/// On a mesh whose 2n = 114 the Arnoldi space holds (8 blocks of 24), the squared Ritz values
/// of the half-period map are the eigenvalues of the direct monodromy `R Φ_{T/2}^{-1} R
/// Φ_{T/2}` of the same orbit: along the cc NNM1 backbone (seq 1-13, before its 5:1 tongue)
/// most are reported (at least 80 of the 114: those whose residual, doubled by the squaring,
/// is below 1e-6), each within 1e-6 of a direct one, a tenth of the stability tolerance. Both
/// rest on the orbit's closure to the corrector's tolerance (1e-8), the direct one on `v(T/2)
/// = 0`, the half map on `x(T/2) = S x(0)`: measured 3e-9 at seq 1, growing to 1.5e-7 at seq
/// 12 as the branch nears the tongue, where the multipliers move more with the orbit. (The labels through the tongue:
/// [`super::krylov_tests::matrix_free_stability_labels_agree_through_a_tongue`].)
#[test]
fn the_half_period_map_squared_gives_the_monodromy_multipliers() {
    let m = cc_model(20, "lumped");
    let mut c = Continuation::with_params(m.as_ref(), through_the_tongue(14));
    let mut sink = Collect { points: vec![] };
    c.run(None, 0, &mut sink).unwrap();
    assert!(c.krylov.half_maps >= 10, "{} of {} points by the half-period map", c.krylov.half_maps, sink.points.len());
    for k in sink.points.iter().skip(1) {
        let cp = &k.checkpoint;
        let direct = direct_multipliers(&mut c.shooter, m.as_ref(), cp);
        let nearest = |z: &[f64; 2]| direct.iter().map(|d| (d.0 - z[0]).hypot(d.1 - z[1])).fold(f64::INFINITY, f64::min);
        let worst = k.multipliers[2..].iter().map(nearest).fold(0.0f64, f64::max);
        eprintln!("seq {}: {} multipliers, within {worst:e} of the direct ones", k.seq, k.multipliers.len());
        assert!(k.multipliers.len() >= 80, "seq {}: {} multipliers", k.seq, k.multipliers.len());
        assert!(worst < 1e-6, "seq {}: a multiplier {worst:e} from the direct ones", k.seq);
        assert!(k.stable && crate::floquet::stable(&direct, 0, 1e-5), "seq {}: the backbone is stable", k.seq);
    }
}

/// The full-period residual a half tape implies for an orbit that is its own half turn (one
/// sweep of `R S Φ_{T/2} S R`, [`Shooter::whole_period_residual`]) is the direct evaluation's
/// (`Φ_{T/2}^{-1}` from all columns, [`Shooter::monodromy_and_residual`]) along the cc NNM1
/// backbone at 20 elements: measured to 1e-10 relative, the share of the gap `x(T/2) - S
/// x(0)`. The residual measured on an integrated second half is a different number: 1e-11 to
/// 1.2e-9 on the same orbits (7 to 90 times the implied one at seq 0-3, the same at seq 4-5;
/// what makes the difference is not established), below the corrector's tolerance all the
/// same.
#[test]
fn a_half_tape_implies_the_whole_period_residual() {
    let m = cc_model(20, "lumped");
    let p = through_the_tongue(6);
    let mut c = Continuation::with_params(m.as_ref(), p.clone());
    let mut sink = Collect { points: vec![] };
    c.run(None, 0, &mut sink).unwrap();
    let mut shooter = Shooter::new(m.as_ref(), &p.integrator);
    let zero = vec![0.0; m.ndof()];
    for k in &sink.points {
        let cp = &k.checkpoint;
        let ev = shooter.evaluate_taped(&cp.q_base, &zero, cp.period_s, TapeSpan::Monodromy, &mut Silent).unwrap();
        assert!(shooter.mirrored(), "seq {}", k.seq);
        let implied = shooter.whole_period_residual(&ev, cp.period_s);
        let ev = shooter.evaluate_taped(&cp.q_base, &zero, cp.period_s, TapeSpan::Period, &mut Silent).unwrap();
        let integrated = shooter.whole_period_residual(&ev, cp.period_s);
        let ev = shooter.evaluate(&cp.q_base, &[], &zero, cp.period_s, Some(crate::integrate::Columns::ALL), &mut Silent).unwrap();
        let direct = shooter.monodromy_and_residual(&ev, cp.period_s).unwrap().1.unwrap();
        eprintln!("seq {}: implied {implied:e}, direct {direct:e}, integrated {integrated:e}", k.seq);
        assert!((implied / direct - 1.0).abs() < 1e-6, "seq {}: implied {implied:e}, direct {direct:e}", k.seq);
        assert!(integrated < p.continuation.tolerance, "seq {}: integrated {integrated:e}", k.seq);
    }
}

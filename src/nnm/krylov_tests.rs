//! Tests of matrix-free shooting: directional derivatives against the direct sensitivity
//! columns, and branches traced by either linear solver.

use super::tests::{Collect, assert_resume_is_bit_identical, cc_model, se3_twin, small_params};
use super::*;
use crate::integrate::{Columns, Silent};
use crate::model::Model;

/// All 2n multipliers of the orbit of checkpoint `cp` (from rest) by the direct solver: its
/// full evaluation's monodromy and the eigenvalues of that.
pub(super) fn direct_multipliers(shooter: &mut Shooter<'_>, m: &dyn Model, cp: &Checkpoint) -> Vec<(f64, f64)> {
    let ev = shooter.evaluate(&cp.q_base, &[], &vec![0.0; m.ndof()], cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
    crate::floquet::multipliers(m, &shooter.monodromy(&ev).unwrap()).unwrap()
}

/// The direct solver's stability label of the orbit of checkpoint `cp` (from rest):
/// [`crate::floquet::label`] of its full monodromy, counting the multipliers the time step
/// resolves.
pub(super) fn direct_stable(shooter: &mut Shooter<'_>, m: &dyn Model, cp: &Checkpoint) -> bool {
    let ev = shooter.evaluate(&cp.q_base, &[], &vec![0.0; m.ndof()], cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
    let modes = crate::modal::linear_modes(m).unwrap();
    let resolved = crate::floquet::ResolvedModes::new(&modes, m.mass(), cp.period_s, shooter.options.steps_per_period);
    let flow = crate::floquet::flow_direction(m, &cp.q_base, &vec![0.0; m.ndof()]).unwrap();
    crate::floquet::label(m, &shooter.monodromy(&ev).unwrap(), &resolved, &flow, 0, 1e-5).unwrap().1
}

/// A start `q̄` away from any orbit: bending mode 1 at `a` thicknesses plus, on SE(3), the
/// first out-of-plane mode at a third of it.
fn displaced(m: &dyn Model, a: f64) -> Vec<f64> {
    let modes = crate::modal::linear_modes(m).unwrap();
    let mut qbar = vec![0.0; m.ndof()];
    for (kind, amplitude) in [(crate::modal::ModeKind::Bending, 0.01 * a), (crate::modal::ModeKind::BendingOutOfPlane, 0.003 * a)] {
        let Some(mode) = modes.iter().find(|md| md.kind == kind) else { continue };
        let scale = crate::simulate::transverse_scale(m, &mode.shape, amplitude);
        qbar.iter_mut().zip(&mode.shape).for_each(|(q, p)| *q += scale * p);
    }
    qbar
}

/// The Jacobian-vector products of a taped evaluation are the direct Jacobian's columns (unit
/// directions: the same arithmetic lane for lane) and its products with a dense direction,
/// for full- and half-period shooting on SE(2) and SE(3); the taped residual is the direct one.
#[test]
fn jacobian_vector_products_match_the_direct_columns() {
    for m in [cc_model(6, "lumped"), se3_twin(4)] {
        let n = m.ndof();
        let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
        let qbar = displaced(m.as_ref(), 1.0);
        let period = 2.0 * std::f64::consts::PI / modes[0].omega;
        for half_period in [false, true] {
            let options = IntegratorOptions { steps_per_period: 40, half_period, ..IntegratorOptions::default() };
            let mut shooter = Shooter::new(m.as_ref(), &options);
            let direct = shooter.evaluate(m.reference(), &[], &qbar, period, Some(Columns::CORRECTOR), &mut Silent).unwrap();
            let jac = direct.jacobian.as_ref().unwrap();
            let rows = direct.psi.len();
            let taped = shooter.evaluate_taped(m.reference(), &qbar, period, TapeSpan::Shooting, &mut Silent).unwrap();
            assert_eq!(taped.psi, direct.psi, "the taped residual is the direct one, bit for bit");
            let mut op = shooter.operator(&taped, &qbar);
            let scale = jac.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let mut unit = vec![0.0; n];
            let mut worst = 0.0f64;
            for j in (0..n).step_by(3).chain([n - 1]) {
                unit.fill(0.0);
                unit[j] = 1.0;
                let col = shooter.jvp(&mut op, &unit, 0.0);
                worst = worst.max(col.iter().zip(&jac[j * rows..(j + 1) * rows]).fold(0.0, |a, (x, y)| a.max((x - y).abs())));
            }
            unit.fill(0.0);
            let col = shooter.jvp(&mut op, &unit, 1.0);
            let period_err = col.iter().zip(&jac[n * rows..]).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            // a dense direction against the dense product J d
            let d: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 / 500.0 - 1.0).collect();
            let dt = 1e-3 * period;
            let jd: Vec<f64> = (0..rows).map(|i| (0..n).map(|j| jac[j * rows + i] * d[j]).sum::<f64>() + jac[n * rows + i] * dt).collect();
            let prod = shooter.jvp(&mut op, &d, dt);
            // the sums cancel: measured against what round-off scales with, |J| |d|
            let size = (0..rows).map(|i| (0..n).map(|j| (jac[j * rows + i] * d[j]).abs()).sum::<f64>()).fold(0.0f64, f64::max);
            let dense_err = prod.iter().zip(&jd).fold(0.0f64, |a, (x, y)| a.max((x - y).abs())) / size;
            eprintln!("{n} dofs, half {half_period}: unit columns {:e}, period {period_err:e}, dense {dense_err:e} (of {scale:e})", worst / scale);
            assert!(worst <= 1e-14 * scale, "{n} dofs: unit columns differ by {worst:e} of {scale:e}");
            assert!(period_err <= 1e-14 * jac[n * rows..].iter().fold(0.0f64, |a, v| a.max(v.abs())), "period column differs by {period_err:e}");
            // (the recursion's round-off over the steps: measured 8e-12 on SE(2), full period)
            assert!(dense_err < 1e-10, "{n} dofs: J d differs by {dense_err:e}");
        }
    }
}

fn krylov(mut p: Params) -> Params {
    p.integrator.linear_solver = LinearSolver::Krylov;
    p
}

/// A short clamped-clamped NNM1 branch (10 elements, 10 points) traced matrix-free, full- and
/// half-period, and every one of its steps taken again by the direct solver from the same
/// checkpoint: the same stability labels, and frequencies to 1e-9 relative where both took the
/// same corrector iterations. Where a residual lands next to the tolerance (1e-8) one solver may
/// stop an iteration before the other, and the two orbits then differ by what that tolerance
/// allows (measured 5e-9 in frequency): those points are held to 1e-8. (The direct solver does
/// not trace its own branch here: a different count changes the next step.)
#[test]
fn a_branch_traced_by_either_solver_agrees() {
    let m = cc_model(10, "lumped");
    for half_period in [false, true] {
        let params = |solver: LinearSolver| {
            let mut p = small_params(10);
            p.integrator.half_period = half_period;
            p.integrator.linear_solver = solver;
            p
        };
        let mut matrix_free = Collect { points: vec![] };
        let mut c = Continuation::with_params(m.as_ref(), params(LinearSolver::Krylov));
        c.run(None, 0, &mut matrix_free).unwrap();
        assert!(c.krylov.solves >= 9, "{} GMRES solves", c.krylov.solves);
        let mut direct = Continuation::with_params(m.as_ref(), params(LinearSolver::Direct));
        let mut sink = Collect { points: vec![] };
        let (mut worst, mut worst_differing, mut counts_differ) = (0.0f64, 0.0f64, 0);
        for pair in matrix_free.points.windows(2) {
            let d = direct.step_from(&pair[0].checkpoint, &mut sink).unwrap().point();
            let k = &pair[1];
            assert_eq!(d.stable, k.stable, "seq {}", k.seq);
            let diff = (d.frequency_hz - k.frequency_hz).abs() / d.frequency_hz;
            if d.iterations == k.iterations {
                worst = worst.max(diff);
            } else {
                counts_differ += 1;
                worst_differing = worst_differing.max(diff);
            }
        }
        let last = matrix_free.points.last().unwrap();
        eprintln!(
            "half {half_period}: {} points to {:.2} thicknesses, {} solves of {:.1} directions, frequencies within {worst:e}, {counts_differ} iteration counts differ (within {worst_differing:e})",
            matrix_free.points.len(),
            last.probes[0][0],
            c.krylov.solves,
            c.krylov.directions as f64 / c.krylov.solves as f64
        );
        // Full-period shooting's bordered system has 2n + 1 rows for n + 1 unknowns: away from
        // an orbit it is inconsistent, and the preconditioned GMRES solution (an oblique
        // projection) differs from the direct least-squares one by the part of the residual
        // outside the Jacobian's range. Both iterations converge, to orbits within the
        // corrector's tolerance (1e-8) of each other (measured 5.2e-9 in frequency, whatever
        // the forcing term). The half-period system is square: the same Newton steps.
        let limit = if half_period { 1e-9 } else { 1e-8 };
        assert!(worst < limit, "frequencies differ by {worst:e} relative");
        assert!(worst_differing < 1e-8, "frequencies of points with different iteration counts differ by {worst_differing:e}");
        assert!(counts_differ <= 3, "{counts_differ} of 9 steps took different iteration counts");
    }
}

/// A branch traced matrix-free and resumed from a stored checkpoint is bit-identical to an
/// uninterrupted one: the preconditioner is recomputed from the checkpoint.
#[test]
fn krylov_resume_is_bit_identical() {
    assert_resume_is_bit_identical(|n| krylov(small_params(n)), 4, 8);
}

/// A matrix-free point's tangent (GMRES on the bordered system) and multipliers (block
/// Arnoldi) against those of the direct full evaluation of the same orbit, on a mesh whose
/// 2n = 114 exceeds the Arnoldi space (96): the tangents agree to the GMRES tolerance's
/// effect, and every reported multiplier lies within its residual bound of a direct one.
#[test]
fn matrix_free_tangent_and_multipliers_match_the_direct_ones() {
    let m = cc_model(20, "lumped");
    for half_period in [false, true] {
        let mut p = krylov(small_params(4));
        p.integrator.half_period = half_period;
        let mut c = Continuation::with_params(m.as_ref(), p);
        let mut sink = Collect { points: vec![] };
        c.run(None, 0, &mut sink).unwrap();
        assert_eq!(c.krylov.finished, 3, "points 1-3 are finished matrix-free");
        for pair in sink.points.windows(2) {
            let (prev, p) = (&pair[0], &pair[1]);
            assert!(p.checkpoint.preconditioner.is_some(), "seq {} names its preconditioner", p.seq);
            let cp = &p.checkpoint;
            let ev = c.shooter.evaluate(&cp.q_base, &[], &vec![0.0; m.ndof()], cp.period_s, Some(Columns::ALL), &mut Silent).unwrap();
            let tangent = c.branch_tangent(ev.jacobian.as_ref().unwrap(), &[], &prev.checkpoint.tangent, cp.period_scale_s);
            let dt = tangent.iter().zip(&cp.tangent).fold(0.0f64, |a, (x, y)| a.max((x - y).abs()));
            let direct = crate::floquet::multipliers(m.as_ref(), &c.shooter.monodromy(&ev).unwrap()).unwrap();
            let nearest = |z: &[f64; 2]| direct.iter().map(|d| (d.0 - z[0]).hypot(d.1 - z[1])).fold(f64::INFINITY, f64::min);
            let worst = p.multipliers[2..].iter().map(nearest).fold(0.0f64, f64::max);
            let own = p.multipliers[..2].iter().map(nearest).fold(0.0f64, f64::max);
            eprintln!(
                "half {half_period} seq {}: tangent within {dt:e}, {} multipliers within {worst:e} of direct ones (the orbit's pair {own:e})",
                p.seq,
                p.multipliers.len()
            );
            assert!(dt < 1e-7, "seq {}: tangents differ by {dt:e}", p.seq);
            assert!(p.multipliers.len() >= 20, "seq {}: only {} multipliers found", p.seq, p.multipliers.len());
            assert!(worst < 1e-6, "seq {}: a multiplier is {worst:e} from the direct ones", p.seq);
            assert!(own < 1e-3, "seq {}: the pair at +1 is {own:e} from the direct one", p.seq);
            assert_eq!(p.stable, direct_stable(&mut c.shooter, m.as_ref(), cp), "seq {}", p.seq);
        }
    }
}

/// Points of the 20-element branches into the 5:1 tongue with NNM3 ([`through_the_tongue`]),
/// and the first seq compared: the direct solver reads the orbits from seq 81 to 142 unstable,
/// NNM3's pair off +1 (at 64 steps per period, 12.8 steps per NNM3 period).
const TONGUE_POINTS: usize = 100;
const TONGUE_FROM: u64 = 76;

/// The matrix-free parameters of the 20-element branches through the 5:1 tongue: `points`
/// points in steps of 0.2, half periods.
pub(super) fn through_the_tongue(points: usize) -> Params {
    let mut p = krylov(small_params(points));
    p.continuation.initial_step = 0.2;
    p.continuation.max_step = 0.2;
    p.integrator.half_period = true;
    p
}

/// The clamped-clamped NNM1 branch of 20 elements into its 5:1 tongue with NNM3 traced
/// matrix-free, and every step taken again by the direct solver from the same checkpoint:
/// the stability labels agree, the unstable orbits inside the tongue included (NNM3's pair
/// off +1 from seq 81), and so do the orbits from seq 46 whose monodromy has a Krein collision
/// of NNM15 with NNM35 (|μ| up to 1.035), modes of fewer than one time step per own period:
/// the scheme's multipliers, which do not count ([`crate::floquet::label`]). Here 2n = 114
/// is below the Arnoldi space (192): the space is exhausted and the Ritz values are the
/// eigenvalues, so this checks the matrix-free finishing, the renewals and the rule for the
/// orbit's pair at +1 through a tongue, not Arnoldi's reach on a finer mesh (docs/method.md).
#[test]
fn matrix_free_stability_labels_agree_through_a_tongue() {
    let m = cc_model(20, "lumped");
    let mut p = through_the_tongue(TONGUE_POINTS);
    let mut c = Continuation::with_params(m.as_ref(), p.clone());
    let mut sink = Collect { points: vec![] };
    c.run(None, 0, &mut sink).unwrap();
    p.integrator.linear_solver = LinearSolver::Direct;
    let mut direct = Continuation::with_params(m.as_ref(), p);
    let mut scratch = Collect { points: vec![] };
    let (mut unstable, mut agree, mut scheme_only) = (0, 0, 0);
    for pair in sink.points.windows(2) {
        let d = direct.step_from(&pair[0].checkpoint, &mut scratch).unwrap().point();
        let k = &pair[1];
        if !d.stable {
            unstable += 1;
            let top = |mu: &[[f64; 2]]| mu.iter().map(|z| z[0].hypot(z[1])).fold(0.0f64, f64::max);
            let cp = &k.checkpoint;
            let at_k = direct_multipliers(&mut c.shooter, m.as_ref(), cp);
            let at_k: Vec<[f64; 2]> = at_k.iter().map(|z| [z.0, z.1]).collect();
            eprintln!(
                "seq {}: {:.3} Hz (direct {:.3}, iterations {} {}) unstable, largest |μ| direct {:.6} krylov {:.6}, direct at the krylov orbit {:.6}",
                k.seq,
                k.frequency_hz,
                d.frequency_hz,
                d.iterations,
                k.iterations,
                top(&d.multipliers),
                top(&k.multipliers),
                top(&at_k)
            );
        }
        let top = d.multipliers.iter().map(|z| z[0].hypot(z[1])).fold(0.0f64, f64::max);
        scheme_only += usize::from(d.stable && top > 1.01);
        agree += usize::from(d.stable == k.stable);
        assert_eq!(d.stable, k.stable, "seq {} at {:.3} Hz", k.seq, k.frequency_hz);
    }
    eprintln!(
        "{} points to {:.2} thicknesses, {unstable} unstable, {scheme_only} stable with a multiplier of the scheme above 1.01, {agree} labels agree; {} renewed",
        sink.points.len(),
        sink.points.last().unwrap().probes[0][0],
        c.krylov.renewed
    );
    assert!(unstable >= 10, "the branch met {unstable} unstable points");
    assert!(scheme_only >= 5, "{scheme_only} orbits stable by the resolved multipliers alone");
}

/// An unstable orbit whose multipliers Arnoldi does not resolve reads unstable: the 20-element
/// cc NNM1 branch into its 5:1 tongue traced matrix-free with 4 Arnoldi blocks on the whole
/// period's Φ (96 vectors of 2n = 114). Where a stable reading would rest on what the space has
/// not resolved, the point is finished with the full monodromy, and every label from seq 76
/// on, the unstable orbits of the tongue included, is the direct one at the same orbit (the 8
/// blocks of the default hold the whole space here:
/// [`matrix_free_stability_labels_agree_through_a_tongue`]). Resumed from a stored checkpoint
/// before them, the branch through the fallbacks is the same bits.
#[test]
fn an_unstable_orbit_arnoldi_does_not_resolve_reads_unstable() {
    unresolved_orbits_read_unstable(4, true);
}

/// The same on the half-period map (these orbits are their own half turn at T/2) with 3
/// blocks, 72 vectors: the unresolved readings fall back and every label from seq 76 on is the
/// direct one.
#[test]
fn an_unstable_orbit_the_half_period_map_does_not_resolve_reads_unstable() {
    unresolved_orbits_read_unstable(3, false);
}

fn unresolved_orbits_read_unstable(blocks: usize, whole_period: bool) {
    let m = cc_model(20, "lumped");
    let p = through_the_tongue(TONGUE_POINTS);
    let mut c = Continuation::with_params(m.as_ref(), p.clone());
    c.krylov.arnoldi_blocks = Some(blocks);
    c.krylov.whole_period_arnoldi = whole_period;
    let mut sink = Collect { points: vec![] };
    c.run(None, 0, &mut sink).unwrap();
    let mut unstable = 0;
    for k in sink.points.iter().filter(|k| k.seq >= TONGUE_FROM) {
        let cp = &k.checkpoint;
        let direct = direct_multipliers(&mut c.shooter, m.as_ref(), cp);
        let stable = direct_stable(&mut c.shooter, m.as_ref(), cp);
        let top = direct.iter().map(|z| z.0.hypot(z.1)).fold(0.0f64, f64::max);
        eprintln!(
            "seq {}: {:.3} Hz, direct largest |μ| {top:.6}, krylov {} ({} multipliers)",
            k.seq,
            k.frequency_hz,
            if k.stable { "stable" } else { "unstable" },
            k.multipliers.len()
        );
        unstable += usize::from(!stable);
        assert_eq!(k.stable, stable, "seq {}: largest |μ| {top:.6}", k.seq);
    }
    eprintln!("{} fallbacks, {} finished matrix-free, {} renewed", c.krylov.fallbacks, c.krylov.finished, c.krylov.renewed);
    assert!(unstable >= 10, "{unstable} unstable orbits from seq {TONGUE_FROM}");
    assert!(c.krylov.fallbacks >= 3, "{} fallbacks", c.krylov.fallbacks);
    let split = TONGUE_FROM as usize;
    let cp = crate::store::checkpoint::decode(&crate::store::checkpoint::encode(&sink.points[split - 1].checkpoint)).unwrap();
    assert_eq!(c.krylov.half_maps > 0, !whole_period, "{} points by the half-period map", c.krylov.half_maps);
    let mut resumed = Continuation::with_params(m.as_ref(), p);
    resumed.krylov.arnoldi_blocks = Some(blocks);
    resumed.krylov.whole_period_arnoldi = whole_period;
    let mut rest = Collect { points: vec![] };
    resumed.run(Some(cp), split, &mut rest).unwrap();
    assert!(resumed.krylov.fallbacks >= 3, "{} fallbacks after the resume", resumed.krylov.fallbacks);
    assert_eq!(rest.points.len(), sink.points.len() - split);
    for (a, b) in rest.points.iter().zip(&sink.points[split..]) {
        assert_eq!(crate::store::checkpoint::encode(&a.checkpoint), crate::store::checkpoint::encode(&b.checkpoint), "seq {}", a.seq);
        assert_eq!(a, b, "seq {}", a.seq);
    }
}

/// A tongue jump matrix-free: clamped-clamped NNM1 at 120 elements (`jobs/cc-nnm1-se2.json`
/// with 120 elements), from the direct run's stored point 430 at 114.97 Hz, whose step enters
/// the 7:1 tongue with NNM5. The jump's first guess (+2 % of the main amplitude, 1.7 Hz on) is
/// far from the orbit whose Jacobian preconditions GMRES: its first solve takes 95 directions
/// (measured), the deflated ones after it 33 to 48, and the point renews the preconditioner.
/// With solves cut at 50 directions the first stalls far above its tolerance, and the
/// corrector replaces the preconditioner by an iterate's own Jacobian. Both land where the
/// direct solver does, at 116.6531 Hz.
#[test]
fn a_matrix_free_tongue_jump_lands_where_the_direct_one_does() {
    let mut spec = crate::job::JobSpec::from_json(include_str!("../../jobs/cc-nnm1-se2.json")).unwrap();
    spec.beam.elements = 120;
    let model = crate::job::build::model(&spec).unwrap();
    let cp = crate::store::checkpoint::decode(include_bytes!("../../tests/data/cc-nnm1-se2-120-point-430.lnc")).unwrap();
    let mut params = crate::job::build::params(&spec, 1);
    params.integrator.linear_solver = LinearSolver::Krylov;
    for max_directions in [None, Some(50)] {
        let mut c = Continuation::with_params(model.as_ref(), params.clone());
        c.krylov.max_directions = max_directions;
        let landed = match c.step_from(&cp, &mut Collect { points: vec![] }).unwrap() {
            Step::Point(p) => *p,
            Step::Stop(stop) => panic!("the step stopped: {stop:?}"),
        };
        let k = &c.krylov;
        eprintln!(
            "{max_directions:?}: {:.10} Hz, {:?}, {} solves of {} directions, {} replaced, {} renewed",
            landed.frequency_hz,
            landed.jump_label(),
            k.solves,
            k.directions,
            k.replaced,
            k.renewed
        );
        assert_eq!(landed.jump_label().as_deref(), Some("7:1 with NNM5"));
        assert!((landed.frequency_hz / 116.65312663365 - 1.0).abs() < 1e-9, "{} Hz", landed.frequency_hz);
        assert!(k.renewed >= 1, "{} renewed", k.renewed);
        if max_directions.is_some() {
            assert!(k.replaced >= 1, "{} replaced", k.replaced);
        }
    }
}

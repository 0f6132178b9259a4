//! Tests of the integrator: derivatives against finite differences, order of accuracy, energy,
//! reversibility, the linear monodromy.

use super::*;
use crate::beam::{BeamParams, Geometry, MassKind, SeBeam, SectionInertia, SectionStiffness, Support};
use crate::job::{JobSpec, build};
use crate::linalg::dense::eigenvalues;
use crate::model::Model;
use crate::statics::{EndLoad, solve_end_load};

fn beam(ne: usize, start: Support, end: Support) -> SeBeam {
    let e = 2.1e11;
    let (a, i) = (1e-4, 1e-4 * 1e-4 / 12.0);
    SeBeam::new(BeamParams {
        geometry: Geometry::straight(1.0, ne),
        start,
        end,
        stiffness: SectionStiffness { ea: e * a, gas: 5.0 / 6.0 * e / 2.6 * a, ei: e * i },
        inertia: SectionInertia { rho_a: 7850.0 * a, rho_i: 7850.0 * i },
        mass: MassKind::Lumped,
    })
}

fn spec_model(path_text: &str) -> Box<dyn Model> {
    build::model(&JobSpec::from_json(path_text).unwrap()).unwrap()
}

/// A cantilever bent by a tip load to a tip rotation of 1.12 rad, as base configuration.
fn bent_cantilever(ne: usize) -> (SeBeam, Vec<f64>) {
    let b = beam(ne, Support::Clamped, Support::Free);
    let sol = solve_end_load(&b, EndLoad { force_n: [0.0, -4.0 * b.stiffness.ei], moment_nm: 0.0 }, 8).unwrap();
    assert!(sol.q[3 * ne + 2].abs() > 1.0);
    (b, sol.q)
}

/// The sensitivity columns are the derivatives of the discrete flow: central differences of
/// `(q(T), v(T))` with respect to q̄, v(0) and T, on a deformed cantilever with tip rotation
/// > 1 rad and non-zero velocities.
#[test]
fn sensitivities_match_central_differences_of_the_discrete_flow() {
    let (b, qbase) = bent_cantilever(4);
    // released from the bent shape the stiff modes ring: a short step keeps Newton in its basin
    check_sensitivities(&b, &qbase, 1e-3, 0.8, 0.002, 40);
}

/// ρ∞ < 1 runs the recursion's general branch (A ≠ V̇). The columns match differences of the
/// flow only to ~7e-6 at ε = 1e-2, and the discrepancy grows as ε shrinks (1.7e-5 at 1e-3):
/// it is the flow's round-off, not a missing term (a wrong term gives an error that does not
/// depend on ε). At ρ∞ < 1 generalised-α overshoots the velocity of an unresolved stiff mode
/// by O(ωh) (a one-dof oscillator at ωh = 2000, ρ∞ = 0.8 reaches 40 ωq₀; at ρ∞ = 1 it stays
/// ≤ ωq₀), and that velocity carries the round-off of every step's Newton into q and v.
#[test]
fn sensitivities_match_central_differences_with_numerical_dissipation() {
    // (the 2-element linear case is not checked at ρ∞ < 1: there the overshoot sends the
    // mandated predictor x⁰ = h v_n (ωh)²-far from the step's solution on the group, and the
    // step Newton fails, cleanly, with an error; jobs require ρ∞ = 1)
    let (b, qbase) = bent_cantilever(4);
    let coarse = check_sensitivities_at(&b, &qbase, 1e-3, 0.8, 0.002, 40, 0.8, 1e-2);
    let fine = check_sensitivities_at(&b, &qbase, 1e-3, 0.8, 0.002, 40, 0.8, 1e-3);
    assert!(coarse < 1e-5, "worst relative error {coarse:e} at ε = 1e-2");
    // a wrong term would give a ratio of 1
    assert!(fine > 2.0 * coarse, "the discrepancy should be round-off, growing as ε shrinks: {fine:e} at 1e-3, {coarse:e} at 1e-2");
}

#[test]
fn sensitivities_match_central_differences_in_the_linear_regime() {
    let b = beam(2, Support::Clamped, Support::Free);
    check_sensitivities(&b, b.reference(), 1e-6, 1e-4, 0.02, 10);
}

fn check_sensitivities(b: &dyn Model, qbase: &[f64], qamp: f64, vamp: f64, period: f64, steps: usize) {
    let worst = check_sensitivities_at(b, qbase, qamp, vamp, period, steps, 1.0, 1e-2);
    assert!(worst < 1e-6, "worst relative sensitivity error {worst:e}");
}

/// Worst relative difference between the sensitivity columns and fourth-order central
/// differences of the flow (ε = 1e-6 on q̄, `eps_v` on v(0), 1e-7 on T).
#[allow(clippy::too_many_arguments)]
fn check_sensitivities_at(b: &dyn Model, qbase: &[f64], qamp: f64, vamp: f64, period: f64, steps: usize, rho: f64, eps_v: f64) -> f64 {
    check_sensitivities_tol(b, qbase, qamp, vamp, period, steps, rho, eps_v, 1e-14)
}

/// [`check_sensitivities_at`] with the step Newton's `rel_tol` (the flow must be converged
/// well below ε; the SE(3) flow's round-off stalls Newton at 1.4e-14).
#[allow(clippy::too_many_arguments)]
fn check_sensitivities_tol(b: &dyn Model, qbase: &[f64], qamp: f64, vamp: f64, period: f64, steps: usize, rho: f64, eps_v: f64, rel_tol: f64) -> f64 {
    let n = b.ndof();
    let qbar: Vec<f64> = (0..n).map(|i| qamp * ((i as f64) * 0.7).sin()).collect();
    // rotations fast, translations slow (their stiff modes would ring)
    let roles = b.dof_roles();
    let v0: Vec<f64> = (0..n).map(|i| vamp * if roles[i].is_translation() { 0.06 } else { 1.0 } * ((i as f64) * 1.1).cos()).collect();
    // ρ∞ = 1 runs the recursion's trapezoidal branch (A = V̇), ρ∞ < 1 the general one
    let flow = |rho: f64, qbar: &[f64], v0: &[f64], t: f64, sens: Option<(Columns, &[f64])>| {
        let mut q0 = vec![0.0; b.config_len()];
        b.retract(qbase, qbar, &mut q0);
        let mut st = Stepper::new(b, rho);
        st.control.rel_tol = rel_tol;
        integrate(&mut st, &q0, v0, t, steps, sens, &mut Silent).unwrap()
    };
    {
        let orbit = flow(rho, &qbar, &v0, period, Some((Columns::ALL, &qbar)));
        let s = orbit.sensitivity.unwrap();
        let m = s.m;
        assert_eq!(m, 2 * n + 1);
        let mut worst = 0.0f64;
        for j in 0..m {
            // a velocity perturbation moves q by only h·ε: larger ε keeps FD above Newton round-off
            let eps = if j == 2 * n {
                1e-7
            } else if j >= n {
                eps_v
            } else {
                1e-6
            };
            let run = |sign: f64| {
                let (mut qb, mut vv, mut t) = (qbar.clone(), v0.clone(), period);
                if j < n {
                    qb[j] += sign * eps;
                } else if j < 2 * n {
                    vv[j - n] += sign * eps;
                } else {
                    t += sign * eps;
                }
                flow(rho, &qb, &vv, t, None).end
            };
            // fourth-order central differences: O(ε⁴) truncation lets ε be large enough to keep
            // the flow's round-off (amplified by stiff modes) out of the quotient
            let ends: Vec<State> = [1.0, -1.0, 2.0, -2.0].iter().map(|&k| run(k)).collect();
            let dqs: Vec<Vec<f64>> = ends
                .iter()
                .map(|e| {
                    let mut d = vec![0.0; n];
                    b.difference(&orbit.end.q, &e.q, &mut d);
                    d
                })
                .collect();
            let stencil = |f: &dyn Fn(usize) -> f64| (8.0 * (f(0) - f(1)) - (f(2) - f(3))) / (12.0 * eps);
            let col_q = &s.q[j * n..(j + 1) * n];
            let col_v = &s.v[j * n..(j + 1) * n];
            let (mut err, mut scale) = (0.0f64, 0.0f64);
            for i in 0..n {
                let fq = stencil(&|k| dqs[k][i]);
                let fv = stencil(&|k| ends[k].v[i]);
                err = err.max((fq - col_q[i]).abs()).max((fv - col_v[i]).abs() * period);
                scale = scale.max(col_q[i].abs()).max(col_v[i].abs() * period);
            }
            let rel = err / scale;
            worst = worst.max(rel);
        }
        worst
    }
}

/// A 3-element SE(3) cantilever, 10 mm x 10 mm, on the helix of constant strain
/// `d = l [1, 0, 0, κ]`, `κ = (1.0, 0.8, 1.2)` rad/m (twist and both curvatures, tip rotation
/// 1.7 rad): the SE(3) analogue of the bent cantilever, stressed in bending and torsion only.
fn helical_se3_cantilever(ne: usize) -> (crate::beam::se3_beam::Se3Beam, Vec<f64>) {
    use crate::lie::LieGroup;
    use crate::lie::se3::{Se3, Vec6};
    let mut spec = JobSpec::from_json(include_str!("../../jobs/cantilever-nnm1-se2.json")).unwrap();
    spec.model.kind = crate::job::spec::ModelKind::Se3;
    spec.beam.elements = ne;
    (spec.beam.section.width_m, spec.beam.section.height_m) = (Some(0.01), Some(0.01));
    spec.validate().unwrap();
    let b = build::se3_beam(&spec).unwrap();
    let l = 1.0 / ne as f64;
    let step = Se3::exp(&Vec6::new(l, 0.0, 0.0, l, 0.8 * l, 1.2 * l));
    let mut q = b.reference().to_vec();
    for k in 1..=ne {
        let h = b.node_frame(&q, k - 1).compose(&step);
        b.set_node_frame(&mut q, k, &h);
    }
    (b, q)
}

/// The SE(3) columns (6x6 nodal blocks, gyroscopic derivative, geometric stiffness) are the
/// derivatives of its discrete flow: the helical cantilever moving in all six components.
/// The velocity columns need ε = 5e-2 (measured 1.5e-7); at 1e-3 the worst is 1.4e-5 and it
/// grows as 1/ε, the flow's round-off, not a missing term (whose error would not depend on ε).
#[test]
fn se3_sensitivities_match_central_differences_of_the_discrete_flow() {
    let (b, qbase) = helical_se3_cantilever(3);
    let coarse = check_sensitivities_tol(&b, &qbase, 1e-3, 0.8, 0.002, 40, 1.0, 5e-2, 5e-14);
    let fine = check_sensitivities_tol(&b, &qbase, 1e-3, 0.8, 0.002, 40, 1.0, 1e-3, 5e-14);
    eprintln!("SE(3) worst relative sensitivity error {coarse:e} at ε = 5e-2, {fine:e} at 1e-3");
    assert!(coarse < 1e-6, "worst relative sensitivity error {coarse:e}");
    assert!(fine > 3.0 * coarse, "the discrepancy should be round-off, growing as ε shrinks: {fine:e} at 1e-3, {coarse:e} at 5e-2");
}

fn negated(v: &[f64]) -> Vec<f64> {
    v.iter().map(|x| -x).collect()
}

/// How far the steps taken back from `(q_N, -v_N)` (`back`) land from `(q_0, -v_0)`: the q
/// error over the distance travelled to `there`, the v error over |v_0| (max norms), and that
/// distance.
fn reversal_errors(b: &SeBeam, q0: &[f64], v0: &[f64], there: &State, back: &State) -> (f64, f64, f64) {
    let n = b.ndof();
    let inf = |x: &[f64]| x.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let mut dq = vec![0.0; n];
    b.difference(q0, &back.q, &mut dq);
    let mut travel = vec![0.0; n];
    b.difference(q0, &there.q, &mut travel);
    let dv: Vec<f64> = back.v.iter().zip(v0).map(|(a, b)| a + b).collect();
    (inf(&dq) / inf(&travel), inf(&dv) / inf(v0), inf(&travel))
}

/// The ρ∞ = 1 step is time-reversible: from the end state with its velocity negated, the same
/// number of steps of the same size returns to the start with the velocity negated. (With
/// `a = v̇`, reversing `x = h v_n + h²/4 (a_n + a_{n+1})` gives `-x`, and the gyroscopic force
/// is even in v.) Bent cantilever (tip rotation > 1 rad), moving, 40 steps. This is what lets a
/// zero-velocity orbit be a "brake orbit", at rest again at T/2 (docs/method.md).
#[test]
fn the_trapezoidal_step_is_time_reversible() {
    let (b, qbase) = bent_cantilever(4);
    let n = b.ndof();
    let v0: Vec<f64> = (0..n).map(|i| 0.8 * if i % 3 == 2 { 1.0 } else { 0.06 } * ((i as f64) * 1.1).cos()).collect();
    let run = |q: &[f64], v: &[f64]| {
        let mut st = Stepper::new(&b, 1.0);
        st.control.rel_tol = 1e-14;
        integrate(&mut st, q, v, 0.002, 40, None, &mut Silent).unwrap().end
    };
    let there = run(&qbase, &v0);
    let back = run(&there.q, &negated(&there.v));
    let (q_err, v_err, travel) = reversal_errors(&b, &qbase, &v0, &there, &back);
    assert!(travel > 1e-3, "the beam moved {travel:e}");
    // measured 1.3e-13 and 2.4e-10 (the stiff shear velocities carry the steps' Newton round-off)
    assert!(q_err < 1e-11 && v_err < 1e-8, "returned to {q_err:e} (q) and {v_err:e} (v) of the start");
}

/// Second order in the time step: log-log slope of the state error at a fixed time (a quarter
/// of the linear period), clamped-clamped beam released from mode 1 at a fifth of a thickness.
/// The state is measured by the mid-span displacement: the stiff shear modes that the release
/// excites slightly (ω h ≫ 1) are outside the asymptotic range of any step tested here.
#[test]
fn second_order_convergence_in_the_time_step() {
    let m = spec_model(include_str!("../../jobs/cc-nnm1-se2.json"));
    let b = m.as_ref();
    let n = b.ndof();
    let modes = crate::modal::linear_modes(b).unwrap();
    let scale = crate::simulate::transverse_scale(b, &modes[0].shape, 0.002);
    let q0 = b.displaced(&modes[0].shape, scale);
    let v0 = vec![0.0; n];
    let t_end = 0.25 * 2.0 * std::f64::consts::PI / modes[0].omega;
    let run = |steps: usize| {
        let mut st = Stepper::new(b, 1.0);
        integrate(&mut st, &q0, &v0, t_end, steps, None, &mut Silent).unwrap().end
    };
    let reference = run(8192);
    let mut errs = Vec::new();
    for steps in [64, 128, 256, 512] {
        let s = run(steps);
        let (r, g) = (b.displacement_at(&reference.q, 0.5), b.displacement_at(&s.q, 0.5));
        errs.push((r[1] - g[1]).abs());
    }
    let slope = (errs[0] / errs[3]).log2() / 3.0;
    assert!((slope - 2.0).abs() < 0.1, "slope {slope} from errors {errs:?}");
}

/// ρ∞ = 1 on the clamped-clamped beam released from mode 1 at one thickness: over 20 periods
/// the energy error is bounded and second order in h, not a drift (it slowly beats as energy
/// moves between modes; sampled at the release's phase it is 7.0e-5 at 256 steps per linear
/// period, -9.3e-7 at 512, and does not grow from 10 to 40 periods), so its maximum falls by
/// about 16 from 256 to 1024 steps; ρ∞ < 1 dissipates.
#[test]
fn energy_error_is_bounded_and_second_order_with_rho_one() {
    let m = spec_model(include_str!("../../jobs/cc-nnm1-se2.json"));
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let coarse = crate::simulate::free_vibration(m.as_ref(), &modes[0], 0.01, 20, 256, 1.0).unwrap();
    let fine = crate::simulate::free_vibration(m.as_ref(), &modes[0], 0.01, 20, 1024, 1.0).unwrap();
    let ratio = coarse.max_energy_deviation_rel / fine.max_energy_deviation_rel;
    assert!(ratio > 8.0 && ratio < 32.0, "h/4 should divide the energy error by ~16, got {ratio}");
    // small amplitude (0.1 thickness): the literal drift target holds
    let small = crate::simulate::free_vibration(m.as_ref(), &modes[0], 0.001, 20, 256, 1.0).unwrap();
    assert!(small.energy_drift_rel.abs() <= 1e-6, "drift {:e}", small.energy_drift_rel);
    let d = crate::simulate::free_vibration(m.as_ref(), &modes[0], 0.01, 5, 64, 0.6).unwrap();
    assert!(d.energy_drift_rel < -1e-5, "rho_inf = 0.6 drift {:e}", d.energy_drift_rel);
}

/// At 1 % of a thickness the measured period equals the linear one within the trapezoidal
/// rule's error. For a linear oscillator the rule's period is `T_h = π h / atan(ωh/2)`
/// (elongation ≈ (ωh)²/12 = 5.0e-5 at 256 steps). The hardening shift at a = h/100 is
/// -c a² (c a² ≈ 2.7e-5 here), so two amplitudes separate the two: extrapolated to a = 0
/// by Richardson, the measured period is T_h to 1e-7.
#[test]
fn small_amplitude_period_is_the_trapezoidal_linear_period() {
    let m = spec_model(include_str!("../../jobs/cc-nnm1-se2.json"));
    let modes = crate::modal::linear_modes(m.as_ref()).unwrap();
    let r1 = crate::simulate::free_vibration(m.as_ref(), &modes[0], 1e-4, 8, 256, 1.0).unwrap();
    let r2 = crate::simulate::free_vibration(m.as_ref(), &modes[0], 5e-5, 8, 256, 1.0).unwrap();
    let elong = (r1.discrete_linear_period_s - r1.linear_period_s) / r1.linear_period_s;
    assert!((elong - (2.0 * std::f64::consts::PI / 256.0).powi(2) / 12.0).abs() < 1e-7);
    let dev = (r1.period_s - r1.linear_period_s) / r1.linear_period_s;
    assert!(dev.abs() < elong, "measured {} vs linear {} (rel {dev:e}; trapezoidal error {elong:e})", r1.period_s, r1.linear_period_s);
    let t0 = r2.period_s - (r1.period_s - r2.period_s) / 3.0;
    let rel = (t0 - r1.discrete_linear_period_s) / r1.discrete_linear_period_s;
    assert!(rel.abs() < 1e-7, "extrapolated period {t0} vs T_h {} (rel {rel:e})", r1.discrete_linear_period_s);
}

/// In the linear regime the monodromy matrix is a product of Cayley transforms: all its
/// eigenvalues lie on the unit circle.
#[test]
fn linear_monodromy_has_unit_multipliers() {
    let b = beam(30, Support::Clamped, Support::Clamped);
    let n = b.ndof();
    let modes = crate::modal::linear_modes(&b).unwrap();
    let period = 2.0 * std::f64::consts::PI / modes[0].omega;
    let qbar = vec![0.0; n];
    let mut st = Stepper::new(&b, 1.0);
    let orbit =
        integrate(&mut st, b.reference(), &vec![0.0; n], period, 256, Some((Columns { increment: true, velocity: true, period: false }, &qbar)), &mut Silent)
            .unwrap();
    let s = orbit.sensitivity.unwrap();
    // Φ = [Q_N; V_N] (T(q̄) = I at q̄ = 0)
    let nn = 2 * n;
    let mut phi = vec![0.0; nn * nn];
    for j in 0..nn {
        phi[j * nn..j * nn + n].copy_from_slice(&s.q[j * n..(j + 1) * n]);
        phi[j * nn + n..(j + 1) * nn].copy_from_slice(&s.v[j * n..(j + 1) * n]);
    }
    let ev = crate::floquet::multipliers(&b, &phi).unwrap();
    let worst = crate::floquet::unit_circle_deviation(&ev);
    assert!(worst < 1e-8, "max ||μ| - 1| = {worst:e}");
    // the same matrix without the energy-norm similarity loses six digits
    let raw = crate::floquet::unit_circle_deviation(&eigenvalues(&phi, nn).unwrap());
    eprintln!("unbalanced max ||μ| - 1| = {raw:e}, balanced {worst:e}");
}

/// Two threads for the sensitivity chunks give the one-thread columns bit for bit (the same
/// arithmetic per chunk), on the bent cantilever with all 2n+1 columns.
#[test]
fn two_threads_give_the_same_bits() {
    let (b, qbase) = bent_cantilever(6);
    let n = b.ndof();
    let qbar: Vec<f64> = (0..n).map(|i| 1e-3 * ((i as f64) * 0.7).sin()).collect();
    let v0: Vec<f64> = (0..n).map(|i| 0.5 * ((i as f64) * 1.1).cos()).collect();
    let run = |threads: usize| {
        let mut q0 = vec![0.0; b.config_len()];
        b.retract(&qbase, &qbar, &mut q0);
        let mut st = Stepper::new(&b, 1.0);
        st.threads = threads;
        integrate(&mut st, &q0, &v0, 0.002, 40, Some((Columns::ALL, &qbar)), &mut Silent).unwrap()
    };
    let (one, two) = (run(1), run(2));
    let (s1, s2) = (one.sensitivity.unwrap(), two.sensitivity.unwrap());
    assert_eq!(one.end, two.end);
    assert!(s1.q.iter().zip(&s2.q).all(|(a, b)| a.to_bits() == b.to_bits()));
    assert!(s1.v.iter().zip(&s2.v).all(|(a, b)| a.to_bits() == b.to_bits()));
}

/// `m` start directions `(δq̄, δv(0))` for a tape's sweeps, column-major `n x m` each.
fn tape_directions(n: usize, m: usize) -> (Vec<f64>, Vec<f64>) {
    let dq = (0..n * m).map(|k| ((k * 37 % 101) as f64 / 101.0 - 0.5) * 1e-3).collect();
    let dv = (0..n * m).map(|k| ((k * 53 % 97) as f64 / 97.0 - 0.5) * 1e-2).collect();
    (dq, dv)
}

/// A sweep of the tape on two threads (its chunks split between them) gives the one-thread
/// derivatives bit for bit, for 24 directions (three chunks of 8 lanes, Arnoldi's block).
#[test]
fn a_tape_swept_on_two_threads_gives_the_same_bits() {
    let (b, qbase) = bent_cantilever(6);
    let n = b.ndof();
    let qbar: Vec<f64> = (0..n).map(|i| 1e-3 * ((i as f64) * 0.7).sin()).collect();
    let mut q0 = vec![0.0; b.config_len()];
    b.retract(&qbase, &qbar, &mut q0);
    let mut st = Stepper::new(&b, 1.0);
    let mut tape = Tape::new(n, b.is_vector_space());
    integrate_taped(&mut st, &q0, &vec![0.0; n], 0.002, 40, &qbar, &mut tape, &mut Silent).unwrap();
    let m = 24;
    let (dq, dv) = tape_directions(n, m);
    let one = tape.apply(&dq, &dv, m, Some(3), 40);
    tape.threads = 2;
    let two = tape.apply(&dq, &dv, m, Some(3), 40);
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    assert_eq!(bits(&one.0), bits(&two.0));
    assert_eq!(bits(&one.1), bits(&two.1));
    assert!(one.0.iter().any(|v| *v != 0.0));
}

/// A tape recorded again over its earlier recording (its snapshots exchanged with the
/// stepper's buffers, not copied) gives the derivatives of a fresh tape bit for bit, and so
/// does a tape whose earlier recording was longer.
#[test]
fn a_reused_tape_gives_the_bits_of_a_fresh_one() {
    let (b, qbase) = bent_cantilever(6);
    let n = b.ndof();
    let start = |a: f64| {
        let qbar: Vec<f64> = (0..n).map(|i| a * ((i as f64) * 0.7).sin()).collect();
        let mut q0 = vec![0.0; b.config_len()];
        b.retract(&qbase, &qbar, &mut q0);
        (qbar, q0)
    };
    let m = 9;
    let (dq, dv) = tape_directions(n, m);
    let (qbar, q0) = start(1e-3);
    let mut st = Stepper::new(&b, 1.0);
    let mut fresh = Tape::new(n, b.is_vector_space());
    integrate_taped(&mut st, &q0, &vec![0.0; n], 0.002, 40, &qbar, &mut fresh, &mut Silent).unwrap();
    let want = (fresh.apply(&dq, &dv, m, Some(4), 40), fresh.apply(&dq[..n], &dv[..n], 1, None, 40));
    // the reused tape first records another motion, over more steps, with another stepper
    let mut st = Stepper::new(&b, 1.0);
    let mut reused = Tape::new(n, b.is_vector_space());
    let (other_qbar, other_q0) = start(-5e-4);
    let v0: Vec<f64> = (0..n).map(|i| 0.5 * ((i as f64) * 1.1).cos()).collect();
    integrate_taped(&mut st, &other_q0, &v0, 0.003, 60, &other_qbar, &mut reused, &mut Silent).unwrap();
    integrate_taped(&mut st, &q0, &vec![0.0; n], 0.002, 40, &qbar, &mut reused, &mut Silent).unwrap();
    assert_eq!(reused.len(), 40);
    let got = (reused.apply(&dq, &dv, m, Some(4), 40), reused.apply(&dq[..n], &dv[..n], 1, None, 40));
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<u64>>();
    for (w, g, what) in [(&want.0, &got.0, "9 directions"), (&want.1, &got.1, "one direction")] {
        assert_eq!((bits(&w.0), bits(&w.1)), (bits(&g.0), bits(&g.1)), "{what}");
    }
    assert!(want.0.0.iter().any(|v| *v != 0.0));
}

/// A step the simplified Newton iteration cannot solve (the bent cantilever with its rotations
/// alternating at ±300 rad/s from node to node, a stiff shear motion, and h = 1 ms) is solved
/// by the damped fallback, and what it finds solves the step's equations: the step taken back
/// from `(q_1, -v_1)` returns to `(q_0, -v_0)`.
#[test]
fn the_damped_fallback_solves_steps_the_simplified_iteration_cannot() {
    let (b, qbase) = bent_cantilever(4);
    let n = b.ndof();
    let v0: Vec<f64> = (0..n).map(|i| if i % 3 == 2 { 300.0 * if (i / 3) % 2 == 0 { 1.0 } else { -1.0 } } else { 0.0 }).collect();
    let h = 1e-3;
    let mut st = Stepper::new(&b, 1.0);
    st.control.rel_tol = 1e-14;
    let there = integrate(&mut st, &qbase, &v0, h, 1, None, &mut Silent).expect("the fallback solves the step").end;
    assert_eq!(st.damped_steps, 1, "the simplified iteration was expected to fail on this step");
    let back = integrate(&mut st, &there.q, &negated(&there.v), h, 1, None, &mut Silent).expect("the step back").end;
    let (q_err, v_err, travel) = reversal_errors(&b, &qbase, &v0, &there, &back);
    assert!(travel > 1e-3, "the step moved {travel:e}");
    // measured 8.6e-14 (q) and 3.4e-15 (v), the step moving 7.7e-3
    assert!(q_err < 1e-11 && v_err < 1e-8, "returned to {q_err:e} (q) and {v_err:e} (v) of the start");
}

/// Spins a free-free stocky SE(3) beam (0.1 m x 20 mm x 60 mm steel, 4 elements) about body
/// axis `axis` of its middle node at 10 rev/s, perturbed by 1e-3 of the rate about axis
/// `(axis + 1) % 3`, for `duration` with step `h`. Returns the smallest cosine between that
/// body axis and its initial direction, and the largest relative energy deviation.
fn spun_body(axis: usize, h: f64, duration: f64) -> (f64, f64) {
    use crate::beam::se3_beam::{Se3Beam, Se3BeamParams, straight_frames};
    use crate::beam::section::{Material, Section};
    use nalgebra::Vector3;
    let nodes = straight_frames(Vector3::zeros(), Vector3::x(), Vector3::y(), 0.1, 4).unwrap();
    let material = Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 };
    let b = Se3Beam::new(Se3BeamParams {
        nodes,
        offsets: Vec::new(),
        start: Support::Free.into(),
        end: Support::Free.into(),
        section: Section::rectangle(0.06, 0.02),
        material,
        mass: MassKind::Lumped,
    });
    let rate = 2.0 * std::f64::consts::PI * 10.0;
    let mut omega = Vector3::zeros();
    omega[axis] = rate;
    omega[(axis + 1) % 3] = 1e-3 * rate;
    let centre = b.reference_frame(2).x;
    let mut v0 = vec![0.0; b.ndof()];
    for k in 0..b.nodes() {
        let h0 = *b.reference_frame(k);
        let (u, w) = (h0.r.transpose() * omega.cross(&(h0.x - centre)), h0.r.transpose() * omega);
        for c in 0..3 {
            v0[6 * k + c] = u[c];
            v0[6 * k + 3 + c] = w[c];
        }
    }
    let mut st = Stepper::new(&b, 1.0);
    let mut s = st.initial_state(b.reference(), &v0).unwrap();
    let e0 = energy(&b, &s);
    let a0 = b.node_frame(&s.q, 2).r.column(axis).into_owned();
    let (mut min_cos, mut dev) = (1.0f64, 0.0f64);
    for _ in 0..(duration / h).round() as usize {
        st.step(&mut s, h).unwrap();
        min_cos = min_cos.min(b.node_frame(&s.q, 2).r.column(axis).dot(&a0));
        dev = dev.max((energy(&b, &s) / e0 - 1.0).abs());
    }
    (min_cos, dev)
}

/// The tennis-racket (Dzhanibekov) instability on the SE(3) beam: a free body with three
/// distinct principal inertias (about axes 1, 3, 2 of the 0.1 m x 20 mm x 60 mm block in the
/// ratio 4 : 10.4 : 13.6 for the continuum) spun about its intermediate axis 3 turns it over
/// (the axis reverses, cosine near -1, within 0.6 s: the perturbation grows as exp(0.6 ω t)),
/// while spun about the smallest (1) or largest (2) axis it keeps it. The energy stays within
/// the ρ∞ = 1 step's bound: bounded (no drift through the flip), below `(ωh)²/4` (measured
/// 0.10 (ωh)² = 1.6e-5 at ωh = 0.0126) and second order, falling by 4 when h halves.
#[test]
fn a_body_spun_about_its_intermediate_axis_flips_and_the_others_do_not() {
    let (h, duration) = (2e-4, 0.6);
    let (flip, dev) = spun_body(2, h, duration);
    let (_, dev_half) = spun_body(2, 0.5 * h, duration);
    let (small, dev_small) = spun_body(0, h, duration);
    let (large, dev_large) = spun_body(1, h, duration);
    eprintln!(
        "intermediate axis: min cos {flip:.4}, energy deviation {dev:.2e} (h/2: {dev_half:.2e}, ratio {:.2}); smallest axis min cos {small:.6} ({dev_small:.1e}); largest {large:.6} ({dev_large:.1e})",
        dev / dev_half
    );
    assert!(flip < -0.9, "the intermediate axis should turn over: min cos {flip}");
    assert!(small > 0.999 && large > 0.999, "stable axes: min cos {small}, {large}");
    let bound = 0.25 * (2.0 * std::f64::consts::PI * 10.0 * h).powi(2);
    assert!(dev < bound && dev_small < bound && dev_large < bound, "energy deviations {dev:e}, {dev_small:e}, {dev_large:e} against {bound:e}");
    assert!((dev / dev_half - 4.0).abs() < 0.5, "second order: ratio {}", dev / dev_half);
}

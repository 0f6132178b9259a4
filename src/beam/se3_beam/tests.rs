//! Checks of the assembled SE(3) beam: assembled derivatives, invariance, rigid modes, the
//! linear modes of the rectangular cantilever against the continuum, the planar modes against
//! the SE(2) beam, and the closed-form large-rotation statics (roll-up, full twist).

use super::*;
use crate::beam::geometry::Geometry;
use crate::beam::mass::SectionInertia;
use crate::beam::se_beam::{BeamParams, SeBeam};
use crate::beam::se_element::SectionStiffness;
use crate::linalg::BandLu;
use std::f64::consts::PI;

fn steel() -> Material {
    Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 }
}

/// The 10 mm x 5 mm section: 5 mm (height) along axis 2, so bending about axis 3 is
/// the weak direction.
fn rectangle() -> Section {
    Section::rectangle(0.010, 0.005)
}

fn beam(dir: Vector3<f64>, start: Support, end: Support, mass: MassKind, ne: usize) -> Se3Beam {
    let nodes = straight_frames(Vector3::new(0.2, -0.1, 0.3), dir, Vector3::new(0.0, 0.0, 1.0), 1.0, ne).unwrap();
    Se3Beam::new(Se3BeamParams { nodes, offsets: Vec::new(), start: start.into(), end: end.into(), section: rectangle(), material: steel(), mass })
}

fn skew_dir() -> Vector3<f64> {
    Vector3::new(1.0, 2.0, -0.5)
}

/// A large smooth 3D deformation: bending in both planes, twist and stretch, tip rotations of
/// about 1 rad.
fn deformed(b: &Se3Beam) -> Vec<f64> {
    let x: Vec<f64> = (0..b.ndof()).map(|i| 0.002 * ((i as f64) * 0.37).sin() + if i % 6 >= 3 { 0.03 * (i / 6) as f64 } else { 0.0 }).collect();
    let mut q = vec![0.0; b.config_len()];
    b.retract(b.reference(), &x, &mut q);
    q
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

#[test]
fn assembled_forces_are_the_energy_gradient_and_tangent_their_derivative() {
    for (start, end) in [(Support::Clamped, Support::Free), (Support::Pinned, Support::Pinned), (Support::Free, Support::Free)] {
        let b = beam(skew_dir(), start, end, MassKind::Lumped, 5);
        let n = b.ndof();
        let q = deformed(&b);
        let w = b.half_bandwidth();
        let mut g = vec![0.0; n];
        let mut k = BandMatrix::zeros(n, w, w);
        b.internal(&q, &mut g, Some(&mut k));
        let kd = k.to_dense();
        let (gn, kn) = (norm(&g), norm(&kd));
        let (mut g_err, mut k_err) = (0.0f64, 0.0f64);
        let mut qp = q.clone();
        let eps = 1e-7;
        for j in 0..n {
            let mut at = |s: f64| {
                let mut dx = vec![0.0; n];
                dx[j] = s;
                b.retract(&q, &dx, &mut qp);
                let mut gs = vec![0.0; n];
                b.internal(&qp, &mut gs, None);
                (b.strain_energy(&qp), gs)
            };
            let ((wp, gp), (wm, gm)) = (at(eps), at(-eps));
            g_err = g_err.max(((wp - wm) / (2.0 * eps) - g[j]).abs() / gn);
            for i in 0..n {
                k_err = k_err.max(((gp[i] - gm[i]) / (2.0 * eps) - kd[j * n + i]).abs() / kn);
            }
        }
        eprintln!("{start:?}-{end:?}: forces vs FD {g_err:.2e}, tangent vs FD {k_err:.2e} (max entry / norm)");
        assert!(g_err < 1e-8 && k_err < 1e-8, "{start:?}-{end:?}");
    }
}

#[test]
fn assembled_gyroscopic_derivative_matches_fd_and_does_no_work() {
    for mass in [MassKind::Lumped, MassKind::ConsistentLinear, MassKind::FrozenExact] {
        let b = beam(skew_dir(), Support::Clamped, Support::Free, mass, 4);
        let n = b.ndof();
        let v: Vec<f64> = (0..n).map(|i| ((i as f64) * 1.3).cos() * if i % 6 >= 3 { 20.0 } else { 1.0 }).collect();
        let w = b.half_bandwidth();
        let mut g = vec![0.0; n];
        let mut c = BandMatrix::zeros(n, w, w);
        b.gyroscopic(&v, &mut g, Some(&mut c));
        let power = v.iter().zip(&g).map(|(a, b)| a * b).sum::<f64>() / (norm(&g) * norm(&v));
        let cd = c.to_dense();
        let mut err = 0.0f64;
        for j in 0..n {
            let (mut vp, mut vm) = (v.clone(), v.clone());
            vp[j] += 1e-6;
            vm[j] -= 1e-6;
            let (mut gp, mut gm) = (vec![0.0; n], vec![0.0; n]);
            b.gyroscopic(&vp, &mut gp, None);
            b.gyroscopic(&vm, &mut gm, None);
            for i in 0..n {
                err = err.max(((gp[i] - gm[i]) / 2e-6 - cd[j * n + i]).abs() / norm(&cd));
            }
        }
        eprintln!("{mass:?}: relative power {power:.1e}, C vs FD {err:.2e}");
        assert!(power.abs() < 1e-14 && err < 1e-9, "{mass:?}");
    }
}

#[test]
fn superposed_rigid_motion_leaves_energy_and_local_forces_unchanged() {
    let b = beam(skew_dir(), Support::Free, Support::Free, MassKind::Lumped, 6);
    let q = deformed(&b);
    let m = Se3::exp(&Vec6::new(2.0, -3.0, 1.0, 0.4, 2.2, -1.3));
    let mut q2 = q.clone();
    for k in 0..b.nodes() {
        b.set_node_frame(&mut q2, k, &m.compose(&b.node_frame(&q, k)));
    }
    let (mut g1, mut g2) = (vec![0.0; b.ndof()], vec![0.0; b.ndof()]);
    b.internal(&q, &mut g1, None);
    b.internal(&q2, &mut g2, None);
    let g_err = g1.iter().zip(&g2).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max) / norm(&g1);
    let w_err = (b.strain_energy(&q) - b.strain_energy(&q2)).abs() / b.strain_energy(&q);
    eprintln!("rigid motion: forces {g_err:.2e}, energy {w_err:.2e}");
    assert!(g_err < 1e-10 && w_err < 1e-11);
}

#[test]
fn free_beam_has_six_rigid_modes_and_a_stress_free_reference() {
    let b = beam(skew_dir(), Support::Free, Support::Free, MassKind::Lumped, 10);
    let mut g = vec![0.0; b.ndof()];
    b.internal(b.reference(), &mut g, None);
    assert!(norm(&g) < 1e-6 && b.strain_energy(b.reference()) < 1e-20);
    let modes = b.linear_modes().unwrap();
    // rigid modes: zero to the resolution of the shifted solve, n eps σ (σ = 1e-8 λ_max)
    let f: Vec<f64> = modes[..7].iter().map(|m| m.frequency_hz).collect();
    eprintln!("free-free: first seven frequencies {f:?} Hz");
    assert!(f[..6].iter().all(|f| *f < 1e-3) && f[6] > 10.0, "{f:?}");
}

fn first_of(modes: &[Mode3], kind: ModeKind3, count: usize) -> Vec<f64> {
    modes.iter().filter(|m| m.kind == kind).take(count).map(|m| m.frequency_hz).collect()
}

fn within(got: f64, want: f64, rel: f64, what: &str) {
    let e = (got - want) / want;
    eprintln!("{what}: {got:.4} Hz vs {want} Hz ({:+.3} %)", 100.0 * e);
    assert!(e.abs() < rel, "{what}: {got} Hz vs {want} Hz");
}

/// 10 mm x 5 mm steel cantilever, L = 1 m, 30 elements, lumped mass, against the Timoshenko
/// continuum (bending), Saint-Venant torsion `(1/4L)√(GJ/ρI_p)` and the axial rod `(1/4L)√(E/ρ)`.
/// The beam points in a skew direction: the spectrum is that of the beam along x.
#[test]
fn rectangular_cantilever_modes_match_the_continuum() {
    let b = beam(skew_dir(), Support::Clamped, Support::Free, MassKind::Lumped, 30);
    let modes = b.linear_modes().unwrap();
    let top = modes.last().unwrap().frequency_hz;
    eprintln!("highest frequency {top:.3e} Hz: λ_max = {:.2e} s⁻²", (2.0 * PI * top).powi(2));
    let weak = first_of(&modes, ModeKind3::BendingAbout3, 2);
    let strong = first_of(&modes, ModeKind3::BendingAbout2, 2);
    within(weak[0], 4.178, 0.01, "weak bending 1");
    within(weak[1], 26.18, 0.01, "weak bending 2");
    within(strong[0], 8.354, 0.01, "strong bending 1");
    within(strong[1], 52.33, 0.01, "strong bending 2");
    within(first_of(&modes, ModeKind3::Torsion, 1)[0], 594.1, 0.005, "torsion 1");
    within(first_of(&modes, ModeKind3::Axial, 1)[0], 1293.0, 0.001, "axial 1");
    let along_x = beam(Vector3::x(), Support::Clamped, Support::Free, MassKind::Lumped, 30).linear_modes().unwrap();
    let err = modes.iter().zip(&along_x).take(20).map(|(a, b)| (a.frequency_hz - b.frequency_hz).abs() / b.frequency_hz).fold(0.0, f64::max);
    // same local matrices up to round-off
    eprintln!("skew direction against x: first 20 frequencies differ by {err:.1e} relative");
    assert!(err < 1e-8);
}

/// The in-plane modes (axial and bending about axis 3) of the SE(3) cantilever are those of
/// the SE(2) beam with the same section.
#[test]
fn in_plane_modes_are_the_se2_modes() {
    for mass in [MassKind::Lumped, MassKind::FrozenExact] {
        let b3 = beam(Vector3::x(), Support::Clamped, Support::Free, mass, 30);
        let (k, i) = (b3.stiffness, b3.section_inertia);
        let b2 = SeBeam::new(BeamParams {
            geometry: Geometry::straight(1.0, 30),
            start: Support::Clamped,
            end: Support::Free,
            stiffness: SectionStiffness { ea: k.ea, gas: k.ga2, ei: k.ei3 },
            inertia: SectionInertia { rho_a: i.rho_a, rho_i: i.rho_i3 },
            mass,
        });
        // the in-plane restrictions of K_0 and M are the SE(2) matrices ...
        let (n2, n3) = (crate::model::Model::ndof(&b2), b3.ndof());
        let (k2, m2d) = (reference_tangent_se2(&b2), crate::model::Model::mass(&b2).to_dense());
        let (k3, m3d) = (reference_tangent(&b3), b3.mass().to_dense());
        let planar: Vec<usize> = (0..n3).filter(|i| [0, 1, 5].contains(&(i % 6))).collect();
        let (mut k_err, mut m_err) = (0.0f64, 0.0f64);
        for (c2, &c3) in planar.iter().enumerate() {
            for (r2, &r3) in planar.iter().enumerate() {
                k_err = k_err.max((k3[c3 * n3 + r3] - k2[c2 * n2 + r2]).abs());
                m_err = m_err.max((m3d[c3 * n3 + r3] - m2d[c2 * n2 + r2]).abs());
            }
        }
        let (k_err, m_err) = (k_err / norm(&k2), m_err / norm(&m2d));
        // ... so the spectra agree, up to the resolution of the SE(2) modes (a direct solve,
        // about n eps λ_max of the planar spectrum)
        let m2 = crate::modal::linear_modes(&b2).unwrap();
        let m3: Vec<f64> =
            b3.linear_modes().unwrap().iter().filter(|m| matches!(m.kind, ModeKind3::Axial | ModeKind3::BendingAbout3)).map(|m| m.frequency_hz).collect();
        let err = m2.iter().zip(&m3).take(20).map(|(a, b)| (a.frequency_hz - b).abs() / a.frequency_hz).fold(0.0, f64::max);
        eprintln!("{mass:?}: in-plane K_0 {k_err:.1e}, M {m_err:.1e}; first 20 in-plane modes, SE(3) vs SE(2): max relative difference {err:.1e}");
        assert!(k_err < 1e-14 && m_err < 1e-14, "{mass:?}");
        assert!(err < 1e-7, "{mass:?}: {err}");
    }
}

fn reference_tangent(b: &Se3Beam) -> Vec<f64> {
    let (n, w) = (b.ndof(), b.half_bandwidth());
    let (mut g, mut k) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
    b.internal(b.reference(), &mut g, Some(&mut k));
    k.to_dense()
}

fn reference_tangent_se2(b: &SeBeam) -> Vec<f64> {
    use crate::model::Model;
    let (n, w) = (b.ndof(), b.half_bandwidth());
    let (mut g, mut k) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
    b.internal(b.reference(), &mut g, Some(&mut k));
    k.to_dense()
}

/// Load-stepped Newton under a body-fixed (follower) end moment, which has no load stiffness;
/// returns the converged configuration and the most iterations a step took. The first
/// (linear) iterate of each step stretches the elements by O(Δθ²) and Newton only converges
/// from there if the rotation per step is small (about 0.03 rad here).
fn end_moment_statics(b: &Se3Beam, local_moment: Vector3<f64>, steps: usize) -> (Vec<f64>, usize) {
    let n = b.ndof();
    let w = b.half_bandwidth();
    let tip = b.nodes() - 1;
    let mut q = b.reference().to_vec();
    let mut qn = q.clone();
    let (mut g, mut k, mut lu) = (vec![0.0; n], BandMatrix::zeros(n, w, w), BandLu::new(n, w, w));
    let mut most = 0;
    for step in 1..=steps {
        let lambda = step as f64 / steps as f64;
        let mut last = f64::INFINITY;
        for it in 1.. {
            b.internal(&q, &mut g, Some(&mut k));
            let mut r: Vec<f64> = g.iter().map(|v| -v).collect();
            for c in 0..3 {
                r[b.dofs.node_dofs[tip][3 + c].unwrap()] += lambda * local_moment[c];
            }
            lu.factor(&k).unwrap();
            lu.solve_in_place(&mut r);
            b.retract(&q, &r, &mut qn);
            std::mem::swap(&mut q, &mut qn);
            // converged, or stagnating at the round-off of the forces (EA ε to ~1e-9 N)
            let dx = norm(&r);
            if dx < 1e-12 || (dx < 1e-9 && dx > 0.1 * last) {
                most = most.max(it);
                break;
            }
            last = dx;
            assert!(it < 25, "step {step}: Newton did not converge (|dx| = {dx})");
        }
    }
    (q, most)
}

/// End moment `2π EI/L` about either bending axis rolls the cantilever into a closed circle of
/// radius `L/2π` (the element represents constant curvature exactly).
#[test]
fn end_moment_rolls_the_cantilever_into_a_circle() {
    let b = beam(skew_dir(), Support::Clamped, Support::Free, MassKind::Lumped, 30);
    let h0 = *b.reference_frame(0);
    for (axis, ei) in [(2, b.stiffness.ei3), (1, b.stiffness.ei2)] {
        let mut m = Vector3::zeros();
        m[axis] = 2.0 * PI * ei;
        let (q, most) = end_moment_statics(&b, m, 200);
        let tip = b.node_frame(&q, b.nodes() - 1);
        let closure = (tip.x - h0.x).norm();
        let frame = (tip.r - h0.r).norm();
        // centre: from the root, a radius L/2π along the direction the beam bends towards
        // (κ3 > 0 turns the tangent towards +axis 2, κ2 > 0 towards -axis 3)
        let towards = if axis == 2 { h0.r.column(1).into_owned() } else { -h0.r.column(2) };
        let centre = h0.x + towards / (2.0 * PI);
        let off_circle = b.node_positions(&q).iter().map(|x| ((x - centre).norm() - 1.0 / (2.0 * PI)).abs()).fold(0.0, f64::max);
        eprintln!(
            "moment about axis {}: tip closure {closure:.1e} m, tip frame {frame:.1e}, nodes off the circle {off_circle:.1e} m; at most {most} Newton iterations per step",
            axis + 1
        );
        assert!(closure < 1e-8 && frame < 1e-8 && off_circle < 1e-8);
    }
}

/// End torque `2π GJ/L` twists the tip once round, back to its reference frame.
#[test]
fn end_torque_twists_the_tip_once_round() {
    let b = beam(skew_dir(), Support::Clamped, Support::Free, MassKind::Lumped, 30);
    let (q, most) = end_moment_statics(&b, Vector3::new(2.0 * PI * b.stiffness.gj, 0.0, 0.0), 40);
    let (tip, tip0) = (b.node_frame(&q, b.nodes() - 1), *b.reference_frame(b.nodes() - 1));
    let mid = b.node_frame(&q, 15);
    let half_turn = mid.r.column(1).dot(&b.reference_frame(15).r.column(1));
    eprintln!(
        "torque: tip position {:.1e} m, tip frame {:.1e}; mid-span axis 2 turned to cos = {half_turn:.6}; at most {most} Newton iterations per step",
        (tip.x - tip0.x).norm(),
        (tip.r - tip0.r).norm()
    );
    assert!((tip.x - tip0.x).norm() < 1e-8 && (tip.r - tip0.r).norm() < 1e-8);
    assert!((half_turn + 1.0).abs() < 1e-8, "mid-span is half a turn round");
}

/// The modes are eigenpairs to round-off: M-normalised, with Rayleigh quotients equal to ω²
/// (the inverted solve of `linear_modes`; the direct one is off by 3e-4 on mode 1 here).
#[test]
fn modes_are_accurate_eigenpairs() {
    let b = beam(skew_dir(), Support::Clamped, Support::Free, MassKind::Lumped, 30);
    let (n, k0, md) = (b.ndof(), reference_tangent(&b), b.mass().to_dense());
    let quad = |a: &[f64], v: &[f64]| (0..n).map(|j| v[j] * (0..n).map(|i| v[i] * a[j * n + i]).sum::<f64>()).sum::<f64>();
    for m in &b.linear_modes().unwrap()[..12] {
        let (kq, mq) = (quad(&k0, &m.shape), quad(&md, &m.shape));
        let rayleigh = kq / mq / (2.0 * PI * m.frequency_hz).powi(2) - 1.0;
        eprintln!("{:?} {:.3} Hz: φᵀMφ - 1 = {:.1e}, Rayleigh quotient / ω² - 1 = {rayleigh:.1e}", m.kind, m.frequency_hz, mq - 1.0);
        assert!((mq - 1.0).abs() < 1e-10 && rayleigh.abs() < 1e-8);
    }
}

/// A mode shape applied by the additive retraction stores the linear strain energy
/// `½ a² ω²` (M-normalised φ) up to O(a²), and moves the tip by the requested amount; the
/// nodewise exponential is printed beside it for comparison.
#[test]
fn displaced_mode_stores_the_linear_energy() {
    let b = beam(skew_dir(), Support::Clamped, Support::Free, MassKind::Lumped, 30);
    let modes = b.linear_modes().unwrap();
    for m in &modes[..4] {
        let lambda = (2.0 * PI * m.frequency_hz).powi(2);
        let unit = b.displaced(&m.shape, 1e-6);
        for tip in [1e-5, 1e-4, 1e-3] {
            let a = 1e-6 * tip / b.displacement_at(&unit, 1.0).norm();
            let linear = 0.5 * a * a * lambda;
            let q = b.displaced(&m.shape, a);
            let additive = b.strain_energy(&q) / linear - 1.0;
            let x: Vec<f64> = m.shape.iter().map(|v| a * v).collect();
            let mut qe = vec![0.0; b.config_len()];
            b.retract(b.reference(), &x, &mut qe);
            let exponential = b.strain_energy(&qe) / linear - 1.0;
            eprintln!("{:?} {:.3} Hz, tip {tip:.0e} m: energy excess additive {additive:.1e}, exponential {exponential:.1e}", m.kind, m.frequency_hz);
            assert!((b.displacement_at(&q, 1.0).norm() - tip).abs() < 1e-3 * tip);
            // O(a²): 1e-5 relative at a 10 µm tip displacement
            if tip == 1e-5 {
                assert!(additive.abs() < 2e-5, "{additive}");
            }
        }
    }
}

/// The change `d - d0` formed from the motions is the plain difference of the absolute
/// frames' relative configuration where that is accurate (a large 3D motion of an oblique
/// beam and of the spatial frame, joints included), and keeps its digits where it is not: a
/// smooth motion scaled from 1e-9 to 1e-12 scales the change by 1e-3 to 1e-9 relative (its
/// second-order part is 1e-9 of it), where the plain difference, whose round-off is `ε l`
/// and `ε` against changes of about 1e-13, misses by far more. The displacement of a
/// reference-line point is the plain difference of the frames too.
#[test]
fn the_strain_change_is_the_plain_difference_and_stays_linear_in_a_tiny_motion() {
    let beams = [
        beam(skew_dir(), Support::Free, Support::Free, MassKind::Lumped, 6),
        super::frame_tests::spatial_frame(Fixed6([false; 6]), Fixed6([false; 6]), MassKind::Lumped),
    ];
    for (which, b) in beams.iter().enumerate() {
        let q = deformed(b);
        for i in 0..b.elements.len() {
            let plain = b.element_relative(&q, i);
            let (d, dd) = b.element_change(&q, i);
            assert!((d - plain).norm() < 1e-13 * plain.norm(), "beam {which}, element {i}: {d} vs {plain}");
            assert!((dd - (plain - b.elements[i].d0)).norm() < 1e-12 * dd.norm(), "beam {which}, element {i}");
        }
        for station in [0.0, 0.13, 0.5, 0.77, 1.0] {
            let plain = b.frame_at(&q, station).x - b.frame_at(b.reference(), station).x;
            let d = b.displacement_at(&q, station);
            assert!((d - plain).norm() < 1e-13 * plain.norm(), "beam {which}, station {station}: {d} vs {plain}");
        }
        let x: Vec<f64> = (0..b.ndof()).map(|i| ((i as f64) * 0.37).sin()).collect();
        let at = |s: f64| {
            let xs: Vec<f64> = x.iter().map(|v| s * v).collect();
            let mut qs = vec![0.0; b.config_len()];
            b.retract(b.reference(), &xs, &mut qs);
            (0..b.elements.len()).map(|i| (b.element_change(&qs, i).1, b.element_relative(&qs, i) - b.elements[i].d0)).collect::<Vec<_>>()
        };
        let (big, small) = (at(1e-9), at(1e-12));
        let (mut worst, mut plain_worst) = (0.0f64, 0.0f64);
        for ((u, pu), (w, pw)) in big.iter().zip(&small) {
            worst = worst.max((u * 1e-3 - w).norm() / w.norm());
            plain_worst = plain_worst.max((pu * 1e-3 - pw).norm() / pw.norm());
        }
        eprintln!("beam {which}: the change is linear to {worst:.1e}, the plain difference to {plain_worst:.1e}");
        assert!(worst < 1e-7, "beam {which}: the change is linear only to {worst:e}");
        assert!(plain_worst > 100.0 * worst, "beam {which}: the plain difference kept its digits ({plain_worst:e} against {worst:e})");
    }
}

/// A checkpoint written before the motions from the reference (`LNC4`: absolute frames) is
/// adopted as the same configuration in motions.
#[test]
fn an_absolute_checkpoint_is_adopted_as_motions() {
    use crate::nnm::{Checkpoint, Translations};
    let b = super::frame_tests::spatial_frame(Fixed6([true; 6]), Fixed6([false; 6]), MassKind::Lumped);
    let q = deformed(&b);
    let mut absolute = q.clone();
    for k in 0..b.nodes() {
        let h = b.node_frame(&q, k);
        absolute[NODE_LEN * k..NODE_LEN * k + 3].copy_from_slice(h.x.as_slice());
        absolute[NODE_LEN * k + 3..NODE_LEN * (k + 1)].copy_from_slice(h.r.as_slice());
    }
    let cp = Checkpoint {
        seq: 3,
        q_base: absolute,
        v_base: Vec::new(),
        period_s: 0.1,
        tangent: vec![1.0],
        step: 0.1,
        period_scale_s: 0.1,
        tongue_share: 0.0,
        period_trend: 0.0,
        skipped: None,
        translations: Translations::PlanarFromReference,
        preconditioner: None,
    };
    let adopted = cp.adopted(&b);
    assert_eq!(adopted.translations, Translations::AsModel);
    let worst = adopted.q_base.iter().zip(&q).map(|(a, c)| (a - c).abs()).fold(0.0, f64::max);
    assert!(worst < 1e-14, "{worst:e}");
    // a configuration already in motions is borrowed as it is
    let current = Checkpoint { q_base: q.clone(), translations: Translations::AsModel, ..cp };
    assert!(matches!(current.adopted(&b), std::borrow::Cow::Borrowed(_)));
}

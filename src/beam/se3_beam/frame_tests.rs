//! Checks of frames of straight members meeting at rigid joints: straight elements and a
//! stress-free reference through the joint offsets, assembled derivatives and invariance
//! across joints, supports given as fixed components, and the L-frame's modes against the
//! Euler-Bernoulli continuum (exact dynamic stiffness of the two arms).

use super::*;
use nalgebra::{DMatrix, Matrix4, Matrix6};
use std::f64::consts::PI;

fn steel() -> Material {
    Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 }
}

fn member(direction: Vector3<f64>, length: f64, elements: usize, reference: Vector3<f64>) -> Member {
    Member { direction, length, elements, reference }
}

fn frame(members: &[Member], start: Fixed6, end: Fixed6, section: Section, mass: MassKind) -> Se3Beam {
    let (nodes, offsets) = polyline_frames(Vector3::new(0.1, -0.2, 0.3), members).unwrap();
    Se3Beam::new(Se3BeamParams { nodes, offsets, start, end, section, material: steel(), mass })
}

/// Two 0.5 m arms at a right angle in the x-y plane, axis 3 of every section along z.
fn l_frame(per_arm: usize, start: Support, end: Support) -> Se3Beam {
    let arms = [member(Vector3::x(), 0.5, per_arm, Vector3::y()), member(Vector3::y(), 0.5, per_arm, -Vector3::x())];
    frame(&arms, start.into(), end.into(), Section::rectangle(0.01, 0.01), MassKind::Lumped)
}

/// Three members not in one plane, with joint angles other than 90° and reference vectors
/// that twist the section from member to member.
pub(super) fn spatial_frame(start: Fixed6, end: Fixed6, mass: MassKind) -> Se3Beam {
    let ms = [
        member(Vector3::new(1.0, 0.2, 0.0), 0.4, 3, Vector3::new(0.0, 1.0, 0.3)),
        member(Vector3::new(0.3, 1.0, 0.5), 0.3, 2, Vector3::new(1.0, 0.0, 1.0)),
        member(Vector3::new(-0.2, 0.4, 1.0), 0.35, 3, Vector3::new(0.0, -1.0, 0.2)),
    ];
    frame(&ms, start, end, Section::rectangle(0.010, 0.005), mass)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn deformed(b: &Se3Beam) -> Vec<f64> {
    let x: Vec<f64> = (0..b.ndof()).map(|i| 0.002 * ((i as f64) * 0.37).sin() + if i % 6 >= 3 { 0.03 * ((i as f64) * 0.11).cos() } else { 0.0 }).collect();
    let mut q = vec![0.0; b.config_len()];
    b.retract(b.reference(), &x, &mut q);
    q
}

/// Every element of a frame is straight (`d0 = (l, 0, 0, 0, 0, 0)`, se3-pitfalls.md §6) and
/// the reference is stress free: zero forces and energy. Without the joint offset the element
/// after the corner would join two frames 90° apart and its reference would be an arc.
#[test]
fn joint_offsets_keep_elements_straight_and_the_reference_stress_free() {
    for b in [l_frame(10, Support::Clamped, Support::Free), spatial_frame(Support::Free.into(), Support::Free.into(), MassKind::Lumped)] {
        let worst = b.elements.iter().map(|e| (e.d0 - Vec6::new(e.l, 0.0, 0.0, 0.0, 0.0, 0.0)).norm() / e.l).fold(0.0, f64::max);
        let mut g = vec![0.0; b.ndof()];
        b.internal(b.reference(), &mut g, None);
        let ea = b.stiffness.ea;
        eprintln!(
            "{} joints: worst |d0 - (l,0..)|/l = {worst:.1e}, |g|/EA = {:.1e}, W = {:.1e} J",
            b.offsets.iter().flatten().count(),
            norm(&g) / ea,
            b.strain_energy(b.reference())
        );
        assert!(b.has_joints());
        assert!(worst < 1e-14 && norm(&g) < 1e-12 * ea && b.strain_energy(b.reference()) < 1e-20);
    }
    let (nodes, _) = polyline_frames(Vector3::zeros(), &[member(Vector3::x(), 0.5, 2, Vector3::y()), member(Vector3::y(), 0.5, 2, -Vector3::x())]).unwrap();
    let corner = Se3Element::new(2, 3, &nodes[2], &nodes[3]);
    assert!(corner.d0.fixed_rows::<3>(3).norm() > 1.0, "the corner without offset is curved: {:?}", corner.d0);
}

#[test]
fn frame_forces_tangent_and_gyroscopic_terms_match_finite_differences() {
    let translations = Fixed6([true, true, true, false, false, false]);
    let screw = Fixed6([true, false, false, false, true, true]);
    for (start, end) in [(Fixed6::from(Support::Clamped), Fixed6::from(Support::Free)), (translations, screw), (Fixed6([false; 6]), Fixed6([false; 6]))] {
        let b = spatial_frame(start, end, MassKind::Lumped);
        let n = b.ndof();
        let q = deformed(&b);
        let w = b.half_bandwidth();
        let (mut g, mut k) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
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
        eprintln!("frame {:?}-{:?}: forces vs FD {g_err:.2e}, tangent vs FD {k_err:.2e}", start.0, end.0);
        assert!(g_err < 1e-8 && k_err < 1e-8);
    }
    for mass in [MassKind::Lumped, MassKind::ConsistentLinear, MassKind::FrozenExact] {
        let b = spatial_frame(Support::Clamped.into(), Support::Free.into(), mass);
        let n = b.ndof();
        let v: Vec<f64> = (0..n).map(|i| ((i as f64) * 1.3).cos() * if i % 6 >= 3 { 20.0 } else { 1.0 }).collect();
        let w = b.half_bandwidth();
        let (mut g, mut c) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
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
        eprintln!("frame {mass:?}: relative gyroscopic power {power:.1e}, C vs FD {err:.2e}");
        assert!(power.abs() < 1e-14 && err < 1e-9, "{mass:?}");
    }
}

/// A superposed rigid motion changes neither the energy nor the local forces of a frame, a
/// free frame has six rigid modes, and a rigid translation carries the whole mass `ρ A L`.
#[test]
fn frames_are_frame_invariant_with_six_rigid_modes_and_their_whole_mass() {
    let b = spatial_frame(Support::Free.into(), Support::Free.into(), MassKind::Lumped);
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
    let f: Vec<f64> = b.linear_modes().unwrap()[..7].iter().map(|m| m.frequency_hz).collect();
    let dir = Vector3::new(0.3, -0.5, 0.8);
    let mut v = vec![0.0; b.ndof()];
    for k in 0..b.nodes() {
        let local = b.reference_frame(k).r.transpose() * dir;
        for c in 0..3 {
            v[b.dofs.node_dofs[k][c].unwrap()] = local[c];
        }
    }
    let total = b.section_inertia.rho_a * b.elements.iter().map(|e| e.l).sum::<f64>();
    let mass_err = b.kinetic_energy(&v) / (0.5 * total * dir.norm_squared()) - 1.0;
    eprintln!("frame rigid motion: forces {g_err:.1e}, energy {w_err:.1e}; first seven frequencies {f:?} Hz; translation mass {mass_err:.1e}");
    assert!(g_err < 1e-10 && w_err < 1e-11);
    assert!(f[..6].iter().all(|f| *f < 1e-3) && f[6] > 1.0, "{f:?}");
    assert!(mass_err.abs() < 1e-13);
}

/// Free components that span a subalgebra are a valid support; the others are refused.
#[test]
fn fixed_components_must_leave_a_subgroup_free() {
    let f = |s: &str| Fixed6(std::array::from_fn(|i| s.as_bytes()[i] == b'x'));
    // columns: u1 u2 u3 ω1 ω2 ω3, x = fixed
    for ok in ["xxxxxx", "......", "xxx...", "...xxx", "x.xxxx", "xx.xxx", "..xxx.", "xx.xx.", ".x.x.x", "x...xx", "xxxx.x"] {
        assert!(f(ok).is_subgroup(), "{ok}");
    }
    for bad in ["xxxx..", "x.....", "xx....", ".x.xx.", "..x.xx", "xxx.x.", "xx.x.x", "x.xxx.", ".....x"] {
        assert!(!f(bad).is_subgroup(), "{bad}");
    }
}

/// Exact dynamic stiffness of a uniform Euler-Bernoulli beam `EI w'''' = ρA ω² w`, dofs
/// `[w0, θ0, wL, θL]` (θ = w'), end loads conjugate to them: `D = C B⁻¹` with B the end values
/// and C the end loads `[EI w'''(0), -EI w''(0), -EI w'''(L), EI w''(L)]` of the basis
/// `cos βx, sin βx, cosh βx, sinh βx`.
fn bending(ei: f64, rho_a: f64, l: f64, omega: f64) -> Matrix4<f64> {
    let b = (rho_a * omega * omega / ei).powf(0.25);
    let (c, s, ch, sh) = ((b * l).cos(), (b * l).sin(), (b * l).cosh(), (b * l).sinh());
    #[rustfmt::skip]
    let bm = Matrix4::new(
        1.0, 0.0, 1.0, 0.0,
        0.0, b, 0.0, b,
        c, s, ch, sh,
        -b * s, b * c, b * sh, b * ch,
    );
    let (b2, b3) = (ei * b * b, ei * b * b * b);
    #[rustfmt::skip]
    let cm = Matrix4::new(
        0.0, -b3, 0.0, b3,
        b2, 0.0, -b2, 0.0,
        -b3 * s, b3 * c, -b3 * sh, -b3 * ch,
        -b2 * c, -b2 * s, b2 * ch, b2 * sh,
    );
    cm * bm.try_inverse().unwrap()
}

/// Exact dynamic stiffness `[[k cot kL, -k/sin kL], [-k/sin kL, k cot kL]] S` of a uniform rod
/// (axial: S = EA, `k = ω√(ρA/EA)`; torsion: S = GJ, `k = ω√(ρI_p/GJ)`).
fn rod(stiff: f64, inertia: f64, l: f64, omega: f64) -> [[f64; 2]; 2] {
    let k = omega * (inertia / stiff).sqrt();
    let (d, o) = (stiff * k / (k * l).tan(), -stiff * k / (k * l).sin());
    [[d, o], [o, d]]
}

/// One arm's 6x6 local dynamic stiffness, dofs `[a0, w0, θ0, aL, wL, θL]` (a: axial or twist).
fn arm(rod_d: [[f64; 2]; 2], bend: Matrix4<f64>) -> Matrix6<f64> {
    let mut d = Matrix6::zeros();
    let (ai, bi) = ([0, 3], [1, 2, 4, 5]);
    for r in 0..2 {
        for c in 0..2 {
            d[(ai[r], ai[c])] = rod_d[r][c];
        }
    }
    for r in 0..4 {
        for c in 0..4 {
            d[(bi[r], bi[c])] = bend[(r, c)];
        }
    }
    d
}

/// `det D(ω)` of the clamped-free L-frame over the joint's and the tip's global dofs, each
/// arm's local dofs a signed permutation of the node's three: in plane `(ux, uy, θz)`, arm 1
/// `a = ux, w = uy, θ = θz`, arm 2 `a = uy, w = -ux, θ = θz`; out of plane `(uz, θx, θy)`,
/// arm 1 `a = θx (twist), w = uz, θ = -θy`, arm 2 `a = θy, w = uz, θ = θx`.
fn l_frame_determinant(b: &Se3Beam, out_of_plane: bool, omega: f64) -> (f64, DMatrix<f64>) {
    let (k, i) = (b.stiffness, b.section_inertia);
    let (rod_d, ei) = if out_of_plane { (rod(k.gj, i.rho_i2 + i.rho_i3, 0.5, omega), k.ei2) } else { (rod(k.ea, i.rho_a, 0.5, omega), k.ei3) };
    let local = arm(rod_d, bending(ei, i.rho_a, 0.5, omega));
    // (global component, sign) of local [a, w, θ] per arm
    let maps: [[(usize, f64); 3]; 2] = if out_of_plane {
        [[(1, 1.0), (0, 1.0), (2, -1.0)], [(2, 1.0), (0, 1.0), (1, 1.0)]]
    } else {
        [[(0, 1.0), (1, 1.0), (2, 1.0)], [(1, 1.0), (0, -1.0), (2, 1.0)]]
    };
    let mut g = DMatrix::<f64>::zeros(9, 9);
    for (e, map) in maps.iter().enumerate() {
        let idx = |l: usize| {
            let (node, comp) = (e + l / 3, l % 3);
            (3 * node + map[comp].0, map[comp].1)
        };
        for r in 0..6 {
            for c in 0..6 {
                let ((gr, sr), (gc, sc)) = (idx(r), idx(c));
                g[(gr, gc)] += sr * sc * local[(r, c)];
            }
        }
    }
    let free = g.view((3, 3), (6, 6)).into_owned();
    (free.determinant(), free)
}

/// The root of `det D(ω)` nearest `f_hz` within ±5 %, telling roots from poles (where the
/// determinant also changes sign) by its size: small at a root, large at a pole.
fn continuum_frequency(b: &Se3Beam, out_of_plane: bool, f_hz: f64) -> Option<f64> {
    let det = |f: f64| l_frame_determinant(b, out_of_plane, 2.0 * PI * f).0;
    let grid: Vec<f64> = (0..=400).map(|j| f_hz * (0.95 + 0.1 * j as f64 / 400.0)).collect();
    let mut best: Option<f64> = None;
    for w in grid.windows(2) {
        let (mut lo, mut hi) = (w[0], w[1]);
        let (dlo, dhi) = (det(lo), det(hi));
        if dlo.signum() == dhi.signum() {
            continue;
        }
        for _ in 0..80 {
            let mid = 0.5 * (lo + hi);
            if det(mid).signum() == dlo.signum() {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        let root = 0.5 * (lo + hi);
        if det(root).abs() < dlo.abs().min(dhi.abs()) && best.is_none_or(|r| (root - f_hz).abs() < (r - f_hz).abs()) {
            best = Some(root);
        }
    }
    best
}

/// The clamped-free L-frame (two 0.5 m arms, 10 mm square steel section): its first four modes
/// are labelled in or out of the plane by their kinetic energy, and with 20 elements per arm
/// each is within 0.5 % of the root of the Euler-Bernoulli dynamic stiffness determinant of the
/// same plane (the continuum without shear and rotary inertia); 60 elements per arm are within
/// 0.1 %, what is left being mostly the shear and rotary inertia the beam has and the
/// continuum has not (a few 1e-4 at 30 Hz for this slenderness, L/h = 50 per arm).
#[test]
fn l_frame_modes_are_labelled_and_match_the_continuum() {
    let coarse = l_frame(20, Support::Clamped, Support::Free);
    let fine = l_frame(60, Support::Clamped, Support::Free);
    // the local dynamic stiffness is symmetric (a check of its signs)
    let (_, d) = l_frame_determinant(&coarse, true, 2.0 * PI * 7.0);
    assert!((&d - d.transpose()).norm() < 1e-9 * d.norm());
    let (mc, mf) = (coarse.linear_modes().unwrap(), fine.linear_modes().unwrap());
    for (c, f) in mc.iter().zip(&mf).take(4) {
        let share = coarse.out_of_plane_share(&c.shape).unwrap();
        let out = share > 0.5;
        let want = continuum_frequency(&coarse, out, c.frequency_hz).expect("a continuum root near the mode");
        let (ec, ef) = (c.frequency_hz / want - 1.0, f.frequency_hz / want - 1.0);
        eprintln!(
            "L-frame {:?} {}: {:.4} Hz (20/arm, {:+.3} %), {:.4} Hz (60/arm, {:+.3} %), continuum {want:.4} Hz; out-of-plane share {share:.2e}",
            c.kind,
            if out { "out of plane" } else { "in plane" },
            c.frequency_hz,
            100.0 * ec,
            f.frequency_hz,
            100.0 * ef,
        );
        // the label is clear-cut: a planar frame does not couple the two families
        assert!(!(1e-10..=1.0 - 1e-10).contains(&share), "{share}");
        assert_eq!(out, fine.out_of_plane_share(&f.shape).unwrap() > 0.5);
        assert!(ec.abs() < 5e-3 && ef.abs() < 1e-3, "{ec} {ef}");
    }
    let out: Vec<bool> = mc[..4].iter().map(|m| coarse.out_of_plane_share(&m.shape).unwrap() > 0.5).collect();
    eprintln!("first four out of plane: {out:?}");
    assert!(out.iter().any(|o| *o) && out.iter().any(|o| !o), "both families among the first four");
}

/// Linear tip deflection of the clamped L-frame (arms a = b = 0.5 m) under a tip force, against
/// Castigliano with bending, torsion, shear and stretch: out of the plane (force along z, the
/// first arm twisted by `F a`) `F a³/3EI₂ + F b³/3EI₂ + F a²b/GJ + F(a+b)/kGA`; in the plane
/// (force along x, normal to the second arm, the first arm bent by `F a` and stretched)
/// `F a³/3EI₃ + F a²b/EI₃ + F b/EA + F a/kGA`. The constant-strain element's moment is
/// piecewise constant, so the error falls as 1/N² (measured -3.4e-4 and -2.8e-4 at 15 elements
/// per arm, 16 times less at 60).
#[test]
fn l_frame_tip_deflection_matches_castigliano() {
    use crate::linalg::BandLu;
    let deflection = |per_arm: usize, component: usize| {
        let b = l_frame(per_arm, Support::Clamped, Support::Free);
        let (n, w) = (b.ndof(), b.half_bandwidth());
        let (mut g, mut k) = (vec![0.0; n], BandMatrix::zeros(n, w, w));
        b.internal(b.reference(), &mut g, Some(&mut k));
        let tip = b.nodes() - 1;
        let global = Vector3::from_fn(|i, _| if i == component { 1.0 } else { 0.0 });
        let local = b.reference_frame(tip).r.transpose() * global;
        let mut f = vec![0.0; n];
        for c in 0..3 {
            f[b.dofs.node_dofs[tip][c].unwrap()] = local[c];
        }
        let mut lu = BandLu::new(n, w, w);
        lu.factor(&k).unwrap();
        lu.solve_in_place(&mut f);
        let u = b.reference_frame(tip).r * b.node_vec(&f, tip).fixed_rows::<3>(0);
        (u[component], b)
    };
    for (component, what) in [(2, "out of plane"), (0, "in plane")] {
        let (coarse, b) = deflection(15, component);
        let (fine, _) = deflection(60, component);
        let (s, a, l1) = (b.stiffness, 0.5f64, 0.5f64);
        let want = if component == 2 {
            a.powi(3) / (3.0 * s.ei2) + l1.powi(3) / (3.0 * s.ei2) + a * a * l1 / s.gj + (a + l1) / s.ga3
        } else {
            a.powi(3) / (3.0 * s.ei3) + a * a * l1 / s.ei3 + l1 / s.ea + a / s.ga2
        };
        let (ec, ef) = (coarse / want - 1.0, fine / want - 1.0);
        eprintln!("L-frame tip compliance {what}: {coarse:.6e} m/N (15/arm, {ec:+.2e}), {fine:.6e} (60/arm, {ef:+.2e}), Castigliano {want:.6e}");
        assert!(ec.abs() < 5e-4 && ef.abs() < ec.abs() / 10.0, "{what}: {ec:e}, {ef:e}");
    }
}

/// The axial symmetry of a square beam is found only where it holds: not for a frame (its
/// node frames differ) nor for a support whose fixed components tell axes 2 and 3 apart.
#[test]
fn axial_symmetry_needs_a_straight_beam_and_symmetric_supports() {
    let square =
        |start: Fixed6| frame(&[member(Vector3::x(), 1.0, 6, Vector3::y())], start, Support::Free.into(), Section::rectangle(0.01, 0.01), MassKind::Lumped);
    assert!(square(Support::Clamped.into()).axial_symmetry().is_some());
    assert!(square(Support::Pinned.into()).axial_symmetry().is_some());
    // free u1, u2, r3: the planar support of the x-y plane
    assert!(square(Fixed6([false, false, true, true, true, false])).axial_symmetry().is_none());
    assert!(l_frame(5, Support::Clamped, Support::Free).axial_symmetry().is_none());
}

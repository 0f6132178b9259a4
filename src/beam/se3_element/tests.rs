//! Checks of the SE(3) element: derivatives against central differences through the right
//! perturbation `H exp(δ)`, frame invariance, the work of the gyroscopic forces, and the planar
//! restriction against the SE(2) element.

use super::*;
use crate::beam::mass::{ConsistentInertia, SectionInertia, gyroscopic_density as gyroscopic_density_se2};
use crate::beam::se_element::{self as se2_element, SeElement, SectionStiffness};
use crate::beam::section::{Material, Section};
use crate::lie::LieGroup;
use crate::lie::se2::{self, Se2};
use nalgebra::Vector3;

const KINDS: [MassKind; 3] = [MassKind::Lumped, MassKind::ConsistentLinear, MassKind::FrozenExact];

fn steel() -> Material {
    Material { youngs_modulus_pa: 2.1e11, density_kg_m3: 7850.0, poisson_ratio: 0.3 }
}

/// The rectangular section (10 mm x 5 mm): anisotropic in bending, shear and inertia.
fn section() -> Section {
    Section::rectangle(0.005, 0.010)
}

fn stiffness() -> SectionStiffness3 {
    section().stiffness(&steel())
}

fn inertia() -> SectionInertia3 {
    section().inertia(&steel())
}

fn v6(a: [f64; 6]) -> Vec6 {
    Vec6::from_row_slice(&a)
}

fn rel_err_v(a: &Vec12, b: &Vec12) -> f64 {
    (a - b).norm() / b.norm()
}

/// Elements and deformed end frames: a straight reference, and a curved and pretwisted one,
/// each under a large rigid motion, with strains and relative rotations of about 0.4 rad.
fn cases() -> Vec<(Se3Element, Se3, Se3)> {
    let l = 1.0 / 30.0;
    let refs = [v6([l, 0.0, 0.0, 0.0, 0.0, 0.0]), v6([l, 0.0, 0.0, 0.02, -0.01, 0.03])];
    let mut v = Vec::new();
    for d0 in refs {
        let h0a = Se3::exp(&v6([0.1, -0.2, 0.3, 0.0, 0.0, 0.0]));
        let h0b = h0a.rplus(&d0);
        let e = Se3Element::new(0, 1, &h0a, &h0b);
        let rigid = Se3::exp(&v6([0.3, -0.2, 0.5, 1.1, -2.0, 0.7]));
        let ha = rigid.compose(&h0a).rplus(&v6([1e-4, -2e-4, 3e-4, 0.03, 0.1, -0.05]));
        let hb = rigid.compose(&h0b).rplus(&v6([-3e-4, 5e-4, 2e-4, 0.2, -0.3, 0.25]));
        v.push((e, ha, hb));
    }
    v
}

/// End frames with node dof j (0..12) perturbed by `H exp(s e_j)`.
fn perturbed(ha: &Se3, hb: &Se3, j: usize, s: f64) -> (Se3, Se3) {
    let mut dh = Vec6::zeros();
    dh[j % 6] = s;
    if j < 6 { (ha.rplus(&dh), *hb) } else { (*ha, hb.rplus(&dh)) }
}

#[test]
fn forces_are_the_gradient_of_the_energy() {
    let k = stiffness();
    for (e, ha, hb) in cases() {
        let g = e.forces(&k, &relative(&ha, &hb), None);
        let mut fd = Vec12::zeros();
        let eps = 1e-7;
        for j in 0..12 {
            let w = |s: f64| {
                let (a, b) = perturbed(&ha, &hb, j, s);
                e.energy(&k, &relative(&a, &b))
            };
            fd[j] = (w(eps) - w(-eps)) / (2.0 * eps);
        }
        let err = rel_err_v(&fd, &g);
        eprintln!("forces vs FD gradient of W: relative error {err:.2e}");
        assert!(err < 1e-7, "relative error {err}");
    }
}

#[test]
fn tangent_is_the_derivative_of_the_forces() {
    let k = stiffness();
    for (e, ha, hb) in cases() {
        let d = relative(&ha, &hb);
        let mut kt = Mat12::zeros();
        e.forces(&k, &d, Some(&mut kt));
        let mut fd = Mat12::zeros();
        let eps = 1e-7;
        for j in 0..12 {
            let g = |s: f64| {
                let (a, b) = perturbed(&ha, &hb, j, s);
                e.forces(&k, &relative(&a, &b), None)
            };
            fd.set_column(j, &((g(eps) - g(-eps)) / (2.0 * eps)));
        }
        let err = (fd - kt).norm() / kt.norm();
        let p = strain_operator(&d);
        let material = p.transpose() * Mat6::from_diagonal(&(k.diag() / e.l)) * p;
        let material_err = (fd - material).norm() / kt.norm();
        eprintln!("tangent vs FD of forces: relative error {err:.2e} (material part alone: {material_err:.2e})");
        assert!(err < 1e-7, "relative error {err}");
        // the geometric part is needed: without it the tangent is measurably off
        assert!(material_err > 1e3 * err);
    }
}

/// `T^{-1}(x) = Σ c_k ad_x^k` (formulation.md §1.1), summed to 60 terms.
fn bernoulli_tangent_inv(x: &Vec6) -> Mat6 {
    let a = se3::ad(x);
    let mut ak = a;
    let mut t = Mat6::identity() + 0.5 * a;
    for c in BERNOULLI_EVEN {
        ak *= a;
        t += c * ak;
        ak *= a;
    }
    t
}

/// The series G against central differences of `T^{-T}(d) σ`, from zero rotation to 3 rad.
/// The reference is the summed series, not the closed form of `se3::tangent_inv`: for
/// 1e-2 ≤ φ ≲ 0.1 its coefficient f8 is a difference of O(1) terms that cancel to φ⁶/360, and
/// that round-off (1e-14 absolute at φ = 0.05), divided by the step, would swamp the check.
#[test]
fn geometric_derivative_matches_finite_differences() {
    let sigma = v6([2.0e4, -3.0e3, 1.5e3, 12.0, -40.0, 85.0]);
    let axis = Vector3::new(0.3, -0.5, 0.8).normalize();
    for phi in [0.0, 1e-6, 0.0101, 0.05, 0.4, 1.5, 3.0] {
        let w = axis * phi;
        let d = v6([0.034, 0.002, -0.001, w.x, w.y, w.z]);
        let g = tangent_inv_t_derivative(&d, &sigma);
        let mut fd = Mat6::zeros();
        let eps = 1e-6;
        for j in 0..6 {
            let mut dd = Vec6::zeros();
            dd[j] = eps;
            let f = |x: Vec6| bernoulli_tangent_inv(&x).transpose() * sigma;
            fd.set_column(j, &((f(d + dd) - f(d - dd)) / (2.0 * eps)));
        }
        let err = (fd - g).norm() / g.norm();
        let tinv_err = (bernoulli_tangent_inv(&d) - se3::rjac_inv(&d)).norm();
        eprintln!("G(d, σ) vs FD at φ = {phi}: relative error {err:.2e}; |T^-1 series - closed| {tinv_err:.2e}");
        assert!(err < 1e-8, "φ = {phi}: relative error {err}");
        assert!(tinv_err < 1e-9, "φ = {phi}: series and closed form of T^-1 differ by {tinv_err}");
    }
}

/// A superposed rigid motion M (H -> M H at both nodes): d, strains and energy are unchanged,
/// local-frame forces and tangent are unchanged, so the global forces `R_k g_k` turn with M.
#[test]
fn superposed_rigid_motion_changes_only_the_global_frame() {
    let k = stiffness();
    for (e, ha, hb) in cases() {
        let d = relative(&ha, &hb);
        let (mut k1, mut k2) = (Mat12::zeros(), Mat12::zeros());
        let g1 = e.forces(&k, &d, Some(&mut k1));
        let m = Se3::exp(&v6([-1.7, 4.2, 0.9, 2.0, 1.0, -2.5]));
        let (ma, mb) = (m.compose(&ha), m.compose(&hb));
        let d2 = relative(&ma, &mb);
        let g2 = e.forces(&k, &d2, Some(&mut k2));
        let strain_err = (e.strain(&d2) - e.strain(&d)).norm() / e.strain(&d).norm();
        let energy_err = (e.energy(&k, &d2) - e.energy(&k, &d)).abs() / e.energy(&k, &d);
        let force_err = rel_err_v(&g2, &g1);
        let tangent_err = (k2 - k1).norm() / k1.norm();
        eprintln!("rigid motion: strain {strain_err:.2e}, energy {energy_err:.2e}, forces {force_err:.2e}, tangent {tangent_err:.2e}");
        assert!(strain_err < 1e-9 && energy_err < 1e-11 && force_err < 1e-9 && tangent_err < 1e-9);
        for (h1, h2, o) in [(&ha, &ma, 0), (&hb, &mb, 6)] {
            for part in [0, 3] {
                let f1 = h1.r * g1.fixed_rows::<3>(o + part);
                let f2 = h2.r * g2.fixed_rows::<3>(o + part);
                assert!((f2 - m.r * f1).norm() < 1e-9 * g1.norm());
            }
        }
    }
}

#[test]
fn reference_state_is_stress_free() {
    let k = stiffness();
    for (e, _, _) in cases() {
        let g = e.forces(&k, &e.d0, None);
        assert!(g.norm() == 0.0 && e.energy(&k, &e.d0) == 0.0);
    }
}

fn element_velocity() -> Vec12 {
    Vec12::from_row_slice(&[0.3, -1.2, 0.8, 14.0, -6.0, 9.0, -0.7, 2.1, 0.4, -11.0, 3.0, -8.0])
}

#[test]
fn gyroscopic_forces_do_no_work_and_derivative_matches_fd() {
    let s = inertia();
    let ve = element_velocity();
    for (e, _, _) in cases() {
        for kind in KINDS {
            let mi = Se3Inertia::new(kind, &e, &s);
            let mut c = Mat12::zeros();
            let g = mi.gyroscopic(&ve, Some(&mut c));
            let power = ve.dot(&g) / (g.norm() * ve.norm());
            let mut fd = Mat12::zeros();
            let eps = 1e-6;
            for j in 0..12 {
                let mut dv = Vec12::zeros();
                dv[j] = eps;
                fd.set_column(j, &((mi.gyroscopic(&(ve + dv), None) - mi.gyroscopic(&(ve - dv), None)) / (2.0 * eps)));
            }
            let err = (fd - c).norm() / c.norm();
            eprintln!("{kind:?}: relative power {power:.1e}, C vs FD {err:.2e}");
            assert!(power.abs() < 1e-14, "{kind:?}: relative power {power}");
            assert!(err < 1e-8, "{kind:?}: relative error {err}");
            assert!((mi.mass - mi.mass.transpose()).norm() < 1e-15 * mi.mass.norm());
            assert!((mi.kinetic_energy(&ve) - 0.5 * ve.dot(&(mi.mass * ve))).abs() < 1e-15 * mi.kinetic_energy(&ve));
        }
    }
}

/// Torque-free spin of a lumped node: the rotational gyroscopic force is Euler's `ω × J ω`
/// (nonzero for the anisotropic rectangle), the translational one `ω × m v_U`.
#[test]
fn lumped_gyroscopic_force_is_euler_and_centripetal() {
    let s = inertia();
    let (e, _, _) = cases()[0];
    let mi = Se3Inertia::new(MassKind::Lumped, &e, &s);
    let ve = element_velocity();
    let g = mi.gyroscopic(&ve, None);
    let m = 0.5 * e.l * s.diag();
    for o in [0, 6] {
        let vu = ve.fixed_rows::<3>(o).into_owned();
        let w = ve.fixed_rows::<3>(o + 3).into_owned();
        let jw = Vector3::new(m[3] * w.x, m[4] * w.y, m[5] * w.z);
        let want_u = w.cross(&(m[0] * vu));
        let want_w = w.cross(&jw);
        // the rotational row also carries `v_U × m v_U = 0`, computed to round-off of m|v_U|²
        let roundoff = 1e-15 * m[0] * vu.norm_squared() + 1e-14 * want_w.norm();
        assert!((g.fixed_rows::<3>(o) - want_u).norm() < 1e-14 * want_u.norm());
        assert!((g.fixed_rows::<3>(o + 3) - want_w).norm() < roundoff);
        assert!(want_w.norm() > 1e3 * roundoff);
    }
}

#[test]
fn lumped_mass_is_half_the_element_at_each_node() {
    let s = inertia();
    let (e, _, _) = cases()[1];
    let mi = Se3Inertia::new(MassKind::Lumped, &e, &s);
    let mut want = Mat12::zeros();
    for i in 0..12 {
        want[(i, i)] = 0.5 * e.l * s.diag()[i % 6];
    }
    assert!((mi.mass - want).norm() < 1e-15 * want.norm());
}

#[test]
fn nodal_operators_are_the_lie_kernel_ones() {
    let h = v6([0.1, -0.3, 0.2, 0.4, -0.2, 0.7]);
    let t = nodal_operator(&h, NodalOp::Rjac);
    assert!((t * nodal_operator(&h, NodalOp::RjacInv) - Mat6::identity()).norm() < 1e-13);
    // Ad_{exp(-h)} T(-h)... identity T(-h) = Ad_{exp(h)} T(h) ⇒ Ad_{exp(-h)} T(-h) = T(h)
    let lhs = nodal_operator(&h, NodalOp::AdjExpNeg) * se3::rjac(&(-h));
    assert!((lhs - t).norm() < 1e-13);
}

// ---- planar restriction: the SE(3) element on an SE(2) state is the SE(2) element ----

/// In-plane components of an SE(3) node vector: `(u1, u2, φ3)`.
const PLANAR: [usize; 3] = [0, 1, 5];

fn embed(h: &Se2) -> Se3 {
    Se3 { r: se3::so3_exp(&Vector3::new(0.0, 0.0, h.theta)), x: Vector3::new(h.x, h.y, 0.0) }
}

fn planar_dof(i: usize) -> usize {
    6 * (i / 3) + PLANAR[i % 3]
}

/// The SE(2) element tests' states (straight and arch-curved, rigid rotation 2.5 rad).
fn planar_cases() -> Vec<(SeElement, Se2, Se2)> {
    let mut v = Vec::new();
    for kappa0 in [0.0, -1.0 / 12.5] {
        let l = 1.0 / 30.0;
        let h0a = Se2::new(0.1, 0.0, 0.0);
        let h0b = h0a.rplus(&se2::Vec3::new(l, 0.0, kappa0 * l));
        let e = SeElement::new(0, 1, &h0a, &h0b);
        let rigid = Se2::new(0.3, -0.2, 2.5);
        let ha = rigid.compose(&h0a).rplus(&se2::Vec3::new(1e-4, -2e-4, 0.03));
        let hb = rigid.compose(&h0b).rplus(&se2::Vec3::new(-3e-4, 5e-4, -0.4));
        v.push((e, ha, hb));
    }
    v
}

fn planar_stiffness(k: &SectionStiffness3) -> SectionStiffness {
    SectionStiffness { ea: k.ea, gas: k.ga2, ei: k.ei3 }
}

#[test]
fn planar_state_reproduces_the_se2_element() {
    let k3 = stiffness();
    let k2 = planar_stiffness(&k3);
    for (e2, ha, hb) in planar_cases() {
        let h0a = Se2::new(0.1, 0.0, 0.0);
        let h0b = h0a.rplus(&e2.d0);
        let e3 = Se3Element::new(0, 1, &embed(&h0a), &embed(&h0b));
        assert!((e3.l - e2.l).abs() < 1e-15 * e2.l);
        let d2 = se2_element::relative(&ha, &hb);
        let d3 = relative(&embed(&ha), &embed(&hb));
        let (w2, w3) = (e2.energy(&k2, &d2), e3.energy(&k3, &d3));
        let mut kt2 = se2_element::Mat6::zeros();
        let mut kt3 = Mat12::zeros();
        let g2 = e2.forces(&k2, &d2, Some(&mut kt2));
        let g3 = e3.forces(&k3, &d3, Some(&mut kt3));
        let mut g_err = 0.0f64;
        let mut k_err = 0.0f64;
        for i in 0..6 {
            g_err = g_err.max((g3[planar_dof(i)] - g2[i]).abs());
            for j in 0..6 {
                k_err = k_err.max((kt3[(planar_dof(i), planar_dof(j))] - kt2[(i, j)]).abs());
            }
        }
        let g_rel = g_err / g2.amax();
        let k_rel = k_err / kt2.amax();
        // out-of-plane forces vanish, and in-plane motions do not couple to out-of-plane ones
        let mut out_of_plane = 0.0f64;
        for i in (0..12).filter(|i| !PLANAR.contains(&(i % 6))) {
            out_of_plane = out_of_plane.max(g3[i].abs());
            for j in 0..6 {
                out_of_plane = out_of_plane.max(kt3[(i, planar_dof(j))].abs() / kt2.amax() * g2.amax());
            }
        }
        let w_rel = (w3 - w2).abs() / w2;
        eprintln!("planar: energy {w_rel:.2e}, forces {g_rel:.2e}, tangent {k_rel:.2e}, out-of-plane {:.2e}", out_of_plane / g2.amax());
        assert!(w_rel < 1e-12 && g_rel < 1e-12 && k_rel < 1e-12, "{w_rel} {g_rel} {k_rel}");
        assert!(out_of_plane < 1e-12 * g2.amax());
    }
}

#[test]
fn planar_state_reproduces_the_se2_inertia() {
    let s3 = inertia();
    let s2 = SectionInertia { rho_a: s3.rho_a, rho_i: s3.rho_i3 };
    let v2 = se2_element::Vec6::new(0.3, -1.2, 14.0, -0.7, 2.1, -9.0);
    let mut v3 = Vec12::zeros();
    for i in 0..6 {
        v3[planar_dof(i)] = v2[i];
    }
    for (e2, _, _) in planar_cases() {
        let e3 = Se3Element::new(0, 1, &embed(&Se2::IDENTITY), &embed(&Se2::IDENTITY.rplus(&e2.d0)));
        for kind in KINDS {
            let mi = Se3Inertia::new(kind, &e3, &s3);
            let (mass2, g2, c2) = match kind {
                MassKind::Lumped => lumped_se2(&e2, &s2, &v2),
                _ => {
                    let ci = ConsistentInertia::new(kind, &e2, &s2);
                    let mut c = se2_element::Mat6::zeros();
                    let g = ci.gyroscopic(s2.rho_a, &v2, Some(&mut c));
                    (ci.mass, g, c)
                }
            };
            let mut c3 = Mat12::zeros();
            let g3 = mi.gyroscopic(&v3, Some(&mut c3));
            let (mut m_err, mut g_err, mut c_err) = (0.0f64, 0.0f64, 0.0f64);
            for i in 0..6 {
                g_err = g_err.max((g3[planar_dof(i)] - g2[i]).abs() / g2.amax());
                for j in 0..6 {
                    m_err = m_err.max((mi.mass[(planar_dof(i), planar_dof(j))] - mass2[(i, j)]).abs() / mass2.amax());
                    c_err = c_err.max((c3[(planar_dof(i), planar_dof(j))] - c2[(i, j)]).abs() / c2.amax());
                }
            }
            let out: f64 = (0..12).filter(|i| !PLANAR.contains(&(i % 6))).map(|i| g3[i].abs()).fold(0.0, f64::max);
            eprintln!("{kind:?} planar: mass {m_err:.2e}, gyroscopic {g_err:.2e}, C {c_err:.2e}, out-of-plane {:.1e}", out / g2.amax());
            assert!(m_err < 1e-12 && g_err < 1e-12 && c_err < 1e-12, "{kind:?}");
            assert!(out < 1e-12 * g2.amax());
        }
    }
}

/// The SE(2) beam's lumped inertia (nodal `diag(m, m, j)` with the centripetal density), as
/// se_beam.rs assembles it, for one element.
fn lumped_se2(e: &SeElement, s: &SectionInertia, v: &se2_element::Vec6) -> (se2_element::Mat6, se2_element::Vec6, se2_element::Mat6) {
    let m = 0.5 * e.l * s.rho_a;
    let mut mass = se2_element::Mat6::zeros();
    let (mut g, mut c) = (se2_element::Vec6::zeros(), se2_element::Mat6::zeros());
    for o in [0, 3] {
        mass[(o, o)] = m;
        mass[(o + 1, o + 1)] = m;
        mass[(o + 2, o + 2)] = 0.5 * e.l * s.rho_i;
        let (gk, ck) = gyroscopic_density_se2(m, &v.fixed_rows::<3>(o).into_owned());
        g.fixed_rows_mut::<3>(o).copy_from(&gk);
        c.fixed_view_mut::<3, 3>(o, o).copy_from(&ck);
    }
    (mass, g, c)
}

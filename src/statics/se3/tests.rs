//! SE(3) statics: the planar elastica against SE(2), lateral-torsional buckling of a narrow
//! cantilever against Prandtl's critical load.

use super::*;
use crate::beam::section::rectangle_torsion_constant;
use crate::job::{JobSpec, build};
use std::f64::consts::PI;

const LTB: &str = include_str!("../../../jobs/static-lateral-torsional-se3.json");

/// Prandtl (1899) / Michell: a cantilever of narrow section under a tip load at the centroid
/// buckles laterally at `P_cr = 4.013 sqrt(E I_weak G J)/L²` (Timoshenko & Gere, *Theory of
/// Elastic Stability*, 2nd ed., §6.4, no pre-buckling deflection).
fn prandtl(spec: &JobSpec) -> f64 {
    let b = &spec.beam;
    let (w, h) = (b.section.width_m.unwrap(), b.section.height_m.unwrap());
    let e = b.material.youngs_modulus_pa;
    let i_weak = h * w.powi(3) / 12.0;
    4.013 * (e * i_weak * spec.shear_modulus_pa() * rectangle_torsion_constant(w, h)).sqrt() / b.length_m.powi(2)
}

fn run(spec: &JobSpec) -> (Se3Beam, Solution3) {
    let beam = build::se3_beam(spec).unwrap();
    let loads = build::se3_end_loads(spec, &beam);
    let sol = solve(&beam, &loads, spec.load_steps).unwrap();
    (beam, sol)
}

/// The tip load of the shipped job (1.45 P_cr) crosses the lowest eigenvalue's zero at
/// Prandtl's load within 1 % (measured +0.41 %: 34.541 N against 34.401 N): the pre-buckling
/// bending in the stiff plane raises the load by about `1/sqrt((1 - I_weak/I)(1 - GJ/EI))` =
/// 1.0020 for this 25:1 section, the 20 linear elements and the shear flexibility the rest;
/// the 4.013 is itself given to 4 digits. Until then the path stays in its plane (z = 0) and
/// the eigenvalue follows 1 - P/P_cr (to 1e-2 at the first step).
#[test]
fn a_narrow_cantilever_buckles_sideways_at_prandtls_load() {
    let spec = JobSpec::from_json(LTB).unwrap();
    let (beam, sol) = run(&spec);
    assert_eq!(sol.normalisation, Normalisation::ReferenceTangent);
    let p = -spec.loads[0].force_n[1];
    let cr = sol.crossing.clone().expect("the lowest eigenvalue changes sign");
    let p_cr = cr.load_factor * p;
    let want = prandtl(&spec);
    assert!((p_cr / want - 1.0).abs() < 0.01, "P_cr {p_cr} N vs Prandtl {want} N ({:+.3} %)", 100.0 * (p_cr / want - 1.0));
    assert!(sol.steps[cr.after_step - 1].lowest_eigenvalue > 0.0 && sol.steps[cr.before_step - 1].lowest_eigenvalue <= 0.0);
    let first = &sol.steps[0];
    let linear = 1.0 - first.load_factor * p / p_cr;
    assert!((first.lowest_eigenvalue - linear).abs() < 0.01, "λ {} vs 1 - P/P_cr = {linear}", first.lowest_eigenvalue);
    let (x, _, _) = pose(&beam, &sol.q, beam.nodes() - 1);
    assert!(x[2].abs() < 1e-12, "tip z {}", x[2]);
    eprintln!("P_cr = {p_cr:.4} N, Prandtl {want:.4} N ({:+.3} %), tip {x:?}", 100.0 * (p_cr / want - 1.0));
}

/// Below the critical load nothing changes sign.
#[test]
fn below_the_critical_load_the_tangent_stays_positive() {
    let mut spec = JobSpec::from_json(LTB).unwrap();
    spec.loads[0].force_n[1] = -0.5 * prandtl(&spec);
    spec.load_steps = 2;
    let (_, sol) = run(&spec);
    assert!(sol.crossing.is_none());
    let last = sol.steps.last().unwrap().lowest_eigenvalue;
    assert!((last - 0.5).abs() < 0.01, "λ_min {last} at half the critical load");
}

/// An end moment 2πEI/L about the weak axis (out of the plane) closes the cantilever into a
/// circle; the rotation comes back to the reference frame (rotation vector 0 mod 2π).
#[test]
fn an_end_moment_about_either_axis_rolls_the_beam_into_a_circle() {
    let mut spec = JobSpec::from_json(LTB).unwrap();
    let beam = build::se3_beam(&spec).unwrap();
    let k = beam.stiffness;
    for (axis, ei) in [(1usize, k.ei2), (2, k.ei3)] {
        let mut m = [0.0; 3];
        m[axis] = 2.0 * PI * ei / spec.beam.length_m;
        spec.loads[0].force_n = vec![0.0, 0.0, 0.0];
        spec.loads[0].moment_nm = crate::job::spec::MomentSpec::Spatial(m);
        spec.load_steps = 8;
        let (beam, sol) = run(&spec);
        let (x, w, _) = pose(&beam, &sol.q, beam.nodes() - 1);
        let gap = Vector3::from(x).norm();
        assert!(gap < 1e-8, "moment about {axis}: tip {x:?}");
        assert!(Vector3::from(w).norm() < 1e-8, "rotation {w:?}");
    }
}

//! The choice of `model.kind = "auto"` on planar and spatial scenes, and its reasons.

use super::*;
use crate::job::build;

/// Clamped-clamped, 1 m, 30 elements, no `model.kind`.
const CC: &str = r#"{
  "name": "cc",
  "beam": { "length_m": 1.0, "elements": 30,
    "section": { "area_m2": 1e-4, "second_moment_m4": 8.333333333333333e-10, "thickness_m": 0.01 },
    "material": { "youngs_modulus_pa": 2.1e11, "density_kg_m3": 7850.0 },
    "supports": { "start": "clamped", "end": "clamped" } }
}"#;

/// The same beam with a 10 mm (in the x-y plane) x 5 mm (along z) section: mode 1 bends out
/// of the plane (about the weak axis), mode 2 in it.
fn rect(mode: usize, extra: &str) -> JobSpec {
    let text = CC
        .replace(
            r#""section": { "area_m2": 1e-4, "second_moment_m4": 8.333333333333333e-10, "thickness_m": 0.01 }"#,
            r#""section": { "area_m2": 5e-5, "second_moment_m4": 4.1666666666666667e-10, "thickness_m": 0.01, "width_m": 0.005, "height_m": 0.01 }"#,
        )
        .replace("\n}", &format!(",\n  \"nnm\": {{ \"mode\": {mode} }}{extra}\n}}"));
    JobSpec::from_json(&text).unwrap()
}

#[test]
fn a_planar_spec_without_a_kind_runs_on_se2() {
    let spec = JobSpec::from_json(CC).unwrap();
    assert_eq!(spec.model.kind, ModelKind::Auto);
    assert!(serde_json::to_string(&spec).unwrap().contains(r#""kind":"auto""#));
    let (resolved, choice) = resolve(&spec, Purpose::Orbit).unwrap();
    assert_eq!((choice.kind, resolved.model.kind), (ModelKind::Se2, ModelKind::Se2));
    assert!(choice.reason.starts_with("planar: the section gives in-plane bending only"), "{}", choice.reason);
    assert_eq!(build::model(&spec).unwrap().ndof(), 3 * 29);
    // explicit kinds stay as given
    let se2 = JobSpec::from_json(include_str!("../../../jobs/cc-nnm1-se2.json")).unwrap();
    let (same, choice) = resolve(&se2, Purpose::Orbit).unwrap();
    assert_eq!((same, choice.kind, choice.reason.as_str()), (se2, ModelKind::Se2, "model.kind = \"se2\" given"));
}

/// An in-plane mode of a spatial section runs on SE(2) from its twin (same frequency to
/// [`TWIN`]); the out-of-plane one below it on SE(3).
#[test]
fn the_requested_mode_decides_for_a_spatial_section() {
    let (_, out) = resolve(&rect(1, ""), Purpose::Orbit).unwrap();
    assert_eq!(out.kind, ModelKind::Se3);
    assert!(out.reason.starts_with("nnm.mode = 1: the SE(3) model's mode at") && out.reason.contains("moves out of the plane"), "{}", out.reason);
    let spec = rect(2, "");
    let (resolved, inplane) = resolve(&spec, Purpose::Orbit).unwrap();
    assert_eq!(inplane.kind, ModelKind::Se2, "{}", inplane.reason);
    assert!(
        inplane.reason.starts_with("planar: a straight beam in the x-y plane") && inplane.reason.contains("nnm.mode = 2 is the SE(3) model's in-plane mode")
    );
    assert!(inplane.reason.contains("SE(2) mode 1"), "{}", inplane.reason);
    assert_eq!((resolved.nnm.mode, resolved.beam.section.width_m), (1, None));
    // the SE(2) run starts from the same frequency
    let f3 = linear_modes(&build::se3_beam(&spec).unwrap()).unwrap()[1].frequency_hz;
    let f2 = linear_modes(build::model(&spec).unwrap().as_ref()).unwrap()[0].frequency_hz;
    assert!((f2 - f3).abs() <= 1e-9 * f3, "{f2} vs {f3}");
    assert_eq!(build::params(&spec, 1).problem.mode, 1);
    assert_eq!(build::params_as_given(&spec, 1).problem.mode, 2);
    // a partner mode out of the plane, or a whirl, leave it
    let mut partner = rect(2, ",\n  \"integration\": { \"phase_condition\": \"poincare\" }");
    partner.nnm.partner_mode = Some(1);
    let (_, c) = resolve(&partner, Purpose::Orbit).unwrap();
    assert!(c.kind == ModelKind::Se3 && c.reason.starts_with("nnm.partner_mode = 1"), "{}", c.reason);
}

#[test]
fn spatial_scenes_run_on_se3_and_say_why() {
    // an out-of-plane load
    let load = rect(2, ",\n  \"loads\": [ { \"at\": \"end\", \"force_n\": [0.0, 0.0, 1.0] } ]");
    let (_, c) = resolve(&load, Purpose::Static).unwrap();
    assert_eq!(c.kind, ModelKind::Se3);
    assert!(c.reason.starts_with("loads[0]: out of the x-y plane"), "{}", c.reason);
    // a moment about x
    let twist = rect(2, ",\n  \"loads\": [ { \"at\": \"end\", \"moment_nm\": [1.0, 0.0, 0.0] } ]");
    assert!(resolve(&twist, Purpose::Static).unwrap().1.reason.starts_with("loads[0]"));
    // an L-frame (no kind)
    let frame = JobSpec::from_json(&include_str!("../../../jobs/l-frame-nnm1-se3.json").replace("\"kind\": \"se3\",", "")).unwrap();
    assert_eq!(frame.model.kind, ModelKind::Auto);
    let (_, c) = resolve(&frame, Purpose::Orbit).unwrap();
    assert_eq!(c.kind, ModelKind::Se3);
    assert!(c.reason.starts_with("beam.members: a frame"), "{}", c.reason);
    // a support the plane has no name for: u2 fixed, u1 free
    let roller = rect(2, "").beam.supports.end.clone();
    assert_eq!(roller, SupportSpec::Kind(Support::Clamped));
    let mut spec = rect(2, "");
    spec.beam.supports.end = SupportSpec::Fixed(vec![crate::job::spec::Component::U2, crate::job::spec::Component::U3]);
    let (_, c) = resolve(&spec, Purpose::Orbit).unwrap();
    assert!(c.kind == ModelKind::Se3 && c.reason.starts_with("beam.supports.end"), "{}", c.reason);
    // a square section: the first modes are a degenerate pair with no plane of its own
    let square = JobSpec::from_json(include_str!("../../../jobs/square-cantilever-whirl-se3.json")).unwrap();
    let mut square = square;
    (square.model.kind, square.integration.whirl, square.nnm.partner_mode) = (ModelKind::Auto, false, None);
    let (_, c) = resolve(&square, Purpose::Orbit).unwrap();
    assert_eq!(c.kind, ModelKind::Se3);
    assert!(c.reason.starts_with("nnm.mode = 1: ") && (c.reason.contains("degenerate") || c.reason.contains("out of the plane")), "{}", c.reason);
    // the modes of a spatial section are listed in all planes
    assert_eq!(resolve(&rect(2, ""), Purpose::Modes).unwrap().1.kind, ModelKind::Se3);
}

/// SE(3)-only fields without an out-of-plane section are refused with what auto needs.
#[test]
fn spatial_fields_need_a_spatial_section() {
    let text = CC.replace("\n}", ",\n  \"loads\": [ { \"at\": \"end\", \"force_n\": [0.0, 0.0, 1.0] } ]\n}");
    let e = JobSpec::from_json(&text).unwrap_err();
    assert_eq!(e.field, "loads[0].force_n");
    assert!(e.message.contains("out-of-plane data"), "{}", e.message);
    let text = CC.replace("\"clamped\" }", "[\"u1\", \"u2\"] }");
    assert_eq!(JobSpec::from_json(&text).unwrap_err().field, "beam.supports.end");
}

//! Frames in the spec: `beam.members`, reference vectors and supports as fixed components,
//! each bad value refused with its field named.

use super::*;
use crate::job::build;

const L_FRAME: &str = include_str!("../../../jobs/l-frame-nnm1-se3.json");

fn err(text: &str) -> String {
    JobSpec::from_json(text).map(|_| "accepted".to_string()).unwrap_or_else(|e| e.field)
}

fn frequencies(text: &str, count: usize) -> Vec<f64> {
    let spec = JobSpec::from_json(text).unwrap();
    crate::modal::linear_modes(build::model(&spec).unwrap().as_ref()).unwrap()[..count].iter().map(|m| m.frequency_hz).collect()
}

#[test]
fn frame_fields_are_validated_by_name() {
    let spec = JobSpec::from_json(L_FRAME).unwrap();
    assert_eq!(spec.beam.members.len(), 2);
    let se2 = L_FRAME.replace("\"kind\": \"se3\"", "\"kind\": \"se2\"").replace(",\n      \"width_m\": 0.01,\n      \"height_m\": 0.01", "");
    assert_eq!(err(&se2), "beam.members");
    assert_eq!(err(&L_FRAME.replace("\"elements\": 30", "\"elements\": 31")), "beam.elements");
    assert_eq!(err(&L_FRAME.replace("\"length_m\": 1.0", "\"length_m\": 1.1")), "beam.length_m");
    assert_eq!(err(&L_FRAME.replace("[1.0, 0.0, 0.0]", "[0.0, 0.0, 0.0]")), "beam.members[0].direction");
    assert_eq!(
        err(&L_FRAME
            .replace("\"length_m\": 0.5, \"elements\": 15 }\n    ]", "\"length_m\": 0.5, \"elements\": 15, \"reference_vector\": [0.0, 2.0, 0.0] }\n    ]")),
        "beam.members[1].reference_vector"
    );
    assert_eq!(
        err(&L_FRAME.replace("\"elements\": 15 }\n    ]", "\"elements\": 0 }\n    ]").replace("\"elements\": 30", "\"elements\": 15")),
        "beam.members[1].elements"
    );
    // a member along the plane normal of a non-planar frame needs its own reference vector
    let spatial = L_FRAME
        .replace("\"elements\": 15 }\n    ]", "\"elements\": 5 },\n      { \"direction\": [0.0, 0.0, 1.0], \"length_m\": 0.5, \"elements\": 10 }\n    ]")
        .replace("\"length_m\": 1.0", "\"length_m\": 1.5");
    assert_eq!(err(&spatial), "beam.members[2].reference_vector");
    let fixed = spatial.replace("\"elements\": 10 }", "\"elements\": 10, \"reference_vector\": [1.0, 0.0, 0.0] }");
    assert_eq!(err(&fixed), "accepted");
}

#[test]
fn supports_may_list_fixed_components() {
    let with = |start: &str, end: &str| {
        L_FRAME.replace("\"start\": \"clamped\"", &format!("\"start\": {start}")).replace("\"end\": \"free\"", &format!("\"end\": {end}"))
    };
    // a list of all six is the clamp, bit for bit
    assert_eq!(frequencies(&with("[\"u1\", \"u2\", \"u3\", \"r1\", \"r2\", \"r3\"]", "[]"), 6), frequencies(L_FRAME, 6));
    let s = JobSpec::from_json(&with("[\"u1\", \"u2\", \"u3\"]", "\"free\"")).unwrap();
    assert_eq!(s.beam.supports.start.fixed(), crate::beam::se3_beam::Fixed6::from(Support::Pinned));
    // two free rotations without the third do not form a subgroup
    assert_eq!(err(&with("[\"u1\", \"u2\", \"u3\", \"r1\"]", "\"free\"")), "beam.supports.start");
    assert_eq!(err(&with("\"clamped\"", "[\"u1\", \"u2\", \"u3\", \"r3\"]")), "beam.supports.end");
    let e = JobSpec::from_json(&with("\"glued\"", "\"free\"")).unwrap_err();
    assert!(e.field == "beam.supports.start" && e.message.contains("list of fixed components"), "{e}");
    assert_eq!(err(&with("[\"u4\"]", "\"free\"")), "beam.supports.start");
    assert_eq!(err(&with("[]", "[]")), "beam.supports");
    let cc = include_str!("../../../jobs/cc-nnm1-se2.json").replace("\"start\": \"clamped\"", "\"start\": [\"u1\"]");
    assert_eq!(err(&cc), "beam.supports.start");
}

/// One member along x is the straight SE(3) beam exactly; along a skew direction the same
/// spectrum to round-off.
#[test]
fn a_single_member_is_the_straight_beam_in_any_direction() {
    let straight = include_str!("../../../jobs/cantilever-nnm1-se2.json")
        .replace("\"kind\": \"se2\"", "\"kind\": \"se3\"")
        .replace("\"shear_factor\": 0.8333333333333334", "\"shear_factor\": 0.8333333333333334, \"width_m\": 0.01, \"height_m\": 0.01");
    let member =
        |d: &str| straight.replace("\"supports\"", &format!("\"members\": [{{ \"direction\": {d}, \"length_m\": 1.0, \"elements\": 30 }}],\n    \"supports\""));
    let f0 = frequencies(&straight, 12);
    assert_eq!(frequencies(&member("[2.0, 0.0, 0.0]"), 12), f0);
    let skew = frequencies(&member("[1.0, -2.0, 0.5]"), 12);
    let worst = f0.iter().zip(&skew).map(|(a, b)| (a - b).abs() / a).fold(0.0, f64::max);
    eprintln!("single member along (1, -2, 0.5) against x: first 12 frequencies within {worst:.1e}");
    assert!(worst < 1e-8);
}

struct Collect(Vec<crate::nnm::BranchPoint>);

impl crate::nnm::Sink for Collect {
    fn accept(&mut self, p: &crate::nnm::BranchPoint) -> Result<(), String> {
        self.0.push(p.clone());
        Ok(())
    }
}

/// The shipped L-frame job's NNM1 branch starts and grows: its first three points converge,
/// the first at the trapezoidal rule's linear frequency of mode 1 (10.05 Hz, out of plane) to
/// 1e-5, with the tip amplitude rising; the orbits stay out of the plane (the tip's in-plane
/// displacement at rest is second order, below 1 % of its out-of-plane one).
#[test]
fn the_l_frame_nnm1_branch_runs() {
    let mut spec = JobSpec::from_json(L_FRAME).unwrap();
    spec.continuation.max_points = 3;
    let model = build::model(&spec).unwrap();
    let modes = crate::modal::linear_modes(model.as_ref()).unwrap();
    assert_eq!(crate::modal::plane_of(model.as_ref(), &modes[0]).unwrap().0, crate::modal::Plane::OutOfPlane);
    let x = std::f64::consts::PI / spec.integration.steps_per_period as f64;
    let f_h = modes[0].frequency_hz * x.atan() / x;
    let mut sink = Collect(vec![]);
    build::continuation(&spec, model.as_ref(), 1).run(None, 0, &mut sink).unwrap();
    let p = &sink.0;
    assert_eq!(p.len(), 3);
    let tip = model.config_len() / crate::beam::se3_beam::NODE_LEN - 1;
    for (k, pt) in p.iter().enumerate() {
        let q = &pt.checkpoint.q_base;
        // the tip's translation from its reference frame, whose axes are the global ones
        let d = crate::beam::se3_beam::Motion::of(q, tip).u;
        eprintln!(
            "point {k}: {:.6} Hz (linear {f_h:.6}), tip {:.4} thicknesses, tip at rest: out of plane {:.2e} m, in plane {:.2e} m, residual {:.1e}",
            pt.frequency_hz,
            pt.probes[0][0],
            d.z.abs(),
            d.xy().norm(),
            pt.residual
        );
        assert!(d.xy().norm() < 1e-2 * d.z.abs());
        if k > 0 {
            assert!(pt.probes[0][0] > p[k - 1].probes[0][0]);
        }
    }
    assert!((p[0].frequency_hz / f_h - 1.0).abs() < 1e-5, "{} vs {f_h}", p[0].frequency_hz);
}

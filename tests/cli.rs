//! The command line as a user meets it: real binary, shipped job specs, bad input.

use std::io::Write;
use std::process::{Command, Stdio};

fn lienm(args: &[&str], stdin: Option<&str>) -> (i32, String, String) {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    if let Some(s) = stdin {
        child.stdin.take().unwrap().write_all(s.as_bytes()).unwrap();
    }
    drop(child.stdin.take());
    let out = child.wait_with_output().unwrap();
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into(), String::from_utf8_lossy(&out.stderr).into())
}

/// A reader that stops early (`lienm modes ... | head -1`) ends the command quietly, not with a
/// panic over the broken pipe.
#[test]
fn a_closed_stdout_pipe_ends_quietly() {
    let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
        .args(["modes", "jobs/cc-nnm1-se2.json", "--count", "40"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // closed before the modes are computed, so the first line already meets a broken pipe
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success() && !err.contains("panicked"), "{:?}: {err}", out.status);
}

#[test]
fn modes_json_lists_labelled_modes() {
    let (code, out, err) = lienm(&["modes", "jobs/cantilever-nnm1-se2.json", "--count", "8", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let modes = v["modes"].as_array().unwrap();
    assert_eq!(modes.len(), 8);
    assert_eq!(modes[0]["index"], 1);
    assert!((modes[0]["frequency_hz"].as_f64().unwrap() - 8.35).abs() < 0.05);
    assert_eq!(modes[7]["kind"], "axial");
    assert_eq!(modes[0]["kind"], "bending");
}

/// The L-frame's modes alternate out of and in its plane (10.05, 11.13, 28.17, 30.34 Hz); a
/// planar model prints no plane column.
#[test]
fn modes_of_the_l_frame_are_labelled_in_or_out_of_plane() {
    let (code, out, err) = lienm(&["modes", "jobs/l-frame-nnm1-se3.json", "--count", "4", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let planes: Vec<&str> = v["modes"].as_array().unwrap().iter().map(|m| m["plane"].as_str().unwrap()).collect();
    assert_eq!(planes, ["out_of_plane", "in_plane", "out_of_plane", "in_plane"]);
    assert!((v["modes"][0]["frequency_hz"].as_f64().unwrap() - 10.05).abs() < 0.01);
    assert!(v["modes"][0]["out_of_plane_share"].as_f64().unwrap() > 0.999);
    let (code, out, _) = lienm(&["modes", "jobs/l-frame-nnm1-se3.json", "--count", "2"], None);
    assert!(code == 0 && out.contains("plane") && out.contains("out_of_plane") && out.contains("in_plane"), "{out}");
    let (_, out, _) = lienm(&["modes", "jobs/cantilever-nnm1-se2.json", "--count", "2"], None);
    assert!(!out.contains("plane"), "{out}");
}

#[test]
fn static_roll_up_closes_the_circle() {
    let (code, out, err) = lienm(&["static", "jobs/static-rollup.json", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (x, y) = (v["tip"]["x_m"].as_f64().unwrap(), v["tip"]["y_m"].as_f64().unwrap());
    assert!((x * x + y * y).sqrt() < 1e-8, "tip at ({x}, {y})");
    assert_eq!(v["nodes"].as_array().unwrap().len(), 31);
}

/// `lienm static` on SE(3): the tip in 3D and where the lowest tangent eigenvalue changes
/// sign (Prandtl's lateral-torsional buckling load, 34.40 N, of the 50 N tip load).
#[test]
fn static_se3_reports_the_tip_in_3d_and_the_loss_of_stability() {
    let (code, out, err) = lienm(&["static", "jobs/static-lateral-torsional-se3.json", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let tip = &v["tip"];
    // PL³/(3EI) = 3.81 mm down in the stiff plane, nothing out of it
    assert!((tip["y_m"].as_f64().unwrap() + 3.81e-3).abs() < 2e-5, "{tip}");
    assert_eq!(tip["z_m"].as_f64().unwrap(), 0.0);
    assert_eq!(tip["rotation_vector_rad"].as_array().unwrap().len(), 3);
    assert_eq!(v["steps"].as_array().unwrap().len(), 20);
    assert_eq!(v["eigenvalue_normalisation"], "reference_tangent");
    let p_cr = 50.0 * v["stability_loss"]["load_factor"].as_f64().unwrap();
    assert!((p_cr / 34.4006 - 1.0).abs() < 0.01, "{p_cr}");
    assert_eq!(v["model"]["chosen"], "se3");
}

#[test]
fn bad_specs_fail_cleanly_with_the_field_named() {
    let good = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/jobs/cc-nnm1-se2.json")).unwrap();
    let cases = [
        ("{ not json", "line"),
        (&good.replace("\"elements\": 30", "\"elements\": 0") as &str, "beam.elements"),
        (&good.replace("\"elements\": 30", "\"elements\": 99999999"), "beam.elements"),
        (&good.replace("\"area_m2\": 0.0001", "\"area_m2\": -1.0"), "beam.section.area_m2"),
        (&good.replace("\"thickness_m\"", "\"thicknes_m\""), "thicknes_m"),
        (&good.replace("\"length_m\": 1.0", "\"length_m\": 0.0"), "beam.length_m"),
        (&good.replace("\"steps_per_period\": 256", "\"steps_per_period\": 2"), "integration.steps_per_period"),
        ("", "EOF"),
    ];
    for (text, needle) in cases {
        let (code, out, err) = lienm(&["modes", "-"], Some(text));
        assert_eq!(code, 2, "input {needle}: expected exit 2, stderr {err}");
        assert!(out.is_empty());
        assert!(err.contains(needle), "stderr should name {needle}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (code, _, err) = lienm(&["modes", "no/such/file.json"], None);
    assert_eq!(code, 2);
    assert!(err.contains("no/such/file.json"));
    let (code, _, err) = lienm(&["static", "jobs/cc-nnm1-se2.json"], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("loads"));
}

/// `bench --hard --quick` runs every hard case for a few points and writes its section over
/// the file's own, keeping the rest: the statics close the circle in one load step, no point
/// is non-finite, and the extreme rows the engine cannot run say why.
#[test]
fn bench_hard_quick_writes_its_section_and_keeps_the_rest() {
    let out = std::env::temp_dir().join(format!("lienm-bench-hard-{}.md", std::process::id()));
    std::fs::write(&out, "# lienm benchmarks\n\n## Cost\n\nkept 1\n\n## Campaign throughput\n\nkept 2\n").unwrap();
    let (code, _, err) = lienm(&["bench", "--hard", "--quick", "--out", out.to_str().unwrap()], None);
    assert_eq!(code, 0, "{err}");
    let md = std::fs::read_to_string(&out).unwrap();
    let _ = std::fs::remove_file(&out);
    let (cost, hard, thru) = (md.find("## Cost").unwrap(), md.find("## Hard cases").unwrap(), md.find("## Campaign throughput").unwrap());
    assert!(cost < hard && hard < thru && md.contains("kept 1") && md.contains("kept 2"), "{md}");
    let rows: Vec<Vec<&str>> =
        md.lines().filter(|l| l.starts_with("| cantilever NNM1") || l.starts_with("| clamped-clamped NNM1")).map(|l| l.split(" | ").collect()).collect();
    assert_eq!(rows.len(), 15, "{md}");
    for r in &rows {
        assert_eq!(r[12], "0", "non-finite points: {r:?}");
        // a row ran its three points, or says why it could not start
        assert!(r[3] == "max_points" && r[4] == "3" || r[3].starts_with("error: ") && r[4] == "0", "{r:?}");
    }
    for name in ["cantilever NNM1, 4096 steps", "120 elements", "slender 1 mm", "stocky 50 mm", "10 m long", "largest legal E"] {
        assert!(rows.iter().any(|r| r[0].contains(name)), "no row {name}");
    }
    // rolled twice round: one load step closes the tip on the root on 1, 10 and 30 elements
    let rolls: Vec<Vec<&str>> =
        md.lines().filter(|l| ["| 1 |", "| 10 |", "| 30 |"].iter().any(|p| l.starts_with(p))).map(|l| l.split(" | ").collect()).collect();
    assert_eq!(rolls.len(), 3, "{md}");
    for r in rolls {
        assert_eq!(r[1], "1", "{r:?}");
        assert!(r[3].parse::<f64>().unwrap() < 1e-12, "tip distance {r:?}");
    }
}

#[test]
fn simulate_reports_period_and_energy() {
    let (code, out, err) = lienm(&["simulate", "jobs/cc-nnm1-se2.json", "--amplitude", "0.0001", "--periods", "2", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let (p, lin) = (v["period_s"].as_f64().unwrap(), v["linear_period_s"].as_f64().unwrap());
    assert!(((p - lin) / lin).abs() < 1e-4, "{p} vs {lin}");
    assert!(v["energy_drift_rel"].as_f64().unwrap().abs() < 1e-6);
    // the mid-span probe sees the release amplitude (mode 1 peaks at mid-span)
    let mid = v["probes"][0]["transverse_m"].as_f64().unwrap();
    assert!((mid - 1e-4).abs() < 1e-6, "mid-span amplitude {mid}");
    let (code, _, err) = lienm(&["simulate", "jobs/cc-nnm1-se2.json", "--amplitude", "-1"], None);
    assert_eq!(code, 2);
    assert!(err.contains("--amplitude"));
}

fn temp_db(tag: &str) -> String {
    let dir = std::env::temp_dir().join(format!("lienm-test-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir.join("lienm.db").to_string_lossy().into_owned()
}

/// The 6-element, 64-step clamped-clamped NNM1 job, stopping after `max_points` points.
fn small_cc_spec(max_points: usize) -> serde_json::Value {
    let mut spec: serde_json::Value = serde_json::from_str(include_str!("../jobs/cc-nnm1-se2.json")).unwrap();
    spec["beam"]["elements"] = 6.into();
    spec["integration"]["steps_per_period"] = 64.into();
    spec["continuation"] = serde_json::json!({ "max_points": max_points, "initial_step": 0.1 });
    spec
}

/// Runs `small_cc_spec(points)` into `db`; the job's id.
fn run_small_cc(db: &str, points: usize) -> String {
    let (code, out, err) = lienm(&["run", "-", "--db", db, "--json"], Some(&small_cc_spec(points).to_string()));
    assert_eq!(code, 0, "{err}");
    serde_json::from_str::<serde_json::Value>(&out).unwrap()["job_id"].as_str().unwrap().to_string()
}

/// `lienm run` stores every point in a real SQLite file; `lienm points` reads them back with the
/// interface's fields; `lienm resume` continues at the next seq with a larger limit.
#[test]
fn run_points_and_resume_through_a_real_sqlite_file() {
    let db = temp_db("run");
    let mut spec = small_cc_spec(4);
    let (code, out, err) = lienm(&["run", "-", "--db", &db, "--json"], Some(&spec.to_string()));
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["points"], 4);
    assert_eq!(v["stop_reason"], "max_points");
    assert!(err.contains("point    3"), "progress on stderr: {err}");
    assert!(err.contains("4/4 points"), "limits in the progress line: {err}");
    let job = v["job_id"].as_str().unwrap().to_string();
    let (code, out, err) = lienm(&["resume", &job, "--db", &db, "--max-points", "6", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["points"], 6);
    let (code, out, err) = lienm(&["points", &job, "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.len(), 6);
    for (i, p) in pts.iter().enumerate() {
        assert_eq!(p["seq"], i);
        for f in ["frequency_hz", "period_s", "energy_j"] {
            assert!(p[f].as_f64().unwrap() > 0.0, "{f}");
        }
        assert!(p["probes"][0]["transverse"].as_f64().unwrap() > 0.0);
        assert!(p["probes"][0]["axial"].as_f64().is_some());
        assert!(p["stable"].is_boolean());
    }
    let (code, out, err) = lienm(&["jobs", "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["jobs"][0]["id"], job.as_str(), "{v}");
    assert_eq!(v["jobs"][0]["state"], "succeeded", "{v}");
    assert_eq!(v["jobs"][0]["model"], "se2", "{v}");
    let (code, out, _) = lienm(&["jobs", "--db", &db, "--state", "failed"], None);
    assert_eq!((code, out.lines().count()), (0, 1), "{out}");
    let (code, _, err) = lienm(&["jobs", "--db", &db, "--state", "sleeping"], None);
    assert_eq!(code, 2);
    assert!(err.contains("--state"), "{err}");
    let (code, _, err) = lienm(&["points", "nosuchjob", "--db", &db], None);
    assert_eq!(code, 2, "{err}");
    // continuation needs rho_inf = 1 (full-period shooting: half periods need it anyway)
    spec["integration"]["half_period"] = false.into();
    spec["integration"]["rho_inf"] = 0.8.into();
    let (code, _, err) = lienm(&["run", "-", "--db", &db], Some(&spec.to_string()));
    assert_eq!(code, 2);
    assert!(err.contains("integration.rho_inf"), "{err}");
}

/// Every plot kind renders well-formed SVG from a stored branch.
#[test]
fn plot_kinds_render_from_a_stored_branch() {
    let db = temp_db("plot");
    let spec = small_cc_spec(5);
    let (code, out, err) = lienm(&["run", "-", "--db", &db, "--json"], Some(&spec.to_string()));
    assert_eq!(code, 0, "{err}");
    let job = serde_json::from_str::<serde_json::Value>(&out).unwrap()["job_id"].as_str().unwrap().to_string();
    for kind in ["fep", "amplitude", "history", "phase", "spectrum", "shape"] {
        let file = std::path::Path::new(&db).with_file_name(format!("{kind}.svg"));
        let (code, _, err) = lienm(&["plot", &job, "--db", &db, "--kind", kind, "--out", file.to_str().unwrap()], None);
        assert_eq!(code, 0, "{kind}: {err}");
        let svg = std::fs::read_to_string(&file).unwrap();
        assert!(svg.starts_with("<?xml") && svg.trim_end().ends_with("</svg>"), "{kind}");
        assert_eq!(svg.matches("<svg").count(), svg.matches("</svg>").count());
        assert!(svg.contains("class=\"series\"") || svg.contains("class=\"point\""), "{kind} has no data");
    }
    let (code, _, err) = lienm(&["plot", &job, "--db", &db, "--kind", "pie", "--out", "/dev/null"], None);
    assert_eq!(code, 2, "{err}");
    // `lienm run` wrote its own frequency-energy plot next to the database
    let own = std::path::Path::new(&db).with_file_name(format!("lienm-{job}-fep.svg"));
    assert!(own.exists());
}

/// A job that starts by branch switching (`nnm.switch`, docs/tongues.md) takes
/// its first orbit from a point of another stored job, stores it as its own point 0 and
/// continues; a source job that is not stored, or has another model, fails the job with the
/// field named, and a bad amplitude is refused before anything is stored.
#[test]
fn a_switching_job_starts_from_another_jobs_point() {
    let db = temp_db("switch");
    let source = run_small_cc(&db, 5);
    let switching = |job: &str, elements: usize, amplitude: f64| {
        let mut spec = small_cc_spec(3);
        spec["beam"]["elements"] = elements.into();
        spec["nnm"]["switch"] = serde_json::json!({ "job": job, "seq": 4, "mode": 3, "amplitude_m": amplitude });
        spec.to_string()
    };
    let (code, out, err) = lienm(&["run", "-", "--db", &db, "--json"], Some(&switching(&source, 6, 1e-6)));
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["points"], 3, "{v}");
    let job = v["job_id"].as_str().unwrap().to_string();
    let (code, out, err) = lienm(&["points", &job, "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let pts = v["points"].as_array().unwrap();
    assert_eq!(pts.iter().map(|p| p["seq"].as_i64().unwrap()).collect::<Vec<_>>(), [0, 1, 2]);
    assert_eq!(pts[0]["fold"], false, "the first point of a branch is no fold");
    for (bad, what) in [(switching("nosuchjob", 6, 1e-6), "no job nosuchjob"), (switching(&source, 8, 1e-6), "another beam, model or integration")] {
        let (code, _, err) = lienm(&["run", "-", "--db", &db], Some(&bad));
        assert_eq!(code, 1, "{err}");
        assert!(err.contains("nnm.switch") && err.contains(what), "{err}");
    }
    let (code, _, err) = lienm(&["run", "-", "--db", &db], Some(&switching(&source, 6, -1.0)));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("nnm.switch.amplitude_m"), "{err}");
}

/// `"onto": "whirl"`: a whirl job starts from a point of a planar job traced from rest on the
/// same square cantilever (6 elements, 32 steps), its first point a whirl (the tip's radius the
/// planar amplitude, the frequency above the planar one) marked as a switch, and continues; a
/// source that is itself a whirl (not from rest) fails the job with the field named.
#[test]
fn a_whirl_is_switched_onto_from_a_planar_job() {
    let db = temp_db("whirlswitch");
    let coarse = |text: &str, points: usize| {
        let mut spec: serde_json::Value = serde_json::from_str(text).unwrap();
        spec["beam"]["elements"] = 6.into();
        spec["integration"]["steps_per_period"] = 32.into();
        spec["continuation"]["max_points"] = points.into();
        spec
    };
    let mut planar = coarse(include_str!("../jobs/square-cantilever-nnm1-se3.json"), 3);
    planar["nnm"]["start_amplitude_m"] = 0.02.into();
    let (code, out, err) = lienm(&["run", "-", "--db", &db, "--json"], Some(&planar.to_string()));
    assert_eq!(code, 0, "{err}");
    let source = serde_json::from_str::<serde_json::Value>(&out).unwrap()["job_id"].as_str().unwrap().to_string();
    let whirl = |job: &str| {
        let mut spec = coarse(include_str!("../jobs/square-cantilever-whirl-se3.json"), 2);
        spec["nnm"] = serde_json::json!({ "mode": 2, "switch": { "job": job, "seq": 2, "mode": 1, "onto": "whirl" } });
        spec.to_string()
    };
    let (code, out, err) = lienm(&["run", "-", "--db", &db, "--json"], Some(&whirl(&source)));
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["points"], 2, "{v}");
    let switched = v["job_id"].as_str().unwrap().to_string();
    let points = |job: &str| {
        let (code, out, err) = lienm(&["points", job, "--db", &db, "--json"], None);
        assert_eq!(code, 0, "{err}");
        serde_json::from_str::<serde_json::Value>(&out).unwrap()["points"].as_array().unwrap().clone()
    };
    let (p, w) = (points(&source), points(&switched));
    let tip = |x: &serde_json::Value| x["probes"][0]["transverse"].as_f64().unwrap();
    let hz = |x: &serde_json::Value| x["frequency_hz"].as_f64().unwrap();
    assert!((tip(&w[0]) / tip(&p[2]) - 1.0).abs() < 1e-2, "radius {} against the planar {}", tip(&w[0]), tip(&p[2]));
    assert!(hz(&w[0]) > hz(&p[2]), "the whirl {} Hz, the planar orbit {}", hz(&w[0]), hz(&p[2]));
    assert_eq!(w[0]["fold"], false);
    let (code, _, err) = lienm(&["run", "-", "--db", &db], Some(&whirl(&switched)));
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("nnm.switch") && err.contains("not traced from rest"), "{err}");
}

/// `lienm crossings` recomputes a mode's Floquet ratio at every stored point: near rest it is
/// the mode's frequency as the time step sees it over the orbit's (the trapezoidal rule's
/// `N f/π atan(π f_k/(N f))`), every pick is sure, and on this short branch no integer is
/// passed. A mode the model does not have is refused.
#[test]
fn crossings_gives_each_points_floquet_ratio() {
    let db = temp_db("crossings");
    let job = run_small_cc(&db, 4);
    let (code, out, err) = lienm(&["modes", "-", "--json"], Some(&small_cc_spec(4).to_string()));
    assert_eq!(code, 0, "{err}");
    let f3 = serde_json::from_str::<serde_json::Value>(&out).unwrap()["modes"][2]["frequency_hz"].as_f64().unwrap();
    let (code, out, err) = lienm(&["crossings", &job, "--mode", "3", "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    let ratios = v["ratios"].as_array().unwrap();
    assert_eq!(ratios.len(), 4);
    for r in ratios {
        let f = r["frequency_hz"].as_f64().unwrap();
        let expected = lienm::nnm::harmonics::discrete_frequency(f3, f, 64) / f;
        let ratio = r["ratio"].as_f64().unwrap();
        assert!((ratio - expected).abs() < 2e-3 * expected, "seq {}: ratio {ratio}, expected {expected}", r["seq"]);
        assert!(r["pick_distance"].as_f64().unwrap() < v["sure_distance"].as_f64().unwrap());
        // a stable planar orbit: the mode's multiplier on the unit circle
        assert!((r["modulus"].as_f64().unwrap() - 1.0).abs() < 1e-9, "seq {}: {}", r["seq"], r["modulus"]);
    }
    assert_eq!(v["crossings"].as_array().unwrap().len(), 0, "{v}");
    for bad in ["0", "999"] {
        let (code, _, err) = lienm(&["crossings", &job, "--mode", bad, "--db", &db], None);
        assert_eq!(code, 2, "{err}");
        assert!(err.contains("--mode"), "{err}");
    }
}

/// `lienm simulate` releases the cantilever statically by default (bending, no stretch) and,
/// with `--release mode`, from the scaled linear mode, whose steps the integrator cannot take
/// whole are split and counted.
#[test]
fn simulate_releases_statically_or_from_the_mode() {
    let (code, out, err) = lienm(&["simulate", "jobs/cantilever-nnm1-se2.json", "--amplitude", "0.05", "--periods", "2", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["release"], "static");
    let e = &v["initial_strain_energy"];
    assert!(e["bending_j"].as_f64().unwrap() > 100.0 * e["axial_j"].as_f64().unwrap(), "{e}");
    assert!(v["max_energy_deviation_rel"].as_f64().unwrap() < 1e-4);
    let (code, out, err) = lienm(&["simulate", "jobs/cantilever-nnm1-se2.json", "--amplitude", "0.05", "--periods", "4", "--release", "mode", "--json"], None);
    assert_eq!(code, 0, "{err}");
    let v: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!(v["release"], "mode");
    assert!(v["subdivided_steps"].as_u64().unwrap() > 0 && v["substeps"].as_u64().unwrap() > v["subdivided_steps"].as_u64().unwrap());
    assert!(v["initial_strain_energy"]["axial_j"].as_f64().unwrap() > v["initial_strain_energy"]["bending_j"].as_f64().unwrap());
    // the von Karman model has no static release: asked for, it is refused by name
    let (code, _, err) = lienm(&["simulate", "jobs/cantilever-nnm1-vk.json", "--amplitude", "0.01", "--release", "static"], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--release static"), "{err}");
}

/// A spec is one JSON document: bytes after it are refused, whitespace is not.
#[test]
fn trailing_bytes_after_the_spec_are_refused() {
    let good = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/jobs/cc-nnm1-se2.json")).unwrap();
    let (code, _, err) = lienm(&["modes", "-"], Some(&format!("{good} xyz")));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("trailing"), "{err}");
    let (code, _, err) = lienm(&["modes", "-", "--count", "1"], Some(&format!("{good}\n\n")));
    assert_eq!(code, 0, "{err}");
}

/// The commands that read stored jobs do not create a database where none was; `lienm run`
/// refuses a static spec (its loads would be ignored).
#[test]
fn reading_commands_leave_a_missing_database_alone() {
    let db = temp_db("missing");
    std::fs::remove_file(&db).ok();
    for args in
        [vec!["jobs", "--db", &db], vec!["points", "x", "--db", &db], vec!["resume", "x", "--db", &db], vec!["crossings", "x", "--mode", "2", "--db", &db]]
    {
        let (code, _, err) = lienm(&args, None);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains("no such database"), "{err}");
        assert!(!std::path::Path::new(&db).exists(), "{args:?} created {db}");
    }
    let (code, _, err) = lienm(&["run", "jobs/static-rollup.json", "--db", &db], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("loads"), "{err}");
}

/// `lienm serve` beyond loopback needs a token or `--insecure`; logs to a pipe carry no colour
/// codes.
#[test]
fn serve_beyond_loopback_needs_a_token_and_logs_plain_text() {
    let db = temp_db("exposed");
    let (code, _, err) = lienm(&["serve", "--db", &db, "--bind", "0.0.0.0:0"], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--insecure") && err.contains("LIENM_TOKEN"), "{err}");
    assert!(!err.contains('\u{1b}'), "colour codes in {err:?}");
    for extra in [&["--insecure"][..], &["--token", "s3cret"][..]] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_lienm"))
            .args(["serve", "--db", &db, "--bind", "0.0.0.0:0"])
            .args(extra)
            .env("RUST_LOG", "info")
            .env_remove("LIENM_TOKEN")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        let mut line = String::new();
        std::io::BufRead::read_line(&mut std::io::BufReader::new(child.stdout.take().unwrap()), &mut line).unwrap();
        assert!(line.starts_with("lienm: listening on http://0.0.0.0:"), "{extra:?}: {line:?}");
        assert!(Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap().success());
        let out = child.wait_with_output().unwrap();
        assert!(out.status.success(), "{:?}", out.status);
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(log.contains("serving"), "{log}");
        assert!(!log.contains('\u{1b}'), "colour codes in {log:?}");
    }
}

/// Every subcommand's help describes each of its arguments and ends with an example.
#[test]
fn every_subcommand_help_describes_its_arguments_with_an_example() {
    for cmd in
        ["modes", "simulate", "run", "resume", "campaign", "campaign-results", "jobs", "points", "crossings", "plot", "serve", "worker", "bench", "static"]
    {
        let (code, out, err) = lienm(&[cmd, "--help"], None);
        assert_eq!(code, 0, "{cmd}: {err}");
        assert!(out.contains("Example: "), "{cmd} has no example:\n{out}");
        for line in out.lines().filter(|l| l.starts_with("  -") || l.starts_with("  <")) {
            let words = line.split_whitespace().filter(|w| !w.starts_with('-') && !w.starts_with('<') && !w.ends_with(',')).count();
            assert!(words > 0, "{cmd}: undocumented argument {line:?}");
        }
    }
}

/// A `--db` that names no database this build opens is bad input, said plainly (a password in
/// it is not echoed); an unreachable server is a run failure naming the cause.
#[test]
fn a_bad_db_url_is_refused_with_a_clear_error() {
    for (args, want) in [
        (vec!["jobs", "--db", "mysql://u:pw@h/d"], "unsupported scheme mysql://"),
        (vec!["worker", "--db", "redis://h"], "unsupported scheme redis://"),
        (vec!["serve", "--db", "sqlite://"], "no file named"),
        (vec!["worker", "--db", "x.db", "--concurrency", "0"], "--concurrency"),
        (vec!["serve", "--db", "x.db", "--lease-s", "0"], "--lease-s"),
    ] {
        let (code, _, err) = lienm(&args, None);
        assert_eq!(code, 2, "{args:?}: {err}");
        assert!(err.contains(want) && !err.contains("pw@"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    let (code, _, err) = lienm(&["jobs", "--db", "postgres://u:pw@127.0.0.1:1/d"], None);
    assert_eq!(code, 1, "{err}");
    assert!(err.contains("Connection refused") && err.contains("u:***@") && !err.contains(":pw@"), "{err}");
    let (code, _, err) = lienm(&["serve", "--db", "postgres://u@127.0.0.1:1/d", "--max-db-pages", "10"], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("--max-db-pages"), "{err}");
}

/// `lienm campaign` queues the example campaign's four jobs (two meshes by two step counts) and
/// `lienm campaign-results` lists them; a campaign with one refused combination is bad input
/// naming it and queues nothing.
#[test]
fn campaign_queues_every_combination_or_none() {
    let db = temp_db("campaign");
    let mut bad: serde_json::Value = serde_json::from_str(include_str!("../jobs/campaign-cc-mesh-steps.json")).unwrap();
    bad["axes"]["elements"] = serde_json::json!([10, 2000]);
    let (code, _, err) = lienm(&["campaign", "-", "--db", &db], Some(&bad.to_string()));
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("axes.elements") && err.contains("elements=2000 steps_per_period=128"), "{err}");
    let (code, out, err) = lienm(&["jobs", "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    assert_eq!(serde_json::from_str::<serde_json::Value>(&out).unwrap()["jobs"].as_array().unwrap().len(), 0, "a refused campaign queued jobs");
    let (code, out, err) = lienm(&["campaign", "jobs/campaign-cc-mesh-steps.json", "--db", &db, "--json"], None);
    assert_eq!(code, 0, "{err}");
    let c: serde_json::Value = serde_json::from_str(&out).unwrap();
    assert_eq!((c["state"].as_str(), c["states"]["queued"].as_i64()), (Some("queued"), Some(4)), "{c}");
    let (code, csv, err) = lienm(&["campaign-results", c["id"].as_str().unwrap(), "--db", &db], None);
    assert_eq!(code, 0, "{err}");
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines[0], "job_id,label,elements,steps_per_period,state,points,frequency_hz,energy_j,probe_amplitude,stop_reason,error");
    assert_eq!(lines.len(), 5);
    assert!(lines[4].contains(",elements=20 steps_per_period=256,20,256,queued,0,,,,,"), "{csv}");
    let (code, _, err) = lienm(&["campaign-results", "nope", "--db", &db], None);
    assert_eq!(code, 2, "{err}");
}

/// `lienm reproduce --quick` writes every row of the paper's §4 and every figure: the linear
/// frequencies are the paper's mesh (mode 13 within 1 % of the paper's 3928 and 3672 Hz), the
/// branch rows are computed (finite where reached) and `--render-only` rewrites the same report.
#[test]
fn reproduce_quick_writes_every_row_and_figure() {
    let dir = std::env::temp_dir().join(format!("lienm-reproduce-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.to_str().unwrap();
    let (code, _, err) = lienm(&["reproduce", "--quick", "--out", out, "--parallel", "2"], None);
    assert_eq!(code, 0, "{err}");
    let report = std::fs::read_to_string(dir.join("REPRODUCTION.md")).unwrap();
    let measured: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(dir.join("reproduction/measured.json")).unwrap()).unwrap();
    let rows = measured["rows"].as_array().unwrap();
    let ids: Vec<&str> = rows.iter().map(|r| r["id"].as_str().unwrap()).collect();
    for id in [
        "lin-13-se2",
        "lin-13-vk",
        "cc1-5to1-se2",
        "cc1-models",
        "cc2-3to1-se2",
        "cc2-5to1-vk",
        "cc2-17to1-se2",
        "cc2-17to1-vk",
        "arch1-shape-se2",
        "arch1-4to1-vk",
        "arch2-3to1-se2-start",
        "arch2-8to1-vk-end",
        "arch2-24h-se2",
        "arch2-12to1-vk",
        "cant1-se2",
        "cant1-vk",
        "cant2-lowest-se2",
        "cant2-41to1-se2",
        "cant2-models",
    ] {
        assert!(ids.contains(&id), "row {id} missing: {ids:?}");
    }
    for r in rows {
        // every row is in the report, and any number it gives is finite
        assert!(report.contains(r["claim"].as_str().unwrap()), "{r}");
        if let Some(v) = r["lienm_value"].as_f64() {
            assert!(v.is_finite(), "{r}");
        }
    }
    let value = |id: &str| rows.iter().find(|r| r["id"] == id).unwrap()["lienm_value"].as_f64().unwrap();
    assert!((value("lin-13-se2") / 3928.0 - 1.0).abs() < 0.01, "{}", value("lin-13-se2"));
    assert!((value("lin-13-vk") / 3672.0 - 1.0).abs() < 0.01, "{}", value("lin-13-vk"));
    assert_eq!(measured["runs"].as_array().unwrap().len(), 14);
    for fig in ["fig2-cc-nnm1-frequency-energy", "fig3-cc-nnm2-amplitude", "fig5-arch-nnm1-frequency-energy", "fig12-cantilever-nnm2-frequency-energy"] {
        let svg = std::fs::read_to_string(dir.join(format!("reproduction/{fig}.svg"))).unwrap();
        assert!(svg.contains("<svg") && svg.trim_end().ends_with("</svg>"), "{fig}");
        assert!(report.contains(&format!("reproduction/{fig}.svg")), "{fig} not in the report");
    }
    std::fs::remove_file(dir.join("REPRODUCTION.md")).unwrap();
    let (code, _, err) = lienm(&["reproduce", "--render-only", "--out", out], None);
    assert_eq!(code, 0, "{err}");
    assert_eq!(std::fs::read_to_string(dir.join("REPRODUCTION.md")).unwrap(), report);
    let (code, _, err) = lienm(&["reproduce", "--render-only", "--out", dir.join("nowhere").to_str().unwrap()], None);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("measured.json") && err.contains("run `lienm reproduce` first"), "{err}");
    let _ = std::fs::remove_dir_all(&dir);
}

//! What a job's progress means to a user: where the branch is (frequency, energy, probe
//! amplitude of the newest point), how close it is to each stopping limit, how fast it goes,
//! and roughly when it will stop.

use crate::job::JobSpec;
use crate::store::{JobRow, PointRow, Store, StoreError};
use serde_json::{Value, json};

/// Points looked back on for the rate and the trends: enough to smooth the step control's
/// ups and downs, few enough to follow a change of pace.
const WINDOW: i64 = 20;

/// One stopping limit: its value, where the branch is now, and the fraction of the way there
/// (1 = reached).
struct Limit {
    name: &'static str,
    value: f64,
    now: f64,
    fraction: f64,
    /// the fraction at the oldest point of the window, for the trend
    earlier: f64,
}

/// The progress of `row` as the API shows it.
pub async fn of_job(store: &Store, row: &JobRow) -> Result<Value, StoreError> {
    let mut spec = match JobSpec::from_json(&row.spec) {
        Ok(s) => s,
        Err(_) => return Ok(json!({ "points": row.points })),
    };
    if let Some(mp) = row.max_points {
        spec.continuation.max_points = mp as usize;
    }
    if let Some(e) = row.max_energy_j {
        spec.continuation.max_energy_j = Some(e);
    }
    let recent = store.points(&row.id, row.points - WINDOW - 1, WINDOW).await?;
    let times = store.recent_point_times(&row.id, WINDOW).await?;
    Ok(progress(&spec, row.points, &recent, &times))
}

fn probe(p: &PointRow) -> Option<f64> {
    p.probes.first().map(|v| v.transverse)
}

fn limits(spec: &JobSpec, points: i64, first: &PointRow, last: &PointRow) -> Vec<Limit> {
    let c = &spec.continuation;
    let window = (last.seq - first.seq) as f64;
    let mut out = vec![Limit {
        name: "max_points",
        value: c.max_points as f64,
        now: points as f64,
        fraction: points as f64 / c.max_points as f64,
        earlier: (points as f64 - window) / c.max_points as f64,
    }];
    let mut add = |name, value: Option<f64>, at: &dyn Fn(&PointRow) -> Option<f64>, inverse: bool| {
        let (Some(v), Some(now), Some(then)) = (value, at(last), at(first)) else { return };
        let frac = |x: f64| if inverse { v / x } else { x / v };
        out.push(Limit { name, value: v, now, fraction: frac(now), earlier: frac(then) });
    };
    add("max_energy_j", c.max_energy_j, &|p| Some(p.energy_j), false);
    add("max_probe_amplitude", c.max_probe_amplitude, &probe, false);
    add("max_frequency_hz", c.max_frequency_hz, &|p| Some(p.frequency_hz), false);
    add("min_frequency_hz", c.min_frequency_hz, &|p| Some(p.frequency_hz), true);
    out
}

/// Points per minute over `times` (seq, unix ms) of the current run.
fn rate(times: &[(i64, i64)]) -> Option<f64> {
    let (first, last) = (times.iter().min_by_key(|t| t.0)?, times.iter().max_by_key(|t| t.0)?);
    let (dn, dt) = ((last.0 - first.0) as f64, (last.1 - first.1) as f64 / 60_000.0);
    (dn > 0.0 && dt > 0.0).then(|| dn / dt)
}

/// The progress document (also the `progress` of point events).
pub fn progress(spec: &JobSpec, points: i64, recent: &[PointRow], times: &[(i64, i64)]) -> Value {
    let (Some(first), Some(last)) = (recent.first(), recent.last()) else {
        return json!({ "points": points, "max_points": spec.continuation.max_points });
    };
    let limits = limits(spec, points, first, last);
    let per_minute = rate(times);
    // points to the limit each trend reaches first; extrapolated, so an estimate
    let window = (last.seq - first.seq) as f64;
    let to_go = |l: &Limit| {
        let per_point = (l.fraction - l.earlier) / window;
        (window > 0.0 && per_point > 0.0).then(|| ((1.0 - l.fraction) / per_point).max(0.0))
    };
    let nearest = limits.iter().filter_map(|l| to_go(l).map(|n| (l.name, n))).min_by(|a, b| a.1.total_cmp(&b.1));
    json!({
        "points": points,
        "max_points": spec.continuation.max_points,
        "latest": { "seq": last.seq, "frequency_hz": last.frequency_hz, "energy_j": last.energy_j, "probe_amplitude": probe(last) },
        "limits": limits.iter().map(|l| json!({ "limit": l.name, "value": l.value, "now": l.now, "fraction": l.fraction })).collect::<Vec<_>>(),
        "points_per_minute": per_minute,
        "expected_stop": nearest.map(|(name, n)| json!({
            "limit": name,
            "points_to_go": n.round(),
            "eta_s": per_minute.map(|r| 60.0 * n / r),
        })),
    })
}

/// One line for a person watching `lienm run`: the limits, the pace and the expected stop.
pub fn summary(progress: &Value) -> String {
    let mut parts = Vec::new();
    for l in progress["limits"].as_array().into_iter().flatten() {
        let (name, now, value) = (l["limit"].as_str().unwrap_or(""), l["now"].as_f64().unwrap_or(f64::NAN), l["value"].as_f64().unwrap_or(f64::NAN));
        parts.push(match name {
            "max_points" => format!("{now:.0}/{value:.0} points"),
            "max_probe_amplitude" => format!("probe {now:.2}/{value} thick"),
            "max_energy_j" => format!("E {now:.3e}/{value:e} J"),
            _ => format!("f {now:.3}/{value} Hz"),
        });
    }
    if let Some(r) = progress["points_per_minute"].as_f64() {
        parts.push(format!("{r:.1} points/min"));
    }
    let stop = &progress["expected_stop"];
    if let (Some(limit), Some(eta)) = (stop["limit"].as_str(), stop["eta_s"].as_f64()) {
        parts.push(format!("stop in ~{:.0} s at {limit}", eta));
    }
    parts.join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::sqlite::ProbeValue;

    fn point(seq: i64, f: f64, e: f64, probe: f64) -> PointRow {
        PointRow {
            seq,
            frequency_hz: f,
            period_s: 1.0 / f,
            energy_j: e,
            probes: vec![ProbeValue { transverse: probe, axial: 0.0 }],
            stable: true,
            fold: false,
            interaction: None,
            skipped: None,
            iterations: 3,
            residual: 0.0,
            step: 0.1,
        }
    }

    #[test]
    fn limits_closeness_rate_and_the_nearest_stop() {
        let text = r#"{"beam": {"length_m": 1, "elements": 4, "section": {"area_m2": 1e-4, "second_moment_m4": 8.3e-10, "thickness_m": 0.01},
            "material": {"youngs_modulus_pa": 2.1e11, "density_kg_m3": 7850}, "supports": {"start": "clamped", "end": "clamped"}}}"#;
        let mut spec = JobSpec::from_json(text).unwrap();
        spec.continuation.max_points = 400;
        spec.continuation.max_probe_amplitude = Some(3.0);
        // probe grows 0.1 thickness per point, 10 points in 30 s
        let recent: Vec<PointRow> = (10..=20).map(|s| point(s, 50.0 + s as f64, 0.01 * s as f64, 0.1 * s as f64)).collect();
        let times: Vec<(i64, i64)> = (10..=20).map(|s| (s, 3_000 * s)).collect();
        let v = progress(&spec, 21, &recent, &times);
        assert_eq!(v["latest"]["seq"], 20);
        assert_eq!(v["latest"]["probe_amplitude"], 2.0);
        let probe = v["limits"].as_array().unwrap().iter().find(|l| l["limit"] == "max_probe_amplitude").unwrap();
        assert!((probe["fraction"].as_f64().unwrap() - 2.0 / 3.0).abs() < 1e-12, "{probe}");
        assert!((v["points_per_minute"].as_f64().unwrap() - 20.0).abs() < 1e-9, "{v}");
        // 1.0 thickness to go at 0.1 per point: 10 points, 30 s
        assert_eq!(v["expected_stop"]["limit"], "max_probe_amplitude", "{v}");
        assert_eq!(v["expected_stop"]["points_to_go"], 10.0, "{v}");
        assert!((v["expected_stop"]["eta_s"].as_f64().unwrap() - 30.0).abs() < 1e-6, "{v}");
        assert_eq!(summary(&v), "21/400 points, probe 2.00/3 thick, 20.0 points/min, stop in ~30 s at max_probe_amplitude");
        let none = progress(&spec, 0, &[], &[]);
        assert_eq!(none["points"], 0);
    }
}

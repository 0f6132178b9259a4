//! Stored points as CSV and NDJSON (`GET /v1/jobs/{id}/points` with `Accept: text/csv` or
//! `application/x-ndjson`). Numbers are written with Rust's shortest round-trip formatting, so
//! parsing them back gives the stored f64 exactly.

use crate::store::PointRow;

pub fn csv(points: &[PointRow]) -> String {
    let probes = points.first().map_or(0, |p| p.probes.len());
    let mut s = String::from("seq,frequency_hz,period_s,energy_j,stable,fold,interaction,iterations,residual,step,skipped");
    for i in 0..probes {
        s.push_str(&format!(",probe{i}_transverse,probe{i}_axial"));
    }
    s.push('\n');
    for p in points {
        s.push_str(&format!(
            "{},{:?},{:?},{:?},{},{},{},{},{:?},{:?},{}",
            p.seq,
            p.frequency_hz,
            p.period_s,
            p.energy_j,
            p.stable,
            p.fold,
            p.interaction.as_deref().unwrap_or(""),
            p.iterations,
            p.residual,
            p.step,
            p.skipped.as_deref().unwrap_or("")
        ));
        for v in &p.probes {
            s.push_str(&format!(",{:?},{:?}", v.transverse, v.axial));
        }
        s.push('\n');
    }
    s
}

pub fn ndjson(points: &[PointRow]) -> String {
    points.iter().map(|p| serde_json::to_string(p).expect("plain row") + "\n").collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::sqlite::ProbeValue;

    #[test]
    fn csv_and_ndjson_round_trip_the_stored_values() {
        let p = PointRow {
            seq: 7,
            frequency_hz: 60.90101234567891,
            period_s: 1.0 / 60.90101234567891,
            energy_j: 5.311234e-3,
            probes: vec![ProbeValue { transverse: 0.28143, axial: 1.0 / 3.0 }],
            stable: false,
            fold: true,
            interaction: Some("5:1 with NNM3".into()),
            skipped: None,
            iterations: 2,
            residual: 3.2e-10,
            step: 0.1,
        };
        let c = csv(std::slice::from_ref(&p));
        let row: Vec<&str> = c.lines().nth(1).unwrap().split(',').collect();
        assert_eq!(row[1].parse::<f64>().unwrap().to_bits(), p.frequency_hz.to_bits());
        assert_eq!(row[2].parse::<f64>().unwrap().to_bits(), p.period_s.to_bits());
        assert_eq!(row[12].parse::<f64>().unwrap().to_bits(), (1.0f64 / 3.0).to_bits());
        assert_eq!(row[10], "");
        assert_eq!(row[6], "5:1 with NNM3");
        let back: serde_json::Value = serde_json::from_str(ndjson(std::slice::from_ref(&p)).lines().next().unwrap()).unwrap();
        assert_eq!(back["energy_j"].as_f64().unwrap().to_bits(), p.energy_j.to_bits());
        assert_eq!(back["probes"][0]["axial"].as_f64().unwrap().to_bits(), (1.0f64 / 3.0).to_bits());
    }
}

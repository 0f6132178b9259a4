//! Where an internal-resonance tongue starts on a stored branch: for every point, the share of
//! the orbit's modal energy that linear mode `MODE` holds at harmonic `K` of the orbit's
//! frequency (the quantity the fold labels use), recomputed from the stored checkpoint.
//! Prints the points where the share first exceeds 1 % and 10 %, and the largest share.
//!
//! ```sh
//! cargo run --release --example tongue_onset -- runs.db JOB 6 5     # 5:1 with NNM6
//! cargo run --release --example tongue_onset -- runs.db JOB 6 5 all # and every point's share
//! ```

mod common;

use lienm::job::build;
use lienm::job::history::replay;
use lienm::nnm::harmonics::{ModalRecorder, harmonic_energies};

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().collect();
    let (db, job, mode, harmonic, all) = match &args[..] {
        [_, db, job, mode, harmonic] => (db, job, mode, harmonic, false),
        [_, db, job, mode, harmonic, all] if all == "all" => (db, job, mode, harmonic, true),
        _ => return Err("usage: tongue_onset DB JOB MODE HARMONIC [all]".into()),
    };
    let (mode, k): (usize, usize) = (mode.parse().map_err(|_| "MODE: a number")?, harmonic.parse().map_err(|_| "HARMONIC: a number")?);
    let common::StoredBranch { spec, points, checkpoints } = common::stored_branch(db, job)?;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let m = model.as_ref();
    let modes = lienm::modal::linear_modes(m).map_err(|e| e.to_string())?;
    let (mut first1, mut first10, mut best) = (None, None, (0.0f64, 0i64, 0.0f64));
    for (p, cp) in points.iter().zip(&checkpoints) {
        let mut rec = ModalRecorder::new(m, &modes);
        replay(m, &spec, cp, &mut rec)?;
        let e = harmonic_energies(&rec.samples(), &modes);
        let total: f64 = e.iter().flatten().sum();
        let share = e[mode - 1].get(k).copied().unwrap_or(0.0) / total;
        if all {
            println!("{} {:.4} Hz {:.3e}", p.seq, p.frequency_hz, share);
        }
        if share >= 0.01 && first1.is_none() {
            first1 = Some((p.seq, p.frequency_hz, p.probes[0].transverse));
        }
        if share >= 0.1 && first10.is_none() {
            first10 = Some((p.seq, p.frequency_hz, p.probes[0].transverse));
        }
        if share > best.0 {
            best = (share, p.seq, p.frequency_hz);
        }
    }
    let show = |label: &str, v: Option<(i64, f64, f64)>| match v {
        Some((seq, f, a)) => println!("{label}: point {seq}, {f:.2} Hz, probe {a:.3} thicknesses"),
        None => println!("{label}: never"),
    };
    println!("{k}:1 with NNM{mode} on job {job} ({} points)", points.len());
    show("share >= 1 %", first1);
    show("share >= 10 %", first10);
    println!("largest share {:.2e} at point {} ({:.2} Hz)", best.0, best.1, best.2);
    Ok(())
}

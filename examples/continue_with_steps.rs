//! Continues a stored branch from one of its checkpoints with another number of steps per
//! period, printing each point instead of storing it: how a feature of the branch (a fold, a
//! tongue, a stall) moves with the time step. Nothing is written to the store.
//!
//! ```sh
//! cargo run --release --example continue_with_steps -- runs.db JOB SEQ STEPS POINTS
//! # the cantilever NNM2 branch from point 1000 with 512 and 1024 steps (docs/time-step.md)
//! cargo run --release --example continue_with_steps -- runs.db JOB 1000 512 400
//! # why a tongue jump missed: every guess, logged (to stderr)
//! RUST_LOG=lienm=debug cargo run --release --example continue_with_steps -- runs.db JOB 1149 256 3
//! ```

mod common;

use lienm::job::{JobSpec, build};
use lienm::nnm::{BranchPoint, Continuation, Sink};
use lienm::store::{Store, checkpoint};

struct Print;

impl Sink for Print {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        let probe = p.probes.first().copied().unwrap_or([0.0, 0.0]);
        println!(
            "{} {:.5} Hz  E {:.4e} J  probe {:.3} / {:.3} thick  iterations {}  step {:.2e}  residual {:.1e}  max|mu| {:.8}{}{}",
            p.seq,
            p.frequency_hz,
            p.energy_j,
            probe[0],
            probe[1],
            p.iterations,
            p.step,
            p.residual,
            p.multipliers.iter().map(|z| z[0].hypot(z[1])).fold(0.0f64, f64::max),
            if p.stable { "" } else { "  unstable" },
            if p.is_fold() { "  fold" } else { "" }
        );
        Ok(())
    }
}

fn main() -> Result<(), String> {
    common::init_tracing();
    let args: Vec<String> = std::env::args().collect();
    let [_, db, job, seq, steps, points] = &args[..] else {
        return Err("usage: continue_with_steps DB JOB SEQ STEPS POINTS".into());
    };
    let seq: usize = seq.parse().map_err(|_| "SEQ: a number")?;
    let steps: usize = steps.parse().map_err(|_| "STEPS: a number")?;
    let points: usize = points.parse().map_err(|_| "POINTS: a number")?;
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    let store = rt.block_on(Store::open(db)).map_err(|e| e.to_string())?;
    let row = rt.block_on(store.job(job)).map_err(|e| e.to_string())?;
    let mut spec = JobSpec::from_json(&row.spec).map_err(|e| e.to_string())?;
    spec.integration.steps_per_period = steps;
    // the same checks a submitted spec gets (even steps for half periods, ...)
    let spec = JobSpec::from_json(&serde_json::to_string(&spec).map_err(|e| e.to_string())?).map_err(|e| e.to_string())?;
    let blobs = rt.block_on(store.checkpoints(job)).map_err(|e| e.to_string())?;
    let blob = blobs.get(seq).ok_or_else(|| format!("job {job} has {} points", blobs.len()))?;
    let cp = checkpoint::decode(blob)?;
    let model = build::model(&spec).map_err(|e| e.to_string())?;
    let mut params = build::params(&spec, 1);
    params.continuation.stops.max_points = seq + 1 + points;
    let mut c = Continuation::with_params(model.as_ref(), params);
    let stop = c.run(Some(cp), seq + 1, &mut Print).map_err(|e| e.to_string())?;
    println!("stop: {}", stop.as_str());
    Ok(())
}

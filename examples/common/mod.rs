//! What the examples share: a stored branch read back from a database, and their log output.
//! (Each example uses a part of it.)
#![allow(dead_code)]

use lienm::job::JobSpec;
use lienm::nnm::Checkpoint;
use lienm::store::{PointRow, Store, checkpoint};

/// A job's spec as stored, its points and their checkpoints, in seq order.
pub struct StoredBranch {
    pub spec: JobSpec,
    pub points: Vec<PointRow>,
    pub checkpoints: Vec<Checkpoint>,
}

/// Reads job `job` of the database `db` whole.
pub fn stored_branch(db: &str, job: &str) -> Result<StoredBranch, String> {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().map_err(|e| e.to_string())?;
    let store = rt.block_on(Store::open_existing(db)).map_err(|e| e.to_string())?;
    let row = rt.block_on(store.job(job)).map_err(|e| e.to_string())?;
    let spec = JobSpec::from_json(&row.spec).map_err(|e| e.to_string())?;
    let points = rt.block_on(store.points(job, -1, i64::MAX)).map_err(|e| e.to_string())?;
    let blobs = rt.block_on(store.checkpoints(job)).map_err(|e| e.to_string())?;
    let checkpoints = blobs.iter().map(|b| checkpoint::decode(b)).collect::<Result<_, _>>()?;
    Ok(StoredBranch { spec, points, checkpoints })
}

/// Log lines on stderr, filtered by `RUST_LOG` (warnings by default).
pub fn init_tracing() {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")))
        .init();
}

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

/// The direct solver's label of the orbit of checkpoint `cp` (from rest): the full monodromy of
/// one period from it (all 2n + 1 columns) and `floquet::label` (the multipliers the time step
/// resolves, the orbit's pair at +1 left out). Returns the multipliers and whether stable.
pub fn own_label(shooter: &mut lienm::nnm::Shooter, modes: &[lienm::modal::Mode], cp: &Checkpoint, tolerance: f64) -> Result<(Vec<(f64, f64)>, bool), String> {
    let m = shooter.model;
    let zero = vec![0.0; shooter.unknowns()];
    let ev = shooter
        .evaluate(&cp.q_base, &cp.v_base, &zero, cp.period_s, Some(lienm::integrate::Columns::ALL), &mut lienm::integrate::Silent)
        .map_err(|e| e.to_string())?;
    let phi = shooter.monodromy(&ev).ok_or("no monodromy")?;
    let flow = lienm::floquet::flow_direction(m, &cp.q_base, &vec![0.0; m.ndof()]).map_err(|e| e.to_string())?;
    let resolved = lienm::floquet::ResolvedModes::new(modes, m.mass(), cp.period_s, shooter.options.steps_per_period);
    lienm::floquet::label(m, &phi, &resolved, &flow, 0, tolerance).map_err(|e| e.to_string())
}

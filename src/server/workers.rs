//! Workers: OS threads (never tokio's: one orbit is seconds of CPU) that claim queued jobs,
//! run them through the same runner as `lienm run`, and record how they ended.

use super::AppState;
use crate::job::runner::{outcome, run_job};
use crate::store::JobState;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;
use tokio::runtime::Handle;

/// Starts `n` worker threads.
pub fn spawn(n: usize, rt: Handle, state: Arc<AppState>) -> Vec<std::thread::JoinHandle<()>> {
    (0..n)
        .map(|i| {
            let (h, s) = (rt.clone(), state.clone());
            std::thread::Builder::new().name(format!("lienm-worker-{i}")).spawn(move || worker_loop(i, h, s)).expect("spawn worker")
        })
        .collect()
}

/// Loops until shutdown: claim the oldest claimable job, run it, repeat; sleep on the
/// wake-up signal when there is nothing to do (or end, with `exit_when_idle`).
pub fn worker_loop(index: usize, rt: Handle, state: Arc<AppState>) {
    let owner = crate::job::lease::owner(&format!("worker-{index}"));
    while !state.shutdown.load(Ordering::Relaxed) {
        match rt.block_on(state.store.claim_next(&owner, state.max_attempts, state.lease_ms)) {
            Ok(Some((id, fence))) => run_one(&rt, &state, &id, fence),
            Ok(None) if state.exit_when_idle.load(Ordering::Relaxed) => {
                tracing::info!("nothing to claim: the worker ends");
                return;
            }
            Ok(None) => state.wait_for_work(state.poll()),
            Err(e) => {
                tracing::error!(error = %e, "worker cannot claim from the queue");
                std::thread::sleep(Duration::from_millis(500));
            }
        }
    }
}

fn run_one(rt: &Handle, state: &AppState, id: &str, fence: i64) {
    let span = tracing::info_span!("job", id = %id, fence);
    let _g = span.enter();
    let flag = Arc::new(AtomicBool::new(false));
    state.cancel_flags.lock().expect("lock").insert(id.to_string(), flag.clone());
    // a cancel that raced the claim
    if rt.block_on(state.store.job(id)).is_ok_and(|row| row.state == JobState::Cancelling) {
        flag.store(true, Ordering::Relaxed);
    }
    if state.shutdown.load(Ordering::Relaxed) {
        flag.store(true, Ordering::Relaxed);
    }
    tracing::info!("started");
    // renews the lease while the job runs (a point of a large model can take longer than the
    // lease) and carries a cancel asked on any host
    let beat = crate::job::lease::Heartbeat::start(&state.store, rt, id, fence, state.lease_ms, flag.clone());
    let mut on_point = |p: &crate::nnm::BranchPoint| tracing::debug!(seq = p.seq, f = p.frequency_hz, "point");
    let result = run_job(&state.store, rt, id, fence, state.sensitivity_threads, flag.clone(), &mut on_point);
    state.cancel_flags.lock().expect("lock").remove(id);
    drop(beat);
    let user_cancelled = rt.block_on(state.store.job(id)).map(|r| r.state == JobState::Cancelling).unwrap_or(false);
    // the cancel flag is raised by a user's cancel (the job is then cancelling) or by shutdown
    let Some(end) = outcome(&result, !user_cancelled) else {
        tracing::warn!("fenced off: another worker holds the job");
        return;
    };
    let (to, stop, error) = (end.state, end.stop_reason, end.error);
    match rt.block_on(state.store.finish(id, fence, to, stop, error.as_deref())) {
        Ok(true) => tracing::info!(state = to.as_str(), stop = stop.unwrap_or(""), error = error.as_deref().unwrap_or(""), "finished"),
        Ok(false) => tracing::warn!("job changed hands before it finished"),
        Err(e) => tracing::error!(error = %e, "could not record the end of the job"),
    }
}

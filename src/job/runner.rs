//! Runs a stored job through the engine: the one code path shared by `lienm run` and the
//! service's workers. Each converged point is written, with its checkpoint, before the next is
//! computed; a job resumes from its last stored checkpoint, so an interruption loses at most
//! the point in progress.

use super::spec::{PhaseConditionSpec, SwitchOnto};
use super::{JobSpec, build};
use crate::nnm::{BranchPoint, EngineError, Sink, StopReason};
use crate::store::{JobState, Store, StoreError};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use tokio::runtime::Handle;

#[derive(Debug, thiserror::Error)]
pub enum RunError {
    #[error("stored spec is invalid: {0}")]
    Spec(String),
    /// `nnm.switch` names a job or point that is not stored, or a job of another model
    #[error("nnm.switch: {0}")]
    Switch(String),
    #[error("{0}")]
    Engine(EngineError),
    #[error("storage: {0}")]
    Store(#[from] StoreError),
}

impl RunError {
    pub fn is_storage_full(&self) -> bool {
        matches!(self, RunError::Store(e) if e.is_storage_full())
    }
}

/// Called for each stored point (progress display, SSE fan-out).
pub type OnPoint<'a> = &'a mut dyn FnMut(&BranchPoint);

struct StoreSink<'a> {
    store: &'a Store,
    rt: &'a Handle,
    job: &'a str,
    fence: i64,
    cancel: &'a AtomicBool,
    on_point: OnPoint<'a>,
    failure: Option<StoreError>,
}

impl StoreSink<'_> {
    /// The error of a point the sink refused: the store's own, when that was the cause.
    fn refused(&mut self, msg: String) -> RunError {
        self.failure.take().map_or(RunError::Engine(EngineError::Sink(msg)), RunError::Store)
    }
}

impl Sink for StoreSink<'_> {
    fn accept(&mut self, p: &BranchPoint) -> Result<(), String> {
        match self.rt.block_on(self.store.insert_point(self.job, self.fence, p)) {
            Ok(()) => {
                (self.on_point)(p);
                Ok(())
            }
            Err(e) => {
                let msg = e.to_string();
                self.failure = Some(e);
                Err(msg)
            }
        }
    }

    fn cancelled(&self) -> bool {
        self.cancel.load(Ordering::Relaxed)
    }

    /// Every corrector iterate, at debug level (`RUST_LOG=lienm=debug`): what a stalled
    /// point is doing.
    fn progress(&mut self, seq: u64, iteration: usize, residual: f64) {
        tracing::debug!(job = self.job, seq, iteration, residual, "corrector");
    }
}

/// Threads for each job's sensitivity columns (1 or 2) on a machine with `cores` running
/// `jobs` at once: a second thread only where the cores outnumber the jobs. `lienm run` runs
/// one job, `lienm serve` one per worker. The results are the same bits either way (resume
/// across machines stays exact).
pub fn sensitivity_threads(cores: usize, jobs: usize) -> usize {
    (cores / jobs.max(1)).clamp(1, 2)
}

/// Runs (or resumes) job `job` held with `fence` until its continuation stops, with `threads`
/// for the sensitivity columns ([`sensitivity_threads`]). Blocks: call it from an OS thread,
/// never from a tokio worker. `rt` is used only for the store's I/O.
pub fn run_job(
    store: &Store,
    rt: &Handle,
    job: &str,
    fence: i64,
    threads: usize,
    cancel: Arc<AtomicBool>,
    on_point: OnPoint<'_>,
) -> Result<StopReason, RunError> {
    let row = rt.block_on(store.job(job))?;
    let mut spec = JobSpec::from_json(&row.spec).map_err(|e| RunError::Spec(e.to_string()))?;
    if let Some(mp) = row.max_points {
        spec.continuation.max_points = mp as usize;
    }
    if let Some(e) = row.max_energy_j {
        spec.continuation.max_energy_j = Some(e);
    }
    let (spec, choice) = build::resolve(&spec, build::Purpose::Orbit).map_err(|e| RunError::Spec(e.to_string()))?;
    let kind = super::auto::kind_name(choice.kind);
    tracing::info!(job, model = kind, reason = %choice.reason, "model chosen");
    // the job view says what this run runs on; a worker that no longer holds the job stops
    // at its first point, as it would without this
    rt.block_on(store.record_model(job, fence, kind, &choice.reason))?;
    let model = build::model(&spec).map_err(|e| RunError::Spec(e.to_string()))?;
    let resume = rt.block_on(store.last_checkpoint(job))?;
    let (checkpoint, done) = match resume {
        Some((cp, n)) => (Some(cp), n as usize),
        None => (None, 0),
    };
    let mut sink = StoreSink { store, rt, job, fence, cancel: &cancel, on_point, failure: None };
    let mut engine = build::continuation(&spec, model.as_ref(), threads);
    let (checkpoint, done) = match (&spec.nnm.switch, checkpoint) {
        // a fresh job that starts by branch switching: its first point comes from another job's
        (Some(w), None) => {
            let from = switch_source(store, rt, &spec, w)?;
            let switched = match w.onto {
                SwitchOnto::Tongue => engine.switch_branch(&from, w.mode, w.amplitude_m, 0, &mut sink),
                SwitchOnto::Whirl => engine.switch_to_whirl(&from, w.mode, 0, &mut sink),
            };
            let Some(p) = switched.map_err(RunError::Engine)? else {
                if sink.cancelled() {
                    return Ok(StopReason::Cancelled);
                }
                let onto = match w.onto {
                    SwitchOnto::Tongue => format!("onto NNM{} at {} m", w.mode, w.amplitude_m),
                    SwitchOnto::Whirl => "onto the whirl".to_string(),
                };
                return Err(RunError::Engine(EngineError::Start(format!("branch switching from point {} of job {} {onto} did not converge", w.seq, w.job))));
            };
            if let Err(msg) = sink.accept(&p) {
                return Err(sink.refused(msg));
            }
            (Some(p.checkpoint), 1)
        }
        (_, c) => (c, done),
    };
    match engine.run(checkpoint, done, &mut sink) {
        Ok(stop) => Ok(stop),
        Err(EngineError::Sink(msg)) => Err(sink.refused(msg)),
        Err(e) => Err(RunError::Engine(e)),
    }
}

/// The checkpoint a switching job starts from: point `w.seq` of job `w.job`, whose spec must
/// have this one's beam, model and integration (the orbit is the same discrete system's); a
/// switch onto the whirl starts from a job from rest (a planar NNM), whose integration differs.
fn switch_source(store: &Store, rt: &Handle, spec: &JobSpec, w: &super::spec::SwitchSpec) -> Result<crate::nnm::Checkpoint, RunError> {
    let bad = RunError::Switch;
    let row = rt.block_on(store.job(&w.job)).map_err(|e| bad(format!("job {}: {e}", w.job)))?;
    let source = JobSpec::from_json(&row.spec).map_err(|e| bad(format!("job {}: {e}", w.job)))?;
    let (source, _) = build::resolve(&source, build::Purpose::Orbit).map_err(|e| bad(format!("job {}: {e}", w.job)))?;
    if let Some(why) = switch_mismatch(&source, spec, w) {
        return Err(bad(format!("job {} {why}", w.job)));
    }
    match rt.block_on(store.point(&w.job, w.seq as i64))? {
        Some((_, _, cp)) => Ok(cp),
        None => Err(bad(format!("job {} has no point {}", w.job, w.seq))),
    }
}

/// Why job spec `source` cannot be the start of `spec`'s switch `w` (both as they run:
/// `model.kind = "auto"` chooses per job), or `None`: onto a tongue the same beam, model and
/// integration; onto the whirl the same beam and model, and a source traced from rest.
pub fn switch_mismatch(source: &JobSpec, spec: &JobSpec, w: &super::spec::SwitchSpec) -> Option<&'static str> {
    match w.onto {
        SwitchOnto::Tongue if source.beam != spec.beam || source.model != spec.model || source.integration != spec.integration => {
            Some("has another beam, model or integration (as they run: model.kind = \"auto\" chooses per job)")
        }
        SwitchOnto::Whirl if source.beam != spec.beam || source.model != spec.model => {
            Some("has another beam or model (as they run: model.kind = \"auto\" chooses per job)")
        }
        SwitchOnto::Whirl if source.integration.phase_condition != PhaseConditionSpec::Rest => {
            Some("is not traced from rest: a whirl is switched onto from a planar NNM (integration.phase_condition = \"rest\")")
        }
        _ => None,
    }
}

/// Validates what the engine needs beyond the spec's own checks.
pub fn check_runnable(spec: &JobSpec) -> Result<(), super::SpecError> {
    if spec.integration.rho_inf != 1.0 {
        return Err(super::SpecError::new("integration.rho_inf", "NNM continuation needs 1 (with numerical dissipation no periodic orbit exists)"));
    }
    build::model(spec).map(|_| ())
}

/// How a run ended, as the store records it.
#[derive(Clone, Debug, PartialEq)]
pub struct Outcome {
    pub state: JobState,
    pub stop_reason: Option<&'static str>,
    pub error: Option<String>,
}

/// The record of a run that ended with `result`, for `lienm run` and the workers alike.
/// `shutdown`: the stop was asked by the process shutting down rather than by a user, so the
/// job is interrupted (resumed at the next start), not cancelled. `None`: the job was fenced
/// off, and whoever holds it now records its end.
pub fn outcome(result: &Result<StopReason, RunError>, shutdown: bool) -> Option<Outcome> {
    let (state, stop_reason, error) = match result {
        Ok(StopReason::Cancelled) if shutdown => (JobState::Interrupted, None, None),
        Ok(StopReason::Cancelled) => (JobState::Cancelled, Some(StopReason::Cancelled.as_str()), None),
        Ok(stop) => (JobState::Succeeded, Some(stop.as_str()), None),
        Err(RunError::Store(StoreError::Fenced { .. })) => return None,
        Err(e) if e.is_storage_full() => (JobState::Failed, None, Some(format!("storage full: {e}; make room and resume the job"))),
        Err(e) => (JobState::Failed, None, Some(e.to_string())),
    };
    Some(Outcome { state, stop_reason, error })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_stop_is_a_cancel_for_a_user_and_an_interruption_for_a_shutdown() {
        let cancelled = Ok(StopReason::Cancelled);
        assert_eq!(outcome(&cancelled, false).unwrap(), Outcome { state: JobState::Cancelled, stop_reason: Some("cancelled"), error: None });
        assert_eq!(outcome(&cancelled, true).unwrap(), Outcome { state: JobState::Interrupted, stop_reason: None, error: None });
        // a run that reached its limit succeeded, whoever asked it to stop meanwhile
        let full = Ok(StopReason::MaxPoints);
        assert_eq!(outcome(&full, true).unwrap().state, JobState::Succeeded);
        assert_eq!(outcome(&full, false).unwrap().stop_reason, Some("max_points"));
        let fenced = Err(RunError::Store(StoreError::Fenced { job: "j".into(), fence: 1 }));
        assert_eq!(outcome(&fenced, false), None);
        let failed = outcome(&Err(RunError::Spec("bad".into())), false).unwrap();
        assert_eq!((failed.state, failed.stop_reason), (JobState::Failed, None));
        assert!(failed.error.unwrap().contains("bad"));
    }
}

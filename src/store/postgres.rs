//! The PostgreSQL store (sqlx, runtime queries; schema in `migrations/postgres/`): one database
//! shared by the API and by workers on many hosts, which never talk to each other.
//!
//! The queue's rules: a claim takes the oldest claimable job with `FOR UPDATE SKIP LOCKED`, so
//! racing claimers never share one; leases are timed by the database's clock (`now()`), never
//! a host's; a point's transaction first updates its job row where the fence, the point count
//! and the state still match (a stale worker's update matches no row and it is told it is
//! fenced), which also serialises a job's events in commit order; the reaper takes back only
//! jobs whose lease ran out. Commits are announced with `NOTIFY` (`lienm_events` with the job
//! id, `lienm_queue` when a job becomes claimable); listeners also poll, because a listener
//! that reconnects misses what was sent meanwhile. Connection errors and serialisation
//! failures are retried under the same fence, and a point found stored with the same bytes
//! after an unanswered commit counts as done.

use super::checkpoint;
use super::rows::{Beat, Committed, JobRow, PointRow, ProbeValue, StoreError, now_rfc3339};
use super::rows::{CampaignJob, CampaignRow, LastPoint, NewJob};
use super::rows::{FEED_CAPACITY, non_finite, reaped, same_point};
use super::state::JobState;
use crate::nnm::{BranchPoint, Checkpoint};
use sqlx::postgres::{PgConnectOptions, PgListener, PgPool, PgPoolOptions, PgRow};
use sqlx::{Postgres, Row};
use std::future::Future;
use std::str::FromStr;
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::broadcast;

/// Channel of committed events (payload: the job id).
const EVENTS: &str = "lienm_events";
/// Channel of jobs that became claimable (payload: the job id).
const QUEUE: &str = "lienm_queue";
/// How long an operation is retried through connection losses and serialisation failures: a
/// restart of the server takes about a second, a failover longer.
const RETRY_FOR: Duration = Duration::from_secs(60);

type Tx<'a> = sqlx::Transaction<'a, Postgres>;

#[derive(Clone, Debug)]
pub struct PgStore {
    pub pool: PgPool,
    feed: broadcast::Sender<Committed>,
    queue: broadcast::Sender<()>,
    /// stops the listener task when the last clone of the store is dropped
    _listener: Arc<AbortOnDrop>,
}

#[derive(Debug)]
struct AbortOnDrop(tokio::task::AbortHandle);

impl Drop for AbortOnDrop {
    fn drop(&mut self) {
        self.0.abort();
    }
}

/// Connection errors (SQLSTATE class 08, lost sockets), an administrator's or a restarting
/// server's termination (57P01-57P03) and serialisation failures or deadlocks (40001, 40P01):
/// the operation can be tried again as it was.
fn retryable(e: &StoreError) -> bool {
    match e {
        StoreError::Db(sqlx::Error::Io(_) | sqlx::Error::PoolTimedOut | sqlx::Error::Protocol(_)) => true,
        StoreError::Db(sqlx::Error::Database(d)) => {
            d.code().is_some_and(|c| c.starts_with("08") || ["57P01", "57P02", "57P03", "40001", "40P01"].contains(&c.as_ref()))
        }
        _ => false,
    }
}

/// Runs `op` until it succeeds, fails for good, or [`RETRY_FOR`] has passed. `op` gets the
/// attempt number (0 first): a retried write may find its first try committed.
async fn retry<T, F, Fut>(what: &str, mut op: F) -> Result<T, StoreError>
where
    F: FnMut(u32) -> Fut,
    Fut: Future<Output = Result<T, StoreError>>,
{
    let t0 = Instant::now();
    let mut pause = Duration::from_millis(50);
    for n in 0.. {
        match op(n).await {
            Err(e) if retryable(&e) && t0.elapsed() < RETRY_FOR => {
                tracing::warn!(error = %e, what, "database unavailable; retrying");
                tokio::time::sleep(pause).await;
                pause = (pause * 2).min(Duration::from_secs(2));
            }
            r => return r,
        }
    }
    unreachable!("the loop returns")
}

fn job_from_row(r: &PgRow) -> Result<JobRow, StoreError> {
    let state: String = r.try_get("state")?;
    Ok(JobRow {
        id: r.try_get("id")?,
        name: r.try_get("name")?,
        state: state.parse().map_err(StoreError::Corrupt)?,
        created_at: r.try_get("created_at")?,
        updated_at: r.try_get("updated_at")?,
        points: r.try_get("points")?,
        stop_reason: r.try_get("stop_reason")?,
        error: r.try_get("error")?,
        attempts: r.try_get("attempts")?,
        spec: r.try_get("spec")?,
        fence: r.try_get("fence")?,
        max_points: r.try_get("max_points")?,
        max_energy_j: r.try_get("max_energy_j")?,
        model: r.try_get("model")?,
        model_reason: r.try_get("model_reason")?,
    })
}

fn campaign_from_row(r: &PgRow) -> Result<CampaignRow, StoreError> {
    let axes: String = r.try_get("axes")?;
    Ok(CampaignRow {
        id: r.try_get("id")?,
        name: r.try_get("name")?,
        created_at: r.try_get("created_at")?,
        axes: serde_json::from_str(&axes).map_err(|e| StoreError::Corrupt(e.to_string()))?,
        spec: r.try_get("spec")?,
    })
}

fn point_from_row(r: &PgRow) -> Result<PointRow, StoreError> {
    let probes: String = r.try_get("probes")?;
    Ok(PointRow {
        seq: r.try_get("seq")?,
        frequency_hz: r.try_get("frequency_hz")?,
        period_s: r.try_get("period_s")?,
        energy_j: r.try_get("energy_j")?,
        probes: serde_json::from_str(&probes).map_err(|e| StoreError::Corrupt(e.to_string()))?,
        stable: r.try_get("stable")?,
        fold: r.try_get("fold")?,
        interaction: r.try_get("interaction")?,
        skipped: r.try_get("skipped")?,
        iterations: r.try_get("iterations")?,
        residual: r.try_get("residual")?,
        step: r.try_get("step")?,
    })
}

fn state_of(r: &PgRow) -> Result<JobState, StoreError> {
    let s: String = r.try_get("state")?;
    s.parse().map_err(StoreError::Corrupt)
}

impl PgStore {
    /// Connects to `url`, applies the migrations and starts listening for other processes'
    /// commits.
    pub async fn open(url: &str) -> Result<PgStore, StoreError> {
        // a worker stalled inside a transaction (paused VM, SIGSTOP) would hold its job's row
        // lock, and the reaper skips locked rows: the server ends such a session instead
        let opts = PgConnectOptions::from_str(url)
            .map_err(|e| StoreError::Url(format!("{}: {e}", redact(url))))?
            .options([("idle_in_transaction_session_timeout", "5s")]);
        // one connection first: its error says why (refused, unknown host, password) where
        // the pool's would only say that it timed out
        sqlx::Connection::close(<sqlx::PgConnection as sqlx::Connection>::connect_with(&opts).await?).await?;
        let pool = PgPoolOptions::new().max_connections(8).acquire_timeout(Duration::from_secs(10)).connect_with(opts).await?;
        sqlx::migrate!("./migrations/postgres").run(&pool).await?;
        let feed = broadcast::Sender::new(FEED_CAPACITY);
        let queue = broadcast::Sender::new(FEED_CAPACITY);
        let mut listener = PgListener::connect_with(&pool).await?;
        listener.listen_all([EVENTS, QUEUE]).await?;
        let task = tokio::spawn(listen(listener, feed.clone(), queue.clone()));
        Ok(PgStore { pool, feed, queue, _listener: Arc::new(AbortOnDrop(task.abort_handle())) })
    }

    pub fn subscribe(&self) -> broadcast::Receiver<Committed> {
        self.feed.subscribe()
    }

    /// A notice each time a job may have become claimable, on any host.
    pub fn subscribe_queue(&self) -> broadcast::Receiver<()> {
        self.queue.subscribe()
    }

    /// Tells every listener (this process's included) that `job` has new events; delivered
    /// at the commit, not before.
    async fn notify(tx: &mut Tx<'_>, channel: &str, job: &str) -> Result<(), StoreError> {
        sqlx::query("SELECT pg_notify($1, $2)").bind(channel).bind(job).execute(&mut **tx).await?;
        Ok(())
    }

    async fn event(tx: &mut Tx<'_>, job: &str, kind: &str, seq: Option<i64>, data: &serde_json::Value) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO events (job_id, kind, seq, data, at) VALUES ($1, $2, $3, $4, $5)")
            .bind(job)
            .bind(kind)
            .bind(seq)
            .bind(data.to_string())
            .bind(now_rfc3339())
            .execute(&mut **tx)
            .await?;
        Self::notify(tx, EVENTS, job).await
    }

    /// A state event, and a queue notice when the job became claimable.
    async fn state_event(tx: &mut Tx<'_>, job: &str, state: JobState, stop_reason: Option<&str>, error: Option<&str>) -> Result<(), StoreError> {
        let data = if stop_reason.is_none() && error.is_none() && matches!(state, JobState::Queued | JobState::Running) {
            serde_json::json!({ "state": state })
        } else {
            serde_json::json!({ "state": state, "stop_reason": stop_reason, "error": error })
        };
        Self::event(tx, job, "state", None, &data).await?;
        if matches!(state, JobState::Queued | JobState::Interrupted) {
            Self::notify(tx, QUEUE, job).await?;
        }
        Ok(())
    }

    /// The state and fence of a job, locking its row until the transaction ends.
    async fn current(tx: &mut Tx<'_>, id: &str) -> Result<(JobState, i64), StoreError> {
        let row = sqlx::query("SELECT state, fence FROM jobs WHERE id = $1 FOR UPDATE").bind(id).fetch_optional(&mut **tx).await?;
        let Some(row) = row else { return Err(StoreError::NoSuchJob(id.to_string())) };
        Ok((state_of(&row)?, row.try_get("fence")?))
    }

    pub async fn create_job(&self, id: &str, name: &str, spec_json: &str, state: JobState, idempotency: Option<(&str, &str)>) -> Result<JobRow, StoreError> {
        retry("create job", |_| async {
            let now = now_rfc3339();
            let mut tx = self.pool.begin().await?;
            sqlx::query(
                "INSERT INTO jobs (id, name, spec, state, created_at, updated_at, idempotency_key, body_sha256) VALUES ($1, $2, $3, $4, $5, $6, $7, $8)",
            )
            .bind(id)
            .bind(name)
            .bind(spec_json)
            .bind(state.as_str())
            .bind(&now)
            .bind(&now)
            .bind(idempotency.map(|k| k.0))
            .bind(idempotency.map(|k| k.1))
            .execute(&mut *tx)
            .await?;
            Self::state_event(&mut tx, id, state, None, None).await?;
            tx.commit().await?;
            Ok(())
        })
        .await
        .or_else(|e| match &e {
            // a retry after an unanswered commit finds its own row
            StoreError::Db(sqlx::Error::Database(d)) if d.is_unique_violation() && idempotency.is_none() => Ok(()),
            _ => Err(e),
        })?;
        self.job(id).await
    }

    pub async fn job(&self, id: &str) -> Result<JobRow, StoreError> {
        retry("read job", |_| async {
            match sqlx::query("SELECT * FROM jobs WHERE id = $1").bind(id).fetch_optional(&self.pool).await? {
                Some(r) => job_from_row(&r),
                None => Err(StoreError::NoSuchJob(id.to_string())),
            }
        })
        .await
    }

    pub async fn transition(&self, id: &str, from: &[JobState], to: JobState, stop_reason: Option<&str>, error: Option<&str>) -> Result<bool, StoreError> {
        if let Some(&bad) = from.iter().find(|f| !f.can_become(to)) {
            return Err(StoreError::Transition { job: id.to_string(), from: bad, to });
        }
        retry("change state", |_| async {
            let mut tx = self.pool.begin().await?;
            let (state, _) = Self::current(&mut tx, id).await?;
            if !from.contains(&state) {
                return Ok(false);
            }
            sqlx::query("UPDATE jobs SET state = $1, stop_reason = COALESCE($2, stop_reason), error = $3, updated_at = $4 WHERE id = $5")
                .bind(to.as_str())
                .bind(stop_reason)
                .bind(error)
                .bind(now_rfc3339())
                .bind(id)
                .execute(&mut *tx)
                .await?;
            Self::event(&mut tx, id, "state", None, &serde_json::json!({ "state": to, "stop_reason": stop_reason, "error": error })).await?;
            if matches!(to, JobState::Queued | JobState::Interrupted) {
                Self::notify(&mut tx, QUEUE, id).await?;
            }
            tx.commit().await?;
            Ok(true)
        })
        .await
    }

    pub async fn requeue(&self, id: &str) -> Result<bool, StoreError> {
        retry("requeue", |_| async {
            let mut tx = self.pool.begin().await?;
            let (state, _) = Self::current(&mut tx, id).await?;
            if !state.can_become(JobState::Queued) {
                return Ok(false);
            }
            sqlx::query("UPDATE jobs SET state = $1, stop_reason = NULL, error = NULL, updated_at = $2 WHERE id = $3")
                .bind(JobState::Queued.as_str())
                .bind(now_rfc3339())
                .bind(id)
                .execute(&mut *tx)
                .await?;
            Self::state_event(&mut tx, id, JobState::Queued, None, None).await?;
            tx.commit().await?;
            Ok(true)
        })
        .await
    }

    /// `SET` clause of a claim: the fence and the attempt count go up, the lease starts now by
    /// the database's clock ($1 owner, $2 lease in ms, $3 timestamp).
    const CLAIM_SET: &'static str = "state = 'running', fence = j.fence + 1, attempts = j.attempts + 1, lease_owner = $1, \
         lease_until = now() + $2 * interval '1 millisecond', lease_ms = $2, updated_at = $3, stop_reason = NULL, error = NULL";

    pub async fn claim(&self, id: &str, owner: &str, lease_ms: i64) -> Result<Option<i64>, StoreError> {
        retry("claim", |_| async {
            let mut tx = self.pool.begin().await?;
            let (state, _) = Self::current(&mut tx, id).await?;
            if !state.can_become(JobState::Running) {
                return Ok(None);
            }
            let sql = format!("UPDATE jobs j SET {} WHERE j.id = $4 RETURNING j.fence", Self::CLAIM_SET);
            let row = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(owner).bind(lease_ms).bind(now_rfc3339()).bind(id).fetch_one(&mut *tx).await?;
            Self::state_event(&mut tx, id, JobState::Running, None, None).await?;
            tx.commit().await?;
            Ok(Some(row.try_get("fence")?))
        })
        .await
    }

    /// Claims the oldest claimable job; racing claimers on any host skip each other's locked
    /// rows, so no two get the same job.
    pub async fn claim_next(&self, owner: &str, max_attempts: i64, lease_ms: i64) -> Result<Option<(String, i64)>, StoreError> {
        retry("claim", |_| async {
            let mut tx = self.pool.begin().await?;
            let sql = format!(
                "WITH n AS (SELECT id FROM jobs WHERE state = 'queued' OR (state = 'interrupted' AND attempts < $4) \
                 ORDER BY qid LIMIT 1 FOR UPDATE SKIP LOCKED) \
                 UPDATE jobs j SET {} FROM n WHERE j.id = n.id RETURNING j.id, j.fence",
                Self::CLAIM_SET
            );
            let row = sqlx::query(sqlx::AssertSqlSafe(sql)).bind(owner).bind(lease_ms).bind(now_rfc3339()).bind(max_attempts).fetch_optional(&mut *tx).await?;
            let Some(row) = row else { return Ok(None) };
            let (id, fence): (String, i64) = (row.try_get("id")?, row.try_get("fence")?);
            Self::state_event(&mut tx, &id, JobState::Running, None, None).await?;
            tx.commit().await?;
            Ok(Some((id, fence)))
        })
        .await
    }

    pub async fn insert_point(&self, job: &str, fence: i64, p: &BranchPoint) -> Result<(), StoreError> {
        if let Some(field) = non_finite(p) {
            return Err(StoreError::NonFinite { job: job.to_string(), seq: p.seq, field });
        }
        let probes: Vec<ProbeValue> = p.probes.iter().map(|v| ProbeValue { transverse: v[0], axial: v[1] }).collect();
        let probes = serde_json::to_string(&probes).expect("plain numbers");
        let mu: Vec<f64> = p.multipliers.iter().flat_map(|z| [z[0], z[1]]).collect();
        let (mu, cp) = (checkpoint::f64s_to_bytes(&mu), checkpoint::encode(&p.checkpoint));
        let seq = p.seq as i64;
        retry("store point", |_| async {
            let mut tx = self.pool.begin().await?;
            // the fence check and the row lock in one statement: a stale worker matches nothing
            let held = sqlx::query(
                "UPDATE jobs SET points = points + 1, updated_at = $1, lease_until = now() + lease_ms * interval '1 millisecond' \
                 WHERE id = $2 AND fence = $3 AND points = $4 AND state IN ('running', 'cancelling')",
            )
            .bind(now_rfc3339())
            .bind(job)
            .bind(fence)
            .bind(seq)
            .execute(&mut *tx)
            .await?
            .rows_affected()
                == 1;
            if !held {
                return self.why_not_stored(&mut tx, job, fence, p).await;
            }
            sqlx::query(
                "INSERT INTO points (job_id, seq, period_s, frequency_hz, energy_j, stable, fold, interaction, skipped, iterations, residual, step, probes, multipliers, checkpoint) \
                 VALUES ($1, $2, $3, $4, $5, $6, $7, $8, $9, $10, $11, $12, $13, $14, $15)",
            )
            .bind(job)
            .bind(seq)
            .bind(p.period_s)
            .bind(p.frequency_hz)
            .bind(p.energy_j)
            .bind(p.stable)
            .bind(p.is_fold())
            .bind(p.fold_label())
            .bind(p.jump_label())
            .bind(p.iterations as i64)
            .bind(p.residual)
            .bind(p.step)
            .bind(&probes)
            .bind(&mu)
            .bind(&cp)
            .execute(&mut *tx)
            .await?;
            let data = serde_json::json!({ "seq": p.seq, "frequency_hz": p.frequency_hz, "energy_j": p.energy_j, "probe_amplitude": p.probes.first().map(|v| v[0]), "stable": p.stable });
            Self::event(&mut tx, job, "point", Some(seq), &data).await?;
            tx.commit().await?;
            Ok(())
        })
        .await
    }

    /// Why the fenced update of a point's job matched no row: the job is gone, the worker no
    /// longer holds it, the seq is out of order, or the same point is stored already (an
    /// earlier try whose commit was not answered): that one is done.
    async fn why_not_stored(&self, tx: &mut Tx<'_>, job: &str, fence: i64, p: &BranchPoint) -> Result<(), StoreError> {
        let row = sqlx::query("SELECT points, fence, state FROM jobs WHERE id = $1").bind(job).fetch_optional(&mut **tx).await?;
        let Some(row) = row else { return Err(StoreError::NoSuchJob(job.to_string())) };
        let (stored, current, state): (i64, i64, JobState) = (row.try_get("points")?, row.try_get("fence")?, state_of(&row)?);
        if current != fence || !state.is_active() {
            return Err(StoreError::Fenced { job: job.to_string(), fence });
        }
        if stored == p.seq as i64 + 1 {
            let r = sqlx::query("SELECT multipliers, checkpoint FROM points WHERE job_id = $1 AND seq = $2")
                .bind(job)
                .bind(p.seq as i64)
                .fetch_optional(&mut **tx)
                .await?;
            if let Some(r) = r {
                let (mu, cp): (Vec<u8>, Vec<u8>) = (r.try_get("multipliers")?, r.try_get("checkpoint")?);
                if same_point(p, &mu, &cp) {
                    return Ok(());
                }
            }
        }
        Err(StoreError::OutOfOrder { job: job.to_string(), seq: p.seq, stored })
    }

    pub async fn finish(&self, job: &str, fence: i64, state: JobState, stop_reason: Option<&str>, error: Option<&str>) -> Result<bool, StoreError> {
        retry("finish job", |attempt| async move {
            let mut tx = self.pool.begin().await?;
            let (current, held) = Self::current(&mut tx, job).await?;
            if held != fence || !current.is_active() {
                // a retry whose first try committed finds the job already where it was sent
                return Ok(attempt > 0 && held == fence && current == state);
            }
            if !current.can_become(state) {
                return Err(StoreError::Transition { job: job.to_string(), from: current, to: state });
            }
            let refund = i64::from(state == JobState::Interrupted);
            sqlx::query(
                "UPDATE jobs SET state = $1, stop_reason = $2, error = $3, attempts = GREATEST(attempts - $4, 0), lease_owner = NULL, lease_until = NULL, updated_at = $5 WHERE id = $6",
            )
            .bind(state.as_str())
            .bind(stop_reason)
            .bind(error)
            .bind(refund)
            .bind(now_rfc3339())
            .bind(job)
            .execute(&mut *tx)
            .await?;
            Self::event(&mut tx, job, "state", None, &serde_json::json!({ "state": state, "stop_reason": stop_reason, "error": error })).await?;
            if state == JobState::Interrupted {
                Self::notify(&mut tx, QUEUE, job).await?;
            }
            tx.commit().await?;
            Ok(true)
        })
        .await
    }

    pub async fn create_campaign(
        &self,
        id: &str,
        name: &str,
        spec_json: &str,
        axes: &[String],
        jobs: &[NewJob],
        idempotency: Option<(&str, &str)>,
    ) -> Result<CampaignRow, StoreError> {
        let axes = serde_json::to_string(axes).expect("names");
        retry("create campaign", |_| async {
            let now = now_rfc3339();
            let mut tx = self.pool.begin().await?;
            sqlx::query("INSERT INTO campaigns (id, name, spec, axes, created_at, idempotency_key, body_sha256) VALUES ($1, $2, $3, $4, $5, $6, $7)")
                .bind(id)
                .bind(name)
                .bind(spec_json)
                .bind(&axes)
                .bind(&now)
                .bind(idempotency.map(|k| k.0))
                .bind(idempotency.map(|k| k.1))
                .execute(&mut *tx)
                .await?;
            for (i, j) in jobs.iter().enumerate() {
                sqlx::query(
                    "INSERT INTO jobs (id, name, spec, state, created_at, updated_at, campaign_id, campaign_index, campaign_axes) \
                     VALUES ($1, $2, $3, 'queued', $4, $4, $5, $6, $7)",
                )
                .bind(&j.id)
                .bind(&j.name)
                .bind(&j.spec)
                .bind(&now)
                .bind(id)
                .bind(i as i64)
                .bind(&j.axes)
                .execute(&mut *tx)
                .await?;
                Self::state_event(&mut tx, &j.id, JobState::Queued, None, None).await?;
            }
            tx.commit().await?;
            Ok(())
        })
        .await
        .or_else(|e| match &e {
            // a retry after an unanswered commit finds its own rows
            StoreError::Db(sqlx::Error::Database(d)) if d.is_unique_violation() && idempotency.is_none() => Ok(()),
            _ => Err(e),
        })?;
        self.campaign(id).await
    }

    pub async fn campaign(&self, id: &str) -> Result<CampaignRow, StoreError> {
        retry("read campaign", |_| async {
            match sqlx::query("SELECT * FROM campaigns WHERE id = $1").bind(id).fetch_optional(&self.pool).await? {
                Some(r) => campaign_from_row(&r),
                None => Err(StoreError::NoSuchCampaign(id.to_string())),
            }
        })
        .await
    }

    pub async fn campaign_by_key(&self, key: &str) -> Result<Option<(CampaignRow, Option<String>)>, StoreError> {
        retry("read campaign", |_| async {
            match sqlx::query("SELECT * FROM campaigns WHERE idempotency_key = $1").bind(key).fetch_optional(&self.pool).await? {
                Some(r) => Ok(Some((campaign_from_row(&r)?, r.try_get("body_sha256")?))),
                None => Ok(None),
            }
        })
        .await
    }

    pub async fn campaign_jobs(&self, id: &str) -> Result<Vec<CampaignJob>, StoreError> {
        retry("read campaign", |_| async {
            let rows = sqlx::query(
                "SELECT j.*, p.seq AS last_seq, p.frequency_hz AS last_frequency_hz, p.energy_j AS last_energy_j, p.probes AS last_probes \
                 FROM jobs j LEFT JOIN points p ON p.job_id = j.id AND p.seq = j.points - 1 WHERE j.campaign_id = $1 ORDER BY j.campaign_index",
            )
            .bind(id)
            .fetch_all(&self.pool)
            .await?;
            rows.iter()
                .map(|r| {
                    Ok(CampaignJob {
                        job: job_from_row(r)?,
                        index: r.try_get("campaign_index")?,
                        axes: r.try_get("campaign_axes")?,
                        last: LastPoint::from_parts(
                            r.try_get("last_seq")?,
                            r.try_get("last_frequency_hz")?,
                            r.try_get("last_energy_j")?,
                            r.try_get("last_probes")?,
                        )?,
                    })
                })
                .collect()
        })
        .await
    }

    pub async fn job_by_key(&self, key: &str) -> Result<Option<(JobRow, Option<String>)>, StoreError> {
        retry("read job", |_| async {
            match sqlx::query("SELECT * FROM jobs WHERE idempotency_key = $1").bind(key).fetch_optional(&self.pool).await? {
                Some(r) => Ok(Some((job_from_row(&r)?, r.try_get("body_sha256")?))),
                None => Ok(None),
            }
        })
        .await
    }

    pub async fn list_jobs(&self, state: Option<JobState>, cursor: i64, limit: i64, newest_first: bool) -> Result<Vec<(i64, JobRow)>, StoreError> {
        let sql = if newest_first {
            "SELECT qid AS cursor, * FROM jobs WHERE qid < $1 AND ($2::text IS NULL OR state = $2) ORDER BY qid DESC LIMIT $3"
        } else {
            "SELECT qid AS cursor, * FROM jobs WHERE qid > $1 AND ($2::text IS NULL OR state = $2) ORDER BY qid LIMIT $3"
        };
        let from = if newest_first && cursor <= 0 { i64::MAX } else { cursor };
        retry("list jobs", |_| async {
            let rows = sqlx::query(sql).bind(from).bind(state.map(|s| s.as_str())).bind(limit).fetch_all(&self.pool).await?;
            rows.iter().map(|r| Ok((r.try_get("cursor")?, job_from_row(r)?))).collect()
        })
        .await
    }

    pub async fn next_claimable(&self, max_attempts: i64) -> Result<Option<String>, StoreError> {
        retry("read queue", |_| async {
            let row = sqlx::query("SELECT id FROM jobs WHERE state = 'queued' OR (state = 'interrupted' AND attempts < $1) ORDER BY qid LIMIT 1")
                .bind(max_attempts)
                .fetch_optional(&self.pool)
                .await?;
            Ok(match row {
                Some(r) => Some(r.try_get("id")?),
                None => None,
            })
        })
        .await
    }

    /// The reaper: only jobs whose lease ran out by the database's clock are taken back, and
    /// interrupted jobs past the attempt budget fail; live jobs of other hosts are left alone.
    /// Rows another reaper is working on are skipped.
    pub async fn reap(&self, max_attempts: i64) -> Result<u64, StoreError> {
        retry("reap", |_| async {
            let mut tx = self.pool.begin().await?;
            let rows = sqlx::query(
                "SELECT id, state, attempts FROM jobs WHERE (state IN ('running', 'cancelling') AND lease_until < now()) \
                 OR (state = 'interrupted' AND attempts >= $1) FOR UPDATE SKIP LOCKED",
            )
            .bind(max_attempts)
            .fetch_all(&mut *tx)
            .await?;
            let now = now_rfc3339();
            let mut n = 0;
            for r in &rows {
                let (id, state, attempts): (String, JobState, i64) = (r.try_get("id")?, state_of(r)?, r.try_get("attempts")?);
                let (to, stop, error) = reaped(state, attempts, max_attempts);
                if to == state {
                    continue;
                }
                sqlx::query(
                    "UPDATE jobs SET state = $1, stop_reason = COALESCE($2, stop_reason), error = COALESCE($3, error), lease_owner = NULL, lease_until = NULL, updated_at = $4 WHERE id = $5",
                )
                .bind(to.as_str())
                .bind(stop)
                .bind(error)
                .bind(&now)
                .bind(&id)
                .execute(&mut *tx)
                .await?;
                Self::event(&mut tx, &id, "state", None, &serde_json::json!({ "state": to, "stop_reason": stop, "error": error })).await?;
                if to == JobState::Interrupted {
                    Self::notify(&mut tx, QUEUE, &id).await?;
                }
                n += u64::from(state.is_active());
            }
            tx.commit().await?;
            Ok(n)
        })
        .await
    }

    pub async fn heartbeat(&self, job: &str, fence: i64, lease_ms: i64) -> Result<Beat, StoreError> {
        retry("heartbeat", |_| async {
            let row = sqlx::query(
                "UPDATE jobs SET lease_until = now() + $1 * interval '1 millisecond', lease_ms = $1 \
                 WHERE id = $2 AND fence = $3 AND state IN ('running', 'cancelling') RETURNING state",
            )
            .bind(lease_ms)
            .bind(job)
            .bind(fence)
            .fetch_optional(&self.pool)
            .await?;
            Ok(match row {
                Some(r) => Beat { held: true, cancelling: state_of(&r)? == JobState::Cancelling },
                None => Beat { held: false, cancelling: false },
            })
        })
        .await
    }

    /// Records the model the run of a job held with `fence` runs on, and why; false when the
    /// worker no longer holds the job.
    pub async fn record_model(&self, job: &str, fence: i64, model: &str, reason: &str) -> Result<bool, StoreError> {
        retry("record model", |_| async {
            let done = sqlx::query("UPDATE jobs SET model = $1, model_reason = $2 WHERE id = $3 AND fence = $4 AND state IN ('running', 'cancelling')")
                .bind(model)
                .bind(reason)
                .bind(job)
                .bind(fence)
                .execute(&self.pool)
                .await?
                .rows_affected();
            Ok(done == 1)
        })
        .await
    }

    pub async fn recent_point_times(&self, job: &str, limit: i64) -> Result<Vec<(i64, i64)>, StoreError> {
        let running = format!("%\"state\":\"{}\"%", JobState::Running);
        let rows = retry("read events", |_| async {
            Ok(sqlx::query(
                "SELECT seq, at FROM events WHERE job_id = $1 AND kind = 'point' \
                 AND id > (SELECT COALESCE(MAX(id), 0) FROM events WHERE job_id = $1 AND kind = 'state' AND data LIKE $2) ORDER BY id DESC LIMIT $3",
            )
            .bind(job)
            .bind(&running)
            .bind(limit)
            .fetch_all(&self.pool)
            .await?)
        })
        .await?;
        let mut out = Vec::new();
        for r in &rows {
            let (seq, at): (Option<i64>, String) = (r.try_get("seq")?, r.try_get("at")?);
            if let (Some(seq), Some(ms)) = (seq, super::rows::rfc3339_ms(&at)) {
                out.push((seq, ms));
            }
        }
        Ok(out)
    }

    pub async fn events(&self, job: &str, after_id: i64, limit: i64) -> Result<Vec<(i64, String, String)>, StoreError> {
        retry("read events", |_| async {
            let rows = sqlx::query("SELECT id, kind, data FROM events WHERE job_id = $1 AND id > $2 ORDER BY id LIMIT $3")
                .bind(job)
                .bind(after_id)
                .bind(limit)
                .fetch_all(&self.pool)
                .await?;
            rows.iter().map(|r| Ok((r.try_get("id")?, r.try_get("kind")?, r.try_get("data")?))).collect()
        })
        .await
    }

    pub async fn point(&self, job: &str, seq: i64) -> Result<Option<(PointRow, Vec<[f64; 2]>, Checkpoint)>, StoreError> {
        retry("read point", |_| async {
            let Some(r) = sqlx::query("SELECT * FROM points WHERE job_id = $1 AND seq = $2").bind(job).bind(seq).fetch_optional(&self.pool).await? else {
                return Ok(None);
            };
            let mu: Vec<u8> = r.try_get("multipliers")?;
            let cp: Vec<u8> = r.try_get("checkpoint")?;
            let mu = checkpoint::bytes_to_f64s(&mu).map_err(StoreError::Corrupt)?;
            let cp = checkpoint::decode(&cp).map_err(StoreError::Corrupt)?;
            Ok(Some((point_from_row(&r)?, mu.chunks_exact(2).map(|c| [c[0], c[1]]).collect(), cp)))
        })
        .await
    }

    pub async fn delete_job(&self, id: &str) -> Result<bool, StoreError> {
        retry("delete job", |_| async {
            let mut tx = self.pool.begin().await?;
            let (state, _) = Self::current(&mut tx, id).await?;
            if !state.is_terminal() {
                return Ok(false);
            }
            for sql in ["DELETE FROM points WHERE job_id = $1", "DELETE FROM events WHERE job_id = $1", "DELETE FROM jobs WHERE id = $1"] {
                sqlx::query(sql).bind(id).execute(&mut *tx).await?;
            }
            tx.commit().await?;
            Ok(true)
        })
        .await
    }

    pub async fn reset_attempts(&self, job: &str) -> Result<(), StoreError> {
        retry("reset attempts", |_| async {
            sqlx::query("UPDATE jobs SET attempts = 0 WHERE id = $1").bind(job).execute(&self.pool).await?;
            Ok(())
        })
        .await
    }

    pub async fn raise_limits(&self, job: &str, max_points: Option<i64>, max_energy_j: Option<f64>) -> Result<(), StoreError> {
        retry("raise limits", |_| async {
            sqlx::query("UPDATE jobs SET max_points = COALESCE($1, max_points), max_energy_j = COALESCE($2, max_energy_j), updated_at = $3 WHERE id = $4")
                .bind(max_points)
                .bind(max_energy_j)
                .bind(now_rfc3339())
                .bind(job)
                .execute(&self.pool)
                .await?;
            Ok(())
        })
        .await
    }

    pub async fn last_checkpoint(&self, job: &str) -> Result<Option<(Checkpoint, i64)>, StoreError> {
        retry("read checkpoint", |_| async {
            let row =
                sqlx::query("SELECT seq, checkpoint FROM points WHERE job_id = $1 ORDER BY seq DESC LIMIT 1").bind(job).fetch_optional(&self.pool).await?;
            match row {
                None => Ok(None),
                Some(r) => {
                    let seq: i64 = r.try_get("seq")?;
                    let blob: Vec<u8> = r.try_get("checkpoint")?;
                    Ok(Some((checkpoint::decode(&blob).map_err(StoreError::Corrupt)?, seq + 1)))
                }
            }
        })
        .await
    }

    pub async fn points(&self, job: &str, after_seq: i64, limit: i64) -> Result<Vec<PointRow>, StoreError> {
        retry("read points", |_| async {
            let rows = sqlx::query("SELECT * FROM points WHERE job_id = $1 AND seq > $2 ORDER BY seq LIMIT $3")
                .bind(job)
                .bind(after_seq)
                .bind(limit)
                .fetch_all(&self.pool)
                .await?;
            rows.iter().map(point_from_row).collect()
        })
        .await
    }

    pub async fn checkpoints(&self, job: &str) -> Result<Vec<Vec<u8>>, StoreError> {
        retry("read checkpoints", |_| async {
            let rows = sqlx::query("SELECT checkpoint FROM points WHERE job_id = $1 ORDER BY seq").bind(job).fetch_all(&self.pool).await?;
            Ok(rows.iter().map(|r| r.try_get("checkpoint")).collect::<Result<_, _>>()?)
        })
        .await
    }
}

/// Forwards notifications to this process's subscribers. After the listener lost its
/// connection (it reconnects by itself) every subscriber is woken, since what was sent
/// meanwhile is lost.
async fn listen(mut listener: PgListener, feed: broadcast::Sender<Committed>, queue: broadcast::Sender<()>) {
    loop {
        match listener.try_recv().await {
            Ok(Some(n)) if n.channel() == EVENTS => drop(feed.send(Committed { job: n.payload().to_string() })),
            Ok(Some(_)) => drop(queue.send(())),
            Ok(None) => {
                tracing::warn!("lost the notification connection; reconnecting");
                let _ = queue.send(());
            }
            Err(e) => {
                tracing::warn!(error = %e, "notifications unavailable");
                tokio::time::sleep(Duration::from_secs(1)).await;
            }
        }
    }
}

/// `url` without its password, for error messages.
pub fn redact(url: &str) -> String {
    match (url.find("://"), url.rfind('@')) {
        (Some(s), Some(at)) if at > s => {
            let cred = &url[s + 3..at];
            match cred.find(':') {
                Some(c) => format!("{}{}:***{}", &url[..s + 3], &cred[..c], &url[at..]),
                None => url.to_string(),
            }
        }
        _ => url.to_string(),
    }
}

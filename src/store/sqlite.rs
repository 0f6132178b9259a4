//! The SQLite store (sqlx, runtime queries; schema in `migrations/sqlite/`): the embedded
//! default, for one machine (leases on this host's clock; start-up recovery and the reaper take
//! back only the jobs of processes that are gone, so processes may share a file).
//!
//! Durability rules (crate-notes.md, held under 45 kill -9 runs): WAL, `synchronous=FULL`,
//! `busy_timeout`, and every write transaction opened with `BEGIN IMMEDIATE` (a deferred
//! transaction that reads then writes fails at once with SQLITE_BUSY under a concurrent
//! writer). One transaction per point holds the point, the job's progress and an event, so a
//! crash leaves either all three or none. Writers present the job's fence: a worker whose lease
//! was taken over cannot write.

use super::checkpoint;
use super::rows::{BUDGET_SPENT, FEED_CAPACITY, non_finite};
pub use super::rows::{Beat, Committed, JobRow, PointRow, ProbeValue, StoreError, new_job_id, now_rfc3339, rfc3339_ms, unix_ms};
use super::rows::{CampaignJob, CampaignRow, LastPoint, NewJob};
use super::state::JobState;
use crate::nnm::{BranchPoint, Checkpoint, StopReason};
use sqlx::sqlite::{SqliteConnectOptions, SqliteJournalMode, SqlitePoolOptions, SqliteSynchronous};
use sqlx::{Row, SqlitePool};
use std::str::FromStr;
use std::time::Duration;
use tokio::sync::broadcast;

#[derive(Clone, Debug)]
pub struct SqliteStore {
    pub pool: SqlitePool,
    /// told after every commit that wrote an event, so that event streams need not poll
    feed: broadcast::Sender<Committed>,
}

fn job_from_row(r: &sqlx::sqlite::SqliteRow) -> Result<JobRow, sqlx::Error> {
    Ok(JobRow {
        id: r.try_get("id")?,
        name: r.try_get("name")?,
        state: r.try_get("state")?,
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

impl SqliteStore {
    /// Opens (creating if needed) the database file and applies the migrations.
    pub async fn open(path: &str) -> Result<SqliteStore, StoreError> {
        Self::open_with_limit(path, None).await
    }

    /// As [`Store::open`], with an optional cap on the database size in pages (a quota; also how
    /// a full disk is simulated in tests).
    pub async fn open_with_limit(path: &str, max_pages: Option<u64>) -> Result<SqliteStore, StoreError> {
        Self::connect(path, max_pages, true).await
    }

    /// Opens a database that must exist already (the commands that only read or continue).
    pub async fn open_existing(path: &str) -> Result<SqliteStore, StoreError> {
        Self::connect(path, None, false).await
    }

    async fn connect(path: &str, max_pages: Option<u64>, create: bool) -> Result<SqliteStore, StoreError> {
        let mut opts = SqliteConnectOptions::from_str(&format!("sqlite://{path}"))?
            .create_if_missing(create)
            .journal_mode(SqliteJournalMode::Wal)
            .synchronous(SqliteSynchronous::Full)
            .busy_timeout(Duration::from_secs(10))
            .foreign_keys(true);
        if let Some(p) = max_pages {
            opts = opts.pragma("max_page_count", p.to_string());
        }
        let pool = SqlitePoolOptions::new().max_connections(4).connect_with(opts).await?;
        sqlx::migrate!("./migrations/sqlite").run(&pool).await?;
        Ok(SqliteStore { pool, feed: broadcast::Sender::new(FEED_CAPACITY) })
    }

    /// Notices of committed events, from now on.
    pub fn subscribe(&self) -> broadcast::Receiver<Committed> {
        self.feed.subscribe()
    }

    fn committed(&self, job: &str) {
        // no subscriber is no error: nobody is watching
        let _ = self.feed.send(Committed { job: job.to_string() });
    }

    /// Inserts a new job in `state`.
    pub async fn create_job(&self, id: &str, name: &str, spec_json: &str, state: JobState, idempotency: Option<(&str, &str)>) -> Result<JobRow, StoreError> {
        let now = now_rfc3339();
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        sqlx::query("INSERT INTO jobs (id, name, spec, state, created_at, updated_at, idempotency_key, body_sha256) VALUES (?, ?, ?, ?, ?, ?, ?, ?)")
            .bind(id)
            .bind(name)
            .bind(spec_json)
            .bind(state)
            .bind(&now)
            .bind(&now)
            .bind(idempotency.map(|k| k.0))
            .bind(idempotency.map(|k| k.1))
            .execute(&mut *tx)
            .await?;
        Self::event(&mut tx, id, "state", None, &serde_json::json!({ "state": state })).await?;
        tx.commit().await?;
        self.committed(id);
        self.job(id).await
    }

    async fn event(tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>, job: &str, kind: &str, seq: Option<i64>, data: &serde_json::Value) -> Result<(), StoreError> {
        sqlx::query("INSERT INTO events (job_id, kind, seq, data, at) VALUES (?, ?, ?, ?, ?)")
            .bind(job)
            .bind(kind)
            .bind(seq)
            .bind(data.to_string())
            .bind(now_rfc3339())
            .execute(&mut **tx)
            .await?;
        Ok(())
    }

    pub async fn job(&self, id: &str) -> Result<JobRow, StoreError> {
        let row = sqlx::query("SELECT * FROM jobs WHERE id = ?").bind(id).fetch_optional(&self.pool).await?;
        match row {
            Some(r) => Ok(job_from_row(&r)?),
            None => Err(StoreError::NoSuchJob(id.to_string())),
        }
    }

    /// The state and fence of a job, read inside a write transaction.
    async fn current(tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>, id: &str) -> Result<(JobState, i64), StoreError> {
        let row = sqlx::query("SELECT state, fence FROM jobs WHERE id = ?").bind(id).fetch_optional(&mut **tx).await?;
        let Some(row) = row else { return Err(StoreError::NoSuchJob(id.to_string())) };
        Ok((row.try_get("state")?, row.try_get("fence")?))
    }

    /// Compare-and-set of the state: moves the job to `to` when it is in one of `from`;
    /// returns whether it happened. Asking for a move [`JobState::can_become`] forbids is an
    /// error, not a silent no-op.
    pub async fn transition(&self, id: &str, from: &[JobState], to: JobState, stop_reason: Option<&str>, error: Option<&str>) -> Result<bool, StoreError> {
        if let Some(&bad) = from.iter().find(|f| !f.can_become(to)) {
            return Err(StoreError::Transition { job: id.to_string(), from: bad, to });
        }
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (state, _) = Self::current(&mut tx, id).await?;
        if !from.contains(&state) {
            return Ok(false);
        }
        sqlx::query("UPDATE jobs SET state = ?, stop_reason = COALESCE(?, stop_reason), error = ?, updated_at = ? WHERE id = ?")
            .bind(to)
            .bind(stop_reason)
            .bind(error)
            .bind(now_rfc3339())
            .bind(id)
            .execute(&mut *tx)
            .await?;
        Self::event(&mut tx, id, "state", None, &serde_json::json!({ "state": to, "stop_reason": stop_reason, "error": error })).await?;
        tx.commit().await?;
        self.committed(id);
        Ok(true)
    }

    /// Queues an ended or interrupted job again (a resume), forgetting how it last ended.
    pub async fn requeue(&self, id: &str) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (state, _) = Self::current(&mut tx, id).await?;
        if !state.can_become(JobState::Queued) {
            return Ok(false);
        }
        sqlx::query("UPDATE jobs SET state = ?, stop_reason = NULL, error = NULL, updated_at = ? WHERE id = ?")
            .bind(JobState::Queued)
            .bind(now_rfc3339())
            .bind(id)
            .execute(&mut *tx)
            .await?;
        Self::event(&mut tx, id, "state", None, &serde_json::json!({ "state": JobState::Queued })).await?;
        tx.commit().await?;
        self.committed(id);
        Ok(true)
    }

    /// Claims a job for a worker: `queued|interrupted -> running`, bumps the fence and the
    /// attempt count, sets the lease. Returns the new fence, or None when the job was not
    /// claimable.
    pub async fn claim(&self, id: &str, owner: &str, lease_ms: i64) -> Result<Option<i64>, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (state, fence) = Self::current(&mut tx, id).await?;
        if !state.can_become(JobState::Running) {
            return Ok(None);
        }
        sqlx::query(
            "UPDATE jobs SET state = ?, fence = fence + 1, attempts = attempts + 1, lease_owner = ?, lease_until_ms = ?, lease_ms = ?, updated_at = ?, stop_reason = NULL, error = NULL WHERE id = ?",
        )
        .bind(JobState::Running)
        .bind(owner)
        .bind(unix_ms() + lease_ms)
        .bind(lease_ms)
        .bind(now_rfc3339())
        .bind(id)
        .execute(&mut *tx)
        .await?;
        Self::event(&mut tx, id, "state", None, &serde_json::json!({ "state": JobState::Running })).await?;
        tx.commit().await?;
        self.committed(id);
        Ok(Some(fence + 1))
    }

    /// Claims the oldest claimable job (queued, or interrupted within `max_attempts`) in one
    /// transaction: its id and new fence, or None when there is none.
    pub async fn claim_next(&self, owner: &str, max_attempts: i64, lease_ms: i64) -> Result<Option<(String, i64)>, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row = sqlx::query("SELECT id, fence FROM jobs WHERE state = ? OR (state = ? AND attempts < ?) ORDER BY rowid LIMIT 1")
            .bind(JobState::Queued)
            .bind(JobState::Interrupted)
            .bind(max_attempts)
            .fetch_optional(&mut *tx)
            .await?;
        let Some(row) = row else { return Ok(None) };
        let (id, fence): (String, i64) = (row.try_get("id")?, row.try_get("fence")?);
        sqlx::query(
            "UPDATE jobs SET state = ?, fence = fence + 1, attempts = attempts + 1, lease_owner = ?, lease_until_ms = ?, lease_ms = ?, updated_at = ?, stop_reason = NULL, error = NULL WHERE id = ?",
        )
        .bind(JobState::Running)
        .bind(owner)
        .bind(unix_ms() + lease_ms)
        .bind(lease_ms)
        .bind(now_rfc3339())
        .bind(&id)
        .execute(&mut *tx)
        .await?;
        Self::event(&mut tx, &id, "state", None, &serde_json::json!({ "state": JobState::Running })).await?;
        tx.commit().await?;
        self.committed(&id);
        Ok(Some((id, fence + 1)))
    }

    /// Stores a point with its checkpoint, the job's progress and an event, in one
    /// transaction. The point's seq must be the job's point count (no gap, no duplicate) and
    /// the fence must be current.
    pub async fn insert_point(&self, job: &str, fence: i64, p: &BranchPoint) -> Result<(), StoreError> {
        if let Some(field) = non_finite(p) {
            return Err(StoreError::NonFinite { job: job.to_string(), seq: p.seq, field });
        }
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row = sqlx::query("SELECT points, fence, state FROM jobs WHERE id = ?").bind(job).fetch_optional(&mut *tx).await?;
        let Some(row) = row else { return Err(StoreError::NoSuchJob(job.to_string())) };
        let (stored, current, state): (i64, i64, JobState) = (row.try_get("points")?, row.try_get("fence")?, row.try_get("state")?);
        if current != fence || !state.is_active() {
            return Err(StoreError::Fenced { job: job.to_string(), fence });
        }
        if stored == p.seq as i64 + 1 && self.stored_is(job, p, &mut tx).await? {
            // the same point again (a retry after an unanswered commit): done already
            return Ok(());
        }
        if stored != p.seq as i64 {
            return Err(StoreError::OutOfOrder { job: job.to_string(), seq: p.seq, stored });
        }
        let probes: Vec<ProbeValue> = p.probes.iter().map(|v| ProbeValue { transverse: v[0], axial: v[1] }).collect();
        let mu: Vec<f64> = p.multipliers.iter().flat_map(|z| [z[0], z[1]]).collect();
        sqlx::query(
            "INSERT INTO points (job_id, seq, period_s, frequency_hz, energy_j, stable, fold, interaction, skipped, iterations, residual, step, probes, multipliers, checkpoint) \
             VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(job)
        .bind(p.seq as i64)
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
        .bind(serde_json::to_string(&probes).expect("plain numbers"))
        .bind(checkpoint::f64s_to_bytes(&mu))
        .bind(checkpoint::encode(&p.checkpoint))
        .execute(&mut *tx)
        .await?;
        sqlx::query("UPDATE jobs SET points = points + 1, updated_at = ?, lease_until_ms = ? + lease_ms WHERE id = ?")
            .bind(now_rfc3339())
            .bind(unix_ms())
            .bind(job)
            .execute(&mut *tx)
            .await?;
        Self::event(&mut tx, job, "point", Some(p.seq as i64), &serde_json::json!({ "seq": p.seq, "frequency_hz": p.frequency_hz, "energy_j": p.energy_j, "probe_amplitude": p.probes.first().map(|v| v[0]), "stable": p.stable })).await?;
        tx.commit().await?;
        self.committed(job);
        Ok(())
    }

    /// Whether point `p.seq` of `job` is stored with exactly `p`'s checkpoint and multipliers.
    async fn stored_is(&self, job: &str, p: &BranchPoint, tx: &mut sqlx::Transaction<'_, sqlx::Sqlite>) -> Result<bool, StoreError> {
        let row = sqlx::query("SELECT multipliers, checkpoint FROM points WHERE job_id = ? AND seq = ?")
            .bind(job)
            .bind(p.seq as i64)
            .fetch_optional(&mut **tx)
            .await?;
        let Some(row) = row else { return Ok(false) };
        let (mu, cp): (Vec<u8>, Vec<u8>) = (row.try_get("multipliers")?, row.try_get("checkpoint")?);
        Ok(super::rows::same_point(p, &mu, &cp))
    }

    /// Ends a job the worker holds (fence checked): `running|cancelling -> state`.
    pub async fn finish(&self, job: &str, fence: i64, state: JobState, stop_reason: Option<&str>, error: Option<&str>) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (current, held) = Self::current(&mut tx, job).await?;
        if held != fence || !current.is_active() {
            return Ok(false);
        }
        if !current.can_become(state) {
            return Err(StoreError::Transition { job: job.to_string(), from: current, to: state });
        }
        // a planned stop (shutdown) gives its attempt back: only crashes spend the budget
        let refund = i64::from(state == JobState::Interrupted);
        sqlx::query("UPDATE jobs SET state = ?, stop_reason = ?, error = ?, attempts = MAX(attempts - ?, 0), lease_owner = NULL, lease_until_ms = NULL, updated_at = ? WHERE id = ?")
            .bind(state)
            .bind(stop_reason)
            .bind(error)
            .bind(refund)
            .bind(now_rfc3339())
            .bind(job)
            .execute(&mut *tx)
            .await?;
        Self::event(&mut tx, job, "state", None, &serde_json::json!({ "state": state, "stop_reason": stop_reason, "error": error })).await?;
        tx.commit().await?;
        self.committed(job);
        Ok(true)
    }

    /// Inserts a campaign and its jobs, queued in their order, in one transaction.
    pub async fn create_campaign(
        &self,
        id: &str,
        name: &str,
        spec_json: &str,
        axes: &[String],
        jobs: &[NewJob],
        idempotency: Option<(&str, &str)>,
    ) -> Result<CampaignRow, StoreError> {
        let now = now_rfc3339();
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        sqlx::query("INSERT INTO campaigns (id, name, spec, axes, created_at, idempotency_key, body_sha256) VALUES (?, ?, ?, ?, ?, ?, ?)")
            .bind(id)
            .bind(name)
            .bind(spec_json)
            .bind(serde_json::to_string(axes).expect("names"))
            .bind(&now)
            .bind(idempotency.map(|k| k.0))
            .bind(idempotency.map(|k| k.1))
            .execute(&mut *tx)
            .await?;
        for (i, j) in jobs.iter().enumerate() {
            sqlx::query(
                "INSERT INTO jobs (id, name, spec, state, created_at, updated_at, campaign_id, campaign_index, campaign_axes) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            )
            .bind(&j.id)
            .bind(&j.name)
            .bind(&j.spec)
            .bind(JobState::Queued)
            .bind(&now)
            .bind(&now)
            .bind(id)
            .bind(i as i64)
            .bind(&j.axes)
            .execute(&mut *tx)
            .await?;
            Self::event(&mut tx, &j.id, "state", None, &serde_json::json!({ "state": JobState::Queued })).await?;
        }
        tx.commit().await?;
        jobs.iter().for_each(|j| self.committed(&j.id));
        self.campaign(id).await
    }

    pub async fn campaign(&self, id: &str) -> Result<CampaignRow, StoreError> {
        let row = sqlx::query("SELECT * FROM campaigns WHERE id = ?").bind(id).fetch_optional(&self.pool).await?;
        match row {
            Some(r) => campaign_from_row(&r),
            None => Err(StoreError::NoSuchCampaign(id.to_string())),
        }
    }

    pub async fn campaign_by_key(&self, key: &str) -> Result<Option<(CampaignRow, Option<String>)>, StoreError> {
        let row = sqlx::query("SELECT * FROM campaigns WHERE idempotency_key = ?").bind(key).fetch_optional(&self.pool).await?;
        match row {
            Some(r) => Ok(Some((campaign_from_row(&r)?, r.try_get("body_sha256")?))),
            None => Ok(None),
        }
    }

    /// A campaign's jobs in expansion order, each joined with its newest point.
    pub async fn campaign_jobs(&self, id: &str) -> Result<Vec<CampaignJob>, StoreError> {
        let rows = sqlx::query(
            "SELECT j.*, p.seq AS last_seq, p.frequency_hz AS last_frequency_hz, p.energy_j AS last_energy_j, p.probes AS last_probes \
             FROM jobs j LEFT JOIN points p ON p.job_id = j.id AND p.seq = j.points - 1 WHERE j.campaign_id = ? ORDER BY j.campaign_index",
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
    }

    /// The job submitted with an idempotency key, if any.
    pub async fn job_by_key(&self, key: &str) -> Result<Option<(JobRow, Option<String>)>, StoreError> {
        let row = sqlx::query("SELECT * FROM jobs WHERE idempotency_key = ?").bind(key).fetch_optional(&self.pool).await?;
        match row {
            Some(r) => {
                let hash: Option<String> = r.try_get("body_sha256")?;
                Ok(Some((job_from_row(&r)?, hash)))
            }
            None => Ok(None),
        }
    }

    /// Jobs in submission order after the cursor (a rowid; 0 for the first page), optionally
    /// of one state; `newest_first` walks the other way (the cursor is then the last rowid seen).
    pub async fn list_jobs(&self, state: Option<JobState>, cursor: i64, limit: i64, newest_first: bool) -> Result<Vec<(i64, JobRow)>, StoreError> {
        let sql = if newest_first {
            "SELECT rowid AS cursor, * FROM jobs WHERE rowid < ? AND (? IS NULL OR state = ?) ORDER BY rowid DESC LIMIT ?"
        } else {
            "SELECT rowid AS cursor, * FROM jobs WHERE rowid > ? AND (? IS NULL OR state = ?) ORDER BY rowid LIMIT ?"
        };
        let from = if newest_first && cursor <= 0 { i64::MAX } else { cursor };
        let rows = sqlx::query(sql).bind(from).bind(state).bind(state).bind(limit).fetch_all(&self.pool).await?;
        rows.iter().map(|r| Ok((r.try_get("cursor")?, job_from_row(r)?))).collect()
    }

    /// The oldest job a worker may claim: queued, or interrupted within the attempt budget.
    pub async fn next_claimable(&self, max_attempts: i64) -> Result<Option<String>, StoreError> {
        let row = sqlx::query("SELECT id FROM jobs WHERE state = ? OR (state = ? AND attempts < ?) ORDER BY rowid LIMIT 1")
            .bind(JobState::Queued)
            .bind(JobState::Interrupted)
            .bind(max_attempts)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match row {
            Some(r) => Some(r.try_get("id")?),
            None => None,
        })
    }

    /// Start-up recovery: jobs left `running` by a process that is gone become `interrupted`
    /// (requeued by the workers within the attempt budget), `cancelling` ones `cancelled`; jobs
    /// over the budget fail. Gone means its lease ran out, or its holder was a process of this
    /// host that no longer exists (a crash is recovered at once, without waiting out the
    /// lease). A live process sharing the file keeps its jobs. Returns how many were
    /// interrupted.
    pub async fn recover(&self, max_attempts: i64) -> Result<u64, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let now = now_rfc3339();
        let all = sqlx::query("SELECT id, state, attempts, lease_owner, lease_until_ms FROM jobs WHERE state IN (?, ?, ?)")
            .bind(JobState::Running)
            .bind(JobState::Cancelling)
            .bind(JobState::Interrupted)
            .fetch_all(&mut *tx)
            .await?;
        let t = unix_ms();
        let mut rows = Vec::new();
        for r in all {
            let (state, owner, until): (JobState, Option<String>, Option<i64>) = (r.try_get("state")?, r.try_get("lease_owner")?, r.try_get("lease_until_ms")?);
            if !state.is_active() || until.is_none_or(|u| u < t) || owner.as_deref().is_some_and(holder_is_gone) {
                rows.push(r);
            }
        }
        let mut changed = Vec::new();
        let mut interrupted = 0;
        for r in &rows {
            let (id, state, attempts): (String, JobState, i64) = (r.try_get("id")?, r.try_get("state")?, r.try_get("attempts")?);
            let (to, stop, error) = match state {
                JobState::Cancelling => (JobState::Cancelled, Some(StopReason::Cancelled.as_str()), None),
                _ if attempts >= max_attempts => (JobState::Failed, None, Some(BUDGET_SPENT)),
                JobState::Running => (JobState::Interrupted, None, None),
                _ => continue,
            };
            interrupted += u64::from(state == JobState::Running && to == JobState::Interrupted);
            sqlx::query("UPDATE jobs SET state = ?, stop_reason = COALESCE(?, stop_reason), error = COALESCE(?, error), lease_owner = NULL, lease_until_ms = NULL, updated_at = ? WHERE id = ?")
                .bind(to)
                .bind(stop)
                .bind(error)
                .bind(&now)
                .bind(&id)
                .execute(&mut *tx)
                .await?;
            Self::event(&mut tx, &id, "state", None, &serde_json::json!({ "state": to, "stop_reason": stop, "error": error })).await?;
            changed.push(id);
        }
        tx.commit().await?;
        changed.iter().for_each(|id| self.committed(id));
        Ok(interrupted)
    }

    /// (seq, unix ms) of the newest `limit` points of the job's current run (since it was last
    /// claimed), from their events: how fast it goes now.
    pub async fn recent_point_times(&self, job: &str, limit: i64) -> Result<Vec<(i64, i64)>, StoreError> {
        let rows = sqlx::query(
            "SELECT seq, at FROM events WHERE job_id = ? AND kind = 'point' \
             AND id > (SELECT COALESCE(MAX(id), 0) FROM events WHERE job_id = ? AND kind = 'state' AND data LIKE ?) ORDER BY id DESC LIMIT ?",
        )
        .bind(job)
        .bind(job)
        .bind(format!("%\"state\":\"{}\"%", JobState::Running))
        .bind(limit)
        .fetch_all(&self.pool)
        .await?;
        let mut out = Vec::new();
        for r in &rows {
            let (seq, at): (Option<i64>, String) = (r.try_get("seq")?, r.try_get("at")?);
            if let (Some(seq), Some(ms)) = (seq, rfc3339_ms(&at)) {
                out.push((seq, ms));
            }
        }
        Ok(out)
    }

    /// Events of a job after `after_id`.
    pub async fn events(&self, job: &str, after_id: i64, limit: i64) -> Result<Vec<(i64, String, String)>, StoreError> {
        let rows = sqlx::query("SELECT id, kind, data FROM events WHERE job_id = ? AND id > ? ORDER BY id LIMIT ?")
            .bind(job)
            .bind(after_id)
            .bind(limit)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|r| Ok((r.try_get("id")?, r.try_get("kind")?, r.try_get("data")?))).collect()
    }

    /// One point in full: the row, its Floquet multipliers and its checkpoint (one query).
    pub async fn point(&self, job: &str, seq: i64) -> Result<Option<(PointRow, Vec<[f64; 2]>, Checkpoint)>, StoreError> {
        let Some(r) = sqlx::query("SELECT * FROM points WHERE job_id = ? AND seq = ?").bind(job).bind(seq).fetch_optional(&self.pool).await? else {
            return Ok(None);
        };
        let mu: Vec<u8> = r.try_get("multipliers")?;
        let cp: Vec<u8> = r.try_get("checkpoint")?;
        let mu = checkpoint::bytes_to_f64s(&mu).map_err(StoreError::Corrupt)?;
        let cp = checkpoint::decode(&cp).map_err(StoreError::Corrupt)?;
        Ok(Some((point_from_row(&r)?, mu.chunks_exact(2).map(|c| [c[0], c[1]]).collect(), cp)))
    }

    /// The worker's heartbeat: extends the lease of a job held with `fence` and reads whether
    /// a cancel was asked (a stale fence renews nothing and reads as not held).
    pub async fn heartbeat(&self, job: &str, fence: i64, lease_ms: i64) -> Result<Beat, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let row = sqlx::query("UPDATE jobs SET lease_until_ms = ?, lease_ms = ? WHERE id = ? AND fence = ? AND state IN (?, ?) RETURNING state")
            .bind(unix_ms() + lease_ms)
            .bind(lease_ms)
            .bind(job)
            .bind(fence)
            .bind(JobState::Running)
            .bind(JobState::Cancelling)
            .fetch_optional(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(match row {
            Some(r) => Beat { held: true, cancelling: r.try_get::<JobState, _>("state")? == JobState::Cancelling },
            None => Beat { held: false, cancelling: false },
        })
    }

    /// Records the model the run of a job held with `fence` runs on, and why; false when the
    /// worker no longer holds the job.
    pub async fn record_model(&self, job: &str, fence: i64, model: &str, reason: &str) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let done = sqlx::query("UPDATE jobs SET model = ?, model_reason = ? WHERE id = ? AND fence = ? AND state IN (?, ?)")
            .bind(model)
            .bind(reason)
            .bind(job)
            .bind(fence)
            .bind(JobState::Running)
            .bind(JobState::Cancelling)
            .execute(&mut *tx)
            .await?
            .rows_affected();
        tx.commit().await?;
        Ok(done == 1)
    }

    /// The reaper: jobs whose lease ran out become interrupted (or failed, past the attempt
    /// budget; cancelled, when a cancel was asked). Live leases are left alone. Returns how
    /// many jobs it took back.
    pub async fn reap(&self, max_attempts: i64) -> Result<u64, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let rows = sqlx::query("SELECT id, state, attempts FROM jobs WHERE state IN (?, ?) AND lease_until_ms < ?")
            .bind(JobState::Running)
            .bind(JobState::Cancelling)
            .bind(unix_ms())
            .fetch_all(&mut *tx)
            .await?;
        let now = now_rfc3339();
        let mut changed = Vec::new();
        for r in &rows {
            let (id, state, attempts): (String, JobState, i64) = (r.try_get("id")?, r.try_get("state")?, r.try_get("attempts")?);
            let (to, stop, error) = super::rows::reaped(state, attempts, max_attempts);
            sqlx::query("UPDATE jobs SET state = ?, stop_reason = COALESCE(?, stop_reason), error = COALESCE(?, error), lease_owner = NULL, lease_until_ms = NULL, updated_at = ? WHERE id = ?")
                .bind(to)
                .bind(stop)
                .bind(error)
                .bind(&now)
                .bind(&id)
                .execute(&mut *tx)
                .await?;
            Self::event(&mut tx, &id, "state", None, &serde_json::json!({ "state": to, "stop_reason": stop, "error": error })).await?;
            changed.push(id);
        }
        tx.commit().await?;
        changed.iter().for_each(|id| self.committed(id));
        Ok(changed.len() as u64)
    }

    /// Removes an ended job with its points and events; false when the job has not ended.
    pub async fn delete_job(&self, id: &str) -> Result<bool, StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        let (state, _) = Self::current(&mut tx, id).await?;
        if !state.is_terminal() {
            return Ok(false);
        }
        for sql in ["DELETE FROM points WHERE job_id = ?", "DELETE FROM events WHERE job_id = ?", "DELETE FROM jobs WHERE id = ?"] {
            sqlx::query(sql).bind(id).execute(&mut *tx).await?;
        }
        tx.commit().await?;
        Ok(true)
    }

    /// A user's resume restarts the attempt budget.
    pub async fn reset_attempts(&self, job: &str) -> Result<(), StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        sqlx::query("UPDATE jobs SET attempts = 0 WHERE id = ?").bind(job).execute(&mut *tx).await?;
        tx.commit().await?;
        Ok(())
    }

    /// Raises the stopping limits of a job for its next run (never its physics).
    pub async fn raise_limits(&self, job: &str, max_points: Option<i64>, max_energy_j: Option<f64>) -> Result<(), StoreError> {
        let mut tx = self.pool.begin_with("BEGIN IMMEDIATE").await?;
        sqlx::query("UPDATE jobs SET max_points = COALESCE(?, max_points), max_energy_j = COALESCE(?, max_energy_j), updated_at = ? WHERE id = ?")
            .bind(max_points)
            .bind(max_energy_j)
            .bind(now_rfc3339())
            .bind(job)
            .execute(&mut *tx)
            .await?;
        tx.commit().await?;
        Ok(())
    }

    /// The checkpoint of the job's last point and the number of points.
    pub async fn last_checkpoint(&self, job: &str) -> Result<Option<(Checkpoint, i64)>, StoreError> {
        let row = sqlx::query("SELECT seq, checkpoint FROM points WHERE job_id = ? ORDER BY seq DESC LIMIT 1").bind(job).fetch_optional(&self.pool).await?;
        match row {
            None => Ok(None),
            Some(r) => {
                let seq: i64 = r.try_get("seq")?;
                let blob: Vec<u8> = r.try_get("checkpoint")?;
                let cp = checkpoint::decode(&blob).map_err(StoreError::Corrupt)?;
                Ok(Some((cp, seq + 1)))
            }
        }
    }

    /// Points with `seq > after_seq`, at most `limit`.
    pub async fn points(&self, job: &str, after_seq: i64, limit: i64) -> Result<Vec<PointRow>, StoreError> {
        let rows = sqlx::query("SELECT * FROM points WHERE job_id = ? AND seq > ? ORDER BY seq LIMIT ?")
            .bind(job)
            .bind(after_seq)
            .bind(limit)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(point_from_row).collect()
    }

    /// Raw checkpoint blobs of a job in seq order (for bit-identity checks).
    pub async fn checkpoints(&self, job: &str) -> Result<Vec<Vec<u8>>, StoreError> {
        let rows = sqlx::query("SELECT checkpoint FROM points WHERE job_id = ? ORDER BY seq").bind(job).fetch_all(&self.pool).await?;
        Ok(rows.iter().map(|r| r.try_get("checkpoint")).collect::<Result<_, _>>()?)
    }
}

/// Whether the holder named by a lease owner (`host/pid/role`, [`crate::job::lease::owner`])
/// is a process of this host that has ended (this process, at start-up, holds nothing yet).
/// Unknown hosts and unreadable names are alive: their leases must run out.
fn holder_is_gone(owner: &str) -> bool {
    let mut parts = owner.split('/');
    let (Some(host), Some(pid)) = (parts.next(), parts.next().and_then(|p| p.parse::<u32>().ok())) else { return false };
    let here = crate::job::lease::owner("");
    if !here.starts_with(&format!("{host}/")) || !cfg!(target_os = "linux") {
        return false;
    }
    pid == std::process::id() || !std::path::Path::new(&format!("/proc/{pid}")).exists()
}

fn campaign_from_row(r: &sqlx::sqlite::SqliteRow) -> Result<CampaignRow, StoreError> {
    let axes: String = r.try_get("axes")?;
    Ok(CampaignRow {
        id: r.try_get("id")?,
        name: r.try_get("name")?,
        created_at: r.try_get("created_at")?,
        axes: serde_json::from_str(&axes).map_err(|e| StoreError::Corrupt(e.to_string()))?,
        spec: r.try_get("spec")?,
    })
}

fn point_from_row(r: &sqlx::sqlite::SqliteRow) -> Result<PointRow, StoreError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn point(seq: u64) -> BranchPoint {
        let checkpoint = Checkpoint {
            seq,
            q_base: vec![0.0, 1.0],
            v_base: Vec::new(),
            period_s: 0.02,
            tangent: vec![0.6, 0.8],
            step: 0.1,
            period_scale_s: 0.02,
            tongue_share: 0.0,
            period_trend: 0.0,
            skipped: None,
            translations: Default::default(),
            preconditioner: None,
        };
        BranchPoint {
            seq,
            period_s: 0.02,
            frequency_hz: 50.0,
            energy_j: 1e-3,
            probes: vec![[0.5, 0.01]],
            multipliers: vec![[1.0, 0.0]],
            stable: true,
            iterations: 2,
            residual: 1e-9,
            step: 0.1,
            special: Vec::new(),
            checkpoint,
        }
    }

    /// A point holding NaN or an infinity anywhere, its checkpoint included, is refused and
    /// nothing of it is stored; the finite point after it goes in as the first.
    #[tokio::test]
    async fn no_nan_or_infinity_is_ever_checkpointed() {
        let path = std::env::temp_dir().join(format!("lienm-nonfinite-{}.db", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let store = SqliteStore::open(path.to_str().unwrap()).await.unwrap();
        store.create_job("j", "j", "{}", JobState::Queued, None).await.unwrap();
        let fence = store.claim("j", "test", 60_000).await.unwrap().unwrap();
        let poisons: [fn(&mut BranchPoint); 4] = [
            |p| p.energy_j = f64::NAN,
            |p| p.multipliers[0][1] = f64::INFINITY,
            |p| p.checkpoint.q_base[1] = f64::NAN,
            |p| p.checkpoint.tangent[0] = f64::NEG_INFINITY,
        ];
        for poison in poisons {
            let mut p = point(0);
            poison(&mut p);
            assert!(matches!(store.insert_point("j", fence, &p).await, Err(StoreError::NonFinite { .. })));
        }
        assert_eq!(store.job("j").await.unwrap().points, 0);
        store.insert_point("j", fence, &point(0)).await.unwrap();
        assert_eq!(store.job("j").await.unwrap().points, 1);
        drop(store);
        for ext in ["", "-wal", "-shm"] {
            let _ = std::fs::remove_file(format!("{}{ext}", path.display()));
        }
    }
}

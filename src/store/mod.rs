//! Persistence: every converged point checkpointed in a database, SQLite (`sqlite`, the
//! embedded default) or PostgreSQL (`postgres`, shared by workers on many hosts), behind one
//! [`Store`]; the bit-exact encoding of the continuation state (`checkpoint`) and the job
//! lifecycle (`state`). The engine knows nothing of this module, and nothing outside it knows
//! which database it talks to.

pub mod checkpoint;
pub mod postgres;
pub mod rows;
pub mod sqlite;
pub mod state;

pub use rows::{Beat, CampaignJob, CampaignRow, Committed, JobRow, LastPoint, NewJob, PointRow, StoreError};
pub use state::JobState;

use crate::nnm::{BranchPoint, Checkpoint};
use postgres::PgStore;
use sqlite::SqliteStore;
use tokio::sync::broadcast;

/// Where `--db` points: a SQLite file (`sqlite://PATH`, `sqlite:PATH` or a bare path) or a
/// PostgreSQL server (`postgres://...` or `postgresql://...`).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Location {
    Sqlite(String),
    Postgres(String),
}

impl Location {
    pub fn parse(db: &str) -> Result<Location, StoreError> {
        if db.trim().is_empty() {
            return Err(StoreError::Url("--db is empty: give a SQLite file or a postgres:// URL".into()));
        }
        if db.starts_with("postgres://") || db.starts_with("postgresql://") {
            return Ok(Location::Postgres(db.to_string()));
        }
        if let Some(path) = db.strip_prefix("sqlite://").or_else(|| db.strip_prefix("sqlite:")) {
            if path.is_empty() {
                return Err(StoreError::Url(format!("--db {db}: no file named after sqlite://")));
            }
            return Ok(Location::Sqlite(path.to_string()));
        }
        if let Some((scheme, _)) = db.split_once("://")
            && !scheme.is_empty()
            && scheme.chars().all(|c| c.is_ascii_alphanumeric() || "+-.".contains(c))
        {
            return Err(StoreError::Url(format!(
                "--db {}: unsupported scheme {scheme}:// (use sqlite://PATH, a file path, or postgres://...)",
                postgres::redact(db)
            )));
        }
        Ok(Location::Sqlite(db.to_string()))
    }

    /// The SQLite file, when it is one (without a `?query`).
    pub fn file(&self) -> Option<&str> {
        match self {
            Location::Sqlite(p) => Some(p.split('?').next().unwrap_or(p)),
            Location::Postgres(_) => None,
        }
    }
}

/// One store, two backends; the same contract, checked by one conformance suite
/// (tests/conformance.rs).
#[derive(Clone, Debug)]
pub enum Store {
    Sqlite(SqliteStore),
    Postgres(PgStore),
}

/// Forwards a call to the backend's method of the same name.
macro_rules! dispatch {
    ($(#[$m:meta])* fn $name:ident(&self $(, $arg:ident: $ty:ty)*) -> $ret:ty) => {
        $(#[$m])*
        pub async fn $name(&self $(, $arg: $ty)*) -> Result<$ret, StoreError> {
            match self {
                Store::Sqlite(s) => s.$name($($arg),*).await,
                Store::Postgres(s) => s.$name($($arg),*).await,
            }
        }
    };
}

impl Store {
    /// Opens (creating a SQLite file if needed) the database `db` names and applies the
    /// migrations.
    pub async fn open(db: &str) -> Result<Store, StoreError> {
        Self::open_with_limit(db, None).await
    }

    /// As [`Store::open`], with a cap on a SQLite file's size in pages (a quota; also how a full
    /// disk is simulated in tests). PostgreSQL has no such cap.
    pub async fn open_with_limit(db: &str, max_pages: Option<u64>) -> Result<Store, StoreError> {
        match Location::parse(db)? {
            Location::Sqlite(path) => Ok(Store::Sqlite(SqliteStore::open_with_limit(&path, max_pages).await?)),
            Location::Postgres(_) if max_pages.is_some() => Err(StoreError::Url("--max-db-pages caps a SQLite file; PostgreSQL sets quotas itself".into())),
            Location::Postgres(url) => Ok(Store::Postgres(PgStore::open(&url).await?)),
        }
    }

    /// Opens a database that must exist already (the commands that only read or continue).
    pub async fn open_existing(db: &str) -> Result<Store, StoreError> {
        match Location::parse(db)? {
            Location::Sqlite(path) => Ok(Store::Sqlite(SqliteStore::open_existing(&path).await?)),
            Location::Postgres(url) => Ok(Store::Postgres(PgStore::open(&url).await?)),
        }
    }

    pub fn is_postgres(&self) -> bool {
        matches!(self, Store::Postgres(_))
    }

    /// Notices of committed events, from now on (on PostgreSQL, any process's commits).
    pub fn subscribe(&self) -> broadcast::Receiver<Committed> {
        match self {
            Store::Sqlite(s) => s.subscribe(),
            Store::Postgres(s) => s.subscribe(),
        }
    }

    /// Notices that a job may have become claimable, sent by other processes (PostgreSQL);
    /// None where only this process queues work (SQLite).
    pub fn subscribe_queue(&self) -> Option<broadcast::Receiver<()>> {
        match self {
            Store::Sqlite(_) => None,
            Store::Postgres(s) => Some(s.subscribe_queue()),
        }
    }

    /// Start-up recovery: only the jobs of holders that are gone are taken back, so live
    /// processes keep theirs. SQLite: expired leases, and at once those of this host's
    /// processes that have ended (a crash is recovered on restart). PostgreSQL: expired leases,
    /// as the reaper does. Returns how many running jobs were taken back.
    pub async fn recover(&self, max_attempts: i64) -> Result<u64, StoreError> {
        match self {
            Store::Sqlite(s) => s.recover(max_attempts).await,
            Store::Postgres(s) => s.reap(max_attempts).await,
        }
    }

    dispatch!(
        /// Inserts a new job in `state`.
        fn create_job(&self, id: &str, name: &str, spec_json: &str, state: JobState, idempotency: Option<(&str, &str)>) -> JobRow
    );
    dispatch!(fn job(&self, id: &str) -> JobRow);
    dispatch!(
        /// Inserts a campaign and its jobs, all queued in their order, in one transaction:
        /// all of them or none.
        fn create_campaign(&self, id: &str, name: &str, spec_json: &str, axes: &[String], jobs: &[NewJob], idempotency: Option<(&str, &str)>) -> CampaignRow
    );
    dispatch!(fn campaign(&self, id: &str) -> CampaignRow);
    dispatch!(
        /// The campaign submitted with an idempotency key, if any, with the stored body hash.
        fn campaign_by_key(&self, key: &str) -> Option<(CampaignRow, Option<String>)>
    );
    dispatch!(
        /// A campaign's jobs in expansion order, each with its newest point (one query).
        fn campaign_jobs(&self, id: &str) -> Vec<CampaignJob>
    );
    dispatch!(
        /// Compare-and-set of the state: moves the job to `to` when it is in one of `from`;
        /// returns whether it happened. A move [`JobState::can_become`] forbids is an error.
        fn transition(&self, id: &str, from: &[JobState], to: JobState, stop_reason: Option<&str>, error: Option<&str>) -> bool
    );
    dispatch!(
        /// Queues an ended or interrupted job again (a resume), forgetting how it last ended.
        fn requeue(&self, id: &str) -> bool
    );
    dispatch!(
        /// Claims job `id`: `queued|interrupted -> running`, bumps the fence and the attempt
        /// count, starts the lease. The new fence, or None when the job was not claimable.
        fn claim(&self, id: &str, owner: &str, lease_ms: i64) -> Option<i64>
    );
    dispatch!(
        /// Claims the oldest claimable job (queued, or interrupted within the attempt budget):
        /// its id and fence. Racing claimers never get the same job.
        fn claim_next(&self, owner: &str, max_attempts: i64, lease_ms: i64) -> Option<(String, i64)>
    );
    dispatch!(
        /// Stores a point with its checkpoint, the job's progress and an event, in one
        /// transaction that checks the fence: the seq must be the job's point count (no gap, no
        /// duplicate). The same point stored already counts as done.
        fn insert_point(&self, job: &str, fence: i64, p: &BranchPoint) -> ()
    );
    dispatch!(
        /// Ends a job the worker holds (fence checked): `running|cancelling -> state`.
        fn finish(&self, job: &str, fence: i64, state: JobState, stop_reason: Option<&str>, error: Option<&str>) -> bool
    );
    dispatch!(
        /// The worker's heartbeat: renews the lease of a job held with `fence` and reads
        /// whether a cancel was asked.
        fn heartbeat(&self, job: &str, fence: i64, lease_ms: i64) -> Beat
    );
    dispatch!(
        /// Records the model the run of a job held with `fence` runs on (`model.kind = "auto"`
        /// resolved) and why; false when the worker no longer holds the job.
        fn record_model(&self, job: &str, fence: i64, model: &str, reason: &str) -> bool
    );
    dispatch!(
        /// The reaper: jobs whose lease ran out become interrupted (failed past the budget,
        /// cancelled when a cancel was asked); live leases are left alone.
        fn reap(&self, max_attempts: i64) -> u64
    );
    dispatch!(
        /// The job submitted with an idempotency key, if any, with the stored body hash.
        fn job_by_key(&self, key: &str) -> Option<(JobRow, Option<String>)>
    );
    dispatch!(
        /// Jobs in submission order after the cursor (0 for the first page), optionally of one
        /// state; `newest_first` walks the other way (the cursor is then the last one seen).
        fn list_jobs(&self, state: Option<JobState>, cursor: i64, limit: i64, newest_first: bool) -> Vec<(i64, JobRow)>
    );
    dispatch!(
        /// The oldest job a worker may claim: queued, or interrupted within the attempt budget.
        fn next_claimable(&self, max_attempts: i64) -> Option<String>
    );
    dispatch!(
        /// (seq, unix ms) of the newest `limit` points of the job's current run.
        fn recent_point_times(&self, job: &str, limit: i64) -> Vec<(i64, i64)>
    );
    dispatch!(
        /// Events of a job after `after_id`.
        fn events(&self, job: &str, after_id: i64, limit: i64) -> Vec<(i64, String, String)>
    );
    dispatch!(
        /// One point in full: the row, its Floquet multipliers and its checkpoint.
        fn point(&self, job: &str, seq: i64) -> Option<(PointRow, Vec<[f64; 2]>, Checkpoint)>
    );
    dispatch!(
        /// Removes an ended job with its points and events; false when it has not ended.
        fn delete_job(&self, id: &str) -> bool
    );
    dispatch!(
        /// A user's resume restarts the attempt budget.
        fn reset_attempts(&self, job: &str) -> ()
    );
    dispatch!(
        /// Raises the stopping limits of a job for its next run (never its physics).
        fn raise_limits(&self, job: &str, max_points: Option<i64>, max_energy_j: Option<f64>) -> ()
    );
    dispatch!(
        /// The checkpoint of the job's last point and the number of points.
        fn last_checkpoint(&self, job: &str) -> Option<(Checkpoint, i64)>
    );
    dispatch!(
        /// Points with `seq > after_seq`, at most `limit`.
        fn points(&self, job: &str, after_seq: i64, limit: i64) -> Vec<PointRow>
    );
    dispatch!(
        /// Raw checkpoint blobs of a job in seq order (for bit-identity checks).
        fn checkpoints(&self, job: &str) -> Vec<Vec<u8>>
    );
}

#[cfg(test)]
mod tests {
    use super::Location;

    #[test]
    fn db_names_a_file_or_a_server() {
        assert_eq!(Location::parse("lienm.db").unwrap(), Location::Sqlite("lienm.db".into()));
        assert_eq!(Location::parse("/tmp/x/lienm.db").unwrap(), Location::Sqlite("/tmp/x/lienm.db".into()));
        assert_eq!(Location::parse("sqlite:///tmp/a.db").unwrap(), Location::Sqlite("/tmp/a.db".into()));
        assert_eq!(Location::parse("sqlite://a.db?mode=ro").unwrap().file(), Some("a.db"));
        assert_eq!(Location::parse("postgres://u@h:5432/d").unwrap(), Location::Postgres("postgres://u@h:5432/d".into()));
        assert!(matches!(Location::parse("postgresql://h/d").unwrap(), Location::Postgres(_)));
        let e = Location::parse("mysql://u:secret@h/d").unwrap_err().to_string();
        assert!(e.contains("unsupported scheme mysql://") && !e.contains("secret"), "{e}");
        assert!(Location::parse("").is_err());
        assert!(Location::parse("sqlite://").is_err());
    }

    /// Today's SQLite migrations keep their checksums (sqlx refuses a database whose applied
    /// migrations changed): these are the SHA-384 sums of the files as first applied.
    #[test]
    fn sqlite_migrations_keep_their_checksums() {
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        let m = sqlx::migrate!("./migrations/sqlite");
        let got: Vec<(i64, String)> = m.iter().take(2).map(|m| (m.version, hex(&m.checksum))).collect();
        assert_eq!(
            got,
            [
                (1, "92b8fb2cac8dbccd8e45e421a95641c173f677e239bf026fc1d135cbd185864c713d95f029c6471b922d096df9724315".to_string()),
                (2, "129b06db4cae637ee906e22519efbbaecc0ee8b930c80b3d0f9f34188e8d297ff2e39e8e68529afb54c44c0847e56bf6".to_string()),
            ]
        );
    }
}

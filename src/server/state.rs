//! What the HTTP handlers and the workers share.

use crate::store::Store;
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;
use tokio::sync::watch;

pub struct Config {
    pub db: String,
    pub bind: String,
    pub workers: usize,
    pub token: Option<String>,
    /// how many times a job may be started before a crash fails it (planned stops are free)
    pub max_attempts: i64,
    /// cap on the database size in pages (quota)
    pub max_db_pages: Option<u64>,
    /// listen beyond loopback without a token
    pub insecure: bool,
    /// how long a claim holds a job without a heartbeat; workers beat every sixth of it, and
    /// another host takes the job over once it ran out
    pub lease_ms: i64,
    /// threads for each job's sensitivity columns; None: cores / workers, 1 or 2
    /// ([`crate::job::runner::sensitivity_threads`]). The results are the same bits either way.
    pub job_threads: Option<usize>,
}

/// The lease when none is configured: a minute, renewed every 10 s.
pub const DEFAULT_LEASE_MS: i64 = 60_000;

/// Shared by the HTTP handlers and the workers, behind one `Arc`. The `std` mutexes are right
/// here: nothing awaits while one is held.
pub struct AppState {
    pub store: Store,
    pub token: Option<String>,
    pub max_attempts: i64,
    /// the lease of every claim (ms)
    pub lease_ms: i64,
    /// threads for each job's sensitivity columns (`job::runner::sensitivity_threads`)
    pub sensitivity_threads: usize,
    /// set once, when the server begins to shut down; workers stop claiming
    pub shutdown: AtomicBool,
    /// a worker thread ends once a claim finds nothing claimable (`lienm worker
    /// --exit-when-idle`, for batch schedulers)
    pub exit_when_idle: AtomicBool,
    /// cancel flags of running jobs, checked by the engine between time steps
    pub cancel_flags: Mutex<HashMap<String, Arc<AtomicBool>>>,
    /// wakes idle workers when a job is queued (a counter, so no wake-up is lost)
    wake: (Mutex<u64>, Condvar),
    /// `true` once event streams should send their final event and end
    closing: watch::Sender<bool>,
}

impl AppState {
    /// Opens the store and requeues the jobs a dead process left running, now and (as their
    /// leases run out) later: other processes' live jobs stay theirs.
    pub async fn open(cfg: &Config) -> Result<Arc<AppState>, String> {
        let where_ = crate::store::Location::parse(&cfg.db).map(|l| match l {
            crate::store::Location::Postgres(u) => crate::store::postgres::redact(&u),
            crate::store::Location::Sqlite(p) => p,
        });
        let store = Store::open_with_limit(&cfg.db, cfg.max_db_pages).await.map_err(|e| format!("{}: {e}", where_.unwrap_or_else(|_| "--db".into())))?;
        let recovered = store.recover(cfg.max_attempts).await.map_err(|e| e.to_string())?;
        if recovered > 0 {
            tracing::warn!(recovered, "jobs left running by a previous process are requeued");
        }
        let state = Arc::new(AppState {
            store,
            token: cfg.token.clone(),
            max_attempts: cfg.max_attempts,
            lease_ms: cfg.lease_ms,
            sensitivity_threads: cfg
                .job_threads
                .unwrap_or_else(|| crate::job::runner::sensitivity_threads(std::thread::available_parallelism().map_or(1, |n| n.get()), cfg.workers)),
            shutdown: AtomicBool::new(false),
            exit_when_idle: AtomicBool::new(false),
            cancel_flags: Mutex::new(HashMap::new()),
            wake: (Mutex::new(0), Condvar::new()),
            closing: watch::Sender::new(false),
        });
        if let Some(queue) = state.store.subscribe_queue() {
            tokio::spawn(wake_on_notice(Arc::downgrade(&state), queue));
        }
        // on SQLite too: another process on the file may die holding a job
        tokio::spawn(reaper(Arc::downgrade(&state)));
        Ok(state)
    }

    /// How long an idle worker sleeps before it looks at the queue anyway: on PostgreSQL the
    /// notifications wake it, and polling is only the safety net for one that was missed.
    pub fn poll(&self) -> Duration {
        if self.store.is_postgres() { Duration::from_secs(2) } else { Duration::from_millis(250) }
    }

    pub fn notify_work(&self) {
        let (m, c) = &self.wake;
        *m.lock().unwrap_or_else(|p| p.into_inner()) += 1;
        c.notify_all();
    }

    pub fn wait_for_work(&self, timeout: Duration) {
        let (m, c) = &self.wake;
        let g = m.lock().unwrap_or_else(|p| p.into_inner());
        let _ = c.wait_timeout(g, timeout);
    }

    pub fn cancel_flag(&self, job: &str) -> Option<Arc<AtomicBool>> {
        self.cancel_flags.lock().unwrap_or_else(|p| p.into_inner()).get(job).cloned()
    }

    /// Workers stop claiming, and running jobs stop at their next time step (to be recorded
    /// as interrupted and resumed at the next start).
    pub fn stop_workers(&self) {
        self.shutdown.store(true, Ordering::Relaxed);
        for f in self.cancel_flags.lock().unwrap_or_else(|p| p.into_inner()).values() {
            f.store(true, Ordering::Relaxed);
        }
        self.notify_work();
    }

    /// Ends every event stream (each sends a final event first).
    pub fn close_streams(&self) {
        self.closing.send_replace(true);
    }

    pub fn closing(&self) -> watch::Receiver<bool> {
        self.closing.subscribe()
    }
}

/// Wakes this process's idle workers when another process queued a job.
async fn wake_on_notice(state: std::sync::Weak<AppState>, mut queue: tokio::sync::broadcast::Receiver<()>) {
    use tokio::sync::broadcast::error::RecvError;
    loop {
        let r = queue.recv().await;
        let Some(st) = state.upgrade() else { return };
        match r {
            Ok(()) | Err(RecvError::Lagged(_)) => st.notify_work(),
            Err(RecvError::Closed) => return,
        }
    }
}

/// Takes back the jobs whose lease ran out (a worker killed or cut off), every half lease.
async fn reaper(state: std::sync::Weak<AppState>) {
    loop {
        let Some(every) = state.upgrade().map(|s| Duration::from_millis((s.lease_ms / 2).max(100) as u64)) else { return };
        tokio::time::sleep(every).await;
        let Some(st) = state.upgrade() else { return };
        match st.store.reap(st.max_attempts).await {
            Ok(0) => {}
            Ok(n) => tracing::warn!(jobs = n, "took back jobs whose lease ran out"),
            Err(e) => tracing::warn!(error = %e, "reaper"),
        }
    }
}

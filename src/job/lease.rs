//! The lease a running job holds in the store, kept alive by a heartbeat thread: for service
//! workers and for `lienm run`/`resume` alike, so that a reaper on another host (or another
//! process on the same SQLite file) never takes back a job whose holder is alive, however long
//! one of its points takes (scale-out.md, "code changes" 2).

use crate::store::Store;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use tokio::runtime::Handle;

/// Who holds a claim: host, process and role (`worker-0`, `cli`), for the operator reading
/// `lease_owner`.
pub fn owner(role: &str) -> String {
    let host = std::env::var("HOSTNAME").ok().filter(|h| !h.is_empty()).or_else(|| std::fs::read_to_string("/proc/sys/kernel/hostname").ok());
    format!("{}/{}/{role}", host.as_deref().map_or("host", str::trim), std::process::id())
}

/// Renews the lease of a held job every sixth of it until dropped. A cancel asked from any
/// host, or the loss of the lease (another holder), raises `cancel`, so the engine stops at
/// its next time step (its next write would be fenced anyway).
pub struct Heartbeat {
    done: Arc<AtomicBool>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Heartbeat {
    pub fn start(store: &Store, rt: &Handle, job: &str, fence: i64, lease_ms: i64, cancel: Arc<AtomicBool>) -> Heartbeat {
        let done = Arc::new(AtomicBool::new(false));
        let (stop, store, rt, job) = (done.clone(), store.clone(), rt.clone(), job.to_string());
        let every = Duration::from_millis((lease_ms / 6).max(50) as u64);
        let thread = std::thread::Builder::new()
            .name("lienm-heartbeat".into())
            .spawn(move || {
                loop {
                    let t0 = Instant::now();
                    while t0.elapsed() < every {
                        if stop.load(Ordering::Relaxed) {
                            return;
                        }
                        std::thread::sleep(Duration::from_millis(20).min(every));
                    }
                    match rt.block_on(store.heartbeat(&job, fence, lease_ms)) {
                        Ok(b) if b.cancelling || !b.held => {
                            if !b.held {
                                tracing::warn!(job, "lease lost: another worker holds the job");
                            }
                            cancel.store(true, Ordering::Relaxed);
                        }
                        Ok(_) => {}
                        Err(e) => tracing::warn!(job, error = %e, "heartbeat failed"),
                    }
                }
            })
            .expect("spawn heartbeat");
        Heartbeat { done, thread: Some(thread) }
    }
}

impl Drop for Heartbeat {
    fn drop(&mut self) {
        self.done.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

//! The batch job service (`lienm serve`, `lienm worker`): a small axum app over the store
//! (SQLite or PostgreSQL), plus OS-thread workers. The HTTP layer only validates, enqueues and
//! reads; the engine runs on workers, in this process or in `lienm worker` processes elsewhere.
//!
//! Layout: [`state`] is what handlers and workers share, [`routes`] the handlers and the
//! router, [`problem`] the `application/problem+json` errors, [`query`] query strings,
//! [`admission`] the checks a spec passes before it is queued, [`campaigns`] the
//! submissions expanded into many jobs and their results table, [`progress`] what a job's
//! progress means, [`events`] the server-sent event streams, [`workers`] the threads that run
//! jobs, [`page`] the page at `/` for watching a branch grow. [`serve`] ties them together;
//! the binary binds the socket and turns signals into its `shutdown` future.

pub mod admission;
pub mod campaigns;
pub mod events;
pub mod page;
pub mod problem;
pub mod progress;
pub mod query;
pub mod routes;
pub mod schema;
pub mod state;
pub mod workers;

pub use routes::{ApiDoc, MAX_BODY_BYTES, MAX_PAGE, router};
pub use state::{AppState, Config};

use std::future::Future;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;
use tokio::net::TcpListener;
use tokio::sync::watch;

/// How long a shutdown waits for the workers to record their jobs as interrupted before the
/// event streams get their final event anyway (a time step of a large model can be slow).
const WORKER_GRACE: Duration = Duration::from_secs(1);

/// Serves `listener` until `shutdown` completes, with `workers` job threads.
///
/// Shutdown: the workers stop at their next time step (their jobs become `interrupted`, to be
/// resumed at the next start, spending no attempt); once they have, or after
/// [`WORKER_GRACE`], every event stream sends a final event and ends, open connections are
/// drained, and this returns when the last worker has recorded its job.
pub async fn serve(listener: TcpListener, state: Arc<AppState>, workers: usize, shutdown: impl Future<Output = ()> + Send + 'static) -> Result<(), String> {
    let (done_tx, mut done) = watch::channel(false);
    let threads = workers::spawn(workers, tokio::runtime::Handle::current(), state.clone());
    let joiner = tokio::task::spawn_blocking(move || {
        threads.into_iter().for_each(|t| drop(t.join()));
        done_tx.send_replace(true);
    });
    let st = state.clone();
    let mut stopped = done.clone();
    let graceful = async move {
        shutdown.await;
        tracing::info!("shutting down: workers stop at the next time step");
        st.stop_workers();
        let _ = tokio::time::timeout(WORKER_GRACE, stopped.wait_for(|d| *d)).await;
        st.close_streams();
    };
    let served = axum::serve(listener, router(state.clone())).with_graceful_shutdown(graceful).await;
    // an accept loop that failed still stops the workers before returning
    state.stop_workers();
    let _ = done.wait_for(|d| *d).await;
    let _ = joiner.await;
    served.map_err(|e| e.to_string())
}

/// Runs `workers` job threads without serving HTTP (`lienm worker`) until `shutdown`
/// completes, or, with [`AppState::exit_when_idle`] set, until every thread found nothing to
/// claim; at a shutdown the workers stop at their next time step (their jobs become
/// `interrupted`, spending no attempt, for any worker to resume), and this returns once each
/// has recorded its job.
pub async fn work(state: Arc<AppState>, workers: usize, shutdown: impl Future<Output = ()> + Send + 'static) {
    let threads = workers::spawn(workers, tokio::runtime::Handle::current(), state.clone());
    let mut joiner = tokio::task::spawn_blocking(move || threads.into_iter().for_each(|t| drop(t.join())));
    tokio::select! {
        _ = shutdown => {
            tracing::info!("shutting down: workers stop at the next time step");
            state.stop_workers();
            let _ = joiner.await;
        }
        _ = &mut joiner => tracing::info!("nothing left to claim: the workers are done"),
    }
}

/// Refuses to listen beyond loopback without a bearer token, unless `insecure` says so: any
/// host that reaches the port could otherwise submit, cancel and resume jobs.
pub fn check_exposure(addrs: &[SocketAddr], token: Option<&str>, insecure: bool) -> Result<(), String> {
    if token.is_some_and(str::is_empty) {
        return Err("LIENM_TOKEN (--token) is empty: set a secret or leave it unset".into());
    }
    let exposed: Vec<String> = addrs.iter().filter(|a| !a.ip().is_loopback()).map(|a| a.to_string()).collect();
    if exposed.is_empty() || token.is_some() || insecure {
        return Ok(());
    }
    Err(format!("--bind {}: listening beyond loopback needs a bearer token (LIENM_TOKEN or --token); pass --insecure to serve without one", exposed.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::check_exposure;

    #[test]
    fn beyond_loopback_needs_a_token_or_insecure() {
        let any: Vec<std::net::SocketAddr> = vec!["0.0.0.0:8080".parse().unwrap()];
        let lo: Vec<std::net::SocketAddr> = vec!["127.0.0.1:8080".parse().unwrap(), "[::1]:8080".parse().unwrap()];
        assert!(check_exposure(&lo, None, false).is_ok());
        assert!(check_exposure(&any, None, false).unwrap_err().contains("--insecure"));
        assert!(check_exposure(&any, Some("s3cret"), false).is_ok());
        assert!(check_exposure(&any, None, true).is_ok());
        assert!(check_exposure(&lo, Some(""), false).is_err());
    }
}

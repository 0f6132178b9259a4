//! Server-sent events of one job: its stored events after `Last-Event-ID`, then each new one
//! as it is committed. The store's broadcast feed says when a job has new events; the events
//! themselves are read from the database, which keeps them in commit order with no gap even
//! when the feed lags or two writers' notices cross. A stream ends after the job reaches a
//! terminal state, or, when the server shuts down, after a final `shutdown` event.

use super::problem::Problem;
use super::routes::authorised;
use super::schema::ProblemBody;
use super::state::AppState;
use crate::store::Store;
use axum::body::Body;
use axum::extract::{Path, State};
use axum::http::{HeaderMap, HeaderValue, header};
use axum::response::Response;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{broadcast, mpsc, watch};

/// A comment line this often keeps proxies from closing an idle stream.
const KEEP_ALIVE: Duration = Duration::from_secs(10);
/// Events read from the database at once.
const PAGE: i64 = 200;

/// Sent last when the server shuts down: no `id`, so a client reconnecting with its
/// `Last-Event-ID` misses nothing.
const SHUTDOWN_EVENT: &str = "event: shutdown\ndata: {\"reason\":\"the server is shutting down; reconnect with Last-Event-ID\"}\n\n";

type Tx = mpsc::Sender<Result<String, std::io::Error>>;

#[utoipa::path(get, path = "/v1/jobs/{id}/events", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "text/event-stream: state changes and points; honours Last-Event-ID; a final `shutdown` event when the server stops"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "Last-Event-ID is not an event id", body = ProblemBody, content_type = "application/problem+json")))]
pub async fn events(State(st): State<Arc<AppState>>, headers: HeaderMap, Path(id): Path<String>) -> Result<Response, Problem> {
    authorised(&st, &headers)?;
    let after = match headers.get("last-event-id") {
        None => 0,
        Some(v) => v
            .to_str()
            .ok()
            .and_then(|v| v.trim().parse::<i64>().ok())
            .ok_or_else(|| Problem::invalid("invalid header", "Last-Event-ID", "must be the integer id of an event"))?,
    };
    // subscribe before the first read, so that nothing committed in between is missed
    let feed = st.store.subscribe();
    st.store.job(&id).await?;
    let (tx, rx) = mpsc::channel(64);
    tokio::spawn(pump(st.store.clone(), id, after, feed, st.closing(), tx));
    let stream = futures_util::stream::unfold(rx, |mut rx| async move { rx.recv().await.map(|item| (item, rx)) });
    let mut r = Response::new(Body::from_stream(stream));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/event-stream"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(r)
}

/// Why a stream stops waiting.
enum Wake {
    News,
    Closing,
    Gone,
}

async fn pump(store: Store, job: String, mut after: i64, mut feed: broadcast::Receiver<crate::store::Committed>, mut closing: watch::Receiver<bool>, tx: Tx) {
    loop {
        // the state is read before the events: a terminal state's own event is then among them
        let Ok(row) = store.job(&job).await else { return };
        if send_stored(&store, &job, &mut after, &tx).await.is_err() || row.state.is_terminal() {
            return;
        }
        match wait(&job, &mut feed, &mut closing, &tx).await {
            Wake::News => {}
            Wake::Gone => return,
            Wake::Closing => {
                // what the workers recorded while stopping (their jobs' interrupted state)
                if send_stored(&store, &job, &mut after, &tx).await.is_ok() {
                    let _ = tx.send(Ok(SHUTDOWN_EVENT.into())).await;
                }
                return;
            }
        }
    }
}

/// Waits for news of `job`, the server's shutdown or the client's leaving; sends keep-alives.
async fn wait(job: &str, feed: &mut broadcast::Receiver<crate::store::Committed>, closing: &mut watch::Receiver<bool>, tx: &Tx) -> Wake {
    if *closing.borrow() {
        return Wake::Closing;
    }
    loop {
        tokio::select! {
            m = feed.recv() => match m {
                Ok(c) if c.job == job => return Wake::News,
                Ok(_) => {}
                // missed notices: read the database anyway
                Err(broadcast::error::RecvError::Lagged(_)) => return Wake::News,
                Err(broadcast::error::RecvError::Closed) => return Wake::Closing,
            },
            changed = closing.changed() => {
                if changed.is_err() || *closing.borrow() {
                    return Wake::Closing;
                }
            }
            _ = tx.closed() => return Wake::Gone,
            // the keep-alive also reads the database: a notice lost on the way (another host's
            // commit while the listener reconnected) delays an event by this much at most
            _ = tokio::time::sleep(KEEP_ALIVE) => {
                if tx.send(Ok(": keep-alive\n\n".into())).await.is_err() {
                    return Wake::Gone;
                }
                return Wake::News;
            }
        }
    }
}

/// Sends every stored event of `job` after `after`, advancing it. Err: the client left or the
/// store failed.
async fn send_stored(store: &Store, job: &str, after: &mut i64, tx: &Tx) -> Result<(), ()> {
    loop {
        let mut evs = store.events(job, *after, PAGE).await.map_err(|e| tracing::warn!(error = %e, "event stream"))?;
        let n = evs.len();
        with_progress(store, job, &mut evs).await;
        for (eid, kind, data) in evs {
            *after = eid;
            tx.send(Ok(format!("id: {eid}\nevent: {kind}\ndata: {data}\n\n"))).await.map_err(|_| ())?;
        }
        if (n as i64) < PAGE {
            return Ok(());
        }
    }
}

/// The event of the job's newest point also carries the job's progress (older points, as
/// replayed, carry only their own values: the progress of then is not kept).
async fn with_progress(store: &Store, job: &str, evs: &mut [(i64, String, String)]) {
    let Some(ev) = evs.iter_mut().rev().find(|e| e.1 == "point") else { return };
    let Ok(mut data) = serde_json::from_str::<serde_json::Value>(&ev.2) else { return };
    let Ok(row) = store.job(job).await else { return };
    if data["seq"].as_i64() != Some(row.points - 1) {
        return;
    }
    if let Ok(p) = super::progress::of_job(store, &row).await {
        data["progress"] = p;
        ev.2 = data.to_string();
    }
}

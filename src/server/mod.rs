//! The batch job service (`lienm serve`): a small axum app over the SQLite store, plus OS-thread
//! workers. The HTTP layer only validates, enqueues and reads; the engine runs on workers.
//!
//! Routes (interface.md): `POST /v1/jobs`, `GET /v1/jobs`, `GET /v1/jobs/{id}`,
//! `POST /v1/jobs/{id}/cancel`, `POST /v1/jobs/{id}/resume`, `GET /v1/jobs/{id}/points`,
//! `GET /v1/jobs/{id}/points/{seq}`, `GET /v1/jobs/{id}/events` (SSE), `GET /v1/healthz`.
//! Errors are `application/problem+json` naming the offending field.

pub mod workers;

use crate::job::{JobSpec, runner};
use crate::store::{JobRow, JobState, Store, StoreError};
use axum::body::Body;
use axum::extract::{Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::collections::HashMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::Duration;

/// Largest accepted request body.
pub const MAX_BODY_BYTES: usize = 256 * 1024;
/// Largest page of points or jobs.
pub const MAX_PAGE: i64 = 1000;

pub struct Config {
    pub db: String,
    pub bind: String,
    pub workers: usize,
    pub token: Option<String>,
    /// how often an interrupted job is requeued before it fails
    pub max_attempts: i64,
    /// cap on the database size in pages (quota)
    pub max_db_pages: Option<u64>,
}

/// Shared by the HTTP handlers and the workers.
pub struct AppState {
    pub store: Store,
    pub token: Option<String>,
    pub max_attempts: i64,
    pub shutdown: AtomicBool,
    /// cancel flags of running jobs, checked by the engine between time steps
    pub cancel_flags: Mutex<HashMap<String, Arc<AtomicBool>>>,
    wake: (Mutex<u64>, Condvar),
}

impl AppState {
    pub fn notify_work(&self) {
        let (m, c) = &self.wake;
        *m.lock().expect("lock") += 1;
        c.notify_all();
    }

    pub fn wait_for_work(&self, timeout: Duration) {
        let (m, c) = &self.wake;
        let g = m.lock().expect("lock");
        let _ = c.wait_timeout(g, timeout).expect("lock");
    }
}

/// An RFC 7807 problem.
pub struct Problem {
    status: StatusCode,
    title: &'static str,
    detail: String,
    field: Option<String>,
}

impl Problem {
    fn new(status: StatusCode, title: &'static str, detail: impl Into<String>) -> Self {
        Problem { status, title, detail: detail.into(), field: None }
    }

    fn field(mut self, f: &str) -> Self {
        self.field = Some(f.to_string());
        self
    }
}

impl IntoResponse for Problem {
    fn into_response(self) -> Response {
        let mut body = json!({ "type": "about:blank", "title": self.title, "status": self.status.as_u16(), "detail": self.detail });
        if let Some(f) = self.field {
            body["field"] = json!(f);
        }
        let mut r = (self.status, body.to_string()).into_response();
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/problem+json"));
        r
    }
}

impl From<StoreError> for Problem {
    fn from(e: StoreError) -> Self {
        match e {
            StoreError::NoSuchJob(id) => Problem::new(StatusCode::NOT_FOUND, "not found", format!("no job {id}")),
            other => Problem::new(StatusCode::SERVICE_UNAVAILABLE, "storage error", other.to_string()),
        }
    }
}

type Shared = Arc<AppState>;
type Res = Result<Response, Problem>;

fn job_json(j: &JobRow) -> Value {
    let spec: Value = serde_json::from_str(&j.spec).unwrap_or(Value::Null);
    let max_points = j.max_points.map(Value::from).unwrap_or_else(|| spec["continuation"]["max_points"].clone());
    json!({
        "id": j.id, "name": j.name, "state": j.state, "created_at": j.created_at, "updated_at": j.updated_at,
        "stop_reason": j.stop_reason, "error": j.error, "attempts": j.attempts,
        "progress": { "points": j.points, "max_points": max_points },
    })
}

fn authorised(state: &AppState, headers: &HeaderMap) -> Result<(), Problem> {
    let Some(token) = &state.token else { return Ok(()) };
    let ok = headers.get(header::AUTHORIZATION).and_then(|v| v.to_str().ok()).is_some_and(|v| v.strip_prefix("Bearer ").is_some_and(|t| t == token));
    if ok { Ok(()) } else { Err(Problem::new(StatusCode::UNAUTHORIZED, "unauthorised", "missing or wrong bearer token")) }
}

async fn read_json_body(req: Request) -> Result<(HeaderMap, Vec<u8>), Problem> {
    let (parts, body) = req.into_parts();
    let ct = parts.headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
    if !ct.split(';').next().is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json")) {
        return Err(Problem::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported media type", "send the job spec as application/json"));
    }
    let bytes = axum::body::to_bytes(body, MAX_BODY_BYTES)
        .await
        .map_err(|_| Problem::new(StatusCode::PAYLOAD_TOO_LARGE, "payload too large", format!("a job spec is at most {MAX_BODY_BYTES} bytes")))?;
    Ok((parts.headers, bytes.to_vec()))
}

fn spec_problem(e: crate::job::SpecError) -> Problem {
    if e.syntax {
        Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", e.to_string())
    } else {
        Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid job spec", e.to_string()).field(&e.field)
    }
}

#[utoipa::path(post, path = "/v1/jobs", tag = "jobs",
    request_body(content = String, content_type = "application/json", description = "job spec (interface.md); optional header Idempotency-Key"),
    responses((status = 201, description = "job queued"), (status = 200, description = "same Idempotency-Key and body: the existing job"),
        (status = 400, description = "malformed JSON"), (status = 409, description = "Idempotency-Key reused with another body"),
        (status = 413, description = "body over 256 KiB"), (status = 415, description = "not application/json"), (status = 422, description = "invalid field, named in `field`")))]
async fn submit(State(st): State<Shared>, req: Request) -> Res {
    authorised(&st, req.headers())?;
    let (headers, body) = read_json_body(req).await?;
    let text = std::str::from_utf8(&body).map_err(|_| Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", "body is not UTF-8"))?;
    let spec = JobSpec::from_json(text).map_err(spec_problem)?;
    runner::check_runnable(&spec).map_err(spec_problem)?;
    let key = headers.get("idempotency-key").and_then(|v| v.to_str().ok()).map(str::to_string);
    let hash = format!("{:x}", Sha256::digest(&body));
    if let Some(k) = &key {
        if let Some(resp) = existing_for_key(&st, k, &hash).await? {
            return Ok(resp);
        }
    }
    let id = crate::store::sqlite::new_job_id();
    let spec_json = serde_json::to_string(&spec).expect("specs serialise");
    match st.store.create_job(&id, &spec.name, &spec_json, JobState::Queued, key.as_deref().map(|k| (k, hash.as_str()))).await {
        Ok(job) => {
            st.notify_work();
            let mut r = (StatusCode::CREATED, Json(job_json(&job))).into_response();
            r.headers_mut().insert(header::LOCATION, HeaderValue::from_str(&format!("/v1/jobs/{id}")).expect("hex id"));
            Ok(r)
        }
        // a concurrent submission with the same key won the insert
        Err(StoreError::Db(sqlx::Error::Database(e))) if e.is_unique_violation() && key.is_some() => {
            existing_for_key(&st, key.as_deref().expect("checked"), &hash).await?.ok_or_else(|| Problem::new(StatusCode::CONFLICT, "conflict", "idempotency key in use"))
        }
        Err(e) => Err(e.into()),
    }
}

async fn existing_for_key(st: &AppState, key: &str, hash: &str) -> Result<Option<Response>, Problem> {
    match st.store.job_by_key(key).await? {
        Some((job, stored)) if stored.as_deref() == Some(hash) => Ok(Some((StatusCode::OK, Json(job_json(&job))).into_response())),
        Some(_) => Err(Problem::new(StatusCode::CONFLICT, "idempotency key reused", "this Idempotency-Key was used with another body").field("Idempotency-Key")),
        None => Ok(None),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ListQuery {
    state: Option<String>,
    cursor: Option<i64>,
    limit: Option<i64>,
}

#[utoipa::path(get, path = "/v1/jobs", tag = "jobs",
    params(("state" = Option<String>, Query, description = "filter by state"), ("cursor" = Option<i64>, Query, description = "next_cursor of the previous page"), ("limit" = Option<i64>, Query, description = "1..=1000, default 100")),
    responses((status = 200, description = "{jobs, next_cursor}"), (status = 422, description = "bad query")))]
async fn list(State(st): State<Shared>, headers: HeaderMap, q: Result<Query<ListQuery>, axum::extract::rejection::QueryRejection>) -> Res {
    authorised(&st, &headers)?;
    let Query(q) = q.map_err(|e| Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", e.body_text()))?;
    let state = match &q.state {
        Some(s) => Some(s.parse::<JobState>().map_err(|e| Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", e).field("state"))?),
        None => None,
    };
    let limit = q.limit.unwrap_or(100);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", format!("limit must be in 1..={MAX_PAGE}")).field("limit"));
    }
    let rows = st.store.list_jobs(state, q.cursor.unwrap_or(0), limit).await?;
    let next = if rows.len() as i64 == limit { rows.last().map(|r| r.0) } else { None };
    Ok(Json(json!({ "jobs": rows.iter().map(|r| job_json(&r.1)).collect::<Vec<_>>(), "next_cursor": next })).into_response())
}

#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "state, progress, stop reason or error"), (status = 404, description = "no such job")))]
async fn status(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    Ok(Json(job_json(&st.store.job(&id).await?)).into_response())
}

#[utoipa::path(post, path = "/v1/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path)),
    responses((status = 202, description = "cancelled, or cancelling at the next time step; idempotent"), (status = 409, description = "job already ended")))]
async fn cancel(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let job = st.store.job(&id).await?;
    match job.state {
        JobState::Queued | JobState::Interrupted => {
            if !st.store.transition(&id, &[JobState::Queued, JobState::Interrupted], JobState::Cancelled, Some(crate::nnm::StopReason::Cancelled.as_str()), None).await? {
                // claimed meanwhile: cancel the running job
                st.store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await?;
            }
        }
        JobState::Running => {
            st.store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await?;
        }
        JobState::Cancelling | JobState::Cancelled => {}
        other @ (JobState::Succeeded | JobState::Failed) => return Err(Problem::new(StatusCode::CONFLICT, "job already ended", format!("job {id} is {other}"))),
    }
    if let Some(flag) = st.cancel_flags.lock().expect("lock").get(&id) {
        flag.store(true, Ordering::Relaxed);
    }
    Ok((StatusCode::ACCEPTED, Json(job_json(&st.store.job(&id).await?))).into_response())
}

#[derive(Deserialize, Default)]
#[serde(deny_unknown_fields)]
struct ResumeBody {
    max_points: Option<i64>,
    max_energy_j: Option<f64>,
}

#[utoipa::path(post, path = "/v1/jobs/{id}/resume", tag = "jobs", params(("id" = String, Path)),
    request_body(content = String, content_type = "application/json", description = "optional {max_points, max_energy_j}: limits may only grow"),
    responses((status = 202, description = "queued to continue from the last checkpoint"), (status = 409, description = "job is active"), (status = 422, description = "a limit would shrink")))]
async fn resume(State(st): State<Shared>, Path(id): Path<String>, req: Request) -> Res {
    authorised(&st, req.headers())?;
    let has_body = req.headers().get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).is_some_and(|v| v != "0");
    let body: ResumeBody = if has_body {
        let (_, bytes) = read_json_body(req).await?;
        serde_json::from_slice(&bytes).map_err(|e| {
            let syntax = matches!(e.classify(), serde_json::error::Category::Syntax | serde_json::error::Category::Eof);
            Problem::new(if syntax { StatusCode::BAD_REQUEST } else { StatusCode::UNPROCESSABLE_ENTITY }, "invalid resume body", e.to_string())
        })?
    } else {
        ResumeBody::default()
    };
    let job = st.store.job(&id).await?;
    let spec: JobSpec = JobSpec::from_json(&job.spec).map_err(|e| Problem::new(StatusCode::INTERNAL_SERVER_ERROR, "stored spec", e.to_string()))?;
    let current_points = job.max_points.unwrap_or(spec.continuation.max_points as i64);
    if let Some(mp) = body.max_points {
        if mp < current_points || mp > crate::job::spec::caps::MAX_POINTS as i64 {
            return Err(Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid resume body", format!("max_points may only grow: {current_points}..={}", crate::job::spec::caps::MAX_POINTS)).field("max_points"));
        }
    }
    if let Some(e) = body.max_energy_j {
        let cur = job.max_energy_j.or(spec.continuation.max_energy_j).unwrap_or(0.0);
        if !(e.is_finite() && e >= cur) {
            return Err(Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid resume body", format!("max_energy_j may only grow (now {cur})")).field("max_energy_j"));
        }
    }
    if !job.state.can_become(JobState::Queued) {
        return Err(Problem::new(StatusCode::CONFLICT, "job is active", format!("job {id} is {}", job.state)));
    }
    st.store.raise_limits(&id, body.max_points, body.max_energy_j).await?;
    st.store.reset_attempts(&id).await?;
    let resumable: Vec<JobState> = JobState::sources(JobState::Queued).collect();
    if !st.store.transition(&id, &resumable, JobState::Queued, None, None).await? {
        return Err(Problem::new(StatusCode::CONFLICT, "job is active", format!("job {id} changed state")));
    }
    st.notify_work();
    Ok((StatusCode::ACCEPTED, Json(job_json(&st.store.job(&id).await?))).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PointsQuery {
    after_seq: Option<i64>,
    limit: Option<i64>,
}

#[utoipa::path(get, path = "/v1/jobs/{id}/points", tag = "points",
    params(("id" = String, Path), ("after_seq" = Option<i64>, Query), ("limit" = Option<i64>, Query, description = "1..=1000")),
    responses((status = 200, description = "JSON {points, next_after_seq}; text/csv or application/x-ndjson on Accept")))]
async fn points(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>, q: Result<Query<PointsQuery>, axum::extract::rejection::QueryRejection>) -> Res {
    authorised(&st, &headers)?;
    let Query(q) = q.map_err(|e| Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", e.body_text()))?;
    let limit = q.limit.unwrap_or(MAX_PAGE);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", format!("limit must be in 1..={MAX_PAGE}")).field("limit"));
    }
    st.store.job(&id).await?;
    let pts = st.store.points(&id, q.after_seq.unwrap_or(-1), limit).await?;
    let next = if pts.len() as i64 == limit { pts.last().map(|p| p.seq) } else { None };
    let accept = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).unwrap_or("");
    let typed = |ct: &'static str, body: String| {
        let mut r = (StatusCode::OK, body).into_response();
        r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(ct));
        r
    };
    if accept.contains("text/csv") {
        return Ok(typed("text/csv", crate::plot::export::csv(&pts)));
    }
    if accept.contains("application/x-ndjson") {
        return Ok(typed("application/x-ndjson", crate::plot::export::ndjson(&pts)));
    }
    Ok(Json(json!({ "points": pts, "next_after_seq": next })).into_response())
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PlotQuery {
    seq: Option<i64>,
}

/// `GET /v1/jobs/{id}/plots/{kind}.svg`
#[utoipa::path(get, path = "/v1/jobs/{id}/plots/{kind}.svg", tag = "plots",
    params(("id" = String, Path), ("kind" = String, Path, description = "fep, amplitude, history, phase, spectrum or shape"), ("seq" = Option<i64>, Query, description = "point of the orbit plots")),
    responses((status = 200, description = "image/svg+xml"), (status = 422, description = "unknown kind or point")))]
async fn plot(State(st): State<Shared>, headers: HeaderMap, Path((id, file)): Path<(String, String)>, q: Result<Query<PlotQuery>, axum::extract::rejection::QueryRejection>) -> Res {
    authorised(&st, &headers)?;
    let Query(q) = q.map_err(|e| Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", e.body_text()))?;
    let Some(kind) = file.strip_suffix(".svg") else {
        return Err(Problem::new(StatusCode::NOT_FOUND, "not found", "plots are served as {kind}.svg"));
    };
    st.store.job(&id).await?;
    let svg = crate::plot::render(&st.store, &[id], kind, q.seq).await.map_err(|e| {
        if e.input { Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid plot request", e.message).field("kind") } else { Problem::new(StatusCode::INTERNAL_SERVER_ERROR, "plot", e.message) }
    })?;
    let mut r = (StatusCode::OK, svg).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("image/svg+xml"));
    Ok(r)
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct PointQuery {
    history: Option<bool>,
}

#[utoipa::path(get, path = "/v1/jobs/{id}/points/{seq}", tag = "points",
    params(("id" = String, Path), ("seq" = i64, Path), ("history" = Option<bool>, Query, description = "recompute the orbit's time history")),
    responses((status = 200, description = "the point, its Floquet multipliers, optionally its history"), (status = 404, description = "no such point")))]
async fn point(State(st): State<Shared>, headers: HeaderMap, Path((id, seq)): Path<(String, i64)>, q: Result<Query<PointQuery>, axum::extract::rejection::QueryRejection>) -> Res {
    authorised(&st, &headers)?;
    let Query(q) = q.map_err(|e| Problem::new(StatusCode::UNPROCESSABLE_ENTITY, "invalid query", e.body_text()))?;
    let job = st.store.job(&id).await?;
    let Some((row, mu, cp)) = st.store.point(&id, seq).await? else {
        return Err(Problem::new(StatusCode::NOT_FOUND, "not found", format!("job {id} has no point {seq}")));
    };
    let mut v = serde_json::to_value(&row).expect("plain row");
    v["multipliers"] = json!(mu);
    if q.history.unwrap_or(false) {
        let spec = JobSpec::from_json(&job.spec).map_err(|e| Problem::new(StatusCode::INTERNAL_SERVER_ERROR, "stored spec", e.to_string()))?;
        let h = tokio::task::spawn_blocking(move || crate::job::history::orbit_history(&spec, &cp))
            .await
            .map_err(|e| Problem::new(StatusCode::INTERNAL_SERVER_ERROR, "history", e.to_string()))?
            .map_err(|e| Problem::new(StatusCode::INTERNAL_SERVER_ERROR, "history", e))?;
        v["history"] = serde_json::to_value(h).expect("plain numbers");
    }
    Ok(Json(v).into_response())
}

/// Server-sent events: every stored event of the job after `Last-Event-ID`, then new ones as
/// they are committed; the stream ends after the job reaches a terminal state.
#[utoipa::path(get, path = "/v1/jobs/{id}/events", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "text/event-stream: state changes and points; honours Last-Event-ID")))]
async fn events(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    st.store.job(&id).await?;
    let mut after: i64 = headers.get("last-event-id").and_then(|v| v.to_str().ok()).and_then(|v| v.parse().ok()).unwrap_or(0);
    let (tx, rx) = tokio::sync::mpsc::channel::<Result<String, std::io::Error>>(64);
    let st2 = st.clone();
    tokio::spawn(async move {
        let mut idle = 0u32;
        loop {
            let Ok(evs) = st2.store.events(&id, after, 200).await else { break };
            if evs.is_empty() {
                let Ok(job) = st2.store.job(&id).await else { break };
                if job.state.is_terminal() {
                    break;
                }
                idle += 1;
                if idle % 40 == 0 && tx.send(Ok(": keep-alive\n\n".into())).await.is_err() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(250)).await;
                continue;
            }
            idle = 0;
            for (eid, kind, data) in evs {
                after = eid;
                if tx.send(Ok(format!("id: {eid}\nevent: {kind}\ndata: {data}\n\n"))).await.is_err() {
                    return;
                }
            }
        }
    });
    let stream = tokio_stream_from(rx);
    let mut r = Response::new(Body::from_stream(stream));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/event-stream"));
    r.headers_mut().insert(header::CACHE_CONTROL, HeaderValue::from_static("no-cache"));
    Ok(r)
}

fn tokio_stream_from(mut rx: tokio::sync::mpsc::Receiver<Result<String, std::io::Error>>) -> impl futures_core::Stream<Item = Result<String, std::io::Error>> {
    futures_util::stream::poll_fn(move |cx| rx.poll_recv(cx))
}

#[utoipa::path(get, path = "/v1/healthz", tag = "service", responses((status = 200, description = "{status: ok}")))]
async fn healthz() -> Response {
    Json(json!({ "status": "ok" })).into_response()
}

/// The OpenAPI document, generated from the route annotations.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(title = "lienm", description = "Nonlinear normal modes of flexible beams: a batch job service. Errors are application/problem+json."),
    paths(submit, list, status, cancel, resume, points, point, plot, events, healthz, openapi)
)]
pub struct ApiDoc;

#[utoipa::path(get, path = "/v1/openapi.json", tag = "service", responses((status = 200, description = "this document")))]
async fn openapi() -> Response {
    use utoipa::OpenApi;
    let mut r = (StatusCode::OK, ApiDoc::openapi().to_json().expect("document serialises")).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    r
}

async fn not_found() -> Problem {
    Problem::new(StatusCode::NOT_FOUND, "not found", "no such route")
}

pub fn router(state: Shared) -> Router {
    Router::new()
        .route("/v1/healthz", get(healthz))
        .route("/v1/openapi.json", get(openapi))
        .route("/v1/jobs", post(submit).get(list))
        .route("/v1/jobs/{id}", get(status))
        .route("/v1/jobs/{id}/cancel", post(cancel))
        .route("/v1/jobs/{id}/resume", post(resume))
        .route("/v1/jobs/{id}/points", get(points))
        .route("/v1/jobs/{id}/points/{seq}", get(point))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/jobs/{id}/plots/{file}", get(plot))
        .fallback(not_found)
        .with_state(state)
}

/// Runs the service until SIGINT/SIGTERM: recovers jobs a dead process left running, starts
/// the workers, serves HTTP, and on a signal stops the workers at their next step boundary
/// (their jobs become `interrupted` and resume at the next start).
pub async fn serve(cfg: Config) -> Result<(), String> {
    let store = Store::open_with_limit(&cfg.db, cfg.max_db_pages).await.map_err(|e| format!("{}: {e}", cfg.db))?;
    let recovered = store.recover(cfg.max_attempts).await.map_err(|e| e.to_string())?;
    if recovered > 0 {
        tracing::warn!(recovered, "jobs left running by a previous process are requeued");
    }
    let listener = tokio::net::TcpListener::bind(&cfg.bind).await.map_err(|e| format!("bind {}: {e}", cfg.bind))?;
    let addr = listener.local_addr().map_err(|e| e.to_string())?;
    let state = Arc::new(AppState {
        store,
        token: cfg.token,
        max_attempts: cfg.max_attempts,
        shutdown: AtomicBool::new(false),
        cancel_flags: Mutex::new(HashMap::new()),
        wake: (Mutex::new(0), Condvar::new()),
    });
    let handle = tokio::runtime::Handle::current();
    let threads: Vec<_> = (0..cfg.workers)
        .map(|i| {
            let (h, s) = (handle.clone(), state.clone());
            std::thread::Builder::new().name(format!("lienm-worker-{i}")).spawn(move || workers::worker_loop(i, h, s)).expect("spawn worker")
        })
        .collect();
    // the line tests and scripts wait for
    println!("lienm: listening on http://{addr}");
    tracing::info!(%addr, workers = cfg.workers, "serving");
    let st = state.clone();
    let shutdown = async move {
        shutdown_signal().await;
        tracing::info!("shutting down: workers stop at the next step boundary");
        st.shutdown.store(true, Ordering::Relaxed);
        for f in st.cancel_flags.lock().expect("lock").values() {
            f.store(true, Ordering::Relaxed);
        }
        st.notify_work();
    };
    axum::serve(listener, router(state.clone())).with_graceful_shutdown(shutdown).await.map_err(|e| e.to_string())?;
    let joined = tokio::task::spawn_blocking(move || threads.into_iter().for_each(|t| drop(t.join()))).await;
    joined.map_err(|e| e.to_string())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        if let Ok(mut s) = tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            s.recv().await;
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}

//! The HTTP routes (interface.md): handlers that validate, enqueue and read. The engine runs
//! on the workers, never here.

use super::admission;
use super::events::events;
use super::problem::{Problem, body_problem, spec_problem};
use super::query::Params;
use super::schema::{CampaignBody, JobBody, JobsPage, ModelChoice, PointsPage, ProblemBody, Progress, ResultsBody};
use super::state::AppState;
use crate::job::JobSpec;
use crate::job::campaign::CampaignSpec;
use crate::nnm::StopReason;
use crate::store::{JobRow, JobState, StoreError};
use axum::extract::{Path, RawQuery, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::routing::{get, post};
use axum::{Json, Router};
use serde::Deserialize;

use crate::store::PointRow;
use serde_json::{Value, json};
use sha2::{Digest, Sha256};
use std::sync::Arc;
use std::sync::atomic::Ordering;

/// Largest accepted request body.
pub const MAX_BODY_BYTES: usize = 256 * 1024;
/// Largest page of points or jobs.
pub const MAX_PAGE: i64 = 1000;
/// Longest accepted `Idempotency-Key`, in bytes.
pub const MAX_KEY_BYTES: usize = 255;

type Shared = Arc<AppState>;
type Res = Result<Response, Problem>;

/// A job as listed: its progress is the point count only (GET /v1/jobs/{id} has the rest).
fn job_json(j: &JobRow) -> Value {
    let spec: Value = serde_json::from_str(&j.spec).unwrap_or(Value::Null);
    let max_points = j.max_points.map(Value::from).unwrap_or_else(|| spec["continuation"]["max_points"].clone());
    json!({
        "id": j.id, "name": j.name, "state": j.state, "created_at": j.created_at, "updated_at": j.updated_at,
        "stop_reason": j.stop_reason, "error": j.error, "attempts": j.attempts,
        "model": j.model.as_ref().map(|m| json!({ "chosen": m, "reason": j.model_reason })),
        "progress": { "points": j.points, "max_points": max_points },
    })
}

/// A job in full, with the meaning of its progress ([`super::progress`]).
async fn job_view(st: &AppState, j: &JobRow) -> Result<Value, Problem> {
    let mut v = job_json(j);
    v["progress"] = super::progress::of_job(&st.store, j).await?;
    Ok(v)
}

/// Equal in time independent of where `a` and `b` differ (their lengths are not secret).
fn same_secret(a: &[u8], b: &[u8]) -> bool {
    a.len() == b.len() && a.iter().zip(b).fold(0u8, |acc, (x, y)| acc | (x ^ y)) == 0
}

pub fn authorised(state: &AppState, headers: &HeaderMap) -> Result<(), Problem> {
    let Some(token) = &state.token else { return Ok(()) };
    let given = headers.get(header::AUTHORIZATION).and_then(|v| v.as_bytes().strip_prefix(b"Bearer "));
    if given.is_some_and(|t| same_secret(t, token.as_bytes())) {
        return Ok(());
    }
    Err(Problem::new(StatusCode::UNAUTHORIZED, "unauthorised", "missing or wrong bearer token")
        .header(header::WWW_AUTHENTICATE, HeaderValue::from_static("Bearer realm=\"lienm\"")))
}

/// The whole body (chunked or not), which must be JSON when it is not empty.
pub(super) async fn read_body(req: Request) -> Result<(HeaderMap, Vec<u8>), Problem> {
    let (parts, body) = req.into_parts();
    let bytes = axum::body::to_bytes(body, MAX_BODY_BYTES)
        .await
        .map_err(|_| Problem::new(StatusCode::PAYLOAD_TOO_LARGE, "payload too large", format!("a request body is at most {MAX_BODY_BYTES} bytes")))?;
    if !bytes.is_empty() {
        let ct = parts.headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
        if !ct.split(';').next().is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json")) {
            return Err(Problem::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported media type", "send the body as application/json"));
        }
    }
    Ok((parts.headers, bytes.to_vec()))
}

/// The `Idempotency-Key`, any UTF-8 text of at most [`MAX_KEY_BYTES`].
pub(super) fn idempotency_key(headers: &HeaderMap) -> Result<Option<String>, Problem> {
    let Some(v) = headers.get("idempotency-key") else { return Ok(None) };
    let bad = |why: &str| Problem::invalid("invalid header", "Idempotency-Key", why.to_string());
    let k = std::str::from_utf8(v.as_bytes()).map_err(|_| bad("must be UTF-8 text"))?;
    if k.is_empty() || k.len() > MAX_KEY_BYTES {
        return Err(bad(&format!("must be 1 to {MAX_KEY_BYTES} bytes")));
    }
    Ok(Some(k.to_string()))
}

#[utoipa::path(post, path = "/v1/jobs", tag = "jobs",
    request_body(content = JobSpec, content_type = "application/json", description = "the job spec (docs/spec.md); optional header Idempotency-Key"),
    responses((status = 201, description = "job queued", body = JobBody), (status = 200, description = "same Idempotency-Key and spec: the existing job", body = JobBody), (status = 400, description = "malformed JSON, or bytes after the document", body = ProblemBody, content_type = "application/problem+json"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 409, description = "Idempotency-Key reused with another spec", body = ProblemBody, content_type = "application/problem+json"), (status = 413, description = "body over 256 KiB", body = ProblemBody, content_type = "application/problem+json"), (status = 415, description = "not application/json", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "invalid field, named in `field`; or a spec that cannot run (mode, switch source, loads)", body = ProblemBody, content_type = "application/problem+json")))]
async fn submit(State(st): State<Shared>, req: Request) -> Res {
    authorised(&st, req.headers())?;
    let (headers, body) = read_body(req).await?;
    if body.is_empty() {
        let ct = headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("");
        if !ct.split(';').next().is_some_and(|m| m.trim().eq_ignore_ascii_case("application/json")) {
            return Err(Problem::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported media type", "send the job spec as application/json"));
        }
    }
    let text = std::str::from_utf8(&body).map_err(|_| Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", "body is not UTF-8"))?;
    let spec = JobSpec::from_json(text).map_err(spec_problem)?;
    admission::admit(&st.store, &spec).await?;
    let key = idempotency_key(&headers)?;
    let spec_json = serde_json::to_string(&spec).expect("specs serialise");
    // the key is tied to the spec as parsed, so whitespace or field order do not matter
    let hash = format!("{:x}", Sha256::digest(spec_json.as_bytes()));
    let raw_hash = format!("{:x}", Sha256::digest(&body));
    if let Some(k) = &key
        && let Some(resp) = existing_for_key(&st, k, &[&hash, &raw_hash]).await?
    {
        return Ok(resp);
    }
    let id = crate::store::sqlite::new_job_id();
    match st.store.create_job(&id, &spec.name, &spec_json, JobState::Queued, key.as_deref().map(|k| (k, hash.as_str()))).await {
        Ok(job) => {
            st.notify_work();
            let mut r = (StatusCode::CREATED, Json(job_json(&job))).into_response();
            r.headers_mut().insert(header::LOCATION, HeaderValue::from_str(&format!("/v1/jobs/{id}")).expect("hex id"));
            Ok(r)
        }
        // a concurrent submission with the same key won the insert
        Err(StoreError::Db(sqlx::Error::Database(e))) if e.is_unique_violation() && key.is_some() => {
            existing_for_key(&st, key.as_deref().expect("checked"), &[&hash])
                .await?
                .ok_or_else(|| Problem::new(StatusCode::CONFLICT, "conflict", "idempotency key in use"))
        }
        Err(e) => Err(e.into()),
    }
}

/// The job already submitted with `key`, when its stored hash is one of `hashes` (the
/// canonical spec's; the raw body's, as databases written before kept it).
async fn existing_for_key(st: &AppState, key: &str, hashes: &[&str]) -> Result<Option<Response>, Problem> {
    match st.store.job_by_key(key).await? {
        Some((job, stored)) if stored.as_deref().is_some_and(|s| hashes.contains(&s)) => Ok(Some((StatusCode::OK, Json(job_json(&job))).into_response())),
        Some(_) => {
            Err(Problem::new(StatusCode::CONFLICT, "idempotency key reused", "this Idempotency-Key was used with another spec").field("Idempotency-Key"))
        }
        None => Ok(None),
    }
}

fn limit(p: &Params, default: i64) -> Result<i64, Problem> {
    let limit = p.int("limit")?.unwrap_or(default);
    if !(1..=MAX_PAGE).contains(&limit) {
        return Err(Problem::invalid("invalid query", "limit", format!("limit must be in 1..={MAX_PAGE}")));
    }
    Ok(limit)
}

#[utoipa::path(get, path = "/v1/jobs", tag = "jobs",
    params(("state" = Option<String>, Query, description = "filter by state"), ("order" = Option<String>, Query, description = "newest (default) or oldest first"),
        ("cursor" = Option<i64>, Query, description = "next_cursor of the previous page"), ("limit" = Option<i64>, Query, description = "1..=1000, default 100")),
    responses((status = 200, description = "a page of jobs", body = JobsPage), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "bad query, the parameter named in `field`", body = ProblemBody, content_type = "application/problem+json")))]
async fn list(State(st): State<Shared>, headers: HeaderMap, RawQuery(q): RawQuery) -> Res {
    authorised(&st, &headers)?;
    let p = Params::parse(q.as_deref(), &["state", "order", "cursor", "limit"])?;
    let state = p.str("state").map(|s| s.parse::<JobState>().map_err(|e| Problem::invalid("invalid query", "state", e))).transpose()?;
    let newest_first = match p.str("order") {
        None | Some("newest") => true,
        Some("oldest") => false,
        Some(other) => return Err(Problem::invalid("invalid query", "order", format!("order must be newest or oldest, got {other:?}"))),
    };
    let limit = limit(&p, 100)?;
    let cursor = p.int("cursor")?.unwrap_or(0);
    let rows = st.store.list_jobs(state, cursor, limit, newest_first).await?;
    let next = if rows.len() as i64 == limit { rows.last().map(|r| r.0) } else { None };
    Ok(Json(json!({ "jobs": rows.iter().map(|r| job_json(&r.1)).collect::<Vec<_>>(), "next_cursor": next })).into_response())
}

#[utoipa::path(get, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "the job, with its `progress`: points, max_points, latest {seq, frequency_hz, energy_j, probe_amplitude}, limits [{limit, value, now, fraction}], points_per_minute, expected_stop {limit, points_to_go, eta_s}", body = JobBody), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json")))]
async fn status(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let job = st.store.job(&id).await?;
    Ok(Json(job_view(&st, &job).await?).into_response())
}

#[utoipa::path(get, path = "/v1/jobs/{id}/spec", tag = "jobs", params(("id" = String, Path)),
    responses((status = 200, description = "the job's spec as stored: parsed, with every default filled in", body = JobSpec), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json")))]
async fn spec(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let job = st.store.job(&id).await?;
    let mut r = (StatusCode::OK, job.spec).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("application/json"));
    Ok(r)
}

#[utoipa::path(delete, path = "/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path)),
    responses((status = 204, description = "the job, its points and its events are gone"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 409, description = "the job has not ended: cancel it first", body = ProblemBody, content_type = "application/problem+json")))]
async fn delete(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let job = st.store.job(&id).await?;
    if !st.store.delete_job(&id).await? {
        return Err(Problem::new(StatusCode::CONFLICT, "job has not ended", format!("job {id} is {}; cancel it first", job.state)));
    }
    Ok(StatusCode::NO_CONTENT.into_response())
}

#[utoipa::path(post, path = "/v1/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path)),
    responses((status = 202, description = "cancelled, or cancelling at the next time step; idempotent", body = JobBody), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 409, description = "job already ended", body = ProblemBody, content_type = "application/problem+json")))]
async fn cancel(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let job = st.store.job(&id).await?;
    match job.state {
        JobState::Queued | JobState::Interrupted => {
            if !st.store.transition(&id, &[JobState::Queued, JobState::Interrupted], JobState::Cancelled, Some(StopReason::Cancelled.as_str()), None).await? {
                // claimed meanwhile: cancel the running job
                st.store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await?;
            }
        }
        JobState::Running => {
            st.store.transition(&id, &[JobState::Running], JobState::Cancelling, None, None).await?;
        }
        JobState::Cancelling | JobState::Cancelled => {}
        other @ (JobState::Succeeded | JobState::Failed) => {
            return Err(Problem::new(StatusCode::CONFLICT, "job already ended", format!("job {id} is {other}")));
        }
    }
    if let Some(flag) = st.cancel_flag(&id) {
        flag.store(true, Ordering::Relaxed);
    }
    let job = st.store.job(&id).await?;
    Ok((StatusCode::ACCEPTED, Json(job_view(&st, &job).await?)).into_response())
}

#[derive(Deserialize, Default, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
struct ResumeBody {
    max_points: Option<i64>,
    max_energy_j: Option<f64>,
}

fn resume_body(bytes: &[u8]) -> Result<ResumeBody, Problem> {
    if bytes.is_empty() {
        return Ok(ResumeBody::default());
    }
    let de = &mut serde_json::Deserializer::from_slice(bytes);
    let body: ResumeBody = serde_path_to_error::deserialize(&mut *de).map_err(|e| body_problem("invalid resume body", e))?;
    de.end().map_err(|e| Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", format!("trailing characters after the JSON document: {e}")))?;
    Ok(body)
}

#[utoipa::path(post, path = "/v1/jobs/{id}/resume", tag = "jobs", params(("id" = String, Path)),
    request_body(content = ResumeBody, content_type = "application/json", description = "optional; limits may only grow"),
    responses((status = 202, description = "queued to continue from the last checkpoint", body = JobBody), (status = 400, description = "malformed JSON", body = ProblemBody, content_type = "application/problem+json"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 409, description = "job is active", body = ProblemBody, content_type = "application/problem+json"), (status = 415, description = "not application/json", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "a limit would shrink, or an unknown field", body = ProblemBody, content_type = "application/problem+json")))]
async fn resume(State(st): State<Shared>, Path(id): Path<String>, req: Request) -> Res {
    authorised(&st, req.headers())?;
    let (_, bytes) = read_body(req).await?;
    let body = resume_body(&bytes)?;
    let job = st.store.job(&id).await?;
    let spec: JobSpec = JobSpec::from_json(&job.spec).map_err(|e| Problem::internal("stored spec", e.to_string()))?;
    let current_points = job.max_points.unwrap_or(spec.continuation.max_points as i64);
    if let Some(mp) = body.max_points
        && (mp < current_points || mp > crate::job::spec::caps::MAX_POINTS as i64)
    {
        return Err(Problem::invalid(
            "invalid resume body",
            "max_points",
            format!("max_points may only grow: {current_points}..={}", crate::job::spec::caps::MAX_POINTS),
        ));
    }
    if let Some(e) = body.max_energy_j {
        let cur = job.max_energy_j.or(spec.continuation.max_energy_j).unwrap_or(0.0);
        if !(e.is_finite() && e >= cur) {
            return Err(Problem::invalid("invalid resume body", "max_energy_j", format!("max_energy_j may only grow (now {cur})")));
        }
    }
    if !job.state.can_become(JobState::Queued) {
        return Err(Problem::new(StatusCode::CONFLICT, "job is active", format!("job {id} is {}", job.state)));
    }
    st.store.raise_limits(&id, body.max_points, body.max_energy_j).await?;
    st.store.reset_attempts(&id).await?;
    if !st.store.requeue(&id).await? {
        return Err(Problem::new(StatusCode::CONFLICT, "job is active", format!("job {id} changed state")));
    }
    st.notify_work();
    let job = st.store.job(&id).await?;
    Ok((StatusCode::ACCEPTED, Json(job_view(&st, &job).await?)).into_response())
}

/// How points are written out.
#[derive(Clone, Copy, PartialEq)]
enum Format {
    Json,
    Csv,
    Ndjson,
}

impl Format {
    /// `?format=` wins over the Accept header.
    fn of(p: &Params, headers: &HeaderMap) -> Result<Format, Problem> {
        match p.str("format") {
            Some("json") => return Ok(Format::Json),
            Some("csv") => return Ok(Format::Csv),
            Some("ndjson") => return Ok(Format::Ndjson),
            Some(other) => return Err(Problem::invalid("invalid query", "format", format!("format must be json, csv or ndjson, got {other:?}"))),
            None => {}
        }
        let accept = headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).unwrap_or("");
        Ok(if accept.contains("text/csv") {
            Format::Csv
        } else if accept.contains("application/x-ndjson") {
            Format::Ndjson
        } else {
            Format::Json
        })
    }

    fn content_type(self) -> &'static str {
        match self {
            Format::Json => "application/json",
            Format::Csv => "text/csv",
            Format::Ndjson => "application/x-ndjson",
        }
    }

    /// One page of an export (CSV or NDJSON; JSON pages are the handler's); the CSV header
    /// only on the first.
    fn page(self, pts: &[crate::store::PointRow], first: bool) -> String {
        match self {
            Format::Ndjson | Format::Json => crate::plot::export::ndjson(pts),
            Format::Csv if first => crate::plot::export::csv(pts),
            Format::Csv => crate::plot::export::csv(pts).split_once('\n').map(|(_, rows)| rows.to_string()).unwrap_or_default(),
        }
    }
}

/// The whole branch after `after_seq`, read and sent a page at a time.
fn export(st: &AppState, id: String, after_seq: i64, format: Format) -> Response {
    let store = st.store.clone();
    let pages = futures_util::stream::unfold(Some((after_seq, true)), move |at| {
        let (store, id) = (store.clone(), id.clone());
        async move {
            let (after, first) = at?;
            match store.points(&id, after, MAX_PAGE).await {
                Ok(pts) if pts.is_empty() && !first => None,
                Ok(pts) => {
                    let next = (pts.len() as i64 == MAX_PAGE).then(|| (pts.last().map_or(after, |p| p.seq), false));
                    Some((Ok::<String, std::io::Error>(format.page(&pts, first)), next))
                }
                // the client sees a cut-off body rather than a complete-looking short one
                Err(e) => Some((Err(std::io::Error::other(e.to_string())), None)),
            }
        }
    });
    let mut r = Response::new(axum::body::Body::from_stream(pages));
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(format.content_type()));
    r
}

#[utoipa::path(get, path = "/v1/jobs/{id}/points", tag = "points",
    params(("id" = String, Path), ("after_seq" = Option<i64>, Query), ("limit" = Option<i64>, Query, description = "1..=1000; without it a CSV or NDJSON export is the whole branch"),
        ("format" = Option<String>, Query, description = "json, csv or ndjson (else the Accept header decides)")),
    responses((status = 200, description = "JSON page; with format=csv or ndjson (or the Accept header) the whole branch as text/csv or application/x-ndjson, streamed", body = PointsPage), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "bad query, the parameter named in `field`", body = ProblemBody, content_type = "application/problem+json")))]
async fn points(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>, RawQuery(q): RawQuery) -> Res {
    authorised(&st, &headers)?;
    let p = Params::parse(q.as_deref(), &["after_seq", "limit", "format"])?;
    let format = Format::of(&p, &headers)?;
    let whole = format != Format::Json && p.str("limit").is_none();
    let limit = limit(&p, MAX_PAGE)?;
    let after_seq = p.int("after_seq")?.unwrap_or(-1);
    st.store.job(&id).await?;
    if whole {
        return Ok(export(&st, id, after_seq, format));
    }
    let pts = st.store.points(&id, after_seq, limit).await?;
    let next = if pts.len() as i64 == limit { pts.last().map(|p| p.seq) } else { None };
    if format == Format::Json {
        return Ok(Json(json!({ "points": pts, "next_after_seq": next })).into_response());
    }
    let mut r = (StatusCode::OK, format.page(&pts, true)).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static(format.content_type()));
    Ok(r)
}

/// `seq` from the path: a point's number, not any text.
fn path_seq(seq: &str) -> Result<i64, Problem> {
    seq.parse::<i64>()
        .ok()
        .filter(|s| *s >= 0)
        .ok_or_else(|| Problem::invalid("invalid path", "seq", format!("seq must be a point number (an integer >= 0), got {seq:?}")))
}

/// `GET /v1/jobs/{id}/plots/{kind}.svg`
#[utoipa::path(get, path = "/v1/jobs/{id}/plots/{kind}.svg", tag = "plots",
    params(("id" = String, Path), ("kind" = String, Path, description = "fep, amplitude, history, phase, spectrum, shape or section (SE(3))"), ("seq" = Option<i64>, Query, description = "point of the orbit plots")),
    responses((status = 200, description = "image/svg+xml"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "unknown kind or point, named in `field`", body = ProblemBody, content_type = "application/problem+json")))]
async fn plot(State(st): State<Shared>, headers: HeaderMap, Path((id, file)): Path<(String, String)>, RawQuery(q): RawQuery) -> Res {
    authorised(&st, &headers)?;
    let p = Params::parse(q.as_deref(), &["seq"])?;
    let seq = p.int("seq")?;
    let Some(kind) = file.strip_suffix(".svg") else {
        return Err(Problem::not_found("plots are served as {kind}.svg"));
    };
    if !crate::plot::KINDS.contains(&kind) {
        return Err(Problem::invalid("invalid plot request", "kind", format!("kind must be one of {:?}, got {kind:?}", crate::plot::KINDS)));
    }
    let job = st.store.job(&id).await?;
    if let Some(s) = seq
        && !(0..job.points).contains(&s)
    {
        return Err(Problem::invalid("invalid plot request", "seq", format!("job {id} has points 0..{}, not {s}", job.points)));
    }
    let svg = crate::plot::render(&st.store, &[id], kind, seq)
        .await
        .map_err(|e| if e.input { Problem::invalid("invalid plot request", "id", e.message) } else { Problem::internal("plot", e.message) })?;
    let mut r = (StatusCode::OK, svg).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("image/svg+xml"));
    Ok(r)
}

#[utoipa::path(get, path = "/v1/jobs/{id}/points/{seq}", tag = "points",
    params(("id" = String, Path), ("seq" = i64, Path), ("history" = Option<bool>, Query, description = "recompute the orbit's time history")),
    responses((status = 200, description = "the point's fields, its Floquet multipliers [[re, im], ...] and, with history=true, the orbit's time history", body = PointRow), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such job or point", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "seq is not a point number, or a bad query", body = ProblemBody, content_type = "application/problem+json")))]
async fn point(State(st): State<Shared>, headers: HeaderMap, Path((id, seq)): Path<(String, String)>, RawQuery(q): RawQuery) -> Res {
    authorised(&st, &headers)?;
    let p = Params::parse(q.as_deref(), &["history"])?;
    let seq = path_seq(&seq)?;
    let history = p.bool("history")?.unwrap_or(false);
    let job = st.store.job(&id).await?;
    let Some((row, mu, cp)) = st.store.point(&id, seq).await? else {
        return Err(Problem::not_found(format!("job {id} has no point {seq}")));
    };
    let mut v = serde_json::to_value(&row).expect("plain row");
    v["multipliers"] = json!(mu);
    if history {
        let spec = JobSpec::from_json(&job.spec).map_err(|e| Problem::internal("stored spec", e.to_string()))?;
        let h = tokio::task::spawn_blocking(move || crate::job::history::orbit_history(&spec, &cp))
            .await
            .map_err(|e| Problem::internal("history", e.to_string()))?
            .map_err(|e| Problem::internal("history", e))?;
        v["history"] = serde_json::to_value(h).expect("plain numbers");
    }
    Ok(Json(v).into_response())
}

#[utoipa::path(get, path = "/v1/healthz", tag = "service", responses((status = 200, description = "{status: ok}")))]
async fn healthz() -> Response {
    Json(json!({ "status": "ok" })).into_response()
}

/// The OpenAPI document, generated from the route annotations.
#[derive(utoipa::OpenApi)]
#[openapi(
    info(
        title = "lienm",
        description = "Nonlinear normal modes of flexible beams: a batch job service. Every error is application/problem+json (ProblemBody); a route asked with another method answers 405 with Allow."
    ),
    components(schemas(
        JobSpec,
        JobBody,
        ModelChoice,
        Progress,
        PointRow,
        ResumeBody,
        ProblemBody,
        JobsPage,
        PointsPage,
        CampaignSpec,
        CampaignBody,
        ResultsBody
    )),
    paths(
        submit,
        list,
        status,
        spec,
        delete,
        cancel,
        resume,
        points,
        point,
        plot,
        super::events::events,
        super::campaigns::submit,
        super::campaigns::status,
        super::campaigns::results,
        healthz,
        openapi
    )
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
    Problem::not_found("no such route")
}

/// Errors axum answers by itself (405 from a route's methods, an extractor's rejection) come
/// as empty or plain-text bodies: they are rewritten as problems, keeping their headers.
async fn as_problem(resp: Response) -> Response {
    let status = resp.status();
    let is_problem = resp.headers().get(header::CONTENT_TYPE).is_some_and(|v| v.as_bytes().starts_with(b"application/problem+json"));
    if !(status.is_client_error() || status.is_server_error()) || is_problem {
        return resp;
    }
    let (parts, body) = resp.into_parts();
    let text = axum::body::to_bytes(body, 64 * 1024).await.map(|b| String::from_utf8_lossy(&b).into_owned()).unwrap_or_default();
    let detail = if !text.is_empty() {
        text
    } else if status == StatusCode::METHOD_NOT_ALLOWED {
        let allow = parts.headers.get(header::ALLOW).and_then(|v| v.to_str().ok()).unwrap_or("");
        format!("this resource answers {allow}")
    } else {
        status.canonical_reason().unwrap_or("error").to_string()
    };
    let mut r = Problem::new(status, status.canonical_reason().unwrap_or("error"), detail).into_response();
    for (k, v) in parts.headers.iter().filter(|(k, _)| *k != header::CONTENT_TYPE && *k != header::CONTENT_LENGTH) {
        r.headers_mut().insert(k.clone(), v.clone());
    }
    r
}

pub fn router(state: Shared) -> Router {
    Router::new()
        .route("/v1/healthz", get(healthz))
        .route("/v1/openapi.json", get(openapi))
        .route("/v1/jobs", post(submit).get(list))
        .route("/v1/jobs/{id}", get(status).delete(delete))
        .route("/v1/jobs/{id}/spec", get(spec))
        .route("/v1/jobs/{id}/cancel", post(cancel))
        .route("/v1/jobs/{id}/resume", post(resume))
        .route("/v1/jobs/{id}/points", get(points))
        .route("/v1/jobs/{id}/points/{seq}", get(point))
        .route("/v1/jobs/{id}/events", get(events))
        .route("/v1/jobs/{id}/plots/{file}", get(plot))
        .merge(super::campaigns::routes())
        .merge(super::page::routes())
        .fallback(not_found)
        .layer(axum::middleware::map_response(as_problem))
        .with_state(state)
}

//! Campaigns over HTTP (interface.md "Campaigns"): a submission expanded into jobs
//! ([`crate::job::campaign`]), every job admitted like a submitted one before any is queued;
//! a status aggregating the jobs; the results as one table (CSV or JSON), which `lienm
//! campaign-results` writes too.

use super::admission;
use super::problem::{Problem, spec_problem};
use super::query::Params;
use super::routes::{authorised, idempotency_key, read_body};
use super::schema::{CampaignBody, ProblemBody, ResultsBody};
use super::state::AppState;
use crate::job::campaign::CampaignSpec;
use crate::store::{CampaignJob, CampaignRow, JobState, NewJob, Store};
use axum::extract::{Path, RawQuery, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use axum::{Json, Router, routing::get, routing::post};
use serde_json::{Map, Value, json};
use sha2::{Digest, Sha256};
use std::sync::Arc;

type Shared = Arc<AppState>;
type Res = Result<Response, Problem>;

/// Expands `c`, admits every job (the first refusal names its combination: nothing is
/// stored), and stores the campaign with its jobs queued. `key`: an idempotency key with the
/// hash of the canonical campaign.
pub async fn create(store: &Store, c: &CampaignSpec, key: Option<(&str, &str)>) -> Result<CampaignRow, Problem> {
    let members = c.expand().map_err(campaign_problem)?;
    let mut jobs = Vec::with_capacity(members.len());
    for m in &members {
        let spec = m.spec().map_err(campaign_problem)?;
        if let Err(p) = admission::admit(store, &spec).await {
            if p.status() != StatusCode::UNPROCESSABLE_ENTITY {
                return Err(p);
            }
            let e = crate::job::SpecError::new(p.field_name().unwrap_or("."), p.detail());
            return Err(campaign_problem(m.blame(e)));
        }
        let spec_json = serde_json::to_string(&spec).expect("specs serialise");
        jobs.push(NewJob { id: crate::store::rows::new_job_id(), name: spec.name, spec: spec_json, axes: Value::Object(m.axes.clone()).to_string() });
    }
    let id = crate::store::rows::new_job_id();
    let axes: Vec<String> = c.axis_names().into_iter().map(str::to_string).collect();
    let body = serde_json::to_string(c).expect("campaigns serialise");
    Ok(store.create_campaign(&id, &c.name, &body, &axes, &jobs, key).await?)
}

fn campaign_problem(e: crate::job::SpecError) -> Problem {
    if e.syntax && !e.message.starts_with("number out of range") {
        return spec_problem(e);
    }
    Problem::invalid("invalid campaign", &e.field, e.to_string())
}

/// The campaign's state from its jobs': `queued` before any started, `running` while any
/// runs or waits, then `succeeded` (all did), `failed` (one failed) or `cancelled`.
fn aggregate(states: &[JobState]) -> &'static str {
    if states.iter().all(|s| *s == JobState::Queued) {
        "queued"
    } else if !states.iter().all(|s| s.is_terminal()) {
        "running"
    } else if states.contains(&JobState::Failed) {
        "failed"
    } else if states.contains(&JobState::Cancelled) {
        "cancelled"
    } else {
        "succeeded"
    }
}

/// The campaign with its jobs' states and progress (`GET /v1/campaigns/{id}`).
pub fn view(c: &CampaignRow, jobs: &[CampaignJob]) -> Value {
    let states: Vec<JobState> = jobs.iter().map(|j| j.job.state).collect();
    let mut counts = Map::new();
    for s in JobState::ALL {
        let n = states.iter().filter(|x| **x == s).count();
        if n > 0 {
            counts.insert(s.as_str().into(), n.into());
        }
    }
    let max_points = |j: &CampaignJob| j.job.max_points.or_else(|| serde_json::from_str::<Value>(&j.job.spec).ok()?["continuation"]["max_points"].as_i64());
    let rows: Vec<Value> = jobs
        .iter()
        .map(|j| {
            json!({
                "id": j.job.id, "label": label(j), "axes": axes(j), "state": j.job.state, "points": j.job.points,
                "max_points": max_points(j), "stop_reason": j.job.stop_reason, "error": j.job.error,
            })
        })
        .collect();
    json!({
        "id": c.id, "name": c.name, "created_at": c.created_at, "axes": c.axes,
        "state": aggregate(&states), "states": counts,
        "progress": { "jobs": jobs.len(), "ended": states.iter().filter(|s| s.is_terminal()).count(),
            "points": jobs.iter().map(|j| j.job.points).sum::<i64>(), "max_points": jobs.iter().filter_map(max_points).sum::<i64>() },
        "jobs": rows,
    })
}

fn axes(j: &CampaignJob) -> Map<String, Value> {
    serde_json::from_str(&j.axes).unwrap_or_default()
}

fn label(j: &CampaignJob) -> String {
    crate::job::campaign::label(&axes(j))
}

/// The results table: its columns (the axes between the job and its outcome) and one row per
/// job in expansion order.
pub fn table(c: &CampaignRow, jobs: &[CampaignJob]) -> (Vec<String>, Vec<Vec<Value>>) {
    let mut columns: Vec<String> = vec!["job_id".into(), "label".into()];
    columns.extend(c.axes.iter().cloned());
    columns.extend(["state", "points", "frequency_hz", "energy_j", "probe_amplitude", "stop_reason", "error"].map(String::from));
    let rows = jobs
        .iter()
        .map(|j| {
            let a = axes(j);
            let mut row = vec![json!(j.job.id), json!(label(j))];
            row.extend(c.axes.iter().map(|k| a.get(k).cloned().unwrap_or(Value::Null)));
            let last = j.last.as_ref();
            row.extend([
                json!(j.job.state),
                json!(j.job.points),
                json!(last.map(|p| p.frequency_hz)),
                json!(last.map(|p| p.energy_j)),
                json!(last.and_then(|p| p.probe_amplitude)),
                json!(j.job.stop_reason),
                json!(j.job.error),
            ]);
            row
        })
        .collect();
    (columns, rows)
}

/// The table as CSV (RFC 4180: a header line, fields quoted where they must be; numbers
/// written to round-trip, an empty field for none).
pub fn csv(columns: &[String], rows: &[Vec<Value>]) -> String {
    let field = |v: &Value| {
        let s = match v {
            Value::Null => String::new(),
            Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        if s.contains([',', '"', '\n', '\r']) { format!("\"{}\"", s.replace('"', "\"\"")) } else { s }
    };
    let mut out = columns.iter().map(|c| field(&json!(c))).collect::<Vec<_>>().join(",");
    out.push('\n');
    for r in rows {
        out.push_str(&r.iter().map(field).collect::<Vec<_>>().join(","));
        out.push('\n');
    }
    out
}

/// The table as JSON: one object per row.
pub fn json_rows(c: &CampaignRow, columns: &[String], rows: &[Vec<Value>]) -> Value {
    let rows: Vec<Value> = rows.iter().map(|r| Value::Object(columns.iter().cloned().zip(r.iter().cloned()).collect())).collect();
    json!({ "campaign": c.id, "name": c.name, "columns": columns, "rows": rows })
}

#[utoipa::path(post, path = "/v1/campaigns", tag = "campaigns",
    request_body(content = CampaignSpec, content_type = "application/json", description = "a base job spec and the axes to vary (docs/interface.md \"Campaigns\"); optional header Idempotency-Key"),
    responses((status = 201, description = "the campaign, its jobs queued", body = CampaignBody), (status = 200, description = "same Idempotency-Key and campaign: the existing one", body = CampaignBody), (status = 400, description = "malformed JSON", body = ProblemBody, content_type = "application/problem+json"), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 409, description = "Idempotency-Key reused with another campaign", body = ProblemBody, content_type = "application/problem+json"), (status = 413, description = "body over 256 KiB", body = ProblemBody, content_type = "application/problem+json"), (status = 415, description = "not application/json", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "a bad axis, or a combination whose job spec is refused: `field` names the axis (`axes.mode`) or the base's field, `detail` the combination; nothing is queued", body = ProblemBody, content_type = "application/problem+json")))]
pub async fn submit(State(st): State<Shared>, req: Request) -> Res {
    authorised(&st, req.headers())?;
    let (headers, body) = read_body(req).await?;
    if body.is_empty() {
        return Err(Problem::new(StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported media type", "send the campaign as application/json"));
    }
    let text = std::str::from_utf8(&body).map_err(|_| Problem::new(StatusCode::BAD_REQUEST, "malformed JSON", "body is not UTF-8"))?;
    let c = CampaignSpec::from_json(text).map_err(campaign_problem)?;
    let key = idempotency_key(&headers)?;
    let hash = format!("{:x}", Sha256::digest(serde_json::to_string(&c).expect("campaigns serialise").as_bytes()));
    if let Some(k) = &key
        && let Some(r) = existing(&st, k, &hash).await?
    {
        return Ok(r);
    }
    match create(&st.store, &c, key.as_deref().map(|k| (k, hash.as_str()))).await {
        Ok(row) => {
            st.notify_work();
            let jobs = st.store.campaign_jobs(&row.id).await?;
            let mut r = (StatusCode::CREATED, Json(view(&row, &jobs))).into_response();
            r.headers_mut().insert(header::LOCATION, HeaderValue::from_str(&format!("/v1/campaigns/{}", row.id)).expect("hex id"));
            Ok(r)
        }
        Err(p) if p.status() == StatusCode::SERVICE_UNAVAILABLE && key.is_some() => {
            // a concurrent submission with the same key won the insert
            existing(&st, key.as_deref().expect("checked"), &hash).await?.ok_or(p)
        }
        Err(p) => Err(p),
    }
}

/// The campaign already submitted with `key`, when it was this campaign.
async fn existing(st: &AppState, key: &str, hash: &str) -> Result<Option<Response>, Problem> {
    match st.store.campaign_by_key(key).await? {
        Some((row, stored)) => {
            if stored.as_deref() != Some(hash) {
                return Err(Problem::new(StatusCode::CONFLICT, "idempotency key reused", "this Idempotency-Key was used with another campaign")
                    .field("Idempotency-Key"));
            }
            let jobs = st.store.campaign_jobs(&row.id).await?;
            Ok(Some((StatusCode::OK, Json(view(&row, &jobs))).into_response()))
        }
        None => Ok(None),
    }
}

#[utoipa::path(get, path = "/v1/campaigns/{id}", tag = "campaigns", params(("id" = String, Path)),
    responses((status = 200, description = "the campaign, its state aggregated from its jobs'", body = CampaignBody), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such campaign", body = ProblemBody, content_type = "application/problem+json")))]
pub async fn status(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>) -> Res {
    authorised(&st, &headers)?;
    let c = st.store.campaign(&id).await?;
    let jobs = st.store.campaign_jobs(&id).await?;
    Ok(Json(view(&c, &jobs)).into_response())
}

#[utoipa::path(get, path = "/v1/campaigns/{id}/results", tag = "campaigns",
    params(("id" = String, Path), ("format" = Option<String>, Query, description = "json or csv (else the Accept header decides)")),
    responses((status = 200, description = "one row per job: its axis values, state, points, newest frequency, energy and probe amplitude, stop reason; JSON, or text/csv", body = ResultsBody), (status = 401, description = "a token is configured and the request has no matching Authorization: Bearer header", body = ProblemBody, content_type = "application/problem+json"), (status = 404, description = "no such campaign", body = ProblemBody, content_type = "application/problem+json"), (status = 422, description = "bad query, the parameter named in `field`", body = ProblemBody, content_type = "application/problem+json")))]
pub async fn results(State(st): State<Shared>, headers: HeaderMap, Path(id): Path<String>, RawQuery(q): RawQuery) -> Res {
    authorised(&st, &headers)?;
    let p = Params::parse(q.as_deref(), &["format"])?;
    let as_csv = match p.str("format") {
        Some("csv") => true,
        Some("json") => false,
        Some(other) => return Err(Problem::invalid("invalid query", "format", format!("format must be json or csv, got {other:?}"))),
        None => headers.get(header::ACCEPT).and_then(|v| v.to_str().ok()).is_some_and(|a| a.contains("text/csv")),
    };
    let c = st.store.campaign(&id).await?;
    let jobs = st.store.campaign_jobs(&id).await?;
    let (columns, rows) = table(&c, &jobs);
    if !as_csv {
        return Ok(Json(json_rows(&c, &columns, &rows)).into_response());
    }
    let mut r = (StatusCode::OK, csv(&columns, &rows)).into_response();
    r.headers_mut().insert(header::CONTENT_TYPE, HeaderValue::from_static("text/csv"));
    Ok(r)
}

pub fn routes() -> Router<Shared> {
    Router::new().route("/v1/campaigns", post(submit)).route("/v1/campaigns/{id}", get(status)).route("/v1/campaigns/{id}/results", get(results))
}

//! Shapes of the API's bodies for the OpenAPI document (`/v1/openapi.json`). The handlers build
//! these bodies from the store's rows; the structs here only describe them.

use crate::store::{JobState, PointRow};
use utoipa::ToSchema;

/// An RFC 9457 problem, the body of every error (`application/problem+json`).
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct ProblemBody {
    /// always `about:blank`
    r#type: String,
    title: String,
    status: u16,
    detail: String,
    /// the offending spec field (JSON path), query or path parameter, or header
    field: Option<String>,
}

/// A job as the API shows it.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct JobBody {
    id: String,
    name: String,
    state: JobState,
    /// RFC 3339, UTC
    created_at: String,
    updated_at: String,
    /// why a finished job stopped (`max_points`, `max_energy`, `fold`, ...)
    stop_reason: Option<String>,
    /// why a failed job failed
    error: Option<String>,
    /// runs started, crashes included
    attempts: i64,
    /// the model the job's latest run runs on; null until a worker has started it
    model: Option<ModelChoice>,
    progress: Progress,
}

/// The model a run chose (`model.kind = "auto"` resolved, docs/spec.md) and why.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct ModelChoice {
    /// `se2`, `se3` or `von_karman`
    chosen: String,
    reason: String,
}

/// How far a job has gone. A list (`GET /v1/jobs`) gives `points` and `max_points`; one job
/// (`GET /v1/jobs/{id}`) adds the rest once it has points.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct Progress {
    points: i64,
    max_points: Option<i64>,
    latest: Option<Latest>,
    /// every limit of the spec, how near the branch is to it
    limits: Option<Vec<Limit>>,
    /// over the last points stored
    points_per_minute: Option<f64>,
    /// the limit the branch is expected to reach first
    expected_stop: Option<ExpectedStop>,
}

/// The newest stored point.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct Latest {
    seq: i64,
    frequency_hz: f64,
    energy_j: f64,
    /// the first probe's transverse amplitude, m
    probe_amplitude: Option<f64>,
}

/// One stop of the spec and the branch's distance to it.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct Limit {
    /// `max_points`, `max_energy_j`, `max_probe_amplitude`, `max_frequency_hz` or `min_frequency_hz`
    limit: String,
    value: f64,
    now: f64,
    /// `now / value` (`value / now` for `min_frequency_hz`): 1 at the limit
    fraction: f64,
}

/// The limit expected first, and when.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct ExpectedStop {
    limit: String,
    points_to_go: f64,
    /// at the current pace; null before a pace is known
    eta_s: Option<f64>,
}

/// A page of jobs, newest first unless `order=oldest`.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct JobsPage {
    jobs: Vec<JobBody>,
    /// pass as `cursor` for the next page; null on the last
    next_cursor: Option<i64>,
}

/// A page of branch points.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct PointsPage {
    points: Vec<PointRow>,
    /// pass as `after_seq` for the next page; null on the last
    next_after_seq: Option<i64>,
}

/// A campaign as the API shows it: its jobs' states aggregated.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct CampaignBody {
    id: String,
    name: String,
    created_at: String,
    /// the axis names varied, in order
    axes: Vec<String>,
    /// `queued` (no job started), `running` (some job runs or waits), `succeeded` (all did),
    /// `failed` (all ended, one failed) or `cancelled` (all ended, one cancelled, none failed)
    state: String,
    /// how many jobs are in each state (states with none left out)
    #[schema(value_type = Object)]
    states: std::collections::BTreeMap<String, i64>,
    progress: CampaignProgress,
    jobs: Vec<CampaignJobBody>,
}

/// How far a campaign has gone.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct CampaignProgress {
    jobs: i64,
    /// jobs succeeded, failed or cancelled
    ended: i64,
    /// points stored, over all jobs
    points: i64,
    /// the sum of the jobs' max_points
    max_points: i64,
}

/// One job of a campaign.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct CampaignJobBody {
    id: String,
    /// the axis values, `mode=2 elements=8`
    label: String,
    /// axis name to value
    #[schema(value_type = Object)]
    axes: std::collections::BTreeMap<String, String>,
    state: JobState,
    points: i64,
    max_points: Option<i64>,
    stop_reason: Option<String>,
    error: Option<String>,
}

/// A campaign's results: one row per job (`columns` gives their order; with format=csv the
/// same table as text/csv). Columns: `job_id`, `label`, the axes, `state`, `points`, and of
/// the newest point `frequency_hz`, `energy_j`, `probe_amplitude`; then `stop_reason`, `error`.
#[derive(ToSchema)]
#[allow(dead_code)]
pub struct ResultsBody {
    campaign: String,
    name: String,
    columns: Vec<String>,
    #[schema(value_type = Vec<Object>)]
    rows: Vec<std::collections::BTreeMap<String, String>>,
}

//! What both stores share: the rows they return, their errors, timestamps and job ids.

use super::state::JobState;
use crate::nnm::BranchPoint;
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("database: {0}")]
    Db(#[from] sqlx::Error),
    #[error("migration: {0}")]
    Migrate(#[from] sqlx::migrate::MigrateError),
    #[error("no job {0}")]
    NoSuchJob(String),
    #[error("no campaign {0}")]
    NoSuchCampaign(String),
    #[error("job {job} is no longer ours (fence {fence} is stale or the job left state running)")]
    Fenced { job: String, fence: i64 },
    #[error("point {seq} out of order: job {job} has {stored} points")]
    OutOfOrder { job: String, seq: u64, stored: i64 },
    #[error("corrupt stored data: {0}")]
    Corrupt(String),
    #[error("job {job}: a {from} job cannot become {to}")]
    Transition { job: String, from: JobState, to: JobState },
    /// a `--db` that names no database this build can open
    #[error("{0}")]
    Url(String),
    /// a point holding NaN or an infinity: stored, it would poison every resume from it
    #[error("point {seq} of job {job} is not finite in {field}: refused")]
    NonFinite { job: String, seq: u64, field: &'static str },
}

/// The first field of `p` (checkpoint included) that holds NaN or an infinity.
pub(crate) fn non_finite(p: &BranchPoint) -> Option<&'static str> {
    let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
    let cp = &p.checkpoint;
    [
        ("period_s", finite(&[p.period_s, p.frequency_hz, p.energy_j, p.residual, p.step])),
        ("probes", p.probes.iter().all(|v| finite(v))),
        ("multipliers", p.multipliers.iter().all(|v| finite(v))),
        ("checkpoint.q_base", finite(&cp.q_base)),
        ("checkpoint.v_base", finite(&cp.v_base)),
        ("checkpoint.tangent", finite(&cp.tangent)),
        ("checkpoint", finite(&[cp.period_s, cp.step, cp.period_scale_s, cp.tongue_share])),
    ]
    .into_iter()
    .find(|(_, ok)| !ok)
    .map(|(field, _)| field)
}

impl StoreError {
    /// Disk full or database over `max_page_count`: room may be made and the job resumed.
    pub fn is_storage_full(&self) -> bool {
        match self {
            StoreError::Db(sqlx::Error::Database(e)) => {
                let m = e.message().to_ascii_lowercase();
                m.contains("full") || e.code().is_some_and(|c| c == "13")
            }
            _ => false,
        }
    }
}

/// What a worker's heartbeat learns: whether it still holds the job (its fence is current)
/// and whether a cancel was asked, from whichever host.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Beat {
    pub held: bool,
    pub cancelling: bool,
}

/// Whether stored multipliers and checkpoint bytes are exactly those of `p`.
pub(crate) fn same_point(p: &BranchPoint, multipliers: &[u8], checkpoint: &[u8]) -> bool {
    let mu: Vec<f64> = p.multipliers.iter().flat_map(|z| [z[0], z[1]]).collect();
    multipliers == super::checkpoint::f64s_to_bytes(&mu).as_slice() && checkpoint == super::checkpoint::encode(&p.checkpoint).as_slice()
}

/// Where the reaper sends a job whose lease ran out: cancelled when a cancel was asked, failed
/// past the attempt budget, else interrupted (claimable again).
pub(crate) fn reaped(state: JobState, attempts: i64, max_attempts: i64) -> (JobState, Option<&'static str>, Option<&'static str>) {
    match state {
        JobState::Cancelling => (JobState::Cancelled, Some(crate::nnm::StopReason::Cancelled.as_str()), None),
        _ if attempts >= max_attempts => (JobState::Failed, None, Some(BUDGET_SPENT)),
        _ => (JobState::Interrupted, None, None),
    }
}

/// Why a job that crashed too often failed.
pub(crate) const BUDGET_SPENT: &str = "interrupted by crashes too often (attempt budget spent); resume it to try again";

/// A job as stored.
#[derive(Clone, Debug, Serialize)]
pub struct JobRow {
    pub id: String,
    pub name: String,
    pub state: JobState,
    pub created_at: String,
    pub updated_at: String,
    pub points: i64,
    pub stop_reason: Option<String>,
    pub error: Option<String>,
    pub attempts: i64,
    #[serde(skip)]
    pub spec: String,
    #[serde(skip)]
    pub fence: i64,
    pub max_points: Option<i64>,
    pub max_energy_j: Option<f64>,
    /// the model its latest run runs on (`se2`, `se3`, `von_karman`: `model.kind = "auto"`
    /// resolved), None until a worker has started it
    pub model: Option<String>,
    /// why that model
    pub model_reason: Option<String>,
}

/// A campaign as stored (its jobs are [`CampaignJob`]s).
#[derive(Clone, Debug, Serialize)]
pub struct CampaignRow {
    pub id: String,
    pub name: String,
    pub created_at: String,
    /// the axis names varied, in order (the results table's columns)
    pub axes: Vec<String>,
    /// the campaign as submitted, JSON
    #[serde(skip)]
    pub spec: String,
}

/// A job of a campaign to be created: its id, name, validated spec (JSON) and axis values
/// (a JSON object).
#[derive(Clone, Debug)]
pub struct NewJob {
    pub id: String,
    pub name: String,
    pub spec: String,
    pub axes: String,
}

/// A campaign's job with its place, its axis values (a JSON object) and its newest point.
#[derive(Clone, Debug)]
pub struct CampaignJob {
    pub job: JobRow,
    pub index: i64,
    pub axes: String,
    pub last: Option<LastPoint>,
}

/// The newest stored point of a job, as the results table shows it.
#[derive(Clone, Debug, PartialEq)]
pub struct LastPoint {
    pub seq: i64,
    pub frequency_hz: f64,
    pub energy_j: f64,
    /// the first probe's transverse amplitude
    pub probe_amplitude: Option<f64>,
}

impl LastPoint {
    /// From the `last_*` columns of a campaign's job query (None when the job has no point).
    pub(crate) fn from_parts(
        seq: Option<i64>,
        frequency_hz: Option<f64>,
        energy_j: Option<f64>,
        probes: Option<String>,
    ) -> Result<Option<LastPoint>, StoreError> {
        let (Some(seq), Some(frequency_hz), Some(energy_j)) = (seq, frequency_hz, energy_j) else { return Ok(None) };
        let probes: Vec<ProbeValue> = match probes {
            Some(p) => serde_json::from_str(&p).map_err(|e| StoreError::Corrupt(e.to_string()))?,
            None => Vec::new(),
        };
        Ok(Some(LastPoint { seq, frequency_hz, energy_j, probe_amplitude: probes.first().map(|p| p.transverse) }))
    }
}

/// A stored point, as `lienm points` and the API show it.
#[derive(Clone, Debug, Serialize, PartialEq, utoipa::ToSchema)]
pub struct PointRow {
    pub seq: i64,
    pub frequency_hz: f64,
    pub period_s: f64,
    pub energy_j: f64,
    pub probes: Vec<ProbeValue>,
    pub stable: bool,
    pub fold: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub interaction: Option<String>,
    /// the tongue the step jumped over to reach this point
    #[serde(skip_serializing_if = "Option::is_none")]
    pub skipped: Option<String>,
    pub iterations: i64,
    pub residual: f64,
    pub step: f64,
}

#[derive(Clone, Debug, Serialize, PartialEq, serde::Deserialize, utoipa::ToSchema)]
pub struct ProbeValue {
    pub transverse: f64,
    pub axial: f64,
}

/// RFC 3339 UTC timestamp with milliseconds (no date crate needed for this one format).
pub fn now_rfc3339() -> String {
    let d = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).unwrap_or_default();
    let secs = d.as_secs() as i64;
    let (days, rem) = (secs.div_euclid(86400), secs.rem_euclid(86400));
    // civil-from-days (Howard Hinnant's algorithm)
    let z = days + 719468;
    let era = z.div_euclid(146097);
    let doe = z - era * 146097;
    let yoe = (doe - doe / 1460 + doe / 36524 - doe / 146096) / 365;
    let y = yoe + era * 400;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = if month <= 2 { y + 1 } else { y };
    format!("{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z", rem / 3600, rem % 3600 / 60, rem % 60, d.subsec_millis())
}

/// A notice that a job has new events in the database (sent after the commit).
#[derive(Clone, Debug)]
pub struct Committed {
    pub job: String,
}

/// Notices kept for a slow subscriber; one that falls further behind reads the database anyway.
pub(crate) const FEED_CAPACITY: usize = 1024;

/// Unix milliseconds of a timestamp written by [`now_rfc3339`] (None for any other text).
pub fn rfc3339_ms(s: &str) -> Option<i64> {
    let n = |r: std::ops::Range<usize>| s.get(r)?.parse::<i64>().ok();
    if s.len() != 24 || !s.ends_with('Z') {
        return None;
    }
    let (y, m, d) = (n(0..4)?, n(5..7)?, n(8..10)?);
    let (hh, mm, ss, ms) = (n(11..13)?, n(14..16)?, n(17..19)?, n(20..23)?);
    // days-from-civil (Howard Hinnant's algorithm), the inverse of now_rfc3339's
    let y = if m <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146097 + doe - 719468;
    Some(((days * 86400 + hh * 3600 + mm * 60 + ss) * 1000) + ms)
}

pub fn unix_ms() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_millis() as i64).unwrap_or(0)
}

/// A job id: 16 hex digits from the clock, the process id and a counter (unique per store in
/// practice; the primary key rejects the impossible collision).
pub fn new_job_id() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let t = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos() as u64).unwrap_or(0);
    let c = COUNTER.fetch_add(1, Ordering::Relaxed);
    let mut x = t ^ (u64::from(std::process::id()) << 32) ^ c.wrapping_mul(0x9E37_79B9_7F4A_7C15);
    // splitmix64 finaliser: spread the bits
    x = (x ^ (x >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    x = (x ^ (x >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    x ^= x >> 31;
    format!("{x:016x}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamps_read_back_to_the_millisecond() {
        assert_eq!(rfc3339_ms("1970-01-01T00:00:00.000Z"), Some(0));
        assert_eq!(rfc3339_ms("2000-03-01T12:34:56.789Z"), Some(951_914_096_789));
        let now = unix_ms();
        let back = rfc3339_ms(&now_rfc3339()).unwrap();
        assert!((back - now).abs() < 1000, "{back} vs {now}");
        assert_eq!(rfc3339_ms("yesterday"), None);
    }
}

//! The job lifecycle: the states a job can be in and the moves between them.
//!
//! A job is queued, claimed (running), and ends succeeded, failed or cancelled; a cancel while
//! it runs passes through cancelling, a shutdown or crash leaves it interrupted (claimed again
//! within the attempt budget), and a resume queues an ended job again. [`JobState::can_become`]
//! is the whole table.
//!
//! Stored as the same lower-case words in the `jobs.state` TEXT column and in the JSON.

use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, sqlx::Type, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
#[sqlx(rename_all = "snake_case")]
pub enum JobState {
    Queued,
    Running,
    /// a cancel was asked while running: the engine stops at its next time step
    Cancelling,
    Cancelled,
    /// stopped by a shutdown or a crash; claimable again within the attempt budget
    Interrupted,
    Succeeded,
    Failed,
}

impl JobState {
    pub const ALL: [JobState; 7] =
        [JobState::Queued, JobState::Running, JobState::Cancelling, JobState::Cancelled, JobState::Interrupted, JobState::Succeeded, JobState::Failed];

    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Cancelling => "cancelling",
            JobState::Cancelled => "cancelled",
            JobState::Interrupted => "interrupted",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
        }
    }

    /// Nothing happens to the job any more unless a user resumes it.
    pub fn is_terminal(self) -> bool {
        matches!(self, JobState::Cancelled | JobState::Succeeded | JobState::Failed)
    }

    /// A worker may hold the job (its fence guards every write).
    pub fn is_active(self) -> bool {
        matches!(self, JobState::Running | JobState::Cancelling)
    }

    /// The allowed moves: the one table every compare-and-set of the store checks.
    pub fn can_become(self, to: JobState) -> bool {
        use JobState::*;
        matches!(
            (self, to),
            // a worker (or `lienm run`) claims it
            (Queued | Interrupted, Running)
            // cancelled before it ran
            | (Queued | Interrupted, Cancelled)
            | (Running, Cancelling)
            // the run ended, or was stopped by a shutdown
            | (Running | Cancelling, Succeeded | Failed | Cancelled | Interrupted)
            // interrupted more often than the attempt budget allows
            | (Interrupted, Failed)
            // resumed through the API
            | (Cancelled | Failed | Succeeded | Interrupted, Queued)
            // resumed by `lienm resume` (which claims it at once)
            | (Cancelled | Failed | Succeeded, Interrupted)
        )
    }

    /// The states from which `to` may be reached.
    pub fn sources(to: JobState) -> impl Iterator<Item = JobState> {
        JobState::ALL.into_iter().filter(move |s| s.can_become(to))
    }
}

impl std::fmt::Display for JobState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for JobState {
    type Err = String;

    fn from_str(s: &str) -> Result<JobState, String> {
        JobState::ALL.into_iter().find(|j| j.as_str() == s).ok_or_else(|| {
            let names: Vec<&str> = JobState::ALL.iter().map(|j| j.as_str()).collect();
            format!("state must be one of {}", names.join(", "))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::JobState::{self, *};

    #[test]
    fn names_round_trip_through_serde_and_from_str() {
        for s in JobState::ALL {
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{}\"", s.as_str()));
            assert_eq!(s.as_str().parse::<JobState>().unwrap(), s);
            assert_eq!(serde_json::from_str::<JobState>(&format!("\"{s}\"")).unwrap(), s);
        }
        assert!("sleeping".parse::<JobState>().is_err());
    }

    #[test]
    fn terminal_states_only_leave_by_a_resume() {
        for s in JobState::ALL.into_iter().filter(|s| s.is_terminal()) {
            let out: Vec<JobState> = JobState::ALL.into_iter().filter(|t| s.can_become(*t)).collect();
            assert_eq!(out, [Queued, Interrupted], "{s}");
        }
        assert_eq!(JobState::sources(Running).collect::<Vec<_>>(), [Queued, Interrupted]);
        assert!(!Queued.can_become(Cancelling));
        assert!(!Succeeded.can_become(Running));
    }
}

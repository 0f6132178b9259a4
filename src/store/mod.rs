//! Persistence: SQLite checkpoints of every converged point (`sqlite`), the bit-exact
//! encoding of the continuation state (`checkpoint`) and the job lifecycle (`state`). The
//! engine knows nothing of this module.

pub mod checkpoint;
pub mod sqlite;
pub mod state;

pub use sqlite::{Committed, JobRow, PointRow, Store, StoreError};
pub use state::JobState;

//! Persistence: SQLite checkpoints of every converged point (`sqlite`), and the bit-exact
//! encoding of the continuation state (`checkpoint`). The engine knows nothing of this module.

pub mod checkpoint;
pub mod sqlite;

pub use sqlite::{JobRow, PointRow, Store, StoreError};

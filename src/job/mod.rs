//! Jobs: the validated spec and the models built from it.

pub mod auto;
pub mod build;
pub mod campaign;
pub mod crossings;
pub mod history;
pub mod lease;
pub mod runner;
pub mod scales;
pub mod spec;

pub use spec::{JobSpec, SpecError};

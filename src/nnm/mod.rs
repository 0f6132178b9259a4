//! Nonlinear normal modes: shooting on the Lie group and pseudo-arclength continuation.

pub mod continuation;
pub mod harmonics;
pub mod shooting;

pub use continuation::{BranchPoint, Checkpoint, Continuation, EngineError, Settings, Sink, StopReason, TONGUE_SHARE};

#[cfg(test)]
mod tests;

//! Nonlinear normal modes: shooting on the Lie group and pseudo-arclength continuation.
//!
//! Four values and one call, kept apart: the shooting problem ([`Shooter`], built from a model
//! and [`IntegratorOptions`]), what the branch is ([`NnmProblem`]), how it is stepped
//! ([`ContinuationParams`]) and what it does at tongues ([`TonguePolicy`]) go into a
//! [`Continuation`], whose [`Continuation::run`] sends each [`BranchPoint`] to a [`Sink`] and
//! ends with a [`StopReason`].
//!
//! - [`params`]: the parameter structs, their defaults and validation
//! - [`shooting`]: the shooting residual and its exact Jacobian, full and half period
//! - [`continuation`]: the driver (start, step control, stops)
//! - [`corrector`]: the Newton corrector and the finishing of a converged orbit
//! - [`tongues`]: fold labels, the skip rule, tongue jumps, branch switching
//! - [`whirl_switch`]: branch switching from a planar NNM onto the whirl
//! - [`harmonics`]: modal and harmonic content of an orbit
//! - [`branch`]: the results (points, special points, checkpoints, stop reasons)

mod arnoldi;
pub mod branch;
pub mod continuation;
pub mod corrector;
pub mod harmonics;
mod krylov;
pub mod params;
pub mod shooting;
pub mod tongues;
pub mod whirl_switch;

pub use branch::{BranchPoint, Checkpoint, PreconditionerBase, SkippedTongue, SpecialKind, SpecialPoint, Step, StopReason, Translations};
pub use continuation::{Collect, Continuation, EngineError, Sink};
pub use params::{ContinuationParams, IntegratorOptions, LinearSolver, NnmProblem, ParamError, Params, PhaseCondition, Stops, TONGUE_SHARE, TonguePolicy};
pub use shooting::{Shooter, TapeSpan};

#[cfg(test)]
mod half_map_tests;
#[cfg(test)]
mod krylov_tests;
#[cfg(test)]
mod moving_start_tests;
#[cfg(test)]
mod stability_tests;
#[cfg(test)]
mod tests;

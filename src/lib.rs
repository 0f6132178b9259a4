//! lienm: nonlinear normal modes of highly flexible beams on SE(2) and SE(3), by Lie group
//! generalised-alpha time integration, shooting and pseudo-arclength continuation
//! (Bagheri, Sonneville, Renson, Nonlinear Dyn. 2023), served as a batch job service.
//!
//! # Layout
//!
//! Data flows one way:
//!
//! ```text
//! job spec ─> model ─> integrator ─> shooting ─> continuation ─> sink (store, plots, CLI)
//! job::spec   beam/    integrate/    nnm::shooting  nnm::continuation  store/, plot/
//!             model    (+ lie/, linalg/)            (+ corrector, tongues)
//! service: server/ (HTTP) ─> workers ─> job::runner ─> the engine above ─> store/
//! ```
//!
//! - [`lie`]: the Lie groups SE(2), SE(3) and their series near zero.
//! - [`linalg`]: the banded LU of the beam matrices and a thin layer over faer.
//! - [`beam`]: reference geometry and supports, the SE(2) element and its inertia, the
//!   assembled SE(2) beam, and the von Karman reference beam.
//! - [`model`]: the [`model::Model`] trait the integrator and shooting see (forces, stiffness,
//!   mass, the group's retraction); [`modal`] its linear modes, [`statics`] its equilibrium
//!   under loads.
//! - [`integrate`]: the generalised-alpha step and its exact sensitivities (the monodromy);
//!   [`simulate`] free vibration from a released mode.
//! - [`nnm`]: the shooting problem, the continuation's parameters, driver, corrector and tongue
//!   handling, and the results (branch points, special points, checkpoints). [`floquet`]:
//!   multipliers of a monodromy. The engine is pure: no I/O, clock or randomness.
//! - [`job`]: the job spec (parsed strictly, validated by field), the one builder from a spec
//!   to the engine ([`job::build`]), and the runner shared by `lienm run` and the workers.
//! - [`store`]: SQLite checkpoints of every point, bit exact; [`server`]: the HTTP service and
//!   its workers; [`plot`]: SVG figures and exports of stored branches; [`bench`]: `lienm bench`.
//!
//! A spec field is found by its name: `job::spec` defines it, `job::build::params` maps it onto
//! the engine's parameter structs in [`nnm::params`] (whose docs say what it does), and the
//! engine reads it from there.

// `!(x > 0.0)` is how this crate refuses NaN along with the out-of-range values; the
// `partial_cmp` spelling clippy suggests hides that.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod beam;
pub mod bench;
pub mod floquet;
pub mod integrate;
pub mod job;
pub mod lie;
pub mod linalg;
pub mod modal;
pub mod model;
pub mod nnm;
pub mod parallel;
pub mod plot;
pub mod release;
pub mod reproduce;
pub mod server;
pub mod simulate;
pub mod statics;
pub mod store;

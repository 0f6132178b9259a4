//! lienm: nonlinear normal modes of highly flexible beams on SE(2), by Lie group
//! generalised-alpha time integration, shooting and pseudo-arclength continuation
//! (Bagheri, Sonneville, Renson, Nonlinear Dyn. 2023), served as a batch job service.
//!
//! Data flows one way: job spec → model → integrator → shooting → continuation → sink.

pub mod beam;
pub mod lie;
pub mod linalg;
pub mod model;
pub mod job;
pub mod modal;
pub mod statics;
pub mod integrate;
pub mod simulate;
pub mod floquet;
pub mod nnm;
pub mod store;
pub mod server;
pub mod plot;
pub mod bench;

//! Lie group kernel: SE(2) (the planar scenes), SE(3) (spatial), R^n (the von Kármán model's
//! configuration space) behind one [`LieGroup`] trait, and their scalar series.
//! Conventions of formulation.md §0: tangent vectors `[translation; rotation]`, right
//! trivialisation, increments applied on the right (`H ∘ exp(h)`); the paper's tangent operator
//! T(h) is the right Jacobian `rjac`.

pub mod group;
pub mod se2;
pub mod se3;
pub mod series;
pub mod vector;

pub use group::LieGroup;

#[cfg(test)]
mod tests;

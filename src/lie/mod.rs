//! Lie group kernel: SE(2) (the planar scenes), SE(3) (spatial), and their scalar series.
//! Conventions of formulation.md §0: tangent vectors `[translation; rotation]`, right
//! trivialisation, increments applied on the right (`H ∘ exp(h)`).

pub mod se2;
pub mod se3;
pub mod series;

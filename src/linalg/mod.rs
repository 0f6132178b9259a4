//! Linear algebra: banded matrices of the beam (own LU, faer has none), their packed forms for
//! the sensitivity recursion, and a thin dense layer over faer.

pub mod band;
pub mod dense;
pub mod packed;

pub use band::{BandLu, BandMatrix, SingularMatrix};
pub use packed::{PackedLu, PackedRows};

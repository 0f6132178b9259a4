//! Linear algebra: banded matrices of the beam (own LU, faer has none) and a thin dense layer
//! over faer.

pub mod band;
pub mod dense;

pub use band::{BandLu, BandMatrix, SingularMatrix};

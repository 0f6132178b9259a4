//! R^n under addition (the translation group), as a [`LieGroup`].
//!
//! The von Kármán beam's configuration space is R^n (formulation.md §6.4): `exp` is the identity
//! map, `X ⊕ h = X + h`, `Y ⊖ X = Y - X`, and `T = Ad = I`, `ad = 0`. That is why its shooting
//! and continuation are the same code as the SE(2) beam's: the model reports
//! `Model::is_vector_space` and skips the nodal operators, which are identities here. Fixed size
//! `N`; a scalar is `Rn<1>`.

use super::group::LieGroup;
use nalgebra::{SMatrix, SVector};

/// A point of R^N.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rn<const N: usize>(pub SVector<f64, N>);

impl<const N: usize> LieGroup for Rn<N> {
    type Tangent = SVector<f64, N>;
    type Jac = SMatrix<f64, N, N>;
    /// The group is abelian and its algebra is R^N itself, so `hat` and `vee` are identities
    /// (rather than the homogeneous `[0 h; 0 0]`, whose size N+1 a const generic cannot name).
    type Algebra = SVector<f64, N>;

    fn identity() -> Self {
        Rn(SVector::zeros())
    }

    /// `a + b`.
    fn compose(&self, other: &Self) -> Self {
        Rn(self.0 + other.0)
    }

    /// `-a`.
    fn inverse(&self) -> Self {
        Rn(-self.0)
    }

    /// `b - a`.
    fn between(&self, other: &Self) -> Self {
        Rn(other.0 - self.0)
    }

    /// Identity map.
    fn exp(h: &Self::Tangent) -> Self {
        Rn(*h)
    }

    /// Identity map.
    fn log(&self) -> Self::Tangent {
        self.0
    }

    /// `I` (abelian group).
    fn adj(&self) -> Self::Jac {
        SMatrix::identity()
    }

    /// `0` (abelian group).
    fn ad(_h: &Self::Tangent) -> Self::Jac {
        SMatrix::zeros()
    }

    fn hat(h: &Self::Tangent) -> Self::Algebra {
        *h
    }

    fn vee(m: &Self::Algebra) -> Self::Tangent {
        *m
    }

    /// `I`: `exp(h + δ) = exp(h) + δ`.
    fn rjac(_h: &Self::Tangent) -> Self::Jac {
        SMatrix::identity()
    }

    /// `I`.
    fn rjac_inv(_h: &Self::Tangent) -> Self::Jac {
        SMatrix::identity()
    }
}

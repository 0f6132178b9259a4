//! The [`LieGroup`] trait: one vocabulary (manif's) for SE(2), SE(3) and R^n.
//!
//! Conventions (formulation.md §0): tangent vectors `[translation; rotation]`, right
//! trivialisation, increments applied on the right. With `X ⊕ h = X ∘ exp(h)` and
//! `Y ⊖ X = log(X^{-1} ∘ Y)`, every Jacobian here is a *right* Jacobian, i.e. taken with respect
//! to a perturbation `X ⊕ δ` of its argument and measured as `Y ⊖ Y₀` (Solà, Deray, Atchuthan,
//! "A micro Lie theory for state estimation in robotics"; manif's convention).
//!
//! The paper's tangent operator `T(h)`, defined by `exp(h)^{-1} d exp(h) = hat(T(h) dh)`
//! ([P] (A.19)–(A.21), formulation.md §1.1), is therefore the right Jacobian of `exp`:
//! `exp(h + δ) ≈ exp(h) ∘ exp(T(h) δ)`, i.e. [`LieGroup::rjac`]. The left Jacobian is
//! `ljac(h) = T(-h) = Ad_{exp(h)} T(h)` (the identity of formulation.md §1.1).

use std::ops::Neg;

/// A matrix Lie group with the operations the beam, the integrator and the shooting use.
///
/// Each group supplies its primitives (`identity`, `compose`, `inverse`, `exp`, `log`, `adj`,
/// `ad`, `hat`, `vee`, `rjac`, `rjac_inv`); `between`, `rplus`, `rminus`, the left Jacobians and
/// the Jacobian-returning variants are written once here. A group may override `between` with an
/// expression that avoids forming the inverse.
pub trait LieGroup: Copy + Sized {
    /// Tangent vector (Lie algebra in coordinates): `Vector3` for SE(2), `Vector6` for SE(3).
    type Tangent: Copy + Neg<Output = Self::Tangent>;
    /// Square matrix acting on tangents: `Ad`, `ad` and the Jacobians.
    type Jac: Copy + Neg<Output = Self::Jac>;
    /// Lie algebra element as a matrix (the argument of the matrix exponential): the value of
    /// [`LieGroup::hat`].
    type Algebra;

    fn identity() -> Self;

    /// `self ∘ other`.
    fn compose(&self, other: &Self) -> Self;

    /// `self^{-1}`.
    fn inverse(&self) -> Self;

    /// `self^{-1} ∘ other` (the relative element of formulation.md §2.1).
    fn between(&self, other: &Self) -> Self {
        self.inverse().compose(other)
    }

    /// exp: tangent -> group.
    fn exp(h: &Self::Tangent) -> Self;

    /// log: group -> tangent, the inverse of [`LieGroup::exp`] on its principal domain.
    fn log(&self) -> Self::Tangent;

    /// Big adjoint `Ad_X`: `Ad_X ξ = vee(X hat(ξ) X^{-1})`, so `X ∘ exp(ξ) = exp(Ad_X ξ) ∘ X`.
    fn adj(&self) -> Self::Jac;

    /// Small adjoint `ad_h`: `ad_a b = vee([hat a, hat b])`, and `Ad_{exp(h)} = expm(ad_h)`.
    fn ad(h: &Self::Tangent) -> Self::Jac;

    /// hat (the paper's tilde): tangent -> Lie algebra matrix.
    fn hat(h: &Self::Tangent) -> Self::Algebra;

    /// vee: inverse of [`LieGroup::hat`].
    fn vee(m: &Self::Algebra) -> Self::Tangent;

    /// Right Jacobian of exp, the paper's `T(h)`: `exp(h + δ) ≈ exp(h) ∘ exp(T(h) δ)`.
    fn rjac(h: &Self::Tangent) -> Self::Jac;

    /// `T(h)^{-1}`, the right Jacobian of log: `log(exp(h) ∘ exp(δ)) ≈ h + T(h)^{-1} δ`.
    fn rjac_inv(h: &Self::Tangent) -> Self::Jac;

    /// Left Jacobian of exp, `T(-h) = Ad_{exp(h)} T(h)`: `exp(h + δ) ≈ exp(ljac(h) δ) ∘ exp(h)`.
    fn ljac(h: &Self::Tangent) -> Self::Jac {
        Self::rjac(&-*h)
    }

    /// `ljac(h)^{-1} = T(-h)^{-1}`.
    fn ljac_inv(h: &Self::Tangent) -> Self::Jac {
        Self::rjac_inv(&-*h)
    }

    /// Right plus `X ⊕ h = X ∘ exp(h)` (formulation.md §0: increments act on the right).
    fn rplus(&self, h: &Self::Tangent) -> Self {
        self.compose(&Self::exp(h))
    }

    /// Right minus `self ⊖ other = log(other^{-1} ∘ self)`, so that `other ⊕ (self ⊖ other) = self`.
    fn rminus(&self, other: &Self) -> Self::Tangent {
        other.between(self).log()
    }

    /// `(y, j_y_x, j_y_h)` with `y = x ⊕ h`: `j_y_x = Ad_{exp(-h)}`, `j_y_h = T(h)`
    /// (formulation.md §4: `δq_{n+1} = Ad_{exp(-x)} δq_n + T(x) δx`).
    fn rplus_with_jac(&self, h: &Self::Tangent) -> (Self, Self::Jac, Self::Jac) {
        (self.rplus(h), Self::exp(&-*h).adj(), Self::rjac(h))
    }

    /// `(d, j_d_self, j_d_other)` with `d = self ⊖ other`: `j_d_self = T^{-1}(d)`,
    /// `j_d_other = -T^{-1}(-d)`. With `self = H_B`, `other = H_A` this is the element's strain
    /// operator `P = [-T^{-1}(-d), T^{-1}(d)]` (formulation.md §2.3).
    fn rminus_with_jac(&self, other: &Self) -> (Self::Tangent, Self::Jac, Self::Jac) {
        let d = self.rminus(other);
        (d, Self::rjac_inv(&d), -Self::ljac_inv(&d))
    }
}

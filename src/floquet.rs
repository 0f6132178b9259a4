//! Floquet multipliers: eigenvalues of the monodromy matrix Φ (formulation.md §4, §5.8).
//!
//! Φ maps right-trivialised perturbations `z = [δq; δv]` over one period. In these coordinates
//! it is badly scaled: stiff shear modes (ω ~ 1e5-1e6 rad/s) make velocity rows 1e5 times the
//! displacement rows, and the many multipliers the trapezoidal rule packs near -1 are then
//! computed with errors of 1e-2. The energy norm fixes this: with `K_0 = L_K L_Kᵀ` and
//! `M = L_M L_Mᵀ` (reference stiffness and mass), `D Φ D^{-1}`, `D = blkdiag(L_Kᵀ, L_Mᵀ)`, is
//! orthogonal for the linearised conservative system. A similarity leaves the multipliers
//! unchanged and makes them well conditioned.

use crate::linalg::BandMatrix;
use crate::linalg::dense::{DenseError, balanced_eigenvalues};
use crate::model::Model;

/// Multipliers `(re, im)` of the `2n x 2n` column-major monodromy `phi`.
pub fn multipliers(model: &dyn Model, phi: &[f64]) -> Result<Vec<(f64, f64)>, DenseError> {
    let n = model.ndof();
    let w = model.half_bandwidth();
    let mut k = BandMatrix::zeros(n, w, w);
    let mut g = vec![0.0; n];
    model.internal(model.reference(), &mut g, Some(&mut k));
    balanced_eigenvalues(phi, n, &k.to_dense(), &model.mass().to_dense())
}

/// Largest `||μ| - 1|`.
pub fn unit_circle_deviation(mu: &[(f64, f64)]) -> f64 {
    mu.iter().map(|(re, im)| (re.hypot(*im) - 1.0).abs()).fold(0.0, f64::max)
}

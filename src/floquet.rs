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
use crate::linalg::dense::{DenseError, balanced_eigen, balanced_eigenvalues};
use crate::modal::Mode;
use crate::model::Model;

/// A linear mode is resolved by the time step when it has at least this many steps per own
/// (linear) period: `f_k ≤ N f / RESOLVED_STEPS` for `N` steps per period of an orbit of
/// frequency `f`. Beyond it the step's discrete frequency `2 atan(h ω / 2) / h` is no longer
/// the mode's: the trapezoidal rule folds every such mode onto the Nyquist band, and their
/// multipliers are the scheme's, not the beam's.
pub const RESOLVED_STEPS: f64 = 2.0;

/// A multiplier decides stability when at least this share of its Floquet vector's energy
/// lies in resolved modes ([`RESOLVED_STEPS`]). Measured on the 120-element cc NNM1 branch
/// (256 steps per period, the 156 orbits of its first 512 the full monodromy reads unstable,
/// 18 260 multipliers outside the circle): the shares are below 10 % or above 96 %, nothing
/// between; the resolved ones are carried by NNM1-3 (ratios to the orbit's frequency up to
/// 4.9), the others by modes of ratio 823 and more, a third of a step per own period or less
/// (docs/method.md, "Floquet stability").
pub const RESOLVED_SHARE: f64 = 0.5;

/// The planes of the linear modes a time step resolves on an orbit, as the columns `E b` of
/// the energy-norm basis `b = (φ/ω, 0)`, `(0, φ)` (`E = blkdiag(K_0, M)`, `E b = (ω Mφ, 0)`,
/// `(0, Mφ)`): for a unit vector `x` of the energy norm, `|Cᵀ x|²` is the share of its energy
/// in those modes.
pub struct ResolvedModes {
    len: usize,
    columns: Vec<f64>,
}

impl ResolvedModes {
    /// The modes among `modes` (M-orthonormal) resolved by `steps_per_period` steps on an
    /// orbit of period `period_s`.
    pub fn new(modes: &[Mode], mass: &BandMatrix, period_s: f64, steps_per_period: usize) -> Self {
        let n = mass.n();
        let cutoff = steps_per_period as f64 / (RESOLVED_STEPS * period_s);
        let mut columns = Vec::new();
        for md in modes.iter().filter(|md| md.frequency_hz <= cutoff) {
            let mut mphi = vec![0.0; n];
            mass.mul_t_vec_add(1.0, &md.shape, &mut mphi);
            columns.extend(mphi.iter().map(|x| md.omega * x));
            columns.extend(std::iter::repeat_n(0.0, n));
            columns.extend(std::iter::repeat_n(0.0, n));
            columns.extend_from_slice(&mphi);
        }
        ResolvedModes { len: 2 * n, columns }
    }

    /// `C`, column-major `2n x 2r` for `r` resolved modes.
    pub fn columns(&self) -> &[f64] {
        &self.columns
    }

    /// The share of the energy of the complex vector `x` (unit in the energy norm) in the
    /// resolved modes.
    pub fn share(&self, x: &[(f64, f64)]) -> f64 {
        self.columns.chunks_exact(self.len).map(|c| projected(c, x)).sum()
    }
}

/// `|cᵀ x|²` of a real column `c` and a complex vector `x`.
fn projected(c: &[f64], x: &[(f64, f64)]) -> f64 {
    let (re, im) = c.iter().zip(x).fold((0.0, 0.0), |(re, im), (c, z)| (re + c * z.0, im + c * z.1));
    re * re + im * im
}

/// The multipliers `(re, im)` of the `2n x 2n` monodromy `phi` ([`multipliers`]) and whether
/// they say the orbit is stable: [`stable`] on the multipliers the time step resolves
/// ([`RESOLVED_SHARE`]), leaving out the orbit's own pair at +1 and, for each of `symmetries`
/// continuous symmetries, two more of those nearest +1. The orbit's own pair is the two whose
/// Floquet vectors lie nearest the flow direction `flow` ([`flow_direction`]): the time shift
/// is its eigenvector, so a split Jordan block's two vectors both lie along it, where a K:1
/// tongue's pair arriving at +1 may lie nearer +1 than that split. The Floquet vectors are
/// computed only when a multiplier lies outside the unit circle by more than `tolerance`; the
/// multipliers returned are those of [`multipliers`] either way.
pub fn label(
    model: &dyn Model,
    phi: &[f64],
    resolved: &ResolvedModes,
    flow: &[f64],
    symmetries: usize,
    tolerance: f64,
) -> Result<(Vec<(f64, f64)>, bool), DenseError> {
    let n = model.ndof();
    let (k, m) = energy_matrices(model);
    let (kd, md) = (k.to_dense(), m.to_dense());
    let mu = balanced_eigenvalues(phi, n, &kd, &md)?;
    if stable(&mu, 0, tolerance) {
        return Ok((mu, true));
    }
    // E e / |e|_E for the flow direction e
    let mut ef = vec![0.0; 2 * n];
    k.mul_vec_add(1.0, &flow[..n], &mut ef[..n]);
    m.mul_vec_add(1.0, &flow[n..], &mut ef[n..]);
    let scale = flow.iter().zip(&ef).map(|(a, b)| a * b).sum::<f64>().sqrt();
    ef.iter_mut().for_each(|v| *v /= scale);
    let (values, vectors) = balanced_eigen(phi, n, &kd, &md)?;
    let mut counted: Vec<((f64, f64), f64)> =
        values.iter().zip(vectors.chunks_exact(2 * n)).filter(|(_, x)| resolved.share(x) >= RESOLVED_SHARE).map(|(z, x)| (*z, projected(&ef, x))).collect();
    counted.sort_by(|a, b| b.1.total_cmp(&a.1));
    let rest: Vec<(f64, f64)> = counted.iter().skip(2).map(|(z, _)| *z).collect();
    Ok((mu, stable(&rest, 2 * symmetries, tolerance)))
}

/// The direction of the flow at the start of an orbit, `(v(0), v̇(0))` in the right-trivialised
/// perturbations of the monodromy: the time shift, the eigenvector of the orbit's own
/// multiplier +1 ([`label`]).
pub fn flow_direction(model: &dyn Model, q0: &[f64], v0: &[f64]) -> Result<Vec<f64>, crate::integrate::StepError> {
    let s = crate::integrate::Stepper::new(model, 1.0).initial_state(q0, v0)?;
    Ok(s.v.iter().chain(&s.vdot).copied().collect())
}

/// The multipliers of the `2n x 2n` monodromy `phi` with their Floquet vectors (column-major `2n
/// x 2n` of `(re, im)`), each a unit vector of the energy norm.
#[allow(clippy::type_complexity)]
pub fn floquet_vectors(model: &dyn Model, phi: &[f64]) -> Result<(Vec<(f64, f64)>, Vec<(f64, f64)>), DenseError> {
    let (k, m) = energy_matrices(model);
    balanced_eigen(phi, model.ndof(), &k.to_dense(), &m.to_dense())
}

/// `K_0` (the stiffness at the reference) and `M` of the energy norm.
fn energy_matrices(model: &dyn Model) -> (BandMatrix, &BandMatrix) {
    let n = model.ndof();
    let w = model.half_bandwidth();
    let mut k = BandMatrix::zeros(n, w, w);
    let mut g = vec![0.0; n];
    model.internal(model.reference(), &mut g, Some(&mut k));
    (k, model.mass())
}

/// Multipliers `(re, im)` of the `2n x 2n` column-major monodromy `phi`.
pub fn multipliers(model: &dyn Model, phi: &[f64]) -> Result<Vec<(f64, f64)>, DenseError> {
    let (k, m) = energy_matrices(model);
    balanced_eigenvalues(phi, model.ndof(), &k.to_dense(), &m.to_dense())
}

/// Largest `||μ| - 1|`.
pub fn unit_circle_deviation(mu: &[(f64, f64)]) -> f64 {
    mu.iter().map(|(re, im)| (re.hypot(*im) - 1.0).abs()).fold(0.0, f64::max)
}

/// Whether the multipliers `mu` say the orbit is stable, `|μ| ≤ 1 + tolerance`, leaving out the
/// `trivial` ones nearest to +1. A conservative orbit has two at +1 (time shift and energy),
/// and each continuous symmetry two more (its generator and conserved momentum); they form
/// Jordan blocks, whose eigenvalues round-off splits by about its square root (measured on a
/// whirl: 1 ± 5e-4), so a test that counts them reads noise as instability.
pub fn stable(mu: &[(f64, f64)], trivial: usize, tolerance: f64) -> bool {
    let mut by_distance: Vec<(f64, f64)> = mu.to_vec();
    by_distance.sort_by(|a, b| (a.0 - 1.0).hypot(a.1).total_cmp(&(b.0 - 1.0).hypot(b.1)));
    by_distance.iter().skip(trivial).all(|(re, im)| re.hypot(*im) <= 1.0 + tolerance)
}

/// The Floquet multiplier that belongs to a linear mode on an orbit, and what it says.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModeMultiplier {
    /// the orbit's multiplier nearest to [`Self::block`] (re, im)
    pub multiplier: (f64, f64),
    /// eigenvalue of the monodromy's 2 x 2 block on the mode's plane (re, im)
    pub block: (f64, f64),
    /// the mode's frequency on the orbit as a multiple of the orbit's, `K + θ/2π` with
    /// `θ = arg(multiplier)`: a K:1 tongue branches where it passes the integer K
    pub ratio: f64,
}

impl ModeMultiplier {
    /// `|multiplier - block|`: small when the pick is sure (the multipliers of the other modes
    /// lie about 2π/2n apart on the unit circle)
    pub fn distance(&self) -> f64 {
        (self.multiplier.0 - self.block.0).hypot(self.multiplier.1 - self.block.1)
    }
}

/// Which of the multipliers `mu` of the column-major `2n x 2n` monodromy `phi` belongs to the
/// mode of M-orthonormal shape `shape` and circular frequency `omega`, and the mode's frequency
/// ratio to the orbit's. `expected_ratio` (the mode's linear frequency, as the time step sees
/// it, over the orbit's) picks the integer K of the ratio.
///
/// In the energy norm of this module's doc the mode's plane is spanned by `(φ/ω, 0)` and
/// `(0, φ)`; on it the linearised flow is the rotation by the mode's phase θ, and the
/// monodromy's block `[[φᵀMΦ_qqφ, ω φᵀMΦ_qvφ], [φᵀMΦ_vqφ/ω, φᵀMΦ_vvφ]]` estimates it on an orbit
/// (a Rayleigh-Ritz estimate: good while the orbit's mode stays near the linear one; the
/// [`ModeMultiplier::distance`] of the pick shows when it does not).
pub fn mode_multiplier(phi: &[f64], mu: &[(f64, f64)], shape: &[f64], mass: &BandMatrix, omega: f64, expected_ratio: f64) -> ModeMultiplier {
    let n = shape.len();
    let nn = 2 * n;
    let mut mphi = vec![0.0; n];
    mass.mul_t_vec_add(1.0, shape, &mut mphi);
    // (Mφ)ᵀ Φ_rc φ for the n x n block at rows r0.., columns c0..
    let block = |r0: usize, c0: usize| -> f64 { (0..n).map(|j| shape[j] * (0..n).map(|i| mphi[i] * phi[(c0 + j) * nn + r0 + i]).sum::<f64>()).sum() };
    let (a, b, c, d) = (block(0, 0), omega * block(0, n), block(n, 0) / omega, block(n, n));
    // eigenvalues (a+d)/2 ± sqrt(((a-d)/2)² + bc); for a rotation [[cos, sin], [-sin, cos]]
    // the one of positive imaginary part is e^{iθ}
    let (half_trace, disc) = (0.5 * (a + d), 0.25 * (a - d).powi(2) + b * c);
    let block_eig = if disc < 0.0 { (half_trace, (-disc).sqrt() * (b - c).signum()) } else { (half_trace + disc.sqrt(), 0.0) };
    let gap = |m: &(f64, f64)| (m.0 - block_eig.0).hypot(m.1 - block_eig.1);
    let multiplier = mu.iter().copied().min_by(|x, y| gap(x).total_cmp(&gap(y))).unwrap_or(block_eig);
    let turn = multiplier.1.atan2(multiplier.0) / (2.0 * std::f64::consts::PI);
    ModeMultiplier { multiplier, block: block_eig, ratio: (expected_ratio - turn).round() + turn }
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_trivial_multipliers_are_left_out_of_stability() {
        let split = [(1.0005, 0.0), (0.9995, 0.0), (1.0, 1e-4), (1.0, -1e-4), (0.6, 0.8), (0.6, -0.8)];
        assert!(!super::stable(&split, 0, 1e-5));
        assert!(!super::stable(&split, 2, 1e-5));
        assert!(super::stable(&split, 4, 1e-5));
        // a genuinely unstable pair far from +1 is seen whatever is left out
        let unstable = [(1.0005, 0.0), (0.9995, 0.0), (-1.2, 0.0), (-1.0 / 1.2, 0.0)];
        assert!(!super::stable(&unstable, 2, 1e-5));
    }
}

//! Floquet multipliers without the monodromy matrix (matrix-free Newton-Krylov shooting,
//! docs/method.md): block Arnoldi on the monodromy operator `z ↦ Φ z`, in the energy inner
//! product of [`crate::floquet`] (`<z, w> = z_qᵀ K_0 w_q + z_vᵀ M w_v`, in which the linearised
//! conservative flow is orthogonal), started from the planes of the lowest linear modes.
//!
//! The basis `V` spans the start block and its images under Φ, `steps` blocks in all; every
//! basis vector's image `Φ V` is kept, so the Rayleigh-Ritz matrix `H = Vᵀ E Φ V` and each Ritz
//! pair's residual `|Φ V y - θ V y|_E` (with `|V y|_E = 1`) are exact, not estimated. A block
//! of up to 8 perturbations costs one sweep of the recursion over the recorded steps.

use crate::linalg::dense;

/// One Ritz value of the monodromy and its residual.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) struct Ritz {
    /// (re, im)
    pub mu: (f64, f64),
    /// `|Φ x - μ x|_E` of its unit Ritz vector `x`: for a normal Φ a multiplier lies within it
    pub residual: f64,
    /// `|Cᵀ x|²` for the columns `C` given to [`block_arnoldi`]: with those of
    /// [`crate::floquet::ResolvedModes`], the share of `x`'s energy in the modes the time step
    /// resolves
    pub resolved: f64,
}

impl Ritz {
    /// The Ritz value `ν²` of `A²` from that of `A` with the same vector `x`: `A² x - ν² x = (A +
    /// ν) f` for `f = A x - ν x`, whose E-norm is at most `(|ν| + 1) |f|_E` for an `A` that
    /// keeps the energy norm (the linearised conservative flow, to the gains that stability
    /// is about).
    pub fn squared(self) -> Ritz {
        let (re, im) = self.mu;
        Ritz { mu: (re * re - im * im, 2.0 * re * im), residual: (re.hypot(im) + 1.0) * self.residual, resolved: self.resolved }
    }
}

/// Basis vectors whose E-norm falls below this fraction of what they had before
/// orthogonalisation are dropped (the space is exhausted in that direction).
const DEPENDENT: f64 = 1e-10;

/// The Ritz pairs of `apply` (Φ on `m` column-major vectors of length `len`) on the block
/// Krylov space of the column-major `start` block (`start.len() / len` vectors): `steps`
/// applications of Φ to a block, fewer when the space is exhausted. `energy(z)` is `E z`.
/// The basis, its `E V` and the images are kept column-major, so that the orthogonalisation
/// and the Rayleigh-Ritz matrices are matrix products. `columns` (column-major, length `len`
/// each) give each Ritz vector's [`Ritz::resolved`].
pub(super) fn block_arnoldi(
    mut apply: impl FnMut(&[f64], usize) -> Vec<f64>,
    energy: impl Fn(&[f64]) -> Vec<f64>,
    start: &[f64],
    len: usize,
    steps: usize,
    columns: &[f64],
) -> Result<Vec<Ritz>, dense::DenseError> {
    let (mut basis, mut ebasis, mut images) = (Vec::new(), Vec::new(), Vec::new());
    let mut block = orthonormalise(start, len, &mut basis, &mut ebasis, &energy);
    for step in 0..steps {
        if block == 0 {
            break;
        }
        let first = basis.len() - block * len;
        let w = apply(&basis[first..], block);
        images.extend_from_slice(&w);
        if step + 1 == steps {
            break;
        }
        block = orthonormalise(&w, len, &mut basis, &mut ebasis, &energy);
    }
    // (a last block that was never applied has no image: leave it out)
    let d = images.len();
    rayleigh_ritz(&basis[..d], &ebasis[..d], &images, len, &energy, columns)
}

/// The Ritz pairs of the E-orthonormal `basis` (column-major, `E V` in `ebasis`) whose images
/// are `images`, with their exact residuals and their `|Cᵀ x|²` for the `columns` `C`.
fn rayleigh_ritz(
    basis: &[f64],
    ebasis: &[f64],
    images: &[f64],
    len: usize,
    energy: &impl Fn(&[f64]) -> Vec<f64>,
    columns: &[f64],
) -> Result<Vec<Ritz>, dense::DenseError> {
    let d = images.len() / len;
    if d == 0 {
        return Ok(Vec::new());
    }
    let h = dense::transpose_times(ebasis, images, len, d, d);
    // F = Φ V - V H is what V misses of each image; |F y|_E² = y* G y, G = Fᵀ E F
    let mut f = images.to_vec();
    dense::subtract_product(&mut f, basis, &h, len, d, d);
    let ef: Vec<f64> = f.chunks_exact(len).flat_map(energy).collect();
    let mut g = dense::transpose_times(&f, &ef, len, d, d);
    for j in 0..d {
        for i in 0..j {
            let x = 0.5 * (g[j * d + i] + g[i * d + j]);
            g[j * d + i] = x;
            g[i * d + j] = x;
        }
    }
    let (values, vectors) = dense::eigen(&h, d)?;
    // for every Ritz vector x = V y at once, as matrix products: |F y|_E² = y* G y = yᵣᵀ G yᵣ
    // + yᵢᵀ G yᵢ (G is symmetric), and Cᵀ x = (Vᵀ C)ᵀ y
    let (re, im): (Vec<f64>, Vec<f64>) = vectors.iter().copied().unzip();
    let (g_re, g_im) = (dense::transpose_times(&g, &re, d, d, d), dense::transpose_times(&g, &im, d, d, d));
    let r = columns.len() / len;
    let vc = dense::transpose_times(basis, columns, len, d, r);
    let (c_re, c_im) = (dense::transpose_times(&vc, &re, d, r, d), dense::transpose_times(&vc, &im, d, r, d));
    Ok(values
        .iter()
        .enumerate()
        .map(|(k, &mu)| {
            let (yr, yi, gr, gi) = (&re[k * d..(k + 1) * d], &im[k * d..(k + 1) * d], &g_re[k * d..(k + 1) * d], &g_im[k * d..(k + 1) * d]);
            let r2 = dot(yr, gr) + dot(yi, gi);
            let (cr, ci) = (&c_re[k * r..(k + 1) * r], &c_im[k * r..(k + 1) * r]);
            let resolved = dot(cr, cr) + dot(ci, ci);
            Ritz { mu, residual: r2.max(0.0).sqrt(), resolved }
        })
        .collect())
}

/// Appends the E-orthonormalised columns of `candidates` (column-major, length `len`) to
/// `basis` and their `E v` to `ebasis`, dropping dependent ones; returns how many were
/// appended. Against the basis: block classical Gram-Schmidt, three times (three products);
/// within the block: modified Gram-Schmidt, three times. The energy inner product is badly
/// conditioned (`K_0` against `M`), and with two passes what the basis kept of its E-
/// orthogonality set the Ritz residuals of a space that holds all of Φ: on the 20-element cc
/// NNM1 backbone their medians reached 1.8e-7 and 2.0e-7 at two orbits, 6.4e-10 and 6.2e-8
/// with three (a residual is what a multiplier is reported and trusted by).
fn orthonormalise(candidates: &[f64], len: usize, basis: &mut Vec<f64>, ebasis: &mut Vec<f64>, energy: &impl Fn(&[f64]) -> Vec<f64>) -> usize {
    let (m, d) = (candidates.len() / len, basis.len() / len);
    let before: Vec<f64> = candidates.chunks_exact(len).map(|c| dot(c, &energy(c)).sqrt()).collect();
    let mut x = candidates.to_vec();
    if d > 0 {
        for _ in 0..3 {
            let c = dense::transpose_times(ebasis, &x, len, d, m);
            dense::subtract_product(&mut x, basis, &c, len, d, m);
        }
    }
    let mut added = 0;
    for (v, before) in x.chunks_exact_mut(len).zip(before) {
        // a basis of the whole space is complete: what is left of a candidate is round-off,
        // which the energy norm's spread (K_0 against M) can lift above the dependence test
        if d + added == len {
            break;
        }
        if !(before > 0.0 && before.is_finite()) {
            continue;
        }
        for _ in 0..3 {
            for k in d..d + added {
                let c = dot(v, &ebasis[k * len..(k + 1) * len]);
                v.iter_mut().zip(&basis[k * len..(k + 1) * len]).for_each(|(x, y)| *x -= c * y);
            }
        }
        let ev = energy(v);
        let after = dot(v, &ev).sqrt();
        if !(after > DEPENDENT * before) {
            continue;
        }
        basis.extend(v.iter().map(|x| x / after));
        ebasis.extend(ev.iter().map(|x| x / after));
        added += 1;
    }
    added
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

#[cfg(test)]
mod tests {
    /// On a 12 x 12 matrix with known eigenvalues (a similarity of a block diagonal one: two
    /// outside the unit circle, the rest on it) the Ritz values of a space that holds all of it
    /// are the eigenvalues, with residuals at round-off, in a weighted inner product.
    #[test]
    fn ritz_values_of_an_exhausted_space_are_the_eigenvalues() {
        let n = 12;
        // block diagonal: rotations by angles k/3 and a real pair 1.3, 1/1.3
        let mut b = vec![0.0; n * n];
        for k in 0..5 {
            let (c, s) = ((k as f64 / 3.0 + 0.2).cos(), (k as f64 / 3.0 + 0.2).sin());
            let i = 2 * k;
            b[i * n + i] = c;
            b[(i + 1) * n + i] = s;
            b[i * n + i + 1] = -s;
            b[(i + 1) * n + i + 1] = c;
        }
        b[10 * n + 10] = 1.3;
        b[11 * n + 11] = 1.0 / 1.3;
        // A = S B S^{-1} with S = I + a strictly lower part (unit triangular, easy inverse)
        let s: Vec<f64> = (0..n * n)
            .map(|k| {
                if k % (n + 1) == 0 {
                    1.0
                } else if k / n < k % n {
                    0.1 * ((k * 13) % 7) as f64 / 7.0
                } else {
                    0.0
                }
            })
            .collect();
        let mul = |a: &[f64], x: &[f64]| (0..n).map(|i| (0..n).map(|j| a[j * n + i] * x[j]).sum()).collect::<Vec<f64>>();
        let solve_s = |y: &[f64]| {
            let mut x = y.to_vec();
            for i in 0..n {
                let sum: f64 = (0..i).map(|j| s[j * n + i] * x[j]).sum();
                x[i] -= sum;
            }
            x
        };
        let apply = |z: &[f64], m: usize| (0..m).flat_map(|j| mul(&s, &mul(&b, &solve_s(&z[j * n..(j + 1) * n])))).collect::<Vec<f64>>();
        let energy = |z: &[f64]| z.iter().enumerate().map(|(i, x)| (1.0 + i as f64) * x).collect::<Vec<f64>>();
        let start: Vec<f64> = (0..3 * n).map(|k| ((k * 7919) % 101) as f64 / 50.0 - 1.0).collect();
        let ritz = super::block_arnoldi(apply, energy, &start, n, 5, &[]).unwrap();
        assert_eq!(ritz.len(), n, "the space is exhausted at 12 vectors");
        let mut moduli: Vec<f64> = ritz.iter().map(|r| r.mu.0.hypot(r.mu.1)).collect();
        moduli.sort_by(f64::total_cmp);
        assert!((moduli[n - 1] - 1.3).abs() < 1e-12 && (moduli[0] - 1.0 / 1.3).abs() < 1e-12, "{moduli:?}");
        assert!(moduli[1..n - 1].iter().all(|m| (m - 1.0).abs() < 1e-12), "{moduli:?}");
        assert!(ritz.iter().all(|r| r.residual < 1e-12), "{ritz:?}");
    }
}

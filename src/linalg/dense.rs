//! Dense linear algebra behind one door: every faer call of lienm is in this file, on
//! column-major slices with explicit shapes, sequential (`Par::Seq`: on 2 cores the engine's
//! parallelism is chosen by the caller, never by a global default).

use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Mat, MatMut, MatRef, Par, Side};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DenseError {
    #[error("mass matrix is not positive definite")]
    NotPositiveDefinite,
    #[error("eigenvalue iteration did not converge")]
    NoConvergence,
}

fn view(a: &[f64], nrows: usize, ncols: usize) -> MatRef<'_, f64> {
    assert_eq!(a.len(), nrows * ncols, "slice length does not match {nrows}x{ncols}");
    MatRef::from_column_major_slice(a, nrows, ncols)
}

/// Symmetric-definite eigenproblem `K φ = λ M φ` (both `n x n`, column-major; K symmetrised).
/// Returns eigenvalues in nondecreasing order and M-orthonormal eigenvectors (column-major).
///
/// faer has no generalised symmetric solver (crate-notes.md): reduce with the Cholesky factor,
/// `C = L^{-1} K L^{-T}`, solve `C y = λ y`, and back-transform `φ = L^{-T} y`.
pub fn generalized_symmetric_eigen(k: &[f64], m: &[f64], n: usize) -> Result<(Vec<f64>, Vec<f64>), DenseError> {
    let mm = view(m, n, n).to_owned();
    let llt = mm.llt(Side::Lower).map_err(|_| DenseError::NotPositiveDefinite)?;
    let l = llt.L();
    let ks = Mat::from_fn(n, n, |i, j| 0.5 * (k[j * n + i] + k[i * n + j]));
    // X = L^{-1} K, then C = L^{-1} Xᵀ = L^{-1} K L^{-T} (K symmetric)
    let mut x = ks;
    solve_lower_triangular_in_place(l, x.as_mut(), Par::Seq);
    let mut c = x.transpose().to_owned();
    solve_lower_triangular_in_place(l, c.as_mut(), Par::Seq);
    let c = Mat::from_fn(n, n, |i, j| 0.5 * (c[(i, j)] + c[(j, i)]));
    let eig = c.self_adjoint_eigen(Side::Lower).map_err(|_| DenseError::NoConvergence)?;
    let vals: Vec<f64> = (0..n).map(|i| eig.S()[i]).collect();
    // φ = L^{-T} y: solve Lᵀ φ = y
    let mut y = eig.U().to_owned();
    faer::linalg::triangular_solve::solve_upper_triangular_in_place(l.transpose(), y.as_mut(), Par::Seq);
    let mut vecs = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            vecs[j * n + i] = y[(i, j)];
        }
    }
    Ok((vals, vecs))
}

/// Minimum-norm least-squares solution of `A x = b` (`A` is `nrows x ncols`), by thin SVD with
/// singular values below `rcond * s_max` treated as zero. This is the Moore-Penrose solve of the
/// paper's bordered systems (32), (34), whose ψ rows are rank deficient by one at a solution.
pub fn lstsq_min_norm(a: &[f64], nrows: usize, ncols: usize, b: &[f64], rcond: f64) -> Result<Vec<f64>, DenseError> {
    assert_eq!(b.len(), nrows);
    let av = view(a, nrows, ncols);
    let svd = av.thin_svd().map_err(|_| DenseError::NoConvergence)?;
    let (u, s, v) = (svd.U(), svd.S(), svd.V());
    let r = s.dim();
    let smax = (0..r).map(|i| s[i]).fold(0.0, f64::max);
    let mut x = vec![0.0; ncols];
    for k in 0..r {
        let sk = s[k];
        if sk <= rcond * smax || sk == 0.0 {
            continue;
        }
        let mut c = 0.0;
        for i in 0..nrows {
            c += u[(i, k)] * b[i];
        }
        c /= sk;
        for j in 0..ncols {
            x[j] += v[(j, k)] * c;
        }
    }
    Ok(x)
}

/// Solves the square system `A x = b` by LU with partial pivoting.
pub fn solve_square(a: &[f64], n: usize, b: &[f64]) -> Vec<f64> {
    solve_square_many(a, n, b, 1)
}

/// Solves `A X = B` for `m` right-hand sides (column-major), by one LU with partial pivoting
/// and blocked triangular solves (also `lienm bench`'s band-against-dense comparison).
pub fn solve_square_many(a: &[f64], n: usize, b: &[f64], m: usize) -> Vec<f64> {
    use faer::linalg::solvers::Solve;
    let lu = view(a, n, n).partial_piv_lu();
    let rhs = Mat::from_fn(n, m, |i, j| b[j * n + i]);
    let x = lu.solve(&rhs);
    let mut out = vec![0.0; n * m];
    for j in 0..m {
        for i in 0..n {
            out[j * n + i] = x[(i, j)];
        }
    }
    out
}

/// Eigenvalues `(re, im)` of a general square matrix.
pub fn eigenvalues(a: &[f64], n: usize) -> Result<Vec<(f64, f64)>, DenseError> {
    let ev = view(a, n, n).eigenvalues().map_err(|_| DenseError::NoConvergence)?;
    Ok(ev.into_iter().map(|z| (z.re, z.im)).collect())
}

/// Eigenvalues `(re, im)` of a general square matrix and its unit eigenvectors, column-major
/// `n x n` of `(re, im)`.
#[allow(clippy::type_complexity)]
pub fn eigen(a: &[f64], n: usize) -> Result<(Vec<(f64, f64)>, Vec<(f64, f64)>), DenseError> {
    let e = view(a, n, n).eigen().map_err(|_| DenseError::NoConvergence)?;
    let values = (0..n).map(|i| e.S()[i]).map(|z| (z.re, z.im)).collect();
    let u = e.U();
    let mut vectors = Vec::with_capacity(n * n);
    for j in 0..n {
        let s = (0..n).map(|i| u[(i, j)].re.powi(2) + u[(i, j)].im.powi(2)).sum::<f64>().sqrt();
        vectors.extend((0..n).map(|i| (u[(i, j)].re / s, u[(i, j)].im / s)));
    }
    Ok((values, vectors))
}

/// Eigenvalues of the `2n x 2n` matrix `phi` after the similarity `D phi D^{-1}`,
/// `D = blkdiag(L_aᵀ, L_bᵀ)` with `a = L_a L_aᵀ`, `b = L_b L_bᵀ` (both `n x n`, SPD; `a` is
/// symmetrised). See `floquet.rs` for why.
pub fn balanced_eigenvalues(phi: &[f64], n: usize, a: &[f64], b: &[f64]) -> Result<Vec<(f64, f64)>, DenseError> {
    let (c, _, _) = balanced(phi, n, a, b)?;
    let ev = c.eigenvalues().map_err(|_| DenseError::NoConvergence)?;
    Ok(ev.into_iter().map(|z| (z.re, z.im)).collect())
}

/// [`balanced_eigenvalues`] with the eigenvectors of `phi` (column-major `2n x 2n` of `(re,
/// im)`), each of unit `D`-norm: `|D x| = 1`, i.e. unit in the inner product `zᵀ blkdiag(a, b) z`.
#[allow(clippy::type_complexity)]
pub fn balanced_eigen(phi: &[f64], n: usize, a: &[f64], b: &[f64]) -> Result<(Vec<(f64, f64)>, Vec<(f64, f64)>), DenseError> {
    let (c, la, lb) = balanced(phi, n, a, b)?;
    let nn = 2 * n;
    let e = c.eigen().map_err(|_| DenseError::NoConvergence)?;
    let values = (0..nn).map(|i| e.S()[i]).map(|z| (z.re, z.im)).collect();
    // x = D^{-1} y for unit y: the real and imaginary parts as 2 right-hand sides per vector
    let u = e.U();
    let norms: Vec<f64> = (0..nn).map(|j| (0..nn).map(|k| u[(k, j)].re.powi(2) + u[(k, j)].im.powi(2)).sum::<f64>().sqrt()).collect();
    let mut y = Mat::<f64>::from_fn(nn, 2 * nn, |i, j| {
        let z = u[(i, j / 2)];
        if j % 2 == 0 { z.re / norms[j / 2] } else { z.im / norms[j / 2] }
    });
    {
        let (top, bot) = y.as_mut().split_at_row_mut(n);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(la.transpose(), top, Par::Seq);
        faer::linalg::triangular_solve::solve_upper_triangular_in_place(lb.transpose(), bot, Par::Seq);
    }
    let vectors = (0..nn).flat_map(|j| (0..nn).map(move |i| (i, j))).map(|(i, j)| (y[(i, 2 * j)], y[(i, 2 * j + 1)])).collect();
    Ok((values, vectors))
}

/// `D phi D^{-1}` of [`balanced_eigenvalues`], with the Cholesky factors `L_a`, `L_b`.
#[allow(clippy::type_complexity)]
fn balanced(phi: &[f64], n: usize, a: &[f64], b: &[f64]) -> Result<(Mat<f64>, Mat<f64>, Mat<f64>), DenseError> {
    let sym = |m: &[f64]| Mat::from_fn(n, n, |i, j| 0.5 * (m[j * n + i] + m[i * n + j]));
    let la = sym(a).llt(Side::Lower).map_err(|_| DenseError::NotPositiveDefinite)?.L().to_owned();
    let lb = sym(b).llt(Side::Lower).map_err(|_| DenseError::NotPositiveDefinite)?.L().to_owned();
    let nn = 2 * n;
    let p = view(phi, nn, nn);
    // X = phi D^{-1}: solve X D = phi column-blockwise, i.e. D^T X^T = phi^T
    let mut xt = p.transpose().to_owned();
    {
        let (top, bot) = xt.as_mut().split_at_row_mut(n);
        // D^T = blkdiag(L_a, L_b) lower triangular
        solve_lower_triangular_in_place(la.as_ref(), top, Par::Seq);
        solve_lower_triangular_in_place(lb.as_ref(), bot, Par::Seq);
    }
    let x = xt.transpose().to_owned();
    // D X: top rows by L_aᵀ, bottom rows by L_bᵀ
    let top = la.transpose() * x.as_ref().subrows(0, n);
    let bot = lb.transpose() * x.as_ref().subrows(n, n);
    let mut c = Mat::<f64>::zeros(nn, nn);
    c.as_mut().subrows_mut(0, n).copy_from(&top);
    c.as_mut().subrows_mut(n, n).copy_from(&bot);
    Ok((c, la, lb))
}

/// `Aᵀ B` (`ka x kb`, column-major) of the column-major `len x ka` and `len x kb` matrices.
pub fn transpose_times(a: &[f64], b: &[f64], len: usize, ka: usize, kb: usize) -> Vec<f64> {
    let mut out = vec![0.0; ka * kb];
    faer::linalg::matmul::matmul(
        MatMut::from_column_major_slice_mut(&mut out, ka, kb),
        faer::Accum::Replace,
        view(a, len, ka).transpose(),
        view(b, len, kb),
        1.0,
        Par::Seq,
    );
    out
}

/// `C -= A B` in place: `C` is `len x m`, `A` `len x k`, `B` `k x m`, all column-major.
pub fn subtract_product(c: &mut [f64], a: &[f64], b: &[f64], len: usize, k: usize, m: usize) {
    assert_eq!(c.len(), len * m, "slice length does not match {len}x{m}");
    faer::linalg::matmul::matmul(MatMut::from_column_major_slice_mut(c, len, m), faer::Accum::Add, view(a, len, k), view(b, k, m), -1.0, Par::Seq);
}

/// `A B` of two `n x n` column-major matrices.
pub fn matmul_square(a: &[f64], b: &[f64], n: usize) -> Vec<f64> {
    let mut c = Mat::<f64>::zeros(n, n);
    faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Replace, view(a, n, n), view(b, n, n), 1.0, Par::Seq);
    let mut out = vec![0.0; n * n];
    for j in 0..n {
        for i in 0..n {
            out[j * n + i] = c[(i, j)];
        }
    }
    out
}

/// One dense `n x n` product `C = A B` on one thread (for `lienm bench`'s attainable rate).
pub fn gemm_square(n: usize) -> f64 {
    let a = Mat::<f64>::from_fn(n, n, |i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
    let b = Mat::<f64>::from_fn(n, n, |i, j| ((i * 5 + j) % 13) as f64 - 6.0);
    let mut c = Mat::<f64>::zeros(n, n);
    faer::linalg::matmul::matmul(c.as_mut(), faer::Accum::Replace, a.as_ref(), b.as_ref(), 1.0, Par::Seq);
    c[(n / 2, n / 3)]
}

/// A factored `nrows x ncols` matrix (`nrows ≥ ncols`, full column rank) for repeated
/// least-squares solves: Householder QR once, then `R^{-1} Qᵀ b` per right-hand side.
pub struct LeastSquares {
    qr: faer::linalg::solvers::Qr<f64>,
    nrows: usize,
    ncols: usize,
}

impl LeastSquares {
    pub fn new(a: &[f64], nrows: usize, ncols: usize) -> Self {
        LeastSquares { qr: view(a, nrows, ncols).qr(), nrows, ncols }
    }

    /// The least-squares solution of `A x = b`.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        use faer::linalg::solvers::SolveLstsq;
        assert_eq!(b.len(), self.nrows);
        let x = self.qr.solve_lstsq(view(b, self.nrows, 1));
        (0..self.ncols).map(|i| x[(i, 0)]).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn generalized_eigen_of_two_masses() {
        // K = [[2,-1],[-1,2]], M = diag(1, 2): det(K - λM) = 2λ² - 6λ + 3 = 0
        let k = [2.0, -1.0, -1.0, 2.0];
        let m = [1.0, 0.0, 0.0, 2.0];
        let (vals, vecs) = generalized_symmetric_eigen(&k, &m, 2).unwrap();
        let disc = (36.0f64 - 24.0).sqrt();
        assert!((vals[0] - (6.0 - disc) / 4.0).abs() < 1e-14);
        assert!((vals[1] - (6.0 + disc) / 4.0).abs() < 1e-14);
        // M-orthonormal
        let p0 = [vecs[0], vecs[1]];
        assert!((p0[0] * p0[0] + 2.0 * p0[1] * p0[1] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn least_squares_handles_rank_deficiency() {
        // two identical columns: min-norm solution splits equally
        let a = [1.0, 1.0, 1.0, 1.0]; // 2x2, columns (1,1) and (1,1)
        let x = lstsq_min_norm(&a, 2, 2, &[2.0, 2.0], 1e-12).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-14 && (x[1] - 1.0).abs() < 1e-14);
    }

    #[test]
    fn eigenvalues_of_a_rotation_lie_on_the_unit_circle() {
        let (s, c) = 0.3f64.sin_cos();
        let ev = eigenvalues(&[c, s, -s, c], 2).unwrap();
        for (re, im) in ev {
            assert!(((re * re + im * im).sqrt() - 1.0).abs() < 1e-14);
        }
    }
}

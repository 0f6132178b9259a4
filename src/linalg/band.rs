//! Banded matrices and their LU factorisation with partial pivoting.
//!
//! Every matrix of a beam (mass, tangent stiffness, gyroscopic, the integrator's iteration
//! matrix) couples only neighbouring nodes: with 3 dofs per node it is block tridiagonal, i.e.
//! banded with kl = ku = 5. faer has no banded solver, so this module provides one (the
//! algorithm of LAPACK's `gbtf2`/`gbtrs`, written from the textbook description). Factoring costs
//! O(n kl (kl + ku)) and a solve O(n (2 kl + ku)) per right-hand side, against O(n³) and O(n²)
//! dense: for the 30-element beam (n = 87, 88 right-hand sides per step) that is the difference
//! between ~1 ms and ~50 µs per step.

/// A square banded matrix in column-major band storage: `A(i, j)` for
/// `j - ku <= i <= j + kl` is stored at `data[j * ld + ku + i - j]`, `ld = kl + ku + 1`.
#[derive(Clone, Debug, PartialEq)]
pub struct BandMatrix {
    n: usize,
    kl: usize,
    ku: usize,
    data: Vec<f64>,
}

impl BandMatrix {
    pub fn zeros(n: usize, kl: usize, ku: usize) -> Self {
        BandMatrix { n, kl, ku, data: vec![0.0; n * (kl + ku + 1)] }
    }

    pub fn n(&self) -> usize {
        self.n
    }

    pub fn kl(&self) -> usize {
        self.kl
    }

    pub fn ku(&self) -> usize {
        self.ku
    }

    #[inline]
    fn ld(&self) -> usize {
        self.kl + self.ku + 1
    }

    /// The band storage and its leading dimension: `A(i, j)` at `j * ld + ku + i - j`.
    #[inline]
    pub(crate) fn storage(&self) -> (&[f64], usize) {
        (&self.data, self.ld())
    }

    /// The band storage to write, in the layout of [`Self::storage`].
    #[inline]
    pub(crate) fn storage_mut(&mut self) -> &mut [f64] {
        &mut self.data
    }

    #[inline]
    pub fn in_band(&self, i: usize, j: usize) -> bool {
        i + self.ku >= j && i <= j + self.kl
    }

    pub fn set_zero(&mut self) {
        self.data.fill(0.0);
    }

    #[inline]
    pub fn get(&self, i: usize, j: usize) -> f64 {
        if self.in_band(i, j) { self.data[j * self.ld() + self.ku + i - j] } else { 0.0 }
    }

    /// Adds `v` to `A(i, j)`.
    ///
    /// # Panics
    /// If `(i, j)` lies outside the band: the band was sized from the dof map, so this is a bug.
    #[inline]
    #[track_caller]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        assert!(self.in_band(i, j), "entry ({i}, {j}) outside band kl={} ku={}", self.kl, self.ku);
        let ld = self.ld();
        self.data[j * ld + self.ku + i - j] += v;
    }

    /// `self = a * x + b * y` for matrices of the same shape and band.
    #[track_caller]
    pub fn set_lincomb(&mut self, a: f64, x: &BandMatrix, b: f64, y: &BandMatrix) {
        assert!(x.n == self.n && y.n == self.n && x.kl == self.kl && y.kl == self.kl && x.ku == self.ku && y.ku == self.ku);
        for ((s, xv), yv) in self.data.iter_mut().zip(&x.data).zip(&y.data) {
            *s = a * xv + b * yv;
        }
    }

    /// `self += a * x` (same shape and band).
    #[track_caller]
    pub fn add_scaled(&mut self, a: f64, x: &BandMatrix) {
        assert!(x.n == self.n && x.kl == self.kl && x.ku == self.ku);
        for (s, xv) in self.data.iter_mut().zip(&x.data) {
            *s += a * xv;
        }
    }

    /// `y += alpha * A x`.
    #[track_caller]
    pub fn mul_vec_add(&self, alpha: f64, x: &[f64], y: &mut [f64]) {
        assert!(x.len() == self.n && y.len() == self.n);
        let ld = self.ld();
        for (j, xj) in x.iter().enumerate() {
            let xj = alpha * xj;
            if xj == 0.0 {
                continue;
            }
            let i0 = j.saturating_sub(self.ku);
            let i1 = (j + self.kl).min(self.n - 1);
            let col = &self.data[j * ld + self.ku + i0 - j..=j * ld + self.ku + i1 - j];
            for (yi, a) in y[i0..=i1].iter_mut().zip(col) {
                *yi += a * xj;
            }
        }
    }

    /// `y += alpha * Aᵀ x`.
    #[track_caller]
    pub fn mul_t_vec_add(&self, alpha: f64, x: &[f64], y: &mut [f64]) {
        assert!(x.len() == self.n && y.len() == self.n);
        let ld = self.ld();
        for j in 0..self.n {
            let i0 = j.saturating_sub(self.ku);
            let i1 = (j + self.kl).min(self.n - 1);
            let col = &self.data[j * ld..(j + 1) * ld];
            let mut s = 0.0;
            for i in i0..=i1 {
                s += col[self.ku + i - j] * x[i];
            }
            y[j] += alpha * s;
        }
    }

    /// `y += alpha * A x` for one chunk of `L` columns ([`LANES`], or 1 for a single
    /// direction): `x[i]` holds row i of the chunk. Each row is accumulated in registers and
    /// stored once. The sensitivity recursion multiplies the packed rows instead
    /// ([`super::PackedRows::mul_lanes_add`]); this is the reference its tests compare with.
    #[cfg(test)]
    #[track_caller]
    pub(crate) fn mul_lanes_add<const L: usize>(&self, alpha: f64, x: &[[f64; L]], y: &mut [[f64; L]]) {
        assert!(x.len() == self.n && y.len() == self.n);
        let ld = self.ld();
        for (i, yi) in y.iter_mut().enumerate() {
            let k0 = i.saturating_sub(self.kl);
            let k1 = (i + self.ku).min(self.n - 1);
            let mut acc = [0.0; L];
            for (k, xk) in x.iter().enumerate().take(k1 + 1).skip(k0) {
                let a = self.data[k * ld + self.ku + i - k];
                // structural zeros of the band (C_t of a lumped mass is block diagonal, K_t
                // block tridiagonal): the same pattern in every chunk, so the branch predicts
                if a == 0.0 {
                    continue;
                }
                for l in 0..L {
                    acc[l] += a * xk[l];
                }
            }
            for l in 0..L {
                yi[l] += alpha * acc[l];
            }
        }
    }

    /// Stored entries that are not zero.
    pub fn nonzeros(&self) -> usize {
        self.data.iter().filter(|v| **v != 0.0).count()
    }

    /// `self = other` without allocating (same shape).
    #[track_caller]
    pub fn copy_from(&mut self, other: &BandMatrix) {
        assert!(self.n == other.n && self.kl == other.kl && self.ku == other.ku);
        self.data.copy_from_slice(&other.data);
    }

    /// Dense copy, column-major.
    pub fn to_dense(&self) -> Vec<f64> {
        let n = self.n;
        let mut d = vec![0.0; n * n];
        for j in 0..n {
            for i in j.saturating_sub(self.ku)..=(j + self.kl).min(n.saturating_sub(1)) {
                d[j * n + i] = self.get(i, j);
            }
        }
        d
    }
}

/// Error of a factorisation: the pivot of column `col` vanished.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("matrix is singular: zero pivot in column {col}")]
pub struct SingularMatrix {
    pub col: usize,
}

/// LU factors of a band matrix, `P A = L U`, U with bandwidth kl + ku. Owns its workspace so
/// that refactoring every time step allocates nothing.
#[derive(Clone, Debug)]
pub struct BandLu {
    n: usize,
    kl: usize,
    ku: usize,
    ab: Vec<f64>,
    ipiv: Vec<usize>,
}

impl BandLu {
    pub fn new(n: usize, kl: usize, ku: usize) -> Self {
        BandLu { n, kl, ku, ab: vec![0.0; n * (2 * kl + ku + 1)], ipiv: vec![0; n] }
    }

    #[inline]
    fn ld(&self) -> usize {
        2 * self.kl + self.ku + 1
    }

    pub fn n(&self) -> usize {
        self.n
    }

    pub fn kl(&self) -> usize {
        self.kl
    }

    pub fn ku(&self) -> usize {
        self.ku
    }

    /// The factors' band storage and its leading dimension: `L(j + r, j)` at `j * ld + kl + ku
    /// + r`, `U(j, j + d)` at `(j + d) * ld + kl + ku - d`.
    #[inline]
    pub(crate) fn storage(&self) -> (&[f64], usize) {
        (&self.ab, self.ld())
    }

    /// The row interchanged with row `j` at elimination step `j`.
    pub fn pivot(&self, j: usize) -> usize {
        self.ipiv[j]
    }

    /// Factors `a` (same shape as this workspace) in place of the previous factors.
    #[track_caller]
    pub fn factor(&mut self, a: &BandMatrix) -> Result<(), SingularMatrix> {
        assert!(a.n == self.n && a.kl == self.kl && a.ku == self.ku, "band shape mismatch");
        let (n, kl, ku) = (self.n, self.kl, self.ku);
        let kv = kl + ku;
        let ld = self.ld();
        let lda = a.ld();
        // copy A into rows kl.. of the factor storage; rows 0..kl hold the fill-in of U
        for j in 0..n {
            let dst = &mut self.ab[j * ld..(j + 1) * ld];
            dst[..kl].fill(0.0);
            dst[kl..].copy_from_slice(&a.data[j * lda..(j + 1) * lda]);
        }
        let ab = &mut self.ab;
        // A(i, c) is at c * ld + kv + i - c: a column's entries are contiguous, so the pivot
        // search, the scaling and each column's update run over slices
        let idx = |i: usize, c: usize| c * ld + kv + i - c;
        let mut ju = 0usize;
        for j in 0..n {
            let km = kl.min(n - 1 - j);
            let diag = idx(j, j);
            let mut jp = 0;
            let mut best = ab[diag].abs();
            for (r, v) in ab[diag + 1..=diag + km].iter().enumerate() {
                if v.abs() > best {
                    best = v.abs();
                    jp = r + 1;
                }
            }
            self.ipiv[j] = j + jp;
            if best == 0.0 || !best.is_finite() {
                return Err(SingularMatrix { col: j });
            }
            ju = ju.max((j + ku + jp).min(n - 1));
            if jp != 0 {
                for c in j..=ju {
                    ab.swap(idx(j, c), idx(j + jp, c));
                }
            }
            if km > 0 {
                let inv = 1.0 / ab[diag];
                for l in &mut ab[diag + 1..=diag + km] {
                    *l *= inv;
                }
                // columns j + 1..=ju lie after column j in the storage
                let (head, tail) = ab.split_at_mut((j + 1) * ld);
                let lower = &head[diag + 1..=diag + km];
                for c in (j + 1)..=ju {
                    let at = idx(j, c) - (j + 1) * ld;
                    let (ajc, below) = tail[at..=at + km].split_first_mut().expect("a column below the pivot row");
                    let ajc = *ajc;
                    if ajc != 0.0 {
                        for (b, l) in below.iter_mut().zip(lower) {
                            *b -= l * ajc;
                        }
                    }
                }
            }
        }
        Ok(())
    }

    /// Solves `A x = b` in place.
    #[track_caller]
    pub fn solve_in_place(&self, b: &mut [f64]) {
        assert!(b.len() == self.n);
        let (n, kl) = (self.n, self.kl);
        let kv = kl + self.ku;
        let ld = self.ld();
        let ab = &self.ab;
        for j in 0..n {
            let l = self.ipiv[j];
            if l != j {
                b.swap(l, j);
            }
            let bj = b[j];
            if bj != 0.0 {
                let km = kl.min(n - 1 - j);
                let col = &ab[j * ld + kv..];
                for r in 1..=km {
                    b[j + r] -= col[r] * bj;
                }
            }
        }
        for j in (0..n).rev() {
            let col = &ab[j * ld..(j + 1) * ld];
            b[j] /= col[kv];
            let bj = b[j];
            if bj != 0.0 {
                let i0 = j.saturating_sub(kv);
                for i in i0..j {
                    b[i] -= col[kv + i - j] * bj;
                }
            }
        }
    }

    /// `self = other` without allocating (same shape).
    #[track_caller]
    pub fn copy_from(&mut self, other: &BandLu) {
        assert!(self.n == other.n && self.kl == other.kl && self.ku == other.ku);
        self.ab.copy_from_slice(&other.ab);
        self.ipiv.copy_from_slice(&other.ipiv);
    }

    /// Entries of L (below the diagonal) and U that are not zero: what a solve applies.
    pub fn nonzeros(&self) -> usize {
        self.ab.iter().filter(|v| **v != 0.0).count()
    }

    /// Solves `A X = B` in place for one chunk of `L` columns (`b[i]`: row i).
    #[inline(always)]
    #[track_caller]
    pub fn solve_lanes_in_place<const L: usize>(&self, b: &mut [[f64; L]]) {
        assert!(b.len() == self.n);
        let (n, kl) = (self.n, self.kl);
        let kv = kl + self.ku;
        let ld = self.ld();
        let ab = &self.ab;
        for j in 0..n {
            let l = self.ipiv[j];
            if l != j {
                b.swap(l, j);
            }
            let bj = b[j];
            let km = kl.min(n - 1 - j);
            for r in 1..=km {
                let f = ab[j * ld + kv + r];
                if f == 0.0 {
                    continue;
                }
                let br = &mut b[j + r];
                for c in 0..L {
                    br[c] -= f * bj[c];
                }
            }
        }
        for j in (0..n).rev() {
            let col = &ab[j * ld..(j + 1) * ld];
            // b[j] = (b[j] - Σ_{i>j} U(j,i) b[i]) / U(j,j): row-oriented, accumulated in
            // registers, the farthest term first (so that the sum waits for b[j + 1], just
            // solved, only at its end)
            let mut acc = b[j];
            for i in ((j + 1)..=(j + kv).min(n - 1)).rev() {
                let u = ab[i * ld + kv + j - i];
                if u == 0.0 {
                    continue;
                }
                for (a, x) in acc.iter_mut().zip(&b[i]) {
                    *a -= u * x;
                }
            }
            let inv = 1.0 / col[kv];
            for a in acc.iter_mut() {
                *a *= inv;
            }
            b[j] = acc;
        }
    }

    /// Solves `A X = B` in place for a column-major `n x m` block.
    pub fn solve_many_in_place(&self, b: &mut [f64], m: usize) {
        assert!(b.len() == self.n * m);
        for c in b.chunks_exact_mut(self.n) {
            self.solve_in_place(c);
        }
    }
}

/// Columns processed together by the `*_lanes` kernels: one chunk of the sensitivity block
/// (8 doubles: one AVX-512 or two AVX2 registers; the fixed width lets the compiler keep a
/// row of the chunk in registers).
pub const LANES: usize = 8;

/// One row of a chunk of [`LANES`] columns.
pub type Lanes = [f64; LANES];

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    #[test]
    fn lu_solves_random_band_systems_with_pivoting() {
        let mut seed = 7;
        for &(n, kl, ku) in &[(1, 0, 0), (2, 1, 1), (7, 2, 3), (30, 5, 5), (87, 5, 5), (40, 1, 4)] {
            let mut a = BandMatrix::zeros(n, kl, ku);
            for j in 0..n {
                for i in j.saturating_sub(ku)..=(j + kl).min(n - 1) {
                    // weak diagonal: pivoting is needed
                    a.add(i, j, lcg(&mut seed) + if i == j { 0.01 } else { 0.0 });
                }
            }
            let x: Vec<f64> = (0..n).map(|_| lcg(&mut seed)).collect();
            let mut b = vec![0.0; n];
            a.mul_vec_add(1.0, &x, &mut b);
            let mut lu = BandLu::new(n, kl, ku);
            lu.factor(&a).unwrap();
            lu.solve_in_place(&mut b);
            let err = x.iter().zip(&b).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
            assert!(err < 1e-9, "n={n} kl={kl} ku={ku}: err {err}");
            // transpose product agrees with the dense copy
            let d = a.to_dense();
            let mut y = vec![0.0; n];
            a.mul_t_vec_add(1.0, &x, &mut y);
            for j in 0..n {
                let s: f64 = (0..n).map(|i| d[j * n + i] * x[i]).sum();
                assert!((s - y[j]).abs() < 1e-12);
            }
        }
    }

    /// The chunk kernels of the sensitivity recursion equal the column-at-a-time ones.
    #[test]
    fn chunk_product_and_solve_equal_the_column_versions() {
        let mut seed = 11;
        let (n, kl, ku) = (40, 5, 5);
        let mut a = BandMatrix::zeros(n, kl, ku);
        for j in 0..n {
            for i in j.saturating_sub(ku)..=(j + kl).min(n - 1) {
                a.add(i, j, lcg(&mut seed) + if i == j { 0.01 } else { 0.0 });
            }
        }
        let mut lu = BandLu::new(n, kl, ku);
        lu.factor(&a).unwrap();
        // X column-major (n x LANES) and the same chunk by rows
        let x: Vec<f64> = (0..n * LANES).map(|_| lcg(&mut seed)).collect();
        let chunk: Vec<Lanes> = (0..n).map(|i| std::array::from_fn(|l| x[l * n + i])).collect();
        let mut y = chunk.clone();
        a.mul_lanes_add(0.7, &chunk, &mut y);
        lu.solve_lanes_in_place(&mut y);
        for l in 0..LANES {
            let mut col = x[l * n..(l + 1) * n].to_vec();
            a.mul_vec_add(0.7, &x[l * n..(l + 1) * n], &mut col);
            lu.solve_in_place(&mut col);
            for i in 0..n {
                assert!((col[i] - y[i][l]).abs() < 1e-12 * (1.0 + col[i].abs()));
            }
        }
    }

    #[test]
    fn singular_matrix_is_reported_not_panicked() {
        let a = BandMatrix::zeros(4, 1, 1);
        let mut lu = BandLu::new(4, 1, 1);
        assert_eq!(lu.factor(&a), Err(SingularMatrix { col: 0 }));
    }
}

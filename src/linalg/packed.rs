//! A band matrix and band LU factors packed to their nonzeros, for the sensitivity recursion
//! (`integrate::sensitivity`), which applies one step's matrices to every column of a Newton
//! iteration and, matrix-free, to every direction over a recording of the whole period.
//!
//! Band storage keeps `kl + ku + 1` entries per column (and `2 kl + ku + 1` for the factors,
//! room for partial pivoting's fill), of which a beam's matrices use less: a block tridiagonal
//! `K_t` with 3 dofs per node leaves 2 of the 11 of each row zero, a lumped `C_t` 8, and the
//! factors of a matrix that needed no row interchange keep `A`'s upper band, half of what the
//! storage allows. Packed, each row (or column of `L`) holds its entries from its first to its
//! last nonzero, contiguously: no zero is tested for in the loops, and nothing outside the
//! ranges is read, about a quarter less of each step's linearisation (which the matrix-free
//! directions stream from memory at every step; the storage keeps the band's size, so that
//! packing writes in place). The products and sums are those of the band kernels, in the same
//! order, so every result has the same bits.

use super::band::{BandLu, BandMatrix};

/// The rows of a [`BandMatrix`], each from its first to its last nonzero entry.
#[derive(Clone, Debug, Default)]
pub struct PackedRows {
    /// per row, its first column (the row's own index for a row of zeros)
    first: Vec<u32>,
    /// per row, where its entries start in `values`; one more for the end
    start: Vec<u32>,
    values: Vec<f64>,
}

impl PackedRows {
    /// Packs `a`, reusing the storage of an earlier packing (no allocation for matrices of the
    /// same shape).
    pub fn pack(&mut self, a: &BandMatrix) {
        let (n, kl, ku) = (a.n(), a.kl(), a.ku());
        let (data, ld) = a.storage();
        // `values` keeps the band's size, so that packing writes in place; `start[n]` ends it
        self.first.resize(n, 0);
        self.start.resize(n + 1, 0);
        self.values.resize(n * ld, 0.0);
        let mut end = 0;
        let stride = ld - 1;
        for i in 0..n {
            let (k0, k1) = (i.saturating_sub(kl), (i + ku).min(n - 1));
            // A(i, k) at k (ld - 1) + ku + i: along a row, a stride of ld - 1
            let at = |k: usize| data[k * stride + ku + i];
            self.start[i] = end as u32;
            let mut lo = k0;
            while lo <= k1 && at(lo) == 0.0 {
                lo += 1;
            }
            if lo > k1 {
                self.first[i] = i as u32;
                continue;
            }
            let mut hi = k1;
            while at(hi) == 0.0 {
                hi -= 1;
            }
            self.first[i] = lo as u32;
            let (mut p, out) = (lo * stride + ku + i, &mut self.values[end..end + hi - lo + 1]);
            for v in out {
                *v = data[p];
                p += stride;
            }
            end += hi - lo + 1;
        }
        self.start[n] = end as u32;
    }

    /// `self = other` (no allocation once the storage is as large).
    pub fn copy_from(&mut self, other: &PackedRows) {
        self.first.clone_from(&other.first);
        self.start.clone_from(&other.start);
        let used = other.start.last().map_or(0, |e| *e as usize);
        self.values.resize(other.values.len(), 0.0);
        self.values[..used].copy_from_slice(&other.values[..used]);
    }

    /// `y += alpha * A x` for one chunk of `L` columns (`x[i]`: row i of the chunk), each row
    /// accumulated in registers from +0 and stored once. The zeros inside a row's range are
    /// multiplied: a sum from +0 takes the same bits with or without them.
    #[inline(always)]
    pub fn mul_lanes_add<const L: usize>(&self, alpha: f64, x: &[[f64; L]], y: &mut [[f64; L]]) {
        assert!(x.len() == y.len() && self.first.len() == y.len());
        for (i, yi) in y.iter_mut().enumerate() {
            let row = &self.values[self.start[i] as usize..self.start[i + 1] as usize];
            if row.is_empty() {
                continue;
            }
            let first = self.first[i] as usize;
            let mut acc = [0.0; L];
            for (a, xk) in row.iter().zip(&x[first..first + row.len()]) {
                for l in 0..L {
                    acc[l] += a * xk[l];
                }
            }
            for l in 0..L {
                yi[l] += alpha * acc[l];
            }
        }
    }
}

/// The factors `P A = L U` of a [`BandLu`], each column of `L` and each row of `U` up to its
/// last nonzero.
#[derive(Clone, Debug, Default)]
pub struct PackedLu {
    /// the row interchanged with row j at step j
    ipiv: Vec<u32>,
    /// column j of L below the diagonal, `L(j + 1.., j)`: `lower[lower_start[j]..lower_start[j + 1]]`
    lower: Vec<f64>,
    lower_start: Vec<u32>,
    /// row j of U right of the diagonal, `U(j, j + 1..)`
    upper: Vec<f64>,
    upper_start: Vec<u32>,
    /// `1 / U(j, j)`
    inv_diag: Vec<f64>,
}

impl PackedLu {
    /// Packs the factors of `lu`, reusing the storage of an earlier packing.
    pub fn pack(&mut self, lu: &BandLu) {
        let (n, kl) = (lu.n(), lu.kl());
        let kv = kl + lu.ku();
        let (ab, ld) = lu.storage();
        // the entries keep the storage's size, so that packing writes in place; the last start
        // ends them
        self.ipiv.resize(n, 0);
        self.lower.resize(n * kl, 0.0);
        self.lower_start.resize(n + 1, 0);
        self.upper.resize(n * kv, 0.0);
        self.upper_start.resize(n + 1, 0);
        self.inv_diag.resize(n, 0.0);
        let nonzero = |entries: &[f64]| entries.len() - entries.iter().rev().take_while(|v| **v == 0.0).count();
        let (mut lower_end, mut upper_end) = (0, 0);
        for j in 0..n {
            self.ipiv[j] = lu.pivot(j) as u32;
            let diag = j * ld + kv;
            let column = &ab[diag + 1..diag + 1 + kl.min(n - 1 - j)];
            let below = nonzero(column);
            self.lower_start[j] = lower_end as u32;
            self.lower[lower_end..lower_end + below].copy_from_slice(&column[..below]);
            lower_end += below;
            // U(j, j + d) at diag + d (ld - 1)
            let at = |d: usize| ab[diag + d * (ld - 1)];
            let right = (1..=kv.min(n - 1 - j)).rev().find(|&d| at(d) != 0.0).unwrap_or(0);
            self.upper_start[j] = upper_end as u32;
            for (d, u) in self.upper[upper_end..upper_end + right].iter_mut().enumerate() {
                *u = at(d + 1);
            }
            upper_end += right;
            self.inv_diag[j] = 1.0 / ab[diag];
        }
        self.lower_start[n] = lower_end as u32;
        self.upper_start[n] = upper_end as u32;
    }

    /// `self = other` (no allocation once the storage is as large).
    pub fn copy_from(&mut self, other: &PackedLu) {
        let used = |starts: &[u32]| starts.last().map_or(0, |e| *e as usize);
        self.ipiv.clone_from(&other.ipiv);
        self.lower_start.clone_from(&other.lower_start);
        self.upper_start.clone_from(&other.upper_start);
        self.inv_diag.clone_from(&other.inv_diag);
        self.lower.resize(other.lower.len(), 0.0);
        self.upper.resize(other.upper.len(), 0.0);
        let (lo, up) = (used(&other.lower_start), used(&other.upper_start));
        self.lower[..lo].copy_from_slice(&other.lower[..lo]);
        self.upper[..up].copy_from_slice(&other.upper[..up]);
    }

    /// Solves `A X = B` in place for one chunk of `L` columns (`b[i]`: row i), as
    /// [`BandLu::solve_lanes_in_place`] does, with the same bits.
    #[inline(always)]
    pub fn solve_lanes_in_place<const L: usize>(&self, b: &mut [[f64; L]]) {
        let n = b.len();
        assert!(self.inv_diag.len() == n);
        // Each solve is a chain from row to row; the row just finished stays in registers
        // (`cur`) instead of going through memory, the updates of every row in their order.
        let mut cur = b.first().copied().unwrap_or([0.0; L]);
        for j in 0..n {
            let l = self.ipiv[j] as usize;
            if l != j {
                b[j] = cur;
                b.swap(l, j);
                cur = b[j];
            }
            b[j] = cur;
            let column = &self.lower[self.lower_start[j] as usize..self.lower_start[j + 1] as usize];
            let rest = &mut b[j + 1..];
            let mut next = rest.first().copied().unwrap_or([0.0; L]);
            if let Some((f1, far)) = column.split_first() {
                // (the zeros of L inside its reach are skipped, as the band kernel does)
                if *f1 != 0.0 {
                    for c in 0..L {
                        next[c] -= f1 * cur[c];
                    }
                }
                for (f, br) in far.iter().zip(rest[1..].iter_mut()) {
                    if *f == 0.0 {
                        continue;
                    }
                    for c in 0..L {
                        br[c] -= f * cur[c];
                    }
                }
            }
            cur = next;
        }
        // x_{j+1}, just solved, for row j; its term comes last, so that the rest of the row's
        // sum does not wait for it (the farthest term first, as the band kernel sums)
        let mut next = [0.0; L];
        for j in (0..n).rev() {
            // b[j] = (b[j] - Σ_{i>j} U(j,i) b[i]) / U(j,j): row-oriented, accumulated in registers
            let row = &self.upper[self.upper_start[j] as usize..self.upper_start[j + 1] as usize];
            let (head, after) = b.split_at_mut(j + 1);
            let mut acc = head[j];
            if let Some((u1, far)) = row.split_first() {
                for (u, x) in far.iter().zip(&after[1..]).rev() {
                    for c in 0..L {
                        acc[c] -= u * x[c];
                    }
                }
                for c in 0..L {
                    acc[c] -= u1 * next[c];
                }
            }
            let inv = self.inv_diag[j];
            for a in acc.iter_mut() {
                *a *= inv;
            }
            head[j] = acc;
            next = acc;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{PackedLu, PackedRows};
    use crate::linalg::band::{BandLu, BandMatrix, LANES, Lanes};

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    }

    /// A band matrix with `kl = ku = 5`: a block tridiagonal one of 3 x 3 blocks (the pattern of
    /// a beam's `K_t`), or every entry of the band; diagonally weighted by `diag`.
    fn matrix(n: usize, blocks: bool, diag: f64, seed: &mut u64) -> BandMatrix {
        let mut a = BandMatrix::zeros(n, 5, 5);
        for j in 0..n {
            for i in j.saturating_sub(5)..=(j + 5).min(n - 1) {
                if !blocks || (i / 3).abs_diff(j / 3) <= 1 {
                    a.add(i, j, lcg(seed) + if i == j { diag } else { 0.0 });
                }
            }
        }
        a
    }

    /// The packed kernels give the band kernels' results bit for bit: on a full band and on
    /// a block tridiagonal one (the rows' ranges trimmed, a row of zeros in the product's
    /// matrix), with factors that pivoted (a weak diagonal) and that did not.
    #[test]
    fn packed_kernels_equal_the_band_kernels_bit_for_bit() {
        let mut seed = 7;
        let n = 31;
        for (blocks, diag) in [(false, 0.01), (true, 0.01), (true, 4.0)] {
            let a = matrix(n, blocks, diag, &mut seed);
            let mut b = a.clone();
            for j in 0..n {
                if b.in_band(7, j) && b.get(7, j) != 0.0 {
                    b.add(7, j, -b.get(7, j));
                }
            }
            let mut lu = BandLu::new(n, 5, 5);
            lu.factor(&a).unwrap();
            let (mut pb, mut plu) = (PackedRows::default(), PackedLu::default());
            pb.pack(&b);
            plu.pack(&lu);
            assert_eq!(pb.start[8] - pb.start[7], 0, "row 7 is zero");
            if blocks {
                // row i of a block tridiagonal matrix spans the nodes next to its own
                let node = 12 / 3;
                assert_eq!((pb.first[12] as usize, (pb.start[13] - pb.start[12]) as usize), (3 * (node - 1), 9));
            }
            let chunk: Vec<Lanes> = (0..n).map(|_| std::array::from_fn(|_| lcg(&mut seed))).collect();
            let (mut y_band, mut y_packed) = (chunk.clone(), chunk.clone());
            b.mul_lanes_add(0.7, &chunk, &mut y_band);
            pb.mul_lanes_add(0.7, &chunk, &mut y_packed);
            lu.solve_lanes_in_place(&mut y_band);
            plu.solve_lanes_in_place(&mut y_packed);
            for i in 0..n {
                for l in 0..LANES {
                    assert_eq!(y_band[i][l].to_bits(), y_packed[i][l].to_bits(), "blocks {blocks}, diagonal {diag}: row {i} lane {l}");
                }
            }
            let upper_full = (0..n).map(|j| (5 + 5).min(n - 1 - j)).sum::<usize>();
            if blocks && diag > 1.0 {
                let kept = plu.upper_start[n] as usize;
                assert!(kept * 2 <= upper_full + n, "{kept} of {upper_full}");
            }
        }
    }

    /// Packing again into used storage gives the same as packing afresh.
    #[test]
    fn packing_reuses_its_storage() {
        let mut seed = 3;
        let (a, b) = (matrix(20, false, 1.0, &mut seed), matrix(20, true, 1.0, &mut seed));
        let mut used = PackedRows::default();
        used.pack(&a);
        used.pack(&b);
        let mut fresh = PackedRows::default();
        fresh.pack(&b);
        let end = fresh.start[20] as usize;
        assert_eq!((&used.first, &used.start, &used.values[..end]), (&fresh.first, &fresh.start, &fresh.values[..end]));
    }
}

//! GMRES for the corrector's bordered system (matrix-free Newton-Krylov shooting,
//! docs/method.md): Saad and Schultz's minimal residual over the Krylov space of the
//! preconditioned operator, with modified Gram-Schmidt (twice) and Givens rotations.

/// What one GMRES solve gave.
pub(super) struct Solved {
    pub x: Vec<f64>,
    /// operator applications (directional derivatives of the flow)
    pub directions: usize,
    /// `|c - M x| / |c|` at the end
    pub residual: f64,
}

/// Solves `M x = c` from `x = 0`, `apply(u) = M u`, until `|c - M x| ≤ tol |c|` or after `max`
/// applications.
pub(super) fn gmres(mut apply: impl FnMut(&[f64]) -> Vec<f64>, c: &[f64], tol: f64, max: usize) -> Solved {
    let dim = c.len();
    let beta = norm(c);
    if beta == 0.0 || !beta.is_finite() {
        return Solved { x: vec![if beta == 0.0 { 0.0 } else { f64::NAN }; dim], directions: 0, residual: 0.0 };
    }
    let mut basis: Vec<Vec<f64>> = vec![c.iter().map(|v| v / beta).collect()];
    // h[j]: column j of the Hessenberg matrix, rotated to upper triangular as it comes
    let mut h: Vec<Vec<f64>> = Vec::new();
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut g = vec![beta];
    let mut residual = 1.0;
    for j in 0..max.min(dim) {
        let mut w = apply(&basis[j]);
        let mut col = vec![0.0; j + 2];
        for _ in 0..2 {
            for (i, v) in basis.iter().enumerate() {
                let d = dot(&w, v);
                col[i] += d;
                w.iter_mut().zip(v).for_each(|(a, b)| *a -= d * b);
            }
        }
        let wn = norm(&w);
        col[j + 1] = wn;
        for i in 0..j {
            let (a, b) = (col[i], col[i + 1]);
            col[i] = cs[i] * a + sn[i] * b;
            col[i + 1] = -sn[i] * a + cs[i] * b;
        }
        let r = col[j].hypot(col[j + 1]);
        let (c_j, s_j) = if r == 0.0 { (1.0, 0.0) } else { (col[j] / r, col[j + 1] / r) };
        col[j] = r;
        col[j + 1] = 0.0;
        cs.push(c_j);
        sn.push(s_j);
        g.push(-s_j * g[j]);
        g[j] *= c_j;
        h.push(col);
        residual = g[j + 1].abs() / beta;
        if residual <= tol || wn == 0.0 || !residual.is_finite() {
            break;
        }
        basis.push(w.iter().map(|v| v / wn).collect());
    }
    // back substitution R y = g
    let k = h.len();
    let mut y = vec![0.0; k];
    for i in (0..k).rev() {
        let s: f64 = (i + 1..k).map(|l| h[l][i] * y[l]).sum();
        y[i] = (g[i] - s) / h[i][i];
    }
    let mut x = vec![0.0; dim];
    for (yi, v) in y.iter().zip(&basis) {
        x.iter_mut().zip(v).for_each(|(a, b)| *a += yi * b);
    }
    Solved { x, directions: k, residual }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

#[cfg(test)]
mod tests {
    /// A nonsymmetric 6 x 6 system is solved to the tolerance in at most 6 applications, and
    /// the solution is the dense one.
    #[test]
    fn gmres_solves_a_small_nonsymmetric_system() {
        let n = 6;
        let a: Vec<f64> = (0..n * n).map(|k| if k % (n + 1) == 0 { 4.0 } else { ((k * 37) % 11) as f64 / 11.0 - 0.5 }).collect();
        let x_true: Vec<f64> = (0..n).map(|i| 1.0 + i as f64).collect();
        let mul = |u: &[f64]| (0..n).map(|i| (0..n).map(|j| a[j * n + i] * u[j]).sum()).collect::<Vec<f64>>();
        let c = mul(&x_true);
        let s = super::gmres(mul, &c, 1e-13, 50);
        assert!(s.directions <= n && s.residual <= 1e-13, "{} directions, residual {:e}", s.directions, s.residual);
        let err = s.x.iter().zip(&x_true).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
        assert!(err < 1e-12, "error {err:e}");
    }
}

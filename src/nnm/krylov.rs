//! GMRES for the corrector's bordered system (matrix-free Newton-Krylov shooting,
//! docs/method.md): Saad and Schultz's minimal residual over the Krylov space of the
//! preconditioned operator, with modified Gram-Schmidt (twice) and Givens rotations, and the
//! [`Deflation`] that carries what one solve learnt of the operator into the next.

/// What one GMRES solve gave.
pub(super) struct Solved {
    pub x: Vec<f64>,
    /// operator applications (directional derivatives of the flow)
    pub directions: usize,
    /// `|c - M x| / |c|` at the end
    pub residual: f64,
    /// the orthonormal directions `v_j` the operator was applied to, and its products `M v_j`
    pub basis: Vec<Vec<f64>>,
    pub products: Vec<Vec<f64>>,
}

/// Solves `M x = c` from `x = 0`, `apply(u) = M u`, until `|c - M x| ≤ tol |c|` or after `max`
/// applications.
pub(super) fn gmres(mut apply: impl FnMut(&[f64]) -> Vec<f64>, c: &[f64], tol: f64, max: usize) -> Solved {
    let dim = c.len();
    let beta = norm(c);
    if beta == 0.0 || !beta.is_finite() {
        return Solved { x: vec![if beta == 0.0 { 0.0 } else { f64::NAN }; dim], directions: 0, residual: 0.0, basis: Vec::new(), products: Vec::new() };
    }
    let mut basis: Vec<Vec<f64>> = vec![c.iter().map(|v| v / beta).collect()];
    // h[j]: column j of the Hessenberg matrix, rotated to upper triangular as it comes
    let mut h: Vec<Vec<f64>> = Vec::new();
    let (mut cs, mut sn): (Vec<f64>, Vec<f64>) = (Vec::new(), Vec::new());
    let mut g = vec![beta];
    let mut residual = 1.0;
    let mut products = Vec::new();
    for j in 0..max.min(dim) {
        let mut w = apply(&basis[j]);
        products.push(w.clone());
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
    basis.truncate(k);
    Solved { x, directions: k, residual, basis, products }
}

/// Low-rank corrections to a preconditioner from earlier GMRES solves on nearby operators (the
/// Newton iterates and the tangent of one orbit): after a solve on `C = M A` over the
/// orthonormal directions `V` with products `Z = C V`, the next solves run on `Ĉ⁻¹ C`, with
/// `Ĉ = I + (Z - V) Vᵀ`, which equals `C` on span V and the identity on its complement.
/// `Ĉ⁻¹ C` then keeps span V as an invariant subspace of eigenvalue 1 and has the Schur
/// complement's spectrum on the rest, so the outlying eigenvalues the first solve spent its
/// directions on are deflated from the next (Loghin, Ruiz and Touhami, "Adaptive
/// preconditioners for nonlinear systems of equations", J. Comput. Appl. Math. 189 (2006)).
/// By Woodbury, `Ĉ⁻¹ y = y - (Z - V) G⁻¹ Vᵀ y` with `G = Vᵀ Z`: 2k products of length `dim`
/// and a k x k one per application, against a directional derivative of the flow.
#[derive(Default)]
pub(super) struct Deflation {
    updates: Vec<Update>,
}

/// One solve's correction `Ĉ⁻¹`: `V` (k directions), `U = Z - V` and `G⁻¹` (k x k, column-major).
struct Update {
    v: Vec<Vec<f64>>,
    u: Vec<Vec<f64>>,
    g_inv: Vec<f64>,
}

impl Deflation {
    /// Learns from `solved`, a solve on the operator this deflation (as it stood) preconditioned.
    /// A solve without directions, or whose `G` is not safely invertible, teaches nothing.
    pub fn learn(&mut self, solved: &Solved) {
        let k = solved.directions;
        if k == 0 {
            return;
        }
        let (v, z) = (&solved.basis[..k], &solved.products[..k]);
        // G = Vᵀ Z, column-major: G[i, j] = v_i · z_j
        let mut g = vec![0.0; k * k];
        for j in 0..k {
            for i in 0..k {
                g[j * k + i] = dot(&v[i], &z[j]);
            }
        }
        let identity: Vec<f64> = (0..k * k).map(|e| if e % (k + 1) == 0 { 1.0 } else { 0.0 }).collect();
        let g_inv = crate::linalg::dense::solve_square_many(&g, k, &identity, k);
        // a G that is (nearly) singular would amplify round-off into the preconditioner
        let size = |a: &[f64]| a.iter().fold(0.0f64, |m, x| m.max(x.abs()));
        if !g_inv.iter().all(|x| x.is_finite()) || size(&g) * size(&g_inv) * k as f64 > 1e8 {
            return;
        }
        let u = v.iter().zip(z).map(|(v, z)| z.iter().zip(v).map(|(a, b)| a - b).collect()).collect();
        self.updates.push(Update { v: v.to_vec(), u, g_inv });
    }

    /// `y ← Ĉ_s⁻¹ ⋯ Ĉ_1⁻¹ y`, the corrections in the order they were learnt.
    pub fn apply(&self, y: &mut [f64]) {
        for up in &self.updates {
            let k = up.v.len();
            let t: Vec<f64> = up.v.iter().map(|v| dot(v, y)).collect();
            for (j, u) in up.u.iter().enumerate() {
                let s: f64 = (0..k).map(|l| up.g_inv[l * k + j] * t[l]).sum();
                y.iter_mut().zip(u).for_each(|(a, b)| *a -= s * b);
            }
        }
    }

    /// The directions learnt so far (the rank of the correction).
    pub fn rank(&self) -> usize {
        self.updates.iter().map(|u| u.v.len()).sum()
    }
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

    /// An operator `I + E` whose `E` has 8 outlying eigenvalues: a first solve spends its
    /// directions on them; learnt, they are deflated from a second solve with another
    /// right-hand side on a slightly changed operator, which then takes fewer directions and
    /// still gives that operator's solution; on the first operator, the deflated one is the
    /// identity on the directions learnt.
    #[test]
    fn a_learnt_solve_deflates_the_next() {
        let n = 60;
        // E = Σ_k λ_k u_k w_kᵀ + a small dense part, λ spread over [-0.9, 9]
        let unit = |seed: usize| -> Vec<f64> {
            let v: Vec<f64> = (0..n).map(|i| (((i + 3) * (seed + 7) * 7919) % 1009) as f64 / 1009.0 - 0.5).collect();
            let s = super::norm(&v);
            v.iter().map(|x| x / s).collect()
        };
        let op = |eps: f64| {
            let mut a = vec![0.0; n * n];
            for i in 0..n {
                a[i * n + i] = 1.0;
            }
            for k in 0..8 {
                let (u, w, lambda) = (unit(2 * k), unit(2 * k + 1), -0.9 + 1.3 * k as f64);
                for j in 0..n {
                    for i in 0..n {
                        a[j * n + i] += lambda * u[i] * w[j];
                    }
                }
            }
            for (e, x) in a.iter_mut().enumerate() {
                *x += eps * ((e * 31 % 17) as f64 / 17.0 - 0.5);
            }
            a
        };
        let mul = |a: &[f64], u: &[f64]| (0..n).map(|i| (0..n).map(|j| a[j * n + i] * u[j]).sum()).collect::<Vec<f64>>();
        let (a1, a2) = (op(1e-3), op(1.2e-3));
        let c1: Vec<f64> = (0..n).map(|i| (i as f64 * 0.37).sin()).collect();
        let c2: Vec<f64> = (0..n).map(|i| (i as f64 * 0.11).cos()).collect();
        let tol = 1e-10;
        let mut deflation = super::Deflation::default();
        let first = super::gmres(|u| mul(&a1, u), &c1, tol, n);
        deflation.learn(&first);
        assert_eq!(deflation.rank(), first.directions);
        let plain = super::gmres(|u| mul(&a2, u), &c2, tol, n);
        let deflated_apply = |u: &[f64]| {
            let mut z = mul(&a2, u);
            deflation.apply(&mut z);
            z
        };
        let mut c = c2.clone();
        deflation.apply(&mut c);
        let second = super::gmres(deflated_apply, &c, tol, n);
        eprintln!("{} directions deflated, {} without, {} in the first solve", second.directions, plain.directions, first.directions);
        assert!(
            second.directions + 5 <= plain.directions,
            "{} directions deflated against {} without ({} in the first solve)",
            second.directions,
            plain.directions,
            first.directions
        );
        // the deflated solution solves the undeflated system
        let r: Vec<f64> = mul(&a2, &second.x).iter().zip(&c2).map(|(p, q)| p - q).collect();
        assert!(super::norm(&r) <= 1e-8 * super::norm(&c2), "residual {:e}", super::norm(&r));
        // Ĉ⁻¹ C v = v on the directions learnt
        for v in first.basis.iter().take(4) {
            let mut z = mul(&a1, v);
            deflation.apply(&mut z);
            let err = z.iter().zip(v).fold(0.0f64, |m, (p, q)| m.max((p - q).abs()));
            assert!(err < 1e-10, "{err:e}");
        }
    }
}

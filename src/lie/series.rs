//! Scalar coefficient functions of the SE(2)/SE(3) exponential, logarithm and tangent operators,
//! with Taylor branches near zero where the closed forms lose digits
//! (formulation.md §1.1-1.2; thresholds as there).

/// sin(φ)/φ.
pub fn sinc(p: f64) -> f64 {
    if p.abs() < 1e-3 {
        let p2 = p * p;
        1.0 - p2 / 6.0 + p2 * p2 / 120.0
    } else {
        p.sin() / p
    }
}

/// (1 - cos φ)/φ (odd).
pub fn cosc1(p: f64) -> f64 {
    if p.abs() < 1e-3 {
        let p2 = p * p;
        p / 2.0 - p * p2 / 24.0 + p * p2 * p2 / 720.0
    } else {
        // 1 - cos φ = 2 sin²(φ/2): no cancellation
        let h = (0.5 * p).sin();
        2.0 * h * h / p
    }
}

/// (1 - cos φ)/φ² (even).
pub fn cosc2(p: f64) -> f64 {
    if p.abs() < 1e-3 {
        let p2 = p * p;
        0.5 - p2 / 24.0 + p2 * p2 / 720.0
    } else {
        let h = (0.5 * p).sin();
        2.0 * h * h / (p * p)
    }
}

/// (φ - sin φ)/φ² (odd).
pub fn sinc2(p: f64) -> f64 {
    p * sinc3(p)
}

/// (φ - sin φ)/φ³ (even). φ - sin φ cancels to eps/φ² relative accuracy, so the series
/// (to φ⁸, truncation below 1e-20) is used up to |φ| = 0.1.
pub fn sinc3(p: f64) -> f64 {
    if p.abs() < 0.1 {
        let p2 = p * p;
        1.0 / 6.0 - p2 / 120.0 + p2 * p2 / 5040.0 - p2 * p2 * p2 / 362880.0 + p2 * p2 * p2 * p2 / 39916800.0
    } else {
        (p - p.sin()) / (p * p * p)
    }
}

/// `α(φ) - α(φ0)` without the cancellation of the difference: by the series when both are
/// small (`φ^{2k} - φ0^{2k}` factored through `φ² - φ0² = (φ - φ0)(φ + φ0)`), else by
/// `cot x - cot y = sin(y - x) / (sin x sin y)`.
pub fn alpha_change(p0: f64, p: f64) -> f64 {
    let dp = p - p0;
    if p.abs() < 1e-2 && p0.abs() < 1e-2 {
        let d2 = dp * (p + p0);
        let (a2, b2) = (p * p, p0 * p0);
        -d2 / 12.0 - d2 * (a2 + b2) / 720.0 - d2 * (a2 * a2 + a2 * b2 + b2 * b2) / 30240.0
    } else if p.abs() > 1e-6 && p0.abs() > 1e-6 {
        let (h, h0) = (0.5 * p, 0.5 * p0);
        // α = h cot h: α(φ) - α(φ0) = (h - h0) cot h + h0 (cot h - cot h0)
        (h - h0) * h.cos() / h.sin() + h0 * (h0 - h).sin() / (h.sin() * h0.sin())
    } else {
        alpha(p) - alpha(p0)
    }
}

/// Taylor coefficients in φ² of [`kcoef`] (`|B_2j|/(2j)!`), [`cosc2`] and [`sinc3`]; each
/// sums to round-off for φ < 0.3 with 8 terms (the last term below 1e-20).
const KCOEF_SERIES: [f64; 8] =
    [1.0 / 12.0, 1.0 / 720.0, 1.0 / 30240.0, 1.0 / 1209600.0, 1.0 / 47900160.0, 691.0 / 1307674368000.0, 1.0 / 74724249600.0, 3617.0 / 10670622842880000.0];
const COSC2_SERIES: [f64; 8] =
    [0.5, -1.0 / 24.0, 1.0 / 720.0, -1.0 / 40320.0, 1.0 / 3628800.0, -1.0 / 479001600.0, 1.0 / 87178291200.0, -1.0 / 20922789888000.0];
const SINC3_SERIES: [f64; 8] =
    [1.0 / 6.0, -1.0 / 120.0, 1.0 / 5040.0, -1.0 / 362880.0, 1.0 / 39916800.0, -1.0 / 6227020800.0, 1.0 / 1307674368000.0, -1.0 / 355687428096000.0];
/// Below this angle the changes sum their series; above, they are the closed forms'
/// differences, whose round-off (`ε` of the coefficient) is what a change smaller than `ε`
/// relative keeps (no element of the SE(3) beam is curved so far: their `Ω0` is 0).
const CHANGE_SERIES_BELOW: f64 = 0.3;

/// `f(φ) - f(φ0)` for an even f with Taylor coefficients `c` in φ², from `x = φ0²` and
/// `dx = φ² - φ0²` (formed by the caller without cancellation): `Σ c_j (y^j - x^j)`,
/// `y^j - x^j = y (y^{j-1} - x^{j-1}) + x^{j-1} dx`.
fn even_series_change(c: &[f64], x: f64, dx: f64) -> f64 {
    let y = x + dx;
    let (mut d, mut xp, mut sum) = (0.0, 1.0, 0.0);
    for cj in &c[1..] {
        d = y * d + xp * dx;
        xp *= x;
        sum += cj * d;
    }
    sum
}

fn even_change(f: fn(f64) -> f64, c: &[f64], p0: f64, p0sq: f64, dpsq: f64) -> f64 {
    let psq = p0sq + dpsq;
    if p0.abs() < CHANGE_SERIES_BELOW && psq < CHANGE_SERIES_BELOW * CHANGE_SERIES_BELOW {
        even_series_change(c, p0sq, dpsq)
    } else {
        f(psq.max(0.0).sqrt()) - f(p0)
    }
}

/// `k(φ) - k(φ0)` ([`kcoef`]) from `φ0` and `φ² - φ0²`, without the cancellation of the
/// difference (and of the closed form's `1 - α`, which keeps only `ε/φ²` of k).
pub fn kcoef_change(p0: f64, dpsq: f64) -> f64 {
    even_change(kcoef, &KCOEF_SERIES, p0, p0 * p0, dpsq)
}

/// `cosc2(φ) - cosc2(φ0)` from `φ0` and `φ² - φ0²`, as [`kcoef_change`].
pub fn cosc2_change(p0: f64, dpsq: f64) -> f64 {
    even_change(cosc2, &COSC2_SERIES, p0, p0 * p0, dpsq)
}

/// `sinc3(φ) - sinc3(φ0)` from `φ0` and `φ² - φ0²`, as [`kcoef_change`].
pub fn sinc3_change(p0: f64, dpsq: f64) -> f64 {
    even_change(sinc3, &SINC3_SERIES, p0, p0 * p0, dpsq)
}

/// α(φ) = (φ/2) cot(φ/2) (even; singular at φ = ±2π).
pub fn alpha(p: f64) -> f64 {
    if p.abs() < 1e-2 {
        let p2 = p * p;
        1.0 - p2 / 12.0 - p2 * p2 / 720.0 - p2 * p2 * p2 / 30240.0
    } else {
        let h = 0.5 * p;
        h * h.cos() / h.sin()
    }
}

/// β(φ) = (1 - α(φ))/φ (odd).
pub fn beta(p: f64) -> f64 {
    if p.abs() < 1e-2 {
        let p2 = p * p;
        p / 12.0 + p * p2 / 720.0 + p * p2 * p2 / 30240.0
    } else {
        (1.0 - alpha(p)) / p
    }
}

/// α'(φ) = (sin φ - φ)/(2(1 - cos φ)) (odd).
pub fn alpha_prime(p: f64) -> f64 {
    if p.abs() < 1e-2 {
        let p2 = p * p;
        -p / 6.0 - p * p2 / 180.0 - p * p2 * p2 / 5040.0
    } else {
        (p.sin() - p) / (2.0 * (1.0 - p.cos()))
    }
}

/// β'(φ) = -(α'(φ) φ + 1 - α(φ))/φ² (even).
pub fn beta_prime(p: f64) -> f64 {
    if p.abs() < 1e-2 {
        let p2 = p * p;
        1.0 / 12.0 + p2 / 240.0 + p2 * p2 / 6048.0
    } else {
        -(alpha_prime(p) * p + 1.0 - alpha(p)) / (p * p)
    }
}

/// k(φ) = (1 - (φ/2) cot(φ/2))/φ² (even): coefficient of Ω̃² in T_SO3^{-1}.
pub fn kcoef(p: f64) -> f64 {
    if p.abs() < 1e-2 {
        let p2 = p * p;
        1.0 / 12.0 + p2 / 720.0 + p2 * p2 / 30240.0
    } else {
        (1.0 - alpha(p)) / (p * p)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Each series branch must meet its closed form at the switch point to near round-off.
    #[test]
    fn series_branches_are_continuous() {
        type F = fn(f64) -> f64;
        let cases: [(F, f64); 10] = [
            (sinc, 1e-3),
            (cosc1, 1e-3),
            (cosc2, 1e-3),
            (sinc2, 0.1),
            (sinc3, 0.1),
            (alpha, 1e-2),
            (beta, 1e-2),
            (alpha_prime, 1e-2),
            (beta_prime, 1e-2),
            (kcoef, 1e-2),
        ];
        for (f, t) in cases {
            let below = f(t * (1.0 - 1e-12));
            let above = f(t * (1.0 + 1e-12));
            let scale = below.abs().max(1e-300);
            // closed forms near the switch lose ~ eps/φ² of accuracy; 1e-9 relative is generous
            assert!(((below - above) / scale).abs() < 2e-9, "jump at {t}: {below} vs {above}");
        }
    }

    /// The derivatives α', β' are the derivatives of α, β (central differences).
    #[test]
    fn derivative_coefficients_match_finite_differences() {
        for &p in &[-2.5, -0.3, 0.005, 0.02, 0.7, 1.9, 3.5, 5.5] {
            let h = 1e-6;
            let da = (alpha(p + h) - alpha(p - h)) / (2.0 * h);
            let db = (beta(p + h) - beta(p - h)) / (2.0 * h);
            assert!((da - alpha_prime(p)).abs() < 1e-7 * (1.0 + da.abs()), "alpha' at {p}");
            assert!((db - beta_prime(p)).abs() < 1e-7 * (1.0 + db.abs()), "beta' at {p}");
        }
    }

    /// `alpha_change` is `α(φ) - α(φ0)` where the plain difference is accurate, in each of
    /// its three branches, and `α'(φ0) (φ - φ0)` to second order for a tiny change.
    #[test]
    fn alpha_change_is_the_difference_without_its_cancellation() {
        for &(p0, p) in &[(0.0, 0.3), (0.002, -0.004), (0.05, 0.9), (-1.2, 2.0), (1e-9, 0.5), (0.0, 0.0)] {
            let plain = alpha(p) - alpha(p0);
            assert!((alpha_change(p0, p) - plain).abs() < 1e-14, "({p0}, {p}): {} vs {plain}", alpha_change(p0, p));
        }
        for &p0 in &[0.0, 0.003, 0.08, 0.6] {
            let dp = 1e-9;
            let linear = alpha_prime(p0) * dp;
            let got = alpha_change(p0, p0 + dp);
            // α'' ≤ 1/6: the second-order term is below 1e-19
            assert!((got - linear).abs() < 1e-18 + 1e-7 * linear.abs(), "at {p0}: {got:e} vs {linear:e}");
        }
    }
}

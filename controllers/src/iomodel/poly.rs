//! Polynomials in the backward shift operator `z^-1`: `p[k]` is the coefficient of `z^-k`.
//!
//! Plain slices in, new vectors out; lengths are not trimmed (a trailing zero is harmless).

use nalgebra::DMatrix;

/// The difference operator `Delta = 1 - z^-1`.
pub const DELTA: [f64; 2] = [1.0, -1.0];

/// `a b`.
pub fn mul(a: &[f64], b: &[f64]) -> Vec<f64> {
    if a.is_empty() || b.is_empty() {
        return Vec::new();
    }
    let mut out = vec![0.0; a.len() + b.len() - 1];
    for (i, ai) in a.iter().enumerate() {
        for (j, bj) in b.iter().enumerate() {
            out[i + j] += ai * bj;
        }
    }
    out
}

/// `a + b` (the shorter one padded with zeros).
pub fn add(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, v) in a.iter().enumerate() {
        out[i] += v;
    }
    for (i, v) in b.iter().enumerate() {
        out[i] += v;
    }
    out
}

/// `a - b` (the shorter one padded with zeros).
pub fn sub(a: &[f64], b: &[f64]) -> Vec<f64> {
    let mut out = vec![0.0; a.len().max(b.len())];
    for (i, v) in a.iter().enumerate() {
        out[i] += v;
    }
    for (i, v) in b.iter().enumerate() {
        out[i] -= v;
    }
    out
}

/// `z^-k a` (k leading zeros).
pub fn shift(a: &[f64], k: usize) -> Vec<f64> {
    let mut out = vec![0.0; k];
    out.extend_from_slice(a);
    out
}

/// `a(1)`, the sum of the coefficients (the static gain of a polynomial filter).
pub fn at_one(a: &[f64]) -> f64 {
    a.iter().sum()
}

/// The first `n` coefficients of the power series `num / den` in `z^-1` (`den[0] != 0`).
pub fn series(num: &[f64], den: &[f64], n: usize) -> Vec<f64> {
    let mut out = vec![0.0; n];
    for k in 0..n {
        let mut v = num.get(k).copied().unwrap_or(0.0);
        for i in 1..den.len().min(k + 1) {
            v -= den[i] * out[k - i];
        }
        out[k] = v / den[0];
    }
    out
}

/// The largest modulus of the roots of `a(z^-1) = a0 + a1 z^-1 + ... + an z^-n` in `z`, i.e.
/// of `a0 z^n + a1 z^(n-1) + ... + an` (trailing zeros dropped; 0 for a constant). A filter
/// `1 / a` is stable when this is below one; infinite when the roots cannot be computed
/// (non-finite coefficients, or no convergence within the iteration bound).
pub fn max_root_modulus(a: &[f64]) -> f64 {
    let n = a.iter().rposition(|&v| v != 0.0).unwrap_or(0);
    if n == 0 || a[0] == 0.0 {
        return if a[0] == 0.0 && n > 0 {
            f64::INFINITY
        } else {
            0.0
        };
    }
    // Companion matrix of the monic z^n + (a1/a0) z^(n-1) + ... + an/a0.
    let mut c = DMatrix::zeros(n, n);
    for j in 0..n {
        c[(0, j)] = -a[j + 1] / a[0];
    }
    for i in 1..n {
        c[(i, i - 1)] = 1.0;
    }
    crate::solve::eigen::spectral_radius(&c).unwrap_or(f64::INFINITY)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_series_and_roots() {
        assert_eq!(mul(&[1.0, -0.8], &DELTA), vec![1.0, -1.8, 0.8]);
        let s = series(&[1.0], &[1.0, -0.5], 4);
        assert_eq!(s, vec![1.0, 0.5, 0.25, 0.125]);
        // (1 - 0.5 z^-1)(1 + 2 z^-1): roots 0.5 and -2.
        let p = mul(&[1.0, -0.5], &[1.0, 2.0]);
        assert!((max_root_modulus(&p) - 2.0).abs() < 1e-12);
        // Complex pair of modulus sqrt(1.2).
        assert!((max_root_modulus(&[1.0, -1.7, 1.2]) - 1.2f64.sqrt()).abs() < 1e-12);
        assert_eq!(max_root_modulus(&[1.0]), 0.0);
        assert_eq!(add(&[1.0], &[0.0, 2.0]), vec![1.0, 2.0]);
        assert_eq!(sub(&[1.0], &[0.0, 2.0]), vec![1.0, -2.0]);
        assert_eq!(shift(&[1.0], 2), vec![0.0, 0.0, 1.0]);
    }
}

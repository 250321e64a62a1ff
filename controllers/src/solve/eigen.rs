//! Eigenvalues with a bound on their iterations: nalgebra's `symmetric_eigen` and
//! `complex_eigenvalues` iterate until they converge, which a matrix of huge or tiny finite
//! entries can keep them from doing; these return `None` instead of never returning.

use nalgebra::{DMatrix, Schur, SymmetricEigen};

/// Most QR sweeps of one decomposition: the matrices here have at most a few hundred rows and
/// converge in a few dozen sweeps per eigenvalue.
pub const MAX_EIGEN_ITERATIONS: usize = 10_000;

/// The largest eigenvalue modulus of `m`; `None` when an entry is not finite or the Schur
/// iteration does not converge within [`MAX_EIGEN_ITERATIONS`].
pub fn spectral_radius(m: &DMatrix<f64>) -> Option<f64> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let schur = Schur::try_new(m.clone(), f64::EPSILON, MAX_EIGEN_ITERATIONS)?;
    Some(
        schur
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max),
    )
}

/// The eigen-decomposition of the symmetric `m`; `None` when an entry is not finite or the
/// iteration does not converge within [`MAX_EIGEN_ITERATIONS`].
pub fn symmetric_eigen(m: DMatrix<f64>) -> Option<SymmetricEigen<f64, nalgebra::Dyn>> {
    if m.iter().any(|v| !v.is_finite()) {
        return None;
    }
    SymmetricEigen::try_new(m, f64::EPSILON, MAX_EIGEN_ITERATIONS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn radius_and_decomposition_match_closed_forms() {
        // A rotation by 0.3 rad scaled by 0.9: eigenvalues 0.9 e^(+-0.3 i).
        let (c, s) = (0.9 * 0.3f64.cos(), 0.9 * 0.3f64.sin());
        let m = DMatrix::from_row_slice(2, 2, &[c, -s, s, c]);
        assert!((spectral_radius(&m).unwrap() - 0.9).abs() < 1e-14);
        let sym = DMatrix::from_row_slice(2, 2, &[2.0, 1.0, 1.0, 2.0]);
        let mut e: Vec<f64> = symmetric_eigen(sym)
            .unwrap()
            .eigenvalues
            .iter()
            .copied()
            .collect();
        e.sort_by(f64::total_cmp);
        assert!((e[0] - 1.0).abs() < 1e-14 && (e[1] - 3.0).abs() < 1e-14);
    }

    #[test]
    fn non_finite_or_extreme_entries_return_rather_than_hang() {
        let nan = DMatrix::from_row_slice(2, 2, &[1.0, f64::NAN, 0.0, 1.0]);
        assert!(spectral_radius(&nan).is_none());
        assert!(symmetric_eigen(nan).is_none());
        for v in [1e308, 5e-324, -1e300] {
            let m = DMatrix::from_fn(6, 6, |i, j| if (i + 2 * j) % 3 == 0 { v } else { 1.0 });
            // Either answer is fine; the call must return.
            let _ = spectral_radius(&m);
            let _ = symmetric_eigen(&m + m.transpose());
        }
    }
}

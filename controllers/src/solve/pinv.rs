//! A pseudo-inverse that always returns: nalgebra's `pseudo_inverse` runs its SVD without an
//! iteration bound, and on a matrix with a NaN or an infinity that SVD never converges, so the
//! step that asked for it never ends.

use nalgebra::DMatrix;

/// QR sweeps the SVD may take before it gives up (a converging SVD of the sizes used here takes
/// a few per singular value).
pub const MAX_SVD_ITERATIONS: usize = 10_000;

/// The pseudo-inverse of `m` (singular values below `eps` taken as zero), its SVD converged to
/// `tol` (nalgebra's default is `f64::EPSILON`); `None` when `m` is not finite or the SVD does
/// not converge within [`MAX_SVD_ITERATIONS`].
pub fn pseudo_inverse(m: &DMatrix<f64>, eps: f64, tol: f64) -> Option<DMatrix<f64>> {
    if !m.iter().all(|v| v.is_finite()) {
        return None;
    }
    let svd = m.clone().try_svd(true, true, tol, MAX_SVD_ITERATIONS)?;
    svd.pseudo_inverse(eps)
        .ok()
        .filter(|p| p.iter().all(|v| v.is_finite()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equals_nalgebras_on_a_finite_matrix() {
        let m = DMatrix::from_row_slice(3, 2, &[1.0, 2.0, 0.0, 1.0, 3.0, -1.0]);
        let ours = pseudo_inverse(&m, 1e-9, f64::EPSILON).unwrap();
        let theirs = m.clone().pseudo_inverse(1e-9).unwrap();
        assert!((&ours - &theirs).norm() < 1e-15);
        assert!((&m * &ours * &m - &m).norm() < 1e-12);
    }

    /// The inputs on which nalgebra's own pseudo-inverse does not return.
    #[test]
    fn refuses_what_would_not_converge() {
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let m = DMatrix::from_row_slice(2, 2, &[1.0, bad, 0.5, 2.0]);
            assert!(pseudo_inverse(&m, 1e-9, f64::EPSILON).is_none(), "{bad}");
        }
    }
}

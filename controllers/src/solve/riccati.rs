//! Discrete algebraic Riccati equation, LQR gain and zero-order-hold discretisation.
//!
//! [`dare`] solves `P = A'PA - A'PB (R + B'PB)^-1 B'PA + Q` by the structured doubling algorithm
//! (Chu, Fan, Lin 2005): with `G = B R^-1 B'`, iterate
//! `A+ = A (I + G H)^-1 A`, `G+ = G + A (I + G H)^-1 G A'`, `H+ = H + A' H (I + G H)^-1 A`
//! from `H = Q`; `H` converges quadratically to the stabilising `P` when `(A, B)` is
//! stabilisable and `(A, Q^1/2)` detectable. The result is accepted only when the Riccati
//! residual is small.

use nalgebra::{DMatrix, DVector};

/// Why the DARE has no (accepted) solution.
#[derive(Debug, Clone, thiserror::Error)]
pub enum RiccatiError {
    /// Wrong shapes.
    #[error("riccati dimensions: {0}")]
    Dimension(String),
    /// `R` is not positive definite (or `I + GH` singular).
    #[error("riccati: {0} is singular or not positive definite")]
    Singular(&'static str),
    /// No convergence, or the residual is too large (not stabilisable / detectable).
    #[error("riccati did not converge (relative residual {0:.3e})")]
    NoConvergence(f64),
}

/// Relative Riccati residual `|A'PA - P - A'PB(R+B'PB)^-1 B'PA + Q| / (1 + |P|)` (Frobenius).
pub fn dare_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let btp = b.transpose() * p;
    let s = r + &btp * b;
    let Some(sinv) = s.clone().try_inverse() else {
        return f64::INFINITY;
    };
    let atpb = a.transpose() * btp.transpose();
    let res = a.transpose() * p * a - p - &atpb * sinv * atpb.transpose() + q;
    res.norm() / (1.0 + p.norm())
}

/// Stabilising solution of the DARE (see the module doc); `Q` symmetric PSD, `R` SPD.
pub fn dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<DMatrix<f64>, RiccatiError> {
    let n = a.nrows();
    let m = b.ncols();
    if a.ncols() != n || b.nrows() != n || q.shape() != (n, n) || r.shape() != (m, m) {
        return Err(RiccatiError::Dimension(format!(
            "A {:?}, B {:?}, Q {:?}, R {:?}",
            a.shape(),
            b.shape(),
            q.shape(),
            r.shape()
        )));
    }
    let rs = (r + r.transpose()) * 0.5;
    let chol = rs.cholesky().ok_or(RiccatiError::Singular("R"))?;
    let mut ak = a.clone();
    let mut gk = b * chol.solve(&b.transpose());
    let mut hk = (q + q.transpose()) * 0.5;
    let eye = DMatrix::<f64>::identity(n, n);
    // Work matrices, kept across the iterations.
    let z = || DMatrix::<f64>::zeros(n, n);
    let (mut w, mut w_a, mut w_g, mut akt, mut t, mut next, mut a_next) =
        (z(), z(), z(), z(), z(), z(), z());
    let sym = |out: &mut DMatrix<f64>, m: &DMatrix<f64>| {
        for j in 0..n {
            for i in 0..n {
                out[(i, j)] = (m[(i, j)] + m[(j, i)]) * 0.5;
            }
        }
    };
    let mut converged = false;
    for _ in 0..80 {
        // W = I + G H; W_a = W^-1 A, W_g = W^-1 G.
        w.copy_from(&eye);
        w.gemm(1.0, &gk, &hk, 1.0);
        let lu = w.clone().lu();
        w_a.copy_from(&ak);
        w_g.copy_from(&gk);
        if !(lu.solve_mut(&mut w_a) && lu.solve_mut(&mut w_g)) {
            return Err(RiccatiError::Singular("I + GH"));
        }
        ak.transpose_to(&mut akt);
        a_next.gemm(1.0, &ak, &w_a, 0.0);
        // G+ = G + A W_g A'.
        t.gemm(1.0, &ak, &w_g, 0.0);
        next.copy_from(&gk);
        next.gemm(1.0, &t, &akt, 1.0);
        sym(&mut gk, &next);
        // H+ = H + A' H W_a.
        t.gemm(1.0, &akt, &hk, 0.0);
        next.copy_from(&hk);
        next.gemm(1.0, &t, &w_a, 1.0);
        let change = next
            .iter()
            .zip(hk.iter())
            .map(|(x, y)| (x - y) * (x - y))
            .sum::<f64>()
            .sqrt();
        sym(&mut hk, &next);
        std::mem::swap(&mut ak, &mut a_next);
        if !hk.iter().all(|v| v.is_finite()) {
            return Err(RiccatiError::NoConvergence(f64::INFINITY));
        }
        if change <= 1e-13 * (1.0 + hk.norm()) {
            converged = true;
            break;
        }
    }
    let res = dare_residual(a, b, q, r, &hk);
    if !converged || !res.is_finite() || res > 1e-8 {
        return Err(RiccatiError::NoConvergence(res));
    }
    Ok(hk)
}

/// Infinite-horizon discrete LQR: gain `K` (u = -K x) and cost matrix `P`.
pub fn lqr(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<(DMatrix<f64>, DMatrix<f64>), RiccatiError> {
    let p = dare(a, b, q, r)?;
    let btp = b.transpose() * &p;
    let s = r + &btp * b;
    let k = s
        .lu()
        .solve(&(btp * a))
        .ok_or(RiccatiError::Singular("R + B'PB"))?;
    Ok((k, p))
}

/// Zero-order-hold discretisation of `x' = A x + B u + c` over `dt` by the matrix exponential of
/// `[[A, B, c], [0, 0, 0]] dt`: returns `(Ad, Bd, cd)` with `x+ = Ad x + Bd u + cd`.
pub fn discretize(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    c: &DVector<f64>,
    dt: f64,
) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>) {
    let n = a.nrows();
    let m = b.ncols();
    let mut big = DMatrix::<f64>::zeros(n + m + 1, n + m + 1);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    big.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    big.view_mut((0, n + m), (n, 1)).copy_from(&(c * dt));
    let e = big.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
        e.view((0, n + m), (n, 1)).column(0).into_owned(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scalar_closed_form() {
        // p = a^2 p - a^2 p^2 b^2 / (r + b^2 p) + q  =>  b^2 p^2 + (r - a^2 r - q b^2) p - q r = 0.
        let (a, b, q, r) = (1.2_f64, 0.5_f64, 2.0_f64, 0.3_f64);
        let bb = r - a * a * r - q * b * b;
        let p_exact = (-bb + (bb * bb + 4.0 * b * b * q * r).sqrt()) / (2.0 * b * b);
        let p = dare(
            &DMatrix::from_element(1, 1, a),
            &DMatrix::from_element(1, 1, b),
            &DMatrix::from_element(1, 1, q),
            &DMatrix::from_element(1, 1, r),
        )
        .unwrap();
        assert!(
            (p[0] - p_exact).abs() < 1e-10 * p_exact,
            "{} vs {}",
            p[0],
            p_exact
        );
    }

    #[test]
    fn cart_pendulum_residual_and_stability() {
        let (a, b) = crate::models::cart_pendulum_linear(0.05);
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 5.0, 0.1]));
        let r = DMatrix::from_element(1, 1, 0.1);
        let p = dare(&a, &b, &q, &r).unwrap();
        let res = dare_residual(&a, &b, &q, &r, &p);
        assert!(res < 1e-12, "residual {res:e}");
        assert!(p.clone().symmetric_eigenvalues().iter().all(|&l| l > 0.0));
        let (k, _) = lqr(&a, &b, &q, &r).unwrap();
        let cl = &a - &b * &k;
        let rho = cl
            .complex_eigenvalues()
            .iter()
            .map(|z| z.norm())
            .fold(0.0, f64::max);
        assert!(rho < 1.0, "closed loop spectral radius {rho}");
        // Output weight only (position): still detectable, still a solution.
        let qy = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]));
        let py = dare(&a, &b, &qy, &r).unwrap();
        assert!(dare_residual(&a, &b, &qy, &r, &py) < 1e-10);
    }

    #[test]
    fn unstabilisable_is_an_error() {
        // Unstable mode not reachable from B.
        let a = DMatrix::from_row_slice(2, 2, &[2.0, 0.0, 0.0, 0.5]);
        let b = DMatrix::from_row_slice(2, 1, &[0.0, 1.0]);
        let q = DMatrix::identity(2, 2);
        let r = DMatrix::identity(1, 1);
        assert!(dare(&a, &b, &q, &r).is_err());
        assert!(matches!(
            dare(&a, &b, &q, &DMatrix::zeros(1, 1)),
            Err(RiccatiError::Singular(_))
        ));
    }

    #[test]
    fn discretize_matches_paper_model() {
        let (ad, bd) = crate::models::cart_pendulum_linear(0.01);
        // Against a fine RK4 of the continuous model, one input pulse.
        let (ac, bc) = crate::models::cart_pendulum_linear_continuous();
        let mut x = DVector::from_vec(vec![0.1, -0.2, 0.05, 0.3]);
        let x0 = x.clone();
        let h = 1e-4;
        let f = |x: &DVector<f64>| &ac * x + &bc * 0.7;
        for _ in 0..100 {
            let k1 = f(&x);
            let k2 = f(&(&x + &k1 * (h / 2.0)));
            let k3 = f(&(&x + &k2 * (h / 2.0)));
            let k4 = f(&(&x + &k3 * h));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (h / 6.0);
        }
        let xd = &ad * x0 + &bd * 0.7;
        assert!((x - xd).norm() < 1e-10);
    }
}

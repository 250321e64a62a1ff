//! Recursive least squares with exponential forgetting.
//!
//! For `y(t) = phi(t)' theta + e(t)`: `k = P phi / (lambda + phi' P phi)`,
//! `theta += k (y - phi' theta)`, `P = (P - k phi' P) / lambda`. With `lambda = 1` and
//! `P_0 = p0 I` the estimate after `n` samples is exactly the regularised batch solution
//! `(Phi'Phi + I / p0)^-1 (Phi'y + theta_0 / p0)`, which tends to the batch least squares as `p0`
//! grows.

use super::ModelError;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// RLS settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RlsSettings {
    /// Forgetting factor `lambda` in `(0, 1]` (default 1: no forgetting; below 1 the estimate
    /// follows a changing plant with a memory of about `1 / (1 - lambda)` samples, and the
    /// covariance grows when the data do not excite).
    pub forgetting: f64,
    /// Initial covariance `P_0 = p0 I` (default 1000: little trust in the initial parameters).
    pub p0: f64,
}

impl Default for RlsSettings {
    fn default() -> Self {
        RlsSettings {
            forgetting: 1.0,
            p0: 1000.0,
        }
    }
}

impl RlsSettings {
    /// Checks ranges (keys `forgetting`, `p0`).
    pub fn validate(&self) -> Result<(), ModelError> {
        if !(self.forgetting > 0.0 && self.forgetting <= 1.0) {
            return Err(ModelError::new(
                "forgetting",
                format!("must be in (0, 1], got {}", self.forgetting),
            ));
        }
        if !(self.p0.is_finite() && self.p0 > 0.0) {
            return Err(ModelError::new(
                "p0",
                format!("must be finite and > 0, got {}", self.p0),
            ));
        }
        Ok(())
    }
}

/// The estimator state.
#[derive(Debug, Clone, PartialEq)]
pub struct Rls {
    theta: DVector<f64>,
    p: DMatrix<f64>,
    forgetting: f64,
    pphi: DVector<f64>,
}

impl Rls {
    /// Starts from `theta0` with `P_0 = p0 I`.
    pub fn new(theta0: &[f64], settings: &RlsSettings) -> Result<Self, ModelError> {
        settings.validate()?;
        if theta0.iter().any(|v| !v.is_finite()) {
            return Err(ModelError::new(
                "theta0",
                "initial parameters must be finite",
            ));
        }
        let n = theta0.len();
        Ok(Rls {
            theta: DVector::from_column_slice(theta0),
            p: DMatrix::identity(n, n) * settings.p0,
            forgetting: settings.forgetting,
            pphi: DVector::zeros(n),
        })
    }

    /// One update with the regressor `phi` and the measurement `y`; returns the a-priori error
    /// `y - phi' theta`. A non-finite sample, or one whose update would make `theta` or `P`
    /// non-finite (an overflow), is skipped (returns NaN, the estimate unchanged): the state
    /// stays finite by construction.
    pub fn update(&mut self, phi: &[f64], y: f64) -> f64 {
        let (theta, p) = (self.theta.clone(), self.p.clone());
        let err = self.update_unchecked(phi, y);
        let finite = |m: &[f64]| m.iter().all(|v| v.is_finite());
        if !(finite(self.theta.as_slice()) && finite(self.p.as_slice())) {
            self.theta = theta;
            self.p = p;
            return f64::NAN;
        }
        err
    }

    fn update_unchecked(&mut self, phi: &[f64], y: f64) -> f64 {
        let n = self.theta.len();
        if phi.len() != n || !y.is_finite() || phi.iter().any(|v| !v.is_finite()) {
            return f64::NAN;
        }
        let phi = DVector::from_column_slice(phi);
        let err = y - self.theta.dot(&phi);
        self.pphi.gemv(1.0, &self.p, &phi, 0.0);
        let denom = self.forgetting + phi.dot(&self.pphi);
        if !(denom.is_finite() && denom > 0.0) {
            return f64::NAN;
        }
        self.theta.axpy(err / denom, &self.pphi, 1.0);
        // P = (P - P phi phi' P / denom) / lambda, kept symmetric.
        self.p.ger(-1.0 / denom, &self.pphi, &self.pphi, 1.0);
        self.p /= self.forgetting;
        for i in 0..n {
            for j in 0..i {
                let s = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = s;
                self.p[(j, i)] = s;
            }
        }
        err
    }

    /// Current estimate.
    pub fn theta(&self) -> &[f64] {
        self.theta.as_slice()
    }

    /// Current covariance `P`.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings(p0: f64) -> RlsSettings {
        RlsSettings {
            p0,
            ..RlsSettings::default()
        }
    }

    #[test]
    fn an_update_that_would_overflow_is_skipped_and_the_state_kept() {
        // Every input is finite and so is the gain's denominator (1 + 1e-100), but the step
        // err * P phi = 1e300 * 1e100 overflows: the update must not leave inf behind.
        let mut rls = Rls::new(&[0.5], &settings(1e300)).unwrap();
        let before = rls.clone();
        assert!(rls.update(&[1e-200], 1e300).is_nan());
        assert_eq!(rls.theta(), before.theta());
        assert_eq!(rls.covariance(), before.covariance());
        // A sample of ordinary size still moves the estimate towards y / phi.
        let mut rls = Rls::new(&[0.5], &settings(1e3)).unwrap();
        for _ in 0..50 {
            rls.update(&[1.0], 2.0);
        }
        assert!((rls.theta()[0] - 2.0).abs() < 1e-3, "{:?}", rls.theta());
    }
}

//! Online estimation of a discrete affine model `x+ = A x + B u + e` from measured data
//! (adaptive MPC, `adapt = "estimate"`, paper 000).
//!
//! Regressor `phi = [x; u; 1]`, parameters `Theta = [A B e]'` (one column per state row), all rows
//! sharing one covariance `P`. With the innovation `eps = x+ - Theta' phi`:
//! - Kalman filter on the parameters (random walk with covariance `q I`, measurement variance `r`):
//!   `K = P phi / (phi' P phi + r)`, `Theta += K eps'`, `P = P - K phi' P + q I`
//!   (paper 000: noise covariance 0.012, MathWorks' recursive estimator with `r = 1`).
//! - Recursive least squares with forgetting `lambda`:
//!   `K = P phi / (lambda + phi' P phi)`, `Theta += K eps'`, `P = (P - K phi' P) / lambda`.
//!
//! In both, `P` is kept symmetric and its trace capped at `p_max` (covariance wind-up in closed
//! loop, where the data is poorly exciting).

use super::Estimator;
use crate::horizon::DiscreteModel;
use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// Estimation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimationMethod {
    /// Kalman filter on the parameters (random walk).
    #[default]
    Kalman,
    /// Recursive least squares with exponential forgetting.
    Rls,
}

/// Settings of the online model estimator (`[controller.ampc.estimation]`).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimationSettings {
    /// `kalman` (default) or `rls`.
    pub method: EstimationMethod,
    /// Parameter random-walk covariance per step, Kalman method (default 0.012, paper 000).
    pub q: f64,
    /// Measurement variance, Kalman method (default 1).
    pub r: f64,
    /// Forgetting factor in (0, 1], RLS method (default 0.99).
    pub forgetting: f64,
    /// Initial parameter covariance (times identity; default 1).
    pub p0: f64,
    /// Cap on the trace of the parameter covariance (default 1e4).
    pub p_max: f64,
}

impl Default for EstimationSettings {
    fn default() -> Self {
        EstimationSettings {
            method: EstimationMethod::Kalman,
            q: 0.012,
            r: 1.0,
            forgetting: 0.99,
            p0: 1.0,
            p_max: 1e4,
        }
    }
}

impl EstimationSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ControlError> {
        let ok = self.q.is_finite()
            && self.q >= 0.0
            && self.r.is_finite()
            && self.r > 0.0
            && self.forgetting > 0.0
            && self.forgetting <= 1.0
            && self.p0.is_finite()
            && self.p0 > 0.0
            && self.p_max > 0.0;
        if ok {
            Ok(())
        } else {
            Err(ControlError::Config(
                "estimation: need q >= 0, r > 0, 0 < forgetting <= 1, p0 > 0, p_max > 0".into(),
            ))
        }
    }
}

/// Recursive estimator of `[A B e]`.
#[derive(Debug, Clone)]
pub struct ModelEstimator {
    settings: EstimationSettings,
    theta: DMatrix<f64>,
    p: DMatrix<f64>,
    nx: usize,
    nu: usize,
}

impl ModelEstimator {
    /// Starts from a prior model (e.g. the linearization at the initial operating point).
    pub fn new(prior: &DiscreteModel, settings: EstimationSettings) -> Result<Self, ControlError> {
        settings.validate()?;
        let (nx, nu) = (prior.a.nrows(), prior.b.ncols());
        let nphi = nx + nu + 1;
        let mut theta_t = DMatrix::zeros(nx, nphi);
        theta_t.view_mut((0, 0), (nx, nx)).copy_from(&prior.a);
        theta_t.view_mut((0, nx), (nx, nu)).copy_from(&prior.b);
        theta_t.column_mut(nx + nu).copy_from(&prior.e);
        let p = DMatrix::identity(nphi, nphi) * settings.p0;
        Ok(ModelEstimator {
            settings,
            theta: theta_t.transpose(),
            p,
            nx,
            nu,
        })
    }

    /// One update with the transition `(x, u) -> x_next`; returns the innovation norm.
    pub fn update(&mut self, x: &DVector<f64>, u: &DVector<f64>, x_next: &DVector<f64>) -> f64 {
        let nphi = self.nx + self.nu + 1;
        let mut phi = DVector::zeros(nphi);
        phi.rows_mut(0, self.nx).copy_from(x);
        phi.rows_mut(self.nx, self.nu).copy_from(u);
        phi[nphi - 1] = 1.0;
        let eps = x_next - self.theta.transpose() * &phi;
        let pphi = &self.p * &phi;
        let s = phi.dot(&pphi);
        let (denom, lambda) = match self.settings.method {
            EstimationMethod::Kalman => (s + self.settings.r, 1.0),
            EstimationMethod::Rls => (s + self.settings.forgetting, self.settings.forgetting),
        };
        let k = &pphi / denom;
        self.theta += &k * eps.transpose();
        let mut p = (&self.p - &k * pphi.transpose()) / lambda;
        if self.settings.method == EstimationMethod::Kalman {
            for i in 0..nphi {
                p[(i, i)] += self.settings.q;
            }
        }
        let p = (&p + p.transpose()) * 0.5;
        let tr = p.trace();
        self.p = if tr > self.settings.p_max {
            p * (self.settings.p_max / tr)
        } else {
            p
        };
        eps.norm()
    }

    /// The current model estimate.
    pub fn model(&self) -> DiscreteModel {
        let t = self.theta.transpose();
        DiscreteModel {
            a: t.view((0, 0), (self.nx, self.nx)).into_owned(),
            b: t.view((0, self.nx), (self.nx, self.nu)).into_owned(),
            e: t.column(self.nx + self.nu).into_owned(),
        }
    }

    /// The parameter covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// The parameters `[A B e]'` ((nx + nu + 1) x nx), as [`Estimator::step`] gives them.
    pub fn parameters(&self) -> &DMatrix<f64> {
        &self.theta
    }
}

/// One sample of a [`ModelEstimator`]: the observed transition `(x, u) -> x_next`.
#[derive(Debug, Clone, Copy)]
pub struct StateTransition<'a> {
    /// State at the start of the period.
    pub x: &'a DVector<f64>,
    /// Input applied over it.
    pub u: &'a DVector<f64>,
    /// State at its end.
    pub x_next: &'a DVector<f64>,
}

impl Estimator for ModelEstimator {
    type Sample<'a> = StateTransition<'a>;
    /// The parameters `[A B e]'` ((nx + nu + 1) x nx); [`ModelEstimator::model`] unpacks them.
    type Estimate = DMatrix<f64>;

    fn step(&mut self, sample: StateTransition<'_>) -> &DMatrix<f64> {
        self.update(sample.x, sample.u, sample.x_next);
        &self.theta
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn identifies_a_scalar_affine_model() {
        // True x+ = 0.9 x + 0.5 u + 0.1; prior x+ = 0.5 x + 0.2 u.
        let prior = DiscreteModel::linear(
            DMatrix::from_element(1, 1, 0.5),
            DMatrix::from_element(1, 1, 0.2),
        );
        for method in [EstimationMethod::Kalman, EstimationMethod::Rls] {
            let mut est = ModelEstimator::new(
                &prior,
                EstimationSettings {
                    method,
                    p0: 100.0,
                    ..Default::default()
                },
            )
            .unwrap();
            let mut x = DVector::from_element(1, 0.0);
            for n in 0..400 {
                let u = DVector::from_element(1, (n as f64 * 0.37).sin() + (n as f64 * 0.11).cos());
                let xn = DVector::from_element(1, 0.9 * x[0] + 0.5 * u[0] + 0.1);
                est.update(&x, &u, &xn);
                x = xn;
            }
            let m = est.model();
            assert!(
                (m.a[0] - 0.9).abs() < 1e-4
                    && (m.b[0] - 0.5).abs() < 1e-4
                    && (m.e[0] - 0.1).abs() < 1e-4,
                "{method:?}: {m:?}"
            );
        }
    }
}

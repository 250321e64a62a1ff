//! State estimation: steady-state and linear time-varying Kalman filters, and an EKF.
//!
//! Model `x+ = A x + B u + e + w`, `y = C x + v`, `w ~ (0, Qn)`, `v ~ (0, Rn)`, no cross
//! covariance (`N = 0` in paper 000, eq. 22). Each sample ([`Estimator::step`]):
//! [`LinearKalman::predict`] with the model of the last period gives `x[n|n-1]`, then
//! [`LinearKalman::correct`] with the measurement gives the filtered estimate
//! `x[n|n] = x[n|n-1] + M_n (y_n - C x[n|n-1])`.
//!
//! - Steady-state: `M = P C' (C P C' + Rn)^-1` with `P` the prior covariance from the filter DARE
//!   `P = A P A' - A P C' (C P C' + Rn)^-1 C P A' + Qn` (fixed model).
//! - Time-varying (paper 000 eq. 22, MathWorks' adaptive MPC): `M_n` from the current prior
//!   `P[n|n-1]`, then `P[n|n] = (I - M_n C_n) P[n|n-1]`, `P[n+1|n] = A_n P[n|n] A_n' + Qn`, which
//!   with `N = 0` is eq. 22c (`L_n = A_n M_n`).

use super::{Estimator, Measurement, Transition};
use crate::model::{Dynamics, ModelError};
use crate::solve::riccati::{dare, RiccatiError};
use nalgebra::{DMatrix, DVector};

/// Which gain a [`LinearKalman`] uses.
#[derive(Debug, Clone)]
enum Gain {
    Steady(DMatrix<f64>),
    TimeVarying,
}

/// Kalman filter on a linear (possibly time-varying) model.
#[derive(Debug, Clone)]
pub struct LinearKalman {
    x: DVector<f64>,
    p: DMatrix<f64>,
    qn: DMatrix<f64>,
    rn: DMatrix<f64>,
    gain: Gain,
    last_gain: DMatrix<f64>,
}

impl LinearKalman {
    /// Time-varying filter from the prior `x0`, `P0`.
    pub fn time_varying(
        x0: DVector<f64>,
        p0: DMatrix<f64>,
        qn: DMatrix<f64>,
        rn: DMatrix<f64>,
    ) -> Self {
        let (n, m) = (x0.len(), rn.nrows());
        LinearKalman {
            x: x0,
            p: p0,
            qn,
            rn,
            gain: Gain::TimeVarying,
            last_gain: DMatrix::zeros(n, m),
        }
    }

    /// Steady-state filter for the fixed model `(A, C)`; the gain comes from the filter DARE.
    pub fn steady_state(
        x0: DVector<f64>,
        a: &DMatrix<f64>,
        c: &DMatrix<f64>,
        qn: DMatrix<f64>,
        rn: DMatrix<f64>,
    ) -> Result<Self, RiccatiError> {
        let p = dare(&a.transpose(), &c.transpose(), &qn, &rn)?;
        let m = steady_gain(&p, c, &rn).ok_or(RiccatiError::Singular("C P C' + R"))?;
        Ok(LinearKalman {
            x: x0,
            p,
            qn,
            rn,
            gain: Gain::Steady(m.clone()),
            last_gain: m,
        })
    }

    /// The current estimate (prior before `correct`, filtered after it, next prior after `predict`).
    pub fn state(&self) -> &DVector<f64> {
        &self.x
    }

    /// Overwrites the estimate (covariance kept).
    pub fn set_state(&mut self, x: DVector<f64>) {
        self.x = x;
    }

    /// The covariance (prior or posterior, as for [`Self::state`]); for the steady-state filter the
    /// fixed prior covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.p
    }

    /// The innovation gain `M` used in the last correction.
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.last_gain
    }

    /// Measurement update with `y = C x + y_off`; returns the filtered estimate. A singular
    /// innovation covariance leaves the estimate unchanged (returns false as second value).
    pub fn correct(
        &mut self,
        c: &DMatrix<f64>,
        y: &DVector<f64>,
        y_off: &DVector<f64>,
    ) -> (&DVector<f64>, bool) {
        let innov = y - c * &self.x - y_off;
        let m = match &self.gain {
            Gain::Steady(m) => Some(m.clone()),
            Gain::TimeVarying => steady_gain(&self.p, c, &self.rn),
        };
        let Some(m) = m else {
            return (&self.x, false);
        };
        self.x += &m * innov;
        if matches!(self.gain, Gain::TimeVarying) {
            // Joseph form keeps P symmetric positive semidefinite.
            let n = self.x.len();
            let ikc = DMatrix::<f64>::identity(n, n) - &m * c;
            let p = &ikc * &self.p * ikc.transpose() + &m * &self.rn * m.transpose();
            self.p = (&p + p.transpose()) * 0.5;
        }
        self.last_gain = m;
        (&self.x, true)
    }

    /// Time update `x+ = A x + B u + e` (and `P+ = A P A' + Qn` for the time-varying filter).
    pub fn predict(
        &mut self,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        u: &DVector<f64>,
        e: &DVector<f64>,
    ) {
        self.x = a * &self.x + b * u + e;
        if matches!(self.gain, Gain::TimeVarying) {
            let p = a * &self.p * a.transpose() + &self.qn;
            self.p = (&p + p.transpose()) * 0.5;
        }
    }
}

/// One sample of a [`LinearKalman`]: the transition of the last period (none at the first
/// sample) and the new measurement.
#[derive(Debug, Clone, Copy)]
pub struct KalmanSample<'a> {
    /// The model and input of the last period.
    pub transition: Option<Transition<'a>>,
    /// The measurement of this sample.
    pub measurement: Measurement<'a>,
}

impl Estimator for LinearKalman {
    type Sample<'a> = KalmanSample<'a>;
    type Estimate = DVector<f64>;

    fn step(&mut self, sample: KalmanSample<'_>) -> &DVector<f64> {
        if let Some(t) = sample.transition {
            self.predict(t.a, t.b, t.u, t.e);
        }
        let m = sample.measurement;
        self.correct(m.c, m.y, m.offset).0
    }
}

/// One sample of an [`Ekf`]: the model and the input held over the last period (none at the
/// first sample) and the measurement `y = C x`.
#[derive(Clone, Copy)]
pub struct EkfSample<'a> {
    /// The model and the input of the last period.
    pub transition: Option<(&'a dyn Dynamics, &'a DVector<f64>)>,
    /// `C`.
    pub c: &'a DMatrix<f64>,
    /// The measured `y`.
    pub y: &'a DVector<f64>,
}

impl Estimator for Ekf {
    type Sample<'a> = EkfSample<'a>;
    type Estimate = DVector<f64>;

    fn step(&mut self, sample: EkfSample<'_>) -> &DVector<f64> {
        if let Some((model, u)) = sample.transition {
            if self.predict(model, u).is_err() {
                // The fallback of a failed time update: hold the estimate, grow its covariance.
                self.model_errors += 1;
                self.inner.p += &self.inner.qn;
            }
        }
        self.correct(sample.c, sample.y)
    }
}

fn steady_gain(p: &DMatrix<f64>, c: &DMatrix<f64>, rn: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    let s = c * p * c.transpose() + rn;
    let pct = p * c.transpose();
    // M = P C' S^-1  <=>  S' M' = C P'.
    let mt = s.transpose().cholesky()?.solve(&pct.transpose());
    Some(mt.transpose())
}

/// Extended Kalman filter on a nonlinear [`Dynamics`] with a linear measurement `y = C x`:
/// predict with `Dynamics::step` and its discrete Jacobian, correct as the time-varying filter.
#[derive(Debug, Clone)]
pub struct Ekf {
    inner: LinearKalman,
    dt: f64,
    model_errors: u64,
}

impl Ekf {
    /// EKF with prior `x0`, `P0`, covariances `Qn` (per step), `Rn`, and sample time `dt`.
    pub fn new(
        x0: DVector<f64>,
        p0: DMatrix<f64>,
        qn: DMatrix<f64>,
        rn: DMatrix<f64>,
        dt: f64,
    ) -> Self {
        Ekf {
            inner: LinearKalman::time_varying(x0, p0, qn, rn),
            dt,
            model_errors: 0,
        }
    }

    /// Current estimate.
    pub fn state(&self) -> &DVector<f64> {
        self.inner.state()
    }

    /// Current covariance.
    pub fn covariance(&self) -> &DMatrix<f64> {
        self.inner.covariance()
    }

    /// Measurement update; returns the filtered estimate.
    pub fn correct(&mut self, c: &DMatrix<f64>, y: &DVector<f64>) -> &DVector<f64> {
        let off = DVector::zeros(y.len());
        self.inner.correct(c, y, &off).0
    }

    /// Time update through the nonlinear model with `u` held over `dt`. On a model error the
    /// estimate is left as it was.
    pub fn predict(&mut self, model: &dyn Dynamics, u: &DVector<f64>) -> Result<(), ModelError> {
        let lin = model.linearize(&self.inner.x, u, Some(self.dt))?;
        let x_next = model.step(&self.inner.x, u, self.dt)?;
        let p = &lin.a * &self.inner.p * lin.a.transpose() + &self.inner.qn;
        self.inner.p = (&p + p.transpose()) * 0.5;
        self.inner.x = x_next;
        Ok(())
    }

    /// Time updates that failed on a model error (the estimate was held, its covariance grown
    /// by `Qn`).
    pub fn model_errors(&self) -> u64 {
        self.model_errors
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::{cart_pendulum_linear, CartPendulum};

    #[test]
    fn ltv_equals_steady_state_after_convergence() {
        let (a, b) = cart_pendulum_linear(0.02);
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let qn = DMatrix::from_diagonal(&DVector::from_vec(vec![1e-4, 1e-3, 1e-4, 1e-3]));
        let rn = DMatrix::from_diagonal(&DVector::from_vec(vec![1e-4, 1e-4]));
        let x0 = DVector::zeros(4);
        let mut ss =
            LinearKalman::steady_state(x0.clone(), &a, &c, qn.clone(), rn.clone()).unwrap();
        let mut ltv = LinearKalman::time_varying(x0, DMatrix::identity(4, 4), qn, rn);
        let e = DVector::zeros(4);
        // A deterministic measurement sequence of a stabilised-ish trajectory.
        let mut xt = DVector::from_vec(vec![0.1, 0.0, 0.05, 0.0]);
        let k = DMatrix::from_row_slice(1, 4, &[-1.0, -2.0, -30.0, -4.0]);
        let mut diff = f64::INFINITY;
        for n in 0..600 {
            let y = &c * &xt
                + DVector::from_vec(vec![
                    1e-3 * (n as f64 * 0.7).sin(),
                    1e-3 * (n as f64 * 1.3).cos(),
                ]);
            let off = DVector::zeros(2);
            ss.correct(&c, &y, &off);
            ltv.correct(&c, &y, &off);
            let u = -(&k * &xt);
            ss.predict(&a, &b, &u, &e);
            ltv.predict(&a, &b, &u, &e);
            xt = &a * &xt + &b * &u;
            if n > 400 {
                diff = (ss.state() - ltv.state()).norm();
            }
        }
        let gain_diff = (ss.gain() - ltv.gain()).abs().max();
        assert!(gain_diff < 1e-9, "gain difference {gain_diff:e}");
        assert!(diff < 1e-9, "estimate difference {diff:e}");
        // The time-varying prior covariance converged to the DARE solution.
        assert!((ss.covariance() - ltv.covariance()).abs().max() < 1e-9);
    }

    #[test]
    fn ekf_tracks_nonlinear_pendulum() {
        let cp = CartPendulum::default();
        let dt = 0.01;
        let c = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let mut ekf = Ekf::new(
            DVector::zeros(4),
            DMatrix::identity(4, 4) * 0.1,
            DMatrix::identity(4, 4) * 1e-6,
            DMatrix::identity(2, 2) * 1e-6,
            dt,
        );
        // A free swing from 0.3 rad (falling): the EKF must follow with position and angle only.
        let mut x = DVector::from_vec(vec![0.0, 0.0, 0.3, 0.0]);
        let u = DVector::zeros(1);
        for _ in 0..30 {
            ekf.correct(&c, &(&c * &x));
            ekf.predict(&cp, &u).unwrap();
            x = cp.step(&x, &u, dt).unwrap();
        }
        ekf.correct(&c, &(&c * &x));
        assert!((ekf.state() - &x).norm() < 1e-2, "{} vs {}", ekf.state(), x);
    }
}

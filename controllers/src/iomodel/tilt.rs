//! The two-state tilt model of a balancing robot, after Okulski & Lawrynczuk (2018):
//! `x = (omega, phi)` (tilt rate, tilt), `x(k+1) = A x(k) + B u(k - delay)`, output `phi`.
//!
//! - [`fit_prediction_error`]: the one-step prediction-error fit, which for this model with both
//!   states measured is linear least squares per row (`[omega, phi, u(k - delay)] -> x(k+1)`).
//! - [`refine_output_error`]: the output-error refinement: minimise the squared tilt error of
//!   many independent `horizon`-step simulations, each started from the measured state at a
//!   start point along the data (every `stride` samples), by Levenberg-Marquardt on the six
//!   entries of `A` and `B` (forward-difference Jacobian, multiplicative damping), from the
//!   prediction-error fit and from `starts - 1` seeded perturbations of it; the best is kept.
//! - [`TiltModel::fit_percent`]: the NRMSE fit in percent of the same multi-start simulations on
//!   other data (`100 (1 - |y - y_hat| / |y - mean y|)`).

use nalgebra::{DMatrix, DVector, Matrix2, Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// The model (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltModel {
    /// Rows of `A` (state order tilt rate, tilt).
    pub a: [[f64; 2]; 2],
    /// `B`.
    pub b: [f64; 2],
    /// Input delay (samples).
    pub delay: usize,
}

/// Recorded data of one experiment, one entry per control sample.
#[derive(Debug, Clone, Default)]
pub struct TiltData {
    /// Tilt rate (rad/s).
    pub omega: Vec<f64>,
    /// Tilt (rad).
    pub phi: Vec<f64>,
    /// Command applied by the controller at the sample (before the plant's delay).
    pub u: Vec<f64>,
}

/// Settings of the output-error refinement.
#[derive(Debug, Clone, Copy)]
pub struct OutputError {
    /// Steps per simulation (the paper's 30).
    pub horizon: usize,
    /// Samples between start points.
    pub stride: usize,
    /// Levenberg-Marquardt starts (the first from the prediction-error fit).
    pub starts: usize,
    /// Iterations per start.
    pub iterations: usize,
}

/// What the refinement did.
#[derive(Debug, Clone, Copy)]
pub struct Refined {
    /// The refined model.
    pub model: TiltModel,
    /// Sum of squared tilt errors of the prediction-error fit.
    pub cost_before: f64,
    /// The same after the refinement.
    pub cost_after: f64,
    /// Simulations per cost evaluation.
    pub simulations: usize,
}

/// Data that cannot give a model: too short, unequal lengths, or degenerate.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct TiltFitError(pub String);

impl TiltModel {
    /// `A` as a matrix.
    pub fn a_matrix(&self) -> Matrix2<f64> {
        Matrix2::new(self.a[0][0], self.a[0][1], self.a[1][0], self.a[1][1])
    }

    /// Eigenvalues of `A` as `(re, im)` pairs.
    pub fn poles(&self) -> [(f64, f64); 2] {
        let a = self.a_matrix();
        let tr = a.trace() / 2.0;
        let disc = tr * tr - a.determinant();
        if disc >= 0.0 {
            let s = disc.sqrt();
            [(tr + s, 0.0), (tr - s, 0.0)]
        } else {
            let s = (-disc).sqrt();
            [(tr, s), (tr, -s)]
        }
    }

    /// The largest real pole (the unstable one of a balancing robot), if both are real.
    pub fn dominant_real_pole(&self) -> Option<f64> {
        let p = self.poles();
        (p[0].1 == 0.0).then(|| p[0].0.max(p[1].0))
    }

    fn params(&self) -> [f64; 6] {
        [
            self.a[0][0],
            self.a[0][1],
            self.a[1][0],
            self.a[1][1],
            self.b[0],
            self.b[1],
        ]
    }

    fn from_params(p: &[f64], delay: usize) -> TiltModel {
        TiltModel {
            a: [[p[0], p[1]], [p[2], p[3]]],
            b: [p[4], p[5]],
            delay,
        }
    }

    /// One step.
    pub fn step(&self, x: Vector2<f64>, u: f64) -> Vector2<f64> {
        self.a_matrix() * x + Vector2::new(self.b[0], self.b[1]) * u
    }

    /// Tilt errors of every `horizon`-step simulation from the start points, appended to `out`.
    fn residuals(&self, d: &TiltData, oe: &OutputError, out: &mut Vec<f64>) {
        out.clear();
        let n = d.phi.len();
        let mut s = self.delay;
        while s + oe.horizon < n {
            let mut x = Vector2::new(d.omega[s], d.phi[s]);
            for i in 0..oe.horizon {
                x = self.step(x, d.u[s + i - self.delay]);
                out.push(x[1] - d.phi[s + i + 1]);
            }
            s += oe.stride.max(1);
        }
    }

    /// NRMSE fit (%) of the multi-start simulations on `d`.
    pub fn fit_percent(&self, d: &TiltData, oe: &OutputError) -> f64 {
        let mut r = Vec::new();
        self.residuals(d, oe, &mut r);
        let n = d.phi.len();
        let mut y = Vec::with_capacity(r.len());
        let mut s = self.delay;
        while s + oe.horizon < n {
            y.extend_from_slice(&d.phi[s + 1..s + oe.horizon + 1]);
            s += oe.stride.max(1);
        }
        let mean = y.iter().sum::<f64>() / y.len().max(1) as f64;
        let spread = y.iter().map(|v| (v - mean).powi(2)).sum::<f64>().sqrt();
        let err = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        100.0 * (1.0 - err / spread)
    }
}

fn check(d: &TiltData, delay: usize, need: usize) -> Result<(), TiltFitError> {
    let n = d.phi.len();
    if d.omega.len() != n || d.u.len() != n {
        return Err(TiltFitError(format!(
            "omega, phi and u differ in length ({}, {n}, {})",
            d.omega.len(),
            d.u.len()
        )));
    }
    if n < delay + need {
        return Err(TiltFitError(format!(
            "{n} samples: the fit needs at least {} (delay {delay} + {need})",
            delay + need
        )));
    }
    Ok(())
}

/// Least-squares one-step prediction-error fit with input delay `delay`.
pub fn fit_prediction_error(d: &TiltData, delay: usize) -> Result<TiltModel, TiltFitError> {
    check(d, delay, 10)?;
    let mut g = Matrix3::zeros();
    let mut h = [Vector3::zeros(), Vector3::zeros()];
    for k in delay..d.phi.len() - 1 {
        let z = Vector3::new(d.omega[k], d.phi[k], d.u[k - delay]);
        g += z * z.transpose();
        h[0] += z * d.omega[k + 1];
        h[1] += z * d.phi[k + 1];
    }
    let chol = g.cholesky().ok_or_else(|| {
        TiltFitError(
            "the regressors (tilt rate, tilt, delayed input) are linearly dependent: the data do not excite the model".into(),
        )
    })?;
    let r0 = chol.solve(&h[0]);
    let r1 = chol.solve(&h[1]);
    Ok(TiltModel {
        a: [[r0[0], r0[1]], [r1[0], r1[1]]],
        b: [r0[2], r1[2]],
        delay,
    })
}

/// Levenberg-Marquardt from `p0`; returns the parameters and their cost.
fn levenberg_marquardt(
    d: &TiltData,
    oe: &OutputError,
    delay: usize,
    p0: [f64; 6],
) -> ([f64; 6], f64) {
    let mut p = p0;
    let mut r = Vec::new();
    let mut rp = Vec::new();
    TiltModel::from_params(&p, delay).residuals(d, oe, &mut r);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut mu = 1e-3;
    for _ in 0..oe.iterations {
        let m = r.len();
        let mut jac = DMatrix::zeros(m, 6);
        for j in 0..6 {
            let h = 1e-7 * p[j].abs().max(1e-3);
            let mut q = p;
            q[j] += h;
            TiltModel::from_params(&q, delay).residuals(d, oe, &mut rp);
            for i in 0..m {
                jac[(i, j)] = (rp[i] - r[i]) / h;
            }
        }
        let jt = jac.transpose();
        let jtj = &jt * &jac;
        let g = &jt * DVector::from_column_slice(&r);
        let mut improved = false;
        for _ in 0..10 {
            let mut lhs = jtj.clone();
            for j in 0..6 {
                lhs[(j, j)] += mu * jtj[(j, j)].max(1e-12);
            }
            let Some(step) = lhs.cholesky().map(|c| c.solve(&g)) else {
                mu *= 10.0;
                continue;
            };
            let mut q = p;
            for j in 0..6 {
                q[j] -= step[j];
            }
            TiltModel::from_params(&q, delay).residuals(d, oe, &mut rp);
            let c: f64 = rp.iter().map(|v| v * v).sum();
            if c.is_finite() && c < cost {
                let done = (cost - c) <= 1e-12 * cost;
                p = q;
                cost = c;
                std::mem::swap(&mut r, &mut rp);
                mu = (mu / 10.0).max(1e-12);
                improved = !done;
                break;
            }
            mu *= 10.0;
        }
        if !improved {
            break;
        }
    }
    (p, cost)
}

/// The output-error refinement of `start` on `d` (see the module docs).
pub fn refine_output_error(
    d: &TiltData,
    start: &TiltModel,
    oe: &OutputError,
) -> Result<Refined, TiltFitError> {
    check(d, start.delay, oe.horizon + 1)?;
    let p0 = start.params();
    let mut r = Vec::new();
    start.residuals(d, oe, &mut r);
    let cost_before: f64 = r.iter().map(|v| v * v).sum();
    let simulations = r.len() / oe.horizon.max(1);
    let mut best = (p0, cost_before);
    // Perturbed starts: a fixed sequence of +-10 % scalings (no random state to seed).
    for s in 0..oe.starts.max(1) {
        let p = if s == 0 {
            p0
        } else {
            let mut p = p0;
            for (j, v) in p.iter_mut().enumerate() {
                let sign = if (s + j) % 2 == 0 { 1.0 } else { -1.0 };
                *v *= 1.0 + 0.1 * sign * ((s + 2 * j) % 3) as f64 / 2.0;
            }
            p
        };
        let (p, c) = levenberg_marquardt(d, oe, start.delay, p);
        if c < best.1 {
            best = (p, c);
        }
    }
    Ok(Refined {
        model: TiltModel::from_params(&best.0, start.delay),
        cost_before,
        cost_after: best.1,
        simulations,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn truth() -> TiltModel {
        // A discretised unstable tilt pair: poles 1.06 and 0.93.
        TiltModel {
            a: [[0.99, 0.55], [0.0099, 1.0]],
            b: [-0.3, -0.0015],
            delay: 4,
        }
    }

    /// Data of `m` under a switching law that keeps it near upright, plus a small known
    /// disturbance on the rate, so the output-error and prediction-error fits differ.
    fn data(m: &TiltModel, n: usize, noise: f64) -> TiltData {
        let mut d = TiltData::default();
        let mut x: Vector2<f64> = Vector2::new(0.0, 0.01);
        let mut sign: f64 = 1.0;
        for k in 0..n {
            if x[1] + 0.05 * x[0] > 0.005 {
                sign = 1.0;
            } else if x[1] + 0.05 * x[0] < -0.005 {
                sign = -1.0;
            }
            let u = sign * if x[0].signum() == sign { 0.2 } else { 0.1 };
            d.omega
                .push(x[0] + noise * ((k * 7919 % 101) as f64 / 50.0 - 1.0));
            d.phi.push(x[1]);
            d.u.push(u);
            let ud = if k >= m.delay { d.u[k - m.delay] } else { 0.0 };
            x = m.step(x, ud);
        }
        d
    }

    #[test]
    fn exact_data_give_the_model_back() {
        let m = truth();
        let d = data(&m, 2000, 0.0);
        let pe = fit_prediction_error(&d, 4).unwrap();
        for (a, b) in pe.params().iter().zip(m.params()) {
            assert!((a - b).abs() < 1e-9, "{:?} vs {:?}", pe, m);
        }
        let oe = OutputError {
            horizon: 30,
            stride: 10,
            starts: 2,
            iterations: 20,
        };
        assert!(pe.fit_percent(&d, &oe) > 99.999);
        let p = m.dominant_real_pole().unwrap();
        let a = m.a_matrix();
        assert!((a - Matrix2::identity() * p).determinant().abs() < 1e-12);
    }

    #[test]
    fn output_error_refinement_lowers_the_simulation_error() {
        let m = truth();
        let d = data(&m, 3000, 2e-3);
        let pe = fit_prediction_error(&d, 4).unwrap();
        let oe = OutputError {
            horizon: 30,
            stride: 10,
            starts: 3,
            iterations: 30,
        };
        let r = refine_output_error(&d, &pe, &oe).unwrap();
        assert!(r.cost_after <= r.cost_before, "{r:?}");
        let p = r.model.dominant_real_pole().unwrap();
        let t = m.dominant_real_pole().unwrap();
        assert!(((p - 1.0) / (t - 1.0) - 1.0).abs() < 0.1, "{p} vs {t}");
    }

    #[test]
    fn short_or_unequal_data_are_errors() {
        let d = TiltData {
            omega: vec![0.0; 5],
            phi: vec![0.0; 5],
            u: vec![0.0; 5],
        };
        assert!(fit_prediction_error(&d, 4).unwrap_err().0.contains("needs"));
        let d = TiltData {
            omega: vec![0.0; 50],
            phi: vec![0.0; 49],
            u: vec![0.0; 50],
        };
        assert!(fit_prediction_error(&d, 4)
            .unwrap_err()
            .0
            .contains("length"));
    }
}

//! The tilt model of a balancing robot, after Okulski & Lawrynczuk (2018):
//! `x = (omega, phi)` (tilt rate, tilt) or `x = (omega, phi, v)` with the forward speed `v` as a
//! third state, `x(k+1) = A x(k) + B u(k - delay)`, output `phi`. The paper's model is the
//! two-state one; the third state is for voltage-driven motors, whose back EMF makes the torque
//! depend on the wheel speed `v / r - omega`: without `v` the tilt dynamics are not a function of
//! the model's state.
//!
//! - [`fit_prediction_error`]: the one-step prediction-error fit, which for this model with every
//!   state measured is linear least squares per row (`[x(k), u(k - delay)] -> x(k+1)`).
//! - [`refine_output_error`]: the output-error refinement: minimise the squared tilt error (plus
//!   `speed_weight` times the squared speed error) of many independent `horizon`-step
//!   simulations, each started from the measured state at a start point along the data (every
//!   `stride` samples), by Levenberg-Marquardt on the entries of `A` and `B` (forward-difference
//!   Jacobian, multiplicative damping), from the prediction-error fit and from `starts - 1`
//!   fixed perturbations of it; the best is kept.
//! - [`TiltModel::fit_percent`]: the NRMSE fit in percent of the tilt of the same multi-start
//!   simulations on other data (`100 (1 - |y - y_hat| / |y - mean y|)`).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A model state `(omega, phi, v)`; `v` is 0 and unused in a two-state model.
pub type TiltState = [f64; 3];

/// The model (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltModel {
    /// Rows of `A` (state order tilt rate, tilt[, speed]): 2 x 2 or 3 x 3.
    pub a: Vec<Vec<f64>>,
    /// `B`, one entry per state.
    pub b: Vec<f64>,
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
    /// Forward speed (m/s): empty for the two-state model.
    pub speed: Vec<f64>,
    /// Command applied by the controller at the sample (before the plant's delay).
    pub u: Vec<f64>,
}

impl TiltData {
    /// The measured state at sample `k`.
    pub fn state(&self, k: usize) -> TiltState {
        [
            self.omega[k],
            self.phi[k],
            self.speed.get(k).copied().unwrap_or(0.0),
        ]
    }

    /// States of the model these data give (2, or 3 with the speed).
    pub fn states(&self) -> usize {
        if self.speed.is_empty() {
            2
        } else {
            3
        }
    }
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
    /// Weight of the squared speed error beside the tilt's (three-state models; the paper's
    /// criterion is the tilt alone: 0).
    pub speed_weight: f64,
}

/// What the refinement did.
#[derive(Debug, Clone)]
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

/// Data or a model that cannot be used: too short, unequal lengths, degenerate, wrong shape.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{0}")]
pub struct TiltFitError(pub String);

impl TiltModel {
    /// Number of states (2 or 3).
    pub fn states(&self) -> usize {
        self.b.len()
    }

    /// Checks the shape (2 x 2 or 3 x 3 `A`, `B` of the same length) and that every entry is
    /// finite.
    pub fn validate(&self) -> Result<(), TiltFitError> {
        let n = self.b.len();
        if !(n == 2 || n == 3) || self.a.len() != n || self.a.iter().any(|r| r.len() != n) {
            return Err(TiltFitError(format!(
                "model.a must be 2 x 2 or 3 x 3 and model.b as long as a's side (b has {n} entries, a {} rows of lengths {:?})",
                self.a.len(),
                self.a.iter().map(Vec::len).collect::<Vec<_>>()
            )));
        }
        if !self
            .a
            .iter()
            .flatten()
            .chain(&self.b)
            .all(|v| v.is_finite())
        {
            return Err(TiltFitError("model.a and model.b must be finite".into()));
        }
        Ok(())
    }

    /// `A` as a matrix.
    pub fn a_matrix(&self) -> DMatrix<f64> {
        let n = self.states();
        DMatrix::from_fn(n, n, |i, j| self.a[i][j])
    }

    /// Eigenvalues of `A` as `(re, im)` pairs, largest real part first.
    pub fn poles(&self) -> Vec<(f64, f64)> {
        let mut p: Vec<(f64, f64)> = self
            .a_matrix()
            .complex_eigenvalues()
            .iter()
            .map(|c| (c.re, c.im))
            .collect();
        p.sort_by(|x, y| y.0.total_cmp(&x.0));
        p
    }

    /// The largest real pole (the unstable one of a balancing robot), if it is real.
    pub fn dominant_real_pole(&self) -> Option<f64> {
        let p = self.poles();
        let top = p.first()?;
        (top.1.abs() <= 1e-12 * top.0.abs().max(1.0)).then_some(top.0)
    }

    fn params(&self) -> Vec<f64> {
        self.a.iter().flatten().chain(&self.b).copied().collect()
    }

    fn from_params(p: &[f64], n: usize, delay: usize) -> TiltModel {
        TiltModel {
            a: (0..n).map(|i| p[i * n..(i + 1) * n].to_vec()).collect(),
            b: p[n * n..n * n + n].to_vec(),
            delay,
        }
    }

    /// One step.
    pub fn step(&self, x: &TiltState, u: f64) -> TiltState {
        let mut out = [0.0; 3];
        for (i, row) in self.a.iter().enumerate() {
            out[i] = row.iter().zip(x).map(|(a, x)| a * x).sum::<f64>() + self.b[i] * u;
        }
        out
    }

    /// Tilt errors (and weighted speed errors) of every `horizon`-step simulation from the
    /// start points, appended to `out`.
    fn residuals(&self, d: &TiltData, oe: &OutputError, out: &mut Vec<f64>) {
        out.clear();
        let n = d.phi.len();
        let w = (self.states() == 3 && oe.speed_weight > 0.0).then(|| oe.speed_weight.sqrt());
        let mut s = self.delay;
        while s + oe.horizon < n {
            let mut x = d.state(s);
            for i in 0..oe.horizon {
                x = self.step(&x, d.u[s + i - self.delay]);
                out.push(x[1] - d.phi[s + i + 1]);
                if let Some(w) = w {
                    out.push(w * (x[2] - d.speed[s + i + 1]));
                }
            }
            s += oe.stride.max(1);
        }
    }

    /// NRMSE fit (%) of the tilt of the multi-start simulations on `d`.
    pub fn fit_percent(&self, d: &TiltData, oe: &OutputError) -> f64 {
        let tilt_only = OutputError {
            speed_weight: 0.0,
            ..*oe
        };
        let mut r = Vec::new();
        self.residuals(d, &tilt_only, &mut r);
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
    if d.omega.len() != n || d.u.len() != n || !(d.speed.is_empty() || d.speed.len() == n) {
        return Err(TiltFitError(format!(
            "omega, phi, speed and u differ in length ({}, {n}, {}, {})",
            d.omega.len(),
            d.speed.len(),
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

/// Least-squares one-step prediction-error fit with input delay `delay`: two states, or three
/// when `d` has the speed.
pub fn fit_prediction_error(d: &TiltData, delay: usize) -> Result<TiltModel, TiltFitError> {
    check(d, delay, 10)?;
    let n = d.states();
    let mut g = DMatrix::zeros(n + 1, n + 1);
    let mut h = DMatrix::zeros(n + 1, n);
    let mut z = DVector::zeros(n + 1);
    for k in delay..d.phi.len() - 1 {
        let (x, next) = (d.state(k), d.state(k + 1));
        z.rows_mut(0, n).copy_from_slice(&x[..n]);
        z[n] = d.u[k - delay];
        g.ger(1.0, &z, &z, 1.0);
        for (i, v) in next.iter().take(n).enumerate() {
            h.column_mut(i).axpy(*v, &z, 1.0);
        }
    }
    let chol = g.cholesky().ok_or_else(|| {
        TiltFitError(
            "the regressors (the states and the delayed input) are linearly dependent: the data do not excite the model".into(),
        )
    })?;
    let r = chol.solve(&h);
    Ok(TiltModel {
        a: (0..n)
            .map(|i| (0..n).map(|j| r[(j, i)]).collect())
            .collect(),
        b: (0..n).map(|i| r[(n, i)]).collect(),
        delay,
    })
}

/// Levenberg-Marquardt from `p0`; returns the parameters and their cost.
fn levenberg_marquardt(
    d: &TiltData,
    oe: &OutputError,
    n: usize,
    delay: usize,
    p0: Vec<f64>,
) -> (Vec<f64>, f64) {
    let np = p0.len();
    let mut p = p0;
    let mut r = Vec::new();
    let mut rp = Vec::new();
    TiltModel::from_params(&p, n, delay).residuals(d, oe, &mut r);
    let mut cost: f64 = r.iter().map(|v| v * v).sum();
    let mut mu = 1e-3;
    for _ in 0..oe.iterations {
        let m = r.len();
        let mut jac = DMatrix::zeros(m, np);
        for j in 0..np {
            let h = 1e-7 * p[j].abs().max(1e-3);
            let mut q = p.clone();
            q[j] += h;
            TiltModel::from_params(&q, n, delay).residuals(d, oe, &mut rp);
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
            for j in 0..np {
                lhs[(j, j)] += mu * jtj[(j, j)].max(1e-12);
            }
            let Some(step) = lhs.cholesky().map(|c| c.solve(&g)) else {
                mu *= 10.0;
                continue;
            };
            let q: Vec<f64> = p.iter().zip(step.iter()).map(|(p, s)| p - s).collect();
            TiltModel::from_params(&q, n, delay).residuals(d, oe, &mut rp);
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
    start.validate()?;
    check(d, start.delay, oe.horizon + 1)?;
    let n = start.states();
    if n > d.states() {
        return Err(TiltFitError(format!(
            "a {n}-state model needs the speed in the data"
        )));
    }
    let p0 = start.params();
    let mut r = Vec::new();
    start.residuals(d, oe, &mut r);
    let cost_before: f64 = r.iter().map(|v| v * v).sum();
    let per_sim = if n == 3 && oe.speed_weight > 0.0 {
        2
    } else {
        1
    };
    let simulations = r.len() / (oe.horizon.max(1) * per_sim);
    let mut best = (p0.clone(), cost_before);
    // Perturbed starts: a fixed sequence of +-10 % scalings (no random state to seed).
    for s in 0..oe.starts.max(1) {
        let mut p = p0.clone();
        if s > 0 {
            for (j, v) in p.iter_mut().enumerate() {
                let sign = if (s + j) % 2 == 0 { 1.0 } else { -1.0 };
                *v *= 1.0 + 0.1 * sign * ((s + 2 * j) % 3) as f64 / 2.0;
            }
        }
        let (p, c) = levenberg_marquardt(d, oe, n, start.delay, p);
        if c < best.1 {
            best = (p, c);
        }
    }
    Ok(Refined {
        model: TiltModel::from_params(&best.0, n, start.delay),
        cost_before,
        cost_after: best.1,
        simulations,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn truth() -> TiltModel {
        // A discretised unstable tilt pair: poles 1.06 and 0.93.
        TiltModel {
            a: vec![vec![0.99, 0.55], vec![0.0099, 1.0]],
            b: vec![-0.3, -0.0015],
            delay: 4,
        }
    }

    /// A three-state model: the pair above with a speed state that feeds back into the rate
    /// (back EMF) and is driven by the tilt and the input.
    pub(crate) fn truth3() -> TiltModel {
        TiltModel {
            a: vec![
                vec![0.99, 0.55, 0.02],
                vec![0.0099, 1.0, 0.0001],
                vec![-0.002, 0.05, 0.995],
            ],
            b: vec![-0.3, -0.0015, 0.01],
            delay: 4,
        }
    }

    /// Data of `m` under a switching law that keeps it near upright, plus a small known
    /// disturbance on the rate, so the output-error and prediction-error fits differ.
    fn data(m: &TiltModel, n: usize, noise: f64) -> TiltData {
        let mut d = TiltData::default();
        let mut x: TiltState = [0.0, 0.01, 0.0];
        let mut sign: f64 = 1.0;
        for k in 0..n {
            let s = x[1] + 0.05 * x[0] + 0.02 * x[2];
            if s > 0.005 {
                sign = 1.0;
            } else if s < -0.005 {
                sign = -1.0;
            }
            let u = sign * if x[0].signum() == sign { 0.2 } else { 0.1 };
            d.omega
                .push(x[0] + noise * ((k * 7919 % 101) as f64 / 50.0 - 1.0));
            d.phi.push(x[1]);
            if m.states() == 3 {
                d.speed.push(x[2]);
            }
            d.u.push(u);
            let ud = if k >= m.delay { d.u[k - m.delay] } else { 0.0 };
            x = m.step(&x, ud);
        }
        d
    }

    fn oe(starts: usize, iterations: usize) -> OutputError {
        OutputError {
            horizon: 30,
            stride: 10,
            starts,
            iterations,
            speed_weight: 0.0,
        }
    }

    #[test]
    fn exact_data_give_the_model_back() {
        for m in [truth(), truth3()] {
            let d = data(&m, 2000, 0.0);
            let pe = fit_prediction_error(&d, 4).unwrap();
            assert_eq!(pe.states(), m.states());
            for (a, b) in pe.params().iter().zip(m.params()) {
                assert!((a - b).abs() < 1e-8, "{:?} vs {:?}", pe, m);
            }
            assert!(pe.fit_percent(&d, &oe(2, 20)) > 99.999);
        }
    }

    #[test]
    fn the_dominant_pole_is_an_eigenvalue() {
        for m in [truth(), truth3()] {
            let p = m.dominant_real_pole().unwrap();
            let a = m.a_matrix();
            let n = m.states();
            assert!((a - DMatrix::identity(n, n) * p).determinant().abs() < 1e-12);
            // The largest: the trace is the sum of the poles, the others have smaller parts.
            let poles = m.poles();
            let sum: f64 = poles.iter().map(|p| p.0).sum();
            assert!((sum - m.a_matrix().trace()).abs() < 1e-12);
            assert!(poles.iter().all(|q| q.0 <= p));
        }
    }

    #[test]
    fn output_error_refinement_lowers_the_simulation_error() {
        for (m, w) in [(truth(), 0.0), (truth3(), 0.0), (truth3(), 1.0)] {
            let d = data(&m, 3000, 2e-3);
            let pe = fit_prediction_error(&d, 4).unwrap();
            let o = OutputError {
                speed_weight: w,
                ..oe(3, 30)
            };
            let r = refine_output_error(&d, &pe, &o).unwrap();
            assert!(r.cost_after <= r.cost_before, "{r:?}");
            let p = r.model.dominant_real_pole().unwrap();
            let t = m.dominant_real_pole().unwrap();
            assert!(((p - 1.0) / (t - 1.0) - 1.0).abs() < 0.1, "{p} vs {t}");
        }
    }

    #[test]
    fn short_or_unequal_data_and_bad_shapes_are_errors() {
        let d = TiltData {
            omega: vec![0.0; 5],
            phi: vec![0.0; 5],
            speed: vec![],
            u: vec![0.0; 5],
        };
        assert!(fit_prediction_error(&d, 4).unwrap_err().0.contains("needs"));
        let d = TiltData {
            omega: vec![0.0; 50],
            phi: vec![0.0; 49],
            speed: vec![],
            u: vec![0.0; 50],
        };
        assert!(fit_prediction_error(&d, 4)
            .unwrap_err()
            .0
            .contains("length"));
        let mut m = truth3();
        m.b.pop();
        assert!(m.validate().unwrap_err().0.contains("model.b"));
        let mut m = truth();
        m.a[1][0] = f64::NAN;
        assert!(m.validate().unwrap_err().0.contains("finite"));
        let d = data(&truth(), 500, 0.0);
        assert!(refine_output_error(&d, &truth3(), &oe(1, 1))
            .unwrap_err()
            .0
            .contains("speed"));
    }
}

//! `pfc`: Predictive Functional Control (Richalet), SISO.
//!
//! Internal model, run in parallel with the plant on the applied input: a first order plus
//! delay `K e^(-theta s) / (tau s + 1)` (zero-order hold at the control period:
//! `y_m(t+1) = a y_m(t) + K (1 - a) u(t)`, `a = exp(-Ts / tau)`, then `theta` samples of output
//! delay) or a discrete state space `x+ = A x + B u`, `y_m = C x` with an output delay. Stable
//! models only (an independent model of an unstable plant drifts).
//!
//! Delay: the plant output `theta` samples ahead is predicted Smith-fashion,
//! `y^_p(t+theta) = y_p(t) + y_m(t) - y_m(t-theta)` (`y_m` undelayed), and everything below is
//! counted from `t + theta`. Future inputs are a combination of basis functions,
//! `u(t+j) = sum_b mu_b B_b(j)` with `B(j) = 1, j, j^2` (step, ramp, parabola); the reference
//! trajectory is `w(h) = r(t+theta+h) - alpha^h (r(t+theta) - y^_p(t+theta))`; at the
//! coincidence points `h_i` the prediction
//!
//! `y^_p(t+theta+h) = y^_p(t+theta) + (C A^h x(t) - y_m(t)) + sum_b mu_b y_B_b(h)`
//!
//! (`y_B_b` the model's response from rest to basis `b`) is set equal to `w(h_i)` in the least
//! squares sense: `mu = (Y_B'Y_B)^-1 Y_B' d`, `d_i = w(h_i) - y^_p(t+theta) - C A^h_i x + y_m(t)`,
//! and `u(t) = mu_step` (the other bases are zero at `j = 0`). With one coincidence point `h`, a
//! step basis and the first-order model this is the textbook law
//!
//! `u(t) = (r - y^_p(t+theta)) (1 - alpha^h) / (K (1 - a^h)) + y_m(t) / K`.
//!
//! A constant setpoint is reached without offset under a constant disturbance and a gain
//! mismatch (the error `y_p - y_m` is fed back at every step).

use super::reference;
use super::settings::{Constraints, ReferenceSettings, SignalMap, Wiring};
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// PFC's internal model (`[controller.pfc.model]`, `kind = "first_order"` or `"state_space"`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum PfcModel {
    /// `K e^(-theta s) / (tau s + 1)`.
    FirstOrder {
        /// Static gain `K`.
        gain: f64,
        /// Time constant `tau` (s).
        time_constant: f64,
        /// Output delay `theta` in control periods (default 0).
        #[serde(default)]
        delay: usize,
    },
    /// Discrete `x+ = A x + B u`, `y = C x` at the control period, plus an output delay.
    StateSpace {
        /// `A`, rows (nx x nx).
        a: Vec<Vec<f64>>,
        /// `B`, rows (nx rows of one input).
        b: Vec<Vec<f64>>,
        /// `C`, one row of nx.
        c: Vec<Vec<f64>>,
        /// Output delay in control periods (default 0).
        #[serde(default)]
        delay: usize,
    },
}

/// A basis function of the future input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Basis {
    /// `B(j) = 1`.
    Step,
    /// `B(j) = j`.
    Ramp,
    /// `B(j) = j^2`.
    Parabola,
}

impl Basis {
    /// `B(j)`.
    pub fn at(self, j: usize) -> f64 {
        let j = j as f64;
        match self {
            Basis::Step => 1.0,
            Basis::Ramp => j,
            Basis::Parabola => j * j,
        }
    }
}

fn step_basis() -> Vec<Basis> {
    vec![Basis::Step]
}

/// `[controller.pfc]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PfcSettings {
    /// The internal model.
    pub model: PfcModel,
    /// Basis functions (default `["step"]`; must include `step`).
    #[serde(default = "step_basis")]
    pub basis: Vec<Basis>,
    /// Coincidence points `h_i >= 1` (samples after `t + theta`), increasing, at least as many
    /// as basis functions.
    pub coincidence: Vec<usize>,
    /// Reference trajectory: its time constant is PFC's main tuning (default 0).
    #[serde(default)]
    pub reference: ReferenceSettings,
    /// Signals and operating point.
    #[serde(default)]
    pub signals: SignalMap,
    /// Input bounds (only `u_min`, `u_max`; applied by clamping).
    #[serde(default)]
    pub constraints: Constraints,
}

/// The `pfc` controller.
#[derive(Debug, Clone)]
pub struct Pfc {
    wiring: Wiring,
    a: DMatrix<f64>,
    b: DVector<f64>,
    c: DVector<f64>,
    delay: usize,
    basis: Vec<Basis>,
    coincidence: Vec<usize>,
    /// `C A^h` of each coincidence point.
    cah: Vec<DVector<f64>>,
    /// `(Y_B'Y_B)^-1 Y_B'` (bases x points).
    solve: DMatrix<f64>,
    step_index: usize,
    alpha: f64,
    x: DVector<f64>,
    x_next: DVector<f64>,
    /// `y_m(t - k)`, `k = 0 ..= delay`.
    ym: Vec<f64>,
    d: DVector<f64>,
    u: f64,
    y: [f64; 1],
}

impl Pfc {
    /// Builds the controller (errors name `pfc.model.time_constant`, `pfc.coincidence`, ...).
    pub fn new(signals: &Signals, s: &PfcSettings) -> Result<Self, ControlError> {
        let cfg = |k: &str, m: String| ControlError::Config(format!("pfc.{k}: {m}"));
        let period = signals.period;
        let (a, b, c, delay) = internal_model(&s.model, period)?;
        let rho = crate::solve::eigen::spectral_radius(&a).unwrap_or(f64::INFINITY);
        if rho >= 1.0 {
            return Err(cfg(
                "model.a",
                format!("the model is not stable (largest pole modulus {rho:.6}); PFC's independent internal model needs a stable one"),
            ));
        }
        if !s.basis.contains(&Basis::Step) {
            return Err(cfg(
                "basis",
                "must include \"step\" (the only basis with B(0) != 0)".into(),
            ));
        }
        for (i, bi) in s.basis.iter().enumerate() {
            if s.basis[..i].contains(bi) {
                return Err(cfg("basis", format!("{bi:?} is given twice")));
            }
        }
        let h = &s.coincidence;
        if h.len() < s.basis.len() {
            return Err(cfg(
                "coincidence",
                format!(
                    "{} points for {} basis functions (need at least as many points)",
                    h.len(),
                    s.basis.len()
                ),
            ));
        }
        if h.first() == Some(&0) || h.windows(2).any(|w| w[1] <= w[0]) {
            return Err(cfg(
                "coincidence",
                format!("points must be >= 1 and increasing, got {h:?}"),
            ));
        }
        let hmax = *h.last().unwrap_or(&1);
        let nx = a.nrows();
        // Basis responses from rest and C A^h at the points.
        let mut yb = DMatrix::zeros(h.len(), s.basis.len());
        for (bi, basis) in s.basis.iter().enumerate() {
            let mut x = DVector::zeros(nx);
            for j in 0..hmax {
                x = &a * x + &b * basis.at(j);
                if let Some(p) = h.iter().position(|&hp| hp == j + 1) {
                    yb[(p, bi)] = c.dot(&x);
                }
            }
        }
        let mut cah = Vec::with_capacity(h.len());
        let mut row = c.clone();
        let at = a.transpose();
        for k in 1..=hmax {
            row = &at * row;
            if h.contains(&k) {
                cah.push(row.clone());
            }
        }
        let m = yb.transpose() * &yb;
        let solve = m
            .cholesky()
            .map(|ch| ch.solve(&yb.transpose()))
            .ok_or_else(|| {
                cfg(
                    "coincidence",
                    format!("the basis responses at the points {h:?} are linearly dependent: move or add points"),
                )
            })?;
        let wiring = Wiring::new("pfc", signals, &s.signals, &s.constraints, 1, 1)?;
        let alpha = s.reference.alpha(period, "pfc")?;
        let step_index = s.basis.iter().position(|b| *b == Basis::Step).unwrap_or(0);
        Ok(Pfc {
            wiring,
            x: DVector::zeros(nx),
            x_next: DVector::zeros(nx),
            a,
            b,
            c,
            delay,
            basis: s.basis.clone(),
            coincidence: h.clone(),
            cah,
            solve,
            step_index,
            alpha,
            ym: vec![0.0; delay + 1],
            d: DVector::zeros(h.len()),
            u: 0.0,
            y: [0.0],
        })
    }

    /// The gain row: `u(t) = k' d` over the coincidence points.
    pub fn gain(&self) -> Vec<f64> {
        self.solve.row(self.step_index).iter().copied().collect()
    }

    /// The internal model's (undelayed) output now.
    pub fn model_output(&self) -> f64 {
        self.c.dot(&self.x)
    }
}

impl Controller for Pfc {
    fn name(&self) -> &str {
        "pfc"
    }

    fn preview_len(&self) -> usize {
        self.delay + self.coincidence.last().copied().unwrap_or(1) + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.x.fill(0.0);
        self.ym.fill(0.0);
        self.u = 0.0;
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = self.wiring.observe(obs, reference, &mut self.y)?;
        let ym = self.c.dot(&self.x);
        super::prediction::push_front(&mut self.ym, ym);
        let theta = self.delay;
        let yp = self.y[0] + ym - self.ym[theta];
        let r0 = self.wiring.reference(reference, theta, 0);
        for (i, &h) in self.coincidence.iter().enumerate() {
            let w = reference::exponential(
                self.alpha,
                yp,
                r0,
                self.wiring.reference(reference, theta + h, 0),
                h,
            );
            self.d[i] = w - yp - self.cah[i].dot(&self.x) + ym;
        }
        let mu0 = self.solve.row(self.step_index).tr_dot(&self.d);
        self.u = self.wiring.clamp(0, mu0);
        let mut diag = Diagnostics {
            status: SolveStatus::Solved,
            ..Default::default()
        };
        let mu = &self.solve * &self.d;
        let hmax = self.coincidence.last().copied().unwrap_or(1);
        diag.planned_inputs = Some(self.wiring.plan_matrix(hmax, |_, j| {
            self.basis
                .iter()
                .zip(mu.iter())
                .map(|(b, m)| m * b.at(j))
                .sum()
        }));
        self.x_next.gemv(1.0, &self.a, &self.x, 0.0);
        self.x_next.axpy(self.u, &self.b, 1.0);
        std::mem::swap(&mut self.x, &mut self.x_next);
        diag.extra = vec![("model_output", ym), ("mu_step", mu0)];
        diag.solve_time = t0.elapsed();
        Ok(Command {
            u: self.wiring.command(&[self.u]),
            diag,
        })
    }
}

/// A, B, C and the input delay (samples) of PFC's independent internal model.
type InternalModel = (DMatrix<f64>, DVector<f64>, DVector<f64>, usize);

/// The internal model (A, B, C, delay) of a PFC setting: a first-order lag discretised at the
/// control period, or the given state space; every entry checked.
fn internal_model(model: &PfcModel, period: f64) -> Result<InternalModel, ControlError> {
    let cfg = |k: &str, m: String| ControlError::Config(format!("pfc.{k}: {m}"));
    Ok(match model {
        PfcModel::FirstOrder {
            gain,
            time_constant,
            delay,
        } => {
            if !(gain.is_finite() && *gain != 0.0) {
                return Err(cfg(
                    "model.gain",
                    format!("must be finite and non-zero, got {gain}"),
                ));
            }
            if !(time_constant.is_finite() && *time_constant > 0.0) {
                return Err(cfg(
                    "model.time_constant",
                    format!("must be finite and > 0 (s), got {time_constant}"),
                ));
            }
            if !(period.is_finite() && period > 0.0) {
                return Err(cfg(
                    "model",
                    format!("needs a control period > 0, got {period}"),
                ));
            }
            let p = (-period / time_constant).exp();
            (
                DMatrix::from_element(1, 1, p),
                DVector::from_element(1, gain * (1.0 - p)),
                DVector::from_element(1, 1.0),
                *delay,
            )
        }
        PfcModel::StateSpace { a, b, c, delay } => {
            let nx = a.len();
            if nx == 0 || a.iter().any(|r| r.len() != nx) {
                return Err(cfg(
                    "model.a",
                    format!("must be square and non-empty (got {nx} rows)"),
                ));
            }
            if b.len() != nx || b.iter().any(|r| r.len() != 1) {
                return Err(cfg("model.b", format!("must be {nx} rows of one input")));
            }
            if c.len() != 1 || c[0].len() != nx {
                return Err(cfg("model.c", format!("must be one row of {nx}")));
            }
            let am = DMatrix::from_fn(nx, nx, |i, j| a[i][j]);
            let bm = DVector::from_fn(nx, |i, _| b[i][0]);
            let cm = DVector::from_fn(nx, |j, _| c[0][j]);
            if am
                .iter()
                .chain(bm.iter())
                .chain(cm.iter())
                .any(|v| !v.is_finite())
            {
                return Err(cfg("model", "entries must be finite".into()));
            }
            (am, bm, cm, *delay)
        }
    })
}

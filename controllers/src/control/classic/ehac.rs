//! `ehac`: Extended Horizon Adaptive Control (Ydstie), SISO: one costed point.
//!
//! Model `A y(t) = z^-d B u(t)` with the incremental predictor of the CARIMA form (`C = 1`):
//!
//! `y^(t+N|t) = f_N + sum_(j=0..N-d) alpha_j Delta u(t+j)`, `f_N = F_N y(t) + Gamma_N Delta u(t-1)`,
//! `alpha_j = g_(N-j)` (the step response),
//!
//! and the moves make the output reach the reference at `t + N` exactly:
//! - `min_increments` (the paper's cost (4)): the least-norm moves
//!   `Delta u(t+j) = alpha_j (w(t+N) - f_N) / sum_j alpha_j^2`, of which the first is applied;
//! - `constant_input`: one move, the input then held, `Delta u(t) = (w(t+N) - f_N) / alpha_0`.
//!
//! `N` is the only tuning; it must be at least the delay (`alpha_0 = g_N != 0`).

use super::prediction::push_front;
use super::settings::{Constraints, ReferenceSettings, SignalMap, Wiring};
use crate::iomodel::{Carima, Predictor, TransferFunction};
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use serde::{Deserialize, Serialize};

/// Which moves reach the point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EhacStrategy {
    /// Least `sum Delta u^2` over `Delta u(t) .. Delta u(t+N-d)`.
    #[default]
    MinIncrements,
    /// One move, the input held after it.
    ConstantInput,
}

fn five() -> usize {
    5
}

/// `[controller.ehac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EhacSettings {
    /// The process model.
    pub model: TransferFunction,
    /// Horizon `N >= delay` (default 5).
    #[serde(default = "five")]
    pub n: usize,
    /// Strategy (default `min_increments`).
    #[serde(default)]
    pub strategy: EhacStrategy,
    /// Reference trajectory (default: the setpoint preview).
    #[serde(default)]
    pub reference: ReferenceSettings,
    /// Signals and operating point.
    #[serde(default)]
    pub signals: SignalMap,
    /// Input bounds (only `u_min`, `u_max`; applied by clamping).
    #[serde(default)]
    pub constraints: Constraints,
}

/// The `ehac` controller.
#[derive(Debug, Clone)]
pub struct Ehac {
    wiring: Wiring,
    n: usize,
    alpha_j: Vec<f64>,
    kappa: f64,
    kf: Vec<f64>,
    kg: Vec<f64>,
    y_hist: Vec<f64>,
    du_hist: Vec<f64>,
    u: f64,
    y: [f64; 1],
    w: [f64; 1],
    alpha: f64,
    started: bool,
}

impl Ehac {
    /// Builds the controller (errors name `ehac.n`, `ehac.model.delay`, ...).
    pub fn new(signals: &Signals, s: &EhacSettings) -> Result<Self, ControlError> {
        s.model.validate().map_err(|e| e.within("ehac.model"))?;
        if s.n < s.model.delay {
            return Err(ControlError::Config(format!(
                "ehac.n: the horizon N = {} is shorter than the delay d = {} (the output cannot be moved by t + N)",
                s.n, s.model.delay
            )));
        }
        let model = Carima::new(vec![vec![s.model.clone()]], Vec::new())
            .map_err(|e| e.within("ehac.model"))?;
        let p = Predictor::new(&model.row(0), &[1.0], s.n).map_err(|e| e.within("ehac.model"))?;
        let n = s.n;
        // alpha_j = g_(N-j), j = 0 ..= N - d.
        let alpha_j: Vec<f64> = (0..=n - s.model.delay).map(|j| p.g[0][n - j - 1]).collect();
        let a0 = alpha_j[0];
        if !(a0.is_finite() && a0 != 0.0) {
            return Err(ControlError::Config(format!(
                "ehac.n: the step response at N = {n} is {a0}: no move reaches the point (choose another N)"
            )));
        }
        let kappa = match s.strategy {
            EhacStrategy::MinIncrements => a0 / alpha_j.iter().map(|v| v * v).sum::<f64>(),
            EhacStrategy::ConstantInput => 1.0 / a0,
        };
        let kf = p.dioph.f[n - 1].iter().map(|v| kappa * v).collect();
        let kg = p.gamma[0][n - 1].iter().map(|v| kappa * v).collect();
        let wiring = Wiring::new("ehac", signals, &s.signals, &s.constraints, 1, 1)?;
        let alpha = s.reference.alpha(wiring.period, "ehac")?;
        let alpha_j = match s.strategy {
            EhacStrategy::MinIncrements => alpha_j,
            EhacStrategy::ConstantInput => vec![a0],
        };
        Ok(Ehac {
            wiring,
            n,
            kappa,
            y_hist: vec![0.0; p.f_len()],
            du_hist: vec![0.0; p.gamma_len(0)],
            kf,
            kg,
            alpha_j,
            u: 0.0,
            y: [0.0],
            w: [0.0],
            alpha,
            started: false,
        })
    }

    /// `Delta u(t) = kappa (w(t+N) - f_N)`: `kappa` (`alpha_0 / sum alpha_j^2` or `1 / alpha_0`).
    pub fn kappa(&self) -> f64 {
        self.kappa
    }

    /// The coefficients `alpha_j` of the moves in `y^(t+N|t)` (one for `constant_input`).
    pub fn alpha(&self) -> &[f64] {
        &self.alpha_j
    }
}

impl Controller for Ehac {
    fn name(&self) -> &str {
        "ehac"
    }

    fn preview_len(&self) -> usize {
        self.n + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.started = false;
        self.du_hist.fill(0.0);
        self.u = 0.0;
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = self.wiring.observe(obs, reference, &mut self.y)?;
        if !self.started {
            self.started = true;
            self.y_hist.fill(self.y[0]);
        }
        push_front(&mut self.y_hist, self.y[0]);
        self.wiring.filtered_reference(
            reference,
            0,
            self.alpha,
            self.y[0],
            self.n..=self.n,
            &mut self.w,
        );
        let kf: f64 = self.kf.iter().zip(&self.y_hist).map(|(a, b)| a * b).sum();
        let kg: f64 = self.kg.iter().zip(&self.du_hist).map(|(a, b)| a * b).sum();
        let du = self.kappa * self.w[0] - kf - kg;
        let u_before = self.u;
        self.u = self.wiring.clamp(0, self.u + du);
        push_front(&mut self.du_hist, self.u - u_before);
        // The planned moves are proportional to alpha_j (first one du).
        let scale = du / self.alpha_j[0];
        let mut acc = u_before;
        let plan: Vec<f64> = self
            .alpha_j
            .iter()
            .map(|a| {
                acc += a * scale;
                acc
            })
            .collect();
        let diag = Diagnostics {
            status: SolveStatus::Solved,
            planned_inputs: Some(self.wiring.plan_matrix(plan.len(), |_, m| plan[m])),
            extra: vec![("free_response", kf / self.kappa + kg / self.kappa)],
            solve_time: t0.elapsed(),
            ..Default::default()
        };
        Ok(Command {
            u: self.wiring.command(&[self.u]),
            diag,
        })
    }
}

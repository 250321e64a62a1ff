//! `mac`: Model Algorithmic Control (Richalet's MPHC / IDCOM), SISO and MIMO.
//!
//! Model: a truncated impulse response `h_k` ([`ImpulseResponse`], died out by its stated length
//! `N`). The decision variables are the inputs themselves, `u(t) .. u(t+P-1)` over the whole
//! horizon `P = N2` (no control horizon). With the filtered disturbance
//! `n_f(t) = beta n_f(t-1) + (1 - beta) (y_m(t) - y^(t|t))`, `y^(t|t) = sum_(k=1..N) h_k u(t-k)`:
//!
//! `y^(t+j|t) = sum_(k=1..j) h_k u(t+j-k) + f(t+j)`, `f(t+j) = sum_(k>=1) h_(k+j) u(t-k) + n_f(t)`,
//!
//! and the inputs minimise `sum_j delta |y^ - w|^2 + lambda sum u^2` with the first-order
//! reference trajectory `w` (`alpha`, the main tuning). Inputs are clamped to their bounds and the
//! model is driven by the applied input (anti-windup by construction).
//!
//! # No integral action
//! Penalising `u` rather than `Delta u` leaves an offset. At a steady state (`u = u_s`,
//! `y = y_s = K u_s + d`, `K = sum h_k`, load `d` on the output, setpoint `r`, `n_f = d`):
//! `w_j - f_j = (1 - alpha^j) (r - y_s) + S_j u_s` with the step response `S_j = h_1 + .. + h_j`,
//! so `u_s = k'(w - f)` (`k` the gain row) gives
//!
//! `e_ss = r - y_s = (r - d) (1 - k'S) / (1 - k'S + K sum_j k_j (1 - alpha^j))`.
//!
//! With `lambda = 0` and `h_1 != 0`, `k'S = 1` (`k` is the first row of `H^-1` and `S = H 1`)
//! and the offset vanishes; with `lambda > 0`, `k'S < 1`. The set-point error and the load error
//! follow the same expression in `r - d` ([`Mac::steady_state_error`]).

use super::dmc::settle_tolerance;
use super::prediction::{dynamic_matrix, push_front, Core, Free, Horizon, Layout, MoveOptimizer};
use super::settings::{Constraints, PerChannel, ReferenceSettings, SignalMap, Wiring};
use crate::control::settings::classic_horizon;
use crate::iomodel::ImpulseResponse;
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

fn lambda_default() -> PerChannel {
    PerChannel::All(0.1)
}
fn unit() -> PerChannel {
    PerChannel::All(1.0)
}
fn yes() -> bool {
    true
}

/// `[controller.mac]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MacSettings {
    /// The impulse-response model.
    pub model: ImpulseResponse,
    /// Prediction horizon `P` (costed samples `1 ..= P`, inputs `u(t) .. u(t+P-1)`; default 10).
    #[serde(default = "classic_horizon")]
    pub n2: usize,
    /// Input weight `lambda` per input (default 0.1; `lambda > 0` leaves an offset).
    #[serde(default = "lambda_default")]
    pub lambda: PerChannel,
    /// Tracking weight `delta` per output (default 1).
    #[serde(default = "unit")]
    pub output_weight: PerChannel,
    /// Disturbance filter `beta` in `[0, 1)` (default 0: unfiltered).
    #[serde(default)]
    pub disturbance_filter: f64,
    /// Reference trajectory: its time constant is MAC's main tuning (default 0).
    #[serde(default)]
    pub reference: ReferenceSettings,
    /// Signals and operating point (input bounds: `constraints.u_min`, `u_max`, by clamping).
    #[serde(default)]
    pub signals: SignalMap,
    /// Input bounds (only `u_min`, `u_max`; applied by clamping).
    #[serde(default)]
    pub constraints: Constraints,
    /// Relative tolerance of the settling check (default 0.01).
    #[serde(default = "settle_tolerance")]
    pub settle_tolerance: f64,
    /// Compute the planned inputs and predicted outputs for the diagnostics (default true).
    #[serde(default = "yes")]
    pub predictions: bool,
}

impl MacSettings {
    /// Defaults around a model.
    pub fn new(model: ImpulseResponse) -> Self {
        MacSettings {
            model,
            n2: 10,
            lambda: lambda_default(),
            output_weight: unit(),
            disturbance_filter: 0.0,
            reference: ReferenceSettings::default(),
            signals: SignalMap::default(),
            constraints: Constraints::default(),
            settle_tolerance: settle_tolerance(),
            predictions: true,
        }
    }
}

/// The `mac` controller.
#[derive(Debug, Clone)]
pub struct Mac {
    core: Core,
    wiring: Wiring,
    layout: Layout,
    model: ImpulseResponse,
    phi: DMatrix<f64>,
    gain_phi: DMatrix<f64>,
    n: usize,
    beta: f64,
    alpha: f64,
    /// `[n_f (outputs); u_l(t-1 .. t-N) (inputs)]`.
    hist: DVector<f64>,
    u: Vec<f64>,
    y: Vec<f64>,
    started: bool,
}

impl Mac {
    /// Builds the controller (errors name `mac.model.settling`, `mac.lambda`, ...).
    pub fn new(signals: &Signals, s: &MacSettings) -> Result<Self, ControlError> {
        let m = &s.model;
        m.validate().map_err(|e| e.within("mac.model"))?;
        if !(s.settle_tolerance > 0.0 && s.settle_tolerance.is_finite()) {
            return Err(ControlError::Config(format!(
                "mac.settle_tolerance: must be finite and > 0, got {}",
                s.settle_tolerance
            )));
        }
        m.check_settled(s.settle_tolerance)
            .map_err(|e| e.within("mac.model"))?;
        if s.constraints.du_max.is_some()
            || s.constraints.y_min.is_some()
            || s.constraints.y_max.is_some()
        {
            return Err(ControlError::Config(
                "mac.constraints: only u_min and u_max (clamped) are supported".into(),
            ));
        }
        if !(0.0..1.0).contains(&s.disturbance_filter) {
            return Err(ControlError::Config(format!(
                "mac.disturbance_filter: must be in [0, 1), got {}",
                s.disturbance_filter
            )));
        }
        let horizon = Horizon::new(1, s.n2, s.n2, "mac")?;
        let layout = Layout {
            outputs: m.outputs(),
            inputs: m.inputs(),
            horizon,
        };
        let lambda = s.lambda.weights(layout.inputs, "mac.lambda")?;
        let q = s
            .output_weight
            .weights(layout.outputs, "mac.output_weight")?;
        let g = dynamic_matrix(&layout, |i, l, k| m.coefficient(i, l, k));
        let opt = MoveOptimizer::new(layout, g, &q, &lambda, "mac")?;
        let n = m.settling;
        let ny = layout.outputs;
        let mut phi = DMatrix::zeros(layout.rows(), ny + layout.inputs * n);
        for i in 0..ny {
            for j in 1..=s.n2 {
                let r = layout.row(i, j);
                phi[(r, i)] = 1.0;
                for l in 0..layout.inputs {
                    for k in 1..=n {
                        phi[(r, ny + l * n + k - 1)] = m.coefficient(i, l, k + j);
                    }
                }
            }
        }
        let gain_phi = opt.gain() * &phi;
        let wiring = Wiring::new(
            "mac",
            signals,
            &s.signals,
            &s.constraints,
            layout.outputs,
            layout.inputs,
        )?;
        let alpha = s.reference.alpha(wiring.period, "mac")?;
        Ok(Mac {
            core: Core::new(opt, s.predictions),
            wiring,
            layout,
            model: m.clone(),
            hist: DVector::zeros(phi.ncols()),
            phi,
            gain_phi,
            n,
            beta: s.disturbance_filter,
            alpha,
            u: vec![0.0; layout.inputs],
            y: vec![0.0; ny],
            started: false,
        })
    }

    /// Gain rows (inputs x costed rows): `u(t) = K (w - f)`.
    pub fn gain(&self) -> &DMatrix<f64> {
        self.core.opt.gain()
    }

    /// The closed-form steady-state error `r - y_s` of a SISO loop on a plant equal to the model,
    /// for a constant setpoint `r` and a constant output load `d` (see the module docs).
    pub fn steady_state_error(&self, r: f64, d: f64) -> f64 {
        let k = self.gain();
        let (mut sigma, mut rho, mut s) = (0.0, 0.0, 0.0);
        let kdc: f64 = (1..=self.n).map(|k| self.model.coefficient(0, 0, k)).sum();
        for j in 1..=self.layout.horizon.n2 {
            s += self.model.coefficient(0, 0, j);
            let kj = k[(0, j - 1)];
            sigma += kj * s;
            rho += kj * (1.0 - self.alpha.powi(j as i32));
        }
        (r - d) * (1.0 - sigma) / (1.0 - sigma + kdc * rho)
    }
}

impl Controller for Mac {
    fn name(&self) -> &str {
        "mac"
    }

    fn preview_len(&self) -> usize {
        self.layout.horizon.n2 + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.started = false;
        self.hist.fill(0.0);
        self.u.fill(0.0);
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = self.wiring.observe(obs, reference, &mut self.y)?;
        let lay = self.layout;
        let (ny, n, nrow) = (lay.outputs, self.n, lay.horizon.rows());
        let mut disturbance = 0.0;
        for i in 0..ny {
            let mut yhat = 0.0;
            for l in 0..lay.inputs {
                for k in 1..=n {
                    yhat += self.model.coefficient(i, l, k) * self.hist[ny + l * n + k - 1];
                }
            }
            let nd = self.y[i] - yhat;
            let nf = if self.started {
                self.beta * self.hist[i] + (1.0 - self.beta) * nd
            } else {
                nd
            };
            self.hist[i] = nf;
            if i == 0 {
                disturbance = nf;
            }
            let w = &mut self.core.w.as_mut_slice()[i * nrow..(i + 1) * nrow];
            let (alpha, y) = (self.alpha, self.y[i]);
            self.wiring
                .filtered_reference(reference, i, alpha, y, 1..=lay.horizon.n2, w);
        }
        self.started = true;
        let moves = self.core.moves(
            Free::Map {
                phi: &self.phi,
                gain_phi: &self.gain_phi,
                h: &self.hist,
            },
            &self.u,
        );
        for l in 0..lay.inputs {
            self.u[l] = self.wiring.clamp(l, moves.first[l]);
            let off = ny + l * n;
            push_front(&mut self.hist.as_mut_slice()[off..off + n], self.u[l]);
        }
        let mut diag = Diagnostics {
            status: SolveStatus::Solved,
            ..Default::default()
        };
        if let Some(plan) = &moves.plan {
            let y = self.core.opt.g() * plan + &self.core.f;
            diag.planned_inputs = Some(
                self.wiring
                    .plan_matrix(lay.horizon.nu, |l, m| plan[lay.col(l, m)]),
            );
            diag.predicted = Some(self.wiring.output_matrix(nrow, |i, c| y[i * nrow + c]));
        }
        diag.extra = vec![("disturbance", disturbance)];
        diag.solve_time = t0.elapsed();
        Ok(Command {
            u: self.wiring.command(&self.u),
            diag,
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        vec![
            ("n2".into(), self.layout.horizon.n2 as f64),
            ("steps".into(), self.core.steps as f64),
        ]
    }
}

//! Settings of `nmpc` (`[controller.nmpc]`).

use crate::control::settings::SoftBound;
use crate::solve::qp::QpSettings;
use crate::ControlError;

/// How many SQP iterations per sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NmpcMode {
    /// Real-time iteration: one QP per sample, full step.
    #[default]
    Rti,
    /// SQP to `kkt_tolerance` (or `max_iterations`), with a line search.
    Converged,
}

/// How the QP of an SQP iteration is posed.
///
/// Both give the same step; on the planar satellite the condensed QP (a few moves, dense
/// interior point) is much cheaper than the sparse one (all shooting states, Clarabel), see
/// docs/performance.md. Condensing is the default; use `sparse` for long horizons on open-loop
/// unstable models, where the condensed Hessian grows like `|A^Np|^2`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum NmpcFormulation {
    /// States eliminated: dense QP in the moves and the slacks (`qp.dense_solver`).
    #[default]
    Condensed,
    /// Multiple-shooting QP with the linearised dynamics as equality rows (Clarabel).
    Sparse,
}

/// Settings of `nmpc` (`[controller.nmpc]`). Vectors of weights or bounds take one value
/// (broadcast) or one per entry.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct NmpcSettings {
    /// `rti` (default) or `converged`.
    #[serde(default)]
    pub mode: NmpcMode,
    /// Prediction horizon in control periods (default 20).
    #[serde(default = "crate::control::settings::default_horizon")]
    pub np: usize,
    /// Control horizon (default = np); inputs after it are held at the last free move.
    #[serde(default)]
    pub nc: Option<usize>,
    /// Tracked variables: names of states or model outputs (`Dynamics::output_names`; a name that
    /// is both is read from the state). Each follows the reference channel of the same name; a name without a channel
    /// tracks zero. Default: all states.
    #[serde(default)]
    pub track: Vec<String>,
    /// Weights on the tracked variables at `k = 1..Np-1` (diagonal; default 1).
    #[serde(default = "crate::control::settings::unit_weights")]
    pub q: Vec<f64>,
    /// Weights on the tracked variables at `Np` (default `q`).
    #[serde(default)]
    pub q_terminal: Option<Vec<f64>>,
    /// Exponential weighting: the weight at `k = 1..Np` is `weight_growth^(k-1)` times `q` (at
    /// `Np`, `q_terminal`): paper 004's `diag(2^0 Q, .., 2^(N-1) P)` with 2. Default none.
    #[serde(default)]
    pub weight_growth: Option<f64>,
    /// Weights on `u - u_ref` (diagonal; default 0).
    #[serde(default = "crate::control::settings::zero_weights")]
    pub r: Vec<f64>,
    /// Weights on the input increments per period (diagonal; default 0).
    #[serde(default = "crate::control::settings::zero_weights")]
    pub r_du: Vec<f64>,
    /// Reference channels giving `u_ref` (one per actuated input, in actuated order) and the
    /// initial guess; empty (default) = `u_ref = 0`.
    #[serde(default)]
    pub feedforward: Vec<String>,
    /// Hard lower input bounds (default `-effort_limit`).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Hard upper input bounds (default `effort_limit`).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
    /// Soft bounds on model outputs or states (at `k = 1..Np`).
    #[serde(default)]
    pub soft: Vec<SoftBound>,
    /// Exact (L1) penalty on the slacks (default 1e4).
    #[serde(default = "d_slack")]
    pub slack_weight: f64,
    /// `converged`: stop when the KKT residual (the step's infinity norm) is at most this
    /// (default 1e-8).
    #[serde(default = "d_kkt")]
    pub kkt_tolerance: f64,
    /// `converged`: most SQP iterations (QPs) per sample (default 20).
    #[serde(default = "d_iter")]
    pub max_iterations: u32,
    /// `converged`: backtracking line search on the L1 merit (default true; false = full steps).
    #[serde(default = "yes")]
    pub line_search: bool,
    /// QP formulation (default `condensed`).
    #[serde(default)]
    pub formulation: NmpcFormulation,
    /// QP solver settings.
    #[serde(default)]
    pub qp: QpSettings,
    /// Offset-free prediction (default `none`): see [`DisturbanceModel`].
    #[serde(default)]
    pub disturbance: DisturbanceModel,
    /// Share of each new one-step prediction error taken into the disturbance estimate, in
    /// `(0, 1]` (default 1: the last error).
    #[serde(default = "one_f")]
    pub disturbance_gain: f64,
}

/// The disturbance model of `nmpc`'s prediction.
///
/// `state`: an additive, constant-over-the-horizon disturbance on the discrete step,
/// `x_{k+1} = F(x_k, u_k) + d`, estimated every sample from the model's one-step prediction error
/// `e = x_meas - F(x_meas,prev, u_prev)` as `d <- (1 - gain) d + gain e`. A model mismatch that
/// changes slowly over the horizon (a wrong mass, a constant force) is then predicted, so the
/// tracking error does not carry its bias: the offset-free scheme of Pannocchia & Rawlings (2003)
/// with a deadbeat (gain 1) or filtered estimator. For a floating root the quaternion entries of `d`
/// leave the predicted quaternion unnormalised by at most `|d|` until the model's next step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceModel {
    /// No disturbance: the model alone.
    #[default]
    None,
    /// Additive state disturbance on the discrete step.
    State,
}

fn one_f() -> f64 {
    1.0
}

fn d_slack() -> f64 {
    1e4
}

fn d_kkt() -> f64 {
    1e-8
}

fn d_iter() -> u32 {
    20
}

fn yes() -> bool {
    true
}

impl Default for NmpcSettings {
    fn default() -> Self {
        NmpcSettings {
            mode: NmpcMode::default(),
            np: crate::control::settings::default_horizon(),
            nc: None,
            track: Vec::new(),
            q: crate::control::settings::unit_weights(),
            q_terminal: None,
            weight_growth: None,
            r: crate::control::settings::zero_weights(),
            r_du: crate::control::settings::zero_weights(),
            feedforward: Vec::new(),
            u_min: None,
            u_max: None,
            soft: Vec::new(),
            slack_weight: d_slack(),
            kkt_tolerance: d_kkt(),
            max_iterations: d_iter(),
            line_search: true,
            formulation: NmpcFormulation::default(),
            qp: QpSettings::default(),
            disturbance: DisturbanceModel::None,
            disturbance_gain: 1.0,
        }
    }
}

impl NmpcSettings {
    /// Range checks that need no model or signals.
    pub fn validate(&self) -> Result<(), ControlError> {
        let s = self;
        for b in &s.soft {
            if b.min.is_nan() || b.max.is_nan() || b.min > b.max {
                return Err(ControlError::Config(format!(
                    "nmpc: soft bound on '{}': min {} > max {}",
                    b.signal, b.min, b.max
                )));
            }
        }
        if !(s.soft.is_empty() || s.slack_weight.is_finite() && s.slack_weight > 0.0) {
            return Err(ControlError::Config(
                "nmpc.slack_weight must be finite and > 0".into(),
            ));
        }
        if !(s.kkt_tolerance.is_finite() && s.kkt_tolerance > 0.0) {
            return Err(ControlError::Config(
                "nmpc.kkt_tolerance must be finite and > 0".into(),
            ));
        }
        if !(s.disturbance_gain > 0.0 && s.disturbance_gain <= 1.0) {
            return Err(ControlError::Config(format!(
                "nmpc.disturbance_gain must be in (0, 1] (got {})",
                s.disturbance_gain
            )));
        }
        if s.max_iterations == 0 {
            return Err(ControlError::Config(
                "nmpc.max_iterations must be >= 1".into(),
            ));
        }
        Ok(())
    }
}

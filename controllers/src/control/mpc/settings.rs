//! Settings of `mpc` and `ampc` (`[controller.mpc]`, `[controller.ampc]`).

use super::basis::BasisSettings;
use crate::control::linear_model::ModelSettings;
use crate::control::settings::SoftBound;
use crate::estimate::adapt::EstimationSettings;
use crate::estimate::disturbance::Disturbance;
use crate::horizon::Formulation;
use crate::solve::qp::QpSettings;

/// Terminal weight.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Terminal {
    /// The stage weight `Q` on the tracked variables at `Np`.
    #[default]
    Stage,
    /// `P` from the DARE with `Q_x = Cz' Q Cz` and `R` (or `R_du` where `R` is zero; recomputed
    /// for each new model in `ampc`).
    Dare,
}

/// Model adaptation (`ampc`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Adapt {
    /// Fixed model (`mpc`).
    #[default]
    None,
    /// Re-linearise the dynamics at the current estimate and the previous input every step.
    Linearize,
    /// Estimate `[A B e]` online from the state estimates ([`crate::estimate::adapt`]).
    Estimate,
    /// Linear time-varying MPC about the reference (paper 004's LMPC): the dynamics linearised
    /// at every sample's reference state (the reference channels of the model's state names)
    /// and reference input (`feedforward`), `A_k, B_k, e_k` per sample, `R` on `u_k - u_ref,k`.
    /// In the error `x - x_ref`, `u - u_ref` this is the paper's error-form QP, its bounds
    /// `u_min - u_ref <= u - u_ref <= u_max - u_ref` being the absolute bounds.
    Reference,
}

/// State estimator kind.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorKind {
    /// Use the measured state directly (no disturbance model possible).
    None,
    /// Steady-state Kalman filter (gain from the DARE; fixed model only).
    Kalman,
    /// Linear time-varying Kalman filter (paper 000, eq. 22).
    Ltv,
    /// Extended Kalman filter: the time-varying filter predicting through the controller's
    /// nonlinear dynamics (`Dynamics::step`, its Jacobian for the covariance).
    Ekf,
}

/// Estimator settings (`[controller.mpc.estimator]`). Covariances are diagonals: one value
/// (broadcast) or one per entry.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct EstimatorSettings {
    /// `none`, `kalman`, `ltv` or `ekf`. Default: `none` for `mpc` without a disturbance model,
    /// `kalman` for `mpc` with one, `ltv` for `ampc`.
    pub kind: Option<EstimatorKind>,
    /// Measured channels (names of model outputs or states, read from `Observation::y`); empty
    /// (default) = the full state measurement.
    pub measured: Vec<String>,
    /// Process noise covariance of the states per step (default 1e-6).
    pub q_x: Vec<f64>,
    /// Process noise covariance of the disturbance states per step (default 1e-3).
    pub q_d: Vec<f64>,
    /// Measurement noise covariance (default 1e-6).
    pub r: Vec<f64>,
    /// Initial covariance of the time-varying filter (default 1).
    pub p0: f64,
}

impl Default for EstimatorSettings {
    fn default() -> Self {
        EstimatorSettings {
            kind: None,
            measured: Vec::new(),
            q_x: vec![1e-6],
            q_d: vec![1e-3],
            r: vec![1e-6],
            p0: 1.0,
        }
    }
}

/// Settings of `mpc` and `ampc` (`[controller.mpc]`, `[controller.ampc]`). Vectors of weights or
/// bounds take one value (broadcast) or one per entry.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSettings {
    /// Prediction model.
    pub model: ModelSettings,
    /// Prediction horizon (default 20).
    #[serde(default = "crate::control::settings::default_horizon")]
    pub np: usize,
    /// Control horizon (default = np); inputs after it are held.
    #[serde(default)]
    pub nc: Option<usize>,
    /// Tracked variables: names of model outputs (`model.outputs`) or states. Default: all states.
    #[serde(default)]
    pub track: Vec<String>,
    /// Weights on the tracked variables (diagonal; default 1).
    #[serde(default = "crate::control::settings::unit_weights")]
    pub q: Vec<f64>,
    /// Weights on `u - u_target` (diagonal; default 0).
    #[serde(default = "crate::control::settings::zero_weights")]
    pub r: Vec<f64>,
    /// Weights on input increments per period (diagonal; default 0).
    #[serde(default = "crate::control::settings::zero_weights")]
    pub r_du: Vec<f64>,
    /// `stage` (default) or `dare`.
    #[serde(default)]
    pub terminal: Terminal,
    /// Hard lower input bounds (default `-effort_limit`).
    #[serde(default)]
    pub u_min: Option<Vec<f64>>,
    /// Hard upper input bounds (default `effort_limit`).
    #[serde(default)]
    pub u_max: Option<Vec<f64>>,
    /// Hard lower bounds on the increment per control period (default `-du_max`, or -inf).
    #[serde(default)]
    pub du_min: Option<Vec<f64>>,
    /// Hard upper bounds on the increment per control period (default inf).
    #[serde(default)]
    pub du_max: Option<Vec<f64>>,
    /// Soft bounds on states or outputs.
    #[serde(default)]
    pub soft: Vec<SoftBound>,
    /// Exact (L1) penalty on the slacks (default 1e4).
    #[serde(default = "d_slack")]
    pub slack_weight: f64,
    /// Quadratic penalty on the slacks (default 0).
    #[serde(default)]
    pub slack_weight_quadratic: f64,
    /// Measured channels (of `estimator.measured`, or state names when the full state is
    /// measured) that carry an output disturbance (default: all). An offset on an integrated
    /// quantity (e.g. the cart position) is not detectable; leave such channels out.
    #[serde(default)]
    pub disturbance_channels: Vec<String>,
    /// Disturbance model (default none).
    #[serde(default)]
    pub disturbance: Disturbance,
    /// State estimator.
    #[serde(default)]
    pub estimator: EstimatorSettings,
    /// Measured signals forming the state when `Observation::x` is empty (default: the model's
    /// state names).
    #[serde(default)]
    pub state: Vec<String>,
    /// QP formulation (default `prestabilised`).
    #[serde(default)]
    pub formulation: Formulation,
    /// A basis for the moves (`{ kind = "laguerre", pole, terms }`, condensed formulation
    /// only; [`super::basis`]); default none: one variable per move.
    #[serde(default)]
    pub basis: Option<BasisSettings>,
    /// Clarabel settings.
    #[serde(default)]
    pub qp: QpSettings,
    /// Input applied when a solve fails and no previous plan exists (default: `model.u0`; always
    /// clamped into the hard bounds).
    #[serde(default)]
    pub safe_input: Option<Vec<f64>>,
    /// Model adaptation (`none` for `mpc`; `linearize` or `estimate` for `ampc`; `reference`:
    /// linear time-varying about the reference).
    #[serde(default)]
    pub adapt: Adapt,
    /// Reference channels giving `u_ref` (one per actuated input, in actuated order), needed by
    /// `adapt = "reference"`; empty (default) otherwise.
    #[serde(default)]
    pub feedforward: Vec<String>,
    /// Exponential weighting: the tracking weight at sample `k = 1..Np` is `weight_growth^(k-1)`
    /// times `Q` (paper 004's `diag(2^0 Q, .., 2^(N-1) P)` with 2); default none (all ones).
    #[serde(default)]
    pub weight_growth: Option<f64>,
    /// Online model estimation (`adapt = "estimate"`).
    #[serde(default)]
    pub estimation: EstimationSettings,
    /// `ampc` with `terminal = "dare"`: the terminal weight is solved again only when the model
    /// moved by more than this since the last solve, measured as
    /// `|A - A_d|_F / |A_d|_F + |B - B_d|_F / |B_d|_F` against the model `(A_d, B_d)` of the last
    /// DARE (default 0: every model change). The weight kept meanwhile changes the plan, not
    /// the constraints.
    #[serde(default)]
    pub dare_tolerance: f64,
}

fn d_slack() -> f64 {
    1e4
}

//! `mpc` and `ampc`: the linear MPC of [`crate::mpc`] as a [`Controller`], with its estimator,
//! disturbance model, fallback and (for `ampc`) model adaptation.
//!
//! # Wiring
//! `Mpc::new(&signals, &settings, dynamics)` with `settings` deserialised from
//! `[controller.mpc]` / `[controller.ampc]` ([`MpcSettings`]) and `dynamics` the controller's own
//! model (`Some(Box<dyn Dynamics>)`; required for `model.source = "linearize"` and for
//! `adapt = "linearize"`). Per step:
//! - the state measurement is `Observation::x` when it is non-empty (model coordinates), else the
//!   measured signals named by `state` (default: the model's state names) read from
//!   `Observation::y`;
//! - the estimator (if any) measures either the full state (`estimator.measured` empty) or the named
//!   outputs/states, read from `Observation::y` by name;
//! - each tracked variable (`track`) follows the reference channel of the same name when
//!   [`Signals::reference`] has one, else holds its value at the model's operating point;
//!   `preview_len() = np + 1` samples are used (`Preview::at` holds the last one).
//!
//! # Step
//! measure -> Kalman correction (state and disturbance) -> (ampc) new model at the estimate ->
//! steady-state target -> QP -> check status -> `u` (clamped to the hard bounds) or the fallback
//! (the previous plan shifted by one sample, else `safe_input`) with [`SolveStatus::Fallback`] ->
//! Kalman prediction with the applied `u`.

use crate::adapt::{EstimationSettings, ModelEstimator};
use crate::kalman::LinearKalman;
use crate::model::Dynamics;
use crate::mpc::{DiscreteModel, Formulation, LinearMpc, MpcInput, MpcProblem};
use crate::qp::QpSettings;
use crate::riccati::{dare, discretize};
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// Where the prediction model comes from (`[controller.mpc.model]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelSource {
    /// `Dynamics::linearize(x0, u0, Some(period))` of the controller's model.
    Linearize,
    /// The matrices `a`, `b` (and `c`, `e`) given in the settings.
    Matrices,
}

/// The prediction model's settings.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSettings {
    /// `linearize` or `matrices`.
    pub source: ModelSource,
    /// Operating-point state (default zeros). For `linearize` the linearization point.
    #[serde(default)]
    pub x0: Vec<f64>,
    /// Operating-point input (default zeros).
    #[serde(default)]
    pub u0: Vec<f64>,
    /// `matrices`: state matrix, as rows.
    #[serde(default)]
    pub a: Vec<Vec<f64>>,
    /// `matrices`: input matrix, as rows (nx rows of nu).
    #[serde(default)]
    pub b: Vec<Vec<f64>>,
    /// `matrices`: affine term (default zeros): `x' = A x + B u + e`.
    #[serde(default)]
    pub e: Vec<f64>,
    /// `matrices`: whether `a`, `b`, `e` are continuous (default true; discretised by a zero-order
    /// hold at the control period) or already discrete.
    #[serde(default = "yes")]
    pub continuous: bool,
    /// `matrices`: state names (default `x0`, `x1`, ...); `linearize`: the model's names are used.
    #[serde(default)]
    pub state_names: Vec<String>,
    /// Output matrix rows `y = C x` (optional, either source); each row named in `outputs`.
    #[serde(default)]
    pub c: Vec<Vec<f64>>,
    /// Names of the rows of `c` (measured-signal names when they are measured).
    #[serde(default)]
    pub outputs: Vec<String>,
}

fn yes() -> bool {
    true
}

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

/// Disturbance model for offset-free tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Disturbance {
    /// None.
    #[default]
    None,
    /// Constant disturbance on each input: `x+ = A x + B (u + d)`.
    Input,
    /// Constant offset on each measured channel: `y_m = C_m x + d`.
    Output,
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
    /// Estimate `[A B e]` online from the state estimates ([`crate::adapt`]).
    Estimate,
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

/// A soft bound on a state or output, by name.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SoftBound {
    /// State or output name.
    pub signal: String,
    /// Lower bound (default -inf).
    #[serde(default = "neg_inf")]
    pub min: f64,
    /// Upper bound (default +inf).
    #[serde(default = "pos_inf")]
    pub max: f64,
}

fn neg_inf() -> f64 {
    f64::NEG_INFINITY
}
fn pos_inf() -> f64 {
    f64::INFINITY
}

/// Settings of `mpc` and `ampc` (`[controller.mpc]`, `[controller.ampc]`). Vectors of weights or
/// bounds take one value (broadcast) or one per entry.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct MpcSettings {
    /// Prediction model.
    pub model: ModelSettings,
    /// Prediction horizon (default 20).
    #[serde(default = "d_np")]
    pub np: usize,
    /// Control horizon (default = np); inputs after it are held.
    #[serde(default)]
    pub nc: Option<usize>,
    /// Tracked variables: names of model outputs (`model.outputs`) or states. Default: all states.
    #[serde(default)]
    pub track: Vec<String>,
    /// Weights on the tracked variables (diagonal; default 1).
    #[serde(default = "one")]
    pub q: Vec<f64>,
    /// Weights on `u - u_target` (diagonal; default 0).
    #[serde(default = "zero")]
    pub r: Vec<f64>,
    /// Weights on input increments per period (diagonal; default 0).
    #[serde(default = "zero")]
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
    /// QP formulation (default `condensed`, chosen by measurement).
    #[serde(default)]
    pub formulation: Formulation,
    /// Clarabel settings.
    #[serde(default)]
    pub qp: QpSettings,
    /// Input applied when a solve fails and no previous plan exists (default: `model.u0`; always
    /// clamped into the hard bounds).
    #[serde(default)]
    pub safe_input: Option<Vec<f64>>,
    /// Model adaptation (`none` for `mpc`; `linearize` or `estimate` for `ampc`).
    #[serde(default)]
    pub adapt: Adapt,
    /// Online model estimation (`adapt = "estimate"`).
    #[serde(default)]
    pub estimation: EstimationSettings,
}

fn d_np() -> usize {
    20
}
fn one() -> Vec<f64> {
    vec![1.0]
}
fn zero() -> Vec<f64> {
    vec![0.0]
}
fn d_slack() -> f64 {
    1e4
}

/// A vector from a broadcastable list.
pub(crate) fn broadcast(v: &[f64], n: usize, what: &str) -> Result<DVector<f64>, ControlError> {
    match v.len() {
        1 => Ok(DVector::from_element(n, v[0])),
        l if l == n => Ok(DVector::from_column_slice(v)),
        l => Err(ControlError::Config(format!(
            "{what}: {l} values given, need 1 or {n}"
        ))),
    }
}

fn nonneg(v: &DVector<f64>, what: &str) -> Result<(), ControlError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(ControlError::Config(format!(
            "{what} must be finite and >= 0"
        )))
    }
}

fn rows_to_matrix(
    rows: &[Vec<f64>],
    ncols: Option<usize>,
    what: &str,
) -> Result<DMatrix<f64>, ControlError> {
    let nc = ncols.or_else(|| rows.first().map(|r| r.len())).unwrap_or(0);
    if rows.iter().any(|r| r.len() != nc) {
        return Err(ControlError::Config(format!(
            "{what}: every row needs {nc} entries"
        )));
    }
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(ControlError::Config(format!(
            "{what}: entries must be finite"
        )));
    }
    Ok(DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j]))
}

/// A prediction model resolved from [`ModelSettings`]: discrete model at the control period,
/// names, the output map and the operating point.
#[derive(Debug, Clone)]
pub struct ResolvedModel {
    /// Discrete affine model.
    pub model: DiscreteModel,
    /// State names.
    pub state_names: Vec<String>,
    /// Output names (rows of `c`).
    pub output_names: Vec<String>,
    /// Output rows.
    pub c: DMatrix<f64>,
    /// Operating-point state.
    pub x0: DVector<f64>,
    /// Operating-point input.
    pub u0: DVector<f64>,
}

impl ResolvedModel {
    /// Resolves the settings against the controller's dynamics (if any) at sample time `dt`.
    pub fn new(
        ms: &ModelSettings,
        dynamics: Option<&dyn Dynamics>,
        nu: usize,
        dt: f64,
    ) -> Result<Self, ControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Config(format!(
                "control period must be > 0 (got {dt})"
            )));
        }
        let vec_or_zero = |v: &[f64], n: usize, what: &str| -> Result<DVector<f64>, ControlError> {
            if v.is_empty() {
                Ok(DVector::zeros(n))
            } else if v.len() == n && v.iter().all(|x| x.is_finite()) {
                Ok(DVector::from_column_slice(v))
            } else {
                Err(ControlError::Config(format!(
                    "model.{what}: need {n} finite values"
                )))
            }
        };
        let (model, state_names, x0, u0) = match ms.source {
            ModelSource::Linearize => {
                let d = dynamics.ok_or_else(|| {
                    ControlError::Config(
                        "model.source = \"linearize\" needs the controller's dynamics model".into(),
                    )
                })?;
                if d.nu() != nu {
                    return Err(ControlError::Config(format!(
                        "model has {} inputs, the robot {nu} actuated joints",
                        d.nu()
                    )));
                }
                let x0 = vec_or_zero(&ms.x0, d.nx(), "x0")?;
                let u0 = vec_or_zero(&ms.u0, nu, "u0")?;
                let lin = d.linearize(&x0, &u0, Some(dt));
                (
                    DiscreteModel::from_linearization(&lin),
                    d.state_names(),
                    x0,
                    u0,
                )
            }
            ModelSource::Matrices => {
                let a = rows_to_matrix(&ms.a, None, "model.a")?;
                let nx = a.nrows();
                if nx == 0 || a.ncols() != nx {
                    return Err(ControlError::Config(
                        "model.a must be square and non-empty".into(),
                    ));
                }
                let b = rows_to_matrix(&ms.b, Some(nu), "model.b")?;
                if b.nrows() != nx {
                    return Err(ControlError::Config(format!(
                        "model.b needs {nx} rows of {nu}"
                    )));
                }
                let e = vec_or_zero(&ms.e, nx, "e")?;
                let model = if ms.continuous {
                    let (ad, bd, ed) = discretize(&a, &b, &e, dt);
                    DiscreteModel {
                        a: ad,
                        b: bd,
                        e: ed,
                    }
                } else {
                    DiscreteModel { a, b, e }
                };
                let names = if ms.state_names.is_empty() {
                    (0..nx).map(|i| format!("x{i}")).collect()
                } else if ms.state_names.len() == nx {
                    ms.state_names.clone()
                } else {
                    return Err(ControlError::Config(format!(
                        "model.state_names: need {nx} names"
                    )));
                };
                (
                    model,
                    names,
                    vec_or_zero(&ms.x0, nx, "x0")?,
                    vec_or_zero(&ms.u0, nu, "u0")?,
                )
            }
        };
        let nx = model.a.nrows();
        let c = rows_to_matrix(&ms.c, Some(nx), "model.c")?;
        if c.nrows() != ms.outputs.len() {
            return Err(ControlError::Config(format!(
                "model.c has {} rows but {} output names",
                c.nrows(),
                ms.outputs.len()
            )));
        }
        if model
            .a
            .iter()
            .chain(model.b.iter())
            .chain(model.e.iter())
            .any(|v| !v.is_finite())
        {
            return Err(ControlError::Config(
                "the prediction model is not finite".into(),
            ));
        }
        Ok(ResolvedModel {
            model,
            state_names,
            output_names: ms.outputs.clone(),
            c,
            x0,
            u0,
        })
    }

    /// The row mapping the state to a named output or state.
    pub fn row(&self, name: &str) -> Result<DVector<f64>, ControlError> {
        if let Some(i) = self.output_names.iter().position(|s| s == name) {
            return Ok(self.c.row(i).transpose());
        }
        if let Some(i) = self.state_names.iter().position(|s| s == name) {
            let mut r = DVector::zeros(self.state_names.len());
            r[i] = 1.0;
            return Ok(r);
        }
        Err(ControlError::Config(format!(
            "'{name}' is neither a model output ({}) nor a state ({})",
            self.output_names.join(", "),
            self.state_names.join(", ")
        )))
    }

    /// Stacks named rows.
    pub fn rows(&self, names: &[String]) -> Result<DMatrix<f64>, ControlError> {
        let nx = self.state_names.len();
        let mut m = DMatrix::zeros(names.len(), nx);
        for (i, n) in names.iter().enumerate() {
            m.row_mut(i).copy_from(&self.row(n)?.transpose());
        }
        Ok(m)
    }
}

/// How the state vector is read from an observation.
#[derive(Debug, Clone)]
pub(crate) struct StateReader {
    nx: usize,
    from_y: Option<Vec<usize>>,
    names: Vec<String>,
}

impl StateReader {
    pub(crate) fn new(
        signals: &Signals,
        names: &[String],
        nx: usize,
    ) -> Result<Self, ControlError> {
        if names.len() != nx {
            return Err(ControlError::Config(format!(
                "state: {} names for {nx} states",
                names.len()
            )));
        }
        let from_y = names
            .iter()
            .map(|n| signals.measured_index(n).ok())
            .collect::<Option<Vec<_>>>();
        Ok(StateReader {
            nx,
            from_y,
            names: names.to_vec(),
        })
    }

    pub(crate) fn read(&self, obs: &Observation) -> Result<DVector<f64>, ControlError> {
        let x = if !obs.x.is_empty() {
            if obs.x.len() != self.nx {
                return Err(ControlError::Dimension(format!(
                    "Observation::x has {} entries, the model {}",
                    obs.x.len(),
                    self.nx
                )));
            }
            obs.x.clone()
        } else if let Some(idx) = &self.from_y {
            DVector::from_iterator(
                self.nx,
                idx.iter()
                    .map(|&i| obs.y.get(i).copied().unwrap_or(f64::NAN)),
            )
        } else {
            return Err(ControlError::Config(format!(
                "no state: Observation::x is empty and not all of {} are measured",
                self.names.join(", ")
            )));
        };
        if x.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Failed("measured state is not finite".into()));
        }
        Ok(x)
    }
}

/// The `mpc` / `ampc` controller.
pub struct Mpc {
    name: &'static str,
    core: LinearMpc,
    dynamics: Option<Box<dyn Dynamics>>,
    base: ResolvedModel,
    dt: f64,
    nx: usize,
    nu: usize,
    state: StateReader,
    // Estimation.
    kind: EstimatorKind,
    meas_idx: Option<Vec<usize>>,
    cm: DMatrix<f64>,
    disturbance: Disturbance,
    nd: usize,
    bd: DMatrix<f64>,
    cd_z: DMatrix<f64>,
    cd_s: DMatrix<f64>,
    cd_m: DMatrix<f64>,
    kf: Option<LinearKalman>,
    kf_cov: (DMatrix<f64>, DMatrix<f64>, f64),
    /// The estimator's measurement map `[C_m, C_d]` on the augmented state (model-independent).
    c_aug: DMatrix<f64>,
    /// The reference of the last step (buffer).
    z_ref_buf: Vec<DVector<f64>>,
    // Tracking.
    ref_idx: Vec<Option<usize>>,
    z_default: DVector<f64>,
    dare_weights: Option<(DMatrix<f64>, DMatrix<f64>)>,
    // Adaptation.
    adapt: Adapt,
    estimator: Option<ModelEstimator>,
    estimation: EstimationSettings,
    prev_post: Option<DVector<f64>>,
    // Plan and fallback.
    u_prev: DVector<f64>,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    safe: DVector<f64>,
    plan: Vec<DVector<f64>>,
    plan_age: usize,
    started: bool,
    fallbacks: u64,
    steps: u64,
}

impl Mpc {
    /// Builds `mpc` (`settings.adapt = none`) or `ampc` (`linearize` / `estimate`).
    pub fn new(
        signals: &Signals,
        settings: &MpcSettings,
        dynamics: Option<Box<dyn Dynamics>>,
    ) -> Result<Self, ControlError> {
        let s = settings;
        let nu = signals.actuated.len();
        if nu == 0 {
            return Err(ControlError::Config(
                "mpc needs at least one actuated joint".into(),
            ));
        }
        if signals.effort_limit.len() != nu {
            return Err(ControlError::Config(
                "signals: one effort limit per actuated joint".into(),
            ));
        }
        let dt = signals.period;
        let base = ResolvedModel::new(&s.model, dynamics.as_deref(), nu, dt)?;
        let nx = base.state_names.len();
        if s.adapt == Adapt::Linearize && dynamics.is_none() {
            return Err(ControlError::Config(
                "adapt = \"linearize\" needs the controller's dynamics model".into(),
            ));
        }
        if let Some(d) = dynamics.as_deref() {
            if d.nx() != nx || d.nu() != nu {
                return Err(ControlError::Config(format!(
                    "dynamics is {}x{}, the prediction model {nx}x{nu}",
                    d.nx(),
                    d.nu()
                )));
            }
        }
        // Tracked variables and weights.
        let track = if s.track.is_empty() {
            base.state_names.clone()
        } else {
            s.track.clone()
        };
        let cz = base.rows(&track)?;
        let nz = track.len();
        let qd = broadcast(&s.q, nz, "q")?;
        let rd = broadcast(&s.r, nu, "r")?;
        let rdu = broadcast(&s.r_du, nu, "r_du")?;
        nonneg(&qd, "q")?;
        nonneg(&rd, "r")?;
        nonneg(&rdu, "r_du")?;
        let q = DMatrix::from_diagonal(&qd);
        let r = DMatrix::from_diagonal(&rd);
        let r_du = DMatrix::from_diagonal(&rdu);
        let lim = DVector::from_column_slice(&signals.effort_limit);
        let u_min = match &s.u_min {
            Some(v) => broadcast(v, nu, "u_min")?,
            None => -lim.clone(),
        };
        let u_max = match &s.u_max {
            Some(v) => broadcast(v, nu, "u_max")?,
            None => lim,
        };
        let du_max = match &s.du_max {
            Some(v) => broadcast(v, nu, "du_max")?,
            None => DVector::from_element(nu, f64::INFINITY),
        };
        let du_min = match &s.du_min {
            Some(v) => broadcast(v, nu, "du_min")?,
            None => -du_max.clone(),
        };
        let soft_names: Vec<String> = s.soft.iter().map(|b| b.signal.clone()).collect();
        let soft_c = base.rows(&soft_names)?;
        let dare_weights = match s.terminal {
            Terminal::Stage => None,
            Terminal::Dare => {
                let qx = cz.transpose() * &q * &cz;
                let rr =
                    DMatrix::from_diagonal(&rd.zip_map(&rdu, |a, b| if a > 0.0 { a } else { b }));
                Some((qx, rr))
            }
        };
        let terminal = match &dare_weights {
            None => None,
            Some((qx, rr)) => Some(
                dare(&base.model.a, &base.model.b, qx, rr)
                    .map_err(|e| ControlError::Config(format!("terminal = \"dare\": {e}")))?,
            ),
        };
        let prob = MpcProblem {
            np: s.np,
            nc: s.nc.unwrap_or(s.np),
            cz: cz.clone(),
            q,
            r,
            r_du,
            terminal,
            u_min: u_min.clone(),
            u_max: u_max.clone(),
            du_min,
            du_max,
            soft_c,
            soft_lo: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.min)),
            soft_hi: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.max)),
            slack_l1: s.slack_weight,
            slack_l2: s.slack_weight_quadratic,
            formulation: s.formulation,
        };
        let core = LinearMpc::new(prob, base.model.clone(), s.qp.clone())?;
        // State source.
        let state_names = if s.state.is_empty() {
            base.state_names.clone()
        } else {
            s.state.clone()
        };
        let state = StateReader::new(signals, &state_names, nx)?;
        // Estimator.
        let kind = match (s.estimator.kind, s.adapt, s.disturbance) {
            (Some(k), _, _) => k,
            (None, Adapt::None, Disturbance::None) => EstimatorKind::None,
            (None, Adapt::None, _) => EstimatorKind::Kalman,
            (None, _, _) => EstimatorKind::Ltv,
        };
        if kind == EstimatorKind::Ekf && dynamics.is_none() {
            return Err(ControlError::Config(
                "estimator.kind = \"ekf\" needs the controller's dynamics model".into(),
            ));
        }
        if kind == EstimatorKind::None && s.disturbance != Disturbance::None {
            return Err(ControlError::Config(
                "a disturbance model needs an estimator (estimator.kind = \"kalman\" or \"ltv\")"
                    .into(),
            ));
        }
        if kind == EstimatorKind::Kalman && s.adapt != Adapt::None {
            return Err(ControlError::Config(
                "ampc needs estimator.kind = \"ltv\" (or \"none\"): its model changes every step"
                    .into(),
            ));
        }
        let (meas_idx, meas_names, cm) = if s.estimator.measured.is_empty() {
            (None, base.state_names.clone(), DMatrix::identity(nx, nx))
        } else {
            let idx = s
                .estimator
                .measured
                .iter()
                .map(|n| signals.measured_index(n))
                .collect::<Result<Vec<_>, _>>()?;
            (
                Some(idx),
                s.estimator.measured.clone(),
                base.rows(&s.estimator.measured)?,
            )
        };
        let nm = cm.nrows();
        let chans = if s.disturbance_channels.is_empty() {
            meas_names.clone()
        } else {
            for c in &s.disturbance_channels {
                if !meas_names.contains(c) {
                    return Err(ControlError::Config(format!(
                        "disturbance channel '{c}' is not measured by the estimator ({})",
                        meas_names.join(", ")
                    )));
                }
            }
            s.disturbance_channels.clone()
        };
        let sel = |names: &[String]| {
            DMatrix::from_fn(names.len(), chans.len(), |i, j| {
                if names[i] == chans[j] {
                    1.0
                } else {
                    0.0
                }
            })
        };
        let cd_m = if s.disturbance == Disturbance::Output {
            sel(&meas_names)
        } else {
            DMatrix::zeros(nm, 0)
        };
        let (nd, bd, cd_z, cd_s) = match s.disturbance {
            Disturbance::None => (
                0,
                DMatrix::zeros(nx, 0),
                DMatrix::zeros(nz, 0),
                DMatrix::zeros(soft_names.len(), 0),
            ),
            Disturbance::Input => (
                nu,
                base.model.b.clone(),
                DMatrix::zeros(nz, nu),
                DMatrix::zeros(soft_names.len(), nu),
            ),
            Disturbance::Output => (
                chans.len(),
                DMatrix::zeros(nx, chans.len()),
                sel(&track),
                sel(&soft_names),
            ),
        };
        let qx = broadcast(&s.estimator.q_x, nx, "estimator.q_x")?;
        let qdv = broadcast(&s.estimator.q_d, nd.max(1), "estimator.q_d")?
            .rows(0, nd)
            .into_owned();
        let rv = broadcast(&s.estimator.r, nm, "estimator.r")?;
        nonneg(&qx, "estimator.q_x")?;
        nonneg(&qdv, "estimator.q_d")?;
        if rv.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || !(s.estimator.p0.is_finite() && s.estimator.p0 > 0.0)
        {
            return Err(ControlError::Config(
                "estimator.r and estimator.p0 must be > 0".into(),
            ));
        }
        let mut qaug = DVector::zeros(nx + nd);
        qaug.rows_mut(0, nx).copy_from(&qx);
        qaug.rows_mut(nx, nd).copy_from(&qdv);
        let kf_cov = (
            DMatrix::from_diagonal(&qaug),
            DMatrix::from_diagonal(&rv),
            s.estimator.p0,
        );
        let ref_idx = track
            .iter()
            .map(|n| signals.reference_index(n).ok())
            .collect();
        let z_default = &cz * &base.x0;
        let estimator = match s.adapt {
            Adapt::Estimate => Some(ModelEstimator::new(&base.model, s.estimation.clone())?),
            _ => None,
        };
        let safe = match &s.safe_input {
            Some(v) => broadcast(v, nu, "safe_input")?,
            None => base.u0.clone(),
        };
        let safe = safe.zip_zip_map(&u_min, &u_max, |v, lo, hi| v.clamp(lo, hi));
        let mut me = Mpc {
            name: if s.adapt == Adapt::None {
                "mpc"
            } else {
                "ampc"
            },
            core,
            dynamics,
            dt,
            nx,
            nu,
            state,
            kind,
            meas_idx,
            cm,
            disturbance: s.disturbance,
            nd,
            bd,
            cd_z,
            cd_s,
            cd_m,
            kf: None,
            kf_cov,
            c_aug: DMatrix::zeros(0, 0),
            z_ref_buf: Vec::new(),
            ref_idx,
            z_default,
            dare_weights,
            adapt: s.adapt,
            estimator,
            estimation: s.estimation.clone(),
            prev_post: None,
            u_prev: safe.clone(),
            u_min,
            u_max,
            safe,
            plan: Vec::new(),
            plan_age: 0,
            started: false,
            fallbacks: 0,
            steps: 0,
            base,
        };
        me.c_aug = me.augmented(&me.base.model).3;
        me.check_estimator()?;
        Ok(me)
    }

    /// Steps whose command was a fallback so far.
    pub fn fallback_steps(&self) -> u64 {
        self.fallbacks
    }

    /// The MPC core (problem, model, QP solver).
    pub fn core(&self) -> &LinearMpc {
        &self.core
    }

    /// The current disturbance estimate (empty without a disturbance model).
    pub fn disturbance_estimate(&self) -> DVector<f64> {
        match &self.kf {
            Some(kf) => kf.state().rows(self.nx, self.nd).into_owned(),
            None => DVector::zeros(self.nd),
        }
    }

    fn augmented(
        &self,
        m: &DiscreteModel,
    ) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, DMatrix<f64>) {
        let (nx, nd, nu) = (self.nx, self.nd, self.nu);
        let mut a = DMatrix::identity(nx + nd, nx + nd);
        a.view_mut((0, 0), (nx, nx)).copy_from(&m.a);
        let mut b = DMatrix::zeros(nx + nd, nu);
        b.view_mut((0, 0), (nx, nu)).copy_from(&m.b);
        let mut e = DVector::zeros(nx + nd);
        e.rows_mut(0, nx).copy_from(&m.e);
        let nm = self.cm.nrows();
        let mut c = DMatrix::zeros(nm, nx + nd);
        c.view_mut((0, 0), (nm, nx)).copy_from(&self.cm);
        match self.disturbance {
            Disturbance::None => {}
            Disturbance::Input => a.view_mut((0, nx), (nx, nd)).copy_from(&m.b),
            Disturbance::Output => c.view_mut((0, nx), (nm, nd)).copy_from(&self.cd_m),
        }
        (a, b, e, c)
    }

    fn check_estimator(&mut self) -> Result<(), ControlError> {
        if self.kind == EstimatorKind::Kalman {
            let (a, _, _, c) = self.augmented(&self.base.model);
            LinearKalman::steady_state(
                DVector::zeros(self.nx + self.nd),
                &a,
                &c,
                self.kf_cov.0.clone(),
                self.kf_cov.1.clone(),
            )
            .map_err(|e| {
                ControlError::Config(format!(
                    "steady-state Kalman filter (is the disturbance model detectable?): {e}"
                ))
            })?;
        }
        Ok(())
    }

    fn start(&mut self, x: &DVector<f64>) -> Result<(), ControlError> {
        let n = self.nx + self.nd;
        let mut x0 = DVector::zeros(n);
        x0.rows_mut(0, self.nx)
            .copy_from(if self.meas_idx.is_none() {
                x
            } else {
                &self.base.x0
            });
        let (qn, rn, p0) = self.kf_cov.clone();
        self.kf = match self.kind {
            EstimatorKind::None => None,
            EstimatorKind::Kalman => {
                let (a, _, _, c) = self.augmented(&self.base.model);
                Some(
                    LinearKalman::steady_state(x0, &a, &c, qn, rn)
                        .map_err(|e| ControlError::Config(format!("kalman: {e}")))?,
                )
            }
            EstimatorKind::Ltv | EstimatorKind::Ekf => Some(LinearKalman::time_varying(
                x0,
                DMatrix::identity(n, n) * p0,
                qn,
                rn,
            )),
        };
        self.u_prev = self.safe.clone();
        self.plan.clear();
        self.plan_age = 0;
        self.prev_post = None;
        self.core.set_model(self.base.model.clone())?;
        if self.estimator.is_some() {
            self.estimator = Some(ModelEstimator::new(
                &self.base.model,
                self.estimation.clone(),
            )?);
        }
        self.started = true;
        Ok(())
    }

    fn clamp(&self, u: &DVector<f64>) -> DVector<f64> {
        u.zip_zip_map(&self.u_min, &self.u_max, |v, lo, hi| v.clamp(lo, hi))
    }

    /// The model for this step (adaptation) at the filtered estimate `xh`.
    fn step_model(&mut self, xh: &DVector<f64>) -> Result<DiscreteModel, String> {
        match self.adapt {
            Adapt::None => Ok(self.base.model.clone()),
            Adapt::Linearize => {
                let d = self.dynamics.as_deref().ok_or("no dynamics")?;
                let lin = d.linearize(xh, &self.u_prev, Some(self.dt));
                let m = DiscreteModel::from_linearization(&lin);
                if m.a
                    .iter()
                    .chain(m.b.iter())
                    .chain(m.e.iter())
                    .any(|v| !v.is_finite())
                {
                    return Err("linearization is not finite".into());
                }
                Ok(m)
            }
            Adapt::Estimate => {
                let est = self.estimator.as_mut().ok_or("no estimator")?;
                if let Some(prev) = &self.prev_post {
                    est.update(prev, &self.u_prev, xh);
                }
                self.prev_post = Some(xh.clone());
                let m = est.model();
                if m.a
                    .iter()
                    .chain(m.b.iter())
                    .chain(m.e.iter())
                    .any(|v| !v.is_finite())
                {
                    return Err("estimated model is not finite".into());
                }
                Ok(m)
            }
        }
    }
}

impl Controller for Mpc {
    fn name(&self) -> &str {
        self.name
    }

    fn preview_len(&self) -> usize {
        self.core.problem().np + 1
    }

    fn reset(&mut self, obs: &Observation) {
        self.started = false;
        if let Ok(x) = self.state.read(obs) {
            let _ = self.start(&x);
        }
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let t0 = Instant::now();
        if reference.values.is_empty() {
            return Err(ControlError::Dimension(
                "the reference preview is empty".into(),
            ));
        }
        let x_meas = self.state.read(obs)?;
        if !self.started {
            self.start(&x_meas)?;
        }
        self.steps += 1;
        let y_m = match &self.meas_idx {
            None => x_meas.clone(),
            Some(idx) => {
                let y = DVector::from_iterator(
                    idx.len(),
                    idx.iter()
                        .map(|&i| obs.y.get(i).copied().unwrap_or(f64::NAN)),
                );
                if y.iter().any(|v| !v.is_finite()) {
                    return Err(ControlError::Failed(
                        "measured outputs are not finite".into(),
                    ));
                }
                y
            }
        };
        // Correction (the measurement map does not depend on the model). The prior disturbance
        // estimate is kept for the fallback model.
        let d_prior = (self.disturbance == Disturbance::Input).then(|| self.disturbance_estimate());
        let (xh, dh) = match self.kf.as_mut() {
            None => (x_meas.clone(), DVector::zeros(0)),
            Some(kf) => {
                let nm = y_m.len();
                kf.correct(&self.c_aug, &y_m, &DVector::zeros(nm));
                let s = kf.state();
                (
                    s.rows(0, self.nx).into_owned(),
                    s.rows(self.nx, self.nd).into_owned(),
                )
            }
        };
        let mut status = SolveStatus::Solved;
        let mut fallback_reason: Option<String> = None;
        // Model of this step.
        let model = match self.step_model(&xh) {
            Ok(m) => m,
            Err(e) => {
                fallback_reason = Some(e);
                // The model of the previous step (stored in the core); its e carries B d, which
                // the filter's augmented model adds itself.
                let mut m = self.core.model().clone();
                if let Some(d) = &d_prior {
                    m.e -= &self.bd * d;
                }
                m
            }
        };
        if self.disturbance == Disturbance::Input {
            self.bd = model.b.clone();
        }
        let mut pred_model = model.clone();
        if self.disturbance == Disturbance::Input {
            pred_model.e += &self.bd * &dh;
        }
        if fallback_reason.is_none() {
            if let Err(e) = self.core.set_model(pred_model) {
                fallback_reason = Some(e.to_string());
            } else if self.adapt != Adapt::None {
                if let Some((qx, rr)) = &self.dare_weights {
                    // Keep the previous terminal weight when the new model has no DARE solution.
                    let m = self.core.model();
                    if let Ok(p) = dare(&m.a, &m.b, qx, rr) {
                        let _ = self.core.set_terminal(Some(p));
                    }
                }
            }
        }
        let np = self.core.problem().np;
        // The reference buffer is reused across steps.
        let mut z_ref = std::mem::take(&mut self.z_ref_buf);
        z_ref.resize(np, DVector::zeros(self.ref_idx.len()));
        for (k, zk) in z_ref.iter_mut().enumerate() {
            let r = reference.at(k + 1);
            for (i, j) in self.ref_idx.iter().enumerate() {
                zk[i] = j
                    .and_then(|j| r.get(j).copied())
                    .unwrap_or(self.z_default[i]);
            }
        }
        let z_off = &self.cd_z * &dh;
        let soft_off = &self.cd_s * &dh;
        let mut diag = Diagnostics::default();
        let mut slack = 0.0;
        let u = if fallback_reason.is_none() {
            let (x_t, u_t) = self
                .core
                .target(&z_ref[np - 1], &z_off, &DVector::zeros(self.nx));
            let inp = MpcInput {
                x0: xh,
                u_prev: self.u_prev.clone(),
                z_ref,
                z_off,
                soft_off,
                x_target: x_t,
                u_target: u_t,
            };
            let solved = self.core.solve(&inp);
            self.z_ref_buf = inp.z_ref;
            let plan = solved?;
            diag.iterations = plan.iterations;
            if plan.status.is_ok() {
                slack = plan.slack_max;
                let mut pred = DMatrix::zeros(self.nx, plan.x.len());
                for (k, x) in plan.x.iter().enumerate() {
                    pred.set_column(k, x);
                }
                diag.predicted = Some(pred);
                let u0 = plan.u[0].clone();
                self.plan = plan.u;
                self.plan_age = 0;
                u0
            } else {
                fallback_reason = Some(plan.status.describe());
                DVector::zeros(0)
            }
        } else {
            DVector::zeros(0)
        };
        let u = if let Some(reason) = fallback_reason {
            self.fallbacks += 1;
            self.plan_age += 1;
            let (u, how) = if self.plan_age < self.plan.len() {
                (
                    self.plan[self.plan_age].clone(),
                    format!("previous plan shifted by {}", self.plan_age),
                )
            } else {
                (self.safe.clone(), "safe input".to_string())
            };
            status = SolveStatus::Fallback(format!("{reason}; applied {how}"));
            u
        } else {
            u
        };
        let u = self.clamp(&u);
        // Time update with the model of this step (without the disturbance in e: the filter adds it).
        let (mut a, mut b, mut e, _) = self.augmented(&model);
        if let (EstimatorKind::Ekf, Some(d), Some(kf)) =
            (self.kind, self.dynamics.as_deref(), self.kf.as_ref())
        {
            // Through the nonlinear model, with the input disturbance (if any) added to u.
            let xa = kf.state().clone();
            let xp = xa.rows(0, self.nx).into_owned();
            let mut u_eff = u.clone();
            if self.disturbance == Disturbance::Input {
                u_eff += xa.rows(self.nx, self.nd);
            }
            let lin = d.linearize(&xp, &u_eff, Some(self.dt));
            let mut target = xa.clone();
            target
                .rows_mut(0, self.nx)
                .copy_from(&d.step(&xp, &u_eff, self.dt));
            let nominal = DiscreteModel::linear(lin.a, lin.b);
            (a, b, _, _) = self.augmented(&nominal);
            e = &target - &a * &xa - &b * &u;
        }
        if let Some(kf) = self.kf.as_mut() {
            kf.predict(&a, &b, &u, &e);
        }
        self.u_prev = u.clone();
        diag.status = status;
        diag.solve_time = t0.elapsed();
        diag.extra = vec![
            ("slack_max", slack),
            ("disturbance", dh.get(0).copied().unwrap_or(0.0)),
            ("fallbacks", self.fallbacks as f64),
        ];
        Ok(Command { u, diag })
    }

    fn report(&self) -> Vec<(String, f64)> {
        let p = self.core.problem();
        vec![
            ("np".into(), p.np as f64),
            ("nc".into(), p.nc as f64),
            ("steps".into(), self.steps as f64),
            ("fallback_steps".into(), self.fallbacks as f64),
            ("qp_setups".into(), self.core.qp_solver().rebuilds() as f64),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analytic::{paper000_discrete, CartPendulum};

    pub(super) const PERIOD: f64 = 0.05;

    pub(super) fn signals() -> Signals {
        Signals {
            measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
                .iter()
                .map(|s| s.to_string())
                .collect(),
            reference: vec!["cart.q".into()],
            actuated: vec!["cart".into()],
            effort_limit: vec![1.5],
            period: PERIOD,
        }
    }

    /// Paper 000, eq. 13, as a world file would state it.
    const PAPER_MODEL: &str = r#"
        [model]
        source = "matrices"
        a = [[0, 1, 0, 0], [0, 0, -5.606, 0], [0, 0, 0, 1], [0, 0, 38.539, 0]]
        b = [[0], [1.4286], [0], [-3.5714]]
        state_names = ["cart.q", "cart.v", "pole.q", "pole.v"]
        c = [[1, 0, 0, 0]]
        outputs = ["cart.q"]
    "#;

    fn settings(extra: &str) -> MpcSettings {
        toml::from_str(&format!("{extra}\n{PAPER_MODEL}")).expect("settings parse")
    }

    fn preview(r: f64, n: usize) -> Preview {
        Preview {
            dt: PERIOD,
            values: vec![DVector::from_element(1, r); n],
        }
    }

    /// Closed loop on a plant step function; returns the states and inputs.
    pub(super) fn run(
        c: &mut Mpc,
        x0: DVector<f64>,
        r: f64,
        steps: usize,
        plant: impl Fn(&DVector<f64>, f64) -> DVector<f64>,
    ) -> (Vec<DVector<f64>>, Vec<f64>, Vec<SolveStatus>) {
        let mut x = x0;
        let (mut xs, mut us, mut st) = (Vec::new(), Vec::new(), Vec::new());
        let obs = |x: &DVector<f64>| Observation {
            y: x.clone(),
            x: DVector::zeros(0),
        };
        c.reset(&obs(&x));
        for k in 0..steps {
            let cmd = c
                .step(k as f64 * PERIOD, &obs(&x), &preview(r, c.preview_len()))
                .unwrap();
            let u = cmd.u[0];
            x = plant(&x, u);
            xs.push(x.clone());
            us.push(u);
            st.push(cmd.diag.status);
        }
        (xs, us, st)
    }

    #[test]
    fn offset_free_under_constant_input_disturbance() {
        let (ad, bd) = paper000_discrete(PERIOD);
        let force = 0.2; // unmodelled constant force on the cart (N)
        let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * (u + force);
        let base = r#"
            np = 30
            track = ["cart.q", "pole.q"]
            q = [10, 1]
            r = [0.01]
            r_du = [0.1]
            terminal = "dare"
        "#;
        // Without the disturbance model: a steady offset.
        let mut plain = Mpc::new(&signals(), &settings(base), None).unwrap();
        let (xs, us, _) = run(&mut plain, DVector::zeros(4), 1.0, 400, plant);
        let offset = (xs.last().unwrap()[0] - 1.0).abs();
        assert!(
            offset > 1e-3,
            "expected an offset without the disturbance model, got {offset}"
        );
        assert!(us.iter().all(|u| u.abs() <= 1.5));
        // With the input disturbance model and the steady-state Kalman filter: zero offset.
        let s = settings(&format!(
            "{base}\ndisturbance = \"input\"\n[estimator]\nkind = \"kalman\"\nq_d = [1e-2]"
        ));
        let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
        let (xs, us, st) = run(&mut mpc, DVector::zeros(4), 1.0, 400, plant);
        let err = (xs.last().unwrap()[0] - 1.0).abs();
        assert!(err < 1e-6, "steady-state position error {err:e}");
        assert!(
            (mpc.disturbance_estimate()[0] - force).abs() < 1e-6,
            "d_hat {}",
            mpc.disturbance_estimate()[0]
        );
        assert!(us.iter().all(|u| u.abs() <= 1.5), "hard bound");
        assert!(st.iter().all(|s| *s == SolveStatus::Solved));
        // The LTV filter does the same.
        let s = settings(&format!(
            "{base}\ndisturbance = \"input\"\n[estimator]\nkind = \"ltv\"\nq_d = [1e-2]"
        ));
        let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
        let (xs, _, _) = run(&mut mpc, DVector::zeros(4), 1.0, 400, plant);
        assert!((xs.last().unwrap()[0] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn offset_free_under_a_sensor_bias_with_the_output_disturbance_model() {
        let (ad, bd) = paper000_discrete(PERIOD);
        let bias = 0.02; // pole angle sensor offset (rad)
        let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
        let s = settings(
            // Tracking the measured (biased) angle too would ask for an unreachable target.
            "np = 30\ntrack = [\"cart.q\"]\nq = [10]\nr = [0.01]\nr_du = [0.1]\n\
             terminal = \"dare\"\ndisturbance = \"output\"\ndisturbance_channels = [\"pole.q\"]\n\
             [estimator]\nkind = \"kalman\"\nmeasured = [\"cart.q\", \"pole.q\"]\nq_d = [1e-2]",
        );
        let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
        let mut x = DVector::zeros(4);
        let pv = preview(1.0, mpc.preview_len());
        for k in 0..400 {
            let mut y = x.clone();
            y[2] += bias;
            let obs = Observation {
                y,
                x: DVector::zeros(0),
            };
            let u = mpc.step(k as f64 * PERIOD, &obs, &pv).unwrap().u[0];
            assert!(u.abs() <= 1.5);
            x = plant(&x, u);
        }
        assert!((x[0] - 1.0).abs() < 1e-6 && x[2].abs() < 1e-6, "{x}");
        assert!((mpc.disturbance_estimate()[0] - bias).abs() < 1e-6);
        // An offset on the (integrated) cart position is not detectable: refused.
        let bad = settings(
            "disturbance = \"output\"\n[estimator]\nkind = \"kalman\"\nmeasured = [\"cart.q\", \"pole.q\"]",
        );
        assert!(Mpc::new(&signals(), &bad, None).is_err());
    }

    #[test]
    fn forced_infeasible_runs_on_fallbacks() {
        let (ad, bd) = paper000_discrete(PERIOD);
        // The input must rise by at least 0.1 N every period yet stay within 1.5 N over 30
        // periods: contradictory on purpose, infeasible at every step.
        let s = settings("np = 30\ntrack = [\"cart.q\", \"pole.q\"]\nr = [0.01]\ndu_min = [0.1]\ndu_max = [0.5]\nsafe_input = [0.0]");
        let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
        let plant = |x: &DVector<f64>, u: f64| &ad * x + &bd * u;
        let (_, us, st) = run(
            &mut mpc,
            DVector::from_vec(vec![0.0, 0.0, 0.01, 0.0]),
            0.0,
            40,
            plant,
        );
        assert_eq!(st.len(), 40);
        assert!(
            st.iter()
                .all(|s| matches!(s, SolveStatus::Fallback(r) if r.contains("infeasible"))),
            "{:?}",
            st[0]
        );
        assert!(us.iter().all(|&u| u == 0.0));
        assert_eq!(mpc.fallback_steps(), 40);
        assert!(mpc
            .report()
            .iter()
            .any(|(k, v)| k == "fallback_steps" && *v == 40.0));
    }

    #[test]
    fn fallback_applies_the_shifted_plan() {
        let s = settings(
            "np = 20\ntrack = [\"cart.q\", \"pole.q\"]\nr = [0.01]\nqp = { max_iter = 3 }",
        );
        let mut mpc = Mpc::new(&signals(), &s, None).unwrap();
        let obs = Observation {
            y: DVector::from_vec(vec![0.0, 0.0, 0.05, 0.0]),
            x: DVector::zeros(0),
        };
        let cmd = mpc.step(0.0, &obs, &preview(0.0, 21)).unwrap();
        assert!(
            matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains("iteration limit") && r.contains("safe input"))
        );
        // With a plan from an earlier good solve, failing steps walk along it.
        mpc.plan = (0..20)
            .map(|k| DVector::from_element(1, 0.1 * k as f64))
            .collect();
        mpc.plan_age = 0;
        for k in 1..=3 {
            let cmd = mpc.step(0.0, &obs, &preview(0.0, 21)).unwrap();
            assert!((cmd.u[0] - 0.1 * k as f64).abs() < 1e-12);
            let want = format!("previous plan shifted by {k}");
            assert!(
                matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains(&want)),
                "{:?}",
                cmd.diag.status
            );
        }
        // A good solve reports its predicted trajectory (x_0..x_Np).
        let s2 = settings("np = 20\ntrack = [\"cart.q\", \"pole.q\"]\nr = [0.01]");
        let mut good = Mpc::new(&signals(), &s2, None).unwrap();
        let c0 = good.step(0.0, &obs, &preview(0.0, 21)).unwrap();
        assert_eq!(c0.diag.status, SolveStatus::Solved);
        assert_eq!(c0.diag.predicted.unwrap().shape(), (4, 21));
    }

    #[test]
    fn bad_settings_are_errors_not_panics() {
        assert!(Mpc::new(&signals(), &settings("u_min = [2]\nu_max = [1]"), None).is_err());
        assert!(Mpc::new(&signals(), &settings("np = 0"), None).is_err());
        assert!(Mpc::new(&signals(), &settings("track = [\"nope\"]"), None).is_err());
        assert!(Mpc::new(&signals(), &settings("q = [1, 2, 3]"), None).is_err());
        assert!(Mpc::new(
            &signals(),
            &settings("disturbance = \"input\"\n[estimator]\nkind = \"none\""),
            None
        )
        .is_err());
        assert!(toml::from_str::<MpcSettings>(&format!("bogus = 1\n{PAPER_MODEL}")).is_err());
        // Linearize without dynamics.
        let s: MpcSettings = toml::from_str("[model]\nsource = \"linearize\"").unwrap();
        assert!(Mpc::new(&signals(), &s, None).is_err());
    }

    pub(super) fn ampc_settings(adapt: &str) -> MpcSettings {
        // Gentle enough for the 1.5 N bound on the nonlinear plant (q = [10, 1], r = 0.01 makes
        // every variant, fixed or adaptive, saturate and drop the pole on a 1 m step).
        toml::from_str(&format!(
            r#"
            adapt = "{adapt}"
            np = 40
            track = ["cart.q", "pole.q"]
            q = [1, 1]
            r = [0.1]
            r_du = [1]
            terminal = "dare"
            [model]
            source = "linearize"
            "#
        ))
        .unwrap()
    }

    #[test]
    fn ampc_settles_the_nonlinear_cart_pendulum() {
        for adapt in ["linearize", "estimate"] {
            let cp = CartPendulum::default();
            let plant = cp.clone();
            let mut c = Mpc::new(&signals(), &ampc_settings(adapt), Some(Box::new(cp))).unwrap();
            assert_eq!(c.name(), "ampc");
            let (xs, us, st) = run(&mut c, DVector::zeros(4), 1.0, 300, |x, u| {
                plant.step(x, &DVector::from_element(1, u), PERIOD)
            });
            assert!(us.iter().all(|u| u.abs() <= 1.5));
            assert!(xs.iter().all(|x| x[2].abs() < 0.5), "{adapt}: fell over");
            let fails = st
                .iter()
                .filter(|s| !matches!(s, SolveStatus::Solved))
                .count();
            assert_eq!(fails, 0, "{adapt}");
            // Settles within 2 % by 5 s (measured: 4.0 s, undershoot -0.022 m, max angle 0.11 rad).
            let tail = &xs[100..];
            assert!(
                tail.iter().all(|x| (x[0] - 1.0).abs() < 0.02),
                "{adapt}: not settled, x_end = {}",
                xs[299]
            );
            assert!((xs[299][0] - 1.0).abs() < 1e-3);
        }
    }

    #[test]
    fn nonlinear_plant_zero_offset_under_0_2_n() {
        // mpc (LTI at upright, steady-state filter), ampc (both modes, LTV filter) and mpc with
        // the EKF, all with the input disturbance model, on the nonlinear cart-pendulum pushed by
        // a constant 0.2 N: zero steady-state position error, pole upright, |u| <= 1.5.
        let cases = [
            ("none", "kalman"),
            ("none", "ekf"),
            ("linearize", "ltv"),
            ("estimate", "ltv"),
        ];
        for (adapt, kind) in cases {
            let cp = CartPendulum::default();
            let plant = cp.clone();
            let mut s = ampc_settings(adapt);
            s.disturbance = Disturbance::Input;
            s.estimator.kind = Some(if kind == "kalman" {
                EstimatorKind::Kalman
            } else if kind == "ekf" {
                EstimatorKind::Ekf
            } else {
                EstimatorKind::Ltv
            });
            s.estimator.q_d = vec![1e-2];
            let mut c = Mpc::new(&signals(), &s, Some(Box::new(cp))).unwrap();
            let (xs, us, st) = run(&mut c, DVector::zeros(4), 1.0, 400, |x, u| {
                plant.step(x, &DVector::from_element(1, u + 0.2), PERIOD)
            });
            assert!(us.iter().all(|u| u.abs() <= 1.5));
            assert!(
                xs.iter().all(|x| x[2].abs() < 0.5),
                "{adapt}/{kind}: fell over"
            );
            assert!(
                st.iter().all(|s| *s == SolveStatus::Solved),
                "{adapt}/{kind}"
            );
            let end = &xs[399];
            assert!(
                (end[0] - 1.0).abs() < 1e-5 && end[2].abs() < 1e-5,
                "{adapt}/{kind}: {end}"
            );
        }
    }
}

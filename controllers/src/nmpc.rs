//! `nmpc`: nonlinear MPC by multiple shooting and Gauss-Newton SQP on any [`Dynamics`].
//!
//! # Problem
//! Decision variables: the free moves `U_0..U_{Nc-1}` (move blocking of the deviation from the
//! feed-forward: `u_k = U_min(k, Nc-1) + u_ref,k - u_ref,min(k, Nc-1)`, so the held samples follow
//! the feed-forward's shape; `u_k = U_min(k, Nc-1)` without feed-forward),
//! the shooting states `x_1..x_Np` (`x_0` is the measured state) and one slack `eps_{k,s} >= 0`
//! per soft bound `s` and sample `k = 1..Np`. With `F` the model's discrete step over the
//! control period (`Dynamics::step`) and `z(x)` the tracked variables (model outputs
//! `Dynamics::output` or states, by name):
//!
//! `min  sum_{k=1}^{Np-1} |z(x_k) - r_k|^2_Q + |z(x_Np) - r_Np|^2_Qt
//!       + sum_{k=0}^{Np-1} |u_k - u_ref,k|^2_R + sum_{j=0}^{Nc-1} |U_j - U_{j-1}|^2_Rdu
//!       + rho sum eps`
//!
//! `s.t. x_{k+1} = F(x_k, u_k) (+ d, see [`DisturbanceModel`])`, `u_min <= u_k <= u_max`,
//! `lo_s - eps_{k,s} <= h_s(x_k) <= hi_s + eps_{k,s}`, `eps >= 0`,
//!
//! with `r_k` the reference preview at `t + k dt`, `U_{-1}` the previously applied input and
//! `u_ref,k` zero or the feed-forward channels' preview. This is exactly the cost of
//! [`crate::mpc::LinearMpc`] (no weight on `z_0`, the last free move weighted for every held
//! sample, increments over the free moves only, the L1 slack penalty per sample and bound) with a
//! terminal weight `Qt` on the tracked variables, so on a linear model with `u_ref = 0` both give
//! the same plan.
//!
//! # Method
//! Gauss-Newton SQP: at the iterate `(x_k, U_j)` the dynamics are linearised
//! (`Dynamics::linearize(x_k, u_k, Some(dt))`: `A_k`, `B_k`, `F(x_k, u_k)`, the output Jacobian
//! `C`), the tracked and soft-bounded variables too, and the QP in the step
//! `(dU, dx_1..dx_Np, eps)` keeps the exact gradient of the cost with the Gauss-Newton Hessian
//! (`2 C' Q C`, `2 R`, `2 Rdu`). The linearised dynamics `dx_{k+1} = A_k dx_k + B_k du_k + c_k`
//! carry the defects `c_k = F(x_k, u_k) - x_{k+1}`; `dx_0 = 0` because the first shooting state is
//! set to the measurement (the measurement change shows up as the defect of the first interval).
//! The QP is posed condensed (states eliminated through the sensitivities
//! `S_{k+1} = A_k S_k + B_k E_j`: a dense QP in the `Nc nu` moves and the slacks, solved by the
//! dense interior point or Clarabel per `qp.dense_solver`) or sparse (the multiple-shooting QP
//! with the dynamics as equality rows, Clarabel, its factorisation pattern kept across solves);
//! see [`NmpcFormulation`] for the measurement behind the default. The QP objective is `J`
//! less a constant (Hessian `2 W`, gradient `2 W res`, slacks `rho`), the convention of
//! [`crate::mpc::LinearMpc`]. A condensed QP's interior-point solution is polished: the active set
//! it suggests is solved exactly (a few corrections allowed) and kept when it passes the KKT
//! checks, which removes the interior point's offsets from weakly active rows (else a noise floor
//! of ~1e-6 in the SQP step).
//!
//! Modes ([`NmpcMode`]):
//! - `rti`: one SQP iteration per sample with a full step: linearise at the shifted previous
//!   solution (the first shooting state replaced by the measurement), one QP, update. A sample
//!   without a previous solution to shift (the first one, or the one after a fallback) is
//!   iterated as in `converged`.
//! - `converged`: iterate until the KKT residual is at most `kkt_tolerance` or `max_iterations`
//!   QPs were solved; each step is globalised by a backtracking (Armijo) line search on the L1
//!   merit `phi = J + mu sum_k |x_{k+1} - F(x_k, u_k)|_1` (J with the soft penalty evaluated
//!   exactly, `rho sum max(0, h - hi, lo - h)`), the decrease demanded from the convex model of
//!   `phi` the QP minimised; `mu` is raised (per sample, from 1) until that model predicts a
//!   decrease of at least 10 % of `mu |c|_1` (Nocedal & Wright, eq. 18.36): no multipliers needed.
//!   A line search that finds no decrease ends the iterations with
//!   [`SolveStatus::MaxIterations`] (the iterate before it is used), as does the cap.
//!
//! Diagnostics: `iterations` = SQP iterations (QPs solved); `extra`: `kkt` (below), `qp_iterations`
//! (interior-point iterations, summed), `cost` (the Gauss-Newton model of `J` at the returned plan,
//! exact at convergence), `slack_max`, `fallbacks` (so far), `time_linearize`, `time_qp`,
//! `time_line_search` (seconds this step); `predicted` = the plan's states `x_0..x_Np`
//! (nx x (Np + 1)).
//!
//! KKT residual (`ctrl.kkt`): the infinity norm of the full SQP step `(dU, dx)` of the last QP
//! solved. The QP has the exact gradient of the cost and the exact constraint values, so its step
//! is zero exactly at a KKT point of the problem (the Gauss-Newton Hessian only changes the path);
//! in `rti` it measures how far the shifted guess was from a KKT point. Reaching the default 1e-8
//! needs exact Jacobians: with central differences (e.g. [`crate::analytic::CartPendulum`]) the
//! step has a floor of about 1e-7 over long unstable horizons, so use 1e-6 there.
//!
//! Warm start: the previous solution shifted by one sample (`x_k <- x_{k+1}`,
//! `x_Np <- F(x_Np, u_{Np-1})`, `U_j <- U_min(j+1, Nc-1)`). The first step (and the step after a
//! fallback) starts from `U_j = u_ref,j` clamped into the bounds and the states simulated from the
//! measurement.
//!
//! Fallback: when the linearisation or a QP is not finite or fails, the command is the previous
//! good plan shifted by the number of failed steps in a row (else `u_ref,0` clamped) with
//! [`SolveStatus::Fallback`], and the next step starts cold.

use crate::dense_qp::{DenseQp, DenseQpSolver};
use crate::model::Dynamics;
use crate::predictive::{broadcast, SoftBound};
use crate::qp::{DenseSolver, QpBuilder, QpSettings, QpSolution, QpSolver, QpStatus};
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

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
/// Measured on the planar satellite (benchmark `nmpc`: N = 6, Nc = 2, 10 states, 2 inputs, 14
/// tracked variables; 2-core machine at load 2.4, medians): the condensed QP (4 variables, 8
/// bound rows, dense interior point) takes 48 us per RTI step, the sparse one (64 variables, 60
/// equality rows, Clarabel) 928 us, for the same answer; the linearisation around them takes
/// about 1 ms either way. Condensing is the default; use `sparse` for long horizons on open-loop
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
    #[serde(default = "d_np")]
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
    #[serde(default = "one")]
    pub q: Vec<f64>,
    /// Weights on the tracked variables at `Np` (default `q`).
    #[serde(default)]
    pub q_terminal: Option<Vec<f64>>,
    /// Weights on `u - u_ref` (diagonal; default 0).
    #[serde(default = "zero")]
    pub r: Vec<f64>,
    /// Weights on the input increments per period (diagonal; default 0).
    #[serde(default = "zero")]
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

fn d_np() -> usize {
    20
}
fn one() -> Vec<f64> {
    vec![1.0]
}
fn zero() -> Vec<f64> {
    vec![0.0]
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
            np: d_np(),
            nc: None,
            track: Vec::new(),
            q: one(),
            q_terminal: None,
            r: zero(),
            r_du: zero(),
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

/// Where a named variable comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Sel {
    State(usize),
    Output(usize),
}

/// An SQP iterate: shooting states `x_0..x_Np` and free moves `U_0..U_{Nc-1}`.
#[derive(Debug, Clone)]
struct Iterate {
    x: Vec<DVector<f64>>,
    u: Vec<DVector<f64>>,
}

/// The linearisation of the problem at an iterate.
struct Lin {
    /// `A_k`, `B_k`, k = 0..Np-1.
    a: Vec<DMatrix<f64>>,
    b: Vec<DMatrix<f64>>,
    /// Defects `c_k = F(x_k, u_k) - x_{k+1}`, k = 0..Np-1.
    c: Vec<DVector<f64>>,
    /// Tracked values and Jacobians at `x_k`, k = 0..=Np (index 0 unused).
    z: Vec<DVector<f64>>,
    cz: Vec<DMatrix<f64>>,
    /// Soft-bounded values and Jacobians, k = 0..=Np (index 0 unused).
    s: Vec<DVector<f64>>,
    cs: Vec<DMatrix<f64>>,
}

/// A QP step.
struct Step {
    du: Vec<DVector<f64>>,
    /// `dx_0..dx_Np` (`dx_0 = 0`).
    dx: Vec<DVector<f64>>,
    eps_max: f64,
    iterations: u32,
}

/// References of one sample: `z[k]`, k = 0..=Np (index 0 unused), `u[k]`, k = 0..Np-1.
struct Refs {
    z: Vec<DVector<f64>>,
    u: Vec<DVector<f64>>,
}

/// The `nmpc` controller.
pub struct Nmpc {
    dynamics: Box<dyn Dynamics>,
    nx: usize,
    nu: usize,
    np: usize,
    nc: usize,
    dt: f64,
    mode: NmpcMode,
    formulation: NmpcFormulation,
    line_search: bool,
    kkt_tol: f64,
    max_iter: u32,
    track: Vec<Sel>,
    ref_idx: Vec<Option<usize>>,
    ff_idx: Option<Vec<usize>>,
    q: DVector<f64>,
    qt: DVector<f64>,
    r: DVector<f64>,
    rdu: DVector<f64>,
    soft: Vec<Sel>,
    soft_lo: DVector<f64>,
    soft_hi: DVector<f64>,
    rho: f64,
    u_min: DVector<f64>,
    u_max: DVector<f64>,
    need_outputs: bool,
    ny: usize,
    qp: QpSolver,
    dense: DenseQpSolver,
    dense_solver: DenseSolver,
    guess: Option<Iterate>,
    plan: Vec<DVector<f64>>,
    plan_age: usize,
    u_prev: Option<DVector<f64>>,
    steps: u64,
    fallbacks: u64,
    dense_fallbacks: u64,
    polished: u64,
    /// Seconds spent this step in linearisation, QPs and line-search simulations.
    timing: [f64; 3],
    /// `u_ref,k - u_ref,blk(k)`, k = 0..Np-1, this sample: the blocked quantity is the deviation
    /// from the feed-forward.
    u_off: Vec<DVector<f64>>,
    /// Bounds of the free moves this sample (the last one's tightened by the offsets).
    move_lo: Vec<DVector<f64>>,
    move_hi: Vec<DVector<f64>>,
    disturbance: DisturbanceModel,
    disturbance_gain: f64,
    /// Disturbance estimate `d` and the previous sample's measured state and applied input.
    d: DVector<f64>,
    last: Option<(DVector<f64>, DVector<f64>)>,
}

fn nonneg(v: &DVector<f64>, what: &str) -> Result<(), ControlError> {
    if v.iter().all(|x| x.is_finite() && *x >= 0.0) {
        Ok(())
    } else {
        Err(ControlError::Config(format!(
            "nmpc.{what} must be finite and >= 0"
        )))
    }
}

fn finite_v(v: &DVector<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn finite_m(m: &DMatrix<f64>) -> bool {
    m.iter().all(|x| x.is_finite())
}

fn inf_norm(v: &DVector<f64>) -> f64 {
    v.iter().fold(0.0_f64, |m, x| m.max(x.abs()))
}

impl Nmpc {
    /// Builds the controller for the robot's signals with its own model `dynamics`.
    pub fn new(
        signals: &Signals,
        settings: &NmpcSettings,
        dynamics: Box<dyn Dynamics>,
    ) -> Result<Self, ControlError> {
        let s = settings;
        let nu = signals.actuated.len();
        let (nx, dnu) = (dynamics.nx(), dynamics.nu());
        if nu == 0 {
            return Err(ControlError::Config(
                "nmpc needs at least one actuated joint".into(),
            ));
        }
        if dnu != nu {
            return Err(ControlError::Config(format!(
                "nmpc: the model has {dnu} inputs, the robot {nu} actuated joints"
            )));
        }
        if nx == 0 {
            return Err(ControlError::Config("nmpc: the model has no state".into()));
        }
        if signals.effort_limit.len() != nu {
            return Err(ControlError::Config(
                "signals: one effort limit per actuated joint".into(),
            ));
        }
        let dt = signals.period;
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Config(format!(
                "control period must be > 0 (got {dt})"
            )));
        }
        let np = s.np;
        let nc = s.nc.unwrap_or(np);
        if np == 0 || nc == 0 || nc > np {
            return Err(ControlError::Config(format!(
                "nmpc: need np >= 1 and 1 <= nc <= np (np = {np}, nc = {nc})"
            )));
        }
        let state_names = dynamics.state_names();
        let output_names = dynamics.output_names();
        if state_names.len() != nx {
            return Err(ControlError::Config(format!(
                "nmpc: the model names {} states but has {nx}",
                state_names.len()
            )));
        }
        let sel = |name: &str| -> Result<Sel, ControlError> {
            // A state name is read from the state even when the model also lists it as an output
            // (the default outputs are the states): no output Jacobian needed for it.
            if let Some(i) = state_names.iter().position(|n| n == name) {
                Ok(Sel::State(i))
            } else if let Some(i) = output_names.iter().position(|n| n == name) {
                Ok(Sel::Output(i))
            } else {
                Err(ControlError::Config(format!(
                    "nmpc: '{name}' is neither a model output ({}) nor a state ({})",
                    output_names.join(", "),
                    state_names.join(", ")
                )))
            }
        };
        let track_names = if s.track.is_empty() {
            state_names.clone()
        } else {
            s.track.clone()
        };
        let track = track_names
            .iter()
            .map(|n| sel(n))
            .collect::<Result<Vec<_>, _>>()?;
        let nz = track.len();
        let q = broadcast(&s.q, nz, "nmpc.q")?;
        let qt = match &s.q_terminal {
            Some(v) => broadcast(v, nz, "nmpc.q_terminal")?,
            None => q.clone(),
        };
        let r = broadcast(&s.r, nu, "nmpc.r")?;
        let rdu = broadcast(&s.r_du, nu, "nmpc.r_du")?;
        nonneg(&q, "q")?;
        nonneg(&qt, "q_terminal")?;
        nonneg(&r, "r")?;
        nonneg(&rdu, "r_du")?;
        let lim = DVector::from_column_slice(&signals.effort_limit);
        let u_min = match &s.u_min {
            Some(v) => broadcast(v, nu, "nmpc.u_min")?,
            None => -lim.clone(),
        };
        let u_max = match &s.u_max {
            Some(v) => broadcast(v, nu, "nmpc.u_max")?,
            None => lim,
        };
        for i in 0..nu {
            if u_min[i].is_nan()
                || u_max[i].is_nan()
                || u_min[i] > u_max[i]
                || u_min[i] == f64::INFINITY
                || u_max[i] == f64::NEG_INFINITY
            {
                return Err(ControlError::Config(format!(
                    "nmpc: input {i}: bounds [{}, {}]",
                    u_min[i], u_max[i]
                )));
            }
        }
        let soft = s
            .soft
            .iter()
            .map(|b| sel(&b.signal))
            .collect::<Result<Vec<_>, _>>()?;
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
        let ff_idx = if s.feedforward.is_empty() {
            None
        } else if s.feedforward.len() != nu {
            return Err(ControlError::Config(format!(
                "nmpc.feedforward: {} channels for {nu} inputs",
                s.feedforward.len()
            )));
        } else {
            Some(
                s.feedforward
                    .iter()
                    .map(|n| signals.reference_index(n))
                    .collect::<Result<Vec<_>, _>>()?,
            )
        };
        let ref_idx = track_names
            .iter()
            .map(|n| signals.reference_index(n).ok())
            .collect();
        let need_outputs = track
            .iter()
            .chain(&soft)
            .any(|s| matches!(s, Sel::Output(_)));
        Ok(Nmpc {
            nx,
            nu,
            np,
            nc,
            dt,
            mode: s.mode,
            formulation: s.formulation,
            line_search: s.line_search,
            kkt_tol: s.kkt_tolerance,
            max_iter: s.max_iterations,
            track,
            ref_idx,
            ff_idx,
            q,
            qt,
            r,
            rdu,
            soft_lo: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.min)),
            soft_hi: DVector::from_iterator(s.soft.len(), s.soft.iter().map(|b| b.max)),
            soft,
            rho: s.slack_weight,
            need_outputs,
            ny: output_names.len(),
            qp: QpSolver::new(s.qp.clone())?,
            dense: DenseQpSolver::new(s.qp.clone())?,
            dense_solver: s.qp.dense_solver,
            guess: None,
            plan: Vec::new(),
            plan_age: 0,
            u_prev: None,
            steps: 0,
            fallbacks: 0,
            dense_fallbacks: 0,
            polished: 0,
            timing: [0.0; 3],
            u_off: vec![DVector::zeros(nu); np],
            move_lo: vec![u_min.clone(); nc],
            move_hi: vec![u_max.clone(); nc],
            u_min,
            u_max,
            disturbance: s.disturbance,
            disturbance_gain: s.disturbance_gain,
            d: DVector::zeros(nx),
            last: None,
            dynamics,
        })
    }

    /// Steps whose command was a fallback so far.
    pub fn fallback_steps(&self) -> u64 {
        self.fallbacks
    }

    /// Condensed QPs the dense interior point left unconverged (solved again by Clarabel).
    pub fn dense_fallbacks(&self) -> u64 {
        self.dense_fallbacks
    }

    /// The prediction and control horizons.
    pub fn horizons(&self) -> (usize, usize) {
        (self.np, self.nc)
    }

    fn nz(&self) -> usize {
        self.track.len()
    }

    fn ns(&self) -> usize {
        self.soft.len()
    }

    fn blk(&self, k: usize) -> usize {
        k.min(self.nc - 1)
    }

    fn clamp(&self, u: &DVector<f64>) -> DVector<f64> {
        u.zip_zip_map(&self.u_min, &self.u_max, |v, lo, hi| v.clamp(lo, hi))
    }

    /// The input at sample `k` of the moves `u`: `U_blk(k) + u_off,k`.
    fn input(&self, u: &[DVector<f64>], k: usize) -> DVector<f64> {
        &u[self.blk(k)] + &self.u_off[k]
    }

    /// The prediction model: the model's step plus the disturbance estimate.
    fn predict(&self, x: &DVector<f64>, u: &DVector<f64>) -> DVector<f64> {
        let f = self.dynamics.step(x, u, self.dt);
        if self.disturbance == DisturbanceModel::None || f.len() != self.nx {
            f
        } else {
            f + &self.d
        }
    }

    /// Offsets and move bounds of this sample from the feed-forward preview. The held samples
    /// share the last move, so its box is the intersection of theirs (`u_min - off_k`,
    /// `u_max - off_k`); an empty intersection is left for the QP to report as infeasible.
    fn set_offsets(&mut self, refs: &Refs) {
        for k in 0..self.np {
            self.u_off[k] = &refs.u[k] - &refs.u[self.blk(k)];
        }
        let last = self.nc - 1;
        for j in 0..self.nc {
            self.move_lo[j] = self.u_min.clone();
            self.move_hi[j] = self.u_max.clone();
        }
        for k in last..self.np {
            for i in 0..self.nu {
                let o = self.u_off[k][i];
                self.move_lo[last][i] = self.move_lo[last][i].max(self.u_min[i] - o);
                self.move_hi[last][i] = self.move_hi[last][i].min(self.u_max[i] - o);
            }
        }
    }

    /// Updates the disturbance estimate from the measured state `x0`.
    fn estimate_disturbance(&mut self, x0: &DVector<f64>) {
        if self.disturbance == DisturbanceModel::None {
            return;
        }
        if let Some((xl, ul)) = &self.last {
            let f = self.dynamics.step(xl, ul, self.dt);
            if f.len() == self.nx && finite_v(&f) {
                let g = self.disturbance_gain;
                self.d = &self.d * (1.0 - g) + (x0 - f) * g;
            }
        }
    }

    fn refs(&self, reference: &Preview) -> Result<Refs, ControlError> {
        let pick = |k: usize, j: usize| -> Result<f64, ControlError> {
            reference.at(k).get(j).copied().ok_or_else(|| {
                ControlError::Dimension(format!(
                    "reference sample {k} has {} values, channel {j} asked for",
                    reference.at(k).len()
                ))
            })
        };
        let mut z = Vec::with_capacity(self.np + 1);
        for k in 0..=self.np {
            let mut v = DVector::zeros(self.nz());
            for (i, j) in self.ref_idx.iter().enumerate() {
                if let Some(j) = j {
                    v[i] = pick(k, *j)?;
                }
            }
            z.push(v);
        }
        let mut u = Vec::with_capacity(self.np);
        for k in 0..self.np {
            let mut v = DVector::zeros(self.nu);
            if let Some(idx) = &self.ff_idx {
                for (i, &j) in idx.iter().enumerate() {
                    v[i] = pick(k, j)?;
                }
            }
            u.push(v);
        }
        if z.iter().chain(&u).any(|v| !finite_v(v)) {
            return Err(ControlError::Failed("the reference is not finite".into()));
        }
        Ok(Refs { z, u })
    }

    /// Values of named variables at `x` with outputs `y`, and (with `c` the output Jacobian)
    /// their Jacobian.
    fn select(
        &self,
        sels: &[Sel],
        x: &DVector<f64>,
        y: Option<&DVector<f64>>,
        c: Option<&DMatrix<f64>>,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let n = sels.len();
        let mut v = DVector::zeros(n);
        let mut jac = DMatrix::zeros(if c.is_some() { n } else { 0 }, self.nx);
        for (i, s) in sels.iter().enumerate() {
            match *s {
                Sel::State(j) => {
                    v[i] = x[j];
                    if c.is_some() {
                        jac[(i, j)] = 1.0;
                    }
                }
                Sel::Output(j) => {
                    v[i] = y.map_or(f64::NAN, |y| y.get(j).copied().unwrap_or(f64::NAN));
                    if let Some(c) = c {
                        jac.row_mut(i).copy_from(&c.row(j));
                    }
                }
            }
        }
        (v, jac)
    }

    /// Forward simulation of the moves from `x0`.
    fn simulate(&self, x0: &DVector<f64>, u: &[DVector<f64>]) -> Vec<DVector<f64>> {
        let mut x = Vec::with_capacity(self.np + 1);
        x.push(x0.clone());
        for k in 0..self.np {
            let next = if finite_v(&x[k]) {
                self.predict(&x[k], &self.input(u, k))
            } else {
                DVector::from_element(self.nx, f64::NAN)
            };
            x.push(next);
        }
        x
    }

    fn cold_start(&self, x0: &DVector<f64>, refs: &Refs) -> Iterate {
        let u: Vec<DVector<f64>> = (0..self.nc)
            .map(|j| {
                refs.u[j].zip_zip_map(&self.move_lo[j], &self.move_hi[j], |v, lo, hi| {
                    v.max(lo).min(hi)
                })
            })
            .collect();
        Iterate {
            x: self.simulate(x0, &u),
            u,
        }
    }

    fn shifted(&self, prev: &Iterate, x0: &DVector<f64>, refs: &Refs) -> Iterate {
        let (np, nc) = (self.np, self.nc);
        let mut u: Vec<DVector<f64>> = (0..nc)
            .map(|j| prev.u[(j + 1).min(nc - 1)].clone())
            .collect();
        // The previous plan's input one sample later on the held move: its feed-forward change.
        if nc >= 2 {
            u[nc - 1] += &refs.u[nc - 1] - &refs.u[nc - 2];
        }
        let mut x: Vec<DVector<f64>> = (0..=np).map(|k| prev.x[(k + 1).min(np)].clone()).collect();
        let last = self.predict(&prev.x[np], &self.input(&u, np - 1));
        if last.len() == self.nx && finite_v(&last) {
            x[np] = last;
        }
        x[0] = x0.clone();
        Iterate { x, u }
    }

    fn check_lin_dims(&self, l: &crate::model::Linearization, outputs: bool) -> bool {
        let (nx, nu) = (self.nx, self.nu);
        l.a.shape() == (nx, nx)
            && l.b.shape() == (nx, nu)
            && l.f0.len() == nx
            && (!outputs || (l.c.shape() == (self.ny, nx) && l.y0.len() == self.ny))
    }

    /// Linearises dynamics, tracked and soft-bounded variables at the iterate.
    fn linearize(&self, it: &Iterate) -> Result<Lin, String> {
        let np = self.np;
        if it.x.iter().chain(&it.u).any(|v| !finite_v(v)) {
            return Err("the iterate is not finite".into());
        }
        let mut lin = Lin {
            a: Vec::with_capacity(np),
            b: Vec::with_capacity(np),
            c: Vec::with_capacity(np),
            z: Vec::with_capacity(np + 1),
            cz: Vec::with_capacity(np + 1),
            s: Vec::with_capacity(np + 1),
            cs: Vec::with_capacity(np + 1),
        };
        let push_vars =
            |lin: &mut Lin, x: &DVector<f64>, y: Option<&DVector<f64>>, c: &DMatrix<f64>| {
                let (z, cz) = self.select(&self.track, x, y, Some(c));
                let (s, cs) = self.select(&self.soft, x, y, Some(c));
                lin.z.push(z);
                lin.cz.push(cz);
                lin.s.push(s);
                lin.cs.push(cs);
            };
        let empty_c = DMatrix::zeros(0, self.nx);
        for k in 0..np {
            let u = self.input(&it.u, k);
            // The outputs of x_0 (the measurement) are not in the cost.
            let outputs = self.need_outputs && k > 0;
            let mut l = if outputs {
                self.dynamics.linearize(&it.x[k], &u, Some(self.dt))
            } else {
                self.dynamics.linearize_state(&it.x[k], &u, Some(self.dt))
            };
            if self.disturbance != DisturbanceModel::None && l.f0.len() == self.nx {
                l.f0 += &self.d;
            }
            if !self.check_lin_dims(&l, outputs) {
                return Err("the linearisation has the wrong dimensions".into());
            }
            if !(finite_m(&l.a) && finite_m(&l.b) && finite_v(&l.f0)) {
                return Err(format!("the linearisation at sample {k} is not finite"));
            }
            if k == 0 {
                lin.z.push(DVector::zeros(0));
                lin.cz.push(DMatrix::zeros(0, 0));
                lin.s.push(DVector::zeros(0));
                lin.cs.push(DMatrix::zeros(0, 0));
            } else if self.need_outputs {
                push_vars(&mut lin, &it.x[k], Some(&l.y0), &l.c);
            } else {
                push_vars(&mut lin, &it.x[k], None, &empty_c);
            }
            lin.c.push(&l.f0 - &it.x[k + 1]);
            lin.a.push(l.a);
            lin.b.push(l.b);
        }
        if self.need_outputs {
            let l = self
                .dynamics
                .linearize(&it.x[np], &self.input(&it.u, np - 1), None);
            if !self.check_lin_dims(&l, true) {
                return Err("the linearisation has the wrong dimensions".into());
            }
            push_vars(&mut lin, &it.x[np], Some(&l.y0), &l.c);
        } else {
            push_vars(&mut lin, &it.x[np], None, &empty_c);
        }
        for k in 1..=np {
            if !(finite_v(&lin.z[k])
                && finite_m(&lin.cz[k])
                && finite_v(&lin.s[k])
                && finite_m(&lin.cs[k]))
            {
                return Err(format!("the outputs at sample {k} are not finite"));
            }
        }
        Ok(lin)
    }

    fn qk(&self, k: usize) -> &DVector<f64> {
        if k == self.np {
            &self.qt
        } else {
            &self.q
        }
    }

    fn u_prev_or(&self, refs: &Refs) -> DVector<f64> {
        self.u_prev
            .clone()
            .unwrap_or_else(|| self.clamp(&refs.u[0]))
    }

    /// Input part of the QP in `dU` (nv): Hessian entries `(i, j, v)` with `i <= j` (a fixed
    /// pattern) and the gradient, factor 2 as the rest.
    fn input_terms(
        &self,
        it: &Iterate,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> (Vec<(usize, usize, f64)>, DVector<f64>) {
        let (nu, nc, np) = (self.nu, self.nc, self.np);
        let mut h = Vec::new();
        let mut g = DVector::zeros(nc * nu);
        // R on u_k - u_ref,k.
        for j in 0..nc {
            let ks: Vec<usize> = if j + 1 == nc {
                (j..np).collect()
            } else {
                vec![j]
            };
            for i in 0..nu {
                let w = self.r[i];
                h.push((j * nu + i, j * nu + i, 2.0 * w * ks.len() as f64));
                let res: f64 = ks
                    .iter()
                    .map(|&k| it.u[j][i] + self.u_off[k][i] - refs.u[k][i])
                    .sum();
                g[j * nu + i] += 2.0 * w * res;
            }
        }
        // R_du on U_j - U_{j-1}.
        if self.rdu.iter().any(|&v| v != 0.0) {
            for j in 0..nc {
                for i in 0..nu {
                    let w = self.rdu[i];
                    let prev = if j == 0 { u_prev[i] } else { it.u[j - 1][i] };
                    let res = it.u[j][i] - prev;
                    let v = j * nu + i;
                    h.push((v, v, 2.0 * w));
                    g[v] += 2.0 * w * res;
                    if j > 0 {
                        h.push((v - nu, v - nu, 2.0 * w));
                        h.push((v - nu, v, -2.0 * w));
                        g[v - nu] -= 2.0 * w * res;
                    }
                }
            }
        }
        (h, g)
    }

    fn solve_qp(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let step = match self.formulation {
            NmpcFormulation::Condensed => self.solve_condensed(it, lin, refs, u_prev),
            NmpcFormulation::Sparse => self.solve_sparse(it, lin, refs, u_prev),
        }?;
        if step.du.iter().chain(&step.dx).any(|v| !finite_v(v)) || !step.eps_max.is_finite() {
            return Err("the QP solution is not finite".into());
        }
        Ok(step)
    }

    fn solve_sparse(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let (nx, nu, np, nc, ns) = (self.nx, self.nu, self.np, self.nc, self.ns());
        let nv = nc * nu;
        let xi = |k: usize| nv + (k - 1) * nx; // dx_k, k = 1..np
        let eps0 = nv + np * nx;
        let mut b = QpBuilder::new(eps0 + np * ns);
        let (hu, gu) = self.input_terms(it, refs, u_prev);
        for (i, j, v) in hu {
            b.hess(i, j, v);
        }
        for i in 0..nv {
            b.lin(i, gu[i]);
        }
        for k in 1..=np {
            let q = self.qk(k);
            let cz = &lin.cz[k];
            let w = cz.transpose() * DMatrix::from_diagonal(q) * cz;
            let res = (&lin.z[k] - &refs.z[k]).component_mul(q);
            let g = cz.transpose() * res;
            for c in 0..nx {
                b.lin(xi(k) + c, 2.0 * g[c]);
                for r in 0..=c {
                    b.hess(xi(k) + r, xi(k) + c, 2.0 * w[(r, c)]);
                }
            }
        }
        // Dynamics: dx_{k+1} - A_k dx_k - B_k dU_j = c_k.
        for k in 0..np {
            let j = self.blk(k);
            for i in 0..nx {
                let mut row = vec![(xi(k + 1) + i, 1.0)];
                if k > 0 {
                    row.extend((0..nx).map(|l| (xi(k) + l, -lin.a[k][(i, l)])));
                }
                row.extend((0..nu).map(|l| (j * nu + l, -lin.b[k][(i, l)])));
                b.eq(row, lin.c[k][i]);
            }
        }
        for j in 0..nc {
            for i in 0..nu {
                let v = j * nu + i;
                b.le(vec![(v, 1.0)], self.move_hi[j][i] - it.u[j][i]);
                b.le(vec![(v, -1.0)], it.u[j][i] - self.move_lo[j][i]);
            }
        }
        for k in 1..=np {
            for s in 0..ns {
                let e = eps0 + (k - 1) * ns + s;
                let cs = &lin.cs[k];
                let row: Vec<(usize, f64)> = (0..nx)
                    .map(|l| (xi(k) + l, cs[(s, l)]))
                    .chain([(e, -1.0)])
                    .collect();
                let neg: Vec<(usize, f64)> = row
                    .iter()
                    .map(|&(j, v)| if j == e { (j, v) } else { (j, -v) })
                    .collect();
                b.le(row, self.soft_hi[s] - lin.s[k][s]);
                b.le(neg, lin.s[k][s] - self.soft_lo[s]);
                b.lin(e, self.rho);
                b.le(vec![(e, -1.0)], 0.0);
            }
        }
        let qp = b.build();
        let sol = self.qp.solve(&qp);
        check_solution(&sol)?;
        let du = (0..nc)
            .map(|j| DVector::from_column_slice(&sol.x[j * nu..(j + 1) * nu]))
            .collect();
        let mut dx = vec![DVector::zeros(nx)];
        for k in 1..=np {
            dx.push(DVector::from_column_slice(&sol.x[xi(k)..xi(k) + nx]));
        }
        let eps_max = sol.x[eps0..].iter().fold(0.0_f64, |m, &v| m.max(v));
        Ok(Step {
            du,
            dx,
            eps_max,
            iterations: sol.iterations,
        })
    }

    fn solve_condensed(
        &mut self,
        it: &Iterate,
        lin: &Lin,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Result<Step, String> {
        let (nx, nu, np, nc, ns) = (self.nx, self.nu, self.np, self.nc, self.ns());
        let nv = nc * nu;
        let n = nv + np * ns;
        // Sensitivities dx_k = S_k dU + f_k.
        let mut sx: Vec<DMatrix<f64>> = Vec::with_capacity(np + 1);
        let mut fx: Vec<DVector<f64>> = Vec::with_capacity(np + 1);
        sx.push(DMatrix::zeros(nx, nv));
        fx.push(DVector::zeros(nx));
        for k in 0..np {
            let j = self.blk(k);
            let mut s = &lin.a[k] * &sx[k];
            {
                let mut blk = s.view_mut((0, j * nu), (nx, nu));
                blk += &lin.b[k];
            }
            sx.push(s);
            fx.push(&lin.a[k] * &fx[k] + &lin.c[k]);
        }
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut g = DVector::<f64>::zeros(n);
        let (hu, gu) = self.input_terms(it, refs, u_prev);
        for (i, j, v) in hu {
            h[(i, j)] += v;
            if i != j {
                h[(j, i)] += v;
            }
        }
        g.rows_mut(0, nv).copy_from(&gu);
        {
            let mut hv = h.view_mut((0, 0), (nv, nv));
            let mut gv = DVector::<f64>::zeros(nv);
            for k in 1..=np {
                let q = self.qk(k);
                let m = &lin.cz[k] * &sx[k]; // nz x nv
                let a = &lin.z[k] - &refs.z[k] + &lin.cz[k] * &fx[k];
                let qm = DMatrix::from_diagonal(q) * &m;
                hv.gemm(2.0, &m.transpose(), &qm, 1.0);
                gv.gemv_tr(2.0, &m, &a.component_mul(q), 1.0);
            }
            let mut gview = g.rows_mut(0, nv);
            gview += gv;
        }
        // Symmetrise against round-off.
        for c in 0..n {
            for r in 0..c {
                let v = 0.5 * (h[(r, c)] + h[(c, r)]);
                h[(r, c)] = v;
                h[(c, r)] = v;
            }
        }
        // The QP objective is J less a constant (P = 2 W, q = 2 W res): the L1 penalty enters as
        // rho.
        for e in nv..n {
            g[e] = self.rho;
        }
        // Rows: input bounds, soft rows, slack signs.
        let mut rows: Vec<(DVector<f64>, f64, f64)> = Vec::new();
        for j in 0..nc {
            for i in 0..nu {
                let mut gr = DVector::zeros(n);
                gr[j * nu + i] = 1.0;
                rows.push((
                    gr,
                    self.move_lo[j][i] - it.u[j][i],
                    self.move_hi[j][i] - it.u[j][i],
                ));
            }
        }
        for k in 1..=np {
            if ns == 0 {
                break;
            }
            let csk = &lin.cs[k] * &sx[k];
            let off = &lin.s[k] + &lin.cs[k] * &fx[k];
            for s in 0..ns {
                let e = nv + (k - 1) * ns + s;
                if self.soft_hi[s].is_finite() {
                    let mut gr = DVector::zeros(n);
                    gr.rows_mut(0, nv).copy_from(&csk.row(s).transpose());
                    gr[e] = -1.0;
                    rows.push((gr, f64::NEG_INFINITY, self.soft_hi[s] - off[s]));
                }
                if self.soft_lo[s].is_finite() {
                    let mut gr = DVector::zeros(n);
                    gr.rows_mut(0, nv).copy_from(&csk.row(s).transpose());
                    gr[e] = 1.0;
                    rows.push((gr, self.soft_lo[s] - off[s], f64::INFINITY));
                }
            }
        }
        for e in nv..n {
            let mut gr = DVector::zeros(n);
            gr[e] = 1.0;
            rows.push((gr, 0.0, f64::INFINITY));
        }
        rows.retain(|r| r.1.is_finite() || r.2.is_finite());
        let mut qp = DenseQp::zeros(n, rows.len());
        qp.h = h;
        qp.c = g;
        for (i, (gr, lo, hi)) in rows.into_iter().enumerate() {
            qp.g.row_mut(i).copy_from(&gr.transpose());
            qp.lo[i] = lo;
            qp.hi[i] = hi;
        }
        let clarabel = |solver: &mut QpSolver| {
            let mut sol = solver.solve(&qp.to_sparse());
            // Per-side multipliers (upper, then lower, row by row) to signed row multipliers.
            let mut z = vec![0.0; qp.g.nrows()];
            let mut i = 0;
            for (r, zr) in z.iter_mut().enumerate() {
                if qp.hi[r] < f64::INFINITY {
                    *zr += sol.z.get(i).copied().unwrap_or(f64::NAN);
                    i += 1;
                }
                if qp.lo[r] > f64::NEG_INFINITY {
                    *zr -= sol.z.get(i).copied().unwrap_or(f64::NAN);
                    i += 1;
                }
            }
            sol.z = z;
            sol
        };
        let sol = match self.dense_solver {
            DenseSolver::InteriorPoint => {
                let sol = self.dense.solve(&qp);
                if matches!(sol.status, QpStatus::MaxIterations | QpStatus::Failed(_)) {
                    self.dense_fallbacks += 1;
                    clarabel(&mut self.qp)
                } else {
                    sol
                }
            }
            DenseSolver::Clarabel => clarabel(&mut self.qp),
        };
        check_solution(&sol)?;
        let x = match polish(&qp, &sol.x, &sol.z) {
            Some(x) => {
                self.polished += 1;
                x
            }
            None => DVector::from_column_slice(&sol.x),
        };
        let v = x.rows(0, nv).into_owned();
        let du = (0..nc).map(|j| v.rows(j * nu, nu).into_owned()).collect();
        let dx = (0..=np).map(|k| &sx[k] * &v + &fx[k]).collect();
        let eps_max = x.rows(nv, n - nv).iter().fold(0.0_f64, |m, &v| m.max(v));
        Ok(Step {
            du,
            dx,
            eps_max,
            iterations: sol.iterations,
        })
    }

    /// Input part of the cost at moves `u`.
    fn input_cost(&self, u: &[DVector<f64>], refs: &Refs, u_prev: &DVector<f64>) -> f64 {
        let mut j = 0.0;
        for k in 0..self.np {
            let d = self.input(u, k) - &refs.u[k];
            j += d.component_mul(&d).dot(&self.r);
        }
        if self.rdu.iter().any(|&v| v != 0.0) {
            for m in 0..self.nc {
                let d = if m == 0 {
                    &u[0] - u_prev
                } else {
                    &u[m] - &u[m - 1]
                };
                j += d.component_mul(&d).dot(&self.rdu);
            }
        }
        j
    }

    /// Tracking and soft part of the cost at sample `k` from tracked values `z`, soft values `s`.
    fn stage_cost(&self, k: usize, z: &DVector<f64>, s: &DVector<f64>, refs: &Refs) -> f64 {
        let e = z - &refs.z[k];
        let mut j = e.component_mul(&e).dot(self.qk(k));
        for i in 0..s.len() {
            let v = (s[i] - self.soft_hi[i])
                .max(self.soft_lo[i] - s[i])
                .max(0.0);
            j += self.rho * v;
        }
        j
    }

    /// The Gauss-Newton model of the cost at `iterate + alpha step` (exact at `alpha = 0`).
    fn model_cost(
        &self,
        it: &Iterate,
        lin: &Lin,
        step: &Step,
        alpha: f64,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> f64 {
        let u: Vec<DVector<f64>> =
            it.u.iter()
                .zip(&step.du)
                .map(|(u, d)| u + d * alpha)
                .collect();
        let mut j = self.input_cost(&u, refs, u_prev);
        for k in 1..=self.np {
            let dx = &step.dx[k] * alpha;
            let z = &lin.z[k] + &lin.cz[k] * &dx;
            let s = &lin.s[k] + &lin.cs[k] * &dx;
            j += self.stage_cost(k, &z, &s, refs);
        }
        j
    }

    /// The exact cost and the defects' L1 norm at an iterate (`None` if not finite).
    fn exact_cost(&self, it: &Iterate, refs: &Refs, u_prev: &DVector<f64>) -> Option<(f64, f64)> {
        let mut j = self.input_cost(&it.u, refs, u_prev);
        let mut defect = 0.0;
        for k in 0..self.np {
            let f = self.predict(&it.x[k], &self.input(&it.u, k));
            if f.len() != self.nx {
                return None;
            }
            defect += (f - &it.x[k + 1]).lp_norm(1);
            let x = &it.x[k + 1];
            let y = if self.need_outputs {
                let y = self.dynamics.output(x);
                if y.len() != self.ny {
                    return None;
                }
                Some(y)
            } else {
                None
            };
            let (z, _) = self.select(&self.track, x, y.as_ref(), None);
            let (s, _) = self.select(&self.soft, x, y.as_ref(), None);
            j += self.stage_cost(k + 1, &z, &s, refs);
        }
        (j.is_finite() && defect.is_finite()).then_some((j, defect))
    }

    fn advance(it: &Iterate, step: &Step, alpha: f64) -> Iterate {
        Iterate {
            x: it
                .x
                .iter()
                .zip(&step.dx)
                .map(|(x, d)| x + d * alpha)
                .collect(),
            u: it
                .u
                .iter()
                .zip(&step.du)
                .map(|(u, d)| u + d * alpha)
                .collect(),
        }
    }

    /// The SQP: returns the final iterate, status, SQP iterations, QP iterations, KKT residual,
    /// model cost and largest slack; `Err` with a reason for a fallback.
    #[allow(clippy::type_complexity)]
    fn sqp(
        &mut self,
        mut it: Iterate,
        refs: &Refs,
        u_prev: &DVector<f64>,
        cold: bool,
    ) -> Result<(Iterate, SolveStatus, u32, u32, f64, f64, f64), String> {
        // RTI without a previous solution to shift iterates like `converged`.
        let rti = self.mode == NmpcMode::Rti && !cold;
        let max_iter = if rti { 1 } else { self.max_iter };
        let mut qp_iters = 0u32;
        let mut mu = 1.0_f64;
        let mut status = SolveStatus::MaxIterations;
        let (mut kkt, mut cost, mut slack) = (f64::NAN, f64::NAN, 0.0);
        let mut iters = 0u32;
        while iters < max_iter {
            iters += 1;
            let t = Instant::now();
            let lin = self.linearize(&it)?;
            self.timing[0] += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let step = self.solve_qp(&it, &lin, refs, u_prev);
            self.timing[1] += t.elapsed().as_secs_f64();
            let step = step.map_err(|e| format!("QP at SQP iteration {iters}: {e}"))?;
            qp_iters += step.iterations;
            kkt = step
                .du
                .iter()
                .chain(&step.dx)
                .fold(0.0_f64, |m, v| m.max(inf_norm(v)));
            slack = step.eps_max;
            if rti || kkt <= self.kkt_tol || !self.line_search {
                cost = self.model_cost(&it, &lin, &step, 1.0, refs, u_prev);
                it = Self::advance(&it, &step, 1.0);
                if rti || kkt <= self.kkt_tol {
                    status = SolveStatus::Solved;
                    break;
                }
                continue;
            }
            // Line search on the L1 merit.
            let c_l1: f64 = lin.c.iter().map(|c| c.lp_norm(1)).sum();
            let m0 = self.model_cost(&it, &lin, &step, 0.0, refs, u_prev);
            let md = self.model_cost(&it, &lin, &step, 1.0, refs, u_prev);
            let pred_cost = m0 - md;
            // Raise mu only for defects above round-off (else it would chase noise).
            let x_scale = it.x.iter().fold(1.0_f64, |m, x| m.max(inf_norm(x)));
            if c_l1 > 1e-12 * x_scale * (self.nx * self.np) as f64 {
                mu = mu.max(-pred_cost / (0.9 * c_l1) * 1.1);
            }
            let pred = pred_cost + mu * c_l1;
            let phi0 = m0 + mu * c_l1;
            let roundoff = 1e-12 * phi0.abs().max(1.0);
            if pred <= roundoff {
                // Nothing left to gain at this precision: take the step.
                cost = md;
                it = Self::advance(&it, &step, 1.0);
                continue;
            }
            let t = Instant::now();
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..30 {
                let cand = Self::advance(&it, &step, alpha);
                if let Some((j, d)) = self.exact_cost(&cand, refs, u_prev) {
                    if j + mu * d <= phi0 - 1e-4 * alpha * pred + roundoff {
                        accepted = Some((cand, alpha));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            self.timing[2] += t.elapsed().as_secs_f64();
            match accepted {
                Some((cand, a)) => {
                    cost = self.model_cost(&it, &lin, &step, a, refs, u_prev);
                    it = cand;
                }
                None => {
                    // No decrease along the step: keep the iterate, stop.
                    cost = m0;
                    status = SolveStatus::MaxIterations;
                    break;
                }
            }
        }
        Ok((it, status, iters, qp_iters, kkt, cost, slack))
    }
}

/// Active-set polish of an interior-point solution of a dense QP (as OSQP's): the rows whose
/// multiplier exceeds their slack are taken as active and the equality-constrained QP on them is
/// solved exactly (one LU of its KKT matrix). Kept when it is primal feasible, its multipliers
/// have the right signs and the KKT system was solved accurately; `None` otherwise (the interior
/// point's solution is used). It removes the interior point's offsets from weakly active bounds,
/// which would otherwise show as a noise floor of about 1e-6 in the SQP step.
fn polish(qp: &DenseQp, x: &[f64], z: &[f64]) -> Option<DVector<f64>> {
    let n = qp.h.nrows();
    let m = qp.g.nrows();
    if x.len() != n || z.len() != m || z.iter().any(|v| !v.is_finite()) {
        return None;
    }
    let xv = DVector::from_column_slice(x);
    let gx = &qp.g * &xv;
    // (row, upper side?)
    let mut act: Vec<(usize, bool)> = Vec::new();
    for r in 0..m {
        let (up, lo) = (qp.hi[r] - gx[r], gx[r] - qp.lo[r]);
        if z[r] > 0.0 && z[r] > up {
            act.push((r, true));
        } else if z[r] < 0.0 && -z[r] > lo {
            act.push((r, false));
        }
    }
    let scale_b = qp
        .lo
        .iter()
        .chain(qp.hi.iter())
        .filter(|v| v.is_finite())
        .fold(1.0_f64, |a, v| a.max(v.abs()));
    let scale_c = 1.0 + inf_norm(&qp.c);
    let (tol_p, tol_d) = (1e-9 * scale_b, 1e-9 * scale_c);
    // A few active-set corrections of the interior point's guess: drop rows whose multiplier has
    // the wrong sign, add rows the solution violates.
    for _ in 0..POLISH_ROUNDS {
        let na = act.len();
        if na > n {
            return None;
        }
        let mut k = DMatrix::<f64>::zeros(n + na, n + na);
        k.view_mut((0, 0), (n, n)).copy_from(&qp.h);
        let mut rhs = DVector::<f64>::zeros(n + na);
        rhs.rows_mut(0, n).copy_from(&(-&qp.c));
        for (i, &(r, upper)) in act.iter().enumerate() {
            for j in 0..n {
                k[(n + i, j)] = qp.g[(r, j)];
                k[(j, n + i)] = qp.g[(r, j)];
            }
            rhs[n + i] = if upper { qp.hi[r] } else { qp.lo[r] };
        }
        let sol = k.clone().lu().solve(&rhs)?;
        if !finite_v(&sol) || inf_norm(&(&k * &sol - &rhs)) > 1e-9 * scale_c.max(scale_b) {
            return None;
        }
        let xp = sol.rows(0, n).into_owned();
        let gxp = &qp.g * &xp;
        // Stationarity H x + c + G_A' y = 0: y >= 0 on upper sides, <= 0 on lower sides.
        let wrong: Vec<usize> = act
            .iter()
            .enumerate()
            .filter(|(i, &(_, upper))| {
                let y = sol[n + i];
                (upper && y < -tol_d) || (!upper && y > tol_d)
            })
            .map(|(i, _)| i)
            .collect();
        let violated: Vec<(usize, bool)> = (0..m)
            .filter_map(|r| {
                if gxp[r] > qp.hi[r] + tol_p {
                    Some((r, true))
                } else if gxp[r] < qp.lo[r] - tol_p {
                    Some((r, false))
                } else {
                    None
                }
            })
            .collect();
        if wrong.is_empty() && violated.is_empty() {
            return Some(xp);
        }
        let mut next: Vec<(usize, bool)> = act
            .iter()
            .enumerate()
            .filter(|(i, _)| !wrong.contains(i))
            .map(|(_, a)| *a)
            .collect();
        for v in violated {
            if !next.iter().any(|a| a.0 == v.0) {
                next.push(v);
            }
        }
        act = next;
    }
    None
}

/// Active-set corrections tried by [`polish`].
const POLISH_ROUNDS: usize = 4;

fn check_solution(sol: &QpSolution) -> Result<(), String> {
    if !sol.status.is_ok() {
        return Err(sol.status.describe());
    }
    if sol.x.iter().any(|v| !v.is_finite()) {
        return Err("non-finite solution".into());
    }
    Ok(())
}

impl Controller for Nmpc {
    fn name(&self) -> &str {
        "nmpc"
    }

    fn preview_len(&self) -> usize {
        self.np + 1
    }

    fn reset(&mut self, _obs: &Observation) {
        self.guess = None;
        self.plan.clear();
        self.plan_age = 0;
        self.u_prev = None;
        self.d.fill(0.0);
        self.last = None;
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
        if obs.x.is_empty() {
            return Err(ControlError::Config(
                "nmpc needs the model state (Observation::x is empty)".into(),
            ));
        }
        if obs.x.len() != self.nx {
            return Err(ControlError::Dimension(format!(
                "Observation::x has {} entries, the model {}",
                obs.x.len(),
                self.nx
            )));
        }
        if !finite_v(&obs.x) {
            return Err(ControlError::Failed("measured state is not finite".into()));
        }
        let x0 = obs.x.clone();
        let refs = self.refs(reference)?;
        self.set_offsets(&refs);
        self.estimate_disturbance(&x0);
        self.steps += 1;
        let u_prev = self.u_prev_or(&refs);
        self.timing = [0.0; 3];
        let cold = self.guess.is_none();
        let guess = match self.guess.take() {
            Some(prev) => self.shifted(&prev, &x0, &refs),
            None => self.cold_start(&x0, &refs),
        };
        let mut diag = Diagnostics::default();
        let (u, kkt, qp_iters, cost, slack) = match self.sqp(guess, &refs, &u_prev, cold) {
            Ok((it, status, iters, qp_iters, kkt, cost, slack)) => {
                let mut pred = DMatrix::zeros(self.nx, self.np + 1);
                for (k, x) in it.x.iter().enumerate() {
                    pred.set_column(k, x);
                }
                diag.predicted = Some(pred);
                diag.iterations = iters;
                diag.status = status;
                self.plan = (0..self.np)
                    .map(|k| self.clamp(&self.input(&it.u, k)))
                    .collect();
                diag.planned_inputs = Some(DMatrix::from_columns(&self.plan));
                self.plan_age = 0;
                let u = self.plan[0].clone();
                self.guess = Some(it);
                (u, kkt, qp_iters, cost, slack)
            }
            Err(reason) => {
                self.fallbacks += 1;
                self.plan_age += 1;
                let (u, how) = if self.plan_age < self.plan.len() {
                    (
                        self.plan[self.plan_age].clone(),
                        format!("previous plan shifted by {}", self.plan_age),
                    )
                } else {
                    (self.clamp(&refs.u[0]), "u_ref clamped".to_string())
                };
                diag.status = SolveStatus::Fallback(format!("{reason}; applied {how}"));
                self.guess = None;
                (u, f64::NAN, 0, f64::NAN, f64::NAN)
            }
        };
        self.u_prev = Some(u.clone());
        self.last = Some((x0, u.clone()));
        diag.extra = vec![
            ("kkt", kkt),
            ("qp_iterations", qp_iters as f64),
            ("cost", cost),
            ("slack_max", slack),
            ("fallbacks", self.fallbacks as f64),
            ("time_linearize", self.timing[0]),
            ("time_qp", self.timing[1]),
            ("time_line_search", self.timing[2]),
            ("disturbance", inf_norm(&self.d)),
        ];
        diag.solve_time = t0.elapsed();
        Ok(Command { u, diag })
    }

    fn report(&self) -> Vec<(String, f64)> {
        vec![
            ("np".into(), self.np as f64),
            ("nc".into(), self.nc as f64),
            (
                "mode_converged".into(),
                if self.mode == NmpcMode::Converged {
                    1.0
                } else {
                    0.0
                },
            ),
            ("steps".into(), self.steps as f64),
            ("fallback_steps".into(), self.fallbacks as f64),
            ("polished_qps".into(), self.polished as f64),
            ("dense_fallbacks".into(), self.dense_fallbacks as f64),
        ]
    }
}

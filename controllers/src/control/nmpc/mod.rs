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
//! [`crate::control::mpc::linear::LinearMpc`] (no weight on `z_0`, the last free move weighted for every held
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
//! dual active set, the dense interior point or Clarabel per `qp.dense_solver`) or sparse (the multiple-shooting QP
//! with the dynamics as equality rows, Clarabel, its factorisation pattern kept across solves);
//! see [`NmpcFormulation`] for the measurement behind the default. The QP objective is `J`
//! less a constant (Hessian `2 W`, gradient `2 W res`, slacks `rho`), the convention of
//! [`crate::control::mpc::linear::LinearMpc`]. The active set's solution is exact to round-off; a
//! condensed QP's interior-point solution is polished: the active set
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
//! exact at convergence), `slack_max`, `fallbacks` (so far), `disturbance`; `timings`:
//! `linearize`, `qp`, `line_search` (seconds this step); `predicted` = the plan's states
//! `x_0..x_Np` (nx x (Np + 1)).
//!
//! KKT residual (`ctrl.kkt`): the infinity norm of the full SQP step `(dU, dx)` of the last QP
//! solved. The QP has the exact gradient of the cost and the exact constraint values, so its step
//! is zero exactly at a KKT point of the problem (the Gauss-Newton Hessian only changes the path);
//! in `rti` it measures how far the shifted guess was from a KKT point. Reaching the default 1e-8
//! needs exact Jacobians: with central differences (e.g. [`crate::models::CartPendulum`]) the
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

mod controller;
mod qp;
mod settings;
mod sqp;

pub use settings::{DisturbanceModel, NmpcFormulation, NmpcMode, NmpcSettings};

use crate::control::fault::Fault;
use crate::control::settings::broadcast;
use crate::horizon::{DiscreteModel, StageModels};
use crate::model::{Dynamics, ModelError};
use crate::solve::dense_qp::{DenseQp, DenseQpSolver};
use crate::solve::polish::polish;
use crate::solve::qp::{DenseSolver, QpBuilder, QpSolution, QpSolver, QpStatus};
use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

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
    /// `A_k`, `B_k` and the defects `c_k = F(x_k, u_k) - x_{k+1}` as the affine terms,
    /// k = 0..Np-1: the linearised dynamics `dx_{k+1} = A_k dx_k + B_k du_k + c_k`.
    models: StageModels,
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
    /// The weight of sample `k = 1..Np` at index `k - 1` (`q`, `qt` at `Np`, times the growth).
    q_stages: Vec<DVector<f64>>,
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
    /// The active set's workspace, refactored per QP and warm-started from the last working set.
    aset: Option<crate::solve::active_set::ActiveSet>,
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

/// A tracked or soft-bounded variable by name: a state when the model names one so (no output
/// Jacobian needed for it, even when the model also lists it as an output), else an output.
fn select_by_name(
    state_names: &[String],
    output_names: &[String],
    name: &str,
) -> Result<Sel, ControlError> {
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
}

/// The reference channels of the feed-forward inputs (`None` without feed-forward).
fn feedforward_channels(
    s: &NmpcSettings,
    signals: &Signals,
) -> Result<Option<Vec<usize>>, ControlError> {
    let nu = signals.actuated.len();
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
    Ok(ff_idx)
}

/// The hard input bounds: the settings' or the effort limits.
fn input_bounds(
    s: &NmpcSettings,
    signals: &Signals,
) -> Result<(DVector<f64>, DVector<f64>), ControlError> {
    let nu = signals.actuated.len();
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
    Ok((u_min, u_max))
}

impl Nmpc {
    /// Builds the controller for the robot's signals with its own model `dynamics`.
    pub fn new(
        signals: &Signals,
        settings: &NmpcSettings,
        dynamics: Box<dyn Dynamics>,
    ) -> Result<Self, ControlError> {
        let s = settings;
        s.validate()?;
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
        crate::horizon::check_length("nmpc: np", np)?;
        let state_names = dynamics.state_names();
        let output_names = dynamics.output_names();
        if state_names.len() != nx {
            return Err(ControlError::Config(format!(
                "nmpc: the model names {} states but has {nx}",
                state_names.len()
            )));
        }
        let sel = |name: &str| select_by_name(&state_names, &output_names, name);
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
        let growth = match s.weight_growth {
            None => 1.0,
            Some(g) if g.is_finite() && g > 0.0 => g,
            Some(g) => {
                return Err(ControlError::Config(format!(
                    "nmpc.weight_growth: must be a positive finite number, got {g}"
                )))
            }
        };
        let q_stages = (1..=np)
            .map(|k| if k == np { &qt } else { &q } * growth.powi(k as i32 - 1))
            .collect();
        nonneg(&r, "r")?;
        nonneg(&rdu, "r_du")?;
        let (u_min, u_max) = input_bounds(s, signals)?;
        let soft = s
            .soft
            .iter()
            .map(|b| sel(&b.signal))
            .collect::<Result<Vec<_>, _>>()?;
        let ff_idx = feedforward_channels(s, signals)?;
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
            q_stages,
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
            aset: None,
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
    fn predict(&self, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>, ModelError> {
        let f = self.dynamics.step(x, u, self.dt)?;
        Ok(
            if self.disturbance == DisturbanceModel::None || f.len() != self.nx {
                f
            } else {
                f + &self.d
            },
        )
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
            // A failed step leaves the estimate; the sample's SQP reports the model error.
            if let Ok(f) = self.dynamics.step(xl, ul, self.dt) {
                if f.len() == self.nx && finite_v(&f) {
                    let g = self.disturbance_gain;
                    self.d = &self.d * (1.0 - g) + (x0 - f) * g;
                }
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
    fn simulate(
        &self,
        x0: &DVector<f64>,
        u: &[DVector<f64>],
    ) -> Result<Vec<DVector<f64>>, ModelError> {
        let mut x = Vec::with_capacity(self.np + 1);
        x.push(x0.clone());
        for k in 0..self.np {
            let next = if finite_v(&x[k]) {
                self.predict(&x[k], &self.input(u, k))?
            } else {
                DVector::from_element(self.nx, f64::NAN)
            };
            x.push(next);
        }
        Ok(x)
    }

    fn cold_start(&self, x0: &DVector<f64>, refs: &Refs) -> Result<Iterate, ModelError> {
        let u: Vec<DVector<f64>> = (0..self.nc)
            .map(|j| {
                refs.u[j].zip_zip_map(&self.move_lo[j], &self.move_hi[j], |v, lo, hi| {
                    v.max(lo).min(hi)
                })
            })
            .collect();
        Ok(Iterate {
            x: self.simulate(x0, &u)?,
            u,
        })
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
        // A failed or non-finite prediction keeps the previous last state; the SQP's
        // linearisation then reports the model error.
        if let Ok(last) = self.predict(&prev.x[np], &self.input(&u, np - 1)) {
            if last.len() == self.nx && finite_v(&last) {
                x[np] = last;
            }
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
    fn linearize(&self, it: &Iterate) -> Result<Lin, Fault> {
        let np = self.np;
        if it.x.iter().chain(&it.u).any(|v| !finite_v(v)) {
            return Err("the iterate is not finite".into());
        }
        let mut stages = Vec::with_capacity(np);
        let mut lin = Lin {
            models: StageModels::PerStage(Vec::new()),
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
                self.dynamics.linearize(&it.x[k], &u, Some(self.dt))?
            } else {
                self.dynamics.linearize_state(&it.x[k], &u, Some(self.dt))?
            };
            if self.disturbance != DisturbanceModel::None && l.f0.len() == self.nx {
                l.f0 += &self.d;
            }
            if !self.check_lin_dims(&l, outputs) {
                return Err("the linearisation has the wrong dimensions".into());
            }
            if !(finite_m(&l.a) && finite_m(&l.b) && finite_v(&l.f0)) {
                return Err(format!("the linearisation at sample {k} is not finite").into());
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
            stages.push(DiscreteModel {
                e: &l.f0 - &it.x[k + 1],
                a: l.a,
                b: l.b,
            });
        }
        lin.models = StageModels::PerStage(stages);
        if self.need_outputs {
            // The terminal sample needs the outputs only (no A, B).
            let (y0, c) = self
                .dynamics
                .output_linearization(&it.x[np], &self.input(&it.u, np - 1))?;
            if c.shape() != (self.ny, self.nx) || y0.len() != self.ny {
                return Err("the linearisation has the wrong dimensions".into());
            }
            push_vars(&mut lin, &it.x[np], Some(&y0), &c);
        } else {
            push_vars(&mut lin, &it.x[np], None, &empty_c);
        }
        for k in 1..=np {
            if !(finite_v(&lin.z[k])
                && finite_m(&lin.cz[k])
                && finite_v(&lin.s[k])
                && finite_m(&lin.cs[k]))
            {
                return Err(format!("the outputs at sample {k} are not finite").into());
            }
        }
        Ok(lin)
    }

    fn qk(&self, k: usize) -> &DVector<f64> {
        &self.q_stages[k - 1]
    }

    fn u_prev_or(&self, refs: &Refs) -> DVector<f64> {
        self.u_prev
            .clone()
            .unwrap_or_else(|| self.clamp(&refs.u[0]))
    }
}

fn check_solution(sol: &QpSolution) -> Result<(), String> {
    if !sol.status.is_ok() {
        return Err(sol.status.describe());
    }
    if sol.x.iter().any(|v| !v.is_finite()) {
        return Err("non-finite solution".into());
    }
    Ok(())
}

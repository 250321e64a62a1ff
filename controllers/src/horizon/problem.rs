//! The horizon problem: model, weights, bounds and soft bounds over `Np` samples, and the
//! per-solve data.

use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// How the QP is posed.
///
/// On the cart-pendulum upright (docs/references.md, paper 000; period 0.05 s, Np = Nc = 30,
/// |u| <= 1.5 N), condensed is numerically wrong, the plant being open-loop unstable: against
/// the LQR input (P from the DARE) it is off by 1e-10 at Np = 10, 9e-8 at Np = 20, 0.95 N at
/// Np = 30 and 2.9 N at Np = 60. Sparse and prestabilised agree with LQR to 1e-9 at every
/// horizon tested (up to 200); prestabilised on the dense interior point is the faster of the
/// two (docs/performance.md), hence the default.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Formulation {
    /// States eliminated (dense Hessian in the Nc moves). Ill-conditioned for open-loop
    /// unstable models over long horizons (the Hessian grows like `|A^Np|^2`); use it for stable
    /// models or short horizons.
    Condensed,
    /// States eliminated after the change of variables `U_j = u_T - K (x_j - x_T) + v_j`
    /// (`j < Nc`, `K` a stabilising LQR gain, see [`LinearMpc`]): exactly the same QP as the
    /// others, but its Hessian and linear term are built from the closed loop `A - B K`, so
    /// they stay bounded over long horizons. Input bounds become dense (lower-triangular) rows.
    /// Moves held after `Nc` still run open loop, so a long tail `Np - Nc` on an unstable
    /// model is as ill-conditioned as [`Formulation::Condensed`].
    #[default]
    Prestabilised,
    /// Multiple shooting: states kept as variables, model as equality rows, always solved by
    /// Clarabel (well conditioned at any horizon).
    Sparse,
}

/// Discrete affine model `x+ = A x + B u + e`.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscreteModel {
    /// State matrix (nx x nx).
    pub a: DMatrix<f64>,
    /// Input matrix (nx x nu).
    pub b: DMatrix<f64>,
    /// Affine term (nx); `f0 - A x0 - B u0` for a linearization at `(x0, u0)`.
    pub e: DVector<f64>,
}

impl DiscreteModel {
    /// A linear model (no affine term).
    pub fn linear(a: DMatrix<f64>, b: DMatrix<f64>) -> Self {
        let n = a.nrows();
        DiscreteModel {
            a,
            b,
            e: DVector::zeros(n),
        }
    }

    /// From a discrete linearization at `(x0, u0)` with `f0` the step from there:
    /// `e = f0 - A x0 - B u0`.
    pub fn from_linearization(lin: &crate::model::Linearization) -> Self {
        let e = &lin.f0 - &lin.a * &lin.x0 - &lin.b * &lin.u0;
        DiscreteModel {
            a: lin.a.clone(),
            b: lin.b.clone(),
            e,
        }
    }

    /// [`Self::from_linearization`] taking the linearisation (no copy of `A`, `B`).
    pub fn from_owned_linearization(lin: crate::model::Linearization) -> Self {
        let mut e = lin.f0;
        e.gemv(-1.0, &lin.a, &lin.x0, 1.0);
        e.gemv(-1.0, &lin.b, &lin.u0, 1.0);
        DiscreteModel {
            a: lin.a,
            b: lin.b,
            e,
        }
    }

    /// Whether every entry of `A`, `B` and `e` is finite.
    pub fn is_finite(&self) -> bool {
        [self.a.as_slice(), self.b.as_slice(), self.e.as_slice()]
            .iter()
            .all(|m| m.iter().all(|v| v.is_finite()))
    }

    pub(crate) fn check(&self, nx: usize, nu: usize) -> Result<(), ControlError> {
        if self.a.shape() != (nx, nx) || self.b.shape() != (nx, nu) || self.e.len() != nx {
            return Err(ControlError::Dimension(format!(
                "model A {:?}, B {:?}, e {} for nx = {nx}, nu = {nu}",
                self.a.shape(),
                self.b.shape(),
                self.e.len()
            )));
        }
        if !self.is_finite() {
            return Err(ControlError::Failed("model has non-finite entries".into()));
        }
        Ok(())
    }
}

/// The fixed structure of an MPC problem (weights as matrices, bounds as vectors; infinite
/// bounds are absent rows).
#[derive(Debug, Clone)]
pub struct MpcProblem {
    /// Prediction horizon (>= 1).
    pub np: usize,
    /// Control horizon, 1..=np.
    pub nc: usize,
    /// Tracked-variable map `Cz` (nz x nx).
    pub cz: DMatrix<f64>,
    /// Weight on `z - r` (nz x nz, PSD).
    pub q: DMatrix<f64>,
    /// Weight on `u - u_T` (nu x nu, PSD).
    pub r: DMatrix<f64>,
    /// Weight on input increments (nu x nu, PSD).
    pub r_du: DMatrix<f64>,
    /// Terminal weight on `x_Np - x_T` (nx x nx), or `None` for the stage weight at `Np`.
    pub terminal: Option<DMatrix<f64>>,
    /// Lower input bounds (nu, may be -inf).
    pub u_min: DVector<f64>,
    /// Upper input bounds.
    pub u_max: DVector<f64>,
    /// Lower bounds on `u_k - u_{k-1}` per control period.
    pub du_min: DVector<f64>,
    /// Upper bounds on increments.
    pub du_max: DVector<f64>,
    /// Soft-constrained map `Cs` (ns x nx).
    pub soft_c: DMatrix<f64>,
    /// Soft lower bounds (ns).
    pub soft_lo: DVector<f64>,
    /// Soft upper bounds (ns).
    pub soft_hi: DVector<f64>,
    /// L1 (exact) slack penalty.
    pub slack_l1: f64,
    /// Quadratic slack penalty.
    pub slack_l2: f64,
    /// QP formulation.
    pub formulation: Formulation,
    /// Scale of the tracking weight per sample: the weight of `z_k - r_k` (and the terminal
    /// term at `k = Np`) is `weight_schedule[k - 1]` times `Q` (or `P`), `k = 1..=Np`. Empty for
    /// all ones. E.g. [`exponential_schedule`] gives the `diag(Q, 2 Q, .., 2^(Np-1) P)` of an
    /// exponentially weighted MPC.
    pub weight_schedule: Vec<f64>,
}

/// The schedule `base^(k-1)`, `k = 1..=np` (see [`MpcProblem::weight_schedule`]).
pub fn exponential_schedule(np: usize, base: f64) -> Vec<f64> {
    (0..np).map(|k| base.powi(k as i32)).collect()
}

/// The model of each sample of the horizon: one for all (the common case, never copied per
/// stage) or `A_k, B_k, e_k` for `k = 0..Np-1` (a linear time-varying prediction, e.g. along a
/// reference trajectory): `x_{k+1} = A_k x_k + B_k u_k + e_k`.
#[derive(Debug, Clone, PartialEq)]
pub enum StageModels {
    /// The same model at every sample.
    Constant(DiscreteModel),
    /// One model per sample, `Np` of them.
    PerStage(Vec<DiscreteModel>),
}

impl StageModels {
    /// The model of the step from sample `k` to `k + 1`.
    pub fn at(&self, k: usize) -> &DiscreteModel {
        match self {
            StageModels::Constant(m) => m,
            StageModels::PerStage(ms) => &ms[k],
        }
    }

    /// The model of the first step (the current one).
    pub fn first(&self) -> &DiscreteModel {
        self.at(0)
    }

    pub(crate) fn check(&self, np: usize, nx: usize, nu: usize) -> Result<(), ControlError> {
        match self {
            StageModels::Constant(m) => m.check(nx, nu),
            StageModels::PerStage(ms) => {
                if ms.len() != np {
                    return Err(ControlError::Dimension(format!(
                        "{} stage models for a horizon of np = {np}",
                        ms.len()
                    )));
                }
                for (k, m) in ms.iter().enumerate() {
                    m.check(nx, nu).map_err(|e| match e {
                        ControlError::Dimension(s) => {
                            ControlError::Dimension(format!("stage model {k}: {s}"))
                        }
                        ControlError::Failed(s) => {
                            ControlError::Failed(format!("stage model {k}: {s}"))
                        }
                        other => other,
                    })?;
                }
                Ok(())
            }
        }
    }
}

impl MpcProblem {
    /// The unconstrained problem with the given weights (no bounds, no soft rows, sparse).
    pub fn unconstrained(np: usize, cz: DMatrix<f64>, q: DMatrix<f64>, r: DMatrix<f64>) -> Self {
        let nx = cz.ncols();
        let nu = r.nrows();
        let inf = |s: f64| DVector::from_element(nu, s * f64::INFINITY);
        MpcProblem {
            np,
            nc: np,
            cz,
            q,
            r_du: DMatrix::zeros(nu, nu),
            r,
            terminal: None,
            u_min: inf(-1.0),
            u_max: inf(1.0),
            du_min: inf(-1.0),
            du_max: inf(1.0),
            soft_c: DMatrix::zeros(0, nx),
            soft_lo: DVector::zeros(0),
            soft_hi: DVector::zeros(0),
            slack_l1: 1e5,
            slack_l2: 0.0,
            formulation: Formulation::Sparse,
            weight_schedule: Vec::new(),
        }
    }

    /// The scale of the tracking (or terminal) weight at sample `k`, `1..=Np`.
    pub(crate) fn stage_scale(&self, k: usize) -> f64 {
        self.weight_schedule.get(k - 1).copied().unwrap_or(1.0)
    }

    /// Whether a weight schedule other than all ones is set.
    pub(crate) fn has_schedule(&self) -> bool {
        self.weight_schedule.iter().any(|&s| s != 1.0)
    }

    pub(crate) fn nx(&self) -> usize {
        self.cz.ncols()
    }
    pub(crate) fn nu(&self) -> usize {
        self.r.nrows()
    }
    pub(crate) fn nz(&self) -> usize {
        self.cz.nrows()
    }
    pub(crate) fn ns(&self) -> usize {
        self.soft_c.nrows()
    }

    /// Checks dimensions and ranges.
    pub fn validate(&self) -> Result<(), ControlError> {
        let (nx, nu, nz, ns) = (self.nx(), self.nu(), self.nz(), self.ns());
        if self.np == 0 || self.nc == 0 || self.nc > self.np {
            return Err(ControlError::Config(format!(
                "need np >= 1 and 1 <= nc <= np (np = {}, nc = {})",
                self.np, self.nc
            )));
        }
        super::check_length("np", self.np)?;
        let dim = |what: &str, ok: bool| {
            if ok {
                Ok(())
            } else {
                Err(ControlError::Dimension(format!("mpc: {what}")))
            }
        };
        dim("Q must be nz x nz", self.q.shape() == (nz, nz))?;
        dim("R must be nu x nu", self.r.shape() == (nu, nu))?;
        dim("R_du must be nu x nu", self.r_du.shape() == (nu, nu))?;
        dim(
            "terminal P must be nx x nx",
            self.terminal.as_ref().is_none_or(|p| p.shape() == (nx, nx)),
        )?;
        dim(
            "input bounds must have nu entries",
            [&self.u_min, &self.u_max, &self.du_min, &self.du_max]
                .iter()
                .all(|v| v.len() == nu),
        )?;
        dim(
            "soft rows",
            self.soft_c.ncols() == nx && self.soft_lo.len() == ns && self.soft_hi.len() == ns,
        )?;
        let mats = [&self.cz, &self.q, &self.r, &self.r_du, &self.soft_c];
        if mats.iter().any(|m| m.iter().any(|v| !v.is_finite()))
            || self
                .terminal
                .as_ref()
                .is_some_and(|p| p.iter().any(|v| !v.is_finite()))
        {
            return Err(ControlError::Config("mpc weights must be finite".into()));
        }
        for i in 0..nu {
            if self.u_min[i].is_nan() || self.u_max[i].is_nan() || self.u_min[i] > self.u_max[i] {
                return Err(ControlError::Config(format!(
                    "input {i}: u_min {} > u_max {}",
                    self.u_min[i], self.u_max[i]
                )));
            }
            if self.du_min[i].is_nan() || self.du_max[i].is_nan() || self.du_min[i] > self.du_max[i]
            {
                return Err(ControlError::Config(format!(
                    "input {i}: du_min {} > du_max {}",
                    self.du_min[i], self.du_max[i]
                )));
            }
        }
        if !self.weight_schedule.is_empty() && self.weight_schedule.len() != self.np {
            return Err(ControlError::Dimension(format!(
                "mpc: weight schedule has {} entries for np = {}",
                self.weight_schedule.len(),
                self.np
            )));
        }
        if let Some((k, s)) = self
            .weight_schedule
            .iter()
            .enumerate()
            .find(|(_, s)| !(s.is_finite() && **s >= 0.0))
        {
            return Err(ControlError::Config(format!(
                "mpc: weight schedule entry {k} is {s}, must be finite and >= 0"
            )));
        }
        if self
            .soft_lo
            .iter()
            .chain(self.soft_hi.iter())
            .any(|v| v.is_nan())
        {
            return Err(ControlError::Config("soft bounds must not be NaN".into()));
        }
        if ns > 0
            && !(self.slack_l1 >= 0.0
                && self.slack_l2 >= 0.0
                && self.slack_l1 + self.slack_l2 > 0.0
                && (self.slack_l1 + self.slack_l2).is_finite())
        {
            return Err(ControlError::Config(
                "slack weights must be >= 0, finite, not both zero".into(),
            ));
        }
        Ok(())
    }
}

/// Per-solve data.
#[derive(Debug, Clone)]
pub struct MpcInput {
    /// Current state estimate.
    pub x0: DVector<f64>,
    /// Previous applied input (for the rate bounds and `R_du`).
    pub u_prev: DVector<f64>,
    /// Reference of `z` at `k = 1..Np` (`np` entries).
    pub z_ref: Vec<DVector<f64>>,
    /// Offset of the tracked variables (nz), e.g. an output disturbance estimate.
    pub z_off: DVector<f64>,
    /// Offset of the soft-constrained variables (ns).
    pub soft_off: DVector<f64>,
    /// Terminal state target `x_T`.
    pub x_target: DVector<f64>,
    /// Input target `u_T`.
    pub u_target: DVector<f64>,
    /// Input reference per sample `k = 0..Np-1` for the weight `R` on `u_k - u_ref,k` (e.g. the
    /// reference robot's inputs of a linear time-varying MPC); empty = `u_T` at every sample.
    pub u_ref: Vec<DVector<f64>>,
}

impl MpcInput {
    /// What `R` pulls move `j` towards: `u_ref,j`, or for the last free move (held over samples
    /// `nc-1..np-1`) the mean of those samples' `u_ref` (the same gradient as their sum); `u_T`
    /// without `u_ref`.
    pub(crate) fn u_goal(&self, j: usize, nc: usize, np: usize) -> DVector<f64> {
        if self.u_ref.is_empty() {
            return self.u_target.clone();
        }
        if j + 1 < nc {
            return self.u_ref[j].clone();
        }
        let held = &self.u_ref[nc - 1..np];
        held.iter()
            .fold(DVector::zeros(self.u_target.len()), |a, u| a + u)
            / held.len() as f64
    }
}

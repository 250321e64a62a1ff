//! Linear MPC on a discrete affine model, posed as a QP and solved by [`crate::qp`].
//!
//! Model `x+ = A x + B u + e`, tracked variables `z = Cz x + z_off` (outputs `y = C x` or the
//! state itself). With `Np` prediction steps and `Nc` free moves (move blocking: `u_k = U_min(k, Nc-1)`),
//! the cost is
//!
//! `J = sum_{k=1}^{Np-1} |z_k - r_k|^2_Q + T + sum_{k=0}^{Np-1} |u_k - u_T|^2_R
//!      + sum_{j=0}^{Nc-1} |U_j - U_{j-1}|^2_Rdu + rho1 sum eps + rho2 sum eps^2`,
//!
//! with `U_{-1}` the previous input, the terminal term `T = |x_Np - x_T|^2_P` when a terminal
//! weight `P` is set and `|z_Np - r_Np|^2_Q` otherwise, `(x_T, u_T)` a steady-state target (see
//! [`LinearMpc::target`]). Hard constraints: `u_min <= U_j <= u_max`,
//! `du_min <= U_j - U_{j-1} <= du_max` (per control period). Soft constraints on
//! `s_k = Cs x_k + s_off`, `k = 1..Np`: `lo - eps <= s_k <= hi + eps`, `eps >= 0`, with an exact
//! (L1) penalty `rho1` (exact when `rho1` exceeds the largest multiplier of the hard-constrained
//! problem) plus an optional quadratic `rho2`.
//!
//! Two formulations ([`Formulation`]): condensed (states eliminated: decision variables `U`, `eps`,
//! dense Hessian) and sparse multiple shooting (decision variables `U`, `x_1..x_Np`, `eps`, the model as
//! equality rows, block-diagonal Hessian). The model-dependent matrices are cached; a new model
//! ([`LinearMpc::set_model`]) rebuilds them.

use crate::dense_qp::{DenseQp, DenseQpSolver};
use crate::qp::{DenseSolver, Qp, QpBuilder, QpSettings, QpSolution, QpSolver, QpStatus};
use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// How the QP is posed.
///
/// Measured on the cart-pendulum of paper 000 (period 0.05 s, Np = Nc = 30, |u| <= 1.5 N;
/// benchmark `mpc`, one run, 2-core machine at load 4, medians): prestabilised on the dense
/// interior point 210 us (436 us with a model change per solve), the same QP on Clarabel 970 us,
/// sparse 1060 us, condensed on the dense interior point 107 us (Clarabel 838 us). Condensed is numerically wrong on this
/// open-loop-unstable plant: against the LQR input (P from the DARE) it is off by 1e-10 at
/// Np = 10, 9e-8 at Np = 20, 0.95 N at Np = 30 and 2.9 N at Np = 60. Sparse and prestabilised
/// agree with LQR to 1e-9 at every horizon tested (up to 200); prestabilised with the dense
/// interior point is the fastest, hence the default.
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

    fn check(&self, nx: usize, nu: usize) -> Result<(), ControlError> {
        if self.a.shape() != (nx, nx) || self.b.shape() != (nx, nu) || self.e.len() != nx {
            return Err(ControlError::Dimension(format!(
                "model A {:?}, B {:?}, e {} for nx = {nx}, nu = {nu}",
                self.a.shape(),
                self.b.shape(),
                self.e.len()
            )));
        }
        if self
            .a
            .iter()
            .chain(self.b.iter())
            .chain(self.e.iter())
            .any(|v| !v.is_finite())
        {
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
        }
    }

    fn nx(&self) -> usize {
        self.cz.ncols()
    }
    fn nu(&self) -> usize {
        self.r.nrows()
    }
    fn nz(&self) -> usize {
        self.cz.nrows()
    }
    fn ns(&self) -> usize {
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
}

/// The optimal plan of one solve.
#[derive(Debug, Clone)]
pub struct MpcPlan {
    /// Solver outcome; `u` and `x` are meaningful only when `status.is_ok()`.
    pub status: QpStatus,
    /// Inputs `u_0..u_{Np-1}` (clamped to the hard input bounds).
    pub u: Vec<DVector<f64>>,
    /// Predicted states `x_0..x_Np`.
    pub x: Vec<DVector<f64>>,
    /// Largest slack (0 when no soft row is active or none is set).
    pub slack_max: f64,
    /// QP iterations.
    pub iterations: u32,
    /// QP objective (of the scaled QP: `2 J` less a constant that depends on the formulation).
    pub objective: f64,
    /// Which solver produced the status: `"clarabel"` or `"interior_point"` (a dense solve that
    /// fell back to Clarabel reports `"clarabel"`).
    pub solver: &'static str,
}

/// A row of the condensed QPs (`G` row fixed, bounds refreshed per solve).
#[derive(Debug, Clone, Copy)]
enum Row {
    /// `u_min <= U_j[i] <= u_max`.
    U(usize, usize),
    /// `du_min <= U_j[i] - U_{j-1}[i] <= du_max`.
    Du(usize, usize),
    /// `Cs x_k - eps <= hi` for soft row `s` (`k` in 1..=Np).
    SoftHi(usize, usize),
    /// `Cs x_k + eps >= lo`.
    SoftLo(usize, usize),
    /// `eps >= 0` (column).
    Slack(usize),
}

/// The condensed maps `x_k = Sx_k v + fx_k`, `U_j = Su_j v + fu_j` and the fixed parts of the
/// dense QP, for one model and terminal weight; `fx`, `fu` hold the free response of the last
/// refresh. The buffers (sized by the problem, which does not change) are reused by the next
/// build after a model change.
#[derive(Debug, Clone)]
struct Condensed {
    /// Feedback of the change of variables (zero for [`Formulation::Condensed`]).
    k: DMatrix<f64>,
    /// `Sx_k`, k = 0..=Np (nx x nv).
    sx: Vec<DMatrix<f64>>,
    /// `Su_j`, j = 0..Nc (nu x nv).
    su: Vec<DMatrix<f64>>,
    rows: Vec<Row>,
    /// `H` and `G` fixed; `c`, `lo`, `hi` refreshed per solve.
    qp: DenseQp,
    /// Free response `fx_k`, k = 0..=Np.
    fx: Vec<DVector<f64>>,
    /// Free input `fu_j`, j = 0..Nc.
    fu: Vec<DVector<f64>>,
}

/// A linear MPC: problem structure, current model, QP solvers and caches.
///
/// The model-dependent matrices are built lazily at the next [`Self::solve`] after
/// [`Self::set_model`] or [`Self::set_terminal`] changed them. For
/// [`Formulation::Prestabilised`], `K` is the LQR gain `(R_K + B'PB)^-1 B'PA` of the terminal
/// weight `P` (without one, of the DARE with `Cz'QCz + 1e-9 I` and `R_K`), with `R_K = R`, or
/// `R + R_du` (plus `1e-9 I` if still singular) when `R` is singular. Should `A - B K` not be
/// stable (a terminal weight from other weights), `K` comes from the DARE; without a DARE
/// solution, `K = 0` (plain condensing). `K` changes the conditioning only, never the optimum.
pub struct LinearMpc {
    prob: MpcProblem,
    model: DiscreteModel,
    qp: QpSolver,
    dense_solver: DenseQpSolver,
    target_pinv: DMatrix<f64>,
    condensed: Option<Condensed>,
    /// The buffers of a condensed QP of an earlier model, reused by the next build.
    spare: Option<Condensed>,
    weight_x: DMatrix<f64>,
    /// `Cz' Q`.
    cqt: DMatrix<f64>,
    last_qp: Option<Qp>,
    /// Whether `last_qp`'s matrices belong to the current model and terminal weight.
    matrices_current: bool,
    dense_fallbacks: u64,
    matrix_builds: u64,
}

const TARGET_DYN_WEIGHT: f64 = 1e4;

impl LinearMpc {
    /// Validates the problem and the model and prepares the caches.
    pub fn new(
        prob: MpcProblem,
        model: DiscreteModel,
        qp: QpSettings,
    ) -> Result<Self, ControlError> {
        prob.validate()?;
        model.check(prob.nx(), prob.nu())?;
        let cqt = prob.cz.transpose() * &prob.q;
        let weight_x = &cqt * &prob.cz;
        Ok(LinearMpc {
            dense_solver: DenseQpSolver::new(qp.clone())?,
            qp: QpSolver::new(qp)?,
            target_pinv: target_pinv(&prob, &model),
            prob,
            model,
            condensed: None,
            spare: None,
            weight_x,
            cqt,
            last_qp: None,
            matrices_current: false,
            dense_fallbacks: 0,
            matrix_builds: 0,
        })
    }

    /// The problem structure.
    pub fn problem(&self) -> &MpcProblem {
        &self.prob
    }

    /// The current model.
    pub fn model(&self) -> &DiscreteModel {
        &self.model
    }

    /// The Clarabel solver (settings, rebuild count).
    pub fn qp_solver(&self) -> &QpSolver {
        &self.qp
    }

    /// How many dense interior-point solves ended unconverged and were solved again by Clarabel.
    pub fn dense_fallbacks(&self) -> u64 {
        self.dense_fallbacks
    }

    /// The last sparse QP handed to Clarabel (sparse formulation, or a dense QP given to it).
    pub fn last_qp(&self) -> Option<&Qp> {
        self.last_qp.as_ref()
    }

    /// The last dense QP posed (condensed formulations).
    pub fn last_dense_qp(&self) -> Option<&DenseQp> {
        self.condensed.as_ref().map(|c| &c.qp)
    }

    /// The feedback `K` of the change of variables for the current model (zero for plain
    /// condensing; `None` for sparse, or until the next solve after a model change).
    pub fn prestabilising_gain(&self) -> Option<&DMatrix<f64>> {
        self.condensed.as_ref().map(|c| &c.k)
    }

    /// Replaces the model (adaptive MPC, disturbance estimates in `e`); the caches are rebuilt
    /// when `A` or `B` change.
    pub fn set_model(&mut self, model: DiscreteModel) -> Result<(), ControlError> {
        model.check(self.prob.nx(), self.prob.nu())?;
        if model.a != self.model.a || model.b != self.model.b {
            self.target_pinv = target_pinv(&self.prob, &model);
            self.retire_condensed();
            self.matrices_current = false;
        }
        self.model = model;
        Ok(())
    }

    /// Replaces the terminal weight (e.g. a DARE solution for a new model); caches rebuilt.
    pub fn set_terminal(&mut self, p: Option<DMatrix<f64>>) -> Result<(), ControlError> {
        let nx = self.prob.nx();
        if p.as_ref()
            .is_some_and(|p| p.shape() != (nx, nx) || p.iter().any(|v| !v.is_finite()))
        {
            return Err(ControlError::Dimension(
                "terminal weight must be finite nx x nx".into(),
            ));
        }
        if p != self.prob.terminal {
            self.prob.terminal = p;
            self.retire_condensed();
            self.matrices_current = false;
        }
        Ok(())
    }

    /// Marks the condensed QP stale, keeping its buffers for the next build.
    fn retire_condensed(&mut self) {
        if let Some(c) = self.condensed.take() {
            self.spare = Some(c);
        }
    }

    /// Steady-state target `(x_T, u_T)` for the reference `r` of `z`, the offset `z_off` and an
    /// extra constant state disturbance `w` (e.g. `B d`): the minimum-norm least-squares solution of
    /// `(A - I) x + B u = -(e + w)` (weighted 1e4, so met whenever it can be) and `Cz x + z_off = r`.
    pub fn target(
        &self,
        r: &DVector<f64>,
        z_off: &DVector<f64>,
        w: &DVector<f64>,
    ) -> (DVector<f64>, DVector<f64>) {
        let (nx, nu) = (self.prob.nx(), self.prob.nu());
        let mut rhs = DVector::zeros(nx + self.prob.nz());
        rhs.rows_mut(0, nx)
            .copy_from(&(-(&self.model.e + w) * TARGET_DYN_WEIGHT));
        rhs.rows_mut(nx, self.prob.nz()).copy_from(&(r - z_off));
        let sol = &self.target_pinv * rhs;
        (sol.rows(0, nx).into_owned(), sol.rows(nx, nu).into_owned())
    }

    /// Poses and solves the QP. `Err` only for wrong dimensions; a failed solve is a status.
    pub fn solve(&mut self, inp: &MpcInput) -> Result<MpcPlan, ControlError> {
        let p = &self.prob;
        let (nx, nu, nz, ns, np) = (p.nx(), p.nu(), p.nz(), p.ns(), p.np);
        let ok = inp.x0.len() == nx
            && inp.u_prev.len() == nu
            && inp.z_ref.len() == np
            && inp.z_ref.iter().all(|r| r.len() == nz)
            && inp.z_off.len() == nz
            && inp.soft_off.len() == ns
            && inp.x_target.len() == nx
            && inp.u_target.len() == nu;
        if !ok {
            return Err(ControlError::Dimension(
                "mpc input sizes do not match the problem".into(),
            ));
        }
        match self.prob.formulation {
            Formulation::Sparse => Ok(self.solve_sparse(inp)),
            Formulation::Condensed | Formulation::Prestabilised => Ok(self.solve_condensed(inp)),
        }
    }

    /// How many times the model-dependent QP matrices were built (a new model or terminal
    /// weight, or the first solve).
    pub fn matrix_builds(&self) -> u64 {
        self.matrix_builds
    }

    fn solve_sparse(&mut self, inp: &MpcInput) -> MpcPlan {
        // Only q and b depend on the input; the matrices are rebuilt after a model change.
        let values_only = self.matrices_current && self.last_qp.is_some();
        if !values_only {
            self.matrix_builds += 1;
        }
        let builder = self.assemble_sparse(inp, values_only);
        let qp = match (values_only, self.last_qp.take()) {
            (true, Some(mut qp)) => {
                (qp.q, qp.b) = builder.into_vectors();
                qp
            }
            _ => builder.build(),
        };
        let sol = self.qp.solve(&qp);
        self.last_qp = Some(qp);
        self.matrices_current = true;
        let Some(mut plan) = plan_of(&sol, "clarabel") else {
            return failed_plan(&sol, "clarabel");
        };
        let p = &self.prob;
        let (nx, nu, np) = (p.nx(), p.nu(), p.np);
        let nu_tot = p.nc * nu;
        let ublock =
            |j: usize| DVector::from_fn(nu, |i, _| sol.x[j * nu + i].clamp(p.u_min[i], p.u_max[i]));
        plan.u = (0..np).map(|k| ublock(k.min(p.nc - 1))).collect();
        plan.x.push(inp.x0.clone());
        for k in 1..=np {
            let o = nu_tot + (k - 1) * nx;
            plan.x.push(DVector::from_row_slice(&sol.x[o..o + nx]));
        }
        plan.slack_max = sol.x[nu_tot + np * nx..]
            .iter()
            .fold(0.0_f64, |m, &v| m.max(v));
        plan
    }

    fn solve_condensed(&mut self, inp: &MpcInput) -> MpcPlan {
        if self.condensed.is_none() {
            let prestab = self.prob.formulation == Formulation::Prestabilised;
            let mut c = match self.spare.take() {
                Some(c) => c,
                None => Condensed::new(&self.prob),
            };
            build_condensed(&mut c, &self.prob, &self.model, &self.weight_x, prestab);
            self.condensed = Some(c);
            self.matrix_builds += 1;
        }
        let Some(c) = self.condensed.as_mut() else {
            unreachable!("built above")
        };
        refresh_condensed(c, &self.prob, &self.model, &self.cqt, inp);
        let (fx, fu) = (&c.fx, &c.fu);
        let clarabel = |qp: &mut QpSolver, last: &mut Option<Qp>, dense: &DenseQp| {
            let sparse = dense.to_sparse();
            let sol = qp.solve(&sparse);
            *last = Some(sparse);
            sol
        };
        let (sol, solver) = match self.qp.settings().dense_solver {
            DenseSolver::InteriorPoint => {
                let sol = self.dense_solver.solve(&c.qp);
                if matches!(sol.status, QpStatus::MaxIterations | QpStatus::Failed(_)) {
                    self.dense_fallbacks += 1;
                    (clarabel(&mut self.qp, &mut self.last_qp, &c.qp), "clarabel")
                } else {
                    (sol, "interior_point")
                }
            }
            DenseSolver::Clarabel => (clarabel(&mut self.qp, &mut self.last_qp, &c.qp), "clarabel"),
        };
        let Some(mut plan) = plan_of(&sol, solver) else {
            return failed_plan(&sol, solver);
        };
        let p = &self.prob;
        let nv = p.nc * p.nu();
        let v = &sol.x[..nv];
        let nu = p.nu();
        // Su_j and Sx_k are zero beyond their first j + 1 and min(k, Nc) blocks; moves after Nc
        // repeat the last.
        plan.u = Vec::with_capacity(p.np);
        for j in 0..p.nc {
            let mut u = DVector::zeros(nu);
            gemv_cm(
                u.as_mut_slice(),
                c.su[j].as_slice(),
                &v[..(j + 1) * nu],
                false,
            );
            u += &fu[j];
            for (ui, (lo, hi)) in u.iter_mut().zip(p.u_min.iter().zip(p.u_max.iter())) {
                *ui = ui.clamp(*lo, *hi);
            }
            plan.u.push(u);
        }
        for _ in p.nc..p.np {
            plan.u.push(plan.u[p.nc - 1].clone());
        }
        plan.x = (0..=p.np)
            .map(|k| {
                let mut x = DVector::zeros(p.nx());
                let cols = k.min(p.nc) * nu;
                gemv_cm(x.as_mut_slice(), c.sx[k].as_slice(), &v[..cols], false);
                x += &fx[k];
                x
            })
            .collect();
        plan.slack_max = sol.x[nv..].iter().fold(0.0_f64, |m, &v| m.max(v));
        plan
    }

    /// Hessian/linear terms in U shared by both formulations (R on u - u_T, R_du on increments).
    fn input_terms(&self, b: &mut QpBuilder, inp: &MpcInput, with_hessian: bool) {
        let p = &self.prob;
        let nu = p.nu();
        for j in 0..p.nc {
            let w = if j + 1 == p.nc {
                (p.np - p.nc + 1) as f64
            } else {
                1.0
            };
            let g = -(&p.r * &inp.u_target) * w;
            for i in 0..nu {
                b.lin(j * nu + i, 2.0 * g[i]);
                if with_hessian {
                    for l in i..nu {
                        b.hess(j * nu + i, j * nu + l, 2.0 * w * p.r[(i, l)]);
                    }
                }
            }
        }
        if p.r_du.iter().any(|&v| v != 0.0) {
            let g0 = -(&p.r_du * &inp.u_prev);
            for i in 0..nu {
                b.lin(i, 2.0 * g0[i]);
            }
            if with_hessian {
                for j in 0..p.nc {
                    for i in 0..nu {
                        for l in 0..nu {
                            let v = 2.0 * p.r_du[(i, l)];
                            if l >= i {
                                b.hess(j * nu + i, j * nu + l, v);
                                if j > 0 {
                                    b.hess((j - 1) * nu + i, (j - 1) * nu + l, v);
                                }
                            }
                            if j > 0 {
                                b.hess((j - 1) * nu + i, j * nu + l, -v);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Input bound and rate rows on U.
    fn input_rows(&self, b: &mut QpBuilder, inp: &MpcInput) {
        let p = &self.prob;
        let nu = p.nu();
        for j in 0..p.nc {
            for i in 0..nu {
                let v = j * nu + i;
                b.le(vec![(v, 1.0)], p.u_max[i]);
                b.le(vec![(v, -1.0)], -p.u_min[i]);
            }
        }
        for j in 0..p.nc {
            for i in 0..nu {
                let v = j * nu + i;
                if j == 0 {
                    b.le(vec![(v, 1.0)], p.du_max[i] + inp.u_prev[i]);
                    b.le(vec![(v, -1.0)], -p.du_min[i] - inp.u_prev[i]);
                } else {
                    b.le(vec![(v, 1.0), (v - nu, -1.0)], p.du_max[i]);
                    b.le(vec![(v, -1.0), (v - nu, 1.0)], -p.du_min[i]);
                }
            }
        }
    }

    fn slack_terms(&self, b: &mut QpBuilder, eps0: usize) {
        let p = &self.prob;
        for e in eps0..eps0 + p.np * p.ns() {
            b.lin(e, p.slack_l1);
            b.hess(e, e, 2.0 * p.slack_l2);
            b.le(vec![(e, -1.0)], 0.0);
        }
    }

    fn assemble_sparse(&self, inp: &MpcInput, values_only: bool) -> QpBuilder {
        let p = &self.prob;
        let (nx, nu, ns, np) = (p.nx(), p.nu(), p.ns(), p.np);
        let n_u = p.nc * nu;
        let xi = |k: usize| n_u + (k - 1) * nx; // x_k, k = 1..np
        let eps0 = n_u + np * nx;
        let mut b = if values_only {
            QpBuilder::vectors(eps0 + np * ns)
        } else {
            QpBuilder::new(eps0 + np * ns)
        };
        self.input_terms(&mut b, inp, true);
        let cqt = &self.cqt;
        for k in 1..=np {
            let (w, g) = match (&p.terminal, k == np) {
                (Some(pt), true) => (pt, -(pt * &inp.x_target)),
                _ => (&self.weight_x, cqt * (&inp.z_off - &inp.z_ref[k - 1])),
            };
            for c in 0..nx {
                b.lin(xi(k) + c, 2.0 * g[c]);
                for r in 0..=c {
                    b.hess(xi(k) + r, xi(k) + c, 2.0 * w[(r, c)]);
                }
            }
        }
        // Dynamics: x_k - A x_{k-1} - B U_b(k-1) = e (+ A x0 for k = 1).
        let (a, bm) = (&self.model.a, &self.model.b);
        let ax0 = a * &inp.x0;
        for k in 1..=np {
            let j = (k - 1).min(p.nc - 1);
            for i in 0..nx {
                let mut row = vec![(xi(k) + i, 1.0)];
                if k > 1 {
                    row.extend((0..nx).map(|l| (xi(k - 1) + l, -a[(i, l)])));
                }
                row.extend((0..nu).map(|l| (j * nu + l, -bm[(i, l)])));
                let rhs = self.model.e[i] + if k == 1 { ax0[i] } else { 0.0 };
                b.eq(row, rhs);
            }
        }
        self.input_rows(&mut b, inp);
        for k in 1..=np {
            for s in 0..ns {
                let e = eps0 + (k - 1) * ns + s;
                let row: Vec<(usize, f64)> = (0..nx)
                    .map(|l| (xi(k) + l, p.soft_c[(s, l)]))
                    .chain([(e, -1.0)])
                    .collect();
                b.le(row.clone(), p.soft_hi[s] - inp.soft_off[s]);
                let neg: Vec<(usize, f64)> = row
                    .iter()
                    .map(|&(j, v)| if j == e { (j, v) } else { (j, -v) })
                    .collect();
                b.le(neg, inp.soft_off[s] - p.soft_lo[s]);
            }
        }
        self.slack_terms(&mut b, eps0);
        b
    }
}

/// The plan of a usable solution (`u`, `x` still empty), or `None`.
fn plan_of(sol: &QpSolution, solver: &'static str) -> Option<MpcPlan> {
    if !sol.status.is_ok() || sol.x.iter().any(|v| !v.is_finite()) {
        return None;
    }
    Some(MpcPlan {
        status: sol.status.clone(),
        u: Vec::new(),
        x: Vec::new(),
        slack_max: 0.0,
        iterations: sol.iterations,
        objective: sol.objective,
        solver,
    })
}

fn failed_plan(sol: &QpSolution, solver: &'static str) -> MpcPlan {
    let status = if sol.status.is_ok() {
        QpStatus::Failed("non-finite solution".into())
    } else {
        sol.status.clone()
    };
    MpcPlan {
        status,
        u: Vec::new(),
        x: Vec::new(),
        slack_max: 0.0,
        iterations: sol.iterations,
        objective: sol.objective,
        solver,
    }
}

/// `y = A x` (or `y += A x`) for a column-major `A` with `y.len()` rows; `A`'s first `x.len()`
/// columns are used.
fn gemv_cm(y: &mut [f64], a: &[f64], x: &[f64], accumulate: bool) {
    if !accumulate {
        y.fill(0.0);
    }
    // Short columns get loops of a fixed length (unrolled by the compiler).
    match y.len() {
        1 => gemv_fixed::<1>(y, a, x),
        2 => gemv_fixed::<2>(y, a, x),
        3 => gemv_fixed::<3>(y, a, x),
        4 => gemv_fixed::<4>(y, a, x),
        6 => gemv_fixed::<6>(y, a, x),
        rows => {
            for (col, &xv) in a.chunks_exact(rows).zip(x) {
                for (yv, &av) in y.iter_mut().zip(col) {
                    *yv += av * xv;
                }
            }
        }
    }
}

fn gemv_fixed<const R: usize>(y: &mut [f64], a: &[f64], x: &[f64]) {
    let y: &mut [f64; R] = y.try_into().expect("y has R entries");
    for (col, &xv) in a.chunks_exact(R).zip(x) {
        for (yv, &av) in y.iter_mut().zip(col) {
            *yv += av * xv;
        }
    }
}

/// `y += alpha A' x` for a column-major `A` with `x.len()` rows; `A`'s first `y.len()` columns.
fn gemv_t_cm(y: &mut [f64], a: &[f64], x: &[f64], alpha: f64) {
    // Short columns get loops of a fixed length (unrolled by the compiler).
    match x.len() {
        1 => gemv_t_fixed::<1>(y, a, x, alpha),
        2 => gemv_t_fixed::<2>(y, a, x, alpha),
        3 => gemv_t_fixed::<3>(y, a, x, alpha),
        4 => gemv_t_fixed::<4>(y, a, x, alpha),
        6 => gemv_t_fixed::<6>(y, a, x, alpha),
        _ => {
            for (yv, col) in y.iter_mut().zip(a.chunks_exact(x.len())) {
                *yv += alpha * col.iter().zip(x).map(|(c, v)| c * v).sum::<f64>();
            }
        }
    }
}

fn gemv_t_fixed<const R: usize>(y: &mut [f64], a: &[f64], x: &[f64], alpha: f64) {
    let x: &[f64; R] = x.try_into().expect("x has R entries");
    for (yv, col) in y.iter_mut().zip(a.chunks_exact(R)) {
        let mut v = 0.0;
        for (c, xv) in col.iter().zip(x) {
            v += c * xv;
        }
        *yv += alpha * v;
    }
}

/// Pseudo-inverse of the steady-target system `[[w (A - I), w B], [Cz, 0]]`.
///
/// nalgebra's default SVD (convergence tolerance at machine epsilon) can stop on a wrong
/// decomposition (nalgebra issues 1072, 1172): for the exact discrete linearisation of the
/// cart-pendulum upright (the integrator columns of `A - I` exactly zero) its pseudo-inverse has
/// `|M M+ M - M| / |M| = 9e-4` and the target input was off by 4e-4 N. The result is checked;
/// when wrong, the SVD is redone with the tolerance 1e-12 (7e-13 there), and the better of the
/// two kept.
fn target_pinv(p: &MpcProblem, m: &DiscreteModel) -> DMatrix<f64> {
    let (nx, nu, nz) = (p.nx(), p.nu(), p.nz());
    let mut mt = DMatrix::<f64>::zeros(nx + nz, nx + nu);
    mt.view_mut((0, 0), (nx, nx))
        .copy_from(&((&m.a - DMatrix::<f64>::identity(nx, nx)) * TARGET_DYN_WEIGHT));
    mt.view_mut((0, nx), (nx, nu))
        .copy_from(&(&m.b * TARGET_DYN_WEIGHT));
    mt.view_mut((nx, 0), (nz, nx)).copy_from(&p.cz);
    let residual = |pi: &DMatrix<f64>| (&mt * pi * &mt - &mt).norm() / (1.0 + mt.norm());
    let first = mt
        .clone()
        .pseudo_inverse(1e-9)
        .unwrap_or_else(|_| DMatrix::zeros(nx + nu, nx + nz));
    let r1 = residual(&first);
    if r1 <= 1e-10 {
        return first;
    }
    match mt
        .clone()
        .try_svd(true, true, 1e-12, 10_000)
        .and_then(|svd| svd.pseudo_inverse(1e-9).ok())
    {
        Some(second) if residual(&second) < r1 => second,
        _ => first,
    }
}

/// The gain `K` of [`Formulation::Prestabilised`] (rules in [`LinearMpc`]'s doc).
fn prestabilising_gain(p: &MpcProblem, m: &DiscreteModel, weight_x: &DMatrix<f64>) -> DMatrix<f64> {
    let (nx, nu) = (p.nx(), p.nu());
    let spd = |r: &DMatrix<f64>| r.clone().cholesky().is_some();
    let rk = if spd(&p.r) {
        p.r.clone()
    } else if spd(&(&p.r + &p.r_du)) {
        &p.r + &p.r_du
    } else {
        &p.r + &p.r_du + DMatrix::identity(nu, nu) * 1e-9
    };
    let gain = |pm: &DMatrix<f64>| {
        let btp = m.b.transpose() * pm;
        (&rk + &btp * &m.b)
            .cholesky()
            .map(|c| c.solve(&(btp * &m.a)))
    };
    // Contractive enough: |(A - B K)^64| small (a cheap stand-in for the spectral radius).
    let stable = |k: &DMatrix<f64>| {
        let mut pw = &m.a - &m.b * k;
        for _ in 0..6 {
            pw = &pw * &pw;
        }
        let n = pw.norm();
        n.is_finite() && n < 1e2
    };
    if let Some(k) = p.terminal.as_ref().and_then(gain) {
        if stable(&k) {
            return k;
        }
    }
    let q = weight_x + DMatrix::identity(nx, nx) * 1e-9;
    match crate::riccati::dare(&m.a, &m.b, &q, &rk)
        .ok()
        .and_then(|pm| gain(&pm))
    {
        Some(k) if stable(&k) => k,
        _ => DMatrix::zeros(nu, nx),
    }
}

impl Condensed {
    /// Zero buffers for `p`, its rows, and the parts of `H` and `G` no model changes (the slack
    /// columns).
    fn new(p: &MpcProblem) -> Self {
        let (nx, nu, ns, np, nc) = (p.nx(), p.nu(), p.ns(), p.np, p.nc);
        let nv = nc * nu;
        let n = nv + np * ns;
        let mut rows = Vec::new();
        let finite = |a: f64, b: f64| a.is_finite() || b.is_finite();
        for j in 0..nc {
            for i in 0..nu {
                if finite(p.u_min[i], p.u_max[i]) {
                    rows.push(Row::U(j, i));
                }
            }
            for i in 0..nu {
                if finite(p.du_min[i], p.du_max[i]) {
                    rows.push(Row::Du(j, i));
                }
            }
        }
        for t in 1..=np {
            for s in 0..ns {
                if p.soft_hi[s].is_finite() {
                    rows.push(Row::SoftHi(t, s));
                }
                if p.soft_lo[s].is_finite() {
                    rows.push(Row::SoftLo(t, s));
                }
            }
        }
        rows.extend((0..np * ns).map(Row::Slack));
        let mut qp = DenseQp::zeros(n, rows.len());
        for e in nv..n {
            qp.h[(e, e)] = 2.0 * p.slack_l2;
        }
        for (r, row) in rows.iter().enumerate() {
            match *row {
                Row::SoftHi(t, s) => qp.g[(r, nv + (t - 1) * ns + s)] = -1.0,
                Row::SoftLo(t, s) => qp.g[(r, nv + (t - 1) * ns + s)] = 1.0,
                Row::Slack(e) => {
                    qp.g[(r, nv + e)] = 1.0;
                    qp.lo[r] = 0.0;
                }
                Row::U(..) | Row::Du(..) => {}
            }
        }
        Condensed {
            k: DMatrix::zeros(nu, nx),
            sx: vec![DMatrix::zeros(nx, nv); np + 1],
            su: vec![DMatrix::zeros(nu, nv); nc],
            rows,
            qp,
            fx: vec![DVector::zeros(nx); np + 1],
            fu: vec![DVector::zeros(nu); nc],
        }
    }
}

/// Builds the maps and the model-dependent matrices of the condensed QP (see [`Condensed`]) into
/// `c` (buffers of [`Condensed::new`] for the same problem): decision variables `v` (`Nc nu`),
/// then the slacks (`Np ns`).
///
/// With `U_t = -K x_t + v_t` (`t < Nc`) on a time-invariant model the move responses are
/// Toeplitz: column block `s` of `Sx_t` is `W_x(t-1-s)` (`t <= Nc`) and that of `Su_t` is
/// `W_u(t-s)`, with `[W_x(k); W_u(k)] = F^k [B; I]`, `F = [[A - BK, 0], [-K, 0]]` (the
/// transition of `[x; U_prev]` under the moves); held moves after `Nc` give
/// `Sx_{t+1} = A Sx_t + B Su_{Nc-1}`. The Hessian comes from [`move_hessian`].
fn build_condensed(
    c: &mut Condensed,
    p: &MpcProblem,
    m: &DiscreteModel,
    weight_x: &DMatrix<f64>,
    prestabilised: bool,
) {
    let (nx, nu, np, nc) = (p.nx(), p.nu(), p.np, p.nc);
    let nv = nc * nu;
    c.k = if prestabilised {
        prestabilising_gain(p, m, weight_x)
    } else {
        DMatrix::zeros(nu, nx)
    };
    let acl = &m.a - &m.b * &c.k;
    // W_x(k), W_u(k), k = 0..Nc, as column blocks k.
    let mut wx = DMatrix::<f64>::zeros(nx, nv);
    let mut wu = DMatrix::<f64>::zeros(nu, nv);
    wx.columns_mut(0, nu).copy_from(&m.b);
    wu.columns_mut(0, nu).fill_with_identity();
    {
        let (wxs, wus) = (wx.as_mut_slice(), wu.as_mut_slice());
        for k in 1..nc {
            for j in 0..nu {
                // Column k nu + j from column (k - 1) nu + j.
                let (done, rest) = wxs.split_at_mut((k * nu + j) * nx);
                let prev = &done[((k - 1) * nu + j) * nx..((k - 1) * nu + j + 1) * nx];
                gemv_cm(&mut rest[..nx], acl.as_slice(), prev, false);
                let ucol = &mut wus[(k * nu + j) * nu..(k * nu + j + 1) * nu];
                gemv_cm(ucol, c.k.as_slice(), prev, false);
                ucol.iter_mut().for_each(|v| *v = -*v);
            }
        }
    }
    // Column-major storage: column block s of an r-row matrix is the slice [s r nu, (s + 1) r nu).
    let (bx, bu) = (nx * nu, nu * nu);
    let (wxs, wus) = (wx.as_slice(), wu.as_slice());
    c.sx[0].fill(0.0);
    for t in 1..=np.min(nc) {
        let d = c.sx[t].as_mut_slice();
        for s in 0..t {
            let k = t - 1 - s;
            d[s * bx..(s + 1) * bx].copy_from_slice(&wxs[k * bx..(k + 1) * bx]);
        }
        d[t * bx..].fill(0.0);
    }
    for (t, sut) in c.su.iter_mut().enumerate() {
        let d = sut.as_mut_slice();
        for s in 0..=t {
            let k = t - s;
            d[s * bu..(s + 1) * bu].copy_from_slice(&wus[k * bu..(k + 1) * bu]);
        }
        d[(t + 1) * bu..].fill(0.0);
    }
    for t in nc..np {
        let (head, tail) = c.sx.split_at_mut(t + 1);
        tail[0].gemm(1.0, &m.a, &head[t], 0.0);
        tail[0].gemm(1.0, &m.b, &c.su[nc - 1], 1.0);
    }
    move_hessian(p, m, &c.k, &acl, weight_x, &wx, &wu, &mut c.qp.h);
    // Rows (the slack columns were set by `Condensed::new`).
    let (sx, su) = (&c.sx, &c.su);
    let mrows = c.rows.len();
    let g = c.qp.g.as_mut_slice();
    for (r, row) in c.rows.iter().enumerate() {
        match *row {
            Row::U(j, i) => {
                let sj = su[j].as_slice();
                for col in 0..nv {
                    g[col * mrows + r] = sj[col * nu + i];
                }
            }
            Row::Du(j, i) => {
                let sj = su[j].as_slice();
                for col in 0..nv {
                    g[col * mrows + r] = sj[col * nu + i];
                }
                if j > 0 {
                    let sp = su[j - 1].as_slice();
                    for col in 0..nv {
                        g[col * mrows + r] -= sp[col * nu + i];
                    }
                }
            }
            Row::SoftHi(t, s) | Row::SoftLo(t, s) => {
                // Row s of Cs Sx_t.
                let st = sx[t].as_slice();
                for col in 0..nv {
                    let mut v = 0.0;
                    for l in 0..nx {
                        v += p.soft_c[(s, l)] * st[col * nx + l];
                    }
                    g[col * mrows + r] = v;
                }
            }
            Row::Slack(_) => {}
        }
    }
}

/// `H_v`, the moves' block of the condensed Hessian (`1/2 v'Hv`), by a backward recursion over
/// the horizon instead of the dense product `2 S'WS` of the stacked maps.
///
/// On `xi_t = [x_t; U_{t-1}]` (zero at `t = 0` for the quadratic part) the moves give
/// `xi_{t+1} = F xi_t + G v_t` (`t < Nc`, `F = [[A - BK, 0], [-K, 0]]`, `G = [B; I]`) and the
/// held inputs `xi_{t+1} = F_h xi_t` (`F_h = [[A, B], [0, I]]`). The cost of a move stage is
/// `xi'Q xi + 2 v'S xi + v'(R + R_du) v` with `U_t = L xi + v`, `U_t - U_{t-1} = D xi + v`
/// (`L = [-K, 0]`, `D = [-K, -I]`: `Q = diag(W, 0) + L'RL + D'R_du D`, `S = RL + R_du D`), of a
/// held stage `diag(W, 0) + diag(0, R)`, of `Np` `diag(P or W, 0)`. With the cost-to-go
/// `P_t = Q_t + F_t' P_{t+1} F_t`: `H_rr / 2 = R + R_du + G'P_{r+1}G` and, for `s < r`,
/// `H_rs / 2 = (S + G'P_{r+1}F) F^{r-s-1} G`, where `F^k G = [W_x(k); W_u(k)]` (the maps' blocks).
/// Cost `O(Np (nx + nu)^3 + Nc^2 (nx + nu) nu^2)` against `O(Np nx Nc^2 nu^2)` for the product.
#[allow(clippy::too_many_arguments)]
fn move_hessian(
    p: &MpcProblem,
    m: &DiscreteModel,
    k: &DMatrix<f64>,
    acl: &DMatrix<f64>,
    weight_x: &DMatrix<f64>,
    wx: &DMatrix<f64>,
    wu: &DMatrix<f64>,
    h: &mut DMatrix<f64>,
) {
    let (nx, nu, np, nc) = (p.nx(), p.nu(), p.np, p.nc);
    let na = nx + nu;
    let mut f = DMatrix::<f64>::zeros(na, na);
    f.view_mut((0, 0), (nx, nx)).copy_from(acl);
    f.view_mut((nx, 0), (nu, nx)).copy_from(&(-k));
    let mut fh = DMatrix::<f64>::zeros(na, na);
    fh.view_mut((0, 0), (nx, nx)).copy_from(&m.a);
    fh.view_mut((0, nx), (nx, nu)).copy_from(&m.b);
    fh.view_mut((nx, nx), (nu, nu)).fill_with_identity();
    let mut g = DMatrix::<f64>::zeros(na, nu);
    g.view_mut((0, 0), (nx, nu)).copy_from(&m.b);
    g.view_mut((nx, 0), (nu, nu)).fill_with_identity();
    let mut l = DMatrix::<f64>::zeros(nu, na);
    l.view_mut((0, 0), (nu, nx)).copy_from(&(-k));
    let mut d = l.clone();
    for i in 0..nu {
        d[(i, nx + i)] = -1.0;
    }
    let embed = |w: &DMatrix<f64>| {
        let mut e = DMatrix::<f64>::zeros(na, na);
        e.view_mut((0, 0), (nx, nx)).copy_from(w);
        e
    };
    let q_move = embed(weight_x) + l.tr_mul(&(&p.r * &l)) + d.tr_mul(&(&p.r_du * &d));
    let mut q_held = embed(weight_x);
    {
        let mut blk = q_held.view_mut((nx, nx), (nu, nu));
        blk += &p.r;
    }
    let s_move = &p.r * &l + &p.r_du * &d;
    let r_move = &p.r + &p.r_du;
    let mut pk = embed(p.terminal.as_ref().unwrap_or(weight_x));
    // Column-major slices from here on (small matrices: plain loops on contiguous columns beat
    // the generic products).
    let n = h.nrows();
    let h = h.as_mut_slice();
    let (f, fh, g) = (f.as_slice(), fh.as_slice(), g.as_slice());
    let (q_move, q_held) = (q_move.as_slice(), q_held.as_slice());
    let (s_move, r_move) = (s_move.as_slice(), r_move.as_slice());
    // Rows of [W_x; W_u] (the blocks F^k G side by side), contiguous: wrow[a nv + c] = W[a, c].
    let nv = nc * nu;
    let mut wrow = vec![0.0; na * nv];
    for c in 0..nv {
        for a in 0..nx {
            wrow[a * nv + c] = wx[(a, c)];
        }
        for a in 0..nu {
            wrow[(nx + a) * nv + c] = wu[(a, c)];
        }
    }
    let parts = HessianParts {
        nx,
        nu,
        np,
        nc,
        f,
        fh,
        g,
        q_move,
        q_held,
        s_move,
        r_move,
        wrow: &wrow,
    };
    // Small fixed sizes get their own copy of the loops (unrolled by the compiler).
    let pk = pk.as_mut_slice();
    match na {
        2 => hessian_sweep::<2>(&parts, pk, h, n),
        3 => hessian_sweep::<3>(&parts, pk, h, n),
        4 => hessian_sweep::<4>(&parts, pk, h, n),
        5 => hessian_sweep::<5>(&parts, pk, h, n),
        6 => hessian_sweep::<6>(&parts, pk, h, n),
        _ => hessian_sweep::<0>(&parts, pk, h, n),
    }
}

/// The fixed data of [`move_hessian`]'s sweep (column-major slices).
struct HessianParts<'a> {
    nx: usize,
    nu: usize,
    np: usize,
    nc: usize,
    f: &'a [f64],
    fh: &'a [f64],
    g: &'a [f64],
    q_move: &'a [f64],
    q_held: &'a [f64],
    s_move: &'a [f64],
    r_move: &'a [f64],
    wrow: &'a [f64],
}

/// The backward sweep of [`move_hessian`] from `pk = P_Np` (overwritten), writing `h` (`n x n`).
/// `NA` is `nx + nu` when known at compile time, 0 otherwise.
fn hessian_sweep<const NA: usize>(hp: &HessianParts, pk: &mut [f64], h: &mut [f64], n: usize) {
    let HessianParts {
        nx,
        nu,
        np,
        nc,
        f,
        fh,
        g,
        q_move,
        q_held,
        s_move,
        r_move,
        wrow,
    } = *hp;
    let na = if NA == 0 { nx + nu } else { NA };
    debug_assert_eq!(na, nx + nu);
    let nv = nc * nu;
    let mut pf = vec![0.0; na * na];
    let mut pg = vec![0.0; na * nu];
    // (S + G'P F)', na x nu.
    let mut mt = vec![0.0; na * nu];
    let mut y = vec![0.0; nv];
    // out = a b (a: na x na, b: na x cols, column-major).
    let mul = |out: &mut [f64], a: &[f64], b: &[f64]| {
        for (oc, bc) in out.chunks_exact_mut(na).zip(b.chunks_exact(na)) {
            let mut cols = a.chunks_exact(na).zip(bc);
            if let Some((ac, &bv)) = cols.next() {
                for (o, &av) in oc.iter_mut().zip(ac) {
                    *o = av * bv;
                }
            }
            for (ac, &bv) in cols {
                for (o, &av) in oc.iter_mut().zip(ac) {
                    *o += av * bv;
                }
            }
        }
    };
    let dot = |x: &[f64], y: &[f64]| x.iter().zip(y).map(|(a, b)| a * b).sum::<f64>();
    for t in (1..=np).rev() {
        // Here pk = P_t.
        if t <= nc {
            let r = t - 1;
            mul(&mut pg, pk, g);
            // Diagonal block R + R_du + G'P G (symmetrised; lower triangle mirrored).
            for j in 0..nu {
                for i in j..nu {
                    let gi = &g[i * na..(i + 1) * na];
                    let gj = &g[j * na..(j + 1) * na];
                    let pgi = &pg[i * na..(i + 1) * na];
                    let pgj = &pg[j * na..(j + 1) * na];
                    let v =
                        (r_move[j * nu + i] + r_move[i * nu + j]) + (dot(gi, pgj) + dot(gj, pgi));
                    h[(r * nu + j) * n + r * nu + i] = v;
                    h[(r * nu + i) * n + r * nu + j] = v;
                }
            }
            if r > 0 {
                // mt = (S + (P G)' F)' = S' + F' P G (P symmetric).
                for i in 0..nu {
                    let pgi = &pg[i * na..(i + 1) * na];
                    for (a, fa) in f.chunks_exact(na).enumerate() {
                        mt[i * na + a] = s_move[a * nu + i] + dot(fa, pgi);
                    }
                }
                // Row i of H_rs / 2 for all s < r at once: y = mt_i' [W(0) .. W(r-1)].
                let len = r * nu;
                for i in 0..nu {
                    let m_i = &mt[i * na..(i + 1) * na];
                    let y = &mut y[..len];
                    for (yc, &wv) in y.iter_mut().zip(&wrow[..len]) {
                        *yc = m_i[0] * wv;
                    }
                    for (a, &ma) in m_i.iter().enumerate().skip(1) {
                        for (yc, &wv) in y.iter_mut().zip(&wrow[a * nv..a * nv + len]) {
                            *yc += ma * wv;
                        }
                    }
                    for s in 0..r {
                        for j in 0..nu {
                            let v = 2.0 * y[(r - s - 1) * nu + j];
                            let (row, col) = (r * nu + i, s * nu + j);
                            h[col * n + row] = v;
                            h[row * n + col] = v;
                        }
                    }
                }
            }
        }
        if t > 1 {
            // P_{t-1} = Q + F' P_t F (lower triangle computed, mirrored). The moves' F has zero
            // columns for U_prev: F'PF lives in the leading nx x nx block.
            let (q, ft, cols) = if t - 1 < nc {
                (q_move, f, nx)
            } else {
                (q_held, fh, na)
            };
            mul(&mut pf[..na * cols], pk, &ft[..na * cols]);
            pk.copy_from_slice(q);
            for (j, pfj) in pf[..na * cols].chunks_exact(na).enumerate() {
                for (i, fi) in ft[..na * cols].chunks_exact(na).enumerate().skip(j) {
                    let v = q[j * na + i] + dot(fi, pfj);
                    pk[j * na + i] = v;
                    pk[i * na + j] = v;
                }
            }
        }
    }
}

/// Free response `fx_k` (k = 0..=Np), `fu_j` (j < Nc) of the input into `c.fx`, `c.fu`, and
/// the linear term and row bounds of the condensed QP from them.
fn refresh_condensed(
    c: &mut Condensed,
    p: &MpcProblem,
    m: &DiscreteModel,
    cqt: &DMatrix<f64>,
    inp: &MpcInput,
) {
    let (nx, nu, nz, ns, np, nc) = (p.nx(), p.nu(), p.nz(), p.ns(), p.np, p.nc);
    let nv = nc * nu;
    let Condensed {
        k,
        sx,
        su,
        rows,
        qp,
        fx,
        fu,
    } = c;
    let (a, b, e, ks) = (m.a.as_slice(), m.b.as_slice(), m.e.as_slice(), k.as_slice());
    let sub = |out: &mut [f64], x: &[f64], y: &[f64]| {
        for (o, (xv, yv)) in out.iter_mut().zip(x.iter().zip(y)) {
            *o = xv - yv;
        }
    };
    let mut dx = vec![0.0; nx];
    let mut du = vec![0.0; nu];
    fx[0].copy_from(&inp.x0);
    for t in 0..np {
        if t < nc {
            // fu_t = u_T - K (fx_t - x_T).
            sub(&mut dx, fx[t].as_slice(), inp.x_target.as_slice());
            gemv_cm(&mut du, ks, &dx, false);
            sub(fu[t].as_mut_slice(), inp.u_target.as_slice(), &du);
        }
        let (head, tail) = fx.split_at_mut(t + 1);
        let next = tail[0].as_mut_slice();
        gemv_cm(next, a, head[t].as_slice(), false);
        gemv_cm(next, b, fu[t.min(nc - 1)].as_slice(), true);
        for (nv, ev) in next.iter_mut().zip(e) {
            *nv += ev;
        }
    }
    // Linear term (factor 2).
    let g = qp.c.as_mut_slice();
    g[..nv].fill(0.0);
    let mut grad = vec![0.0; nx];
    let mut z = vec![0.0; nz];
    for (t, f) in fx.iter().enumerate().skip(1) {
        match (&p.terminal, t == np) {
            (Some(pt), true) => {
                sub(&mut dx, f.as_slice(), inp.x_target.as_slice());
                gemv_cm(&mut grad, pt.as_slice(), &dx, false);
            }
            _ => {
                gemv_cm(&mut z, p.cz.as_slice(), f.as_slice(), false);
                for (zv, (o, r)) in z
                    .iter_mut()
                    .zip(inp.z_off.iter().zip(inp.z_ref[t - 1].iter()))
                {
                    *zv = *zv + o - r;
                }
                gemv_cm(&mut grad, cqt.as_slice(), &z, false);
            }
        }
        // Sx_t is zero beyond its first min(t, Nc) blocks.
        let cols = t.min(nc) * nu;
        gemv_t_cm(&mut g[..cols], sx[t].as_slice(), &grad, 1.0);
    }
    let has_rdu = p.r_du.iter().any(|&v| v != 0.0);
    let mut w = vec![0.0; nu];
    for j in 0..nc {
        let mult = if j + 1 == nc {
            (np - nc + 1) as f64
        } else {
            1.0
        };
        let cols = (j + 1) * nu;
        sub(&mut du, fu[j].as_slice(), inp.u_target.as_slice());
        gemv_cm(&mut w, p.r.as_slice(), &du, false);
        gemv_t_cm(&mut g[..cols], su[j].as_slice(), &w, mult);
        if has_rdu {
            let prev = if j == 0 { &inp.u_prev } else { &fu[j - 1] };
            sub(&mut du, fu[j].as_slice(), prev.as_slice());
            gemv_cm(&mut w, p.r_du.as_slice(), &du, false);
            gemv_t_cm(&mut g[..cols], su[j].as_slice(), &w, 1.0);
            if j > 0 {
                gemv_t_cm(&mut g[..j * nu], su[j - 1].as_slice(), &w, -1.0);
            }
        }
    }
    g[..nv].iter_mut().for_each(|v| *v *= 2.0);
    for v in &mut g[nv..nv + np * ns] {
        *v = p.slack_l1;
    }
    let sval: Vec<DVector<f64>> = if ns > 0 {
        fx.iter().map(|x| &p.soft_c * x + &inp.soft_off).collect()
    } else {
        Vec::new()
    };
    for (r, row) in rows.iter().enumerate() {
        let (lo, hi) = match *row {
            Row::U(j, i) => (p.u_min[i] - fu[j][i], p.u_max[i] - fu[j][i]),
            Row::Du(j, i) => {
                let d = fu[j][i] - if j == 0 { inp.u_prev[i] } else { fu[j - 1][i] };
                (p.du_min[i] - d, p.du_max[i] - d)
            }
            Row::SoftHi(t, s) => (f64::NEG_INFINITY, p.soft_hi[s] - sval[t][s]),
            Row::SoftLo(t, s) => (p.soft_lo[s] - sval[t][s], f64::INFINITY),
            Row::Slack(_) => (0.0, f64::INFINITY),
        };
        qp.lo[r] = lo;
        qp.hi[r] = hi;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::analytic::paper000_discrete;
    use crate::riccati::lqr;

    fn input(x0: DVector<f64>, np: usize, nz: usize) -> MpcInput {
        MpcInput {
            x0,
            u_prev: DVector::zeros(1),
            z_ref: vec![DVector::zeros(nz); np],
            z_off: DVector::zeros(nz),
            soft_off: DVector::zeros(0),
            x_target: DVector::zeros(4),
            u_target: DVector::zeros(1),
        }
    }

    #[test]
    fn unconstrained_with_dare_terminal_equals_lqr() {
        let (a, b) = paper000_discrete(0.05);
        let q = DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 5.0, 0.1]));
        let r = DMatrix::from_element(1, 1, 0.1);
        let (k, p) = lqr(&a, &b, &q, &r).unwrap();
        let x0 = DVector::from_vec(vec![0.3, -0.1, 0.05, 0.2]);
        let u_lqr = -(&k * &x0)[0];
        // Condensed only over a short horizon: its Hessian is ill-conditioned for this unstable
        // plant (see `Formulation::Condensed`).
        let cases = [
            (Formulation::Sparse, 60, DenseSolver::InteriorPoint),
            (Formulation::Sparse, 200, DenseSolver::InteriorPoint),
            (Formulation::Condensed, 10, DenseSolver::InteriorPoint),
            (Formulation::Condensed, 10, DenseSolver::Clarabel),
            (Formulation::Prestabilised, 30, DenseSolver::InteriorPoint),
            (Formulation::Prestabilised, 60, DenseSolver::InteriorPoint),
            (Formulation::Prestabilised, 200, DenseSolver::InteriorPoint),
            (Formulation::Prestabilised, 30, DenseSolver::Clarabel),
            (Formulation::Prestabilised, 200, DenseSolver::Clarabel),
        ];
        for (form, np, dense_solver) in cases {
            let mut prob =
                MpcProblem::unconstrained(np, DMatrix::identity(4, 4), q.clone(), r.clone());
            prob.terminal = Some(p.clone());
            prob.formulation = form;
            let mut mpc = LinearMpc::new(
                prob,
                DiscreteModel::linear(a.clone(), b.clone()),
                QpSettings {
                    dense_solver,
                    ..Default::default()
                },
            )
            .unwrap();
            let plan = mpc.solve(&input(x0.clone(), np, 4)).unwrap();
            assert_eq!(plan.status, QpStatus::Solved);
            let u = plan.u[0][0];
            assert!(
                (u - u_lqr).abs() < 1e-6,
                "{form:?} np {np} {dense_solver:?}: mpc {u} vs lqr {u_lqr}"
            );
            if form == Formulation::Prestabilised {
                // With the DARE terminal weight, K is the LQR gain itself.
                assert!((mpc.prestabilising_gain().unwrap() - &k).norm() < 1e-9);
            }
        }
    }

    #[test]
    fn input_bounds_respected_exactly() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            30,
            DMatrix::identity(4, 4),
            DMatrix::identity(4, 4) * 10.0,
            DMatrix::identity(1, 1) * 0.01,
        );
        prob.u_min[0] = -1.5;
        prob.u_max[0] = 1.5;
        prob.du_min[0] = -0.5;
        prob.du_max[0] = 0.5;
        let cases = [
            (Formulation::Sparse, 30),
            (Formulation::Condensed, 12),
            (Formulation::Prestabilised, 30),
        ];
        for (form, np) in cases {
            prob.formulation = form;
            prob.np = np;
            prob.nc = np;
            let mut mpc = LinearMpc::new(
                prob.clone(),
                DiscreteModel::linear(a.clone(), b.clone()),
                QpSettings::default(),
            )
            .unwrap();
            let mut inp = input(DVector::from_vec(vec![1.0, 0.0, 0.1, 0.0]), np, 4);
            inp.u_prev[0] = 1.2;
            let plan = mpc.solve(&inp).unwrap();
            assert!(plan.status.is_ok());
            let mut prev = 1.2;
            for u in &plan.u {
                assert!(u[0] >= -1.5 && u[0] <= 1.5, "{}", u[0]);
                assert!(u[0] - prev <= 0.5 + 1e-7 && u[0] - prev >= -0.5 - 1e-7);
                prev = u[0];
            }
            assert!(
                plan.u.iter().any(|u| (u[0].abs() - 1.5).abs() < 1e-6),
                "no bound active: {:?}",
                plan.u
            );
        }
    }

    #[test]
    fn soft_bounds_violated_only_with_slack() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            20,
            DMatrix::identity(4, 4),
            DMatrix::identity(4, 4),
            DMatrix::identity(1, 1) * 0.1,
        );
        prob.u_min[0] = -1.5;
        prob.u_max[0] = 1.5;
        // Soft bound on the cart position |x| <= 0.05 from x0 = 0.3: must be violated at first.
        prob.soft_c = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
        prob.soft_lo = DVector::from_element(1, -0.05);
        prob.soft_hi = DVector::from_element(1, 0.05);
        prob.slack_l1 = 1e3;
        for form in [
            Formulation::Condensed,
            Formulation::Sparse,
            Formulation::Prestabilised,
        ] {
            prob.formulation = form;
            let mut mpc = LinearMpc::new(
                prob.clone(),
                DiscreteModel::linear(a.clone(), b.clone()),
                QpSettings::default(),
            )
            .unwrap();
            let mut inp = input(DVector::from_vec(vec![0.3, 0.0, 0.0, 0.0]), 20, 4);
            inp.soft_off = DVector::zeros(1);
            let plan = mpc.solve(&inp).unwrap();
            assert!(plan.status.is_ok());
            let viol = plan.x[1..]
                .iter()
                .map(|x| (x[0].abs() - 0.05).max(0.0))
                .fold(0.0, f64::max);
            assert!(viol > 0.1, "violated");
            assert!(
                plan.slack_max >= viol - 1e-6,
                "slack {} reported for violation {viol}",
                plan.slack_max
            );
            // From inside the bound, nothing is violated and the slack stays zero.
            let inp2 = MpcInput {
                x0: DVector::from_vec(vec![0.01, 0.0, 0.0, 0.0]),
                ..inp.clone()
            };
            let plan2 = mpc.solve(&inp2).unwrap();
            let viol2 = plan2.x[1..]
                .iter()
                .map(|x| (x[0].abs() - 0.05).max(0.0))
                .fold(0.0, f64::max);
            assert!(
                viol2 < 1e-7 && plan2.slack_max < 1e-6,
                "viol {viol2}, slack {}",
                plan2.slack_max
            );
        }
    }

    #[test]
    fn condensed_equals_sparse_with_blocking_and_rates() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            30,
            DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
            DMatrix::identity(1, 1) * 5.0,
            DMatrix::identity(1, 1) * 0.01,
        );
        prob.nc = 8;
        prob.r_du = DMatrix::identity(1, 1) * 0.1;
        prob.u_min[0] = -1.5;
        prob.u_max[0] = 1.5;
        prob.du_min[0] = -0.3;
        prob.du_max[0] = 0.3;
        let mut plans = Vec::new();
        for form in [
            Formulation::Condensed,
            Formulation::Sparse,
            Formulation::Prestabilised,
        ] {
            prob.formulation = form;
            let mut mpc = LinearMpc::new(
                prob.clone(),
                DiscreteModel::linear(a.clone(), b.clone()),
                QpSettings::default(),
            )
            .unwrap();
            let mut inp = input(DVector::from_vec(vec![0.0, 0.0, 0.0, 0.0]), 30, 1);
            inp.z_ref = vec![DVector::from_element(1, 1.0); 30];
            let (xs, us) = mpc.target(&inp.z_ref[29], &inp.z_off, &DVector::zeros(4));
            assert!((xs[0] - 1.0).abs() < 1e-9 && us[0].abs() < 1e-9);
            plans.push(mpc.solve(&inp).unwrap());
        }
        assert!(plans.iter().all(|p| p.status.is_ok()));
        for other in [&plans[0], &plans[2]] {
            for k in 0..30 {
                assert!((other.u[k][0] - plans[1].u[k][0]).abs() < 1e-5, "k {k}");
            }
            assert!((&other.x[30] - &plans[1].x[30]).norm() < 1e-5);
            // Move blocking: inputs after Nc are held.
            assert!(other.u[8..].iter().all(|u| u[0] == other.u[7][0]));
        }
    }

    #[test]
    fn refreshed_vectors_equal_a_fresh_assembly() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            15,
            DMatrix::identity(4, 4),
            DMatrix::identity(4, 4),
            DMatrix::identity(1, 1) * 0.1,
        );
        prob.u_min[0] = -1.0;
        prob.u_max[0] = 1.0;
        prob.r_du = DMatrix::identity(1, 1);
        prob.du_max[0] = 0.3;
        prob.du_min[0] = -0.3;
        for form in [
            Formulation::Condensed,
            Formulation::Sparse,
            Formulation::Prestabilised,
        ] {
            prob.formulation = form;
            let model = DiscreteModel::linear(a.clone(), b.clone());
            let mut warm =
                LinearMpc::new(prob.clone(), model.clone(), QpSettings::default()).unwrap();
            warm.solve(&input(DVector::from_vec(vec![0.5, 0.0, 0.0, 0.0]), 15, 4))
                .unwrap();
            let mut inp = input(DVector::from_vec(vec![-0.2, 0.1, 0.03, 0.0]), 15, 4);
            inp.u_prev[0] = 0.4;
            let p1 = warm.solve(&inp).unwrap();
            let mut fresh = LinearMpc::new(prob.clone(), model, QpSettings::default()).unwrap();
            let p2 = fresh.solve(&inp).unwrap();
            assert_eq!(warm.matrix_builds(), 1);
            if form == Formulation::Sparse {
                assert_eq!(warm.qp_solver().rebuilds(), 1);
            }
            let diff = (0..15)
                .map(|k| (p1.u[k][0] - p2.u[k][0]).abs())
                .fold(0.0, f64::max);
            assert!(diff < 1e-7, "{form:?}: {diff:e}");
        }
    }

    /// The Hessian as the dense product `2 S'WS` of the stacked maps `Sx_t`, `Su_j`,
    /// `Su_j - Su_{j-1}` (the construction [`move_hessian`] replaced).
    fn hessian_by_product(p: &MpcProblem, c: &Condensed, weight_x: &DMatrix<f64>) -> DMatrix<f64> {
        let nv = p.nc * p.nu();
        let mut h = DMatrix::<f64>::zeros(nv, nv);
        for (t, sxt) in c.sx.iter().enumerate().skip(1) {
            let w = match (&p.terminal, t == p.np) {
                (Some(pt), true) => pt,
                _ => weight_x,
            };
            h += sxt.transpose() * w * sxt * 2.0;
        }
        for j in 0..p.nc {
            let mult = if j + 1 == p.nc {
                (p.np - p.nc + 1) as f64
            } else {
                1.0
            };
            h += c.su[j].transpose() * &p.r * &c.su[j] * (2.0 * mult);
            let d = if j == 0 {
                c.su[0].clone()
            } else {
                &c.su[j] - &c.su[j - 1]
            };
            h += d.transpose() * &p.r_du * &d * 2.0;
        }
        h
    }

    /// The recursion's Hessian equals the dense product of the maps to round-off, and the maps
    /// propagate the model: blocking, rates, a terminal weight, two inputs, both condensed
    /// formulations; a model change reuses the buffers and gives the fresh build's matrices.
    #[test]
    fn recursive_hessian_equals_the_product_of_the_maps() {
        let (a, b1) = paper000_discrete(0.05);
        let b2 = DMatrix::from_fn(4, 2, |i, j| {
            if j == 0 {
                b1[i]
            } else {
                0.01 * (i as f64 + 1.0)
            }
        });
        let (k, pq) = lqr(
            &a,
            &b1,
            &DMatrix::identity(4, 4),
            &(DMatrix::identity(1, 1) * 0.1),
        )
        .unwrap();
        let _ = k;
        for (nu, nc, np, terminal, form) in [
            (1, 30, 30, true, Formulation::Prestabilised),
            (1, 8, 30, true, Formulation::Prestabilised),
            (1, 8, 12, false, Formulation::Condensed),
            (2, 5, 9, false, Formulation::Prestabilised),
            (2, 9, 9, false, Formulation::Condensed),
            (1, 1, 6, false, Formulation::Prestabilised),
            // nx + nu = 7: the sweep without compile-time sizes.
            (3, 4, 7, false, Formulation::Prestabilised),
        ] {
            let b = match nu {
                1 => b1.clone(),
                2 => b2.clone(),
                _ => DMatrix::from_fn(4, nu, |i, j| {
                    if j == 0 {
                        b1[i]
                    } else {
                        0.01 * ((i + j) as f64)
                    }
                }),
            };
            let mut prob = MpcProblem::unconstrained(
                np,
                DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
                DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 1.0])),
                DMatrix::identity(nu, nu) * 0.05,
            );
            prob.nc = nc;
            prob.formulation = form;
            prob.r_du = DMatrix::from_fn(nu, nu, |i, j| if i == j { 0.2 } else { 0.05 });
            prob.u_min.fill(-1.5);
            prob.u_max.fill(1.5);
            prob.du_max.fill(0.4);
            prob.soft_c = DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]);
            prob.soft_lo = DVector::from_element(1, -0.08);
            prob.soft_hi = DVector::from_element(1, 0.08);
            prob.slack_l2 = 1.0;
            if terminal {
                prob.terminal = Some(pq.clone());
            }
            let model = DiscreteModel {
                e: DVector::from_vec(vec![0.0, 0.001, 0.0, -0.002]),
                ..DiscreteModel::linear(a.clone(), b.clone())
            };
            let mut mpc =
                LinearMpc::new(prob.clone(), model.clone(), QpSettings::default()).unwrap();
            let mut inp = input(DVector::from_vec(vec![0.2, 0.0, 0.05, 0.0]), np, 2);
            inp.u_prev = DVector::from_element(nu, 0.1);
            inp.u_target = DVector::zeros(nu);
            inp.soft_off = DVector::zeros(1);
            let check = |mpc: &LinearMpc, model: &DiscreteModel| {
                let c = mpc.condensed.as_ref().unwrap();
                let want = hessian_by_product(&prob, c, &mpc.weight_x);
                let nv = nc * nu;
                let got = c.qp.h.view((0, 0), (nv, nv)).into_owned();
                let err = (&got - &want).abs().max() / want.abs().max();
                assert!(err < 1e-12, "{form:?} nu {nu} nc {nc} np {np}: {err:e}");
                assert_eq!(got, got.transpose());
                // x_{t+1} = A x_t + B U_t along a random v.
                let v = DVector::from_fn(nv, |i, _| ((i * 7 % 5) as f64 - 2.0) * 0.1);
                let u = |j: usize| &c.su[j.min(nc - 1)] * &v;
                for t in 0..np {
                    let x1 = &c.sx[t + 1] * &v;
                    let x1_want = &model.a * (&c.sx[t] * &v) + &model.b * u(t);
                    assert!((x1 - x1_want).norm() < 1e-12, "{form:?} t {t}");
                    if t < nc {
                        let u_want = -(&c.k * (&c.sx[t] * &v)) + v.rows(t * nu, nu);
                        assert!((u(t) - u_want).norm() < 1e-12);
                    }
                }
            };
            mpc.solve(&inp).unwrap();
            check(&mpc, &model);
            // A new model: the kept buffers give what a fresh build gives.
            let model2 = DiscreteModel {
                a: &a * 1.001,
                ..model.clone()
            };
            mpc.set_model(model2.clone()).unwrap();
            let p1 = mpc.solve(&inp).unwrap();
            check(&mpc, &model2);
            let mut fresh =
                LinearMpc::new(prob.clone(), model2.clone(), QpSettings::default()).unwrap();
            let p2 = fresh.solve(&inp).unwrap();
            assert_eq!(mpc.last_dense_qp(), fresh.last_dense_qp());
            assert_eq!(p1.u, p2.u);
        }
    }

    /// The exact upright linearisation of the cart-pendulum (integrator columns of `A - I`
    /// exactly zero) trips nalgebra's default SVD; the checked pseudo-inverse still gives the
    /// exact steady state `x_T = [r, 0, 0, 0]`, `u_T = -d` for `e = B d`.
    #[test]
    fn steady_target_survives_an_inaccurate_svd() {
        use crate::model::Dynamics;
        let cp = crate::analytic::CartPendulum::default();
        let lin = cp.linearize(&DVector::zeros(4), &DVector::zeros(1), Some(0.05));
        let d = 0.2;
        let model = DiscreteModel {
            e: lin.b.column(0) * d,
            ..DiscreteModel::linear(lin.a.clone(), lin.b.clone())
        };
        let cz = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
        let prob =
            MpcProblem::unconstrained(10, cz, DMatrix::identity(2, 2), DMatrix::identity(1, 1));
        let mpc = LinearMpc::new(prob, model, QpSettings::default()).unwrap();
        let r = DVector::from_vec(vec![1.0, 0.0]);
        let (x_t, u_t) = mpc.target(&r, &DVector::zeros(2), &DVector::zeros(4));
        let want = DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]);
        assert!((&x_t - want).norm() < 1e-9, "{x_t}");
        assert!((u_t[0] + d).abs() < 1e-9, "{u_t}");
    }

    #[test]
    fn contradictory_bounds_are_config_errors() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            10,
            DMatrix::identity(4, 4),
            DMatrix::identity(4, 4),
            DMatrix::identity(1, 1),
        );
        prob.u_min[0] = 1.0;
        prob.u_max[0] = -1.0;
        assert!(LinearMpc::new(
            prob.clone(),
            DiscreteModel::linear(a.clone(), b.clone()),
            QpSettings::default()
        )
        .is_err());
        prob.u_min[0] = -1.0;
        prob.nc = 11;
        assert!(LinearMpc::new(prob, DiscreteModel::linear(a, b), QpSettings::default()).is_err());
    }

    /// The full problem (references, targets, offsets, rates, soft rows, blocking) from many
    /// states: prestabilised with the dense interior point, prestabilised with Clarabel and
    /// sparse give the same plan to 1e-6 (tolerances 1e-10: at the default 1e-8 gap the late
    /// moves of the plan agree only to a few 1e-6); bounds hold.
    #[test]
    fn prestabilised_dense_equals_clarabel_and_sparse() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            30,
            DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 1.0])),
            DMatrix::identity(1, 1) * 0.05,
        );
        prob.r_du = DMatrix::identity(1, 1) * 0.2;
        prob.u_min[0] = -1.5;
        prob.u_max[0] = 1.5;
        prob.du_min[0] = -0.4;
        prob.du_max[0] = 0.4;
        prob.soft_c = DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]);
        prob.soft_lo = DVector::from_element(1, -0.08);
        prob.soft_hi = DVector::from_element(1, 0.08);
        prob.slack_l1 = 1e3;
        prob.slack_l2 = 1.0;
        let (kq, pq) = lqr(&a, &b, &(prob.cz.transpose() * &prob.q * &prob.cz), &prob.r).unwrap();
        let _ = kq;
        for (nc, terminal) in [(30, None), (30, Some(pq.clone())), (12, Some(pq))] {
            prob.nc = nc;
            prob.terminal = terminal;
            let model = DiscreteModel {
                e: DVector::from_vec(vec![0.0, 0.001, 0.0, -0.002]),
                ..DiscreteModel::linear(a.clone(), b.clone())
            };
            let make = |form, dense_solver| {
                let mut p = prob.clone();
                p.formulation = form;
                LinearMpc::new(
                    p,
                    model.clone(),
                    QpSettings {
                        dense_solver,
                        tol_gap_abs: 1e-10,
                        tol_gap_rel: 1e-10,
                        tol_feas: 1e-10,
                        ..Default::default()
                    },
                )
                .unwrap()
            };
            let mut ipm = make(Formulation::Prestabilised, DenseSolver::InteriorPoint);
            let mut cla = make(Formulation::Prestabilised, DenseSolver::Clarabel);
            let mut sparse = make(Formulation::Sparse, DenseSolver::InteriorPoint);
            let mut solved = 0;
            // With Nc = 12, 18 held moves run open loop on this unstable plant: the objective is
            // flat along some plans (they differ by up to 4e-4 between all three solvers at the
            // same objective to 1e-8); only the objective and the first move are compared.
            let tol_u = if nc < 30 { 1e-4 } else { 1e-6 };
            for i in 0..12 {
                let s = i as f64;
                let x0 = DVector::from_vec(vec![
                    0.8 * (s * 0.7).sin(),
                    0.3 * (s * 1.3).cos(),
                    0.12 * (s * 0.4).sin(),
                    0.2 * (s * 2.1).cos(),
                ]);
                let z_ref: Vec<DVector<f64>> = (0..30)
                    .map(|k| DVector::from_vec(vec![(0.1 * (k as f64 + s)).sin(), 0.0]))
                    .collect();
                let z_off = DVector::from_vec(vec![0.01, -0.005]);
                let (x_target, u_target) = ipm.target(&z_ref[29], &z_off, &DVector::zeros(4));
                let inp = MpcInput {
                    x0,
                    u_prev: DVector::from_element(1, 0.3 * (s * 0.9).sin()),
                    z_ref,
                    z_off,
                    soft_off: DVector::from_element(1, 0.002),
                    x_target,
                    u_target,
                };
                let p0 = ipm.solve(&inp).unwrap();
                let p1 = cla.solve(&inp).unwrap();
                let p2 = sparse.solve(&inp).unwrap();
                // Some states drop the pole (slack ~ 90 rad): round-off stops the interior
                // point at Clarabel's reduced tolerances there.
                assert!(p0.status.is_ok(), "nc {nc} case {i}: {:?}", p0.status);
                solved += usize::from(p0.status == QpStatus::Solved);
                assert_eq!(p0.solver, "interior_point");
                assert!(p1.status.is_ok() && p2.status.is_ok());
                assert!(
                    (p0.objective - p1.objective).abs() <= 1e-8 * (1.0 + p1.objective.abs()),
                    "nc {nc} case {i}: objective {} vs {}",
                    p0.objective,
                    p1.objective
                );
                for k in 0..if nc < 30 { 1 } else { 30 } {
                    let (u0, u1, u2) = (p0.u[k][0], p1.u[k][0], p2.u[k][0]);
                    assert!(
                        (u0 - u1).abs() < tol_u && (u0 - u2).abs() < tol_u,
                        "nc {nc} case {i} k {k}: {u0} {u1} {u2}"
                    );
                }
                assert!(p0.u.iter().all(|u| (-1.5..=1.5).contains(&u[0])));
                assert!((p0.slack_max - p2.slack_max).abs() < tol_u * (1.0 + p2.slack_max));
            }
            assert!(solved >= 10, "nc {nc}: {solved} of 12 solved to tolerance");
            assert_eq!(ipm.dense_fallbacks(), 0);
            assert_eq!(ipm.matrix_builds(), 1);
        }
    }

    #[test]
    fn unconverged_dense_solves_fall_back_to_clarabel_and_say_so() {
        let (a, b) = paper000_discrete(0.05);
        let mut prob = MpcProblem::unconstrained(
            30,
            DMatrix::identity(4, 4),
            DMatrix::identity(4, 4),
            DMatrix::identity(1, 1) * 0.1,
        );
        prob.formulation = Formulation::Prestabilised;
        prob.u_min[0] = -1.5;
        prob.u_max[0] = 1.5;
        let settings = QpSettings {
            max_iter: 3,
            ..Default::default()
        };
        let mut mpc = LinearMpc::new(
            prob.clone(),
            DiscreteModel::linear(a.clone(), b.clone()),
            settings,
        )
        .unwrap();
        let plan = mpc
            .solve(&input(DVector::from_vec(vec![1.0, 0.0, 0.1, 0.0]), 30, 4))
            .unwrap();
        assert_eq!(plan.status, QpStatus::MaxIterations);
        assert_eq!(plan.solver, "clarabel");
        assert_eq!(mpc.dense_fallbacks(), 1);
        // Infeasible rows are final: no Clarabel retry.
        prob.du_min[0] = 0.1;
        prob.du_max[0] = 0.5;
        let mut mpc =
            LinearMpc::new(prob, DiscreteModel::linear(a, b), QpSettings::default()).unwrap();
        let plan = mpc
            .solve(&input(DVector::from_vec(vec![0.0, 0.0, 0.01, 0.0]), 30, 4))
            .unwrap();
        assert_eq!(plan.status, QpStatus::PrimalInfeasible);
        assert_eq!(plan.solver, "interior_point");
        assert_eq!(mpc.dense_fallbacks(), 0);
    }
}

//! Linear MPC: a horizon problem ([`crate::horizon`]) on a fixed or replaced model, its QP posed
//! sparse or condensed and solved by the dense interior point or Clarabel, the model-dependent
//! matrices cached between solves.

use super::basis::MoveBasis;
use crate::horizon::condensed::{build_condensed, refresh_condensed, Condensed, Row};
use crate::horizon::kernels::gemv_cm;
use crate::horizon::sparse::assemble_sparse;
use crate::horizon::{DiscreteModel, Formulation, MpcInput, MpcProblem, StageModels};
use crate::solve::active_set::{self, ActiveSet};
use crate::solve::box_lq::BoxLq;
use crate::solve::dense_qp::{DenseQp, DenseQpSolver};
use crate::solve::pinv::pseudo_inverse;
use crate::solve::qp::{DenseSolver, Qp, QpSettings, QpSolution, QpSolver, QpStatus};
use crate::ControlError;
use nalgebra::{DMatrix, DVector};
use std::sync::OnceLock;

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
    /// Which solver produced the status: `"clarabel"`, `"interior_point"` or `"active_set"` (a
    /// dense solve that fell back reports the solver that gave the answer).
    pub solver: &'static str,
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
    models: StageModels,
    qp: QpSolver,
    dense_solver: DenseQpSolver,
    /// The steady-target pseudo-inverse of the first model, computed at the first
    /// [`Self::target`] after a model change (a per-stage model along a reference never needs it).
    target_pinv: OnceLock<DMatrix<f64>>,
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
    /// The active-set workspace and the factor of the condensed Hessian (`None` until first
    /// built); `aset_tried` once factored for the current matrices, `aset_ok` when that
    /// factorisation succeeded (positive definite).
    aset: Option<ActiveSet>,
    aset_tried: bool,
    aset_ok: bool,
    aset_fallbacks: u64,
    /// A basis for the moves of the condensed QP ([`MoveBasis`]), and whether its reduced QP
    /// belongs to the current condensed matrices.
    basis: Option<MoveBasis>,
    basis_current: bool,
    /// `qp.dense_solver = "riccati"`: the sparse form's workspace (warm start kept) and how
    /// many solves fell back to the condensed path.
    lq: Option<BoxLq>,
    riccati_fallbacks: u64,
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
            target_pinv: OnceLock::new(),
            prob,
            models: StageModels::Constant(model),
            condensed: None,
            spare: None,
            weight_x,
            cqt,
            last_qp: None,
            matrices_current: false,
            dense_fallbacks: 0,
            matrix_builds: 0,
            aset: None,
            aset_tried: false,
            aset_ok: false,
            aset_fallbacks: 0,
            basis: None,
            basis_current: false,
            lq: None,
            riccati_fallbacks: 0,
        })
    }

    /// Solves the condensed QP in the coefficients of `basis` (built for this problem's `Nc`
    /// and inputs) instead of the moves; `None` for one variable per move.
    pub fn set_basis(&mut self, basis: Option<MoveBasis>) {
        self.basis = basis;
        self.retire_condensed();
    }

    /// Variables of the QP's moves: `Nc nu`, or the basis's size.
    pub fn move_variables(&self) -> usize {
        match &self.basis {
            Some(b) => b.size(),
            None => self.prob.nc * self.prob.nu(),
        }
    }

    /// The problem structure.
    pub fn problem(&self) -> &MpcProblem {
        &self.prob
    }

    /// The current model (the first stage's with per-stage models).
    pub fn model(&self) -> &DiscreteModel {
        self.models.first()
    }

    /// The models of the horizon.
    pub fn stage_models(&self) -> &StageModels {
        &self.models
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
        self.set_stage_models(StageModels::Constant(model))
    }

    /// Replaces the models of the horizon: one for all samples or `A_k, B_k, e_k` per sample
    /// (a linear time-varying prediction, `Np` models). The steady-state target
    /// ([`Self::target`]) and the prestabilising gain use the first. The caches are rebuilt when
    /// an `A_k` or `B_k` changes.
    pub fn set_stage_models(&mut self, models: StageModels) -> Result<(), ControlError> {
        models.check(self.prob.np, self.prob.nx(), self.prob.nu())?;
        let matrices_moved = match (&models, &self.models) {
            (StageModels::Constant(m), StageModels::Constant(o)) => m.a != o.a || m.b != o.b,
            (StageModels::PerStage(ms), StageModels::PerStage(os)) => {
                ms.iter().zip(os).any(|(m, o)| m.a != o.a || m.b != o.b)
            }
            _ => true,
        };
        if matrices_moved {
            let first = models.first();
            let cur = self.models.first();
            if first.a != cur.a || first.b != cur.b {
                self.target_pinv = OnceLock::new();
            }
            self.retire_condensed();
            self.matrices_current = false;
        }
        self.models = models;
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

    /// How many active-set solves (`qp.dense_solver = "active_set"`) went to the interior point
    /// (Hessian not positive definite, or the method failed).
    pub fn active_set_fallbacks(&self) -> u64 {
        self.aset_fallbacks
    }

    /// How many solves on `qp.dense_solver = "riccati"` failed on the Riccati path and were
    /// condensed instead (problems it does not fit are not counted).
    pub fn riccati_fallbacks(&self) -> u64 {
        self.riccati_fallbacks
    }

    /// Marks the condensed QP stale, keeping its buffers for the next build.
    fn retire_condensed(&mut self) {
        self.aset_tried = false;
        self.basis_current = false;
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
            .copy_from(&(-(&self.models.first().e + w) * TARGET_DYN_WEIGHT));
        rhs.rows_mut(nx, self.prob.nz()).copy_from(&(r - z_off));
        let pinv = self
            .target_pinv
            .get_or_init(|| target_pinv(&self.prob, self.models.first()));
        let sol = pinv * rhs;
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
            && inp.u_target.len() == nu
            && (inp.u_ref.is_empty()
                || (inp.u_ref.len() == np && inp.u_ref.iter().all(|u| u.len() == nu)));
        if !ok {
            return Err(ControlError::Dimension(
                "mpc input sizes do not match the problem".into(),
            ));
        }
        match self.prob.formulation {
            Formulation::Sparse => Ok(self.solve_sparse(inp)),
            Formulation::Condensed | Formulation::Prestabilised => {
                if self.qp.settings().dense_solver == DenseSolver::Riccati
                    && self.basis.is_none()
                    && riccati_path::fits(&self.prob)
                {
                    if let Some(plan) = self.solve_riccati(inp) {
                        return Ok(plan);
                    }
                    self.riccati_fallbacks += 1;
                }
                Ok(self.solve_condensed(inp))
            }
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
        let builder = assemble_sparse(
            &self.prob,
            &self.models,
            &self.weight_x,
            &self.cqt,
            inp,
            values_only,
        );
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
            build_condensed(&mut c, &self.prob, &self.models, &self.weight_x, prestab);
            self.condensed = Some(c);
            self.matrix_builds += 1;
        }
        let Some(c) = self.condensed.as_mut() else {
            unreachable!("built above")
        };
        refresh_condensed(c, &self.prob, &self.models, &self.cqt, inp);
        let qp = match self.basis.as_mut() {
            Some(b) => {
                if !self.basis_current {
                    b.rebuild(&c.qp);
                    self.basis_current = true;
                }
                b.reduce(&c.qp, &inp.u_prev)
            }
            None => &c.qp,
        };
        let mut via_active_set = None;
        if matches!(
            self.qp.settings().dense_solver,
            DenseSolver::ActiveSet | DenseSolver::Riccati
        ) {
            if !self.aset_tried {
                self.aset_ok = match self.aset.as_mut() {
                    Some(a) => a.refactor(&qp.h),
                    None => {
                        self.aset = ActiveSet::new(&qp.h);
                        self.aset.is_some()
                    }
                };
                self.aset_tried = true;
            }
            if let Some(a) = self.aset.as_mut().filter(|_| self.aset_ok) {
                let cap = self.qp.settings().max_iter;
                via_active_set = active_set::solve_dense(a, qp, cap).ok();
                // Warm start: the next solve tries this working set shifted by one sample.
                let shifted = shifted_sides(&c.rows, a.active_sides());
                a.set_preferred(&shifted);
            }
            if via_active_set.is_none() {
                self.aset_fallbacks += 1;
            }
        }
        let (mut sol, solver) = match via_active_set {
            Some(sol) => (sol, "active_set"),
            None => solve_dense_qp(
                qp,
                &mut self.dense_solver,
                &mut self.qp,
                &mut self.last_qp,
                &mut self.dense_fallbacks,
            ),
        };
        if let Some(b) = &self.basis {
            if sol.status.is_ok() {
                sol.x = b.expand(&sol.x, &inp.u_prev);
            }
        }
        let (fx, fu) = (&c.fx, &c.fu);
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
}

/// The working set of a condensed QP moved one sample on (the rows of move `j` or sample `t`
/// to those of `j - 1`, `t - 1`; rows of the first move or sample are dropped): the guess of
/// the next solve's working set when the horizon recedes.
fn shifted_sides(rows: &[Row], active: &[(usize, f64)]) -> Vec<(usize, f64)> {
    let earlier = |row: Row| match row {
        Row::U(j, i) if j > 0 => Some(Row::U(j - 1, i)),
        Row::Du(j, i) if j > 0 => Some(Row::Du(j - 1, i)),
        Row::SoftHi(t, s) if t > 1 => Some(Row::SoftHi(t - 1, s)),
        Row::SoftLo(t, s) if t > 1 => Some(Row::SoftLo(t - 1, s)),
        _ => None,
    };
    active
        .iter()
        .filter_map(|&(r, sign)| {
            let want = earlier(*rows.get(r)?)?;
            let to = rows.iter().position(|&row| row == want)?;
            Some((to, sign))
        })
        .collect()
}

/// A dense QP by the interior point (Clarabel when it ends unconverged, counted in
/// `fallbacks`) or by Clarabel, per the settings; the solution and the solver's name. The
/// sparse form handed to Clarabel is kept in `last`.
fn solve_dense_qp(
    dense: &DenseQp,
    ipm: &mut DenseQpSolver,
    qp: &mut QpSolver,
    last: &mut Option<Qp>,
    fallbacks: &mut u64,
) -> (QpSolution, &'static str) {
    let only_clarabel = qp.settings().dense_solver == DenseSolver::Clarabel;
    let mut clarabel = || {
        let sparse = dense.to_sparse();
        let sol = qp.solve(&sparse);
        *last = Some(sparse);
        (sol, "clarabel")
    };
    if only_clarabel {
        return clarabel();
    }
    let sol = ipm.solve(dense);
    if matches!(sol.status, QpStatus::MaxIterations | QpStatus::Failed(_)) {
        *fallbacks += 1;
        clarabel()
    } else {
        (sol, "interior_point")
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
    let first =
        pseudo_inverse(&mt, 1e-9, f64::EPSILON).unwrap_or_else(|| DMatrix::zeros(nx + nu, nx + nz));
    let r1 = residual(&first);
    if r1 <= 1e-10 {
        return first;
    }
    match pseudo_inverse(&mt, 1e-9, 1e-12) {
        Some(second) if residual(&second) < r1 => second,
        _ => first,
    }
}

mod riccati_path;

#[cfg(test)]
mod tests;

#[cfg(test)]
mod stage_tests;

#[cfg(test)]
mod solver_tests;

#[cfg(test)]
mod riccati_tests;

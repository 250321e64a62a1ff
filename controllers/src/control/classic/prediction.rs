//! The mechanism the predictive controllers share: the dynamic matrix `G`, the free response,
//! and the choice of the moves (the gain row, or the QP under constraints).
//!
//! Predictions over `j = N1 ..= N2` for every output are `y^ = G x + f`: `x` the decision
//! variables (the moves `Delta u_l(t+m)`, `m < Nu`, of every input; for MAC the inputs
//! themselves), `f` the free response. Rows are ordered output by output
//! (`i (N2 - N1 + 1) + j - N1`), columns input by input (`l Nu + m`); `G[(i, j), (l, m)] = s_il(j - m)`
//! with `s` the step response (impulse response for MAC), zero for `j <= m`.
//!
//! The cost `|G x + f - w|^2_Q + x' Lambda x` (`Q` per output, `Lambda` per input) is minimised by
//! `x = (G'QG + Lambda)^-1 G'Q (w - f)` without constraints; its first move of each input is the
//! gain row `K` (`K = first row of (G'G + lambda I)^-1 G'` for one output and unit weights).
//! Constraints (`|Delta u| <= du_max`, `u_lo <= u(t-1) + sum Delta u <= u_hi`, `y_lo <= G x + f <= y_hi`)
//! go to the dense interior-point QP ([`crate::solve::dense_qp`]) with the Hessian `2 (G'QG + Lambda)`
//! fixed and only the linear term and the row bounds updated per step.
//!
//! Where the free response is a fixed linear map of the controller's history, `f = Phi h`
//! (DMC: measured output and past moves; GPC: filtered outputs and moves; MAC: filtered
//! disturbance and past inputs), the unconstrained first move is the dot products
//! `K w - (K Phi) h` with `K Phi` precomputed.

use super::settings::{Bounds, QpMethod, Wiring};
use crate::solve::active_set::ActiveSet;
use crate::solve::dense_qp::{DenseQp, DenseQpSolver};
use crate::solve::qp::QpSettings;
use crate::{ControlError, SolveStatus};
use nalgebra::{DMatrix, DVector};

/// Costing and control horizons: outputs costed at `t + N1 ..= t + N2`, `Nu` free moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Horizon {
    /// First costed sample `N1 >= 1`.
    pub n1: usize,
    /// Last costed sample `N2 >= N1`.
    pub n2: usize,
    /// Free moves `1 <= Nu <= N2`.
    pub nu: usize,
}

impl Horizon {
    /// Checks `1 <= N1 <= N2` and `1 <= Nu <= N2`; errors name `prefix.n1`, `.n2`, `.nu`.
    pub fn new(n1: usize, n2: usize, nu: usize, prefix: &str) -> Result<Self, ControlError> {
        if n1 < 1 {
            return Err(ControlError::Config(format!(
                "{prefix}.n1: must be >= 1, got {n1}"
            )));
        }
        if n1 > n2 {
            return Err(ControlError::Config(format!(
                "{prefix}.n1: N1 = {n1} is beyond N2 = {n2} (need N1 <= N2)"
            )));
        }
        if nu < 1 {
            return Err(ControlError::Config(format!(
                "{prefix}.nu: must be >= 1, got {nu}"
            )));
        }
        crate::horizon::check_length(&format!("{prefix}.n2: N2"), n2)?;
        if nu > n2 {
            return Err(ControlError::Config(format!(
                "{prefix}.nu: Nu = {nu} exceeds N2 = {n2} (moves after the last costed sample have no effect; need Nu <= N2)"
            )));
        }
        Ok(Horizon { n1, n2, nu })
    }

    /// Costed samples per output, `N2 - N1 + 1`.
    pub fn rows(&self) -> usize {
        self.n2 - self.n1 + 1
    }
}

/// Sizes of the prediction: outputs, inputs and the horizon.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Outputs.
    pub outputs: usize,
    /// Inputs.
    pub inputs: usize,
    /// Horizons.
    pub horizon: Horizon,
}

impl Layout {
    /// Rows of `G` (outputs times costed samples).
    pub fn rows(&self) -> usize {
        self.outputs * self.horizon.rows()
    }

    /// Columns of `G` (inputs times moves).
    pub fn cols(&self) -> usize {
        self.inputs * self.horizon.nu
    }

    /// Row of output `i` at sample `t + j`.
    #[inline]
    pub fn row(&self, i: usize, j: usize) -> usize {
        i * self.horizon.rows() + j - self.horizon.n1
    }

    /// Column of input `l`'s move `m`.
    #[inline]
    pub fn col(&self, l: usize, m: usize) -> usize {
        l * self.horizon.nu + m
    }
}

/// `G` from a response `s(i, l, k)` (`k >= 1` samples after the move): `G[(i, j), (l, m)] =
/// s(i, l, j - m)` for `j > m`, else 0.
pub fn dynamic_matrix(layout: &Layout, s: impl Fn(usize, usize, usize) -> f64) -> DMatrix<f64> {
    let h = layout.horizon;
    let mut g = DMatrix::zeros(layout.rows(), layout.cols());
    for i in 0..layout.outputs {
        for j in h.n1..=h.n2 {
            for l in 0..layout.inputs {
                for m in 0..h.nu.min(j) {
                    g[(layout.row(i, j), layout.col(l, m))] = s(i, l, j - m);
                }
            }
        }
    }
    g
}

#[derive(Debug, Clone, Copy)]
enum RowKind {
    /// Move of input `l` (fixed sides).
    Move,
    /// Absolute input `l`: `u(t-1) + cumulative moves`.
    Input(usize),
    /// Output row `r` of `G`, output `i`.
    Output(usize, usize),
}

#[derive(Debug, Clone)]
struct Constrained {
    qp: DenseQp,
    solver: DenseQpSolver,
    kinds: Vec<RowKind>,
    bounds: Bounds,
    /// `2 G'Q` (cols x rows).
    gtq2: DMatrix<f64>,
    e: DVector<f64>,
    /// The unconstrained minimiser and its constraint rows.
    x: DVector<f64>,
    gx: DVector<f64>,
    /// Solves skipped because the unconstrained minimiser was feasible.
    skipped: u64,
    /// The active-set solver (when chosen) and its failures (then solved by the interior point).
    aset: Option<ActiveSet>,
    aset_failures: u64,
}

/// The least-squares move problem of a predictive controller, set up once per model.
#[derive(Debug, Clone)]
pub struct MoveOptimizer {
    layout: Layout,
    g: DMatrix<f64>,
    q_rows: Vec<f64>,
    lambda_cols: Vec<f64>,
    plan_gain: DMatrix<f64>,
    gain: DMatrix<f64>,
    constrained: Option<Box<Constrained>>,
}

impl MoveOptimizer {
    /// Sets up `(G'QG + Lambda)^-1 G'Q` for output weights `q` (one per output) and move weights
    /// `lambda` (one per input). Fails (naming `prefix.lambda`) when `G'QG + Lambda` is singular,
    /// e.g. `lambda = 0` with moves that no costed output sees.
    pub fn new(
        layout: Layout,
        g: DMatrix<f64>,
        q: &[f64],
        lambda: &[f64],
        prefix: &str,
    ) -> Result<Self, ControlError> {
        let (rows, cols) = (layout.rows(), layout.cols());
        if g.shape() != (rows, cols) || q.len() != layout.outputs || lambda.len() != layout.inputs {
            return Err(ControlError::Dimension(format!(
                "{prefix}: G {:?} for {rows} x {cols}, {} output weights, {} move weights",
                g.shape(),
                q.len(),
                lambda.len()
            )));
        }
        let nrow = layout.horizon.rows();
        let q_rows: Vec<f64> = (0..rows).map(|r| q[r / nrow]).collect();
        let lambda_cols: Vec<f64> = (0..cols).map(|c| lambda[c / layout.horizon.nu]).collect();
        let mut gtq = g.transpose();
        for (c, qr) in q_rows.iter().enumerate() {
            gtq.column_mut(c).scale_mut(*qr);
        }
        let mut m = &gtq * &g;
        for (c, lc) in lambda_cols.iter().enumerate() {
            m[(c, c)] += lc;
        }
        let chol = m.cholesky().ok_or_else(|| {
            ControlError::Config(format!(
                "{prefix}.lambda: G'QG + lambda I is singular (lambda = {lambda:?}); with lambda = 0 every move must reach a costed output (check N1, N2, Nu against the delay)"
            ))
        })?;
        let plan_gain = chol.solve(&gtq);
        if plan_gain.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Config(format!(
                "{prefix}.lambda: the gain is not finite (G'QG + lambda I is numerically singular)"
            )));
        }
        let gain = DMatrix::from_fn(layout.inputs, rows, |l, r| plan_gain[(layout.col(l, 0), r)]);
        Ok(MoveOptimizer {
            layout,
            g,
            q_rows,
            lambda_cols,
            plan_gain,
            gain,
            constrained: None,
        })
    }

    /// Poses the constrained problem: from now on [`MoveOptimizer::solve`] is the QP, solved by
    /// `method`.
    pub fn constrain(
        &mut self,
        bounds: Bounds,
        qp: &QpSettings,
        method: QpMethod,
    ) -> Result<(), ControlError> {
        let lay = self.layout;
        let (rows, cols, nu) = (lay.rows(), lay.cols(), lay.horizon.nu);
        if bounds.du.len() != lay.inputs
            || bounds.u_lo.len() != lay.inputs
            || bounds.u_hi.len() != lay.inputs
            || bounds.y_lo.len() != lay.outputs
            || bounds.y_hi.len() != lay.outputs
        {
            return Err(ControlError::Dimension(
                "constraint bounds: one per input and per output".into(),
            ));
        }
        type Row = (Vec<(usize, f64)>, f64, f64);
        let mut kinds = Vec::new();
        let mut grows: Vec<Row> = Vec::new();
        for l in 0..lay.inputs {
            if bounds.du[l].is_finite() {
                for m in 0..nu {
                    kinds.push(RowKind::Move);
                    grows.push((vec![(lay.col(l, m), 1.0)], -bounds.du[l], bounds.du[l]));
                }
            }
        }
        for l in 0..lay.inputs {
            if bounds.u_lo[l].is_finite() || bounds.u_hi[l].is_finite() {
                for m in 0..nu {
                    kinds.push(RowKind::Input(l));
                    grows.push((
                        (0..=m).map(|k| (lay.col(l, k), 1.0)).collect(),
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                    ));
                }
            }
        }
        let nrow = lay.horizon.rows();
        for i in 0..lay.outputs {
            if bounds.y_lo[i].is_finite() || bounds.y_hi[i].is_finite() {
                for r in i * nrow..(i + 1) * nrow {
                    kinds.push(RowKind::Output(r, i));
                    grows.push((
                        (0..cols).map(|c| (c, self.g[(r, c)])).collect(),
                        f64::NEG_INFINITY,
                        f64::INFINITY,
                    ));
                }
            }
        }
        let mut dqp = DenseQp::zeros(cols, grows.len());
        for (r, (row, lo, hi)) in grows.into_iter().enumerate() {
            for (c, v) in row {
                dqp.g[(r, c)] = v;
            }
            dqp.lo[r] = lo;
            dqp.hi[r] = hi;
        }
        // H = 2 (G'QG + Lambda), c = -2 G'Q (w - f).
        let mut gtq2 = self.g.transpose();
        for (c, qr) in self.q_rows.iter().enumerate() {
            gtq2.column_mut(c).scale_mut(2.0 * qr);
        }
        dqp.h = &gtq2 * &self.g;
        for (c, lc) in self.lambda_cols.iter().enumerate() {
            dqp.h[(c, c)] += 2.0 * lc;
        }
        let solver = DenseQpSolver::new(qp.clone())?;
        let m = dqp.g.nrows();
        let aset = match method {
            QpMethod::ActiveSet => Some(ActiveSet::new(&dqp.h).ok_or_else(|| {
                ControlError::Config("qp_method: the Hessian is not positive definite".into())
            })?),
            QpMethod::InteriorPoint => None,
        };
        self.constrained = Some(Box::new(Constrained {
            qp: dqp,
            solver,
            kinds,
            bounds,
            gtq2,
            e: DVector::zeros(rows),
            x: DVector::zeros(cols),
            gx: DVector::zeros(m),
            skipped: 0,
            aset,
            aset_failures: 0,
        }));
        Ok(())
    }

    /// Sizes.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The dynamic matrix `G`.
    pub fn g(&self) -> &DMatrix<f64> {
        &self.g
    }

    /// `(G'QG + Lambda)^-1 G'Q` (cols x rows): all planned moves from `w - f`.
    pub fn plan_gain(&self) -> &DMatrix<f64> {
        &self.plan_gain
    }

    /// The gain rows (inputs x rows): the first move of each input from `w - f`.
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    /// Whether the moves come from the QP.
    pub fn is_constrained(&self) -> bool {
        self.constrained.is_some()
    }

    /// Rows of the QP (0 when unconstrained).
    pub fn qp_rows(&self) -> usize {
        self.constrained.as_ref().map_or(0, |c| c.qp.g.nrows())
    }

    /// Constrained steps whose unconstrained minimiser was feasible (no QP solved).
    pub fn qp_skipped(&self) -> u64 {
        self.constrained.as_ref().map_or(0, |c| c.skipped)
    }

    /// Active-set solves that failed and went to the interior point.
    pub fn active_set_failures(&self) -> u64 {
        self.constrained.as_ref().map_or(0, |c| c.aset_failures)
    }

    /// The constrained moves for free response `f`, reference `w` and last applied input
    /// `u_prev` (deviation): the plan and the solver's iterations (active-set changes or
    /// interior-point iterations), or the reason it failed.
    /// When the unconstrained minimiser meets every row it is the QP's solution (the problem is
    /// strictly convex) and is returned without a solve (0 iterations).
    pub fn solve(
        &mut self,
        f: &DVector<f64>,
        w: &DVector<f64>,
        u_prev: &[f64],
    ) -> Result<(DVector<f64>, u32), String> {
        let Some(c) = self.constrained.as_deref_mut() else {
            return Err("no constraints posed".into());
        };
        c.e.copy_from(w);
        c.e -= f;
        c.qp.c.gemv(-1.0, &c.gtq2, &c.e, 0.0);
        for (r, kind) in c.kinds.iter().enumerate() {
            match *kind {
                RowKind::Move => {}
                RowKind::Input(l) => {
                    c.qp.lo[r] = c.bounds.u_lo[l] - u_prev[l];
                    c.qp.hi[r] = c.bounds.u_hi[l] - u_prev[l];
                }
                RowKind::Output(row, i) => {
                    c.qp.lo[r] = c.bounds.y_lo[i] - f[row];
                    c.qp.hi[r] = c.bounds.y_hi[i] - f[row];
                }
            }
        }
        c.x.gemv(1.0, &self.plan_gain, &c.e, 0.0);
        c.gx.gemv(1.0, &c.qp.g, &c.x, 0.0);
        let feasible =
            c.gx.iter()
                .zip(c.qp.lo.iter().zip(c.qp.hi.iter()))
                .all(|(v, (lo, hi))| *v >= *lo && *v <= *hi);
        if feasible && c.x.iter().all(|v| v.is_finite()) {
            c.skipped += 1;
            return Ok((c.x.clone(), 0));
        }
        if let Some(aset) = c.aset.as_mut() {
            let mut x = c.x.clone();
            let limit = 10 * (c.qp.g.nrows() + x.len()) as u32;
            match aset.solve(&c.qp.g, &c.qp.lo, &c.qp.hi, &mut x, limit) {
                Ok(changes) if x.iter().all(|v| v.is_finite()) => return Ok((x, changes)),
                _ => c.aset_failures += 1,
            }
        }
        let sol = c.solver.solve(&c.qp);
        if sol.status.is_ok() && sol.x.iter().all(|v| v.is_finite()) {
            Ok((DVector::from_vec(sol.x), sol.iterations))
        } else {
            Err(sol.status.describe())
        }
    }
}

/// How a step's free response is given to [`Core::moves`].
pub(crate) enum Free<'a> {
    /// `f = phi h`, with `gain_phi = K phi` precomputed.
    Map {
        phi: &'a DMatrix<f64>,
        gain_phi: &'a DMatrix<f64>,
        h: &'a DVector<f64>,
    },
    /// Already in [`Core::f`].
    Given,
}

/// The moves of one step.
pub(crate) struct Moves {
    /// First move (or input, for MAC) of each input.
    pub first: Vec<f64>,
    /// All planned decision variables, when computed.
    pub plan: Option<DVector<f64>>,
    /// Solver outcome.
    pub status: SolveStatus,
    /// Solver iterations.
    pub iterations: u32,
}

/// The per-step part every predictive controller shares: reference and free-response buffers,
/// the optimiser, the failure count.
#[derive(Debug, Clone)]
pub(crate) struct Core {
    /// The move problem.
    pub opt: MoveOptimizer,
    /// Reference over the costed rows.
    pub w: DVector<f64>,
    /// Free response over the costed rows.
    pub f: DVector<f64>,
    /// Compute the plan and predictions for the diagnostics even when not needed.
    pub predictions: bool,
    /// Steps whose QP failed so far (the last input held).
    pub fallbacks: u64,
    /// Steps taken.
    pub steps: u64,
    e: DVector<f64>,
}

impl Core {
    pub fn new(opt: MoveOptimizer, predictions: bool) -> Self {
        let rows = opt.layout().rows();
        Core {
            opt,
            w: DVector::zeros(rows),
            f: DVector::zeros(rows),
            predictions,
            fallbacks: 0,
            steps: 0,
            e: DVector::zeros(rows),
        }
    }

    /// Chooses the moves for the reference in `self.w` and the free response `free`; a failed
    /// QP is a fallback (first moves zero: the last applied input held), counted.
    pub fn moves(&mut self, free: Free<'_>, u_prev: &[f64]) -> Moves {
        self.steps += 1;
        let lay = *self.opt.layout();
        let constrained = self.opt.is_constrained();
        if let Free::Map { phi, gain_phi, h } = free {
            if !constrained && !self.predictions {
                let g = self.opt.gain();
                let first = (0..lay.inputs)
                    .map(|l| g.row(l).tr_dot(&self.w) - gain_phi.row(l).tr_dot(h))
                    .collect();
                return Moves {
                    first,
                    plan: None,
                    status: SolveStatus::NotApplicable,
                    iterations: 0,
                };
            }
            self.f.gemv(1.0, phi, h, 0.0);
        }
        if constrained {
            return match self.opt.solve(&self.f, &self.w, u_prev) {
                Ok((plan, iterations)) => Moves {
                    first: (0..lay.inputs).map(|l| plan[lay.col(l, 0)]).collect(),
                    plan: Some(plan),
                    status: SolveStatus::Solved,
                    iterations,
                },
                Err(reason) => {
                    self.fallbacks += 1;
                    Moves {
                        first: vec![0.0; lay.inputs],
                        plan: None,
                        status: SolveStatus::Fallback(format!("{reason}; held the last input")),
                        iterations: 0,
                    }
                }
            };
        }
        self.e.copy_from(&self.w);
        self.e -= &self.f;
        if self.predictions {
            let plan = self.opt.plan_gain() * &self.e;
            Moves {
                first: (0..lay.inputs).map(|l| plan[lay.col(l, 0)]).collect(),
                plan: Some(plan),
                status: SolveStatus::NotApplicable,
                iterations: 0,
            }
        } else {
            let g = self.opt.gain();
            Moves {
                first: (0..lay.inputs).map(|l| g.row(l).tr_dot(&self.e)).collect(),
                plan: None,
                status: SolveStatus::NotApplicable,
                iterations: 0,
            }
        }
    }

    /// Planned efforts (moves accumulated from `u_prev`, clamped) and predicted outputs
    /// (`G plan + f`) for the diagnostics, when the plan is known. `f` must hold this step's
    /// free response (it does whenever a plan was computed).
    pub fn incremental_plan(
        &self,
        wiring: &Wiring,
        plan: &DVector<f64>,
        u_prev: &[f64],
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let lay = *self.opt.layout();
        let nu = lay.horizon.nu;
        let mut acc = DMatrix::zeros(lay.inputs, nu);
        for l in 0..lay.inputs {
            let mut u = u_prev[l];
            for m in 0..nu {
                u += plan[lay.col(l, m)];
                acc[(l, m)] = u;
            }
        }
        let y = self.opt.g() * plan + &self.f;
        let nrow = lay.horizon.rows();
        (
            wiring.plan_matrix(nu, |l, m| acc[(l, m)]),
            wiring.output_matrix(nrow, |i, c| y[i * nrow + c]),
        )
    }
}

/// Shifts a history block one sample back and puts `v` in front (`h[off]` the newest).
#[inline]
pub(crate) fn push_front(h: &mut [f64], v: f64) {
    if h.is_empty() {
        return;
    }
    h.copy_within(0..h.len() - 1, 1);
    h[0] = v;
}

/// Applies the first moves with anti-windup: `u = clamp(u_prev + du)`; `u_prev` becomes the
/// applied input and `applied` the applied moves.
#[inline]
pub(crate) fn apply_increments(
    wiring: &Wiring,
    first: &[f64],
    u_prev: &mut [f64],
    applied: &mut [f64],
) {
    for l in 0..first.len() {
        let u = wiring.clamp(l, u_prev[l] + first[l]);
        applied[l] = u - u_prev[l];
        u_prev[l] = u;
    }
}

impl Core {
    /// The incremental step DMC and GPC share: the moves for `free`, the first ones applied with
    /// anti-windup (`u_prev` becomes the applied input, `applied` the applied moves), and the
    /// step's diagnostics.
    pub fn step_incremental(
        &mut self,
        wiring: &Wiring,
        free: Free<'_>,
        u_prev: &mut [f64],
        applied: &mut [f64],
        t0: std::time::Instant,
    ) -> crate::Diagnostics {
        let moves = self.moves(free, u_prev);
        let u_before = u_prev.to_vec();
        apply_increments(wiring, &moves.first, u_prev, applied);
        self.diagnostics(wiring, moves, &u_before, t0)
    }

    /// The report rows of a controller with a move problem: its horizon, steps, fallbacks and
    /// the optimiser's counters.
    pub fn report(&self, horizon: Horizon) -> Vec<(String, f64)> {
        vec![
            ("n1".into(), horizon.n1 as f64),
            ("n2".into(), horizon.n2 as f64),
            ("nu".into(), horizon.nu as f64),
            ("steps".into(), self.steps as f64),
            ("fallback_steps".into(), self.fallbacks as f64),
            ("qp_skipped".into(), self.opt.qp_skipped() as f64),
            (
                "active_set_failures".into(),
                self.opt.active_set_failures() as f64,
            ),
        ]
    }

    /// The step's diagnostics for an incremental controller (moves from `u_before`).
    pub fn diagnostics(
        &self,
        wiring: &Wiring,
        moves: Moves,
        u_before: &[f64],
        t0: std::time::Instant,
    ) -> crate::Diagnostics {
        let mut diag = crate::Diagnostics {
            iterations: moves.iterations,
            status: match moves.status {
                SolveStatus::NotApplicable => SolveStatus::Solved,
                s => s,
            },
            ..Default::default()
        };
        if let Some(plan) = &moves.plan {
            let (u, y) = self.incremental_plan(wiring, plan, u_before);
            diag.planned_inputs = Some(u);
            diag.predicted = Some(y);
        }
        diag.extra = vec![("fallbacks", self.fallbacks as f64)];
        diag.solve_time = t0.elapsed();
        diag
    }
}

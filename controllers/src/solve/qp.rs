//! A small quadratic-programming layer over Clarabel.
//!
//! Problem: minimise `1/2 z' P z + q' z` subject to `A_eq z = b_eq` and `A_in z <= b_in`. It is
//! handed to Clarabel in its standard form `A z + s = b`, `s` in `{0}^{n_eq} x R+^{n_in}` (a
//! [`ZeroConeT`] block for the equalities, then a [`NonnegativeConeT`] block), with `P` as its upper
//! triangle in CSC. Clarabel runs with `verbose = false` and presolve off, so that a
//! [`QpSolver`] can keep its factorisation pattern and update `P`, `q`, `A`, `b` in place between
//! solves of a problem with the same sparsity (the MPC case). Rows with an infinite right-hand side
//! are never built (see [`QpBuilder::le`]).
//!
//! The outcome is a plain [`QpSolution`] whose [`QpStatus`] is checked by the caller every solve.

use crate::ControlError;
use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus, SupportedConeT, ZeroConeT,
};

/// Clarabel settings the layer exposes (all others are Clarabel's defaults of version 0.11, with
/// `verbose = false` and `presolve_enable = false`). Deserialises from a `[...qp]` table.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct QpSettings {
    /// Iteration limit (default 200).
    pub max_iter: u32,
    /// Wall-time limit per solve in seconds (default infinite).
    pub time_limit: f64,
    /// Absolute duality-gap tolerance (default 1e-8).
    pub tol_gap_abs: f64,
    /// Relative duality-gap tolerance (default 1e-8).
    pub tol_gap_rel: f64,
    /// Feasibility tolerance (default 1e-8).
    pub tol_feas: f64,
    /// Clarabel's iterative refinement of each KKT solve (default true). Off, a cart-pendulum
    /// solve (Np = 30) takes about 60 % of the time at the same answer to 1e-11.
    pub iterative_refinement: bool,
    /// Clarabel's Ruiz equilibration of the data (default true).
    pub equilibrate: bool,
    /// Solver of the dense QPs of the condensed formulations (default `active_set`, the
    /// fastest on the condensed MPC and NMPC problems measured in docs/performance.md). The
    /// sparse formulation always uses Clarabel.
    pub dense_solver: DenseSolver,
}

/// Which solver takes the dense QPs (condensed and prestabilised MPC formulations).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DenseSolver {
    /// The dense interior point of [`crate::solve::dense_qp`], same tolerances and iteration limit;
    /// when it ends on the iteration limit or a numerical failure the QP is solved again by
    /// Clarabel (infeasibility and the time limit are final).
    InteriorPoint,
    /// Clarabel on the dense problem (fixed pattern, data updated in place).
    Clarabel,
    /// The dual active set of [`crate::solve::active_set`] (Goldfarb and Idnani) from the
    /// unconstrained minimiser, exact to round-off; the factor of the Hessian is kept while the
    /// QP's matrices do not change (linear MPC on a fixed model). When the Hessian is not
    /// positive definite (slacks without a quadratic penalty) or the method fails, the QP goes
    /// to the interior point, as `interior_point` does.
    #[default]
    ActiveSet,
    /// For a linear MPC whose only hard constraints are input bounds (`nc = np`, no `R_du`, no
    /// rate bounds, no soft rows, no move basis): the horizon's sparse form by the Riccati
    /// active set of [`crate::solve::box_lq`], nothing condensed (the same optimum as the
    /// condensed QP). Other problems, a Riccati failure (a reduced Hessian not positive
    /// definite, the iteration cap) and the NMPC's QPs go to `active_set`.
    Riccati,
}

impl Default for QpSettings {
    fn default() -> Self {
        QpSettings {
            max_iter: 200,
            time_limit: f64::INFINITY,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            iterative_refinement: true,
            equilibrate: true,
            dense_solver: DenseSolver::ActiveSet,
        }
    }
}

impl QpSettings {
    /// Checks ranges.
    pub fn validate(&self) -> Result<(), ControlError> {
        if self.max_iter == 0 {
            return Err(ControlError::Config("qp.max_iter must be >= 1".into()));
        }
        if self.time_limit.is_nan() || self.time_limit <= 0.0 {
            return Err(ControlError::Config("qp.time_limit must be > 0".into()));
        }
        for (k, v) in [
            ("tol_gap_abs", self.tol_gap_abs),
            ("tol_gap_rel", self.tol_gap_rel),
            ("tol_feas", self.tol_feas),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(ControlError::Config(format!(
                    "qp.{k} must be finite and > 0"
                )));
            }
        }
        Ok(())
    }

    /// The Clarabel settings actually used.
    pub fn clarabel(&self) -> DefaultSettings<f64> {
        let mut s = DefaultSettingsBuilder::default()
            .build()
            .unwrap_or_default();
        s.verbose = false;
        s.presolve_enable = false;
        s.input_sparse_dropzeros = false;
        s.max_iter = self.max_iter;
        s.time_limit = self.time_limit;
        s.tol_gap_abs = self.tol_gap_abs;
        s.tol_gap_rel = self.tol_gap_rel;
        s.tol_feas = self.tol_feas;
        s.iterative_refinement_enable = self.iterative_refinement;
        s.equilibrate_enable = self.equilibrate;
        s
    }
}

/// How a solve ended (Clarabel's status, flattened).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum QpStatus {
    /// Solved to tolerance.
    Solved,
    /// Solved to Clarabel's reduced tolerances.
    AlmostSolved,
    /// The constraints cannot be met.
    PrimalInfeasible,
    /// The cost is unbounded below.
    DualInfeasible,
    /// Iteration limit reached.
    MaxIterations,
    /// Time limit reached.
    MaxTime,
    /// Numerical failure, insufficient progress, or any other Clarabel outcome.
    Failed(String),
    /// The problem could not be set up (bad dimensions or data).
    Setup(String),
}

impl QpStatus {
    /// Whether `x` is a usable minimiser.
    pub fn is_ok(&self) -> bool {
        matches!(self, QpStatus::Solved | QpStatus::AlmostSolved)
    }

    /// Short description for logs.
    pub fn describe(&self) -> String {
        match self {
            QpStatus::Solved => "solved".into(),
            QpStatus::AlmostSolved => "almost solved".into(),
            QpStatus::PrimalInfeasible => "primal infeasible".into(),
            QpStatus::DualInfeasible => "dual infeasible".into(),
            QpStatus::MaxIterations => "iteration limit".into(),
            QpStatus::MaxTime => "time limit".into(),
            QpStatus::Failed(s) => format!("solver failed: {s}"),
            QpStatus::Setup(s) => format!("setup failed: {s}"),
        }
    }

    fn from_clarabel(s: SolverStatus) -> Self {
        match s {
            SolverStatus::Solved => QpStatus::Solved,
            SolverStatus::AlmostSolved => QpStatus::AlmostSolved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::PrimalInfeasible
            }
            SolverStatus::DualInfeasible | SolverStatus::AlmostDualInfeasible => {
                QpStatus::DualInfeasible
            }
            SolverStatus::MaxIterations => QpStatus::MaxIterations,
            SolverStatus::MaxTime => QpStatus::MaxTime,
            other => QpStatus::Failed(format!("{other:?}")),
        }
    }
}

/// Result of one solve.
#[derive(Debug, Clone)]
pub struct QpSolution {
    /// Primal solution (meaningful when `status.is_ok()`).
    pub x: Vec<f64>,
    /// Multipliers of the rows, equalities first.
    pub z: Vec<f64>,
    /// Outcome.
    pub status: QpStatus,
    /// Objective `1/2 x'Px + q'x`.
    pub objective: f64,
    /// Interior-point iterations.
    pub iterations: u32,
    /// Clarabel's solve time (s).
    pub solve_time: f64,
}

impl QpSolution {
    /// A solution of `n` variables and `m` rows not computed yet (NaN entries).
    pub fn unsolved(n: usize, m: usize) -> Self {
        QpSolution {
            x: vec![f64::NAN; n],
            z: vec![f64::NAN; m],
            status: QpStatus::Solved,
            objective: f64::NAN,
            iterations: 0,
            solve_time: 0.0,
        }
    }
}

/// A QP in the layer's form: `P` upper triangle (n x n), rows `0..n_eq` of `A` equalities, the
/// rest `<=` inequalities.
#[derive(Debug, Clone)]
pub struct Qp {
    /// Upper triangle of the Hessian, CSC.
    pub p: CscMatrix<f64>,
    /// Linear cost.
    pub q: Vec<f64>,
    /// Constraint rows, CSC (equalities first).
    pub a: CscMatrix<f64>,
    /// Right-hand sides.
    pub b: Vec<f64>,
    /// Number of equality rows.
    pub n_eq: usize,
}

/// Assembles a [`Qp`] from entries; duplicates add up. Structural zeros are kept (so a pattern
/// stays fixed when values change).
#[derive(Debug, Clone)]
pub struct QpBuilder {
    n: usize,
    p: Vec<(usize, usize, f64)>,
    q: Vec<f64>,
    eq: Vec<(Vec<(usize, f64)>, f64)>,
    le: Vec<(Vec<(usize, f64)>, f64)>,
    values_only: bool,
}

impl QpBuilder {
    /// An empty problem in `n` variables.
    pub fn new(n: usize) -> Self {
        QpBuilder {
            n,
            p: Vec::new(),
            q: vec![0.0; n],
            eq: Vec::new(),
            le: Vec::new(),
            values_only: false,
        }
    }

    /// A builder that records only `q` and the right-hand sides (matrix entries are dropped);
    /// finish with [`Self::into_vectors`] to refresh a problem whose matrices are unchanged.
    pub fn vectors(n: usize) -> Self {
        QpBuilder {
            values_only: true,
            ..Self::new(n)
        }
    }

    /// Adds `v` to `P[i][j]` and `P[j][i]` (pass each off-diagonal pair once).
    pub fn hess(&mut self, i: usize, j: usize, v: f64) {
        if self.values_only {
            return;
        }
        let (r, c) = if i <= j { (i, j) } else { (j, i) };
        self.p.push((r, c, v));
    }

    /// Adds `v` to `q[i]`.
    pub fn lin(&mut self, i: usize, v: f64) {
        self.q[i] += v;
    }

    /// Equality row `sum a_j z_j = rhs`.
    pub fn eq(&mut self, row: Vec<(usize, f64)>, rhs: f64) {
        let row = if self.values_only { Vec::new() } else { row };
        self.eq.push((row, rhs));
    }

    /// Inequality row `sum a_j z_j <= rhs`; skipped when `rhs` is `+inf` (returns false).
    pub fn le(&mut self, row: Vec<(usize, f64)>, rhs: f64) -> bool {
        if rhs == f64::INFINITY {
            return false;
        }
        let row = if self.values_only { Vec::new() } else { row };
        self.le.push((row, rhs));
        true
    }

    /// `q` and `b` (equalities first), in the row order of [`Self::build`].
    pub fn into_vectors(self) -> (Vec<f64>, Vec<f64>) {
        let b = self.eq.iter().chain(&self.le).map(|r| r.1).collect();
        (self.q, b)
    }

    /// The assembled problem.
    pub fn build(self) -> Qp {
        let p = csc_from_triplets(self.n, self.n, self.p);
        let n_eq = self.eq.len();
        let mut trip = Vec::new();
        let mut b = Vec::with_capacity(n_eq + self.le.len());
        for (r, (row, rhs)) in self.eq.into_iter().chain(self.le).enumerate() {
            for (j, v) in row {
                trip.push((r, j, v));
            }
            b.push(rhs);
        }
        let a = csc_from_triplets(b.len(), self.n, trip);
        Qp {
            p,
            q: self.q,
            a,
            b,
            n_eq,
        }
    }
}

/// CSC from (row, col, value) entries, duplicates summed, explicit zeros kept.
pub fn csc_from_triplets(m: usize, n: usize, mut t: Vec<(usize, usize, f64)>) -> CscMatrix<f64> {
    t.sort_by_key(|e| (e.1, e.0));
    let mut colptr = vec![0usize; n + 1];
    let mut rowval = Vec::with_capacity(t.len());
    let mut nzval: Vec<f64> = Vec::with_capacity(t.len());
    let mut last: Option<(usize, usize)> = None;
    for (r, c, v) in t {
        if last == Some((r, c)) {
            *nzval.last_mut().expect("entry exists") += v;
            continue;
        }
        last = Some((r, c));
        rowval.push(r);
        nzval.push(v);
        colptr[c + 1] += 1;
    }
    for c in 0..n {
        colptr[c + 1] += colptr[c];
    }
    CscMatrix::new(m, n, colptr, rowval, nzval)
}

struct Pattern {
    p_col: Vec<usize>,
    p_row: Vec<usize>,
    a_col: Vec<usize>,
    a_row: Vec<usize>,
    n_eq: usize,
    p_val: Vec<f64>,
    a_val: Vec<f64>,
}

/// A Clarabel solver kept across solves: a problem with the sparsity pattern of the previous one
/// updates the data in place (no new symbolic factorisation); any other problem builds a new
/// solver.
pub struct QpSolver {
    settings: QpSettings,
    solver: Option<DefaultSolver<f64>>,
    pattern: Option<Pattern>,
    rebuilds: u64,
}

impl QpSolver {
    /// A solver with validated settings.
    pub fn new(settings: QpSettings) -> Result<Self, ControlError> {
        settings.validate()?;
        Ok(QpSolver {
            settings,
            solver: None,
            pattern: None,
            rebuilds: 0,
        })
    }

    /// The layer's settings.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// How many times a new Clarabel solver was set up.
    pub fn rebuilds(&self) -> u64 {
        self.rebuilds
    }

    /// Solves `qp`; never panics: bad data is reported as [`QpStatus::Setup`].
    pub fn solve(&mut self, qp: &Qp) -> QpSolution {
        let n = qp.p.n;
        let m = qp.b.len();
        let fail = |s: String| QpSolution {
            x: vec![f64::NAN; n],
            z: vec![f64::NAN; m],
            status: QpStatus::Setup(s),
            objective: f64::NAN,
            iterations: 0,
            solve_time: 0.0,
        };
        if qp.p.m != n || qp.q.len() != n || qp.a.n != n || qp.a.m != m || qp.n_eq > m {
            return fail(format!(
                "dimensions: P {}x{}, q {}, A {}x{}, b {}",
                qp.p.m,
                n,
                qp.q.len(),
                qp.a.m,
                qp.a.n,
                m
            ));
        }
        if qp
            .p
            .nzval
            .iter()
            .chain(&qp.q)
            .chain(&qp.a.nzval)
            .chain(&qp.b)
            .any(|v| !v.is_finite())
        {
            return fail("non-finite problem data".into());
        }
        let same = self.pattern.as_ref().is_some_and(|pt| {
            pt.n_eq == qp.n_eq
                && pt.p_col == qp.p.colptr
                && pt.p_row == qp.p.rowval
                && pt.a_col == qp.a.colptr
                && pt.a_row == qp.a.rowval
        });
        let mut updated = false;
        if same {
            if let (Some(solver), Some(pt)) = (self.solver.as_mut(), self.pattern.as_mut()) {
                let mut ok = true;
                if pt.p_val != qp.p.nzval {
                    ok &= solver.update_P(&qp.p.nzval).is_ok();
                    pt.p_val.clone_from(&qp.p.nzval);
                }
                if pt.a_val != qp.a.nzval {
                    ok &= solver.update_A(&qp.a.nzval).is_ok();
                    pt.a_val.clone_from(&qp.a.nzval);
                }
                ok &= solver.update_q(&qp.q).is_ok();
                ok &= solver.update_b(&qp.b).is_ok();
                updated = ok;
            }
        }
        if !updated {
            let mut cones: Vec<SupportedConeT<f64>> = Vec::with_capacity(2);
            if qp.n_eq > 0 {
                cones.push(ZeroConeT(qp.n_eq));
            }
            if m > qp.n_eq {
                cones.push(NonnegativeConeT(m - qp.n_eq));
            }
            match DefaultSolver::new(&qp.p, &qp.q, &qp.a, &qp.b, &cones, self.settings.clarabel()) {
                Ok(s) => {
                    self.solver = Some(s);
                    self.rebuilds += 1;
                    self.pattern = Some(Pattern {
                        p_col: qp.p.colptr.clone(),
                        p_row: qp.p.rowval.clone(),
                        a_col: qp.a.colptr.clone(),
                        a_row: qp.a.rowval.clone(),
                        n_eq: qp.n_eq,
                        p_val: qp.p.nzval.clone(),
                        a_val: qp.a.nzval.clone(),
                    });
                }
                Err(e) => {
                    self.solver = None;
                    self.pattern = None;
                    return fail(e.to_string());
                }
            }
        }
        let Some(solver) = self.solver.as_mut() else {
            return fail("no solver".into());
        };
        solver.solve();
        let s = &solver.solution;
        QpSolution {
            x: s.x.clone(),
            z: s.z.clone(),
            status: QpStatus::from_clarabel(s.status),
            objective: s.obj_val,
            iterations: s.iterations,
            solve_time: s.solve_time,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// min 1/2 (6 x^2 + 4 y^2) - x - 4 y  s.t.  x = 2 y... (Clarabel's example with x - 2y = 0,
    /// |x|, |y| <= 1): closed form on the line x = 2y: 1/2 (24 + 4) y^2 - 6 y -> y = 6/28.
    #[test]
    fn golden_tiny_qp() {
        let mut b = QpBuilder::new(2);
        b.hess(0, 0, 6.0);
        b.hess(1, 1, 4.0);
        b.lin(0, -1.0);
        b.lin(1, -4.0);
        b.eq(vec![(0, 1.0), (1, -2.0)], 0.0);
        b.le(vec![(0, 1.0)], 1.0);
        b.le(vec![(1, 1.0)], 1.0);
        b.le(vec![(0, -1.0)], 1.0);
        b.le(vec![(1, -1.0)], 1.0);
        assert!(!b.le(vec![(1, -1.0)], f64::INFINITY));
        let qp = b.build();
        let mut s = QpSolver::new(QpSettings::default()).unwrap();
        let sol = s.solve(&qp);
        assert_eq!(sol.status, QpStatus::Solved);
        let y = 6.0 / 28.0;
        assert!(
            (sol.x[0] - 2.0 * y).abs() < 1e-7 && (sol.x[1] - y).abs() < 1e-7,
            "{:?}",
            sol.x
        );
        assert!((sol.objective - (14.0 * y * y - 6.0 * y)).abs() < 1e-7);
        // An active bound: push the minimiser out to x = 1, y = 1/2 -> same pattern, in-place update.
        let mut qp2 = qp.clone();
        qp2.q = vec![-100.0, -100.0];
        let sol2 = s.solve(&qp2);
        assert_eq!(sol2.status, QpStatus::Solved);
        assert!(
            (sol2.x[0] - 1.0).abs() < 1e-7 && (sol2.x[1] - 0.5).abs() < 1e-7,
            "{:?}",
            sol2.x
        );
        assert_eq!(s.rebuilds(), 1);
    }

    #[test]
    fn infeasible_and_bad_data_are_statuses() {
        let mut b = QpBuilder::new(1);
        b.hess(0, 0, 1.0);
        b.le(vec![(0, 1.0)], -1.0); // x <= -1
        b.le(vec![(0, -1.0)], -1.0); // x >= 1
        let mut s = QpSolver::new(QpSettings::default()).unwrap();
        assert_eq!(s.solve(&b.build()).status, QpStatus::PrimalInfeasible);
        let mut b = QpBuilder::new(1);
        b.lin(0, f64::NAN);
        assert!(matches!(s.solve(&b.build()).status, QpStatus::Setup(_)));
        assert!(QpSolver::new(QpSettings {
            max_iter: 0,
            ..Default::default()
        })
        .is_err());
    }

    #[test]
    fn duplicates_add_up() {
        let c = csc_from_triplets(
            2,
            2,
            vec![(1, 1, 1.0), (0, 0, 2.0), (1, 1, 3.0), (0, 1, 0.0)],
        );
        assert_eq!(c.colptr, vec![0, 1, 3]);
        assert_eq!(c.rowval, vec![0, 0, 1]);
        assert_eq!(c.nzval, vec![2.0, 0.0, 4.0]);
    }
}

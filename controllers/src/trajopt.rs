//! Fixed-final-time trajectory optimisation over a [`Dynamics`] model: single shooting, trapezoidal
//! and Hermite-Simpson direct collocation, each solved by SQP with Clarabel QP subproblems.
//!
//! # Problem
//! Minimise `∫ |u|² dt` over `[0, T]` from a fixed `x(0) = x0`, with hard input bounds
//! `u_min <= u <= u_max` and terminal conditions on named outputs
//! `|y_i(x(T)) - target_i| <= tolerance_i` ([`Dynamics::output_names`]). `N` knots
//! `t_k = k h`, `h = T / (N - 1)`.
//!
//! # Transcriptions
//! - [`Method::Shooting`]: decision variables the `N - 1` piecewise-constant (zero-order hold)
//!   inputs; the state is simulated by `shooting_substeps` calls of [`Dynamics::step`] of length
//!   `h / shooting_substeps` per interval. Cost `h Σ |u_k|²` (exact for the held input).
//!   Terminal sensitivities are chained from the discrete linearizations
//!   `Dynamics::linearize(x, u, Some(h / substeps))` backwards from the output Jacobian `C`.
//! - [`Method::Trapezoidal`]: states and inputs at the knots, defects
//!   `x_{k+1} - x_k - h/2 (f_k + f_{k+1}) = 0`, input linear between knots, cost by the trapezoid
//!   rule `Σ h/2 (|u_k|² + |u_{k+1}|²)`. Continuous Jacobians `linearize(x, u, None)`.
//! - [`Method::HermiteSimpson`]: states and inputs at the knots plus an input at each interval
//!   midpoint (compressed form: the midpoint state
//!   `x_m = (x_k + x_{k+1})/2 + h/8 (f_k - f_{k+1})` is eliminated), defects
//!   `x_{k+1} - x_k - h/6 (f_k + 4 f_m + f_{k+1}) = 0`, input quadratic through `u_k, u_m, u_{k+1}`,
//!   cost by Simpson's rule `Σ h/6 (|u_k|² + 4 |u_m|² + |u_{k+1}|²)`. Exact chain-rule Jacobians
//!   through `x_m`.
//!
//! # SQP
//! Each iteration linearises the constraints at the iterate `z` and solves the QP
//! `min ½ pᵀ H p + ∇Jᵀ p` s.t. linearised defects and terminal rows, and the input box
//! `u_min - u <= p_u <= u_max - u`. `H` is the exact objective Hessian (`2 w_i` on each input
//! entry, `w_i` its quadrature weight; zero on states); **the constraint curvature term of the
//! Lagrangian Hessian is left out** (a constrained Gauss-Newton step: always convex, no
//! second derivatives of the model, locally linear convergence whose rate is set by the
//! multipliers times the dynamics' curvature). The step is globalised by a backtracking line
//! search on the L1 merit `J + μ (Σ|c_eq| + Σ max(0, c_in))` with `μ >= 1.1 ‖λ‖∞` from the QP
//! multipliers (Armijo, η = 1e-4), with one second-order correction when the full step is
//! rejected (against the Maratos effect). Input bounds are linear: every iterate is projected
//! onto the box, so the bounds hold exactly at every knot (midpoints included for
//! Hermite-Simpson) and, for shooting, on every interval.
//!
//! Converged when the constraint violation (max of |defect|, terminal excess and bound
//! violation) is `<= tolerance` and the QP step satisfies `‖p‖∞ <= 1e3 · tolerance ·
//! (1 + ‖z‖∞)` (with the Gauss-Newton Hessian the KKT stationarity residual of the NLP at `z`
//! is `H p`, so this is a scaled KKT test as well). Otherwise the iteration cap, a failed QP or a
//! failed line search end the solve with `converged = false` and a status saying why (not an
//! error).
//!
//! Initial guess: `u = 0` (projected onto the box), `x = x0` at every knot.

use crate::model::Dynamics;
use crate::qp::{QpBuilder, QpSettings, QpSolver};
use crate::ControlError;
use nalgebra::{DMatrix, DVector};
use std::time::{Duration, Instant};

/// Transcription of the continuous problem.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Single shooting with zero-order-hold inputs.
    Shooting,
    /// Trapezoidal direct collocation (linear inputs between knots).
    #[default]
    Trapezoidal,
    /// Hermite-Simpson direct collocation, compressed form (quadratic inputs between knots).
    HermiteSimpson,
}

impl Method {
    /// The snake_case name (`shooting`, `trapezoidal`, `hermite_simpson`).
    pub fn name(self) -> &'static str {
        match self {
            Method::Shooting => "shooting",
            Method::Trapezoidal => "trapezoidal",
            Method::HermiteSimpson => "hermite_simpson",
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Method {
    type Err = ControlError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "shooting" => Ok(Method::Shooting),
            "trapezoidal" => Ok(Method::Trapezoidal),
            "hermite_simpson" => Ok(Method::HermiteSimpson),
            _ => Err(ControlError::Config(format!(
                "plan.method '{s}' unknown (shooting, trapezoidal, hermite_simpson)"
            ))),
        }
    }
}

/// A terminal condition `|y(x(T)) - value| <= tolerance` on a named output.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Output name (one of [`Dynamics::output_names`]).
    pub output: String,
    /// Target value.
    pub value: f64,
    /// Allowed absolute deviation (>= 0; 0 is an equality).
    pub tolerance: f64,
}

impl Target {
    /// A target on `output`.
    pub fn new(output: impl Into<String>, value: f64, tolerance: f64) -> Self {
        Target {
            output: output.into(),
            value,
            tolerance,
        }
    }
}

/// A fixed-final-time planning problem.
#[derive(Debug, Clone)]
pub struct PlanProblem {
    /// Transcription.
    pub method: Method,
    /// Final time `T` (s, > 0).
    pub duration: f64,
    /// Number of knots `N >= 2` (including both ends).
    pub knots: usize,
    /// Initial state (fixed).
    pub x0: DVector<f64>,
    /// Lower input bound (entries may be `-inf`).
    pub u_min: DVector<f64>,
    /// Upper input bound (entries may be `+inf`).
    pub u_max: DVector<f64>,
    /// Terminal conditions on named outputs.
    pub terminal: Vec<Target>,
    /// SQP iteration cap (>= 1).
    pub max_iterations: usize,
    /// Constraint-violation tolerance of convergence (> 0; the step test scales with it, see the
    /// module docs).
    pub tolerance: f64,
    /// [`Dynamics::step`] calls per shooting interval (>= 1; unused by collocation).
    pub shooting_substeps: usize,
}

impl PlanProblem {
    /// A problem with no terminal targets, 100 iterations, tolerance 1e-8 and one shooting
    /// substep.
    pub fn new(
        method: Method,
        duration: f64,
        knots: usize,
        x0: DVector<f64>,
        u_min: DVector<f64>,
        u_max: DVector<f64>,
    ) -> Self {
        PlanProblem {
            method,
            duration,
            knots,
            x0,
            u_min,
            u_max,
            terminal: Vec::new(),
            max_iterations: 100,
            tolerance: 1e-8,
            shooting_substeps: 1,
        }
    }

    /// Adds a terminal target.
    pub fn with_target(mut self, output: impl Into<String>, value: f64, tolerance: f64) -> Self {
        self.terminal.push(Target::new(output, value, tolerance));
        self
    }
}

/// An optimised trajectory.
#[derive(Debug, Clone)]
pub struct Plan {
    /// Transcription used.
    pub method: Method,
    /// Knot times `k h`.
    pub t: Vec<f64>,
    /// States at the knots (shooting: the simulated states).
    pub x: Vec<DVector<f64>>,
    /// Inputs at the knots (shooting: `u[k]` is held on `[t_k, t_{k+1})`; the last entry repeats
    /// the last interval's input).
    pub u: Vec<DVector<f64>>,
    /// Inputs at the interval midpoints (Hermite-Simpson only; empty otherwise).
    pub u_mid: Vec<DVector<f64>>,
    /// Outputs [`Dynamics::output`] at the knots.
    pub y: Vec<DVector<f64>>,
    /// SQP iterations (QP solves of the main step).
    pub iterations: usize,
    /// Max over |defects|, terminal excess over tolerance and bound violation.
    pub constraint_violation: f64,
    /// Objective (the method's quadrature of `∫ |u|² dt`).
    pub objective: f64,
    /// Wall time of [`plan`].
    pub solve_time: Duration,
    /// Whether the SQP met its tolerances.
    pub converged: bool,
    /// How the solve ended.
    pub status: String,
}

impl Plan {
    /// The input law the method assumes at time `t` (clamped to `[0, T]`): zero-order hold for
    /// shooting, linear between knots for trapezoidal, the quadratic through knot, midpoint and
    /// knot for Hermite-Simpson (which may leave the bounds between the points where they are
    /// enforced).
    pub fn input_at(&self, t: f64) -> DVector<f64> {
        let n = self.t.len();
        if n == 0 {
            return DVector::zeros(0);
        }
        if n == 1 {
            return self.u[0].clone();
        }
        let t_end = self.t[n - 1];
        let h = t_end / (n - 1) as f64;
        let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, t_end) };
        let k = ((t / h).floor() as usize).min(n - 2);
        let s = ((t - self.t[k]) / h).clamp(0.0, 1.0);
        match self.method {
            Method::Shooting => self.u[k].clone(),
            Method::Trapezoidal => &self.u[k] * (1.0 - s) + &self.u[k + 1] * s,
            Method::HermiteSimpson => {
                let l0 = 2.0 * (s - 0.5) * (s - 1.0);
                let lm = -4.0 * s * (s - 1.0);
                let l1 = 2.0 * s * (s - 0.5);
                match self.u_mid.get(k) {
                    Some(um) => &self.u[k] * l0 + um * lm + &self.u[k + 1] * l1,
                    None => &self.u[k] * (1.0 - s) + &self.u[k + 1] * s,
                }
            }
        }
    }

    /// Final time `T`.
    pub fn duration(&self) -> f64 {
        self.t.last().copied().unwrap_or(0.0)
    }
}

/// Solves a planning problem. Validation errors are [`ControlError::Config`] (naming the field)
/// or [`ControlError::Dimension`]; a solve that does not converge is returned with
/// `converged = false`.
pub fn plan(dynamics: &dyn Dynamics, problem: &PlanProblem) -> Result<Plan, ControlError> {
    let start = Instant::now();
    let common = Common::new(dynamics, problem)?;
    let (tr, z0): (Box<dyn Transcription + '_>, Vec<f64>) = match problem.method {
        Method::Shooting => {
            let t = Shooting { c: common };
            let z0 = t.initial_guess();
            (Box::new(t.into_tr()), z0)
        }
        Method::Trapezoidal | Method::HermiteSimpson => {
            let t = Collocation {
                c: common,
                simpson: problem.method == Method::HermiteSimpson,
            };
            let z0 = t.initial_guess();
            (Box::new(t.into_tr()), z0)
        }
    };
    let out = sqp(tr.as_ref(), z0, problem.max_iterations, problem.tolerance);
    let mut p = tr.assemble(&out.z);
    p.iterations = out.iterations;
    p.converged = out.converged;
    p.status = out.status;
    p.constraint_violation = out.violation;
    p.objective = objective(tr.weights(), &out.z);
    p.solve_time = start.elapsed();
    Ok(p)
}

/// Finds a state whose named outputs take given values by moving only the named state entries
/// (e.g. joint angles for a tip position: inverse kinematics through [`Dynamics::output`]).
/// Damped Gauss-Newton (Levenberg-Marquardt) from `x_guess` with the output Jacobian `C` of
/// [`Dynamics::linearize`] at `u = 0`; the branch found (elbow up or down) is the one of the
/// guess. Fails with [`ControlError::Failed`] when `max |y - target| <= tolerance` is not reached
/// within `max_iterations`.
pub fn solve_outputs(
    dynamics: &dyn Dynamics,
    x_guess: &DVector<f64>,
    free: &[&str],
    targets: &[(&str, f64)],
    tolerance: f64,
    max_iterations: usize,
) -> Result<DVector<f64>, ControlError> {
    let nx = dynamics.nx();
    if x_guess.len() != nx {
        return Err(ControlError::Dimension(format!(
            "x_guess has {} entries, the model {nx}",
            x_guess.len()
        )));
    }
    let states = dynamics.state_names();
    let outs = dynamics.output_names();
    let cols: Vec<usize> = free
        .iter()
        .map(|n| {
            states.iter().position(|s| s == n).ok_or_else(|| {
                ControlError::Config(format!("no state '{n}' (states: {})", states.join(", ")))
            })
        })
        .collect::<Result<_, _>>()?;
    let rows: Vec<(usize, f64)> = targets
        .iter()
        .map(|(n, v)| {
            outs.iter()
                .position(|s| s == n)
                .map(|i| (i, *v))
                .ok_or_else(|| {
                    ControlError::Config(format!("no output '{n}' (outputs: {})", outs.join(", ")))
                })
        })
        .collect::<Result<_, _>>()?;
    let u0 = DVector::zeros(dynamics.nu());
    let mut x = x_guess.clone();
    let resid = |x: &DVector<f64>| -> DVector<f64> {
        let y = dynamics.output(x);
        DVector::from_iterator(rows.len(), rows.iter().map(|&(i, v)| y[i] - v))
    };
    let mut r = resid(&x);
    let mut lambda = 1e-3;
    for _ in 0..max_iterations {
        if r.amax() <= tolerance {
            return Ok(x);
        }
        let c = dynamics.linearize(&x, &u0, None).c;
        let j = DMatrix::from_fn(rows.len(), cols.len(), |a, b| c[(rows[a].0, cols[b])]);
        let jtj = j.transpose() * &j;
        let g = j.transpose() * &r;
        let mut improved = false;
        for _ in 0..30 {
            let mut m = jtj.clone();
            for d in 0..cols.len() {
                m[(d, d)] += lambda * (1.0 + jtj[(d, d)]);
            }
            let Some(ch) = m.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let dx = ch.solve(&(-&g));
            let mut xn = x.clone();
            for (d, &ci) in cols.iter().enumerate() {
                xn[ci] += dx[d];
            }
            let rn = resid(&xn);
            if rn.iter().all(|v| v.is_finite()) && rn.norm() < r.norm() {
                x = xn;
                r = rn;
                lambda = (lambda * 0.1).max(1e-12);
                improved = true;
                break;
            }
            lambda *= 10.0;
        }
        if !improved {
            break;
        }
    }
    if r.amax() <= tolerance {
        return Ok(x);
    }
    Err(ControlError::Failed(format!(
        "solve_outputs: residual {:.3e} above {tolerance:.1e} (target unreachable from this guess?)",
        r.amax()
    )))
}

// ---------------------------------------------------------------------------------------------
// Problem data shared by the transcriptions.

struct Common<'a> {
    dyn_: &'a dyn Dynamics,
    method: Method,
    nx: usize,
    nu: usize,
    knots: usize,
    h: f64,
    x0: DVector<f64>,
    u_min: Vec<f64>,
    u_max: Vec<f64>,
    /// (output index, value, tolerance).
    targets: Vec<(usize, f64, f64)>,
    substeps: usize,
}

impl<'a> Common<'a> {
    fn new(d: &'a dyn Dynamics, p: &PlanProblem) -> Result<Self, ControlError> {
        let nx = d.nx();
        let nu = d.nu();
        if p.knots < 2 {
            return Err(ControlError::Config(format!(
                "plan.knots must be >= 2 (got {})",
                p.knots
            )));
        }
        if !(p.duration.is_finite() && p.duration > 0.0) {
            return Err(ControlError::Config(format!(
                "plan.duration must be finite and > 0 (got {})",
                p.duration
            )));
        }
        if p.x0.len() != nx {
            return Err(ControlError::Dimension(format!(
                "plan.x0 has {} entries, the model has {nx} states",
                p.x0.len()
            )));
        }
        if let Some(i) = p.x0.iter().position(|v| !v.is_finite()) {
            return Err(ControlError::Config(format!(
                "plan.x0[{i}] is not finite ({})",
                p.x0[i]
            )));
        }
        for (name, v) in [("u_min", &p.u_min), ("u_max", &p.u_max)] {
            if v.len() != nu {
                return Err(ControlError::Dimension(format!(
                    "plan.{name} has {} entries, the model has {nu} inputs",
                    v.len()
                )));
            }
            if let Some(i) = v.iter().position(|x| x.is_nan()) {
                return Err(ControlError::Config(format!("plan.{name}[{i}] is NaN")));
            }
        }
        for i in 0..nu {
            if p.u_min[i] > p.u_max[i] {
                return Err(ControlError::Config(format!(
                    "plan.u_min[{i}] = {} > plan.u_max[{i}] = {}",
                    p.u_min[i], p.u_max[i]
                )));
            }
            if p.u_min[i] == f64::INFINITY || p.u_max[i] == f64::NEG_INFINITY {
                return Err(ControlError::Config(format!(
                    "plan.u_min[{i}] / plan.u_max[{i}]: the box is empty"
                )));
            }
        }
        if p.max_iterations == 0 {
            return Err(ControlError::Config(
                "plan.max_iterations must be >= 1".into(),
            ));
        }
        if !(p.tolerance.is_finite() && p.tolerance > 0.0) {
            return Err(ControlError::Config(format!(
                "plan.tolerance must be finite and > 0 (got {})",
                p.tolerance
            )));
        }
        if p.shooting_substeps == 0 {
            return Err(ControlError::Config(
                "plan.shooting_substeps must be >= 1".into(),
            ));
        }
        let names = d.output_names();
        let mut targets = Vec::with_capacity(p.terminal.len());
        for (k, t) in p.terminal.iter().enumerate() {
            let i = names.iter().position(|n| *n == t.output).ok_or_else(|| {
                ControlError::Config(format!(
                    "plan.terminal[{k}].output '{}' is not an output of the model (outputs: {})",
                    t.output,
                    names.join(", ")
                ))
            })?;
            if !t.value.is_finite() {
                return Err(ControlError::Config(format!(
                    "plan.terminal[{k}].value must be finite (got {})",
                    t.value
                )));
            }
            if !(t.tolerance.is_finite() && t.tolerance >= 0.0) {
                return Err(ControlError::Config(format!(
                    "plan.terminal[{k}].tolerance must be finite and >= 0 (got {})",
                    t.tolerance
                )));
            }
            targets.push((i, t.value, t.tolerance));
        }
        Ok(Common {
            dyn_: d,
            method: p.method,
            nx,
            nu,
            knots: p.knots,
            h: p.duration / (p.knots - 1) as f64,
            x0: p.x0.clone(),
            u_min: p.u_min.iter().copied().collect(),
            u_max: p.u_max.iter().copied().collect(),
            targets,
            substeps: p.shooting_substeps,
        })
    }

    fn clamp_u(&self, j: usize, v: f64) -> f64 {
        v.max(self.u_min[j]).min(self.u_max[j])
    }

    /// Terminal rows `y - t - tol <= 0`, `t - y - tol <= 0` (values).
    fn terminal_values(&self, y: &DVector<f64>, out: &mut Vec<f64>) {
        for &(i, v, tol) in &self.targets {
            out.push(y[i] - v - tol);
            out.push(v - y[i] - tol);
        }
    }

    /// Terminal rows' Jacobians from output rows `c` (ny x nx) on the states at column `col`.
    fn terminal_rows(&self, c: &DMatrix<f64>, col: usize, out: &mut Vec<Vec<(usize, f64)>>) {
        for &(i, _, _) in &self.targets {
            let row: Vec<(usize, f64)> = (0..self.nx).map(|j| (col + j, c[(i, j)])).collect();
            out.push(row.clone());
            out.push(row.into_iter().map(|(j, v)| (j, -v)).collect());
        }
    }

    fn times(&self) -> Vec<f64> {
        (0..self.knots).map(|k| k as f64 * self.h).collect()
    }
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

fn objective(w: &[f64], z: &[f64]) -> f64 {
    w.iter().zip(z).map(|(w, z)| w * z * z).sum()
}

struct Residuals {
    eq: Vec<f64>,
    ineq: Vec<f64>,
}

impl Residuals {
    fn l1(&self) -> f64 {
        self.eq.iter().map(|v| v.abs()).sum::<f64>()
            + self.ineq.iter().map(|v| v.max(0.0)).sum::<f64>()
    }
    fn max(&self) -> f64 {
        self.eq
            .iter()
            .map(|v| v.abs())
            .chain(self.ineq.iter().map(|v| v.max(0.0)))
            .fold(0.0, f64::max)
    }
}

struct Jacobian {
    eq: Vec<Vec<(usize, f64)>>,
    ineq: Vec<Vec<(usize, f64)>>,
}

trait Transcription {
    fn weights(&self) -> &[f64];
    /// (variable index, lower, upper) for the input entries.
    fn boxes(&self) -> &[(usize, f64, f64)];
    fn residuals(&self, z: &[f64]) -> Option<Residuals>;
    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)>;
    fn assemble(&self, z: &[f64]) -> Plan;
}

// ---------------------------------------------------------------------------------------------
// Collocation (trapezoidal and Hermite-Simpson, compressed).

struct Collocation<'a> {
    c: Common<'a>,
    simpson: bool,
}

impl Collocation<'_> {
    fn block(&self) -> usize {
        self.c.nx + self.c.nu
    }
    fn xi(&self, k: usize) -> usize {
        k * self.block()
    }
    fn ui(&self, k: usize) -> usize {
        k * self.block() + self.c.nx
    }
    /// Midpoint input of interval k (Hermite-Simpson).
    fn mi(&self, k: usize) -> usize {
        self.c.knots * self.block() + k * self.c.nu
    }
    fn n(&self) -> usize {
        let mut n = self.c.knots * self.block();
        if self.simpson {
            n += (self.c.knots - 1) * self.c.nu;
        }
        n
    }
    fn x(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.xi(k)..self.xi(k) + self.c.nx])
    }
    fn u(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.ui(k)..self.ui(k) + self.c.nu])
    }
    fn um(&self, z: &[f64], k: usize) -> DVector<f64> {
        DVector::from_column_slice(&z[self.mi(k)..self.mi(k) + self.c.nu])
    }
    fn initial_guess(&self) -> Vec<f64> {
        let mut z = vec![0.0; self.n()];
        for k in 0..self.c.knots {
            z[self.xi(k)..self.xi(k) + self.c.nx].copy_from_slice(self.c.x0.as_slice());
        }
        for &(i, lo, hi) in &self.boxes_vec() {
            z[i] = z[i].max(lo).min(hi);
        }
        z
    }
    fn boxes_vec(&self) -> Vec<(usize, f64, f64)> {
        let mut b = Vec::new();
        for k in 0..self.c.knots {
            for j in 0..self.c.nu {
                b.push((self.ui(k) + j, self.c.u_min[j], self.c.u_max[j]));
            }
        }
        if self.simpson {
            for k in 0..self.c.knots - 1 {
                for j in 0..self.c.nu {
                    b.push((self.mi(k) + j, self.c.u_min[j], self.c.u_max[j]));
                }
            }
        }
        b
    }
    fn weights_vec(&self) -> Vec<f64> {
        let h = self.c.h;
        let n_k = self.c.knots;
        let mut w = vec![0.0; self.n()];
        for k in 0..n_k {
            let end = k == 0 || k == n_k - 1;
            let wk = match (self.simpson, end) {
                (false, true) => h / 2.0,
                (false, false) => h,
                (true, true) => h / 6.0,
                (true, false) => h / 3.0,
            };
            for j in 0..self.c.nu {
                w[self.ui(k) + j] = wk;
            }
        }
        if self.simpson {
            for k in 0..n_k - 1 {
                for j in 0..self.c.nu {
                    w[self.mi(k) + j] = 2.0 * h / 3.0;
                }
            }
        }
        w
    }
}

/// Collocation with its precomputed weights and boxes.
struct ColTr<'a> {
    col: Collocation<'a>,
    w: Vec<f64>,
    b: Vec<(usize, f64, f64)>,
}

impl<'a> Collocation<'a> {
    fn into_tr(self) -> ColTr<'a> {
        let w = self.weights_vec();
        let b = self.boxes_vec();
        ColTr { col: self, w, b }
    }
}

impl Transcription for ColTr<'_> {
    fn weights(&self) -> &[f64] {
        &self.w
    }
    fn boxes(&self) -> &[(usize, f64, f64)] {
        &self.b
    }

    fn residuals(&self, z: &[f64]) -> Option<Residuals> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let h = c.h;
        let mut eq = Vec::with_capacity(c.knots * c.nx);
        let x_first = s.x(z, 0);
        eq.extend((0..c.nx).map(|i| x_first[i] - c.x0[i]));
        let xs: Vec<DVector<f64>> = (0..c.knots).map(|k| s.x(z, k)).collect();
        let fs: Vec<DVector<f64>> = (0..c.knots).map(|k| d.f(&xs[k], &s.u(z, k))).collect();
        for k in 0..c.knots - 1 {
            let def = if s.simpson {
                let xm = (&xs[k] + &xs[k + 1]) * 0.5 + (&fs[k] - &fs[k + 1]) * (h / 8.0);
                let fm = d.f(&xm, &s.um(z, k));
                &xs[k + 1] - &xs[k] - (&fs[k] + fm * 4.0 + &fs[k + 1]) * (h / 6.0)
            } else {
                &xs[k + 1] - &xs[k] - (&fs[k] + &fs[k + 1]) * (h / 2.0)
            };
            eq.extend(def.iter());
        }
        let y = d.output(&xs[c.knots - 1]);
        let mut ineq = Vec::new();
        c.terminal_values(&y, &mut ineq);
        (finite(&eq) && finite(&ineq)).then_some(Residuals { eq, ineq })
    }

    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let (nx, nu, h) = (c.nx, c.nu, c.h);
        let mut eq = Vec::with_capacity(c.knots * nx);
        let mut jeq: Vec<Vec<(usize, f64)>> = Vec::with_capacity(c.knots * nx);
        let x_first = s.x(z, 0);
        for i in 0..nx {
            eq.push(x_first[i] - c.x0[i]);
            jeq.push(vec![(s.xi(0) + i, 1.0)]);
        }
        let lins: Vec<_> = (0..c.knots)
            .map(|k| d.linearize(&s.x(z, k), &s.u(z, k), None))
            .collect();
        let eye = DMatrix::<f64>::identity(nx, nx);
        for k in 0..c.knots - 1 {
            let (l0, l1) = (&lins[k], &lins[k + 1]);
            // Jacobian blocks of the defect w.r.t. x_k, u_k, x_{k+1}, u_{k+1} (and u_m).
            let (def, jx0, ju0, jx1, ju1, jum) = if s.simpson {
                let xm = (&l0.x0 + &l1.x0) * 0.5 + (&l0.f0 - &l1.f0) * (h / 8.0);
                let lm = d.linearize(&xm, &s.um(z, k), None);
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &lm.f0 * 4.0 + &l1.f0) * (h / 6.0);
                let am4 = &lm.a * 4.0;
                let jx0 = -&eye - (&l0.a + &am4 * (&eye * 0.5 + &l0.a * (h / 8.0))) * (h / 6.0);
                let ju0 = -(&l0.b + &am4 * &l0.b * (h / 8.0)) * (h / 6.0);
                let jx1 = &eye - (&l1.a + &am4 * (&eye * 0.5 - &l1.a * (h / 8.0))) * (h / 6.0);
                let ju1 = -(&l1.b - &am4 * &l1.b * (h / 8.0)) * (h / 6.0);
                let jum = -&lm.b * (4.0 * h / 6.0);
                (def, jx0, ju0, jx1, ju1, Some(jum))
            } else {
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &l1.f0) * (h / 2.0);
                let jx0 = -&eye - &l0.a * (h / 2.0);
                let ju0 = -&l0.b * (h / 2.0);
                let jx1 = &eye - &l1.a * (h / 2.0);
                let ju1 = -&l1.b * (h / 2.0);
                (def, jx0, ju0, jx1, ju1, None)
            };
            for i in 0..nx {
                let mut row = Vec::with_capacity(2 * (nx + nu) + nu);
                row.extend((0..nx).map(|j| (s.xi(k) + j, jx0[(i, j)])));
                row.extend((0..nu).map(|j| (s.ui(k) + j, ju0[(i, j)])));
                row.extend((0..nx).map(|j| (s.xi(k + 1) + j, jx1[(i, j)])));
                row.extend((0..nu).map(|j| (s.ui(k + 1) + j, ju1[(i, j)])));
                if let Some(jum) = &jum {
                    row.extend((0..nu).map(|j| (s.mi(k) + j, jum[(i, j)])));
                }
                eq.push(def[i]);
                jeq.push(row);
            }
        }
        let last = &lins[c.knots - 1];
        let mut ineq = Vec::new();
        let mut jin = Vec::new();
        c.terminal_values(&last.y0, &mut ineq);
        c.terminal_rows(&last.c, s.xi(c.knots - 1), &mut jin);
        let ok = finite(&eq)
            && finite(&ineq)
            && jeq
                .iter()
                .chain(&jin)
                .all(|r| r.iter().all(|e| e.1.is_finite()));
        ok.then_some((Residuals { eq, ineq }, Jacobian { eq: jeq, ineq: jin }))
    }

    fn assemble(&self, z: &[f64]) -> Plan {
        let s = &self.col;
        let c = &s.c;
        let x: Vec<_> = (0..c.knots).map(|k| s.x(z, k)).collect();
        let y = x.iter().map(|x| c.dyn_.output(x)).collect();
        Plan {
            method: c.method,
            t: c.times(),
            u: (0..c.knots).map(|k| s.u(z, k)).collect(),
            u_mid: if s.simpson {
                (0..c.knots - 1).map(|k| s.um(z, k)).collect()
            } else {
                Vec::new()
            },
            x,
            y,
            iterations: 0,
            constraint_violation: f64::NAN,
            objective: f64::NAN,
            solve_time: Duration::ZERO,
            converged: false,
            status: String::new(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Single shooting.

struct Shooting<'a> {
    c: Common<'a>,
}

struct ShootTr<'a> {
    s: Shooting<'a>,
    w: Vec<f64>,
    b: Vec<(usize, f64, f64)>,
}

impl<'a> Shooting<'a> {
    fn n(&self) -> usize {
        (self.c.knots - 1) * self.c.nu
    }
    fn initial_guess(&self) -> Vec<f64> {
        (0..self.n())
            .map(|i| self.c.clamp_u(i % self.c.nu, 0.0))
            .collect()
    }
    fn into_tr(self) -> ShootTr<'a> {
        let nu = self.c.nu;
        let w = vec![self.c.h; self.n()];
        let b = (0..self.n())
            .map(|i| (i, self.c.u_min[i % nu], self.c.u_max[i % nu]))
            .collect();
        ShootTr { s: self, w, b }
    }
    fn u(&self, z: &[f64], k: usize) -> DVector<f64> {
        let nu = self.c.nu;
        DVector::from_column_slice(&z[k * nu..(k + 1) * nu])
    }
    /// Knot states (`knots` entries), or None when the simulation leaves the finite numbers.
    fn simulate(&self, z: &[f64]) -> Option<Vec<DVector<f64>>> {
        let c = &self.c;
        let dt = c.h / c.substeps as f64;
        let mut xs = Vec::with_capacity(c.knots);
        let mut x = c.x0.clone();
        xs.push(x.clone());
        for k in 0..c.knots - 1 {
            let u = self.u(z, k);
            for _ in 0..c.substeps {
                x = c.dyn_.step(&x, &u, dt);
            }
            if !finite(x.as_slice()) {
                return None;
            }
            xs.push(x.clone());
        }
        Some(xs)
    }
}

impl Transcription for ShootTr<'_> {
    fn weights(&self) -> &[f64] {
        &self.w
    }
    fn boxes(&self) -> &[(usize, f64, f64)] {
        &self.b
    }
    fn residuals(&self, z: &[f64]) -> Option<Residuals> {
        let xs = self.s.simulate(z)?;
        let y = self.s.c.dyn_.output(&xs[xs.len() - 1]);
        let mut ineq = Vec::new();
        self.s.c.terminal_values(&y, &mut ineq);
        finite(&ineq).then_some(Residuals {
            eq: Vec::new(),
            ineq,
        })
    }
    fn linearize(&self, z: &[f64]) -> Option<(Residuals, Jacobian)> {
        let c = &self.s.c;
        let (nx, nu) = (c.nx, c.nu);
        let dt = c.h / c.substeps as f64;
        let mut x = c.x0.clone();
        let mut lins: Vec<(DMatrix<f64>, DMatrix<f64>)> =
            Vec::with_capacity((c.knots - 1) * c.substeps);
        for k in 0..c.knots - 1 {
            let u = self.s.u(z, k);
            for _ in 0..c.substeps {
                let l = c.dyn_.linearize(&x, &u, Some(dt));
                x = l.f0;
                lins.push((l.a, l.b));
            }
            if !finite(x.as_slice()) {
                return None;
            }
        }
        let lt = c.dyn_.linearize(&x, &DVector::zeros(nu), None);
        let mut ineq = Vec::new();
        c.terminal_values(&lt.y0, &mut ineq);
        // Backward: S = C_sel; for each substep (reverse) G_k += S B; S = S A.
        let rows: Vec<usize> = c.targets.iter().map(|t| t.0).collect();
        let mut sm = DMatrix::from_fn(rows.len(), nx, |a, j| lt.c[(rows[a], j)]);
        let mut g = DMatrix::<f64>::zeros(rows.len(), self.s.n());
        for k in (0..c.knots - 1).rev() {
            for j in (0..c.substeps).rev() {
                let (a, b) = &lins[k * c.substeps + j];
                let sb = &sm * b;
                for r in 0..rows.len() {
                    for q in 0..nu {
                        g[(r, k * nu + q)] += sb[(r, q)];
                    }
                }
                sm = &sm * a;
            }
        }
        let mut jin = Vec::with_capacity(2 * rows.len());
        for r in 0..rows.len() {
            let row: Vec<(usize, f64)> = (0..self.s.n()).map(|i| (i, g[(r, i)])).collect();
            jin.push(row.clone());
            jin.push(row.into_iter().map(|(i, v)| (i, -v)).collect());
        }
        let ok = finite(&ineq) && finite(g.as_slice());
        ok.then_some((
            Residuals {
                eq: Vec::new(),
                ineq,
            },
            Jacobian {
                eq: Vec::new(),
                ineq: jin,
            },
        ))
    }
    fn assemble(&self, z: &[f64]) -> Plan {
        let c = &self.s.c;
        let x = self
            .s
            .simulate(z)
            .unwrap_or_else(|| vec![DVector::from_element(c.nx, f64::NAN); c.knots]);
        let y = x.iter().map(|x| c.dyn_.output(x)).collect();
        let mut u: Vec<_> = (0..c.knots - 1).map(|k| self.s.u(z, k)).collect();
        u.push(u[c.knots - 2].clone());
        Plan {
            method: Method::Shooting,
            t: c.times(),
            x,
            u,
            u_mid: Vec::new(),
            y,
            iterations: 0,
            constraint_violation: f64::NAN,
            objective: f64::NAN,
            solve_time: Duration::ZERO,
            converged: false,
            status: String::new(),
        }
    }
}

// ---------------------------------------------------------------------------------------------
// SQP.

struct SqpOutcome {
    z: Vec<f64>,
    iterations: usize,
    converged: bool,
    violation: f64,
    status: String,
}

fn bound_violation(boxes: &[(usize, f64, f64)], z: &[f64]) -> f64 {
    boxes
        .iter()
        .map(|&(i, lo, hi)| (lo - z[i]).max(z[i] - hi).max(0.0))
        .fold(0.0, f64::max)
}

/// Projects onto the box and snaps entries within `1e-9 (1 + |bound|)` of a bound onto it (the
/// interior-point QP approaches an active bound from inside).
fn project(boxes: &[(usize, f64, f64)], z: &mut [f64]) {
    for &(i, lo, hi) in boxes {
        let mut v = z[i].max(lo).min(hi);
        if hi.is_finite() && (hi - v) <= 1e-9 * (1.0 + hi.abs()) {
            v = hi;
        } else if lo.is_finite() && (v - lo) <= 1e-9 * (1.0 + lo.abs()) {
            v = lo;
        }
        z[i] = v;
    }
}

/// The QP of the step at `z`: `H = diag(2 w)`, gradient `2 w z`, constraint values `res`.
/// `elastic = Some(rho)` adds one slack `s_i >= 0` per nonlinear inequality row
/// (`c_i + J_i p <= s_i`) with the cost `rho Σ s_i`, so the QP is feasible whatever the
/// linearisation (the slacks follow the step variables).
fn build_qp(
    tr: &dyn Transcription,
    z: &[f64],
    res: &Residuals,
    jac: &Jacobian,
    elastic: Option<f64>,
) -> crate::qp::Qp {
    let n = z.len();
    let m_in = res.ineq.len();
    let n_all = if elastic.is_some() { n + m_in } else { n };
    let w = tr.weights();
    let mut b = QpBuilder::new(n_all);
    for i in 0..n {
        if w[i] != 0.0 {
            b.hess(i, i, 2.0 * w[i]);
            b.lin(i, 2.0 * w[i] * z[i]);
        }
    }
    for (row, r) in jac.eq.iter().zip(&res.eq) {
        b.eq(row.clone(), -r);
    }
    for (k, (row, r)) in jac.ineq.iter().zip(&res.ineq).enumerate() {
        let mut row = row.clone();
        if elastic.is_some() {
            row.push((n + k, -1.0));
        }
        b.le(row, -r);
    }
    for &(i, lo, hi) in tr.boxes() {
        b.le(vec![(i, 1.0)], hi - z[i]);
        b.le(vec![(i, -1.0)], z[i] - lo);
    }
    if let Some(rho) = elastic {
        for k in 0..m_in {
            b.lin(n + k, rho);
            b.le(vec![(n + k, -1.0)], 0.0);
        }
    }
    b.build()
}

/// `Σ|c_eq + J p| + Σ max(0, c_in + J p)`: the L1 violation of the linearised constraints.
fn linear_l1(res: &Residuals, jac: &Jacobian, p: &[f64]) -> f64 {
    let dot = |row: &Vec<(usize, f64)>| row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
    jac.eq
        .iter()
        .zip(&res.eq)
        .map(|(row, c)| (c + dot(row)).abs())
        .sum::<f64>()
        + jac
            .ineq
            .iter()
            .zip(&res.ineq)
            .map(|(row, c)| (c + dot(row)).max(0.0))
            .sum::<f64>()
}

fn sqp(tr: &dyn Transcription, mut z: Vec<f64>, max_iter: usize, tol: f64) -> SqpOutcome {
    let w = tr.weights().to_vec();
    let merit = |z: &[f64], mu: f64| -> f64 {
        match tr.residuals(z) {
            Some(r) => objective(&w, z) + mu * r.l1(),
            None => f64::INFINITY,
        }
    };
    let settings = QpSettings {
        max_iter: 500,
        ..QpSettings::default()
    };
    let mut solver = match QpSolver::new(settings) {
        Ok(s) => s,
        Err(e) => {
            return SqpOutcome {
                violation: f64::NAN,
                z,
                iterations: 0,
                converged: false,
                status: format!("QP settings: {e}"),
            }
        }
    };
    let mut mu = 0.0f64;
    let mut status = String::new();
    let mut converged = false;
    let mut iterations = 0;
    let step_tol = 1e3 * tol;
    for it in 0..max_iter {
        let Some((res, jac)) = tr.linearize(&z) else {
            status = format!("non-finite dynamics or derivatives at iteration {it}");
            break;
        };
        let viol = res.max().max(bound_violation(tr.boxes(), &z));
        let qp = build_qp(tr, &z, &res, &jac, None);
        let mut sol = solver.solve(&qp);
        iterations = it + 1;
        let mut elastic = None;
        if matches!(sol.status, crate::qp::QpStatus::PrimalInfeasible) {
            // Inconsistent linearisation: elastic mode (L1-penalised slacks on the nonlinear
            // inequality rows), penalty well above the current multiplier estimate.
            let gmax = (0..z.len()).fold(0.0f64, |m, i| m.max((2.0 * w[i] * z[i]).abs()));
            let rho = (10.0 * mu).max(1e3 * (1.0 + gmax));
            sol = solver.solve(&build_qp(tr, &z, &res, &jac, Some(rho)));
            elastic = Some(rho);
        }
        if !sol.status.is_ok() {
            status = format!(
                "QP {} at iteration {it} (violation {viol:.2e})",
                sol.status.describe()
            );
            break;
        }
        let p = &sol.x[..z.len()];
        let pmax = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let zmax = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let small = pmax <= step_tol * (1.0 + zmax);
        if viol <= tol && small && elastic.is_none() {
            converged = true;
            status =
                format!("converged in {it} iterations (violation {viol:.2e}, step {pmax:.2e})");
            iterations = it;
            break;
        }
        if small && viol > tol && elastic.is_some() {
            status = format!(
                "stalled at violation {viol:.2e} (iteration {it}): the linearised constraints stay \
                 inconsistent, the terminal conditions look unreachable"
            );
            break;
        }
        // Penalty from the multipliers of the nonlinear rows (equalities, then the terminal rows).
        let n_nl = res.eq.len() + res.ineq.len();
        let lam = sol.z[..n_nl].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        mu = mu.max(1.1 * lam + 1e-8);
        if let Some(rho) = elastic {
            mu = mu.max(rho);
        }
        let c1 = res.l1();
        let c1_lin = linear_l1(&res, &jac, p);
        let grad_p: f64 = (0..z.len()).map(|i| 2.0 * w[i] * z[i] * p[i]).sum();
        let php: f64 = (0..z.len()).map(|i| 2.0 * w[i] * p[i] * p[i]).sum();
        // Directional derivative bound of the merit along p (convex in the linearised rows).
        let mut dphi = grad_p - mu * (c1 - c1_lin);
        if dphi > -0.5 * php && c1 - c1_lin > 1e-300 {
            // Make the step a descent direction of the merit (N&W 18.36).
            mu = mu.max((grad_p + 0.5 * php) / (0.5 * (c1 - c1_lin)));
            dphi = grad_p - mu * (c1 - c1_lin);
        }
        let phi0 = objective(&w, &z) + mu * c1;
        let trial = |alpha: f64, dir: &[f64]| -> Vec<f64> {
            let mut zn: Vec<f64> = z.iter().zip(dir).map(|(a, b)| a + alpha * b).collect();
            project(tr.boxes(), &mut zn);
            zn
        };
        let eta = 1e-4;
        let mut accepted: Option<Vec<f64>> = None;
        let full = trial(1.0, p);
        let phi_full = merit(&full, mu);
        if phi_full <= phi0 + eta * dphi {
            accepted = Some(full);
        } else if let Some(rf) = tr.residuals(&full) {
            // Second-order correction: same QP with constraint values c(z + p) - J p.
            let mut rs = Residuals {
                eq: rf.eq.clone(),
                ineq: rf.ineq.clone(),
            };
            for (k, row) in jac.eq.iter().enumerate() {
                rs.eq[k] -= row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
            }
            for (k, row) in jac.ineq.iter().enumerate() {
                rs.ineq[k] -= row.iter().map(|&(j, v)| v * p[j]).sum::<f64>();
            }
            let qp2 = build_qp(tr, &z, &rs, &jac, elastic);
            let sol2 = solver.solve(&qp2);
            if sol2.status.is_ok() {
                let soc = trial(1.0, &sol2.x[..z.len()]);
                if merit(&soc, mu) <= phi0 + eta * dphi {
                    accepted = Some(soc);
                }
            }
        }
        if accepted.is_none() {
            let mut alpha = 0.5;
            while alpha > 1e-10 {
                let zn = trial(alpha, p);
                if merit(&zn, mu) <= phi0 + eta * alpha * dphi {
                    accepted = Some(zn);
                    break;
                }
                alpha *= 0.5;
            }
        }
        match accepted {
            Some(zn) => z = zn,
            None => {
                status = format!(
                    "line search failed at iteration {it} (violation {viol:.2e}, step {pmax:.2e})"
                );
                break;
            }
        }
        if it + 1 == max_iter {
            iterations = max_iter;
        }
    }
    let violation = tr
        .residuals(&z)
        .map(|r| r.max())
        .unwrap_or(f64::NAN)
        .max(bound_violation(tr.boxes(), &z));
    if !converged && status.is_empty() {
        status = format!("iteration limit {max_iter} reached (violation {violation:.2e})");
    }
    SqpOutcome {
        z,
        iterations,
        converged,
        violation,
        status,
    }
}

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
//! `min ½ pᵀ H p + ∇Jᵀ p` s.t. the linearised defects and terminal rows, the input box
//! `u_min - u <= p_u <= u_max - u` and a trust region `|p_u| <= Δ` on the input entries.
//!
//! `H` is the exact objective Hessian (`2 w_i` on each input entry, `w_i` its quadrature
//! weight) plus the constraint curvature `∇²(λᵀ c)` at the previous QP's multipliers:
//! - collocation: exact second derivatives per element (trapezoidal: each knot's
//!   `σ_kᵀ f(x_k, u_k)`, `σ_k = -h/2 (λ_{k-1} + λ_k)`; Hermite-Simpson: each interval's
//!   `λ_kᵀ defect_k` through the midpoint; both: the terminal `νᵀ y(x_N)`) by forward differences
//!   of their exact gradients from [`Dynamics::linearize`]. The QP must be convex: when
//!   `2W + H_c` is not positive definite, `ρ J_aᵀ J_a` is added (`J_a`: equality rows and active
//!   terminal rows; constant on the linearised active set, so the QP minimiser is unchanged) with
//!   the smallest `ρ` (powers of ten) that makes it positive definite; if none does, each
//!   element Hessian is projected onto the PSD cone (negative eigenvalues clipped). The first
//!   iteration (no multipliers yet) uses the objective Hessian alone (Gauss-Newton).
//! - shooting: damped BFGS (Powell) on the Lagrangian Hessian from `2W`, with the exact
//!   terminal Jacobians (a finite-difference Hessian would cost one adjoint sweep per input).
//!
//! Globalisation: a backtracking line search on the L1 merit `J + μ (Σ|c_eq| + Σ max(0, c_in))`
//! (Armijo, η = 1e-4, on the directional derivative of the linearised violation; `μ` by
//! Powell's update from the QP multipliers, so it follows them down as well as up), with one
//! second-order correction when the full step is rejected (Maratos effect). The trust region
//! starts infinite, shrinks to the length the line search could use (at least a tenth of the
//! step) and doubles after a full step that reached it. When the linearised constraints are
//! inconsistent (the QP is primal infeasible: typically far from the solution, or inside a small
//! trust region) the QP is solved in elastic mode: L1-penalised slacks on the terminal rows,
//! penalty raised tenfold until the step removes at least a tenth of the linearised violation
//! (and `μ >= ρ`). Input bounds are linear: every iterate is projected onto the box (entries
//! within 1e-9 of a bound snapped onto it), so the bounds hold exactly at every knot (midpoints
//! included for Hermite-Simpson) and, for shooting, on every interval.
//!
//! Converged when the constraint violation (max of |defect|, terminal excess and bound
//! violation) is `<= tolerance` and the QP step satisfies `‖p‖∞ <= 1e3 · tolerance ·
//! (1 + ‖z‖∞)` outside the trust region (the KKT stationarity residual at `z` is `H p`, so this
//! is a scaled KKT test as well). Otherwise the iteration cap, a failed QP, a stalled elastic
//! phase (terminal conditions unreachable) or a collapsed trust region end the solve with
//! `converged = false` and a status saying why (not an error).
//!
//! Setting the environment variable `TRAJOPT_TRACE` prints one line per SQP iteration to stderr
//! (Hessian kind, objective, violation, step, trust region, multipliers, penalty, line search,
//! timings).
//!
//! Initial guess: `u = 0` (projected onto the box), `x = x0` at every knot.

use crate::model::{Dynamics, Linearization};
use crate::qp::{QpBuilder, QpSettings, QpSolver, QpStatus};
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
    /// The constraint part `∇²(λᵀ c)` of the Lagrangian Hessian as element blocks (variable
    /// indices, symmetric block): the exact second derivative of each element (collocation knot /
    /// interval, terminal state, shooting inputs) by forward differences of its exact gradient
    /// `Jᵀ λ`, symmetrised, possibly indefinite ([`block_entries`] projects). A block is `None`
    /// without multipliers (the pattern with zero values).
    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock>;
    fn assemble(&self, z: &[f64]) -> Plan;
    /// Whether the curvature comes from damped BFGS instead of [`Transcription::hessian`]
    /// (shooting: a finite-difference Hessian would cost one adjoint sweep per input).
    fn quasi_newton(&self) -> bool {
        false
    }
}

/// An element block of the constraint Hessian: its variable indices and values.
type HessBlock = (Vec<usize>, Option<DMatrix<f64>>);

/// Forward-difference Jacobian of `grad` at `v`, symmetrised.
fn fd_hessian(v: &[f64], grad: &dyn Fn(&[f64]) -> Option<DVector<f64>>) -> Option<DMatrix<f64>> {
    let n = v.len();
    let g0 = grad(v)?;
    let mut h = DMatrix::zeros(n, n);
    let mut vp = v.to_vec();
    for j in 0..n {
        let eps = 1e-7 * (1.0 + v[j].abs());
        vp[j] = v[j] + eps;
        let g = grad(&vp)?;
        vp[j] = v[j];
        for i in 0..n {
            h[(i, j)] = (g[i] - g0[i]) / eps;
        }
    }
    let h = (&h + h.transpose()) * 0.5;
    finite(h.as_slice()).then_some(h)
}

/// The PSD projection of a symmetric matrix (negative eigenvalues clipped).
fn project_psd(h: &DMatrix<f64>) -> DMatrix<f64> {
    let eig = h.clone().symmetric_eigen();
    let d = eig.eigenvalues.map(|e| e.max(0.0));
    &eig.eigenvectors * DMatrix::from_diagonal(&d) * eig.eigenvectors.transpose()
}

/// Upper-triangle triplets of the blocks (fixed pattern, duplicates add up; zeros for a `None`
/// block), each block projected onto the PSD cone when `project`.
fn block_entries(blocks: &[HessBlock], project: bool) -> Vec<(usize, usize, f64)> {
    let mut out = Vec::new();
    for (idx, h) in blocks {
        let h = h
            .as_ref()
            .map(|h| if project { project_psd(h) } else { h.clone() });
        for a in 0..idx.len() {
            for b in 0..idx.len() {
                let (i, j) = (idx[a], idx[b]);
                if i <= j {
                    out.push((i, j, h.as_ref().map_or(0.0, |h| h[(a, b)])));
                }
            }
        }
    }
    out
}

/// Whether the symmetric `a + rho g` is positive definite, by a Cholesky factorisation inside its
/// envelope (row `i` from its first nonzero column: no fill outside it, so a banded collocation
/// Hessian costs `n b^2`, not `n^3 / 3`). `work` is scratch of `n * n`.
fn positive_definite(
    a: &DMatrix<f64>,
    g: Option<(&DMatrix<f64>, f64)>,
    first: &[usize],
    work: &mut [f64],
) -> bool {
    let n = a.nrows();
    let at = |i: usize, j: usize| a[(i, j)] + g.map_or(0.0, |(g, r)| r * g[(i, j)]);
    for i in 0..n {
        for j in first[i]..=i {
            let k0 = first[i].max(first[j]);
            let mut s = at(i, j);
            for k in k0..j {
                s -= work[i * n + k] * work[j * n + k];
            }
            if j < i {
                work[i * n + j] = s / work[j * n + j];
            } else if s > 0.0 && s.is_finite() {
                work[i * n + i] = s.sqrt();
            } else {
                return false;
            }
        }
    }
    true
}

/// First nonzero column of each row (lower triangle) of the symmetric patterns `mats`.
fn envelope(n: usize, mats: &[&DMatrix<f64>]) -> Vec<usize> {
    (0..n)
        .map(|i| {
            (0..=i)
                .find(|&j| mats.iter().any(|m| m[(i, j)] != 0.0))
                .unwrap_or(i)
        })
        .collect()
}

/// Signed terminal multipliers `ν_i = λ⁺_i - λ⁻_i` (rows `y - t - tol <= 0`, `t - y - tol <= 0`).
fn terminal_nu(lam_in: &[f64]) -> Vec<f64> {
    lam_in.chunks(2).map(|c| c[0] - c[1]).collect()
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

type Blocks = (
    DVector<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    DMatrix<f64>,
    Option<DMatrix<f64>>,
);

impl Collocation<'_> {
    /// Defect of an interval and its Jacobian blocks w.r.t. `x_k, u_k, x_{k+1}, u_{k+1}` and (HS)
    /// the midpoint input, from the knots' continuous linearizations.
    fn interval(
        &self,
        l0: &Linearization,
        l1: &Linearization,
        um: Option<&DVector<f64>>,
    ) -> Blocks {
        let h = self.c.h;
        let nx = self.c.nx;
        let eye = DMatrix::<f64>::identity(nx, nx);
        match um {
            Some(um) => {
                let xm = (&l0.x0 + &l1.x0) * 0.5 + (&l0.f0 - &l1.f0) * (h / 8.0);
                let lm = self.c.dyn_.linearize_state(&xm, um, None);
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &lm.f0 * 4.0 + &l1.f0) * (h / 6.0);
                let am4 = &lm.a * 4.0;
                let jx0 = -&eye - (&l0.a + &am4 * (&eye * 0.5 + &l0.a * (h / 8.0))) * (h / 6.0);
                let ju0 = -(&l0.b + &am4 * &l0.b * (h / 8.0)) * (h / 6.0);
                let jx1 = &eye - (&l1.a + &am4 * (&eye * 0.5 - &l1.a * (h / 8.0))) * (h / 6.0);
                let ju1 = -(&l1.b - &am4 * &l1.b * (h / 8.0)) * (h / 6.0);
                let jum = -&lm.b * (4.0 * h / 6.0);
                (def, jx0, ju0, jx1, ju1, Some(jum))
            }
            None => {
                let def = &l1.x0 - &l0.x0 - (&l0.f0 + &l1.f0) * (h / 2.0);
                let jx0 = -&eye - &l0.a * (h / 2.0);
                let ju0 = -&l0.b * (h / 2.0);
                let jx1 = &eye - &l1.a * (h / 2.0);
                let ju1 = -&l1.b * (h / 2.0);
                (def, jx0, ju0, jx1, ju1, None)
            }
        }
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
        let (nx, nu) = (c.nx, c.nu);
        let mut eq = Vec::with_capacity(c.knots * nx);
        let mut jeq: Vec<Vec<(usize, f64)>> = Vec::with_capacity(c.knots * nx);
        let x_first = s.x(z, 0);
        for i in 0..nx {
            eq.push(x_first[i] - c.x0[i]);
            jeq.push(vec![(s.xi(0) + i, 1.0)]);
        }
        let lins: Vec<_> = (0..c.knots)
            .map(|k| {
                // Outputs only at the last knot (the terminal rows).
                if k + 1 == c.knots {
                    d.linearize(&s.x(z, k), &s.u(z, k), None)
                } else {
                    d.linearize_state(&s.x(z, k), &s.u(z, k), None)
                }
            })
            .collect();
        for k in 0..c.knots - 1 {
            let (l0, l1) = (&lins[k], &lins[k + 1]);
            // Jacobian blocks of the defect w.r.t. x_k, u_k, x_{k+1}, u_{k+1} (and u_m).
            let um = s.simpson.then(|| s.um(z, k));
            let (def, jx0, ju0, jx1, ju1, jum) = s.interval(l0, l1, um.as_ref());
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

    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock> {
        let s = &self.col;
        let c = &s.c;
        let d = c.dyn_;
        let (nx, nu, h, nk) = (c.nx, c.nu, c.h, c.knots);
        let mut out = Vec::new();
        let lam_def = |k: usize| -> Option<DVector<f64>> {
            lam.map(|(le, _)| DVector::from_column_slice(&le[nx + k * nx..nx + (k + 1) * nx]))
        };
        let nu_t: Option<Vec<f64>> = lam.map(|(_, li)| terminal_nu(li));
        let rows: Vec<usize> = c.targets.iter().map(|t| t.0).collect();
        let knot_idx = |k: usize| -> Vec<usize> {
            (s.xi(k)..s.xi(k) + nx)
                .chain(s.ui(k)..s.ui(k) + nu)
                .collect()
        };
        if !s.simpson {
            // Trapezoidal: block diagonal per knot, φ_k = σ_kᵀ f(x_k, u_k) (+ νᵀ y(x_N) at the
            // end) with σ_k = -h/2 (λ_{k-1} + λ_k).
            for k in 0..nk {
                let idx = knot_idx(k);
                let blk = lam.and_then(|_| {
                    let mut sigma = DVector::zeros(nx);
                    if k > 0 {
                        sigma += lam_def(k - 1)?;
                    }
                    if k + 1 < nk {
                        sigma += lam_def(k)?;
                    }
                    sigma *= -h / 2.0;
                    let last = k + 1 == nk && !rows.is_empty();
                    let nu_t = nu_t.clone();
                    let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                    let grad = |v: &[f64]| -> Option<DVector<f64>> {
                        let (x, u) = (
                            DVector::from_column_slice(&v[..nx]),
                            DVector::from_column_slice(&v[nx..]),
                        );
                        let l = if last {
                            d.linearize(&x, &u, None)
                        } else {
                            d.linearize_state(&x, &u, None)
                        };
                        let mut g = DVector::zeros(nx + nu);
                        g.rows_mut(0, nx).copy_from(&(l.a.transpose() * &sigma));
                        g.rows_mut(nx, nu).copy_from(&(l.b.transpose() * &sigma));
                        if last {
                            let nu_t = nu_t.as_ref()?;
                            for (r, &yi) in rows.iter().enumerate() {
                                for j in 0..nx {
                                    g[j] += nu_t[r] * l.c[(yi, j)];
                                }
                            }
                        }
                        Some(g)
                    };
                    fd_hessian(&v, &grad)
                });
                out.push((idx, blk));
            }
            return out;
        }
        // Hermite-Simpson: one element per interval (x_k, u_k, x_{k+1}, u_{k+1}, u_m), and the
        // terminal state.
        for k in 0..nk - 1 {
            let mut idx = knot_idx(k);
            idx.extend(knot_idx(k + 1));
            idx.extend(s.mi(k)..s.mi(k) + nu);
            let blk = lam.and_then(|_| {
                let lk = lam_def(k)?;
                let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                let grad = |v: &[f64]| -> Option<DVector<f64>> {
                    let b = nx + nu;
                    let l0 = d.linearize_state(
                        &DVector::from_column_slice(&v[..nx]),
                        &DVector::from_column_slice(&v[nx..b]),
                        None,
                    );
                    let l1 = d.linearize_state(
                        &DVector::from_column_slice(&v[b..b + nx]),
                        &DVector::from_column_slice(&v[b + nx..2 * b]),
                        None,
                    );
                    let um = DVector::from_column_slice(&v[2 * b..]);
                    let (_, jx0, ju0, jx1, ju1, jum) = s.interval(&l0, &l1, Some(&um));
                    let mut g = DVector::zeros(v.len());
                    g.rows_mut(0, nx).copy_from(&(jx0.transpose() * &lk));
                    g.rows_mut(nx, nu).copy_from(&(ju0.transpose() * &lk));
                    g.rows_mut(b, nx).copy_from(&(jx1.transpose() * &lk));
                    g.rows_mut(b + nx, nu).copy_from(&(ju1.transpose() * &lk));
                    g.rows_mut(2 * b, nu).copy_from(&(jum?.transpose() * &lk));
                    Some(g)
                };
                fd_hessian(&v, &grad)
            });
            out.push((idx, blk));
        }
        if !rows.is_empty() {
            let idx: Vec<usize> = (s.xi(nk - 1)..s.xi(nk - 1) + nx).collect();
            let blk = nu_t.as_ref().and_then(|nu_t| {
                let v: Vec<f64> = idx.iter().map(|&i| z[i]).collect();
                let u = s.u(z, nk - 1);
                let grad = |v: &[f64]| -> Option<DVector<f64>> {
                    let l = d.linearize(&DVector::from_column_slice(v), &u, None);
                    let mut g = DVector::zeros(nx);
                    for (r, &yi) in rows.iter().enumerate() {
                        for j in 0..nx {
                            g[j] += nu_t[r] * l.c[(yi, j)];
                        }
                    }
                    Some(g)
                };
                fd_hessian(&v, &grad)
            });
            out.push((idx, blk));
        }
        out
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
    /// Gradient of `Σ_i ν_i y_i(x_N(u))` over the terminal targets (adjoint sweep).
    fn weighted_gradient(&self, z: &[f64], nu_t: &DVector<f64>) -> Option<DVector<f64>> {
        let c = &self.c;
        let nu = c.nu;
        let dt = c.h / c.substeps as f64;
        let mut x = c.x0.clone();
        let mut lins = Vec::with_capacity((c.knots - 1) * c.substeps);
        for k in 0..c.knots - 1 {
            let u = self.u(z, k);
            for _ in 0..c.substeps {
                let l = c.dyn_.linearize_state(&x, &u, Some(dt));
                x = l.f0;
                lins.push((l.a, l.b));
            }
        }
        if !finite(x.as_slice()) {
            return None;
        }
        let cy = c.dyn_.linearize(&x, &DVector::zeros(nu), None).c;
        let mut sv = DMatrix::zeros(1, c.nx);
        for (r, t) in c.targets.iter().enumerate() {
            for j in 0..c.nx {
                sv[(0, j)] += nu_t[r] * cy[(t.0, j)];
            }
        }
        let mut g = DVector::zeros(self.n());
        for k in (0..c.knots - 1).rev() {
            for j in (0..c.substeps).rev() {
                let (a, b) = &lins[k * c.substeps + j];
                let sb = &sv * b;
                for q in 0..nu {
                    g[k * nu + q] += sb[(0, q)];
                }
                sv = &sv * a;
            }
        }
        finite(g.as_slice()).then_some(g)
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
                let l = c.dyn_.linearize_state(&x, &u, Some(dt));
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
    fn quasi_newton(&self) -> bool {
        true
    }
    fn hessian_blocks(&self, z: &[f64], lam: Option<(&[f64], &[f64])>) -> Vec<HessBlock> {
        let idx: Vec<usize> = (0..self.s.n()).collect();
        let blk = lam.and_then(|(_, li)| {
            let nu_t = DVector::from_vec(terminal_nu(li));
            let grad = |v: &[f64]| self.s.weighted_gradient(v, &nu_t);
            fd_hessian(z, &grad)
        });
        vec![(idx, blk)]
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

const PROX: f64 = 1e-10;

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
/// linearisation (the slacks follow the step variables). `delta` bounds each input entry of the
/// step (trust region; infinite: none).
fn build_qp(
    tr: &dyn Transcription,
    z: &[f64],
    res: &Residuals,
    jac: &Jacobian,
    elastic: Option<f64>,
    delta: f64,
    hess: &[(usize, usize, f64)],
) -> crate::qp::Qp {
    let n = z.len();
    let m_in = res.ineq.len();
    let n_all = if elastic.is_some() { n + m_in } else { n };
    let w = tr.weights();
    let mut b = QpBuilder::new(n_all);
    for i in 0..n {
        // A tiny proximal term keeps P positive definite (states have no cost); it shortens the
        // step by a relative 1e-10 and leaves the fixed point (p = 0) alone.
        b.hess(i, i, 2.0 * w[i] + PROX);
        b.lin(i, 2.0 * w[i] * z[i]);
    }
    for &(i, j, v) in hess {
        b.hess(i, j, v);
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
        b.le(vec![(i, 1.0)], (hi - z[i]).min(delta));
        b.le(vec![(i, -1.0)], (z[i] - lo).min(delta));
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

/// The constraint-curvature entries of the QP Hessian at multipliers `lam` (previous QP):
/// the exact element Hessians when `2W + H_c + ρ J_aᵀ J_a` is positive definite for some `ρ`
/// (`J_a`: the equality rows and the terminal rows with a nonzero multiplier; on the linearised
/// active set the term `ρ |J_a p|²` is constant, so the QP's minimiser is the one of the exact
/// Hessian), else the PSD-projected element Hessians. Returns the entries and a label.
fn curvature(
    tr: &dyn Transcription,
    z: &[f64],
    lam: Option<(&[f64], &[f64])>,
    jac: &Jacobian,
    rho_hint: &mut f64,
) -> (Vec<(usize, usize, f64)>, &'static str) {
    let Some((le, li)) = lam else {
        return (block_entries(&tr.hessian_blocks(z, None), false), "gn");
    };
    let n = z.len();
    let w = tr.weights();
    let blocks = tr.hessian_blocks(z, lam);
    let hx = block_entries(&blocks, false);
    let mut hd = DMatrix::<f64>::zeros(n, n);
    for i in 0..n {
        hd[(i, i)] = 2.0 * w[i] + PROX;
    }
    for &(i, j, v) in &hx {
        hd[(i, j)] += v;
        if i != j {
            hd[(j, i)] += v;
        }
    }
    if !finite(hd.as_slice()) {
        return (block_entries(&blocks, true), "projected");
    }
    let mut work = vec![0.0; n * n];
    if positive_definite(&hd, None, &envelope(n, &[&hd]), &mut work) {
        return (hx, "exact");
    }
    let lmax = le.iter().chain(li).fold(0.0f64, |m, v| m.max(v.abs()));
    let mut g = DMatrix::<f64>::zeros(n, n);
    let active = jac.eq.iter().chain(
        jac.ineq
            .iter()
            .zip(li)
            .filter(|(_, l)| l.abs() > 1e-9 * (1.0 + lmax))
            .map(|(r, _)| r),
    );
    for row in active {
        for &(a, va) in row {
            for &(b, vb) in row {
                g[(a, b)] += va * vb;
            }
        }
    }
    let dmax = (0..n).fold(0.0f64, |m, i| m.max(hd[(i, i)].abs()));
    let gmax = (0..n).fold(0.0f64, |m, i| m.max(g[(i, i)]));
    if gmax > 0.0 {
        let first = envelope(n, &[&hd, &g]);
        let s0 = dmax.max(1e-12) / gmax;
        // Start just below the last penalty that worked (the augmentation changes slowly).
        let mut rho = if *rho_hint > 0.0 {
            (0.1 * *rho_hint).max(1e-2 * s0)
        } else {
            1e-2 * s0
        };
        while rho <= 1e8 * s0 {
            if positive_definite(&hd, Some((&g, rho)), &first, &mut work) {
                *rho_hint = rho;
                let mut out = hx;
                for j in 0..n {
                    for i in 0..=j {
                        if g[(i, j)] != 0.0 {
                            out.push((i, j, rho * g[(i, j)]));
                        }
                    }
                }
                return (out, "augmented");
            }
            rho *= 10.0;
        }
    }
    (block_entries(&blocks, true), "projected")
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
    let trace = std::env::var_os("TRAJOPT_TRACE").is_some();
    let n = z.len();
    let boxes = tr.boxes().to_vec();
    let mut mu = 0.0f64;
    let mut rho = 0.0f64;
    let mut delta = f64::INFINITY;
    let mut lam_prev: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut rho_aug = 0.0f64;
    // Previous iterate and its constraint Jacobian (BFGS), and the BFGS matrix.
    let mut prev: Option<(Vec<f64>, Jacobian)> = None;
    let mut bfgs = DMatrix::<f64>::from_diagonal(&DVector::from_iterator(
        n,
        (0..n).map(|i| 2.0 * w[i] + PROX),
    ));
    let mut status = String::new();
    let mut converged = false;
    let mut iterations = 0;
    let step_tol = 1e3 * tol;
    for it in 0..max_iter {
        iterations = it + 1;
        let t_lin = Instant::now();
        let Some((res, jac)) = tr.linearize(&z) else {
            status = format!("non-finite dynamics or derivatives at iteration {it}");
            break;
        };
        let viol = res.max().max(bound_violation(&boxes, &z));
        let d_lin = t_lin.elapsed();
        let t_hess = Instant::now();
        let (hess, hess_kind) = if tr.quasi_newton() {
            // Damped BFGS (Powell) on the Lagrangian Hessian, from the objective's 2W.
            if let (Some((z_old, jac_old)), Some((le, li))) = (&prev, &lam_prev) {
                let jt_lam = |j: &Jacobian| {
                    let mut g = vec![0.0; n];
                    for (row, l) in j.eq.iter().zip(le).chain(j.ineq.iter().zip(li)) {
                        for &(c, v) in row {
                            g[c] += v * l;
                        }
                    }
                    g
                };
                let (g1, g0) = (jt_lam(&jac), jt_lam(jac_old));
                let sv = DVector::from_iterator(n, (0..n).map(|i| z[i] - z_old[i]));
                let mut yv =
                    DVector::from_iterator(n, (0..n).map(|i| 2.0 * w[i] * sv[i] + g1[i] - g0[i]));
                let bs = &bfgs * &sv;
                let sbs = sv.dot(&bs);
                let sy = sv.dot(&yv);
                if sbs > 1e-300 && finite(yv.as_slice()) {
                    if sy < 0.2 * sbs {
                        let theta = 0.8 * sbs / (sbs - sy);
                        yv = &yv * theta + &bs * (1.0 - theta);
                    }
                    let sy = sv.dot(&yv);
                    bfgs += &yv * yv.transpose() / sy - &bs * bs.transpose() / sbs;
                }
            }
            let mut out = Vec::with_capacity(n * (n + 1) / 2);
            for j in 0..n {
                for i in 0..=j {
                    let base = if i == j { 2.0 * w[i] + PROX } else { 0.0 };
                    out.push((i, j, bfgs[(i, j)] - base));
                }
            }
            (out, "bfgs")
        } else {
            curvature(
                tr,
                &z,
                lam_prev.as_ref().map(|(a, b)| (a.as_slice(), b.as_slice())),
                &jac,
                &mut rho_aug,
            )
        };
        let d_hess = t_hess.elapsed();
        let t_qp = Instant::now();
        let gmax = (0..n).fold(0.0f64, |m, i| m.max((2.0 * w[i] * z[i]).abs()));
        let mut sol = solver.solve(&build_qp(tr, &z, &res, &jac, None, delta, &hess));
        let mut elastic = None;
        if matches!(sol.status, QpStatus::PrimalInfeasible) {
            // Inconsistent linearisation (or trust region): elastic mode, L1-penalised slacks on
            // the nonlinear inequality rows.
            if rho == 0.0 {
                rho = 10.0 * (1.0 + mu.max(gmax));
            }
            sol = solver.solve(&build_qp(tr, &z, &res, &jac, Some(rho), delta, &hess));
            // Steering: raise the penalty until the step removes at least a tenth of the
            // violation in the linearisation (or the penalty is at its cap).
            let c1 = res.l1();
            while sol.status.is_ok()
                && rho < 1e8
                && c1 - linear_l1(&res, &jac, &sol.x[..n]) < 0.1 * c1
            {
                rho *= 10.0;
                sol = solver.solve(&build_qp(tr, &z, &res, &jac, Some(rho), delta, &hess));
            }
            elastic = Some(rho);
        }
        if !sol.status.is_ok() && !matches!(sol.status, QpStatus::PrimalInfeasible) {
            // Numerical trouble: once more in elastic mode inside a smaller trust region.
            if rho == 0.0 {
                rho = 10.0 * (1.0 + mu.max(gmax));
            }
            let pu_prev = if delta.is_finite() { delta } else { 1.0 };
            let d2 = 0.5 * pu_prev;
            let sol2 = solver.solve(&build_qp(tr, &z, &res, &jac, Some(rho), d2, &hess));
            if trace {
                eprintln!(
                    "sqp {it:>3}: QP {} -> elastic retry in delta {d2:.2e}: {}",
                    sol.status.describe(),
                    sol2.status.describe()
                );
            }
            if sol2.status.is_ok() {
                sol = sol2;
                elastic = Some(rho);
                delta = d2;
            }
        }
        if !sol.status.is_ok() {
            status = format!(
                "QP {} at iteration {it} (violation {viol:.2e})",
                sol.status.describe()
            );
            break;
        }
        let d_qp = t_qp.elapsed();
        let p = sol.x[..n].to_vec();
        let pmax = p.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let pu_max = boxes.iter().fold(0.0f64, |m, b| m.max(p[b.0].abs()));
        let zmax = z.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let tr_active = pu_max >= 0.999 * delta;
        let small = pmax <= step_tol * (1.0 + zmax) && !tr_active;
        if viol <= tol && small && elastic.is_none() {
            converged = true;
            status =
                format!("converged in {it} iterations (violation {viol:.2e}, step {pmax:.2e})");
            iterations = it;
            break;
        }
        if small && viol > tol && elastic.is_some() {
            if rho < 1e8 {
                rho *= 10.0;
                continue;
            }
            status = format!(
                "stalled at violation {viol:.2e} (iteration {it}): the linearised constraints stay \
                 inconsistent, the terminal conditions look unreachable"
            );
            break;
        }
        // Penalty from the multipliers of the nonlinear rows (equalities, then the terminal rows).
        let n_nl = res.eq.len() + res.ineq.len();
        let lam = sol.z[..n_nl].iter().fold(0.0f64, |m, v| m.max(v.abs()));
        lam_prev = Some((
            sol.z[..res.eq.len()].to_vec(),
            sol.z[res.eq.len()..n_nl].to_vec(),
        ));
        // Powell's update: the penalty follows the multipliers down as well as up (a penalty
        // left at an early, large value makes the line search reject useful steps).
        mu = if elastic.is_some() {
            mu.max(rho)
        } else {
            (1.1 * lam + 1e-8).max(0.5 * (mu + 1.1 * lam))
        };
        let c1 = res.l1();
        let c1_lin = linear_l1(&res, &jac, &p);
        let grad_p: f64 = (0..n).map(|i| 2.0 * w[i] * z[i] * p[i]).sum();
        let php: f64 = (0..n).map(|i| 2.0 * w[i] * p[i] * p[i]).sum();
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
            project(&boxes, &mut zn);
            zn
        };
        let eta = 1e-4;
        let mut accepted: Option<(Vec<f64>, f64)> = None;
        let full = trial(1.0, &p);
        if merit(&full, mu) <= phi0 + eta * dphi {
            accepted = Some((full, 1.0));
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
            let sol2 = solver.solve(&build_qp(tr, &z, &rs, &jac, elastic, delta, &hess));
            if sol2.status.is_ok() {
                let soc = trial(1.0, &sol2.x[..n]);
                if merit(&soc, mu) <= phi0 + eta * dphi {
                    accepted = Some((soc, 1.0));
                }
            }
        }
        if accepted.is_none() && dphi < 0.0 {
            let mut alpha = 0.5;
            while alpha > 1e-4 {
                let zn = trial(alpha, &p);
                if merit(&zn, mu) <= phi0 + eta * alpha * dphi {
                    accepted = Some((zn, alpha));
                    break;
                }
                alpha *= 0.5;
            }
        }
        if trace {
            eprintln!(
                "sqp {it:>3}: {hess_kind} J {:.6e} viol {viol:.3e} |p| {pmax:.3e} |p_u| {pu_max:.3e} delta {delta:.2e} lam {lam:.2e} mu {mu:.3e} elastic {elastic:?} qp {} ({} it) alpha {:?} [lin {d_lin:.1?} hess {d_hess:.1?} qp {d_qp:.1?}]",
                objective(&w, &z),
                sol.status.describe(),
                sol.iterations,
                accepted.as_ref().map(|a| a.1)
            );
        }
        // Trust region on the input entries of the step: shrink it to what the line search could
        // use, widen it after full steps that reached it.
        match accepted {
            Some((zn, alpha)) => {
                if tr.quasi_newton() {
                    prev = Some((z.clone(), jac));
                }
                z = zn;
                if alpha < 1.0 {
                    delta = alpha.max(0.1) * pu_max;
                } else if tr_active {
                    delta *= 2.0;
                }
            }
            None => delta = 1e-2 * pu_max,
        }
        if delta < 1e-12 {
            status = format!(
                "line search failed at iteration {it} (violation {viol:.2e}, step {pmax:.2e})"
            );
            break;
        }
    }
    let violation = tr
        .residuals(&z)
        .map(|r| r.max())
        .unwrap_or(f64::NAN)
        .max(bound_violation(&boxes, &z));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The envelope Cholesky test agrees with nalgebra's dense Cholesky on banded, arrow-shaped
    /// and dense symmetric matrices, definite and indefinite, with and without `rho g`.
    #[test]
    fn envelope_cholesky_agrees_with_the_dense_one() {
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let n = 30;
        let mut agreed = [0usize; 2];
        for case in 0..60 {
            let band = [2, 5, n][case % 3];
            let arrow = case % 4 == 0;
            let mut a = DMatrix::<f64>::zeros(n, n);
            let mut g = DMatrix::<f64>::zeros(n, n);
            for i in 0..n {
                for j in 0..=i {
                    if i - j <= band || (arrow && i >= n - 3) {
                        let v = rnd();
                        a[(i, j)] = v;
                        a[(j, i)] = v;
                        if i - j <= band / 2 {
                            g[(i, j)] = rnd();
                        }
                    }
                }
            }
            // Shift the diagonal around the definiteness boundary.
            let shift = (case % 5) as f64 * 0.6;
            for i in 0..n {
                a[(i, i)] += shift;
            }
            // g g' keeps the band of g (lower, half the width).
            let gg = &g * g.transpose();
            let rho = 0.1 * (case % 3) as f64;
            let dense = (&a + &gg * rho).cholesky().is_some();
            let first = envelope(n, &[&a, &gg]);
            let mut work = vec![0.0; n * n];
            let env = positive_definite(&a, Some((&gg, rho)), &first, &mut work);
            assert_eq!(env, dense, "case {case}");
            agreed[dense as usize] += 1;
        }
        // Both verdicts occurred.
        assert!(agreed[0] > 5 && agreed[1] > 5, "{agreed:?}");
    }
}

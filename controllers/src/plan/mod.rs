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
//! a [`PlanStatus`] saying why (not an error).
//!
//! Setting the environment variable `TRAJOPT_TRACE` prints one line per SQP iteration to stderr
//! (Hessian kind, objective, violation, step, trust region, multipliers, penalty, line search,
//! timings).
//!
//! Initial guess: `u = 0` (projected onto the box), `x = x0` at every knot.

mod collocation;
mod ik;
mod problem;
mod shooting;
mod sqp;
mod transcription;

pub use ik::solve_outputs;
pub use problem::{Method, Plan, PlanProblem, PlanStatus, Target};

use collocation::*;
use shooting::*;
use sqp::*;
use transcription::*;

use crate::model::{Dynamics, Linearization, ModelError};
use crate::solve::qp::{QpBuilder, QpSettings, QpSolution, QpSolver, QpStatus};
use crate::ControlError;
use nalgebra::{DMatrix, DVector};
use std::time::{Duration, Instant};

/// Solves a planning problem. Validation errors are [`ControlError::Config`] (naming the field)
/// or [`ControlError::Dimension`]; a solve that does not converge is returned with
/// a [`PlanStatus`] other than `Converged`.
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
    p.status = out.status;
    p.constraint_violation = out.violation;
    p.objective = objective(tr.weights(), &out.z);
    p.solve_time = start.elapsed();
    Ok(p)
}

#[cfg(test)]
mod tests;

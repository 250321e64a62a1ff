//! A planning problem (model, horizon, bounds, targets, method) and its plan.

use super::*;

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
    /// How the solve ended.
    pub status: PlanStatus,
}

/// How a planning solve ended. Only [`PlanStatus::Converged`] met the tolerances; the others
/// still return the last iterate.
#[derive(Debug, Clone, PartialEq)]
pub enum PlanStatus {
    /// Violation and step within tolerance (`step`: the last step's largest entry).
    Converged {
        /// Largest entry of the last SQP step.
        step: f64,
    },
    /// The iteration cap was reached.
    IterationLimit,
    /// The elastic phase stalled: the linearised constraints stay inconsistent (the terminal
    /// conditions look unreachable).
    Stalled {
        /// SQP iteration.
        iteration: usize,
    },
    /// The trust region collapsed: the line search found no decrease.
    LineSearchFailed {
        /// SQP iteration.
        iteration: usize,
        /// Largest entry of the rejected step.
        step: f64,
    },
    /// A QP failed (its status described).
    QpFailed {
        /// SQP iteration.
        iteration: usize,
        /// The QP solver's status.
        qp: String,
    },
    /// The dynamics or their derivatives were not finite at an iterate, or the model could not
    /// be evaluated there.
    NonFinite {
        /// SQP iteration.
        iteration: usize,
    },
    /// The QP solver's settings were rejected.
    QpSettings(String),
}

impl PlanStatus {
    /// Whether the solve met its tolerances.
    pub fn converged(&self) -> bool {
        matches!(self, PlanStatus::Converged { .. })
    }
}

impl std::fmt::Display for PlanStatus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PlanStatus::Converged { step } => write!(f, "converged (step {step:.2e})"),
            PlanStatus::IterationLimit => write!(f, "iteration limit reached"),
            PlanStatus::Stalled { iteration } => write!(
                f,
                "stalled at iteration {iteration}: the linearised constraints stay inconsistent, \
                 the terminal conditions look unreachable"
            ),
            PlanStatus::LineSearchFailed { iteration, step } => write!(
                f,
                "line search failed at iteration {iteration} (step {step:.2e})"
            ),
            PlanStatus::QpFailed { iteration, qp } => write!(f, "QP {qp} at iteration {iteration}"),
            PlanStatus::NonFinite { iteration } => write!(
                f,
                "non-finite or failed dynamics or derivatives at iteration {iteration}"
            ),
            PlanStatus::QpSettings(e) => write!(f, "QP settings: {e}"),
        }
    }
}

impl Plan {
    /// Whether the SQP met its tolerances.
    pub fn converged(&self) -> bool {
        self.status.converged()
    }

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

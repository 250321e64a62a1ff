//! The plain data that crosses the seam between the closed loop and a controller.

use nalgebra::{DMatrix, DVector};
use std::time::Duration;

/// What a controller measures at a sample: signal values in the order of
/// [`Signals::measured`]; `x` is the measured state in the model's coordinates when the loop
/// provides one (model-based controllers), else empty.
#[derive(Debug, Clone, Default)]
pub struct Observation {
    /// Measured signals (sensor noise and delay included), in [`Signals::measured`] order.
    pub y: DVector<f64>,
    /// Measured state `x = (q, v)` in the model's coordinates (empty when no model is set up).
    pub x: DVector<f64>,
}

/// The reference over the horizon a controller asked for: `values[k]` is the reference at
/// `t + k * dt`, in [`Signals::reference`] order; `values[0]` is the reference now.
#[derive(Debug, Clone, Default)]
pub struct Preview {
    /// Spacing of the samples (the control period).
    pub dt: f64,
    /// Reference samples, at least one.
    pub values: Vec<DVector<f64>>,
}

impl Preview {
    /// `Err(ControlError::Dimension)` for a preview without samples (a misuse of the seam:
    /// [`Preview::at`] needs one).
    pub fn check_not_empty(&self) -> Result<(), ControlError> {
        if self.values.is_empty() {
            Err(ControlError::Dimension(
                "the reference preview is empty".into(),
            ))
        } else {
            Ok(())
        }
    }

    /// Reference at sample `k`, holding the last sample beyond the preview.
    pub fn at(&self, k: usize) -> &DVector<f64> {
        &self.values[k.min(self.values.len() - 1)]
    }
}

/// Names of the signals a controller works with, fixed when it is built.
#[derive(Debug, Clone, Default)]
pub struct Signals {
    /// Measured signal names, e.g. `pole.q`, `cart.v`, `base.x`, `tip.y`.
    pub measured: Vec<String>,
    /// Reference channel names (each one a measured signal name it tracks).
    pub reference: Vec<String>,
    /// Actuated joints, in the order of [`Command::u`].
    pub actuated: Vec<String>,
    /// Effort bound of each actuated joint (infinite where the robot gives none).
    pub effort_limit: Vec<f64>,
    /// Control period (s).
    pub period: f64,
}

impl Signals {
    /// Index of a measured signal.
    pub fn measured_index(&self, name: &str) -> Result<usize, ControlError> {
        self.measured.iter().position(|s| s == name).ok_or_else(|| {
            ControlError::Config(format!(
                "no measured signal '{name}' (available: {})",
                self.measured.join(", ")
            ))
        })
    }

    /// Index of a reference channel.
    pub fn reference_index(&self, name: &str) -> Result<usize, ControlError> {
        self.reference
            .iter()
            .position(|s| s == name)
            .ok_or_else(|| {
                ControlError::Config(format!(
                    "no reference channel '{name}' (the reference has: {})",
                    self.reference.join(", ")
                ))
            })
    }

    /// Index of an actuated joint.
    pub fn actuated_index(&self, name: &str) -> Result<usize, ControlError> {
        self.actuated.iter().position(|s| s == name).ok_or_else(|| {
            ControlError::Config(format!(
                "no actuated joint '{name}' (actuated: {})",
                self.actuated.join(", ")
            ))
        })
    }
}

/// How the step's optimisation (if any) ended.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum SolveStatus {
    /// No optimisation in this controller (PID, open loop).
    #[default]
    NotApplicable,
    /// Solved to tolerance.
    Solved,
    /// Stopped at an iteration or time limit with a usable iterate.
    MaxIterations,
    /// The solver failed; the command is a fallback (shifted previous plan or a safe input).
    Fallback(String),
    /// The controller's model could not be evaluated (non-finite state, singular mass matrix,
    /// ...); the command is the controller's fallback. The reason names the error and the
    /// fallback applied.
    ModelError(String),
}

impl SolveStatus {
    /// Short label for logs and tables.
    pub fn label(&self) -> &str {
        match self {
            SolveStatus::NotApplicable => "n/a",
            SolveStatus::Solved => "solved",
            SolveStatus::MaxIterations => "max_iterations",
            SolveStatus::Fallback(_) => "fallback",
            SolveStatus::ModelError(_) => "model_error",
        }
    }

    /// Numeric code for the trajectory CSV: 0 n/a, 1 solved, 2 max iterations, 3 fallback,
    /// 4 model error.
    pub fn code(&self) -> u8 {
        match self {
            SolveStatus::NotApplicable => 0,
            SolveStatus::Solved => 1,
            SolveStatus::MaxIterations => 2,
            SolveStatus::Fallback(_) => 3,
            SolveStatus::ModelError(_) => 4,
        }
    }
}

/// Per-step diagnostics.
#[derive(Debug, Clone, Default)]
pub struct Diagnostics {
    /// Time the controller spent in `step` (measured by the controller around its solve).
    pub solve_time: Duration,
    /// Solver iterations (0 when there is no solver).
    pub iterations: u32,
    /// Solver outcome.
    pub status: SolveStatus,
    /// Predicted trajectory (one column a future sample), when the controller has one.
    pub predicted: Option<DMatrix<f64>>,
    /// Planned inputs (one column a sample from now, as they would be applied), when the
    /// controller has a plan.
    pub planned_inputs: Option<DMatrix<f64>>,
    /// Further named values logged as `ctrl.<name>` (fixed names, in a fixed order per controller).
    pub extra: Vec<(&'static str, f64)>,
    /// Wall-clock parts of the step in seconds (e.g. linearisation, QP), logged to
    /// `solve_times.csv` beside `solve_time`: they vary run to run, so they stay out of the
    /// deterministic trajectory.
    pub timings: Vec<(&'static str, f64)>,
}

/// A controller's output for one control period.
#[derive(Debug, Clone, Default)]
pub struct Command {
    /// Efforts on the actuated joints, in [`Signals::actuated`] order (before plant saturation).
    pub u: DVector<f64>,
    /// Diagnostics of the step.
    pub diag: Diagnostics,
}

/// Misuse of a controller: bad configuration or wrong dimensions. A failed solve is not an error
/// (it is a [`SolveStatus::Fallback`]).
#[derive(Debug, Clone, thiserror::Error)]
pub enum ControlError {
    /// The configuration does not fit the robot or the signals.
    #[error("controller configuration: {0}")]
    Config(String),
    /// A vector had the wrong length.
    #[error("dimension mismatch: {0}")]
    Dimension(String),
    /// The controller cannot go on (e.g. non-finite measurement).
    #[error("{0}")]
    Failed(String),
    /// The model failed where the controller has no fallback (at construction, in a planner).
    #[error("model: {0}")]
    Model(#[from] crate::model::ModelError),
}

/// A controller stepped once per control period.
pub trait Controller {
    /// Short name, e.g. `pid`.
    fn name(&self) -> &str;

    /// Number of reference samples the controller wants to see (1 = now only).
    fn preview_len(&self) -> usize {
        1
    }

    /// Called once before the first step with the first observation.
    fn reset(&mut self, _obs: &Observation) {}

    /// One control step: measurement and reference in, effort out.
    fn step(
        &mut self,
        t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError>;

    /// Settings worth echoing into the run summary (e.g. gains found by auto-tuning).
    fn report(&self) -> Vec<(String, f64)> {
        Vec::new()
    }
}

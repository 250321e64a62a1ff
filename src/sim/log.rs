//! What a run produced: its status and one record per control step, as plain data.

use crate::world::{ControllerKind, ControllerSpec};
use nalgebra::{DVector, Isometry3, Vector3};

/// How a run ended.
#[derive(Debug, Clone, PartialEq)]
pub enum RunStatus {
    Ok,
    /// A failure condition of the world was met (or the state became non-finite).
    Failed(String),
    /// The controller returned an error or a non-finite effort, or its model failed (the
    /// fallback steps ran; the reason names the first model error).
    ControllerError(String),
    /// SIGINT or SIGTERM asked the run to stop (the reason names the signal and the time).
    Interrupted(String),
}

impl RunStatus {
    /// `ok`, `failed: reason` or `controller_error: reason`.
    pub fn text(&self) -> String {
        match self {
            RunStatus::Ok => "ok".into(),
            RunStatus::Failed(r) => format!("failed: {r}"),
            RunStatus::ControllerError(r) => format!("controller_error: {r}"),
            RunStatus::Interrupted(r) => format!("interrupted: {r}"),
        }
    }
}

/// One control step of the log: the state at `t` and the effort held over `[t, t + period)`.
#[derive(Debug, Clone)]
pub struct Record {
    pub t: f64,
    /// True plant signals (layout [`RunLog::signals`]).
    pub truth: DVector<f64>,
    /// Measured signals (same layout).
    pub measured: DVector<f64>,
    /// Reference now (layout [`RunLog::reference`]).
    pub reference: DVector<f64>,
    /// Commanded effort per actuated joint (before plant saturation).
    pub u: DVector<f64>,
    /// The effort the actuators gave for `u` (the world's `[[faults.actuator]]` applied; before
    /// the plant's input delay and saturation). Equal to `u` without actuator faults.
    pub applied: DVector<f64>,
    /// True if the plant clipped any effort during this period.
    pub saturated: bool,
    pub status: u8,
    pub iterations: u32,
    pub extra: Vec<f64>,
    /// World pose of every link frame at `t` (layout [`RunLog::links`]): the report's replay.
    pub poses: Vec<Isometry3<f64>>,
    /// Wall time of the controller step (s); not part of the deterministic trajectory.
    pub solve_time: f64,
    /// The controller's own wall-clock parts of the step (s), layout [`RunLog::timing_names`].
    pub timings: Vec<f64>,
}

/// Everything a run produced, as plain data.
#[derive(Debug, Clone)]
pub struct RunLog {
    pub world: String,
    pub controller: ControllerKind,
    /// The controller as it ran (settings with their defaults, tuned gains in place).
    pub spec: ControllerSpec,
    pub signals: Vec<String>,
    pub reference: Vec<String>,
    pub joints: Vec<String>,
    /// Link names of the plant's robot, in description order (the layout of [`Record::poses`]).
    pub links: Vec<String>,
    pub extra_names: Vec<String>,
    /// True when the world has actuator faults: trajectory.csv then has `applied.<joint>`.
    pub actuator_faults: bool,
    /// Names of the controller's step timings (`solve_times.csv` columns `ctrl.<name>`).
    pub timing_names: Vec<String>,
    pub records: Vec<Record>,
    pub status: RunStatus,
    pub wall_time: f64,
    pub period: f64,
    /// Steps whose command was a solver fallback.
    pub fallback_steps: usize,
    /// Steps whose command was the controller's fallback after a model error.
    pub model_error_steps: usize,
    /// How often the world's `[faults]` acted.
    pub faults: super::FaultCounts,
    /// Values the controller reports (tuned gains, settings).
    pub controller_report: Vec<(String, f64)>,
    /// What the plant could not model as asked (e.g. joint friction).
    pub warnings: Vec<String>,
    /// Plant total momentum (linear, angular about the world origin) at the start and at the end.
    pub momentum: [(Vector3<f64>, Vector3<f64>); 2],
    /// Largest distance of the momentum (linear, angular) from its start value, over the
    /// momentum read at the end of every control period.
    pub momentum_max_deviation: (f64, f64),
}

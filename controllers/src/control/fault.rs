//! Why a controller's step applies its fallback instead of its law: the model failed, or a solve
//! or a check did. The step reports it as a [`SolveStatus`] naming the fallback applied.

use crate::model::ModelError;
use crate::seam::SolveStatus;

/// Why a step's command is the controller's fallback.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The model could not be evaluated (non-finite state, singular mass matrix, ...).
    Model(ModelError),
    /// A solve or a check of its result failed.
    Solve(String),
}

impl Fault {
    /// The step's status with the fallback `how` applied: [`SolveStatus::ModelError`] for a
    /// model error, else [`SolveStatus::Fallback`].
    pub fn status(&self, how: &str) -> SolveStatus {
        match self {
            Fault::Model(e) => SolveStatus::ModelError(format!("{e}; applied {how}")),
            Fault::Solve(reason) => SolveStatus::Fallback(format!("{reason}; applied {how}")),
        }
    }
}

impl From<ModelError> for Fault {
    fn from(e: ModelError) -> Self {
        Fault::Model(e)
    }
}

impl From<String> for Fault {
    fn from(reason: String) -> Self {
        Fault::Solve(reason)
    }
}

impl From<&str> for Fault {
    fn from(reason: &str) -> Self {
        Fault::Solve(reason.to_string())
    }
}

impl std::fmt::Display for Fault {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Fault::Model(e) => write!(f, "model error: {e}"),
            Fault::Solve(reason) => f.write_str(reason),
        }
    }
}

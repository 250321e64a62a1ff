//! How a controller reads its model's state from an observation: `Observation::x` when the loop
//! gives it, else the measured signals of the same names.

use crate::{ControlError, Observation, Signals};
use nalgebra::DVector;

/// How the state vector is read from an observation.
#[derive(Debug, Clone)]
pub struct StateReader {
    nx: usize,
    from_y: Option<Vec<usize>>,
    names: Vec<String>,
}

impl StateReader {
    /// Reads the `nx` states named `names`: from `Observation::x` when given, else from the
    /// measured signals when all of them are measured.
    pub fn new(signals: &Signals, names: &[String], nx: usize) -> Result<Self, ControlError> {
        if names.len() != nx {
            return Err(ControlError::Config(format!(
                "state: {} names for {nx} states",
                names.len()
            )));
        }
        let from_y = names
            .iter()
            .map(|n| signals.measured_index(n).ok())
            .collect::<Option<Vec<_>>>();
        Ok(StateReader {
            nx,
            from_y,
            names: names.to_vec(),
        })
    }

    /// The state of an observation; an error when it is missing or not finite.
    pub fn read(&self, obs: &Observation) -> Result<DVector<f64>, ControlError> {
        let x = if !obs.x.is_empty() {
            if obs.x.len() != self.nx {
                return Err(ControlError::Dimension(format!(
                    "Observation::x has {} entries, the model {}",
                    obs.x.len(),
                    self.nx
                )));
            }
            obs.x.clone()
        } else if let Some(idx) = &self.from_y {
            DVector::from_iterator(
                self.nx,
                idx.iter()
                    .map(|&i| obs.y.get(i).copied().unwrap_or(f64::NAN)),
            )
        } else {
            return Err(ControlError::Config(format!(
                "no state: Observation::x is empty and not all of {} are measured",
                self.names.join(", ")
            )));
        };
        if x.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Failed("measured state is not finite".into()));
        }
        Ok(x)
    }
}

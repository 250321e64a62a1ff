//! `open_loop`: an effort schedule per actuated joint, evaluated at each sample and held.

use crate::{Command, ControlError, Controller, Observation, Preview, Profile, Signals};
use nalgebra::DVector;

/// Open-loop effort schedule.
pub struct OpenLoop {
    schedule: Vec<Profile>,
}

impl OpenLoop {
    /// One profile per actuated joint, by joint name; joints not named get zero effort.
    pub fn new(signals: &Signals, schedule: &[(String, Profile)]) -> Result<Self, ControlError> {
        let mut out = vec![Profile::Constant(0.0); signals.actuated.len()];
        for (joint, p) in schedule {
            p.validate()
                .map_err(|e| ControlError::Config(format!("open_loop.{joint}: {e}")))?;
            out[signals.actuated_index(joint)?] = p.clone();
        }
        Ok(OpenLoop { schedule: out })
    }
}

impl Controller for OpenLoop {
    fn name(&self) -> &str {
        "open_loop"
    }

    fn step(&mut self, t: f64, _obs: &Observation, _r: &Preview) -> Result<Command, ControlError> {
        let u =
            DVector::from_iterator(self.schedule.len(), self.schedule.iter().map(|p| p.eval(t)));
        Ok(Command {
            u,
            ..Default::default()
        })
    }
}

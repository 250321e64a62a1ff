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

/// `feedforward`: replays planned efforts given as reference channels `<joint>.u` (e.g. a
/// `[plan]`'s, which are already the mean effort over each control period), held over the period.
/// Joints without a channel get zero effort.
pub struct FeedForward {
    channels: Vec<Option<usize>>,
}

impl FeedForward {
    /// Finds the `<joint>.u` channel of each actuated joint; at least one must exist.
    pub fn new(signals: &Signals) -> Result<Self, ControlError> {
        let channels: Vec<Option<usize>> = signals
            .actuated
            .iter()
            .map(|j| signals.reference_index(&format!("{j}.u")).ok())
            .collect();
        if channels.iter().all(Option::is_none) {
            return Err(ControlError::Config(format!(
                "feedforward needs reference channels <joint>.u (e.g. from [plan] with feedforward = true); the reference has: {}",
                signals.reference.join(", ")
            )));
        }
        Ok(FeedForward { channels })
    }
}

impl Controller for FeedForward {
    fn name(&self) -> &str {
        "feedforward"
    }

    fn step(&mut self, _t: f64, _obs: &Observation, r: &Preview) -> Result<Command, ControlError> {
        let u = DVector::from_iterator(
            self.channels.len(),
            self.channels
                .iter()
                .map(|c| c.map(|i| r.at(0)[i]).unwrap_or(0.0)),
        );
        Ok(Command {
            u,
            ..Default::default()
        })
    }
}

//! A cascade of two controllers of any kinds: the outer controller's output is the setpoint of
//! some of the inner controller's reference channels, and the inner controller drives the joints.
//!
//! The outer controller is built on [`CascadeWiring::outer`]: the same measured signals and
//! reference, and as its "actuated" inputs the inner reference channels it sets (`sets`, each a
//! measured signal name, unbounded), at `every` times the control period. The inner controller is
//! built on [`CascadeWiring::inner`]: the joints, at the control period, with the reference
//! channels plus any set channel the reference lacks. Every control period the inner controller
//! steps with the set channels replaced by the outer output (held over the whole preview); the
//! outer controller steps on every `every`-th period and its output is held in between (a slow
//! outer loop over a fast inner one). The outer preview samples the reference every `every`
//! periods.
//!
//! A model the outer controller predicts with is a model of the plant with the inner loop closed
//! (input: the setpoint; output: the measured signal), which is what an identification
//! experiment on the setpoint measures.

use crate::{
    Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals, SolveStatus,
};
use nalgebra::DVector;
use std::time::Duration;

/// Names of the set channels in the log (`ctrl.setpoint_<i>`), one per channel.
const SETPOINT_NAMES: [&str; 8] = [
    "setpoint_0",
    "setpoint_1",
    "setpoint_2",
    "setpoint_3",
    "setpoint_4",
    "setpoint_5",
    "setpoint_6",
    "setpoint_7",
];

/// The wiring of the two loops of a cascade, from the wiring of the whole controller.
#[derive(Debug, Clone)]
pub struct CascadeWiring {
    /// What the outer controller sees (its actuated inputs are the set channels).
    pub outer: Signals,
    /// What the inner controller sees (its reference has every set channel).
    pub inner: Signals,
    /// Index in the inner reference of each set channel, in `sets` order.
    sets: Vec<usize>,
    /// Outer steps per inner step.
    every: usize,
}

impl CascadeWiring {
    /// The wiring for `sets` (inner reference channels the outer output sets) with the outer
    /// loop on every `every`-th control period. Errors name the key of `[controller.cascade]`.
    pub fn new(signals: &Signals, sets: &[String], every: usize) -> Result<Self, ControlError> {
        if sets.is_empty() {
            return Err(ControlError::Config(
                "cascade.sets: name at least one inner reference channel".into(),
            ));
        }
        if sets.len() > SETPOINT_NAMES.len() {
            return Err(ControlError::Config(format!(
                "cascade.sets: at most {} channels, got {}",
                SETPOINT_NAMES.len(),
                sets.len()
            )));
        }
        if every == 0 {
            return Err(ControlError::Config("cascade.every: must be >= 1".into()));
        }
        for (i, s) in sets.iter().enumerate() {
            if !signals.measured.contains(s) {
                return Err(ControlError::Config(format!(
                    "cascade.sets: no measured signal '{s}' (available: {})",
                    signals.measured.join(", ")
                )));
            }
            if sets[..i].contains(s) {
                return Err(ControlError::Config(format!(
                    "cascade.sets: '{s}' is named twice"
                )));
            }
        }
        let mut inner = signals.clone();
        for s in sets {
            if !inner.reference.contains(s) {
                inner.reference.push(s.clone());
            }
        }
        let idx = sets
            .iter()
            .map(|s| inner.reference.iter().position(|r| r == s).unwrap_or(0))
            .collect();
        let outer = Signals {
            actuated: sets.to_vec(),
            effort_limit: vec![f64::INFINITY; sets.len()],
            period: signals.period * every as f64,
            ..signals.clone()
        };
        Ok(CascadeWiring {
            outer,
            inner,
            sets: idx,
            every,
        })
    }

    /// The inner reference at one sample: the reference `r` with the set channels at `setpoint`.
    pub fn inner_reference(&self, r: &DVector<f64>, setpoint: &[f64]) -> DVector<f64> {
        let mut v = DVector::zeros(self.inner.reference.len());
        v.rows_mut(0, r.len()).copy_from(r);
        for (&i, &s) in self.sets.iter().zip(setpoint) {
            v[i] = s;
        }
        v
    }
}

/// The cascade controller (see the module docs).
pub struct Cascade {
    outer: Box<dyn Controller>,
    inner: Box<dyn Controller>,
    wiring: CascadeWiring,
    name: String,
    /// The outer output held between its steps.
    setpoint: Vec<f64>,
    /// The outer step's diagnostics, kept for the periods in between.
    outer_diag: Diagnostics,
    sample: usize,
}

impl Cascade {
    /// Joins `outer` (built on `wiring.outer`) and `inner` (built on `wiring.inner`).
    pub fn new(
        outer: Box<dyn Controller>,
        inner: Box<dyn Controller>,
        wiring: CascadeWiring,
    ) -> Self {
        let name = format!("{} over {}", outer.name(), inner.name());
        Cascade {
            setpoint: vec![0.0; wiring.sets.len()],
            outer,
            inner,
            wiring,
            name,
            outer_diag: Diagnostics::default(),
            sample: 0,
        }
    }

    fn outer_step(
        &mut self,
        t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<(), ControlError> {
        let every = self.wiring.every;
        let preview = Preview {
            dt: reference.dt * every as f64,
            values: (0..self.outer.preview_len().max(1))
                .map(|i| reference.at(i * every).clone())
                .collect(),
        };
        let cmd = self.outer.step(t, obs, &preview)?;
        if cmd.u.len() != self.setpoint.len() || cmd.u.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Failed(format!(
                "cascade: the outer {} gave {:?}, not {} finite setpoints",
                self.outer.name(),
                cmd.u.as_slice(),
                self.setpoint.len()
            )));
        }
        self.setpoint.copy_from_slice(cmd.u.as_slice());
        self.outer_diag = cmd.diag;
        Ok(())
    }
}

/// The status that matters of the two loops' statuses: a fallback or model error of either,
/// else the outer loop's unless it has no solver.
fn joint_status(outer: &SolveStatus, inner: &SolveStatus) -> SolveStatus {
    let bad = |s: &SolveStatus| matches!(s, SolveStatus::Fallback(_) | SolveStatus::ModelError(_));
    if bad(outer) || !bad(inner) && *outer != SolveStatus::NotApplicable {
        outer.clone()
    } else {
        inner.clone()
    }
}

impl Controller for Cascade {
    fn name(&self) -> &str {
        &self.name
    }

    fn preview_len(&self) -> usize {
        let outer = (self.outer.preview_len().max(1) - 1) * self.wiring.every + 1;
        outer.max(self.inner.preview_len())
    }

    fn reset(&mut self, obs: &Observation) {
        self.outer.reset(obs);
        self.inner.reset(obs);
        self.sample = 0;
        self.outer_diag = Diagnostics::default();
    }

    fn step(
        &mut self,
        t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        reference.check_not_empty()?;
        let outer_runs = self.sample.is_multiple_of(self.wiring.every);
        self.sample += 1;
        if outer_runs {
            self.outer_step(t, obs, reference)?;
        }
        let inner_preview = Preview {
            dt: reference.dt,
            values: (0..self.inner.preview_len().max(1))
                .map(|i| self.wiring.inner_reference(reference.at(i), &self.setpoint))
                .collect(),
        };
        let mut cmd = self.inner.step(t, obs, &inner_preview)?;
        let outer = &self.outer_diag;
        let outer_time = if outer_runs {
            outer.solve_time
        } else {
            Duration::ZERO
        };
        let outer_status = if outer_runs {
            outer.status.clone()
        } else {
            SolveStatus::NotApplicable
        };
        let mut extra: Vec<(&'static str, f64)> = SETPOINT_NAMES
            .iter()
            .copied()
            .zip(self.setpoint.iter().copied())
            .collect();
        extra.extend(outer.extra.iter().copied());
        let diag = Diagnostics {
            solve_time: outer_time + cmd.diag.solve_time,
            iterations: if outer_runs { outer.iterations } else { 0 } + cmd.diag.iterations,
            status: joint_status(&outer_status, &cmd.diag.status),
            predicted: outer.predicted.clone(),
            planned_inputs: cmd.diag.planned_inputs.take(),
            extra,
            timings: std::mem::take(&mut cmd.diag.timings),
        };
        Ok(Command { u: cmd.u, diag })
    }

    fn report(&self) -> Vec<(String, f64)> {
        let mut r = self.outer.report();
        r.extend(
            self.inner
                .report()
                .into_iter()
                .map(|(k, v)| (format!("inner.{k}"), v)),
        );
        r
    }
}

#[cfg(test)]
mod tests;

//! The world's `[faults]` at run time: sensor faults on the measured signals, a missed deadline
//! on the controller's command, actuator faults between the command and the plant. Everything
//! is a function of the step count and the signals, so a faulty run is as reproducible as any.

use crate::world::faults::{ActuatorFaultKind, Faults, SensorFaultKind};
use nalgebra::DVector;
use serde::Serialize;
use std::collections::VecDeque;

/// How often the faults acted, for the run's summary.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct FaultCounts {
    /// Control steps whose command missed its deadline (the previous command was held).
    pub deadline_misses: usize,
    /// Control steps with at least one actuator fault active.
    pub actuator_fault_steps: usize,
    /// Control steps with at least one sensor fault active.
    pub sensor_fault_steps: usize,
}

impl FaultCounts {
    /// True when no fault acted.
    pub fn is_empty(&self) -> bool {
        self == &FaultCounts::default()
    }
}

/// The faults' state over a run.
pub struct FaultState<'a> {
    faults: &'a Faults,
    period: f64,
    /// Per actuator fault: the effort a `stuck` actuator holds once it has started.
    stuck: Vec<Option<f64>>,
    /// Per sensor fault: a `dropout`'s held reading; readings a `delay` keeps; readings of a
    /// `spike` window so far.
    held: Vec<Option<f64>>,
    history: Vec<VecDeque<f64>>,
    seen: Vec<usize>,
    /// The command applied last period (held on a missed deadline).
    previous: DVector<f64>,
    pub counts: FaultCounts,
}

impl<'a> FaultState<'a> {
    /// The state at the start of a run with `nu` inputs and control period `period`.
    pub fn new(faults: &'a Faults, nu: usize, period: f64) -> Self {
        let n = faults.sensor.len();
        FaultState {
            faults,
            period,
            stuck: vec![None; faults.actuator.len()],
            held: vec![None; n],
            history: vec![VecDeque::new(); n],
            seen: vec![0; n],
            previous: DVector::zeros(nu),
            counts: FaultCounts::default(),
        }
    }

    /// The sensor faults active at `t` applied to the readings `y` (after noise and delay).
    pub fn sense(&mut self, t: f64, y: &mut DVector<f64>) {
        let mut active = false;
        for (i, f) in self.faults.sensor.iter().enumerate() {
            let on = f.window.contains(t, self.period);
            active |= on;
            let raw = y[f.signal];
            match f.kind {
                SensorFaultKind::Dropout => {
                    if on {
                        y[f.signal] = *self.held[i].get_or_insert(raw);
                    } else {
                        self.held[i] = Some(raw);
                    }
                }
                SensorFaultKind::Delay => {
                    let h = &mut self.history[i];
                    h.push_back(raw);
                    while h.len() > f.count + 1 {
                        h.pop_front();
                    }
                    if on {
                        // Before `count` readings exist the oldest one stands in.
                        y[f.signal] = h[0];
                    }
                }
                SensorFaultKind::Bias if on => y[f.signal] += f.value,
                SensorFaultKind::Spike if on => {
                    if self.seen[i].is_multiple_of(f.count) {
                        y[f.signal] += f.value;
                    }
                    self.seen[i] += 1;
                }
                _ => {}
            }
        }
        self.counts.sensor_fault_steps += usize::from(active);
    }

    /// The command of step `k` that reaches the actuators: `u`, or on a missed deadline the
    /// previous one.
    pub fn deadline(&mut self, k: usize, u: DVector<f64>) -> DVector<f64> {
        let missed = self
            .faults
            .deadline_every
            .is_some_and(|n| (k + 1).is_multiple_of(n));
        let u = if missed {
            self.counts.deadline_misses += 1;
            self.previous.clone()
        } else {
            u
        };
        self.previous = u.clone();
        u
    }

    /// The efforts the faulty actuators give at `t` for the command `u`.
    pub fn actuate(&mut self, t: f64, u: &DVector<f64>) -> DVector<f64> {
        let mut out = u.clone();
        let mut active = false;
        for (i, f) in self.faults.actuator.iter().enumerate() {
            if !f.window.contains(t, self.period) {
                continue;
            }
            active = true;
            let a = f.input;
            out[a] = match f.kind {
                ActuatorFaultKind::Dead => 0.0,
                ActuatorFaultKind::Saturated => {
                    let lim = f.value.unwrap_or(0.0);
                    out[a].clamp(-lim, lim)
                }
                ActuatorFaultKind::Stuck => *self.stuck[i].get_or_insert(f.value.unwrap_or(out[a])),
            };
        }
        self.counts.actuator_fault_steps += usize::from(active);
        out
    }
}

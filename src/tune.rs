//! Ziegler-Nichols tuning of one PID loop on the plant, by relay feedback (Astrom-Hagglund).
//!
//! The experiment is a short simulation of the scenario's own plant (the same robot after
//! `[plant.mismatch]`, the same initial state, effort limits, gravity and physics step; no
//! disturbances, no sensor noise), run before the controller is built:
//!
//! - the loop being tuned (`[controller.pid.tune] loop = k`) is replaced by a relay on its error
//!   `e = setpoint - y`: `u = sign(kp) * d * sign(e)` (the sign of the loop's `kp` in the file gives
//!   the direction, its value is replaced), with an optional hysteresis `h` (the relay switches only
//!   once `|e| > h`);
//! - every other loop of the table runs as written (so an inner stabilising loop stays closed
//!   while the outer loop is tuned);
//! - over the second half of the experiment the oscillation of `e` is measured: period `Tu` (mean
//!   spacing of its upward zero crossings) and amplitude `a` (half the peak-to-peak);
//!   the ultimate gain is the describing-function estimate `Ku = 4 d / (pi a)`;
//! - the Ziegler-Nichols table gives `Kp`, `Ti`, `Td` (`rule`): classic PID `0.6 Ku, Tu/2, Tu/8`,
//!   PI `0.45 Ku, Tu/1.2`, P `0.5 Ku`, Pessen `0.7 Ku, Tu/2.5, 3 Tu/20`, some overshoot
//!   `0.33 Ku, Tu/2, Tu/3`, no overshoot `0.2 Ku, Tu/2, Tu/3`; the loop gets `kp = sign * Kp`,
//!   `ki = kp / Ti`, `kd = kp Td`.
//!
//! The run's `controller_report` carries `zn.ku`, `zn.tu_s`, `zn.amplitude`, `zn.relay`, and
//! the final gains of every loop (`loop<k>.kp|ki|kd`).

use crate::plant::Plant;
use crate::sim::signals::SignalLayout;
use crate::world::Scenario;
use mpc_controllers::pid::{Pid, PidLoop};
use mpc_controllers::{Command, ControlError, Controller, Observation, Preview, Signals};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

/// The Ziegler-Nichols table row.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ZnRule {
    /// `0.6 Ku, Tu/2, Tu/8`.
    #[default]
    ClassicPid,
    /// `0.45 Ku, Tu/1.2`.
    Pi,
    /// `0.5 Ku`.
    P,
    /// Pessen integral rule `0.7 Ku, Tu/2.5, 3 Tu/20`.
    Pessen,
    /// `0.33 Ku, Tu/2, Tu/3`.
    SomeOvershoot,
    /// `0.2 Ku, Tu/2, Tu/3`.
    NoOvershoot,
}

impl ZnRule {
    /// `(Kp / Ku, Ti / Tu, Td / Tu)`; `Ti = inf` for no integral action.
    pub fn factors(self) -> (f64, f64, f64) {
        match self {
            ZnRule::ClassicPid => (0.6, 0.5, 0.125),
            ZnRule::Pi => (0.45, 1.0 / 1.2, 0.0),
            ZnRule::P => (0.5, f64::INFINITY, 0.0),
            ZnRule::Pessen => (0.7, 0.4, 0.15),
            ZnRule::SomeOvershoot => (0.33, 0.5, 1.0 / 3.0),
            ZnRule::NoOvershoot => (0.2, 0.5, 1.0 / 3.0),
        }
    }
}

/// `[controller.pid.tune]`: Ziegler-Nichols tuning of one loop by relay feedback on the plant.
#[derive(Debug, Clone, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TuneSpec {
    /// Index of the `[[controller.pid.loop]]` to tune (0 = the first).
    #[serde(rename = "loop")]
    pub loop_index: usize,
    /// Only `relay` (Astrom-Hagglund relay feedback).
    #[serde(default = "relay")]
    pub method: String,
    /// Relay amplitude `d` (N or N m).
    pub amplitude: f64,
    /// Relay hysteresis on the error (default 0).
    #[serde(default)]
    pub hysteresis: f64,
    /// Length of the experiment (s, default 20); the second half is measured.
    #[serde(default = "d_duration")]
    pub duration: f64,
    /// Relay setpoint (default: the loop's `setpoint`).
    #[serde(default)]
    pub setpoint: Option<f64>,
    /// Table row (default `classic_pid`).
    #[serde(default)]
    pub rule: ZnRule,
}

fn relay() -> String {
    "relay".into()
}
fn d_duration() -> f64 {
    20.0
}

/// What the relay experiment found.
#[derive(Debug, Clone, PartialEq)]
pub struct RelayResult {
    pub ku: f64,
    pub tu: f64,
    /// Oscillation amplitude of the error.
    pub amplitude: f64,
    /// Number of full periods measured.
    pub periods: usize,
}

/// Runs the relay experiment of `spec` on the scenario's plant, with `loops` (the world's loops).
pub fn relay_experiment(
    scenario: &Scenario,
    loops: &[PidLoop],
    spec: &TuneSpec,
    signals: &Signals,
) -> Result<RelayResult, String> {
    if spec.method != "relay" {
        return Err(format!(
            "method '{}' is not known (known: relay)",
            spec.method
        ));
    }
    let tuned = loops.get(spec.loop_index).ok_or_else(|| {
        format!(
            "loop = {}: the table has {} loops",
            spec.loop_index,
            loops.len()
        )
    })?;
    let positive = |v: f64| v.is_finite() && v > 0.0;
    let hysteresis_ok = spec.hysteresis.is_finite() && spec.hysteresis >= 0.0;
    if !positive(spec.amplitude) || !positive(spec.duration) || !hysteresis_ok {
        return Err("amplitude and duration must be > 0, hysteresis >= 0".into());
    }
    if tuned.kp == 0.0 || !tuned.kp.is_finite() {
        return Err(
            "the tuned loop's kp must be non-zero: its sign gives the relay direction".into(),
        );
    }
    let sign = tuned.kp.signum();
    let setpoint = spec.setpoint.unwrap_or(tuned.setpoint);
    let mut plant = Plant::new(&scenario.plant_robot, &scenario.plant, &scenario.initial)
        .map_err(|e| e.to_string())?;
    for (k, lim) in scenario.effort_limits.iter().enumerate() {
        plant.set_effort_limit(k, *lim);
    }
    let layout = SignalLayout::new(&plant, &scenario.world.sensors.links);
    let yi = layout
        .index(&tuned.measured)
        .ok_or_else(|| format!("no signal '{}'", tuned.measured))?;
    let ji = signals
        .actuated_index(&tuned.joint)
        .map_err(|e| e.to_string())?;
    let others: Vec<PidLoop> = loops
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != spec.loop_index)
        .map(|(_, l)| l.clone())
        .collect();
    let mut other = if others.is_empty() {
        None
    } else {
        Some(Pid::new(signals, &others).map_err(|e| e.to_string())?)
    };
    let period = scenario.period;
    let steps = (spec.duration / period).ceil() as usize;
    let nref = signals.reference.len();
    let preview = Preview {
        dt: period,
        values: vec![DVector::zeros(nref)],
    };
    let mut relay_on = 1.0;
    let mut samples = Vec::with_capacity(steps);
    for k in 0..steps {
        let y = layout.read(&plant);
        if y.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "the plant state became non-finite at t = {:.3} s",
                k as f64 * period
            ));
        }
        let e = setpoint - y[yi];
        if e > spec.hysteresis {
            relay_on = 1.0;
        } else if e < -spec.hysteresis {
            relay_on = -1.0;
        }
        let obs = Observation {
            y: y.clone(),
            x: DVector::zeros(0),
        };
        let mut u = match other.as_mut() {
            Some(p) => {
                if k == 0 {
                    p.reset(&obs);
                }
                p.step(k as f64 * period, &obs, &preview)
                    .map_err(|e| e.to_string())?
                    .u
            }
            None => DVector::zeros(signals.actuated.len()),
        };
        u[ji] += sign * spec.amplitude * relay_on;
        let u: Vec<f64> = u
            .iter()
            .zip(&scenario.effort_limits)
            .map(|(v, l)| v.clamp(-l, *l))
            .collect();
        for _ in 0..scenario.substeps {
            plant.step(&u, &[]);
        }
        samples.push((k as f64 * period, e));
    }
    measure(&samples, spec.duration / 2.0, spec.amplitude)
}

/// Period and amplitude of the oscillation of `(t, e)` from `t_from` on; `Ku = 4 d / (pi a)`.
pub fn measure(samples: &[(f64, f64)], t_from: f64, d: f64) -> Result<RelayResult, String> {
    let w: Vec<(f64, f64)> = samples
        .iter()
        .copied()
        .filter(|(t, _)| *t >= t_from)
        .collect();
    let mut ups = Vec::new();
    for p in w.windows(2) {
        let ((t0, e0), (t1, e1)) = (p[0], p[1]);
        if e0 < 0.0 && e1 >= 0.0 {
            ups.push(t0 + (t1 - t0) * (-e0) / (e1 - e0));
        }
    }
    if ups.len() < 3 {
        return Err(format!(
            "no sustained oscillation in the relay experiment ({} upward zero crossings after t = {t_from} s); \
             the loop may need an inner stabilising loop, another relay direction or a longer duration",
            ups.len()
        ));
    }
    let tu = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
    let lo = w.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let hi = w.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
    let a = 0.5 * (hi - lo);
    if !(a > 0.0 && tu > 0.0) {
        return Err("degenerate relay oscillation".into());
    }
    Ok(RelayResult {
        ku: 4.0 * d / (std::f64::consts::PI * a),
        tu,
        amplitude: a,
        periods: ups.len() - 1,
    })
}

/// The loops with loop `spec.loop_index` replaced by the Z-N gains of `r`.
pub fn apply_rule(loops: &[PidLoop], spec: &TuneSpec, r: &RelayResult) -> Vec<PidLoop> {
    let (fk, fi, fd) = spec.rule.factors();
    let mut out = loops.to_vec();
    let l = &mut out[spec.loop_index];
    let kp = l.kp.signum() * fk * r.ku;
    let ti = fi * r.tu;
    l.kp = kp;
    l.ki = if ti.is_finite() { kp / ti } else { 0.0 };
    l.kd = kp * fd * r.tu;
    out
}

/// A PID whose gains came from a Z-N experiment; reports them.
pub struct Tuned {
    inner: Pid,
    report: Vec<(String, f64)>,
}

impl Tuned {
    /// Runs the experiment and builds the PID with the tuned loop.
    pub fn new(
        scenario: &Scenario,
        loops: &[PidLoop],
        spec: &TuneSpec,
        signals: &Signals,
    ) -> Result<Tuned, String> {
        let r = relay_experiment(scenario, loops, spec, signals)?;
        let tuned = apply_rule(loops, spec, &r);
        let inner = Pid::new(signals, &tuned).map_err(|e| e.to_string())?;
        let mut report = vec![
            ("zn.ku".to_string(), r.ku),
            ("zn.tu_s".to_string(), r.tu),
            ("zn.amplitude".to_string(), r.amplitude),
            ("zn.relay".to_string(), spec.amplitude),
            ("zn.periods".to_string(), r.periods as f64),
            ("zn.loop".to_string(), spec.loop_index as f64),
        ];
        for (i, l) in tuned.iter().enumerate() {
            report.push((format!("loop{i}.kp"), l.kp));
            report.push((format!("loop{i}.ki"), l.ki));
            report.push((format!("loop{i}.kd"), l.kd));
        }
        Ok(Tuned { inner, report })
    }
}

impl Controller for Tuned {
    fn name(&self) -> &str {
        "pid"
    }
    fn reset(&mut self, obs: &Observation) {
        self.inner.reset(obs)
    }
    fn step(
        &mut self,
        t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        self.inner.step(t, obs, reference)
    }
    fn report(&self) -> Vec<(String, f64)> {
        self.report.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn measures_a_sine() {
        // e = 0.1 sin(2 pi t / 0.5): Tu = 0.5, a = 0.1, Ku = 4 d / (pi a).
        let s: Vec<(f64, f64)> = (0..2000)
            .map(|k| {
                (
                    k as f64 * 0.001,
                    0.1 * (2.0 * std::f64::consts::PI * k as f64 * 0.001 / 0.5).sin(),
                )
            })
            .collect();
        let r = measure(&s, 0.3, 1.0).unwrap();
        assert!((r.tu - 0.5).abs() < 1e-3, "{r:?}");
        assert!((r.amplitude - 0.1).abs() < 1e-4);
        assert!((r.ku - 4.0 / (std::f64::consts::PI * 0.1)).abs() < 0.02);
        assert!(measure(&s[..200], 0.0, 1.0).is_err());
    }
}

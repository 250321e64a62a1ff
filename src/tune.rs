//! Ziegler-Nichols tuning of one PID loop on the plant, by relay feedback (Astrom-Hagglund).
//!
//! The experiment is a short simulation of a plant built by the world's rig (the same robot after
//! `[plant.mismatch]`, the same initial state, effort limits, gravity and physics step; no
//! disturbances, no sensor noise), run before the controller is built; its result is plain data
//! ([`TunedGains`]): the loops with the tuned gains, which the run then uses.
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

use crate::plant::PlantError;
use crate::rig::Rig;
use crate::world::{Scenario, TuneSpec, TuneSpecError};
use mpc_controllers::control::pid::{Pid, PidLoop};
use mpc_controllers::{ControlError, Controller, Observation, Preview, Signals};
use nalgebra::DVector;

/// Why a relay experiment gave no gains.
#[derive(Debug, Clone, thiserror::Error)]
pub enum TuneError {
    /// The tune table does not fit the loops.
    #[error(transparent)]
    Spec(#[from] TuneSpecError),
    /// The plant could not be built.
    #[error("{0}")]
    Plant(String),
    /// The loops that stay closed could not be built or stepped.
    #[error(transparent)]
    Control(#[from] ControlError),
    /// The tuned loop's measured signal or joint is not wired.
    #[error("no signal '{0}'")]
    UnknownSignal(String),
    /// The plant state went non-finite.
    #[error("the plant state became non-finite at t = {t:.3} s")]
    NotFinite {
        /// Time (s).
        t: f64,
    },
    /// Too few zero crossings to measure a period.
    #[error(
        "no sustained oscillation in the relay experiment ({crossings} upward zero crossings after t = {t_from} s); \
         the loop may need an inner stabilising loop, another relay direction or a longer duration"
    )]
    NoOscillation {
        /// Upward zero crossings seen.
        crossings: usize,
        /// Start of the measured window (s).
        t_from: f64,
    },
    /// Zero amplitude or period.
    #[error("degenerate relay oscillation")]
    Degenerate,
}

impl From<PlantError> for TuneError {
    fn from(e: PlantError) -> Self {
        TuneError::Plant(e.to_string())
    }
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

/// The result of tuning: the experiment's figures and the loops with the tuned gains.
#[derive(Debug, Clone, PartialEq)]
pub struct TunedGains {
    pub relay: RelayResult,
    /// Every loop of the table, the tuned one with its Z-N gains.
    pub loops: Vec<PidLoop>,
    /// Index of the tuned loop.
    pub loop_index: usize,
    /// The relay amplitude used.
    pub relay_amplitude: f64,
}

impl TunedGains {
    /// `zn.ku`, `zn.tu_s`, `zn.amplitude`, `zn.relay`, `zn.periods`, `zn.loop` and the gains of
    /// every loop (`loop<k>.kp|ki|kd`): the run's `controller_report`.
    pub fn report(&self) -> Vec<(String, f64)> {
        let r = &self.relay;
        let mut report = vec![
            ("zn.ku".to_string(), r.ku),
            ("zn.tu_s".to_string(), r.tu),
            ("zn.amplitude".to_string(), r.amplitude),
            ("zn.relay".to_string(), self.relay_amplitude),
            ("zn.periods".to_string(), r.periods as f64),
            ("zn.loop".to_string(), self.loop_index as f64),
        ];
        for (i, l) in self.loops.iter().enumerate() {
            report.push((format!("loop{i}.kp"), l.kp));
            report.push((format!("loop{i}.ki"), l.ki));
            report.push((format!("loop{i}.kd"), l.kd));
        }
        report
    }
}

/// Runs the experiment of `spec` on a plant of the rig and applies the Z-N rule to `loops`.
pub fn tune(
    scenario: &Scenario,
    rig: &Rig,
    loops: &[PidLoop],
    spec: &TuneSpec,
    signals: &Signals,
) -> Result<TunedGains, TuneError> {
    let relay = relay_experiment(scenario, rig, loops, spec, signals)?;
    Ok(TunedGains {
        loops: apply_rule(loops, spec, &relay),
        relay,
        loop_index: spec.loop_index,
        relay_amplitude: spec.amplitude,
    })
}

/// Runs the relay experiment of `spec` on a plant of the rig, with `loops` (the world's loops).
pub fn relay_experiment(
    scenario: &Scenario,
    rig: &Rig,
    loops: &[PidLoop],
    spec: &TuneSpec,
    signals: &Signals,
) -> Result<RelayResult, TuneError> {
    spec.check(loops)?;
    let tuned = &loops[spec.loop_index];
    let sign = tuned.kp.signum();
    let setpoint = spec.setpoint.unwrap_or(tuned.setpoint);
    let mut plant = rig.plant()?;
    let layout = rig.layout();
    let yi = layout
        .index(&tuned.measured)
        .ok_or_else(|| TuneError::UnknownSignal(tuned.measured.clone()))?;
    let ji = signals.actuated_index(&tuned.joint)?;
    let others: Vec<PidLoop> = loops
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != spec.loop_index)
        .map(|(_, l)| l.clone())
        .collect();
    let mut other = if others.is_empty() {
        None
    } else {
        Some(Pid::new(signals, &others)?)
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
    let progress = crate::progress::Task::start("tune (relay experiment)", Some(steps as u64));
    for k in 0..steps {
        progress.set(k as u64);
        let y = layout.read(&plant);
        if y.iter().any(|v| !v.is_finite()) {
            return Err(TuneError::NotFinite {
                t: k as f64 * period,
            });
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
                p.step(k as f64 * period, &obs, &preview)?.u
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
pub fn measure(samples: &[(f64, f64)], t_from: f64, d: f64) -> Result<RelayResult, TuneError> {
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
        return Err(TuneError::NoOscillation {
            crossings: ups.len(),
            t_from,
        });
    }
    let tu = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
    let lo = w.iter().map(|s| s.1).fold(f64::INFINITY, f64::min);
    let hi = w.iter().map(|s| s.1).fold(f64::NEG_INFINITY, f64::max);
    let a = 0.5 * (hi - lo);
    if !(a > 0.0 && tu > 0.0) {
        return Err(TuneError::Degenerate);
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

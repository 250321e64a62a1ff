//! `pid`: one or more PID loops, each from a measured signal (and its reference or a fixed
//! setpoint) to an actuated joint; loops on the same joint add up (e.g. an inner angle loop and
//! an outer position loop on one cart force).
//!
//! Per loop: `e = r - y`; `u = kp e + ki I + D`, where the derivative acts on the measurement
//! (no kick on reference steps) through a first-order filter of time constant `tf`:
//! `D_k = (tf D_{k-1} - kd (y_k - y_{k-1})) / (tf + T)` (backward Euler). Anti-windup by
//! conditional integration: the integral does not grow while the joint's total effort is
//! saturated in the direction the error pushes, nor while the loop's own `limit` clips it in that
//! direction. Output limits per loop and per joint.
//!
//! Cascades: a loop with `inner = [i, ...]` drives no joint; its output is added to the setpoint
//! of the loops it lists (which come after it in the file), e.g. an outer speed loop that sets
//! the tilt setpoint of a balancing robot's inner tilt loops. `every = n` runs a loop on every
//! n-th sample only and holds its output in between (a slow outer loop over a fast inner one).

use crate::{Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals};
use nalgebra::DVector;

/// Settings of one loop (a `[[controller.pid.loop]]` table of a world file).
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct PidLoop {
    /// Measured signal name, e.g. `pole.q`.
    pub measured: String,
    /// Setpoint: a reference channel name (tracks it) or `None` to use `setpoint`.
    #[serde(default)]
    pub reference: Option<String>,
    /// Fixed setpoint when no reference channel is named.
    #[serde(default)]
    pub setpoint: f64,
    /// Actuated joint the loop drives (none for a cascade's outer loop, which has `inner`).
    #[serde(default)]
    pub joint: String,
    /// Loops (indices into the list, each after this one) whose setpoint this loop's output is
    /// added to; empty (default) when the loop drives `joint`.
    #[serde(default)]
    pub inner: Vec<usize>,
    /// Run on every n-th control sample, holding the output in between (default 1).
    #[serde(default = "one")]
    pub every: usize,
    /// Proportional gain.
    pub kp: f64,
    /// Integral gain.
    #[serde(default)]
    pub ki: f64,
    /// Derivative gain.
    #[serde(default)]
    pub kd: f64,
    /// Derivative filter time constant (s); 0 = unfiltered.
    #[serde(default)]
    pub tf: f64,
    /// Bound on this loop's contribution (symmetric); infinite = none.
    #[serde(default = "infinite")]
    pub limit: f64,
}

fn infinite() -> f64 {
    f64::INFINITY
}
fn one() -> usize {
    1
}

struct LoopState {
    cfg: PidLoop,
    y: usize,
    r: Option<usize>,
    /// The joint it drives (`None`: an outer loop of a cascade).
    u: Option<usize>,
    integral: f64,
    /// Last output (held between runs of a loop with `every > 1`).
    out: f64,
    deriv: f64,
    y_prev: Option<f64>,
}

/// A set of PID loops.
pub struct Pid {
    loops: Vec<LoopState>,
    period: f64,
    limit: Vec<f64>,
    /// Control samples since the reset (for `every`).
    sample: usize,
}

impl Pid {
    /// Builds the loops against the signal layout; the joint limits are the signals' effort limits.
    pub fn new(signals: &Signals, loops: &[PidLoop]) -> Result<Self, ControlError> {
        if loops.is_empty() {
            return Err(ControlError::Config("pid needs at least one loop".into()));
        }
        let mut out = Vec::new();
        for (i, l) in loops.iter().enumerate() {
            for (k, v) in [
                ("kp", l.kp),
                ("ki", l.ki),
                ("kd", l.kd),
                ("tf", l.tf),
                ("setpoint", l.setpoint),
            ] {
                if !v.is_finite() {
                    return Err(ControlError::Config(format!(
                        "pid loop {i}: {k} must be finite"
                    )));
                }
            }
            if l.tf < 0.0 || l.limit.is_nan() || l.limit <= 0.0 {
                return Err(ControlError::Config(format!(
                    "pid loop {i}: tf must be >= 0 and limit > 0"
                )));
            }
            let u = if l.inner.is_empty() {
                Some(signals.actuated_index(&l.joint)?)
            } else {
                cascade_check(i, l, loops.len())?;
                None
            };
            if l.every == 0 {
                return Err(ControlError::Config(format!(
                    "pid loop {i}: every must be >= 1"
                )));
            }
            out.push(LoopState {
                y: signals.measured_index(&l.measured)?,
                r: l.reference
                    .as_deref()
                    .map(|r| signals.reference_index(r))
                    .transpose()?,
                u,
                cfg: l.clone(),
                integral: 0.0,
                out: 0.0,
                deriv: 0.0,
                y_prev: None,
            });
        }
        Ok(Pid {
            loops: out,
            period: signals.period,
            limit: signals.effort_limit.clone(),
            sample: 0,
        })
    }
}

/// An outer loop names no joint and only later loops as its inner ones.
fn cascade_check(i: usize, l: &PidLoop, n: usize) -> Result<(), ControlError> {
    if !l.joint.is_empty() {
        return Err(ControlError::Config(format!(
            "pid loop {i}: give either joint (it drives a joint) or inner (it sets other loops' setpoints), not both"
        )));
    }
    match l.inner.iter().find(|&&j| j <= i || j >= n) {
        Some(j) => Err(ControlError::Config(format!(
            "pid loop {i}: inner loop {j} must be a later loop of the list (there are {n})"
        ))),
        None => Ok(()),
    }
}

impl Controller for Pid {
    fn name(&self) -> &str {
        "pid"
    }

    fn reset(&mut self, _obs: &Observation) {
        for l in &mut self.loops {
            l.integral = 0.0;
            l.deriv = 0.0;
            l.y_prev = None;
            l.out = 0.0;
        }
        self.sample = 0;
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let dt = self.period;
        let mut u: DVector<f64> = DVector::zeros(self.limit.len());
        let mut offsets = vec![0.0; self.loops.len()];
        let mut errors = Vec::with_capacity(self.loops.len());
        let mut clipped = Vec::with_capacity(self.loops.len());
        let sample = self.sample;
        self.sample += 1;
        // Proportional + derivative + current integral, then saturate, then integrate
        // conditionally; outer loops first (they come first), adding to their inner setpoints.
        for (i, l) in self.loops.iter_mut().enumerate() {
            let runs = sample.is_multiple_of(l.cfg.every);
            let y = obs.y[l.y];
            if !y.is_finite() {
                return Err(ControlError::Failed(format!(
                    "pid: measured {} is not finite",
                    l.cfg.measured
                )));
            }
            let r = l.r.map(|i| reference.at(0)[i]).unwrap_or(l.cfg.setpoint) + offsets[i];
            let e = r - y;
            let mut c = 0.0;
            if runs {
                let step = dt * l.cfg.every as f64;
                let dy = l.y_prev.map(|p| y - p).unwrap_or(0.0);
                l.y_prev = Some(y);
                l.deriv = (l.cfg.tf * l.deriv - l.cfg.kd * dy) / (l.cfg.tf + step);
                let raw = l.cfg.kp * e + l.cfg.ki * l.integral + l.deriv;
                l.out = raw.clamp(-l.cfg.limit, l.cfg.limit);
                // -1 / +1 when the loop's own limit clipped it low / high.
                c = if raw > l.cfg.limit {
                    1.0
                } else if raw < -l.cfg.limit {
                    -1.0
                } else {
                    0.0
                };
            }
            match l.u {
                Some(j) => u[j] += l.out,
                None => {
                    for &j in &l.cfg.inner {
                        offsets[j] += l.out;
                    }
                }
            }
            errors.push(runs.then_some(e));
            clipped.push(c);
        }
        for (j, lim) in self.limit.iter().enumerate() {
            u[j] = u[j].clamp(-lim, *lim);
        }
        for ((l, e), c) in self.loops.iter_mut().zip(errors).zip(clipped) {
            let Some(e) = e else { continue };
            // Saturated in the direction the error pushes: the joint's total, or the loop's own limit.
            let joint_out = l.u.is_some_and(|j| {
                let lim = self.limit[j];
                (u[j] >= lim && l.cfg.ki * e > 0.0) || (u[j] <= -lim && l.cfg.ki * e < 0.0)
            });
            if !(joint_out || c * l.cfg.ki * e > 0.0) {
                l.integral += e * dt * l.cfg.every as f64;
            }
        }
        Ok(Command {
            u,
            diag: Diagnostics::default(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals() -> Signals {
        Signals {
            measured: vec!["x.q".into()],
            reference: vec!["x.q".into()],
            actuated: vec!["x".into()],
            effort_limit: vec![1.0],
            period: 0.1,
        }
    }

    fn lp(kp: f64, ki: f64, kd: f64) -> PidLoop {
        PidLoop {
            measured: "x.q".into(),
            reference: Some("x.q".into()),
            setpoint: 0.0,
            joint: "x".into(),
            inner: Vec::new(),
            every: 1,
            kp,
            ki,
            kd,
            tf: 0.0,
            limit: f64::INFINITY,
        }
    }

    fn obs(y: f64) -> Observation {
        Observation {
            y: DVector::from_element(1, y),
            x: DVector::zeros(0),
        }
    }

    fn refr(r: f64) -> Preview {
        Preview {
            dt: 0.1,
            values: vec![DVector::from_element(1, r)],
        }
    }

    #[test]
    fn proportional_integral_derivative_terms() {
        let mut c = Pid::new(&signals(), &[lp(0.5, 1.0, 0.2)]).unwrap();
        // e = 0.4: u = 0.2 (integral still 0); derivative 0 on the first sample.
        let u0 = c.step(0.0, &obs(0.6), &refr(1.0)).unwrap().u[0];
        assert!((u0 - 0.2).abs() < 1e-15);
        // e = 0.5, integral 0.04, dy = -0.1 -> D = -0.2 * -0.1 / 0.1 = 0.2.
        let u1 = c.step(0.1, &obs(0.5), &refr(1.0)).unwrap().u[0];
        assert!((u1 - (0.25 + 0.04 + 0.2)).abs() < 1e-12, "{u1}");
    }

    #[test]
    fn saturation_stops_integration() {
        let mut c = Pid::new(&signals(), &[lp(0.0, 10.0, 0.0)]).unwrap();
        for k in 0..100 {
            let u = c.step(k as f64 * 0.1, &obs(0.0), &refr(1.0)).unwrap().u[0];
            assert!(u <= 1.0);
        }
        // The integral stopped at the bound (0.1 * ki = 1): once the error flips, the output
        // leaves the bound within two samples (a wound-up integral, 10, would take 100).
        c.step(10.0, &obs(2.0), &refr(1.0)).unwrap();
        let u = c.step(10.1, &obs(2.0), &refr(1.0)).unwrap().u[0];
        assert!(u < 0.5, "integral wound up: {u}");
    }
}

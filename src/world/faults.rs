//! `[faults]`: faults injected into a run on purpose, to see what a controller does with them.
//! The table as written ([`FaultsTable`]) and resolved against the plant's names ([`Faults`]).
//! What each fault does at run time is in `crate::sim::faults`; docs/reliability.md lists them.

use super::resolve::Checker;
use super::WorldError;
use serde::{Deserialize, Serialize};

/// Most extra samples a `delay` sensor fault may add (the sensor keeps that many readings).
pub const MAX_FAULT_DELAY: usize = 10_000;

/// `[faults]` as written.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct FaultsTable {
    /// `[[faults.actuator]]`: faults of actuated joints.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub actuator: Vec<ActuatorFaultSpec>,
    /// `[[faults.sensor]]`: faults of measured signals.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sensor: Vec<SensorFaultSpec>,
    /// Every `deadline_every`-th control step misses its deadline: its command arrives too late
    /// and the previous command is held instead (zero before the first). Counted in steps, not
    /// measured against the wall clock, so a run stays byte-identical.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deadline_every: Option<usize>,
    /// Caps the controller's QP solver at this many iterations (`qp.max_iter` of mpc, ampc and
    /// nmpc): with 1 every solve stops short and the controller's declared fallback runs.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub solver_iterations: Option<u32>,
}

impl FaultsTable {
    /// True when the table asks for nothing (it is then left out of a written world).
    pub fn is_empty(&self) -> bool {
        self == &FaultsTable::default()
    }
}

/// What happens to an actuator.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ActuatorFaultKind {
    /// Holds one effort whatever is commanded: `value`, else the command of the step the fault
    /// starts at.
    Stuck,
    /// Saturates at `value`, below the effort limit the world (and the controller) knows.
    Saturated,
    /// Gives no effort.
    Dead,
}

/// What happens to a measured signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum SensorFaultKind {
    /// No new readings: the last reading before the fault is held.
    Dropout,
    /// `value` added to every reading.
    Bias,
    /// `value` added to every `every`-th reading of the window (the first one included).
    Spike,
    /// `samples` control periods of delay on top of the sensor's own.
    Delay,
}

/// `[[faults.actuator]]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct ActuatorFaultSpec {
    /// An actuated joint.
    pub joint: String,
    pub kind: ActuatorFaultKind,
    /// Start (s, default 0).
    #[serde(default)]
    pub start: f64,
    /// Length (s, default: to the end).
    #[serde(default = "forever")]
    pub duration: f64,
    /// `stuck`: the effort held; `saturated`: the bound on |effort|; none for `dead`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
}

/// `[[faults.sensor]]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct SensorFaultSpec {
    /// A signal of the plant's layout (what `[sensors]` names).
    pub signal: String,
    pub kind: SensorFaultKind,
    /// Start (s, default 0).
    #[serde(default)]
    pub start: f64,
    /// Length (s, default: to the end).
    #[serde(default = "forever")]
    pub duration: f64,
    /// `bias`: the offset; `spike`: the spike's size.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub value: Option<f64>,
    /// `spike`: one reading in this many (default 1: every reading).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub every: Option<usize>,
    /// `delay`: extra samples of delay.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples: Option<usize>,
}

fn forever() -> f64 {
    f64::INFINITY
}

/// A time window `[start, start + duration)`, compared with a half-period margin like the
/// disturbances (times snap to the nearest control step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Window {
    pub start: f64,
    pub end: f64,
}

impl Window {
    /// True when the control step at `t` (period `period`) lies in the window.
    pub fn contains(&self, t: f64, period: f64) -> bool {
        let half = 0.5 * period;
        t >= self.start - half && t < self.end - half
    }
}

/// An actuator fault with its joint resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct ActuatorFault {
    /// Index among the actuated joints (effort order).
    pub input: usize,
    pub kind: ActuatorFaultKind,
    pub window: Window,
    pub value: Option<f64>,
}

/// A sensor fault with its signal resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorFault {
    /// Index in the signal layout.
    pub signal: usize,
    pub kind: SensorFaultKind,
    pub window: Window,
    /// `bias` offset or `spike` size (0 otherwise).
    pub value: f64,
    /// `spike`: one reading in this many; `delay`: extra samples (1 otherwise).
    pub count: usize,
}

/// `[faults]` resolved: indices instead of names, every value checked.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    pub actuator: Vec<ActuatorFault>,
    pub sensor: Vec<SensorFault>,
    pub deadline_every: Option<usize>,
    pub solver_iterations: Option<u32>,
}

impl Faults {
    /// True when the table asks for nothing.
    pub fn is_empty(&self) -> bool {
        self == &Faults::default()
    }
}

impl Checker<'_> {
    /// `[faults]` checked against the actuated joints (with their effort limits) and the
    /// signal names.
    pub(super) fn faults(
        &self,
        t: &FaultsTable,
        actuated: &[String],
        effort_limits: &[f64],
        signals: &[String],
    ) -> Result<Faults, WorldError> {
        let mut out = Faults {
            deadline_every: t.deadline_every,
            solver_iterations: t.solver_iterations,
            ..Faults::default()
        };
        if t.deadline_every == Some(0) {
            return Err(self.err("faults.deadline_every", "must be at least 1, got 0"));
        }
        if t.solver_iterations == Some(0) {
            return Err(self.err("faults.solver_iterations", "must be at least 1, got 0"));
        }
        for (i, a) in t.actuator.iter().enumerate() {
            let key = format!("faults.actuator[{i}]");
            let input = actuated.iter().position(|j| j == &a.joint).ok_or_else(|| {
                self.err(
                    &format!("{key}.joint"),
                    format!(
                        "'{}' is not an actuated joint; those are {actuated:?}",
                        a.joint
                    ),
                )
            })?;
            let window = self.window(&key, a.start, a.duration)?;
            let value = self.actuator_value(&key, a, effort_limits[input])?;
            out.actuator.push(ActuatorFault {
                input,
                kind: a.kind,
                window,
                value,
            });
        }
        for (i, s) in t.sensor.iter().enumerate() {
            let key = format!("faults.sensor[{i}]");
            let signal = signals.iter().position(|n| n == &s.signal).ok_or_else(|| {
                self.err(
                    &format!("{key}.signal"),
                    format!("'{}' is not a signal of the plant", s.signal),
                )
            })?;
            let window = self.window(&key, s.start, s.duration)?;
            let (value, count) = self.sensor_values(&key, s)?;
            out.sensor.push(SensorFault {
                signal,
                kind: s.kind,
                window,
                value,
                count,
            });
        }
        Ok(out)
    }

    fn window(&self, key: &str, start: f64, duration: f64) -> Result<Window, WorldError> {
        if !(start.is_finite() && start >= 0.0) {
            return Err(self.err(
                &format!("{key}.start"),
                format!("must be a finite time >= 0 s, got {start}"),
            ));
        }
        if duration.is_nan() || duration <= 0.0 {
            return Err(self.err(
                &format!("{key}.duration"),
                format!("must be a positive time (inf: to the end), got {duration}"),
            ));
        }
        Ok(Window {
            start,
            end: start + duration,
        })
    }

    fn actuator_value(
        &self,
        key: &str,
        a: &ActuatorFaultSpec,
        limit: f64,
    ) -> Result<Option<f64>, WorldError> {
        let vkey = format!("{key}.value");
        match (a.kind, a.value) {
            (_, Some(v)) if !v.is_finite() => {
                Err(self.err(&vkey, format!("must be a finite effort, got {v}")))
            }
            (ActuatorFaultKind::Dead, Some(_)) => {
                Err(self.err(&vkey, "a dead actuator gives no effort: leave value out"))
            }
            (ActuatorFaultKind::Saturated, None) => Err(self.err(
                &vkey,
                "a saturated actuator needs the bound on |effort| it saturates at",
            )),
            (ActuatorFaultKind::Saturated, Some(v)) if !(v >= 0.0 && v < limit) => Err(self.err(
                &vkey,
                format!(
                    "must be in [0, {limit}) (below the joint's effort limit {limit}, which \
                         the controller knows), got {v}"
                ),
            )),
            (_, v) => Ok(v),
        }
    }

    /// The fault's value and count (`spike`: every; `delay`: samples), checked per kind.
    fn sensor_values(&self, key: &str, s: &SensorFaultSpec) -> Result<(f64, usize), WorldError> {
        let needs = |what: &str| {
            self.err(
                &format!("{key}.{what}"),
                format!("a {:?} fault needs {what}", s.kind).to_lowercase(),
            )
        };
        let unused = |what: &str| {
            self.err(
                &format!("{key}.{what}"),
                format!(
                    "is not used by a {} fault",
                    format!("{:?}", s.kind).to_lowercase()
                ),
            )
        };
        if let Some(v) = s.value.filter(|v| !v.is_finite()) {
            return Err(self.err(&format!("{key}.value"), format!("must be finite, got {v}")));
        }
        use SensorFaultKind::*;
        match s.kind {
            Dropout | Delay if s.value.is_some() => return Err(unused("value")),
            Dropout | Bias | Delay if s.every.is_some() => return Err(unused("every")),
            Dropout | Bias | Spike if s.samples.is_some() => return Err(unused("samples")),
            _ => {}
        }
        match s.kind {
            Dropout => Ok((0.0, 1)),
            Bias => Ok((s.value.ok_or_else(|| needs("value"))?, 1)),
            Spike => {
                let every = s.every.unwrap_or(1);
                if every == 0 {
                    return Err(self.err(&format!("{key}.every"), "must be at least 1, got 0"));
                }
                Ok((s.value.ok_or_else(|| needs("value"))?, every))
            }
            Delay => match s.samples.ok_or_else(|| needs("samples"))? {
                n @ 1..=MAX_FAULT_DELAY => Ok((0.0, n)),
                n => Err(self.err(
                    &format!("{key}.samples"),
                    format!("must be in 1..={MAX_FAULT_DELAY}, got {n}"),
                )),
            },
        }
    }
}

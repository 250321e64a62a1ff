//! `[identify]`: the experiment `mpc-testbed identify` runs on the plant to measure a model for
//! the classic controllers. One input at an operating point, one measured output; the kinds are
//! an enum so that further experiments are one variant more.

use serde::{Deserialize, Serialize};

/// `[identify]`.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct IdentifySpec {
    /// The experiment (`experiment = { kind = "step", size = 0.5 }`).
    pub experiment: Experiment,
    /// The actuated joint (or linear-plant input) that is moved.
    pub input: String,
    /// The measured signal that responds.
    pub output: String,
    /// Effort held at the operating point (default 0).
    #[serde(default)]
    pub u0: f64,
    /// Time at the operating point before the experiment (s, default 0): the plant settles
    /// there and the output operating point `y0` is its mean over the last tenth of that time
    /// (the value at the start when 0).
    #[serde(default)]
    pub hold: f64,
    /// Length of the recorded response after the start of the excitation (s).
    pub duration: f64,
    /// Experiments averaged (default 1; each with its own noise seed).
    #[serde(default = "one")]
    pub repeats: usize,
    /// Relative band (of the response's largest value) it must stay in from its settling length
    /// on, as DMC and MAC check it (default 0.01, their default).
    #[serde(default = "tolerance")]
    pub settle_tolerance: f64,
}

fn one() -> usize {
    1
}
fn tolerance() -> f64 {
    0.01
}

/// The experiment kinds (`kind = ...`).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Experiment {
    /// A step of `size` on the input at the end of `hold`; the step response is
    /// `(y - y0) / size`.
    Step {
        /// Step size (effort units, non-zero).
        size: f64,
    },
    /// A pulse of `size` for one control period; the impulse response is `(y - y0) / size`.
    Impulse {
        /// Pulse height (effort units, non-zero).
        size: f64,
    },
    /// A pseudo-random binary sequence of amplitude `size` (switching at most every `dwell`
    /// periods), and a least-squares ARX fit of the stated order and delay.
    Arx {
        /// Amplitude (effort units, non-zero).
        size: f64,
        /// Denominator order `na`.
        na: usize,
        /// Numerator coefficients `nb >= 1`.
        nb: usize,
        /// Input delay `>= 1` (control periods).
        delay: usize,
        /// Shortest time between switches (control periods, default 1).
        #[serde(default = "one")]
        dwell: usize,
        /// Sequence seed (default 1).
        #[serde(default = "one_u64")]
        seed: u64,
    },
    /// The balancing robot's switching experiment and the two-state tilt model with input delay
    /// (`crate::tilt_identify`).
    Switching(Switching),
}

fn one_u64() -> u64 {
    1
}

/// `[identify.experiment] kind = "switching"`: the closed-loop experiment of Okulski &
/// Lawrynczuk (2018) for a balancing robot, and the PD experiment that gives validation data.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct Switching {
    /// Command while the robot tilts further away (sign of the tilt rate = side of the switch).
    pub high: f64,
    /// Command while it returns.
    pub low: f64,
    /// Hysteresis of the switch (rad): the side flips when the switching variable passes it.
    pub hysteresis: f64,
    /// Tilt-rate weight `c` (s) of the switching variable `tilt - setpoint + c rate` (default 0,
    /// the paper's switch on the tilt alone).
    #[serde(default)]
    pub rate_weight: f64,
    /// Measured tilt-rate signal (the gyro), the model's first state.
    pub rate: String,
    /// Further actuated joints driven with the same command (a second wheel).
    #[serde(default)]
    pub also: Vec<String>,
    /// A measured speed whose slow PD-free loop sets the tilt setpoint `-speed_gain * speed`
    /// (the paper's outer loop), refreshed every `speed_every` samples; none by default.
    #[serde(default)]
    pub speed: Option<String>,
    /// Gain of that speed loop (rad of tilt setpoint per unit of speed).
    #[serde(default)]
    pub speed_gain: f64,
    /// Samples between its updates (default 5).
    #[serde(default = "five")]
    pub speed_every: usize,
    /// States of the fitted model: 2 (tilt rate and tilt, the paper's; default) or 3 (and
    /// the measured `speed`, which voltage-driven motors' back EMF couples into the tilt).
    #[serde(default = "two")]
    pub states: usize,
    /// Weight of the squared speed error beside the tilt's in the output-error refinement of a
    /// three-state model (default 0: the tilt alone, the paper's criterion).
    #[serde(default)]
    pub speed_weight: f64,
    /// Input delay of the fitted model (samples, default 4 as in the paper).
    #[serde(default = "four")]
    pub delay: usize,
    /// Steps of each output-error simulation (default 30) and samples between their starts
    /// (default 10).
    #[serde(default = "thirty")]
    pub horizon: usize,
    #[serde(default = "ten")]
    pub stride: usize,
    /// Levenberg-Marquardt starts (default 3) and iterations per start (default 50).
    #[serde(default = "three")]
    pub starts: usize,
    #[serde(default = "fifty")]
    pub iterations: usize,
    /// |tilt| (rad) past which the robot has fallen and the experiment ends (default 0.5).
    #[serde(default = "half")]
    pub fall: f64,
    /// Validation experiment: `u = kp (tilt - setpoint) + kd rate` with the same speed loop, for
    /// `validation_duration` s (default the identification's duration).
    pub validation_kp: f64,
    pub validation_kd: f64,
    #[serde(default)]
    pub validation_duration: Option<f64>,
}

fn two() -> usize {
    2
}
fn five() -> usize {
    5
}
fn four() -> usize {
    4
}
fn thirty() -> usize {
    30
}
fn ten() -> usize {
    10
}
fn three() -> usize {
    3
}
fn fifty() -> usize {
    50
}
fn half() -> f64 {
    0.5
}

impl Experiment {
    /// The excitation amplitude.
    pub fn size(&self) -> f64 {
        match self {
            Experiment::Step { size }
            | Experiment::Impulse { size }
            | Experiment::Arx { size, .. } => *size,
            Experiment::Switching(s) => s.high,
        }
    }

    /// The name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            Experiment::Step { .. } => "step",
            Experiment::Impulse { .. } => "impulse",
            Experiment::Arx { .. } => "arx",
            Experiment::Switching(_) => "switching",
        }
    }
}

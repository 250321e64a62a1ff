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
}

fn one_u64() -> u64 {
    1
}

impl Experiment {
    /// The excitation amplitude.
    pub fn size(&self) -> f64 {
        match self {
            Experiment::Step { size }
            | Experiment::Impulse { size }
            | Experiment::Arx { size, .. } => *size,
        }
    }

    /// The name of the kind.
    pub fn name(&self) -> &'static str {
        match self {
            Experiment::Step { .. } => "step",
            Experiment::Impulse { .. } => "impulse",
            Experiment::Arx { .. } => "arx",
        }
    }
}

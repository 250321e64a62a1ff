//! The linear plant (`[plant] kind = "linear"`): a matrix of SISO transfer functions or one MIMO
//! state-space model, discrete (at the physics step) or continuous (zero-order-hold
//! discretised at the physics step), with input delays, effort limits and additive input (load)
//! and output disturbances. It starts at rest at zero; its signals are `<output>.y` and its
//! actuated inputs are named like joints (`<input>.u` is a feed-forward channel).
//!
//! Discrete elements are `z^-d B(z^-1) / A(z^-1)` with `A` monic and `d >= 1` samples of the
//! physics step, as the controllers' models write them. Continuous elements are `num(s) / den(s)`
//! (descending powers of `s`, strictly proper) with a dead time in seconds that is a whole
//! number of physics steps.

use mpc_controllers::iomodel::{ModelError, StateSpace, TransferFunction};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// `[plant.linear]`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinearPlantSpec {
    /// Input names (the actuated "joints", in effort order).
    pub inputs: Vec<String>,
    /// Output names; the signal of output `o` is `o.y`.
    pub outputs: Vec<String>,
    /// The elements are continuous-time (default false: discrete at the physics step).
    #[serde(default)]
    pub continuous: bool,
    /// Transfer functions, one per input-output pair given (pairs not given are zero).
    #[serde(default)]
    pub tf: Vec<TfElement>,
    /// One state-space model over all inputs and outputs (instead of `tf`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub state_space: Option<StateSpaceSpec>,
    /// Additive disturbances.
    #[serde(default, rename = "disturbance")]
    pub disturbances: Vec<LinearDisturbance>,
}

/// `[[plant.linear.tf]]`: one input-output pair.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct TfElement {
    pub output: String,
    pub input: String,
    /// Discrete numerator `B(z^-1)` (without the delay).
    #[serde(default)]
    pub b: Vec<f64>,
    /// Discrete denominator `A(z^-1)`, monic.
    #[serde(default)]
    pub a: Vec<f64>,
    /// Discrete input delay `d >= 1` (physics steps).
    #[serde(default)]
    pub delay: Option<usize>,
    /// Continuous numerator `num(s)`, descending powers.
    #[serde(default)]
    pub num: Vec<f64>,
    /// Continuous denominator `den(s)`, descending powers.
    #[serde(default)]
    pub den: Vec<f64>,
    /// Continuous dead time (s), a whole number of physics steps (default 0).
    #[serde(default)]
    pub dead_time: f64,
}

/// `[plant.linear.state_space]`: `x+ = A x + B u` (or `dx/dt = A x + B u`), `y = C x`.
#[derive(Debug, Clone, PartialEq, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct StateSpaceSpec {
    /// `A`, rows.
    pub a: Vec<Vec<f64>>,
    /// `B`, rows (one column per input).
    pub b: Vec<Vec<f64>>,
    /// `C`, rows (one per output).
    pub c: Vec<Vec<f64>>,
    /// Input delay in physics steps (discrete) ...
    #[serde(default)]
    pub delay: usize,
    /// ... or dead time in seconds (continuous), a whole number of physics steps.
    #[serde(default)]
    pub dead_time: f64,
}

/// Where a disturbance acts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum DisturbanceAt {
    /// Added to an output's signal (an unmeasured offset).
    #[default]
    Output,
    /// Added to an input after its limit (a load).
    Input,
}

/// `[[plant.linear.disturbance]]`: `value` added from `start` for `duration` seconds.
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct LinearDisturbance {
    #[serde(default)]
    pub at: DisturbanceAt,
    /// The output or input name.
    pub name: String,
    pub start: f64,
    /// Length (s; default for ever).
    #[serde(default = "forever")]
    pub duration: f64,
    pub value: f64,
}

fn forever() -> f64 {
    f64::INFINITY
}

/// A linear plant spec that does not hold together: `key` is inside `plant.linear`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct LinearPlantError {
    pub key: String,
    pub message: String,
}

fn lerr(key: impl Into<String>, message: impl Into<String>) -> LinearPlantError {
    LinearPlantError {
        key: key.into(),
        message: message.into(),
    }
}

fn within(prefix: &str) -> impl Fn(ModelError) -> LinearPlantError + '_ {
    move |e| lerr(format!("{prefix}.{}", e.key), e.message)
}

/// One discrete block: `x+ = A x + B u(t - delay)`, adding `C x` to its outputs.
#[derive(Debug, Clone)]
struct Block {
    ss: StateSpace,
    inputs: Vec<usize>,
    outputs: Vec<usize>,
    x: DVector<f64>,
    /// Held inputs waiting out the delay, oldest first (one per input each).
    line: VecDeque<DVector<f64>>,
}

/// The discretised plant at its step, ready to simulate.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    spec: LinearPlantSpec,
    dt: f64,
    blocks: Vec<Block>,
    limits: Vec<f64>,
    steps: usize,
}

fn rows(key: &str, r: &[Vec<f64>]) -> Result<DMatrix<f64>, LinearPlantError> {
    let n = r.len();
    let m = r.first().map_or(0, Vec::len);
    if r.iter().any(|row| row.len() != m) {
        return Err(lerr(key, "rows of different lengths"));
    }
    Ok(DMatrix::from_fn(n, m, |i, j| r[i][j]))
}

/// Most physics steps of one dead time (the plant keeps that many past inputs).
pub const MAX_DEAD_STEPS: f64 = 1e6;

/// Whole physics steps of a dead time.
fn dead_steps(key: &str, t: f64, dt: f64) -> Result<usize, LinearPlantError> {
    let k = (t / dt).round();
    // Written to be false for NaN too (an infinite t / dt gives inf - inf).
    let whole = (t / dt - k).abs() <= 1e-6;
    if !(t.is_finite() && t >= 0.0 && whole) {
        return Err(lerr(
            key,
            format!("must be >= 0 and a whole number of physics steps ({dt} s), got {t}"),
        ));
    }
    if k > MAX_DEAD_STEPS {
        return Err(lerr(
            key,
            format!("{t:e} s is {k:e} physics steps, more than the limit of {MAX_DEAD_STEPS:e}"),
        ));
    }
    Ok(k as usize)
}

impl LinearPlant {
    /// Validates `spec` and discretises it at the physics step `dt`.
    pub fn new(spec: &LinearPlantSpec, dt: f64) -> Result<LinearPlant, LinearPlantError> {
        let names_ok = |key: &str, v: &[String]| {
            if v.is_empty() {
                return Err(lerr(key, "give at least one name"));
            }
            for (i, n) in v.iter().enumerate() {
                if n.is_empty() || n.contains('.') || v[..i].contains(n) {
                    return Err(lerr(
                        key,
                        format!("'{n}' is empty, has a '.' or is given twice"),
                    ));
                }
            }
            Ok(())
        };
        names_ok("inputs", &spec.inputs)?;
        names_ok("outputs", &spec.outputs)?;
        let mut blocks = Vec::new();
        match (&spec.state_space, spec.tf.is_empty()) {
            (Some(_), false) => {
                return Err(lerr("state_space", "give tf or state_space, not both"))
            }
            (None, true) => {
                return Err(lerr(
                    "tf",
                    "give [[plant.linear.tf]] elements or [plant.linear.state_space]",
                ))
            }
            (Some(s), true) => blocks.push(Self::state_space_block(spec, s, dt)?),
            (None, false) => {
                for (k, e) in spec.tf.iter().enumerate() {
                    blocks.push(Self::tf_block(spec, e, k, dt)?);
                }
            }
        }
        for (k, d) in spec.disturbances.iter().enumerate() {
            let key = format!("disturbance.{k}");
            let list = match d.at {
                DisturbanceAt::Output => &spec.outputs,
                DisturbanceAt::Input => &spec.inputs,
            };
            if !list.contains(&d.name) {
                return Err(lerr(
                    format!("{key}.name"),
                    format!(
                        "no {:?} named '{}' (have {})",
                        d.at,
                        d.name,
                        list.join(", ")
                    )
                    .to_lowercase(),
                ));
            }
            if !(d.start.is_finite() && d.value.is_finite() && d.duration > 0.0) {
                return Err(lerr(key, "start and value must be finite, duration > 0"));
            }
        }
        Ok(LinearPlant {
            spec: spec.clone(),
            dt,
            blocks,
            limits: vec![f64::INFINITY; spec.inputs.len()],
            steps: 0,
        })
    }

    fn tf_block(
        spec: &LinearPlantSpec,
        e: &TfElement,
        k: usize,
        dt: f64,
    ) -> Result<Block, LinearPlantError> {
        let key = format!("tf.{k}");
        let find = |what: &str, list: &[String], name: &str| {
            list.iter().position(|n| n == name).ok_or_else(|| {
                lerr(
                    format!("{key}.{what}"),
                    format!("no {what} named '{name}' (have {})", list.join(", ")),
                )
            })
        };
        let i = find("output", &spec.outputs, &e.output)?;
        let j = find("input", &spec.inputs, &e.input)?;
        let (ss, delay) = if spec.continuous {
            if !e.b.is_empty() || !e.a.is_empty() || e.delay.is_some() {
                return Err(lerr(
                    &key,
                    "a continuous element takes num, den and dead_time (not b, a, delay)",
                ));
            }
            let c = StateSpace::from_continuous_tf(&e.num, &e.den).map_err(within(&key))?;
            (
                c.zoh(dt).map_err(within(&key))?,
                dead_steps(&format!("{key}.dead_time"), e.dead_time, dt)?,
            )
        } else {
            if !e.num.is_empty() || !e.den.is_empty() || e.dead_time != 0.0 {
                return Err(lerr(&key, "a discrete element takes b, a and delay (not num, den, dead_time); set plant.linear.continuous = true for s-domain elements"));
            }
            let a = if e.a.is_empty() {
                vec![1.0]
            } else {
                e.a.clone()
            };
            let tf = TransferFunction::new(e.b.clone(), a, e.delay.unwrap_or(1))
                .map_err(within(&key))?;
            // The delay beyond one sample waits in the block's input line, not in its states.
            let one = TransferFunction {
                delay: 1,
                ..tf.clone()
            };
            (observer_form(&one), tf.delay - 1)
        };
        Ok(Block::new(ss, vec![j], vec![i], delay))
    }

    fn state_space_block(
        spec: &LinearPlantSpec,
        s: &StateSpaceSpec,
        dt: f64,
    ) -> Result<Block, LinearPlantError> {
        let key = "state_space";
        let ss = StateSpace {
            a: rows("state_space.a", &s.a)?,
            b: rows("state_space.b", &s.b)?,
            c: rows("state_space.c", &s.c)?,
        };
        ss.validate().map_err(within(key))?;
        if ss.b.ncols() != spec.inputs.len() || ss.c.nrows() != spec.outputs.len() {
            return Err(lerr(
                key,
                format!(
                    "B has {} columns and C {} rows for {} inputs and {} outputs",
                    ss.b.ncols(),
                    ss.c.nrows(),
                    spec.inputs.len(),
                    spec.outputs.len()
                ),
            ));
        }
        let (ss, delay) = if spec.continuous {
            (
                ss.zoh(dt).map_err(within(key))?,
                dead_steps("state_space.dead_time", s.dead_time, dt)?,
            )
        } else {
            if s.delay as f64 > MAX_DEAD_STEPS {
                return Err(lerr(
                    "state_space.delay",
                    format!(
                        "{} physics steps, more than the limit of {MAX_DEAD_STEPS:e}",
                        s.delay
                    ),
                ));
            }
            (ss, s.delay)
        };
        let all = |n: usize| (0..n).collect::<Vec<_>>();
        Ok(Block::new(
            ss,
            all(spec.inputs.len()),
            all(spec.outputs.len()),
            delay,
        ))
    }

    /// The spec it was built from.
    pub fn spec(&self) -> &LinearPlantSpec {
        &self.spec
    }

    /// Signal names, `<output>.y` in output order.
    pub fn signal_names(spec: &LinearPlantSpec) -> Vec<String> {
        spec.outputs.iter().map(|o| format!("{o}.y")).collect()
    }

    /// Sets the effort bound of input `j`.
    pub fn set_effort_limit(&mut self, j: usize, limit: f64) {
        if let Some(l) = self.limits.get_mut(j) {
            *l = limit;
        }
    }

    /// Removes the `[[plant.linear.disturbance]]` entries from this plant.
    pub fn clear_disturbances(&mut self) {
        self.spec.disturbances.clear();
    }

    /// Time (s) since the start.
    pub fn time(&self) -> f64 {
        self.steps as f64 * self.dt
    }

    fn disturbance(&self, at: DisturbanceAt, index: usize, t: f64) -> f64 {
        let names = match at {
            DisturbanceAt::Output => &self.spec.outputs,
            DisturbanceAt::Input => &self.spec.inputs,
        };
        let half = 0.5 * self.dt;
        self.spec
            .disturbances
            .iter()
            .filter(|d| d.at == at && d.name == names[index])
            .filter(|d| t >= d.start - half && t < d.start + d.duration - half)
            .map(|d| d.value)
            .sum()
    }

    /// The outputs now (with output disturbances), in output order.
    pub fn outputs(&self) -> DVector<f64> {
        let t = self.time();
        let mut y = DVector::from_fn(self.spec.outputs.len(), |i, _| {
            self.disturbance(DisturbanceAt::Output, i, t)
        });
        for b in &self.blocks {
            let cy = &b.ss.c * &b.x;
            for (r, &i) in b.outputs.iter().enumerate() {
                y[i] += cy[r];
            }
        }
        y
    }

    /// One step with the efforts `u` held (clipped to their limits, input disturbances added);
    /// returns which inputs were clipped.
    pub fn step(&mut self, u: &[f64]) -> Vec<bool> {
        let t = self.time();
        let mut clipped = vec![false; self.limits.len()];
        let applied: Vec<f64> = (0..self.limits.len())
            .map(|j| {
                let v = u.get(j).copied().unwrap_or(0.0);
                let l = self.limits[j];
                clipped[j] = v.abs() > l;
                v.clamp(-l, l) + self.disturbance(DisturbanceAt::Input, j, t)
            })
            .collect();
        for b in &mut self.blocks {
            let now = DVector::from_iterator(b.inputs.len(), b.inputs.iter().map(|&j| applied[j]));
            b.line.push_back(now);
            let held = b
                .line
                .pop_front()
                .unwrap_or_else(|| DVector::zeros(b.inputs.len()));
            b.x = &b.ss.a * &b.x + &b.ss.b * held;
        }
        self.steps += 1;
        clipped
    }

    /// The discrete transfer function from input `j` to output `i` at the physics step (the sum
    /// of the blocks that connect them; `None` when none does or several do).
    pub fn transfer_function(&self, i: usize, j: usize) -> Option<TransferFunction> {
        let mut found = None;
        for b in &self.blocks {
            if let (Some(r), Some(c)) = (
                b.outputs.iter().position(|&o| o == i),
                b.inputs.iter().position(|&x| x == j),
            ) {
                if found.is_some() {
                    return None;
                }
                found = Some(b.ss.transfer_function(r, c, b.line.len()));
            }
        }
        found
    }
}

impl Block {
    fn new(ss: StateSpace, inputs: Vec<usize>, outputs: Vec<usize>, delay: usize) -> Block {
        let n = ss.a.nrows();
        let line = (0..delay).map(|_| DVector::zeros(inputs.len())).collect();
        Block {
            ss,
            inputs,
            outputs,
            x: DVector::zeros(n),
            line,
        }
    }
}

/// `z^-d B / A` (`d >= 1`) as `x+ = A x + B u`, `y = x_1` (observer canonical form, `d` states
/// more than `z^-1 B / A`).
fn observer_form(tf: &TransferFunction) -> StateSpace {
    let num = tf.delayed_b();
    let n = (tf.a.len() - 1).max(num.len() - 1).max(1);
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, 1);
    for i in 0..n {
        a[(i, 0)] = -tf.a.get(i + 1).copied().unwrap_or(0.0);
        if i + 1 < n {
            a[(i, i + 1)] = 1.0;
        }
        b[(i, 0)] = num.get(i + 1).copied().unwrap_or(0.0);
    }
    let mut c = DMatrix::zeros(1, n);
    c[(0, 0)] = 1.0;
    StateSpace { a, b, c }
}

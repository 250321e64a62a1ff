//! `tilt_mpc`: the analytic predictive tilt law of Okulski & Lawrynczuk (2018) on the tilt model
//! with input delay ([`TiltModel`]: the paper's two states, or three with the forward speed),
//! under an optional slow PD speed loop that sets its tilt setpoint (the paper's cascade).
//!
//! Every sample, with the tilt in `scale` units (degrees by default, as the paper's CV):
//! - the free response `phi0(k+i)`, `i = 1..N`: the model from the measured state
//!   `(rate, tilt[, speed])`, the inputs already sent and not yet applied (the delay), then `u` held at
//!   `u(k-1)`;
//! - the dynamic matrix `G` (`N x Nu`) of the model's step response `s_i` (zero for
//!   `i <= delay`), `G[i][j] = s_(i-j)`;
//! - `Delta U = K (phi_sp - phi0)`, `K = (G'G + lambda I)^-1 G'`, of which only the first row is
//!   computed (once, in `new`) and the first move applied: `u(k) = u(k-1) + k_1 (phi_sp - phi0)`,
//!   clamped to the effort limit. The setpoint is constant over the horizon.
//!
//! The outer loop (`speed`): every `every` samples `phi_sp = kp (r - v) - kd dv/dt` in radians
//! (then scaled) from the measured speed `v`, its setpoint `r` (0) held in between.

use crate::iomodel::tilt::TiltModel;
use crate::iomodel::tilt::TiltState;
use crate::{Command, ControlError, Controller, Diagnostics, Observation, Preview, Signals};
use nalgebra::{DMatrix, DVector};
use std::collections::VecDeque;

/// `[controller.tilt_mpc.speed]`: the outer PD speed loop.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct SpeedLoop {
    /// Measured speed signal.
    pub measured: String,
    /// Speed setpoint (default 0).
    #[serde(default)]
    pub setpoint: f64,
    /// Proportional gain (rad of tilt setpoint per unit of speed error).
    pub kp: f64,
    /// Derivative gain on the measured speed (rad per unit of acceleration; default 0).
    #[serde(default)]
    pub kd: f64,
    /// Samples between updates (default 5).
    #[serde(default = "five")]
    pub every: usize,
}

fn five() -> usize {
    5
}
fn deg() -> f64 {
    180.0 / std::f64::consts::PI
}

/// `[controller.tilt_mpc]`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct TiltMpcSettings {
    /// The tilt model (from `mpc-testbed identify`, tilt in radians).
    pub model: TiltModel,
    /// Measured tilt signal.
    pub tilt: String,
    /// Measured tilt-rate signal.
    pub rate: String,
    /// Measured forward speed, the third state of a three-state model (none for two states).
    #[serde(default)]
    pub velocity: Option<String>,
    /// Actuated joints, all driven with the same command.
    pub joints: Vec<String>,
    /// Prediction horizon `N`.
    pub n: usize,
    /// Control horizon `Nu`.
    pub nu: usize,
    /// Move weight `lambda`.
    pub lambda: f64,
    /// Tilt units of the law per radian (default degrees, as the paper's `lambda`).
    #[serde(default = "deg")]
    pub scale: f64,
    /// Fixed tilt setpoint (rad) when there is no speed loop, added to its output otherwise.
    #[serde(default)]
    pub setpoint: f64,
    /// The outer speed loop (the cascade); none by default.
    #[serde(default)]
    pub speed: Option<SpeedLoop>,
}

/// The controller (see the module docs).
pub struct TiltMpc {
    s: TiltMpcSettings,
    tilt: usize,
    rate: usize,
    velocity: Option<usize>,
    joints: Vec<usize>,
    speed: Option<(usize, SpeedLoop)>,
    limit: f64,
    nu_out: usize,
    /// First row of `K`.
    gain: DVector<f64>,
    /// Commands sent and not yet applied by the plant (oldest first, `delay` of them).
    pending: VecDeque<f64>,
    last: f64,
    setpoint: f64,
    speed_prev: Option<f64>,
    sample: usize,
}

fn cfg(msg: String) -> ControlError {
    ControlError::Config(msg)
}

/// Step response `s_1..s_n` of the tilt to a unit input step at `k = 0` (delayed by the model).
pub fn step_response(m: &TiltModel, n: usize) -> Vec<f64> {
    let mut x = [0.0; 3];
    (1..=n)
        .map(|i| {
            let u = if i > m.delay { 1.0 } else { 0.0 };
            x = m.step(&x, u);
            x[1]
        })
        .collect()
}

/// First row of `(G'G + lambda I)^-1 G'` for the step response `s` (length `n`).
pub fn gain_row(s: &[f64], nu: usize, lambda: f64) -> Option<DVector<f64>> {
    let n = s.len();
    let g = DMatrix::from_fn(n, nu, |i, j| if i >= j { s[i - j] } else { 0.0 });
    let mut h = g.transpose() * &g;
    for j in 0..nu {
        h[(j, j)] += lambda;
    }
    let k = h.cholesky()?.solve(&g.transpose());
    Some(k.row(0).transpose())
}

impl TiltMpc {
    /// Checks the settings against the wiring and precomputes the gain row.
    pub fn new(signals: &Signals, s: &TiltMpcSettings) -> Result<Self, ControlError> {
        if s.n == 0 || s.nu == 0 || s.nu > s.n {
            return Err(cfg(format!(
                "n = {}, nu = {}: need 1 <= nu <= n",
                s.n, s.nu
            )));
        }
        if s.n <= s.model.delay {
            return Err(cfg(format!(
                "n = {} must exceed the model's delay {}",
                s.n, s.model.delay
            )));
        }
        if !(s.lambda.is_finite() && s.lambda >= 0.0 && s.scale.is_finite() && s.scale > 0.0) {
            return Err(cfg("lambda must be >= 0 and scale > 0".into()));
        }
        s.model.validate().map_err(|e| cfg(e.0))?;
        if !s.setpoint.is_finite() {
            return Err(cfg("setpoint must be finite".into()));
        }
        let velocity = match (&s.velocity, s.model.states()) {
            (Some(v), 3) => Some(signals.measured_index(v)?),
            (None, 2) => None,
            (v, n) => {
                return Err(cfg(format!(
                    "velocity: a {n}-state model {} (velocity = {v:?})",
                    if n == 3 {
                        "needs the measured forward speed, its third state"
                    } else {
                        "takes no speed state"
                    }
                )))
            }
        };
        if s.joints.is_empty() {
            return Err(cfg("joints: name at least one actuated joint".into()));
        }
        let joints = s
            .joints
            .iter()
            .map(|j| signals.actuated_index(j))
            .collect::<Result<Vec<_>, _>>()?;
        let speed = match &s.speed {
            Some(l) if l.every == 0 || !(l.kp.is_finite() && l.kd.is_finite()) => {
                return Err(cfg("speed: every must be >= 1 and kp, kd finite".into()))
            }
            Some(l) => Some((signals.measured_index(&l.measured)?, l.clone())),
            None => None,
        };
        let step: Vec<f64> = step_response(&s.model, s.n)
            .into_iter()
            .map(|v| v * s.scale)
            .collect();
        let gain = gain_row(&step, s.nu, s.lambda).ok_or_else(|| {
            cfg("G'G + lambda I is singular: raise lambda or check the model's b".into())
        })?;
        let limit = joints
            .iter()
            .map(|&j| signals.effort_limit[j])
            .fold(f64::INFINITY, f64::min);
        Ok(TiltMpc {
            tilt: signals.measured_index(&s.tilt)?,
            rate: signals.measured_index(&s.rate)?,
            velocity,
            joints,
            speed,
            limit,
            nu_out: signals.actuated.len(),
            gain,
            pending: VecDeque::from(vec![0.0; s.model.delay]),
            last: 0.0,
            setpoint: s.setpoint,
            speed_prev: None,
            sample: 0,
            s: s.clone(),
        })
    }

    /// The tilt setpoint (rad) after this sample's speed-loop update.
    fn setpoint(&mut self, y: &DVector<f64>) -> f64 {
        if let Some((i, l)) = &self.speed {
            if self.sample.is_multiple_of(l.every) {
                let v = y[*i];
                let dv = self
                    .speed_prev
                    .map(|p| (v - p) / (l.every as f64))
                    .unwrap_or(0.0);
                self.speed_prev = Some(v);
                self.setpoint = self.s.setpoint + l.kp * (l.setpoint - v) - l.kd * dv;
            }
        }
        self.setpoint
    }

    /// The free response `phi0(k+1..k+N)` in law units.
    fn free_response(&self, x0: TiltState) -> DVector<f64> {
        let m = &self.s.model;
        let mut x = x0;
        DVector::from_iterator(
            self.s.n,
            (0..self.s.n).map(|i| {
                let u = self.pending.get(i).copied().unwrap_or(self.last);
                x = m.step(&x, u);
                x[1] * self.s.scale
            }),
        )
    }
}

impl Controller for TiltMpc {
    fn name(&self) -> &str {
        "tilt_mpc"
    }

    fn reset(&mut self, _obs: &Observation) {
        self.pending = VecDeque::from(vec![0.0; self.s.model.delay]);
        self.last = 0.0;
        self.setpoint = self.s.setpoint;
        self.speed_prev = None;
        self.sample = 0;
    }

    fn step(&mut self, _t: f64, obs: &Observation, _r: &Preview) -> Result<Command, ControlError> {
        let (tilt, rate) = (obs.y[self.tilt], obs.y[self.rate]);
        let v = self.velocity.map(|i| obs.y[i]).unwrap_or(0.0);
        if !(tilt.is_finite() && rate.is_finite() && v.is_finite()) {
            return Err(ControlError::Failed(format!(
                "tilt_mpc: measured {}, {} or {:?} is not finite",
                self.s.tilt, self.s.rate, self.s.velocity
            )));
        }
        let sp = self.setpoint(&obs.y) * self.s.scale;
        self.sample += 1;
        let free = self.free_response([rate, tilt, v]);
        let du: f64 = self
            .gain
            .iter()
            .zip(free.iter())
            .map(|(k, f)| k * (sp - f))
            .sum();
        let u = (self.last + du).clamp(-self.limit, self.limit);
        self.last = u;
        if self.s.model.delay > 0 {
            self.pending.pop_front();
            self.pending.push_back(u);
        }
        let mut out = DVector::zeros(self.nu_out);
        for &j in &self.joints {
            out[j] = u;
        }
        Ok(Command {
            u: out,
            diag: Diagnostics::default(),
        })
    }
}

/// One step of the tuning recipe: the horizons and weight tried and whether the closed loop on
/// the model settled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TuneStep {
    /// Prediction horizon.
    pub n: usize,
    /// Control horizon.
    pub nu: usize,
    /// Move weight.
    pub lambda: f64,
    /// Whether the closed loop on the model settled.
    pub settled: bool,
}

/// True when the law with `(n, nu, lambda)` brings `m` from a 0.05 rad tilt to within 1 % of it
/// in the last quarter of 10 s at the model's sample (a growing or sustained oscillation fails).
pub fn settles(m: &TiltModel, n: usize, nu: usize, lambda: f64, scale: f64, limit: f64) -> bool {
    let step: Vec<f64> = step_response(m, n).into_iter().map(|v| v * scale).collect();
    let Some(gain) = gain_row(&step, nu, lambda) else {
        return false;
    };
    let mut x: TiltState = [0.0, 0.05, 0.0];
    let mut pending = VecDeque::from(vec![0.0; m.delay]);
    let mut last = 0.0;
    let steps = 1000;
    let mut tail = 0.0_f64;
    for k in 0..steps {
        let mut xf = x;
        let du: f64 = (0..n)
            .map(|i| {
                xf = m.step(&xf, pending.get(i).copied().unwrap_or(last));
                gain[i] * (0.0 - xf[1] * scale)
            })
            .sum();
        last = (last + du).clamp(-limit, limit);
        pending.push_back(last);
        x = m.step(&x, pending.pop_front().unwrap_or(last));
        if !x.iter().all(|v| v.is_finite()) || x[1].abs() > 1.0 {
            return false;
        }
        if k >= 3 * steps / 4 {
            tail = tail.max(x[1].abs());
        }
    }
    tail < 0.01 * 0.05
}

/// The paper's tuning recipe on the model: from `N = 100, Nu = N, lambda = 1`, lower lambda
/// (by 20 % a step) until the closed loop settles, then shorten `N` (by 5) while it still
/// settles, then `Nu`; returns every step tried, the last settled one being the result.
pub fn tune_recipe(m: &TiltModel, scale: f64, limit: f64) -> Vec<TuneStep> {
    let mut path = Vec::new();
    let (mut n, mut lambda) = (100, 1.0);
    let mut nu = n;
    let try_it = |n: usize, nu: usize, lambda: f64, path: &mut Vec<TuneStep>| {
        let settled = settles(m, n, nu, lambda, scale, limit);
        path.push(TuneStep {
            n,
            nu,
            lambda,
            settled,
        });
        settled
    };
    while !try_it(n, nu, lambda, &mut path) {
        lambda *= 0.8;
        if lambda < 1e-6 {
            return path;
        }
    }
    while n - 5 > m.delay && n - 5 >= 5 && try_it(n - 5, (n - 5).min(nu), lambda, &mut path) {
        n -= 5;
        nu = nu.min(n);
    }
    while nu > 5 && try_it(n, nu - 5, lambda, &mut path) {
        nu -= 5;
    }
    path.push(TuneStep {
        n,
        nu,
        lambda,
        settled: true,
    });
    path
}

#[cfg(test)]
mod tests {
    use super::*;
    // The identification's test models: an unstable tilt pair, and the pair with a speed state
    // fed back into the rate (back EMF).
    use crate::iomodel::tilt::tests::{truth as model, truth3 as model3};

    #[test]
    fn gain_row_is_the_least_squares_first_move() {
        // lambda = 0, Nu = 1: K = G'/(G'G), the least-squares step size.
        let s = [0.0, 1.0, 2.0, 2.5];
        let k = gain_row(&s, 1, 0.0).unwrap();
        let gg: f64 = s.iter().map(|v| v * v).sum();
        for (a, b) in k.iter().zip(s) {
            assert!((a - b / gg).abs() < 1e-12);
        }
    }

    fn settings(m: TiltModel) -> TiltMpcSettings {
        TiltMpcSettings {
            velocity: (m.states() == 3).then(|| "v".into()),
            model: m,
            tilt: "tilt".into(),
            rate: "rate".into(),
            joints: vec!["w".into()],
            n: 30,
            nu: 25,
            lambda: 0.055,
            scale: deg(),
            setpoint: 0.0,
            speed: None,
        }
    }

    fn signals() -> Signals {
        Signals {
            measured: vec!["rate".into(), "tilt".into(), "v".into()],
            reference: vec![],
            actuated: vec!["w".into()],
            effort_limit: vec![1.0],
            period: 0.01,
        }
    }

    #[test]
    fn it_balances_the_model_it_predicts_with() {
        for m in [model(), model3()] {
            let mut c = TiltMpc::new(&signals(), &settings(m.clone())).unwrap();
            let mut x: TiltState = [0.0, 0.05, 0.0];
            let mut queue = VecDeque::from(vec![0.0; 4]);
            let preview = Preview {
                dt: 0.01,
                values: vec![DVector::zeros(0)],
            };
            for k in 0..500 {
                let obs = Observation {
                    y: DVector::from_vec(x.to_vec()),
                    x: DVector::zeros(0),
                };
                let u = c.step(k as f64 * 0.01, &obs, &preview).unwrap().u[0];
                assert!(u.abs() <= 1.0);
                queue.push_back(u);
                x = m.step(&x, queue.pop_front().unwrap());
            }
            // The law regulates the tilt (and so its rate); a speed state is left to decay.
            assert!(
                x[0].hypot(x[1]) < 1e-3,
                "{} states: not balanced: {x:?}",
                m.states()
            );
        }
    }

    #[test]
    fn the_speed_state_and_the_velocity_signal_go_together() {
        let mut s = settings(model3());
        s.velocity = None;
        let e = TiltMpc::new(&signals(), &s).err().unwrap().to_string();
        assert!(e.contains("velocity") && e.contains("3-state"), "{e}");
        let mut s = settings(model());
        s.velocity = Some("v".into());
        let e = TiltMpc::new(&signals(), &s).err().unwrap().to_string();
        assert!(e.contains("takes no speed state"), "{e}");
        let mut s = settings(model3());
        s.model.a[2].pop();
        let e = TiltMpc::new(&signals(), &s).err().unwrap().to_string();
        assert!(e.contains("3 x 3"), "{e}");
    }

    #[test]
    fn the_recipe_ends_on_a_law_that_settles_the_model() {
        let m = model();
        let path = tune_recipe(&m, deg(), 1.0);
        let last = path.last().unwrap();
        assert!(settles(&m, last.n, last.nu, last.lambda, deg(), 1.0));
        assert!(last.n <= 100 && last.nu <= last.n && last.lambda <= 1.0);
        // Each horizon shortening kept a settling loop; the first settled lambda is the one kept.
        let first = path.iter().position(|s| s.settled).unwrap();
        assert!(path[..first].iter().all(|s| !s.settled && s.n == 100));
    }
}

//! The `switching` identification of a balancing robot (Okulski & Lawrynczuk 2018): on fresh
//! plants of the rig (sensor noise and delay, input delay and motors as in a run; the world's
//! disturbances left out),
//!
//! 1. the closed-loop experiment: a switching controller with hysteresis keeps the robot
//!    oscillating about upright. With `s = tilt - setpoint + c rate`, the side `sigma` flips to
//!    +1 when `s > hysteresis` and to -1 when `s < -hysteresis`; the command is
//!    `sigma * high` while the rate has the sign `sigma` (tilting further away) and `sigma * low`
//!    otherwise: the paper's eq. (1), two levels switched on the signs of tilt and tilt rate.
//!    An optional slow speed loop sets the setpoint `-speed_gain * speed`, as the paper's outer
//!    loop does;
//! 2. the prediction-error fit of the two-state model with the stated input delay, then its
//!    output-error refinement over many `horizon`-step simulations
//!    ([`mpc_controllers::iomodel::tilt`]);
//! 3. a PD experiment (same speed loop) whose data give the validation fit (NRMSE %).
//!
//! The model file carries the model (`tilt`), its poles and the fits. An experiment that falls
//! before it has enough data for the fit is a failed identification
//! ([`IdentifyError::Failed`]) whose message names `identify.duration`.

use crate::rig::Rig;
use crate::sim::sensors::Sensors;
use crate::sim::{new_plant, Disturbances, InputDelay};
use crate::world::identify::{IdentifySpec, Switching};
use crate::world::model_file::ModelFile;
use crate::world::{Scenario, WorldError};
use mpc_controllers::iomodel::tilt::{
    fit_prediction_error, refine_output_error, OutputError, TiltData,
};
use std::collections::BTreeMap;

/// Why `identify` gave no model.
#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    /// The world or its `[identify]` table cannot be used (bad input).
    #[error(transparent)]
    Input(#[from] WorldError),
    /// The experiment ran and failed (a robot that fell over before the fit had enough data):
    /// the message names the key to change; `u` and `y` are what it recorded until then.
    #[error("{message}")]
    Failed {
        message: String,
        u: Vec<f64>,
        y: Vec<f64>,
    },
}

/// Where the experiment reads and drives.
struct Wiring {
    inputs: Vec<usize>,
    tilt: usize,
    rate: usize,
    speed: Option<usize>,
    limit: f64,
}

fn wiring(
    scenario: &Scenario,
    rig: &Rig,
    spec: &IdentifySpec,
    sw: &Switching,
) -> Result<Wiring, WorldError> {
    let key = |k: &str| format!("identify.{k}");
    let mut inputs = Vec::new();
    for (k, name) in std::iter::once(("input", &spec.input))
        .chain(sw.also.iter().map(|a| ("experiment.also", a)))
    {
        let j = rig
            .actuated()
            .iter()
            .position(|a| a == name)
            .ok_or_else(|| scenario.error(&key(k), format!("no actuated joint '{name}'")))?;
        inputs.push(j);
    }
    let signal = |k: &str, name: &str| {
        rig.layout()
            .index(name)
            .ok_or_else(|| scenario.error(&key(k), format!("no signal '{name}'")))
    };
    let levels = [sw.high, sw.low, sw.hysteresis, sw.fall];
    if levels.iter().any(|v| !(v.is_finite() && *v > 0.0)) || sw.low > sw.high {
        return Err(scenario.error(
            "identify.experiment",
            "switching needs high >= low > 0, hysteresis > 0 and fall > 0",
        ));
    }
    if !(sw.states == 2 || sw.states == 3) {
        return Err(scenario.error(
            "identify.experiment.states",
            format!("{} states: the tilt model has 2 or 3", sw.states),
        ));
    }
    if sw.states == 3 && sw.speed.is_none() {
        return Err(scenario.error(
            "identify.experiment.speed",
            "a 3-state model needs the measured speed (its third state)",
        ));
    }
    if !(sw.speed_weight.is_finite() && sw.speed_weight >= 0.0) {
        return Err(scenario.error(
            "identify.experiment.speed_weight",
            format!("{} must be finite and >= 0", sw.speed_weight),
        ));
    }
    if sw.horizon == 0 || sw.stride == 0 || sw.speed_every == 0 || sw.starts == 0 {
        return Err(scenario.error(
            "identify.experiment",
            "horizon, stride, speed_every and starts must be >= 1",
        ));
    }
    Ok(Wiring {
        tilt: signal("output", &spec.output)?,
        rate: signal("experiment.rate", &sw.rate)?,
        speed: sw
            .speed
            .as_deref()
            .map(|s| signal("experiment.speed", s))
            .transpose()?,
        limit: inputs
            .iter()
            .map(|&j| rig.effort_limits()[j])
            .fold(f64::INFINITY, f64::min),
        inputs,
    })
}

/// The controller of an experiment: (tilt - setpoint, rate) -> command.
enum Law {
    Switching { side: f64 },
    Pd { kp: f64, kd: f64 },
}

/// Runs one experiment of `steps` samples; returns its data and the time it fell, if it did.
fn experiment(
    scenario: &Scenario,
    rig: &Rig,
    sw: &Switching,
    w: &Wiring,
    mut law: Law,
    steps: usize,
    seed: u64,
) -> Result<(TiltData, Option<f64>), WorldError> {
    let mut plant = new_plant(scenario, rig)?;
    plant.drop_own_disturbances();
    let mut sensors = Sensors::new(scenario.noise.clone(), scenario.delay.clone(), seed);
    let none = [];
    let mut disturbances = Disturbances::new(&none);
    let mut delay = InputDelay::new(scenario.world.plant.input_delay);
    let mut u = vec![0.0; rig.actuated().len()];
    let mut data = TiltData::default();
    let mut setpoint = 0.0;
    for k in 0..steps {
        let truth = plant.read(rig.layout());
        if truth[w.tilt].abs() > sw.fall || !truth[w.tilt].is_finite() {
            return Ok((data, Some(k as f64 * scenario.period)));
        }
        let y = sensors.measure(&truth);
        let (tilt, rate) = (y[w.tilt], y[w.rate]);
        if let (Some(i), true) = (w.speed, k % sw.speed_every == 0) {
            setpoint = -sw.speed_gain * y[i];
        }
        let e = tilt - setpoint;
        let cmd = match &mut law {
            Law::Switching { side } => {
                let s = e + sw.rate_weight * rate;
                if s > sw.hysteresis {
                    *side = 1.0;
                } else if s < -sw.hysteresis {
                    *side = -1.0;
                }
                *side
                    * if rate.signum() == *side {
                        sw.high
                    } else {
                        sw.low
                    }
            }
            Law::Pd { kp, kd } => (*kp * e + *kd * rate).clamp(-w.limit, w.limit),
        };
        for &j in &w.inputs {
            u[j] = cmd;
        }
        data.omega.push(rate);
        data.phi.push(tilt);
        if let (Some(i), 3) = (w.speed, sw.states) {
            data.speed.push(y[i]);
        }
        data.u.push(cmd);
        let applied = delay.apply(&u);
        for sub in 0..scenario.substeps {
            let ts = (k * scenario.substeps + sub) as f64 * scenario.plant.dt;
            plant.substep(&applied, ts, scenario.plant.dt, &mut disturbances);
        }
    }
    Ok((data, None))
}

/// Runs the `switching` identification (see the module docs); returns the model file and the
/// switching experiment's commands and tilt.
pub fn identify(
    scenario: &Scenario,
    rig: &Rig,
    spec: &IdentifySpec,
    sw: &Switching,
) -> Result<(ModelFile, Vec<f64>, Vec<f64>), IdentifyError> {
    let w = wiring(scenario, rig, spec, sw)?;
    let period = scenario.period;
    let steps = (spec.duration / period).round() as usize;
    let seed = scenario.world.sim.seed;
    let need = sw.delay + 10 * sw.horizon;
    let fell = |what: &str, data: &TiltData, t: f64| {
        IdentifyError::Failed {
        message: scenario.error(
            "identify.duration",
            format!(
                "the {what} experiment fell over (|{}| > {}) at t = {t:.2} s after {} samples; the fit needs {need} (delay + 10 horizons): change the experiment's levels or gains",
                spec.output,
                sw.fall,
                data.phi.len()
            ),
        )
        .to_string(),
        u: data.u.clone(),
        y: data.phi.clone(),
    }
    };
    let (data, fell_at) = experiment(
        scenario,
        rig,
        sw,
        &w,
        Law::Switching { side: 1.0 },
        steps,
        seed,
    )?;
    if let Some(t) = fell_at.filter(|_| data.phi.len() < need) {
        return Err(fell("switching", &data, t));
    }
    let vsteps = (sw.validation_duration.unwrap_or(spec.duration) / period).round() as usize;
    let pd = Law::Pd {
        kp: sw.validation_kp,
        kd: sw.validation_kd,
    };
    let (validation, vfell) = experiment(scenario, rig, sw, &w, pd, vsteps, seed.wrapping_add(1))?;
    if let Some(t) = vfell.filter(|_| validation.phi.len() < need) {
        return Err(fell("PD validation", &validation, t));
    }
    let t0 = std::time::Instant::now();
    let fit_err = |e: mpc_controllers::iomodel::tilt::TiltFitError| {
        scenario.error("identify.experiment", e.0)
    };
    let pe = fit_prediction_error(&data, sw.delay).map_err(fit_err)?;
    let oe = OutputError {
        horizon: sw.horizon,
        stride: sw.stride,
        starts: sw.starts,
        iterations: sw.iterations,
        speed_weight: sw.speed_weight,
    };
    let refined = refine_output_error(&data, &pe, &oe).map_err(fit_err)?;
    let fit_time = t0.elapsed().as_secs_f64();
    let m = refined.model;
    let mut fit = BTreeMap::from([
        ("samples".to_string(), data.phi.len() as f64),
        ("simulations".into(), refined.simulations as f64),
        ("cost_prediction_error_fit".into(), refined.cost_before),
        ("cost_output_error_fit".into(), refined.cost_after),
        ("nrmse_identification".into(), m.fit_percent(&data, &oe)),
        ("nrmse_validation".into(), m.fit_percent(&validation, &oe)),
        (
            "nrmse_validation_prediction_error_fit".into(),
            pe.fit_percent(&validation, &oe),
        ),
        ("fit_seconds".into(), fit_time),
    ]);
    for (i, (re, im)) in m.poles().iter().enumerate() {
        fit.insert(format!("pole{}_re", i + 1), *re);
        fit.insert(format!("pole{}_im", i + 1), *im);
    }
    if let Some(p) = m.dominant_real_pole() {
        fit.insert("dominant_pole".into(), p);
        fit.insert("dominant_pole_rate_per_s".into(), p.ln() / period);
    }
    if let Some(t) = fell_at {
        fit.insert("fell_at_s".into(), t);
    }
    let mut outputs = vec![sw.rate.clone(), spec.output.clone()];
    outputs.extend(sw.speed.iter().filter(|_| m.states() == 3).cloned());
    let mut inputs = vec![spec.input.clone()];
    inputs.extend(sw.also.iter().cloned());
    let model = ModelFile {
        source: format!(
            "mpc-testbed identify: switching experiment on '{}' -> '{}', '{}' of world {} (prediction-error fit, then Levenberg-Marquardt output-error refinement over {}-step simulations)",
            spec.input, sw.rate, spec.output, scenario.name, sw.horizon
        ),
        period,
        inputs,
        outputs,
        u0: vec![0.0],
        y0: vec![0.0; m.states()],
        fit,
        tilt: Some(m),
        ..Default::default()
    };
    Ok((model, data.u, data.phi))
}

//! `mpc-testbed identify`: the world's `[identify]` experiment run on fresh plants of its rig
//! (sensor noise and delay as in a run, the world's disturbances left out), averaged over the
//! repeats, and the model it gives as a [`ModelFile`] a world can name
//! (`controller.<kind>.model = { file = "..." }`).
//!
//! - `step`: `g_k = (y(t0 + k) - y0) / size`; the settling length `N` is the first sample after
//!   which the response stays within `settle_tolerance` of its largest value around `g_N` (the
//!   check DMC makes); a response that has not settled by 90 % of the record is an error. The
//!   impulse response is `g_k - g_(k-1)`; the first-order fit takes `K = g_N`, the dead time as
//!   the samples before `|g| > 2 % K`, and the time constant from the first sample past half of
//!   `K` (exact for a first-order-plus-dead-time plant).
//! - `impulse`: `h_k = (y(t0 + k) - y0) / size`, the step response its running sum.
//! - `switching`: a balancing robot's closed-loop experiment and two-state tilt model
//!   ([`crate::tilt_identify`]).
//! - `arx`: a pseudo-random binary sequence, then [`fit_arx`] on the deviations; the step and
//!   impulse responses of the fitted model (when it is stable).
//!
//! When `input` is a channel the world's cascade sets (`[controller.cascade] sets`), the input is
//! that setpoint and the cascade's inner controller closes its loop on the plant every period
//! ([`inner`]): the model is the one the outer controller predicts with.

mod inner;

use crate::rig::Rig;
use crate::sim::sensors::Sensors;
use crate::sim::{new_plant, Disturbances};
use crate::world::identify::{Experiment, IdentifySpec};
use crate::world::model_file::{FirstOrderFit, ModelFile};
use crate::world::{Scenario, WorldError};
use mpc_controllers::iomodel::{convert, fit_arx, ImpulseResponse, StepResponse};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;

pub use crate::tilt_identify::IdentifyError;

/// What an experiment recorded (averaged over the repeats) and the model it gives.
#[derive(Debug, Clone)]
pub struct Identified {
    /// The model file.
    pub model: ModelFile,
    /// Applied input per control period from the start of the excitation.
    pub u: Vec<f64>,
    /// Mean measured output at the same samples.
    pub y: Vec<f64>,
}

fn err(scenario: &Scenario, key: &str, message: impl Into<String>) -> WorldError {
    scenario.error(&format!("identify.{key}"), message)
}

/// Where the experiment's input goes: an actuated joint, or the setpoint of the cascade's inner
/// loop.
enum Drive {
    Joint(usize),
    Inner(Box<inner::InnerLoop>),
}

/// The excitation `u(k) - u0` of the experiment at sample `k` of the record.
fn excitation(e: &Experiment, n: usize) -> Vec<f64> {
    match e {
        Experiment::Step { size } => vec![*size; n],
        Experiment::Impulse { size } => (0..n).map(|k| if k == 0 { *size } else { 0.0 }).collect(),
        Experiment::Switching(_) => vec![0.0; n],
        Experiment::Arx {
            size, dwell, seed, ..
        } => {
            let mut rng = ChaCha8Rng::seed_from_u64(*seed);
            let mut s = 1.0;
            (0..n)
                .map(|k| {
                    if k % (*dwell).max(1) == 0 && rng.random_bool(0.5) {
                        s = -s;
                    }
                    size * s
                })
                .collect()
        }
    }
}

/// Runs the world's `[identify]` experiment (see the module docs).
pub fn identify(scenario: &Scenario, rig: &Rig) -> Result<Identified, IdentifyError> {
    let Some(spec) = &scenario.world.identify else {
        return Err(scenario
            .error("identify", "the world has no [identify] table")
            .into());
    };
    if let Experiment::Switching(sw) = &spec.experiment {
        let (model, u, y) = crate::tilt_identify::identify(scenario, rig, spec, sw)?;
        return Ok(Identified { model, u, y });
    }
    let period = scenario.period;
    let hold = (spec.hold / period).round() as usize;
    let n = (spec.duration / period).round() as usize;
    let mut drive = match inner::InnerLoop::new(scenario, rig, &spec.input)? {
        Some(l) => Drive::Inner(Box::new(l)),
        None => Drive::Joint(
            rig.actuated()
                .iter()
                .position(|a| *a == spec.input)
                .ok_or_else(|| {
                    err(
                        scenario,
                        "input",
                        format!(
                            "no actuated joint '{}' (nor a channel [controller.cascade] sets)",
                            spec.input
                        ),
                    )
                })?,
        ),
    };
    let i = rig
        .layout()
        .index(&spec.output)
        .ok_or_else(|| err(scenario, "output", format!("no signal '{}'", spec.output)))?;
    let du = excitation(&spec.experiment, n + 1);
    let mut y_sum = vec![0.0; n + 1];
    let mut y0_sum = 0.0;
    let none = [];
    for r in 0..spec.repeats {
        let mut plant = new_plant(scenario, rig)?;
        plant.drop_own_disturbances();
        let mut sensors = Sensors::new(
            scenario.noise.clone(),
            scenario.delay.clone(),
            scenario.world.sim.seed.wrapping_add(r as u64),
        );
        let mut disturbances = Disturbances::new(&none);
        let mut u = vec![0.0; rig.actuated().len()];
        let mut delay = crate::sim::InputDelay::new(scenario.world.plant.input_delay);
        let mut before = Vec::new();
        for k in 0..hold + n + 1 {
            let measured = sensors.measure(&plant.read(rig.layout()));
            let y = measured[i];
            if !y.is_finite() {
                return Err(err(scenario, "output", format!("non-finite at sample {k}")).into());
            }
            if k < hold.max(1) {
                before.push(y);
            }
            if k >= hold {
                y_sum[k - hold] += y;
            }
            let v = spec.u0 + if k >= hold { du[k - hold] } else { 0.0 };
            match &mut drive {
                Drive::Inner(l) => {
                    u = l
                        .efforts(k, &measured, v)
                        .map_err(|m| scenario.error("controller.cascade.inner", m))?
                        .as_slice()
                        .to_vec();
                }
                Drive::Joint(j) => u[*j] = v,
            }
            let applied = delay.apply(&u);
            for sub in 0..scenario.substeps {
                let ts = (k * scenario.substeps + sub) as f64 * scenario.plant.dt;
                plant.substep(&applied, ts, scenario.plant.dt, &mut disturbances);
            }
        }
        let tail = &before[before.len() - (before.len() / 10).max(1)..];
        y0_sum += tail.iter().sum::<f64>() / tail.len() as f64;
    }
    let reps = spec.repeats as f64;
    let y0 = y0_sum / reps;
    let y: Vec<f64> = y_sum.iter().map(|v| v / reps).collect();
    let mut model = ModelFile {
        source: format!(
            "mpc-testbed identify: {} experiment on '{}' -> '{}' of world {}",
            spec.experiment.name(),
            spec.input,
            spec.output,
            scenario.name
        ),
        period,
        inputs: vec![spec.input.clone()],
        outputs: vec![spec.output.clone()],
        u0: vec![spec.u0],
        y0: vec![y0],
        fit: BTreeMap::from([("repeats".to_string(), reps)]),
        ..Default::default()
    };
    let size = spec.experiment.size();
    let dev: Vec<f64> = y.iter().map(|v| v - y0).collect();
    match &spec.experiment {
        Experiment::Step { .. } => {
            let g: Vec<f64> = dev[1..].iter().map(|v| v / size).collect();
            responses(scenario, spec, &mut model, g, true)?;
        }
        Experiment::Impulse { .. } => {
            let h: Vec<f64> = dev[1..].iter().map(|v| v / size).collect();
            responses(
                scenario,
                spec,
                &mut model,
                convert::impulse_to_step(&h),
                true,
            )?;
        }
        Experiment::Arx { na, nb, delay, .. } => {
            let fit = fit_arx(&du, &dev, *na, *nb, *delay)
                .map_err(|e| err(scenario, &format!("experiment.{}", e.key), e.message))?;
            model
                .fit
                .insert("nrmse_prediction".into(), fit.nrmse_prediction);
            model
                .fit
                .insert("nrmse_simulation".into(), fit.nrmse_simulation);
            if fit.model.pole_modulus() < 1.0 {
                let g = fit.model.step_coefficients(n);
                responses(scenario, spec, &mut model, g, false)?;
            }
            model.transfer_function = Some(fit.model);
        }
        Experiment::Switching(_) => {
            return Err(err(
                scenario,
                "experiment",
                "switching is identified on its own path",
            )
            .into())
        }
    }
    Ok(Identified {
        model,
        u: du.iter().map(|v| spec.u0 + v).collect(),
        y,
    })
}

/// The settling length of `g` by DMC's check, if it settles by 90 % of the record.
fn settling(g: &[f64], tol: f64) -> Option<usize> {
    let scale = g.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let last = (g.len() * 9 / 10).max(1);
    (1..=last).find(|&n| {
        g[n - 1..]
            .iter()
            .all(|v| (v - g[n - 1]).abs() <= tol * scale)
    })
}

/// Fills the step and impulse responses and the first-order fit from the step response `g`
/// (`strict`: an unsettled response is an error, else the sections are left out).
fn responses(
    scenario: &Scenario,
    spec: &IdentifySpec,
    model: &mut ModelFile,
    g: Vec<f64>,
    strict: bool,
) -> Result<(), WorldError> {
    let Some(n) = settling(&g, spec.settle_tolerance) else {
        if !strict {
            return Ok(());
        }
        return Err(err(
            scenario,
            "duration",
            format!(
                "the response of '{}' has not settled within {} s (to {} of its largest value by 90 % of the record): lengthen the experiment, raise settle_tolerance, or use an arx experiment (a plant that never settles has no step-response model)",
                spec.output, spec.duration, spec.settle_tolerance
            ),
        ));
    };
    let k = g[n - 1];
    let step =
        StepResponse::siso(g.clone(), n).map_err(|e| err(scenario, "duration", e.to_string()))?;
    model.impulse_response = Some(ImpulseResponse {
        h: vec![vec![convert::step_to_impulse(&g)]],
        settling: n,
    });
    model.step_response = Some(step);
    model.fit.insert("settling_samples".into(), n as f64);
    model.fit.insert("gain".into(), k);
    if k != 0.0 {
        let dead = g.iter().position(|v| v.abs() > 0.02 * k.abs()).unwrap_or(0);
        if let Some(m) = g.iter().position(|v| v / k >= 0.5) {
            let f = (g[m] / k).min(1.0 - 1e-12);
            let samples = (m + 1 - dead) as f64;
            let tau = -samples * scenario.period / (1.0 - f).ln();
            if tau.is_finite() && tau > 0.0 {
                model.first_order = Some(FirstOrderFit {
                    gain: k,
                    time_constant: tau,
                    delay: dead,
                });
            }
        }
    }
    Ok(())
}

//! Builds the controller of a [`ControllerSpec`] on a rig: the seam's wiring ([`Signals`]), and
//! for the controllers that predict, a copy of the rig's model and its state map.

use crate::rig::{Rig, StateMap};
use crate::world::{CascadeSpec, ControllerSpec, Scenario, WorldError};
use mpc_controllers::control::cascade::{Cascade, CascadeWiring};
use mpc_controllers::control::classic::{Dmc, Ehac, Epsac, Gpc, Mac, Pfc};
use mpc_controllers::control::inverse_dynamics::InverseDynamics;
use mpc_controllers::control::lqr::Lqr;
use mpc_controllers::control::mpc::Mpc;
use mpc_controllers::control::nmpc::Nmpc;
use mpc_controllers::control::open_loop::{FeedForward, OpenLoop};
use mpc_controllers::control::pid::Pid;
use mpc_controllers::control::tilt_mpc::TiltMpc;
use mpc_controllers::{Command, ControlError, Controller, Observation, Preview, Signals};

/// A controller ready to run, and how to fill its `Observation::x`.
pub struct Built {
    pub controller: Box<dyn Controller>,
    /// For controllers that read the model's state: measured signals -> state.
    pub state_map: Option<StateMap>,
}

/// Builds the controller of `spec`. A PID's `tune` table is not run here: the loops are used as
/// given (`Study::run` tunes first and passes the tuned loops). `report` is added to what the
/// controller reports (e.g. the tuning's figures).
pub fn build(
    scenario: &Scenario,
    rig: &Rig,
    spec: &ControllerSpec,
    signals: &Signals,
    report: Vec<(String, f64)>,
) -> Result<Built, WorldError> {
    if let ControllerSpec::Cascade(c) = spec {
        return cascade(scenario, rig, c, signals, report);
    }
    let kind = spec.kind();
    let key = format!("controller.{kind}");
    let cfg_err = |e: ControlError| {
        let (k, message) = setting_key(kind.name(), &e);
        scenario.error(&k, message)
    };
    let mut state_map = None;
    let mut model = || -> Result<_, WorldError> {
        let m = rig.model()?;
        state_map = Some(m.state_map.clone());
        Ok(m)
    };
    let controller: Box<dyn Controller> = match spec {
        ControllerSpec::OpenLoop(table) => {
            let mut schedule = Vec::new();
            for (joint, p) in table {
                let p = p
                    .to_profile(&scenario.dir())
                    .map_err(|e| scenario.error(&format!("{key}.{joint}"), e.to_string()))?;
                schedule.push((joint.clone(), p));
            }
            Box::new(OpenLoop::new(signals, &schedule).map_err(cfg_err)?)
        }
        ControllerSpec::Feedforward => Box::new(FeedForward::new(signals).map_err(cfg_err)?),
        ControllerSpec::Pid(table) => Box::new(Pid::new(signals, &table.loops).map_err(cfg_err)?),
        ControllerSpec::Nmpc(s) => {
            Box::new(Nmpc::new(signals, s, model()?.dynamics()).map_err(cfg_err)?)
        }
        ControllerSpec::InverseDynamics(s) => {
            let m = model()?;
            if m.kinematic.is_some() {
                return Err(scenario.error(
                    "model.kind",
                    "inverse_dynamics needs the rigid-body model (model.kind = \"rigid_body\")",
                ));
            }
            Box::new(InverseDynamics::new(signals, s, Box::new(m.model.clone())).map_err(cfg_err)?)
        }
        ControllerSpec::Lqr(s) => {
            let m = model()?.dynamics();
            Box::new(Lqr::new(signals, s, Some(m.as_ref())).map_err(cfg_err)?)
        }
        ControllerSpec::Mpc(s) | ControllerSpec::Ampc(s) => {
            Box::new(Mpc::new(signals, s, Some(model()?.dynamics())).map_err(cfg_err)?)
        }
        ControllerSpec::Dmc(s) => Box::new(Dmc::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Mac(s) => Box::new(Mac::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Pfc(s) => Box::new(Pfc::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Epsac(s) => Box::new(Epsac::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Ehac(s) => Box::new(Ehac::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Gpc(s) => Box::new(Gpc::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::TiltMpc(s) => Box::new(TiltMpc::new(signals, s).map_err(cfg_err)?),
        ControllerSpec::Cascade(c) => return cascade(scenario, rig, c, signals, report),
    };
    let controller = if report.is_empty() {
        controller
    } else {
        Box::new(Reported {
            inner: controller,
            report,
        })
    };
    Ok(Built {
        controller,
        state_map,
    })
}

/// The cascade of `c`: both loops built on their wiring ([`CascadeWiring`]).
fn cascade(
    scenario: &Scenario,
    rig: &Rig,
    c: &CascadeSpec,
    signals: &Signals,
    report: Vec<(String, f64)>,
) -> Result<Built, WorldError> {
    let wiring = CascadeWiring::new(signals, &c.sets, c.every).map_err(|e| {
        let (k, message) = setting_key("cascade", &e);
        scenario.error(&k, message)
    })?;
    let inner = build(scenario, rig, &c.inner, &wiring.inner, Vec::new())?;
    let outer = build(scenario, rig, &c.outer, &wiring.outer, report)?;
    Ok(Built {
        state_map: inner.state_map.or(outer.state_map),
        controller: Box::new(Cascade::new(outer.controller, inner.controller, wiring)),
    })
}

/// The world key a controller's configuration error is about: its message starts with the
/// setting's path inside the table (`dmc.nu: ...` -> `controller.dmc.nu`), else the table.
pub fn setting_key(kind: &str, e: &ControlError) -> (String, String) {
    let text = match e {
        ControlError::Config(m) => m.as_str(),
        _ => return (format!("controller.{kind}"), e.to_string()),
    };
    let prefix = format!("{kind}.");
    match text.split_once(": ") {
        Some((path, rest)) if path.starts_with(&prefix) && !path.contains(' ') => {
            (format!("controller.{path}"), rest.to_string())
        }
        _ => (format!("controller.{kind}"), text.to_string()),
    }
}

/// A controller with values of its making reported beside its own (e.g. tuned gains).
struct Reported {
    inner: Box<dyn Controller>,
    report: Vec<(String, f64)>,
}

impl Controller for Reported {
    fn name(&self) -> &str {
        self.inner.name()
    }
    fn preview_len(&self) -> usize {
        self.inner.preview_len()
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
        let mut r = self.report.clone();
        r.extend(self.inner.report());
        r
    }
}

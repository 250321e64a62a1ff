//! The inner loop of the world's cascade, closed during an identification experiment whose input
//! is one of the channels the outer loop sets (`[controller.cascade] sets`): the experiment then
//! measures the plant the outer controller sees, from setpoint to output.

use crate::rig::{Rig, StateMap};
use crate::sim::factory;
use crate::world::{ControllerSpec, Scenario, WorldError};
use mpc_controllers::control::cascade::CascadeWiring;
use mpc_controllers::{Controller, Observation, Preview, Profile};
use nalgebra::DVector;

/// The inner controller and its wiring, for one experiment.
pub struct InnerLoop {
    controller: Box<dyn Controller>,
    state_map: Option<StateMap>,
    wiring: CascadeWiring,
    /// The world's reference channels, in name order.
    reference: Vec<(String, Profile)>,
    /// Which set channel the experiment moves.
    input: usize,
    period: f64,
}

impl InnerLoop {
    /// The inner loop when `input` is a channel the world's cascade sets; `None` otherwise.
    pub fn new(scenario: &Scenario, rig: &Rig, input: &str) -> Result<Option<Self>, WorldError> {
        let Some(c) = &scenario.world.controller.cascade else {
            return Ok(None);
        };
        let Some(input) = c.sets.iter().position(|s| s == input) else {
            return Ok(None);
        };
        let spec = scenario.world.controller.spec(c.inner).ok_or_else(|| {
            scenario.error(
                "controller.cascade.inner",
                format!("the world has no [controller.{}] table", c.inner),
            )
        })?;
        if matches!(&spec, ControllerSpec::Pid(t) if t.tune.is_some()) {
            return Err(scenario.error(
                "controller.cascade.inner",
                "a tuned pid (controller.pid.tune) cannot be an inner loop: give its gains",
            ));
        }
        let mut reference = scenario.reference.clone();
        reference.sort_by(|a, b| a.0.cmp(&b.0));
        let names: Vec<String> = reference.iter().map(|(n, _)| n.clone()).collect();
        // The experiment's period is the control period: the inner loop's rate.
        let wiring = CascadeWiring::new(&rig.signals(&names), &c.sets, 1).map_err(|e| {
            let (k, message) = factory::setting_key("cascade", &e);
            scenario.error(&k, message)
        })?;
        let built = factory::build(scenario, rig, &spec, &wiring.inner, Vec::new())?;
        Ok(Some(InnerLoop {
            controller: built.controller,
            state_map: built.state_map,
            wiring,
            reference,
            input,
            period: scenario.period,
        }))
    }

    /// The efforts at sample `k` from the measured signals, with the moved channel at `setpoint`
    /// (the others at their reference, or 0 without one).
    pub fn efforts(
        &mut self,
        k: usize,
        measured: &DVector<f64>,
        setpoint: f64,
    ) -> Result<DVector<f64>, String> {
        let t = k as f64 * self.period;
        let obs = Observation {
            x: self
                .state_map
                .as_ref()
                .map(|m| m.state(measured))
                .unwrap_or_default(),
            y: measured.clone(),
        };
        if k == 0 {
            self.controller.reset(&obs);
        }
        let at = |t: f64| {
            DVector::from_iterator(
                self.reference.len(),
                self.reference.iter().map(|(_, p)| p.eval(t)),
            )
        };
        let sets: Vec<f64> = self
            .wiring
            .outer
            .actuated
            .iter()
            .enumerate()
            .map(
                |(i, name)| match self.reference.iter().find(|(n, _)| n == name) {
                    _ if i == self.input => setpoint,
                    Some((_, p)) => p.eval(t),
                    None => 0.0,
                },
            )
            .collect();
        let preview = Preview {
            dt: self.period,
            values: (0..self.controller.preview_len().max(1))
                .map(|i| {
                    self.wiring
                        .inner_reference(&at(t + i as f64 * self.period), &sets)
                })
                .collect(),
        };
        let cmd = self
            .controller
            .step(t, &obs, &preview)
            .map_err(|e| format!("the inner loop failed at t = {t:.4} s: {e}"))?;
        Ok(cmd.u)
    }
}

//! The plant seam of the closed loop: what a run needs of a plant, implemented by the rapier
//! robot ([`Plant`]) and by the linear plant ([`LinearPlant`]).

use super::disturb::Disturbances;
use crate::plant::{LinearPlant, Plant, SignalLayout, WheelDrive, WheelSpeedLoop, DRIVE_INPUTS};
use nalgebra::{DVector, Isometry3, Vector3};

/// A plant the closed loop can step.
pub trait SimPlant {
    /// The true signals of `layout`.
    fn read(&self, layout: &SignalLayout) -> DVector<f64>;
    /// One physics step of `dt` at time `ts` with the efforts `u` held and the world's
    /// disturbances; true when an effort was clipped at its limit.
    fn substep(&mut self, u: &[f64], ts: f64, dt: f64, disturbances: &mut Disturbances) -> bool;
    /// Linear and angular momentum (zero for a plant without mechanics).
    fn momentum(&self) -> (Vector3<f64>, Vector3<f64>);
    /// Actuated joints (inputs), in effort order.
    fn actuated_names(&self) -> Vec<String>;
    /// What the plant could not model as asked.
    fn warnings(&self) -> &[String];
    /// Names of the links whose poses [`SimPlant::link_poses`] gives (none without mechanics).
    fn link_names(&self) -> Vec<String>;
    /// World pose of every link frame, in [`SimPlant::link_names`] order.
    fn link_poses(&self) -> Vec<Isometry3<f64>>;
    /// Drops the disturbances the plant itself carries (an identification experiment runs
    /// without them); the world's `[[disturbance]]` tables are the caller's to apply or not.
    fn drop_own_disturbances(&mut self) {}
}

impl SimPlant for Plant {
    fn read(&self, layout: &SignalLayout) -> DVector<f64> {
        layout.read(self)
    }
    fn substep(&mut self, u: &[f64], ts: f64, dt: f64, disturbances: &mut Disturbances) -> bool {
        let wrenches = disturbances.at(self, ts, dt);
        self.step(u, &wrenches).iter().any(|s| *s)
    }
    fn momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        Plant::momentum(self)
    }
    fn actuated_names(&self) -> Vec<String> {
        Plant::actuated_names(self)
    }
    fn warnings(&self) -> &[String] {
        Plant::warnings(self)
    }
    fn link_names(&self) -> Vec<String> {
        self.description()
            .links
            .iter()
            .map(|l| l.name.clone())
            .collect()
    }
    fn link_poses(&self) -> Vec<Isometry3<f64>> {
        Plant::link_poses(self)
    }
}

/// The world's `[[disturbance]]` tables name robot links, which a linear plant has none of (the
/// world check rejects them); its own disturbances are part of its spec.
impl SimPlant for LinearPlant {
    fn read(&self, layout: &SignalLayout) -> DVector<f64> {
        layout.read_linear(self)
    }
    fn substep(&mut self, u: &[f64], _ts: f64, _dt: f64, _d: &mut Disturbances) -> bool {
        self.step(u).iter().any(|s| *s)
    }
    fn momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        (Vector3::zeros(), Vector3::zeros())
    }
    fn actuated_names(&self) -> Vec<String> {
        self.spec().inputs.clone()
    }
    fn warnings(&self) -> &[String] {
        &[]
    }
    fn link_names(&self) -> Vec<String> {
        Vec::new()
    }
    fn drop_own_disturbances(&mut self) {
        self.clear_disturbances();
    }
    fn link_poses(&self) -> Vec<Isometry3<f64>> {
        Vec::new()
    }
}

/// A robot driven through its wheel-velocity loops: the inputs are `(v, omega)`
/// ([`crate::plant::wheel_speed`]), the loops run at every physics step.
pub struct DrivenPlant {
    plant: Plant,
    wheels: WheelSpeedLoop,
}

impl DrivenPlant {
    /// `plant` at its initial state, its loops at rest.
    pub fn new(plant: Plant, drive: WheelDrive) -> Self {
        DrivenPlant {
            plant,
            wheels: WheelSpeedLoop::new(drive),
        }
    }

    /// The robot.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The wheel-speed references of the last step (left, right; rad/s).
    pub fn wheel_references(&self) -> [f64; 2] {
        self.wheels.reference()
    }
}

impl SimPlant for DrivenPlant {
    fn read(&self, layout: &SignalLayout) -> DVector<f64> {
        layout.read(&self.plant)
    }
    fn substep(&mut self, u: &[f64], ts: f64, dt: f64, disturbances: &mut Disturbances) -> bool {
        let [l, r] = self.wheels.drive().state;
        let v = self.plant.v();
        let (efforts, saturated) = self.wheels.efforts(u, [v[l], v[r]], dt);
        let wrenches = disturbances.at(&mut self.plant, ts, dt);
        let clipped = self.plant.step(&efforts, &wrenches).iter().any(|s| *s);
        saturated || clipped
    }
    fn momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        self.plant.momentum()
    }
    fn actuated_names(&self) -> Vec<String> {
        DRIVE_INPUTS.map(String::from).to_vec()
    }
    fn warnings(&self) -> &[String] {
        self.plant.warnings()
    }
    fn link_names(&self) -> Vec<String> {
        SimPlant::link_names(&self.plant)
    }
    fn link_poses(&self) -> Vec<Isometry3<f64>> {
        self.plant.link_poses()
    }
}

//! The world's disturbances over the physics substeps: impulses applied once at their time,
//! forces as external wrenches over their interval. Times snap to the nearest physics step.

use crate::plant::{ExternalWrench, Plant};
use crate::world::{Disturbance, DisturbanceSpec};
use nalgebra::Vector3;

pub struct Disturbances<'a> {
    list: &'a [Disturbance],
    impulse_done: Vec<bool>,
}

impl<'a> Disturbances<'a> {
    pub fn new(list: &'a [Disturbance]) -> Self {
        Disturbances {
            list,
            impulse_done: vec![false; list.len()],
        }
    }

    /// Applies the impulses due at physics time `ts` (step `dt`) and returns the wrenches of the
    /// forces acting over the coming step.
    pub fn at(&mut self, plant: &mut Plant, ts: f64, dt: f64) -> Vec<ExternalWrench> {
        let half = 0.5 * dt;
        let mut wrenches = Vec::new();
        for (i, d) in self.list.iter().enumerate() {
            match &d.spec {
                DisturbanceSpec::Impulse {
                    time,
                    impulse,
                    angular_impulse,
                    point,
                    ..
                } => {
                    if !self.impulse_done[i] && ts >= time - half {
                        plant.apply_impulse(
                            d.link,
                            Vector3::from(*point),
                            Vector3::from(*impulse),
                            Vector3::from(*angular_impulse),
                        );
                        self.impulse_done[i] = true;
                    }
                }
                DisturbanceSpec::Force {
                    start,
                    duration,
                    force,
                    torque,
                    point,
                    ..
                } => {
                    if ts >= start - half && ts < start + duration - half {
                        wrenches.push(ExternalWrench {
                            link: d.link,
                            point: Vector3::from(*point),
                            force: Vector3::from(*force),
                            torque: Vector3::from(*torque),
                        });
                    }
                }
            }
        }
        wrenches
    }
}

//! One physics step: joint efforts (saturated; through the joint's DC motor where it has one),
//! damping and Coulomb friction as internal
//! wrenches, external wrenches and impulses, then the engine's step and the unwrapped readings.

use super::convert::*;
use super::friction::{BodyNow, JointNow};
use super::state::wrap;
use super::{ExternalWrench, Plant};
use crate::robot::JointKind;
use nalgebra::Vector3;

impl Plant {
    /// external wrenches. Returns, per actuated joint, whether its effort was saturated.
    pub fn step(&mut self, efforts: &[f64], wrenches: &[ExternalWrench]) -> Vec<bool> {
        for b in &self.bodies {
            let rb = &mut self.world.bodies[b.handle];
            rb.reset_forces(false);
            rb.reset_torques(false);
        }
        let mut saturated = vec![false; self.actuated.len()];
        let mut applied = vec![0.0; self.joints.len()];
        for (a, &k) in self.actuated.iter().enumerate() {
            let demand = efforts.get(a).copied().unwrap_or(0.0);
            let lim = self.joints[k].effort_limit;
            applied[k] = demand.clamp(-lim, lim);
            saturated[a] = applied[k] != demand;
            if self.motors[a].is_some() {
                let speed = self.joint_velocity(k);
                let dt = self.world.integration_parameters.dt;
                if let Some(m) = &mut self.motors[a] {
                    applied[k] = m.torque(applied[k], speed, dt);
                }
            }
        }
        let mut totals: Vec<f64> = applied
            .into_iter()
            .enumerate()
            .map(|(k, effort)| effort - self.joints[k].damping * self.joint_velocity(k))
            .collect();
        if self.friction.is_some() {
            self.add_friction(&mut totals, wrenches);
        }
        for (k, total) in totals.into_iter().enumerate() {
            if total != 0.0 {
                self.apply_joint_effort(k, total);
            }
        }
        for w in wrenches {
            let (bi, in_body) = self.links[w.link];
            let rb = &mut self.world.bodies[self.bodies[bi].handle];
            let at = pose_na(rb.position()) * in_body * nalgebra::Point3::from(w.point);
            rb.add_force_at_point(vec(&w.force), vec(&at.coords), false);
            rb.add_torque(vec(&w.torque), false);
        }
        self.world.step();
        let dt = self.world.integration_parameters.dt;
        self.time += dt;
        if self.non_finite.is_none() {
            self.non_finite = self.quarantined();
        }
        if let Some(mut f) = self.friction.take() {
            f.after_step(|k| self.joint_velocity(k), dt);
            self.friction = Some(f);
        }
        for k in 0..self.joints.len() {
            let raw = self.joint_position_raw(k);
            let j = &mut self.joints[k];
            j.q = match j.kind {
                JointKind::Prismatic => raw,
                _ => j.q + wrap(raw - j.q),
            };
        }
        let raw = self.link_pose(self.desc.root).rotation.euler_angles().2;
        self.yaw += wrap(raw - self.yaw);
        saturated
    }

    /// Adds the Coulomb friction torques of the coming step to `totals` (the generalized force
    /// of every joint: effort and damping), see [`friction`].
    fn add_friction(&mut self, totals: &mut [f64], wrenches: &[ExternalWrench]) {
        let Some(mut friction) = self.friction.take() else {
            return;
        };
        let g = vec_na(self.world.gravity);
        let bodies: Vec<BodyNow> = self
            .bodies
            .iter()
            .enumerate()
            .map(|(bi, b)| {
                let r = pose_na(self.world.bodies[b.handle].position())
                    .rotation
                    .to_rotation_matrix();
                BodyNow {
                    com: self.body_com(bi),
                    mass: b.mass,
                    inertia: r.matrix() * b.inertia * r.matrix().transpose(),
                }
            })
            .collect();
        let mut body_force: Vec<(Vector3<f64>, Vector3<f64>)> = bodies
            .iter()
            .map(|b| (g * b.mass, Vector3::zeros()))
            .collect();
        for w in wrenches {
            let bi = self.links[w.link].0;
            let at = (self.link_pose(w.link) * nalgebra::Point3::from(w.point)).coords;
            let (f, t) = &mut body_force[bi];
            *f += w.force;
            *t += w.torque + (at - bodies[bi].com).cross(&w.force);
        }
        let joints: Vec<JointNow> = (0..self.joints.len())
            .map(|k| {
                let (f1, _) = self.joint_frames(k);
                JointNow {
                    axis: f1.rotation * Vector3::x(),
                    anchor: f1.translation.vector,
                    prismatic: self.joints[k].kind == JointKind::Prismatic,
                    velocity: self.joint_velocity(k),
                    force: totals[k],
                }
            })
            .collect();
        friction.add_torques(&bodies, &joints, &body_force, self.dt(), totals);
        self.friction = Some(friction);
    }

    fn apply_joint_effort(&mut self, k: usize, effort: f64) {
        let j = &self.joints[k];
        let (ph, ch) = (
            self.bodies[j.parent_body].handle,
            self.bodies[j.child_body].handle,
        );
        let f1 = pose_na(self.world.bodies[ph].position()) * j.frame1;
        let axis = f1.rotation * Vector3::x();
        match j.kind {
            JointKind::Prismatic => {
                let at = vec(&self.body_com(j.child_body));
                self.world.bodies[ch].add_force(vec(&(axis * effort)), false);
                self.world.bodies[ph].add_force_at_point(vec(&(-axis * effort)), at, false);
            }
            _ => {
                self.world.bodies[ch].add_torque(vec(&(axis * effort)), false);
                self.world.bodies[ph].add_torque(vec(&(-axis * effort)), false);
            }
        }
    }

    /// The link of the first body the engine quarantined in the last step (non-finite state).
    fn quarantined(&self) -> Option<String> {
        let handle = *self.world.quarantine().bodies().first()?;
        let bi = self.bodies.iter().position(|b| b.handle == handle)?;
        let link = self.links.iter().position(|(b, _)| *b == bi)?;
        Some(format!(
            "link {} at t = {:.4} s",
            self.desc.links[link].name, self.time
        ))
    }

    /// Applies an impulse (N s) at a point of a link (link frame) and an angular impulse (N m s),
    /// both world frame, now.
    pub fn apply_impulse(
        &mut self,
        link: usize,
        point: Vector3<f64>,
        impulse: Vector3<f64>,
        angular: Vector3<f64>,
    ) {
        let at = self.link_pose(link) * nalgebra::Point3::from(point);
        let (bi, _) = self.links[link];
        let rb = &mut self.world.bodies[self.bodies[bi].handle];
        rb.apply_impulse_at_point(vec(&impulse), vec(&at.coords), true);
        rb.apply_torque_impulse(vec(&angular), true);
    }
}

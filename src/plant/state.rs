//! Setting and reading the plant's state: forward kinematics of the initial state onto the
//! bodies, joint positions and velocities from relative body motion, link poses and twists.

use super::convert::*;
use super::{InitialState, Plant, PlantError};
use crate::robot::{JointKind, RootJoint};
use nalgebra::{Isometry3, Vector3};

/// An angle wrapped into [-pi, pi).
pub(super) fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor()
}

impl Plant {
    /// Sets every body's pose and velocity by forward kinematics of `init`.
    pub fn set_state(&mut self, init: &InitialState) -> Result<(), PlantError> {
        let n = self.joints.len();
        if init.q.len() != n || init.v.len() != n {
            return Err(PlantError::Config(format!(
                "initial state needs {n} joint positions and velocities, got {} and {}",
                init.q.len(),
                init.v.len()
            )));
        }
        let mut base_v = init.base_linear_velocity;
        let mut base_w = init.base_angular_velocity;
        if self.root == RootJoint::Fixed {
            base_v = Vector3::zeros();
            base_w = Vector3::zeros();
        }
        let nb = self.bodies.len();
        // (pose, angular velocity, linear velocity of the body frame origin)
        let mut state = vec![(Isometry3::identity(), Vector3::zeros(), Vector3::zeros()); nb];
        state[0] = (init.base_pose, base_w, base_v);
        let mut assigned = vec![false; nb];
        assigned[0] = true;
        for (k, j) in self.joints.iter_mut().enumerate() {
            let (tp, wp, vp) = state[j.parent_body];
            let motion = match j.kind {
                JointKind::Prismatic => Isometry3::translation(init.q[k], 0.0, 0.0),
                _ => Isometry3::rotation(Vector3::x() * init.q[k]),
            };
            let tc = tp * j.frame1 * motion * j.frame2.inverse();
            let axis = (tp * j.frame1).rotation * Vector3::x();
            let pj = (tp * j.frame1).translation.vector;
            let oc = tc.translation.vector;
            let v_at = vp + wp.cross(&(oc - tp.translation.vector));
            let (wc, vc) = match j.kind {
                JointKind::Prismatic => (wp, v_at + axis * init.v[k]),
                _ => (
                    wp + axis * init.v[k],
                    v_at + (axis * init.v[k]).cross(&(oc - pj)),
                ),
            };
            state[j.child_body] = (tc, wc, vc);
            assigned[j.child_body] = true;
            j.q = init.q[k];
        }
        if let Some(f) = &mut self.friction {
            f.reset();
        }
        self.yaw = init.base_pose.rotation.euler_angles().2;
        // Bodies reached through floating/planar joints start at zero relative motion.
        for j in self.desc.joints_topological() {
            let jt = &self.desc.joints[j];
            let cb = self.links[jt.child].0;
            if !assigned[cb] {
                let (pb, pin) = self.links[jt.parent];
                let (tp, wp, vp) = state[pb];
                let tc = tp * pin * jt.origin;
                let v_at = vp + wp.cross(&(tc.translation.vector - tp.translation.vector));
                state[cb] = (tc, wp, v_at);
                assigned[cb] = true;
            }
        }
        for (b, (t, w, v)) in self.bodies.iter().zip(state) {
            let rb = &mut self.world.bodies[b.handle];
            rb.set_position(pose(&t), true);
            let com = t * nalgebra::Point3::from(b.local_com);
            rb.set_angvel(vec(&w), true);
            rb.set_linvel(
                vec(&(v + w.cross(&(com.coords - t.translation.vector)))),
                true,
            );
        }
        Ok(())
    }

    /// World centre of mass of body `bi` (from our own mass data: rapier's cached world centre of
    /// mass is only refreshed by a step, so it is stale right after [`Plant::set_state`]).
    pub(super) fn body_com(&self, bi: usize) -> Vector3<f64> {
        let b = &self.bodies[bi];
        (pose_na(self.world.bodies[b.handle].position()) * nalgebra::Point3::from(b.local_com))
            .coords
    }

    /// World velocity of the point `p` of body `bi`.
    pub(super) fn body_velocity_at(&self, bi: usize, p: &Vector3<f64>) -> Vector3<f64> {
        let rb = &self.world.bodies[self.bodies[bi].handle];
        vec_na(rb.linvel()) + vec_na(rb.angvel()).cross(&(p - self.body_com(bi)))
    }

    /// World poses of the two joint frames of joint `k`.
    pub(super) fn joint_frames(&self, k: usize) -> (Isometry3<f64>, Isometry3<f64>) {
        let j = &self.joints[k];
        let tp = pose_na(self.world.bodies[self.bodies[j.parent_body].handle].position());
        let tc = pose_na(self.world.bodies[self.bodies[j.child_body].handle].position());
        (tp * j.frame1, tc * j.frame2)
    }

    pub(super) fn joint_position_raw(&self, k: usize) -> f64 {
        let (f1, f2) = self.joint_frames(k);
        match self.joints[k].kind {
            JointKind::Prismatic => {
                (f2.translation.vector - f1.translation.vector).dot(&(f1.rotation * Vector3::x()))
            }
            _ => {
                let r = f1.rotation.inverse() * f2.rotation;
                wrap(2.0 * r.i.atan2(r.w))
            }
        }
    }

    pub(super) fn joint_velocity(&self, k: usize) -> f64 {
        let j = &self.joints[k];
        let p = &self.world.bodies[self.bodies[j.parent_body].handle];
        let c = &self.world.bodies[self.bodies[j.child_body].handle];
        let (f1, f2) = self.joint_frames(k);
        let axis = f1.rotation * Vector3::x();
        match j.kind {
            JointKind::Prismatic => {
                let at = f2.translation.vector;
                (self.body_velocity_at(j.child_body, &at)
                    - self.body_velocity_at(j.parent_body, &at))
                .dot(&axis)
            }
            _ => vec_na(c.angvel() - p.angvel()).dot(&axis),
        }
    }

    /// Joint positions (unwrapped), in state order.
    pub fn q(&self) -> Vec<f64> {
        self.joints.iter().map(|j| j.q).collect()
    }

    /// Joint velocities, in state order.
    pub fn v(&self) -> Vec<f64> {
        (0..self.joints.len())
            .map(|k| self.joint_velocity(k))
            .collect()
    }

    /// Yaw of the base link frame (rotation about the world z axis, the planar root's angle),
    /// continuous across +-pi: unwrapped at every physics step from its start value.
    pub fn base_yaw(&self) -> f64 {
        self.yaw
    }

    /// World pose of a link frame.
    pub fn link_pose(&self, link: usize) -> Isometry3<f64> {
        let (bi, in_body) = self.links[link];
        pose_na(self.world.bodies[self.bodies[bi].handle].position()) * in_body
    }

    /// World poses of every link frame, in description order (the report replays them).
    pub fn link_poses(&self) -> Vec<Isometry3<f64>> {
        (0..self.links.len()).map(|l| self.link_pose(l)).collect()
    }

    /// World linear velocity of a link frame's origin and world angular velocity.
    pub fn link_twist(&self, link: usize) -> (Vector3<f64>, Vector3<f64>) {
        let (bi, _) = self.links[link];
        let o = self.link_pose(link).translation.vector;
        (
            self.body_velocity_at(bi, &o),
            vec_na(self.world.bodies[self.bodies[bi].handle].angvel()),
        )
    }
}

//! The plant: a [`RobotDescription`] as a rapier3d-f64 world. It is the truth of every run:
//! momentum, coupling and contact come from the engine.
//!
//! Formulation (chosen by measurement, see DESIGN.md and the fidelity tests): one rapier rigid body
//! per group of links welded by fixed joints (masses and inertias merged), and one **impulse joint**
//! per moving URDF joint. Multibody joints with a free root lose angular momentum in rapier 0.36
//! (dimforge/rapier#656), impulse joints conserve it to first order in dt.
//!
//! Joint efforts act as internal, equal-and-opposite wrenches on the two bodies of a joint,
//! saturated at the URDF effort limit. Viscous joint damping is applied the same way
//! (`-b qdot`, explicit). Coulomb joint friction (URDF `friction`) is applied by the plant too, as
//! an internal torque (force) constant over each physics step, computed before the step by
//! implicit time-stepping friction (see [`friction`]): from the robot's joint-space mass matrix
//! (free base included) and the predicted end-of-step joint velocities, the torques that stop the
//! friction joints, clamped to `+-F` (projected Gauss-Seidel when several joints have friction).
//! A joint sticks when the torque needed to hold it is below `F` and slides with `|tau| = F`
//! against its motion otherwise. rapier's own joint velocity motor is not used: its constraint
//! row's effective mass is the child body's inertia about its own centre of mass, and it is
//! solved as one Gauss-Seidel row beside the joint's locks, so a point-mass link is not held
//! whatever the force bound (tests/plant_friction.rs has the probe). Contacts between robot
//! links are off (one collision group);
//! an optional ground half-space collides with the robot.
//!
//! The state is read back from body poses and velocities: joint angles from the relative
//! rotation of the joint frames (unwrapped over time, so continuous joints count turns),
//! velocities from relative body velocities. Initial states are set by forward kinematics of
//! the bodies' poses and velocities ([`Plant::set_state`]); a test reads them back.

mod convert;
mod friction;

use crate::robot::{Geometry, JointKind, RobotDescription};
use convert::*;
use friction::{BodyNow, Freedom, Friction, JointNow};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;

/// How the root link is attached to the world.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RootMode {
    /// Welded to the world at the base pose.
    Fixed,
    /// Free in 6 DOF, unactuated (its momentum is the engine's).
    Floating,
    /// Free in the world x-y plane (x, y, yaw), unactuated.
    Planar,
}

/// A ground half-space `z = height` with Coulomb friction.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ground {
    pub height: f64,
    pub friction: f64,
}

/// Engine settings of a plant.
#[derive(Debug, Clone)]
pub struct PlantConfig {
    pub root: RootMode,
    /// Gravity (m/s^2), world frame (z up).
    pub gravity: Vector3<f64>,
    /// Physics step (s).
    pub dt: f64,
    /// Rapier solver iterations per step.
    pub solver_iterations: usize,
    pub ground: Option<Ground>,
}

/// Initial state: base pose and twist (world frame, twist at the base frame origin) and the
/// moving joints' positions and velocities in [`RobotDescription::moving_joints`] order.
#[derive(Debug, Clone)]
pub struct InitialState {
    pub base_pose: Isometry3<f64>,
    pub base_linear_velocity: Vector3<f64>,
    pub base_angular_velocity: Vector3<f64>,
    pub q: Vec<f64>,
    pub v: Vec<f64>,
}

impl InitialState {
    /// Rest at the origin with all joints at zero.
    pub fn zero(n: usize) -> Self {
        InitialState {
            base_pose: Isometry3::identity(),
            base_linear_velocity: Vector3::zeros(),
            base_angular_velocity: Vector3::zeros(),
            q: vec![0.0; n],
            v: vec![0.0; n],
        }
    }
}

/// Errors building a plant.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("{file}: link '{link}': {message}")]
    Link {
        file: String,
        link: String,
        message: String,
    },
    #[error("{0}")]
    Config(String),
}

struct Body {
    handle: RigidBodyHandle,
    /// Centre of mass in the body frame.
    local_com: Vector3<f64>,
    mass: f64,
    /// Inertia about the centre of mass, body axes.
    inertia: Matrix3<f64>,
}

struct PlantJoint {
    name: String,
    kind: JointKind,
    parent_body: usize,
    child_body: usize,
    /// Joint frame in the parent body (its x axis is the joint axis).
    frame1: Isometry3<f64>,
    /// Joint frame in the child body at zero joint position.
    frame2: Isometry3<f64>,
    effort_limit: f64,
    damping: f64,
    /// Unwrapped position, updated every step.
    q: f64,
}

/// A robot in a rapier world.
pub struct Plant {
    world: PhysicsWorld,
    desc: RobotDescription,
    root: RootMode,
    bodies: Vec<Body>,
    /// For every link: (body index, link frame in the body frame).
    links: Vec<(usize, Isometry3<f64>)>,
    joints: Vec<PlantJoint>,
    /// Indices into `joints` of the actuated joints, in effort order.
    actuated: Vec<usize>,
    time: f64,
    warnings: Vec<String>,
    /// Coulomb joint friction (`None` when no joint has any).
    friction: Option<Friction>,
    /// Yaw of the base link frame, continuous (unwrapped every physics step, like the joint
    /// angles): a base that turns past +-pi keeps counting.
    yaw: f64,
}

/// Rotation taking the x axis to `axis` (both unit).
fn x_to(axis: &Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

fn wrap(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    a - two_pi * ((a + std::f64::consts::PI) / two_pi).floor()
}

const ROBOT_GROUP: Group = Group::GROUP_1;
const GROUND_GROUP: Group = Group::GROUP_2;

impl Plant {
    /// Builds the rapier world and sets the initial state.
    pub fn new(
        desc: &RobotDescription,
        cfg: &PlantConfig,
        init: &InitialState,
    ) -> Result<Plant, PlantError> {
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(PlantError::Config(format!(
                "physics dt must be positive, got {}",
                cfg.dt
            )));
        }
        let file = desc.source.display().to_string();
        // Group links into bodies: a fixed joint welds its child to the parent's body.
        let mut links = vec![(usize::MAX, Isometry3::identity()); desc.links.len()];
        let mut primary = vec![desc.root];
        links[desc.root] = (0, Isometry3::identity());
        for j in desc.joints_topological() {
            let jt = &desc.joints[j];
            let (pb, pin) = links[jt.parent];
            if jt.kind == JointKind::Fixed {
                links[jt.child] = (pb, pin * jt.origin);
            } else {
                links[jt.child] = (primary.len(), Isometry3::identity());
                primary.push(jt.child);
            }
        }
        let mut world = PhysicsWorld::new();
        world.gravity = vec(&cfg.gravity);
        world.integration_parameters.dt = cfg.dt;
        world.integration_parameters.num_solver_iterations = cfg.solver_iterations.max(1);
        let mut bodies = Vec::with_capacity(primary.len());
        for (bi, &plink) in primary.iter().enumerate() {
            let (mass, local_com, inertia) = merged_inertia(desc, &links, bi);
            let is_root = bi == 0;
            let fixed = is_root && cfg.root == RootMode::Fixed;
            if !fixed && mass <= 0.0 {
                return Err(PlantError::Link {
                    file: file.clone(),
                    link: desc.links[plink].name.clone(),
                    message: "moves but has no mass (give it an <inertial>)".into(),
                });
            }
            let mut builder = if fixed {
                RigidBodyBuilder::fixed()
            } else {
                RigidBodyBuilder::dynamic()
            };
            builder = builder.can_sleep(false);
            if is_root && cfg.root == RootMode::Planar {
                builder = builder.locked_axes(
                    LockedAxes::TRANSLATION_LOCKED_Z
                        | LockedAxes::ROTATION_LOCKED_X
                        | LockedAxes::ROTATION_LOCKED_Y,
                );
            }
            if mass > 0.0 {
                builder = builder.additional_mass_properties(MassProperties::with_inertia_matrix(
                    vec(&local_com),
                    mass,
                    mat(&inertia),
                ));
            }
            let handle = world.insert_body(builder);
            bodies.push(Body {
                handle,
                local_com,
                mass,
                inertia,
            });
        }
        // Colliders: density 0 (mass comes from the URDF inertials), robot links never collide
        // with each other, only with the ground; without a ground there is nothing to collide
        // with, so none are built (it also spares the engine's collision detection).
        let with_colliders = cfg.ground.is_some();
        for (li, link) in desc.links.iter().enumerate().filter(|_| with_colliders) {
            let (bi, in_body) = links[li];
            for shape in &link.collisions {
                let Some(builder) =
                    collider_for(&shape.geometry).map_err(|message| PlantError::Link {
                        file: file.clone(),
                        link: link.name.clone(),
                        message,
                    })?
                else {
                    continue;
                };
                let local = in_body * shape.origin;
                let collider = builder
                    .position(pose(&local) * pose(&geometry_frame(&shape.geometry)))
                    .density(0.0)
                    .friction(cfg.ground.map(|g| g.friction).unwrap_or(0.5))
                    .collision_groups(InteractionGroups::new(
                        ROBOT_GROUP,
                        GROUND_GROUP,
                        InteractionTestMode::And,
                    ));
                world.insert_collider(collider, Some(bodies[bi].handle));
            }
        }
        if let Some(g) = cfg.ground {
            let ground = world.insert_body(
                RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, g.height)),
            );
            world.insert_collider(
                ColliderBuilder::halfspace(rapier3d_f64::na::Unit::new_unchecked(Vector::Z))
                    .friction(g.friction)
                    .collision_groups(InteractionGroups::new(
                        GROUND_GROUP,
                        ROBOT_GROUP,
                        InteractionTestMode::And,
                    )),
                Some(ground),
            );
        }
        // Joints.
        let mut joints = Vec::new();
        let warnings = Vec::new();
        let mut friction_values = Vec::new();
        for j in desc.moving_joints() {
            let jt = &desc.joints[j];
            let (pb, pin) = links[jt.parent];
            let cb = links[jt.child].0;
            let rb = x_to(&jt.axis);
            let frame1 = pin * jt.origin * Isometry3::from_parts(Translation3::identity(), rb);
            let frame2 = Isometry3::from_parts(Translation3::identity(), rb);
            let (mask, axis) = match jt.kind {
                JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
                _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
            };
            let mut gj = GenericJointBuilder::new(mask)
                .local_frame1(pose(&frame1))
                .local_frame2(pose(&frame2))
                .contacts_enabled(false);
            if let (Some(lo), Some(hi)) = (jt.limits.lower, jt.limits.upper) {
                if jt.kind != JointKind::Continuous {
                    gj = gj.limits(axis, [lo, hi]);
                }
            }
            world.insert_impulse_joint(bodies[pb].handle, bodies[cb].handle, gj.build());
            joints.push(PlantJoint {
                name: jt.name.clone(),
                kind: jt.kind,
                parent_body: pb,
                child_body: cb,
                frame1,
                frame2,
                effort_limit: jt.limits.effort.unwrap_or(f64::INFINITY),
                damping: jt.damping,
                q: 0.0,
            });
            friction_values.push(if jt.friction.is_finite() {
                jt.friction.max(0.0)
            } else {
                0.0
            });
        }
        let actuated_ids = desc.actuated_joints();
        let actuated = desc
            .moving_joints()
            .iter()
            .enumerate()
            .filter(|(_, j)| actuated_ids.contains(j))
            .map(|(k, _)| k)
            .collect();
        let mut parent = vec![None; bodies.len()];
        for (k, j) in joints.iter().enumerate() {
            parent[j.child_body] = Some((k, j.parent_body));
        }
        let freedom: Vec<Freedom> = (0..bodies.len())
            .map(|b| match (b, cfg.root) {
                (0, RootMode::Fixed) => Freedom::Fixed,
                (0, RootMode::Planar) => Freedom::Planar,
                _ => Freedom::Free,
            })
            .collect();
        let friction = Friction::new(&parent, &freedom, &friction_values);
        let mut plant = Plant {
            world,
            desc: desc.clone(),
            root: cfg.root,
            bodies,
            links,
            joints,
            actuated,
            time: 0.0,
            warnings,
            friction,
            yaw: 0.0,
        };
        plant.set_state(init)?;
        Ok(plant)
    }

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
        if self.root == RootMode::Fixed {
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

    /// Advances one physics step with the given efforts (actuated-joint order) held, plus the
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

    /// World centre of mass of body `bi` (from our own mass data: rapier's cached world centre of
    /// mass is only refreshed by a step, so it is stale right after [`Plant::set_state`]).
    fn body_com(&self, bi: usize) -> Vector3<f64> {
        let b = &self.bodies[bi];
        (pose_na(self.world.bodies[b.handle].position()) * nalgebra::Point3::from(b.local_com))
            .coords
    }

    /// World velocity of the point `p` of body `bi`.
    fn body_velocity_at(&self, bi: usize, p: &Vector3<f64>) -> Vector3<f64> {
        let rb = &self.world.bodies[self.bodies[bi].handle];
        vec_na(rb.linvel()) + vec_na(rb.angvel()).cross(&(p - self.body_com(bi)))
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

    /// World poses of the two joint frames of joint `k`.
    fn joint_frames(&self, k: usize) -> (Isometry3<f64>, Isometry3<f64>) {
        let j = &self.joints[k];
        let tp = pose_na(self.world.bodies[self.bodies[j.parent_body].handle].position());
        let tc = pose_na(self.world.bodies[self.bodies[j.child_body].handle].position());
        (tp * j.frame1, tc * j.frame2)
    }

    fn joint_position_raw(&self, k: usize) -> f64 {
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

    fn joint_velocity(&self, k: usize) -> f64 {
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

    /// What the plant could not model as the description asks (reported in the run summary).
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// Names of the moving joints, in state order.
    pub fn joint_names(&self) -> Vec<String> {
        self.joints.iter().map(|j| j.name.clone()).collect()
    }

    /// Names of the actuated joints, in effort order.
    pub fn actuated_names(&self) -> Vec<String> {
        self.actuated
            .iter()
            .map(|&k| self.joints[k].name.clone())
            .collect()
    }

    /// Effort limits of the actuated joints.
    pub fn effort_limits(&self) -> Vec<f64> {
        self.actuated
            .iter()
            .map(|&k| self.joints[k].effort_limit)
            .collect()
    }

    /// Overrides the effort limit of actuated joint `a` (e.g. a world's bound on the input).
    pub fn set_effort_limit(&mut self, a: usize, limit: f64) {
        self.joints[self.actuated[a]].effort_limit = limit;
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

    /// World linear velocity of a link frame's origin and world angular velocity.
    pub fn link_twist(&self, link: usize) -> (Vector3<f64>, Vector3<f64>) {
        let (bi, _) = self.links[link];
        let o = self.link_pose(link).translation.vector;
        (
            self.body_velocity_at(bi, &o),
            vec_na(self.world.bodies[self.bodies[bi].handle].angvel()),
        )
    }

    /// Root mode.
    pub fn root(&self) -> RootMode {
        self.root
    }

    /// The description the plant was built from (after the plant's mismatch).
    pub fn description(&self) -> &RobotDescription {
        &self.desc
    }

    /// Simulated time (s).
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Physics step (s).
    pub fn dt(&self) -> f64 {
        self.world.integration_parameters.dt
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

    /// Per body: world centre of mass, velocity of the centre of mass, angular velocity,
    /// world inertia about the centre of mass, mass.
    fn body_states(
        &self,
    ) -> impl Iterator<Item = (Vector3<f64>, Vector3<f64>, Vector3<f64>, Matrix3<f64>, f64)> + '_
    {
        self.bodies.iter().filter(|b| b.mass > 0.0).map(|b| {
            let rb = &self.world.bodies[b.handle];
            let t = pose_na(rb.position());
            let com = (t * nalgebra::Point3::from(b.local_com)).coords;
            let r = t.rotation.to_rotation_matrix();
            let i_world = r.matrix() * b.inertia * r.matrix().transpose();
            let v = vec_na(rb.linvel());
            (com, v, vec_na(rb.angvel()), i_world, b.mass)
        })
    }

    /// Total linear momentum and angular momentum about the world origin.
    pub fn momentum(&self) -> (Vector3<f64>, Vector3<f64>) {
        let mut p = Vector3::zeros();
        let mut l = Vector3::zeros();
        for (c, v, w, i, m) in self.body_states() {
            p += m * v;
            l += i * w + c.cross(&(m * v));
        }
        (p, l)
    }

    /// Centre of mass of the whole robot.
    pub fn center_of_mass(&self) -> Vector3<f64> {
        let (mut s, mut m) = (Vector3::zeros(), 0.0);
        for (c, _, _, _, mi) in self.body_states() {
            s += mi * c;
            m += mi;
        }
        s / m
    }

    /// Kinetic energy plus gravitational potential energy (zero at z = 0).
    pub fn energy(&self) -> f64 {
        let g = vec_na(self.world.gravity);
        self.body_states()
            .map(|(c, v, w, i, m)| {
                0.5 * m * v.norm_squared() + 0.5 * w.dot(&(i * w)) - m * g.dot(&c)
            })
            .sum()
    }
}

/// A force and torque on a link for the next step (world frame; force applied at `point`, given
/// in the link frame).
#[derive(Debug, Clone, Copy)]
pub struct ExternalWrench {
    pub link: usize,
    pub point: Vector3<f64>,
    pub force: Vector3<f64>,
    pub torque: Vector3<f64>,
}

/// Mass, centre of mass (body frame) and inertia about it (body axes) of body `bi`.
fn merged_inertia(
    desc: &RobotDescription,
    links: &[(usize, Isometry3<f64>)],
    bi: usize,
) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let parts: Vec<(f64, Vector3<f64>, Matrix3<f64>)> = desc
        .links
        .iter()
        .zip(links)
        .filter(|(_, (b, _))| *b == bi)
        .filter_map(|(l, (_, in_body))| {
            l.inertial.as_ref().map(|i| {
                let frame = in_body * i.origin;
                let r = frame.rotation.to_rotation_matrix();
                (
                    i.mass,
                    frame.translation.vector,
                    r.matrix() * i.inertia * r.matrix().transpose(),
                )
            })
        })
        .collect();
    let mass: f64 = parts.iter().map(|p| p.0).sum();
    if mass <= 0.0 {
        return (0.0, Vector3::zeros(), Matrix3::zeros());
    }
    let com = parts.iter().map(|p| p.0 * p.1).sum::<Vector3<f64>>() / mass;
    let inertia = parts
        .iter()
        .map(|(m, c, i)| {
            let d = c - com;
            i + *m * (Matrix3::identity() * d.norm_squared() - d * d.transpose())
        })
        .sum();
    (mass, com, inertia)
}

/// Rapier shapes are along y (cylinder); URDF's along z: the extra rotation per geometry.
fn geometry_frame(g: &Geometry) -> Isometry3<f64> {
    match g {
        Geometry::Cylinder { .. } => {
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
        }
        _ => Isometry3::identity(),
    }
}

fn collider_for(g: &Geometry) -> Result<Option<ColliderBuilder>, String> {
    Ok(Some(match g {
        Geometry::Box { size } => ColliderBuilder::cuboid(size.x / 2.0, size.y / 2.0, size.z / 2.0),
        Geometry::Cylinder { radius, length } => ColliderBuilder::cylinder(length / 2.0, *radius),
        Geometry::Capsule { radius, length } => ColliderBuilder::capsule_z(length / 2.0, *radius),
        Geometry::Sphere { radius } => ColliderBuilder::ball(*radius),
        Geometry::Mesh { path, scale } => {
            let scene = mesh_loader::Loader::default()
                .load(path)
                .map_err(|e| format!("mesh '{}': {e}", path.display()))?;
            let points: Vec<Vector> = scene
                .meshes
                .iter()
                .flat_map(|m| m.vertices.iter())
                .map(|v| {
                    Vector::new(
                        v[0] as f64 * scale.x,
                        v[1] as f64 * scale.y,
                        v[2] as f64 * scale.z,
                    )
                })
                .collect();
            ColliderBuilder::convex_hull(&points).ok_or_else(|| {
                format!(
                    "mesh '{}': no convex hull (fewer than 4 points, or flat)",
                    path.display()
                )
            })?
        }
    }))
}

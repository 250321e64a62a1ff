//! `[plant.drive]` resolved against the robot: the wheel joints (continuous, actuated), the
//! casters (with collision geometry, since they carry weight on the ground), the radius and
//! track the drive converts with, the loop's gains and the input bounds.

use super::resolve::{finite_positive, Checker};
use super::schema::PlantKind;
use super::{WorldError, WorldFile};
use crate::plant::WheelDrive;
use crate::robot::{Geometry, JointKind, RobotDescription, RootJoint};

impl Checker<'_> {
    /// The drive of `w` (`None` without `[plant.drive]`); `robot` is the robot file as written
    /// (the drive's beliefs), `plant_robot` the plant's copy, `wheel_limits` the torque bound of
    /// every actuated joint.
    pub(super) fn drive(
        &self,
        w: &WorldFile,
        robot: &RobotDescription,
        plant_robot: &RobotDescription,
        wheel_limits: &[f64],
    ) -> Result<Option<WheelDrive>, WorldError> {
        let Some(d) = &w.plant.drive else {
            return Ok(None);
        };
        if w.plant.kind == PlantKind::Linear {
            return Err(self.err("plant.drive", "a linear plant has no wheels to drive"));
        }
        if w.root() != RootJoint::Floating {
            return Err(self.err(
                "plant.drive",
                "a driven robot rolls on the ground: it needs robot.root = \"floating\"",
            ));
        }
        if w.physics.ground.is_none() {
            return Err(self.err(
                "plant.drive",
                "a driven robot moves by wheel-ground friction: it needs [physics.ground]",
            ));
        }
        let left = self.wheel(robot, plant_robot, "left", &d.left)?;
        let right = self.wheel(robot, plant_robot, "right", &d.right)?;
        if left.0 == right.0 {
            return Err(self.err(
                "plant.drive.right",
                format!("'{}' is also the left wheel", d.right),
            ));
        }
        for name in [&d.left, &d.right] {
            if w.plant.motor.contains_key(name) {
                return Err(self.err(
                    &format!("plant.motor.{name}"),
                    format!("'{name}' is a wheel of [plant.drive], whose speed loop sets its torque: it takes no [plant.motor] as well"),
                ));
            }
        }
        for (i, c) in d.casters.iter().enumerate() {
            let key = format!("plant.drive.casters[{i}]");
            let Some(l) = robot.link_index(c) else {
                return Err(self.err(
                    &key,
                    format!("no link named '{c}' in {}", robot.source.display()),
                ));
            };
            if robot.links[l].collisions.is_empty() {
                return Err(self.err(
                    &key,
                    format!("caster link '{c}' has no <collision> geometry in {}: it would sink through the ground", robot.source.display()),
                ));
            }
        }
        let radius = match d.radius {
            Some(r) => r,
            None => wheel_radius(robot, left.2).ok_or_else(|| {
                self.err(
                    "plant.drive.radius",
                    format!(
                        "the left wheel's link '{}' has no collision cylinder or sphere to take the radius from; give plant.drive.radius",
                        robot.links[robot.joints[left.2].child].name
                    ),
                )
            })?,
        };
        let track = match d.track {
            Some(b) => b,
            None => (robot.joints[left.2].origin.translation.vector
                - robot.joints[right.2].origin.translation.vector)
                .norm(),
        };
        positive(self, "plant.drive.radius", radius)?;
        positive(self, "plant.drive.track", track)?;
        positive(self, "plant.drive.kp", d.kp)?;
        positive(self, "plant.drive.v_max", d.v_max)?;
        positive(self, "plant.drive.omega_max", d.omega_max)?;
        if !(d.ki.is_finite() && d.ki >= 0.0) {
            return Err(self.err(
                "plant.drive.ki",
                format!("must be finite and >= 0, got {}", d.ki),
            ));
        }
        Ok(Some(WheelDrive {
            state: [left.0, right.0],
            effort: [left.1, right.1],
            n_actuated: wheel_limits.len(),
            wheel_limits: wheel_limits.to_vec(),
            radius,
            track,
            kp: d.kp,
            ki: d.ki,
            v_max: d.v_max,
            omega_max: d.omega_max,
        }))
    }

    /// A wheel joint: (index among the moving joints, among the actuated ones, in the joints).
    fn wheel(
        &self,
        robot: &RobotDescription,
        plant_robot: &RobotDescription,
        side: &str,
        name: &str,
    ) -> Result<(usize, usize, usize), WorldError> {
        let key = format!("plant.drive.{side}");
        let Some(j) = robot.joint_index(name) else {
            return Err(self.err(
                &key,
                format!("no joint named '{name}' in {}", robot.source.display()),
            ));
        };
        let kind = robot.joints[j].kind;
        if kind != JointKind::Continuous {
            return Err(self.err(
                &key,
                format!("wheel joint '{name}' is {kind:?} in {}: a wheel turns without limits, it must be continuous", robot.source.display()),
            ));
        }
        let Some(a) = plant_robot.actuated_joints().iter().position(|&k| k == j) else {
            return Err(self.err(
                &key,
                format!(
                    "wheel joint '{name}' is not actuated: give it a positive <limit effort> in {}",
                    robot.source.display()
                ),
            ));
        };
        let s = plant_robot
            .moving_joints()
            .iter()
            .position(|&k| k == j)
            .expect("an actuated joint moves");
        Ok((s, a, j))
    }
}

fn positive(c: &Checker, key: &str, v: f64) -> Result<(), WorldError> {
    if finite_positive(v) {
        Ok(())
    } else {
        Err(c.err(key, format!("must be a positive finite number, got {v}")))
    }
}

/// The radius of the first collision cylinder or sphere of the joint's child link.
fn wheel_radius(robot: &RobotDescription, joint: usize) -> Option<f64> {
    robot.links[robot.joints[joint].child]
        .collisions
        .iter()
        .find_map(|s| match s.geometry {
            Geometry::Cylinder { radius, .. } | Geometry::Sphere { radius } => Some(radius),
            _ => None,
        })
}

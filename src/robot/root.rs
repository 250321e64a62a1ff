//! [`RootJoint`]: how the root link is attached to the world. One enum for the world file, the
//! plant and the model.

use super::RobotDescription;
use mpc_controllers::names::{self, Coord, JointQuantity};

/// How the root link is attached to the world.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "snake_case")]
pub enum RootJoint {
    /// Welded to the world at the base pose.
    Fixed,
    /// Free in space, 6 DOF, unactuated: `q` = position + unit quaternion (7 entries), `v` =
    /// world-frame linear velocity of the root frame origin + world angular velocity (6).
    Floating,
    /// Free in the world x-y plane, unactuated: `q = [x, y, yaw]`, `v = [vx, vy, wz]` (world frame).
    Planar,
}

impl RootJoint {
    /// Configuration coordinates of the root (0, 7 or 3).
    pub fn nq(self) -> usize {
        self.q_coords().len()
    }

    /// Velocity coordinates of the root (0, 6 or 3).
    pub fn nv(self) -> usize {
        self.v_coords().len()
    }

    /// The root's `q` entries as base coordinates.
    pub fn q_coords(self) -> &'static [Coord] {
        match self {
            RootJoint::Fixed => &[],
            RootJoint::Floating => &[
                Coord::X,
                Coord::Y,
                Coord::Z,
                Coord::Qw,
                Coord::Qx,
                Coord::Qy,
                Coord::Qz,
            ],
            RootJoint::Planar => &[Coord::X, Coord::Y, Coord::Yaw],
        }
    }

    /// The root's `v` entries as base coordinates.
    pub fn v_coords(self) -> &'static [Coord] {
        match self {
            RootJoint::Fixed => &[],
            RootJoint::Floating => &[
                Coord::Vx,
                Coord::Vy,
                Coord::Vz,
                Coord::Wx,
                Coord::Wy,
                Coord::Wz,
            ],
            RootJoint::Planar => &[Coord::Vx, Coord::Vy, Coord::Wz],
        }
    }

    /// Names of the root's `q` entries (`base.x`, ...).
    pub fn q_names(self) -> Vec<String> {
        self.q_coords().iter().map(|c| names::base(*c)).collect()
    }

    /// Names of the root's `v` entries (`base.vx`, ...).
    pub fn v_names(self) -> Vec<String> {
        self.v_coords().iter().map(|c| names::base(*c)).collect()
    }

    /// Names of the state `x = (q, v)` of `robot` on this root, as the model orders them: the
    /// root's `q` entries, `<joint>.q` per moving joint, the root's `v` entries, `<joint>.v`.
    pub fn state_names(self, robot: &RobotDescription) -> Vec<String> {
        let joints: Vec<&str> = robot
            .moving_joints()
            .into_iter()
            .map(|j| robot.joints[j].name.as_str())
            .collect();
        let mut out = self.q_names();
        out.extend(
            joints
                .iter()
                .map(|j| names::joint(j, JointQuantity::Position)),
        );
        out.extend(self.v_names());
        out.extend(
            joints
                .iter()
                .map(|j| names::joint(j, JointQuantity::Velocity)),
        );
        out
    }

    /// The name in world files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            RootJoint::Fixed => "fixed",
            RootJoint::Floating => "floating",
            RootJoint::Planar => "planar",
        }
    }
}

impl std::fmt::Display for RootJoint {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

//! Signal names: the one grammar shared by the plant's signals, the models' states and outputs,
//! reference channels and controller settings.
//!
//! A name is `<owner>.<suffix>`, split at the last dot; the suffix says what it is:
//!
//! | name | meaning |
//! |---|---|
//! | `<joint>.q`, `<joint>.v` | position and velocity of a moving joint |
//! | `<joint>.u` | effort on an actuated joint (as a reference channel: feed-forward) |
//! | `base.x\|y\|z`, `base.qw\|qx\|qy\|qz` | world pose of the root link frame (floating or planar root) |
//! | `base.vx\|vy\|vz`, `base.wx\|wy\|wz` | world velocity of the root frame origin, angular velocity |
//! | `base.yaw` | planar root: rotation about the world z axis, continuous across +-pi |
//! | `base.pitch` | floating root: tilt of the base's z axis towards world x (a balancing robot's tilt) |
//! | `<frame>.x\|y\|z`, `<frame>.vx\|vy\|vz` | world position and velocity of a frame origin |
//! | `<link>.x\|y\|z\|qw\|qx\|qy\|qz` | world pose of a link frame |
//!
//! The joint suffixes (`q`, `v`, `u`) and the coordinate suffixes never overlap, so a name parses
//! one way only ([`parse`]).

/// Owner name of the root link's coordinates (`base.x`, ...).
pub const BASE: &str = "base";

/// What a joint name carries: `<joint>.q`, `<joint>.v` or `<joint>.u`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointQuantity {
    /// `q`: position (rad or m).
    Position,
    /// `v`: velocity.
    Velocity,
    /// `u`: effort (N m or N).
    Effort,
}

impl JointQuantity {
    /// The suffix: `q`, `v` or `u`.
    pub fn suffix(self) -> &'static str {
        match self {
            JointQuantity::Position => "q",
            JointQuantity::Velocity => "v",
            JointQuantity::Effort => "u",
        }
    }

    /// The quantity of a suffix.
    pub fn from_suffix(s: &str) -> Option<JointQuantity> {
        match s {
            "q" => Some(JointQuantity::Position),
            "v" => Some(JointQuantity::Velocity),
            "u" => Some(JointQuantity::Effort),
            _ => None,
        }
    }
}

/// A world-frame coordinate of the base, a frame or a link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Coord {
    /// Position x.
    X,
    /// Position y.
    Y,
    /// Position z.
    Z,
    /// Orientation quaternion, scalar part.
    Qw,
    /// Orientation quaternion, x.
    Qx,
    /// Orientation quaternion, y.
    Qy,
    /// Orientation quaternion, z.
    Qz,
    /// Linear velocity x (of the frame origin).
    Vx,
    /// Linear velocity y.
    Vy,
    /// Linear velocity z.
    Vz,
    /// Angular velocity x.
    Wx,
    /// Angular velocity y.
    Wy,
    /// Angular velocity z.
    Wz,
    /// Yaw of a planar base, continuous.
    Yaw,
    /// Pitch of a floating base: the angle of its z axis from world z towards world x, in the
    /// plane of both (a balancing robot's tilt, positive leaning towards +x).
    Pitch,
}

impl Coord {
    /// `x`, `y`, `z`.
    pub const POSITION: [Coord; 3] = [Coord::X, Coord::Y, Coord::Z];
    /// `qw`, `qx`, `qy`, `qz`.
    pub const ORIENTATION: [Coord; 4] = [Coord::Qw, Coord::Qx, Coord::Qy, Coord::Qz];
    /// `vx`, `vy`, `vz`.
    pub const LINEAR_VELOCITY: [Coord; 3] = [Coord::Vx, Coord::Vy, Coord::Vz];
    /// `wx`, `wy`, `wz`.
    pub const ANGULAR_VELOCITY: [Coord; 3] = [Coord::Wx, Coord::Wy, Coord::Wz];

    const ALL: [Coord; 15] = [
        Coord::X,
        Coord::Y,
        Coord::Z,
        Coord::Qw,
        Coord::Qx,
        Coord::Qy,
        Coord::Qz,
        Coord::Vx,
        Coord::Vy,
        Coord::Vz,
        Coord::Wx,
        Coord::Wy,
        Coord::Wz,
        Coord::Yaw,
        Coord::Pitch,
    ];

    /// The suffix, e.g. `x`, `qw`, `vy`, `yaw`.
    pub fn suffix(self) -> &'static str {
        match self {
            Coord::X => "x",
            Coord::Y => "y",
            Coord::Z => "z",
            Coord::Qw => "qw",
            Coord::Qx => "qx",
            Coord::Qy => "qy",
            Coord::Qz => "qz",
            Coord::Vx => "vx",
            Coord::Vy => "vy",
            Coord::Vz => "vz",
            Coord::Wx => "wx",
            Coord::Wy => "wy",
            Coord::Wz => "wz",
            Coord::Yaw => "yaw",
            Coord::Pitch => "pitch",
        }
    }

    /// The coordinate of a suffix.
    pub fn from_suffix(s: &str) -> Option<Coord> {
        Coord::ALL.into_iter().find(|c| c.suffix() == s)
    }

    /// Axis (0, 1, 2) of a position coordinate `x|y|z`.
    pub fn position_axis(self) -> Option<usize> {
        Coord::POSITION.iter().position(|c| *c == self)
    }

    /// Axis (0, 1, 2) of a linear velocity coordinate `vx|vy|vz`.
    pub fn linear_velocity_axis(self) -> Option<usize> {
        Coord::LINEAR_VELOCITY.iter().position(|c| *c == self)
    }
}

/// A parsed signal name.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Signal<'a> {
    /// `<joint>.q|v|u`.
    Joint {
        /// Joint name.
        joint: &'a str,
        /// Which quantity.
        quantity: JointQuantity,
    },
    /// `<owner>.<coord>`: the base (`base`), a frame or a link.
    Coord {
        /// `base`, a frame or a link name.
        owner: &'a str,
        /// Which coordinate.
        coord: Coord,
    },
}

/// `<joint>.q|v|u`.
pub fn joint(joint: &str, quantity: JointQuantity) -> String {
    format!("{joint}.{}", quantity.suffix())
}

/// `<owner>.<coord>`.
pub fn coord(owner: &str, coord: Coord) -> String {
    format!("{owner}.{}", coord.suffix())
}

/// `base.<coord>`.
pub fn base(c: Coord) -> String {
    coord(BASE, c)
}

/// Parses a name by its suffix; `None` when the suffix is none of the grammar's.
pub fn parse(name: &str) -> Option<Signal<'_>> {
    let (owner, suffix) = name.rsplit_once('.')?;
    if owner.is_empty() {
        return None;
    }
    if let Some(quantity) = JointQuantity::from_suffix(suffix) {
        return Some(Signal::Joint {
            joint: owner,
            quantity,
        });
    }
    Coord::from_suffix(suffix).map(|coord| Signal::Coord { owner, coord })
}

/// The joint of an effort channel `<joint>.u`.
pub fn effort_joint(name: &str) -> Option<&str> {
    match parse(name)? {
        Signal::Joint {
            joint,
            quantity: JointQuantity::Effort,
        } => Some(joint),
        _ => None,
    }
}

/// A frame output `<frame>.x|y|z` (position) or `<frame>.vx|vy|vz` (velocity of its origin).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameQuantity {
    /// World position along an axis (0, 1, 2).
    Position(usize),
    /// World linear velocity along an axis (0, 1, 2).
    Velocity(usize),
}

/// Splits `<frame>.x|y|z|vx|vy|vz` into the frame name and the quantity.
pub fn frame_output(name: &str) -> Option<(&str, FrameQuantity)> {
    match parse(name)? {
        Signal::Coord { owner, coord } => {
            if let Some(a) = coord.position_axis() {
                Some((owner, FrameQuantity::Position(a)))
            } else {
                coord
                    .linear_velocity_axis()
                    .map(|a| (owner, FrameQuantity::Velocity(a)))
            }
        }
        Signal::Joint { .. } => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for c in Coord::ALL {
            let n = coord("tip", c);
            assert_eq!(
                parse(&n),
                Some(Signal::Coord {
                    owner: "tip",
                    coord: c
                })
            );
        }
        for q in [
            JointQuantity::Position,
            JointQuantity::Velocity,
            JointQuantity::Effort,
        ] {
            let n = joint("arm.joint1", q);
            assert_eq!(
                parse(&n),
                Some(Signal::Joint {
                    joint: "arm.joint1",
                    quantity: q
                })
            );
        }
        assert_eq!(base(Coord::Yaw), "base.yaw");
        assert_eq!(effort_joint("joint1.u"), Some("joint1"));
        assert_eq!(effort_joint("joint1.q"), None);
        assert_eq!(
            frame_output("tip.vy"),
            Some(("tip", FrameQuantity::Velocity(1)))
        );
        assert_eq!(frame_output("tip.qw"), None);
        assert_eq!(parse("tip"), None);
        assert_eq!(parse(".x"), None);
        assert_eq!(parse("tip.speed"), None);
    }
}

//! Plain data for a robot: links, joints, inertials, geometry. Indices match the URDF file order.

pub use super::package::Unresolved;
use nalgebra::{Isometry3, Matrix3, Unit, Vector3};
use std::path::PathBuf;

/// A robot parsed from URDF: a tree of links connected by joints.
#[derive(Debug, Clone)]
pub struct RobotDescription {
    /// The URDF `<robot name>`.
    pub name: String,
    /// The file it came from (used in error messages and to resolve meshes).
    pub source: PathBuf,
    /// Links, in file order.
    pub links: Vec<Link>,
    /// Joints, in file order.
    pub joints: Vec<Joint>,
    /// Index of the root link (the one link that is no joint's child).
    pub root: usize,
}

/// A rigid link. Its frame is the frame of the joint that ends in it (URDF convention).
#[derive(Debug, Clone)]
pub struct Link {
    pub name: String,
    /// Mass properties; `None` for a pure frame (a massless link fixed to its parent).
    pub inertial: Option<Inertial>,
    pub collisions: Vec<Shape>,
    pub visuals: Vec<Shape>,
    /// Index of the joint whose child this link is (`None` for the root).
    pub parent_joint: Option<usize>,
    /// Indices of the joints whose parent this link is.
    pub child_joints: Vec<usize>,
}

/// Mass, centre of mass and inertia of a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Inertial {
    /// Mass in kg.
    pub mass: f64,
    /// Pose of the inertial frame in the link frame: its origin is the centre of mass.
    pub origin: Isometry3<f64>,
    /// Inertia tensor about the centre of mass, in the inertial frame (kg m^2).
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    /// Centre of mass in the link frame.
    pub fn com(&self) -> Vector3<f64> {
        self.origin.translation.vector
    }

    /// Inertia tensor about the centre of mass, expressed in the link frame's axes.
    pub fn inertia_in_link_axes(&self) -> Matrix3<f64> {
        let r = self.origin.rotation.to_rotation_matrix();
        r.matrix() * self.inertia * r.matrix().transpose()
    }
}

/// A collision or visual shape attached to a link.
#[derive(Debug, Clone, PartialEq)]
pub struct Shape {
    /// Pose of the shape in the link frame.
    pub origin: Isometry3<f64>,
    pub geometry: Geometry,
}

/// URDF geometry. Cylinders and capsules are along the shape frame's z axis (URDF convention).
#[derive(Debug, Clone, PartialEq)]
pub enum Geometry {
    Box {
        size: Vector3<f64>,
    },
    Cylinder {
        radius: f64,
        length: f64,
    },
    Capsule {
        radius: f64,
        length: f64,
    },
    Sphere {
        radius: f64,
    },
    /// A mesh file with a per-axis scale: the URI as written and the file it resolves to, or
    /// where it was looked for (a missing mesh matters only to what uses it).
    Mesh {
        uri: String,
        path: Result<PathBuf, Unresolved>,
        scale: Vector3<f64>,
    },
}

/// Joint types of URDF (spherical is rejected at load).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    Revolute,
    Continuous,
    Prismatic,
    Fixed,
    Floating,
    Planar,
}

impl JointKind {
    /// Number of velocity coordinates the joint adds.
    pub fn nv(self) -> usize {
        match self {
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => 1,
            JointKind::Fixed => 0,
            JointKind::Floating => 6,
            JointKind::Planar => 3,
        }
    }

    /// True for the one-degree-of-freedom joints an effort can drive.
    pub fn is_actuable(self) -> bool {
        self.nv() == 1
    }
}

/// Limits of a joint; `None` where the URDF gives none (no bound).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointLimits {
    pub lower: Option<f64>,
    pub upper: Option<f64>,
    /// Maximum effort (N or N m); efforts beyond it are saturated and counted. A moving joint
    /// without one (or with 0) is passive: no effort is applied to it.
    pub effort: Option<f64>,
    pub velocity: Option<f64>,
}

/// A joint between a parent and a child link.
#[derive(Debug, Clone)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    /// Parent link index.
    pub parent: usize,
    /// Child link index.
    pub child: usize,
    /// Pose of the joint frame (= the child link frame at zero joint position) in the parent link frame.
    pub origin: Isometry3<f64>,
    /// Joint axis in the joint frame, unit length (revolute, continuous, prismatic; the planar normal).
    pub axis: Unit<Vector3<f64>>,
    pub limits: JointLimits,
    /// Viscous damping coefficient (N m s/rad or N s/m).
    pub damping: f64,
    /// Coulomb friction (N m or N).
    pub friction: f64,
}

impl RobotDescription {
    /// Index of the link with this name.
    pub fn link_index(&self, name: &str) -> Option<usize> {
        self.links.iter().position(|l| l.name == name)
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Joints in a topological order: every joint comes after the joint of its parent link.
    pub fn joints_topological(&self) -> Vec<usize> {
        let mut order = Vec::with_capacity(self.joints.len());
        let mut stack: Vec<usize> = self.links[self.root]
            .child_joints
            .iter()
            .rev()
            .copied()
            .collect();
        while let Some(j) = stack.pop() {
            order.push(j);
            stack.extend(
                self.links[self.joints[j].child]
                    .child_joints
                    .iter()
                    .rev()
                    .copied(),
            );
        }
        order
    }

    /// Joints with one degree of freedom (revolute, continuous, prismatic), in topological order.
    /// These are the actuated joints and the joint coordinates of the state.
    pub fn moving_joints(&self) -> Vec<usize> {
        self.joints_topological()
            .into_iter()
            .filter(|&j| self.joints[j].kind.is_actuable())
            .collect()
    }

    /// Actuated joints: moving joints with a positive `<limit effort>`, in topological order.
    /// A moving joint without an effort limit is passive (e.g. the cart-pendulum's pole).
    pub fn actuated_joints(&self) -> Vec<usize> {
        self.moving_joints()
            .into_iter()
            .filter(|&j| self.joints[j].limits.effort.is_some_and(|e| e > 0.0))
            .collect()
    }

    /// Extra frames: massless links fixed to their parent (e.g. an end-effector `tip`).
    pub fn frames(&self) -> Vec<usize> {
        (0..self.links.len())
            .filter(|&l| {
                self.links[l].inertial.is_none()
                    && self.links[l]
                        .parent_joint
                        .is_some_and(|j| self.joints[j].kind == JointKind::Fixed)
            })
            .collect()
    }

    /// Total mass of all links.
    pub fn total_mass(&self) -> f64 {
        self.links
            .iter()
            .filter_map(|l| l.inertial.as_ref())
            .map(|i| i.mass)
            .sum()
    }
}

/// Rotation from URDF roll-pitch-yaw (fixed axes X, then Y, then Z).
pub fn rpy_to_rotation(rpy: [f64; 3]) -> nalgebra::UnitQuaternion<f64> {
    nalgebra::UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

//! [`Model`]: the constant part, built from a [`RobotDescription`].

use super::spatial::{Inertia, Se3};
use super::ModelError;
pub use crate::robot::RootJoint;
use crate::robot::{JointKind, RobotDescription};
use mpc_controllers::names::{self, JointQuantity};
use nalgebra::{DVector, Vector3};
use std::sync::atomic::{AtomicU64, Ordering};

/// The joint that moves a body relative to its parent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BodyJoint {
    /// The root joint (body 0 only).
    Root(RootJoint),
    /// Rotation about `axis` (unit, body frame).
    Revolute {
        /// Unit axis in the joint (= body) frame.
        axis: Vector3<f64>,
    },
    /// Translation along `axis` (unit, body frame).
    Prismatic {
        /// Unit axis in the joint (= body) frame.
        axis: Vector3<f64>,
    },
}

/// A rigid body of the model: a moving URDF link with every link fixed to it merged in.
#[derive(Debug, Clone)]
pub struct Body {
    /// Name of the URDF link whose frame is the body frame.
    pub link: String,
    /// Name of the URDF joint that moves it (`"root"` for body 0).
    pub joint_name: String,
    /// Parent body (`None` for body 0, the root).
    pub parent: Option<usize>,
    /// Its joint.
    pub joint: BodyJoint,
    /// Pose of the joint frame (the body frame at zero joint position) in the parent body frame.
    pub placement: Se3<f64>,
    /// Mass properties in the body frame (merged links included).
    pub inertia: Inertia<f64>,
    /// Index of the joint's first entry in `q`.
    pub iq: usize,
    /// Index of the joint's first entry in `v`.
    pub iv: usize,
    /// Number of velocity coordinates of the joint.
    pub nvj: usize,
}

/// A named frame rigidly attached to a body: every URDF link is one.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Link name.
    pub name: String,
    /// Body it moves with.
    pub body: usize,
    /// Pose in the body frame.
    pub placement: Se3<f64>,
    /// True for an extra frame: a massless link fixed to its parent (e.g. `tip`).
    pub extra: bool,
}

static NEXT_ID: AtomicU64 = AtomicU64::new(1);

/// The constant part of the rigid-body model (Pinocchio's `Model`).
#[derive(Debug, Clone)]
pub struct Model {
    /// Robot name.
    pub name: String,
    /// Root joint.
    pub root: RootJoint,
    /// Bodies in topological order: body 0 is the root link, body `i >= 1` is moved by the
    /// `i-1`-th joint of `RobotDescription::moving_joints()`.
    pub bodies: Vec<Body>,
    /// Every URDF link as a frame, in file order.
    pub frames: Vec<Frame>,
    /// Number of configuration coordinates.
    pub nq: usize,
    /// Number of velocity coordinates.
    pub nv: usize,
    /// Number of actuated joints: moving joints with a positive URDF effort limit
    /// ([`RobotDescription::actuated_joints`]); the others are passive, like the base.
    pub nu: usize,
    /// Gravity in the world frame (default `(0, 0, -9.81)`).
    pub gravity: Vector3<f64>,
    /// Viscous damping coefficient of each velocity coordinate (0 on the root).
    pub damping: DVector<f64>,
    /// Names of the `q` entries.
    pub q_names: Vec<String>,
    /// Names of the `v` entries.
    pub v_names: Vec<String>,
    /// Names of the actuated joints, in `u` order.
    pub actuated: Vec<String>,
    /// Index in `v` of each actuated joint (`u[k]` acts on `v[actuated_v[k]]`).
    pub actuated_v: Vec<usize>,
    /// Effort limit of each actuated joint; not applied by the model.
    pub effort_limits: Vec<f64>,
    pub(crate) id: u64,
}

impl Model {
    /// Builds the model. Fixed joints are merged (a child with mass adds its inertia to the body it
    /// is fixed to; a massless child becomes a frame). Floating and planar joints inside the tree
    /// are not supported (an error).
    pub fn new(robot: &RobotDescription, root: RootJoint) -> Result<Model, ModelError> {
        let unsupported = |message: String| ModelError::Unsupported {
            robot: robot.name.clone(),
            message,
        };
        // body index and placement of every link
        let mut link_body = vec![usize::MAX; robot.links.len()];
        let mut link_pose = vec![Se3::<f64>::identity(); robot.links.len()];
        let mut bodies = vec![Body {
            link: robot.links[robot.root].name.clone(),
            joint_name: "root".into(),
            parent: None,
            joint: BodyJoint::Root(root),
            placement: Se3::identity(),
            inertia: Inertia::zero(),
            iq: 0,
            iv: 0,
            nvj: root.nv(),
        }];
        link_body[robot.root] = 0;
        let mut q_names: Vec<String> = root.q_names();
        let mut v_names: Vec<String> = root.v_names();
        let mut damping = vec![0.0; root.nv()];
        let actuated_ids = robot.actuated_joints();
        let mut actuated = Vec::new();
        let mut actuated_v = Vec::new();
        let mut effort_limits = Vec::new();
        let (mut nq, mut nv) = (root.nq(), root.nv());
        for ji in robot.joints_topological() {
            let j = &robot.joints[ji];
            let pb = link_body[j.parent];
            if pb == usize::MAX {
                return Err(unsupported(format!(
                    "joint '{}': parent link not reached from the root",
                    j.name
                )));
            }
            let origin = link_pose[j.parent].compose(&Se3::from_isometry(&j.origin));
            match j.kind {
                JointKind::Fixed => {
                    link_body[j.child] = pb;
                    link_pose[j.child] = origin;
                }
                JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic => {
                    let axis = j.axis.into_inner();
                    let joint = if j.kind == JointKind::Prismatic {
                        BodyJoint::Prismatic { axis }
                    } else {
                        BodyJoint::Revolute { axis }
                    };
                    bodies.push(Body {
                        link: robot.links[j.child].name.clone(),
                        joint_name: j.name.clone(),
                        parent: Some(pb),
                        joint,
                        placement: origin,
                        inertia: Inertia::zero(),
                        iq: nq,
                        iv: nv,
                        nvj: 1,
                    });
                    nq += 1;
                    nv += 1;
                    link_body[j.child] = bodies.len() - 1;
                    q_names.push(names::joint(&j.name, JointQuantity::Position));
                    v_names.push(names::joint(&j.name, JointQuantity::Velocity));
                    damping.push(j.damping);
                    if actuated_ids.contains(&ji) {
                        actuated.push(j.name.clone());
                        actuated_v.push(nv - 1);
                        effort_limits.push(j.limits.effort.unwrap_or(0.0));
                    }
                }
                JointKind::Floating | JointKind::Planar => {
                    return Err(unsupported(format!(
                        "joint '{}': {:?} joints inside the tree are not supported (use the root joint)",
                        j.name, j.kind
                    )));
                }
            }
        }
        let mut frames = Vec::with_capacity(robot.links.len());
        let extra = robot.frames();
        for (li, link) in robot.links.iter().enumerate() {
            let b = link_body[li];
            if b == usize::MAX {
                return Err(unsupported(format!(
                    "link '{}' is not reached from the root",
                    link.name
                )));
            }
            if let Some(inertial) = &link.inertial {
                let local = Inertia {
                    mass: inertial.mass,
                    com: inertial.com(),
                    i_com: inertial.inertia_in_link_axes(),
                };
                let in_body = local.transformed(&link_pose[li]);
                bodies[b].inertia = bodies[b].inertia.combine(&in_body);
            }
            frames.push(Frame {
                name: link.name.clone(),
                body: b,
                placement: link_pose[li],
                extra: extra.contains(&li),
            });
        }
        Ok(Model {
            name: robot.name.clone(),
            root,
            bodies,
            frames,
            nq,
            nv,
            nu: actuated.len(),
            gravity: Vector3::new(0.0, 0.0, -9.81),
            damping: DVector::from_vec(damping),
            q_names,
            v_names,
            actuated,
            actuated_v,
            effort_limits,
            id: NEXT_ID.fetch_add(1, Ordering::Relaxed),
        })
    }

    /// Number of configuration coordinates (the field `nq`).
    pub fn nq(&self) -> usize {
        self.nq
    }

    /// Number of velocity coordinates (the field `nv`).
    pub fn nv(&self) -> usize {
        self.nv
    }

    /// Number of actuated joints (the field `nu`).
    pub fn nu(&self) -> usize {
        self.nu
    }

    /// The same model with another gravity vector (world frame, m/s^2).
    pub fn with_gravity(mut self, gravity: Vector3<f64>) -> Model {
        self.gravity = gravity;
        self.id = NEXT_ID.fetch_add(1, Ordering::Relaxed);
        self
    }

    /// Index of a frame (any URDF link) by name.
    pub fn frame_index(&self, name: &str) -> Result<usize, ModelError> {
        self.frames
            .iter()
            .position(|f| f.name == name)
            .ok_or_else(|| ModelError::UnknownFrame {
                name: name.to_string(),
                available: self
                    .frames
                    .iter()
                    .map(|f| f.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", "),
            })
    }

    /// The neutral configuration: zeros, with the identity quaternion for a floating root.
    pub fn neutral(&self) -> DVector<f64> {
        let mut q = DVector::zeros(self.nq);
        if self.root == RootJoint::Floating {
            q[3] = 1.0;
        }
        q
    }

    /// Total mass of the bodies (kg).
    pub fn total_mass(&self) -> f64 {
        self.bodies.iter().map(|b| b.inertia.mass).sum()
    }

    /// Extra frames (massless links fixed to a parent), by index into [`Model::frames`].
    pub fn extra_frames(&self) -> Vec<usize> {
        (0..self.frames.len())
            .filter(|&i| self.frames[i].extra)
            .collect()
    }
}

//! Named signals of a plant: the measured channels and the true state in the log. The layout
//! follows from the description alone (robot, root, measured links), so a world is checked
//! against it without building a rapier world; [`SignalLayout::read`] reads it off a plant.
//!
//! Names (grammar in [`mpc_controllers::names`]): `<joint>.q`, `<joint>.v` for every moving
//! joint; for a floating or planar root `base.x|y|z|qw|qx|qy|qz` (pose of the base link frame,
//! world) and `base.vx|vy|vz|wx|wy|wz` (world-frame velocity of the base frame origin and angular
//! velocity), plus `base.yaw` (rotation about world z, continuous across +-pi like the joint
//! angles: a planar root's angle, a floating root's heading) and, for a floating root, `base.pitch`;
//! for every extra frame `<frame>.x|y|z|vx|vy|vz`; for every link listed in `[sensors] links`,
//! `<link>.x|y|z|qw|qx|qy|qz`.

use super::Plant;
use crate::robot::{RobotDescription, RootJoint};
use mpc_controllers::names::{self, Coord, JointQuantity};
use nalgebra::DVector;

#[derive(Debug, Clone, Copy)]
enum Source {
    JointQ(usize),
    JointV(usize),
    Position(usize, usize),
    Orientation(usize, usize),
    Linear(usize, usize),
    Angular(usize, usize),
    /// The base's continuous yaw ([`Plant::base_yaw`]).
    Yaw,
    /// The tilt of a floating base's z axis towards world x.
    Pitch,
    /// Output `i` of a linear plant.
    Output(usize),
}

/// The layout of signals and how to read each one.
#[derive(Debug, Clone)]
pub struct SignalLayout {
    names: Vec<String>,
    sources: Vec<Source>,
}

impl SignalLayout {
    /// The layout of a plant built from `desc` with `root`; `links` are links whose pose is
    /// measured (names that are no link of `desc` are left out: the world file checks them).
    pub fn new(desc: &RobotDescription, root: RootJoint, links: &[String]) -> SignalLayout {
        let mut layout = SignalLayout {
            names: Vec::new(),
            sources: Vec::new(),
        };
        for (k, j) in desc.moving_joints().into_iter().enumerate() {
            let joint = &desc.joints[j].name;
            layout.add(
                names::joint(joint, JointQuantity::Position),
                Source::JointQ(k),
            );
            layout.add(
                names::joint(joint, JointQuantity::Velocity),
                Source::JointV(k),
            );
        }
        if root != RootJoint::Fixed {
            let r = desc.root;
            layout.pose(names::BASE, r);
            for (i, c) in Coord::LINEAR_VELOCITY.into_iter().enumerate() {
                layout.add(names::base(c), Source::Linear(r, i));
            }
            for (i, c) in Coord::ANGULAR_VELOCITY.into_iter().enumerate() {
                layout.add(names::base(c), Source::Angular(r, i));
            }
            layout.add(names::base(Coord::Yaw), Source::Yaw);
            if root == RootJoint::Floating {
                layout.add(names::base(Coord::Pitch), Source::Pitch);
            }
        }
        for f in desc.frames() {
            let name = &desc.links[f].name;
            for (i, c) in Coord::POSITION.into_iter().enumerate() {
                layout.add(names::coord(name, c), Source::Position(f, i));
            }
            for (i, c) in Coord::LINEAR_VELOCITY.into_iter().enumerate() {
                layout.add(names::coord(name, c), Source::Linear(f, i));
            }
        }
        for l in links {
            if let Some(li) = desc.link_index(l) {
                layout.pose(l, li);
            }
        }
        layout
    }

    /// The layout of a linear plant: `<output>.y` per output, in order.
    pub fn linear(spec: &super::LinearPlantSpec) -> SignalLayout {
        let names = super::LinearPlant::signal_names(spec);
        let sources = (0..names.len()).map(Source::Output).collect();
        SignalLayout { names, sources }
    }

    /// Reads all signals of a linear plant.
    pub fn read_linear(&self, plant: &super::LinearPlant) -> DVector<f64> {
        let y = plant.outputs();
        DVector::from_iterator(
            self.sources.len(),
            self.sources.iter().map(|s| match *s {
                Source::Output(i) => y[i],
                _ => f64::NAN,
            }),
        )
    }

    fn add(&mut self, name: String, source: Source) {
        self.names.push(name);
        self.sources.push(source);
    }

    /// `<owner>.x|y|z|qw|qx|qy|qz` of link `l`.
    fn pose(&mut self, owner: &str, l: usize) {
        for (i, c) in Coord::POSITION.into_iter().enumerate() {
            self.add(names::coord(owner, c), Source::Position(l, i));
        }
        for (i, c) in Coord::ORIENTATION.into_iter().enumerate() {
            self.add(names::coord(owner, c), Source::Orientation(l, i));
        }
    }

    /// Signal names in order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// Number of signals.
    pub fn len(&self) -> usize {
        self.names.len()
    }

    /// True when there are no signals (a fixed robot without moving joints or frames).
    pub fn is_empty(&self) -> bool {
        self.names.is_empty()
    }

    /// Index of a signal by name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.names.iter().position(|n| n == name)
    }

    /// Reads all signals from the plant's true state.
    pub fn read(&self, plant: &Plant) -> DVector<f64> {
        let q = plant.q();
        let v = plant.v();
        DVector::from_iterator(
            self.sources.len(),
            self.sources.iter().map(|s| match *s {
                Source::JointQ(k) => q[k],
                Source::JointV(k) => v[k],
                Source::Position(l, i) => plant.link_pose(l).translation.vector[i],
                Source::Orientation(l, i) => {
                    let r = plant.link_pose(l).rotation;
                    [r.w, r.i, r.j, r.k][i]
                }
                Source::Linear(l, i) => plant.link_twist(l).0[i],
                Source::Angular(l, i) => plant.link_twist(l).1[i],
                Source::Yaw => plant.base_yaw(),
                Source::Pitch => {
                    let z =
                        plant.link_pose(plant.description().root).rotation * nalgebra::Vector3::z();
                    z.x.atan2(z.z)
                }
                Source::Output(_) => f64::NAN,
            }),
        )
    }
}

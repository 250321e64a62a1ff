//! Named signals read off the plant: the measured channels and the true state in the log.
//!
//! Names: `<joint>.q`, `<joint>.v` for every moving joint; for a floating or planar root
//! `base.x|y|z|qw|qx|qy|qz` (pose of the base link frame, world) and `base.vx|vy|vz|wx|wy|wz`
//! (world-frame velocity of the base frame origin and angular velocity), plus `base.yaw` for a
//! planar root (continuous across +-pi, like the joint angles); for every extra frame
//! `<frame>.x|y|z|vx|vy|vz`; for every link listed in `[sensors] links`, `<link>.x|y|z|qw|qx|qy|qz`.

use crate::plant::{Plant, RootMode};
use nalgebra::DVector;

enum Source {
    JointQ(usize),
    JointV(usize),
    Position(usize, usize),
    Orientation(usize, usize),
    Linear(usize, usize),
    Angular(usize, usize),
    /// The base's continuous yaw ([`Plant::base_yaw`]).
    Yaw,
}

/// The layout of signals and how to read each one.
pub struct SignalLayout {
    names: Vec<String>,
    sources: Vec<Source>,
}

impl SignalLayout {
    /// The layout for a plant; `links` are extra links whose pose is measured.
    pub fn new(plant: &Plant, links: &[String]) -> SignalLayout {
        let desc = plant.description();
        let mut names = Vec::new();
        let mut sources = Vec::new();
        let mut add = |n: String, s: Source| {
            names.push(n);
            sources.push(s);
        };
        for (k, j) in plant.joint_names().into_iter().enumerate() {
            add(format!("{j}.q"), Source::JointQ(k));
            add(format!("{j}.v"), Source::JointV(k));
        }
        let pose = |add: &mut dyn FnMut(String, Source), name: &str, l: usize| {
            for (i, c) in ["x", "y", "z"].iter().enumerate() {
                add(format!("{name}.{c}"), Source::Position(l, i));
            }
            for (i, c) in ["qw", "qx", "qy", "qz"].iter().enumerate() {
                add(format!("{name}.{c}"), Source::Orientation(l, i));
            }
        };
        if plant.root() != RootMode::Fixed {
            let r = desc.root;
            pose(&mut add, "base", r);
            for (i, c) in ["vx", "vy", "vz"].iter().enumerate() {
                add(format!("base.{c}"), Source::Linear(r, i));
            }
            for (i, c) in ["wx", "wy", "wz"].iter().enumerate() {
                add(format!("base.{c}"), Source::Angular(r, i));
            }
            if plant.root() == RootMode::Planar {
                add("base.yaw".into(), Source::Yaw);
            }
        }
        for f in desc.frames() {
            let name = &desc.links[f].name;
            for (i, c) in ["x", "y", "z"].iter().enumerate() {
                add(format!("{name}.{c}"), Source::Position(f, i));
            }
            for (i, c) in ["vx", "vy", "vz"].iter().enumerate() {
                add(format!("{name}.{c}"), Source::Linear(f, i));
            }
        }
        for l in links {
            if let Some(li) = desc.link_index(l) {
                pose(&mut add, l, li);
            }
        }
        SignalLayout { names, sources }
    }

    /// Signal names in order.
    pub fn names(&self) -> &[String] {
        &self.names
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
            }),
        )
    }
}

//! Deliberate mismatch: a transformation of a [`RobotDescription`] stated in the world file
//! (`[model.mismatch]` for the controller's model, `[plant.mismatch]` for the plant).

use super::description::RobotDescription;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A mismatch table that cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MismatchError {
    /// A factor out of range.
    #[error("{field} {problem}")]
    Factor {
        /// `mass`, `link.<name>.inertia`, ...
        field: String,
        /// What is wrong.
        problem: String,
    },
    /// A per-link table names no link of the robot.
    #[error("link.{link}: no link named '{link}' in {}", file.display())]
    UnknownLink {
        /// The name given.
        link: String,
        /// The robot file.
        file: std::path::PathBuf,
    },
}

/// Range of a scale factor (mass, inertia, length, damping), applied to the product of the global
/// and the per-link factor: beyond it a robot is no longer a mismatched copy of itself, and a
/// factor like 1e308 would overflow the physics.
pub const FACTOR_RANGE: (f64, f64) = (1e-6, 1e6);

/// Largest centre-of-mass shift accepted, in metres.
pub const MAX_COM_SHIFT: f64 = 1e3;

/// Scales for one link (or, at the top level, for all links). Every field defaults to "no change".
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkMismatch {
    /// Mass scale factor.
    pub mass: f64,
    /// Inertia tensor scale factor.
    pub inertia: f64,
    /// Length scale: the link's centre-of-mass offset and the origins of the joints it carries.
    pub length: f64,
    /// Also scale the inertia by length^2 (a link stretched uniformly). Default false.
    pub inertia_follows_length: bool,
    /// Centre-of-mass shift in the link frame (m), added after scaling.
    pub com_shift: [f64; 3],
    /// Scale of the damping of the joint whose child this link is.
    pub damping: f64,
    /// Scale of the link's collision and visual geometry (radii, lengths, box sizes, mesh
    /// scales, and the shapes' offsets from the link frame): e.g. a smaller wheel.
    pub shape: f64,
}

impl Default for LinkMismatch {
    fn default() -> Self {
        LinkMismatch {
            mass: 1.0,
            inertia: 1.0,
            length: 1.0,
            inertia_follows_length: false,
            com_shift: [0.0; 3],
            damping: 1.0,
            shape: 1.0,
        }
    }
}

/// A whole mismatch table: global scales, then per-link tables multiplied on top.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Mismatch {
    /// Applied to every link.
    #[serde(flatten)]
    pub all: LinkMismatch,
    /// Per-link tables, by link name.
    pub link: BTreeMap<String, LinkMismatch>,
}

impl Mismatch {
    /// True if applying it changes nothing.
    pub fn is_identity(&self) -> bool {
        self.all == LinkMismatch::default()
            && self.link.values().all(|l| *l == LinkMismatch::default())
    }

    /// Checks factors are finite and within [`FACTOR_RANGE`] (damping may also be 0), alone and
    /// multiplied by the global ones, shifts within [`MAX_COM_SHIFT`], and link names exist.
    pub fn validate(&self, robot: &RobotDescription) -> Result<(), MismatchError> {
        let (lo, hi) = FACTOR_RANGE;
        let check = |name: &str, m: &LinkMismatch, scale: &LinkMismatch| {
            let bad = |field: &str, problem: String| MismatchError::Factor {
                field: format!("{name}{field}"),
                problem,
            };
            for (k, v, s, zero_ok) in [
                ("mass", m.mass, scale.mass, false),
                ("inertia", m.inertia, scale.inertia, false),
                ("length", m.length, scale.length, false),
                ("damping", m.damping, scale.damping, true),
                ("shape", m.shape, scale.shape, false),
            ] {
                let in_range = |x: f64| (lo..=hi).contains(&x) || (zero_ok && x == 0.0);
                if !(v.is_finite() && in_range(v)) {
                    let what = if zero_ok { "0 or a factor" } else { "a factor" };
                    return Err(bad(
                        k,
                        format!("must be {what} in [{lo:e}, {hi:e}], got {v:?}"),
                    ));
                }
                if !in_range(v * s) {
                    return Err(bad(
                        k,
                        format!(
                            "times the global factor {s:?} gives {:?}, outside [{lo:e}, {hi:e}]",
                            v * s
                        ),
                    ));
                }
            }
            if !m
                .com_shift
                .iter()
                .all(|v| v.is_finite() && v.abs() <= MAX_COM_SHIFT)
            {
                return Err(bad(
                    "com_shift",
                    format!("must be finite and within +-{MAX_COM_SHIFT} m"),
                ));
            }
            Ok(())
        };
        let one = LinkMismatch::default();
        check("", &self.all, &one)?;
        for (name, m) in &self.link {
            if robot.link_index(name).is_none() {
                return Err(MismatchError::UnknownLink {
                    link: name.clone(),
                    file: robot.source.clone(),
                });
            }
            check(&format!("link.{name}."), m, &self.all)?;
        }
        Ok(())
    }

    /// The description with the mismatch applied. Call [`Mismatch::validate`] first.
    pub fn apply(&self, robot: &RobotDescription) -> RobotDescription {
        let mut out = robot.clone();
        let one = LinkMismatch::default();
        for li in 0..out.links.len() {
            let own = self.link.get(&out.links[li].name).unwrap_or(&one);
            let mass = self.all.mass * own.mass;
            let inertia = self.all.inertia * own.inertia;
            let length = self.all.length * own.length;
            let follows = self.all.inertia_follows_length || own.inertia_follows_length;
            let shift = nalgebra::Vector3::from(self.all.com_shift)
                + nalgebra::Vector3::from(own.com_shift);
            let damping = self.all.damping * own.damping;
            if let Some(i) = out.links[li].inertial.as_mut() {
                i.mass *= mass;
                i.inertia *= inertia * if follows { length * length } else { 1.0 };
                i.origin.translation.vector = i.origin.translation.vector * length + shift;
            }
            for &j in &robot.links[li].child_joints {
                out.joints[j].origin.translation.vector *= length;
            }
            if let Some(j) = robot.links[li].parent_joint {
                out.joints[j].damping *= damping;
            }
            let shape = self.all.shape * own.shape;
            if shape != 1.0 {
                let link = &mut out.links[li];
                for sh in link.collisions.iter_mut().chain(link.visuals.iter_mut()) {
                    scale_shape(sh, shape);
                }
            }
        }
        out
    }
}

/// Scales a shape's dimensions and its offset from the link frame by `k`.
fn scale_shape(shape: &mut super::description::Shape, k: f64) {
    use super::description::Geometry;
    shape.origin.translation.vector *= k;
    match &mut shape.geometry {
        Geometry::Box { size } => *size *= k,
        Geometry::Cylinder { radius, length } | Geometry::Capsule { radius, length } => {
            *radius *= k;
            *length *= k;
        }
        Geometry::Sphere { radius } => *radius *= k,
        Geometry::Mesh { scale, .. } => *scale *= k,
    }
}

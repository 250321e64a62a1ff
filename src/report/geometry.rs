//! The robot's shapes for the HTML replay: every link's visual geometry from the URDF (its
//! collision geometry when it has no visual), meshes as their axis-aligned bounding boxes.

use crate::robot::{Geometry, RobotDescription, Shape};
use nalgebra::{Isometry3, Vector3};
use serde::Serialize;

/// One shape in its link's frame.
#[derive(Debug, Clone, Serialize)]
pub struct Part {
    /// `box`, `cylinder` (along its z axis), `capsule` (along z) or `sphere`.
    pub kind: &'static str,
    /// Box: edge lengths; cylinder, capsule: `[radius, length, 0]`; sphere: `[radius, 0, 0]`.
    pub size: [f64; 3],
    /// Pose in the link frame: `[x, y, z, qw, qx, qy, qz]`.
    pub origin: [f64; 7],
}

/// The shapes of one link.
#[derive(Debug, Clone, Serialize)]
pub struct LinkParts {
    pub name: String,
    pub parts: Vec<Part>,
    /// Meshes that could not be read: warnings naming the file, link, URI and fallback.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub unread: Vec<String>,
}

/// `[x, y, z, qw, qx, qy, qz]` of a pose.
pub fn pose7(p: &Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.quaternion();
    [t.x, t.y, t.z, q.w, q.i, q.j, q.k]
}

/// The shapes of every link of `robot`, in description order. A visual mesh that cannot be read
/// is a warning (in `unread`) and the link is drawn by its collision shapes instead.
pub fn parts(robot: &RobotDescription) -> Vec<LinkParts> {
    robot
        .links
        .iter()
        .map(|l| {
            let mut parts = Vec::new();
            let mut unread = Vec::new();
            let (shapes, what) = if l.visuals.is_empty() {
                (&l.collisions, "collision")
            } else {
                (&l.visuals, "visual")
            };
            let mut fallback = false;
            for s in shapes {
                match part(s) {
                    Ok(p) => parts.push(p),
                    Err(e) => {
                        fallback |= what == "visual";
                        unread.push(format!(
                            "{}: link '{}': {what} {e}",
                            robot.source.display(),
                            l.name
                        ));
                    }
                }
            }
            if fallback {
                let drawn: Vec<Part> = l.collisions.iter().filter_map(|s| part(s).ok()).collect();
                let note = if drawn.is_empty() {
                    "no collision shape to draw instead: the link is not drawn"
                } else {
                    "drawn as its collision shapes instead"
                };
                if let Some(last) = unread.last_mut() {
                    last.push_str(&format!("; {note}"));
                }
                parts.extend(drawn);
            }
            LinkParts {
                name: l.name.clone(),
                parts,
                unread,
            }
        })
        .collect()
}

fn part(s: &Shape) -> Result<Part, String> {
    let origin = pose7(&s.origin);
    Ok(match &s.geometry {
        Geometry::Box { size } => Part {
            kind: "box",
            size: [size.x, size.y, size.z],
            origin,
        },
        Geometry::Cylinder { radius, length } => Part {
            kind: "cylinder",
            size: [*radius, *length, 0.0],
            origin,
        },
        Geometry::Capsule { radius, length } => Part {
            kind: "capsule",
            size: [*radius, *length, 0.0],
            origin,
        },
        Geometry::Sphere { radius } => Part {
            kind: "sphere",
            size: [*radius, 0.0, 0.0],
            origin,
        },
        Geometry::Mesh { path, scale, .. } => {
            let path = path.as_ref().map_err(|u| u.to_string())?;
            let (lo, hi) = mesh_bounds(path, scale)?;
            let centre = s.origin * nalgebra::Point3::from((lo + hi) / 2.0);
            let mut o = s.origin;
            o.translation.vector = centre.coords;
            let d = hi - lo;
            Part {
                kind: "box",
                size: [d.x, d.y, d.z],
                origin: pose7(&o),
            }
        }
    })
}

/// Axis-aligned bounds of a mesh file's vertices, scaled.
fn mesh_bounds(
    path: &std::path::Path,
    scale: &Vector3<f64>,
) -> Result<(Vector3<f64>, Vector3<f64>), String> {
    let scene = mesh_loader::Loader::default()
        .custom_reader(crate::bounded::read_mesh)
        .load(path)
        .map_err(|e| format!("mesh '{}': {e}", path.display()))?;
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for v in scene.meshes.iter().flat_map(|m| m.vertices.iter()) {
        let p = Vector3::new(v[0] as f64, v[1] as f64, v[2] as f64).component_mul(scale);
        lo = lo.inf(&p);
        hi = hi.sup(&p);
    }
    if lo.x.is_finite() {
        Ok((lo, hi))
    } else {
        Err(format!("mesh '{}': no vertices", path.display()))
    }
}

//! URDF -> [`RobotDescription`], with validation that names the file, the element and the problem.
//!
//! urdf-rs does the parsing; a second, cheap pass with roxmltree finds what urdf-rs fills with
//! defaults (a missing `<inertial>`, `<limit>` or `<axis>`) and the line of each element, so that
//! errors can point at it.

use super::description::*;
use super::package::{resolve_uri, PackagePaths};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, Vector3};
use std::collections::{HashMap, HashSet};
use std::path::{Path, PathBuf};

/// Everything that can be wrong with a robot file. Every message names the file.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("{file}: cannot read: {message}")]
    Io { file: PathBuf, message: String },
    #[error("{file}: not a valid URDF: {message}")]
    Parse { file: PathBuf, message: String },
    #[error("{file}: {element}: {message}")]
    Invalid {
        file: PathBuf,
        element: String,
        message: String,
    },
}

/// Defaults applied while loading, set from the world file.
#[derive(Debug, Clone, Default)]
pub struct LoadOptions {
    /// Inertial given to a moving link that has none (otherwise such a link is an error).
    pub default_inertial: Option<Inertial>,
    /// Where `package://` URIs are looked up; `None`: this process's environment
    /// ([`PackagePaths::from_env`]).
    pub packages: Option<PackagePaths>,
}

/// Loads and validates a URDF file.
pub fn load_urdf(path: &Path, options: &LoadOptions) -> Result<RobotDescription, RobotError> {
    let io = |message: String| RobotError::Io {
        file: path.to_path_buf(),
        message,
    };
    let size = std::fs::metadata(path)
        .map_err(|e| io(e.to_string()))?
        .len();
    if size > super::xml_limits::MAX_URDF_BYTES {
        return Err(io(format!(
            "{size} bytes, more than the limit of {}",
            super::xml_limits::MAX_URDF_BYTES
        )));
    }
    let text = crate::bounded::read_to_string(path, super::xml_limits::MAX_URDF_BYTES)
        .map_err(|e| io(e.to_string()))?;
    parse_urdf_str(&text, path, options)
}

/// Parses and validates URDF text; `path` names it in errors and resolves relative mesh paths.
pub fn parse_urdf_str(
    text: &str,
    path: &Path,
    options: &LoadOptions,
) -> Result<RobotDescription, RobotError> {
    let file = path.to_path_buf();
    let parse_err = |message: String| RobotError::Parse {
        file: file.clone(),
        message,
    };
    if let Some(message) = super::xml_limits::check(text) {
        return Err(parse_err(message));
    }
    let doc = roxmltree::Document::parse(text).map_err(|e| parse_err(e.to_string()))?;
    let links = doc
        .root_element()
        .children()
        .filter(|n| n.has_tag_name("link"))
        .count();
    if links > super::xml_limits::MAX_URDF_LINKS {
        return Err(parse_err(format!(
            "{links} links, more than the limit of {}",
            super::xml_limits::MAX_URDF_LINKS
        )));
    }
    let facts = XmlFacts::collect(&doc);
    let robot = urdf_rs::read_from_string(text).map_err(|e| parse_err(e.to_string()))?;
    let dir = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let packages = options
        .packages
        .clone()
        .unwrap_or_else(PackagePaths::from_env);
    Builder {
        file: file.clone(),
        dir,
        facts,
        options,
        packages,
    }
    .build(&robot)
}

/// What urdf-rs does not tell: which optional elements are present, and element lines.
struct XmlFacts {
    link_line: HashMap<String, u32>,
    joint_line: HashMap<String, u32>,
    links_with_inertial: HashSet<String>,
    joints_with_limit: HashSet<String>,
    joints_with_axis: HashSet<String>,
    limit_attrs: HashMap<String, HashSet<String>>,
}

impl XmlFacts {
    fn collect(doc: &roxmltree::Document) -> Self {
        let mut f = XmlFacts {
            link_line: HashMap::new(),
            joint_line: HashMap::new(),
            links_with_inertial: HashSet::new(),
            joints_with_limit: HashSet::new(),
            joints_with_axis: HashSet::new(),
            limit_attrs: HashMap::new(),
        };
        for node in doc.root_element().children().filter(|n| n.is_element()) {
            let name = node.attribute("name").unwrap_or("").to_string();
            let line = doc.text_pos_at(node.range().start).row;
            match node.tag_name().name() {
                "link" => {
                    f.link_line.insert(name.clone(), line);
                    if node.children().any(|c| c.has_tag_name("inertial")) {
                        f.links_with_inertial.insert(name);
                    }
                }
                "joint" => {
                    f.joint_line.insert(name.clone(), line);
                    if let Some(limit) = node.children().find(|c| c.has_tag_name("limit")) {
                        f.joints_with_limit.insert(name.clone());
                        let attrs = limit.attributes().map(|a| a.name().to_string()).collect();
                        f.limit_attrs.insert(name.clone(), attrs);
                    }
                    if node.children().any(|c| c.has_tag_name("axis")) {
                        f.joints_with_axis.insert(name);
                    }
                }
                _ => {}
            }
        }
        f
    }
}

struct Builder<'a> {
    file: PathBuf,
    dir: PathBuf,
    facts: XmlFacts,
    options: &'a LoadOptions,
    packages: PackagePaths,
}

impl Builder<'_> {
    fn invalid(&self, element: String, message: impl Into<String>) -> RobotError {
        RobotError::Invalid {
            file: self.file.clone(),
            element,
            message: message.into(),
        }
    }

    fn link_el(&self, name: &str) -> String {
        match self.facts.link_line.get(name) {
            Some(l) => format!("line {l}: link '{name}'"),
            None => format!("link '{name}'"),
        }
    }

    fn joint_el(&self, name: &str) -> String {
        match self.facts.joint_line.get(name) {
            Some(l) => format!("line {l}: joint '{name}'"),
            None => format!("joint '{name}'"),
        }
    }

    fn finite(&self, el: &str, what: &str, values: &[f64]) -> Result<(), RobotError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.invalid(
                el.to_string(),
                format!("{what} must be finite numbers, got {values:?}"),
            ))
        }
    }

    fn pose(&self, el: &str, what: &str, p: &urdf_rs::Pose) -> Result<Isometry3<f64>, RobotError> {
        self.finite(el, &format!("{what} xyz"), &p.xyz.0)?;
        self.finite(el, &format!("{what} rpy"), &p.rpy.0)?;
        Ok(Isometry3::from_parts(
            Translation3::new(p.xyz.0[0], p.xyz.0[1], p.xyz.0[2]),
            rpy_to_rotation(p.rpy.0),
        ))
    }

    fn build(&self, robot: &urdf_rs::Robot) -> Result<RobotDescription, RobotError> {
        if robot.links.is_empty() {
            return Err(self.invalid("robot".into(), "has no <link>"));
        }
        let mut index = HashMap::new();
        for (i, l) in robot.links.iter().enumerate() {
            if index.insert(l.name.clone(), i).is_some() {
                return Err(self.invalid(self.link_el(&l.name), "link name used twice"));
            }
        }
        let mut links: Vec<Link> = robot
            .links
            .iter()
            .map(|l| self.link(l))
            .collect::<Result<_, _>>()?;

        let mut joints = Vec::with_capacity(robot.joints.len());
        let mut names = HashSet::new();
        for (ji, j) in robot.joints.iter().enumerate() {
            let el = self.joint_el(&j.name);
            if !names.insert(j.name.clone()) {
                return Err(self.invalid(el, "joint name used twice"));
            }
            let parent = *index.get(&j.parent.link).ok_or_else(|| {
                self.invalid(
                    el.clone(),
                    format!("parent link '{}' does not exist", j.parent.link),
                )
            })?;
            let child = *index.get(&j.child.link).ok_or_else(|| {
                self.invalid(
                    el.clone(),
                    format!("child link '{}' does not exist", j.child.link),
                )
            })?;
            if parent == child {
                return Err(self.invalid(el, "parent and child are the same link (a cycle)"));
            }
            if let Some(other) = links[child].parent_joint {
                return Err(self.invalid(
                    el,
                    format!(
                        "link '{}' is already the child of joint '{}': a link has one parent (a cycle or a second parent)",
                        j.child.link, robot.joints[other].name
                    ),
                ));
            }
            links[child].parent_joint = Some(ji);
            links[parent].child_joints.push(ji);
            joints.push(self.joint(j, &el, parent, child)?);
        }

        let roots: Vec<usize> = (0..links.len())
            .filter(|&i| links[i].parent_joint.is_none())
            .collect();
        let root = match roots.as_slice() {
            [r] => *r,
            [] => return Err(self.invalid("robot".into(), "no root link: the joints form a cycle")),
            many => {
                let names: Vec<&str> = many.iter().map(|&i| links[i].name.as_str()).collect();
                return Err(self.invalid(
                    "robot".into(),
                    format!(
                        "several root links (links that are no joint's child): {}",
                        names.join(", ")
                    ),
                ));
            }
        };
        // Every link must be reachable from the root; otherwise some links form a cycle.
        let desc = RobotDescription {
            name: robot.name.clone(),
            source: self.file.clone(),
            links,
            joints,
            root,
        };
        let reached = desc.joints_topological().len();
        if reached != desc.joints.len() {
            return Err(self.invalid(
                "robot".into(),
                "the joints form a cycle (some links are not reachable from the root)",
            ));
        }
        self.check_inertials(desc)
    }

    fn link(&self, l: &urdf_rs::Link) -> Result<Link, RobotError> {
        let el = self.link_el(&l.name);
        let inertial = if self.facts.links_with_inertial.contains(&l.name) {
            let i = &l.inertial;
            let origin = self.pose(&el, "inertial origin", &i.origin)?;
            let t = &i.inertia;
            self.finite(&el, "inertial mass", &[i.mass.value])?;
            self.finite(&el, "inertia", &[t.ixx, t.ixy, t.ixz, t.iyy, t.iyz, t.izz])?;
            let inertia = Matrix3::new(
                t.ixx, t.ixy, t.ixz, t.ixy, t.iyy, t.iyz, t.ixz, t.iyz, t.izz,
            );
            Some(Inertial {
                mass: i.mass.value,
                origin,
                inertia,
            })
        } else {
            None
        };
        let shapes = |list: Vec<(&urdf_rs::Pose, &urdf_rs::Geometry)>, what: &str| {
            list.into_iter()
                .map(|(o, g)| {
                    Ok(Shape {
                        origin: self.pose(&el, &format!("{what} origin"), o)?,
                        geometry: self.geometry(&el, what, g)?,
                    })
                })
                .collect::<Result<Vec<_>, RobotError>>()
        };
        Ok(Link {
            name: l.name.clone(),
            inertial,
            collisions: shapes(
                l.collision
                    .iter()
                    .map(|c| (&c.origin, &c.geometry))
                    .collect(),
                "collision",
            )?,
            visuals: shapes(
                l.visual.iter().map(|v| (&v.origin, &v.geometry)).collect(),
                "visual",
            )?,
            parent_joint: None,
            child_joints: Vec::new(),
        })
    }

    fn geometry(
        &self,
        el: &str,
        what: &str,
        g: &urdf_rs::Geometry,
    ) -> Result<Geometry, RobotError> {
        let positive = |name: &str, values: &[f64]| -> Result<(), RobotError> {
            if values.iter().all(|v| v.is_finite() && *v > 0.0) {
                Ok(())
            } else {
                Err(self.invalid(
                    el.to_string(),
                    format!("{what} {name} must be positive finite numbers, got {values:?}"),
                ))
            }
        };
        Ok(match g {
            urdf_rs::Geometry::Box { size } => {
                positive("box size", &size.0)?;
                Geometry::Box {
                    size: Vector3::from(size.0),
                }
            }
            urdf_rs::Geometry::Cylinder { radius, length } => {
                positive("cylinder radius and length", &[*radius, *length])?;
                Geometry::Cylinder {
                    radius: *radius,
                    length: *length,
                }
            }
            urdf_rs::Geometry::Capsule { radius, length } => {
                positive("capsule radius and length", &[*radius, *length])?;
                Geometry::Capsule {
                    radius: *radius,
                    length: *length,
                }
            }
            urdf_rs::Geometry::Sphere { radius } => {
                positive("sphere radius", &[*radius])?;
                Geometry::Sphere { radius: *radius }
            }
            urdf_rs::Geometry::Mesh { filename, scale } => {
                let scale = scale.as_ref().map(|s| s.0).unwrap_or([1.0; 3]);
                positive("mesh scale", &scale)?;
                // A missing file is no error here: only what uses the mesh needs it.
                Geometry::Mesh {
                    uri: filename.clone(),
                    path: resolve_uri(filename, &self.dir, &self.packages),
                    scale: Vector3::from(scale),
                }
            }
        })
    }

    fn joint(
        &self,
        j: &urdf_rs::Joint,
        el: &str,
        parent: usize,
        child: usize,
    ) -> Result<Joint, RobotError> {
        let kind = match j.joint_type {
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            urdf_rs::JointType::Fixed => JointKind::Fixed,
            urdf_rs::JointType::Floating => JointKind::Floating,
            urdf_rs::JointType::Planar => JointKind::Planar,
            urdf_rs::JointType::Spherical => {
                return Err(self.invalid(
                    el.to_string(),
                    "type 'spherical' is not supported (not part of URDF 1.0)",
                ))
            }
        };
        let origin = self.pose(el, "origin", &j.origin)?;
        let axis_v = Vector3::from(j.axis.xyz.0);
        self.finite(el, "axis", &j.axis.xyz.0)?;
        let needs_axis = matches!(
            kind,
            JointKind::Revolute | JointKind::Continuous | JointKind::Prismatic | JointKind::Planar
        );
        if needs_axis && axis_v.norm() < 1e-12 {
            return Err(self.invalid(el.to_string(), "axis is zero"));
        }
        let axis = Unit::new_normalize(if axis_v.norm() < 1e-12 {
            Vector3::x()
        } else {
            axis_v
        });
        if needs_axis && !self.facts.joints_with_axis.contains(&j.name) {
            // URDF's default axis is x; accepted, as the spec says.
        }
        let mut limits = JointLimits::default();
        if self.facts.joints_with_limit.contains(&j.name) {
            let attrs = &self.facts.limit_attrs[&j.name];
            let l = &j.limit;
            let has = |a: &str| attrs.contains(a);
            self.finite(
                el,
                "limit",
                &[
                    if has("lower") { l.lower } else { 0.0 },
                    if has("upper") { l.upper } else { 0.0 },
                    if has("effort") { l.effort } else { 0.0 },
                    if has("velocity") { l.velocity } else { 0.0 },
                ],
            )?;
            if kind != JointKind::Continuous {
                limits.lower = has("lower").then_some(l.lower);
                limits.upper = has("upper").then_some(l.upper);
            }
            limits.effort = (has("effort") && l.effort > 0.0).then_some(l.effort);
            limits.velocity = (has("velocity") && l.velocity > 0.0).then_some(l.velocity);
            if has("effort") && l.effort < 0.0 {
                return Err(self.invalid(
                    el.to_string(),
                    format!("limit effort must not be negative, got {}", l.effort),
                ));
            }
            if has("velocity") && l.velocity < 0.0 {
                return Err(self.invalid(
                    el.to_string(),
                    format!("limit velocity must not be negative, got {}", l.velocity),
                ));
            }
            if let (Some(lo), Some(hi)) = (limits.lower, limits.upper) {
                if lo > hi {
                    return Err(self.invalid(
                        el.to_string(),
                        format!("limit lower ({lo}) is greater than upper ({hi})"),
                    ));
                }
            }
        } else if matches!(kind, JointKind::Revolute | JointKind::Prismatic) {
            // URDF requires <limit> here; accepted without bounds, since many hand-written files omit it.
        }
        let (damping, friction) = match &j.dynamics {
            Some(d) => {
                self.finite(el, "dynamics", &[d.damping, d.friction])?;
                if d.damping < 0.0 || d.friction < 0.0 {
                    return Err(self.invalid(
                        el.to_string(),
                        format!(
                            "dynamics damping and friction must not be negative, got {} and {}",
                            d.damping, d.friction
                        ),
                    ));
                }
                (d.damping, d.friction)
            }
            None => (0.0, 0.0),
        };
        if let Some(m) = &j.mimic {
            return Err(self.invalid(
                el.to_string(),
                format!(
                    "<mimic joint=\"{}\"> is not supported: the model gives every moving joint its \
                     own coordinate and the plant's rapier joints cannot couple two joints, so the \
                     mimic would move freely; make it a fixed joint, or give it its own <limit \
                     effort> and drive it",
                    m.joint
                ),
            ));
        }
        Ok(Joint {
            name: j.name.clone(),
            kind,
            parent,
            child,
            origin,
            axis,
            limits,
            damping,
            friction,
        })
    }

    /// Mass properties: positive mass and a physical inertia on every link that moves; a link
    /// without inertial only where it is a frame fixed to its parent (or a default is set).
    fn check_inertials(&self, mut d: RobotDescription) -> Result<RobotDescription, RobotError> {
        for li in 0..d.links.len() {
            let fixed_to_parent = d.links[li]
                .parent_joint
                .is_some_and(|j| d.joints[j].kind == JointKind::Fixed);
            let el = self.link_el(&d.links[li].name);
            let frame_like = fixed_to_parent || li == d.root;
            match &d.links[li].inertial {
                None if frame_like => {} // a frame, or a root the world may fix
                None => match &self.options.default_inertial {
                    Some(def) => d.links[li].inertial = Some(def.clone()),
                    None => {
                        return Err(self.invalid(
                            el,
                            "has no <inertial> but is not fixed to a parent (only pure frames may omit it; set robot.default_inertial in the world file to allow it)",
                        ))
                    }
                },
                Some(i) => {
                    let massless = i.mass == 0.0 && i.inertia.iter().all(|v| *v == 0.0);
                    if massless && frame_like {
                        // A vendor's dummy link: a frame merged into its parent (or the root's body).
                        d.links[li].inertial = None;
                        continue;
                    }
                    if massless {
                        let joint = &d.joints[d.links[li].parent_joint.unwrap_or_default()].name;
                        return Err(self.invalid(el, format!("has zero mass and inertia but moves (joint '{joint}' is not fixed): a massless link is accepted only as a frame fixed to its parent; give it mass properties or make the joint fixed")));
                    }
                    if i.mass <= 0.0 {
                        return Err(self.invalid(el, format!("mass must be positive on a link with mass properties, got {}", i.mass)));
                    }
                    check_inertia(&i.inertia).map_err(|e| self.invalid(el.clone(), e.to_string()))?;
                }
            }
        }
        Ok(d)
    }
}

/// An inertia tensor that is not physical.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InertiaError {
    /// A principal moment is not positive.
    #[error("inertia tensor is not positive definite (principal moments {:.6e}, {:.6e}, {:.6e})", .0[0], .0[1], .0[2])]
    NotPositiveDefinite([f64; 3]),
    /// A principal moment exceeds the sum of the other two.
    #[error("inertia tensor breaks the triangle inequality (principal moments {:.6e}, {:.6e}, {:.6e})", .0[0], .0[1], .0[2])]
    Triangle([f64; 3]),
}

/// An inertia tensor must be symmetric positive definite with principal moments that satisfy
/// the triangle inequality (each at most the sum of the other two).
pub fn check_inertia(i: &Matrix3<f64>) -> Result<(), InertiaError> {
    let bound = mpc_controllers::solve::eigen::MAX_EIGEN_ITERATIONS;
    let Some(eig) = nalgebra::SymmetricEigen::try_new(*i, f64::EPSILON, bound) else {
        return Err(InertiaError::NotPositiveDefinite([f64::NAN; 3]));
    };
    let (a, b, c) = (eig.eigenvalues[0], eig.eigenvalues[1], eig.eigenvalues[2]);
    let scale = a.abs().max(b.abs()).max(c.abs()).max(f64::MIN_POSITIVE);
    // Written to be true for NaN moments too.
    if !(a.min(b).min(c) > 1e-12 * scale && a.min(b).min(c) > 0.0) {
        return Err(InertiaError::NotPositiveDefinite([a, b, c]));
    }
    let tol = 1e-9 * scale;
    if a > b + c + tol || b > a + c + tol || c > a + b + tol {
        return Err(InertiaError::Triangle([a, b, c]));
    }
    Ok(())
}

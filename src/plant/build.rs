//! Building the rapier world from a description: links welded into bodies, colliders, one
//! impulse joint per moving joint.

use super::convert::*;
use super::friction::{Freedom, Friction};
use super::{Body, InitialState, Plant, PlantConfig, PlantError, PlantJoint};
use crate::robot::{Geometry, JointKind, RobotDescription, RootJoint};
use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use rapier3d_f64::prelude::*;

/// Rotation taking the x axis to `axis` (both unit).
fn x_to(axis: &Unit<Vector3<f64>>) -> UnitQuaternion<f64> {
    UnitQuaternion::rotation_between(&Vector3::x(), axis).unwrap_or_else(|| {
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI)
    })
}

const ROBOT_GROUP: Group = Group::GROUP_1;
const GROUND_GROUP: Group = Group::GROUP_2;

/// Where each link sits: `(body index, link frame in the body frame)`, and the link whose frame
/// is each body's frame. A fixed joint welds its child to the parent's body.
type Links = Vec<(usize, Isometry3<f64>)>;

fn group_links(desc: &RobotDescription) -> (Links, Vec<usize>) {
    let mut links = vec![(usize::MAX, Isometry3::identity()); desc.links.len()];
    let mut primary = vec![desc.root];
    links[desc.root] = (0, Isometry3::identity());
    for j in desc.joints_topological() {
        let jt = &desc.joints[j];
        let (pb, pin) = links[jt.parent];
        if jt.kind == JointKind::Fixed {
            links[jt.child] = (pb, pin * jt.origin);
        } else {
            links[jt.child] = (primary.len(), Isometry3::identity());
            primary.push(jt.child);
        }
    }
    (links, primary)
}

/// One rapier body per group of welded links, with the group's merged mass properties.
fn insert_bodies(
    world: &mut PhysicsWorld,
    desc: &RobotDescription,
    cfg: &PlantConfig,
    links: &Links,
    primary: &[usize],
) -> Result<Vec<Body>, PlantError> {
    let mut bodies = Vec::with_capacity(primary.len());
    for (bi, &plink) in primary.iter().enumerate() {
        let (mass, local_com, inertia) = merged_inertia(desc, links, bi);
        let is_root = bi == 0;
        let fixed = is_root && cfg.root == RootJoint::Fixed;
        if !fixed && mass <= 0.0 {
            return Err(PlantError::Link {
                file: desc.source.display().to_string(),
                link: desc.links[plink].name.clone(),
                message: "moves but has no mass (give it an <inertial>)".into(),
            });
        }
        let mut builder = if fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        builder = builder.can_sleep(false);
        if is_root && cfg.root == RootJoint::Planar {
            builder = builder.locked_axes(
                LockedAxes::TRANSLATION_LOCKED_Z
                    | LockedAxes::ROTATION_LOCKED_X
                    | LockedAxes::ROTATION_LOCKED_Y,
            );
        }
        if mass > 0.0 {
            builder = builder.additional_mass_properties(MassProperties::with_inertia_matrix(
                vec(&local_com),
                mass,
                mat(&inertia),
            ));
        }
        let handle = world.insert_body(builder);
        bodies.push(Body {
            handle,
            local_com,
            mass,
            inertia,
        });
    }
    Ok(bodies)
}

/// Colliders: density 0 (mass comes from the URDF inertials), robot links never collide with
/// each other, only with the ground; without a ground there is nothing to collide with, so none
/// are built (it also spares the engine's collision detection).
fn insert_colliders(
    world: &mut PhysicsWorld,
    desc: &RobotDescription,
    cfg: &PlantConfig,
    links: &Links,
    bodies: &[Body],
) -> Result<(), PlantError> {
    let Some(g) = cfg.ground else {
        return Ok(());
    };
    if cfg.root != RootJoint::Fixed {
        wheels_collide(desc)?;
    }
    for (li, link) in desc.links.iter().enumerate() {
        let (bi, in_body) = links[li];
        for shape in &link.collisions {
            let builder = collider_for(&shape.geometry).map_err(|e| PlantError::Link {
                file: desc.source.display().to_string(),
                link: link.name.clone(),
                message: e.to_string(),
            })?;
            let local = in_body * shape.origin;
            let collider = builder
                .position(pose(&local) * pose(&geometry_frame(&shape.geometry)))
                .density(0.0)
                .friction(g.friction)
                .collision_groups(InteractionGroups::new(
                    ROBOT_GROUP,
                    GROUND_GROUP,
                    InteractionTestMode::And,
                ));
            world.insert_collider(collider, Some(bodies[bi].handle));
        }
    }
    let ground =
        world.insert_body(RigidBodyBuilder::fixed().translation(Vector::new(0.0, 0.0, g.height)));
    world.insert_collider(
        ColliderBuilder::halfspace(rapier3d_f64::na::Unit::new_unchecked(Vector::Z))
            .friction(g.friction)
            .collision_groups(InteractionGroups::new(
                GROUND_GROUP,
                ROBOT_GROUP,
                InteractionTestMode::And,
            )),
        Some(ground),
    );
    Ok(())
}

/// On a mobile robot (free root) with a ground, what a continuous joint turns is a wheel (or a
/// caster carrying one) the robot stands on: a subtree without any collision geometry would sink
/// through the ground unnoticed.
fn wheels_collide(desc: &RobotDescription) -> Result<(), PlantError> {
    fn collides(desc: &RobotDescription, link: usize) -> bool {
        !desc.links[link].collisions.is_empty()
            || desc
                .joints
                .iter()
                .any(|j| j.parent == link && collides(desc, j.child))
    }
    let bare = desc
        .joints
        .iter()
        .find(|j| j.kind == JointKind::Continuous && !collides(desc, j.child));
    match bare {
        Some(j) => Err(PlantError::Link {
            file: desc.source.display().to_string(),
            link: desc.links[j.child].name.clone(),
            message: format!(
                "the wheel on continuous joint '{}' has no <collision> (nor any link it carries): on a free-root robot with [physics.ground] a wheel needs collision geometry to stand on the ground",
                j.name
            ),
        }),
        None => Ok(()),
    }
}

/// One impulse joint per moving URDF joint (its x axis along the joint axis, limits where the
/// URDF gives them, contacts between the two bodies off); returns the plant's joints and each
/// one's Coulomb friction value.
fn insert_joints(
    world: &mut PhysicsWorld,
    desc: &RobotDescription,
    cfg: &PlantConfig,
    links: &Links,
    bodies: &[Body],
) -> (Vec<PlantJoint>, Vec<f64>) {
    let mut joints = Vec::new();
    let mut friction_values = Vec::new();
    for j in desc.moving_joints() {
        let jt = &desc.joints[j];
        let (pb, pin) = links[jt.parent];
        let cb = links[jt.child].0;
        let rb = x_to(&jt.axis);
        let frame1 = pin * jt.origin * Isometry3::from_parts(Translation3::identity(), rb);
        let frame2 = Isometry3::from_parts(Translation3::identity(), rb);
        let (mask, axis) = match jt.kind {
            JointKind::Prismatic => (JointAxesMask::LOCKED_PRISMATIC_AXES, JointAxis::LinX),
            _ => (JointAxesMask::LOCKED_REVOLUTE_AXES, JointAxis::AngX),
        };
        let mut gj = GenericJointBuilder::new(mask)
            .local_frame1(pose(&frame1))
            .local_frame2(pose(&frame2))
            .contacts_enabled(false)
            .softness(SpringCoefficients::new(
                cfg.solver.joint_frequency,
                cfg.solver.joint_damping_ratio,
            ));
        if let (Some(lo), Some(hi)) = (jt.limits.lower, jt.limits.upper) {
            if jt.kind != JointKind::Continuous {
                gj = gj.limits(axis, [lo, hi]);
            }
        }
        world.insert_impulse_joint(bodies[pb].handle, bodies[cb].handle, gj.build());
        joints.push(PlantJoint {
            name: jt.name.clone(),
            kind: jt.kind,
            parent_body: pb,
            child_body: cb,
            frame1,
            frame2,
            effort_limit: jt.limits.effort.unwrap_or(f64::INFINITY),
            damping: jt.damping,
            q: 0.0,
        });
        friction_values.push(if jt.friction.is_finite() {
            jt.friction.max(0.0)
        } else {
            0.0
        });
    }
    (joints, friction_values)
}

impl Plant {
    /// Builds the rapier world and sets the initial state.
    pub fn new(
        desc: &RobotDescription,
        cfg: &PlantConfig,
        init: &InitialState,
    ) -> Result<Plant, PlantError> {
        if !(cfg.dt.is_finite() && cfg.dt > 0.0) {
            return Err(PlantError::Config(format!(
                "physics dt must be positive, got {}",
                cfg.dt
            )));
        }
        let (links, primary) = group_links(desc);
        let mut world = PhysicsWorld::new();
        world.gravity = vec(&cfg.gravity);
        world.integration_parameters.dt = cfg.dt;
        let ip = &mut world.integration_parameters;
        ip.num_solver_iterations = cfg.solver_iterations.max(1);
        ip.num_internal_pgs_iterations = cfg.solver.pgs_iterations.max(1);
        ip.num_internal_stabilization_iterations = cfg.solver.stabilization_iterations;
        ip.warmstart_joints = cfg.solver.warmstart_joints;
        let bodies = insert_bodies(&mut world, desc, cfg, &links, &primary)?;
        insert_colliders(&mut world, desc, cfg, &links, &bodies)?;
        let (joints, friction_values) = insert_joints(&mut world, desc, cfg, &links, &bodies);
        let actuated_ids = desc.actuated_joints();
        let actuated = desc
            .moving_joints()
            .iter()
            .enumerate()
            .filter(|(_, j)| actuated_ids.contains(j))
            .map(|(k, _)| k)
            .collect();
        let mut parent = vec![None; bodies.len()];
        for (k, j) in joints.iter().enumerate() {
            parent[j.child_body] = Some((k, j.parent_body));
        }
        let freedom: Vec<Freedom> = (0..bodies.len())
            .map(|b| match (b, cfg.root) {
                (0, RootJoint::Fixed) => Freedom::Fixed,
                (0, RootJoint::Planar) => Freedom::Planar,
                _ => Freedom::Free,
            })
            .collect();
        let friction = Friction::new(&parent, &freedom, &friction_values);
        let mut plant = Plant {
            world,
            desc: desc.clone(),
            root: cfg.root,
            bodies,
            links,
            joints,
            actuated,
            time: 0.0,
            warnings: Vec::new(),
            friction,
            motors: vec![None; actuated_ids.len()],
            yaw: 0.0,
            non_finite: None,
        };
        plant.set_state(init)?;
        Ok(plant)
    }
}

/// Mass, centre of mass (body frame) and inertia about it (body axes) of body `bi`.
fn merged_inertia(
    desc: &RobotDescription,
    links: &[(usize, Isometry3<f64>)],
    bi: usize,
) -> (f64, Vector3<f64>, Matrix3<f64>) {
    let parts: Vec<(f64, Vector3<f64>, Matrix3<f64>)> = desc
        .links
        .iter()
        .zip(links)
        .filter(|(_, (b, _))| *b == bi)
        .filter_map(|(l, (_, in_body))| {
            l.inertial.as_ref().map(|i| {
                let frame = in_body * i.origin;
                let r = frame.rotation.to_rotation_matrix();
                (
                    i.mass,
                    frame.translation.vector,
                    r.matrix() * i.inertia * r.matrix().transpose(),
                )
            })
        })
        .collect();
    let mass: f64 = parts.iter().map(|p| p.0).sum();
    if mass <= 0.0 {
        return (0.0, Vector3::zeros(), Matrix3::zeros());
    }
    let com = parts.iter().map(|p| p.0 * p.1).sum::<Vector3<f64>>() / mass;
    let inertia = parts
        .iter()
        .map(|(m, c, i)| {
            let d = c - com;
            i + *m * (Matrix3::identity() * d.norm_squared() - d * d.transpose())
        })
        .sum();
    (mass, com, inertia)
}

/// Rapier shapes are along y (cylinder); URDF's along z: the extra rotation per geometry.
fn geometry_frame(g: &Geometry) -> Isometry3<f64> {
    match g {
        Geometry::Cylinder { .. } => {
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2)
        }
        _ => Isometry3::identity(),
    }
}

/// A collision mesh the plant cannot use.
#[derive(Debug, thiserror::Error)]
enum MeshError {
    #[error("mesh '{}': {message}", path.display())]
    Load {
        path: std::path::PathBuf,
        message: String,
    },
    #[error("mesh '{}': no convex hull (fewer than 4 points, or flat)", path.display())]
    NoHull { path: std::path::PathBuf },
    #[error("collision {0}; a plant with a ground collides every collision shape, so the mesh is needed (or remove [physics.ground])")]
    Missing(crate::robot::Unresolved),
}

fn collider_for(g: &Geometry) -> Result<ColliderBuilder, MeshError> {
    Ok(match g {
        Geometry::Box { size } => ColliderBuilder::cuboid(size.x / 2.0, size.y / 2.0, size.z / 2.0),
        Geometry::Cylinder { radius, length } => ColliderBuilder::cylinder(length / 2.0, *radius),
        Geometry::Capsule { radius, length } => ColliderBuilder::capsule_z(length / 2.0, *radius),
        Geometry::Sphere { radius } => ColliderBuilder::ball(*radius),
        Geometry::Mesh { path, scale, .. } => {
            let path = path.as_ref().map_err(|u| MeshError::Missing(u.clone()))?;
            let scene = mesh_loader::Loader::default()
                .custom_reader(crate::bounded::read_mesh)
                .load(path)
                .map_err(|e| MeshError::Load {
                    path: path.to_path_buf(),
                    message: e.to_string(),
                })?;
            let points: Vec<Vector> = scene
                .meshes
                .iter()
                .flat_map(|m| m.vertices.iter())
                .map(|v| {
                    Vector::new(
                        v[0] as f64 * scale.x,
                        v[1] as f64 * scale.y,
                        v[2] as f64 * scale.z,
                    )
                })
                .collect();
            ColliderBuilder::convex_hull(&points).ok_or_else(|| MeshError::NoHull {
                path: path.to_path_buf(),
            })?
        }
    })
}

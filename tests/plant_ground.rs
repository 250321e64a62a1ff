//! Ground contact: a free block (a mesh collider, resolved through package://) dropped on the
//! ground half-space comes to rest on it; friction stops a sliding block as Coulomb predicts.

use mpc_testbed::plant::{Ground, InitialState, Plant, PlantConfig};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::robot::{load_urdf, Geometry, LoadOptions};
use nalgebra::{Isometry3, Vector3};
use std::path::Path;

fn block(ground: Ground, init: InitialState) -> Plant {
    let desc = load_urdf(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/mesh_box.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert!(matches!(
        desc.links[0].collisions[0].geometry,
        Geometry::Mesh { .. }
    ));
    let cfg = PlantConfig {
        root: RootJoint::Floating,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dt: 1e-3,
        solver_iterations: 8,
        solver: Default::default(),
        ground: Some(ground),
    };
    Plant::new(&desc, &cfg, &init).unwrap()
}

#[test]
fn a_dropped_mesh_block_rests_on_the_ground() {
    let init = InitialState {
        base_pose: Isometry3::translation(0.0, 0.0, 0.3),
        ..InitialState::zero(0)
    };
    let mut p = block(
        Ground {
            height: 0.0,
            friction: 0.8,
        },
        init,
    );
    for _ in 0..2000 {
        p.step(&[], &[]);
    }
    let z = p.link_pose(0).translation.z;
    let (v, w) = p.link_twist(0);
    println!(
        "rest height {z:.5} m (half thickness 0.05), speed {:.2e}",
        v.norm()
    );
    assert!((z - 0.05).abs() < 5e-3, "{z}");
    assert!(v.norm() < 1e-3 && w.norm() < 1e-2);
}

#[test]
fn coulomb_friction_stops_a_sliding_block_where_it_should() {
    // v0 = 1 m/s along x, mu = 0.5: it stops after v0^2 / (2 mu g) = 0.102 m.
    let init = InitialState {
        base_pose: Isometry3::translation(0.0, 0.0, 0.05),
        base_linear_velocity: Vector3::new(1.0, 0.0, 0.0),
        ..InitialState::zero(0)
    };
    let mut p = block(
        Ground {
            height: 0.0,
            friction: 0.5,
        },
        init,
    );
    for _ in 0..1000 {
        p.step(&[], &[]);
    }
    let x = p.link_pose(0).translation.x;
    let expect = 1.0 / (2.0 * 0.5 * 9.81);
    println!("slid {x:.4} m, Coulomb predicts {expect:.4} m");
    assert!((x - expect).abs() < 0.1 * expect, "{x} vs {expect}");
    assert!(p.link_twist(0).0.norm() < 1e-3);
}

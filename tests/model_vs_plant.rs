//! The model (no mismatch) against the rapier plant on satellite_open_loop: free-floating planar
//! satellite, zero gravity, tau1 = 2 sin(pi t), tau2 = cos(2 pi t) held over 10 ms for 4 s from
//! rest. The model's RK4 (1 ms substeps) is accurate to about 1e-10 here, so the difference is the
//! plant's first-order time-stepping error: it must shrink with the physics dt.

mod model_util;

use model_util::*;
use mpc_testbed::model::*;
use mpc_testbed::plant::{InitialState, Plant, PlantConfig};
use mpc_testbed::robot::RootJoint;
use nalgebra::{DVector, Vector3};
use std::f64::consts::PI;

fn torques(t: f64) -> [f64; 2] {
    [2.0 * (PI * t).sin(), (2.0 * PI * t).cos()]
}

/// Final (base x, base y, base yaw, joint1, joint2) of the plant at physics step `dt`.
fn plant_final(dt: f64) -> [f64; 5] {
    let desc = robot("planar_satellite.urdf");
    let cfg = PlantConfig {
        root: RootJoint::Floating,
        gravity: Vector3::zeros(),
        dt,
        solver_iterations: 4,
        solver: Default::default(),
        ground: None,
    };
    let mut plant = Plant::new(&desc, &cfg, &InitialState::zero(2)).unwrap();
    let substeps = (0.01 / dt).round() as usize;
    for k in 0..400 {
        let u = torques(k as f64 * 0.01);
        for _ in 0..substeps {
            plant.step(&u, &[]);
        }
    }
    let pose = plant.link_pose(desc.root);
    let q = plant.q();
    let (_, _, yaw) = pose.rotation.euler_angles();
    [pose.translation.x, pose.translation.y, yaw, q[0], q[1]]
}

fn model_final() -> [f64; 5] {
    let rb = RigidBodyModel::new(
        model("planar_satellite.urdf", RootJoint::Planar).with_gravity(Vector3::zeros()),
    )
    .with_step(StepSettings {
        integrator: Integrator::Rk4,
        substeps: 10,
    })
    .unwrap();
    let mut x = DVector::zeros(10);
    for k in 0..400 {
        x = rb
            .try_step(x.as_slice(), &torques(k as f64 * 0.01), 0.01)
            .unwrap();
    }
    [x[0], x[1], x[2], x[3], x[4]]
}

fn errors(p: &[f64; 5], m: &[f64; 5]) -> (f64, f64) {
    let base = ((p[0] - m[0]).powi(2) + (p[1] - m[1]).powi(2)).sqrt();
    let wrap = |a: f64| a.sin().atan2(a.cos());
    let joints = [wrap(p[2] - m[2]), wrap(p[3] - m[3]), wrap(p[4] - m[4])]
        .iter()
        .fold(0.0f64, |a, e| a.max(e.abs()));
    (base, joints)
}

#[test]
fn model_and_plant_agree_within_the_plants_dt_error() {
    let m = model_final();
    let coarse = errors(&plant_final(1e-3), &m);
    let fine = errors(&plant_final(2.5e-4), &m);
    println!(
        "plant dt 1e-3:   base position error {:.2e} m, max angle error (yaw, joints) {:.2e} rad",
        coarse.0, coarse.1
    );
    println!(
        "plant dt 2.5e-4: base position error {:.2e} m, max angle error (yaw, joints) {:.2e} rad",
        fine.0, fine.1
    );
    // the fidelity bounds for the plant's default dt, against an accurate integration
    assert!(
        fine.0 < 1e-3 && fine.1 < 5e-3,
        "model vs plant at dt 2.5e-4: {fine:?}"
    );
    // first order: 4x smaller dt, clearly smaller error
    assert!(
        fine.1 < 0.5 * coarse.1,
        "plant error does not shrink with dt: {coarse:?} -> {fine:?}"
    );
}

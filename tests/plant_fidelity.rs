//! The rapier plant against an independent integration of the same rigid-body equations: the
//! controller-side model (RNEA/ABA, its own code) integrated by RK4 at dt = 1e-4 on
//! satellite_open_loop (efforts held over 10 ms periods, 4 s, from rest, zero gravity).

use mpc_testbed::model::{Model, RigidBodyModel, RootJoint, StepSettings};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, SolverOptions};
use mpc_testbed::robot::{load_urdf, LoadOptions};
use nalgebra::{DVector, Vector3};
use std::f64::consts::PI;
use std::path::Path;

fn torques(t: f64) -> [f64; 2] {
    [2.0 * (PI * t).sin(), (2.0 * PI * t).cos()]
}

/// (final joint angles, final base x, y, yaw) of the plant at physics step `dt`.
fn plant_final(dt: f64, iterations: usize, solver: SolverOptions) -> ([f64; 2], [f64; 3]) {
    let desc = load_urdf(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    let cfg = PlantConfig {
        root: RootJoint::Floating,
        gravity: Vector3::zeros(),
        dt,
        solver_iterations: iterations,
        solver,
        ground: None,
    };
    let mut plant = Plant::new(&desc, &cfg, &InitialState::zero(2)).unwrap();
    let sub = (0.01 / dt).round() as usize;
    for k in 0..400 {
        let u = torques(k as f64 * 0.01);
        for _ in 0..sub {
            plant.step(&u, &[]);
        }
    }
    let q = plant.q();
    let base = plant.link_pose(desc.root);
    (
        [q[0], q[1]],
        [
            base.translation.x,
            base.translation.y,
            base.rotation.euler_angles().2,
        ],
    )
}

/// The same from the model's RK4 (planar root: q = [x, y, yaw, q1, q2]).
fn reference_final() -> ([f64; 2], [f64; 3]) {
    let desc = load_urdf(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    let model = Model::new(&desc, RootJoint::Planar)
        .unwrap()
        .with_gravity(Vector3::zeros());
    let m = RigidBodyModel::new(model)
        .with_step(StepSettings {
            substeps: 100,
            ..Default::default()
        })
        .unwrap();
    let mut x = DVector::<f64>::zeros(10);
    for k in 0..400 {
        let u = torques(k as f64 * 0.01);
        x = m.try_step(x.as_slice(), &u, 0.01).unwrap();
    }
    ([x[3], x[4]], [x[0], x[1], x[2]])
}

#[test]
fn plant_agrees_with_rk4_of_the_rigid_body_equations() {
    let (qr, br) = reference_final();
    println!("reference: q = {qr:?}, base = {br:?}");
    let off = |(q, b): ([f64; 2], [f64; 3])| {
        let dq = (q[0] - qr[0]).abs().max((q[1] - qr[1]).abs());
        let db = ((b[0] - br[0]).powi(2) + (b[1] - br[1]).powi(2)).sqrt();
        let d = b[2] - br[2];
        let dyaw = (d - 2.0 * PI * (d / (2.0 * PI)).round()).abs(); // the plant's yaw is wrapped
        (dq, db, dyaw)
    };
    // The world's own physics settings (the defaults) must meet the fidelity bound.
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/satellite_open_loop.toml");
    let s = mpc_testbed::world::Scenario::load(&world, mpc_testbed::world::NO_OVERRIDES).unwrap();
    let (dq, db, dyaw) = off(plant_final(
        s.plant.dt,
        s.plant.solver_iterations,
        s.plant.solver,
    ));
    println!(
        "world default (dt {:e}, {} iterations): joint angles off by {dq:.3e} rad, base position {db:.3e} m, yaw {dyaw:.3e} rad",
        s.plant.dt, s.plant.solver_iterations
    );
    assert!(dq < 1.1e-3, "joint angles off by {dq}");
    assert!(db < 1e-3, "base position off by {db}");
    assert!(dyaw < 5e-3, "base yaw off by {dyaw}");
    // rapier's own solver settings: first order in the effective step dt / iterations.
    let mut errors = Vec::new();
    for (dt, it) in [(1e-3, 4), (2.5e-4, 4), (1e-4, 4), (1e-4, 1)] {
        let (dq, db, dyaw) = off(plant_final(dt, it, SolverOptions::default()));
        println!("dt {dt:e}, {it} iterations: joint angles off by {dq:.3e} rad, base position {db:.3e} m, yaw {dyaw:.3e} rad");
        errors.push(dq);
    }
    let ratio = errors[0] / errors[2];
    assert!(
        (7.0..13.0).contains(&ratio),
        "10x smaller dt: error ratio {ratio}"
    );
    // dt 1e-4 with 1 iteration is the effective step of dt 4e-4 with 4: between the 1e-3 and 2.5e-4 runs.
    assert!(errors[3] < errors[0] && errors[3] > errors[1]);
}

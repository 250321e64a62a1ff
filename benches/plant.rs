//! One physics step of the rapier plant: at dt = 1e-4 with one rapier iteration; at dt = 1e-3
//! with rapier's own solver settings and 1 or 40 iterations (the fixed and per-substep parts of
//! a step); and at dt = 1e-3 under each `physics.preset` (cost per simulated time).

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, Preset, SolverOptions};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::robot::{load_urdf, LoadOptions};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::Path;

fn plant(urdf: &str, root: RootJoint, gravity: f64, q: Vec<f64>) -> Plant {
    plant_with(urdf, root, gravity, q, 1e-4, 1, SolverOptions::default())
}

fn plant_preset(urdf: &str, root: RootJoint, gravity: f64, q: Vec<f64>, p: Preset) -> Plant {
    let (iterations, solver) = p.settings(false);
    plant_with(urdf, root, gravity, q, 1e-3, iterations, solver)
}

fn plant_with(
    urdf: &str,
    root: RootJoint,
    gravity: f64,
    q: Vec<f64>,
    dt: f64,
    iterations: usize,
    solver: SolverOptions,
) -> Plant {
    let desc = load_urdf(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets")
            .join(urdf),
        &LoadOptions::default(),
    )
    .unwrap();
    let cfg = PlantConfig {
        root,
        gravity: Vector3::new(0.0, 0.0, gravity),
        dt,
        solver_iterations: iterations,
        solver,
        ground: None,
    };
    let n = q.len();
    Plant::new(
        &desc,
        &cfg,
        &InitialState {
            q,
            ..InitialState::zero(n)
        },
    )
    .unwrap()
}

fn physics_step(c: &mut Criterion) {
    let mut sat = plant(
        "planar_satellite.urdf",
        RootJoint::Floating,
        0.0,
        vec![0.3, -0.5],
    );
    c.bench_function("plant step: planar satellite, dt 1e-4, 1 iteration", |b| {
        b.iter(|| black_box(sat.step(black_box(&[0.5, -0.2]), &[])))
    });
    let mut cart = plant(
        "cart_pendulum.urdf",
        RootJoint::Fixed,
        -9.81,
        vec![0.0, 0.1],
    );
    c.bench_function("plant step: cart-pendulum, dt 1e-4, 1 iteration", |b| {
        b.iter(|| black_box(cart.step(black_box(&[0.1]), &[])))
    });
    let mut sat_default = plant_with(
        "planar_satellite.urdf",
        RootJoint::Floating,
        0.0,
        vec![0.3, -0.5],
        1e-3,
        40,
        SolverOptions::default(),
    );
    c.bench_function(
        "plant step: planar satellite, rapier solver, dt 1e-3, 40 iterations",
        |b| b.iter(|| black_box(sat_default.step(black_box(&[0.5, -0.2]), &[]))),
    );
    let mut sat_one = plant_with(
        "planar_satellite.urdf",
        RootJoint::Floating,
        0.0,
        vec![0.3, -0.5],
        1e-3,
        1,
        SolverOptions::default(),
    );
    c.bench_function(
        "plant step: planar satellite, rapier solver, dt 1e-3, 1 iteration",
        |b| b.iter(|| black_box(sat_one.step(black_box(&[0.5, -0.2]), &[]))),
    );
    let mut cart_default = plant_with(
        "cart_pendulum.urdf",
        RootJoint::Fixed,
        -9.81,
        vec![0.0, 0.1],
        1e-3,
        40,
        SolverOptions::default(),
    );
    c.bench_function(
        "plant step: cart-pendulum, rapier solver, dt 1e-3, 40 iterations",
        |b| b.iter(|| black_box(cart_default.step(black_box(&[0.1]), &[]))),
    );
    for preset in [Preset::Fast, Preset::Default, Preset::Fidelity] {
        let mut sat = plant_preset(
            "planar_satellite.urdf",
            RootJoint::Floating,
            0.0,
            vec![0.3, -0.5],
            preset,
        );
        c.bench_function(
            &format!("plant step: planar satellite, preset {preset:?}, dt 1e-3"),
            |b| b.iter(|| black_box(sat.step(black_box(&[0.5, -0.2]), &[]))),
        );
        let mut cart = plant_preset(
            "cart_pendulum.urdf",
            RootJoint::Fixed,
            -9.81,
            vec![0.0, 0.1],
            preset,
        );
        c.bench_function(
            &format!("plant step: cart-pendulum, preset {preset:?}, dt 1e-3"),
            |b| b.iter(|| black_box(cart.step(black_box(&[0.1]), &[]))),
        );
    }
    let mut sat_read = plant(
        "planar_satellite.urdf",
        RootJoint::Floating,
        0.0,
        vec![0.3, -0.5],
    );
    c.bench_function("plant read: q and v of the planar satellite", |b| {
        b.iter(|| black_box((sat_read.q(), sat_read.v())));
        sat_read.step(&[0.0, 0.0], &[]);
    });
}

criterion_group!(benches, physics_step);
criterion_main!(benches);

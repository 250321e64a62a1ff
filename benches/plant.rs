//! One physics step of the rapier plant (target: at most 10 us per step on the 2-core machine),
//! at dt = 1e-4 with one rapier iteration, and at the world default (dt = 1e-3, 40 iterations:
//! the same effective step as dt = 2.5e-5 with one) to compare cost per simulated time.

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::robot::{load_urdf, LoadOptions};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::Path;

fn plant(urdf: &str, root: RootJoint, gravity: f64, q: Vec<f64>) -> Plant {
    plant_with(urdf, root, gravity, q, 1e-4, 1)
}

fn plant_with(
    urdf: &str,
    root: RootJoint,
    gravity: f64,
    q: Vec<f64>,
    dt: f64,
    iterations: usize,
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
    );
    c.bench_function(
        "plant step: planar satellite, world default dt 1e-3, 40 iterations",
        |b| b.iter(|| black_box(sat_default.step(black_box(&[0.5, -0.2]), &[]))),
    );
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

//! One physics step of the rapier plant (target: at most 10 us per step on the 2-core machine).

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, RootMode};
use mpc_testbed::robot::{load_urdf, LoadOptions};
use nalgebra::Vector3;
use std::hint::black_box;
use std::path::Path;

fn plant(urdf: &str, root: RootMode, gravity: f64, q: Vec<f64>) -> Plant {
    let desc = load_urdf(&Path::new(env!("CARGO_MANIFEST_DIR")).join("assets").join(urdf), &LoadOptions::default()).unwrap();
    let cfg = PlantConfig { root, gravity: Vector3::new(0.0, 0.0, gravity), dt: 1e-4, solver_iterations: 4, ground: None };
    let n = q.len();
    Plant::new(&desc, &cfg, &InitialState { q, ..InitialState::zero(n) }).unwrap()
}

fn physics_step(c: &mut Criterion) {
    let mut sat = plant("planar_satellite.urdf", RootMode::Floating, 0.0, vec![0.3, -0.5]);
    c.bench_function("plant step: planar satellite (floating, 2 joints)", |b| {
        b.iter(|| black_box(sat.step(black_box(&[0.5, -0.2]), &[])))
    });
    let mut cart = plant("cart_pendulum.urdf", RootMode::Fixed, -9.81, vec![0.0, 0.1]);
    c.bench_function("plant step: cart-pendulum (fixed, 2 joints)", |b| {
        b.iter(|| black_box(cart.step(black_box(&[0.1]), &[])))
    });
    let mut sat_read = plant("planar_satellite.urdf", RootMode::Floating, 0.0, vec![0.3, -0.5]);
    c.bench_function("plant read: q and v of the planar satellite", |b| {
        b.iter(|| black_box((sat_read.q(), sat_read.v())));
        sat_read.step(&[0.0, 0.0], &[]);
    });
}

criterion_group!(benches, physics_step);
criterion_main!(benches);

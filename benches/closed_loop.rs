//! Whole closed-loop runs of paper 003's satellite rendezvous (worlds/satellite_rendezvous*.toml):
//! 4 s of simulated time at the control period 0.1 s, the rapier plant at 1 ms with 40 solver
//! iterations included, the plan made once beforehand (`Study::load`). Paper 003 (MATLAB):
//! NMPC 493 s, 568 s with the mismatch; adaptive MPC 63 s. Also the world's own plan
//! (`Study::load` of the rendezvous world: the [plan] solved from the world's start).
//! Run: `cargo bench --bench closed_loop -- --warm-up-time 1 --measurement-time 10`.

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_testbed::sim;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::hint::black_box;
use std::path::{Path, PathBuf};

fn world(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name)
}

fn load(name: &str, set: &[&str]) -> Study {
    Study::load(&world(name), set).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("closed_loop");
    g.sample_size(10);
    let cases: [(&str, &str, ControllerKind, &[&str]); 5] = [
        (
            "rendezvous/nmpc",
            "satellite_rendezvous.toml",
            ControllerKind::Nmpc,
            &[],
        ),
        (
            "rendezvous/nmpc_rti",
            "satellite_rendezvous.toml",
            ControllerKind::Nmpc,
            &["controller.nmpc.mode=\"rti\""],
        ),
        (
            "rendezvous/ampc",
            "satellite_rendezvous.toml",
            ControllerKind::Ampc,
            &[],
        ),
        (
            "rendezvous_mismatch/nmpc",
            "satellite_rendezvous_mismatch.toml",
            ControllerKind::Nmpc,
            &[],
        ),
        (
            "rendezvous/inverse_dynamics",
            "satellite_rendezvous.toml",
            ControllerKind::InverseDynamics,
            &[],
        ),
    ];
    for (name, file, kind, set) in cases {
        let study = load(file, set);
        let log = study.run(kind).unwrap();
        assert_eq!(log.status, sim::RunStatus::Ok, "{name}");
        g.bench_function(name, |b| b.iter(|| black_box(&study).run(kind).unwrap()));
    }
    g.finish();
    let mut g = c.benchmark_group("plan_world");
    g.sample_size(10);
    g.bench_function("rendezvous", |b| {
        b.iter(|| load("satellite_rendezvous.toml", &[]))
    });
    g.bench_function("rendezvous/trapezoidal", |b| {
        b.iter(|| {
            load(
                "satellite_rendezvous.toml",
                &["plan.method=\"trapezoidal\""],
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

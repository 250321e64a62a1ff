//! Trajectory planning speed on the free-floating planar satellite of paper 003 (21 knots,
//! tolerance 0.01 on tip position and velocity): the rendezvous (4 s, |u| <= 5 N m) and the point
//! to point (2 s, |u| <= 2 N m), by trapezoidal collocation and single shooting (10 RK4 substeps
//! per interval), ten samples of one full `plan::plan` from the rest guess each;
//! Hermite-Simpson is timed once (printed), not sampled.
//! Run: `cargo bench --bench plan -- --warm-up-time 1 --measurement-time 5`.

#[path = "../tests/common/satellite.rs"]
mod satellite;

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::plan::{plan, Method, PlanProblem};
use nalgebra::DVector;
use satellite::{rest_state, satellite};
use std::hint::black_box;

#[allow(clippy::too_many_arguments)]
fn problem(
    method: Method,
    x0: DVector<f64>,
    duration: f64,
    bound: f64,
    tip: (f64, f64),
    vel: (f64, f64),
) -> PlanProblem {
    let mut p = PlanProblem::new(
        method,
        duration,
        21,
        x0,
        DVector::from_element(2, -bound),
        DVector::from_element(2, bound),
    )
    .with_target("tip.x", tip.0, 0.01)
    .with_target("tip.y", tip.1, 0.01)
    .with_target("tip.vx", vel.0, 0.01)
    .with_target("tip.vy", vel.1, 0.01);
    p.max_iterations = 200;
    p.shooting_substeps = 10;
    p
}

fn bench(c: &mut Criterion) {
    let m = satellite(1);
    let cases = [
        (
            "rendezvous",
            rest_state(0.0, (0.9, 0.9), 1.0),
            4.0,
            5.0,
            (1.00, 0.53),
            (-0.110, -0.022),
        ),
        (
            "point_to_point",
            rest_state(std::f64::consts::FRAC_PI_2, (0.0, 1.54), 1.0),
            2.0,
            2.0,
            (0.9, 0.5),
            (0.0, 0.0),
        ),
    ];
    let mut group = c.benchmark_group("plan");
    // One plan takes 0.1-4 s: ten samples, one plan each.
    group.sample_size(10);
    for (name, x0, duration, bound, tip, vel) in cases {
        for method in [
            Method::Trapezoidal,
            Method::Shooting,
            Method::HermiteSimpson,
        ] {
            let p = problem(method, x0.clone(), duration, bound, tip, vel);
            let once = plan(&m, &p).unwrap();
            assert!(once.converged(), "{name} {method}: {}", once.status);
            eprintln!(
                "plan/{name}/{method}: {} SQP iterations, J = {:.5}, violation {:.1e}, one solve {:.2?}",
                once.iterations, once.objective, once.constraint_violation, once.solve_time
            );
            // Hermite-Simpson (1.6k model linearizations per iteration for its Hessian) is
            // timed once above, not sampled.
            if method == Method::HermiteSimpson {
                continue;
            }
            group.bench_function(format!("{name}/{method}"), |b| {
                b.iter(|| plan(&m, black_box(&p)).unwrap())
            });
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

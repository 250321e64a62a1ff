//! Paper 003's pendulum study: ampc tracks the open-loop 10 sin(2 pi t) N m trajectory
//! (worlds/pendulum_tracking*.toml). Targets from the issue: mean angle error at most 2e-3 rad
//! with the exact model and 5e-3 rad with the plant at m = 0.9 kg, l = 1.1 m (an independent
//! implementation reached 1.2e-3 and 3.3e-3); at 0.1 s the same problem cannot follow (~0.2 rad).

use mpc_testbed::report::summarize;
use mpc_testbed::sim::{run, RunStatus};
use mpc_testbed::world::Scenario;
use std::path::Path;

fn mean_error(world: &str, kind: &str) -> f64 {
    let s = Scenario::load(
        &Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(world),
        &[],
    )
    .unwrap();
    let log = run(&s, kind).unwrap();
    assert_eq!(log.status, RunStatus::Ok, "{world}");
    let sum = summarize(&s, &log);
    assert_eq!(sum.fallback_steps, 0, "{world}");
    let e = sum.tracking_error["pendulum.q"].mean_abs;
    println!(
        "{world} {kind}: mean |error| {e:.3e} rad, solve mean {:.0} us",
        sum.solve_time_s.mean * 1e6
    );
    e
}

#[test]
fn ampc_tracks_with_the_exact_model() {
    let e = mean_error("pendulum_tracking.toml", "ampc");
    assert!(e <= 2e-3, "{e}");
}

#[test]
fn ampc_tracks_with_the_mismatched_plant() {
    let e = mean_error("pendulum_tracking_mismatch.toml", "ampc");
    assert!(e <= 5e-3, "{e}");
}

#[test]
fn at_0_1_s_the_two_moves_cannot_follow() {
    let e = mean_error("pendulum_tracking_0p1.toml", "ampc");
    assert!(e > 0.05, "{e}");
}

#[test]
fn nmpc_tracks_and_is_more_robust_to_the_mismatch_than_ampc() {
    // Paper 003, Table VI: NMPC 0.0054 / 0.0091 rad (exact / mismatched), adaptive MPC 0.003 /
    // 0.044: the adaptive MPC degrades more under the mismatch.
    let exact = mean_error("pendulum_tracking.toml", "nmpc");
    assert!(exact <= 2e-3, "{exact}");
    let nmpc = mean_error("pendulum_tracking_mismatch.toml", "nmpc");
    let ampc = mean_error("pendulum_tracking_mismatch.toml", "ampc");
    assert!(nmpc <= 5e-3, "{nmpc}");
    assert!(nmpc < ampc, "nmpc {nmpc} vs ampc {ampc}");
}

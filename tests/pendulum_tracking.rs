//! Paper 003's pendulum study (Table VI): ampc and nmpc track the open-loop 10 sin(2 pi t) N m
//! trajectory (worlds/pendulum_tracking*.toml) with the exact model and with the plant at
//! m = 0.9 kg, l = 1.1 m; at a 0.1 s sample time the two free moves cannot follow.
//!
//! Each mean angle error is asserted at about twice its measured value, and each controller's
//! degradation under the mismatch (mismatch error / exact error) within a band around the
//! measured ratio, so a mismatch that stopped reaching the plant (ratio 1) fails, as does the
//! ordering of Table VI (the adaptive MPC degrades more than NMPC) turning over.

mod common;

use common::{at_least, at_most, load, run_ok, within};
use mpc_testbed::world::ControllerKind;

fn mean_error(world: &str, kind: ControllerKind) -> f64 {
    let (_, sum) = run_ok(&load(world, &[]), kind);
    assert_eq!(sum.fallback_steps, 0, "{world}");
    sum.tracking_error["pendulum.q"].mean_abs
}

#[test]
fn ampc_tracks_with_the_exact_model() {
    // Paper 003: 0.003 rad.
    let e = mean_error("pendulum_tracking.toml", ControllerKind::Ampc);
    at_most("exact model, ampc: mean |error| (rad)", e, 4.91e-4, 1e-3);
}

#[test]
fn ampc_tracks_with_the_mismatched_plant() {
    // Paper 003: 0.044 rad.
    let e = mean_error("pendulum_tracking_mismatch.toml", ControllerKind::Ampc);
    at_most("mismatch, ampc: mean |error| (rad)", e, 1.60e-3, 3.2e-3);
}

#[test]
fn at_0_1_s_the_two_moves_cannot_follow() {
    // The 10-sample horizon spans the whole 1 s period of the reference.
    let e = mean_error("pendulum_tracking_0p1.toml", ControllerKind::Ampc);
    within(
        "0.1 s sample time, ampc: mean |error| (rad)",
        e,
        0.1867,
        0.09,
        0.37,
    );
}

#[test]
fn degradation_under_the_mismatch_follows_table_vi() {
    // Paper 003, Table VI: NMPC 0.0054 -> 0.0091 rad (x1.7), adaptive MPC 0.003 -> 0.044 rad
    // (x14.7). Ours: nmpc 4.88e-4 -> 1.165e-3 rad (x2.39), ampc 4.91e-4 -> 1.60e-3 (x3.26).
    let nmpc0 = mean_error("pendulum_tracking.toml", ControllerKind::Nmpc);
    let nmpc1 = mean_error("pendulum_tracking_mismatch.toml", ControllerKind::Nmpc);
    let ampc0 = mean_error("pendulum_tracking.toml", ControllerKind::Ampc);
    let ampc1 = mean_error("pendulum_tracking_mismatch.toml", ControllerKind::Ampc);
    at_most(
        "exact model, nmpc: mean |error| (rad)",
        nmpc0,
        4.88e-4,
        1e-3,
    );
    at_most(
        "mismatch, nmpc: mean |error| (rad)",
        nmpc1,
        1.165e-3,
        2.3e-3,
    );
    let (rn, ra) = (nmpc1 / nmpc0, ampc1 / ampc0);
    within("nmpc degradation (mismatch / exact)", rn, 2.39, 1.2, 4.8);
    within("ampc degradation (mismatch / exact)", ra, 3.26, 1.6, 6.5);
    // Table VI's ordering: the adaptive MPC degrades more and ends worse.
    at_least("ampc degradation / nmpc degradation", ra / rn, 1.36, 1.1);
    at_least(
        "mismatch: ampc error / nmpc error",
        ampc1 / nmpc1,
        1.37,
        1.1,
    );
}

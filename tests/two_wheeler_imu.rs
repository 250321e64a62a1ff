//! The two-wheeler's IMU and complementary filter (`[sensors.imu]`, src/sim/imu.rs) in closed
//! loop on the kick world: the laws read the filter's tilt. Its tilt against the true pitch at
//! rest and through the kick, a gyro bias against the filter's closed-form steady error (no bias
//! estimate) removed in closed loop, and both laws kept up through the kick on the IMU.

mod common;

use common::{at_most, col, load, measured};
use mpc_testbed::world::ControllerKind;

/// Gyro 0.01 rad/s and accelerometer 0.05 m/s^2 noise, a filter of 4 s (shorter ones let the
/// robot's own accelerations into the tilt: 1 and 2 s oscillate after the kick), `extra` on top.
fn imu_world(extra: &[&str]) -> mpc_testbed::study::Study {
    let mut set = vec![
        "sensors.imu.gyro_noise=0.01",
        "sensors.imu.accel_noise=0.05",
        "sensors.imu.time_constant=4.0",
    ];
    set.extend_from_slice(extra);
    load("two_wheeler_kick.toml", &set)
}

/// Largest |filter tilt - true pitch| over samples with `from <= t < to`.
fn worst(log: &mpc_testbed::sim::RunLog, from: f64, to: f64) -> f64 {
    let (truth, est) = (col(log, "base.pitch"), measured(log, "base.pitch"));
    log.records
        .iter()
        .zip(truth.iter().zip(&est))
        .filter(|(r, _)| r.t >= from && r.t < to)
        .fold(0.0_f64, |a, (_, (p, e))| a.max((p - e).abs()))
}

/// Mean of (filter tilt - true pitch) over `t >= from`.
fn mean_error(log: &mpc_testbed::sim::RunLog, from: f64) -> f64 {
    let (truth, est) = (col(log, "base.pitch"), measured(log, "base.pitch"));
    let e: Vec<f64> = log
        .records
        .iter()
        .zip(truth.iter().zip(&est))
        .filter(|(r, _)| r.t >= from)
        .map(|(_, (p, e))| e - p)
        .collect();
    e.iter().sum::<f64>() / e.len() as f64
}

#[test]
fn the_filters_tilt_tracks_the_pitch_at_rest_and_through_the_kick() {
    let study = imu_world(&[]);
    let (log, _) = common::run_ok(&study, ControllerKind::Pid);
    let rest = worst(&log, 0.0, 1.0);
    let kick = worst(&log, 1.0, 3.0);
    println!("IMU tilt error: at rest {rest:.2e} rad, kick to 3 s {kick:.2e} rad");
    at_most(
        "IMU tilt error at rest, first 1 s (rad)",
        rest,
        9.8e-3,
        2e-2,
    );
    at_most(
        "IMU tilt error through the kick, 1-3 s (rad)",
        kick,
        2.65e-2,
        5e-2,
    );
}

#[test]
fn a_gyro_bias_is_removed_in_closed_loop() {
    // Without the estimate the filter's steady error would be b tau (1 - T/tau) (the unit test
    // in src/sim/imu.rs checks that closed form); with it the error decays as the bias estimate
    // converges (critically damped, time constant 2 tau = 8 s).
    let (b, tau, t) = (0.02, 4.0, 0.01);
    let closed = b * tau * (1.0 - t / tau);
    let study = imu_world(&["sensors.imu.gyro_bias=0.02", "sim.duration=60.0"]);
    let (log, _) = common::run_ok(&study, ControllerKind::Pid);
    let e = mean_error(&log, 50.0);
    println!(
        "gyro bias {b} rad/s: mean tilt error over 50-60 s {e:.3e} rad (unestimated: {closed:.3e})"
    );
    at_most(
        "bias estimate: remaining mean tilt error relative to b tau (1 - T/tau)",
        (e / closed).abs(),
        0.0185,
        0.05,
    );
}

#[test]
fn both_laws_keep_it_up_through_the_kick_on_the_imu() {
    let study = imu_world(&[]);
    for kind in [ControllerKind::Pid, ControllerKind::TiltMpc] {
        let (log, _) = common::run_ok(&study, kind);
        let pitch = col(&log, "base.pitch");
        let vx = col(&log, "base.vx");
        let inside = |i: usize| pitch[i].abs() < 1f64.to_radians() && vx[i].abs() < 0.05;
        let last_out = (0..pitch.len()).rev().find(|&i| !inside(i)).unwrap_or(0);
        let t = log.records[last_out].t + log.period - 1.0;
        println!("{kind} on the IMU: kick recovery {t:.2} s");
        // Both stay up (run_ok); the PD recovers within the 4 s. tilt_mpc, tuned on
        // the true tilt, does not settle inside the band on the filter's tilt (printed).
        if kind == ControllerKind::Pid {
            at_most("PD on the IMU: kick recovery (s)", t, 2.74, 4.0);
        }
    }
}

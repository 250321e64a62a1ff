//! Worlds run end to end: determinism, PID balance, disturbances, failure conditions, overrides.

mod common;

use common::col;
use mpc_testbed::report::{summarize, trajectory_csv};
use mpc_testbed::sim::RunStatus;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::{Path, PathBuf};

fn world(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name)
}

#[test]
fn same_world_and_seed_give_identical_trajectories() {
    let set = [
        "sensors.noise.pole.q=0.002".to_string(),
        "sensors.delay.cart.q=2".to_string(),
        "sim.duration=3".to_string(),
    ];
    let s = Study::load(&world("cart_pendulum_pid.toml"), &set).unwrap();
    let a = trajectory_csv(&s.run(ControllerKind::Pid).unwrap());
    let b = trajectory_csv(&s.run(ControllerKind::Pid).unwrap());
    assert_eq!(a, b);
    // A different seed draws different noise.
    let mut other = set.to_vec();
    other.push("sim.seed=99".into());
    let s2 = Study::load(&world("cart_pendulum_pid.toml"), &other).unwrap();
    assert_ne!(a, trajectory_csv(&s2.run(ControllerKind::Pid).unwrap()));
}

#[test]
fn pid_keeps_the_cart_pendulum_upright() {
    let s = Study::load(
        &world("cart_pendulum_pid.toml"),
        mpc_testbed::world::NO_OVERRIDES,
    )
    .unwrap();
    assert_eq!(s.scenario().initial.q, vec![0.0, 0.1]);
    let log = s.run(ControllerKind::Pid).unwrap();
    assert_eq!(log.status, RunStatus::Ok);
    assert!((log.records.len() as f64 * log.period - 10.0).abs() < 1e-9);
    let pole = col(&log, "pole.q");
    let cart = col(&log, "cart.q");
    let worst_pole = pole.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    let worst_cart = cart.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    println!("PID: max |pole| {worst_pole:.4} rad, max |cart| {worst_cart:.4} m");
    assert!(worst_pole < 0.2, "{worst_pole}");
    assert!(worst_cart < 2.0, "{worst_cart}");
    // It also brings the pendulum back near upright and the cart near its start.
    assert!(pole.last().unwrap().abs() < 1e-2 && cart.last().unwrap().abs() < 0.1);
}

#[test]
fn impulse_and_force_change_the_free_base_momentum_by_what_they_deliver() {
    // Free-floating satellite, no torques: an impulse of (0.5, -0.2, 0) N s at t = 0.1 s on link2
    // and a force of (0, 1, 0) N on the base during [0.2, 0.5) s add (0.5, 0.1, 0) kg m/s.
    let set = [
        "controller.open_loop.joint1.amplitude=0".to_string(),
        "controller.open_loop.joint2.amplitude=0".to_string(),
        "sim.duration=1".to_string(),
    ];
    let path = world("satellite_open_loop.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[disturbance]]\nkind = \"impulse\"\nlink = \"link2\"\ntime = 0.1\nimpulse = [0.5, -0.2, 0.0]\npoint = [0.3, 0.0, 0.0]\n\n[[disturbance]]\nkind = \"force\"\nlink = \"base\"\nstart = 0.2\nduration = 0.3\nforce = [0.0, 1.0, 0.0]\n";
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("kick.toml");
    std::fs::write(
        &file,
        text.replace(
            "../assets/",
            &format!("{}/assets/", env!("CARGO_MANIFEST_DIR")),
        ),
    )
    .unwrap();
    let s = Study::load(&file, &set).unwrap();
    let log = s.run(ControllerKind::OpenLoop).unwrap();
    let [(p0, _), (p1, _)] = log.momentum;
    let dp = p1 - p0;
    println!("momentum change {dp:?}");
    assert!(
        (dp - nalgebra::Vector3::new(0.5, 0.1, 0.0)).norm() < 1e-9,
        "{dp:?}"
    );
}

#[test]
fn a_failure_condition_ends_the_run_and_keeps_the_log() {
    let set = ["failure.max_abs.pole.q=0.05".to_string()];
    let s = Study::load(&world("cart_pendulum_pid.toml"), &set).unwrap();
    let log = s.run(ControllerKind::Pid).unwrap();
    match &log.status {
        RunStatus::Failed(r) => assert!(r.contains("|pole.q| > 0.05"), "{r}"),
        other => panic!("expected a failure, got {other:?}"),
    }
    assert!(!log.records.is_empty() && log.records.len() < 1000);
    let summary = summarize(&s, &log);
    assert!(summary.status.starts_with("failed: "));
}

#[test]
fn overrides_change_values_and_run_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args([
            "run",
            world("cart_pendulum_pid.toml").to_str().unwrap(),
            "--set",
            "sim.duration=0.5",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["steps"], 50);
    assert_eq!(summary["status"], "ok");
    for key in [
        "world",
        "controller",
        "duration_s",
        "run_time_s",
        "real_time_factor",
        "solve_time_s",
        "tracking_error",
        "effort",
    ] {
        assert!(summary.get(key).is_some(), "summary lacks {key}");
    }
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let header = csv.lines().next().unwrap();
    for c in [
        "t",
        "plant.cart.q",
        "plant.pole.v",
        "u.cart",
        "y.pole.q",
        "ctrl.status",
    ] {
        assert!(
            header.split(',').any(|h| h == c),
            "no column {c} in {header}"
        );
    }
    assert_eq!(csv.lines().count(), 51);
    // A failed run exits 1 and still writes its files.
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args([
            "run",
            world("cart_pendulum_pid.toml").to_str().unwrap(),
            "--set",
            "failure.max_abs.pole.q=0.05",
            "--out",
        ])
        .arg(dir.path().join("failed"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(dir.path().join("failed/trajectory.csv").exists());
}

#[test]
fn lqr_on_the_urdf_model_balances_the_rapier_cart_pendulum() {
    // The controller linearizes its own URDF-built model; the plant is rapier.
    let s = Study::load(
        &world("cart_pendulum_pid.toml"),
        mpc_testbed::world::NO_OVERRIDES,
    )
    .unwrap();
    let log = s.run(ControllerKind::Lqr).unwrap();
    assert_eq!(log.status, RunStatus::Ok);
    let pole = col(&log, "pole.q");
    let cart = col(&log, "cart.q");
    assert!(pole.iter().all(|v| v.abs() < 0.2));
    assert!(
        pole.last().unwrap().abs() < 1e-3 && cart.last().unwrap().abs() < 1e-2,
        "{} {}",
        pole.last().unwrap(),
        cart.last().unwrap()
    );
}

/// A delay of k samples on a channel: the measured column is the true one k samples late, and
/// the controller's response to a kick starts k samples later with the same first command.
#[test]
fn a_sensor_delay_of_k_samples_shifts_the_response_by_k_samples() {
    // The cart-pendulum at rest upright, kicked at 0.5 s; the PID loops read pole.q and cart.q.
    let text = std::fs::read_to_string(world("cart_pendulum_pid.toml")).unwrap()
        + "\n[[disturbance]]\nkind = \"impulse\"\nlink = \"pole\"\ntime = 0.5\nimpulse = [0.02, 0.0, 0.0]\npoint = [0.0, 0.0, 0.4]\n";
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("kicked.toml");
    std::fs::write(
        &file,
        text.replace(
            "../assets/",
            &format!("{}/assets/", env!("CARGO_MANIFEST_DIR")),
        ),
    )
    .unwrap();
    let run_with = |k: usize| {
        let set = [
            "robot.initial.q.pole=0.0".to_string(),
            "sim.duration=1.5".to_string(),
            format!("sensors.delay.pole.q={k}"),
            format!("sensors.delay.cart.q={k}"),
        ];
        let log = Study::load(&file, &set)
            .unwrap()
            .run(ControllerKind::Pid)
            .unwrap();
        assert_eq!(log.status, RunStatus::Ok, "delay {k}");
        log
    };
    // First sample whose command responds to the kick.
    let onset = |log: &mpc_testbed::sim::RunLog| {
        log.records
            .iter()
            .position(|r| r.u[0].abs() > 1e-6)
            .unwrap()
    };
    let base = run_with(0);
    let j0 = onset(&base);
    assert_eq!(
        j0, 51,
        "the kick at 0.5 s is first measured at the sample after it"
    );
    for k in [1, 2, 5] {
        let log = run_with(k);
        for name in ["pole.q", "cart.q"] {
            let (y, x) = (measured_col(&log, name), col(&log, name));
            for j in 0..y.len() {
                assert_eq!(
                    y[j],
                    x[j.saturating_sub(k)],
                    "delay {k}: y.{name} at sample {j}"
                );
            }
        }
        let jk = onset(&log);
        assert_eq!(jk, j0 + k, "delay {k}: response starts at sample {jk}");
        let (a, b) = (base.records[j0].u[0], log.records[jk].u[0]);
        assert!(
            (a - b).abs() <= 1e-12 * a.abs(),
            "delay {k}: first response {b} vs {a} without delay"
        );
    }
}

fn measured_col(log: &mpc_testbed::sim::RunLog, name: &str) -> Vec<f64> {
    let i = log.signals.iter().position(|s| s == name).unwrap();
    log.records.iter().map(|r| r.measured[i]).collect()
}

//! Paper 000's 1 m position step of the cart-pendulum with the cart force bounded to +-1.5 N
//! (worlds/cart_pendulum_step.toml): mpc and ampc settle and stay upright, bounds hold in every
//! logged step, zero offset under a constant 0.2 N push with the disturbance model, Z-N PID,
//! and a forced-infeasible MPC that runs to the end on its fallback.

use mpc_testbed::report::{summarize, trajectory_columns, trajectory_csv};
use mpc_testbed::sim::{run, RunLog, RunStatus};
use mpc_testbed::world::Scenario;
use std::path::{Path, PathBuf};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn world() -> PathBuf {
    root().join("worlds/cart_pendulum_step.toml")
}

fn col(log: &RunLog, name: &str) -> Vec<f64> {
    let i = log.signals.iter().position(|s| s == name).unwrap();
    log.records.iter().map(|r| r.truth[i]).collect()
}

/// Every logged `u.cart` (the commanded effort, before the plant's saturation) within +-1.5 N.
fn bounds_hold(log: &RunLog) {
    let csv = String::from_utf8(trajectory_csv(log)).unwrap();
    let cols = trajectory_columns(log);
    let j = cols.iter().position(|c| c == "u.cart").unwrap();
    for line in csv.lines().skip(1) {
        let u: f64 = line.split(',').nth(j).unwrap().parse().unwrap();
        assert!(u.abs() <= 1.5, "u.cart = {u} beyond 1.5 N");
    }
}

#[test]
fn mpc_and_ampc_settle_upright_within_the_bound() {
    let cases: [(&str, &[&str]); 3] = [
        ("mpc", &[]),
        ("ampc", &[]),
        ("ampc", &["controller.ampc.adapt=estimate"]),
    ];
    for (kind, set) in cases {
        let set: Vec<String> = set.iter().map(|s| s.to_string()).collect();
        let s = Scenario::load(&world(), &set).unwrap();
        let log = run(&s, kind).unwrap();
        assert_eq!(log.status, RunStatus::Ok, "{kind} {set:?}");
        let sum = summarize(&s, &log);
        let st = sum.settling_time_s.unwrap_or(f64::INFINITY);
        let pole = col(&log, "pole.q")
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        println!(
            "{kind} {set:?}: settling {st:.3} s, overshoot {:.3}, undershoot {:.3}, sse {:.2e}, max |pole| {pole:.3}",
            sum.overshoot.unwrap(),
            sum.step_response["cart.q"].undershoot,
            sum.steady_state_error.unwrap()
        );
        // Measured: 2.8-2.9 s (the minimum-time bound with 1.5 N is 1.7 s, docs/worlds.md).
        assert!(st < 4.0, "{kind}: settling {st}");
        assert!(sum.steady_state_error.unwrap() < 1e-3);
        assert!(pole < 0.5, "{kind}: max |pole| {pole}");
        assert_eq!(sum.fallback_steps, 0);
        bounds_hold(&log);
    }
}

#[test]
fn zero_offset_under_a_constant_push_with_the_disturbance_model() {
    // The world with a constant 0.2 N force on the cart (written next to a copy with absolute paths).
    let text = std::fs::read_to_string(world())
        .unwrap()
        .replace("\"../assets/", &format!("\"{}/assets/", root().display()))
        + "\n[[disturbance]]\nkind = \"force\"\nlink = \"cart\"\nforce = [0.2, 0.0, 0.0]\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pushed.toml");
    std::fs::write(&path, text).unwrap();
    for kind in ["mpc", "ampc"] {
        let set = vec![
            "sim.duration=12".to_string(),
            format!("controller.{kind}.disturbance=input"),
            format!("controller.{kind}.estimator.q_d=[1e-2]"),
        ];
        let s = Scenario::load(&path, &set).unwrap();
        let log = run(&s, kind).unwrap();
        assert_eq!(log.status, RunStatus::Ok, "{kind}");
        let sum = summarize(&s, &log);
        let sse = sum.steady_state_error.unwrap();
        println!(
            "{kind} under 0.2 N: settling {:?}, sse {sse:.2e}",
            sum.settling_time_s
        );
        assert!(sse < 1e-5, "{kind}: steady-state error {sse}");
        assert!(col(&log, "pole.q").last().unwrap().abs() < 1e-4);
        bounds_hold(&log);
        // Without the disturbance model the push leaves an offset.
        let s = Scenario::load(&path, &set[..1]).unwrap();
        let sum = summarize(&s, &run(&s, kind).unwrap());
        assert!(
            sum.steady_state_error.unwrap() > 1e-3,
            "{kind}: expected an offset without the model"
        );
    }
}

#[test]
fn ziegler_nichols_pid_reports_its_gains_and_settles() {
    let s = Scenario::load(&world(), &[]).unwrap();
    let log = run(&s, "pid").unwrap();
    assert_eq!(log.status, RunStatus::Ok);
    let sum = summarize(&s, &log);
    let r = &sum.controller_report;
    let (ku, tu) = (r["zn.ku"], r["zn.tu_s"]);
    println!(
        "Z-N: Ku {ku:.3}, Tu {tu:.3} s, kp {:.3}, ki {:.3}, kd {:.3}, settling {:?}",
        r["loop2.kp"], r["loop2.ki"], r["loop2.kd"], sum.settling_time_s
    );
    // Classic table: Kp = 0.6 Ku, Ti = Tu / 2, Td = Tu / 8 (negative: the loop's sign).
    assert!(ku > 0.0 && tu > 0.5 && tu < 5.0);
    assert!((r["loop2.kp"] + 0.6 * ku).abs() < 1e-9);
    assert!((r["loop2.ki"] - r["loop2.kp"] / (tu / 2.0)).abs() < 1e-9);
    assert!((r["loop2.kd"] - r["loop2.kp"] * tu / 8.0).abs() < 1e-9);
    // The stated inner loops keep their gains.
    assert_eq!(
        (r["loop0.kp"], r["loop0.kd"], r["loop1.kp"]),
        (-30.0, -5.0, -4.0)
    );
    assert!(sum.settling_time_s.is_some_and(|t| t < 10.0));
    bounds_hold(&log);
}

#[test]
fn forced_infeasible_mpc_runs_to_the_end_on_its_fallback() {
    // The increment must be at least 0.1 N per period but the input stays within 1.5 N over 50
    // periods: contradictory on purpose.
    let set: Vec<String> = [
        "controller.mpc.du_min=[0.1]",
        "controller.mpc.du_max=[0.5]",
        "controller.mpc.safe_input=[0.0]",
        "sim.duration=2",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    let s = Scenario::load(&world(), &set).unwrap();
    let log = run(&s, "mpc").unwrap();
    assert_eq!(log.status, RunStatus::Ok);
    assert_eq!(log.records.len(), 100);
    assert!(log.records.iter().all(|r| r.status == 3));
    let sum = summarize(&s, &log);
    assert_eq!(sum.fallback_steps, 100);
    let json = serde_json::to_value(&sum).unwrap();
    assert_eq!(json["fallback_steps"], 100);
    assert_eq!(json["controller_report"]["fallback_steps"], 100.0);
    bounds_hold(&log);
}

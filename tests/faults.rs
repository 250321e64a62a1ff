//! `[faults]`: each fault kind against a second way of getting the same run (an open-loop
//! schedule, a lower effort limit) or against the true signals it corrupts; every run completes,
//! counts what acted, and stays reproducible.

mod common;

use common::{col, measured, world_path};
use mpc_controllers::SolveStatus;
use mpc_testbed::report::summarize;
use mpc_testbed::sim::{RunLog, RunStatus};
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;

/// `worlds/cart_pendulum_step.toml`, 2 s, with `extra` TOML appended and `set` overrides.
fn study(extra: &str, set: &[&str]) -> Study {
    let path = world_path("cart_pendulum_step.toml");
    let text = std::fs::read_to_string(&path).unwrap() + "\n" + extra;
    let mut all = vec!["sim.duration=2.0"];
    all.extend_from_slice(set);
    Study::from_text(&text, &path, &all).unwrap_or_else(|e| panic!("{e}"))
}

fn run(s: &Study, kind: ControllerKind) -> RunLog {
    s.run(kind).unwrap_or_else(|e| panic!("{e}"))
}

/// The true plant signals of two logs are identical, record by record.
fn same_truth(a: &RunLog, b: &RunLog) {
    assert_eq!(
        a.records.len(),
        b.records.len(),
        "{:?} {:?}",
        a.status,
        b.status
    );
    for (ra, rb) in a.records.iter().zip(&b.records) {
        assert_eq!(ra.truth, rb.truth, "t = {}", ra.t);
    }
}

/// An open-loop schedule of a constant cart force.
fn open_loop(force: f64) -> String {
    format!("[controller.open_loop.cart]\nkind = \"constant\"\nvalue = {force}\n")
}

#[test]
fn a_dead_actuator_is_an_open_loop_run_with_zero_effort() {
    let faulty = study(
        "[[faults.actuator]]\njoint = \"cart\"\nkind = \"dead\"\n",
        &["robot.initial.q.pole=0.05"],
    );
    let f = run(&faulty, ControllerKind::Lqr);
    let reference = run(
        &study(&open_loop(0.0), &["robot.initial.q.pole=0.05"]),
        ControllerKind::OpenLoop,
    );
    same_truth(&f, &reference);
    assert_eq!(f.faults.actuator_fault_steps, f.records.len());
    // The controller went on commanding: the log has its commands, not the dead actuator's zero.
    assert!(f.records.iter().any(|r| r.u[0] != 0.0));
}

#[test]
fn a_stuck_actuator_is_an_open_loop_run_with_its_value() {
    let f = run(
        &study(
            "[[faults.actuator]]\njoint = \"cart\"\nkind = \"stuck\"\nvalue = 0.3\n",
            &[],
        ),
        ControllerKind::Lqr,
    );
    same_truth(
        &f,
        &run(&study(&open_loop(0.3), &[]), ControllerKind::OpenLoop),
    );
}

#[test]
fn a_stuck_actuator_without_a_value_holds_the_command_of_its_first_step() {
    let s = study(
        "[[faults.actuator]]\njoint = \"cart\"\nkind = \"stuck\"\nstart = 0.5\n",
        &[],
    );
    let f = run(&s, ControllerKind::Lqr);
    let k0 = (0.5 / s.scenario().period).round() as usize;
    let held = f.records[k0].u[0];
    // Held from step k0 on; before it the run is the healthy one, after it not.
    assert_eq!(f.faults.actuator_fault_steps, f.records.len() - k0);
    let healthy = run(&study("", &[]), ControllerKind::Lqr);
    for k in 0..=k0 {
        assert_eq!(f.records[k].truth, healthy.records[k].truth, "k = {k}");
    }
    assert!(held != 0.0);
    assert_ne!(f.records[k0 + 5].truth, healthy.records[k0 + 5].truth);
}

#[test]
fn a_saturated_actuator_is_a_lower_effort_limit_the_controller_does_not_know() {
    // LQR's gain does not depend on the effort limit, and it clips its command to the limit it
    // knows: with the limit lowered the plant gets what the saturated actuator gives.
    let set = ["robot.initial.q.pole=0.2"];
    let f = run(
        &study(
            "[[faults.actuator]]\njoint = \"cart\"\nkind = \"saturated\"\nvalue = 0.5\n",
            &set,
        ),
        ControllerKind::Lqr,
    );
    let lower = run(
        &study(
            "",
            &["robot.initial.q.pole=0.2", "plant.effort_limit.cart=0.5"],
        ),
        ControllerKind::Lqr,
    );
    same_truth(&f, &lower);
    // The controller, not knowing, commanded more than the actuator gave.
    assert!(f.records.iter().any(|r| r.u[0].abs() > 0.5));
}

/// A run of `kind` with one sensor fault on `cart.q` over [1.0, 1.4) s.
fn sensor_run(fault: &str) -> (Study, RunLog) {
    let s = study(
        &format!("[[faults.sensor]]\nsignal = \"cart.q\"\nstart = 1.0\nduration = 0.4\n{fault}\n"),
        &[],
    );
    let log = run(&s, ControllerKind::Lqr);
    (s, log)
}

/// Steps of the window [1.0, 1.4) s at 0.02 s.
const WINDOW: std::ops::Range<usize> = 50..70;

#[test]
fn a_sensor_dropout_holds_the_last_reading() {
    let (_, log) = sensor_run("kind = \"dropout\"");
    let (y, x) = (measured(&log, "cart.q"), col(&log, "cart.q"));
    for k in WINDOW {
        assert_eq!(y[k], x[WINDOW.start - 1], "k = {k}");
    }
    assert_eq!(y[WINDOW.end], x[WINDOW.end]);
    assert_eq!(log.faults.sensor_fault_steps, WINDOW.len());
}

#[test]
fn a_sensor_bias_offsets_every_reading_of_its_window() {
    let (_, log) = sensor_run("kind = \"bias\"\nvalue = 0.25");
    let (y, x) = (measured(&log, "cart.q"), col(&log, "cart.q"));
    for k in 0..log.records.len() {
        let want = if WINDOW.contains(&k) { 0.25 } else { 0.0 };
        assert_eq!(y[k], x[k] + want, "k = {k}");
    }
}

#[test]
fn sensor_spikes_hit_every_nth_reading_of_the_window() {
    let (_, log) = sensor_run("kind = \"spike\"\nvalue = -3.0\nevery = 6");
    let (y, x) = (measured(&log, "cart.q"), col(&log, "cart.q"));
    let spiked: Vec<usize> = (0..log.records.len()).filter(|&k| y[k] != x[k]).collect();
    let want: Vec<usize> = WINDOW.step_by(6).collect();
    assert_eq!(spiked, want);
    assert!(spiked.iter().all(|&k| y[k] == x[k] - 3.0));
}

#[test]
fn an_extra_sensor_delay_shifts_the_window_by_whole_samples() {
    let (_, log) = sensor_run("kind = \"delay\"\nsamples = 3");
    let (y, x) = (measured(&log, "cart.q"), col(&log, "cart.q"));
    for k in WINDOW {
        assert_eq!(y[k], x[k - 3], "k = {k}");
    }
    assert_eq!(y[WINDOW.start - 1], x[WINDOW.start - 1]);
}

#[test]
fn a_missed_deadline_holds_the_previous_command_and_is_counted() {
    let s = study("[faults]\ndeadline_every = 4\n", &[]);
    let log = run(&s, ControllerKind::Lqr);
    let n = log.records.len();
    assert_eq!(log.faults.deadline_misses, n / 4);
    for k in (3..n).step_by(4) {
        assert_eq!(log.records[k].u, log.records[k - 1].u, "k = {k}");
    }
    // Counted steps, not the wall clock: a second run is identical.
    let again = run(&s, ControllerKind::Lqr);
    for (a, b) in log.records.iter().zip(&again.records) {
        assert_eq!((&a.truth, &a.u), (&b.truth, &b.u));
    }
    assert_eq!(summarize(&s, &log).faults.deadline_misses, n / 4);
}

#[test]
fn a_solver_capped_at_one_iteration_falls_back_to_the_safe_input_every_step() {
    // mpc's declared fallback: the previous plan shifted, else `safe_input` (default zero);
    // with every solve failing there is never a plan.
    let s = study(
        "[faults]\nsolver_iterations = 1\n",
        &["controller.mpc.safe_input=[0.1]"],
    );
    let log = run(&s, ControllerKind::Mpc);
    assert!(
        matches!(log.status, RunStatus::Ok | RunStatus::Failed(_)),
        "{:?}",
        log.status
    );
    assert_eq!(log.fallback_steps, log.records.len());
    let code = SolveStatus::Fallback(String::new()).code();
    assert!(log
        .records
        .iter()
        .all(|r| r.status == code && r.u[0] == 0.1));
    let healthy = run(&study("", &[]), ControllerKind::Mpc);
    assert_eq!(healthy.fallback_steps, 0);
}

#[test]
fn a_solver_cap_on_a_controller_without_a_solver_is_an_error() {
    let s = study("[faults]\nsolver_iterations = 1\n", &[]);
    let e = s.run(ControllerKind::Lqr).unwrap_err();
    assert_eq!(e.key, "faults.solver_iterations");
    assert!(e.message.contains("no QP solver"), "{e}");
}

/// trajectory.csv of `log` as a header and rows of numbers.
fn table(s: &Study, log: &RunLog) -> (Vec<String>, Vec<Vec<f64>>) {
    let _ = s;
    let text = String::from_utf8(mpc_testbed::report::trajectory_csv(log)).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    (header, rows)
}

#[test]
fn the_log_has_what_a_faulty_actuator_gave_beside_the_command() {
    let s = study(
        "[[faults.actuator]]\njoint = \"cart\"\nkind = \"saturated\"\nstart = 1.0\nvalue = 0.2\n",
        &[],
    );
    let log = run(&s, ControllerKind::Lqr);
    let (header, rows) = table(&s, &log);
    let at = |name: &str| header.iter().position(|h| h == name).unwrap();
    let (t, u, applied) = (at("t"), at("u.cart"), at("applied.cart"));
    assert_eq!(applied, u + 1, "beside the command");
    let mut clipped = 0;
    for r in &rows {
        // Before the fault the actuator gives the command; from 1 s the command clipped to 0.2.
        let expected = if r[t] < 1.0 - 1e-9 {
            r[u]
        } else {
            r[u].clamp(-0.2, 0.2)
        };
        assert_eq!(r[applied], expected, "t = {}", r[t]);
        clipped += usize::from(r[applied] != r[u]);
    }
    assert!(clipped > 0, "the fault never acted");
    // Without actuator faults the columns are as they always were.
    let plain = run(&study("", &[]), ControllerKind::Lqr);
    let (h, _) = table(&s, &plain);
    assert!(!h.iter().any(|c| c.starts_with("applied.")), "{h:?}");
    let mut expected = header.clone();
    expected.remove(applied);
    assert_eq!(h, expected);
}

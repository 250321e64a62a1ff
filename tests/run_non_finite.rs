//! Non-finite numbers that appear during a run: the run ends with a status that names what went
//! non-finite and when, and its files are complete up to there.

mod common;

use common::world_path;
use mpc_controllers::model::{Dynamics, ModelError, RigidBody};
use mpc_testbed::report::{summarize, write_run};
use mpc_testbed::sim::RunStatus;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use nalgebra::DVector;

/// `worlds/cart_pendulum_step.toml` with an impulse of `impulse` N s on the pole at `time`.
fn with_impulse(impulse: &str, time: f64) -> Study {
    let path = world_path("cart_pendulum_step.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + &format!(
            "\n[[disturbance]]\nkind = \"impulse\"\nlink = \"pole\"\ntime = {time}\n\
             impulse = [{impulse}, 0.0, 0.0]\n"
        );
    Study::from_text(&text, &path, &["sim.duration=2.0"]).unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn an_impulse_that_overflows_the_plant_ends_failed_naming_the_link_and_time() {
    // 1e200 N s on a 0.4 kg pole: a velocity of ~1e200 m/s, whose squares in the joint solver
    // overflow. The engine then disables the body (its readings freeze, finite); the run must
    // not go on as if nothing happened.
    let study = with_impulse("1e200", 1.0);
    let log = study.run(ControllerKind::Lqr).unwrap();
    let RunStatus::Failed(reason) = &log.status else {
        panic!("{:?}", log.status)
    };
    assert!(
        reason.starts_with("non-finite plant state: link "),
        "{reason}"
    );
    // The time named is that of the physics step that overflowed: at or just after 1 s.
    let t: f64 = reason
        .split("t = ")
        .nth(1)
        .and_then(|s| s.trim_end_matches(" s").parse().ok())
        .unwrap_or_else(|| panic!("no time in {reason}"));
    let period = study.scenario().period;
    assert!((1.0..1.0 + period + 1e-9).contains(&t), "{t}");
    // One record per control period up to the one that overflowed.
    assert_eq!(log.records.len(), (1.0 / period).round() as usize + 1);
    let dir = tempfile::tempdir().unwrap();
    let summary = summarize(&study, &log);
    write_run(dir.path(), &study, &log, &summary).unwrap();
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    assert_eq!(csv.lines().count() - 1, log.records.len());
    assert!(!csv.contains("NaN") && !csv.contains("inf"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(
        json["status"].as_str().unwrap(),
        format!("failed: {reason}")
    );
}

#[test]
fn a_large_finite_impulse_is_not_mistaken_for_an_overflow() {
    // 1e3 N s is absurd for the pendulum but every number stays finite: the run ends on the
    // world's failure bound, not on a non-finite state.
    let study = with_impulse("1e3", 1.0);
    let log = study.run(ControllerKind::Lqr).unwrap();
    let RunStatus::Failed(reason) = &log.status else {
        panic!("{:?}", log.status)
    };
    assert!(reason.contains(" > "), "{reason}");
}

#[test]
fn the_model_answers_no_query_with_a_non_finite_result() {
    // At a pole rate of 1e160 rad/s the centripetal terms (v^2) overflow to infinity: no query
    // at that state may answer Ok with a non-finite number; the model says what failed instead.
    let study = common::load("cart_pendulum_step.toml", &[]);
    let model = &study.rig().model().unwrap().model;
    let names = model.state_names();
    let iv = names.iter().position(|n| n == "pole.v").unwrap();
    let mut x = DVector::zeros(model.nx());
    x[iv] = 1e160;
    let u = DVector::zeros(model.nu());
    let finite = |v: &[f64]| v.iter().all(|e| e.is_finite());
    match model.linearize(&x, &u, Some(0.02)) {
        Ok(l) => {
            assert!(finite(l.a.as_slice()) && finite(l.b.as_slice()) && finite(l.f0.as_slice()))
        }
        Err(e) => assert!(!e.to_string().is_empty()),
    }
    match model.step(&x, &u, 0.02) {
        Ok(next) => assert!(finite(next.as_slice())),
        Err(e) => assert!(!e.to_string().is_empty()),
    }
    // The bias h(q, v) is evaluated without a mass-matrix solve: its overflow is caught by the
    // check of the result.
    let nq = model.nq();
    let q = x.rows(0, nq).into_owned();
    let v = x.rows(nq, model.nv()).into_owned();
    match model.bias(&q, &v) {
        Err(ModelError::NonFinite { what, .. }) => assert!(what.starts_with("bias"), "{what}"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn a_kalman_estimate_that_overflows_ends_controller_error_naming_it_and_the_time() {
    // A sensor bias of 1.79e308 on the pole angle from 1 s: every reading is finite, but the
    // filter's prediction (x + dt v near the largest f64) overflows. The steady-state filter
    // (mpc) and the time-varying one (ampc) must stop, not act on a NaN estimate.
    let path = world_path("cart_pendulum_step.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[faults.sensor]]\nsignal = \"pole.q\"\nkind = \"bias\"\nstart = 1.0\nvalue = 1.79e308\n";
    for (kind, set) in [
        (
            ControllerKind::Mpc,
            "controller.mpc.estimator.kind=\"kalman\"",
        ),
        (ControllerKind::Ampc, "sim.seed=1"),
    ] {
        let study = Study::from_text(&text, &path, &["sim.duration=2.0", set]).unwrap();
        let log = study.run(kind).unwrap();
        let RunStatus::ControllerError(reason) = &log.status else {
            panic!("{kind}: {:?}", log.status)
        };
        assert!(
            reason.starts_with("non-finite estimator state: entry ")
                && reason.contains(" of the Kalman estimate is "),
            "{kind}: {reason}"
        );
        let t: f64 = reason
            .split("(t = ")
            .nth(1)
            .and_then(|s| s.trim_end_matches(" s)").parse().ok())
            .unwrap_or_else(|| panic!("no time in {reason}"));
        assert!((1.0..2.0).contains(&t), "{kind}: {t}");
        // The log ends at the step that failed: one record per period before it.
        let period = study.scenario().period;
        assert_eq!(log.records.len(), (t / period).round() as usize, "{kind}");
        let dir = tempfile::tempdir().unwrap();
        let summary = summarize(&study, &log);
        write_run(dir.path(), &study, &log, &summary).unwrap();
        let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
        assert_eq!(csv.lines().count() - 1, log.records.len());
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.path().join("summary.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            json["status"].as_str().unwrap(),
            format!("controller_error: {reason}")
        );
    }
}

/// The same bias under ampc estimating its model online with no filter: the estimated model
/// becomes non-finite, and the steady-target pseudo-inverse of it (an SVD that nalgebra never
/// stops on such input) must not hang the step: the run ends with a controller error.
#[test]
fn an_online_model_that_overflows_ends_the_run_instead_of_hanging_it() {
    let path = world_path("cart_pendulum_step.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[faults.sensor]]\nsignal = \"pole.q\"\nkind = \"bias\"\nstart = 1.0\nvalue = 1.79e308\n";
    let set = [
        "sim.duration=1.1",
        "controller.ampc.adapt=\"estimate\"",
        "controller.ampc.estimator.kind=\"none\"",
    ];
    let study = Study::from_text(&text, &path, &set).unwrap();
    let log = study.run(ControllerKind::Ampc).unwrap();
    let RunStatus::ControllerError(reason) = &log.status else {
        panic!("{:?}", log.status)
    };
    assert!(reason.contains("(t = 1.0"), "{reason}");
}

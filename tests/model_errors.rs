//! A run whose plant state or controller model fails mid-run ends with a status that says why and
//! writes all of its files; a model error inside inverse dynamics gives its zero fallback; a
//! floating root linearised at an all-zero state is a clear error, not a panic.

mod common;

use common::{root, world_path};
use mpc_controllers::control::inverse_dynamics::{InverseDynamics, InverseDynamicsSettings};
use mpc_controllers::testing::{FailingModel, Failure};
use mpc_controllers::{Controller, Observation, Preview, SolveStatus};
use mpc_testbed::model::RigidBodyModel;
use mpc_testbed::report::{summarize, write_run};
use mpc_testbed::sim::{self, factory::Built, RunStatus};
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use nalgebra::DVector;
use std::process::Command;

/// Writes the run folder of `log` into a temporary directory; returns the directory, the
/// trajectory's data rows and the parsed summary.json.
fn written(study: &Study, log: &sim::RunLog) -> (tempfile::TempDir, usize, serde_json::Value) {
    let dir = tempfile::tempdir().unwrap();
    let summary = summarize(study, log);
    write_run(dir.path(), study, log, &summary).unwrap();
    for f in [
        "trajectory.csv",
        "summary.json",
        "world.toml",
        "plot.png",
        "report.html",
    ] {
        assert!(dir.path().join(f).is_file(), "{f} missing");
    }
    let csv = std::fs::read_to_string(dir.path().join("trajectory.csv")).unwrap();
    let rows = csv.lines().count() - 1;
    let json = std::fs::read_to_string(dir.path().join("summary.json")).unwrap();
    (dir, rows, serde_json::from_str(&json).unwrap())
}

#[test]
fn a_huge_disturbance_mid_run_ends_failed_with_complete_files() {
    // An impulse of 1e50 N s on the pole at t = 0.5 s throws the state far out of its bounds.
    let path = world_path("cart_pendulum_pid.toml");
    let text = std::fs::read_to_string(&path).unwrap()
        + "\n[[disturbance]]\nkind = \"impulse\"\nlink = \"pole\"\ntime = 0.5\n\
           impulse = [1e50, 0.0, 0.0]\nangular_impulse = [0.0, 0.0, 0.0]\n";
    let study = Study::from_text(&text, &path, &["sim.duration=2.0"]).unwrap();
    let log = study.run(ControllerKind::Lqr).unwrap();
    let RunStatus::Failed(reason) = &log.status else {
        panic!("{:?}", log.status)
    };
    assert!(
        reason.contains("non-finite") || reason.contains(" > "),
        "{reason}"
    );
    // Every control period up to the one the state left its bounds in.
    let period = study.scenario().period;
    let last = log.records.last().unwrap().t;
    assert!(last >= 0.5 - 1e-9 && last < 0.5 + 2.0 * period, "{last}");
    let (_dir, rows, summary) = written(&study, &log);
    assert_eq!(rows, log.records.len());
    let status = summary["status"].as_str().unwrap();
    assert_eq!(status, format!("failed: {reason}"));
}

#[test]
fn a_controller_model_failing_mid_run_ends_controller_error_with_complete_files() {
    let study = common::load("satellite_square.toml", &["sim.duration=1.0"]);
    let rig = study.rig();
    let names: Vec<String> = study.reference().iter().map(|(n, _)| n.clone()).collect();
    let signals = rig.signals(&names);
    let rig_model = rig.model().unwrap();
    // Inverse dynamics makes six model queries a step: fail from step 40 on.
    let (model, switch) = FailingModel::new(rig_model.model.clone());
    switch.set_after(6 * 40, Failure::Error);
    let spec = study
        .scenario()
        .controller(ControllerKind::InverseDynamics)
        .unwrap();
    let settings = match &spec {
        mpc_testbed::world::ControllerSpec::InverseDynamics(s) => s.clone(),
        other => panic!("{other:?}"),
    };
    let controller = InverseDynamics::new(&signals, &settings, Box::new(model)).unwrap();
    let built = Built {
        controller: Box::new(controller),
        state_map: Some(rig_model.state_map.clone()),
    };
    let log = sim::run(study.scenario(), rig, study.reference(), spec, built).unwrap();
    let steps = study.scenario().steps;
    assert_eq!(
        log.records.len(),
        steps,
        "the run goes on with the fallback"
    );
    assert_eq!(log.model_error_steps, steps - 40);
    let RunStatus::ControllerError(reason) = &log.status else {
        panic!("{:?}", log.status)
    };
    let error = FailingModel::<RigidBodyModel>::error().to_string();
    assert!(
        reason.contains(&format!("model error in {} steps", steps - 40))
            && reason.contains("t = 0.4000 s")
            && reason.contains(&error),
        "{reason}"
    );
    // The fallback is zero effort.
    assert!(log.records[40..]
        .iter()
        .all(|r| r.u.iter().all(|&u| u == 0.0)));
    assert!(log.records[..40]
        .iter()
        .all(|r| r.u.iter().any(|&u| u != 0.0)));
    let (_dir, rows, summary) = written(&study, &log);
    assert_eq!(rows, steps);
    assert_eq!(summary["model_error_steps"], steps - 40);
    assert!(summary["status"]
        .as_str()
        .unwrap()
        .starts_with("controller_error: model error"));
}

#[test]
fn inverse_dynamics_applies_zero_on_a_model_error_and_recovers() {
    let study = common::load("satellite_square.toml", &[]);
    let rig = study.rig();
    let names: Vec<String> = study.reference().iter().map(|(n, _)| n.clone()).collect();
    let signals = rig.signals(&names);
    let rig_model = rig.model().unwrap();
    let (model, switch) = FailingModel::new(rig_model.model.clone());
    let settings = InverseDynamicsSettings {
        frame: "tip".into(),
        axes: vec!["x".into(), "y".into()],
        kp: vec![400.0],
        kd: vec![40.0],
        damping: 1e-9,
    };
    let mut c = InverseDynamics::new(&signals, &settings, Box::new(model)).unwrap();
    let x = rig_model.state_map.state(rig.initial_signals());
    let obs = Observation {
        y: rig.initial_signals().clone(),
        x,
    };
    let reference = Preview {
        dt: signals.period,
        values: vec![DVector::from_vec(vec![0.45, 0.6]); c.preview_len()],
    };
    let good = c.step(0.0, &obs, &reference).unwrap();
    assert_eq!(good.diag.status, SolveStatus::NotApplicable);
    assert!(good.u.iter().any(|&u| u != 0.0));
    for failure in [Failure::Error, Failure::Nan] {
        switch.set(failure);
        let cmd = c.step(0.01, &obs, &reference).unwrap();
        assert_eq!(cmd.u, DVector::zeros(2), "{failure:?}");
        match failure {
            Failure::Error => assert!(
                matches!(&cmd.diag.status, SolveStatus::ModelError(r) if r.contains("applied zero")),
                "{:?}",
                cmd.diag.status
            ),
            _ => assert!(
                matches!(&cmd.diag.status, SolveStatus::Fallback(r) if r.contains("applied zero")),
                "{:?}",
                cmd.diag.status
            ),
        }
    }
    switch.set(Failure::None);
    let cmd = c.step(0.02, &obs, &reference).unwrap();
    assert_eq!(cmd.diag.status, SolveStatus::NotApplicable, "recovers");
}

#[test]
fn floating_root_linearised_at_an_all_zero_state_is_an_input_error() {
    let dir = tempfile::tempdir().unwrap();
    let world = dir.path().join("floating_mpc.toml");
    let urdf = root().join("assets/planar_satellite.urdf");
    // q: base position, quaternion, two joints; v: base twist, two joints.
    let zeros = vec!["0.0"; 9 + 8].join(", ");
    std::fs::write(
        &world,
        format!(
            "name = \"floating_mpc\"\n[robot]\nurdf = {urdf:?}\nroot = \"floating\"\n\
             [physics]\ngravity = [0.0, 0.0, 0.0]\n[sim]\nduration = 0.1\ncontrol_period = 0.01\n\
             [controller]\nkind = \"lqr\"\n[controller.lqr]\nmodel = {{ source = \"linearize\", x0 = [{zeros}] }}\n\
             q = [1.0]\nr = [1.0]\n"
        ),
    )
    .unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args(["run", world.to_str().unwrap(), "--out"])
        .arg(dir.path().join("out"))
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(
        stderr.contains("base.qw") && stderr.contains("quaternion") && stderr.contains("model.x0"),
        "{stderr}"
    );
}

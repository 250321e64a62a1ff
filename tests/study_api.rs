//! The library API a robustness test uses: a world loaded, or built in code from a loaded one,
//! runs the same; a run folder records the effective world and the controller as it ran, and
//! both read back to the same run.

use mpc_testbed::report::{summarize, trajectory_csv, write_run};
use mpc_testbed::study::Study;
use mpc_testbed::world::{ControllerKind, ControllerSpec, Scenario, NO_OVERRIDES};
use std::path::{Path, PathBuf};

fn world(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(name)
}

#[test]
fn a_world_built_in_code_runs_like_its_file() {
    let set = ["sim.duration=1", "sensors.noise.pole.q=0.001"];
    let file = world("cart_pendulum_pid.toml");
    let loaded = Study::load(&file, &set).unwrap();
    let scenario = Scenario::load(&file, &set).unwrap();
    let built = Study::from_world(&scenario.world, &file, NO_OVERRIDES).unwrap();
    for kind in [ControllerKind::Pid, ControllerKind::Lqr] {
        let a = trajectory_csv(&loaded.run(kind).unwrap());
        let b = trajectory_csv(&built.run(kind).unwrap());
        assert_eq!(a, b, "{kind}");
    }
    // A typed edit is an override.
    let mut w = scenario.world.clone();
    w.sim.duration = 0.5;
    let edited = Study::from_world(&w, &file, NO_OVERRIDES).unwrap();
    let by_set = Study::load(&file, &["sim.duration=0.5", set[1]]).unwrap();
    assert_eq!(
        trajectory_csv(&edited.run(ControllerKind::Pid).unwrap()),
        trajectory_csv(&by_set.run(ControllerKind::Pid).unwrap())
    );
}

#[test]
fn a_run_folder_records_the_world_and_the_controller_it_ran() {
    let dir = tempfile::tempdir().unwrap();
    // The tuned PID: controller.toml holds the tuned gains, no tune table.
    let file = world("cart_pendulum_step.toml");
    let study = Study::load(&file, &["sim.duration=2"]).unwrap();
    let log = study.run(ControllerKind::Pid).unwrap();
    write_run(dir.path(), &study, &log, &summarize(&study, &log)).unwrap();
    let text = std::fs::read_to_string(dir.path().join("world.toml")).unwrap();
    assert_eq!(text, study.scenario().text());
    assert!(text.contains("duration = 2"), "{text}");
    let controller = std::fs::read_to_string(dir.path().join("controller.toml")).unwrap();
    let spec: ControllerSpec = toml::from_str(&controller).unwrap();
    assert_eq!(spec, log.spec);
    let ControllerSpec::Pid(table) = &spec else {
        panic!("{controller}")
    };
    assert!(table.tune.is_none(), "{controller}");
    let k = log
        .controller_report
        .iter()
        .find(|(n, _)| n == "loop2.kp")
        .unwrap()
        .1;
    assert_eq!(table.loops[2].kp, k);
    // The recorded world, with the recorded controller, reruns the same trajectory.
    let again = Study::from_text(&text, &file, NO_OVERRIDES).unwrap();
    let rerun = again.run_spec(&spec).unwrap();
    assert_eq!(trajectory_csv(&rerun), trajectory_csv(&log));
}

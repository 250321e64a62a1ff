//! Runs are reproducible: every world in `worlds/`, under every controller it has a table for,
//! gives a byte-identical `trajectory.csv` when run twice (wall-clock timings live in
//! `solve_times.csv`, not in the trajectory).

mod common;

use common::world_files;
use mpc_testbed::report::trajectory_csv;
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use std::path::Path;

#[test]
fn every_world_and_controller_gives_the_same_trajectory_twice() {
    let mut runs = 0;
    let mut differ = Vec::new();
    for file in world_files() {
        let study = Study::load(&file, mpc_testbed::world::NO_OVERRIDES)
            .unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let table = &study.scenario().world.controller;
        for kind in ControllerKind::ALL {
            // Feedforward needs no table; it runs only where it is the world's own kind.
            let named = kind != ControllerKind::Feedforward || table.kind == kind;
            if table.spec(kind).is_none() || !named {
                continue;
            }
            // As `run --controller kind` builds it: inside the world's cascade when it has one.
            let spec = study
                .scenario()
                .controller(kind)
                .unwrap_or_else(|e| panic!("{} ({kind}): {e}", file.display()));
            let csv = |_| {
                let log = study
                    .run_spec(&spec)
                    .unwrap_or_else(|e| panic!("{} ({kind}): {e}", file.display()));
                trajectory_csv(&log)
            };
            let (a, b) = (csv(0), csv(1));
            runs += 1;
            if a != b {
                let line = a
                    .split(|&c| c == b'\n')
                    .zip(b.split(|&c| c == b'\n'))
                    .position(|(x, y)| x != y)
                    .unwrap_or(0);
                differ.push(format!("{} ({kind}): line {}", file.display(), line + 1));
            }
        }
    }
    assert!(runs >= 20, "only {runs} world/controller pairs ran");
    assert!(
        differ.is_empty(),
        "not reproducible:\n{}",
        differ.join("\n")
    );
}

/// The sample that once differed: nmpc's per-part timings were columns of the trajectory.
#[test]
fn nmpc_run_files_are_byte_identical_through_the_binary() {
    let dir = tempfile::tempdir().unwrap();
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/pendulum_tracking.toml");
    let run = |name: &str| {
        let out = dir.path().join(name);
        let status = std::process::Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
            .arg("run")
            .arg(&world)
            .args(["--controller", "nmpc", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(status.status.success(), "{status:?}");
        out
    };
    let (a, b) = (run("a"), run("b"));
    let read = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap();
    assert_eq!(read(&a, "trajectory.csv"), read(&b, "trajectory.csv"));
    let times = String::from_utf8(read(&a, "solve_times.csv")).unwrap();
    assert!(
        times.starts_with("t,solve_time_s,ctrl.linearize_s,ctrl.qp_s,ctrl.line_search_s\n"),
        "{}",
        times.lines().next().unwrap_or_default()
    );
}

/// Every trajectory.csv under a sweep folder, by its path below `cases/`.
fn sweep_trajectories(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    for case in std::fs::read_dir(dir.join("cases")).unwrap().flatten() {
        for run in std::fs::read_dir(case.path()).unwrap().flatten() {
            let f = run.path().join("trajectory.csv");
            if f.is_file() {
                let key = format!(
                    "{}/{}",
                    case.file_name().to_string_lossy(),
                    run.file_name().to_string_lossy()
                );
                out.insert(key, std::fs::read(f).unwrap());
            }
        }
    }
    out
}

#[test]
fn a_sweep_writes_the_same_trajectories_with_any_number_of_jobs() {
    use mpc_testbed::sweep::{self, parse_values, Options, SweepDef};
    // Noisy sensors (the draws come from each case's sim.seed) and two controllers, one of
    // them estimating its model online.
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/gpc_macgregor.toml");
    let def = SweepDef {
        world: world.clone(),
        controllers: vec!["gpc".into(), "epsac".into()],
        set: vec!["sim.duration=40".into()],
        axes: vec![
            parse_values("sim.seed=1,2,3").unwrap(),
            parse_values("sensors.noise.y.y=0.02,0.1").unwrap(),
        ],
        monte_carlo: None,
        metric: "error_mean".into(),
    };
    let tmp = tempfile::tempdir().unwrap();
    let mut folders = Vec::new();
    for jobs in [1, 3] {
        let out = tmp.path().join(format!("jobs{jobs}"));
        let opts = Options {
            jobs: Some(jobs),
            out: Some(out.clone()),
            ..Options::default()
        };
        let r = sweep::run(&def, &opts).unwrap();
        assert_eq!(r.failed(), 0, "{:?}", r.rows);
        folders.push(sweep_trajectories(&out));
    }
    assert_eq!(folders[0].len(), 12, "6 cases x 2 controllers");
    assert_eq!(folders[0], folders[1], "trajectories depend on --jobs");
    // And each is the trajectory of a plain run with the case's overrides.
    for case in def.cases() {
        let mut set = def.set.clone();
        set.extend(case.overrides());
        let study = Study::load(&world, &set).unwrap();
        for kind in [ControllerKind::Gpc, ControllerKind::Epsac] {
            let csv = trajectory_csv(&study.run(kind).unwrap());
            let key = format!("{}/{}", case.id, kind.name());
            assert!(folders[0][&key] == csv, "{key} differs from its run");
        }
    }
}

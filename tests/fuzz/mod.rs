//! Shared pieces of the fuzz tests (tests/fuzz_*.rs): generators, the in-process checks each
//! case goes through, and the regression inputs kept in tests/fuzz_regressions/.
#![allow(dead_code)]

pub mod urdf_gen;
pub mod world_gen;

use mpc_testbed::model::{report_for_model, Model};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, SolverOptions};
use mpc_testbed::robot::package::PackagePaths;
use mpc_testbed::robot::{parse_urdf_str, LoadOptions, RootJoint};
use proptest::test_runner::Config;
use std::path::{Path, PathBuf};

/// Cases of a quick run (the suite), or `FUZZ_CASES` when set (a campaign).
pub fn config(quick: u32) -> Config {
    let cases = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(quick);
    Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 2000,
        ..Config::default()
    }
}

/// Where the fuzzed URDF "lives" (relative meshes resolve against its folder; none exist).
pub fn fake_urdf_path() -> PathBuf {
    std::env::temp_dir()
        .join("mpc-testbed-fuzz")
        .join("robot.urdf")
}

/// One URDF case in process: parse and validate; when it loads, build the model for every root
/// and evaluate its dynamics report, and build the plant and step it. Any outcome but a panic
/// is accepted; a loaded robot must give finite readings or report where they went non-finite.
pub fn check_urdf(text: &str) {
    let options = LoadOptions {
        default_inertial: None,
        packages: Some(PackagePaths {
            ros_package_path: Vec::new(),
            prefixes: Vec::new(),
        }),
    };
    let Ok(robot) = parse_urdf_str(text, &fake_urdf_path(), &options) else {
        return;
    };
    for root in [RootJoint::Fixed, RootJoint::Floating, RootJoint::Planar] {
        if let Ok(model) = Model::new(&robot, root) {
            let q = model.neutral();
            let _ = report_for_model(&model, q.as_slice(), &vec![0.0; model.nv], &[]);
        }
    }
    let n = robot.moving_joints().len();
    let cfg = PlantConfig {
        root: RootJoint::Fixed,
        gravity: nalgebra::Vector3::new(0.0, 0.0, -9.81),
        dt: 1e-3,
        solver_iterations: 4,
        solver: SolverOptions::default(),
        ground: None,
    };
    if let Ok(mut plant) = Plant::new(&robot, &cfg, &InitialState::zero(n)) {
        let u = vec![1.0; plant.actuated_names().len()];
        for _ in 0..3 {
            plant.step(&u, &[]);
        }
        let finite = plant.q().iter().chain(&plant.v()).all(|x| x.is_finite());
        assert!(
            finite || plant.non_finite().is_some(),
            "non-finite plant state not reported"
        );
    }
}

/// The files of tests/fuzz_regressions/ with extension `ext`, sorted.
pub fn regressions(ext: &str) -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_regressions");
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|d| d.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    files.retain(|p| p.extension().is_some_and(|e| e == ext));
    files.sort();
    files
}

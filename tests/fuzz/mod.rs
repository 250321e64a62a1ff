//! Shared pieces of the fuzz tests (tests/fuzz_*.rs): generators, the in-process checks each
//! case goes through, and the regression inputs kept in tests/fuzz_regressions/.
#![allow(dead_code)]

pub mod urdf_gen;
pub mod world_gen;

use mpc_testbed::model::{report_for_model, Model};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, SolverOptions};
use mpc_testbed::robot::package::PackagePaths;
use mpc_testbed::robot::{parse_urdf_str, LoadOptions, RootJoint};
use proptest::test_runner::{Config, RngSeed};
use std::path::{Path, PathBuf};

/// The bound on one case (ms), `FUZZ_CASE_TIMEOUT_MS` when set. A case takes milliseconds;
/// the bound only has to tell a hang from a loaded machine.
pub fn case_timeout_ms() -> u32 {
    std::env::var("FUZZ_CASE_TIMEOUT_MS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(30_000)
}

/// The seed of a quick run: the suite draws the same cases on every machine, so a red run is
/// the change's and can be repeated; campaigns draw new ones.
const QUICK_SEED: u64 = 0x6d70_632d_7465_7374;

/// A quick run of `cases` (the suite) on [`QUICK_SEED`], or `FUZZ_CASES` cases when set. See
/// [`campaign`] for the time bound on each case.
pub fn config(cases: u32) -> Config {
    let seeded = std::env::var_os("PROPTEST_RNG_SEED").is_none();
    let mut c = campaign(cases);
    if seeded {
        c.rng_seed = RngSeed::Fixed(QUICK_SEED);
    }
    c
}

/// A campaign of `cases` (or `FUZZ_CASES`) on a random seed (or `PROPTEST_RNG_SEED`), each case
/// bounded in time: with a `timeout`, proptest runs the cases in a child process (the test
/// binary run again on this one test) and kills it when a case goes a whole bound without
/// finishing; the case fails, and is shrunk and reported with its input, instead of hanging the
/// test. A case that aborts the process (a stack overflow) is reported the same way.
pub fn campaign(cases: u32) -> Config {
    let cases = std::env::var("FUZZ_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(cases);
    Config {
        cases,
        failure_persistence: None,
        max_shrink_iters: 2000,
        timeout: case_timeout_ms(),
        ..Config::default()
    }
}

/// Runs `cmd` (stdout and stderr captured), killing it after `limit`: the output, or a message
/// naming the bound when it had to be killed.
pub fn output_within(
    cmd: &mut std::process::Command,
    limit: std::time::Duration,
) -> Result<std::process::Output, String> {
    use std::io::Read;
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .map_err(|e| format!("cannot start: {e}"))?;
    let drain = |mut r: Box<dyn Read + Send>| {
        std::thread::spawn(move || {
            let mut buf = Vec::new();
            let _ = r.read_to_end(&mut buf);
            buf
        })
    };
    let out = drain(Box::new(child.stdout.take().expect("piped")));
    let err = drain(Box::new(child.stderr.take().expect("piped")));
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().map_err(|e| e.to_string())? {
            break s;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return Err(format!("still running after {limit:?}: killed"));
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    };
    Ok(std::process::Output {
        status,
        stdout: out.join().unwrap_or_default(),
        stderr: err.join().unwrap_or_default(),
    })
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

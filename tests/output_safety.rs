//! What a run leaves behind when it is stopped or cannot write: SIGINT / SIGTERM give complete
//! files and an `interrupted` status; an `--out` that is a file or cannot be written gives exit 2
//! and no partial folder; two runs into one folder leave one run's files, not a mix.

use mpc_testbed::report::publish::publish;
use mpc_testbed::report::WriteError;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn world() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_step.toml")
}

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
}

/// Data rows of a run folder's trajectory.csv and its summary.json.
fn read_run(dir: &Path) -> (usize, serde_json::Value) {
    let csv = std::fs::read_to_string(dir.join("trajectory.csv")).unwrap();
    let json = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    (
        csv.lines().count() - 1,
        serde_json::from_str(&json).unwrap(),
    )
}

#[test]
fn a_terminated_run_writes_complete_files_and_says_it_was_interrupted() {
    for signal in ["-TERM", "-INT"] {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("out");
        // 1e5 s of simulated time: minutes of work, stopped after a moment.
        let mut child = bin()
            .arg("run")
            .arg(world())
            .args([
                "--controller",
                "lqr",
                "--set",
                "sim.duration=100000",
                "--out",
            ])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap();
        std::thread::sleep(Duration::from_millis(1500));
        let killed = Command::new("kill")
            .args([signal, &child.id().to_string()])
            .status()
            .unwrap();
        assert!(killed.success());
        let start = Instant::now();
        let status = child.wait().unwrap();
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "{signal}: did not stop"
        );
        assert_eq!(status.code(), Some(130), "{signal}");
        let (rows, summary) = read_run(&out);
        let text = summary["status"].as_str().unwrap();
        let name = if signal == "-TERM" {
            "SIGTERM"
        } else {
            "SIGINT"
        };
        assert!(
            text.starts_with(&format!("interrupted: {name} at t = ")),
            "{text}"
        );
        assert!(rows > 0);
        assert_eq!(summary["steps"].as_u64().unwrap() as usize, rows);
        for f in [
            "world.toml",
            "controller.toml",
            "plot.png",
            "report.html",
            "solve_times.csv",
        ] {
            assert!(out.join(f).is_file(), "{signal}: {f} missing");
        }
    }
}

/// Runs the world briefly into `out`; returns the exit code and stderr.
fn short_run(out: &Path, set: &str) -> (Option<i32>, String) {
    let o = bin()
        .arg("run")
        .arg(world())
        .args(["--controller", "lqr", "--set", set, "--out"])
        .arg(out)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn an_out_that_is_a_file_exits_2_and_leaves_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("out");
    std::fs::write(&file, "mine").unwrap();
    let (code, stderr) = short_run(&file, "sim.duration=0.1");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("not a folder"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine");
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "left something behind"
    );
}

#[test]
fn an_out_that_cannot_be_written_exits_2_with_no_partial_folder() {
    // Below a file no folder can be made.
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("file"), "x").unwrap();
    let (code, stderr) = short_run(&dir.path().join("file/out"), "sim.duration=0.1");
    assert_eq!(code, Some(2), "{stderr}");
    assert!(stderr.contains("cannot write results"), "{stderr}");
}

#[test]
fn a_write_that_fails_midway_leaves_neither_the_folder_nor_its_parts() {
    // What a full disk does: some files written, then an error.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let r = publish(&out, |tmp| {
        std::fs::write(tmp.join("trajectory.csv"), "t\n0\n").unwrap();
        Err(WriteError::Io {
            path: tmp.join("summary.json"),
            source: std::io::Error::other("No space left on device"),
        })
    });
    assert!(r.unwrap_err().to_string().contains("No space left"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An earlier run's folder survives a failed rewrite whole.
    publish(&out, |tmp| {
        std::fs::write(tmp.join("a"), "first").map_err(|source| WriteError::Io {
            path: tmp.join("a"),
            source,
        })
    })
    .unwrap();
    let _ = publish(&out, |_| {
        Err(WriteError::Encode {
            path: out.clone(),
            message: "no".into(),
        })
    });
    assert_eq!(std::fs::read_to_string(out.join("a")).unwrap(), "first");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
}

#[test]
fn two_runs_into_one_folder_leave_one_complete_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let spawn = |duration: &str| {
        bin()
            .arg("run")
            .arg(world())
            .args([
                "--controller",
                "lqr",
                "--set",
                &format!("sim.duration={duration}"),
                "--out",
            ])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    for _ in 0..3 {
        let (mut a, mut b) = (spawn("2.0"), spawn("3.0"));
        assert!(a.wait().unwrap().success() && b.wait().unwrap().success());
        let (rows, summary) = read_run(&out);
        // Every file of the folder is from the same run: the trajectory's length and the
        // summary's step count agree, and so does the world it echoes.
        assert_eq!(summary["steps"].as_u64().unwrap() as usize, rows);
        let world = std::fs::read_to_string(out.join("world.toml")).unwrap();
        let duration = if rows == 100 { "2.0" } else { "3.0" };
        assert!(rows == 100 || rows == 150, "{rows}");
        assert!(
            world.contains(&format!("duration = {duration}")),
            "{rows} rows, {world}"
        );
        // Nothing hidden is left beside it.
        let names: Vec<String> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["out".to_string()]);
    }
}

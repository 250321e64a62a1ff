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

/// `mpc-testbed <command> <world> <args> --out <out>` started in the background, output dropped.
fn spawn_quiet(command: &str, args: &[&str], out: &Path) -> std::process::Child {
    bin()
        .arg(command)
        .arg(world())
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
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
        let started = Instant::now();
        let code = stop(&mut child, signal, || {
            started.elapsed() > Duration::from_millis(1000)
        });
        assert_eq!(code, Some(130), "{signal}");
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
    let r = publish(&out, "a", |tmp| {
        std::fs::write(tmp.join("trajectory.csv"), "t\n0\n").unwrap();
        Err(WriteError::Io {
            path: tmp.join("summary.json"),
            source: std::io::Error::other("No space left on device"),
        })
    });
    assert!(r.unwrap_err().to_string().contains("No space left"));
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    // An earlier run's folder survives a failed rewrite whole.
    publish(&out, "a", |tmp| {
        std::fs::write(tmp.join("a"), "first").map_err(|source| WriteError::Io {
            path: tmp.join("a"),
            source,
        })
    })
    .unwrap();
    let _ = publish(&out, "a", |_| {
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
        let duration = format!("sim.duration={duration}");
        spawn_quiet("run", &["--controller", "lqr", "--set", &duration], &out)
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

/// Every command that writes a folder, with `--out` set to `out` (a bad one: the folder is
/// checked before any work).
fn commands(out: &Path) -> Vec<(&'static str, Command)> {
    let w = |name: &str| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name)
    };
    let mut list = Vec::new();
    let mut c = bin();
    c.arg("run")
        .arg(world())
        .args(["--set", "sim.duration=0.1"]);
    list.push(("run", c));
    let mut c = bin();
    c.arg("compare")
        .arg(world())
        .args(["--controllers", "lqr,mpc", "--set", "sim.duration=0.1"]);
    list.push(("compare", c));
    let mut c = bin();
    c.arg("plan").arg(w("satellite_point_to_point.toml"));
    list.push(("plan", c));
    let mut c = bin();
    c.arg("identify").arg(w("gpc_camacho_bordons.toml"));
    list.push(("identify", c));
    let mut c = bin();
    c.arg("sweep").arg(world()).args([
        "--controllers",
        "lqr",
        "--values",
        "sim.seed=0,1",
        "--set",
        "sim.duration=0.1",
    ]);
    list.push(("sweep", c));
    let mut c = bin();
    c.arg("merge").arg(out.with_extension("shard-a"));
    list.push(("merge", c));
    for (_, c) in &mut list {
        c.arg("--out").arg(out);
    }
    list
}

fn exit_and_stderr(mut c: Command) -> (Option<i32>, String) {
    let o = c.output().unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn every_command_refuses_an_out_that_is_a_file_or_below_one_and_leaves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("out");
    std::fs::write(&file, "mine").unwrap();
    for (name, c) in commands(&file) {
        let (code, stderr) = exit_and_stderr(c);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(stderr.contains("not a folder"), "{name}: {stderr}");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), "mine", "{name}");
        assert_eq!(names(dir.path()), ["out"], "{name} left something behind");
    }
    for (name, c) in commands(&file.join("sub/out")) {
        let (code, stderr) = exit_and_stderr(c);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(stderr.contains("cannot write results"), "{name}: {stderr}");
        assert_eq!(names(dir.path()), ["out"], "{name} left something behind");
    }
}

#[test]
fn every_command_refuses_to_replace_a_folder_of_other_files() {
    // `--out ~/Documents` must not empty it: only an empty folder or one the same command
    // wrote (it holds that command's marker file) is replaced.
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("mine");
    std::fs::create_dir(&out).unwrap();
    std::fs::write(out.join("notes.txt"), "keep").unwrap();
    for (name, c) in commands(&out) {
        let (code, stderr) = exit_and_stderr(c);
        assert_eq!(code, Some(2), "{name}: {stderr}");
        assert!(stderr.contains("not replaced"), "{name}: {stderr}");
        assert_eq!(names(&out), ["notes.txt"], "{name}");
        assert_eq!(names(dir.path()), ["mine"], "{name} left something behind");
    }
}

#[test]
fn plan_identify_and_compare_write_their_folder_whole_and_replace_their_own() {
    let dir = tempfile::tempdir().unwrap();
    let w = |name: &str| {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("worlds")
            .join(name)
    };
    let out = dir.path().join("id");
    for _ in 0..2 {
        let mut c = bin();
        c.arg("identify")
            .arg(w("gpc_camacho_bordons.toml"))
            .arg("--out")
            .arg(&out);
        let (code, stderr) = exit_and_stderr(c);
        assert_eq!(code, Some(0), "{stderr}");
        assert_eq!(names(&out), ["model.toml", "response.csv"]);
    }
    let out = dir.path().join("cmp");
    for _ in 0..2 {
        let mut c = bin();
        c.arg("compare")
            .arg(world())
            .args([
                "--controllers",
                "lqr,mpc",
                "--set",
                "sim.duration=0.2",
                "--out",
            ])
            .arg(&out);
        let (code, stderr) = exit_and_stderr(c);
        assert_eq!(code, Some(0), "{stderr}");
        let n = names(&out);
        for f in ["compare.md", "compare.csv", "report.html", "lqr", "mpc"] {
            assert!(n.contains(&f.to_string()), "{f} missing: {n:?}");
        }
    }
    assert_eq!(names(dir.path()), ["cmp", "id"], "hidden parts left");
}

/// Sends `signal` to `child` once `ready` holds (or after 60 s), waits; the exit code.
fn stop(child: &mut std::process::Child, signal: &str, ready: impl Fn() -> bool) -> Option<i32> {
    let start = Instant::now();
    while !ready() && start.elapsed() < Duration::from_secs(60) {
        std::thread::sleep(Duration::from_millis(50));
    }
    // Well into the long case or run.
    std::thread::sleep(Duration::from_millis(500));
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
    status.code()
}

#[test]
fn an_interrupted_compare_writes_the_runs_so_far_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("cmp");
    let args = ["--controllers", "lqr,mpc", "--set", "sim.duration=100000"];
    let mut child = spawn_quiet("compare", &args, &out);
    let start = Instant::now();
    let code = stop(&mut child, "-INT", || {
        start.elapsed() > Duration::from_millis(1500)
    });
    assert_eq!(code, Some(130));
    // lqr was under way: its folder is complete and says it was interrupted; mpc never ran.
    let (rows, summary) = read_run(&out.join("lqr"));
    let status = summary["status"].as_str().unwrap();
    assert!(
        status.starts_with("interrupted: SIGINT at t = "),
        "{status}"
    );
    assert_eq!(summary["steps"].as_u64().unwrap() as usize, rows);
    assert!(!out.join("mpc").exists());
    let md = std::fs::read_to_string(out.join("compare.md")).unwrap();
    assert!(md.contains("interrupted: SIGINT at t = "), "{md}");
    assert!(md.contains("in lqr; not run: mpc"), "{md}");
    let csv = std::fs::read_to_string(out.join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    assert_eq!(names(dir.path()), ["cmp"], "hidden parts left");
}

#[test]
fn an_interrupted_sweep_keeps_the_finished_cases_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("sw");
    // Case 0 is short, case 1 long: stopped while case 1 runs.
    let args = [
        "--controllers",
        "lqr",
        "--values",
        "sim.duration=0.2,100000",
        "--jobs",
        "1",
    ];
    let mut child = spawn_quiet("sweep", &args, &out);
    let first = out.join("cases/c0000/case.json");
    assert_eq!(stop(&mut child, "-TERM", || first.is_file()), Some(130));
    assert_eq!(
        names(&out.join("cases")),
        ["c0000"],
        "the stopped case kept"
    );
    let md = std::fs::read_to_string(out.join("sweep.md")).unwrap();
    assert!(
        md.starts_with("interrupted: SIGTERM: 1 of 2 cases finished; --resume runs the rest"),
        "{md}"
    );
    let csv = std::fs::read_to_string(out.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 2, "{csv}");
    let (rows, summary) = read_run(&out.join("cases/c0000/lqr"));
    assert_eq!(summary["status"], "ok");
    assert_eq!(rows, 10);
}

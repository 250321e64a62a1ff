//! `mpc-testbed sweep` and `merge` as a user runs them: the rows do not depend on --jobs, shards
//! run as separate processes with the index in the variable each scheduler sets
//! (SLURM_ARRAY_TASK_ID, JOB_COMPLETION_INDEX) merge to the unsharded sweep, a sweep killed
//! part-way completes with --resume with no duplicate rows, and a case whose world does not load
//! is a failed row, not the end of the sweep. deploy/slurm_sweep.sh runs as Slurm would run its
//! array tasks.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"));
    for v in ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"] {
        c.env_remove(v);
    }
    c
}

fn world() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_pid.toml")
}

/// 3 x 3 cases, two controllers; model mass -1 does not load (a failed row per controller).
const GRID: &[&str] = &[
    "--controllers",
    "pid,lqr",
    "--grid",
    "plant.mismatch.mass=0.9:1.1:3",
    "--values",
    "model.mismatch.mass=1.2,-1,0.8",
    "--set",
    "sim.duration=1",
];

fn sweep(out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("sweep")
        .arg(world())
        .args(GRID)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// sweep.csv without its wall-time columns (the last three).
fn rows(dir: &Path) -> Vec<Vec<String>> {
    let mut r = csv::Reader::from_path(dir.join("sweep.csv")).unwrap();
    let header = r.headers().unwrap().clone();
    let last: Vec<&str> = header.iter().skip(header.len() - 3).collect();
    assert_eq!(last, ["run_time_s", "solve_mean_us", "solve_p95_us"]);
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            rec.iter().take(rec.len() - 3).map(String::from).collect()
        })
        .collect()
}

fn text(dir: &Path, name: &str) -> String {
    std::fs::read_to_string(dir.join(name)).unwrap()
}

fn check_complete(dir: &Path) {
    let r = rows(dir);
    assert_eq!(r.len(), 18, "9 cases x 2 controllers");
    let keys: BTreeSet<(String, String)> = r.iter().map(|x| (x[0].clone(), x[4].clone())).collect();
    assert_eq!(keys.len(), 18, "no duplicate (case, controller)");
    let status = |i: usize| r[i][5].as_str();
    for (i, row) in r.iter().enumerate() {
        // model.mismatch.mass is column 3; -1 cases fail to load, the others run ok.
        let expected = if row[3] == "-1" { "error" } else { "ok" };
        assert_eq!(status(i), expected, "{row:?}");
    }
    for e in r.iter().filter(|x| x[5] == "error") {
        assert!(
            e[6].contains("model.mismatch") && e[6].contains("mass must be"),
            "{e:?}"
        );
    }
    for case in keys.iter().map(|k| &k.0) {
        assert!(dir.join("cases").join(case).join("case.json").is_file());
    }
}

#[test]
fn jobs_shards_resume_and_a_failing_case() {
    let tmp = tempfile::tempdir().unwrap();
    let one = tmp.path().join("one");
    let out = sweep(&one, &["--jobs", "1"]);
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    check_complete(&one);
    assert!(text(&one, "sweep.md").contains("| pid | error_mean |"));
    for f in ["sweep.json", "sweep.png", "sweep.svg", "report.html"] {
        assert!(one.join(f).is_file(), "{f}");
    }
    assert!(one.join("cases/c0000/pid/report.html").is_file());
    assert!(text(&one, "report.html").contains("\"kind\":\"heat_maps\""));

    // Two jobs: the same rows and the same sweep.md.
    let two = tmp.path().join("two");
    sweep(&two, &["--jobs", "2"]);
    assert_eq!(rows(&two), rows(&one));
    assert_eq!(text(&two, "sweep.md"), text(&one, "sweep.md"));

    // A folder with a sweep is not overwritten.
    let again = sweep(&two, &[]);
    assert_eq!(again.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&again.stderr).contains("--resume"));

    // Three shards as separate processes, the index from each scheduler's variable.
    let mut dirs = Vec::new();
    for (i, var) in [
        "SLURM_ARRAY_TASK_ID",
        "JOB_COMPLETION_INDEX",
        "SLURM_ARRAY_TASK_ID",
    ]
    .iter()
    .enumerate()
    {
        let d = tmp.path().join(format!("shard{i}"));
        let out = bin()
            .arg("sweep")
            .arg(world())
            .args(GRID)
            .args(["--shard", "env/3", "--jobs", "1", "--out"])
            .arg(&d)
            .env(var, i.to_string())
            .output()
            .unwrap();
        assert!(out.status.code().is_some_and(|c| c <= 1), "{out:?}");
        assert_eq!(rows(&d).len(), 6, "shard {i}: 3 cases x 2");
        dirs.push(d);
    }
    let merged = tmp.path().join("merged");
    let m = bin()
        .arg("merge")
        .args(&dirs)
        .arg("--out")
        .arg(&merged)
        .output()
        .unwrap();
    assert_eq!(
        m.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&m.stderr)
    );
    assert_eq!(rows(&merged), rows(&one));
    assert_eq!(text(&merged, "sweep.md"), text(&one, "sweep.md"));
    check_complete(&merged);
    // A shard missing: merge says which cases are in no folder.
    let part = bin()
        .arg("merge")
        .args(&dirs[..2])
        .arg("--out")
        .arg(tmp.path().join("part"))
        .output()
        .unwrap();
    assert_eq!(part.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&part.stderr).contains("3 of 9 cases"));

    // The shipped Slurm array script, two tasks, then merge.
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("deploy/slurm_sweep.sh");
    let prefix = tmp.path().join("slurm");
    for i in 0..2 {
        let out = Command::new("bash")
            .arg(&script)
            .env("SLURM_ARRAY_TASK_ID", i.to_string())
            .env("SLURM_ARRAY_TASK_COUNT", "2")
            .env_remove("JOB_COMPLETION_INDEX")
            .env("MPC_TESTBED", env!("CARGO_BIN_EXE_mpc-testbed"))
            .env("WORLD", world())
            .env("SWEEP_ARGS", GRID.join(" "))
            .env("OUT", &prefix)
            .output()
            .unwrap();
        assert!(out.status.success(), "{out:?}");
    }
    let slurm_merged = tmp.path().join("slurm-merged");
    bin()
        .arg("merge")
        .args((0..2).map(|i| tmp.path().join(format!("slurm-shard-{i}"))))
        .arg("--out")
        .arg(&slurm_merged)
        .output()
        .unwrap();
    assert_eq!(rows(&slurm_merged), rows(&one));

    // Killed part-way (a slower sweep, one job), then resumed.
    let slow = ["--set", "sim.duration=4", "--jobs", "1"];
    let killed = tmp.path().join("killed");
    let mut child = bin()
        .arg("sweep")
        .arg(world())
        .args(GRID)
        .args(slow)
        .arg("--out")
        .arg(&killed)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let finished = |d: &Path| {
        std::fs::read_dir(d.join("cases"))
            .map(|e| {
                e.flatten()
                    .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
                    .filter(|e| e.path().join("case.json").is_file())
                    .count()
            })
            .unwrap_or(0)
    };
    let start = std::time::Instant::now();
    while finished(&killed) < 2 && start.elapsed().as_secs() < 120 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let kept = finished(&killed);
    assert!(
        (2..9).contains(&kept),
        "{kept} cases finished before the kill"
    );
    assert!(!killed.join("sweep.csv").exists());
    let resumed = bin()
        .arg("sweep")
        .arg(world())
        .args(GRID)
        .args(slow)
        .arg("--resume")
        .arg("--out")
        .arg(&killed)
        .output()
        .unwrap();
    let said = String::from_utf8_lossy(&resumed.stdout);
    assert!(
        said.contains(&format!("9 cases ({} run now", 9 - kept)),
        "{said}"
    );
    check_complete(&killed);
    // The same sweep run whole.
    let whole = tmp.path().join("whole");
    bin()
        .arg("sweep")
        .arg(world())
        .args(GRID)
        .args(slow)
        .arg("--out")
        .arg(&whole)
        .output()
        .unwrap();
    assert_eq!(rows(&killed), rows(&whole));
}

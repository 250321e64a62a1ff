//! `mpc-testbed compare` writes each run's files, the table, the CSV and the plots.

use std::path::Path;
use std::process::Command;

#[test]
fn compare_writes_its_files() {
    let dir = tempfile::tempdir().unwrap();
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/pendulum_tracking.toml");
    let out = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args([
            "compare",
            world.to_str().unwrap(),
            "--controllers",
            "mpc,ampc,lqr",
            "--set",
            "sim.duration=1",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("| controller | status |") && stdout.contains("| ampc | ok |"),
        "{stdout}"
    );
    for kind in ["mpc", "ampc", "lqr"] {
        for f in ["summary.json", "trajectory.csv", "solve_times.csv"] {
            assert!(dir.path().join(kind).join(f).is_file(), "{kind}/{f}");
        }
    }
    let csv = std::fs::read_to_string(dir.path().join("compare.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(csv
        .starts_with("controller,status,solve_mean_us,solve_p95_us,run_time_s,signal,error_mean"));
    let md = std::fs::read_to_string(dir.path().join("compare.md")).unwrap();
    assert!(md.contains("| lqr | ok |"));
    let png = std::fs::read(dir.path().join("compare.png")).unwrap();
    assert_eq!(&png[1..4], b"PNG");
    let svg = std::fs::read_to_string(dir.path().join("compare.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("polyline"));
    // A legend entry per controller, the title naming them all, and the page.
    for kind in ["mpc", "ampc", "lqr"] {
        assert!(
            svg.contains(&format!("{kind}: plant")),
            "no legend for {kind}"
        );
    }
    assert!(svg.contains("pendulum_tracking - mpc, ampc, lqr"));
    let page = std::fs::read_to_string(dir.path().join("report.html")).unwrap();
    assert!(page.contains("\"label\":\"ampc\""));
    // An unknown controller is bad input (exit 2).
    let bad = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .args([
            "compare",
            world.to_str().unwrap(),
            "--controllers",
            "mpc,nope",
            "--out",
        ])
        .arg(dir.path().join("bad"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(2));
}

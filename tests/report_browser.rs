//! report.html in a real browser: headless Chromium (Debian's `chromium`, installed by .ci/run)
//! opens the report of the satellite rendezvous and of the cart-pendulum step. The page loads with
//! no console message and no page error (its own collector, `data-errors`, and Chromium's console
//! log), and the replay advances when played (the frame read from the page is 0 on load and
//! later than 0 after playing). A screenshot of each is kept under target/tmp/report_browser/.
//!
//! Without chromium the test is skipped with a printed reason, unless the environment variable
//! CI is set: in CI it must run.

use std::path::{Path, PathBuf};
use std::process::Command;

fn chromium() -> Option<PathBuf> {
    let from_env = std::env::var_os("CHROMIUM").map(PathBuf::from);
    from_env
        .into_iter()
        .chain(["/usr/bin/chromium", "/usr/bin/chromium-browser"].map(PathBuf::from))
        .find(|p| p.is_file())
}

/// What one headless load of `page` shows: the DOM after `budget_ms` of virtual time and
/// Chromium's log (console messages are logged as `CONSOLE` lines).
fn load(
    browser: &Path,
    page: &Path,
    hash: &str,
    screenshot: Option<&Path>,
    budget_ms: u32,
) -> (String, String) {
    let mut cmd = Command::new(browser);
    cmd.args([
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--no-first-run",
        "--disable-dev-shm-usage",
        "--hide-scrollbars",
        "--enable-logging=stderr",
        "--v=0",
        "--window-size=1300,900",
        "--dump-dom",
    ]);
    cmd.arg(format!("--virtual-time-budget={budget_ms}"));
    if let Some(s) = screenshot {
        cmd.arg(format!("--screenshot={}", s.display()));
    }
    cmd.arg(format!("file://{}{hash}", page.display()));
    cmd.env("DBUS_SESSION_BUS_ADDRESS", "disabled:");
    let out = cmd.output().expect("chromium starts");
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// The value of `attr="..."` on the first element that has it.
fn attr(dom: &str, attr: &str) -> Option<String> {
    let key = format!("{attr}=\"");
    let start = dom.find(&key)? + key.len();
    Some(dom[start..start + dom[start..].find('"')?].to_string())
}

fn check(browser: &Path, world: &str, extra: &[&str]) {
    let art = Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join("report_browser")
        .join(world);
    let _ = std::fs::remove_dir_all(&art);
    let file = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("worlds")
        .join(format!("{world}.toml"));
    let run = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("run")
        .arg(&file)
        .args(extra)
        .arg("--out")
        .arg(&art)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{world}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    let page = art.join("report.html");
    let (still, log0) = load(browser, &page, "", None, 2000);
    let shot = art.join("screenshot.png");
    let (mut played, mut log1) = load(browser, &page, "#play", Some(&shot), 3000);
    if attr(&played, "data-frame").as_deref() == Some("0") {
        // Headless Chromium's animation frames are paced by the compositor, not by virtual time:
        // on a loaded machine the first frames can come late. One load with a longer budget.
        eprintln!("{world}: no frame within 3 s of virtual time; loading again with 10 s");
        (played, log1) = load(browser, &page, "#play", Some(&shot), 10000);
    }
    for (dom, log, what) in [(&still, &log0, "on load"), (&played, &log1, "played")] {
        assert_eq!(
            attr(dom, "data-ready").as_deref(),
            Some("1"),
            "{world} {what}: the page's script did not finish\n{log}"
        );
        assert_eq!(
            attr(dom, "data-errors").as_deref(),
            Some("0"),
            "{world} {what}: page errors\n{dom}"
        );
        let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
        assert!(
            console.is_empty(),
            "{world} {what}: console messages {console:?}"
        );
    }
    let frame = |dom: &str| -> usize {
        attr(dom, "data-frame")
            .and_then(|f| f.parse().ok())
            .expect("the page shows its frame")
    };
    assert_eq!(
        frame(&still),
        0,
        "{world}: a page not played starts at frame 0"
    );
    assert!(frame(&played) > 0, "{world}: the replay did not advance");
    let png = std::fs::read(&shot).expect("screenshot written");
    assert_eq!(&png[1..4], b"PNG");
    eprintln!(
        "{world}: frame {} after playing; screenshot {}",
        frame(&played),
        shot.display()
    );
}

#[test]
fn reports_load_and_play_in_chromium() {
    let Some(browser) = chromium() else {
        if std::env::var_os("CI").is_some() {
            panic!("chromium is required in CI (.ci/run installs Debian's chromium)");
        }
        eprintln!("skipped: no chromium (/usr/bin/chromium); `apt-get install chromium` to run it");
        return;
    };
    let b = browser.clone();
    let sat = std::thread::spawn(move || check(&b, "satellite_rendezvous", &[]));
    check(&browser, "cart_pendulum_step", &["--set", "sim.duration=4"]);
    sat.join().expect("satellite_rendezvous report");
}

/// A sweep folder's page: the same template with heat maps and linked tables; it loads with no
/// error and every heat-map cell links to its case's run report, which exists.
#[test]
fn a_sweep_page_loads_in_chromium() {
    let Some(browser) = chromium() else {
        if std::env::var_os("CI").is_some() {
            panic!("chromium is required in CI (.ci/run installs Debian's chromium)");
        }
        eprintln!("skipped: no chromium (/usr/bin/chromium); `apt-get install chromium` to run it");
        return;
    };
    let art = Path::new(env!("CARGO_TARGET_TMPDIR")).join("report_browser/sweep");
    let _ = std::fs::remove_dir_all(&art);
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/cart_pendulum_step.toml");
    let run = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"))
        .arg("sweep")
        .arg(&world)
        .args(["--controllers", "lqr,mpc", "--set", "sim.duration=1"])
        .args(["--grid", "model.mismatch.mass=0.9:1.1:2"])
        .args(["--grid", "plant.mismatch.mass=0.9:1.1:2", "--out"])
        .arg(&art)
        .output()
        .unwrap();
    assert!(run.status.code().is_some_and(|c| c <= 1), "{run:?}");
    let shot = art.join("screenshot.png");
    let (dom, log) = load(&browser, &art.join("report.html"), "", Some(&shot), 2000);
    assert_eq!(attr(&dom, "data-ready").as_deref(), Some("1"), "{log}");
    assert_eq!(attr(&dom, "data-errors").as_deref(), Some("0"), "{dom}");
    let console: Vec<&str> = log.lines().filter(|l| l.contains(":CONSOLE")).collect();
    assert!(console.is_empty(), "console messages {console:?}");
    let cells = dom.matches("style=\"background: rgb(").count();
    assert_eq!(cells, 8, "2 x 2 cells per controller");
    for case in ["c0000", "c0003"] {
        let link = format!("cases/{case}/mpc/report.html");
        assert!(dom.contains(&link), "{link} not linked");
        assert!(art.join(&link).is_file(), "{link} missing");
    }
    assert_eq!(&std::fs::read(&shot).unwrap()[1..4], b"PNG");
}

//! Fuzzing the `dynamics` command: in process, the model's dynamics report at states of any
//! length and any numbers; through the binary, a sample of `--q/--v/--tau` strings. Every case
//! gives a report or a message (exit 2), never a panic or a hang.

mod fuzz;

use fuzz::urdf_gen::NASTY_NUMBERS;
use mpc_testbed::model::{report_for_model, Model};
use mpc_testbed::robot::{load_urdf, RootJoint};
use proptest::prelude::*;
use std::path::PathBuf;
use std::process::Command;
use std::sync::OnceLock;

fn asset(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("assets")
        .join(name)
}

const ROBOTS: &[&str] = &[
    "pendulum.urdf",
    "cart_pendulum.urdf",
    "planar_satellite.urdf",
];
const ROOTS: [RootJoint; 3] = [RootJoint::Fixed, RootJoint::Floating, RootJoint::Planar];

fn models() -> &'static [Model] {
    static M: OnceLock<Vec<Model>> = OnceLock::new();
    M.get_or_init(|| {
        ROBOTS
            .iter()
            .flat_map(|r| {
                let robot = load_urdf(&asset(r), &Default::default()).unwrap();
                ROOTS
                    .into_iter()
                    .filter_map(move |root| Model::new(&robot, root).ok())
            })
            .collect()
    })
}

/// A number: ordinary, extreme or non-finite.
fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        3 => -10.0..10.0f64,
        1 => prop::sample::select(vec![
            f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MAX, f64::MIN, 1e300, -1e300,
            5e-324, 0.0, -0.0, 1e154, 1e-154,
        ]),
    ]
}

/// A vector of `n` numbers or of a nearby wrong length.
fn vector(n: usize) -> impl Strategy<Value = Vec<f64>> {
    prop_oneof![
        4 => prop::collection::vec(number(), n..=n),
        1 => prop::collection::vec(number(), 0..n + 3),
    ]
}

proptest! {
    #![proptest_config(fuzz::config(3000))]
    #[test]
    fn dynamics_reports_at_any_state_never_panic(
        (m, q, v, tau) in (0..models().len()).prop_flat_map(|m| {
            let model = &models()[m];
            (Just(m), vector(model.nq), vector(model.nv), vector(model.nv))
        })
    ) {
        let _ = report_for_model(&models()[m], &q, &v, &tau);
    }
}

/// A comma-separated list as a user might type it, or not.
fn list_arg() -> impl Strategy<Value = String> {
    prop::collection::vec(
        prop_oneof![
            3 => prop::sample::select(NASTY_NUMBERS.to_vec()).prop_map(str::to_string),
            1 => "[ -~]{0,6}",
        ],
        0..6,
    )
    .prop_map(|v| v.join(","))
}

proptest! {
    #![proptest_config(fuzz::config(40))]
    #[test]
    fn the_dynamics_command_exits_0_or_2_with_a_message(
        robot in prop::sample::select(ROBOTS.to_vec()),
        root in prop::sample::select(vec!["fixed", "floating", "planar"]),
        q in list_arg(),
        v in list_arg(),
    ) {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_mpc-testbed"));
        cmd.args(["dynamics", asset(robot).to_str().unwrap(), "--root", root])
            .arg(format!("--q={q}"))
            .arg(format!("--v={v}"));
        // Below the case bound: the child is killed and the case fails with its input.
        let limit = std::time::Duration::from_millis(u64::from(fuzz::case_timeout_ms()) / 2);
        let out = fuzz::output_within(&mut cmd, limit);
        prop_assert!(out.is_ok(), "{}", out.unwrap_err());
        let out = out.unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        let code = out.status.code();
        prop_assert!(code == Some(0) || code == Some(2), "{code:?} {stderr}");
        prop_assert!(!stderr.contains("panicked"), "{stderr}");
        if code == Some(2) {
            prop_assert!(!stderr.trim().is_empty());
        }
    }
}

proptest! {
    #![proptest_config(fuzz::campaign(200_000))]
    #[test]
    #[ignore]
    fn campaign_dynamics_reports(
        (m, q, v, tau) in (0..models().len()).prop_flat_map(|m| {
            let model = &models()[m];
            (Just(m), vector(model.nq), vector(model.nv), vector(model.nv))
        })
    ) {
        let _ = report_for_model(&models()[m], &q, &v, &tau);
    }
}

proptest! {
    #![proptest_config(fuzz::config(40))]
    /// Hangs on inputs from 7 up when `FUZZ_HANG` is set (for the test below); passes at once
    /// otherwise.
    #[test]
    fn hangs_from_seven_when_asked(n in 0..100u32) {
        if std::env::var_os("FUZZ_HANG").is_some() && n >= 7 {
            std::thread::sleep(std::time::Duration::from_secs(3600));
        }
    }
}

#[test]
fn a_case_over_the_bound_fails_with_its_input_instead_of_hanging() {
    let start = std::time::Instant::now();
    let out = Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "hangs_from_seven_when_asked",
            "--test-threads",
            "1",
        ])
        .env("FUZZ_HANG", "1")
        .env("FUZZ_CASE_TIMEOUT_MS", "300")
        .output()
        .unwrap();
    let text =
        String::from_utf8_lossy(&out.stdout).into_owned() + &String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{text}");
    // The case that hung, shrunk to the smallest that hangs, named with its input.
    assert!(text.contains("child process"), "{text}");
    assert!(text.contains("minimal failing input: n = 7"), "{text}");
    // Each hanging case costs at most two bounds: far below the hour it would sleep.
    assert!(start.elapsed() < std::time::Duration::from_secs(120));
}

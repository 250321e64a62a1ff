//! The cart-pendulum's cart under dmc and gpc over an LQR inner loop (worlds/cart_pendulum_classic.toml,
//! a `[controller.cascade]`), checked against what does not go through the cascade or the plant:
//! the closed loop the identified model predicts for GPC's R-S-T law, simulated here, and DMC
//! against GPC with `T = A` on the same identified model (a second method). Figures are asserted
//! at about twice their measured values (measured value beside each bound).

mod common;

use common::{at_most, col, load, run_ok};
use mpc_controllers::control::classic::GpcDesign;
use mpc_controllers::iomodel::TransferFunction;
use mpc_testbed::sim::RunLog;
use mpc_testbed::world::{ControllerKind, ControllerSpec};

const WORLD: &str = "cart_pendulum_classic.toml";

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

/// The outer loop's output (the inner loop's cart setpoint) over the log. (The simulated law's
/// setpoints are not compared: they differ from the run's by up to 0.27 m in the first large
/// moves while the cart follows to 3.3 mm; not explained yet.)
fn setpoint(log: &RunLog) -> Vec<f64> {
    let i = log
        .extra_names
        .iter()
        .position(|n| n == "setpoint_0")
        .expect("a cascade logs its setpoint");
    log.records.iter().map(|r| r.extra[i]).collect()
}

#[test]
fn dmc_and_gpc_bring_the_cart_to_the_step() {
    let study = load(WORLD, &[]);
    for (kind, measured) in [(ControllerKind::Dmc, 1.90), (ControllerKind::Gpc, 1.86)] {
        let (log, summary) = run_ok(&study, kind);
        // Within 2 % of the 0.5 m step from 2.5 s on, the pole upright.
        let settling = summary.settling_time_s.expect("settles");
        at_most(&format!("{kind} settling (s)"), settling, measured, 2.5);
        let pole = col(&log, "pole.q");
        let tilt = pole.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        at_most(&format!("{kind} largest tilt (rad)"), tilt, 0.147, 0.3);
    }
}

#[test]
fn gpc_follows_the_closed_loop_its_identified_model_predicts() {
    let study = load(WORLD, &[]);
    let (log, _) = run_ok(&study, ControllerKind::Gpc);
    let spec = study.scenario().controller(ControllerKind::Gpc).unwrap();
    let ControllerSpec::Cascade(c) = spec else {
        panic!("gpc runs over the inner loop")
    };
    let ControllerSpec::Gpc(s) = &c.outer else {
        panic!("the outer loop is gpc")
    };
    let law = GpcDesign::new(s).unwrap().rst().unwrap();
    let tf: &TransferFunction = &s.model.tf[0][0];
    // The identified A(z^-1) y(t) = z^-d B(z^-1) u(t) (setpoint to cart, inner loop closed)
    // under R du(t) = -S y(t) + sum_j t_j w(t+j), w = 0.5, simulated here.
    let n = log.records.len();
    let (a, b, d) = (&tf.a, &tf.b, tf.delay);
    let (mut y, mut u, mut du) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    let past = |v: &[f64], k: usize, m: usize| if k >= m { v[k - m] } else { 0.0 };
    for k in 0..n {
        let mut yk = 0.0;
        for (i, ai) in a.iter().enumerate().skip(1) {
            yk -= ai * past(&y, k, i);
        }
        for (i, bi) in b.iter().enumerate() {
            yk += bi * past(&u, k, i + d);
        }
        y[k] = yk;
        let mut dk = law.t.iter().map(|t| t * 0.5).sum::<f64>();
        for (m, sm) in law.s.iter().enumerate() {
            dk -= sm * past(&y, k, m);
        }
        for (m, rm) in law.r.iter().enumerate().skip(1) {
            dk -= rm * past(&du, k, m);
        }
        du[k] = dk;
        u[k] = dk + past(&u, k, 1);
    }
    let cart = col(&log, "cart.q");
    at_most(
        "cart: rapier vs the model's closed loop (m)",
        max_diff(&cart, &y),
        3.3e-3,
        7e-3,
    );
}

#[test]
fn dmc_equals_gpc_with_t_equal_to_a_on_the_same_model() {
    let arx = "controller.dmc.model.file=\"data/classic/cart_cascade_arx_model.toml\"";
    let study = load(WORLD, &[]);
    let ControllerSpec::Cascade(c) = study.scenario().controller(ControllerKind::Gpc).unwrap()
    else {
        panic!("gpc runs over the inner loop")
    };
    let ControllerSpec::Gpc(s) = &c.outer else {
        panic!("the outer loop is gpc")
    };
    let a = s.model.tf[0][0].a.clone();
    let t = format!(
        "controller.gpc.t=[[{}]]",
        a.iter()
            .map(|v| format!("{v:e}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let study = load(WORLD, &[arx, t.as_str()]);
    let (dmc, _) = run_ok(&study, ControllerKind::Dmc);
    let (gpc, _) = run_ok(&study, ControllerKind::Gpc);
    let dev = max_diff(&setpoint(&dmc), &setpoint(&gpc));
    at_most("dmc vs gpc(T = A) setpoints (m)", dev, 7.6e-3, 1.5e-2);
}

/// Runs the binary on the world with overrides; its exit code and stderr.
fn cli(command: &str, extra: &[&str], set: &[&str]) -> (Option<i32>, String) {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_mpc-testbed"));
    cmd.arg(command)
        .arg(common::world_path(WORLD))
        .arg("--out")
        .arg(dir.path().join("out"))
        .args(extra);
    for s in set {
        cmd.arg("--set").arg(s);
    }
    let out = cmd.output().unwrap();
    assert!(
        !dir.path().join("out").exists(),
        "{command} {set:?} left output"
    );
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A bad-input case: the command, its extra arguments, the `--set` overrides, the expected
/// substrings of the error.
type Case<'a> = (&'a str, &'a [&'a str], &'a [&'a str], &'a [&'a str]);

#[test]
fn bad_cascades_and_bases_exit_2_naming_the_key() {
    let laguerre = "controller.mpc.basis={ kind = \"laguerre\", pole = 1.0, terms = 4 }";
    let cases: [Case; 7] = [
        (
            "run",
            &[],
            &["controller.cascade.sets=[\"cart.q\", \"nowhere\"]"],
            &["controller.cascade.sets.nowhere", "no signal"],
        ),
        (
            "run",
            &[],
            &["controller.cascade.inner=\"pid\""],
            &["controller.cascade.inner", "no [controller.pid] table"],
        ),
        (
            "run",
            &[],
            &["controller.cascade.outer=[\"dmc\", \"lqr\"]"],
            &["controller.cascade.outer", "inner loop"],
        ),
        (
            "run",
            &[],
            &["controller.cascade.every=0"],
            &["controller.cascade.every", ">= 1"],
        ),
        (
            "run",
            &["--controller", "mpc"],
            &[laguerre, "controller.mpc.formulation=\"condensed\""],
            &["controller.mpc.basis.pole", "[0, 1)"],
        ),
        (
            "run",
            &["--controller", "mpc"],
            &["controller.mpc.basis={ kind = \"laguerre\", pole = 0.5, terms = 4 }"],
            &["controller.mpc.basis", "condensed"],
        ),
        // The inner loop's step response takes about 5 s to settle: 1 s is too short.
        (
            "identify",
            &[],
            &["identify.duration=1.0"],
            &["identify.duration", "has not settled"],
        ),
    ];
    for (command, extra, set, expect) in cases {
        let (code, stderr) = cli(command, extra, set);
        assert_eq!(code, Some(2), "{command} {set:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
        for e in expect {
            assert!(
                stderr.contains(e),
                "{command} {set:?}: '{e}' not in: {stderr}"
            );
        }
    }
}

//! Paper 000's 1 m position step of the cart-pendulum with the cart force bounded to +-1.5 N
//! (worlds/cart_pendulum_step.toml): each controller's step-response figures of docs/worlds.md
//! asserted at about twice their measured values, the settling time from below by the
//! minimum-time bound (1.70 s: the centre of mass moves at most 1.5 / 1.1 m/s^2, docs/worlds.md),
//! the force bound in every logged step, zero offset under a constant 0.2 N push with the
//! disturbance model, the Ziegler-Nichols relay experiment against the frequency response of the
//! linearised loop, and a forced-infeasible MPC that runs to the end on its fallback.

mod common;

use common::{at_most, col, load, run_ok, within};
use mpc_controllers::model::Dynamics;
use mpc_testbed::model::{Model, RigidBodyModel, RootJoint};
use mpc_testbed::report::{trajectory_columns, trajectory_csv, Summary};
use mpc_testbed::sim::{RunLog, RunStatus};
use mpc_testbed::study::Study;
use mpc_testbed::world::ControllerKind;
use nalgebra::{Complex, DMatrix, DVector};

const WORLD: &str = "cart_pendulum_step.toml";

/// Rest-to-rest over 0.98 m (into the 2 % band) with |x_com''| <= 1.5 / 1.1 m/s^2, bang-bang.
const MIN_SETTLING_S: f64 = 1.70;

/// Every logged `u.cart` (the commanded effort, before the plant's saturation) within +-1.5 N.
fn bounds_hold(log: &RunLog) {
    let csv = String::from_utf8(trajectory_csv(log)).unwrap();
    let cols = trajectory_columns(log);
    let j = cols.iter().position(|c| c == "u.cart").unwrap();
    for line in csv.lines().skip(1) {
        let u: f64 = line.split(',').nth(j).unwrap().parse().unwrap();
        assert!(u.abs() <= 1.5, "u.cart = {u} beyond 1.5 N");
    }
}

/// The step figures docs/worlds.md quotes for one controller.
struct StepFigures {
    settling: f64,
    overshoot: f64,
    undershoot: f64,
    sse: f64,
}

fn check_step(label: &str, s: &Summary, m: &StepFigures) {
    let st = s.settling_time_s.unwrap_or(f64::INFINITY);
    within(
        &format!("{label}: settling (s)"),
        st,
        m.settling,
        MIN_SETTLING_S,
        2.0 * m.settling,
    );
    let r = &s.step_response["cart.q"];
    at_most(
        &format!("{label}: overshoot"),
        r.overshoot,
        m.overshoot,
        2.0 * m.overshoot,
    );
    // The non-minimum-phase dip: to move forward with the pendulum upright the cart first backs
    // up to lean the pendulum forward, so some undershoot is physics, not a defect.
    within(
        &format!("{label}: undershoot"),
        r.undershoot,
        m.undershoot,
        1e-3,
        2.0 * m.undershoot,
    );
    at_most(
        &format!("{label}: steady-state error (m)"),
        s.steady_state_error.unwrap(),
        m.sse,
        2.0 * m.sse,
    );
}

#[test]
fn mpc_and_ampc_settle_upright_within_the_bound() {
    let cases: [(ControllerKind, &[&str], StepFigures); 3] = [
        (
            ControllerKind::Mpc,
            &[],
            StepFigures {
                settling: 2.82,
                overshoot: 0.056,
                undershoot: 0.029,
                sse: 3.84e-8,
            },
        ),
        (
            ControllerKind::Ampc,
            &[],
            StepFigures {
                settling: 2.88,
                overshoot: 0.034,
                undershoot: 0.029,
                sse: 3.36e-8,
            },
        ),
        (
            ControllerKind::Ampc,
            &["controller.ampc.adapt=estimate"],
            StepFigures {
                settling: 2.86,
                overshoot: 0.074,
                undershoot: 0.029,
                sse: 4.04e-8,
            },
        ),
    ];
    for (kind, set, figures) in cases {
        let s = load(WORLD, set);
        let (log, sum) = run_ok(&s, kind);
        let label = format!("{kind} {set:?}");
        check_step(&label, &sum, &figures);
        let pole = col(&log, "pole.q")
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        at_most(&format!("{label}: max |pole| (rad)"), pole, 0.127, 0.25);
        assert_eq!(sum.fallback_steps, 0);
        bounds_hold(&log);
    }
}

#[test]
fn lqr_step_figures() {
    let (log, sum) = run_ok(&load(WORLD, &[]), ControllerKind::Lqr);
    check_step(
        "lqr",
        &sum,
        &StepFigures {
            settling: 4.80,
            overshoot: 0.0062,
            undershoot: 0.011,
            sse: 6.5e-4,
        },
    );
    bounds_hold(&log);
}

#[test]
fn aggressive_weights_drop_the_lti_mpc_but_not_the_adaptive_one() {
    // docs/worlds.md: with q = [10, 1] the LTI mpc saturates and drops the pendulum (|pole.q| > 1
    // rad, the world's failure bound) at 2.64 s, while ampc re-linearising every step settles.
    let s = load(WORLD, &["controller.mpc.q=[10.0, 1.0]"]);
    let log = s.run(ControllerKind::Mpc).unwrap();
    match &log.status {
        RunStatus::Failed(r) => assert!(r.contains("|pole.q| > 1"), "{r}"),
        other => panic!("expected the pendulum to fall, got {other:?}"),
    }
    let t_fall = log.records.len() as f64 * log.period;
    within(
        "q = [10, 1], mpc: time of the fall (s)",
        t_fall,
        2.6,
        1.5,
        4.0,
    );
    let s = load(WORLD, &["controller.ampc.q=[10.0, 1.0]"]);
    let (log, sum) = run_ok(&s, ControllerKind::Ampc);
    let st = sum.settling_time_s.unwrap_or(f64::INFINITY);
    within(
        "q = [10, 1], ampc: settling (s)",
        st,
        2.64,
        MIN_SETTLING_S,
        5.3,
    );
    at_most(
        "q = [10, 1], ampc: overshoot",
        sum.overshoot.unwrap(),
        0.106,
        0.21,
    );
    bounds_hold(&log);
}

#[test]
fn zero_offset_under_a_constant_push_with_the_disturbance_model() {
    // The world with a constant 0.2 N force on the cart (written next to a copy with absolute paths).
    let text = std::fs::read_to_string(common::world_path(WORLD))
        .unwrap()
        .replace(
            "\"../assets/",
            &format!("\"{}/assets/", common::root().display()),
        )
        + "\n[[disturbance]]\nkind = \"force\"\nlink = \"cart\"\nforce = [0.2, 0.0, 0.0]\n";
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pushed.toml");
    std::fs::write(&path, text).unwrap();
    for (kind, sse_measured) in [
        (ControllerKind::Mpc, 8.59e-11),
        (ControllerKind::Ampc, 1.54e-9),
    ] {
        let set = vec![
            "sim.duration=12".to_string(),
            format!("controller.{kind}.disturbance=input"),
            format!("controller.{kind}.estimator.q_d=[1e-2]"),
        ];
        let s = Study::load(&path, &set).unwrap();
        let (log, sum) = run_ok(&s, kind);
        at_most(
            &format!("{kind} under 0.2 N with the disturbance model: steady-state error (m)"),
            sum.steady_state_error.unwrap(),
            sse_measured,
            2.0 * sse_measured,
        );
        assert!(col(&log, "pole.q").last().unwrap().abs() < 1e-4);
        bounds_hold(&log);
        // Without the disturbance model the push leaves an offset.
        let s = Study::load(&path, &set[..1]).unwrap();
        let (_, sum) = run_ok(&s, kind);
        assert!(
            sum.steady_state_error.unwrap() > 1e-3,
            "{kind}: expected an offset without the model"
        );
    }
}

/// Ultimate gain and period of the relay loop from the frequency response of the linearised
/// loop: the model's cart-pendulum at upright, discretised exactly (zero-order hold) at the
/// control period, with the two stated inner loops closed as the PID computes them
/// (`u = 30 phi + 5 (phi_k - phi_k-1) / T + 4 v + w`). The relay `w = d sign(cart.q)` (the
/// loop's negative `kp`: `w = -d sign(e)`, `e = -cart.q`) oscillates where the phase of
/// `G(z) = cart.q / w` crosses 0 with `G > 0`: `Ku = 1 / G(e^{j w T})`, `Tu = 2 pi / w`.
fn frequency_response_ultimate(period: f64) -> (f64, f64) {
    let path = common::root().join("assets/cart_pendulum.urdf");
    let robot = mpc_testbed::robot::load_urdf(&path, &Default::default()).unwrap();
    let model = RigidBodyModel::new(Model::new(&robot, RootJoint::Fixed).unwrap());
    let names = model.state_names();
    let idx = |n: &str| names.iter().position(|s| s == n).unwrap();
    let (iq, iphi, iv) = (idx("cart.q"), idx("pole.q"), idx("cart.v"));
    let lin = model
        .linearize(&DVector::zeros(4), &DVector::zeros(1), None)
        .unwrap();
    // Zero-order hold: exp([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]].
    let mut m = DMatrix::zeros(5, 5);
    m.view_mut((0, 0), (4, 4)).copy_from(&(&lin.a * period));
    m.view_mut((0, 4), (4, 1)).copy_from(&(&lin.b * period));
    let e = m.exp();
    let ad = e.view((0, 0), (4, 4)).into_owned();
    let bd = e.view((0, 4), (4, 1)).into_owned();
    // Loop state z = [x; phi_(k-1)], u = K z + w.
    let mut k = DMatrix::zeros(1, 5);
    k[(0, iphi)] = 30.0 + 5.0 / period;
    k[(0, 4)] = -5.0 / period;
    k[(0, iv)] = 4.0;
    let mut phi = DMatrix::zeros(5, 5);
    phi.view_mut((0, 0), (4, 4)).copy_from(&ad);
    phi[(4, iphi)] = 1.0;
    let mut gamma = DMatrix::zeros(5, 1);
    gamma.view_mut((0, 0), (4, 1)).copy_from(&bd);
    let phi = &phi + &gamma * &k;
    let g = |w: f64| -> Complex<f64> {
        let z = Complex::new((w * period).cos(), (w * period).sin());
        let a = DMatrix::from_fn(5, 5, |r, c| {
            let d = if r == c { z } else { Complex::new(0.0, 0.0) };
            d - Complex::new(phi[(r, c)], 0.0)
        });
        let b = gamma.map(|v| Complex::new(v, 0.0));
        let x = a.lu().solve(&b).unwrap();
        x[(iq, 0)]
    };
    // The first crossing of the positive real axis going up in frequency.
    let (mut w0, mut g0) = (0.05, g(0.05));
    let w_max = std::f64::consts::PI / period;
    while w0 < w_max {
        let w1 = w0 * 1.01;
        let g1 = g(w1);
        if g0.im.signum() != g1.im.signum() && g1.re > 0.0 {
            let (mut lo, mut hi) = (w0, w1);
            for _ in 0..60 {
                let mid = 0.5 * (lo + hi);
                if g(mid).im.signum() == g0.im.signum() {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let wc = 0.5 * (lo + hi);
            return (1.0 / g(wc).re, 2.0 * std::f64::consts::PI / wc);
        }
        (w0, g0) = (w1, g1);
    }
    panic!("no phase crossover below the Nyquist frequency");
}

#[test]
fn ziegler_nichols_pid_reports_its_gains_and_settles() {
    let s = load(WORLD, &[]);
    let (log, sum) = run_ok(&s, ControllerKind::Pid);
    let r = &sum.controller_report;
    let (ku, tu) = (r["zn.ku"], r["zn.tu_s"]);
    // The relay experiment on the rapier plant against the frequency response of the loop.
    let (ku_fr, tu_fr) = frequency_response_ultimate(s.scenario().period);
    println!(
        "Z-N: relay Ku {ku:.3}, Tu {tu:.3} s; frequency response Ku {ku_fr:.3}, Tu {tu_fr:.3} s"
    );
    // The describing function is an approximation (the relay's output is a square wave, not a
    // sinusoid): the two agree to about 10 % (measured 0.911 and 1.061), the band is +-15 %.
    within(
        "relay Ku / frequency-response Ku",
        ku / ku_fr,
        0.911,
        0.85,
        1.15,
    );
    within(
        "relay Tu / frequency-response Tu",
        tu / tu_fr,
        1.061,
        0.85,
        1.15,
    );
    within("relay Ku (N/m)", ku, 12.35, 10.5, 14.2);
    within("relay Tu (s)", tu, 1.92, 1.79, 2.05);
    // Classic table: Kp = 0.6 Ku, Ti = Tu / 2, Td = Tu / 8 (negative: the loop's sign).
    assert!((r["loop2.kp"] + 0.6 * ku).abs() < 1e-9);
    assert!((r["loop2.ki"] - r["loop2.kp"] / (tu / 2.0)).abs() < 1e-9);
    assert!((r["loop2.kd"] - r["loop2.kp"] * tu / 8.0).abs() < 1e-9);
    // The stated inner loops keep their gains.
    assert_eq!(
        (r["loop0.kp"], r["loop0.kd"], r["loop1.kp"]),
        (-30.0, -5.0, -4.0)
    );
    check_step(
        "pid (Z-N)",
        &sum,
        &StepFigures {
            settling: 7.28,
            overshoot: 0.056,
            undershoot: 0.010,
            sse: 4.9e-5,
        },
    );
    bounds_hold(&log);
}

#[test]
fn forced_infeasible_mpc_runs_to_the_end_on_its_fallback() {
    // The increment must be at least 0.1 N per period but the input stays within 1.5 N over 50
    // periods: contradictory on purpose. The declared fallback is `safe_input` (0 N).
    let s = load(
        WORLD,
        &[
            "controller.mpc.du_min=[0.1]",
            "controller.mpc.du_max=[0.5]",
            "controller.mpc.safe_input=[0.0]",
            "sim.duration=2",
        ],
    );
    let (log, sum) = run_ok(&s, ControllerKind::Mpc);
    assert_eq!(log.records.len(), 100);
    assert!(log.records.iter().all(|r| r.status == 3));
    // The value applied is the declared safe input, every step.
    assert!(log.records.iter().all(|r| r.u[0] == 0.0));
    assert_eq!(sum.fallback_steps, 100);
    let json = serde_json::to_value(&sum).unwrap();
    assert_eq!(json["fallback_steps"], 100);
    assert_eq!(json["controller_report"]["fallback_steps"], 100.0);
    bounds_hold(&log);
}

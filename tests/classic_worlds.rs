//! The classic predictive family on the linear plant's benchmark worlds, each checked against
//! something independent of the run: the R-S-T law simulated here by its difference equation
//! (Camacho-Bordons), MAC's offset against its closed form, DMC against GPC on the same plant
//! (a second method), every bound at every step (Rossiter), the RGA's interaction (Wood-Berry).
//! Figures are asserted at about twice their measured values (measured value beside each bound).

mod common;

use common::{at_least, at_most, col, effort, load, run_ok};
use mpc_controllers::control::classic::{GpcDesign, Mac};
use mpc_testbed::study::Study;
use mpc_testbed::world::{ControllerKind, ControllerSpec};

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn camacho_bordons_gpc_is_its_rst_law_in_closed_loop() {
    let study = load("gpc_camacho_bordons.toml", &[]);
    let (log, _) = run_ok(&study, ControllerKind::Gpc);
    let ControllerSpec::Gpc(s) = study.scenario().controller(ControllerKind::Gpc).unwrap() else {
        unreachable!()
    };
    let law = GpcDesign::new(&s).unwrap().rst().unwrap();
    // The plant (1 - 0.8 z^-1) y = (0.4 + 0.6 z^-1) u(t-1) with the world's output disturbance
    // (0.2 from t = 40), and R du(t) = -S y(t) + sum_j t_j w(t+j), simulated here.
    let n = log.records.len();
    let w = |k: usize| if k >= 5 { 1.0 } else { 0.0 };
    let (mut x, mut y, mut u, mut du) = (0.0, vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    for k in 0..n {
        y[k] = x + if k >= 40 { 0.2 } else { 0.0 };
        let mut d = (1..=law.t.len())
            .map(|j| law.t[j - 1] * w(k + j))
            .sum::<f64>();
        for (m, sm) in law.s.iter().enumerate() {
            d -= sm * if k >= m { y[k - m] } else { 0.0 };
        }
        for (m, rm) in law.r.iter().enumerate().skip(1) {
            d -= rm * if k >= m { du[k - m] } else { 0.0 };
        }
        du[k] = d;
        u[k] = d + if k > 0 { u[k - 1] } else { 0.0 };
        let u1 = if k > 0 { u[k - 1] } else { 0.0 };
        x = 0.8 * x + 0.4 * u[k] + 0.6 * u1;
    }
    let dev = max_diff(&effort(&log, "u"), &u);
    at_most("gpc vs its R-S-T simulation (max |du|)", dev, 4.4e-16, 1e-9);
    at_most("output", max_diff(&col(&log, "y.y"), &y), 5.6e-16, 1e-9);
}

#[test]
fn camacho_bordons_family_figures() {
    let study = load("gpc_camacho_bordons.toml", &[]);
    let (gpc, _) = run_ok(&study, ControllerKind::Gpc);
    let (dmc, _) = run_ok(&study, ControllerKind::Dmc);
    let (epsac, _) = run_ok(&study, ControllerKind::Epsac);
    // EPSAC with C/D = 1/Delta predicts as GPC does: the same moves. DMC (a constant output
    // disturbance, the identified step response settled by 22 samples) is GPC with T = A: the same moves to the
    // truncation of the step response, before and after the output step.
    let ug = effort(&gpc, "u");
    let t_is_a = load(
        "gpc_camacho_bordons.toml",
        &["controller.gpc.t=[[1.0, -0.8]]"],
    );
    let (gpc_ta, _) = run_ok(&t_is_a, ControllerKind::Gpc);
    let dev = max_diff(&effort(&dmc, "u"), &effort(&gpc_ta, "u"));
    at_most("dmc vs gpc(T = A) moves", dev, 2.6e-3, 6e-3);
    let before = max_diff(&effort(&dmc, "u")[..40], &ug[..40]);
    at_most(
        "dmc vs gpc moves before the disturbance",
        before,
        2.6e-3,
        6e-3,
    );
    let dev = max_diff(&effort(&epsac, "u"), &effort(&gpc_ta, "u"));
    at_most(
        "epsac (C/D = 1/Delta) vs gpc(T = A) moves",
        dev,
        4.2e-16,
        1e-9,
    );
    // Offset-free under the output step (t = 40 s): the last sample is on the setpoint.
    for (kind, log) in [("gpc", &gpc), ("dmc", &dmc), ("epsac", &epsac)] {
        let y = *col(log, "y.y").last().unwrap();
        at_most(
            &format!("{kind} final error"),
            (y - 1.0).abs(),
            3.2e-7,
            1e-6,
        );
    }
    // PFC's first-order model (fitted) and EHAC converge more slowly after the output step.
    for (kind, measured) in [
        (ControllerKind::Pfc, 1.2e-3),
        (ControllerKind::Ehac, 1.02e-6),
    ] {
        let (log, _) = run_ok(&study, kind);
        let y = *col(&log, "y.y").last().unwrap();
        at_most(
            &format!("{kind} final error"),
            (y - 1.0).abs(),
            measured,
            2.5 * measured,
        );
    }
}

#[test]
fn mac_offset_is_its_closed_form() {
    let study = load("gpc_camacho_bordons.toml", &[]);
    let (log, _) = run_ok(&study, ControllerKind::Mac);
    let ControllerSpec::Mac(s) = study.scenario().controller(ControllerKind::Mac).unwrap() else {
        unreachable!()
    };
    let signals = study.rig().signals(&["y.y".to_string()]);
    let mac = Mac::new(&signals, &s).unwrap();
    let y = col(&log, "y.y");
    // Before the disturbance (t = 39) and at the end (load d = 0.2 on the output).
    for (k, d) in [(39, 0.0), (y.len() - 1, 0.2)] {
        let expect = mac.steady_state_error(1.0, d);
        let got = 1.0 - y[k];
        at_most(
            &format!("mac offset at t = {k} vs closed form {expect:.5}"),
            (got - expect).abs(),
            3.5e-4,
            1e-3,
        );
    }
    at_least(
        "mac offset is not zero",
        mac.steady_state_error(1.0, 0.0),
        4.2e-2,
        2e-2,
    );
}

#[test]
fn rossiter_constraints_hold_in_every_step() {
    let study = load("gpc_rossiter_constrained.toml", &[]);
    for kind in [ControllerKind::Gpc, ControllerKind::Dmc] {
        let (log, s) = run_ok(&study, kind);
        let u = effort(&log, "u");
        let y = col(&log, "y.y");
        let mut prev = 0.0;
        for (k, (&uk, &yk)) in u.iter().zip(&y).enumerate() {
            assert!(
                (-2.0 - 1e-9..=3.0 + 1e-9).contains(&uk),
                "{kind} u({k}) = {uk}"
            );
            assert!(
                (uk - prev).abs() <= 0.5 + 1e-9,
                "{kind} du({k}) = {}",
                uk - prev
            );
            assert!(
                (-0.2 - 1e-9..=1.2 + 1e-9).contains(&yk),
                "{kind} y({k}) = {yk}"
            );
            prev = uk;
        }
        // The move bound is active: the largest move is the bound.
        let largest = u
            .windows(2)
            .map(|w| (w[1] - w[0]).abs())
            .fold(u[0].abs(), f64::max);
        at_most(
            &format!("{kind} largest move - 0.5"),
            (largest - 0.5).abs(),
            0.0,
            1e-9,
        );
        let st = &s.step_response["y.y"];
        at_most(
            &format!("{kind} settling (s)"),
            st.settling_time_s.unwrap(),
            11.0,
            22.0,
        );
        let measured = if kind == ControllerKind::Gpc {
            3.3e-6
        } else {
            4.8e-4
        };
        let e = (y.last().unwrap() - 1.0).abs();
        at_most(&format!("{kind} final error"), e, measured, 2.0 * measured);
    }
}

#[test]
fn wood_berry_dmc_and_gpc_track_each_output_with_visible_interaction() {
    let study = load("wood_berry.toml", &[]);
    let (dmc, _) = run_ok(&study, ControllerKind::Dmc);
    let (gpc, _) = run_ok(&study, ControllerKind::Gpc);
    let at = |log: &mpc_testbed::sim::RunLog, sig: &str, t: usize| col(log, sig)[t];
    for (kind, log) in [("dmc", &dmc), ("gpc", &gpc)] {
        // Each setpoint reached (the controllers preview the reference and move ahead of it):
        // top +1 before the second step is previewed, bottom -1 at the end.
        at_most(
            &format!("{kind} top at 100 min - 1"),
            (at(log, "top.y", 100) - 1.0).abs(),
            8.5e-6,
            2e-5,
        );
        at_most(
            &format!("{kind} bottom at 249 min + 1"),
            (at(log, "bottom.y", 249) + 1.0).abs(),
            2.8e-4,
            6e-4,
        );
        // Interaction: the top step moves the bottom composition, the bottom step the top one.
        let bottom = col(log, "bottom.y");
        let top = col(log, "top.y");
        let dip_bottom = bottom[..100].iter().fold(0.0_f64, |a, v| a.max(v.abs()));
        let dip_top = top[100..]
            .iter()
            .fold(0.0_f64, |a, v| a.max((v - 1.0).abs()));
        at_least(
            &format!("{kind} bottom excursion on the top step"),
            dip_bottom,
            0.131,
            0.065,
        );
        at_least(
            &format!("{kind} top excursion on the bottom step"),
            dip_top,
            0.107,
            0.05,
        );
    }
    // The two methods predict the same plant (DMC's step response truncated at 120 samples).
    for j in ["reflux", "steam"] {
        at_most(
            &format!("dmc vs gpc {j}"),
            max_diff(&effort(&dmc, j), &effort(&gpc, j)),
            4.7e-4,
            1e-3,
        );
    }
}

#[test]
fn unstable_nmp_plant_under_gpc_settles_and_dmc_refuses_it() {
    let study = load("gpc_unstable_nmp.toml", &[]);
    let (log, s) = run_ok(&study, ControllerKind::Gpc);
    let y = col(&log, "y.y");
    at_most("final error", (y.last().unwrap() - 1.0).abs(), 3.3e-9, 1e-6);
    at_most(
        "error mean",
        s.tracking_error.signals["y.y"].mean_abs,
        3.08e-2,
        6e-2,
    );
    // No settled step response: a DMC table on this plant's (growing) response is bad input.
    let g: Vec<f64> = {
        let (mut y, mut out) = ([0.0f64; 3], Vec::new());
        for k in 0..40 {
            let u1 = if k >= 1 { 1.0 } else { 0.0 };
            let u2 = if k >= 2 { 1.0 } else { 0.0 };
            let v = 1.7 * y[0] - 1.2 * y[1] + u1 - 1.4 * u2;
            y = [v, y[0], y[1]];
            out.push(v);
        }
        out
    };
    let text = std::fs::read_to_string(common::world_path("gpc_unstable_nmp.toml")).unwrap();
    let text = format!("{text}\n[controller.dmc]\nmodel = {{ g = [[{g:?}]], settling = 30 }}\n");
    let path = common::world_path("x.toml");
    let Err(err) = Study::from_text(&text, &path, mpc_testbed::world::NO_OVERRIDES) else {
        panic!("dmc on an unstable plant must be refused");
    };
    assert!(err.key == "controller.dmc.model.settling", "{err:?}");
}

#[test]
fn macgregor_t_filter_smooths_the_moves_and_rejects_the_load() {
    let with_t = load("gpc_macgregor.toml", &[]);
    let without = load("gpc_macgregor.toml", &["controller.gpc.t=[]"]);
    let total_move = |log: &mpc_testbed::sim::RunLog| {
        let u = effort(log, "u");
        u.windows(2).map(|w| (w[1] - w[0]).abs()).sum::<f64>()
    };
    let (a, _) = run_ok(&with_t, ControllerKind::Gpc);
    let (b, _) = run_ok(&without, ControllerKind::Gpc);
    let (ta, tb) = (total_move(&a), total_move(&b));
    at_most("total |du| with T / without", ta / tb, 0.70, 0.85);
    // The input load (0.2 from t = 60) is rejected: mean output over the last 20 s near 1.
    let y = col(&a, "y.y");
    let tail = &y[y.len() - 20..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    at_most(
        "mean error over the last 20 s",
        (mean - 1.0).abs(),
        3e-3,
        6e-3,
    );
}

/// The hanging pendulum tracks the reference that the open-loop input `sin(2 pi t)` N m made
/// (sampled every 0.01 s). Past the start-up and before the reference's end enters the
/// preview (t in [1, 5.5] s), a controller that tracks it applies that input: its held effort
/// over `[t, t + 0.02]` against the sine at the interval's middle. Each classic controller
/// predicts with a model identified on the rapier plant (data/classic/pendulum_*_model.toml);
/// mpc, on the rigid-body model, is the reference point.
#[test]
fn pendulum_classic_controllers_apply_the_input_that_made_the_reference() {
    let study = load("pendulum_classic.toml", &[]);
    // (controller, measured max |u - sin|, measured mean |q - ref|)
    let cases = [
        (ControllerKind::Gpc, 0.0348, 1.05e-4),
        (ControllerKind::Dmc, 0.0354, 1.25e-4),
        (ControllerKind::Mac, 0.0318, 1.92e-5),
        (ControllerKind::Pfc, 0.0363, 1.09e-4),
        (ControllerKind::Epsac, 0.0349, 1.04e-4),
        (ControllerKind::Ehac, 0.0430, 2.56e-4),
        (ControllerKind::Mpc, 0.0348, 1.04e-4),
    ];
    for (kind, du, de) in cases {
        let (log, _) = run_ok(&study, kind);
        let q = col(&log, "pendulum.q");
        let j = log
            .reference
            .iter()
            .position(|n| n == "pendulum.q")
            .unwrap();
        let u = effort(&log, "pendulum");
        let (mut worst, mut err, mut n) = (0.0_f64, 0.0, 0);
        for (k, rec) in log.records.iter().enumerate() {
            if !(1.0..=5.5).contains(&rec.t) {
                continue;
            }
            let sine = (2.0 * std::f64::consts::PI * (rec.t + 0.01)).sin();
            worst = worst.max((u[k] - sine).abs());
            err += (q[k] - rec.reference[j]).abs();
            n += 1;
        }
        let name = kind.name();
        at_most(&format!("{name}: max |u - sin|"), worst, du, 2.0 * du);
        at_most(
            &format!("{name}: mean |q - ref|"),
            err / n as f64,
            de,
            2.0 * de,
        );
    }
}

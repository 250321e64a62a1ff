//! The linear plant against closed forms: a discrete element's step response is its transfer
//! function's (a second computation, `TransferFunction::step_coefficients`); a continuous
//! first-order-plus-dead-time element held by a zero-order hold matches `K (1 - e^(-(t - theta)
//! / tau))` at every step; the ZOH of a double integrator is `[[1, T], [0, 1]]`, `[T^2 / 2, T]`;
//! a MIMO matrix of elements is the sum of its columns; disturbances and limits act as stated.

use mpc_controllers::iomodel::discretize::{characteristic, first_order_zoh};
use mpc_controllers::iomodel::{StateSpace, TransferFunction};
use mpc_testbed::plant::linear::{
    DisturbanceAt, LinearDisturbance, LinearPlant, LinearPlantSpec, StateSpaceSpec, TfElement,
};
use nalgebra::DMatrix;

fn siso(e: TfElement, continuous: bool) -> LinearPlantSpec {
    LinearPlantSpec {
        inputs: vec!["u".into()],
        outputs: vec!["y".into()],
        continuous,
        tf: vec![TfElement {
            output: "y".into(),
            input: "u".into(),
            ..e
        }],
        ..Default::default()
    }
}

/// Outputs `y(1) .. y(n)` after a step of `u` held from sample 0.
fn step_response(p: &mut LinearPlant, u: &[f64], n: usize) -> Vec<Vec<f64>> {
    (0..n)
        .map(|_| {
            p.step(u);
            p.outputs().iter().copied().collect()
        })
        .collect()
}

#[test]
fn a_discrete_element_steps_like_its_transfer_function() {
    let e = TfElement {
        b: vec![0.5, -0.45],
        a: vec![1.0, -1.4, 0.45],
        delay: Some(3),
        ..Default::default()
    };
    let mut p = LinearPlant::new(&siso(e, false), 1.0).unwrap();
    let tf = TransferFunction::new(vec![0.5, -0.45], vec![1.0, -1.4, 0.45], 3).unwrap();
    let expect = tf.step_coefficients(40);
    let got = step_response(&mut p, &[1.0], 40);
    for (k, (g, e)) in got.iter().zip(&expect).enumerate() {
        assert!(
            (g[0] - e).abs() < 1e-12,
            "sample {}: {} vs {e}",
            k + 1,
            g[0]
        );
    }
    // The plant's own discrete transfer function gives the same response.
    let back = p.transfer_function(0, 0).unwrap().step_coefficients(40);
    for (a, b) in back.iter().zip(&expect) {
        assert!((a - b).abs() < 1e-9, "{a} vs {b}");
    }
}

#[test]
fn a_continuous_first_order_element_matches_its_closed_form() {
    let (k, tau, theta, dt) = (-18.9, 21.0, 3.0, 0.1);
    let e = TfElement {
        num: vec![k],
        den: vec![tau, 1.0],
        dead_time: theta,
        ..Default::default()
    };
    let mut p = LinearPlant::new(&siso(e, true), dt).unwrap();
    let got = step_response(&mut p, &[1.0], 600);
    for (i, y) in got.iter().enumerate() {
        let t = (i + 1) as f64 * dt;
        let expect = if t <= theta + 1e-9 {
            0.0
        } else {
            k * (1.0 - (-(t - theta) / tau).exp())
        };
        assert!(
            (y[0] - expect).abs() < 1e-9,
            "t = {t}: {} vs {expect}",
            y[0]
        );
    }
    // At the control period of 1 min the closed-form ZOH transfer function agrees too.
    let tf = first_order_zoh(k, tau, 3, 1.0).unwrap();
    let g = tf.step_coefficients(50);
    for (m, gm) in g.iter().enumerate() {
        let y = got[(m + 1) * 10 - 1][0];
        assert!((y - gm).abs() < 1e-9, "minute {}: {y} vs {gm}", m + 1);
    }
}

#[test]
fn zoh_of_a_double_integrator_is_the_textbook_pair() {
    let ss = StateSpace {
        a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, 0.0, 0.0]),
        b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0]),
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
    };
    let t = 0.3;
    let d = ss.zoh(t).unwrap();
    let a = DMatrix::from_row_slice(2, 2, &[1.0, t, 0.0, 1.0]);
    let b = DMatrix::from_row_slice(2, 1, &[t * t / 2.0, t]);
    assert!((&d.a - a).amax() < 1e-12 && (&d.b - b).amax() < 1e-12);
    // det(zI - A) of the discrete pair: (1 - z^-1)^2.
    let c = characteristic(&d.a);
    for (x, y) in c.iter().zip([1.0, -2.0, 1.0]) {
        assert!((x - y).abs() < 1e-12, "{c:?}");
    }
}

#[test]
fn a_mimo_state_space_plant_with_delay_superposes() {
    // Two decoupled first-order states, C mixes them: y1 = x1 + x2, y2 = x1 - x2.
    let spec = LinearPlantSpec {
        inputs: vec!["a".into(), "b".into()],
        outputs: vec!["p".into(), "q".into()],
        state_space: Some(StateSpaceSpec {
            a: vec![vec![0.5, 0.0], vec![0.0, 0.8]],
            b: vec![vec![1.0, 0.0], vec![0.0, 2.0]],
            c: vec![vec![1.0, 1.0], vec![1.0, -1.0]],
            delay: 2,
            dead_time: 0.0,
        }),
        ..Default::default()
    };
    let mut p = LinearPlant::new(&spec, 1.0).unwrap();
    let got = step_response(&mut p, &[1.0, 1.0], 20);
    for (i, y) in got.iter().enumerate() {
        let k = i + 1; // samples since the step; the state sees it 2 samples later
        let n = k.saturating_sub(2) as i32;
        let x1 = (1.0 - 0.5f64.powi(n)) / 0.5;
        let x2 = 2.0 * (1.0 - 0.8f64.powi(n)) / 0.2;
        assert!((y[0] - (x1 + x2)).abs() < 1e-12 && (y[1] - (x1 - x2)).abs() < 1e-12);
    }
}

#[test]
fn disturbances_and_limits_act_as_stated() {
    let mut spec = siso(
        TfElement {
            b: vec![1.0],
            a: vec![1.0, -0.5],
            ..Default::default()
        },
        false,
    );
    spec.disturbances = vec![
        LinearDisturbance {
            at: DisturbanceAt::Output,
            name: "y".into(),
            start: 3.0,
            duration: 2.0,
            value: 0.7,
        },
        LinearDisturbance {
            at: DisturbanceAt::Input,
            name: "u".into(),
            start: 0.0,
            duration: f64::INFINITY,
            value: 0.25,
        },
    ];
    let mut p = LinearPlant::new(&spec, 1.0).unwrap();
    p.set_effort_limit(0, 1.0);
    // Commanded 3 is clipped to 1, then the load 0.25 is added: the plant sees 1.25.
    let mut y_free = 0.0;
    for k in 1..=8 {
        let clipped = p.step(&[3.0]);
        assert!(clipped[0]);
        y_free = 0.5 * y_free + 1.25;
        let t = k as f64;
        let d = if (3.0..5.0).contains(&t) { 0.7 } else { 0.0 };
        assert!((p.outputs()[0] - (y_free + d)).abs() < 1e-12, "t = {t}");
    }
}

#[test]
fn a_long_delay_waits_in_the_input_line_and_a_longer_one_is_refused() {
    use mpc_controllers::iomodel::MAX_DELAY;
    let e = |delay| TfElement {
        b: vec![0.4, 0.6],
        a: vec![1.0, -0.8],
        delay: Some(delay),
        ..Default::default()
    };
    // The delay's samples are not states: the plant stays two states whatever its length.
    let mut p = LinearPlant::new(&siso(e(MAX_DELAY), false), 1.0).unwrap();
    let tf = TransferFunction::new(vec![0.4, 0.6], vec![1.0, -0.8], MAX_DELAY).unwrap();
    let expect = tf.step_coefficients(MAX_DELAY + 5);
    let got = step_response(&mut p, &[1.0], MAX_DELAY + 5);
    assert!(got[MAX_DELAY - 2][0] == 0.0 && got[MAX_DELAY - 1][0] != 0.0);
    for (g, e) in got.iter().zip(&expect).skip(MAX_DELAY - 2) {
        assert!((g[0] - e).abs() < 1e-12, "{} vs {e}", g[0]);
    }
    assert_eq!(p.transfer_function(0, 0).unwrap().delay, MAX_DELAY);
    for d in [MAX_DELAY + 1, usize::MAX] {
        let err = LinearPlant::new(&siso(e(d), false), 1.0)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("tf.0") && err.contains("delay") && err.contains("limit"),
            "{err}"
        );
    }
}

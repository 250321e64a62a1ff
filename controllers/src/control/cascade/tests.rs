//! The cascade against the PID's own cascade (`inner = [...]`, `every`): the same two loops
//! written either way give the same efforts.

use super::*;
use crate::control::pid::{Pid, PidLoop};

fn signals() -> Signals {
    Signals {
        measured: vec!["y".into(), "v".into()],
        reference: vec!["y".into()],
        actuated: vec!["u".into()],
        effort_limit: vec![f64::INFINITY],
        period: 0.05,
    }
}

fn pid_loop(measured: &str, reference: Option<&str>, joint: &str, kp: f64, ki: f64) -> PidLoop {
    PidLoop {
        measured: measured.into(),
        reference: reference.map(String::from),
        setpoint: 0.0,
        joint: joint.into(),
        inner: Vec::new(),
        every: 1,
        kp,
        ki,
        kd: 0.1,
        tf: 0.02,
        limit: f64::INFINITY,
    }
}

fn efforts(c: &mut dyn Controller, every_len: usize) -> Vec<f64> {
    let mut out = Vec::new();
    for k in 0..40 {
        let t = k as f64 * 0.05;
        let obs = Observation {
            y: DVector::from_vec(vec![(0.7 * t).sin(), (1.3 * t).cos() - 0.4]),
            x: DVector::zeros(0),
        };
        if k == 0 {
            c.reset(&obs);
        }
        let preview = Preview {
            dt: 0.05,
            values: (0..every_len.max(c.preview_len()))
                .map(|i| DVector::from_element(1, 1.0 + 0.1 * (t + i as f64 * 0.05)))
                .collect(),
        };
        out.push(c.step(t, &obs, &preview).unwrap().u[0]);
    }
    out
}

#[test]
fn equals_the_pid_cascade_with_a_slow_outer_loop() {
    for every in [1, 3] {
        let mut outer = pid_loop("y", Some("y"), "", 2.0, 0.5);
        outer.inner = vec![1];
        outer.every = every;
        let inner = pid_loop("v", None, "u", 3.0, 0.2);
        let mut pid = Pid::new(&signals(), &[outer, inner]).unwrap();
        let expected = efforts(&mut pid, 1);

        let sets = ["v".to_string()];
        let wiring = CascadeWiring::new(&signals(), &sets, every).unwrap();
        let outer = Pid::new(&wiring.outer, &[pid_loop("y", Some("y"), "v", 2.0, 0.5)]).unwrap();
        let inner = Pid::new(&wiring.inner, &[pid_loop("v", Some("v"), "u", 3.0, 0.2)]).unwrap();
        let mut cascade = Cascade::new(Box::new(outer), Box::new(inner), wiring);
        let got = efforts(&mut cascade, 1);
        for (k, (a, b)) in expected.iter().zip(&got).enumerate() {
            assert!(
                (a - b).abs() < 1e-12,
                "every {every}, sample {k}: pid {a}, cascade {b}"
            );
        }
    }
}

#[test]
fn bad_wiring_names_the_key() {
    let e = |sets: &[&str], every| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        CascadeWiring::new(&signals(), &sets, every)
            .unwrap_err()
            .to_string()
    };
    assert!(e(&[], 1).contains("cascade.sets"));
    assert!(e(&["w"], 1).contains("cascade.sets: no measured signal 'w'"));
    assert!(e(&["v", "v"], 1).contains("named twice"));
    assert!(e(&["v"], 0).contains("cascade.every"));
}

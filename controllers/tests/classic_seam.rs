//! The classic controllers at the seam: anti-windup, failed solves as counted fallbacks, the
//! operating point and the signal wiring.

mod classic_common;

use classic_common::{siso_signals, step, CarimaPlant};
use mpc_controllers::control::classic::{
    Constraints, Gpc, GpcDesign, GpcSettings, PerChannel, QpMethod,
};
use mpc_controllers::iomodel::Carima;
use mpc_controllers::{Controller, Signals, SolveStatus};

fn settings() -> GpcSettings {
    let mut s = GpcSettings::new(Carima::siso(vec![1.0, -0.8], vec![0.4, 0.6], 1, vec![]).unwrap());
    (s.n2, s.nu, s.lambda) = (3, 3, PerChannel::All(0.8));
    s
}

/// Under an effort limit the controller remembers the applied (clamped) input: its inputs equal
/// those of the R-S-T difference equation whose move history is the applied moves, step by step.
#[test]
fn anti_windup_remembers_the_applied_input() {
    let s = settings();
    let law = GpcDesign::new(&s).unwrap().rst().unwrap();
    let mut signals = siso_signals();
    signals.effort_limit = vec![0.3];
    let mut gpc = Gpc::new(&signals, &s).unwrap();
    let r = |t: usize| vec![if t < 30 { 1.0 } else { 0.0 }];
    let mut plant = CarimaPlant::new(&[1.0, -0.8], &[0.4, 0.6], 1, &[1.0]);
    let mut plant2 = CarimaPlant::new(&[1.0, -0.8], &[0.4, 0.6], 1, &[1.0]);
    let (mut ys, mut dus, mut u2) = (vec![0.0; 2], vec![0.0; 2], 0.0);
    let mut saturated = 0;
    for t in 0..60 {
        let y = plant.output(0.0);
        let cmd = step(&mut gpc, t, &[y], &r);
        let u = cmd.u[0];
        assert!(u.abs() <= 0.3 + 1e-15, "t {t}: u {u}");
        assert!((cmd.diag.planned_inputs.unwrap()[(0, 0)] - u).abs() < 1e-15);
        plant.input(u);
        // R-S-T with the applied move fed back.
        let y2 = plant2.output(0.0);
        ys.rotate_right(1);
        ys[0] = y2;
        let mut du: f64 = (0..3).map(|j| law.t[j] * r(t + j + 1)[0]).sum();
        du -= law.s[0] * ys[0] + law.s[1] * ys[1];
        du -= law.r[1] * dus[0];
        let un = (u2 + du).clamp(-0.3, 0.3);
        dus.rotate_right(1);
        dus[0] = un - u2;
        u2 = un;
        plant2.input(u2);
        assert!((u - u2).abs() < 1e-12, "t {t}: {u} vs {u2}");
        saturated += (u.abs() > 0.3 - 1e-12) as usize;
    }
    assert!(saturated >= 3, "the limit was active at {saturated} steps");
}

/// Contradictory bounds make every QP fail: each step is a fallback holding the last applied
/// input, reported as `SolveStatus::Fallback` and counted, with either solver.
#[test]
fn failed_solves_are_counted_fallbacks() {
    for method in [QpMethod::ActiveSet, QpMethod::InteriorPoint] {
        let mut s = settings();
        s.qp_method = method;
        s.constraints = Constraints {
            du_max: Some(PerChannel::All(0.01)),
            y_max: Some(PerChannel::All(-1.0)),
            ..Default::default()
        };
        let mut gpc = Gpc::new(&siso_signals(), &s).unwrap();
        let r = |_t: usize| vec![0.0];
        for t in 0..5 {
            let cmd = step(&mut gpc, t, &[0.0], &r);
            assert!(
                matches!(cmd.diag.status, SolveStatus::Fallback(_)),
                "{method:?}: {:?}",
                cmd.diag.status
            );
            assert_eq!(cmd.u[0], 0.0);
            assert_eq!(gpc.fallback_steps(), t as u64 + 1);
            assert_eq!(cmd.diag.extra[0], ("fallbacks", (t + 1) as f64));
        }
    }
}

/// The model works on deviations from the operating point (`y0`, `u0`); only the listed
/// actuated joints get effort, in actuated order.
#[test]
fn operating_point_and_wiring() {
    let signals = Signals {
        measured: vec!["other".into(), "y".into()],
        reference: vec!["y".into()],
        actuated: vec!["a".into(), "u".into()],
        effort_limit: vec![f64::INFINITY; 2],
        period: 1.0,
    };
    let mut s = settings();
    s.signals.inputs = vec!["u".into()];
    s.signals.y0 = vec![2.0];
    s.signals.u0 = vec![1.0];
    let mut shifted = Gpc::new(&signals, &s).unwrap();
    let mut plain = Gpc::new(&siso_signals(), &settings()).unwrap();
    let mut plant = CarimaPlant::new(&[1.0, -0.8], &[0.4, 0.6], 1, &[1.0]);
    for t in 0..30 {
        let y = plant.output(0.0);
        let a = step(&mut shifted, t, &[7.0, 2.0 + y], &|_t| vec![3.0]);
        let b = step(&mut plain, t, &[y], &|_t| vec![1.0]);
        assert_eq!(a.u.len(), 2);
        assert_eq!(a.u[0], 0.0);
        assert!((a.u[1] - 1.0 - b.u[0]).abs() < 1e-12, "t {t}");
        assert_eq!(a.diag.planned_inputs.as_ref().unwrap().shape(), (2, 3));
        assert!(
            (a.diag.predicted.as_ref().unwrap()[(0, 0)] - 2.0 - b.diag.predicted.unwrap()[(0, 0)])
                .abs()
                < 1e-12
        );
        plant.input(b.u[0]);
    }
    assert_eq!(shifted.preview_len(), 4);
    let mut bad = settings();
    bad.signals.outputs = vec!["y".into(), "y".into()];
    let e = Gpc::new(&siso_signals(), &bad).unwrap_err().to_string();
    assert!(e.contains("gpc.signals.outputs"), "{e}");
}

//! DMC: its equivalence with GPC where the theory gives it, the Wood-Berry column under MIMO DMC
//! and GPC, and the models it must refuse.

mod classic_common;

use classic_common::{max_diff, mimo_signals, siso_signals, step, TfPlant};
use mpc_controllers::control::classic::{
    Constraints, Dmc, DmcSettings, Gpc, GpcSettings, PerChannel,
};
use mpc_controllers::iomodel::{Carima, StepResponse, TransferFunction};
use mpc_controllers::Controller;

const A: [f64; 3] = [1.0, -1.2, 0.32];
const B: [f64; 2] = [1.0, 0.3];

fn model() -> Carima {
    Carima::siso(A.to_vec(), B.to_vec(), 1, vec![]).unwrap()
}

fn pair(t: Vec<Vec<f64>>, constraints: Constraints) -> (Dmc, Gpc) {
    let mut d = DmcSettings::new(StepResponse::from_carima(&model(), 200, 210).unwrap());
    (d.n2, d.nu, d.lambda) = (15, 3, PerChannel::All(1.0));
    d.constraints = constraints.clone();
    let mut g = GpcSettings::new(model());
    (g.n2, g.nu, g.lambda) = (15, 3, PerChannel::All(1.0));
    g.t = t;
    g.constraints = constraints;
    (
        Dmc::new(&siso_signals(), &d).unwrap(),
        Gpc::new(&siso_signals(), &g).unwrap(),
    )
}

/// Both controllers in closed loop on the same plant (`A = 1 - 1.2 z^-1 + 0.32 z^-2`,
/// `B = 1 + 0.3 z^-1`, delay 1), an output load `load(t)` added to the measurement.
fn run(c: &mut dyn Controller, load: &dyn Fn(usize) -> f64, n: usize) -> Vec<f64> {
    let mut plant = TfPlant::siso(&A, &B, 1);
    let r = |t: usize| vec![if t < 25 { 1.0 } else { -0.5 }];
    (0..n)
        .map(|t| {
            let y = plant.output()[0] + load(t);
            let u = step(c, t, &[y], &r).u[0];
            plant.input(&[u]);
            u
        })
        .collect()
}

/// DMC with the plant's step response as its model and GPC with `C = T = 1` choose the same
/// moves when (i) the plant is stable and the step response is long enough that its truncation
/// is below round-off (here `0.8^200`), (ii) the plant is exactly the model and nothing disturbs
/// it, (iii) both start from rest, (iv) the same `N1`, `N2`, `Nu`, `lambda`: then both predictors
/// are exact and the two least-squares problems coincide. The same holds with constraints (both
/// QPs are the same problem).
#[test]
fn dmc_equals_gpc_on_the_nominal_plant() {
    let none = |_t: usize| 0.0;
    let (mut dmc, mut gpc) = pair(vec![], Constraints::default());
    let (ud, ug) = (run(&mut dmc, &none, 60), run(&mut gpc, &none, 60));
    assert!(max_diff(&ud, &ug) < 1e-9, "{:e}", max_diff(&ud, &ug));
    let bounds = Constraints {
        du_max: Some(PerChannel::All(0.02)),
        u_min: Some(PerChannel::All(-0.06)),
        u_max: Some(PerChannel::All(0.12)),
        ..Default::default()
    };
    let (mut dmc, mut gpc) = pair(vec![], bounds);
    let (ud, ug) = (run(&mut dmc, &none, 60), run(&mut gpc, &none, 60));
    assert!(
        max_diff(&ud, &ug) < 1e-7,
        "constrained: {:e}",
        max_diff(&ud, &ug)
    );
    assert!(ud.windows(2).any(|w| (w[1] - w[0]).abs() > 0.02 - 1e-6));
}

/// Under an output load DMC's constant-disturbance predictor is GPC's with `T = C = A` (the noise
/// model `C / (A Delta) = 1 / Delta`, a random walk on the output): same moves; GPC with `T = 1`
/// (noise `1 / (A Delta)`) predicts the load differently and moves differently.
#[test]
fn dmc_equals_gpc_with_t_equal_to_a_under_a_load() {
    let load = |t: usize| if t >= 10 { 0.3 } else { 0.0 };
    let (mut dmc, mut gpc) = pair(vec![A.to_vec()], Constraints::default());
    let (ud, ug) = (run(&mut dmc, &load, 60), run(&mut gpc, &load, 60));
    assert!(max_diff(&ud, &ug) < 1e-9, "{:e}", max_diff(&ud, &ug));
    let (_, mut gpc1) = pair(vec![], Constraints::default());
    let u1 = run(&mut gpc1, &load, 60);
    assert!(max_diff(&ud, &u1) > 1e-3, "{:e}", max_diff(&ud, &u1));
}

/// Wood and Berry's column `G11 = 12.8 e^-s / (16.7 s + 1)`, `G12 = -18.9 e^-3s / (21 s + 1)`,
/// `G21 = 6.6 e^-7s / (10.9 s + 1)`, `G22 = -19.4 e^-3s / (14.4 s + 1)` (minutes), zero-order
/// hold at 1 min (`z^-(1 + theta) K (1 - a) / (1 - a z^-1)`, `a = exp(-1 / tau)`), under MIMO DMC
/// and MIMO GPC (`N2 = 30`, `Nu = 5`, `lambda = 1`): the same moves (nominal, the step response
/// kept for 700 samples), offset-free set-point changes on each output, the interaction visible
/// on the other output, and the RGA `lambda11 = 1 / (1 - K12 K21 / (K11 K22)) = 2.0094` from the
/// model's settled gains.
#[test]
fn wood_berry_under_mimo_dmc_and_gpc() {
    let fo = |k: f64, tau: f64, theta: usize| {
        let a = (-1.0 / tau).exp();
        TransferFunction::new(vec![k * (1.0 - a)], vec![1.0, -a], 1 + theta).unwrap()
    };
    let tf = vec![
        vec![fo(12.8, 16.7, 1), fo(-18.9, 21.0, 3)],
        vec![fo(6.6, 10.9, 7), fo(-19.4, 14.4, 3)],
    ];
    let carima = Carima::new(tf.clone(), vec![]).unwrap();
    let step_model = StepResponse::from_carima(&carima, 700, 710).unwrap();
    let k = step_model.gains();
    let rga = 1.0 / (1.0 - k[(0, 1)] * k[(1, 0)] / (k[(0, 0)] * k[(1, 1)]));
    let rga_formula = 1.0 / (1.0 - (-18.9 * 6.6) / (12.8 * -19.4));
    assert!(
        (rga - rga_formula).abs() < 1e-9 && (rga - 2.0094).abs() < 1e-4,
        "RGA {rga}"
    );
    let mut ds = DmcSettings::new(step_model);
    (ds.n2, ds.nu, ds.lambda) = (30, 5, PerChannel::All(1.0));
    let mut gs = GpcSettings::new(carima);
    (gs.n2, gs.nu, gs.lambda) = (30, 5, PerChannel::All(1.0));
    let signals = mimo_signals(2, 2);
    let r = |t: usize| vec![1.0, if t < 150 { 0.0 } else { 1.0 }];
    let sim = |c: &mut dyn Controller| {
        let mut plant = TfPlant::new(tf.clone());
        let (mut us, mut ys) = (Vec::new(), Vec::new());
        for t in 0..300 {
            let y = plant.output();
            let u = step(c, t, &y, &r).u;
            plant.input(u.as_slice());
            us.extend_from_slice(u.as_slice());
            ys.push(y);
        }
        (us, ys)
    };
    let (ud, yd) = sim(&mut Dmc::new(&signals, &ds).unwrap());
    let (ug, _) = sim(&mut Gpc::new(&signals, &gs).unwrap());
    assert!(
        max_diff(&ud, &ug) < 1e-8,
        "DMC vs GPC moves: {:e}",
        max_diff(&ud, &ug)
    );
    // Offset-free (before the preview of the second change reaches the controller, and at the end).
    assert!(
        (yd[119][0] - 1.0).abs() < 1e-3 && yd[119][1].abs() < 1e-3,
        "{:?}",
        yd[119]
    );
    assert!(
        (yd[299][0] - 1.0).abs() < 1e-3 && (yd[299][1] - 1.0).abs() < 1e-3,
        "{:?}",
        yd[299]
    );
    // Interaction: the other output leaves its setpoint while the controller moves both inputs.
    let dev2 = yd[..120].iter().map(|y| y[1].abs()).fold(0.0, f64::max);
    let dev1 = yd[150..]
        .iter()
        .map(|y| (y[0] - 1.0).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "Wood-Berry (DMC = GPC): RGA {rga:.4}; y1 step: y2 deviates up to {dev2:.4}; y2 step: y1 deviates up to {dev1:.4}"
    );
    assert!(dev2 > 0.01 && dev1 > 0.01, "interaction {dev2}, {dev1}");
    assert!(dev2 < 1.0 && dev1 < 1.0);
}

/// Models DMC must refuse, with the key named.
#[test]
fn unstable_and_unsettled_models_are_refused() {
    let err = |a: Vec<f64>, settling: usize, len: usize| {
        let m = Carima::siso(a, vec![1.0], 1, vec![]).unwrap();
        let s = DmcSettings::new(StepResponse::from_carima(&m, settling, len).unwrap());
        Dmc::new(&siso_signals(), &s).unwrap_err().to_string()
    };
    let e = err(vec![1.0, -1.05], 50, 100);
    assert!(
        e.contains("dmc.model.settling") && e.contains("not settled"),
        "{e}"
    );
    let e = err(vec![1.0, -1.0], 50, 100);
    assert!(e.contains("dmc.model.settling"), "{e}");
    let e = err(vec![1.0, -0.9], 10, 100);
    assert!(e.contains("dmc.model.settling"), "slower than stated: {e}");
    let e = err(vec![1.0, -0.5], 50, 50);
    assert!(
        e.contains("dmc.model.settling") && e.contains("samples past"),
        "{e}"
    );
    let m = Carima::siso(vec![1.0, -0.5], vec![1.0], 1, vec![]).unwrap();
    let mut s = DmcSettings::new(StepResponse::from_carima(&m, 50, 60).unwrap());
    assert!(Dmc::new(&siso_signals(), &s).is_ok());
    s.nu = 11;
    let e = Dmc::new(&siso_signals(), &s).unwrap_err().to_string();
    assert!(e.contains("dmc.nu"), "{e}");
    s.nu = 3;
    s.n1 = 12;
    let e = Dmc::new(&siso_signals(), &s).unwrap_err().to_string();
    assert!(e.contains("dmc.n1"), "{e}");
    s.n1 = 1;
    s.signals.outputs = vec!["nope".into()];
    let e = Dmc::new(&siso_signals(), &s).unwrap_err().to_string();
    assert!(e.contains("dmc.signals") && e.contains("nope"), "{e}");
}

/// DMC and GPC share one settings table: each refuses the key that belongs to the other's model,
/// naming it, and a world's TOML parses into either.
#[test]
fn each_move_law_refuses_the_other_models_key() {
    let mut d = DmcSettings::new(StepResponse::from_carima(&model(), 200, 210).unwrap());
    d.t = vec![vec![1.0, -0.5]];
    let e = Dmc::new(&siso_signals(), &d).err().unwrap().to_string();
    assert!(e.contains("dmc.t"), "{e}");
    let mut g = GpcSettings::new(model());
    g.settle_tolerance = Some(0.02);
    let e = Gpc::new(&siso_signals(), &g).err().unwrap().to_string();
    assert!(e.contains("gpc.settle_tolerance"), "{e}");
    let text =
        "model = { tf = [[{ b = [0.4, 0.6], a = [1.0, -0.8], delay = 1 }]] }\nn2 = 4\nbogus = 1";
    let e = toml::from_str::<GpcSettings>(text).unwrap_err().to_string();
    assert!(e.contains("unknown field `bogus`"), "{e}");
}

//! MAC, PFC, EHAC and EPSAC against closed forms and against GPC.

mod classic_common;

use classic_common::{max_diff, siso_signals, step, CarimaPlant, Rng, TfPlant};
use mpc_controllers::control::classic::{
    Basis, Ehac, EhacSettings, EhacStrategy, Epsac, EpsacSettings, Gpc, GpcSettings, Mac,
    MacSettings, PerChannel, Pfc, PfcModel, PfcSettings, ReferenceSettings,
};
use mpc_controllers::iomodel::{poly, Carima, ImpulseResponse, RlsSettings, TransferFunction};
use mpc_controllers::Controller;

/// `alpha` as a reference time constant at period 1.
fn tr(alpha: f64) -> ReferenceSettings {
    ReferenceSettings {
        time_constant: -1.0 / alpha.ln(),
    }
}

/// MAC on `y = 0.5 z^-1 / (1 - 0.7 z^-1) u` (its impulse response kept for 80 samples, the
/// truncation 0.7^80 below round-off), `P = 10`, `lambda = 0.5`, `alpha = 0.6`, disturbance
/// filter 0.3: the simulated steady-state errors for the setpoint 1, then with a load 0.4 on the
/// output, equal the closed form `(r - d)(1 - k'S) / (1 - k'S + K sum k_j (1 - alpha^j))` (see
/// the `mac` module); with `lambda = 0` the offset is gone.
#[test]
fn mac_offset_matches_its_closed_form() {
    let (a, b) = ([1.0, -0.7], [0.5]);
    let m = Carima::siso(a.to_vec(), b.to_vec(), 1, vec![]).unwrap();
    for lambda in [0.5, 0.0] {
        let mut s = MacSettings::new(ImpulseResponse::from_carima(&m, 80, 100).unwrap());
        s.n2 = 10;
        s.lambda = PerChannel::All(lambda);
        s.reference = tr(0.6);
        s.disturbance_filter = 0.3;
        let mut mac = Mac::new(&siso_signals(), &s).unwrap();
        let (e_r, e_d) = (
            mac.steady_state_error(1.0, 0.0),
            mac.steady_state_error(1.0, 0.4),
        );
        let mut plant = TfPlant::siso(&a, &b, 1);
        let r = |_t: usize| vec![1.0];
        let mut errs = Vec::new();
        for t in 0..400 {
            let y = plant.output()[0] + if t >= 200 { 0.4 } else { 0.0 };
            let u = step(&mut mac, t, &[y], &r).u[0];
            plant.input(&[u]);
            if t == 199 || t == 399 {
                errs.push(1.0 - y);
            }
        }
        assert!(
            (errs[0] - e_r).abs() < 1e-9,
            "lambda {lambda}: {} vs {e_r}",
            errs[0]
        );
        assert!(
            (errs[1] - e_d).abs() < 1e-9,
            "lambda {lambda}: {} vs {e_d}",
            errs[1]
        );
        if lambda > 0.0 {
            assert!(e_r > 1e-2 && e_d > 1e-2, "offsets {e_r}, {e_d}");
            eprintln!("MAC lambda {lambda}: steady-state error {e_r:.6} (setpoint), {e_d:.6} (with load 0.4)");
        } else {
            assert!(e_r.abs() < 1e-12 && errs[0].abs() < 1e-9 && errs[1].abs() < 1e-9);
        }
    }
    // An unstable model is refused.
    let bad = Carima::siso(vec![1.0, -1.05], vec![1.0], 1, vec![]).unwrap();
    let s = MacSettings::new(ImpulseResponse::from_carima(&bad, 50, 100).unwrap());
    let e = Mac::new(&siso_signals(), &s).unwrap_err().to_string();
    assert!(e.contains("mac.model.settling"), "{e}");
}

/// PFC with a first-order model (`K = 2`, `tau = 5`), one coincidence point `h = 4` and a step
/// basis, on a mismatched plant (`K = 2.6`, `tau = 4`) with a load: every input equals the
/// textbook law `u = (w(h) - y^_p) / (K (1 - a^h)) + y_m / K`,
/// `w(h) = r(t+theta+h) - alpha^h (r(t+theta) - y^_p)`, `y^_p = y_p + y_m(t) - y_m(t-theta)`
/// (computed here from a separate copy of the model), without and with a delay of 3; the state-
/// space form of the same model gives the same inputs; the setpoint is reached without offset.
#[test]
fn pfc_matches_the_closed_form_law() {
    for theta in [0usize, 3] {
        let (k, tau, h, alpha) = (2.0f64, 5.0f64, 4usize, (-1.0f64 / 3.0).exp());
        let a = (-1.0 / tau).exp();
        let first = PfcSettings {
            model: PfcModel::FirstOrder {
                gain: k,
                time_constant: tau,
                delay: theta,
            },
            basis: vec![Basis::Step],
            coincidence: vec![h],
            reference: ReferenceSettings { time_constant: 3.0 },
            signals: Default::default(),
            constraints: Default::default(),
        };
        let mut ss = first.clone();
        ss.model = PfcModel::StateSpace {
            a: vec![vec![a]],
            b: vec![vec![k * (1.0 - a)]],
            c: vec![vec![1.0]],
            delay: theta,
        };
        let mut pfc = Pfc::new(&siso_signals(), &first).unwrap();
        let mut pfc_ss = Pfc::new(&siso_signals(), &ss).unwrap();
        let ap = (-1.0f64 / 4.0).exp();
        let mut plant = TfPlant::siso(&[1.0, -ap], &[2.6 * (1.0 - ap)], 1 + theta);
        let r = |t: usize| vec![if t < 40 { 1.0 } else { 2.0 }];
        let mut ym_hist = vec![0.0; theta + 1];
        let mut ym = 0.0;
        let mut y = 0.0;
        for t in 0..200 {
            y = plant.output()[0] + if t >= 100 { 0.3 } else { 0.0 };
            ym_hist.rotate_right(1);
            ym_hist[0] = ym;
            let yp = y + ym - ym_hist[theta];
            let w = r(t + theta + h)[0] - alpha.powi(h as i32) * (r(t + theta)[0] - yp);
            let want = (w - yp) / (k * (1.0 - a.powi(h as i32))) + ym / k;
            let u = step(&mut pfc, t, &[y], &r).u[0];
            let u_ss = step(&mut pfc_ss, t, &[y], &r).u[0];
            assert!(
                (u - want).abs() < 1e-12,
                "theta {theta}, t {t}: {u} vs {want}"
            );
            assert!((u - u_ss).abs() < 1e-12);
            ym = a * ym + k * (1.0 - a) * u;
            plant.input(&[u]);
        }
        assert!((y - 2.0).abs() < 1e-6, "theta {theta}: y = {y}");
    }
}

/// With a perfect model, a ramp setpoint is tracked without lag by the step + ramp basis (two
/// coincidence points), and with a lag by the step basis alone.
#[test]
fn pfc_ramp_basis_tracks_a_ramp() {
    let (k, tau) = (2.0, 5.0);
    let a = (-1.0f64 / tau).exp();
    let run = |basis: Vec<Basis>, coincidence: Vec<usize>| {
        let s = PfcSettings {
            model: PfcModel::FirstOrder {
                gain: k,
                time_constant: tau,
                delay: 0,
            },
            basis,
            coincidence,
            reference: ReferenceSettings { time_constant: 2.0 },
            signals: Default::default(),
            constraints: Default::default(),
        };
        let mut pfc = Pfc::new(&siso_signals(), &s).unwrap();
        let mut plant = TfPlant::siso(&[1.0, -a], &[k * (1.0 - a)], 1);
        let r = |t: usize| vec![0.05 * t as f64];
        let mut err = 0.0;
        for t in 0..300 {
            let y = plant.output()[0];
            err = r(t)[0] - y;
            let u = step(&mut pfc, t, &[y], &r).u[0];
            plant.input(&[u]);
        }
        err
    };
    let with_ramp = run(vec![Basis::Step, Basis::Ramp], vec![3, 8]);
    let step_only = run(vec![Basis::Step], vec![4]);
    eprintln!(
        "PFC ramp 0.05 / sample: lag with step + ramp {with_ramp:.3e}, step only {step_only:.4}"
    );
    assert!(with_ramp.abs() < 1e-9, "{with_ramp}");
    assert!(step_only.abs() > 1e-2, "{step_only}");
    let bad = PfcSettings {
        model: PfcModel::StateSpace {
            a: vec![vec![1.01]],
            b: vec![vec![1.0]],
            c: vec![vec![1.0]],
            delay: 0,
        },
        basis: vec![Basis::Step],
        coincidence: vec![2],
        reference: Default::default(),
        signals: Default::default(),
        constraints: Default::default(),
    };
    let e = Pfc::new(&siso_signals(), &bad).unwrap_err().to_string();
    assert!(e.contains("pfc.model.a"), "{e}");
    let mut bad2 = bad.clone();
    bad2.model = PfcModel::FirstOrder {
        gain: 1.0,
        time_constant: 1.0,
        delay: 0,
    };
    bad2.basis = vec![Basis::Step, Basis::Ramp];
    let e = Pfc::new(&siso_signals(), &bad2).unwrap_err().to_string();
    assert!(e.contains("pfc.coincidence"), "{e}");
}

/// EHAC on `y = b z^-d / (1 - a z^-1) u` (`a = 0.8`, `b = 0.5`) against the closed form of the
/// incremental predictor: `g_k = b (1 - a^(k-d+1)) / (1 - a)`, `alpha_j = g_(N-j)`,
/// `f_N = y(t) + (a Delta y(t) + [d = 2] b Delta u(t-1)) (1 - a^N) / (1 - a)` (for `d = 1` the
/// move `Delta u(t)` is a decision), and `Delta u = alpha_0 (w - f_N) / sum alpha_j^2`
/// (`min_increments`) or `(w - f_N) / alpha_0` (`constant_input`).
#[test]
fn ehac_matches_the_one_point_closed_form() {
    let (a, b) = (0.8, 0.5);
    for (d, n) in [(1usize, 4usize), (2, 5)] {
        for strategy in [EhacStrategy::MinIncrements, EhacStrategy::ConstantInput] {
            let s = EhacSettings {
                model: TransferFunction::new(vec![b], vec![1.0, -a], d).unwrap(),
                n,
                strategy,
                reference: Default::default(),
                signals: Default::default(),
                constraints: Default::default(),
            };
            let mut ehac = Ehac::new(&siso_signals(), &s).unwrap();
            let g = |k: usize| {
                if k < d {
                    0.0
                } else {
                    b * (1.0 - a.powi((k - d + 1) as i32)) / (1.0 - a)
                }
            };
            let alpha: Vec<f64> = (0..=n - d).map(|j| g(n - j)).collect();
            let mut plant = TfPlant::siso(&[1.0, -a], &[b], d);
            let r = |t: usize| vec![[1.0, -0.5, 0.8][(t / 20).min(2)]];
            let (mut y_prev, mut du_prev, mut u) = (0.0, 0.0, 0.0);
            let mut y = 0.0;
            for t in 0..100 {
                y = plant.output()[0];
                let dy = if t == 0 { 0.0 } else { y - y_prev };
                let past = if d == 2 { b * du_prev } else { 0.0 };
                let f = y + (a * dy + past) * (1.0 - a.powi(n as i32)) / (1.0 - a);
                let w = r(t + n)[0];
                let want = match strategy {
                    EhacStrategy::MinIncrements => {
                        alpha[0] * (w - f) / alpha.iter().map(|v| v * v).sum::<f64>()
                    }
                    EhacStrategy::ConstantInput => (w - f) / alpha[0],
                };
                let un = step(&mut ehac, t, &[y], &r).u[0];
                assert!(
                    (un - u - want).abs() < 1e-12,
                    "d {d}, {strategy:?}, t {t}: {} vs {want}",
                    un - u
                );
                du_prev = un - u;
                u = un;
                y_prev = y;
                plant.input(&[u]);
            }
            assert!((y - 0.8).abs() < 1e-3, "d {d}, {strategy:?}: y = {y}");
        }
    }
    let s = EhacSettings {
        model: TransferFunction::new(vec![0.5], vec![1.0, -0.8], 3).unwrap(),
        n: 2,
        strategy: EhacStrategy::MinIncrements,
        reference: Default::default(),
        signals: Default::default(),
        constraints: Default::default(),
    };
    let e = Ehac::new(&siso_signals(), &s).unwrap_err().to_string();
    assert!(e.contains("ehac.n"), "{e}");
}

const A: [f64; 3] = [1.0, -1.2, 0.32];
const B: [f64; 2] = [1.0, 0.3];

/// EPSAC and GPC in closed loop on the same noisy, loaded CARIMA plant (`delay 2`); returns the
/// inputs of both.
fn epsac_vs_gpc(c: &[f64], d: &[f64], t: &[f64], nu: usize, lambda: f64) -> (Vec<f64>, Vec<f64>) {
    let tf = TransferFunction::new(B.to_vec(), A.to_vec(), 2).unwrap();
    let mut es = EpsacSettings::new(tf);
    (es.c, es.d, es.n2, es.nu, es.lambda) = (c.to_vec(), d.to_vec(), 12, nu, lambda);
    let mut gs = GpcSettings::new(Carima::siso(A.to_vec(), B.to_vec(), 2, vec![]).unwrap());
    (gs.n1, gs.n2, gs.nu, gs.lambda) = (2, 12, nu, PerChannel::All(lambda));
    gs.t = vec![t.to_vec()];
    let mut out = Vec::new();
    let controllers: [Box<dyn Controller>; 2] = [
        Box::new(Epsac::new(&siso_signals(), &es).unwrap()),
        Box::new(Gpc::new(&siso_signals(), &gs).unwrap()),
    ];
    for mut ctrl in controllers {
        let mut plant = CarimaPlant::new(&A, &B, 2, &[1.0, -0.5]);
        let mut rng = Rng(21);
        let r = |t: usize| vec![if t < 30 { 1.0 } else { 0.2 }];
        let mut us = Vec::new();
        for k in 0..80 {
            let e = if k == 0 { 0.0 } else { 0.02 * rng.normal() };
            let y = plant.output(e) + if k >= 50 { 0.3 } else { 0.0 };
            let u = step(ctrl.as_mut(), k, &[y], &r).u[0];
            plant.input(u);
            us.push(u);
        }
        out.push(us);
    }
    (out.remove(0), out.remove(0))
}

/// EPSAC's prediction with the disturbance filter `C / D` is GPC's with the noise model
/// `T / (A Delta)` when the two agree (both start from rest; the plant here has noise and a
/// load, so the predictors are exercised): constant future control (`Nu = 1`, `lambda = 0`)
/// with `C = 1`, `D = Delta` equals GPC with `T = A`; with `C = 1`, `D = A Delta` GPC with `T = 1`;
/// the several-moves variant (`Nu = 3`, `lambda = 0.5`) with `C = 1 - 0.5 z^-1`,
/// `D = A Delta` GPC with `T = 1 - 0.5 z^-1`. A mismatched pair differs.
#[test]
fn epsac_equals_gpc_where_the_disturbance_models_agree() {
    let ad = poly::mul(&A, &poly::DELTA);
    type Case<'a> = (&'a [f64], &'a [f64], &'a [f64], usize, f64);
    let cases: [Case; 3] = [
        (&[1.0], &poly::DELTA, &A, 1, 0.0),
        (&[1.0], &ad, &[1.0], 1, 0.0),
        (&[1.0, -0.5], &ad, &[1.0, -0.5], 3, 0.5),
    ];
    for (i, (c, d, t, nu, lambda)) in cases.iter().enumerate() {
        let (ue, ug) = epsac_vs_gpc(c, d, t, *nu, *lambda);
        let diff = max_diff(&ue, &ug);
        assert!(diff < 1e-9, "case {i}: {diff:e}");
    }
    let (ue, ug) = epsac_vs_gpc(&[1.0], &poly::DELTA, &[1.0], 1, 0.0);
    assert!(max_diff(&ue, &ug) > 1e-3);
}

/// EPSAC with the on-line model: started from a wrong model of the right orders, RLS on the
/// increments of noise-free closed-loop data recovers the plant's parameters, and the loop then
/// tracks the setpoint.
#[test]
fn epsac_rls_learns_the_plant_on_line() {
    let (a, b) = ([1.0, -1.5, 0.7], [1.0, 0.5]);
    let mut s =
        EpsacSettings::new(TransferFunction::new(vec![0.5, 0.1], vec![1.0, -0.5, 0.0], 1).unwrap());
    (s.n2, s.nu, s.lambda) = (10, 2, 0.1);
    s.adapt = Some(RlsSettings {
        forgetting: 1.0,
        p0: 1e6,
    });
    let mut epsac = Epsac::new(&siso_signals(), &s).unwrap();
    let mut plant = TfPlant::siso(&a, &b, 1);
    let r = |t: usize| {
        vec![if (t / 30).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        }]
    };
    let mut y_end = 0.0;
    for t in 0..300 {
        let y = plant.output()[0];
        if t == 289 {
            // (Before the preview shows the next switch.)
            y_end = y;
        }
        let u = step(&mut epsac, t, &[y], &r).u[0];
        assert!(u.is_finite());
        plant.input(&[u]);
    }
    let (am, bd) = epsac.model();
    assert!(max_diff(am, &a) < 1e-6, "A {am:?}");
    assert!(max_diff(bd, &[0.0, 1.0, 0.5]) < 1e-6, "B {bd:?}");
    assert!((y_end + 1.0).abs() < 1e-4, "y(289) = {y_end}");
    assert_eq!(epsac.model_rejects(), 0);
}

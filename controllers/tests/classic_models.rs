//! The input-output models against second methods: the Diophantine identities on random
//! polynomials, step and impulse responses against simulation, ARX against the true model, RLS
//! against the batch least squares.

mod classic_common;

use classic_common::{max_diff, Rng, TfPlant};
use mpc_controllers::iomodel::convert::{impulse_to_step, step_to_impulse};
use mpc_controllers::iomodel::{
    fit_arx, poly, Carima, Diophantine, ImpulseResponse, MisoRow, Predictor, Rls, RlsSettings,
    StepResponse, TransferFunction,
};
use nalgebra::{DMatrix, DVector};

fn random_monic(rng: &mut Rng, degree: usize, scale: f64) -> Vec<f64> {
    let mut p = vec![1.0];
    p.extend((0..degree).map(|_| scale * rng.uniform()));
    p
}

/// A stable monic polynomial from real roots of modulus below `r`.
fn stable(rng: &mut Rng, degree: usize, r: f64) -> Vec<f64> {
    (0..degree).fold(vec![1.0], |acc, _| {
        poly::mul(&acc, &[1.0, -r * rng.uniform()])
    })
}

/// `E_j A Delta + z^-j F_j = T` and `E_j Bd = G_j T + z^-(j+1) Gamma_j` coefficient by
/// coefficient, for random monic `A` (stable or not) and `T` and random `B` and delays.
#[test]
fn diophantine_identities_hold_for_random_polynomials() {
    let mut rng = Rng(0x5eed);
    for case in 0..300 {
        let a = random_monic(&mut rng, 1 + case % 4, 1.2);
        let t = random_monic(&mut rng, case % 4, 0.9);
        let n = 25;
        let d = Diophantine::new(&a, &t, n).unwrap();
        for j in 1..=n {
            let scale = 1.0
                + d.e[j - 1].iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                    * d.a_tilde.iter().map(|v| v.abs()).sum::<f64>();
            let res = d.residual(j);
            assert!(
                res <= 1e-12 * scale,
                "case {case}, j {j}: {res:e} (scale {scale:e})"
            );
            assert_eq!(d.e[j - 1].len(), j);
        }
        let delay = 1 + case % 3;
        let b: Vec<f64> = (0..1 + case % 3).map(|_| rng.uniform()).collect();
        let row = MisoRow {
            a: a.clone(),
            bd: vec![poly::shift(&b, delay)],
            c: vec![1.0],
        };
        let p = Predictor::new(&row, &t, n).unwrap();
        // g is the step response of z^-d B / A, computed another way.
        let tf = TransferFunction::new(b.clone(), a.clone(), delay).unwrap();
        let g = tf.step_coefficients(n);
        let gs = 1.0 + g.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        assert!(max_diff(&p.g[0], &g) <= 1e-12 * gs, "case {case}");
        for j in 1..=n {
            let scale = 1.0
                + d.e[j - 1].iter().fold(0.0_f64, |m, v| m.max(v.abs()))
                    * (1.0 + b.iter().map(|v| v.abs()).sum::<f64>())
                    * t.iter().map(|v| v.abs()).sum::<f64>();
            let res = p.split_residual(0, j);
            assert!(res <= 1e-12 * scale, "case {case}, j {j}: split {res:e}");
        }
    }
}

/// The step and impulse responses from series division equal the simulated responses of the
/// difference equation; step <-> impulse conversions are inverse to each other.
#[test]
fn responses_of_transfer_functions_match_simulation() {
    let mut rng = Rng(3);
    for case in 0..50 {
        let a = stable(&mut rng, 1 + case % 3, 0.95);
        let b: Vec<f64> = (0..1 + case % 3).map(|_| rng.uniform()).collect();
        let delay = 1 + case % 4;
        let tf = TransferFunction::new(b.clone(), a.clone(), delay).unwrap();
        let n = 60;
        let (mut sp, mut ip) = (TfPlant::siso(&a, &b, delay), TfPlant::siso(&a, &b, delay));
        let (mut ys, mut yi) = (Vec::new(), Vec::new());
        for k in 0..=n {
            let (s, i) = (sp.output()[0], ip.output()[0]);
            if k > 0 {
                ys.push(s);
                yi.push(i);
            } else {
                assert_eq!((s, i), (0.0, 0.0));
            }
            sp.input(&[1.0]);
            ip.input(&[if k == 0 { 1.0 } else { 0.0 }]);
        }
        let g = tf.step_coefficients(n);
        let h = tf.impulse_coefficients(n);
        let scale = 1.0 + g.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
        let dg = max_diff(&g, &ys);
        assert!(
            dg < 1e-12 * scale,
            "case {case}: step {dg:e} (scale {scale:e})"
        );
        assert!(max_diff(&h, &yi) < 1e-12 * scale, "case {case}: impulse");
        assert!(max_diff(&step_to_impulse(&g), &h) < 1e-12 * scale);
        assert!(max_diff(&impulse_to_step(&h), &g) < 1e-12 * scale);
        // Model structs: the same numbers, held / zero beyond the settling length.
        let m = Carima::siso(a.clone(), b.clone(), delay, vec![]).unwrap();
        let s = StepResponse::from_carima(&m, 40, n).unwrap();
        let i = ImpulseResponse::from_carima(&m, 40, n).unwrap();
        assert_eq!(s.coefficient(0, 0, 0), 0.0);
        assert_eq!(s.coefficient(0, 0, 7), g[6]);
        assert_eq!(s.coefficient(0, 0, 55), g[39]);
        assert_eq!(i.coefficient(0, 0, 41), 0.0);
        assert!(max_diff(&s.to_impulse().h[0][0], &i.h[0][0]) < 1e-12 * scale);
        assert!(max_diff(&i.to_step().g[0][0], &s.g[0][0]) < 1e-12 * scale);
    }
}

const A_TRUE: [f64; 3] = [1.0, -1.5, 0.7];
const B_TRUE: [f64; 2] = [1.0, 0.5];
const DELAY: usize = 2;

/// ARX data: `A y = z^-2 B u + e`, `u` a random binary signal.
fn arx_data(n: usize, sigma: f64, seed: u64) -> (Vec<f64>, Vec<f64>) {
    let mut rng = Rng(seed);
    let u: Vec<f64> = (0..n).map(|_| rng.uniform().signum()).collect();
    let mut y = vec![0.0; n];
    for t in 0..n {
        let mut v = sigma * rng.normal();
        for i in 1..3 {
            if t >= i {
                v -= A_TRUE[i] * y[t - i];
            }
        }
        for (k, bk) in B_TRUE.iter().enumerate() {
            if t >= DELAY + k {
                v += bk * u[t - DELAY - k];
            }
        }
        y[t] = v;
    }
    (u, y)
}

fn theta_true() -> Vec<f64> {
    vec![A_TRUE[1], A_TRUE[2], B_TRUE[0], B_TRUE[1]]
}

/// Noiseless data give the model back to round-off; with equation noise of std 0.05 (ARX's own
/// noise model, where least squares is consistent) over 2000 samples the parameters are within
/// 0.01 (about ten standard errors) and the residual RMS is the noise's to 5 %.
#[test]
fn arx_recovers_a_second_order_model() {
    let (u, y) = arx_data(2000, 0.0, 1);
    let fit = fit_arx(&u, &y, 2, 2, DELAY).unwrap();
    assert!(
        max_diff(&fit.theta, &theta_true()) < 1e-9,
        "{:?}",
        fit.theta
    );
    assert_eq!(fit.model.a, vec![1.0, fit.theta[0], fit.theta[1]]);
    assert_eq!(fit.model.delay, DELAY);
    assert!(fit.nrmse_prediction < 1e-9 && fit.nrmse_simulation < 1e-8);
    let (u, y) = arx_data(2000, 0.05, 2);
    let fit = fit_arx(&u, &y, 2, 2, DELAY).unwrap();
    let err = max_diff(&fit.theta, &theta_true());
    assert!(err < 0.01, "noisy: {:?} ({err:e})", fit.theta);
    assert!(
        (fit.residual_rms / 0.05 - 1.0).abs() < 0.05,
        "rms {}",
        fit.residual_rms
    );
    assert!(fit.nrmse_prediction < 0.1 && fit.nrmse_simulation < 0.2);
    eprintln!(
        "ARX, noise 0.05: theta {:?} (error {err:.2e}), residual rms {:.4}, nrmse prediction {:.4}, simulation {:.4}",
        fit.theta, fit.residual_rms, fit.nrmse_prediction, fit.nrmse_simulation
    );
    // Bad input names the key.
    assert_eq!(fit_arx(&u, &y, 2, 0, 1).unwrap_err().key, "nb");
    assert_eq!(fit_arx(&u, &y, 2, 2, 0).unwrap_err().key, "delay");
    assert_eq!(fit_arx(&u[1..], &y, 2, 2, 1).unwrap_err().key, "u");
    let flat = vec![1.0; 200];
    assert_eq!(fit_arx(&flat, &flat, 2, 2, 1).unwrap_err().key, "u");
}

/// RLS against batch least squares built here from the regressors: with `lambda = 1` exactly
/// the regularised solution `(Phi'Phi + I/p0)^-1 Phi'y` (from `theta_0 = 0`); with forgetting
/// 0.99 the exponentially weighted one; with a large `p0` the ARX fit's parameters.
#[test]
fn rls_converges_to_the_batch_least_squares() {
    let (u, y) = arx_data(2000, 0.05, 4);
    let phi = |t: usize| vec![-y[t - 1], -y[t - 2], u[t - 2], u[t - 3]];
    for (forgetting, p0) in [(1.0, 100.0), (0.99, 100.0)] {
        let mut rls = Rls::new(&[0.0; 4], &RlsSettings { forgetting, p0 }).unwrap();
        let mut m = DMatrix::<f64>::identity(4, 4) / p0;
        let mut v = DVector::<f64>::zeros(4);
        for (t, &yt) in y.iter().enumerate().skip(3) {
            let p = phi(t);
            rls.update(&p, yt);
            let pv = DVector::from_vec(p);
            m = m * forgetting + &pv * pv.transpose();
            v = v * forgetting + &pv * yt;
        }
        let batch = m.lu().solve(&v).unwrap();
        let d = max_diff(rls.theta(), batch.as_slice());
        assert!(d < 1e-9, "forgetting {forgetting}: {d:e}");
    }
    let mut rls = Rls::new(
        &[0.0; 4],
        &RlsSettings {
            forgetting: 1.0,
            p0: 1e8,
        },
    )
    .unwrap();
    for (t, &yt) in y.iter().enumerate().skip(3) {
        rls.update(&phi(t), yt);
    }
    let fit = fit_arx(&u, &y, 2, 2, DELAY).unwrap();
    assert!(max_diff(rls.theta(), &fit.theta) < 1e-6);
    assert_eq!(
        Rls::new(
            &[0.0],
            &RlsSettings {
                forgetting: 1.5,
                p0: 1.0
            }
        )
        .unwrap_err()
        .key,
        "forgetting"
    );
}

/// Bad models name the key.
#[test]
fn bad_models_name_the_key() {
    let e = TransferFunction::new(vec![1.0], vec![0.5, 0.1], 1).unwrap_err();
    assert_eq!(e.key, "a");
    assert!(e.message.contains("monic"));
    assert_eq!(
        TransferFunction::new(vec![1.0], vec![1.0], 0)
            .unwrap_err()
            .key,
        "delay"
    );
    assert_eq!(
        TransferFunction::new(vec![], vec![1.0], 1).unwrap_err().key,
        "b"
    );
    let tf = TransferFunction::new(vec![1.0], vec![1.0, -0.5], 1).unwrap();
    let mut bad = tf.clone();
    bad.a[0] = 2.0;
    let e = Carima::new(vec![vec![tf.clone(), bad]], vec![]).unwrap_err();
    assert_eq!(e.key, "tf[0][1].a");
    let e = Carima::new(vec![vec![tf.clone()], vec![]], vec![]).unwrap_err();
    assert_eq!(e.key, "tf");
    let e = Carima::new(vec![vec![tf.clone()]], vec![vec![1.0], vec![1.0]]).unwrap_err();
    assert_eq!(e.key, "c");
    assert_eq!(
        StepResponse::siso(vec![1.0, 2.0], 3).unwrap_err().key,
        "settling"
    );
    assert_eq!(StepResponse::siso(vec![], 1).unwrap_err().key, "g");
    assert_eq!(
        StepResponse::new(vec![vec![vec![1.0], vec![1.0, 2.0]]], 1)
            .unwrap_err()
            .key,
        "g"
    );
    assert_eq!(
        Diophantine::new(&[1.0, 0.5], &[2.0], 3).unwrap_err().key,
        "t"
    );
    // The common denominator of a MIMO row: distinct denominators multiplied, numerators carry
    // the others.
    let t2 = TransferFunction::new(vec![2.0], vec![1.0, -0.2], 3).unwrap();
    let row = Carima::new(vec![vec![tf.clone(), t2, tf]], vec![])
        .unwrap()
        .row(0);
    assert!(max_diff(&row.a, &poly::mul(&[1.0, -0.5], &[1.0, -0.2])) < 1e-15);
    assert!(max_diff(&row.bd[0], &[0.0, 1.0, -0.2]) < 1e-15);
    assert!(max_diff(&row.bd[1], &[0.0, 0.0, 0.0, 2.0, -1.0]) < 1e-15);
}

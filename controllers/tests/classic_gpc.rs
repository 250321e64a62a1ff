//! GPC against textbook cases: the Camacho and Bordons example derived by hand, the R-S-T law
//! against the receding-horizon controller, Rossiter's constrained and unstable
//! non-minimum-phase cases, MacGregor's plant with and without the T filter.

mod classic_common;

use classic_common::{max_diff, siso_signals, step, CarimaPlant, Rng};
use mpc_controllers::control::classic::{
    Constraints, Gpc, GpcDesign, GpcSettings, PerChannel, QpMethod,
};
use mpc_controllers::iomodel::{poly, Carima};
use mpc_controllers::{Controller, SolveStatus};

fn settings(a: &[f64], b: &[f64], n1: usize, n2: usize, nu: usize, lambda: f64) -> GpcSettings {
    let mut s = GpcSettings::new(Carima::siso(a.to_vec(), b.to_vec(), 1, vec![]).unwrap());
    s.n1 = n1;
    s.n2 = n2;
    s.nu = nu;
    s.lambda = PerChannel::All(lambda);
    s
}

/// Camacho & Bordons' GPC example: `(1 - 0.8 z^-1) y(t) = (0.4 + 0.6 z^-1) u(t-1) + e(t) / Delta`,
/// `N1 = 1`, `N2 = Nu = 3`, `lambda = 0.8`.
///
/// Derivation by hand.
///
/// `A~ = A Delta = (1 - 0.8 z^-1)(1 - z^-1) = 1 - 1.8 z^-1 + 0.8 z^-2`.
///
/// Diophantine `1 = E_j A~ + z^-j F_j` by long division of 1 by `A~`:
/// - `j = 1`: `E_1 = 1`, remainder `1 - A~ = 1.8 z^-1 - 0.8 z^-2`, so `F_1 = 1.8 - 0.8 z^-1`.
/// - `j = 2`: next quotient term `f_(1,0) = 1.8`: `E_2 = 1 + 1.8 z^-1`;
///   `F_2 = z (F_1 - 1.8 A~) = z (1.8 - 0.8 z^-1 - 1.8 + 3.24 z^-1 - 1.44 z^-2) = 2.44 - 1.44 z^-1`.
/// - `j = 3`: `f_(2,0) = 2.44`: `E_3 = 1 + 1.8 z^-1 + 2.44 z^-2`;
///   `F_3 = z (2.44 - 1.44 z^-1 - 2.44 + 4.392 z^-1 - 1.952 z^-2) = 2.952 - 1.952 z^-1`.
///   (Check: `F_j(1) = 1` for all `j`, as `A~(1) = 0`.)
///
/// `E_j B` with `B = 0.4 + 0.6 z^-1`:
/// - `E_1 B = 0.4 + 0.6 z^-1`
/// - `E_2 B = 0.4 + (0.6 + 0.72) z^-1 + 1.08 z^-2 = 0.4 + 1.32 z^-1 + 1.08 z^-2`
/// - `E_3 B = 0.4 + 1.32 z^-1 + (1.08 + 0.976) z^-2 + 1.464 z^-3 = 0.4 + 1.32 z^-1 + 2.056 z^-2 + 1.464 z^-3`
///
/// so the step response is `g = 0.4, 1.32, 2.056` and the predictions are
/// - `y^(t+1) = 0.4 Du(t) + [1.8 y(t) - 0.8 y(t-1) + 0.6 Du(t-1)]`
/// - `y^(t+2) = 0.4 Du(t+1) + 1.32 Du(t) + [2.44 y(t) - 1.44 y(t-1) + 1.08 Du(t-1)]`
/// - `y^(t+3) = 0.4 Du(t+2) + 1.32 Du(t+1) + 2.056 Du(t) + [2.952 y(t) - 1.952 y(t-1) + 1.464 Du(t-1)]`
///
/// `G = [[0.4, 0, 0], [1.32, 0.4, 0], [2.056, 1.32, 0.4]]`,
/// `G'G + 0.8 I = [[6.929536, 3.24192, 0.8224], [3.24192, 2.7024, 0.528], [0.8224, 0.528, 0.96]]`
/// (`6.929536 = 0.16 + 1.7424 + 4.227136 + 0.8`, `3.24192 = 1.32*0.4 + 2.056*1.32`,
/// `0.8224 = 2.056*0.4`, `2.7024 = 0.16 + 1.7424 + 0.8`, `0.528 = 1.32*0.4`, `0.96 = 0.16 + 0.8`).
///
/// Its first inverse row is the first adjugate row over the determinant:
/// cofactors `C00 = 2.7024*0.96 - 0.528^2 = 2.31552`,
/// `C10 = -(3.24192*0.96 - 0.8224*0.528) = -2.678016`,
/// `C20 = 3.24192*0.528 - 0.8224*2.7024 = -0.51072`,
/// `det = 6.929536*2.31552 + 3.24192*(-2.678016) + 0.8224*(-0.51072) = 6.94354944`, so
/// `row = [0.3334779, -0.3856840, -0.0735532]`.
///
/// Gain row `K = row G'`:
/// - `k1 = 0.3334779*0.4 = 0.1333911`
/// - `k2 = 0.3334779*1.32 - 0.3856840*0.4 = 0.2859172`
/// - `k3 = 0.3334779*2.056 - 0.3856840*1.32 - 0.0735532*0.4 = 0.1471063`
///
/// Law `Du(t) = sum_j k_j (w(t+j) - f_j)`:
/// - `S = sum k_j F_j = (0.1333911*1.8 + 0.2859172*2.44 + 0.1471063*2.952)
///   - (0.1333911*0.8 + 0.2859172*1.44 + 0.1471063*1.952) z^-1 = 1.3720 - 0.8056 z^-1`
/// - `R = 1 + (0.1333911*0.6 + 0.2859172*1.08 + 0.1471063*1.464) z^-1 = 1 + 0.6042 z^-1`
/// - `T: t_j = k_j = [0.1334, 0.2859, 0.1471]`; `S(1) = 0.5664 = sum t_j` (no offset).
///
/// `(1 + 0.6042 z^-1) Du(t) = -(1.3720 - 0.8056 z^-1) y(t) + 0.1334 w(t+1) + 0.2859 w(t+2) + 0.1471 w(t+3)`.
/// (Computed to more digits in exact rational arithmetic: `K = [0.13339114, 0.28591717,
/// 0.14710632]`, `S = [1.37199981, -0.80558517]`, `r1 = 0.60418888`.)
#[test]
fn camacho_bordons_example_matches_the_hand_derivation() {
    let s = settings(&[1.0, -0.8], &[0.4, 0.6], 1, 3, 3, 0.8);
    let d = GpcDesign::new(&s).unwrap();
    let p = &d.predictors[0];
    let hand_f = [[1.8, -0.8], [2.44, -1.44], [2.952, -1.952]];
    let hand_e: [&[f64]; 3] = [&[1.0], &[1.0, 1.8], &[1.0, 1.8, 2.44]];
    for j in 0..3 {
        assert!(max_diff(&p.dioph.f[j], &hand_f[j]) < 1e-12, "F_{}", j + 1);
        assert!(max_diff(&p.dioph.e[j], hand_e[j]) < 1e-12, "E_{}", j + 1);
        assert!(p.dioph.residual(j + 1) < 1e-14);
    }
    assert!(max_diff(&p.g[0], &[0.4, 1.32, 2.056]) < 1e-12);
    let gamma: Vec<f64> = p.gamma[0].iter().map(|v| v[0]).collect();
    assert!(max_diff(&gamma, &[0.6, 1.08, 1.464]) < 1e-12);
    let g = d.dynamic_matrix();
    let hand_g = [0.4, 0.0, 0.0, 1.32, 0.4, 0.0, 2.056, 1.32, 0.4];
    for r in 0..3 {
        for c in 0..3 {
            assert!((g[(r, c)] - hand_g[3 * r + c]).abs() < 1e-12);
        }
    }
    let law = d.rst().unwrap();
    let hand_k = [0.1333911, 0.2859172, 0.1471063];
    assert!(max_diff(&law.gain, &hand_k) < 1e-4, "gain {:?}", law.gain);
    assert!(max_diff(&law.t, &hand_k) < 1e-4);
    assert!(max_diff(&law.s, &[1.3720, -0.8056]) < 1e-4, "s {:?}", law.s);
    assert!(max_diff(&law.r, &[1.0, 0.6042]) < 1e-4, "r {:?}", law.r);
    assert_eq!(law.t_filter, vec![1.0]);
    // The exact-arithmetic digits.
    assert!(max_diff(&law.gain, &[0.13339114, 0.28591717, 0.14710632]) < 1e-8);
    assert!(max_diff(&law.s, &[1.37199981, -0.80558517]) < 1e-8);
    assert!((law.r[1] - 0.60418888).abs() < 1e-8);
    assert!((poly::at_one(&law.s) - law.t.iter().sum::<f64>()).abs() < 1e-12);
}

/// The R-S-T difference equation and the receding-horizon controller, in closed loop on the
/// CARIMA plant with noise and a varying setpoint: the same inputs at every step.
#[test]
fn rst_law_equals_receding_horizon_gpc_in_closed_loop() {
    let s = settings(&[1.0, -0.8], &[0.4, 0.6], 1, 3, 3, 0.8);
    let law = GpcDesign::new(&s).unwrap().rst().unwrap();
    let mut gpc = Gpc::new(&siso_signals(), &s).unwrap();
    let r = |t: usize| {
        vec![if t < 30 {
            1.0
        } else if t < 60 {
            -0.5
        } else {
            0.3
        }]
    };
    let mut rng = Rng(11);
    // The controller starts from rest at its first measurement: no noise on the first sample.
    let noise: Vec<f64> = (0..120)
        .map(|t| if t == 0 { 0.0 } else { 0.05 * rng.normal() })
        .collect();
    // Run 1: the controller.
    let mut plant = CarimaPlant::new(&[1.0, -0.8], &[0.4, 0.6], 1, &[1.0]);
    let mut u_gpc = Vec::new();
    for (t, e) in noise.iter().enumerate() {
        let y = plant.output(*e);
        let u = step(&mut gpc, t, &[y], &r).u[0];
        plant.input(u);
        u_gpc.push(u);
    }
    // Run 2: R Du(t) = -S y(t) + sum_j t_j w(t+j).
    let mut plant = CarimaPlant::new(&[1.0, -0.8], &[0.4, 0.6], 1, &[1.0]);
    let (mut ys, mut dus) = (vec![0.0; 4], vec![0.0; 4]);
    let mut u = 0.0;
    let mut u_rst = Vec::new();
    for (t, e) in noise.iter().enumerate() {
        let y = plant.output(*e);
        ys.rotate_right(1);
        ys[0] = y;
        let mut du = 0.0;
        for (j, tj) in law.t.iter().enumerate() {
            du += tj * r(t + j + 1)[0];
        }
        for (i, si) in law.s.iter().enumerate() {
            du -= si * ys[i];
        }
        for (i, ri) in law.r.iter().enumerate().skip(1) {
            du -= ri * dus[i - 1];
        }
        dus.rotate_right(1);
        dus[0] = du;
        u += du;
        plant.input(u);
        u_rst.push(u);
    }
    let d = max_diff(&u_gpc, &u_rst);
    assert!(d < 1e-9, "R-S-T vs receding horizon: {d:e}");
    assert!(u_gpc.iter().fold(0.0_f64, |a, v| a.max(v.abs())) > 0.1);
}

/// Rossiter's constrained case: `a = 1 - 0.8 z^-1`, `b = 0.1`, `ny = 10`, `nu = 2`,
/// `|Du| <= 0.5`, `u in [-2, 3]`, `y in [-0.2, 1.2]` (weights 1). The bounds hold at every step of
/// the closed loop (to the QP's tolerance) and are active: the unconstrained law breaks the move
/// bound at once, and the setpoints 1.4 and -0.5 lie beyond the output bounds, so the output
/// rides on them; the feasible setpoint 1 is reached.
#[test]
fn rossiter_constrained_case_holds_every_bound() {
    let r = |t: usize| vec![[1.0, 1.4, -0.5][(t / 40).min(2)]];
    // Rossiter's weights (lambda = 1), then an aggressive tuning.
    for lambda in [1.0, 0.001] {
        let mut s = settings(&[1.0, -0.8], &[0.1], 1, 10, 2, lambda);
        // Unconstrained: the first move alone breaks |Du| <= 0.5.
        let mut free = Gpc::new(&siso_signals(), &s).unwrap();
        let u0 = step(&mut free, 0, &[0.0], &r).u[0];
        assert!(u0 > 0.5, "unconstrained first move {u0}");
        s.constraints = Constraints {
            u_min: Some(PerChannel::All(-2.0)),
            u_max: Some(PerChannel::All(3.0)),
            du_max: Some(PerChannel::All(0.5)),
            y_min: Some(PerChannel::All(-0.2)),
            y_max: Some(PerChannel::All(1.2)),
        };
        let mut per_method = Vec::new();
        for method in [QpMethod::ActiveSet, QpMethod::InteriorPoint] {
            s.qp_method = method;
            let mut gpc = Gpc::new(&siso_signals(), &s).unwrap();
            let mut us = Vec::new();
            let mut plant = CarimaPlant::new(&[1.0, -0.8], &[0.1], 1, &[1.0]);
            let (mut u_prev, tol) = (0.0, 1e-6);
            let (mut du_active, mut u_active, mut y_active) = (0, 0, 0);
            let (mut y_last, mut y_min, mut y_max) = (0.0, 0.0_f64, 0.0_f64);
            for t in 0..120 {
                let y = plant.output(0.0);
                assert!((-0.2 - tol..=1.2 + tol).contains(&y), "t = {t}: y = {y}");
                if t == 69 {
                    assert!((y - 1.2).abs() < 1e-4, "y(69) = {y}");
                }
                let cmd = step(&mut gpc, t, &[y], &r);
                assert_eq!(cmd.diag.status, SolveStatus::Solved, "t = {t}");
                let u = cmd.u[0];
                assert!((-2.0 - tol..=3.0 + tol).contains(&u), "t = {t}: u = {u}");
                assert!(
                    (u - u_prev).abs() <= 0.5 + tol,
                    "t = {t}: du = {}",
                    u - u_prev
                );
                du_active += ((u - u_prev).abs() > 0.5 - 1e-4) as usize;
                u_active += !(-2.0 + 1e-4..=3.0 - 1e-4).contains(&u) as usize;
                y_active += !(-0.2 + 1e-4..=1.2 - 1e-4).contains(&y) as usize;
                u_prev = u;
                us.push(u);
                plant.input(u);
                y_last = y;
                if t == 29 {
                    // (From t = 30 the preview shows the next setpoint and the output leaves early.)
                    assert!((y - 1.0).abs() < 1e-4, "y(29) = {y}");
                }
                y_min = y_min.min(y);
                y_max = y_max.max(y);
            }
            eprintln!(
            "Rossiter constrained, lambda = {lambda}: active |du| at {du_active} steps, u at {u_active}, y at {y_active}; y in [{y_min:.4}, {y_max:.4}]"
        );
            assert!((y_last + 0.2).abs() < 1e-4, "y(119) = {y_last}");
            assert!(
                du_active >= 3 && y_active >= 40,
                "active: du {du_active}, u {u_active}, y {y_active}"
            );
            assert_eq!(gpc.fallback_steps(), 0);
            let report = gpc.report();
            assert!(report
                .iter()
                .any(|(k, v)| k == "active_set_failures" && *v == 0.0));
            per_method.push(us);
        }
        // The active set and the interior point find the same moves.
        let d = max_diff(&per_method[0], &per_method[1]);
        assert!(
            d < 1e-6,
            "lambda {lambda}: active set vs interior point {d:e}"
        );
    }
}

/// Rossiter's unstable non-minimum-phase case: `a = 1 - 1.7 z^-1 + 1.2 z^-2` (poles of modulus
/// 1.095), `b = 1 - 1.4 z^-1` (zero at 1.4), `ny = 12`, `lambda = 1`: GPC stabilises it for
/// `nu = 4, 5, 6`: the closed-loop poles (roots of `A Delta R + z^-1 B S`) are inside the unit
/// circle, and the simulated loop reaches the setpoint.
#[test]
fn rossiter_unstable_nonminimum_phase_is_stabilised() {
    let (a, b) = ([1.0, -1.7, 1.2], [1.0, -1.4]);
    assert!(poly::max_root_modulus(&a) > 1.09);
    assert!(poly::max_root_modulus(&b) > 1.39);
    for nu in 4..=6 {
        let s = settings(&a, &b, 1, 12, nu, 1.0);
        let d = GpcDesign::new(&s).unwrap();
        let pc = d.characteristic_polynomial().unwrap();
        let rho = poly::max_root_modulus(&pc);
        assert!(rho < 1.0, "nu = {nu}: closed-loop pole modulus {rho}");
        let mut gpc = Gpc::new(&siso_signals(), &s).unwrap();
        let mut plant = CarimaPlant::new(&a, &b, 1, &[1.0]);
        let r = |_t: usize| vec![1.0];
        let mut y = 0.0;
        for t in 0..400 {
            y = plant.output(0.0);
            assert!(y.abs() < 100.0, "nu = {nu}, t = {t}: y = {y}");
            let u = step(&mut gpc, t, &[y], &r).u[0];
            plant.input(u);
        }
        assert!(
            (y - 1.0).abs() < 1e-6,
            "nu = {nu}: y(400) = {y}, pole modulus {rho}"
        );
    }
}

/// MacGregor's plant `A = 1 - 1.4 z^-1 + 0.45 z^-2`, `B = 0.5 (1 - 0.9 z^-1)`,
/// `C = 1 - 0.5 z^-1`, delay 1, under GPC (`N2 = 10`, `Nu = 3`, `lambda = 0.1`) with `T = C` and
/// with `T = 1`:
/// - noise-free, the set-point responses are identical (both predictors are exact on the
///   nominal plant, so both optimisations see the same predictions);
/// - `T` is a factor of the closed-loop polynomial: `P_(T=C) = C P_(T=1)`;
/// - under `e` white (std 0.1), with `T = C` the one-step prediction error is the noise itself,
///   `y(t+1) - y^(t+1|t) = e(t+1)` (the optimal predictor), while with `T = 1` it is coloured and
///   larger;
/// - the simulated output variance matches the closed form `sigma^2 sum psi_k^2`, `psi` the
///   impulse response of `C R / (A Delta R + z^-1 B S)`, for both. Which filter gives the lower
///   output variance depends on the tuning (GPC is not minimum variance): here `T = 1` does, by
///   the ratio printed.
#[test]
fn macgregor_t_filter_keeps_the_setpoint_response_and_rejects_noise() {
    let (a, b, c) = ([1.0, -1.4, 0.45], [0.5, -0.45], [1.0, -0.5]);
    let mk = |t: Vec<Vec<f64>>| {
        let mut s = GpcSettings::new(Carima::siso(a.to_vec(), b.to_vec(), 1, c.to_vec()).unwrap());
        s.n2 = 10;
        s.nu = 3;
        s.lambda = PerChannel::All(0.1);
        s.t = t;
        s
    };
    let with_t = mk(vec![c.to_vec()]);
    let without = mk(vec![]);
    // Set-point responses, noise-free.
    type Run = (Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>);
    let run = |s: &GpcSettings, sigma: f64, n: usize| -> Run {
        let mut gpc = Gpc::new(&siso_signals(), s).unwrap();
        let mut plant = CarimaPlant::new(&a, &b, 1, &c);
        let mut rng = Rng(5);
        let r = |t: usize| vec![if sigma == 0.0 && t >= 5 { 1.0 } else { 0.0 }];
        let (mut us, mut ys, mut es, mut pred) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for t in 0..n {
            let e = if t == 0 { 0.0 } else { sigma * rng.normal() };
            let y = plant.output(e);
            let cmd = step(&mut gpc, t, &[y], &r);
            plant.input(cmd.u[0]);
            us.push(cmd.u[0]);
            ys.push(y);
            es.push(e);
            pred.push(cmd.diag.predicted.unwrap()[(0, 0)]);
        }
        (us, ys, es, pred)
    };
    let (u1, y1, _, _) = run(&with_t, 0.0, 60);
    let (u2, y2, _, _) = run(&without, 0.0, 60);
    assert!(max_diff(&u1, &u2) < 1e-9 && max_diff(&y1, &y2) < 1e-9);
    assert!((y1[59] - 1.0).abs() < 1e-6);
    // Closed-loop polynomials.
    let p_t = GpcDesign::new(&with_t)
        .unwrap()
        .characteristic_polynomial()
        .unwrap();
    let p_1 = GpcDesign::new(&without)
        .unwrap()
        .characteristic_polynomial()
        .unwrap();
    let cp1 = poly::mul(&c, &p_1);
    let n = p_t.len().max(cp1.len());
    let pad = |v: &[f64]| {
        let mut v = v.to_vec();
        v.resize(n, 0.0);
        v
    };
    assert!(
        max_diff(&pad(&p_t), &pad(&cp1)) < 1e-12,
        "{p_t:?} vs {cp1:?}"
    );
    // Noise: closed form vs simulation.
    let sigma = 0.1;
    let variance = |s: &GpcSettings| {
        let d = GpcDesign::new(s).unwrap();
        let law = d.rst().unwrap();
        let pc = d.characteristic_polynomial().unwrap();
        let psi = poly::series(&poly::mul(&c, &law.r), &pc, 2000);
        sigma * sigma * psi.iter().map(|v| v * v).sum::<f64>()
    };
    let (v_t, v_1) = (variance(&with_t), variance(&without));
    let sample = |s: &GpcSettings| {
        let (_, ys, es, pred) = run(s, sigma, 40_000);
        let tail = &ys[1000..];
        let var = tail.iter().map(|v| v * v).sum::<f64>() / tail.len() as f64;
        // One-step prediction errors y(t+1) - y^(t+1|t) against e(t+1).
        let pe: Vec<f64> = (0..ys.len() - 1).map(|t| ys[t + 1] - pred[t]).collect();
        let off = pe
            .iter()
            .zip(&es[1..])
            .map(|(p, e)| (p - e).abs())
            .fold(0.0, f64::max);
        let pe_var = pe[1000..].iter().map(|v| v * v).sum::<f64>() / (pe.len() - 1000) as f64;
        (var, off, pe_var)
    };
    let ((s_t, off_t, pe_t), (s_1, off_1, pe_1)) = (sample(&with_t), sample(&without));
    assert!(
        off_t < 1e-9,
        "T = C: prediction error differs from e by {off_t:e}"
    );
    assert!(
        off_1 > 1e-2 && pe_1 > 1.1 * pe_t,
        "T = 1: {off_1:e}, {pe_1:e} vs {pe_t:e}"
    );
    assert!(
        (s_t / v_t - 1.0).abs() < 0.05,
        "T = C: simulated {s_t:e}, closed form {v_t:e}"
    );
    assert!(
        (s_1 / v_1 - 1.0).abs() < 0.05,
        "T = 1: simulated {s_1:e}, closed form {v_1:e}"
    );
    assert!(v_1 < v_t, "T = C {v_t:e} vs T = 1 {v_1:e}");
    eprintln!(
        "MacGregor (sigma = 0.1): output variance T = C {v_t:.5e} (sim {s_t:.5e}), T = 1 {v_1:.5e} (sim {s_1:.5e}), ratio {:.3}; one-step prediction error variance T = C {pe_t:.5e}, T = 1 {pe_1:.5e}",
        v_t / v_1
    );
}

/// Bad settings are errors that name the key.
#[test]
fn bad_settings_name_the_key() {
    let err = |s: &GpcSettings| GpcDesign::new(s).unwrap_err().to_string();
    let mut s = settings(&[1.0, -0.8], &[0.4, 0.6], 1, 3, 4, 0.8);
    assert!(err(&s).contains("gpc.nu"), "{}", err(&s));
    s.nu = 2;
    s.n1 = 4;
    assert!(err(&s).contains("gpc.n1"), "{}", err(&s));
    s.n1 = 1;
    s.model.tf[0][0].a = vec![2.0, -0.8];
    assert!(
        err(&s).contains("gpc.model.tf[0][0].a") && err(&s).contains("monic"),
        "{}",
        err(&s)
    );
    s.model.tf[0][0].a = vec![1.0, -0.8];
    s.model.tf[0][0].delay = 0;
    assert!(err(&s).contains("gpc.model.tf[0][0].delay"), "{}", err(&s));
    s.model.tf[0][0].delay = 1;
    s.t = vec![vec![0.5, 1.0]];
    assert!(err(&s).contains("gpc.t[0]"), "{}", err(&s));
    s.t = vec![];
    s.lambda = PerChannel::All(-1.0);
    assert!(err(&s).contains("gpc.lambda"), "{}", err(&s));
    assert!(
        Carima::siso(vec![1.0, -0.8], vec![0.4], 1, vec![3.0])
            .unwrap_err()
            .key
            == "c[0]"
    );
    // Settings files: defaults fill in, unknown keys are refused.
    let s: GpcSettings = toml::from_str(
        "n2 = 3\nnu = 3\nlambda = 0.8\n[model]\ntf = [[{ a = [1, -0.8], b = [0.4, 0.6] }]]\n",
    )
    .unwrap();
    assert_eq!((s.n1, s.model.tf[0][0].delay), (1, 1));
    let law = GpcDesign::new(&s).unwrap().rst().unwrap();
    assert!((law.gain[0] - 0.13339114).abs() < 1e-8);
    let bad = toml::from_str::<GpcSettings>(
        "n2 = 3\nhorizon = 3\n[model]\ntf = [[{ a = [1, -0.8], b = [0.4, 0.6] }]]\n",
    );
    assert!(bad.unwrap_err().to_string().contains("horizon"));
    let _ = Gpc::new(&siso_signals(), &s).unwrap().name().to_string();
}

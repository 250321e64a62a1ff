//! The Riccati path (`qp.dense_solver = "riccati"`) against the condensed QP on the dense active
//! set and on Clarabel: random linear time-varying unicycle problems (paper 004's sizes, N = 5,
//! 10, 15, with and without an exponential weight and a terminal weight) and the cart-pendulum
//! (Np = 30) with input bounds; problems it does not fit (rate bounds, feasible or infeasible)
//! take the condensed path with the same outcome.

use super::solver_tests::input;
use super::*;
use crate::horizon::exponential_schedule;
use crate::model::Dynamics;
use crate::models::{cart_pendulum_linear, Unicycle, UnicycleMethod};
use crate::test_rng::Rng;

fn tight(dense_solver: DenseSolver) -> QpSettings {
    QpSettings {
        tol_gap_abs: 1e-12,
        tol_gap_rel: 1e-12,
        tol_feas: 1e-12,
        dense_solver,
        ..Default::default()
    }
}

/// The LTV unicycle problem of paper 004 (Q = diag(1, 1, 0.5), R = 0.1 I, |v| <= 0.6,
/// |omega| <= 1.5) with a variant: 0 plain, 1 the weight 2^k, 2 a terminal weight.
fn unicycle_problem(np: usize, variant: usize) -> MpcProblem {
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 1.0, 0.5]));
    let mut p = MpcProblem::unconstrained(
        np,
        DMatrix::identity(3, 3),
        q,
        DMatrix::identity(2, 2) * 0.1,
    );
    p.formulation = Formulation::Condensed;
    p.u_min = DVector::from_vec(vec![-0.6, -1.5]);
    p.u_max = DVector::from_vec(vec![0.6, 1.5]);
    match variant {
        1 => p.weight_schedule = exponential_schedule(np, 2.0),
        2 => {
            p.terminal = Some(DMatrix::from_diagonal(&DVector::from_vec(vec![
                5.0, 4.0, 2.0,
            ])))
        }
        _ => {}
    }
    p
}

/// A random reference (v_r in [0.25, 0.5], |omega_r| < 1), the models along it, and the input
/// of a robot up to 1 m and 1 rad off it.
fn unicycle_case(np: usize, rng: &mut Rng) -> (StageModels, MpcInput) {
    let uni = Unicycle::new(UnicycleMethod::Euler);
    let dt = 0.1;
    let mut xr = DVector::from_vec(vec![rng.uniform(), rng.uniform(), 3.0 * rng.uniform()]);
    let (mut models, mut x_ref, mut u_ref) = (Vec::new(), Vec::new(), Vec::new());
    for _ in 0..np {
        let ur = DVector::from_vec(vec![0.375 + 0.125 * rng.uniform(), 0.9 * rng.uniform()]);
        let lin = uni.linearize_state(&xr, &ur, Some(dt)).unwrap();
        models.push(DiscreteModel::from_owned_linearization(lin));
        xr = uni.step(&xr, &ur, dt).unwrap();
        x_ref.push(xr.clone());
        u_ref.push(ur);
    }
    let x0 = DVector::from_fn(3, |i, _| x_ref[0][i] + rng.uniform() * [1.0, 1.0, 1.0][i]);
    let inp = MpcInput {
        x0,
        u_prev: DVector::zeros(2),
        z_ref: x_ref.clone(),
        z_off: DVector::zeros(3),
        soft_off: DVector::zeros(0),
        x_target: x_ref[np - 1].clone(),
        u_target: u_ref[np - 1].clone(),
        u_ref,
    };
    (StageModels::PerStage(models), inp)
}

fn max_diff(a: &[DVector<f64>], b: &[DVector<f64>]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).amax())
        .fold(0.0, f64::max)
}

/// The active sides of the condensed active set's last solve, as (stage, input, sign).
fn condensed_sides(m: &LinearMpc) -> Vec<(usize, usize, i8)> {
    let rows = &m.condensed.as_ref().expect("condensed").rows;
    let mut out: Vec<_> = m
        .aset
        .as_ref()
        .expect("active set")
        .active_sides()
        .iter()
        .map(|&(r, s)| match rows[r] {
            // The active set's sign is -1 on an upper side.
            crate::horizon::condensed::Row::U(j, i) => (j, i, -s as i8),
            other => panic!("not an input row: {other:?}"),
        })
        .collect();
    out.sort_unstable();
    out
}

/// The Riccati path's fixed inputs whose multiplier is beyond round-off, as (stage, input, sign).
fn riccati_sides(m: &LinearMpc) -> Vec<(usize, usize, i8)> {
    let lq = m.lq.as_ref().expect("riccati workspace");
    let nu = lq.dims().1;
    let gmax = lq.gradient().iter().fold(0.0_f64, |a, g| a.max(g.abs()));
    let mut out: Vec<_> = lq
        .sides()
        .iter()
        .enumerate()
        .filter(|&(i, &s)| s != 0 && lq.gradient()[i].abs() > 1e-9 * (1.0 + gmax))
        .map(|(i, &s)| (i / nu, i % nu, s))
        .collect();
    out.sort_unstable();
    out
}

#[test]
fn riccati_matches_the_condensed_active_set_and_clarabel_on_the_unicycle() {
    let mut rng = Rng(0x004_5eed);
    let (mut active, mut clarabel_off) = (0, 0);
    for np in [5, 10, 15] {
        for variant in 0..3 {
            let p = unicycle_problem(np, variant);
            let model = DiscreteModel::linear(DMatrix::identity(3, 3), DMatrix::zeros(3, 2));
            let make = |s| LinearMpc::new(p.clone(), model.clone(), tight(s)).unwrap();
            let (mut ric, mut aset, mut clar) = (
                make(DenseSolver::Riccati),
                make(DenseSolver::ActiveSet),
                make(DenseSolver::Clarabel),
            );
            for case in 0..15 {
                let (models, inp) = unicycle_case(np, &mut rng);
                let mut plans = Vec::new();
                for m in [&mut ric, &mut aset, &mut clar] {
                    m.set_stage_models(models.clone()).unwrap();
                    let plan = m.solve(&inp).unwrap();
                    assert!(plan.status.is_ok(), "np {np} v{variant} case {case}");
                    plans.push(plan);
                }
                let at = format!("np {np} variant {variant} case {case}");
                assert_eq!(plans[0].solver, "riccati", "{at}");
                assert_eq!(plans[1].solver, "active_set", "{at}");
                let scale = 1.0 + plans[1].u.iter().map(|u| u.amax()).fold(0.0, f64::max);
                let e_aset = max_diff(&plans[0].u, &plans[1].u);
                assert!(
                    e_aset <= 1e-8 * scale,
                    "{at}: riccati vs active set {e_aset:e}"
                );
                // Clarabel (an interior point) stops within its tolerance of the optimum: where
                // it is more than 1e-8 away, its plan costs more than the Riccati one.
                let e_clar = max_diff(&plans[0].u, &plans[2].u);
                assert!(
                    e_clar <= 1e-6 * scale,
                    "{at}: riccati vs clarabel {e_clar:e}"
                );
                if e_clar > 1e-8 * scale {
                    let jr = cost(&p, &models, &inp, &plans[0].u);
                    let jc = cost(&p, &models, &inp, &plans[2].u);
                    assert!(jr <= jc + 1e-12 * jc, "{at}: J {jr} vs clarabel's {jc}");
                    clarabel_off += 1;
                }
                let e_x = max_diff(&plans[0].x, &plans[1].x);
                assert!(e_x <= 1e-8 * scale, "{at}: states {e_x:e}");
                let sides = riccati_sides(&ric);
                assert_eq!(sides, condensed_sides(&aset), "{at}");
                active += sides.len();
            }
            assert_eq!(ric.riccati_fallbacks(), 0);
        }
    }
    assert!(active > 100, "the bounds were active: {active} sides");
    assert!(
        clarabel_off <= 10,
        "{clarabel_off} of 135 Clarabel plans beyond 1e-8"
    );
}

/// The horizon cost `J` of a plan by simulating the stage models (independent of both forms).
fn cost(p: &MpcProblem, models: &StageModels, inp: &MpcInput, u: &[DVector<f64>]) -> f64 {
    let mut x = inp.x0.clone();
    let mut j = 0.0;
    for (k, uk) in u.iter().enumerate() {
        let du = uk - &inp.u_ref[k];
        j += du.dot(&(&p.r * &du));
        let m = models.at(k);
        x = &m.a * &x + &m.b * uk + &m.e;
        let s = p.stage_scale(k + 1);
        j += match (&p.terminal, k + 1 == p.np) {
            (Some(pt), true) => {
                let d = &x - &inp.x_target;
                s * d.dot(&(pt * &d))
            }
            _ => {
                let d = &p.cz * &x + &inp.z_off - &inp.z_ref[k];
                s * d.dot(&(&p.q * &d))
            }
        };
    }
    j
}

fn cart_pendulum(dense_solver: DenseSolver, du_min: f64) -> LinearMpc {
    let (a, b) = cart_pendulum_linear(0.05);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 0.1, 1.0, 0.1]));
    let mut p = MpcProblem::unconstrained(
        30,
        DMatrix::identity(4, 4),
        q,
        DMatrix::identity(1, 1) * 0.1,
    );
    p.formulation = Formulation::Prestabilised;
    p.u_min[0] = -1.5;
    p.u_max[0] = 1.5;
    p.du_min[0] = du_min;
    LinearMpc::new(p, DiscreteModel::linear(a, b), tight(dense_solver)).unwrap()
}

#[test]
fn riccati_matches_on_the_unstable_cart_pendulum() {
    let mut rng = Rng(0x0c0ffee);
    let mut ric = cart_pendulum(DenseSolver::Riccati, f64::NEG_INFINITY);
    let mut aset = cart_pendulum(DenseSolver::ActiveSet, f64::NEG_INFINITY);
    let mut clar = cart_pendulum(DenseSolver::Clarabel, f64::NEG_INFINITY);
    let mut active = 0;
    for case in 0..40 {
        let x0 = DVector::from_fn(4, |i, _| rng.uniform() * [1.0, 0.5, 0.15, 0.3][i]);
        let inp = input(x0, 0.0);
        let pr = ric.solve(&inp).unwrap();
        assert_eq!(pr.solver, "riccati", "case {case}");
        let pa = aset.solve(&inp).unwrap();
        let pc = clar.solve(&inp).unwrap();
        let e_aset = max_diff(&pr.u, &pa.u);
        assert!(
            e_aset <= 1e-8 * 2.5,
            "case {case}: riccati vs active set {e_aset:e}"
        );
        let e_clar = max_diff(&pr.u, &pc.u);
        assert!(
            e_clar <= 1e-8 * 2.5,
            "case {case}: riccati vs clarabel {e_clar:e}"
        );
        let sides = riccati_sides(&ric);
        assert_eq!(sides, condensed_sides(&aset), "case {case}");
        active += sides.len();
    }
    assert!(active > 20, "the bounds were active: {active} sides");
}

#[test]
fn rate_bounds_take_the_condensed_path_feasible_or_not() {
    let x0 = DVector::from_vec(vec![0.1, 0.0, 0.0, 0.0]);
    // du_min > 0 with u_prev at u_max: no first move can rise further.
    for (du_min, u_prev, ok) in [(-0.5, 0.0, true), (0.1, 1.5, false)] {
        let mut ric = cart_pendulum(DenseSolver::Riccati, du_min);
        let mut aset = cart_pendulum(DenseSolver::ActiveSet, du_min);
        let pr = ric.solve(&input(x0.clone(), u_prev)).unwrap();
        let pa = aset.solve(&input(x0.clone(), u_prev)).unwrap();
        assert_eq!(pr.status, pa.status);
        assert_eq!(pr.status.is_ok(), ok, "{:?}", pr.status);
        assert_ne!(pr.solver, "riccati");
        if ok {
            assert!(max_diff(&pr.u, &pa.u) == 0.0);
        }
        assert_eq!(ric.riccati_fallbacks(), 0);
    }
}

#[test]
fn a_non_finite_state_falls_back_to_the_condensed_path() {
    let mut ric = cart_pendulum(DenseSolver::Riccati, f64::NEG_INFINITY);
    let mut aset = cart_pendulum(DenseSolver::ActiveSet, f64::NEG_INFINITY);
    let inp = input(DVector::from_vec(vec![f64::NAN, 0.0, 0.0, 0.0]), 0.0);
    let pr = ric.solve(&inp).unwrap();
    let pa = aset.solve(&inp).unwrap();
    assert_eq!(ric.riccati_fallbacks(), 1);
    assert_eq!(pr.status.is_ok(), pa.status.is_ok());
}

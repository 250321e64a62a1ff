//! Tests of per-stage models and the weight schedule: the time-varying condensing against the
//! Toeplitz one on equal stages, every formulation against the stacked least-squares solution
//! built here from simulated unit responses.

use super::*;
use crate::horizon::exponential_schedule;
use crate::models::cart_pendulum_linear;

const FORMS: [Formulation; 3] = [
    Formulation::Condensed,
    Formulation::Sparse,
    Formulation::Prestabilised,
];

fn input(x0: DVector<f64>, np: usize, u_prev: f64) -> MpcInput {
    MpcInput {
        x0,
        u_prev: DVector::from_element(1, u_prev),
        z_ref: (0..np)
            .map(|k| DVector::from_vec(vec![0.2 * (k as f64 * 0.3).sin(), 0.0, 0.0, 0.0]))
            .collect(),
        z_off: DVector::zeros(4),
        soft_off: DVector::zeros(0),
        x_target: DVector::zeros(4),
        u_target: DVector::zeros(1),
    }
}

/// The cart-pendulum with its stiffness and input gain varied along the horizon, an affine term.
fn stage_models(np: usize) -> Vec<DiscreteModel> {
    let (a, b) = cart_pendulum_linear(0.05);
    (0..np)
        .map(|k| {
            let s = 1.0 + 0.02 * k as f64;
            let mut ak = a.clone();
            ak[(3, 2)] *= s;
            ak[(1, 2)] *= 2.0 - s;
            DiscreteModel {
                a: ak,
                b: &b * (1.0 + 0.01 * k as f64),
                e: DVector::from_vec(vec![0.0, 1e-3 * k as f64, 0.0, -2e-3]),
            }
        })
        .collect()
}

fn problem(np: usize, nc: usize) -> MpcProblem {
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 5.0, 0.1]));
    let mut p = MpcProblem::unconstrained(np, DMatrix::identity(4, 4), q, DMatrix::identity(1, 1));
    p.nc = nc;
    p.r[(0, 0)] = 0.1;
    p.r_du[(0, 0)] = 0.3;
    p.terminal = Some(DMatrix::from_diagonal(&DVector::from_vec(vec![
        30.0, 2.0, 40.0, 1.0,
    ])));
    p
}

/// `J(U)` as `|L U - m|^2` (all weights diagonal), rows from the unit responses of the stage
/// models simulated one sample at a time, solved by SVD.
fn stacked_least_squares(p: &MpcProblem, ms: &[DiscreteModel], inp: &MpcInput) -> DVector<f64> {
    let (np, nc) = (p.np, p.nc);
    let simulate = |u: &DVector<f64>| {
        let mut x = vec![inp.x0.clone()];
        for (k, m) in ms.iter().enumerate() {
            let uk = DVector::from_element(1, u[k.min(nc - 1)]);
            x.push(&m.a * &x[k] + &m.b * uk + &m.e);
        }
        x
    };
    // Residual rows r(U) = sqrt(w) (value - target), affine in U.
    let residuals = |u: &DVector<f64>| {
        let x = simulate(u);
        let mut r = Vec::new();
        for k in 1..=np {
            let s = p.stage_scale(k);
            let w = if k == np {
                p.terminal.as_ref().unwrap()
            } else {
                &p.q
            };
            let target = if k == np {
                &inp.x_target
            } else {
                &inp.z_ref[k - 1]
            };
            for i in 0..4 {
                r.push((s * w[(i, i)]).sqrt() * (x[k][i] - target[i]));
            }
        }
        for k in 0..np {
            r.push(p.r[(0, 0)].sqrt() * (u[k.min(nc - 1)] - inp.u_target[0]));
        }
        for j in 0..nc {
            let prev = if j == 0 { inp.u_prev[0] } else { u[j - 1] };
            r.push(p.r_du[(0, 0)].sqrt() * (u[j] - prev));
        }
        DVector::from_vec(r)
    };
    let r0 = residuals(&DVector::zeros(nc));
    let mut l = DMatrix::zeros(r0.len(), nc);
    for j in 0..nc {
        let mut e = DVector::zeros(nc);
        e[j] = 1.0;
        l.set_column(j, &(residuals(&e) - &r0));
    }
    l.svd(true, true).solve(&(-r0), 1e-14).unwrap()
}

#[test]
fn equal_stages_pose_the_constant_models_qp() {
    let (a, b) = cart_pendulum_linear(0.05);
    let m = DiscreteModel {
        a,
        b,
        e: DVector::from_vec(vec![0.0, 1e-3, 0.0, -2e-3]),
    };
    for form in FORMS {
        let np = if form == Formulation::Condensed {
            10
        } else {
            30
        };
        let mut p = problem(np, np - 4);
        p.formulation = form;
        p.u_min[0] = -1.0;
        p.u_max[0] = 1.0;
        p.du_min[0] = -0.4;
        p.du_max[0] = 0.4;
        p.soft_c = DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]);
        p.soft_lo = DVector::from_element(1, -0.05);
        p.soft_hi = DVector::from_element(1, 0.05);
        let mut inp = input(DVector::from_vec(vec![0.3, 0.0, 0.1, 0.0]), np, 0.2);
        inp.soft_off = DVector::zeros(1);
        // Tight tolerances: both solutions within 1e-11 of the optimum, so 1e-10 of each other.
        let tight = QpSettings {
            tol_gap_abs: 1e-12,
            tol_gap_rel: 1e-12,
            tol_feas: 1e-12,
            ..Default::default()
        };
        let mut constant = LinearMpc::new(p.clone(), m.clone(), tight.clone()).unwrap();
        let mut staged = LinearMpc::new(p.clone(), m.clone(), tight).unwrap();
        staged
            .set_stage_models(StageModels::PerStage(vec![m.clone(); np]))
            .unwrap();
        let (pc, ps) = (constant.solve(&inp).unwrap(), staged.solve(&inp).unwrap());
        assert!(pc.status.is_ok() && ps.status.is_ok(), "{form:?}");
        if let (Some(qc), Some(qs)) = (constant.last_dense_qp(), staged.last_dense_qp()) {
            let rel = |x: &DMatrix<f64>, y: &DMatrix<f64>| (x - y).norm() / (1.0 + x.norm());
            assert!(
                rel(&qc.h, &qs.h) < 1e-10,
                "{form:?} H {}",
                rel(&qc.h, &qs.h)
            );
            assert!(rel(&qc.g, &qs.g) < 1e-10, "{form:?} G");
            assert!(
                (&qc.c - &qs.c).norm() / (1.0 + qc.c.norm()) < 1e-10,
                "{form:?} c"
            );
            for (x, y) in qc
                .lo
                .iter()
                .chain(qc.hi.iter())
                .zip(qs.lo.iter().chain(qs.hi.iter()))
            {
                assert!(
                    x == y || (x - y).abs() < 1e-10 * (1.0 + x.abs()),
                    "{form:?} bounds"
                );
            }
        }
        for (uc, us) in pc.u.iter().zip(&ps.u) {
            assert!((uc - us).norm() < 1e-10, "{form:?}: {uc} vs {us}");
        }
        for (xc, xs) in pc.x.iter().zip(&ps.x) {
            assert!((xc - xs).norm() < 1e-10, "{form:?}: {xc} vs {xs}");
        }
    }
}

#[test]
fn per_stage_models_and_schedule_match_stacked_least_squares() {
    for form in FORMS {
        let np = if form == Formulation::Condensed {
            12
        } else {
            25
        };
        let ms = stage_models(np);
        let mut p = problem(np, np - 5);
        p.formulation = form;
        p.weight_schedule = exponential_schedule(np, 1.1);
        let inp = input(DVector::from_vec(vec![0.2, -0.1, 0.05, 0.1]), np, 0.1);
        let want = stacked_least_squares(&p, &ms, &inp);
        let mut mpc = LinearMpc::new(p.clone(), ms[0].clone(), QpSettings::default()).unwrap();
        mpc.set_stage_models(StageModels::PerStage(ms.clone()))
            .unwrap();
        let plan = mpc.solve(&inp).unwrap();
        assert!(plan.status.is_ok(), "{form:?}: {:?}", plan.status);
        for j in 0..p.nc {
            let err = (plan.u[j][0] - want[j]).abs();
            assert!(
                err < 1e-7 * (1.0 + want[j].abs()),
                "{form:?} move {j}: {err:e}"
            );
        }
        // The predicted states are the stage models' simulation of the plan.
        let mut x = inp.x0.clone();
        for (k, m) in ms.iter().enumerate() {
            x = &m.a * &x + &m.b * &plan.u[k] + &m.e;
            assert!((&x - &plan.x[k + 1]).norm() < 1e-7, "{form:?} x_{}", k + 1);
        }
    }
}

#[test]
fn constrained_per_stage_formulations_agree() {
    let np = 12;
    let ms = stage_models(np);
    let mut plans = Vec::new();
    for form in FORMS {
        let mut p = problem(np, 8);
        p.formulation = form;
        p.weight_schedule = exponential_schedule(np, 2.0);
        p.u_min[0] = -0.6;
        p.u_max[0] = 0.6;
        p.du_min[0] = -0.3;
        p.du_max[0] = 0.3;
        let mut mpc = LinearMpc::new(p, ms[0].clone(), QpSettings::default()).unwrap();
        mpc.set_stage_models(StageModels::PerStage(ms.clone()))
            .unwrap();
        let plan = mpc
            .solve(&input(DVector::from_vec(vec![0.8, 0.0, 0.2, 0.0]), np, 0.0))
            .unwrap();
        assert!(plan.status.is_ok(), "{form:?}");
        plans.push(plan.u);
    }
    let active = |u: &[DVector<f64>]| -> Vec<bool> {
        u.iter().map(|v| (v[0].abs() - 0.6).abs() < 1e-6).collect()
    };
    assert!(active(&plans[0]).iter().any(|&a| a), "no bound active");
    for other in &plans[1..] {
        assert_eq!(active(&plans[0]), active(other));
        for (a, b) in plans[0].iter().zip(other) {
            assert!((a - b).norm() < 1e-6, "{a} vs {b}");
        }
    }
}

#[test]
fn bad_stage_models_and_schedules_are_refused() {
    let np = 6;
    let ms = stage_models(np);
    let mut mpc = LinearMpc::new(problem(np, np), ms[0].clone(), QpSettings::default()).unwrap();
    let err = mpc
        .set_stage_models(StageModels::PerStage(ms[..5].to_vec()))
        .unwrap_err();
    assert!(err.to_string().contains("5 stage models"), "{err}");
    let mut bad = ms.clone();
    bad[3].a[(0, 0)] = f64::NAN;
    let err = mpc
        .set_stage_models(StageModels::PerStage(bad))
        .unwrap_err();
    assert!(err.to_string().contains("stage model 3"), "{err}");
    let mut p = problem(np, np);
    p.weight_schedule = vec![1.0; np - 1];
    assert!(LinearMpc::new(p.clone(), ms[0].clone(), QpSettings::default()).is_err());
    p.weight_schedule = vec![1.0, 1.0, -1.0, 1.0, 1.0, 1.0];
    let err = LinearMpc::new(p, ms[0].clone(), QpSettings::default())
        .err()
        .unwrap();
    assert!(err.to_string().contains("entry 2"), "{err}");
}

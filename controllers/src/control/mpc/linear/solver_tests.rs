//! The dense QP solvers of the condensed MPC against each other and against the sparse form:
//! random states on the cart-pendulum (Np = 30, input and rate bounds), feasible and
//! infeasible.

use super::*;
use crate::models::cart_pendulum_linear;
use crate::test_rng::Rng;

fn mpc(form: Formulation, dense_solver: DenseSolver, du_min: f64) -> LinearMpc {
    let (a, b) = cart_pendulum_linear(0.05);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 0.1, 1.0, 0.1]));
    let mut p = MpcProblem::unconstrained(
        30,
        DMatrix::identity(4, 4),
        q,
        DMatrix::identity(1, 1) * 0.1,
    );
    p.r_du[(0, 0)] = 1.0;
    p.formulation = form;
    p.u_min[0] = -1.5;
    p.u_max[0] = 1.5;
    p.du_min[0] = du_min;
    p.du_max[0] = 0.5;
    let tight = QpSettings {
        tol_gap_abs: 1e-11,
        tol_gap_rel: 1e-11,
        tol_feas: 1e-11,
        dense_solver,
        ..Default::default()
    };
    LinearMpc::new(p, DiscreteModel::linear(a, b), tight).unwrap()
}

/// The cart-pendulum's input at `x0` after the move `u_prev` (regulating to zero, Np = 30).
pub(super) fn input(x0: DVector<f64>, u_prev: f64) -> MpcInput {
    MpcInput {
        x0,
        u_prev: DVector::from_element(1, u_prev),
        z_ref: vec![DVector::zeros(4); 30],
        z_off: DVector::zeros(4),
        soft_off: DVector::zeros(0),
        x_target: DVector::zeros(4),
        u_target: DVector::zeros(1),
        u_ref: Vec::new(),
    }
}

/// Which input and rate sides are active along the plan.
fn active(u: &[DVector<f64>], u_prev: f64) -> Vec<(bool, bool)> {
    let mut prev = u_prev;
    u.iter()
        .map(|v| {
            let d = v[0] - prev;
            prev = v[0];
            (
                (v[0].abs() - 1.5).abs() < 1e-7,
                (d - 0.5).abs() < 1e-7 || (d + 0.5).abs() < 1e-7,
            )
        })
        .collect()
}

#[test]
fn active_set_interior_point_and_sparse_agree_on_random_states() {
    let mut rng = Rng(0x5eed);
    let mut aset = mpc(Formulation::Prestabilised, DenseSolver::ActiveSet, -0.5);
    let mut ipm = mpc(Formulation::Prestabilised, DenseSolver::InteriorPoint, -0.5);
    let mut clar = mpc(Formulation::Prestabilised, DenseSolver::Clarabel, -0.5);
    let mut sparse = mpc(Formulation::Sparse, DenseSolver::ActiveSet, -0.5);
    let mut bound_hits = 0;
    let mut flat = 0;
    for case in 0..40 {
        let x0 = DVector::from_fn(4, |i, _| rng.uniform() * [1.0, 0.5, 0.15, 0.3][i]);
        let u_prev = 1.2 * rng.uniform();
        let inp = input(x0, u_prev);
        let pa = aset.solve(&inp).unwrap();
        assert_eq!(pa.status, QpStatus::Solved, "case {case}");
        assert_eq!(pa.solver, "active_set", "case {case}");
        let act = active(&pa.u, u_prev);
        bound_hits += act.iter().filter(|(u, d)| *u || *d).count();
        // The same dense QP for the first two (objectives comparable), the sparse form last.
        for (name, other, same_qp) in [
            ("interior point", &mut ipm, true),
            ("clarabel", &mut clar, true),
            ("sparse", &mut sparse, false),
        ] {
            let po = other.solve(&inp).unwrap();
            assert!(po.status.is_ok(), "case {case} {name}: {:?}", po.status);
            let err =
                pa.u.iter()
                    .zip(&po.u)
                    .map(|(a, b)| (a - b).amax())
                    .fold(0.0, f64::max);
            // Some states leave a direction in which the cost is flat to 1e-12: there the
            // interior points stop up to 1e-6 away, at a higher cost than the active set's.
            assert!(err < 1e-6, "case {case} {name}: |du| = {err:e}");
            if err > 1e-8 {
                flat += 1;
            }
            if same_qp {
                let slack = 1e-10 * (1.0 + pa.objective.abs());
                assert!(pa.objective <= po.objective + slack, "case {case} {name}");
            }
            assert_eq!(act, active(&po.u, u_prev), "case {case} {name}");
        }
    }
    // Agreement to 1e-8 but for the few flat cases.
    assert!(flat <= 6, "{flat} of 120 comparisons beyond 1e-8");
    assert_eq!(aset.active_set_fallbacks(), 0);
    assert!(bound_hits > 20, "only {bound_hits} active sides");
}

#[test]
fn infeasible_rates_are_reported_by_every_path() {
    // du_min > 0 and u_prev at u_max: no first move can rise further.
    for dense_solver in [DenseSolver::ActiveSet, DenseSolver::InteriorPoint] {
        let mut m = mpc(Formulation::Prestabilised, dense_solver, 0.1);
        let plan = m
            .solve(&input(DVector::from_vec(vec![0.1, 0.0, 0.0, 0.0]), 1.5))
            .unwrap();
        assert_eq!(plan.status, QpStatus::PrimalInfeasible, "{dense_solver:?}");
    }
    let mut m = mpc(Formulation::Sparse, DenseSolver::ActiveSet, 0.1);
    let plan = m
        .solve(&input(DVector::from_vec(vec![0.1, 0.0, 0.0, 0.0]), 1.5))
        .unwrap();
    assert!(!plan.status.is_ok(), "{:?}", plan.status);
}

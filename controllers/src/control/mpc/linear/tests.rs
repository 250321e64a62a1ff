//! Tests of the linear MPC: against LQR, bounds, soft bounds, the formulations against each
//! other, the condensing kernels against plain products.

use super::*;
use crate::models::cart_pendulum_linear;
use crate::solve::riccati::lqr;

fn input(x0: DVector<f64>, np: usize, nz: usize) -> MpcInput {
    MpcInput {
        u_ref: Vec::new(),
        x0,
        u_prev: DVector::zeros(1),
        z_ref: vec![DVector::zeros(nz); np],
        z_off: DVector::zeros(nz),
        soft_off: DVector::zeros(0),
        x_target: DVector::zeros(4),
        u_target: DVector::zeros(1),
    }
}

/// `prob` on the model `(a, b)` in each formulation: condensed, sparse, prestabilised.
fn in_each_formulation(prob: &MpcProblem, a: &DMatrix<f64>, b: &DMatrix<f64>) -> Vec<LinearMpc> {
    [
        Formulation::Condensed,
        Formulation::Sparse,
        Formulation::Prestabilised,
    ]
    .into_iter()
    .map(|form| {
        let mut p = prob.clone();
        p.formulation = form;
        LinearMpc::new(
            p,
            DiscreteModel::linear(a.clone(), b.clone()),
            QpSettings::default(),
        )
        .unwrap()
    })
    .collect()
}

#[test]
fn unconstrained_with_dare_terminal_equals_lqr() {
    let (a, b) = cart_pendulum_linear(0.05);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![10.0, 1.0, 5.0, 0.1]));
    let r = DMatrix::from_element(1, 1, 0.1);
    let (k, p) = lqr(&a, &b, &q, &r).unwrap();
    let x0 = DVector::from_vec(vec![0.3, -0.1, 0.05, 0.2]);
    let u_lqr = -(&k * &x0)[0];
    // Condensed only over a short horizon: its Hessian is ill-conditioned for this unstable
    // plant (see `Formulation::Condensed`).
    let cases = [
        (Formulation::Sparse, 60, DenseSolver::InteriorPoint),
        (Formulation::Sparse, 200, DenseSolver::InteriorPoint),
        (Formulation::Condensed, 10, DenseSolver::InteriorPoint),
        (Formulation::Condensed, 10, DenseSolver::Clarabel),
        (Formulation::Prestabilised, 30, DenseSolver::InteriorPoint),
        (Formulation::Prestabilised, 60, DenseSolver::InteriorPoint),
        (Formulation::Prestabilised, 200, DenseSolver::InteriorPoint),
        (Formulation::Prestabilised, 30, DenseSolver::Clarabel),
        (Formulation::Prestabilised, 200, DenseSolver::Clarabel),
        (Formulation::Condensed, 10, DenseSolver::ActiveSet),
        (Formulation::Prestabilised, 30, DenseSolver::ActiveSet),
        (Formulation::Prestabilised, 200, DenseSolver::ActiveSet),
    ];
    for (form, np, dense_solver) in cases {
        let mut prob = MpcProblem::unconstrained(np, DMatrix::identity(4, 4), q.clone(), r.clone());
        prob.terminal = Some(p.clone());
        prob.formulation = form;
        let mut mpc = LinearMpc::new(
            prob,
            DiscreteModel::linear(a.clone(), b.clone()),
            QpSettings {
                dense_solver,
                ..Default::default()
            },
        )
        .unwrap();
        let plan = mpc.solve(&input(x0.clone(), np, 4)).unwrap();
        assert_eq!(plan.status, QpStatus::Solved);
        let u = plan.u[0][0];
        assert!(
            (u - u_lqr).abs() < 1e-6,
            "{form:?} np {np} {dense_solver:?}: mpc {u} vs lqr {u_lqr}"
        );
        if form == Formulation::Prestabilised {
            // With the DARE terminal weight, K is the LQR gain itself.
            assert!((mpc.prestabilising_gain().unwrap() - &k).norm() < 1e-9);
        }
    }
}

#[test]
fn input_bounds_respected_exactly() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        30,
        DMatrix::identity(4, 4),
        DMatrix::identity(4, 4) * 10.0,
        DMatrix::identity(1, 1) * 0.01,
    );
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    prob.du_min[0] = -0.5;
    prob.du_max[0] = 0.5;
    let cases = [
        (Formulation::Sparse, 30),
        (Formulation::Condensed, 12),
        (Formulation::Prestabilised, 30),
    ];
    for (form, np) in cases {
        prob.formulation = form;
        prob.np = np;
        prob.nc = np;
        let mut mpc = LinearMpc::new(
            prob.clone(),
            DiscreteModel::linear(a.clone(), b.clone()),
            QpSettings::default(),
        )
        .unwrap();
        let mut inp = input(DVector::from_vec(vec![1.0, 0.0, 0.1, 0.0]), np, 4);
        inp.u_prev[0] = 1.2;
        let plan = mpc.solve(&inp).unwrap();
        assert!(plan.status.is_ok());
        let mut prev = 1.2;
        for u in &plan.u {
            assert!(u[0] >= -1.5 && u[0] <= 1.5, "{}", u[0]);
            assert!(u[0] - prev <= 0.5 + 1e-7 && u[0] - prev >= -0.5 - 1e-7);
            prev = u[0];
        }
        assert!(
            plan.u.iter().any(|u| (u[0].abs() - 1.5).abs() < 1e-6),
            "no bound active: {:?}",
            plan.u
        );
    }
}

#[test]
fn soft_bounds_violated_only_with_slack() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        20,
        DMatrix::identity(4, 4),
        DMatrix::identity(4, 4),
        DMatrix::identity(1, 1) * 0.1,
    );
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    // Soft bound on the cart position |x| <= 0.05 from x0 = 0.3: must be violated at first.
    prob.soft_c = DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]);
    prob.soft_lo = DVector::from_element(1, -0.05);
    prob.soft_hi = DVector::from_element(1, 0.05);
    prob.slack_l1 = 1e3;
    for mut mpc in in_each_formulation(&prob, &a, &b) {
        let mut inp = input(DVector::from_vec(vec![0.3, 0.0, 0.0, 0.0]), 20, 4);
        inp.soft_off = DVector::zeros(1);
        let plan = mpc.solve(&inp).unwrap();
        assert!(plan.status.is_ok());
        let viol = plan.x[1..]
            .iter()
            .map(|x| (x[0].abs() - 0.05).max(0.0))
            .fold(0.0, f64::max);
        assert!(viol > 0.1, "violated");
        assert!(
            plan.slack_max >= viol - 1e-6,
            "slack {} reported for violation {viol}",
            plan.slack_max
        );
        // From inside the bound, nothing is violated and the slack stays zero.
        let inp2 = MpcInput {
            u_ref: Vec::new(),
            x0: DVector::from_vec(vec![0.01, 0.0, 0.0, 0.0]),
            ..inp.clone()
        };
        let plan2 = mpc.solve(&inp2).unwrap();
        let viol2 = plan2.x[1..]
            .iter()
            .map(|x| (x[0].abs() - 0.05).max(0.0))
            .fold(0.0, f64::max);
        assert!(
            viol2 < 1e-7 && plan2.slack_max < 1e-6,
            "viol {viol2}, slack {}",
            plan2.slack_max
        );
    }
}

#[test]
fn condensed_equals_sparse_with_blocking_and_rates() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        30,
        DMatrix::from_row_slice(1, 4, &[1.0, 0.0, 0.0, 0.0]),
        DMatrix::identity(1, 1) * 5.0,
        DMatrix::identity(1, 1) * 0.01,
    );
    prob.nc = 8;
    prob.r_du = DMatrix::identity(1, 1) * 0.1;
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    prob.du_min[0] = -0.3;
    prob.du_max[0] = 0.3;
    let mut plans = Vec::new();
    for mut mpc in in_each_formulation(&prob, &a, &b) {
        let mut inp = input(DVector::from_vec(vec![0.0, 0.0, 0.0, 0.0]), 30, 1);
        inp.z_ref = vec![DVector::from_element(1, 1.0); 30];
        let (xs, us) = mpc.target(&inp.z_ref[29], &inp.z_off, &DVector::zeros(4));
        assert!((xs[0] - 1.0).abs() < 1e-9 && us[0].abs() < 1e-9);
        plans.push(mpc.solve(&inp).unwrap());
    }
    assert!(plans.iter().all(|p| p.status.is_ok()));
    for other in [&plans[0], &plans[2]] {
        for k in 0..30 {
            assert!((other.u[k][0] - plans[1].u[k][0]).abs() < 1e-5, "k {k}");
        }
        assert!((&other.x[30] - &plans[1].x[30]).norm() < 1e-5);
        // Move blocking: inputs after Nc are held.
        assert!(other.u[8..].iter().all(|u| u[0] == other.u[7][0]));
    }
}

#[test]
fn refreshed_vectors_equal_a_fresh_assembly() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        15,
        DMatrix::identity(4, 4),
        DMatrix::identity(4, 4),
        DMatrix::identity(1, 1) * 0.1,
    );
    prob.u_min[0] = -1.0;
    prob.u_max[0] = 1.0;
    prob.r_du = DMatrix::identity(1, 1);
    prob.du_max[0] = 0.3;
    prob.du_min[0] = -0.3;
    for form in [
        Formulation::Condensed,
        Formulation::Sparse,
        Formulation::Prestabilised,
    ] {
        prob.formulation = form;
        let model = DiscreteModel::linear(a.clone(), b.clone());
        let mut warm = LinearMpc::new(prob.clone(), model.clone(), QpSettings::default()).unwrap();
        warm.solve(&input(DVector::from_vec(vec![0.5, 0.0, 0.0, 0.0]), 15, 4))
            .unwrap();
        let mut inp = input(DVector::from_vec(vec![-0.2, 0.1, 0.03, 0.0]), 15, 4);
        inp.u_prev[0] = 0.4;
        let p1 = warm.solve(&inp).unwrap();
        let mut fresh = LinearMpc::new(prob.clone(), model, QpSettings::default()).unwrap();
        let p2 = fresh.solve(&inp).unwrap();
        assert_eq!(warm.matrix_builds(), 1);
        if form == Formulation::Sparse {
            assert_eq!(warm.qp_solver().rebuilds(), 1);
        }
        let diff = (0..15)
            .map(|k| (p1.u[k][0] - p2.u[k][0]).abs())
            .fold(0.0, f64::max);
        assert!(diff < 1e-7, "{form:?}: {diff:e}");
    }
}

/// The Hessian as the dense product `2 S'WS` of the stacked maps `Sx_t`, `Su_j`,
/// `Su_j - Su_{j-1}`: the independent reference for `move_hessian`.
fn hessian_by_product(p: &MpcProblem, c: &Condensed, weight_x: &DMatrix<f64>) -> DMatrix<f64> {
    let nv = p.nc * p.nu();
    let mut h = DMatrix::<f64>::zeros(nv, nv);
    for (t, sxt) in c.sx.iter().enumerate().skip(1) {
        let w = match (&p.terminal, t == p.np) {
            (Some(pt), true) => pt,
            _ => weight_x,
        };
        h += sxt.transpose() * w * sxt * 2.0;
    }
    for j in 0..p.nc {
        let mult = if j + 1 == p.nc {
            (p.np - p.nc + 1) as f64
        } else {
            1.0
        };
        h += c.su[j].transpose() * &p.r * &c.su[j] * (2.0 * mult);
        let d = if j == 0 {
            c.su[0].clone()
        } else {
            &c.su[j] - &c.su[j - 1]
        };
        h += d.transpose() * &p.r_du * &d * 2.0;
    }
    h
}

/// The recursion's Hessian equals the dense product of the maps to round-off, and the maps
/// propagate the model: blocking, rates, a terminal weight, two inputs, both condensed
/// formulations; a model change reuses the buffers and gives the fresh build's matrices.
#[test]
fn recursive_hessian_equals_the_product_of_the_maps() {
    let (a, b1) = cart_pendulum_linear(0.05);
    let b2 = DMatrix::from_fn(4, 2, |i, j| {
        if j == 0 {
            b1[i]
        } else {
            0.01 * (i as f64 + 1.0)
        }
    });
    let (k, pq) = lqr(
        &a,
        &b1,
        &DMatrix::identity(4, 4),
        &(DMatrix::identity(1, 1) * 0.1),
    )
    .unwrap();
    let _ = k;
    for (nu, nc, np, terminal, form) in [
        (1, 30, 30, true, Formulation::Prestabilised),
        (1, 8, 30, true, Formulation::Prestabilised),
        (1, 8, 12, false, Formulation::Condensed),
        (2, 5, 9, false, Formulation::Prestabilised),
        (2, 9, 9, false, Formulation::Condensed),
        (1, 1, 6, false, Formulation::Prestabilised),
        // nx + nu = 7: the sweep without compile-time sizes.
        (3, 4, 7, false, Formulation::Prestabilised),
    ] {
        let b = match nu {
            1 => b1.clone(),
            2 => b2.clone(),
            _ => DMatrix::from_fn(4, nu, |i, j| {
                if j == 0 {
                    b1[i]
                } else {
                    0.01 * ((i + j) as f64)
                }
            }),
        };
        let mut prob = MpcProblem::unconstrained(
            np,
            DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
            DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 1.0])),
            DMatrix::identity(nu, nu) * 0.05,
        );
        prob.nc = nc;
        prob.formulation = form;
        prob.r_du = DMatrix::from_fn(nu, nu, |i, j| if i == j { 0.2 } else { 0.05 });
        prob.u_min.fill(-1.5);
        prob.u_max.fill(1.5);
        prob.du_max.fill(0.4);
        prob.soft_c = DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]);
        prob.soft_lo = DVector::from_element(1, -0.08);
        prob.soft_hi = DVector::from_element(1, 0.08);
        prob.slack_l2 = 1.0;
        if terminal {
            prob.terminal = Some(pq.clone());
        }
        let model = DiscreteModel {
            e: DVector::from_vec(vec![0.0, 0.001, 0.0, -0.002]),
            ..DiscreteModel::linear(a.clone(), b.clone())
        };
        let mut mpc = LinearMpc::new(prob.clone(), model.clone(), ipm_settings()).unwrap();
        let mut inp = input(DVector::from_vec(vec![0.2, 0.0, 0.05, 0.0]), np, 2);
        inp.u_prev = DVector::from_element(nu, 0.1);
        inp.u_target = DVector::zeros(nu);
        inp.soft_off = DVector::zeros(1);
        let check = |mpc: &LinearMpc, model: &DiscreteModel| {
            let c = mpc.condensed.as_ref().unwrap();
            let want = hessian_by_product(&prob, c, &mpc.weight_x);
            let nv = nc * nu;
            let got = c.qp.h.view((0, 0), (nv, nv)).into_owned();
            let err = (&got - &want).abs().max() / want.abs().max();
            assert!(err < 1e-12, "{form:?} nu {nu} nc {nc} np {np}: {err:e}");
            assert_eq!(got, got.transpose());
            // x_{t+1} = A x_t + B U_t along a random v.
            let v = DVector::from_fn(nv, |i, _| ((i * 7 % 5) as f64 - 2.0) * 0.1);
            let u = |j: usize| &c.su[j.min(nc - 1)] * &v;
            for t in 0..np {
                let x1 = &c.sx[t + 1] * &v;
                let x1_want = &model.a * (&c.sx[t] * &v) + &model.b * u(t);
                assert!((x1 - x1_want).norm() < 1e-12, "{form:?} t {t}");
                if t < nc {
                    let u_want = -(&c.k * (&c.sx[t] * &v)) + v.rows(t * nu, nu);
                    assert!((u(t) - u_want).norm() < 1e-12);
                }
            }
        };
        mpc.solve(&inp).unwrap();
        check(&mpc, &model);
        // A new model: the kept buffers give what a fresh build gives.
        let model2 = DiscreteModel {
            a: &a * 1.001,
            ..model.clone()
        };
        mpc.set_model(model2.clone()).unwrap();
        let p1 = mpc.solve(&inp).unwrap();
        check(&mpc, &model2);
        let mut fresh = LinearMpc::new(prob.clone(), model2.clone(), ipm_settings()).unwrap();
        let p2 = fresh.solve(&inp).unwrap();
        assert_eq!(mpc.last_dense_qp(), fresh.last_dense_qp());
        assert_eq!(p1.u, p2.u);
    }
}

/// The exact upright linearisation of the cart-pendulum (integrator columns of `A - I`
/// exactly zero) trips nalgebra's default SVD; the checked pseudo-inverse still gives the
/// exact steady state `x_T = [r, 0, 0, 0]`, `u_T = -d` for `e = B d`.
#[test]
fn steady_target_survives_an_inaccurate_svd() {
    use crate::model::Dynamics;
    let cp = crate::models::CartPendulum::default();
    let lin = cp
        .linearize(&DVector::zeros(4), &DVector::zeros(1), Some(0.05))
        .unwrap();
    let d = 0.2;
    let model = DiscreteModel {
        e: lin.b.column(0) * d,
        ..DiscreteModel::linear(lin.a.clone(), lin.b.clone())
    };
    let cz = DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]);
    let prob = MpcProblem::unconstrained(10, cz, DMatrix::identity(2, 2), DMatrix::identity(1, 1));
    let mpc = LinearMpc::new(prob, model, QpSettings::default()).unwrap();
    let r = DVector::from_vec(vec![1.0, 0.0]);
    let (x_t, u_t) = mpc.target(&r, &DVector::zeros(2), &DVector::zeros(4));
    let want = DVector::from_vec(vec![1.0, 0.0, 0.0, 0.0]);
    assert!((&x_t - want).norm() < 1e-9, "{x_t}");
    assert!((u_t[0] + d).abs() < 1e-9, "{u_t}");
}

#[test]
fn contradictory_bounds_are_config_errors() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        10,
        DMatrix::identity(4, 4),
        DMatrix::identity(4, 4),
        DMatrix::identity(1, 1),
    );
    prob.u_min[0] = 1.0;
    prob.u_max[0] = -1.0;
    assert!(LinearMpc::new(
        prob.clone(),
        DiscreteModel::linear(a.clone(), b.clone()),
        QpSettings::default()
    )
    .is_err());
    prob.u_min[0] = -1.0;
    prob.nc = 11;
    assert!(LinearMpc::new(prob, DiscreteModel::linear(a, b), QpSettings::default()).is_err());
}

/// The full problem (references, targets, offsets, rates, soft rows, blocking) from many
/// states: prestabilised with the dense interior point, prestabilised with Clarabel and
/// sparse give the same plan to 1e-6 (tolerances 1e-10: at the default 1e-8 gap the late
/// moves of the plan agree only to a few 1e-6); bounds hold.
#[test]
fn prestabilised_dense_equals_clarabel_and_sparse() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        30,
        DMatrix::from_row_slice(2, 4, &[1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0]),
        DMatrix::from_diagonal(&DVector::from_vec(vec![5.0, 1.0])),
        DMatrix::identity(1, 1) * 0.05,
    );
    prob.r_du = DMatrix::identity(1, 1) * 0.2;
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    prob.du_min[0] = -0.4;
    prob.du_max[0] = 0.4;
    prob.soft_c = DMatrix::from_row_slice(1, 4, &[0.0, 0.0, 1.0, 0.0]);
    prob.soft_lo = DVector::from_element(1, -0.08);
    prob.soft_hi = DVector::from_element(1, 0.08);
    prob.slack_l1 = 1e3;
    prob.slack_l2 = 1.0;
    let (kq, pq) = lqr(&a, &b, &(prob.cz.transpose() * &prob.q * &prob.cz), &prob.r).unwrap();
    let _ = kq;
    for (nc, terminal) in [(30, None), (30, Some(pq.clone())), (12, Some(pq))] {
        prob.nc = nc;
        prob.terminal = terminal;
        let model = DiscreteModel {
            e: DVector::from_vec(vec![0.0, 0.001, 0.0, -0.002]),
            ..DiscreteModel::linear(a.clone(), b.clone())
        };
        let make = |form, dense_solver| {
            let mut p = prob.clone();
            p.formulation = form;
            LinearMpc::new(
                p,
                model.clone(),
                QpSettings {
                    dense_solver,
                    tol_gap_abs: 1e-10,
                    tol_gap_rel: 1e-10,
                    tol_feas: 1e-10,
                    ..Default::default()
                },
            )
            .unwrap()
        };
        let mut ipm = make(Formulation::Prestabilised, DenseSolver::InteriorPoint);
        let mut cla = make(Formulation::Prestabilised, DenseSolver::Clarabel);
        let mut sparse = make(Formulation::Sparse, DenseSolver::InteriorPoint);
        let mut solved = 0;
        // With Nc = 12, 18 held moves run open loop on this unstable plant: the objective is
        // flat along some plans (they differ by up to 4e-4 between all three solvers at the
        // same objective to 1e-8); only the objective and the first move are compared.
        let tol_u = if nc < 30 { 1e-4 } else { 1e-6 };
        for i in 0..12 {
            let s = i as f64;
            let x0 = DVector::from_vec(vec![
                0.8 * (s * 0.7).sin(),
                0.3 * (s * 1.3).cos(),
                0.12 * (s * 0.4).sin(),
                0.2 * (s * 2.1).cos(),
            ]);
            let z_ref: Vec<DVector<f64>> = (0..30)
                .map(|k| DVector::from_vec(vec![(0.1 * (k as f64 + s)).sin(), 0.0]))
                .collect();
            let z_off = DVector::from_vec(vec![0.01, -0.005]);
            let (x_target, u_target) = ipm.target(&z_ref[29], &z_off, &DVector::zeros(4));
            let inp = MpcInput {
                u_ref: Vec::new(),
                x0,
                u_prev: DVector::from_element(1, 0.3 * (s * 0.9).sin()),
                z_ref,
                z_off,
                soft_off: DVector::from_element(1, 0.002),
                x_target,
                u_target,
            };
            let p0 = ipm.solve(&inp).unwrap();
            let p1 = cla.solve(&inp).unwrap();
            let p2 = sparse.solve(&inp).unwrap();
            // Some states drop the pole (slack ~ 90 rad): round-off stops the interior
            // point at Clarabel's reduced tolerances there.
            assert!(p0.status.is_ok(), "nc {nc} case {i}: {:?}", p0.status);
            solved += usize::from(p0.status == QpStatus::Solved);
            assert_eq!(p0.solver, "interior_point");
            assert!(p1.status.is_ok() && p2.status.is_ok());
            assert!(
                (p0.objective - p1.objective).abs() <= 1e-8 * (1.0 + p1.objective.abs()),
                "nc {nc} case {i}: objective {} vs {}",
                p0.objective,
                p1.objective
            );
            for k in 0..if nc < 30 { 1 } else { 30 } {
                let (u0, u1, u2) = (p0.u[k][0], p1.u[k][0], p2.u[k][0]);
                assert!(
                    (u0 - u1).abs() < tol_u && (u0 - u2).abs() < tol_u,
                    "nc {nc} case {i} k {k}: {u0} {u1} {u2}"
                );
            }
            assert!(p0.u.iter().all(|u| (-1.5..=1.5).contains(&u[0])));
            assert!((p0.slack_max - p2.slack_max).abs() < tol_u * (1.0 + p2.slack_max));
        }
        assert!(solved >= 10, "nc {nc}: {solved} of 12 solved to tolerance");
        assert_eq!(ipm.dense_fallbacks(), 0);
        assert_eq!(ipm.matrix_builds(), 1);
    }
}

#[test]
fn unconverged_dense_solves_fall_back_to_clarabel_and_say_so() {
    let (a, b) = cart_pendulum_linear(0.05);
    let mut prob = MpcProblem::unconstrained(
        30,
        DMatrix::identity(4, 4),
        DMatrix::identity(4, 4),
        DMatrix::identity(1, 1) * 0.1,
    );
    prob.formulation = Formulation::Prestabilised;
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    let settings = QpSettings {
        max_iter: 3,
        dense_solver: DenseSolver::InteriorPoint,
        ..Default::default()
    };
    let mut mpc = LinearMpc::new(
        prob.clone(),
        DiscreteModel::linear(a.clone(), b.clone()),
        settings,
    )
    .unwrap();
    let plan = mpc
        .solve(&input(DVector::from_vec(vec![1.0, 0.0, 0.1, 0.0]), 30, 4))
        .unwrap();
    assert_eq!(plan.status, QpStatus::MaxIterations);
    assert_eq!(plan.solver, "clarabel");
    assert_eq!(mpc.dense_fallbacks(), 1);
    // Infeasible rows are final: no Clarabel retry.
    prob.du_min[0] = 0.1;
    prob.du_max[0] = 0.5;
    let mut mpc = LinearMpc::new(prob, DiscreteModel::linear(a, b), QpSettings::default()).unwrap();
    let plan = mpc
        .solve(&input(DVector::from_vec(vec![0.0, 0.0, 0.01, 0.0]), 30, 4))
        .unwrap();
    assert_eq!(plan.status, QpStatus::PrimalInfeasible);
    assert_eq!(plan.solver, "interior_point");
    assert_eq!(mpc.dense_fallbacks(), 0);
}

/// The interior point: the same path for a first and a repeated solve (the active set's warm
/// start makes a repeated solve take another path, equal only to round-off).
fn ipm_settings() -> QpSettings {
    QpSettings {
        dense_solver: crate::solve::qp::DenseSolver::InteriorPoint,
        ..QpSettings::default()
    }
}

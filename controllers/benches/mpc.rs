//! MPC benchmarks on the cart-pendulum of paper 000 (4 states, 1 input, period 0.05 s).
//!
//! - `mpc_solve/{sparse,condensed}`: one QP of the linear MPC core, Np = 30, |u| <= 1.5 N
//!   (data updated in place in the kept Clarabel solver; condensed on the dense interior point).
//! - `mpc_solve/prestabilised`: the prestabilised condensed QP (the default) on the dense interior
//!   point; `prestabilised_clarabel`: the same dense QP handed to Clarabel.
//! - `mpc_solve/prestabilised_new_model`: the same after a model change every solve (the maps and
//!   the Hessian rebuilt, as in ampc).
//! - `mpc_solve/*_active_set`: the same dense QP by the dual active set (the Hessian's factor
//!   kept across solves).
//! - `mpc_solve/*_no_refinement`: the same with Clarabel's iterative refinement off.
//! - `mpc_solve/sparse_new_solver`: the same with a new Clarabel solver set up every solve.
//! - `qp_floor/diagonal_n30_m60`: Clarabel on a diagonal QP with 30 variables and 60 bound rows
//!   (the size of the condensed problem, none of its coupling): the baseline the MPC figures are
//!   quoted against.
//! - `mpc_step`: one `Controller::step` of `mpc` (no estimator), Np = 30.
//! - `ampc_step`: one `Controller::step` of `ampc` (`adapt = "linearize"`): linearise the
//!   analytic nonlinear cart-pendulum, LTV Kalman correction and prediction, DARE terminal weight,
//!   QP; Np = 30. `*_active_set`: the same with `qp.dense_solver = "active_set"`.
use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::mpc::{Mpc, MpcSettings};
use mpc_controllers::horizon::{DiscreteModel, Formulation};
use mpc_controllers::models::{cart_pendulum_linear, CartPendulum};
use mpc_controllers::solve::dense_qp::{DenseQp, DenseQpSolver};
use mpc_controllers::solve::qp::{DenseSolver, QpBuilder, QpSettings, QpSolver};
use mpc_controllers::{Controller, Observation, Preview, Signals};
use nalgebra::DVector;
use std::hint::black_box;

#[path = "common/cart_pendulum.rs"]
mod cart_pendulum;

use cart_pendulum::{input, problem, DT, NP};

fn signals() -> Signals {
    Signals {
        measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        reference: vec!["cart.q".into()],
        actuated: vec!["cart".into()],
        effort_limit: vec![1.5],
        period: DT,
    }
}

fn settings(adapt: &str, dense_solver: &str) -> MpcSettings {
    let text = format!(
        "adapt = \"{adapt}\"\nnp = {NP}\ntrack = [\"cart.q\", \"pole.q\"]\nq = [1, 1]\nr = [0.1]\nr_du = [1]\nterminal = \"dare\"\n[model]\nsource = \"linearize\"\n[qp]\ndense_solver = \"{dense_solver}\"\n"
    );
    toml::from_str(&text).unwrap()
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("mpc_solve");
    let no_refine = QpSettings {
        iterative_refinement: false,
        ..Default::default()
    };
    let clarabel = QpSettings {
        dense_solver: DenseSolver::Clarabel,
        ..Default::default()
    };
    let aset = QpSettings {
        dense_solver: DenseSolver::ActiveSet,
        ..Default::default()
    };
    let variants = [
        (
            "prestabilised_active_set",
            Formulation::Prestabilised,
            aset.clone(),
        ),
        ("condensed_active_set", Formulation::Condensed, aset),
        (
            "prestabilised",
            Formulation::Prestabilised,
            QpSettings::default(),
        ),
        (
            "prestabilised_clarabel",
            Formulation::Prestabilised,
            clarabel.clone(),
        ),
        ("sparse", Formulation::Sparse, QpSettings::default()),
        ("condensed", Formulation::Condensed, QpSettings::default()),
        ("condensed_clarabel", Formulation::Condensed, clarabel),
        (
            "sparse_no_refinement",
            Formulation::Sparse,
            no_refine.clone(),
        ),
        ("condensed_no_refinement", Formulation::Condensed, no_refine),
    ];
    for (name, form, qp) in variants {
        let mut mpc = problem(form, qp);
        let mut k = 0;
        g.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                let plan = mpc.solve(black_box(&input(k))).unwrap();
                assert!(plan.status.is_ok());
                black_box(plan.u[0][0])
            })
        });
    }
    {
        let mut mpc = problem(Formulation::Prestabilised, QpSettings::default());
        let (a, b) = cart_pendulum_linear(DT);
        let mut k = 0;
        g.bench_function("prestabilised_new_model", |bch| {
            bch.iter(|| {
                k += 1;
                // A slightly different model each call: maps and Hessian rebuilt.
                let s = 1.0 + 1e-6 * (k % 5) as f64;
                mpc.set_model(DiscreteModel::linear(&a * s, b.clone()))
                    .unwrap();
                let plan = mpc.solve(black_box(&input(k))).unwrap();
                assert!(plan.status.is_ok());
                black_box(plan.u[0][0])
            })
        });
    }
    {
        let mut mpc = problem(Formulation::Sparse, QpSettings::default());
        mpc.solve(&input(0)).unwrap();
        let qp = mpc.last_qp().unwrap().clone();
        g.bench_function("sparse_new_solver", |b| {
            b.iter(|| {
                let mut s = QpSolver::new(QpSettings::default()).unwrap();
                black_box(s.solve(black_box(&qp)).x[0])
            })
        });
    }
    g.finish();
    {
        let mut b = QpBuilder::new(30);
        for i in 0..30 {
            b.hess(i, i, 1.0 + i as f64 * 0.01);
            b.lin(i, -2.0);
            b.le(vec![(i, 1.0)], 1.0);
            b.le(vec![(i, -1.0)], 1.0);
        }
        let qp = b.build();
        let mut s = QpSolver::new(QpSettings::default()).unwrap();
        c.bench_function("qp_floor/diagonal_n30_m60", |b| {
            b.iter(|| black_box(s.solve(black_box(&qp)).x[0]))
        });
        let mut dqp = DenseQp::zeros(30, 30);
        for i in 0..30 {
            dqp.h[(i, i)] = 1.0 + i as f64 * 0.01;
            dqp.c[i] = -2.0;
            dqp.g[(i, i)] = 1.0;
            dqp.lo[i] = -1.0;
            dqp.hi[i] = 1.0;
        }
        let mut d = DenseQpSolver::new(QpSettings::default()).unwrap();
        c.bench_function("qp_floor/diagonal_n30_m60_dense_ipm", |b| {
            b.iter(|| black_box(d.solve(black_box(&dqp)).x[0]))
        });
    }

    let preview = Preview {
        dt: DT,
        values: vec![DVector::from_element(1, 1.0); NP + 1],
    };
    let obs = |k: usize| {
        let s = (k % 11) as f64 * 0.001;
        Observation {
            y: DVector::from_vec(vec![0.2 + s, 0.1, 0.02 - s, -0.05]),
            x: DVector::zeros(0),
        }
    };
    for (name, adapt, solver) in [
        ("mpc_step", "none", "interior_point"),
        ("ampc_step", "linearize", "interior_point"),
        ("mpc_step_active_set", "none", "active_set"),
        ("ampc_step_active_set", "linearize", "active_set"),
    ] {
        let mut ctrl = Mpc::new(
            &signals(),
            &settings(adapt, solver),
            Some(Box::new(CartPendulum::default())),
        )
        .unwrap();
        ctrl.reset(&obs(0));
        let mut k = 0;
        c.bench_function(name, |b| {
            b.iter(|| {
                k += 1;
                black_box(ctrl.step(0.0, black_box(&obs(k)), &preview).unwrap().u[0])
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! The Laguerre move basis of the linear MPC (`basis = { kind = "laguerre", ... }`) against the
//! plain moves: one QP of the condensed problem on the cart-pendulum of paper 000 (4 states, 1
//! input, period 0.05 s), Np = Nc = 30, |u| <= 1.5 N, the bound active for part of the horizon.
//!
//! - `mpc_basis/plain_{active_set,interior_point}`: 30 move variables.
//! - `mpc_basis/laguerre_N_{active_set,interior_point}`: N coefficients (pole 0.7).
use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::mpc::basis::{BasisSettings, MoveBasis};
use mpc_controllers::control::mpc::linear::LinearMpc;
use mpc_controllers::horizon::{DiscreteModel, Formulation, MpcInput, MpcProblem};
use mpc_controllers::models::cart_pendulum_linear;
use mpc_controllers::solve::qp::{DenseSolver, QpSettings};
use nalgebra::{DMatrix, DVector};
use std::hint::black_box;

const NP: usize = 30;
const DT: f64 = 0.05;

fn problem(dense_solver: DenseSolver, terms: Option<usize>) -> LinearMpc {
    let (a, b) = cart_pendulum_linear(DT);
    let q = DMatrix::from_diagonal(&DVector::from_vec(vec![1.0, 0.1, 1.0, 0.1]));
    let mut prob = MpcProblem::unconstrained(
        NP,
        DMatrix::identity(4, 4),
        q,
        DMatrix::identity(1, 1) * 0.1,
    );
    prob.u_min[0] = -1.5;
    prob.u_max[0] = 1.5;
    prob.formulation = Formulation::Condensed;
    let qp = QpSettings {
        dense_solver,
        ..Default::default()
    };
    let mut mpc = LinearMpc::new(prob, DiscreteModel::linear(a, b), qp).unwrap();
    let basis = terms.map(|terms| {
        MoveBasis::new(&BasisSettings::Laguerre { pole: 0.7, terms }, NP, 1, "mpc").unwrap()
    });
    mpc.set_basis(basis);
    mpc
}

fn input(k: usize) -> MpcInput {
    let s = 1.0 + 0.01 * (k % 7) as f64;
    MpcInput {
        u_ref: Vec::new(),
        x0: DVector::from_vec(vec![-0.5 * s, 0.0, 0.05 * s, 0.0]),
        u_prev: DVector::zeros(1),
        z_ref: vec![DVector::zeros(4); NP],
        z_off: DVector::zeros(4),
        soft_off: DVector::zeros(0),
        x_target: DVector::zeros(4),
        u_target: DVector::zeros(1),
    }
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("mpc_basis");
    for (solver, sname) in [
        (DenseSolver::ActiveSet, "active_set"),
        (DenseSolver::InteriorPoint, "interior_point"),
    ] {
        for terms in [None, Some(4), Some(8)] {
            let name = match terms {
                None => format!("plain_{sname}"),
                Some(n) => format!("laguerre_{n}_{sname}"),
            };
            let mut mpc = problem(solver, terms);
            let mut k = 0;
            g.bench_function(&name, |b| {
                b.iter(|| {
                    k += 1;
                    let plan = mpc.solve(black_box(&input(k))).unwrap();
                    assert!(plan.status.is_ok());
                    black_box(plan.u[0][0])
                })
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

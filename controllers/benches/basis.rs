//! The Laguerre move basis of the linear MPC (`basis = { kind = "laguerre", ... }`) against the
//! plain moves: one QP of the condensed problem on the cart-pendulum of paper 000 (4 states, 1
//! input, period 0.05 s), Np = Nc = 30, |u| <= 1.5 N, the bound active for part of the horizon.
//!
//! - `mpc_basis/plain_{active_set,interior_point}`: 30 move variables.
//! - `mpc_basis/laguerre_N_{active_set,interior_point}`: N coefficients (pole 0.7).
use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::mpc::basis::{BasisSettings, MoveBasis};
use mpc_controllers::control::mpc::linear::LinearMpc;
use mpc_controllers::horizon::Formulation;
use mpc_controllers::solve::qp::{DenseSolver, QpSettings};
use std::hint::black_box;

#[path = "common/cart_pendulum.rs"]
mod cart_pendulum;

use cart_pendulum::{input, NP};

fn problem(dense_solver: DenseSolver, terms: Option<usize>) -> LinearMpc {
    let qp = QpSettings {
        dense_solver,
        ..Default::default()
    };
    let mut mpc = cart_pendulum::problem(Formulation::Condensed, qp);
    let basis = terms.map(|terms| {
        MoveBasis::new(&BasisSettings::Laguerre { pole: 0.7, terms }, NP, 1, "mpc").unwrap()
    });
    mpc.set_basis(basis);
    mpc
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

//! Tests of the dense interior point against Clarabel and closed forms.

use super::*;
use crate::solve::qp::{QpBuilder, QpSolver};
use crate::test_rng::Rng;

fn to_sparse(qp: &DenseQp) -> crate::solve::qp::Qp {
    let n = qp.h.nrows();
    let mut b = QpBuilder::new(n);
    for c in 0..n {
        b.lin(c, qp.c[c]);
        for r in 0..=c {
            b.hess(r, c, qp.h[(r, c)]);
        }
    }
    for r in 0..qp.g.nrows() {
        let row: Vec<(usize, f64)> = (0..n).map(|j| (j, qp.g[(r, j)])).collect();
        b.le(row.clone(), qp.hi[r]);
        b.le(row.iter().map(|&(j, v)| (j, -v)).collect(), -qp.lo[r]);
    }
    b.build()
}

fn random_qp(rng: &mut Rng, n: usize, m: usize, rank: usize) -> DenseQp {
    let f = DMatrix::from_fn(rank, n, |_, _| rng.uniform());
    let mut qp = DenseQp::zeros(n, m);
    qp.h = f.transpose() * f;
    qp.c = DVector::from_fn(n, |_, _| 3.0 * rng.uniform());
    qp.g = DMatrix::from_fn(m, n, |_, _| rng.uniform());
    // Feasible by construction: bounds around G x0; some one-sided, some equal-ish.
    let x0 = DVector::from_fn(n, |_, _| 0.5 * rng.uniform());
    let gx = &qp.g * x0;
    for r in 0..m {
        match r % 4 {
            0 => qp.hi[r] = gx[r] + 0.1 * rng.uniform().abs(),
            1 => qp.lo[r] = gx[r] - 0.1 * rng.uniform().abs(),
            _ => {
                qp.lo[r] = gx[r] - 0.3 * rng.uniform().abs();
                qp.hi[r] = gx[r] + 0.3 * rng.uniform().abs();
            }
        }
    }
    // Box rows on every variable keep the problem bounded when H is singular.
    qp
}

fn with_box(mut qp: DenseQp, bound: f64) -> DenseQp {
    let (m, n) = qp.g.shape();
    qp.g = qp.g.insert_rows(m, n, 0.0);
    qp.lo = qp.lo.insert_rows(m, n, -bound);
    qp.hi = qp.hi.insert_rows(m, n, bound);
    for j in 0..n {
        qp.g[(m + j, j)] = 1.0;
    }
    qp
}

#[test]
fn same_optimum_as_clarabel_on_random_problems() {
    // Tolerances 1e-10 for both: at the default 1e-8 duality gap a minimiser near an almost
    // active row is only determined to about 1e-6.
    let tight = QpSettings {
        tol_gap_abs: 1e-10,
        tol_gap_rel: 1e-10,
        tol_feas: 1e-10,
        ..Default::default()
    };
    let mut rng = Rng(0x9e3779b97f4a7c15);
    let mut dense = DenseQpSolver::new(tight.clone()).unwrap();
    for case in 0..60 {
        let n = 2 + case % 25;
        let m = case % 40;
        let rank = if case % 3 == 0 { n / 2 } else { n + 2 };
        let qp = with_box(random_qp(&mut rng, n, m, rank), 2.0);
        let a = dense.solve(&qp);
        let mut clarabel = QpSolver::new(tight.clone()).unwrap();
        let sp = to_sparse(&qp);
        let b = clarabel.solve(&sp);
        let direct = qp.to_sparse();
        assert_eq!(direct.b, sp.b);
        let mut c2 = QpSolver::new(tight.clone()).unwrap();
        let b2 = c2.solve(&direct);
        assert!((b2.objective - b.objective).abs() < 1e-9 * (1.0 + b.objective.abs()));
        assert_eq!(a.status, QpStatus::Solved, "case {case}: {:?}", a.status);
        assert!(b.status.is_ok(), "case {case}: clarabel {:?}", b.status);
        // Same objective; same minimiser where it is unique (H positive definite).
        assert!(
            (a.objective - b.objective).abs() <= 1e-6 * (1.0 + b.objective.abs()),
            "case {case}: {} vs {}",
            a.objective,
            b.objective
        );
        if rank > n {
            let d =
                a.x.iter()
                    .zip(&b.x)
                    .map(|(p, q)| (p - q).abs())
                    .fold(0.0, f64::max);
            assert!(d < 1e-6, "case {case}: |dx| {d:e}");
        }
        // Feasible to the tolerance.
        let gx = &qp.g * DVector::from_column_slice(&a.x);
        for r in 0..qp.g.nrows() {
            assert!(gx[r] <= qp.hi[r] + 1e-7 && gx[r] >= qp.lo[r] - 1e-7);
        }
    }
}

#[test]
fn unconstrained_is_one_newton_step() {
    let mut qp = DenseQp::zeros(2, 0);
    qp.h = DMatrix::from_row_slice(2, 2, &[4.0, 1.0, 1.0, 3.0]);
    qp.c = DVector::from_vec(vec![1.0, 2.0]);
    let sol = DenseQpSolver::new(QpSettings::default())
        .unwrap()
        .solve(&qp);
    assert_eq!(sol.status, QpStatus::Solved);
    let want = -qp.h.clone().try_inverse().unwrap() * &qp.c;
    assert!((sol.x[0] - want[0]).abs() < 1e-12 && (sol.x[1] - want[1]).abs() < 1e-12);
    assert!(sol.iterations <= 1);
}

#[test]
fn infeasible_unbounded_and_limits_are_statuses() {
    let mut solver = DenseQpSolver::new(QpSettings::default()).unwrap();
    // x <= -1 and x >= 1.
    let mut qp = DenseQp::zeros(1, 2);
    qp.h[(0, 0)] = 1.0;
    qp.g[(0, 0)] = 1.0;
    qp.g[(1, 0)] = 1.0;
    qp.hi[0] = -1.0;
    qp.lo[1] = 1.0;
    assert_eq!(solver.solve(&qp).status, QpStatus::PrimalInfeasible);
    // Contradictory rate-like rows: x1 - x0 >= 1, x1 <= 0.5, x0 >= 0 (with a coupling).
    let mut qp = DenseQp::zeros(2, 3);
    qp.h = DMatrix::identity(2, 2);
    qp.g = DMatrix::from_row_slice(3, 2, &[-1.0, 1.0, 0.0, 1.0, 1.0, 0.0]);
    qp.lo[0] = 1.0;
    qp.hi[1] = 0.5;
    qp.lo[2] = 0.0;
    assert_eq!(solver.solve(&qp).status, QpStatus::PrimalInfeasible);
    // min -x s.t. x >= 0: unbounded.
    let mut qp = DenseQp::zeros(1, 1);
    qp.c[0] = -1.0;
    qp.g[(0, 0)] = 1.0;
    qp.lo[0] = 0.0;
    assert_eq!(solver.solve(&qp).status, QpStatus::DualInfeasible);
    // Iteration limit.
    let mut rng = Rng(7);
    let qp = with_box(random_qp(&mut rng, 10, 10, 12), 1.0);
    let mut short = DenseQpSolver::new(QpSettings {
        max_iter: 2,
        ..Default::default()
    })
    .unwrap();
    let sol = short.solve(&qp);
    assert_eq!(sol.status, QpStatus::MaxIterations);
    assert_eq!(sol.iterations, 2);
    // Bad data.
    let mut bad = DenseQp::zeros(1, 0);
    bad.c[0] = f64::NAN;
    assert!(matches!(solver.solve(&bad).status, QpStatus::Setup(_)));
    let bad = DenseQp {
        c: DVector::zeros(3),
        ..DenseQp::zeros(2, 0)
    };
    assert!(matches!(solver.solve(&bad).status, QpStatus::Setup(_)));
}

#[test]
fn active_bounds_are_met_to_tolerance() {
    // min 1/2 |x - 3|^2 with x <= 1 (componentwise, 30 variables): x = 1, multipliers 2.
    let n = 30;
    let mut qp = DenseQp::zeros(n, n);
    qp.h = DMatrix::identity(n, n);
    qp.c = DVector::from_element(n, -3.0);
    qp.g = DMatrix::identity(n, n);
    qp.hi = DVector::from_element(n, 1.0);
    qp.lo = DVector::from_element(n, -1.0);
    let sol = DenseQpSolver::new(QpSettings::default())
        .unwrap()
        .solve(&qp);
    assert_eq!(sol.status, QpStatus::Solved);
    assert!(sol
        .x
        .iter()
        .all(|&v| (v - 1.0).abs() < 1e-8 && v <= 1.0 + 1e-9));
    assert!(sol.z.iter().all(|&v| (v - 2.0).abs() < 1e-6), "{:?}", sol.z);
}

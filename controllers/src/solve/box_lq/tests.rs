//! The Riccati active set against a second method: the objective evaluated by simulation, its
//! condensed Hessian and gradient taken from that evaluation alone (a quadratic is exact under
//! second differences), and the box QP in the moves solved by the dense active set.

use super::*;
use crate::solve::active_set::{solve_dense, ActiveSet};
use crate::solve::dense_qp::DenseQp;
use crate::test_rng::Rng;
use nalgebra::{DMatrix, DVector};

/// A random time-varying problem: `A_k` near a rotation-like identity, PSD `Q_k`, PD `R_k`.
fn random(nx: usize, nu: usize, n: usize, rng: &mut Rng) -> BoxLq {
    let mut p = BoxLq::new(nx, nu, n);
    for k in 0..n {
        for r in 0..nx {
            for c in 0..nx {
                p.a_mut(k)[r + c * nx] = f64::from(u8::from(r == c)) + 0.2 * rng.uniform();
            }
            for c in 0..nu {
                p.b_mut(k)[r + c * nx] = rng.uniform();
            }
            p.e[k * nx + r] = 0.1 * rng.uniform();
        }
        let m = DMatrix::from_fn(nu, nu, |_, _| rng.uniform());
        let rk = &m * m.transpose() + DMatrix::identity(nu, nu) * 0.1;
        p.r[k * nu * nu..(k + 1) * nu * nu].copy_from_slice(rk.as_slice());
        for i in 0..nu {
            p.rv[k * nu + i] = rng.uniform();
        }
    }
    for k in 1..=n {
        let m = DMatrix::from_fn(nx, nx, |_, _| rng.uniform());
        let qk = &m * m.transpose();
        p.q[k * nx * nx..(k + 1) * nx * nx].copy_from_slice(qk.as_slice());
        for i in 0..nx {
            p.qv[k * nx + i] = 2.0 * rng.uniform();
        }
    }
    for i in 0..nx {
        p.x0[i] = 2.0 * rng.uniform();
    }
    p
}

/// The objective at inputs `u` by simulating the model (independent of the recursion).
fn simulate(p: &BoxLq, u: &[f64]) -> f64 {
    let (nx, nu, n) = p.dims();
    let a = |k: usize| DMatrix::from_column_slice(nx, nx, p.a(k));
    let b = |k: usize| DMatrix::from_column_slice(nx, nu, p.b(k));
    let mut x = DVector::from_column_slice(&p.x0);
    let mut j = 0.0;
    for k in 0..n {
        let uk = DVector::from_column_slice(&u[k * nu..(k + 1) * nu]);
        let rk = DMatrix::from_column_slice(nu, nu, &p.r[k * nu * nu..(k + 1) * nu * nu]);
        j += 0.5 * uk.dot(&(&rk * &uk))
            + DVector::from_column_slice(&p.rv[k * nu..(k + 1) * nu]).dot(&uk);
        x = a(k) * &x + b(k) * &uk + DVector::from_column_slice(&p.e[k * nx..(k + 1) * nx]);
        let qk = DMatrix::from_column_slice(nx, nx, &p.q[(k + 1) * nx * nx..(k + 2) * nx * nx]);
        let qv = DVector::from_column_slice(&p.qv[(k + 1) * nx..(k + 2) * nx]);
        j += 0.5 * x.dot(&(&qk * &x)) + qv.dot(&x);
    }
    j
}

/// The box QP in the moves, from second differences of [`simulate`].
fn condensed(p: &BoxLq) -> DenseQp {
    let nv = p.u().len();
    let j0 = simulate(p, &vec![0.0; nv]);
    let unit = |i: usize, j: usize| {
        let mut u = vec![0.0; nv];
        u[i] += 1.0;
        u[j] += 1.0;
        simulate(p, &u)
    };
    let single: Vec<f64> = (0..nv)
        .map(|i| {
            let mut u = vec![0.0; nv];
            u[i] = 1.0;
            simulate(p, &u)
        })
        .collect();
    let mut qp = DenseQp::zeros(nv, nv);
    for i in 0..nv {
        for j in 0..nv {
            qp.h[(i, j)] = if i == j {
                let mut u = vec![0.0; nv];
                u[i] = 2.0;
                simulate(p, &u) - 2.0 * single[i] + j0
            } else {
                unit(i, j) - single[i] - single[j] + j0
            };
        }
    }
    for (i, ji) in single.iter().enumerate() {
        // J(e_i) - J(0) = h_ii / 2 + c_i.
        qp.c[i] = ji - j0 - 0.5 * qp.h[(i, i)];
        qp.g[(i, i)] = 1.0;
        qp.lo[i] = p.lo[i];
        qp.hi[i] = p.hi[i];
    }
    qp
}

fn with_bounds(p: &mut BoxLq, rng: &mut Rng, width: f64) {
    for i in 0..p.lo.len() {
        let mid = 0.3 * rng.uniform();
        p.lo[i] = mid - width * (0.5 + 0.5 * rng.uniform().abs());
        p.hi[i] = mid + width * (0.5 + 0.5 * rng.uniform().abs());
    }
}

#[test]
fn unconstrained_minimiser_zeroes_the_condensed_gradient() {
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    for (nx, nu, n) in [(3, 2, 5), (3, 2, 10), (4, 1, 15), (2, 3, 7)] {
        let mut p = random(nx, nu, n, &mut rng);
        assert_eq!(p.solve(50), Ok(1));
        let qp = condensed(&p);
        let u = DVector::from_column_slice(p.u());
        let g = &qp.h * &u + &qp.c;
        let scale = 1.0 + qp.c.amax();
        assert!(
            g.amax() <= 1e-9 * scale,
            "({nx}, {nu}, {n}): |Hu + c| = {:e}",
            g.amax()
        );
        assert!(DVector::from_column_slice(p.gradient()).amax() <= 1e-9 * scale);
        let j = simulate(&p, p.u());
        assert!((p.objective() - j).abs() <= 1e-9 * (1.0 + j.abs()));
    }
}

#[test]
fn bounded_problems_match_the_dense_active_set() {
    let mut rng = Rng(0x2545_f491_4f6c_dd1d);
    let mut active_total = 0;
    for case in 0..60 {
        let (nx, nu, n) = [(3, 2, 5), (3, 2, 10), (3, 2, 15), (4, 1, 30)][case % 4];
        let mut p = random(nx, nu, n, &mut rng);
        with_bounds(&mut p, &mut rng, 0.3 + 0.05 * (case % 7) as f64);
        let qp = condensed(&p);
        let mut aset = ActiveSet::new(&qp.h).expect("positive definite");
        let dense = solve_dense(&mut aset, &qp, 500).expect("dense active set");
        p.solve(500).unwrap_or_else(|e| panic!("case {case}: {e}"));
        let scale = 1.0 + DVector::from_column_slice(&dense.x).amax();
        for (i, (r, d)) in p.u().iter().zip(&dense.x).enumerate() {
            assert!(
                (r - d).abs() <= 1e-8 * scale,
                "case {case} u[{i}]: {r} vs {d}"
            );
        }
        // Same active sides (the dense multipliers of the bound rows, beyond round-off).
        let zmax = dense.z.iter().fold(0.0_f64, |m, z| m.max(z.abs()));
        for (i, &s) in p.sides().iter().enumerate() {
            let z = dense.z[i];
            if z.abs() > 1e-7 * (1.0 + zmax) {
                assert_eq!(f64::from(s), z.signum(), "case {case} side {i}: z = {z}");
                active_total += 1;
            } else if s != 0 {
                // Fixed with a zero multiplier: a weakly active bound the dense solution meets.
                let b = if s < 0 { p.lo[i] } else { p.hi[i] };
                assert!(
                    (dense.x[i] - b).abs() <= 1e-8 * scale,
                    "case {case} side {i}"
                );
            }
        }
        // KKT: multipliers of fixed inputs non-negative.
        for (i, &s) in p.sides().iter().enumerate() {
            assert!(
                f64::from(s) * p.gradient()[i] <= 1e-9 * (1.0 + zmax),
                "case {case}"
            );
        }
    }
    assert!(
        active_total > 100,
        "the bounds were active: {active_total} sides"
    );
}

#[test]
fn warm_start_from_the_shifted_solution_gives_the_same_optimum() {
    let mut rng = Rng(0x0123_4567_89ab_cdef);
    let mut p = random(3, 2, 10, &mut rng);
    with_bounds(&mut p, &mut rng, 0.3);
    p.solve(200).unwrap();
    let cold: Vec<f64> = p.u().to_vec();
    // A wrong guess: every input fixed at its upper bound.
    p.side.fill(1);
    let iterations = p.solve(200).unwrap();
    for (a, b) in p.u().iter().zip(&cold) {
        assert!((a - b).abs() <= 1e-10 * (1.0 + b.abs()));
    }
    assert!(iterations > 1);
    // From its own solution it needs one recursion.
    assert_eq!(p.solve(200), Ok(1));
    p.shift();
    assert!(p.solve(200).is_ok());
}

#[test]
fn crossed_nan_and_indefinite_problems_are_refused() {
    let mut rng = Rng(7);
    let mut p = random(3, 2, 5, &mut rng);
    p.lo[7] = 1.0;
    p.hi[7] = 0.5;
    assert_eq!(
        p.solve(50),
        Err(BoxLqError::Infeasible {
            stage: 3,
            input: 1,
            lo: 1.0,
            hi: 0.5
        })
    );
    p.hi[7] = f64::NAN;
    assert!(matches!(p.solve(50), Err(BoxLqError::Infeasible { .. })));
    p.hi[7] = 2.0;
    p.x0[1] = f64::NAN;
    assert_eq!(p.solve(50), Err(BoxLqError::NonFinite("x0")));
    p.x0[1] = 0.0;
    // Zero input weight on a stage whose input the horizon's cost does not see.
    let mut q = random(2, 1, 3, &mut rng);
    q.r.fill(0.0);
    q.q.fill(0.0);
    assert_eq!(q.solve(50), Err(BoxLqError::NotPositiveDefinite(2)));
    assert_eq!(p.solve(0), Err(BoxLqError::MaxIterations(0)));
    assert_eq!(BoxLq::new(2, 0, 4).solve(50), Err(BoxLqError::Empty(2, 0)));
    assert_eq!(BoxLq::new(0, 1, 4).solve(50), Err(BoxLqError::Empty(0, 1)));
}

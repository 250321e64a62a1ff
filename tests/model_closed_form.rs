//! The model against closed-form equations of small robots: the cart-pendulum, a planar double
//! pendulum (with a fixed body merged into link 2) and the damped simple pendulum.

mod model_util;

use model_util::*;
use mpc_controllers::model::{Dynamics, RigidBody};
use mpc_testbed::model::{RigidBodyModel, RootJoint};
use nalgebra::{DMatrix, DVector, Matrix2, Vector2};

const G: f64 = 9.81;

fn check(
    name: &str,
    rb: &RigidBodyModel,
    q: &DVector<f64>,
    v: &DVector<f64>,
    tau: &DVector<f64>,
    m: Matrix2<f64>,
    h: Vector2<f64>,
) {
    let mm = rb.mass_matrix(q).unwrap();
    let hh = rb.bias(q, v).unwrap();
    let qdd = rb.forward_dynamics(q, v, tau).unwrap();
    let expected_qdd = m.try_inverse().unwrap() * (Vector2::new(tau[0], tau[1]) - h);
    let m_err = max_abs_diff(&mm, &DMatrix::from_fn(2, 2, |r, c| m[(r, c)]));
    let h_err = max_abs_diff_v(&hh, &DVector::from_column_slice(h.as_slice()));
    let a_err = max_abs_diff_v(&qdd, &DVector::from_column_slice(expected_qdd.as_slice()));
    assert!(
        m_err < 1e-10 && h_err < 1e-10 && a_err < 1e-10,
        "{name}: q {q:?} v {v:?}: M err {m_err:e}, h err {h_err:e}, qdd err {a_err:e}"
    );
}

#[test]
fn cart_pendulum_matches_closed_form() {
    let rb = RigidBodyModel::new(model("cart_pendulum.urdf", RootJoint::Fixed));
    assert_eq!(rb.state_names(), ["cart.q", "pole.q", "cart.v", "pole.v"]);
    let (mc, mp, l, ip) = (0.7, 0.4, 0.4, 1e-5);
    let mut rng = Lcg::new(1);
    for _ in 0..20 {
        let q = DVector::from_vec(vec![rng.uniform(-2.0, 2.0), rng.uniform(-3.0, 3.0)]);
        let v = rng.vector(2, 3.0);
        let tau = rng.vector(2, 5.0);
        let th = q[1];
        let m = Matrix2::new(
            mc + mp,
            mp * l * th.cos(),
            mp * l * th.cos(),
            mp * l * l + ip,
        );
        let h = Vector2::new(-mp * l * th.sin() * v[1] * v[1], -mp * G * l * th.sin());
        check("cart-pendulum", &rb, &q, &v, &tau, m, h);
        // the pole is passive (no effort limit): u drives the cart only; no damping in this URDF
        assert_eq!(rb.nu(), 1);
        let x = DVector::from_iterator(4, q.iter().chain(v.iter()).copied());
        let xd = rb.f(&x, &tau.rows(0, 1).into_owned()).unwrap();
        let qdd = rb
            .forward_dynamics(&q, &v, &DVector::from_vec(vec![tau[0], 0.0]))
            .unwrap();
        assert!((xd.rows(2, 2) - &qdd).abs().max() < 1e-12);
        assert!((xd.rows(0, 2) - &v).abs().max() < 1e-15);
    }
}

#[test]
fn double_pendulum_matches_closed_form() {
    let rb = RigidBodyModel::new(
        mpc_testbed::model::Model::new(&double_pendulum(), RootJoint::Fixed).unwrap(),
    );
    let (m1, c1, i1, l1) = (1.3, 0.35, 0.02, 0.8);
    // link 2 = 0.4 kg at 0.2 m (Iyy 0.004) merged with 0.3 kg at 0.4333 m (Iyy 0.001)
    let (m2, c2) = (0.7, 0.3);
    let i2 = 0.004 + 0.4 * 0.1f64.powi(2) + 0.001 + 0.3 * (0.4333333333333333f64 - 0.3).powi(2);
    let mut rng = Lcg::new(2);
    for _ in 0..20 {
        let q = rng.vector(2, 3.0);
        let v = rng.vector(2, 3.0);
        let tau = rng.vector(2, 5.0);
        let (t1, t2) = (q[0], q[1]);
        let m11 = m1 * c1 * c1 + i1 + m2 * (l1 * l1 + c2 * c2 + 2.0 * l1 * c2 * t2.cos()) + i2;
        let m12 = m2 * (c2 * c2 + l1 * c2 * t2.cos()) + i2;
        let m22 = m2 * c2 * c2 + i2;
        let k = m2 * l1 * c2 * t2.sin();
        let h1 = -k * (2.0 * v[0] * v[1] + v[1] * v[1])
            + (m1 * c1 + m2 * l1) * G * t1.sin()
            + m2 * c2 * G * (t1 + t2).sin();
        let h2 = k * v[0] * v[0] + m2 * c2 * G * (t1 + t2).sin();
        check(
            "double pendulum",
            &rb,
            &q,
            &v,
            &tau,
            Matrix2::new(m11, m12, m12, m22),
            Vector2::new(h1, h2),
        );
    }
}

#[test]
fn simple_pendulum_with_damping() {
    let rb = RigidBodyModel::new(model("pendulum.urdf", RootJoint::Fixed));
    assert_eq!(rb.state_names(), ["pendulum.q", "pendulum.v"]);
    assert_eq!(rb.damping().as_slice(), &[0.3]);
    let (m, l, i, b) = (1.0, 1.0, 1e-5, 0.3);
    let j = m * l * l + i;
    let mut rng = Lcg::new(3);
    for _ in 0..20 {
        let x = DVector::from_vec(vec![rng.uniform(-3.0, 3.0), rng.uniform(-4.0, 4.0)]);
        let u = DVector::from_vec(vec![rng.uniform(-10.0, 10.0)]);
        let xd = rb.f(&x, &u).unwrap();
        let expected = (u[0] - b * x[1] - m * G * l * x[0].sin()) / j;
        assert!((xd[0] - x[1]).abs() < 1e-15);
        assert!(
            (xd[1] - expected).abs() < 1e-10,
            "pendulum qdd {} vs {expected}",
            xd[1]
        );
    }
    // linearization at the bottom: A = [[0, 1], [-mgl/J, -b/J]], B = [0, 1/J]
    let lin = rb
        .linearize(&DVector::zeros(2), &DVector::zeros(1), None)
        .unwrap();
    let a = DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -m * G * l / j, -b / j]);
    assert!(max_abs_diff(&lin.a, &a) < 1e-10, "A = {}", lin.a);
    assert!((lin.b[(0, 0)]).abs() < 1e-15 && (lin.b[(1, 0)] - 1.0 / j).abs() < 1e-10);
    assert_eq!(lin.c, DMatrix::identity(2, 2));
    // the damped free swing loses energy: E(4 s) < E(0) under the model's own RK4
    let energy = |x: &DVector<f64>| 0.5 * j * x[1] * x[1] - m * G * l * x[0].cos();
    let mut x = DVector::from_vec(vec![1.0, 0.0]);
    let e0 = energy(&x);
    let mut last = e0;
    for _ in 0..400 {
        x = rb.step(&x, &DVector::zeros(1), 0.01).unwrap();
        let e = energy(&x);
        assert!(e <= last + 1e-9, "energy rose from {last} to {e}");
        last = e;
    }
    assert!(last < e0 - 1.0, "damping removed {} J", e0 - last);
}

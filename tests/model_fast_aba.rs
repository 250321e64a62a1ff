//! The specialised ABA (1-DOF rank-1 updates, the floating root's direct 6x6 solve) and the
//! origin-form CRBA against independent references: the CRBA/RNEA solve `M^-1 (tau - h)` on
//! random states of every asset robot and root joint (external wrenches and unnormalised
//! quaternions included), the dual-number ABA's derivative against central differences, and the
//! blockwise spatial-inertia transform against the explicit `Xf I Xf^T`.

mod model_util;

use model_util::*;
use mpc_testbed::model::spatial::{Force, Inertia, Se3};
use mpc_testbed::model::*;
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Rotation3, Vector3};
use num_dual::Dual64;

/// `M^-1 (tau - RNEA(q, v, 0, fext))` by CRBA and RNEA.
fn reference_qdd(
    model: &Model,
    data: &mut Data<f64>,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
    fext: Option<&[Force<f64>]>,
) -> DVector<f64> {
    let nv = model.nv;
    let mut m = DMatrix::zeros(nv, nv);
    crba(model, data, q, &mut m).unwrap();
    let mut h = vec![0.0; nv];
    rnea(model, data, q, v, &vec![0.0; nv], fext, &mut h).unwrap();
    let rhs = DVector::from_column_slice(tau) - DVector::from_vec(h);
    m.cholesky().expect("M is SPD").solve(&rhs)
}

#[test]
fn aba_equals_the_crba_solve_on_random_states() {
    let mut rng = Lcg::new(31);
    for (name, model) in all_models() {
        let mut data = Data::<f64>::new(&model);
        let (nv, nb) = (model.nv, model.bodies.len());
        for trial in 0..20 {
            let mut q = random_q(&model, &mut rng);
            if model.root == RootJoint::Floating && trial % 2 == 1 {
                // the rotation is that of the normalised quaternion
                for i in 3..7 {
                    q[i] *= 1.7;
                }
            }
            let v = rng.vector(nv, 3.0);
            let tau = rng.vector(nv, 10.0);
            let fext: Vec<Force<f64>> = (0..nb)
                .map(|_| {
                    let x = rng.vector(6, 2.0);
                    Force::new(
                        Vector3::new(x[0], x[1], x[2]),
                        Vector3::new(x[3], x[4], x[5]),
                    )
                })
                .collect();
            let fe = if trial % 3 == 0 {
                None
            } else {
                Some(&fext[..])
            };
            let mut qdd = vec![0.0; nv];
            aba(
                &model,
                &mut data,
                q.as_slice(),
                v.as_slice(),
                tau.as_slice(),
                fe,
                &mut qdd,
            )
            .unwrap();
            let want = reference_qdd(
                &model,
                &mut data,
                q.as_slice(),
                v.as_slice(),
                tau.as_slice(),
                fe,
            );
            let err = max_abs_diff_v(&DVector::from_vec(qdd), &want);
            let scale = 1.0 + want.abs().max();
            assert!(
                err < 1e-9 * scale,
                "{name} trial {trial}: |ABA - M^-1(tau - h)| = {err:e}"
            );
        }
    }
}

#[test]
fn dual_aba_derivative_matches_central_differences() {
    let mut rng = Lcg::new(32);
    for (name, model) in all_models() {
        let nv = model.nv;
        let mut data = Data::<f64>::new(&model);
        let mut ddata = Data::<Dual64>::new(&model);
        let q = random_q(&model, &mut rng);
        let v = rng.vector(nv, 2.0);
        let tau = rng.vector(nv, 5.0);
        let dq = rng.vector(model.nq, 1.0);
        let dv = rng.vector(nv, 1.0);
        let qd: Vec<Dual64> = (0..model.nq).map(|i| Dual64::new(q[i], dq[i])).collect();
        let vd: Vec<Dual64> = (0..nv).map(|i| Dual64::new(v[i], dv[i])).collect();
        let td: Vec<Dual64> = tau.iter().map(|&t| Dual64::from_re(t)).collect();
        let mut out = vec![Dual64::from_re(0.0); nv];
        aba(&model, &mut ddata, &qd, &vd, &td, None, &mut out).unwrap();
        let h = 1e-6;
        let mut plus = vec![0.0; nv];
        let mut minus = vec![0.0; nv];
        let (qp, vp) = (&q + &dq * h, &v + &dv * h);
        let (qm, vm) = (&q - &dq * h, &v - &dv * h);
        aba(
            &model,
            &mut data,
            qp.as_slice(),
            vp.as_slice(),
            tau.as_slice(),
            None,
            &mut plus,
        )
        .unwrap();
        aba(
            &model,
            &mut data,
            qm.as_slice(),
            vm.as_slice(),
            tau.as_slice(),
            None,
            &mut minus,
        )
        .unwrap();
        let mut value = vec![0.0; nv];
        aba(
            &model,
            &mut data,
            q.as_slice(),
            v.as_slice(),
            tau.as_slice(),
            None,
            &mut value,
        )
        .unwrap();
        for r in 0..nv {
            assert!(
                (out[r].re - value[r]).abs() < 1e-12,
                "{name}: dual ABA value differs"
            );
            let fd = (plus[r] - minus[r]) / (2.0 * h);
            let err = (out[r].eps - fd).abs();
            assert!(
                err < 1e-5 * (1.0 + fd.abs()),
                "{name}: d qdd[{r}] dual {} vs fd {fd}",
                out[r].eps
            );
        }
    }
}

/// The force transform `Xf = [[R, [t] R], [0, R]]` of a pose, as a 6x6 matrix.
fn force_matrix(x: &Se3<f64>) -> Matrix6<f64> {
    let t = Matrix3::new(
        0.0, -x.trans.z, x.trans.y, x.trans.z, 0.0, -x.trans.x, -x.trans.y, x.trans.x, 0.0,
    );
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&x.rot);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(&(t * x.rot));
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(&x.rot);
    m
}

#[test]
fn blockwise_inertia_transform_equals_the_explicit_product() {
    let mut rng = Lcg::new(33);
    for _ in 0..20 {
        let axis = rng.vector(3, 1.0);
        let rot = *Rotation3::from_scaled_axis(Vector3::new(axis[0], axis[1], axis[2])).matrix();
        let t = rng.vector(3, 2.0);
        let x = Se3::new(rot, Vector3::new(t[0], t[1], t[2]));
        // a symmetric (articulated-like) inertia: a rigid body plus a random symmetric term
        let c = rng.vector(3, 0.5);
        let body = Inertia {
            mass: 2.0,
            com: Vector3::new(c[0], c[1], c[2]),
            i_com: Matrix3::from_diagonal(&Vector3::new(0.3, 0.4, 0.5)),
        };
        let g = DMatrix::from_fn(6, 6, |_, _| rng.uniform(-0.2, 0.2));
        let sym = Matrix6::from_fn(|r, c| g[(r, c)] + g[(c, r)]);
        let i = body.matrix() + sym;
        let xf = force_matrix(&x);
        let want = xf * i * xf.transpose();
        let got = x.act_inertia6(&i);
        assert!(
            (got - want).abs().max() < 1e-12,
            "act_inertia6 differs by {:e}",
            (got - want).abs().max()
        );
    }
}

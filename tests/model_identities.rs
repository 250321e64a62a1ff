//! Identities every rigid-body model must satisfy, on every asset robot and root joint:
//! M symmetric positive definite, RNEA(q, v, ABA(q, v, tau)) = tau, CRBA = unit-acceleration RNEA
//! columns, bias = RNEA at zero acceleration, dual-number derivatives = central finite differences.

mod model_util;

use model_util::*;
use mpc_testbed::model::*;
use nalgebra::{DMatrix, DVector};

#[test]
fn mass_matrix_is_spd_and_equals_rnea_columns() {
    let mut rng = Lcg::new(10);
    for (name, model) in all_models() {
        let mut data = Data::<f64>::new(&model);
        let nv = model.nv;
        for _ in 0..10 {
            let q = random_q(&model, &mut rng);
            let v = rng.vector(nv, 2.0);
            let mut m = DMatrix::zeros(nv, nv);
            crba(&model, &mut data, q.as_slice(), &mut m).unwrap();
            assert!(
                max_abs_diff(&m, &m.transpose()) < 1e-12,
                "{name}: M not symmetric"
            );
            let eig = m.clone().symmetric_eigen().eigenvalues.min();
            assert!(
                eig > 0.0,
                "{name}: M not positive definite (min eigenvalue {eig})"
            );
            // RNEA(q, v, e_k) - RNEA(q, v, 0) is the k-th column of M
            let mut h = vec![0.0; nv];
            bias(&model, &mut data, q.as_slice(), v.as_slice(), &mut h).unwrap();
            let mut tau = vec![0.0; nv];
            for k in 0..nv {
                let mut a = vec![0.0; nv];
                a[k] = 1.0;
                rnea(
                    &model,
                    &mut data,
                    q.as_slice(),
                    v.as_slice(),
                    &a,
                    None,
                    &mut tau,
                )
                .unwrap();
                for r in 0..nv {
                    let err = (tau[r] - h[r] - m[(r, k)]).abs();
                    assert!(
                        err < 1e-10,
                        "{name}: M[{r},{k}] = {} but RNEA gives {}",
                        m[(r, k)],
                        tau[r] - h[r]
                    );
                }
            }
        }
    }
}

#[test]
fn rnea_inverts_aba() {
    let mut rng = Lcg::new(11);
    let mut worst: f64 = 0.0;
    for (name, model) in all_models() {
        let mut data = Data::<f64>::new(&model);
        let nv = model.nv;
        for _ in 0..20 {
            let q = random_q(&model, &mut rng);
            let v = rng.vector(nv, 3.0);
            let tau = rng.vector(nv, 10.0);
            let mut qdd = vec![0.0; nv];
            aba(
                &model,
                &mut data,
                q.as_slice(),
                v.as_slice(),
                tau.as_slice(),
                None,
                &mut qdd,
            )
            .unwrap();
            let mut back = vec![0.0; nv];
            rnea(
                &model,
                &mut data,
                q.as_slice(),
                v.as_slice(),
                &qdd,
                None,
                &mut back,
            )
            .unwrap();
            let err = (DVector::from_vec(back) - &tau).abs().max();
            worst = worst.max(err);
            assert!(err < 1e-9, "{name}: RNEA(ABA(tau)) - tau = {err:e}");
        }
    }
    println!("worst |RNEA(q, v, ABA(q, v, tau)) - tau| = {worst:e}");
}

#[test]
fn external_wrenches_enter_rnea_and_aba_consistently() {
    let mut rng = Lcg::new(12);
    for (name, model) in all_models() {
        let mut data = Data::<f64>::new(&model);
        let nv = model.nv;
        let nb = model.bodies.len();
        let q = random_q(&model, &mut rng);
        let v = rng.vector(nv, 1.0);
        let tau = rng.vector(nv, 5.0);
        let fext: Vec<spatial::Force<f64>> = (0..nb)
            .map(|_| {
                spatial::Force::from_vector(&nalgebra::Vector6::from_fn(|_, _| {
                    rng.uniform(-2.0, 2.0)
                }))
            })
            .collect();
        let mut qdd = vec![0.0; nv];
        aba(
            &model,
            &mut data,
            q.as_slice(),
            v.as_slice(),
            tau.as_slice(),
            Some(&fext),
            &mut qdd,
        )
        .unwrap();
        let mut back = vec![0.0; nv];
        rnea(
            &model,
            &mut data,
            q.as_slice(),
            v.as_slice(),
            &qdd,
            Some(&fext),
            &mut back,
        )
        .unwrap();
        let err = (DVector::from_vec(back) - &tau).abs().max();
        assert!(
            err < 1e-9,
            "{name}: with external wrenches RNEA(ABA) - tau = {err:e}"
        );
    }
}

/// The central-difference step of the state Jacobians: the round-off (eps |f| / h) and the
/// truncation (h^2) are both near their smallest for every asset robot.
const H: f64 = 1e-5;

/// Max over entries of |a - b| / (1 + |b| + 1e-3 max |b|): relative where entries are of one
/// size, and no finer than central differences resolve next to much larger entries.
fn fd_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    let big = b.amax();
    a.zip_map(b, |x, y| (x - y).abs() / (1.0 + y.abs() + 1e-3 * big))
        .max()
}

#[test]
fn dual_derivatives_match_central_differences() {
    let mut rng = Lcg::new(13);
    let mut worst: f64 = 0.0;
    for (name, model) in all_models() {
        let nx = model.nq + model.nv;
        let nu = model.nu;
        let settings = StepSettings {
            integrator: Integrator::Rk4,
            substeps: 2,
        };
        for _ in 0..3 {
            let q = random_q(&model, &mut rng);
            let v = rng.vector(model.nv, 2.0);
            let x: Vec<f64> = q.iter().chain(v.iter()).copied().collect();
            let u: Vec<f64> = rng.vector(nu, 3.0).iter().copied().collect();
            let z: Vec<f64> = x.iter().chain(&u).copied().collect();

            let StateJacobians { value: f0, a, b } =
                continuous_jacobians(&model, &mut JacobianWork::new(&model), &x, &u).unwrap();
            let mut work = StateWork::<f64>::new(&model);
            let fd = finite_difference_jacobian(&z, nx, H, |z, out| {
                state_derivative(&model, &mut work, &z[..nx], &z[nx..], out)
            })
            .unwrap();
            let mut f_ref = vec![0.0; nx];
            state_derivative(&model, &mut work, &x, &u, &mut f_ref).unwrap();
            assert!(
                (f0 - DVector::from_vec(f_ref)).abs().max() < 1e-12,
                "{name}: dual value differs from f64"
            );
            // Central differences carry a round-off of about eps |f| / h in every entry: the
            // light wrists of the UR5-like arm (1e-4 kg m^2) make |f| large (1e4), so the error
            // is measured against the largest entry as well as each entry's own size.
            let e = fd_err(&a, &fd.columns(0, nx).into_owned())
                .max(fd_err(&b, &fd.columns(nx, nu).into_owned()));
            worst = worst.max(e);
            assert!(
                e < 1e-6,
                "{name}: continuous A/B differ from finite differences by {e:e}"
            );

            let dt = 0.02;
            let StateJacobians { a: ad, b: bd, .. } =
                step_jacobians(&model, &mut JacobianWork::new(&model), &x, &u, dt, settings)
                    .unwrap();
            let fd = finite_difference_jacobian(&z, nx, H, |z, out| {
                discrete_step(&model, &mut work, &z[..nx], &z[nx..], dt, settings, out)
            })
            .unwrap();
            let e = fd_err(&ad, &fd.columns(0, nx).into_owned())
                .max(fd_err(&bd, &fd.columns(nx, nu).into_owned()));
            worst = worst.max(e);
            assert!(
                e < 1e-6,
                "{name}: discrete A/B differ from finite differences by {e:e}"
            );

            // outputs: every frame's position and velocity
            let names: Vec<String> = model
                .frames
                .iter()
                .flat_map(|f| ["x", "y", "z", "vx", "vy", "vz"].map(|s| format!("{}.{s}", f.name)))
                .collect();
            let rb = RigidBodyModel::new(model.clone())
                .with_outputs(&names)
                .unwrap();
            let (_, c) = output_jacobian(&model, &x, rb.outputs()).unwrap();
            let mut data = Data::<f64>::new(&model);
            let fd = finite_difference_jacobian(&x, names.len(), 1e-6, |x, out| {
                outputs(&model, &mut data, x, rb.outputs(), out)
            })
            .unwrap();
            let e = rel_err(&c, &fd);
            worst = worst.max(e);
            assert!(
                e < 1e-6,
                "{name}: C differs from finite differences by {e:e}"
            );

            // State outputs (their f64 path) against the same rows among frame outputs (the
            // dual-number path): unit rows and y = x either way.
            let states: Vec<String> = model
                .q_names
                .iter()
                .chain(&model.v_names)
                .cloned()
                .collect();
            let mixed: Vec<String> = states.iter().chain(&names[..1]).cloned().collect();
            let only = RigidBodyModel::new(model.clone())
                .with_outputs(&states)
                .unwrap();
            let both = RigidBodyModel::new(model.clone())
                .with_outputs(&mixed)
                .unwrap();
            let (y_s, c_s) = output_jacobian(&model, &x, only.outputs()).unwrap();
            let (y_m, c_m) = output_jacobian(&model, &x, both.outputs()).unwrap();
            assert_eq!(c_s, c_m.rows(0, states.len()).into_owned(), "{name}");
            assert_eq!(y_s, y_m.rows(0, states.len()).into_owned(), "{name}");
            assert_eq!(y_s.as_slice(), &x[..], "{name}");
            assert_eq!(c_s, DMatrix::<f64>::identity(nx, nx), "{name}");
        }
    }
    println!(
        "worst relative difference dual vs central differences (h = 1e-5, 1e-6 for C): {worst:e}"
    );
}

#[test]
fn wrong_lengths_are_errors() {
    let model = model("planar_satellite.urdf", RootJoint::Floating);
    let mut data = Data::<f64>::new(&model);
    let mut tau = vec![0.0; model.nv];
    let err = rnea(
        &model, &mut data, &[0.0; 3], &[0.0; 8], &[0.0; 8], None, &mut tau,
    )
    .unwrap_err();
    assert_eq!(
        err,
        ModelError::Dimension {
            what: "q".into(),
            expected: 9,
            got: 3
        }
    );
    let mut qdd = vec![0.0; 8];
    assert!(matches!(
        aba(&model, &mut data, &[0.0; 9], &[0.0; 7], &[0.0; 8], None, &mut qdd),
        Err(ModelError::Dimension { .. })
    ));
    let rb = RigidBodyModel::new(model.clone());
    assert!(rb.try_f(&[0.0; 3], &[0.0; 2]).is_err());
    assert!(rb.try_step(&[0.0; 17], &[0.0; 3], 0.1).is_err());
    assert!(rb.try_linearize(&[0.0; 16], &[0.0; 2], None).is_err());
    assert!(matches!(
        rb.try_frame_position("nope", model.neutral().as_slice()),
        Err(ModelError::UnknownFrame { .. })
    ));
    let other = model.clone().with_gravity(nalgebra::Vector3::zeros());
    assert_eq!(
        rnea(&other, &mut data, &[0.0; 9], &[0.0; 8], &[0.0; 8], None, &mut tau),
        Err(ModelError::DataMismatch)
    );
    assert!(RigidBodyModel::new(model).with_outputs(&["tip.w"]).is_err());
}

#[test]
fn state_names_follow_the_plant_convention() {
    use mpc_controllers::model::Dynamics;
    let rb = RigidBodyModel::new(model("planar_satellite.urdf", RootJoint::Floating));
    assert_eq!(
        rb.state_names(),
        [
            "base.x", "base.y", "base.z", "base.qw", "base.qx", "base.qy", "base.qz", "joint1.q",
            "joint2.q", "base.vx", "base.vy", "base.vz", "base.wx", "base.wy", "base.wz",
            "joint1.v", "joint2.v"
        ]
    );
    let rb = RigidBodyModel::new(model("planar_satellite.urdf", RootJoint::Planar));
    assert_eq!(
        rb.state_names(),
        [
            "base.x", "base.y", "base.yaw", "joint1.q", "joint2.q", "base.vx", "base.vy",
            "base.wz", "joint1.v", "joint2.v"
        ]
    );
}

#[test]
fn floating_base_velocity_is_world_frame_at_the_base_origin() {
    // a base rotated and moving: the frame velocity of the base link equals v[0..6] as given
    let model = model("spatial_satellite.urdf", RootJoint::Floating);
    let rb = RigidBodyModel::new(model.clone());
    let mut rng = Lcg::new(14);
    let q = random_q(&model, &mut rng);
    let v = rng.vector(model.nv, 1.0);
    let (w, lin) = rb
        .try_frame_velocity("base", q.as_slice(), v.as_slice())
        .unwrap();
    assert!((lin - v.fixed_rows::<3>(0)).norm() < 1e-14);
    assert!((w - v.fixed_rows::<3>(3)).norm() < 1e-14);
    // and the frame Jacobian's base columns are the identity
    let j = rb.try_frame_jacobian("base", q.as_slice()).unwrap();
    let mut expect = DMatrix::zeros(6, 6);
    expect.fixed_view_mut::<3, 3>(0, 3).fill_with_identity();
    expect.fixed_view_mut::<3, 3>(3, 0).fill_with_identity();
    assert!(max_abs_diff(&j.columns(0, 6).into_owned(), &expect) < 1e-14);
}

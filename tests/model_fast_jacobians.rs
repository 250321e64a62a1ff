//! The fast exact Jacobians (implicit differentiation of the equations of motion with one inline
//! multi-direction dual pass of RNEA, RK4 tangent propagated through the stages) equal the
//! reference dual-number path through ABA and the whole integrator.

mod model_util;

use model_util::*;
use mpc_testbed::model::*;
use nalgebra::{DMatrix, Vector3};

/// Max over entries of |a - b| / (1 + |b|).
fn rel_err(a: &DMatrix<f64>, b: &DMatrix<f64>) -> f64 {
    assert_eq!(a.shape(), b.shape());
    a.zip_map(b, |x, y| (x - y).abs() / (1.0 + y.abs())).max()
}

fn models() -> Vec<(String, Model)> {
    let mut out = all_models();
    for root in [RootJoint::Floating, RootJoint::Planar] {
        out.push((
            format!("planar_satellite.urdf ({root:?}, no gravity)"),
            model("planar_satellite.urdf", root).with_gravity(Vector3::zeros()),
        ));
    }
    out
}

#[test]
fn fast_rnea_kernel_equals_rnea() {
    let mut rng = Lcg::new(5);
    for (name, model) in models() {
        let mut data = Data::<f64>::new(&model);
        for _ in 0..5 {
            let q = random_q(&model, &mut rng);
            let v = rng.vector(model.nv, 2.0);
            let a = rng.vector(model.nv, 3.0);
            let mut t_ref = vec![0.0; model.nv];
            rnea(
                &model,
                &mut data,
                q.as_slice(),
                v.as_slice(),
                a.as_slice(),
                None,
                &mut t_ref,
            )
            .unwrap();
            let mut t = vec![0.0; model.nv];
            rnea_fast_f64(&model, q.as_slice(), v.as_slice(), a.as_slice(), &mut t);
            for (x, y) in t.iter().zip(&t_ref) {
                assert!(
                    (x - y).abs() <= 1e-11 * (1.0 + y.abs()),
                    "{name}: {t:?} vs {t_ref:?}"
                );
            }
        }
    }
}

#[test]
fn fast_jacobians_equal_the_dual_number_path() {
    let mut rng = Lcg::new(29);
    let mut worst: f64 = 0.0;
    for (name, model) in models() {
        let nx = model.nq + model.nv;
        for trial in 0..6 {
            let mut q = random_q(&model, &mut rng);
            if model.root == RootJoint::Floating && trial % 2 == 1 {
                // a raw, non-unit quaternion: the normalisation is part of the function
                for i in 3..7 {
                    q[i] *= 1.3;
                }
            }
            let v = rng.vector(model.nv, 2.0);
            let x: Vec<f64> = q.iter().chain(v.iter()).copied().collect();
            let u: Vec<f64> = rng.vector(model.nu, 3.0).iter().copied().collect();

            let fast = continuous_jacobians(&model, &x, &u).unwrap();
            let slow = continuous_jacobians_dual(&model, &x, &u).unwrap();
            let e = rel_err(&fast.a, &slow.a).max(rel_err(&fast.b, &slow.b));
            worst = worst.max(e);
            assert!(e < 1e-9, "{name}: continuous A/B fast vs dual {e:e}");
            assert!((&fast.value - &slow.value).abs().max() < 1e-12, "{name}: f");

            for substeps in [1, 3] {
                let settings = StepSettings {
                    integrator: Integrator::Rk4,
                    substeps,
                };
                let dt = 0.02;
                let fast = step_jacobians(&model, &x, &u, dt, settings).unwrap();
                let slow = step_jacobians_dual(&model, &x, &u, dt, settings).unwrap();
                let e = rel_err(&fast.a, &slow.a).max(rel_err(&fast.b, &slow.b));
                worst = worst.max(e);
                assert!(
                    e < 1e-9,
                    "{name}: step A/B fast vs dual {e:e} (substeps {substeps})"
                );
                let mut work = StateWork::<f64>::new(&model);
                let mut xn = vec![0.0; nx];
                discrete_step(&model, &mut work, &x, &u, dt, settings, &mut xn).unwrap();
                assert_eq!(
                    fast.value.as_slice(),
                    &xn[..],
                    "{name}: value equals discrete_step"
                );
            }
        }
    }
    println!("worst relative difference fast vs dual-number path: {worst:e}");
}

#[test]
fn fast_path_keeps_dimension_errors() {
    let model = model("planar_satellite.urdf", RootJoint::Floating);
    let nx = model.nq + model.nv;
    let x = vec![0.0; nx + 1];
    assert!(matches!(
        step_jacobians(&model, &x, &[0.0; 2], 0.01, StepSettings::default()),
        Err(ModelError::Dimension { .. })
    ));
    assert!(matches!(
        continuous_jacobians(&model, &x[..nx], &[0.0; 3]),
        Err(ModelError::Dimension { .. })
    ));
}

/// Semi-implicit Euler has no fast path: its exact Jacobians (dual numbers through the
/// integrator) against central differences of `discrete_step`, on every asset and root.
#[test]
fn semi_implicit_euler_jacobians_match_central_differences() {
    let mut rng = Lcg::new(41);
    let mut worst: f64 = 0.0;
    for (name, model) in models() {
        let nx = model.nq + model.nv;
        for substeps in [1, 2] {
            let s = StepSettings {
                integrator: Integrator::SemiImplicitEuler,
                substeps,
            };
            let q = random_q(&model, &mut rng);
            let v = rng.vector(model.nv, 1.0);
            let x: Vec<f64> = q.iter().chain(v.iter()).copied().collect();
            let u: Vec<f64> = rng.vector(model.nu, 2.0).iter().copied().collect();
            let dt = 0.01;
            let exact = step_jacobians(&model, &x, &u, dt, s).unwrap();
            let z: Vec<f64> = x.iter().chain(&u).copied().collect();
            let mut work = StateWork::<f64>::new(&model);
            let fd = finite_difference_jacobian(&z, nx, 1e-6, |z, out| {
                discrete_step(&model, &mut work, &z[..nx], &z[nx..], dt, s, out)
            })
            .unwrap();
            let e = rel_err(&exact.a, &fd.columns(0, nx).into_owned())
                .max(rel_err(&exact.b, &fd.columns(nx, model.nu).into_owned()));
            worst = worst.max(e);
            assert!(
                e < 1e-7,
                "{name}: semi-implicit Euler A/B vs differences {e:e}"
            );
        }
    }
    // Measured 3.4e-10 (round-off and truncation of the differences at h = 1e-6).
    println!("semi-implicit Euler: worst relative difference to central differences {worst:e}");
}

//! The fast exact Jacobians (implicit differentiation of the equations of motion with the
//! analytical RNEA derivatives, RK4 tangent propagated through the stages) equal the reference
//! dual-number path through ABA and the whole integrator; their workspace belongs to one model.

mod model_util;

use model_util::*;
use mpc_controllers::model::Dynamics;
use mpc_testbed::model::*;
use nalgebra::{DVector, Vector3};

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
fn fast_jacobians_equal_the_dual_number_path() {
    let mut rng = Lcg::new(29);
    let mut worst: f64 = 0.0;
    for (name, model) in models() {
        let nx = model.nq + model.nv;
        let mut jw = JacobianWork::new(&model);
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

            let fast = continuous_jacobians(&model, &mut jw, &x, &u).unwrap();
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
                let fast = step_jacobians(&model, &mut jw, &x, &u, dt, settings).unwrap();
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
        step_jacobians(
            &model,
            &mut JacobianWork::new(&model),
            &x,
            &[0.0; 2],
            0.01,
            StepSettings::default()
        ),
        Err(ModelError::Dimension { .. })
    ));
    assert!(matches!(
        continuous_jacobians(&model, &mut JacobianWork::new(&model), &x[..nx], &[0.0; 3]),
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
            let exact =
                step_jacobians(&model, &mut JacobianWork::new(&model), &x, &u, dt, s).unwrap();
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

/// A workspace answers only the model it was built for: another model's (here the same robot
/// with another gravity, or another root) is refused, never silently used.
#[test]
fn jacobian_work_of_another_model_is_refused() {
    let floating = model("planar_satellite.urdf", RootJoint::Floating);
    let no_gravity = floating.clone().with_gravity(Vector3::zeros());
    let planar = model("planar_satellite.urdf", RootJoint::Planar);
    let x: Vec<f64> = floating
        .neutral()
        .iter()
        .chain(&vec![0.0; floating.nv])
        .copied()
        .collect();
    let u = [0.3, -0.2];
    for other in [&no_gravity, &planar] {
        let mut jw = JacobianWork::new(other);
        let s = StepSettings::default();
        assert!(matches!(
            step_jacobians(&floating, &mut jw, &x, &u, 0.01, s),
            Err(ModelError::DataMismatch)
        ));
        assert!(matches!(
            continuous_jacobians(&floating, &mut jw, &x, &u),
            Err(ModelError::DataMismatch)
        ));
    }
}

/// Each `RigidBodyModel` value owns its workspace: a clone, the original reused across states,
/// and copies used from several threads at once all give the Jacobians of a fresh workspace.
#[test]
fn model_values_own_their_workspace() {
    let mut rng = Lcg::new(13);
    let rb = RigidBodyModel::new(model("planar_satellite.urdf", RootJoint::Floating));
    let m = rb.model().clone();
    let points: Vec<(DVector<f64>, DVector<f64>)> = (0..4)
        .map(|_| {
            let q = random_q(&m, &mut rng);
            let v = rng.vector(m.nv, 1.0);
            let x = DVector::from_iterator(m.nq + m.nv, q.iter().chain(v.iter()).copied());
            (x, rng.vector(m.nu, 2.0))
        })
        .collect();
    let want: Vec<_> = points
        .iter()
        .map(|(x, u)| {
            let s = rb.step_settings();
            let mut jw = JacobianWork::new(&m);
            step_jacobians(&m, &mut jw, x.as_slice(), u.as_slice(), 0.02, s).unwrap()
        })
        .collect();
    let check = |model: &RigidBodyModel| {
        for ((x, u), w) in points.iter().zip(&want) {
            let lin = model.linearize_state(x, u, Some(0.02)).unwrap();
            assert_eq!(lin.a, w.a);
            assert_eq!(lin.b, w.b);
            assert_eq!(lin.f0, w.value);
        }
    };
    check(&rb);
    check(&rb.clone());
    std::thread::scope(|s| {
        for _ in 0..3 {
            s.spawn(|| check(&rb));
            let c = rb.clone();
            s.spawn(move || check(&c));
        }
    });
}

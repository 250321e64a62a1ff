//! Inverse dynamics on the model itself (plant = model): the computed-torque law on the
//! free-floating satellite tracks the square end-effector path of worlds/satellite_square.toml,
//! and its efforts produce, through the model's forward dynamics, the task acceleration asked for
//! (an independent check of the elimination of the unforced base).

use mpc_controllers::control::inverse_dynamics::{InverseDynamics, InverseDynamicsSettings};
use mpc_controllers::model::{Dynamics, RigidBody};
use mpc_controllers::{Controller, Interpolation, Observation, Preview, Profile, Signals};
use mpc_testbed::model::{Model, RigidBodyModel, RootJoint};
use mpc_testbed::robot::load_urdf;
use nalgebra::{DVector, Vector3};
use std::path::Path;

fn satellite() -> RigidBodyModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf");
    let robot = load_urdf(&path, &Default::default()).unwrap();
    RigidBodyModel::new(
        Model::new(&robot, RootJoint::Planar)
            .unwrap()
            .with_gravity(Vector3::zeros()),
    )
}

fn signals(period: f64) -> Signals {
    Signals {
        measured: vec![],
        reference: vec!["tip.x".into(), "tip.y".into()],
        actuated: vec!["joint1".into(), "joint2".into()],
        effort_limit: vec![100.0, 100.0],
        period,
    }
}

fn settings(kp: f64, kd: f64, damping: f64) -> InverseDynamicsSettings {
    InverseDynamicsSettings {
        frame: "tip".into(),
        axes: vec!["x".into(), "y".into()],
        kp: vec![kp],
        kd: vec![kd],
        damping,
    }
}

/// The initial state of worlds/satellite_square.toml: base at the origin, yaw pi/2, tip at the
/// first corner (0.4, 0.6).
fn start() -> DVector<f64> {
    let mut x = DVector::zeros(10);
    x[2] = std::f64::consts::FRAC_PI_2;
    x[3] = 0.15308166467496154;
    x[4] = -2.3258262819966067;
    x
}

#[test]
fn square_path_on_the_model_within_a_millimetre() {
    let model = satellite();
    let period = 0.01;
    let mut ctrl = InverseDynamics::new(
        &signals(period),
        &settings(400.0, 40.0, 1e-9),
        Box::new(satellite()),
    )
    .unwrap();
    let table = |values: &[f64]| Profile::Table {
        times: vec![0.0, 2.0, 4.0, 6.0, 8.0],
        values: values.to_vec(),
        interpolation: Interpolation::Smooth,
    };
    let (px, py) = (
        table(&[0.4, 0.6, 0.6, 0.4, 0.4]),
        table(&[0.6, 0.6, 0.8, 0.8, 0.6]),
    );
    let mut x = start();
    let tip0 = model
        .frame_position("tip", &x.rows(0, 5).into_owned())
        .unwrap();
    assert!((tip0.x - 0.4).abs() < 1e-12 && (tip0.y - 0.6).abs() < 1e-12);
    let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
    for k in 0..800 {
        let t = k as f64 * period;
        let preview = Preview {
            dt: period,
            values: (0..3)
                .map(|i| {
                    let s = t + i as f64 * period;
                    DVector::from_vec(vec![px.eval(s), py.eval(s)])
                })
                .collect(),
        };
        let obs = Observation {
            y: DVector::zeros(0),
            x: x.clone(),
        };
        let cmd = ctrl.step(t, &obs, &preview).unwrap();
        let q = x.rows(0, 5).into_owned();
        let tip = model.frame_position("tip", &q).unwrap();
        let e = ((tip.x - px.eval(t)).powi(2) + (tip.y - py.eval(t)).powi(2)).sqrt();
        worst = worst.max(e);
        sum += e;
        n += 1;
        x = model.step(&x, &cmd.u, period).unwrap();
    }
    let mean = sum / n as f64;
    println!("square on the model: mean {mean:.3e} m, max {worst:.3e} m");
    assert!(worst < 1e-3, "max tip error {worst}");
    let (p, _) = model
        .momentum(&x.rows(0, 5).into_owned(), &x.rows(5, 5).into_owned())
        .unwrap();
    // RK4 keeps the momentum only to its truncation error (momentum is not linear in the state).
    assert!(p.norm() < 1e-6, "the model's linear momentum moved: {p}");
}

#[test]
fn efforts_produce_the_task_acceleration() {
    // With zero gains and a reference with no velocity, the law asks for the reference's
    // acceleration only; from rest that is a_d = (p2 - 2 p1 + p0) / dt^2 of the preview.
    let model = satellite();
    let period = 0.01;
    let mut ctrl = InverseDynamics::new(
        &signals(period),
        &settings(0.0, 0.0, 0.0),
        Box::new(satellite()),
    )
    .unwrap();
    let mut x = start();
    x[8] = 0.3; // joint rates so that Coriolis and base coupling terms are not zero
    x[9] = -0.2;
    x[7] = -0.05;
    let q = x.rows(0, 5).into_owned();
    let v = x.rows(5, 5).into_owned();
    let (_, vel) = model.frame_velocity("tip", &q, &v).unwrap();
    let a_ref = [0.7, -0.4];
    let p0 = model.frame_position("tip", &q).unwrap();
    // Positions on a parabola through the current point with the tip's velocity and a_ref.
    let at = |k: f64| {
        let s = k * period;
        DVector::from_vec(vec![
            p0.x + vel.x * s + 0.5 * a_ref[0] * s * s,
            p0.y + vel.y * s + 0.5 * a_ref[1] * s * s,
        ])
    };
    let preview = Preview {
        dt: period,
        values: vec![at(0.0), at(1.0), at(2.0)],
    };
    let cmd = ctrl
        .step(
            0.0,
            &Observation {
                y: DVector::zeros(0),
                x: x.clone(),
            },
            &preview,
        )
        .unwrap();
    // Forward dynamics with these efforts (and the model's damping, zero here) ...
    let tau = model.actuation() * &cmd.u;
    let a = model.forward_dynamics(&q, &v, &tau).unwrap();
    assert!(a[0].is_finite());
    // ... give the tip acceleration J a + J' v = a_ref (the base rows stayed unforced).
    let jac = model.frame_jacobian("tip", &q).unwrap();
    let (_, jdv) = model.frame_acceleration_bias("tip", &q, &v).unwrap();
    let acc = &jac * &a;
    for (i, axis) in [0usize, 1].iter().enumerate() {
        let got = acc[3 + axis] + jdv[*axis];
        assert!(
            (got - a_ref[i]).abs() < 1e-8,
            "axis {axis}: {got} vs {}",
            a_ref[i]
        );
    }
}

//! The free-floating planar satellite with a two-link arm (assets/planar_satellite.urdf) as the
//! controllers' model in the model-only tests and benches: planar root, zero gravity, the tip's
//! position and velocity as outputs; its arm's inverse kinematics and a reachable moving
//! reference. Shared by tests (through `common`) and benches (`#[path]`).
#![allow(dead_code)]

use mpc_controllers::model::Dynamics;
use mpc_testbed::model::{Integrator, Model, RigidBodyModel, RootJoint, StepSettings};
use nalgebra::{DVector, Vector3};
use std::path::Path;

/// The model's outputs: the tip's world position and velocity in the plane.
pub const TIP_OUTPUTS: [&str; 4] = ["tip.x", "tip.y", "tip.vx", "tip.vy"];
/// Base centre -> joint 1, along the base's x axis (m).
pub const D1: f64 = 0.327;
/// Link lengths joint 1 -> joint 2 and joint 2 -> tip (m).
pub const L1: f64 = 0.62;
pub const L2: f64 = 0.6;

/// The satellite with [`TIP_OUTPUTS`] and RK4 at `substeps` per step.
pub fn satellite(substeps: usize) -> RigidBodyModel {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf");
    let robot = mpc_testbed::robot::load_urdf(&path, &Default::default()).unwrap();
    let model = Model::new(&robot, RootJoint::Planar)
        .unwrap()
        .with_gravity(Vector3::zeros());
    RigidBodyModel::new(model)
        .with_outputs(&TIP_OUTPUTS)
        .unwrap()
        .with_step(StepSettings {
            integrator: Integrator::Rk4,
            substeps,
        })
        .unwrap()
}

/// Planar two-link inverse kinematics with the base at `(bx, by, yaw)`: joint angles `(q1, q2)`
/// putting the tip at `(x, y)`, `elbow` = sign of q2; None when out of reach.
pub fn ik(base: (f64, f64, f64), tip: (f64, f64), elbow: f64) -> Option<(f64, f64)> {
    let (bx, by, yaw) = base;
    let (jx, jy) = (bx + D1 * yaw.cos(), by + D1 * yaw.sin());
    let (dx, dy) = (tip.0 - jx, tip.1 - jy);
    let r2 = dx * dx + dy * dy;
    let c2 = (r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2);
    if !(-1.0..=1.0).contains(&c2) {
        return None;
    }
    let q2 = elbow.signum() * c2.acos();
    let q1 = dy.atan2(dx) - yaw - (L2 * q2.sin()).atan2(L1 + L2 * q2.cos());
    Some((q1, q2))
}

/// The state at rest, base at the origin with `yaw`, the tip at `tip` on the `elbow` branch.
pub fn rest_state(yaw: f64, tip: (f64, f64), elbow: f64) -> DVector<f64> {
    let (q1, q2) = ik((0.0, 0.0, yaw), tip, elbow).expect("reachable");
    let mut x = DVector::zeros(10);
    x[2] = yaw;
    x[3] = q1;
    x[4] = q2;
    x
}

/// A reachable moving reference, one entry per `period`: the satellite itself (RK4, 4 substeps
/// of `period / 10`) from rest with the arm bent, its joints driven by a PD law (updated every
/// `period / 10`) towards slow sinusoids (swings of 0.4 and 0.5 rad at 0.08 and 0.11 Hz); every
/// state and the tip's position and velocity. The base turns and shifts as momentum
/// conservation dictates.
pub fn reference(samples: usize, period: f64) -> Vec<DVector<f64>> {
    let fine = satellite(4);
    let mut x = DVector::zeros(10);
    x[3] = 0.6;
    x[4] = -1.2;
    let mut out = Vec::with_capacity(samples);
    let sub = 10;
    let dt = period / sub as f64;
    for k in 0..samples {
        let mut r = x.clone().resize_vertically(14, 0.0);
        r.rows_mut(10, 4).copy_from(&fine.output(&x).unwrap());
        out.push(r);
        for j in 0..sub {
            let t = k as f64 * period + j as f64 * dt;
            let ramp = 1.0 - (-0.5 * t).exp();
            let target = [
                0.6 + 0.4 * ramp * (0.5 * t).sin(),
                -1.2 + 0.5 * ramp * (0.7 * t).sin(),
            ];
            let u = DVector::from_fn(2, |i, _| 5.0 * (target[i] - x[3 + i]) - 2.0 * x[8 + i]);
            x = fine.step(&x, &u, dt).expect("the reference model steps");
        }
    }
    out
}

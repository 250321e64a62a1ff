//! The rapier plant against conservation laws and closed-form behaviour.

mod common;

use mpc_testbed::plant::{InitialState, Plant, PlantConfig};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::robot::{LoadOptions, RobotDescription};
use nalgebra::{Isometry3, Vector3};
use std::f64::consts::PI;
use std::path::Path;

fn robot(name: &str) -> RobotDescription {
    common::asset_robot(name)
}

fn cfg(root: RootJoint, gravity: f64, dt: f64) -> PlantConfig {
    PlantConfig {
        root,
        gravity: Vector3::new(0.0, 0.0, gravity),
        dt,
        solver_iterations: 4,
        solver: Default::default(),
        ground: None,
    }
}

/// satellite_open_loop: tau1 = 2 sin(pi t), tau2 = cos(2 pi t) held over 10 ms for 4 s.
/// Returns the maximum drift of linear momentum, angular momentum and of the centre of mass.
fn satellite_drift(dt: f64) -> (f64, f64, f64) {
    let desc = robot("planar_satellite.urdf");
    let mut plant = Plant::new(
        &desc,
        &cfg(RootJoint::Floating, 0.0, dt),
        &InitialState::zero(2),
    )
    .unwrap();
    let (p0, l0) = plant.momentum();
    let c0 = plant.center_of_mass();
    let substeps = (0.01 / dt).round() as usize;
    let (mut dp, mut dl, mut dc) = (0.0f64, 0.0f64, 0.0f64);
    for k in 0..400 {
        let t = k as f64 * 0.01;
        let u = [2.0 * (PI * t).sin(), (2.0 * PI * t).cos()];
        for _ in 0..substeps {
            plant.step(&u, &[]);
        }
        let (p, l) = plant.momentum();
        dp = dp.max((p - p0).norm());
        dl = dl.max((l - l0).norm());
        dc = dc.max((plant.center_of_mass() - c0).norm());
    }
    (dp, dl, dc)
}

#[test]
fn free_floating_momentum_is_the_engines() {
    let (dp, dl, dc) = satellite_drift(1e-3);
    println!(
        "dt 1e-3: linear momentum drift {dp:.3e} kg m/s, angular {dl:.3e} kg m^2/s, CoM {dc:.3e} m"
    );
    assert!(dp < 1e-9, "linear momentum drift {dp:e}");
    assert!(dl < 2e-3, "angular momentum drift {dl:e}");
    assert!(dc < 1e-6, "centre of mass moved {dc:e}");
    // First order in dt: a 10x smaller step drifts about 10x less.
    let (dp4, dl4, dc4) = satellite_drift(1e-4);
    println!("dt 1e-4: linear momentum drift {dp4:.3e} kg m/s, angular {dl4:.3e} kg m^2/s, CoM {dc4:.3e} m");
    assert!(dp4 < 1e-9 && dc4 < 1e-6 && dl4 < 0.2 * dl);
}

#[test]
fn initial_state_reads_back() {
    let desc = robot("planar_satellite.urdf");
    let init = InitialState {
        base_pose: Isometry3::new(Vector3::new(0.3, -0.2, 0.1), Vector3::new(0.0, 0.0, 0.7)),
        base_linear_velocity: Vector3::new(0.1, 0.2, 0.0),
        base_angular_velocity: Vector3::new(0.0, 0.0, 0.3),
        q: vec![0.4, -1.1],
        v: vec![0.5, -0.25],
    };
    let plant = Plant::new(&desc, &cfg(RootJoint::Floating, 0.0, 1e-3), &init).unwrap();
    let q = plant.q();
    let v = plant.v();
    assert!(
        (q[0] - 0.4).abs() < 1e-12 && (q[1] + 1.1).abs() < 1e-12,
        "{q:?}"
    );
    assert!(
        (v[0] - 0.5).abs() < 1e-12 && (v[1] + 0.25).abs() < 1e-12,
        "{v:?}"
    );
    let base = plant.link_pose(desc.root);
    assert!((base.translation.vector - init.base_pose.translation.vector).norm() < 1e-12);
    let (vb, wb) = plant.link_twist(desc.root);
    assert!(
        (vb - init.base_linear_velocity).norm() < 1e-12
            && (wb - init.base_angular_velocity).norm() < 1e-12
    );
    // The tip frame sits at the end of the arm: base + 0.327 + 0.62 along the rotated chain.
    let tip = plant
        .link_pose(desc.link_index("tip").unwrap())
        .translation
        .vector;
    let (a0, a1, a2) = (0.7, 0.7 + 0.4, 0.7 + 0.4 - 1.1);
    let expect = Vector3::new(
        0.3 + 0.327 * f64::cos(a0) + 0.62 * f64::cos(a1) + 0.6 * f64::cos(a2),
        -0.2 + 0.327 * f64::sin(a0) + 0.62 * f64::sin(a1) + 0.6 * f64::sin(a2),
        0.1,
    );
    assert!((tip - expect).norm() < 1e-12, "{tip} vs {expect}");
}

#[test]
fn cart_pendulum_initial_state_and_prismatic_reading() {
    let desc = robot("cart_pendulum.urdf");
    let init = InitialState {
        q: vec![0.25, 0.1],
        v: vec![-0.3, 0.2],
        ..InitialState::zero(2)
    };
    let plant = Plant::new(&desc, &cfg(RootJoint::Fixed, -9.81, 1e-3), &init).unwrap();
    let (q, v) = (plant.q(), plant.v());
    assert!(
        (q[0] - 0.25).abs() < 1e-12 && (q[1] - 0.1).abs() < 1e-12,
        "{q:?}"
    );
    assert!(
        (v[0] + 0.3).abs() < 1e-12 && (v[1] - 0.2).abs() < 1e-12,
        "{v:?}"
    );
}

/// Free swing of the undamped cart-pendulum from a 0.5 rad tilt for 5 s: the largest energy
/// error relative to the energy scale m g l.
fn cart_pendulum_energy_error(dt: f64) -> f64 {
    let desc = robot("cart_pendulum.urdf");
    let init = InitialState {
        q: vec![0.0, 2.5],
        v: vec![0.0, 0.0],
        ..InitialState::zero(2)
    };
    let mut plant = Plant::new(&desc, &cfg(RootJoint::Fixed, -9.81, dt), &init).unwrap();
    let e0 = plant.energy();
    let scale = 0.4 * 9.81 * 0.4;
    let steps = (5.0 / dt).round() as usize;
    let mut worst = 0.0f64;
    for _ in 0..steps {
        plant.step(&[0.0], &[]);
        worst = worst.max((plant.energy() - e0).abs() / scale);
    }
    worst
}

#[test]
fn undamped_swing_energy_error_is_first_order() {
    let e1 = cart_pendulum_energy_error(1e-3);
    let e2 = cart_pendulum_energy_error(5e-4);
    println!(
        "relative energy error: {e1:.3e} at dt 1e-3, {e2:.3e} at dt 5e-4, ratio {:.2}",
        e1 / e2
    );
    assert!(e1 > 0.0 && e2 > 0.0);
    let ratio = e1 / e2;
    assert!(
        (1.5..=2.7).contains(&ratio),
        "not first order: ratio {ratio}"
    );
    // Measured: 1.35e-3 at dt = 1e-3, i.e. about 1.35 dt; the bound allows 2 dt.
    assert!(e1 <= 2.0 * 1e-3, "energy error {e1} above 2 dt");
}

#[test]
fn damped_pendulum_loses_energy_monotonically() {
    let desc = robot("pendulum.urdf");
    let init = InitialState {
        q: vec![1.2],
        v: vec![0.0],
        ..InitialState::zero(1)
    };
    let mut plant = Plant::new(&desc, &cfg(RootJoint::Fixed, -9.8, 1e-3), &init).unwrap();
    let mut prev = plant.energy();
    let e0 = prev;
    for k in 0..5000 {
        plant.step(&[0.0], &[]);
        let e = plant.energy();
        assert!(e <= prev + 1e-12, "energy rose at step {k}: {prev} -> {e}");
        prev = e;
    }
    // Damping 0.3 N m s/rad on a 1 kg, 1 m pendulum: the energy decays at about b/(m l^2) = 0.3 /s.
    let ratio = (prev - (-9.8)) / (e0 - (-9.8));
    println!(
        "energy above the bottom after 5 s: {ratio:.3} of the start (exp(-1.5) = {:.3})",
        (-1.5f64).exp()
    );
    assert!((0.15..0.35).contains(&ratio), "{ratio}");
}

#[test]
fn spatial_arm_conserves_momentum_in_three_dimensions() {
    // Joint 3 is orthogonal to joints 1 and 2: the motion leaves the plane, gyroscopic terms matter.
    let desc = robot("spatial_satellite.urdf");
    let c = PlantConfig {
        solver_iterations: 40,
        solver: Default::default(),
        ..cfg(RootJoint::Floating, 0.0, 1e-3)
    };
    let mut plant = Plant::new(
        &desc,
        &c,
        &InitialState {
            v: vec![0.3, -0.2, 0.5],
            ..InitialState::zero(3)
        },
    )
    .unwrap();
    let (p0, l0) = plant.momentum();
    let c0 = plant.center_of_mass();
    let mut out_of_plane = 0.0f64;
    for k in 0..2000 {
        let t = k as f64 * 1e-3;
        plant.step(
            &[0.5 * (PI * t).sin(), 0.3, -0.4 * (2.0 * PI * t).cos()],
            &[],
        );
        out_of_plane = out_of_plane.max(
            plant
                .link_pose(desc.link_index("tip").unwrap())
                .translation
                .z
                .abs(),
        );
    }
    let (p, l) = plant.momentum();
    // Joint rates from a base at rest give the system a momentum: its centre of mass drifts at p0 / m.
    let drift = c0 + p0 / desc.total_mass() * 2.0;
    let (dp, dl, dc) = (
        (p - p0).norm(),
        (l - l0).norm(),
        (plant.center_of_mass() - drift).norm(),
    );
    println!("spatial: |L0| {:.3e}, drift linear {dp:.3e}, angular {dl:.3e}, CoM {dc:.3e}; tip left the plane by {out_of_plane:.3} m", l0.norm());
    assert!(out_of_plane > 0.05, "the motion stayed planar");
    assert!(dp < 1e-9 && dc < 1e-6, "{dp} {dc}");
    assert!(dl < 1e-3 * l0.norm().max(1.0), "{dl}");
}

#[test]
fn joint_friction_is_applied_without_a_warning() {
    let urdf = r#"<robot name="f"><link name="base"/><joint name="j" type="continuous"><parent link="base"/><child link="arm"/><axis xyz="0 1 0"/><dynamics damping="0" friction="6"/></joint><link name="arm"><inertial><origin xyz="0.5 0 0"/><mass value="1"/><inertia ixx="1e-4" ixy="0" ixz="0" iyy="1e-4" iyz="0" izz="1e-4"/></inertial></link></robot>"#;
    let desc = mpc_testbed::robot::parse_urdf_str(
        urdf,
        Path::new("friction.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    assert_eq!(desc.joints[0].friction, 6.0);
    let mut plant = Plant::new(
        &desc,
        &cfg(RootJoint::Fixed, -9.81, 1e-3),
        &InitialState::zero(1),
    )
    .unwrap();
    assert!(plant.warnings().is_empty(), "{:?}", plant.warnings());
    // The arm lies horizontal: a 4.9 N m gravity load below the 6 N m friction holds it.
    for _ in 0..1000 {
        plant.step(&[], &[]);
    }
    assert!(plant.q()[0].abs() < 1e-3, "{}", plant.q()[0]);
}

//! Coulomb joint friction in the rapier plant, against closed forms: sticking below the
//! breakaway torque, the sliding acceleration above it, the linear amplitude decay of a swing,
//! a prismatic joint, and internal friction on a free-floating robot (momentum conserved).

use mpc_testbed::plant::{InitialState, Plant, PlantConfig};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::robot::{load_urdf, parse_urdf_str, LoadOptions, RobotDescription};
use nalgebra::Vector3;
use std::f64::consts::PI;
use std::path::{Path, PathBuf};

const G: f64 = 9.81;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests")
        .join("data")
        .join(name)
}

fn robot(name: &str) -> RobotDescription {
    load_urdf(&data(name), &LoadOptions::default()).unwrap()
}

/// The test pendulum (1 kg at 1 m, 1e-5 kg m^2 about its centre, no damping) with friction `f`.
fn pendulum(f: f64) -> RobotDescription {
    let path = data("pendulum_friction.urdf");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(r#"friction="3""#));
    let text = text.replace(r#"friction="3""#, &format!(r#"friction="{f}""#));
    let desc = parse_urdf_str(&text, &path, &LoadOptions::default()).unwrap();
    assert_eq!(desc.joints[0].friction, f);
    desc
}

/// Pendulum moment of inertia about the pivot and m g l.
const I_PIVOT: f64 = 1.0 + 1e-5;
const MGL: f64 = G;

fn cfg(root: RootJoint, gravity: f64, dt: f64, iterations: usize) -> PlantConfig {
    PlantConfig {
        root,
        gravity: Vector3::new(0.0, 0.0, gravity),
        dt,
        solver_iterations: iterations,
        solver: Default::default(),
        ground: None,
    }
}

fn at(q: Vec<f64>) -> InitialState {
    let n = q.len();
    InitialState {
        q,
        ..InitialState::zero(n)
    }
}

#[test]
fn friction_is_applied_without_a_warning() {
    for (desc, root) in [
        (pendulum(3.0), RootJoint::Fixed),
        (robot("cart_friction.urdf"), RootJoint::Fixed),
        (robot("planar_satellite_friction.urdf"), RootJoint::Floating),
    ] {
        let n = desc.moving_joints().len();
        let plant = Plant::new(&desc, &cfg(root, -G, 1e-3, 4), &InitialState::zero(n)).unwrap();
        assert!(plant.warnings().is_empty(), "{:?}", plant.warnings());
    }
}

/// Gravity torque m g l sin(theta) below F: the pendulum stays where it was released.
#[test]
fn pendulum_sticks_below_breakaway() {
    let f = 3.0;
    // Gravity torques 2.43 N m and 2.96 N m (0.99 F).
    for theta0 in [0.25, (0.99 * f / MGL).asin()] {
        for (dt, iterations) in [(1e-3, 4), (1e-3, 40), (1e-4, 1)] {
            let mut plant = Plant::new(
                &pendulum(f),
                &cfg(RootJoint::Fixed, -G, dt, iterations),
                &at(vec![theta0]),
            )
            .unwrap();
            let steps = (2.0 / dt).round() as usize;
            let (mut drift, mut vmax_late) = (0.0f64, 0.0f64);
            for k in 0..steps {
                plant.step(&[0.0], &[]);
                drift = drift.max((plant.q()[0] - theta0).abs());
                if k > steps / 2 {
                    vmax_late = vmax_late.max(plant.v()[0].abs());
                }
            }
            println!(
                "theta0 {theta0:.4} (load {:.3} N m, F {f}), dt {dt:e} x {iterations}: drift {drift:.2e} rad, |v| max over the last second {vmax_late:.2e} rad/s",
                MGL * theta0.sin()
            );
            assert!(drift < 1e-3, "drift {drift}");
            assert!(vmax_late < 1e-3, "chatter {vmax_late}");
        }
    }
}

/// Gravity torque above F: from rest the joint slides with acceleration
/// -(m g l sin(theta) - F) / I.
#[test]
fn pendulum_breaks_away_with_the_coulomb_acceleration() {
    for (f, theta0) in [(3.0, 1.0), (3.0, 0.35), (1.0, 0.2)] {
        let expect = -(MGL * f64::sin(theta0) - f) / I_PIVOT;
        let free = -MGL * f64::sin(theta0) / I_PIVOT;
        for (dt, iterations) in [(1e-3, 4), (1e-3, 40), (1e-4, 1)] {
            let mut plant = Plant::new(
                &pendulum(f),
                &cfg(RootJoint::Fixed, -G, dt, iterations),
                &at(vec![theta0]),
            )
            .unwrap();
            // Over 20 ms the angle moves by at most 1e-3 rad, so sin(theta) stays put to 1e-3.
            // The first physics step carries the engine's transient (its joint impulses are not
            // warm yet: up to 0.3 rad/s^2 off at 40 substeps); the acceleration is measured from
            // 10 to 20 ms, and over the whole 20 ms more loosely.
            let steps = (0.01 / dt).round() as usize;
            for _ in 0..steps {
                plant.step(&[0.0], &[]);
            }
            let v1 = plant.v()[0];
            for _ in 0..steps {
                plant.step(&[0.0], &[]);
            }
            let v2 = plant.v()[0];
            let late = (v2 - v1) / 0.01;
            let whole = v2 / 0.02;
            println!(
                "F {f}, theta0 {theta0}, dt {dt:e} x {iterations}: acceleration {late:.4} (10-20 ms), {whole:.4} (0-20 ms); closed form {expect:.4}, frictionless {free:.4}"
            );
            assert!((late - expect).abs() < 0.02 * expect.abs(), "{late}");
            assert!((whole - expect).abs() < 0.1 * expect.abs(), "{whole}");
        }
    }
}

/// Exact amplitude after a half swing of a pendulum with Coulomb friction F: between two turning
/// points the energy m g l (1 - cos) lost equals F times the angle travelled:
/// m g l (cos a1 - cos a0) = F (a0 + a1).
fn next_amplitude(a0: f64, f: f64) -> f64 {
    let g = |a1: f64| MGL * (a1.cos() - a0.cos()) - f * (a0 + a1);
    let (mut lo, mut hi) = (0.0, a0);
    for _ in 0..100 {
        let mid = 0.5 * (lo + hi);
        if g(mid) > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// A free swing with Coulomb friction loses amplitude linearly: 2 F / (m g l) per half swing in
/// the small-angle limit, and the exact energy balance per half swing.
#[test]
fn swing_amplitude_decays_linearly() {
    let f = 0.05;
    let theta0 = 0.2;
    let small_angle_loss = 2.0 * f / MGL;
    for (dt, iterations) in [(1e-3, 40), (1e-4, 1)] {
        let mut plant = Plant::new(
            &pendulum(f),
            &cfg(RootJoint::Fixed, -G, dt, iterations),
            &at(vec![theta0]),
        )
        .unwrap();
        let mut amplitudes = vec![theta0];
        let mut last_v = 0.0;
        let mut since_turn = 0;
        let steps = (12.0 / dt).round() as usize;
        // A half swing lasts about 1 s: a turning point is a velocity sign change at least
        // 0.2 s after the previous one.
        let min_gap = (0.2 / dt).round() as usize;
        for _ in 0..steps {
            plant.step(&[0.0], &[]);
            since_turn += 1;
            let (q, v) = (plant.q()[0], plant.v()[0]);
            // At the turning point v is about a dt: |q| there is the amplitude to a dt^2.
            if v * last_v < 0.0 && since_turn > min_gap {
                amplitudes.push(q.abs());
                since_turn = 0;
            }
            if v != 0.0 {
                last_v = v;
            }
            if amplitudes.len() == 11 {
                break;
            }
        }
        assert_eq!(amplitudes.len(), 11, "{amplitudes:?}");
        let losses: Vec<f64> = amplitudes.windows(2).map(|w| w[0] - w[1]).collect();
        let exact: Vec<f64> = amplitudes
            .windows(2)
            .map(|w| w[0] - next_amplitude(w[0], f))
            .collect();
        println!("dt {dt:e} x {iterations}: amplitudes {amplitudes:.5?}");
        println!(
            "  losses per half swing {losses:.5?}; exact {exact:.5?}; small-angle 2F/(mgl) = {small_angle_loss:.5}"
        );
        for (l, e) in losses.iter().zip(&exact) {
            assert!((l - e).abs() < 0.03 * e, "loss {l} vs exact {e}");
            assert!((l - small_angle_loss).abs() < 0.05 * small_angle_loss);
        }
        // Linear, not exponential: the first and last losses agree (viscous damping would
        // shrink them with the amplitude, here by a factor of about 2).
        let (first, last) = (losses[0], losses[losses.len() - 1]);
        assert!((first - last).abs() < 0.05 * first, "{first} vs {last}");
        // Total: after n half swings the amplitude is theta0 minus n times the loss.
        let predicted_end = (0..10).fold(theta0, |a, _| next_amplitude(a, f));
        assert!((amplitudes[10] - predicted_end).abs() < 0.02 * (theta0 - predicted_end));
    }
}

/// A cart on a rail (pole welded on, 1.1 kg in all) with friction F = 2 N: an effort below F
/// does not move it, above F it accelerates at (u - F) / m.
#[test]
fn prismatic_friction_holds_then_slides() {
    let m_total = 1.1;
    let f = 2.0;
    for (dt, iterations) in [(1e-3, 4), (1e-4, 1)] {
        for u in [1.5, -1.9, 5.0, -3.0] {
            let mut plant = Plant::new(
                &robot("cart_friction.urdf"),
                &cfg(RootJoint::Fixed, -G, dt, iterations),
                &InitialState::zero(1),
            )
            .unwrap();
            let t = 1.0;
            for _ in 0..(t / dt).round() as usize {
                plant.step(&[u], &[]);
            }
            let (x, v) = (plant.q()[0], plant.v()[0]);
            let a = if f64::abs(u) > f {
                (u - f * f64::signum(u)) / m_total
            } else {
                0.0
            };
            println!(
                "dt {dt:e} x {iterations}, u {u}: x {x:.6} m (closed form {:.6}), v {v:.6} m/s ({:.6})",
                0.5 * a * t * t,
                a * t
            );
            if a == 0.0 {
                assert!(x.abs() < 1e-5 && v.abs() < 1e-6, "moved: {x} {v}");
            } else {
                assert!((v - a * t).abs() < 0.005 * a.abs(), "{v}");
                assert!((x - 0.5 * a * t * t).abs() < 0.01 * a.abs(), "{x}");
            }
        }
    }
}

/// Satellite with friction on joint1 under the open-loop torques of satellite_open_loop:
/// friction is internal, so linear momentum and the centre of mass stay (to 1e-9 and 1e-6) and
/// angular momentum within the frictionless bound of tests/plant_physics.rs; the joint does
/// stick part of the time.
#[test]
fn free_floating_friction_is_internal() {
    let dt = 1e-3;
    let run = |desc: &RobotDescription| {
        let mut plant = Plant::new(
            desc,
            &cfg(RootJoint::Floating, 0.0, dt, 4),
            &InitialState::zero(2),
        )
        .unwrap();
        let (p0, l0) = plant.momentum();
        let c0 = plant.center_of_mass();
        let (mut dp, mut dl, mut dc) = (0.0f64, 0.0f64, 0.0f64);
        let mut stuck = 0;
        for k in 0..400 {
            let t = k as f64 * 0.01;
            let u = [2.0 * (PI * t).sin(), (2.0 * PI * t).cos()];
            for _ in 0..10 {
                plant.step(&u, &[]);
            }
            let (p, l) = plant.momentum();
            dp = dp.max((p - p0).norm());
            dl = dl.max((l - l0).norm());
            dc = dc.max((plant.center_of_mass() - c0).norm());
            if plant.v()[0].abs() < 1e-3 {
                stuck += 1;
            }
        }
        (dp, dl, dc, stuck, plant.q())
    };
    let with = robot("planar_satellite_friction.urdf");
    let mut without = with.clone();
    without.joints.iter_mut().for_each(|j| j.friction = 0.0);
    let (dp, dl, dc, stuck, q) = run(&with);
    let (_, _, _, stuck0, q0) = run(&without);
    println!(
        "friction 1 N m on joint1: linear momentum drift {dp:.3e}, angular {dl:.3e}, CoM {dc:.3e}; joint1 stuck in {stuck}/400 periods (frictionless {stuck0}); final q {q:.4?} vs frictionless {q0:.4?}"
    );
    assert!(dp < 1e-9, "linear momentum drift {dp:e}");
    assert!(dl < 2e-3, "angular momentum drift {dl:e}");
    assert!(dc < 1e-6, "centre of mass moved {dc:e}");
    assert!(stuck > 20 && stuck0 < 5, "{stuck} {stuck0}");
    assert!((q[0] - q0[0]).abs() > 0.05, "friction changed nothing");
}

/// Several joints sticking at once (coupled through the free base): with friction larger than
/// the internal torques on both joints, the satellite moves as one rigid body (both joint rates
/// stay zero) even though the base is free.
#[test]
fn two_joints_stick_together_on_a_free_base() {
    let mut desc = robot("planar_satellite_friction.urdf");
    desc.joints.iter_mut().for_each(|j| {
        if j.kind != mpc_testbed::robot::JointKind::Fixed {
            j.friction = 1.0;
        }
    });
    let q0 = vec![0.3, -0.5];
    let mut plant = Plant::new(
        &desc,
        &cfg(RootJoint::Floating, 0.0, 1e-3, 4),
        &at(q0.clone()),
    )
    .unwrap();
    let mut vmax = 0.0f64;
    for _ in 0..2000 {
        plant.step(&[0.6, -0.4], &[]);
        vmax = vmax.max(plant.v().iter().fold(0.0f64, |a, v| a.max(v.abs())));
    }
    let dq: Vec<f64> = plant.q().iter().zip(&q0).map(|(a, b)| a - b).collect();
    println!(
        "both joints F 1 N m, torques 0.6 and -0.4: joint drift {dq:.3?} rad, |v| max {vmax:.2e}"
    );
    assert!(dq.iter().all(|d| d.abs() < 1e-3), "{dq:?}");
    assert!(vmax < 1e-3);
    // Above the friction the joints slide.
    for _ in 0..500 {
        plant.step(&[3.0, -3.0], &[]);
    }
    assert!(plant.v()[0].abs() > 0.1 || plant.v()[1].abs() > 0.1);
}

/// Why rapier's own joint velocity motor is not used (diagnostic, not run by default): with
/// target velocity 0 and a bounded force it does not hold a loaded point-mass pendulum whatever
/// the bound. Its constraint row's effective mass is the body's inertia about its own centre of
/// mass (1e-5 kg m^2 here), not the joint's (1 kg m^2 about the pivot), and it is solved as one
/// Gauss-Seidel row beside the joint's locked axes: it removes the body's spin about its centre
/// of mass, then the pivot lock restores the rotation from the translation. Only a body with a
/// large inertia about its own centre of mass is held.
#[test]
#[ignore]
fn rapier_velocity_motor_does_not_hold_a_point_mass_pendulum() {
    use rapier3d_f64::prelude::*;
    let probe = |ic: f64, f: f64, substeps: usize| {
        let mut w = PhysicsWorld::new();
        w.gravity = Vector::new(0.0, 0.0, -9.8);
        w.integration_parameters.dt = 1e-3;
        w.integration_parameters.num_solver_iterations = substeps;
        let base = w.insert_body(RigidBodyBuilder::fixed());
        let th: f64 = PI / 6.0;
        let bob = w.insert_body(
            RigidBodyBuilder::dynamic()
                .translation(Vector::new(th.sin(), 0.0, -th.cos()))
                .can_sleep(false)
                .additional_mass_properties(MassProperties::new(
                    Vector::ZERO,
                    1.0,
                    Vector::splat(ic),
                )),
        );
        let joint = RevoluteJointBuilder::new(Vector::Y)
            .local_anchor2(Vector::new(-th.sin(), 0.0, th.cos()))
            .motor_velocity(0.0, 1e6)
            .motor_max_force(f)
            .contacts_enabled(false);
        w.insert_impulse_joint(base, bob, joint.build());
        for _ in 0..200 {
            w.step();
        }
        w.bodies[bob].angvel().length()
    };
    for ic in [1e-5, 0.1, 1.0] {
        for f in [6.0, 600.0] {
            println!(
                "inertia about the centre {ic:e}, motor max force {f}: |w| after 0.2 s {:.4} rad/s (4 substeps), {:.4} (40); free fall about 0.95",
                probe(ic, f, 4),
                probe(ic, f, 40)
            );
        }
    }
    assert!(probe(1e-5, 600.0, 40) > 0.5);
}

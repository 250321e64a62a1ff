//! The heavy two-wheeler (assets/two_wheeler.urdf, worlds/two_wheeler_*.toml) on rapier ground:
//! contact and conservation checks without control, the DC motor against its closed form, and
//! the PD cascade's kick recovery.

mod common;

use common::{at_most, col, effort, load};
use mpc_testbed::plant::motor::DcMotor;
use mpc_testbed::plant::{Ground, InitialState, Plant, PlantConfig};
use mpc_testbed::robot::{load_urdf, LoadOptions, RootJoint};
use mpc_testbed::world::ControllerKind;
use nalgebra::{Isometry3, Translation3, Vector3};

const RADIUS: f64 = 0.15;

/// The robot without motors, axle at the wheel radius, with `v` forward and wheels rolling.
fn bare_plant(v: f64) -> Plant {
    let desc = load_urdf(
        &common::root().join("assets/two_wheeler.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    let cfg = PlantConfig {
        root: RootJoint::Floating,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dt: 1e-3,
        solver_iterations: 16,
        solver: mpc_testbed::plant::Preset::Default.settings(true).1,
        ground: Some(Ground {
            height: 0.0,
            friction: 0.8,
        }),
    };
    let init = InitialState {
        base_pose: Isometry3::from_parts(Translation3::new(0.0, 0.0, RADIUS), Default::default()),
        base_linear_velocity: Vector3::new(v, 0.0, 0.0),
        base_angular_velocity: Vector3::zeros(),
        q: vec![0.0, 0.0],
        v: vec![v / RADIUS, v / RADIUS],
    };
    Plant::new(&desc, &cfg, &init).unwrap()
}

fn pitch(p: &Plant) -> f64 {
    let z = p.link_pose(p.description().root).rotation * Vector3::z();
    z.x.atan2(z.z)
}

#[test]
fn at_rest_on_the_ground_it_stays_at_rest() {
    let mut p = bare_plant(0.0);
    let mut moved = 0.0_f64;
    let mut tilted = 0.0_f64;
    let mut z_settled = None;
    let mut sink = 0.0_f64;
    for k in 0..1000 {
        p.step(&[0.0, 0.0], &[]);
        let x = p.link_pose(0).translation.vector;
        moved = moved.max(x.x.abs().max(x.y.abs()));
        tilted = tilted.max(pitch(&p).abs());
        if k == 199 {
            z_settled = Some(x.z);
        }
        if let Some(z0) = z_settled {
            sink = sink.max((x.z - z0).abs());
        }
    }
    println!("at rest, 1 s: drift {moved:e} m, tilt {tilted:e} rad, sink {sink:e} m");
    // Upright is an unstable equilibrium: only the contact solver's rounding starts a fall.
    at_most("horizontal drift at rest over 1 s (m)", moved, 3.4e-9, 1e-8);
    at_most("tilt at rest over 1 s (rad)", tilted, 2.3e-17, 1e-12);
    // The contact settles into the ground (rapier's soft contact) and creeps on slowly.
    at_most(
        "axle height change from 0.2 s to 1 s (m)",
        sink,
        5.1e-5,
        1e-4,
    );
}

#[test]
fn a_rolling_wheel_does_not_slip() {
    let mut p = bare_plant(1.0);
    let mut worst = 0.0_f64;
    for _ in 0..500 {
        p.step(&[0.0, 0.0], &[]);
        let (v, w) = p.link_twist(0);
        // Wheel's angular velocity in the world = body's + joint's (both about y).
        let wheel = p.v()[0] + w.y;
        worst = worst.max((v.x - wheel * RADIUS).abs());
    }
    at_most(
        "|v - omega r| of a robot rolling at 1 m/s, over 0.5 s (m/s)",
        worst,
        2e-3,
        5e-3,
    );
}

#[test]
fn an_uncontrolled_push_makes_it_fall_the_way_it_was_pushed() {
    for dir in [1.0, -1.0] {
        let study = load("two_wheeler_kick.toml", &[]);
        let mut p = study.rig().plant().unwrap();
        for _ in 0..100 {
            p.step(&[0.0, 0.0], &[]);
        }
        p.apply_impulse(
            0,
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::new(dir * 5.0, 0.0, 0.0),
            Vector3::zeros(),
        );
        let mut fell = None;
        for k in 0..3000 {
            p.step(&[0.0, 0.0], &[]);
            if pitch(&p).abs() > 0.5 {
                fell = Some((k, pitch(&p)));
                break;
            }
        }
        let (k, th) = fell.expect("the pushed robot did not fall within 3 s");
        assert_eq!(
            th.signum(),
            dir,
            "pushed towards {dir} x, fell at pitch {th}"
        );
        println!("pushed {dir}: past 0.5 rad after {} ms", k + 1);
    }
}

#[test]
fn the_motor_spins_a_free_wheel_up_as_its_closed_form() {
    // Root fixed 1 m up: wheels in the air. Command 0.3 gives 14.4 A at stall, under the limit,
    // so the wheel obeys J w' = N eta k (d V - k N w) / R.
    let (v, r, k, n, eta, d, j) = (24.0, 0.5, 0.07, 12.0, 0.9, 0.3, 0.028125);
    let desc = load_urdf(
        &common::root().join("assets/two_wheeler.urdf"),
        &LoadOptions::default(),
    )
    .unwrap();
    let cfg = PlantConfig {
        root: RootJoint::Fixed,
        gravity: Vector3::new(0.0, 0.0, -9.81),
        dt: 1e-3,
        solver_iterations: 16,
        solver: Default::default(),
        ground: None,
    };
    let mut init = InitialState::zero(2);
    init.base_pose = Isometry3::translation(0.0, 0.0, 1.0);
    let mut p = Plant::new(&desc, &cfg, &init).unwrap();
    let motor = DcMotor {
        voltage: v,
        resistance: r,
        inductance: 0.0,
        torque_constant: k,
        ratio: n,
        efficiency: eta,
        current_limit: 20.0,
    };
    p.set_motor(0, motor);
    p.set_motor(1, motor);
    let w_inf = d * v / (k * n);
    let tau = j * r / (eta * k * k * n * n);
    let dt = 1e-3;
    let mut worst_discrete = 0.0_f64;
    let mut worst_continuous = 0.0_f64;
    for step in 1..=300 {
        p.step(&[d, d], &[]);
        let w = p.v()[0];
        // Torque held over each step from the speed at its start: explicit Euler, exactly.
        let discrete = w_inf * (1.0 - (1.0 - dt / tau).powi(step));
        let continuous = w_inf * (1.0 - (-(step as f64) * dt / tau).exp());
        worst_discrete = worst_discrete.max((w - discrete).abs() / w_inf);
        worst_continuous = worst_continuous.max((w - continuous).abs() / w_inf);
    }
    println!(
        "free wheel: no-load {w_inf:.4} rad/s, time constant {tau:.4} s, speed after 0.3 s {:.4}",
        p.v()[0]
    );
    at_most(
        "free wheel speed vs the stepped closed form (relative)",
        worst_discrete,
        1e-6,
        1e-4,
    );
    at_most(
        "free wheel speed vs the continuous closed form (relative)",
        worst_continuous,
        9e-3,
        2e-2,
    );
    assert!((p.v()[0] - w_inf).abs() < 1e-3 * w_inf, "no-load speed");
    let i = p.motor_current(0).unwrap();
    assert!(i.abs() < 1e-2, "current at the no-load speed {i}");
}

/// Seconds after `t_kick` from which |pitch| < 1 deg and |speed| < 0.05 m/s to the end.
fn recovery(log: &mpc_testbed::sim::RunLog, t_kick: f64) -> f64 {
    let pitch = col(log, "base.pitch");
    let vx = col(log, "base.vx");
    let inside = |i: usize| pitch[i].abs() < 1f64.to_radians() && vx[i].abs() < 0.05;
    let last_out = (0..pitch.len()).rev().find(|&i| !inside(i)).unwrap_or(0);
    log.records[last_out].t + log.period - t_kick
}

#[test]
fn the_pd_cascade_recovers_from_the_kick() {
    let study = load("two_wheeler_kick.toml", &[]);
    let (log, _) = common::run_ok(&study, ControllerKind::Pid);
    let t = recovery(&log, 1.0);
    at_most("PD cascade: recovery after the kick (s)", t, 1.96, 4.0);
    for j in ["wheel_left", "wheel_right"] {
        let u = effort(&log, j);
        assert!(
            u.iter().all(|v| v.abs() <= 1.0),
            "{j} command outside [-1, 1]"
        );
    }
    let x = col(&log, "base.x");
    at_most(
        "PD cascade: largest distance from the start (m)",
        x.iter().fold(0.0_f64, |a, v| a.max(v.abs())),
        0.502,
        1.0,
    );
}

/// Total variation of a command: the sum of |u(k) - u(k-1)|.
fn total_variation(u: &[f64]) -> f64 {
    u.windows(2).map(|w| (w[1] - w[0]).abs()).sum()
}

#[test]
fn the_predictive_law_recovers_from_the_kick() {
    // The bound: the paper's 2 to 4 s.
    let study = load("two_wheeler_kick.toml", &[]);
    let (log, _) = common::run_ok(&study, ControllerKind::TiltMpc);
    let t = recovery(&log, 1.0);
    let (pd, _) = common::run_ok(&study, ControllerKind::Pid);
    let t_pd = recovery(&pd, 1.0);
    let tv = total_variation(&effort(&log, "wheel_left"));
    let tv_pd = total_variation(&effort(&pd, "wheel_left"));
    println!("kick recovery: tilt_mpc {t:.2} s, PD {t_pd:.2} s (paper: 2 to 4 s); input total variation tilt_mpc {tv:.3}, PD {tv_pd:.3}");
    at_most("tilt_mpc: recovery after the kick (s)", t, 3.30, 4.0);
    for j in ["wheel_left", "wheel_right"] {
        let u = effort(&log, j);
        assert!(
            u.iter().all(|v| v.abs() <= 1.0),
            "{j} command outside [-1, 1]"
        );
    }
}

#[test]
fn mismatched_plants_kick_recovery_of_both_laws() {
    // The laws were tuned (PD) and identified (tilt_mpc) on the nominal robot; these plants
    // differ from it: body mass +-20 %, centre of mass 10 % (0.04 m) higher or lower.
    let cases: [(&str, &[&str]); 4] = [
        (
            "mass +20 %",
            &[
                "plant.mismatch.link.body.mass=1.2",
                "plant.mismatch.link.body.inertia=1.2",
            ],
        ),
        (
            "mass -20 %",
            &[
                "plant.mismatch.link.body.mass=0.8",
                "plant.mismatch.link.body.inertia=0.8",
            ],
        ),
        (
            "COM +10 %",
            &["plant.mismatch.link.body.com_shift=[0.0, 0.0, 0.04]"],
        ),
        (
            "COM -10 %",
            &["plant.mismatch.link.body.com_shift=[0.0, 0.0, -0.04]"],
        ),
    ];
    for (what, set) in cases {
        let study = load("two_wheeler_kick.toml", set);
        let mut line = format!("{what}:");
        for kind in [ControllerKind::Pid, ControllerKind::TiltMpc] {
            let (log, _) = common::run_ok(&study, kind);
            line += &format!(" {kind} {:.2} s", recovery(&log, 1.0));
        }
        println!("{line}");
    }
}

#[test]
fn the_tuning_recipe_on_the_worlds_model() {
    use mpc_controllers::control::tilt_mpc::{settles, tune_recipe};
    let study = load("two_wheeler_kick.toml", &[]);
    let s = study.scenario().world.controller.tilt_mpc.clone().unwrap();
    let path = tune_recipe(&s.model, s.scale, 1.0);
    for step in &path {
        println!(
            "recipe: N {} Nu {} lambda {:.4} {}",
            step.n,
            step.nu,
            step.lambda,
            if step.settled {
                "settles"
            } else {
                "does not settle"
            }
        );
    }
    let last = path.last().unwrap();
    println!(
        "recipe result on the model: N {}, Nu {}, lambda {:.4} (paper: N 30, Nu 25, lambda 0.055)",
        last.n, last.nu, last.lambda
    );
    assert!(settles(
        &s.model,
        last.n,
        last.nu,
        last.lambda,
        s.scale,
        1.0
    ));
}

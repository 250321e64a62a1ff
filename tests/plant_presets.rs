//! The physics presets against an independent integration of the same rigid-body equations: the
//! controller-side model (RNEA/ABA, its own code) integrated by RK4 at 1e-4 s. Two runs of 4 s
//! with efforts held over 10 ms periods: satellite_open_loop (free-floating planar satellite,
//! zero gravity, from rest, tau1 = 2 sin(pi t), tau2 = cos(2 pi t)) and a cart-pendulum released
//! at 0.3 rad from upright under gravity and a cart force 0.5 sin(pi t) N (the pole falls and
//! swings through the bottom). Each preset's final joint-angle error and momentum drift are held
//! to the bounds docs/worlds.md states; the world keys resolve to the preset and are overridden
//! by explicit keys.

mod common;

use mpc_testbed::model::{Model, RigidBodyModel, RootJoint, StepSettings};
use mpc_testbed::plant::{InitialState, Plant, PlantConfig, Preset};
use mpc_testbed::robot::RobotDescription;
use mpc_testbed::world::Scenario;
use nalgebra::{DVector, Vector3};
use std::f64::consts::PI;
use std::path::Path;

fn robot(name: &str) -> RobotDescription {
    common::asset_robot(name)
}

/// One of the two runs.
struct Case {
    urdf: &'static str,
    root: RootJoint,
    gravity: f64,
    q0: [f64; 2],
    effort: fn(f64) -> Vec<f64>,
}

const SATELLITE: Case = Case {
    urdf: "planar_satellite.urdf",
    root: RootJoint::Floating,
    gravity: 0.0,
    q0: [0.0, 0.0],
    effort: |t| vec![2.0 * (PI * t).sin(), (2.0 * PI * t).cos()],
};

const CART_PENDULUM: Case = Case {
    urdf: "cart_pendulum.urdf",
    root: RootJoint::Fixed,
    gravity: -9.81,
    q0: [0.0, 0.3],
    effort: |t| vec![0.5 * (PI * t).sin()],
};

/// Final joint positions and the largest linear and angular momentum drift of the plant.
fn plant_run(case: &Case, preset: Preset) -> ([f64; 2], f64, f64) {
    let (solver_iterations, solver) = preset.settings(false);
    let cfg = PlantConfig {
        root: case.root,
        gravity: Vector3::new(0.0, 0.0, case.gravity),
        dt: 1e-3,
        solver_iterations,
        solver,
        ground: None,
    };
    let init = InitialState {
        q: case.q0.to_vec(),
        ..InitialState::zero(2)
    };
    let mut plant = Plant::new(&robot(case.urdf), &cfg, &init).unwrap();
    let (p0, l0) = plant.momentum();
    let (mut dp, mut dl) = (0.0f64, 0.0f64);
    for k in 0..400 {
        let u = (case.effort)(k as f64 * 0.01);
        for _ in 0..10 {
            plant.step(&u, &[]);
        }
        let (p, l) = plant.momentum();
        dp = dp.max((p - p0).norm());
        dl = dl.max((l - l0).norm());
    }
    let q = plant.q();
    ([q[0], q[1]], dp, dl)
}

/// Final joint positions from the model's RK4 (the satellite's model has a planar root).
fn reference(case: &Case) -> [f64; 2] {
    let root = match case.root {
        RootJoint::Floating => RootJoint::Planar,
        r => r,
    };
    let model = Model::new(&robot(case.urdf), root)
        .unwrap()
        .with_gravity(Vector3::new(0.0, 0.0, case.gravity));
    let m = RigidBodyModel::new(model)
        .with_step(StepSettings {
            substeps: 100,
            ..Default::default()
        })
        .unwrap();
    let nb = if root == RootJoint::Planar { 3 } else { 0 };
    let mut x = DVector::<f64>::zeros(2 * (nb + 2));
    x[nb] = case.q0[0];
    x[nb + 1] = case.q0[1];
    for k in 0..400 {
        x = m
            .try_step(x.as_slice(), &(case.effort)(k as f64 * 0.01), 0.01)
            .unwrap();
    }
    [x[nb], x[nb + 1]]
}

fn error(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).abs().max((a[1] - b[1]).abs())
}

#[test]
fn every_preset_meets_its_error_and_momentum_bounds() {
    let sat_ref = reference(&SATELLITE);
    let cart_ref = reference(&CART_PENDULUM);
    // (preset, satellite joint error bound, cart-pendulum joint error bound)
    for (preset, sat_bound, cart_bound) in [
        (Preset::Fast, 1.1e-3, 5e-4),
        (Preset::Default, 3e-4, 2e-4),
        (Preset::Fidelity, 1e-4, 1e-4),
    ] {
        let (q, dp, dl) = plant_run(&SATELLITE, preset);
        let sat = error(q, sat_ref);
        let (qc, _, _) = plant_run(&CART_PENDULUM, preset);
        let cart = error(qc, cart_ref);
        println!(
            "{preset:?}: satellite joint error {sat:.3e} rad (momentum drift linear {dp:.2e}, angular {dl:.2e}), cart-pendulum {cart:.3e}"
        );
        assert!(
            sat <= sat_bound,
            "{preset:?}: satellite joint error {sat:e}"
        );
        assert!(
            cart <= cart_bound,
            "{preset:?}: cart-pendulum error {cart:e}"
        );
        assert!(dp <= 1e-9, "{preset:?}: linear momentum drift {dp:e}");
        assert!(dl <= 2e-3, "{preset:?}: angular momentum drift {dl:e}");
    }
}

fn world(overrides: &[&str]) -> Result<Scenario, mpc_testbed::world::WorldError> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/satellite_open_loop.toml");
    Scenario::load(&path, overrides)
}

#[test]
fn the_preset_key_resolves_and_explicit_keys_override_it() {
    let default = world(&[]).unwrap();
    let (it, opts) = Preset::Default.settings(false);
    assert_eq!(default.plant.solver_iterations, it);
    assert_eq!(default.plant.solver, opts);
    let fidelity = world(&["physics.preset=\"fidelity\""]).unwrap();
    assert_eq!(
        fidelity.plant.solver_iterations,
        Preset::Fidelity.settings(false).0
    );
    let both = world(&[
        "physics.preset=\"fast\"",
        "physics.solver_iterations=7",
        "physics.stabilization_iterations=1",
    ])
    .unwrap();
    assert_eq!(both.plant.solver_iterations, 7);
    assert_eq!(both.plant.solver.stabilization_iterations, 1);
    let bad = world(&["physics.preset=\"exact\""])
        .unwrap_err()
        .to_string();
    assert!(bad.contains("physics.preset"), "{bad}");
    let zero = world(&["physics.pgs_iterations=0"])
        .unwrap_err()
        .to_string();
    assert!(zero.contains("physics.pgs_iterations"), "{zero}");
}

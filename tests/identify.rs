//! `mpc-testbed identify` against models known independently: the linear plant's own transfer
//! function (a step experiment gives its step response), and the hanging pendulum's linearisation about the bottom (`I q'' = u - m g l q
//! - b q'`, zero-order-hold discretised) for a small step on the rapier plant.

mod common;

use common::{at_most, world_path};
use mpc_controllers::iomodel::{StateSpace, TransferFunction};
use mpc_testbed::identify::identify;
use mpc_testbed::study::Study;
use mpc_testbed::world::NO_OVERRIDES;
use nalgebra::DMatrix;

fn study_with(world: &str, extra: &str) -> Study {
    let text = std::fs::read_to_string(world_path(world)).unwrap();
    Study::from_text(
        &format!("{text}\n{extra}\n"),
        &world_path(world),
        NO_OVERRIDES,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f64::max)
}

#[test]
fn a_step_experiment_on_the_linear_plant_gives_its_transfer_functions_response() {
    let study = common::load("gpc_camacho_bordons.toml", &[]);
    let id = identify(study.scenario(), study.rig()).unwrap();
    let g = &id.model.step_response.as_ref().unwrap().g[0][0];
    let tf = TransferFunction::new(vec![0.4, 0.6], vec![1.0, -0.8], 1).unwrap();
    at_most(
        "step response vs the TF's",
        max_diff(g, &tf.step_coefficients(g.len())),
        0.0,
        1e-12,
    );
    // The model file the world names is this experiment's output.
    let text =
        std::fs::read_to_string(world_path("data/classic/camacho_bordons_model.toml")).unwrap();
    assert_eq!(
        text,
        id.model.to_toml().unwrap(),
        "rerun identify and copy its model.toml"
    );
}

#[test]
fn the_hanging_pendulum_steps_like_its_linearisation() {
    let study = study_with(
        "pendulum_tracking.toml",
        "[identify]\ninput = \"pendulum\"\noutput = \"pendulum.q\"\nduration = 40.0\nsettle_tolerance = 0.05\nexperiment = { kind = \"step\", size = 0.2 }",
    );
    let id = identify(study.scenario(), study.rig()).unwrap();
    let g = &id.model.step_response.as_ref().unwrap().g[0][0];
    let mgl = 9.8;
    let expect = hanging_pendulum()
        .zoh(0.01)
        .unwrap()
        .transfer_function(0, 0, 0)
        .step_coefficients(g.len());
    let peak = expect.iter().fold(0.0_f64, |a, v| a.max(v.abs()));
    let dev = max_diff(g, &expect) / peak;
    at_most(
        "pendulum step response vs linearisation (relative to its peak)",
        dev,
        2e-4,
        5e-4,
    );
    let gain = id.model.fit["gain"];
    at_most(
        "static gain vs 1 / (m g l)",
        (gain * mgl - 1.0).abs(),
        2.7e-3,
        6e-3,
    );
}

/// The pendulum's linearisation about the bottom, `I q'' = u - m g l q - b q'`, as a state
/// space with output `q` (I = m l^2 + the URDF's 1e-5 kg m^2, m g l = 9.8, b = 0.3).
fn hanging_pendulum() -> StateSpace {
    let (inertia, mgl, b) = (1.0 + 1e-5, 9.8, 0.3);
    StateSpace {
        a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -mgl / inertia, -b / inertia]),
        b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / inertia]),
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
    }
}

#[test]
fn an_arx_experiment_on_the_pendulum_recovers_its_zero_order_hold_transfer_function() {
    let study = common::load(
        "pendulum_classic.toml",
        &[
            r#"identify.experiment={ kind = "arx", size = 0.5, na = 2, nb = 2, delay = 1, dwell = 5 }"#,
        ],
    );
    let id = identify(study.scenario(), study.rig()).unwrap();
    let tf = id.model.transfer_function.as_ref().unwrap();
    let exact = hanging_pendulum()
        .zoh(0.02)
        .unwrap()
        .transfer_function(0, 0, 0);
    assert_eq!((tf.a.len(), tf.b.len(), tf.delay), (3, 2, exact.delay));
    // Poles: A's coefficients against those of (z - e^(s1 T)) (z - e^(s2 T)).
    at_most(
        "ARX denominator vs the zero-order hold's",
        max_diff(&tf.a, &exact.a),
        2.5e-6,
        1e-5,
    );
    let scale = exact.b.iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    at_most(
        "ARX numerator vs the zero-order hold's (relative)",
        max_diff(&tf.b, &exact.b) / scale,
        3.4e-3,
        7e-3,
    );
    let text = std::fs::read_to_string(world_path("data/classic/pendulum_arx_model.toml")).unwrap();
    assert_eq!(
        text,
        id.model.to_toml().unwrap(),
        "rerun identify and copy its model.toml"
    );
}

#[test]
fn the_pendulum_classic_step_model_is_this_worlds_experiment() {
    let study = common::load("pendulum_classic.toml", &[]);
    let id = identify(study.scenario(), study.rig()).unwrap();
    let text =
        std::fs::read_to_string(world_path("data/classic/pendulum_step_model.toml")).unwrap();
    assert_eq!(
        text,
        id.model.to_toml().unwrap(),
        "rerun identify and copy its model.toml"
    );
    let gain = id.model.fit["gain"];
    at_most(
        "static gain vs 1 / (m g l)",
        (gain * 9.8 - 1.0).abs(),
        2.6e-4,
        1e-3,
    );
}

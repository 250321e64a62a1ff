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
    // I q'' = u - m g l q - b q', I = m l^2 + 1e-5, m g l = 9.8, b = 0.3; output q.
    let (inertia, mgl, b) = (1.0 + 1e-5, 9.8, 0.3);
    let ss = StateSpace {
        a: DMatrix::from_row_slice(2, 2, &[0.0, 1.0, -mgl / inertia, -b / inertia]),
        b: DMatrix::from_row_slice(2, 1, &[0.0, 1.0 / inertia]),
        c: DMatrix::from_row_slice(1, 2, &[1.0, 0.0]),
    };
    let expect = ss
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

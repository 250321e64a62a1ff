//! A model error inside a controller gives that controller's fallback step and a counted
//! `model_error` status, never a panic: nmpc and mpc (adaptive, linearising every step) on the
//! cart-pendulum whose model fails on demand.

use mpc_controllers::control::mpc::{Mpc, MpcSettings};
use mpc_controllers::control::nmpc::{Nmpc, NmpcSettings};
use mpc_controllers::model::Dynamics;
use mpc_controllers::models::CartPendulum;
use mpc_controllers::testing::{FailingModel, Failure};
use mpc_controllers::{Controller, Observation, Preview, Signals, SolveStatus};
use nalgebra::DVector;

const PERIOD: f64 = 0.05;

fn signals(reference: &[&str]) -> Signals {
    Signals {
        measured: ["cart.q", "cart.v", "pole.q", "pole.v"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        reference: reference.iter().map(|s| s.to_string()).collect(),
        actuated: vec!["cart".into()],
        effort_limit: vec![3.0],
        period: PERIOD,
    }
}

fn preview(values: DVector<f64>, n: usize) -> Preview {
    Preview {
        dt: PERIOD,
        values: vec![values; n],
    }
}

fn is_model_error(status: &SolveStatus, applied: &str) -> bool {
    matches!(status, SolveStatus::ModelError(r)
        if r.contains(&FailingModel::<CartPendulum>::error().to_string()) && r.contains(applied))
}

#[test]
fn nmpc_falls_back_along_its_plan_on_a_model_error() {
    let settings: NmpcSettings = toml::from_str(
        "mode = \"rti\"\nnp = 20\ntrack = [\"cart.q\", \"pole.q\"]\nq = [10, 10]\nr = [0.01]",
    )
    .unwrap();
    let (model, switch) = FailingModel::new(CartPendulum::default());
    let mut c = Nmpc::new(&signals(&["cart.q", "pole.q"]), &settings, Box::new(model)).unwrap();
    let pv = preview(DVector::from_vec(vec![0.5, 0.0]), c.preview_len());
    let plant = CartPendulum::default();
    let mut x = DVector::from_vec(vec![0.0, 0.0, 0.05, 0.0]);
    let obs = |x: &DVector<f64>| Observation {
        y: x.clone(),
        x: x.clone(),
    };
    let good = c.step(0.0, &obs(&x), &pv).unwrap();
    assert_eq!(good.diag.status, SolveStatus::Solved);
    let plan = good.diag.planned_inputs.clone().unwrap();
    x = plant.step(&x, &good.u, PERIOD).unwrap();
    switch.set(Failure::Error);
    for k in 1..=2 {
        let cmd = c.step(k as f64 * PERIOD, &obs(&x), &pv).unwrap();
        let shifted = format!("previous plan shifted by {k}");
        assert!(
            is_model_error(&cmd.diag.status, &shifted),
            "{:?}",
            cmd.diag.status
        );
        assert_eq!(cmd.u[0], plan[(0, k)]);
        x = plant.step(&x, &cmd.u, PERIOD).unwrap();
    }
    switch.set(Failure::None);
    let cmd = c.step(3.0 * PERIOD, &obs(&x), &pv).unwrap();
    assert_eq!(cmd.diag.status, SolveStatus::Solved, "recovers");
    // Failing from the first step: no plan yet, so u_ref (0) clamped.
    let (model, switch) = FailingModel::new(CartPendulum::default());
    switch.set(Failure::Error);
    let mut c = Nmpc::new(&signals(&["cart.q", "pole.q"]), &settings, Box::new(model)).unwrap();
    let cmd = c.step(0.0, &obs(&x), &pv).unwrap();
    assert!(
        is_model_error(&cmd.diag.status, "u_ref"),
        "{:?}",
        cmd.diag.status
    );
    assert_eq!(cmd.u[0], 0.0);
}

#[test]
fn adaptive_mpc_falls_back_on_a_model_error() {
    let settings: MpcSettings = toml::from_str(
        r#"
        adapt = "linearize"
        np = 20
        track = ["cart.q", "pole.q"]
        q = [1, 1]
        r = [0.1]
        safe_input = [0.25]
        [model]
        source = "linearize"
        "#,
    )
    .unwrap();
    let (model, switch) = FailingModel::new(CartPendulum::default());
    let mut c = Mpc::new(&signals(&["cart.q"]), &settings, Some(Box::new(model))).unwrap();
    let pv = preview(DVector::from_element(1, 0.5), c.preview_len());
    let plant = CartPendulum::default();
    let mut x = DVector::zeros(4);
    let obs = |x: &DVector<f64>| Observation {
        y: x.clone(),
        x: DVector::zeros(0),
    };
    c.reset(&obs(&x));
    let good = c.step(0.0, &obs(&x), &pv).unwrap();
    assert_eq!(good.diag.status, SolveStatus::Solved);
    x = plant.step(&x, &good.u, PERIOD).unwrap();
    switch.set(Failure::Error);
    let cmd = c.step(PERIOD, &obs(&x), &pv).unwrap();
    assert!(
        is_model_error(&cmd.diag.status, "previous plan shifted by 1"),
        "{:?}",
        cmd.diag.status
    );
    switch.set(Failure::None);
    let cmd = c.step(2.0 * PERIOD, &obs(&x), &pv).unwrap();
    assert_eq!(cmd.diag.status, SolveStatus::Solved, "recovers");
    // Failing from the first step of a fresh controller: no plan, so the safe input.
    let (model, switch) = FailingModel::new(CartPendulum::default());
    let mut c = Mpc::new(&signals(&["cart.q"]), &settings, Some(Box::new(model))).unwrap();
    switch.set(Failure::Error);
    let cmd = c.step(0.0, &obs(&x), &pv).unwrap();
    assert!(
        is_model_error(&cmd.diag.status, "safe input"),
        "{:?}",
        cmd.diag.status
    );
    assert_eq!(cmd.u[0], 0.25);
}

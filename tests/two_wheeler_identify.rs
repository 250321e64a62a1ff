//! Closed-loop identification of the two-wheeler (`identify` with the `switching` experiment)
//! against the closed-form linearisation of the same robot: a planar wheeled inverted pendulum
//! with the URDF's masses and the world's motors (back EMF as damping, command held at 0).
//!
//! The paper's two-state model leaves out the wheel speed, which the voltage-driven motors' back
//! EMF couples into the tilt: its structure is exact on the plant with a stiff current-like
//! drive (2400 V behind 50 ohm: the same 48 A per unit command, 1 % of the back-EMF damping), so
//! it is checked there; on the world's own motors the three-state model (with the forward speed)
//! is checked, and the two-state figure is printed.

mod common;

use common::{at_most, load};
use mpc_testbed::identify::{identify, IdentifyError};
use nalgebra::{Matrix2, Matrix4, Vector2};

/// Continuous-time rates (1/s) of the linearisation about upright, state (x, v, pitch, rate).
fn linearisation_rates(res: f64) -> Vec<f64> {
    let (mb, l, ib, mw, r, iw, g) = (30.0, 0.4, 2.25, 2.5, 0.15, 0.028125, 9.81);
    let (k, n, eta) = (0.07, 12.0, 0.9);
    let m = Matrix2::new(
        mb + 2.0 * (mw + iw / (r * r)),
        mb * l,
        mb * l,
        ib + mb * l * l,
    );
    let minv = m.try_inverse().unwrap();
    // Two wheels: torque -c_w (v / r - rate) on the wheels, its reaction on the body.
    let cw = 2.0 * n * eta * k * k * n / res;
    let map = minv * Vector2::new(1.0 / r, -1.0);
    let grav = minv * Vector2::new(0.0, mb * g * l);
    let mut a = Matrix4::zeros();
    a[(0, 1)] = 1.0;
    a[(2, 3)] = 1.0;
    for (row, i) in [(1, 0), (3, 1)] {
        a[(row, 1)] = -cw * map[i] / r;
        a[(row, 3)] = cw * map[i];
        a[(row, 2)] = grav[i];
    }
    a.complex_eigenvalues().iter().map(|c| c.re).collect()
}

/// The identified unstable rate (1/s) and the fit figures of the world with `set`.
fn identified(set: &[&str]) -> (f64, std::collections::BTreeMap<String, f64>) {
    let study = load("two_wheeler_kick.toml", set);
    let id = identify(study.scenario(), study.rig()).unwrap_or_else(|e| panic!("{e}"));
    let m = id.model.tilt.unwrap();
    println!("identified {m:?}, poles {:?}", m.poles());
    println!("fit {:?}", id.model.fit);
    let rate = m
        .dominant_real_pole()
        .map(|p| p.ln() / study.scenario().period)
        .unwrap_or(f64::NAN);
    (rate, id.model.fit)
}

#[test]
fn the_switching_experiment_recovers_the_unstable_pole() {
    let mut stiff: Vec<String> = ["wheel_left", "wheel_right"]
        .iter()
        .flat_map(|w| {
            [
                format!("plant.motor.{w}.voltage=2400.0"),
                format!("plant.motor.{w}.resistance=50.0"),
            ]
        })
        .collect();
    stiff.push("identify.experiment.states=2".into());
    let set: Vec<&str> = stiff.iter().map(String::as_str).collect();
    let (rate, fit) = identified(&set);
    let truth = linearisation_rates(50.0)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    println!("stiff drive: unstable rate identified {rate:.4} /s, linearisation {truth:.4} /s");
    at_most(
        "relative error of the identified unstable pole (rate, 1/s)",
        (rate / truth - 1.0).abs(),
        0.05,
        0.10,
    );
    println!(
        "validation fit of 30-step simulations on PD data: {:.1} % (prediction-error fit {:.1} %)",
        fit["nrmse_validation"], fit["nrmse_validation_prediction_error_fit"]
    );
    assert!(fit["cost_output_error_fit"] <= fit["cost_prediction_error_fit"]);
}

#[test]
fn on_the_voltage_driven_motors_the_speed_state_recovers_the_pole() {
    let truth = linearisation_rates(0.5)
        .into_iter()
        .fold(f64::NEG_INFINITY, f64::max);
    let (rate, fit) = identified(&[]);
    println!(
        "voltage drive, 3 states: unstable rate identified {rate:.4} /s, linearisation {truth:.4} /s, validation fit {:.1} % (prediction-error fit {:.1} %)",
        fit["nrmse_validation"], fit["nrmse_validation_prediction_error_fit"]
    );
    at_most(
        "3 states, voltage drive: relative error of the unstable pole (rate, 1/s)",
        (rate / truth - 1.0).abs(),
        1.35e-3,
        0.10,
    );
    assert!(fit["cost_output_error_fit"] <= fit["cost_prediction_error_fit"]);
    // The two-state model on the same data: back EMF shapes the tilt through a state it lacks.
    let (rate2, fit2) = identified(&["identify.experiment.states=2"]);
    println!(
        "voltage drive, 2 states: unstable rate identified {rate2:.4} /s (NaN: complex poles), validation fit {:.1} %",
        fit2["nrmse_validation"]
    );
}

#[test]
fn the_worlds_tilt_model_is_what_identify_writes() {
    let study = load("two_wheeler_kick.toml", &[]);
    let id = identify(study.scenario(), study.rig()).unwrap_or_else(|e| panic!("{e}"));
    let ours = id.model.tilt.unwrap();
    let file = mpc_testbed::world::model_file::ModelFile::read(
        &common::root().join("worlds/data/two_wheeler/tilt_model.toml"),
    )
    .unwrap();
    let world = study.scenario().world.controller.tilt_mpc.clone().unwrap();
    assert_eq!(world.model, file.tilt.unwrap(), "the world reads the file");
    for (a, b) in ours.a.iter().flatten().zip(world.model.a.iter().flatten()) {
        assert!((a - b).abs() <= 1e-9 * b.abs().max(1.0), "{ours:?} vs {:?}: rerun `mpc-testbed identify worlds/two_wheeler_kick.toml` and copy its model.toml", world.model);
    }
}

const FALLS: [&str; 2] = [
    "identify.experiment.high=0.02",
    "identify.experiment.low=0.01",
];

#[test]
fn an_experiment_that_falls_too_early_is_a_failed_identification_naming_the_key() {
    let study = load("two_wheeler_kick.toml", &FALLS);
    let e = identify(study.scenario(), study.rig()).unwrap_err();
    let text = e.to_string();
    for want in [
        "identify.duration",
        "fell over",
        "base.pitch",
        "the fit needs",
    ] {
        assert!(text.contains(want), "{want} not in: {text}");
    }
    let IdentifyError::Failed { u, y, .. } = e else {
        panic!("not a failed experiment: {text}");
    };
    // The record ends where the robot fell: past the fall limit, within the default 0.5 rad.
    assert_eq!(u.len(), y.len());
    assert!(!y.is_empty() && y.iter().all(|v| v.abs() <= 0.5), "{y:?}");
}

#[test]
fn the_cli_reports_it_as_a_failed_run_with_its_record() {
    let dir = tempfile::tempdir().unwrap();
    let out_dir = dir.path().join("id");
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_mpc-testbed"));
    cmd.arg("identify")
        .arg(common::root().join("worlds/two_wheeler_kick.toml"))
        .arg("--out")
        .arg(&out_dir);
    for s in FALLS {
        cmd.args(["--set", s]);
    }
    let out = cmd.output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("identify.duration"), "{stderr}");
    let status = std::fs::read_to_string(out_dir.join("status.txt")).unwrap();
    assert!(
        status.starts_with("failed: ") && status.contains("fell over"),
        "{status}"
    );
    let csv = std::fs::read_to_string(out_dir.join("response.csv")).unwrap();
    assert!(csv.lines().count() > 2, "{csv}");
    assert!(!out_dir.join("model.toml").exists());
}

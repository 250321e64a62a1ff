//! The heavy two-wheeler (worlds/two_wheeler_kick.toml): one physics step of the robot standing
//! on the ground (contacts, two DC motors), one control period (10 steps), and the
//! identification of the two-state tilt model from 60 s of data at 10 ms (prediction-error fit
//! and the output-error refinement over 30-step simulations, 3 Levenberg-Marquardt starts).
//! Run: `cargo bench --bench two_wheeler -- --warm-up-time 1 --measurement-time 3`.

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::tilt_mpc::{TiltMpc, TiltMpcSettings};
use mpc_controllers::iomodel::tilt::{
    fit_prediction_error, refine_output_error, OutputError, TiltData, TiltModel,
};
use mpc_controllers::{Controller, Observation, Preview, Signals};
use mpc_testbed::study::Study;
use nalgebra::DVector;
use std::hint::black_box;
use std::path::Path;

/// 60 s at 10 ms of a known unstable tilt model under the switching law, with a small
/// deterministic disturbance on the measured rate.
fn model() -> TiltModel {
    TiltModel {
        a: vec![vec![0.99, 0.55], vec![0.0099, 1.0]],
        b: vec![-0.3, -0.0015],
        delay: 4,
    }
}

fn data() -> TiltData {
    let m = model();
    let mut d = TiltData::default();
    let mut x: [f64; 3] = [0.0, 0.01, 0.0];
    let mut side: f64 = 1.0;
    for k in 0..6000 {
        let s = x[1] + 0.05 * x[0];
        if s > 0.005 {
            side = 1.0;
        } else if s < -0.005 {
            side = -1.0;
        }
        let u = side * if x[0].signum() == side { 0.2 } else { 0.1 };
        d.omega
            .push(x[0] + 2e-3 * ((k * 7919 % 101) as f64 / 50.0 - 1.0));
        d.phi.push(x[1]);
        d.u.push(u);
        x = m.step(&x, if k >= 4 { d.u[k - 4] } else { 0.0 });
    }
    d
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("two_wheeler");
    let world = Path::new(env!("CARGO_MANIFEST_DIR")).join("worlds/two_wheeler_kick.toml");
    let study = Study::load(&world, &[] as &[&str]).unwrap_or_else(|e| panic!("{e}"));
    let mut plant = study.rig().plant().unwrap();
    g.bench_function("plant_step_on_contact", |b| {
        b.iter(|| black_box(plant.step(black_box(&[0.0, 0.0]), &[])))
    });
    let mut plant = study.rig().plant().unwrap();
    g.bench_function("control_period_10_steps", |b| {
        b.iter(|| {
            for _ in 0..10 {
                black_box(plant.step(black_box(&[0.0, 0.0]), &[]));
            }
        })
    });
    let signals = Signals {
        measured: vec!["rate".into(), "tilt".into()],
        reference: vec![],
        actuated: vec!["left".into(), "right".into()],
        effort_limit: vec![1.0, 1.0],
        period: 0.01,
    };
    let settings = TiltMpcSettings {
        model: model(),
        tilt: "tilt".into(),
        rate: "rate".into(),
        velocity: None,
        joints: vec!["left".into(), "right".into()],
        n: 30,
        nu: 25,
        lambda: 0.055,
        scale: 180.0 / std::f64::consts::PI,
        setpoint: 0.0,
        speed: None,
    };
    let mut law = TiltMpc::new(&signals, &settings).unwrap();
    let obs = Observation {
        y: DVector::from_vec(vec![0.01, 0.02]),
        x: DVector::zeros(0),
    };
    let preview = Preview {
        dt: 0.01,
        values: vec![DVector::zeros(0)],
    };
    g.bench_function("tilt_mpc_step_n30_nu25", |b| {
        b.iter(|| black_box(law.step(0.0, black_box(&obs), &preview).unwrap()))
    });
    let d = data();
    let oe = OutputError {
        horizon: 30,
        stride: 10,
        starts: 3,
        iterations: 50,
        speed_weight: 0.0,
    };
    g.sample_size(10);
    g.bench_function("identify_tilt_model_60s", |b| {
        b.iter(|| {
            let pe = fit_prediction_error(black_box(&d), 4).unwrap();
            black_box(refine_output_error(&d, &pe, &oe).unwrap())
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);

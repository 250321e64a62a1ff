//! Rigid-body model speed on the free-floating planar satellite (3 bodies): ABA, RNEA, CRBA in f64
//! with a reused workspace, and one discrete RK4 step with its exact A and B by dual numbers.
//! Run: `cargo bench --bench model -- --warm-up-time 1 --measurement-time 3`.

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_testbed::model::*;
use mpc_testbed::robot::load_urdf;
use nalgebra::{DMatrix, Vector3};
use std::hint::black_box;
use std::path::Path;

fn satellite(root: RootJoint) -> Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets/planar_satellite.urdf");
    let robot = load_urdf(&path, &Default::default()).unwrap();
    Model::new(&robot, root)
        .unwrap()
        .with_gravity(Vector3::zeros())
}

fn state(model: &Model) -> (Vec<f64>, Vec<f64>) {
    let mut q = model.neutral();
    let n = model.nq;
    q[n - 2] = 0.4;
    q[n - 1] = -0.7;
    let v: Vec<f64> = (0..model.nv).map(|i| 0.1 * (i as f64 + 1.0)).collect();
    (q.as_slice().to_vec(), v)
}

fn bench(c: &mut Criterion) {
    for (label, root) in [
        ("floating", RootJoint::Floating),
        ("planar", RootJoint::Planar),
    ] {
        let model = satellite(root);
        let mut data = Data::<f64>::new(&model);
        let (q, v) = state(&model);
        let tau: Vec<f64> = (0..model.nv)
            .map(|i| if i >= model.root.nv() { 1.0 } else { 0.0 })
            .collect();
        let mut out = vec![0.0; model.nv];
        c.bench_function(&format!("aba/satellite_{label}"), |b| {
            b.iter(|| {
                aba(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&tau),
                    None,
                    &mut out,
                )
                .unwrap()
            })
        });
        c.bench_function(&format!("rnea/satellite_{label}"), |b| {
            b.iter(|| {
                rnea(
                    &model,
                    &mut data,
                    black_box(&q),
                    black_box(&v),
                    black_box(&tau),
                    None,
                    &mut out,
                )
                .unwrap()
            })
        });
        let mut m = DMatrix::zeros(model.nv, model.nv);
        c.bench_function(&format!("crba/satellite_{label}"), |b| {
            b.iter(|| crba(&model, &mut data, black_box(&q), &mut m).unwrap())
        });
        let x: Vec<f64> = q.iter().chain(&v).copied().collect();
        let u = [1.0, -0.5];
        let settings = StepSettings::default();
        let mut work = StateWork::<f64>::new(&model);
        let mut xn = vec![0.0; x.len()];
        c.bench_function(&format!("rk4_step/satellite_{label}"), |b| {
            b.iter(|| {
                discrete_step(
                    &model,
                    &mut work,
                    black_box(&x),
                    black_box(&u),
                    0.01,
                    settings,
                    &mut xn,
                )
                .unwrap()
            })
        });
        let mut jw = JacobianWork::new(&model);
        c.bench_function(&format!("rk4_step_with_exact_ab/satellite_{label}"), |b| {
            b.iter(|| {
                step_jacobians(
                    &model,
                    &mut jw,
                    black_box(&x),
                    black_box(&u),
                    0.01,
                    settings,
                )
                .unwrap()
            })
        });
        // the same through the model value, as the controllers call it (its own workspace)
        let rb = RigidBodyModel::new(model.clone())
            .with_step(settings)
            .unwrap();
        c.bench_function(&format!("linearize_state/satellite_{label}"), |b| {
            b.iter(|| {
                rb.try_linearize_state(black_box(&x), black_box(&u), Some(0.01))
                    .unwrap()
            })
        });
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

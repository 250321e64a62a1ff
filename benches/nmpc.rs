//! One `nmpc` step on the free-floating planar satellite of paper 003: N = 6, Nc = 2, 0.1 s,
//! |u| <= 100 N m, unit weights on the 10 states and the tip's x, y, vx, vy, the controller's model
//! RK4 with 4 substeps per period (exact Jacobians; against 256 substeps the step is within 6e-5
//! at 10 N m, see `tests/nmpc_satellite.rs`; 2 substeps: 1.1e-3, also timed). RTI and converged,
//! condensed (default) and sparse QPs. Each timed step is a step of a closed loop against the model along a
//! reachable moving reference (a warm start as in a run); only the controller's `step` is timed.
//! After the criterion runs, a breakdown (linearisation, QP, line search) over 200 loop steps is
//! printed from the controller's diagnostics.
//! Run: `cargo bench --bench nmpc -- --warm-up-time 1 --measurement-time 3`.

#[path = "../tests/common/satellite.rs"]
mod satellite;

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::nmpc::{Nmpc, NmpcFormulation, NmpcMode, NmpcSettings};
use mpc_controllers::model::Dynamics;
use mpc_controllers::{Command, Controller, Observation, Preview, Signals};
use mpc_testbed::model::RigidBodyModel;
use nalgebra::DVector;
use satellite::{reference, satellite, TIP_OUTPUTS};
use std::time::{Duration, Instant};

const PERIOD: f64 = 0.1;
const OUTPUTS: [&str; 4] = TIP_OUTPUTS;

fn controller(mode: NmpcMode, formulation: NmpcFormulation, substeps: usize) -> Nmpc {
    let model = satellite(substeps);
    let mut names = model.state_names();
    names.extend(OUTPUTS.iter().map(|s| s.to_string()));
    let signals = Signals {
        measured: names.clone(),
        reference: names.clone(),
        actuated: vec!["joint1".into(), "joint2".into()],
        effort_limit: vec![100.0, 100.0],
        period: PERIOD,
    };
    let settings = NmpcSettings {
        mode,
        formulation,
        np: 6,
        nc: Some(2),
        track: names,
        q: vec![1.0],
        r: vec![0.0],
        ..Default::default()
    };
    Nmpc::new(&signals, &settings, Box::new(model)).unwrap()
}

/// A closed loop of the controller against the model along the reference.
struct Loop {
    c: Nmpc,
    plant: RigidBodyModel,
    refs: Vec<DVector<f64>>,
    x: DVector<f64>,
    k: usize,
}

impl Loop {
    fn new(
        mode: NmpcMode,
        formulation: NmpcFormulation,
        substeps: usize,
        refs: Vec<DVector<f64>>,
    ) -> Self {
        let mut l = Loop {
            c: controller(mode, formulation, substeps),
            plant: satellite(4),
            x: DVector::zeros(10),
            refs,
            k: 0,
        };
        l.restart();
        l
    }

    fn restart(&mut self) {
        self.x = self.refs[0].rows(0, 10).into_owned();
        self.x[3] += 0.1;
        self.x[4] -= 0.1;
        self.k = 0;
        let obs = self.obs();
        self.c.reset(&obs);
        // The first step starts cold (it iterates); warm up past it.
        for _ in 0..3 {
            let cmd = self.step();
            self.advance(&cmd);
        }
    }

    fn obs(&self) -> Observation {
        Observation {
            y: DVector::zeros(0),
            x: self.x.clone(),
        }
    }

    fn step(&mut self) -> Command {
        let n = self.c.preview_len();
        let pv = Preview {
            dt: PERIOD,
            values: (0..n)
                .map(|i| self.refs[(self.k + i).min(self.refs.len() - 1)].clone())
                .collect(),
        };
        let obs = self.obs();
        self.c.step(self.k as f64 * PERIOD, &obs, &pv).unwrap()
    }

    fn advance(&mut self, cmd: &Command) {
        self.x = self.plant.step(&self.x, &cmd.u, PERIOD).unwrap();
        self.k += 1;
        if self.k + 10 >= self.refs.len() {
            self.restart();
        }
    }

    /// `iters` timed controller steps.
    fn timed(&mut self, iters: u64) -> Duration {
        let mut total = Duration::ZERO;
        for _ in 0..iters {
            let obs = self.obs();
            let n = self.c.preview_len();
            let pv = Preview {
                dt: PERIOD,
                values: (0..n)
                    .map(|i| self.refs[(self.k + i).min(self.refs.len() - 1)].clone())
                    .collect(),
            };
            let t0 = Instant::now();
            let cmd = self.c.step(self.k as f64 * PERIOD, &obs, &pv).unwrap();
            total += t0.elapsed();
            self.advance(&cmd);
        }
        total
    }
}

fn bench(c: &mut Criterion) {
    // 600 s of reference: a loop restarts (cold) only when it runs out.
    let refs = reference(6000, PERIOD);
    let cases = [
        ("rti", NmpcMode::Rti, NmpcFormulation::Condensed, 4),
        (
            "converged",
            NmpcMode::Converged,
            NmpcFormulation::Condensed,
            4,
        ),
        ("rti_sparse", NmpcMode::Rti, NmpcFormulation::Sparse, 4),
        (
            "converged_sparse",
            NmpcMode::Converged,
            NmpcFormulation::Sparse,
            4,
        ),
        (
            "rti_2_substeps",
            NmpcMode::Rti,
            NmpcFormulation::Condensed,
            2,
        ),
        (
            "converged_2_substeps",
            NmpcMode::Converged,
            NmpcFormulation::Condensed,
            2,
        ),
    ];
    for (label, mode, form, sub) in cases {
        let mut l = Loop::new(mode, form, sub, refs.clone());
        c.bench_function(&format!("nmpc_step/satellite_{label}"), |b| {
            b.iter_custom(|iters| l.timed(iters))
        });
    }
    // The model work of one linearisation at the controller's step (6 stage Jacobians with the
    // output Jacobian, plus the terminal output Jacobian with the continuous one), and its parts.
    let m = satellite(4);
    let (xs, us): (Vec<f64>, Vec<f64>) = (
        refs[300].rows(0, 10).iter().copied().collect(),
        vec![1.0, -0.5],
    );
    let mut jw = mpc_testbed::model::JacobianWork::new(m.model());
    c.bench_function("nmpc_parts/satellite_step_jacobians", |b| {
        b.iter(|| {
            mpc_testbed::model::step_jacobians(
                m.model(),
                &mut jw,
                std::hint::black_box(&xs),
                &us,
                PERIOD,
                m.step_settings(),
            )
        })
    });
    c.bench_function("nmpc_parts/satellite_output_jacobian", |b| {
        b.iter(|| {
            mpc_testbed::model::output_jacobian(m.model(), std::hint::black_box(&xs), m.outputs())
        })
    });
    let x = refs[300].rows(0, 10).into_owned();
    let u = DVector::from_vec(vec![1.0, -0.5]);
    c.bench_function("nmpc_parts/satellite_stage_linearize", |b| {
        b.iter(|| {
            m.linearize(std::hint::black_box(&x), &u, Some(PERIOD))
                .unwrap()
        })
    });
    c.bench_function("nmpc_parts/satellite_terminal_linearize", |b| {
        b.iter(|| m.linearize(std::hint::black_box(&x), &u, None).unwrap())
    });
    c.bench_function("nmpc_parts/satellite_step", |b| {
        b.iter(|| m.step(std::hint::black_box(&x), &u, PERIOD))
    });
    // Breakdown from the diagnostics.
    for (label, mode, form, sub) in cases {
        let mut l = Loop::new(mode, form, sub, refs.clone());
        let (mut t, mut parts, mut it, mut qpit, n) = (0.0, [0.0; 3], 0.0, 0.0, 200);
        for _ in 0..n {
            let cmd = l.step();
            t += cmd.diag.solve_time.as_secs_f64();
            it += cmd.diag.iterations as f64;
            let get = |list: &[(&str, f64)], name: &str| {
                list.iter().find(|e| e.0 == name).map_or(0.0, |e| e.1)
            };
            qpit += get(&cmd.diag.extra, "qp_iterations");
            for (p, name) in parts.iter_mut().zip(["linearize", "qp", "line_search"]) {
                *p += get(&cmd.diag.timings, name);
            }
            l.advance(&cmd);
        }
        let us = |v: f64| v / n as f64 * 1e6;
        println!(
            "nmpc breakdown {label}: step {:.0} us = linearize {:.0} + QP {:.0} + line search {:.0} + \
             rest {:.0}; SQP iterations {:.2}, QP iterations {:.1} per step",
            us(t),
            us(parts[0]),
            us(parts[1]),
            us(parts[2]),
            us(t - parts.iter().sum::<f64>()),
            it / n as f64,
            qpit / n as f64
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

//! Paper 004's effort table as ours: one controller step on the unicycle (Euler, T = 0.1 s) along
//! the stand-in reference of worlds/data/mobile (v_r = 0.375 - 0.125 cos(2 pi t / 35),
//! omega_r = 0.6 sin(2 pi t / 35), from (0, 0, 0)), the robot from (0, -1, pi/2), Q = diag(1, 1,
//! 0.5), R = 0.1 I on u - u_r, |v| <= 0.6, |omega| <= 1.5; N = 5, 10, 15.
//!
//! - criterion `unicycle/nmpc_n{N}`: a step of `nmpc` (converged SQP, KKT 1e-6), each timed step
//!   a step of a closed loop against the model (warm start as in a run; the loop restarts from
//!   the offset start every 700 steps).
//! - after criterion: over whole 70 s loops, the median and p99 of the step's wall time and the
//!   mean SQP iterations per step, printed as the table of docs/performance.md.
//!
//! Run: `cargo bench -p mpc-controllers --bench unicycle -- --warm-up-time 1 --measurement-time 3`.

use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::nmpc::{Nmpc, NmpcMode, NmpcSettings};
use mpc_controllers::model::Dynamics;
use mpc_controllers::models::{Unicycle, UnicycleMethod};
use mpc_controllers::{Controller, Observation, Preview, Signals};
use nalgebra::DVector;
use std::f64::consts::PI;
use std::time::Instant;

const T: f64 = 0.1;
const STEPS: usize = 700;
const NAMES: [&str; 5] = ["base.x", "base.y", "base.yaw", "v.u", "omega.u"];

/// The reference `[x, y, theta, v, omega]` at the control samples, to `STEPS + 16` samples
/// (integrated at 1 ms with the inputs at each millisecond's midpoint, as the world's file).
fn reference() -> Vec<DVector<f64>> {
    let inputs = |t: f64| {
        DVector::from_vec(vec![
            0.375 - 0.125 * (2.0 * PI * t / 35.0).cos(),
            0.6 * (2.0 * PI * t / 35.0).sin(),
        ])
    };
    let m = Unicycle::new(UnicycleMethod::Rk4);
    let mut x = DVector::zeros(3);
    let mut out = Vec::new();
    for k in 0..STEPS + 16 {
        let t = k as f64 * T;
        let u = inputs(t);
        out.push(DVector::from_vec(vec![x[0], x[1], x[2], u[0], u[1]]));
        for j in 0..100 {
            x = m
                .step(&x, &inputs(t + (j as f64 + 0.5) * 1e-3), 1e-3)
                .unwrap();
        }
    }
    out
}

fn signals() -> Signals {
    Signals {
        measured: NAMES[..3].iter().map(|s| s.to_string()).collect(),
        reference: NAMES.iter().map(|s| s.to_string()).collect(),
        actuated: vec!["v".into(), "omega".into()],
        effort_limit: vec![1.0, 2.0],
        period: T,
    }
}

fn nmpc(n: usize) -> Box<dyn Controller> {
    let s = NmpcSettings {
        mode: NmpcMode::Converged,
        np: n,
        track: NAMES[..3].iter().map(|s| s.to_string()).collect(),
        q: vec![1.0, 1.0, 0.5],
        r: vec![0.1, 0.1],
        feedforward: vec!["v.u".into(), "omega.u".into()],
        u_min: Some(vec![-0.6, -1.5]),
        u_max: Some(vec![0.6, 1.5]),
        kkt_tolerance: 1e-6,
        ..Default::default()
    };
    Box::new(
        Nmpc::new(
            &signals(),
            &s,
            Box::new(Unicycle::new(UnicycleMethod::Euler)),
        )
        .unwrap(),
    )
}

/// A closed loop of a controller against the Euler unicycle along the reference.
struct Loop {
    c: Box<dyn Controller>,
    refs: Vec<DVector<f64>>,
    n: usize,
    x: DVector<f64>,
    k: usize,
    model: Unicycle,
}

impl Loop {
    fn new(c: Box<dyn Controller>, n: usize, refs: Vec<DVector<f64>>) -> Loop {
        let mut l = Loop {
            c,
            refs,
            n,
            x: DVector::zeros(3),
            k: 0,
            model: Unicycle::new(UnicycleMethod::Euler),
        };
        l.restart();
        l
    }

    fn restart(&mut self) {
        self.x = DVector::from_vec(vec![0.0, -1.0, PI / 2.0]);
        self.k = 0;
        self.c.reset(&self.obs());
    }

    fn obs(&self) -> Observation {
        Observation {
            x: self.x.clone(),
            y: self.x.clone(),
        }
    }

    /// One timed step: (seconds, SQP iterations).
    fn step(&mut self) -> (f64, u32) {
        if self.k == STEPS {
            self.restart();
        }
        let preview = Preview {
            dt: T,
            values: self.refs[self.k..self.k + self.n + 1].to_vec(),
        };
        let obs = self.obs();
        let t0 = Instant::now();
        let cmd = self
            .c
            .step(self.k as f64 * T, &obs, &preview)
            .expect("a step");
        let dt = t0.elapsed().as_secs_f64();
        self.x = self.model.step(&self.x, &cmd.u, T).unwrap();
        self.k += 1;
        (dt, cmd.diag.iterations)
    }
}

const HORIZONS: [usize; 3] = [5, 10, 15];

fn bench(c: &mut Criterion) {
    let refs = reference();
    let mut g = c.benchmark_group("unicycle");
    for n in HORIZONS {
        let mut l = Loop::new(nmpc(n), n, refs.clone());
        g.bench_function(format!("nmpc_n{n}"), |b| b.iter(|| l.step()));
    }
    g.finish();
    println!("\n| controller | N | median (us) | p99 (us) | iterations per step |");
    println!("|---|---|---|---|---|");
    for n in HORIZONS {
        let mut l = Loop::new(nmpc(n), n, refs.clone());
        let mut times = Vec::new();
        let mut iters = 0u64;
        for _ in 0..3 * STEPS {
            let (t, i) = l.step();
            times.push(t);
            iters += u64::from(i);
        }
        times.sort_by(f64::total_cmp);
        let q = |p: f64| times[((times.len() - 1) as f64 * p).round() as usize] * 1e6;
        println!(
            "| nmpc | {n} | {:.1} | {:.1} | {:.2} |",
            q(0.5),
            q(0.99),
            iters as f64 / times.len() as f64
        );
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);

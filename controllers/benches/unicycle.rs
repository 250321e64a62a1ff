//! Paper 004's effort table as ours: one controller step on the unicycle (Euler, T = 0.1 s) along
//! the stand-in reference of worlds/data/mobile (v_r = 0.375 - 0.125 cos(2 pi t / 35),
//! omega_r = 0.6 sin(2 pi t / 35), from (0, 0, 0)), the robot from (0, -1, pi/2), Q = diag(1, 1,
//! 0.5), R = 0.1 I on u - u_r, |v| <= 0.6, |omega| <= 1.5; N = 5, 10, 15.
//!
//! - criterion `unicycle/nmpc_n{N}`: a step of `nmpc` (converged SQP, KKT 1e-6);
//!   `unicycle/lmpc_n{N}`: a step of `mpc` with `adapt = "reference"` (N linearisations, the
//!   horizon's QP on `qp.dense_solver = "riccati"`: its sparse form by the Riccati active set);
//!   `unicycle/lmpc_condensed_n{N}`: the same on the default dense solver (the QP condensed,
//!   the dual active set). Each timed step is a step of a closed loop against
//!   the model (warm start as in a run; the loop restarts from the offset start every 700 steps).
//! - after criterion: over whole 70 s loops, the median and p99 of the step's wall time and the
//!   mean SQP iterations per step, printed as the table of docs/performance.md.
//!
//! Run: `cargo bench -p mpc-controllers --bench unicycle -- --warm-up-time 1 --measurement-time 3`.

use criterion::{criterion_group, Criterion};
use mpc_controllers::control::mpc::{Mpc, MpcSettings};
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

fn lmpc(n: usize) -> Box<dyn Controller> {
    lmpc_on(n, "riccati")
}

/// `lmpc` on the condensed QP and the dense active set (the path before the Riccati one).
fn lmpc_condensed(n: usize) -> Box<dyn Controller> {
    lmpc_on(n, "active_set")
}

fn lmpc_on(n: usize, solver: &str) -> Box<dyn Controller> {
    let s: MpcSettings = toml::from_str(&format!(
        r#"
        adapt = "reference"
        np = {n}
        formulation = "condensed"
        track = ["base.x", "base.y", "base.yaw"]
        q = [1.0, 1.0, 0.5]
        r = [0.1, 0.1]
        feedforward = ["v.u", "omega.u"]
        u_min = [-0.6, -1.5]
        u_max = [0.6, 1.5]
        [model]
        source = "linearize"
        [qp]
        dense_solver = "{solver}"
        "#
    ))
    .unwrap();
    let m = Box::new(Unicycle::new(UnicycleMethod::Euler));
    Box::new(Mpc::new(&signals(), &s, Some(m)).unwrap())
}

type Make = fn(usize) -> Box<dyn Controller>;
const CONTROLLERS: [(&str, Make); 3] = [
    ("nmpc", nmpc),
    ("lmpc", lmpc),
    ("lmpc_condensed", lmpc_condensed),
];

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

/// The environment variable that makes the bench binary count instead of time: `name:N` runs
/// one 70 s loop of that controller, its steps inside [`counted_step`] (what callgrind counts).
const COUNT_VAR: &str = "UNICYCLE_COUNT_ONLY";

/// One controller step, not inlined so that callgrind can collect inside it alone.
#[inline(never)]
fn counted_step(l: &mut Loop) -> (f64, u32) {
    l.step()
}

/// Instructions per step of each controller and horizon, by callgrind on this binary in
/// [`COUNT_VAR`] mode (collection only inside [`counted_step`]); `None` without valgrind.
fn instructions_per_step(name: &str, n: usize) -> Option<f64> {
    let exe = std::env::current_exe().ok()?;
    let out = std::env::temp_dir().join(format!("unicycle-callgrind-{name}-{n}.out"));
    let status = std::process::Command::new("valgrind")
        .arg("--tool=callgrind")
        .arg(format!("--callgrind-out-file={}", out.display()))
        .arg("--toggle-collect=*counted_step*")
        .arg(&exe)
        .env(COUNT_VAR, format!("{name}:{n}"))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .ok()?;
    let text = std::fs::read_to_string(&out).ok()?;
    let _ = std::fs::remove_file(&out);
    if !status.success() {
        return None;
    }
    let total: f64 = text
        .lines()
        .find_map(|l| {
            l.strip_prefix("summary:")
                .or_else(|| l.strip_prefix("totals:"))
        })?
        .split_whitespace()
        .next()?
        .parse()
        .ok()?;
    Some(total / STEPS as f64)
}

/// [`COUNT_VAR`] mode: one loop of `STEPS` counted steps.
fn count_only(spec: &str) {
    let (name, n) = spec.split_once(':').expect("name:N");
    let n: usize = n.parse().expect("N");
    let make = CONTROLLERS
        .iter()
        .find(|c| c.0 == name)
        .expect("a controller name")
        .1;
    let mut l = Loop::new(make(n), n, reference());
    for _ in 0..STEPS {
        counted_step(&mut l);
    }
}

/// The thread's CPU time in seconds (unaffected by other processes on a loaded machine).
fn thread_cpu() -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes the timespec it is given.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as f64 + ts.tv_nsec as f64 * 1e-9
}

fn bench(c: &mut Criterion) {
    let refs = reference();
    let mut g = c.benchmark_group("unicycle");
    for (name, make) in CONTROLLERS {
        for n in HORIZONS {
            let mut l = Loop::new(make(n), n, refs.clone());
            g.bench_function(format!("{name}_n{n}"), |b| b.iter(|| l.step()));
        }
    }
    g.finish();
    if std::env::args().any(|a| a == "--profile-time") {
        return;
    }
    table(&refs);
}

/// The effort table over whole 70 s loops: per step the wall time's median and p99, the
/// thread CPU time's median, the iterations, and callgrind's instruction count.
fn table(refs: &[DVector<f64>]) {
    println!();
    println!("| controller | N | median (us) | p99 (us) | CPU median (us) | iterations per step | instructions per step |");
    println!("|---|---|---|---|---|---|---|");
    // Criterion's filter (a free argument with a letter, not a flag's number) selects rows too.
    let filters: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| !a.starts_with('-') && a.chars().any(char::is_alphabetic))
        .collect();
    for ((name, make), n) in CONTROLLERS.iter().flat_map(|c| HORIZONS.map(|n| (*c, n))) {
        let id = format!("{name}_n{n}");
        if !filters.is_empty() && !filters.iter().any(|f| id.contains(f.as_str())) {
            continue;
        }
        let mut l = Loop::new(make(n), n, refs.to_vec());
        let mut wall = Vec::new();
        let mut cpu = Vec::new();
        let mut iters = 0u64;
        for _ in 0..3 * STEPS {
            let c0 = thread_cpu();
            let (t, i) = l.step();
            cpu.push(thread_cpu() - c0);
            wall.push(t);
            iters += u64::from(i);
        }
        wall.sort_by(f64::total_cmp);
        cpu.sort_by(f64::total_cmp);
        let q = |v: &[f64], p: f64| v[((v.len() - 1) as f64 * p).round() as usize] * 1e6;
        let count = instructions_per_step(name, n)
            .map(|c| format!("{:.0}", c))
            .unwrap_or_else(|| "- (no valgrind)".into());
        println!(
            "| {name} | {n} | {:.1} | {:.1} | {:.1} | {:.2} | {count} |",
            q(&wall, 0.5),
            q(&wall, 0.99),
            q(&cpu, 0.5),
            iters as f64 / wall.len() as f64
        );
    }
}

criterion_group!(benches, bench);

fn main() {
    if let Ok(spec) = std::env::var(COUNT_VAR) {
        count_only(&spec);
        return;
    }
    benches();
    Criterion::default().configure_from_args().final_summary();
}

//! Benchmarks of the classic predictive controllers (plant `A = 1 - 1.2 z^-1 + 0.32 z^-2`,
//! `B = 1 + 0.3 z^-1`, delay 1; the loop closed on the same discrete plant inside the iteration,
//! which costs a few nanoseconds).
//!
//! - `classic_law/<kind>`: one `Controller::step` without constraints and without the plan
//!   diagnostics (`predictions = false`): the precomputed gain row applied to the reference and
//!   the free response. DMC and GPC `N2 = 30`, `Nu = 10` (DMC's step response 60 samples); MAC
//!   `P = 30`; EPSAC `N2 = 30`, `Nu = 1`; EHAC `N = 5`; PFC two points, step + ramp.
//! - `classic_plan/{dmc,gpc}`: the same with the plan and predictions computed for the
//!   diagnostics (`predictions = true`, the default).
//! - `classic_constrained/{dmc,gpc}`: `N2 = 30`, `Nu = 10`, bounds on `u`, `Delta u` and `y`
//!   (50 QP rows: 10 move, 10 input, 30 output), in closed loop with a square-wave setpoint that
//!   keeps bounds active in most steps (the QP is skipped when the unconstrained moves are
//!   feasible); the dual active set (default), and `_ipm` with the dense interior point.
//! - `classic_constrained_first/{dmc,gpc}[_ipm]`: the same controller reset and stepped from rest
//!   towards the setpoint every iteration: a QP with active move bounds every time.
//! - `arx/second_order_2000`: least-squares ARX fit (na = nb = 2) of 2000 samples.
use criterion::{criterion_group, criterion_main, Criterion};
use mpc_controllers::control::classic::{
    Basis, Constraints, Dmc, DmcSettings, Ehac, EhacSettings, EhacStrategy, Epsac, EpsacSettings,
    Gpc, GpcSettings, Mac, MacSettings, PerChannel, Pfc, PfcModel, PfcSettings, QpMethod,
};
use mpc_controllers::iomodel::{
    fit_arx, poly, Carima, ImpulseResponse, StepResponse, TransferFunction,
};
use mpc_controllers::{Controller, Observation, Preview, Signals};
use nalgebra::DVector;
use std::hint::black_box;

const A: [f64; 3] = [1.0, -1.2, 0.32];
const B: [f64; 2] = [1.0, 0.3];

fn signals() -> Signals {
    Signals {
        measured: vec!["y".into()],
        reference: vec!["y".into()],
        actuated: vec!["u".into()],
        effort_limit: vec![f64::INFINITY],
        period: 1.0,
    }
}

fn model() -> Carima {
    Carima::siso(A.to_vec(), B.to_vec(), 1, vec![]).unwrap()
}

/// The plant `A Delta y = B Delta u` (no noise) in closed loop with `ctrl`.
struct Loop {
    ctrl: Box<dyn Controller>,
    at: Vec<f64>,
    y: [f64; 3],
    du: [f64; 2],
    u: f64,
    k: usize,
    obs: Observation,
    previews: [Preview; 2],
}

impl Loop {
    fn new(ctrl: Box<dyn Controller>, levels: [f64; 2]) -> Self {
        let len = ctrl.preview_len();
        let previews = levels.map(|r| Preview {
            dt: 1.0,
            values: vec![DVector::from_element(1, r); len],
        });
        Loop {
            ctrl,
            at: poly::mul(&A, &poly::DELTA),
            y: [0.0; 3],
            du: [0.0; 2],
            u: 0.0,
            k: 0,
            obs: Observation {
                y: DVector::zeros(1),
                x: DVector::zeros(0),
            },
            previews,
        }
    }

    fn step(&mut self) -> f64 {
        let y = -self.at[1] * self.y[0] - self.at[2] * self.y[1] - self.at[3] * self.y[2]
            + B[0] * self.du[0]
            + B[1] * self.du[1];
        self.y = [y, self.y[0], self.y[1]];
        self.obs.y[0] = y;
        let p = &self.previews[(self.k / 40) % 2];
        self.k += 1;
        let u = self.ctrl.step(0.0, &self.obs, p).unwrap().u[0];
        self.du = [u - self.u, self.du[0]];
        self.u = u;
        u
    }
}

fn bench(c: &mut Criterion) {
    let dmc_with = |predictions: bool, constraints: Constraints, method: QpMethod| {
        let mut s = DmcSettings::new(StepResponse::from_carima(&model(), 60, 80).unwrap());
        (s.n2, s.nu, s.predictions, s.constraints) = (30, 10, predictions, constraints);
        s.qp_method = method;
        Box::new(Dmc::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let gpc_with = |predictions: bool, constraints: Constraints, method: QpMethod| {
        let mut s = GpcSettings::new(model());
        (s.n2, s.nu, s.predictions, s.constraints) = (30, 10, predictions, constraints);
        s.qp_method = method;
        Box::new(Gpc::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let dmc = |p: bool, c: Constraints| dmc_with(p, c, QpMethod::ActiveSet);
    let gpc = |p: bool, c: Constraints| gpc_with(p, c, QpMethod::ActiveSet);
    let ipm = QpMethod::InteriorPoint;
    let tf = TransferFunction::new(B.to_vec(), A.to_vec(), 1).unwrap();
    let mac = {
        let mut s = MacSettings::new(ImpulseResponse::from_carima(&model(), 60, 80).unwrap());
        (s.n2, s.predictions) = (30, false);
        Box::new(Mac::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let epsac = {
        let mut s = EpsacSettings::new(tf.clone());
        (s.n2, s.nu, s.predictions) = (30, 1, false);
        Box::new(Epsac::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let ehac = {
        let s = EhacSettings {
            model: tf,
            n: 5,
            strategy: EhacStrategy::MinIncrements,
            reference: Default::default(),
            signals: Default::default(),
            constraints: Default::default(),
        };
        Box::new(Ehac::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let pfc = {
        let s = PfcSettings {
            model: PfcModel::FirstOrder {
                gain: 10.8,
                time_constant: 4.0,
                delay: 0,
            },
            basis: vec![Basis::Step, Basis::Ramp],
            coincidence: vec![3, 8],
            reference: Default::default(),
            signals: Default::default(),
            constraints: Default::default(),
        };
        Box::new(Pfc::new(&signals(), &s).unwrap()) as Box<dyn Controller>
    };
    let laws: Vec<(&str, Box<dyn Controller>)> = vec![
        ("classic_law/dmc", dmc(false, Constraints::default())),
        ("classic_law/gpc", gpc(false, Constraints::default())),
        ("classic_law/mac", mac),
        ("classic_law/pfc", pfc),
        ("classic_law/epsac", epsac),
        ("classic_law/ehac", ehac),
        ("classic_plan/dmc", dmc(true, Constraints::default())),
        ("classic_plan/gpc", gpc(true, Constraints::default())),
    ];
    for (name, ctrl) in laws {
        let mut lp = Loop::new(ctrl, [1.0, -0.5]);
        c.bench_function(name, |b| b.iter(|| black_box(lp.step())));
    }
    let bounds = || Constraints {
        u_min: Some(PerChannel::All(-0.1)),
        u_max: Some(PerChannel::All(0.15)),
        du_max: Some(PerChannel::All(0.03)),
        y_min: Some(PerChannel::All(-0.6)),
        y_max: Some(PerChannel::All(1.05)),
    };
    for (name, ctrl) in [
        ("classic_constrained/dmc", dmc(false, bounds())),
        ("classic_constrained/gpc", gpc(false, bounds())),
        (
            "classic_constrained/dmc_ipm",
            dmc_with(false, bounds(), ipm),
        ),
        (
            "classic_constrained/gpc_ipm",
            gpc_with(false, bounds(), ipm),
        ),
    ] {
        let mut lp = Loop::new(ctrl, [1.0, -0.5]);
        c.bench_function(name, |b| b.iter(|| black_box(lp.step())));
    }
    for (name, mut ctrl) in [
        ("classic_constrained_first/dmc", dmc(false, bounds())),
        ("classic_constrained_first/gpc", gpc(false, bounds())),
        (
            "classic_constrained_first/dmc_ipm",
            dmc_with(false, bounds(), ipm),
        ),
        (
            "classic_constrained_first/gpc_ipm",
            gpc_with(false, bounds(), ipm),
        ),
    ] {
        let obs = Observation {
            y: DVector::zeros(1),
            x: DVector::zeros(0),
        };
        let preview = Preview {
            dt: 1.0,
            values: vec![DVector::from_element(1, 1.0); ctrl.preview_len()],
        };
        c.bench_function(name, |b| {
            b.iter(|| {
                ctrl.reset(&obs);
                let cmd = ctrl.step(0.0, black_box(&obs), &preview).unwrap();
                assert!(cmd.diag.iterations > 0);
                black_box(cmd.u[0])
            })
        });
    }
    // ARX data: A y = z^-2 B u + e.
    let n = 2000;
    let mut s = 0x9e3779b97f4a7c15u64;
    let mut rnd = || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let u: Vec<f64> = (0..n).map(|_| rnd().signum()).collect();
    let mut y = vec![0.0; n];
    for t in 3..n {
        y[t] = 1.5 * y[t - 1] - 0.7 * y[t - 2] + u[t - 2] + 0.5 * u[t - 3] + 0.05 * rnd();
    }
    c.bench_function("arx/second_order_2000", |b| {
        b.iter(|| {
            black_box(
                fit_arx(black_box(&u), black_box(&y), 2, 2, 2)
                    .unwrap()
                    .theta[0],
            )
        })
    });
}

criterion_group!(benches, bench);
criterion_main!(benches);

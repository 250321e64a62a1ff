//! `[plan]`: a world's manoeuvre planned by trajectory optimisation before the run
//! (`mpc_controllers::plan`), and its trajectory turned into reference channels.
//!
//! The planner starts from the world's initial state (the rig's initial signals, read off a plant
//! built as the run builds it), on the controller's model (`plan.robot = "model"`) or on the robot file as written
//! (`"urdf"`). Its result is then re-simulated with the same model at a fine step under the
//! efforts a sampled controller can apply: over each control period the mean of the method's input
//! law (zero-order hold for shooting, linear or quadratic for collocation), held. So the reference
//! is a trajectory the model follows exactly under zero-order hold at the control period (the
//! plan's own input law would not be: the light satellite arm turns the difference into
//! millimetres over 4 s). The report gives the terminal conditions at the knots and after this
//! re-simulation (an independent check of a collocation plan). Reference channels: every state
//! and model output (or the list in `plan.reference`), and `<joint>.u`, the held efforts, when
//! `plan.feedforward` is set. After the plan's end the reference goes on with the model's
//! unforced motion for `plan.coast` seconds (default the plan's duration), so a preview that
//! reaches past the end sees a motion the robot can follow instead of a held sample that a
//! moving end state (the rendezvous) contradicts. `plan_knots.csv` has the optimiser's own knot
//! values.

use crate::rig::{Rig, StateMap};
use crate::world::{flatten, PlanRobot, PlanTable, Scenario, WorldError};
use mpc_controllers::model::Dynamics;
use mpc_controllers::names::{self, JointQuantity};
use mpc_controllers::plan::{self as trajopt, PlanProblem, Target};
use mpc_controllers::{Interpolation, Profile};
use nalgebra::DVector;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Largest re-simulation step of a plan (s); a whole fraction of the control period.
const RESAMPLE_DT: f64 = 1e-3;

/// Samples of named columns over time.
#[derive(Debug, Clone, PartialEq)]
pub struct Table {
    /// Column names (without `t`).
    pub columns: Vec<String>,
    /// Sample times (s), increasing.
    pub t: Vec<f64>,
    /// `rows[k][c]`: column `c` at `t[k]`.
    pub rows: Vec<Vec<f64>>,
}

impl Table {
    /// The column named `name`.
    pub fn column(&self, name: &str) -> Option<Vec<f64>> {
        let c = self.columns.iter().position(|n| n == name)?;
        Some(self.rows.iter().map(|r| r[c]).collect())
    }

    /// CSV text with a `t` column first.
    pub fn to_csv(&self) -> Vec<u8> {
        let mut w = csv::Writer::from_writer(Vec::new());
        let mut header = vec!["t".to_string()];
        header.extend(self.columns.iter().cloned());
        let _ = w.write_record(&header);
        for (t, r) in self.t.iter().zip(&self.rows) {
            let mut rec = vec![format!("{t}")];
            rec.extend(r.iter().map(|v| format!("{v}")));
            let _ = w.write_record(&rec);
        }
        w.into_inner().unwrap_or_default()
    }

    /// Reads a CSV written by [`Table::to_csv`].
    pub fn from_csv(path: &Path) -> Result<Table, TableError> {
        let fail = |problem: String| TableError {
            file: path.to_path_buf(),
            problem,
        };
        let bytes = crate::bounded::read(path, crate::bounded::MAX_DATA_BYTES)
            .map_err(|e| fail(format!("cannot read: {e}")))?;
        let mut r = csv::Reader::from_reader(bytes.as_slice());
        let header: Vec<String> = r
            .headers()
            .map_err(|e| fail(e.to_string()))?
            .iter()
            .map(str::to_string)
            .collect();
        if header.first().map(String::as_str) != Some("t") {
            return Err(fail("the first column must be `t`".into()));
        }
        let mut t = Vec::new();
        let mut rows = Vec::new();
        for (i, rec) in r.records().enumerate() {
            let rec = rec.map_err(|e| fail(format!("row {}: {e}", i + 2)))?;
            let vals = rec
                .iter()
                .map(|v| v.trim().parse::<f64>())
                .collect::<Result<Vec<_>, _>>()
                .map_err(|e| fail(format!("row {}: {e}", i + 2)))?;
            if vals.len() != header.len() || vals.iter().any(|v| !v.is_finite()) {
                return Err(fail(format!(
                    "row {}: need {} finite numbers",
                    i + 2,
                    header.len()
                )));
            }
            if t.last().is_some_and(|&l| vals[0] <= l) {
                return Err(fail(format!("row {}: times must increase", i + 2)));
            }
            t.push(vals[0]);
            rows.push(vals[1..].to_vec());
        }
        if t.is_empty() {
            return Err(fail("no rows".into()));
        }
        Ok(Table {
            columns: header[1..].to_vec(),
            t,
            rows,
        })
    }
}

/// A plan file that cannot be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {problem}", file.display())]
pub struct TableError {
    pub file: PathBuf,
    pub problem: String,
}

/// A terminal condition: its target, the plan's value at the last knot and after re-simulation.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TerminalCheck {
    pub output: String,
    pub target: f64,
    pub tolerance: f64,
    pub at_knots: f64,
    pub resimulated: f64,
}

/// How the planner did (`summary.json`'s `plan`, `plan.json`).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PlanReport {
    pub method: String,
    pub knots: usize,
    pub iterations: usize,
    pub converged: bool,
    pub status: String,
    /// Max over dynamics defects, terminal excess over tolerance and bound violation.
    pub constraint_violation: f64,
    /// Integral of |u|^2 (the method's quadrature).
    pub objective: f64,
    pub solve_time_s: f64,
    pub max_abs_u: f64,
    pub terminal: Vec<TerminalCheck>,
}

/// A world's planned manoeuvre.
#[derive(Debug, Clone)]
pub struct PlannedManoeuvre {
    /// The trajectory the reference follows (re-simulated, or read from `plan.file`).
    pub dense: Table,
    /// The optimiser's knots (absent when read from a file).
    pub knots: Option<Table>,
    /// The optimiser's figures (absent when read from a file).
    pub report: Option<PlanReport>,
    /// The reference channels the plan gives (`plan.reference`, or every state and output; and
    /// `<joint>.u` with `plan.feedforward`), in column order.
    pub channels: Vec<(String, Profile)>,
}

/// Plans (or reads) the world's `[plan]`; `None` for a world without one.
pub fn plan(scenario: &Scenario, rig: &Rig) -> Result<Option<PlannedManoeuvre>, WorldError> {
    let Some(p) = &scenario.world.plan else {
        return Ok(None);
    };
    let (dense, knots, report) = match &p.file {
        Some(f) => {
            let dense = Table::from_csv(&scenario.dir().join(f))
                .map_err(|e| scenario.error("plan.file", e.to_string()))?;
            (dense, None, None)
        }
        None => {
            let (dense, knots, report) = optimise(scenario, rig, p)?;
            (dense, Some(knots), Some(report))
        }
    };
    let mut wanted: Vec<String> = match &p.reference {
        Some(list) => list.clone(),
        None => dense
            .columns
            .iter()
            .filter(|c| names::effort_joint(c).is_none())
            .cloned()
            .collect(),
    };
    if p.feedforward {
        wanted.extend(
            rig.actuated()
                .iter()
                .map(|j| names::joint(j, JointQuantity::Effort)),
        );
    }
    let mut channels = Vec::with_capacity(wanted.len());
    for name in wanted {
        let values = dense.column(&name).ok_or_else(|| {
            scenario.error(
                "plan.reference",
                format!(
                    "the plan has no column '{name}' (columns: {})",
                    dense.columns.join(", ")
                ),
            )
        })?;
        channels.push((
            name,
            Profile::Table {
                times: dense.t.clone(),
                values,
                interpolation: Interpolation::Linear,
            },
        ));
    }
    Ok(Some(PlannedManoeuvre {
        dense,
        knots,
        report,
        channels,
    }))
}

/// The planning model: the world's model outputs, then the terminal names that are not states.
fn planning_model(
    scenario: &Scenario,
    rig: &Rig,
    p: &PlanTable,
) -> Result<crate::model::RigidBodyModel, WorldError> {
    let robot = match p.robot {
        PlanRobot::Model => &scenario.model_robot,
        PlanRobot::Urdf => &scenario.robot,
    };
    let base = rig
        .model_of(robot, &[])
        .map_err(|e| scenario.error("robot.urdf", e.to_string()))?;
    let states = base.state_names();
    let mut outputs = scenario.world.model.outputs.clone();
    for (n, _) in flatten(&p.terminal) {
        if !states.contains(&n) && !outputs.contains(&n) {
            outputs.push(n);
        }
    }
    if outputs.is_empty() {
        Ok(base)
    } else {
        base.with_outputs(&outputs)
            .map_err(|e| scenario.error("plan.terminal", e.to_string()))
    }
}

/// Runs the optimiser of the world's `[plan]` and re-simulates its result: the dense table,
/// the knots and the report.
fn optimise(
    scenario: &Scenario,
    rig: &Rig,
    p: &PlanTable,
) -> Result<(Table, Table, PlanReport), WorldError> {
    let model = planning_model(scenario, rig, p)?;
    let x0 = StateMap::new(&model.state_names(), rig.layout())
        .map_err(|e| scenario.error("plan", e.to_string()))?
        .state(rig.initial_signals());
    let nu = rig.actuated().len();
    let u_max = match p.u_max.len() {
        0 => DVector::from_column_slice(rig.effort_limits()),
        1 => DVector::from_element(nu, p.u_max[0]),
        _ => DVector::from_column_slice(&p.u_max),
    };
    let terminal = flatten(&p.terminal);
    let problem = PlanProblem {
        method: p.method,
        duration: p.duration,
        knots: p.knots,
        x0: x0.clone(),
        u_min: -&u_max,
        u_max: u_max.clone(),
        terminal: terminal
            .iter()
            .map(|(n, v)| Target::new(n.clone(), *v, p.tolerance))
            .collect(),
        max_iterations: p.max_iterations,
        tolerance: 1e-8,
        shooting_substeps: p.shooting_substeps,
    };
    // The SQP reports no iterations while it runs: a spinner with the elapsed time.
    let progress = crate::progress::Task::start("plan (SQP)", None);
    let result =
        trajopt::plan(&model, &problem).map_err(|e| scenario.error("plan", e.to_string()))?;
    drop(progress);
    let columns = Columns::new(&model, rig.actuated());
    let (dense, x_end) = resimulate(scenario, p, &model, &result, &columns, x0, nu)?;
    let knots = Table {
        columns: columns.names.clone(),
        t: result.t.clone(),
        rows: result
            .x
            .iter()
            .zip(&result.u)
            .map(|(x, u)| columns.row(&model, x, u))
            .collect::<Result<_, _>>()
            .map_err(|e| scenario.error("plan", format!("the plan's knots: {e}")))?,
    };
    let report = report(p, &model, &result, &x_end);
    Ok((dense, knots, report))
}

/// The columns of a plan table: the model's states, its outputs that are not states, and
/// `<joint>.u` per actuated joint.
struct Columns {
    names: Vec<String>,
    /// Indices of the outputs that are not states.
    extra_outputs: Vec<usize>,
}

impl Columns {
    fn new(model: &crate::model::RigidBodyModel, actuated: &[String]) -> Columns {
        let states = model.state_names();
        let outputs = model.output_names();
        let mut names = states.clone();
        names.extend(outputs.iter().filter(|n| !states.contains(n)).cloned());
        names.extend(
            actuated
                .iter()
                .map(|j| names::joint(j, JointQuantity::Effort)),
        );
        let extra_outputs = outputs
            .iter()
            .enumerate()
            .filter(|(_, n)| !states.contains(n))
            .map(|(i, _)| i)
            .collect();
        Columns {
            names,
            extra_outputs,
        }
    }

    fn row(
        &self,
        model: &crate::model::RigidBodyModel,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Result<Vec<f64>, mpc_controllers::model::ModelError> {
        let y = model.output(x)?;
        let mut r: Vec<f64> = x.iter().copied().collect();
        r.extend(self.extra_outputs.iter().map(|&i| y[i]));
        r.extend(u.iter().copied());
        Ok(r)
    }
}

/// The plan re-simulated under the efforts a controller sampling at the control period can
/// apply (over each period the mean of the plan's input law, held) at a fine step, then coasting
/// with zero efforts (see `PlanTable::coast`). Returns the table and the state at the plan's end.
fn resimulate(
    scenario: &Scenario,
    p: &PlanTable,
    model: &crate::model::RigidBodyModel,
    result: &trajopt::Plan,
    columns: &Columns,
    x0: DVector<f64>,
    nu: usize,
) -> Result<(Table, DVector<f64>), WorldError> {
    let err = |key: &str, m: String| scenario.error(key, m);
    let period = scenario.period;
    let per_period = (period / RESAMPLE_DT).ceil().max(1.0) as usize;
    let dt = period / per_period as f64;
    let periods = (p.duration / period - 1e-9).ceil().max(1.0) as usize;
    let steps = per_period * periods;
    let held = |t: f64| {
        let n = 32;
        (0..n)
            .map(|i| result.input_at(t + (i as f64 + 0.5) * period / n as f64))
            .fold(DVector::zeros(nu), |a, b| a + b)
            / n as f64
    };
    let mut x = x0;
    let mut t_dense = Vec::with_capacity(steps + 1);
    let mut rows = Vec::with_capacity(steps + 1);
    let mut u = held(0.0);
    for k in 0..steps {
        let t = k as f64 * dt;
        if k % per_period == 0 {
            u = held(t);
        }
        t_dense.push(t);
        let failed = |e| {
            err(
                "plan",
                format!("the re-simulated plan at t = {t:.3} s: {e}"),
            )
        };
        rows.push(columns.row(model, &x, &u).map_err(failed)?);
        x = model.step(&x, &u, dt).map_err(failed)?;
    }
    let t_end = steps as f64 * dt;
    let x_end = x.clone();
    let coast = p.coast.unwrap_or(p.duration);
    let coast_steps = (coast / dt - 1e-9).ceil().max(0.0) as usize;
    let zero = DVector::zeros(nu);
    for k in 0..coast_steps {
        t_dense.push(t_end + k as f64 * dt);
        let failed = |e| {
            err(
                "plan.coast",
                format!("the coasting motion at t = {t_end:.3} s + {k} steps: {e}"),
            )
        };
        rows.push(columns.row(model, &x, &zero).map_err(failed)?);
        x = model.step(&x, &zero, dt).map_err(failed)?;
    }
    t_dense.push(t_end + coast_steps as f64 * dt);
    let last_u = if coast_steps > 0 { zero } else { held(t_end) };
    rows.push(
        columns
            .row(model, &x, &last_u)
            .map_err(|e| err("plan", format!("the plan's last row: {e}")))?,
    );
    let table = Table {
        columns: columns.names.clone(),
        t: t_dense,
        rows,
    };
    Ok((table, x_end))
}

/// The optimiser's figures and the terminal conditions at the knots and after re-simulation.
fn report(
    p: &PlanTable,
    model: &crate::model::RigidBodyModel,
    result: &trajopt::Plan,
    x_end: &DVector<f64>,
) -> PlanReport {
    let names = model.state_names();
    let out_names = model.output_names();
    let y_knot = result.y.last().cloned().unwrap_or_default();
    // NaN (shown as such in the report) where the model cannot give the outputs.
    let y_sim = model
        .output(x_end)
        .unwrap_or_else(|_| DVector::from_element(out_names.len(), f64::NAN));
    let terminal = flatten(&p.terminal)
        .iter()
        .map(|(n, v)| {
            let i = out_names.iter().position(|o| o == n);
            let s = names.iter().position(|o| o == n);
            let (a, b) = match (i, s) {
                (Some(i), _) => (y_knot.get(i).copied().unwrap_or(f64::NAN), y_sim[i]),
                (None, Some(s)) => (result.x.last().map(|x| x[s]).unwrap_or(f64::NAN), x_end[s]),
                _ => (f64::NAN, f64::NAN),
            };
            TerminalCheck {
                output: n.clone(),
                target: *v,
                tolerance: p.tolerance,
                at_knots: a,
                resimulated: b,
            }
        })
        .collect();
    let max_abs_u = result
        .u
        .iter()
        .chain(&result.u_mid)
        .flat_map(|u| u.iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    PlanReport {
        method: result.method.name().into(),
        knots: p.knots,
        iterations: result.iterations,
        converged: result.converged(),
        status: result.status.to_string(),
        constraint_violation: result.constraint_violation,
        objective: result.objective,
        solve_time_s: result.solve_time.as_secs_f64(),
        max_abs_u,
        terminal,
    }
}

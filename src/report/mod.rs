//! Results: metrics from a [`RunLog`], `summary.json`, `trajectory.csv`, a printed table, and
//! the run folder. Files are written atomically (temporary file + rename).
//!
//! A run folder holds `trajectory.csv`, `solve_times.csv`, `summary.json`, `world.toml` (the
//! effective world: the file after `--set`), `controller.toml` (the controller as it ran: its
//! kind and settings with the defaults filled in and tuned gains in place), `plot.png` and
//! `plot.svg` (the labelled figure of [`figure`]) and `report.html` (the page of [`html`]: the
//! summary, interactive plots, the robot replayed). The controller
//! settings are a TOML file of their own rather than a part of `summary.json` so that they read
//! (and paste back into a world's `[controller.<kind>]` table) in the world file's language, and
//! so that summary.json keeps one schema for every controller.

pub mod compare;
pub mod figure;
pub mod font;
pub mod geometry;
pub mod heatmap;
pub mod html;
pub mod plot;
pub mod publish;

use crate::sim::RunLog;
use crate::study::Study;
use mpc_controllers::names::{self, Signal};
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// Mean, median, 95th percentile and maximum.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Stats {
    pub mean: f64,
    pub p50: f64,
    pub p95: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(values: &[f64]) -> Stats {
        if values.is_empty() {
            return Stats {
                mean: 0.0,
                p50: 0.0,
                p95: 0.0,
                max: 0.0,
            };
        }
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let pct = |p: f64| v[((p * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        Stats {
            mean: v.iter().sum::<f64>() / v.len() as f64,
            p50: pct(0.5),
            p95: pct(0.95),
            max: v[v.len() - 1],
        }
    }
}

/// Tracking error of one output: true plant value against the reference.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Tracking {
    pub mean_abs: f64,
    pub rms: f64,
    pub max_abs: f64,
}

/// Euclidean position error of a frame whose `<frame>.x|y|z` are reference channels (the paper's
/// "average error" of the end effector).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PositionError {
    pub mean_norm: f64,
    pub max_norm: f64,
}

/// Tracking errors: one entry per reference channel that is a signal (`pole.q`), and one
/// `<frame>_position` entry per frame with at least two position channels in the reference.
#[derive(Debug, Clone, Serialize, PartialEq, Default)]
pub struct TrackingErrors {
    #[serde(flatten)]
    pub signals: BTreeMap<String, Tracking>,
    #[serde(flatten)]
    pub positions: BTreeMap<String, PositionError>,
}

impl std::ops::Index<&str> for TrackingErrors {
    type Output = Tracking;
    fn index(&self, name: &str) -> &Tracking {
        &self.signals[name]
    }
}

/// Step-response figures of one output (for step references).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StepResponse {
    /// Time after the step from which the output stays within 2 % of the step size of the final
    /// value (null if it never settles in the run).
    pub settling_time_s: Option<f64>,
    /// Largest excursion beyond the final value, as a fraction of the step size.
    pub overshoot: f64,
    /// Largest excursion opposite to the step direction (non-minimum-phase dip), as a fraction.
    pub undershoot: f64,
    /// |final reference - output| at the end of the run.
    pub steady_state_error: f64,
}

/// Effort statistics of one joint.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Effort {
    pub rms: f64,
    pub max_abs: f64,
}

/// `summary.json`.
#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub world: String,
    pub controller: String,
    pub status: String,
    /// Simulated time covered by the log (s).
    pub duration_s: f64,
    pub steps: usize,
    pub run_time_s: f64,
    pub real_time_factor: f64,
    pub solve_time_s: Stats,
    pub tracking_error: TrackingErrors,
    pub effort: EffortSummary,
    #[serde(skip_serializing_if = "BTreeMap::is_empty")]
    pub step_response: BTreeMap<String, StepResponse>,
    /// Settling time, overshoot and steady-state error of the first step reference (null otherwise).
    pub settling_time_s: Option<f64>,
    pub overshoot: Option<f64>,
    pub steady_state_error: Option<f64>,
    pub fallback_steps: usize,
    /// Steps whose command was the controller's fallback after a model error.
    pub model_error_steps: usize,
    /// How often the world's `[faults]` acted (left out when none did).
    #[serde(skip_serializing_if = "crate::sim::FaultCounts::is_empty")]
    pub faults: crate::sim::FaultCounts,
    /// Largest deviation of the plant's momentum from its start value over the run (free-floating
    /// robots conserve it), read at the end of every control period.
    pub momentum_drift: MomentumDrift,
    pub mismatch: MismatchSummary,
    pub controller_report: BTreeMap<String, f64>,
    /// What the plant could not model as the robot file asks.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub warnings: Vec<String>,
    /// The world's planned manoeuvre (`[plan]`), when it has one and it was planned.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plan: Option<crate::plan::PlanReport>,
}

/// The planner's figures as a two-column table.
pub fn plan_table(r: &crate::plan::PlanReport) -> String {
    format_rows(&plan_rows(r))
}

/// `  key  value` lines.
fn format_rows(rows: &[(String, String)]) -> String {
    rows.iter()
        .map(|(k, v)| format!("  {k:<24} {v}\n"))
        .collect()
}

/// The planner's figures as (key, value) rows.
pub fn plan_rows(r: &crate::plan::PlanReport) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut row = |k: &str, v: String| out.push((k.to_string(), v));
    row(
        "plan",
        format!(
            "{} with {} knots: {} after {} SQP iterations ({})",
            r.method,
            r.knots,
            if r.converged {
                "converged"
            } else {
                "NOT converged"
            },
            r.iterations,
            r.status
        ),
    );
    row(
        "plan figures",
        format!(
            "objective {:.5}, constraint violation {:.2e}, max |u| {:.4}, solve {:.3} s",
            r.objective, r.constraint_violation, r.max_abs_u, r.solve_time_s
        ),
    );
    for t in &r.terminal {
        row(
            &format!("plan {}", t.output),
            format!(
                "target {:.4} +- {}: knots {:.5}, re-simulated {:.5}",
                t.target, t.tolerance, t.at_knots, t.resimulated
            ),
        );
    }
    out
}

#[derive(Debug, Clone, Serialize)]
pub struct EffortSummary {
    pub per_joint: BTreeMap<String, Effort>,
    pub rms: f64,
    pub max_abs: f64,
    /// Control steps in which the plant clipped an effort at its limit.
    pub saturated_steps: usize,
}

#[derive(Debug, Clone, Serialize)]
pub struct MomentumDrift {
    pub linear: f64,
    pub angular: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct MismatchSummary {
    pub plant: crate::robot::mismatch::Mismatch,
    pub model: crate::robot::mismatch::Mismatch,
}

/// `<frame>_position` errors for frames with two or three of `<frame>.x|y|z` in the reference.
fn position_errors(log: &RunLog) -> BTreeMap<String, PositionError> {
    let mut frames: BTreeMap<&str, Vec<(usize, usize)>> = BTreeMap::new();
    for (ri, name) in log.reference.iter().enumerate() {
        let Some(Signal::Coord {
            owner: frame,
            coord,
        }) = names::parse(name)
        else {
            continue;
        };
        if coord.position_axis().is_none() || frame == names::BASE {
            continue;
        }
        if let Some(si) = log.signals.iter().position(|s| s == name) {
            frames.entry(frame).or_default().push((ri, si));
        }
    }
    let mut out = BTreeMap::new();
    for (frame, ch) in frames {
        if ch.len() < 2 || log.records.is_empty() {
            continue;
        }
        let norms: Vec<f64> = log
            .records
            .iter()
            .map(|r| {
                ch.iter()
                    .map(|&(ri, si)| (r.truth[si] - r.reference[ri]).powi(2))
                    .sum::<f64>()
                    .sqrt()
            })
            .collect();
        out.insert(
            format!("{frame}_position"),
            PositionError {
                mean_norm: norms.iter().sum::<f64>() / norms.len() as f64,
                max_norm: norms.iter().fold(0.0, |m: f64, e| m.max(*e)),
            },
        );
    }
    out
}

/// Computes the summary of a run of `study`.
pub fn summarize(study: &Study, log: &RunLog) -> Summary {
    let world = &study.scenario().world;
    let n = log.records.len();
    let duration = n as f64 * log.period;
    let mut tracking = BTreeMap::new();
    let mut steps = BTreeMap::new();
    for (ri, name) in log.reference.iter().enumerate() {
        let Some(si) = log.signals.iter().position(|s| s == name) else {
            continue;
        };
        let err: Vec<f64> = log
            .records
            .iter()
            .map(|r| r.truth[si] - r.reference[ri])
            .collect();
        if !err.is_empty() {
            tracking.insert(
                name.clone(),
                Tracking {
                    mean_abs: err.iter().map(|e| e.abs()).sum::<f64>() / err.len() as f64,
                    rms: (err.iter().map(|e| e * e).sum::<f64>() / err.len() as f64).sqrt(),
                    max_abs: err.iter().fold(0.0, |m: f64, e| m.max(e.abs())),
                },
            );
        }
        if let Some((t_step, before, after)) = study.reference()[ri].1.as_step() {
            let ys: Vec<(f64, f64)> = log.records.iter().map(|r| (r.t, r.truth[si])).collect();
            steps.insert(name.clone(), step_response(&ys, t_step, before, after));
        }
    }
    let positions = position_errors(log);
    let mut per_joint = BTreeMap::new();
    let mut all = Vec::new();
    for (j, name) in log.joints.iter().enumerate() {
        let u: Vec<f64> = log.records.iter().map(|r| r.u[j]).collect();
        all.extend(&u);
        per_joint.insert(name.clone(), effort(&u));
    }
    let total = effort(&all);
    let first_step = steps.values().next().cloned();
    Summary {
        world: log.world.clone(),
        controller: log.controller.to_string(),
        status: log.status.text(),
        duration_s: duration,
        steps: n,
        run_time_s: log.wall_time,
        real_time_factor: if log.wall_time > 0.0 {
            duration / log.wall_time
        } else {
            f64::INFINITY
        },
        solve_time_s: Stats::of(&log.records.iter().map(|r| r.solve_time).collect::<Vec<_>>()),
        tracking_error: TrackingErrors {
            signals: tracking,
            positions,
        },
        effort: EffortSummary {
            per_joint,
            rms: total.rms,
            max_abs: total.max_abs,
            saturated_steps: log.records.iter().filter(|r| r.saturated).count(),
        },
        settling_time_s: first_step.as_ref().and_then(|s| s.settling_time_s),
        overshoot: first_step.as_ref().map(|s| s.overshoot),
        steady_state_error: first_step.as_ref().map(|s| s.steady_state_error),
        step_response: steps,
        fallback_steps: log.fallback_steps,
        model_error_steps: log.model_error_steps,
        faults: log.faults.clone(),
        momentum_drift: MomentumDrift {
            linear: log.momentum_max_deviation.0,
            angular: log.momentum_max_deviation.1,
        },
        mismatch: MismatchSummary {
            plant: world.plant.mismatch.clone(),
            model: world.model.mismatch.clone(),
        },
        controller_report: log.controller_report.iter().cloned().collect(),
        warnings: log.warnings.clone(),
        plan: study.plan().and_then(|p| p.report.clone()),
    }
}

fn effort(u: &[f64]) -> Effort {
    if u.is_empty() {
        return Effort {
            rms: 0.0,
            max_abs: 0.0,
        };
    }
    Effort {
        rms: (u.iter().map(|v| v * v).sum::<f64>() / u.len() as f64).sqrt(),
        max_abs: u.iter().fold(0.0, |m: f64, v| m.max(v.abs())),
    }
}

/// Step-response figures from samples `(t, y)` of a step from `before` to `after` at `t_step`.
pub fn step_response(ys: &[(f64, f64)], t_step: f64, before: f64, after: f64) -> StepResponse {
    let size = after - before;
    let scale = if size.abs() > 0.0 { size.abs() } else { 1.0 };
    let dir = if size >= 0.0 { 1.0 } else { -1.0 };
    let band = 0.02 * scale;
    let post: Vec<&(f64, f64)> = ys.iter().filter(|(t, _)| *t >= t_step).collect();
    let mut settled_from = None;
    for (t, y) in post.iter().rev() {
        if (y - after).abs() > band {
            break;
        }
        settled_from = Some(*t);
    }
    // Settled only if the band holds up to the end of the run and the run did not end inside it.
    let settling = settled_from.and_then(|t| {
        if post.last().is_some_and(|l| l.0 > t) {
            Some(t - t_step)
        } else {
            None
        }
    });
    let overshoot = post
        .iter()
        .map(|(_, y)| dir * (y - after) / scale)
        .fold(0.0, f64::max);
    let undershoot = post
        .iter()
        .map(|(_, y)| -dir * (y - before) / scale)
        .fold(0.0, f64::max);
    let sse = post
        .last()
        .map(|(_, y)| (after - y).abs())
        .unwrap_or(f64::NAN);
    StepResponse {
        settling_time_s: settling,
        overshoot,
        undershoot,
        steady_state_error: sse,
    }
}

/// Column names of `trajectory.csv`.
pub fn trajectory_columns(log: &RunLog) -> Vec<String> {
    let mut cols = vec!["t".to_string()];
    cols.extend(log.signals.iter().map(|s| format!("plant.{s}")));
    cols.extend(log.joints.iter().map(|j| format!("u.{j}")));
    if log.actuator_faults {
        cols.extend(log.joints.iter().map(|j| format!("applied.{j}")));
    }
    cols.extend(log.reference.iter().map(|r| format!("ref.{r}")));
    cols.extend(log.signals.iter().map(|s| format!("y.{s}")));
    cols.extend(["ctrl.status", "ctrl.iterations", "ctrl.saturated"].map(String::from));
    cols.extend(log.extra_names.iter().map(|e| format!("ctrl.{e}")));
    cols
}

/// Writes `bytes` to `path` atomically.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir)?;
    // The process id keeps two processes writing the same file off each other's temporary.
    let tmp = dir.join(format!(
        ".{}.{}.tmp",
        path.file_name().and_then(|n| n.to_str()).unwrap_or("out"),
        std::process::id()
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}

fn num(v: f64) -> String {
    // Shortest round-trip representation: deterministic and lossless.
    format!("{v}")
}

/// `trajectory.csv`: one row per control step, deterministic (no wall-clock values).
pub fn trajectory_csv(log: &RunLog) -> Vec<u8> {
    let mut w = csv::Writer::from_writer(Vec::new());
    // Writing to a Vec cannot fail.
    let _ = w.write_record(trajectory_columns(log));
    for r in &log.records {
        let mut row = vec![num(r.t)];
        row.extend(r.truth.iter().map(|v| num(*v)));
        row.extend(r.u.iter().map(|v| num(*v)));
        if log.actuator_faults {
            row.extend(r.applied.iter().map(|v| num(*v)));
        }
        row.extend(r.reference.iter().map(|v| num(*v)));
        row.extend(r.measured.iter().map(|v| num(*v)));
        row.push(r.status.to_string());
        row.push(r.iterations.to_string());
        row.push(u8::from(r.saturated).to_string());
        row.extend(
            log.extra_names
                .iter()
                .enumerate()
                .map(|(i, _)| r.extra.get(i).map(|v| num(*v)).unwrap_or_default()),
        );
        let _ = w.write_record(row);
    }
    w.into_inner().unwrap_or_default()
}

/// `solve_times.csv`: wall time of each controller step and of the parts the controller times
/// (`ctrl.<name>_s`); these vary run to run, which is why they are not in `trajectory.csv`.
pub fn solve_times_csv(log: &RunLog) -> Vec<u8> {
    let mut s = String::from("t,solve_time_s");
    for n in &log.timing_names {
        s.push_str(&format!(",ctrl.{n}_s"));
    }
    s.push('\n');
    for r in &log.records {
        s.push_str(&format!("{},{}", num(r.t), num(r.solve_time)));
        for i in 0..log.timing_names.len() {
            let v = r.timings.get(i).copied().unwrap_or(f64::NAN);
            s.push_str(&format!(",{}", num(v)));
        }
        s.push('\n');
    }
    s.into_bytes()
}

/// A run folder that could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    #[error("{}: {source}", path.display())]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {message}", path.display())]
    Encode {
        path: std::path::PathBuf,
        message: String,
    },
}

/// Writes `bytes` to `path` atomically, naming the file in the error.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    write_atomic(path, bytes).map_err(|source| WriteError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The file every run folder holds (an existing folder with it may be replaced).
pub const RUN_MARKER: &str = "summary.json";

/// [`write_run`] into a folder that appears whole or not at all ([`publish::publish`]).
pub fn write_run_folder(
    dir: &Path,
    study: &Study,
    log: &RunLog,
    summary: &Summary,
) -> Result<(), WriteError> {
    publish::publish(dir, RUN_MARKER, |tmp| write_run(tmp, study, log, summary))
}

/// Writes the run folder `dir` (see the module docs) of a run of `study`.
pub fn write_run(
    dir: &Path,
    study: &Study,
    log: &RunLog,
    summary: &Summary,
) -> Result<(), WriteError> {
    let encode = |name: &str, e: &dyn std::fmt::Display| WriteError::Encode {
        path: dir.join(name),
        message: e.to_string(),
    };
    let json = serde_json::to_vec_pretty(summary).map_err(|e| encode("summary.json", &e))?;
    let controller = log
        .spec
        .to_toml()
        .map_err(|e| encode("controller.toml", &e))?;
    write_file(&dir.join("trajectory.csv"), &trajectory_csv(log))?;
    write_file(&dir.join("solve_times.csv"), &solve_times_csv(log))?;
    write_file(&dir.join("world.toml"), study.scenario().text().as_bytes())?;
    write_file(&dir.join("controller.toml"), controller.as_bytes())?;
    write_file(&dir.join("summary.json"), &json)?;
    let runs = figure::Runs {
        study,
        runs: vec![(log.controller.name().to_string(), log)],
    };
    plot::write(dir, "plot", &figure::figure(&runs, true))?;
    let rows = table_rows(summary);
    html::write(
        dir,
        &runs,
        &html::Table {
            header: vec!["quantity".into(), "value".into()],
            rows: rows.into_iter().map(|(k, v)| vec![k, v]).collect(),
        },
    )
}

/// A short human-readable table of a summary.
pub fn table(s: &Summary) -> String {
    format_rows(&table_rows(s))
}

/// The summary as (key, value) rows (the printed table and the HTML report).
pub fn table_rows(s: &Summary) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut row = |k: &str, v: String| out.push((k.to_string(), v));
    row("world", s.world.clone());
    row("controller", s.controller.clone());
    row("status", s.status.clone());
    row(
        "simulated",
        format!("{:.3} s in {} steps", s.duration_s, s.steps),
    );
    row(
        "run time",
        format!(
            "{:.3} s (x{:.1} real time)",
            s.run_time_s, s.real_time_factor
        ),
    );
    row(
        "solve time",
        format!(
            "mean {:.1} us, p95 {:.1} us, max {:.1} us",
            s.solve_time_s.mean * 1e6,
            s.solve_time_s.p95 * 1e6,
            s.solve_time_s.max * 1e6
        ),
    );
    for (k, t) in &s.tracking_error.positions {
        row(
            &format!("error {k}"),
            format!("mean norm {:.4e}, max norm {:.4e}", t.mean_norm, t.max_norm),
        );
    }
    for (k, t) in &s.tracking_error.signals {
        row(
            &format!("error {k}"),
            format!(
                "mean {:.4e}, rms {:.4e}, max {:.4e}",
                t.mean_abs, t.rms, t.max_abs
            ),
        );
    }
    for (k, st) in &s.step_response {
        row(
            &format!("step {k}"),
            format!(
                "settling {}, overshoot {:.1} %, undershoot {:.1} %, steady-state error {:.2e}",
                st.settling_time_s
                    .map(|t| format!("{t:.3} s"))
                    .unwrap_or_else(|| "not settled".into()),
                st.overshoot * 100.0,
                st.undershoot * 100.0,
                st.steady_state_error
            ),
        );
    }
    row(
        "effort",
        format!(
            "rms {:.4}, max {:.4}, saturated steps {}",
            s.effort.rms, s.effort.max_abs, s.effort.saturated_steps
        ),
    );
    if s.fallback_steps > 0 {
        row("solver fallbacks", s.fallback_steps.to_string());
    }
    if s.model_error_steps > 0 {
        row("model errors", s.model_error_steps.to_string());
    }
    if !s.faults.is_empty() {
        let f = &s.faults;
        row(
            "faults",
            format!(
                "deadline misses {}, actuator fault steps {}, sensor fault steps {}",
                f.deadline_misses, f.actuator_fault_steps, f.sensor_fault_steps
            ),
        );
    }
    for (k, v) in &s.controller_report {
        row(k, format!("{v:.6}"));
    }
    for w in &s.warnings {
        row("warning", w.clone());
    }
    if let Some(p) = &s.plan {
        out.extend(plan_rows(p));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_response_figures() {
        // y: dips to -0.1, overshoots to 1.2, settles at 1.0 from t = 3.
        let ys: Vec<(f64, f64)> = (0..60)
            .map(|k| {
                let t = k as f64 * 0.1;
                let y = if t < 0.5 {
                    -0.2 * t
                } else if t < 2.0 {
                    1.2
                } else if t < 3.0 {
                    1.05
                } else {
                    1.0
                };
                (t, y)
            })
            .collect();
        let s = step_response(&ys, 0.0, 0.0, 1.0);
        assert!((s.overshoot - 0.2).abs() < 1e-12);
        assert!((s.undershoot - 0.08).abs() < 1e-12);
        assert!((s.settling_time_s.unwrap() - 3.0).abs() < 1e-9);
        assert!(s.steady_state_error < 1e-12);
    }

    #[test]
    fn percentiles() {
        let s = Stats::of(&(1..=100).map(|v| v as f64).collect::<Vec<_>>());
        assert_eq!(s.max, 100.0);
        assert!((s.mean - 50.5).abs() < 1e-12);
        assert!(s.p50 == 50.0 || s.p50 == 51.0);
    }
}

//! `compare`: one world run with several controllers; a markdown table, a CSV and one overlay plot.
//!
//! Files under the output folder: `<kind>/` for each controller (a run folder, see
//! [`super::write_run`]), then `compare.md`, `compare.csv`, `compare.png` and `compare.svg` (the
//! figure of [`super::figure`] with one colour per controller, legend and labels included) and
//! `report.html` (the same as interactive plots, with every controller's robot replayed).

use super::figure::{figure, Runs};
use super::{html, plot, summarize, write_file, write_run, Summary, WriteError};
use crate::sim::RunStatus;
use crate::study::Study;
use crate::world::{ControllerKind, WorldError};
use std::path::{Path, PathBuf};

pub use super::figure::COLOURS;

/// One controller's line of the comparison.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Row {
    pub controller: String,
    pub status: String,
    pub solve_mean_us: f64,
    pub solve_p95_us: f64,
    /// Wall time of the whole run, plant included (s).
    pub run_time_s: f64,
    /// Error shown: a frame's Euclidean position error (`tip_position`) when the reference has
    /// one, else the first reference channel.
    pub signal: Option<String>,
    pub error_mean: Option<f64>,
    pub error_max: Option<f64>,
    pub settling_time_s: Option<f64>,
    /// Percent of the step.
    pub overshoot_pct: Option<f64>,
    pub undershoot_pct: Option<f64>,
    pub steady_state_error: Option<f64>,
    pub effort_rms: f64,
    pub effort_max: f64,
    pub fallback_steps: usize,
    /// The paper's figures for this controller, when the world states them.
    pub paper: Option<crate::world::PaperFigures>,
}

impl Row {
    /// The row of a run's summary, with the paper's figures for it.
    pub fn of(s: &Summary, paper: Option<&crate::world::PaperFigures>) -> Row {
        let (signal, error_mean, error_max) = match s.tracking_error.positions.iter().next() {
            Some((k, p)) => (Some(k.clone()), Some(p.mean_norm), Some(p.max_norm)),
            None => match s.tracking_error.signals.iter().next() {
                Some((k, t)) => (Some(k.clone()), Some(t.mean_abs), Some(t.max_abs)),
                None => (None, None, None),
            },
        };
        let step = s.step_response.values().next();
        Row {
            controller: s.controller.clone(),
            status: s.status.clone(),
            solve_mean_us: s.solve_time_s.mean * 1e6,
            solve_p95_us: s.solve_time_s.p95 * 1e6,
            run_time_s: s.run_time_s,
            signal,
            error_mean,
            error_max,
            settling_time_s: s.settling_time_s,
            overshoot_pct: step.map(|st| st.overshoot * 100.0),
            undershoot_pct: step.map(|st| st.undershoot * 100.0),
            steady_state_error: s.steady_state_error,
            effort_rms: s.effort.rms,
            effort_max: s.effort.max_abs,
            fallback_steps: s.fallback_steps,
            paper: paper.cloned(),
        }
    }
}

/// What `compare` produced.
pub struct Comparison {
    pub rows: Vec<Row>,
    pub markdown: String,
    pub dir: PathBuf,
    /// True when every run ended `ok`.
    pub all_ok: bool,
    /// Why the comparison stopped early (SIGINT / SIGTERM: which signal, where), if it did.
    pub interrupted: Option<String>,
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

fn sci(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "-".into())
}

/// The main table as a header and text cells (markdown and the HTML report).
pub fn cells(rows: &[Row]) -> (Vec<String>, Vec<Vec<String>>) {
    let header = [
        "controller",
        "status",
        "run time (s)",
        "solve mean (us)",
        "solve p95 (us)",
        "error mean",
        "error max",
        "settling (s)",
        "overshoot (%)",
        "undershoot (%)",
        "effort rms",
        "effort max",
        "fallbacks",
        "colour",
    ];
    let cells = rows
        .iter()
        .enumerate()
        .map(|(i, r)| {
            vec![
                r.controller.clone(),
                r.status.clone(),
                format!("{:.3}", r.run_time_s),
                format!("{:.1}", r.solve_mean_us),
                format!("{:.1}", r.solve_p95_us),
                sci(r.error_mean),
                sci(r.error_max),
                opt(r.settling_time_s, 3),
                opt(r.overshoot_pct, 2),
                opt(r.undershoot_pct, 2),
                format!("{:.4}", r.effort_rms),
                format!("{:.4}", r.effort_max),
                r.fallback_steps.to_string(),
                COLOURS[i % COLOURS.len()].0.to_string(),
            ]
        })
        .collect();
    (header.map(String::from).to_vec(), cells)
}

/// The markdown table.
pub fn markdown(world: &str, rows: &[Row]) -> String {
    let signal = rows
        .iter()
        .find_map(|r| r.signal.clone())
        .unwrap_or_else(|| "-".into());
    let mut s = format!(
        "# compare: {world}\n\nTracking error of `{signal}` (true plant value against the reference); settling time in a \
         2 % band; overshoot and undershoot (the opposite-direction dip) in % of the step.\n\n"
    );
    let (header, cells) = cells(rows);
    s.push_str(&format!("| {} |\n", header.join(" | ")));
    s.push_str(&format!("|{}\n", "---|".repeat(header.len())));
    for row in cells {
        s.push_str(&format!("| {} |\n", row.join(" | ")));
    }
    let papers: Vec<&Row> = rows.iter().filter(|r| r.paper.is_some()).collect();
    if !papers.is_empty() {
        s.push_str("\nBeside the paper (its run time is the whole simulation on its machine and tool; ours on this one):\n\n");
        s.push_str("| controller | run time (s) | paper run time (s) | error mean | paper error mean | paper source |\n");
        s.push_str("|---|---|---|---|---|---|\n");
        for r in papers {
            let p = r.paper.as_ref().expect("filtered");
            s.push_str(&format!(
                "| {} | {:.3} | {} | {} | {} | {} |\n",
                r.controller,
                r.run_time_s,
                opt(p.run_time_s, 1),
                sci(r.error_mean),
                sci(p.error_mean),
                p.source
            ));
        }
    }
    s.push_str(
        "\nPlots `compare.png` / `compare.svg` (colour above; references black, bounds and the sample \
         period grey) and `report.html` (interactive plots, the robots replayed).\n",
    );
    s
}

/// The CSV (one row per controller; empty cells where a figure does not apply).
pub fn csv(rows: &[Row]) -> Vec<u8> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    let _ = w.write_record([
        "controller",
        "status",
        "solve_mean_us",
        "solve_p95_us",
        "run_time_s",
        "signal",
        "error_mean",
        "error_max",
        "settling_time_s",
        "overshoot_pct",
        "undershoot_pct",
        "steady_state_error",
        "effort_rms",
        "effort_max",
        "fallback_steps",
    ]);
    let o = |v: Option<f64>| v.map(|x| format!("{x}")).unwrap_or_default();
    for r in rows {
        let _ = w.write_record([
            r.controller.clone(),
            r.status.clone(),
            format!("{}", r.solve_mean_us),
            format!("{}", r.solve_p95_us),
            format!("{}", r.run_time_s),
            r.signal.clone().unwrap_or_default(),
            o(r.error_mean),
            o(r.error_max),
            o(r.settling_time_s),
            o(r.overshoot_pct),
            o(r.undershoot_pct),
            o(r.steady_state_error),
            format!("{}", r.effort_rms),
            format!("{}", r.effort_max),
            r.fallback_steps.to_string(),
        ]);
    }
    w.into_inner().unwrap_or_default()
}

/// Why `compare` stopped.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A controller could not be built or run (bad input).
    #[error(transparent)]
    World(#[from] WorldError),
    /// A file could not be written (or a plot drawn).
    #[error(transparent)]
    Write(#[from] WriteError),
}

/// The file every compare folder holds (an existing folder with it may be replaced).
pub const MARKER: &str = "compare.md";

/// Runs `study` with each of `kinds` and writes everything under `dir`, which appears whole
/// ([`super::publish`]). SIGINT or SIGTERM stops it after the run under way (whose own status
/// says `interrupted`); the runs so far are written and [`Comparison::interrupted`] says so.
pub fn compare(
    study: &Study,
    kinds: &[ControllerKind],
    dir: &Path,
) -> Result<Comparison, CompareError> {
    super::publish::check(dir, MARKER)?;
    let mut runs = Vec::new();
    let mut interrupted = None;
    for &kind in kinds {
        if let Some(signal) = crate::interrupt::requested() {
            interrupted = Some(format!("{signal} before {kind}"));
            break;
        }
        let log = study.run(kind)?;
        let stopped = match &log.status {
            RunStatus::Interrupted(why) => Some(format!("{why} in {kind}")),
            _ => None,
        };
        let summary = summarize(study, &log);
        runs.push((log, summary));
        if stopped.is_some() {
            interrupted = stopped;
            break;
        }
    }
    if let Some(why) = &mut interrupted {
        let rest: Vec<&str> = kinds[runs.len()..].iter().map(|k| k.name()).collect();
        if !rest.is_empty() {
            why.push_str(&format!("; not run: {}", rest.join(", ")));
        }
    }
    let rows: Vec<Row> = runs
        .iter()
        .map(|(log, summary)| {
            Row::of(
                summary,
                study.scenario().world.paper.get(log.controller.name()),
            )
        })
        .collect();
    let mut md = markdown(study.name(), &rows);
    if let Some(why) = &interrupted {
        md.push_str(&format!("\ninterrupted: {why}\n"));
    }
    super::publish::publish(dir, MARKER, |tmp| {
        for (log, summary) in &runs {
            write_run(&tmp.join(log.controller.name()), study, log, summary)?;
        }
        write_file(&tmp.join("compare.md"), md.as_bytes())?;
        write_file(&tmp.join("compare.csv"), &csv(&rows))?;
        let figure_runs = Runs {
            study,
            runs: runs
                .iter()
                .map(|(l, _)| (l.controller.name().to_string(), l))
                .collect(),
        };
        plot::write(tmp, "compare", &figure(&figure_runs, true))?;
        let (header, body) = cells(&rows);
        html::write(tmp, &figure_runs, &html::Table { header, rows: body })
    })?;
    let all_ok = runs.iter().all(|(l, _)| l.status == RunStatus::Ok);
    Ok(Comparison {
        rows,
        markdown: md,
        dir: dir.to_path_buf(),
        all_ok,
        interrupted,
    })
}

//! `compare`: one world run with several controllers; a markdown table, a CSV and one overlay plot.
//!
//! Files under the output folder: `<kind>/` for each controller (a run folder, see
//! [`super::write_run`]), then `compare.md`, `compare.csv`, `compare.png`
//! and `compare.svg`. The plot has two panels sharing the time axis: the first tracked output of
//! every controller over its reference (black), and the first joint's effort of every controller
//! with its bounds (grey). It carries no text (no font is needed): the colours are listed in
//! `compare.md`.

use super::{summarize, write_file, write_run, Summary, WriteError};
use crate::sim::{RunLog, RunStatus};
use crate::study::Study;
use crate::world::{ControllerKind, WorldError};
use mpc_controllers::names::{self, Coord, Signal};
use plotters::prelude::*;
use std::path::{Path, PathBuf};

/// Colours of the controllers in the plot, in `--controllers` order (then repeating).
pub const COLOURS: &[(&str, RGBColor)] = &[
    ("blue", RGBColor(31, 119, 180)),
    ("orange", RGBColor(255, 127, 14)),
    ("green", RGBColor(44, 160, 44)),
    ("red", RGBColor(214, 39, 40)),
    ("purple", RGBColor(148, 103, 189)),
    ("brown", RGBColor(140, 86, 75)),
];

/// One controller's line of the comparison.
#[derive(Debug, Clone, serde::Serialize)]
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
    fn of(s: &Summary, paper: Option<&crate::world::PaperFigures>) -> Row {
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
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map(|x| format!("{x:.digits$}"))
        .unwrap_or_else(|| "-".into())
}

fn sci(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.3e}")).unwrap_or_else(|| "-".into())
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
    s.push_str("| controller | status | run time (s) | solve mean (us) | solve p95 (us) | error mean | error max | settling (s) | overshoot (%) | undershoot (%) | effort rms | effort max | fallbacks | colour |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (i, r) in rows.iter().enumerate() {
        s.push_str(&format!(
            "| {} | {} | {:.3} | {:.1} | {:.1} | {} | {} | {} | {} | {} | {:.4} | {:.4} | {} | {} |\n",
            r.controller,
            r.status,
            r.run_time_s,
            r.solve_mean_us,
            r.solve_p95_us,
            sci(r.error_mean),
            sci(r.error_max),
            opt(r.settling_time_s, 3),
            opt(r.overshoot_pct, 2),
            opt(r.undershoot_pct, 2),
            r.effort_rms,
            r.effort_max,
            r.fallback_steps,
            COLOURS[i % COLOURS.len()].0
        ));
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
        "\nPlot `compare.png` / `compare.svg`: top, the output of each controller (colour above) over the \
         reference (black); bottom, the effort of the first joint with its bounds (grey).\n",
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

struct Series {
    t: Vec<f64>,
    y: Vec<f64>,
    u: Vec<f64>,
}

/// Reference channel the plot shows: a frame's `x` when the reference has its `x` and `y` (the
/// channel whose position error the table shows), else the first channel.
fn plotted(log: &RunLog) -> Option<usize> {
    let has = |n: &str| log.reference.iter().any(|r| r == n);
    log.reference
        .iter()
        .position(|n| match names::parse(n) {
            Some(Signal::Coord {
                owner,
                coord: Coord::X,
            }) => owner != names::BASE && has(&names::coord(owner, Coord::Y)),
            _ => false,
        })
        .or(if log.reference.is_empty() {
            None
        } else {
            Some(0)
        })
}

fn series(log: &RunLog) -> Series {
    let t = log.records.iter().map(|r| r.t).collect();
    let y = match plotted(log)
        .and_then(|ri| log.signals.iter().position(|s| *s == log.reference[ri]))
    {
        Some(i) => log.records.iter().map(|r| r.truth[i]).collect(),
        None => Vec::new(),
    };
    let u = log
        .records
        .iter()
        .map(|r| r.u.get(0).copied().unwrap_or(0.0))
        .collect();
    Series { t, y, u }
}

fn range(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values
        .filter(|v| v.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.05).max(1e-9);
    (lo - pad, hi + pad)
}

/// Why `compare` stopped.
#[derive(Debug, thiserror::Error)]
pub enum CompareError {
    /// A controller could not be built or run (bad input).
    #[error(transparent)]
    World(#[from] WorldError),
    /// A file could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The plot could not be drawn.
    #[error("{}: cannot draw: {message}", path.display())]
    Plot { path: PathBuf, message: String },
}

/// Draws the two-panel overlay on any plotters backend.
fn draw<DB: DrawingBackend>(
    root: DrawingArea<DB, plotters::coord::Shift>,
    logs: &[RunLog],
    reference: &[(f64, f64)],
    bound: f64,
) -> Result<(), DrawError> {
    let e = |e: DrawingAreaErrorKind<DB::ErrorType>| DrawError(e.to_string());
    root.fill(&WHITE).map_err(e)?;
    let panels = root.split_evenly((2, 1));
    let all: Vec<Series> = logs.iter().map(series).collect();
    let t_end = all
        .iter()
        .flat_map(|s| s.t.last().copied())
        .fold(0.0, f64::max)
        .max(1e-9);
    let (ylo, yhi) = range(
        all.iter()
            .flat_map(|s| s.y.iter().copied())
            .chain(reference.iter().map(|r| r.1)),
    );
    let ub = if bound.is_finite() { bound } else { 0.0 };
    let (ulo, uhi) = range(
        all.iter()
            .flat_map(|s| s.u.iter().copied())
            .chain([ub, -ub]),
    );
    let grey = RGBColor(160, 160, 160);
    let light = RGBColor(225, 225, 225);
    for (p, (lo, hi)) in panels.iter().zip([(ylo, yhi), (ulo, uhi)]) {
        let area = p.margin(12, 12, 12, 12);
        let mut chart = ChartBuilder::on(&area)
            .build_cartesian_2d(0.0..t_end, lo..hi)
            .map_err(e)?;
        // Grid: a line every second and ten horizontal divisions, the zero line darker.
        let secs = t_end.floor() as usize;
        for k in 0..=secs {
            let x = k as f64;
            chart
                .draw_series(LineSeries::new([(x, lo), (x, hi)], light))
                .map_err(e)?;
        }
        for k in 0..=10 {
            let y = lo + (hi - lo) * k as f64 / 10.0;
            chart
                .draw_series(LineSeries::new([(0.0, y), (t_end, y)], light))
                .map_err(e)?;
        }
        if lo < 0.0 && hi > 0.0 {
            chart
                .draw_series(LineSeries::new([(0.0, 0.0), (t_end, 0.0)], grey))
                .map_err(e)?;
        }
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [(0.0, lo), (t_end, hi)],
                BLACK.stroke_width(1),
            )))
            .map_err(e)?;
    }
    let mut top = ChartBuilder::on(&panels[0].margin(12, 12, 12, 12))
        .build_cartesian_2d(0.0..t_end, ylo..yhi)
        .map_err(e)?;
    for (i, s) in all.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()].1;
        top.draw_series(LineSeries::new(
            s.t.iter().copied().zip(s.y.iter().copied()),
            c.stroke_width(2),
        ))
        .map_err(e)?;
    }
    top.draw_series(LineSeries::new(
        reference.iter().copied(),
        BLACK.stroke_width(1),
    ))
    .map_err(e)?;
    let mut bottom = ChartBuilder::on(&panels[1].margin(12, 12, 12, 12))
        .build_cartesian_2d(0.0..t_end, ulo..uhi)
        .map_err(e)?;
    if bound.is_finite() {
        for b in [bound, -bound] {
            bottom
                .draw_series(LineSeries::new(
                    [(0.0, b), (t_end, b)],
                    grey.stroke_width(2),
                ))
                .map_err(e)?;
        }
    }
    for (i, s) in all.iter().enumerate() {
        let c = COLOURS[i % COLOURS.len()].1;
        bottom
            .draw_series(LineSeries::new(
                s.t.iter().copied().zip(s.u.iter().copied()),
                c.stroke_width(2),
            ))
            .map_err(e)?;
    }
    root.present().map_err(e)?;
    Ok(())
}

/// A plotters error, as text (its type depends on the backend).
#[derive(Debug)]
struct DrawError(String);

/// Writes `compare.png` and `compare.svg` into `dir`.
pub fn plot(dir: &Path, logs: &[RunLog], bound: f64) -> Result<(), CompareError> {
    let reference: Vec<(f64, f64)> = logs
        .iter()
        .max_by_key(|l| l.records.len())
        .and_then(|l| plotted(l).map(|ri| (l, ri)))
        .map(|(l, ri)| l.records.iter().map(|r| (r.t, r.reference[ri])).collect())
        .unwrap_or_default();
    let (w, h) = (1000u32, 700u32);
    let png = dir.join("compare.png");
    let tmp = dir.join(".compare.png.tmp.png");
    let failed = |path: &Path, e: DrawError| CompareError::Plot {
        path: path.to_path_buf(),
        message: e.0,
    };
    draw(
        BitMapBackend::new(&tmp, (w, h)).into_drawing_area(),
        logs,
        &reference,
        bound,
    )
    .map_err(|e| failed(&png, e))?;
    std::fs::rename(&tmp, &png).map_err(|source| WriteError::Io {
        path: png.clone(),
        source,
    })?;
    let mut svg = String::new();
    let svg_path = dir.join("compare.svg");
    draw(
        SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area(),
        logs,
        &reference,
        bound,
    )
    .map_err(|e| failed(&svg_path, e))?;
    write_file(&svg_path, svg.as_bytes())?;
    Ok(())
}

/// Runs `study` with each of `kinds`, writes everything under `dir`.
pub fn compare(
    study: &Study,
    kinds: &[ControllerKind],
    dir: &Path,
) -> Result<Comparison, CompareError> {
    let mut logs = Vec::new();
    let mut rows = Vec::new();
    for &kind in kinds {
        let log = study.run(kind)?;
        let summary = summarize(study, &log);
        write_run(&dir.join(kind.name()), study, &log, &summary)?;
        rows.push(Row::of(
            &summary,
            study.scenario().world.paper.get(kind.name()),
        ));
        logs.push(log);
    }
    let md = markdown(study.name(), &rows);
    write_file(&dir.join("compare.md"), md.as_bytes())?;
    write_file(&dir.join("compare.csv"), &csv(&rows))?;
    let bound = study
        .rig()
        .effort_limits()
        .first()
        .copied()
        .unwrap_or(f64::INFINITY);
    plot(dir, &logs, bound)?;
    let all_ok = logs.iter().all(|l| l.status == RunStatus::Ok);
    Ok(Comparison {
        rows,
        markdown: md,
        dir: dir.to_path_buf(),
        all_ok,
    })
}

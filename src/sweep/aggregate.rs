//! A sweep's aggregate, from its rows alone (so a merge of shards writes the same files as one
//! unsharded sweep, wall times aside): `sweep.csv`, `sweep.md`, `sweep.png` / `sweep.svg` (heat
//! maps for two grid axes, the metric over the key for one, its distribution (CDF) for a Monte
//! Carlo sample or more axes) and `report.html` (the same, the worst cases and every case linked
//! to its run's report).

use super::{SweepDef, SweepRow};
use crate::report::figure::{Figure, Panel, Series, COLOURS};
use crate::report::heatmap::{HeatMap, HeatMaps, Scale, FAILED};
use crate::report::html::{self, Page, Section, Table};
use crate::report::{plot, write_file, Stats, WriteError};
use std::path::Path;

/// Worst cases listed per controller on the page and in sweep.md.
const WORST: usize = 5;

/// The controllers of `rows`, in first-seen order.
fn controllers(rows: &[SweepRow]) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for r in rows {
        if !out.contains(&r.controller) {
            out.push(r.controller.clone());
        }
    }
    out
}

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x}")).unwrap_or_default()
}

/// `sweep.csv`: one row per case and controller; the wall-time columns come last.
pub fn csv(def: &SweepDef, rows: &[SweepRow]) -> Vec<u8> {
    let mut w = ::csv::Writer::from_writer(Vec::new());
    let mut header: Vec<String> = vec!["case".into(), "index".into()];
    header.extend(def.keys());
    header.extend(
        [
            "controller",
            "status",
            "detail",
            "signal",
            "error_mean",
            "error_max",
            "effort_rms",
            "effort_max",
            "settling_time_s",
            "overshoot_pct",
            "steady_state_error",
            "fallback_steps",
            "run_time_s",
            "solve_mean_us",
            "solve_p95_us",
        ]
        .map(String::from),
    );
    let _ = w.write_record(&header);
    for r in rows {
        let mut rec = vec![r.case.clone(), r.index.to_string()];
        rec.extend(r.params.iter().map(|p| p.1.clone()));
        rec.push(r.controller.clone());
        rec.push(r.status.clone());
        rec.push(r.detail.clone().unwrap_or_default());
        let m = r.metrics.as_ref();
        rec.push(m.and_then(|m| m.signal.clone()).unwrap_or_default());
        rec.push(cell(m.and_then(|m| m.error_mean)));
        rec.push(cell(m.and_then(|m| m.error_max)));
        rec.push(cell(m.map(|m| m.effort_rms)));
        rec.push(cell(m.map(|m| m.effort_max)));
        rec.push(cell(m.and_then(|m| m.settling_time_s)));
        rec.push(cell(m.and_then(|m| m.overshoot_pct)));
        rec.push(cell(m.and_then(|m| m.steady_state_error)));
        rec.push(m.map(|m| m.fallback_steps.to_string()).unwrap_or_default());
        rec.push(cell(m.map(|m| m.run_time_s)));
        rec.push(cell(m.map(|m| m.solve_mean_us)));
        rec.push(cell(m.map(|m| m.solve_p95_us)));
        let _ = w.write_record(&rec);
    }
    w.into_inner().unwrap_or_default()
}

/// Index of the wall-time columns of `sweep.csv` (they differ run to run).
pub fn wall_time_columns(def: &SweepDef) -> std::ops::Range<usize> {
    let start = 2 + def.keys().len() + 12;
    start..start + 3
}

/// Per controller and metric: the statistics over the runs that ended ok, the worst case and
/// the failure count (text cells).
fn stats_table(def: &SweepDef, rows: &[SweepRow]) -> Table {
    let header = [
        "controller",
        "metric",
        "mean",
        "p50",
        "p95",
        "worst",
        "worst case",
        "runs ok",
        "failed",
    ]
    .map(String::from)
    .to_vec();
    let mut body = Vec::new();
    for c in controllers(rows) {
        let mine: Vec<&SweepRow> = rows.iter().filter(|r| r.controller == c).collect();
        let ok: Vec<&SweepRow> = mine.iter().copied().filter(|r| r.ok()).collect();
        let failed = mine.len() - ok.len();
        for metric in super::METRICS {
            let values: Vec<(f64, &SweepRow)> = ok
                .iter()
                .filter_map(|r| r.metric(metric).map(|v| (v, *r)))
                .collect();
            if values.is_empty() && metric != def.metric {
                continue;
            }
            let s = Stats::of(&values.iter().map(|v| v.0).collect::<Vec<_>>());
            let worst = values
                .iter()
                .max_by(|a, b| a.0.total_cmp(&b.0))
                .map(|(_, r)| describe(r))
                .unwrap_or_else(|| "-".into());
            let f = |v: f64| {
                if values.is_empty() {
                    "-".into()
                } else {
                    format!("{v:.4e}")
                }
            };
            body.push(vec![
                c.clone(),
                metric.to_string(),
                f(s.mean),
                f(s.p50),
                f(s.p95),
                f(s.max),
                worst,
                ok.len().to_string(),
                failed.to_string(),
            ]);
        }
    }
    Table { header, rows: body }
}

/// `c0007 (key=value, ...)`.
fn describe(r: &SweepRow) -> String {
    let p: Vec<String> = r.params.iter().map(|(k, v)| format!("{k}={v}")).collect();
    format!("{} ({})", r.case, p.join(", "))
}

fn markdown_table(t: &Table) -> String {
    let mut s = format!(
        "| {} |\n|{}\n",
        t.header.join(" | "),
        "---|".repeat(t.header.len())
    );
    for r in &t.rows {
        s.push_str(&format!("| {} |\n", r.join(" | ").replace('\n', " ")));
    }
    s
}

/// What varies, in words.
fn varied(def: &SweepDef) -> String {
    use super::{Axis, Dist};
    if let Some(mc) = &def.monte_carlo {
        let d: Vec<String> = mc
            .dists
            .iter()
            .map(|(k, d)| match d {
                Dist::Normal { mu, sd } => format!("`{k}` ~ normal({mu}, {sd})"),
                Dist::Uniform { lo, hi } => format!("`{k}` ~ uniform({lo}, {hi})"),
            })
            .collect();
        return format!(
            "Monte Carlo, {} cases, seed {}: {}",
            mc.cases,
            mc.seed,
            d.join(", ")
        );
    }
    let a: Vec<String> = def
        .axes
        .iter()
        .map(|a| match a {
            Axis::Grid { key, lo, hi, n } => format!("`{key}` {lo} to {hi} ({n} values)"),
            Axis::Values { key, values } => format!("`{key}` in {{{}}}", values.join(", ")),
        })
        .collect();
    format!("grid: {}", a.join(" x "))
}

/// The worst runs per controller: failures first, then by the sweep's metric.
fn worst(def: &SweepDef, rows: &[SweepRow]) -> Vec<SweepRow> {
    let mut out = Vec::new();
    for c in controllers(rows) {
        let mut mine: Vec<&SweepRow> = rows.iter().filter(|r| r.controller == c).collect();
        mine.sort_by(|a, b| {
            let key = |r: &SweepRow| (r.ok(), r.metric(&def.metric).unwrap_or(f64::INFINITY));
            let (ka, kb) = (key(a), key(b));
            ka.0.cmp(&kb.0)
                .then(kb.1.total_cmp(&ka.1))
                .then(a.index.cmp(&b.index))
        });
        out.extend(mine.into_iter().take(WORST).cloned());
    }
    out
}

/// `sweep.md`.
pub fn markdown(def: &SweepDef, rows: &[SweepRow]) -> String {
    let cases = rows
        .iter()
        .map(|r| r.index)
        .collect::<std::collections::BTreeSet<_>>();
    let mut s = format!(
        "# sweep: {}\n\n{} cases x {} controllers ({}); {}.\n\nStatistics over the runs that ended \
         ok; `failed` counts the others (a run's failure, a world that did not load, a panic, a \
         timeout). Metric of the plots and of the worst cases: `{}`.\n\n",
        def.world.display(),
        cases.len(),
        controllers(rows).len(),
        controllers(rows).join(", "),
        varied(def),
        def.metric
    );
    s.push_str(&markdown_table(&stats_table(def, rows)));
    s.push_str("\n## Worst cases\n\n");
    s.push_str(&markdown_table(&worst_table(def, &worst(def, rows)).0));
    s.push_str(
        "\nEvery row: `sweep.csv`; each run's files: `cases/<case>/<controller>/`; plots \
         `sweep.png` / `sweep.svg`; the page: `report.html`.\n",
    );
    s
}

/// The rows as a linked table (first cell links to the run's report).
fn worst_table(def: &SweepDef, rows: &[SweepRow]) -> (Table, Vec<String>) {
    let mut header: Vec<String> = vec!["case".into()];
    header.extend(def.keys());
    header.extend(["controller", "status", &def.metric, "detail"].map(String::from));
    let body = rows
        .iter()
        .map(|r| {
            let mut cells = vec![r.case.clone()];
            cells.extend(r.params.iter().map(|p| p.1.clone()));
            cells.push(r.controller.clone());
            cells.push(r.status.clone());
            cells.push(
                r.metric(&def.metric)
                    .map(|v| format!("{v:.4e}"))
                    .unwrap_or_else(|| "-".into()),
            );
            cells.push(r.detail.clone().unwrap_or_default());
            cells
        })
        .collect();
    let links = rows.iter().map(link).collect();
    (Table { header, rows: body }, links)
}

fn link(r: &SweepRow) -> String {
    format!("cases/{}/{}/report.html", r.case, r.controller)
}

/// A value as a number for an axis, if every value of the axis is one.
fn numbers(values: &[String]) -> Option<Vec<f64>> {
    values.iter().map(|v| v.parse::<f64>().ok()).collect()
}

/// The plots of the sweep: heat maps for two grid axes, else one figure.
pub enum Plots {
    Heat(HeatMaps),
    Figure(Figure),
}

/// The plots of `rows` (see the module docs).
pub fn plots(def: &SweepDef, rows: &[SweepRow]) -> Plots {
    let title = format!("sweep of {}", def.world.display());
    let metric = &def.metric;
    let ctrls = controllers(rows);
    let value = |r: &SweepRow| r.metric(metric).filter(|_| r.ok());
    if def.monte_carlo.is_none() && def.axes.len() == 2 {
        let (xs, ys) = (def.axes[0].values(), def.axes[1].values());
        let scale = Scale::of(rows.iter().filter_map(value));
        let maps = ctrls
            .iter()
            .map(|c| {
                let at = |i: usize, j: usize| {
                    rows.iter()
                        .find(|r| &r.controller == c && r.index == i * ys.len() + j)
                };
                let cells: Vec<Vec<Option<&SweepRow>>> = (0..ys.len())
                    .map(|j| (0..xs.len()).map(|i| at(i, j)).collect())
                    .collect();
                HeatMap {
                    title: format!("{c}: {metric}"),
                    x_label: def.axes[0].key().into(),
                    y_label: def.axes[1].key().into(),
                    x: xs.clone(),
                    y: ys.clone(),
                    z: map_cells(&cells, |r| r.and_then(value)),
                    colours: map_cells(&cells, |r| {
                        r.and_then(value).map_or(FAILED, |v| scale.colour(v))
                    }),
                    links: map_cells(&cells, |r| r.map(link)),
                    scale: scale.describe(metric),
                }
            })
            .collect();
        return Plots::Heat(HeatMaps { title, maps });
    }
    let positive = rows.iter().filter_map(value).all(|v| v > 0.0);
    let scale = Scale::of(rows.iter().filter_map(value));
    let panel = if def.monte_carlo.is_none() && def.axes.len() == 1 {
        let values = def.axes[0].values();
        let (x, note) = match numbers(&values) {
            Some(x) => (x, None),
            None => (
                (0..values.len()).map(|i| i as f64).collect(),
                Some(format!("x: value index of {}", values.join(", "))),
            ),
        };
        Panel {
            title: format!("{metric} over {}", def.axes[0].key()),
            x_label: def.axes[0].key().into(),
            y_label: metric.clone(),
            path: true,
            log_y: positive && scale.log,
            series: series(&ctrls, |c| {
                rows.iter()
                    .filter(|r| &r.controller == c)
                    .filter_map(|r| value(r).map(|v| (x[r.index], v)))
                    .collect()
            }),
            lines: Vec::new(),
            note,
        }
    } else {
        Panel {
            title: format!("distribution of {metric} over the cases (CDF)"),
            x_label: metric.clone(),
            y_label: "fraction of cases at or below".into(),
            path: true,
            log_y: false,
            series: series(&ctrls, |c| {
                let mine: Vec<&SweepRow> = rows.iter().filter(|r| &r.controller == c).collect();
                let mut v: Vec<f64> = mine.iter().filter_map(|r| value(r)).collect();
                v.sort_by(f64::total_cmp);
                let n = mine.len().max(1) as f64;
                v.iter()
                    .enumerate()
                    .map(|(k, &x)| (x, (k + 1) as f64 / n))
                    .collect()
            }),
            lines: Vec::new(),
            note: Some("failed runs never reach the metric: the curve ends below 1".into()),
        }
    };
    Plots::Figure(Figure {
        title,
        panels: vec![panel],
    })
}

fn map_cells<T>(
    cells: &[Vec<Option<&SweepRow>>],
    f: impl Fn(Option<&SweepRow>) -> T,
) -> Vec<Vec<T>> {
    cells
        .iter()
        .map(|row| row.iter().map(|c| f(*c)).collect())
        .collect()
}

fn series(ctrls: &[String], points: impl Fn(&String) -> Vec<(f64, f64)>) -> Vec<Series> {
    ctrls
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (x, y) = points(c).into_iter().unzip();
            Series {
                label: c.clone(),
                colour: COLOURS[i % COLOURS.len()].1,
                stairs: false,
                x,
                y,
            }
        })
        .collect()
}

/// The sweep's page.
pub fn page(def: &SweepDef, rows: &[SweepRow]) -> Page {
    let mut sections = vec![Section::Table {
        title: "Per controller".into(),
        table: stats_table(def, rows),
    }];
    match plots(def, rows) {
        Plots::Heat(h) => sections.push(Section::HeatMaps(h)),
        Plots::Figure(f) => sections.push(Section::Figure(f)),
    }
    let (table, links) = worst_table(def, &worst(def, rows));
    sections.push(Section::Links {
        title: "Worst cases (failures first)".into(),
        table,
        links,
    });
    let (table, links) = worst_table(def, rows);
    sections.push(Section::Links {
        title: "Every case".into(),
        table,
        links,
    });
    Page {
        title: format!(
            "sweep: {} ({})",
            def.world.display(),
            varied(def).replace('`', "")
        ),
        sections,
    }
}

/// Writes the aggregate files of `rows` into `dir`; `note` (why the sweep stopped early), when
/// given, is the first line of sweep.md.
pub fn write(
    dir: &Path,
    def: &SweepDef,
    rows: &[SweepRow],
    note: Option<&str>,
) -> Result<(), WriteError> {
    write_file(&dir.join("sweep.csv"), &csv(def, rows))?;
    let mut md = note.map(|n| format!("{n}\n\n")).unwrap_or_default();
    md.push_str(&markdown(def, rows));
    write_file(&dir.join("sweep.md"), md.as_bytes())?;
    match plots(def, rows) {
        Plots::Heat(h) => plot::write(dir, "sweep", &h)?,
        Plots::Figure(f) => plot::write(dir, "sweep", &f)?,
    }
    write_file(
        &dir.join("report.html"),
        html::render(&page(def, rows)).as_bytes(),
    )
}

//! `report.html`: one self-contained page (no network at view time) with the summary table, the
//! figure as interactive uPlot charts (zoom by dragging, hover values, series toggled from the
//! legend) and the robot replayed from the logged link poses (every run of a compare drawn over
//! the others in its colour), with the reference path and the trails of the base and the tracked
//! frame, play / pause / scrub / speed.
//!
//! The page is `web/report.html` with the vendored uPlot (web/vendor/, MIT), `web/report.css`
//! and `web/report.js` inlined at write time, and the data as one JSON object ([`Page`]). The
//! replay is a small orthographic canvas renderer of our own (web/report.js) rather than three.js:
//! boxes, cylinders, capsules and spheres are all the URDFs give, it keeps the page at a few
//! hundred kilobytes, and it needs no WebGL (headless browsers in CI often have none). Planar
//! motion opens in the view along the axis the robot moves least in (top view for a planar
//! base); a mouse drag orbits, for spatial robots.
//!
//! A page is a list of [`Section`]s; a sweep folder's page is the same page with further section
//! kinds (a heat map, links to its worst runs): add a variant and its renderer in report.js.

use super::figure::{figure, Figure, Runs, COLOURS};
use super::geometry::{self, LinkParts};
use super::{write_file, WriteError};
use mpc_controllers::names::{self, Coord};
use serde::Serialize;
use std::path::Path;

const TEMPLATE: &str = include_str!("../../web/report.html");
const SCRIPT: &str = include_str!("../../web/report.js");
const STYLE: &str = include_str!("../../web/report.css");
const UPLOT_JS: &str = include_str!("../../web/vendor/uPlot.iife.min.js");
const UPLOT_CSS: &str = include_str!("../../web/vendor/uPlot.min.css");

/// Replay frames kept at most (the log is sampled evenly beyond).
const MAX_FRAMES: usize = 2000;

/// A table of text cells.
#[derive(Debug, Clone, Serialize)]
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

/// One part of the page, drawn by report.js in order.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Section {
    Table {
        title: String,
        table: Table,
    },
    Replay(Replay),
    Figure(Figure),
    /// A sweep's heat maps (cells link to their runs).
    HeatMaps(super::heatmap::HeatMaps),
    /// A table whose first cell in row `i` links to `links[i]` (relative to the page).
    Links {
        title: String,
        table: Table,
        links: Vec<String>,
    },
}

/// The page's data.
#[derive(Debug, Clone, Serialize)]
pub struct Page {
    pub title: String,
    pub sections: Vec<Section>,
}

/// The robot replayed: shapes per link, and per run the link poses of every frame.
#[derive(Debug, Clone, Serialize)]
pub struct Replay {
    pub links: Vec<LinkParts>,
    /// Index of the root link (its trail is drawn when it moves).
    pub root: usize,
    /// The planar root: open in the top view.
    pub planar: bool,
    /// Time of each frame (s).
    pub t: Vec<f64>,
    pub runs: Vec<ReplayRun>,
    /// The reference path of the tracked frame, `[x, y, z]` per frame (empty without one).
    pub reference_path: Vec<[f64; 3]>,
    /// The tracked frame (its trail is drawn), else the last link.
    pub tracked: usize,
}

/// One run's poses.
#[derive(Debug, Clone, Serialize)]
pub struct ReplayRun {
    pub label: String,
    pub colour: [u8; 3],
    /// Per frame, per link, `[x, y, z, qw, qx, qy, qz]` (a run that ended early has fewer frames).
    pub poses: Vec<Vec<[f64; 7]>>,
}

fn round(v: f64) -> f64 {
    (v * 1e5).round() / 1e5
}

/// The replay of `runs`; `None` when the plant has no links (a linear plant).
pub fn replay(runs: &Runs) -> Option<Replay> {
    let robot = &runs.study.scenario().plant_robot;
    let longest = runs
        .runs
        .iter()
        .map(|r| r.1)
        .max_by_key(|l| l.records.len());
    let logged = longest.map(|l| l.links.as_slice()).unwrap_or_default();
    if logged.is_empty() || robot.links.iter().map(|l| &l.name).ne(logged.iter()) {
        return None;
    }
    let n = longest.map_or(0, |l| l.records.len());
    let stride = n.div_ceil(MAX_FRAMES).max(1);
    let frames: Vec<usize> = (0..n).step_by(stride).collect();
    let t = longest
        .map(|l| frames.iter().map(|&k| l.records[k].t).collect())
        .unwrap_or_default();
    let link_index = |name: &str| robot.links.iter().position(|l| l.name == name);
    // The tracked frame: the first owner of a position reference channel, a frame before the base.
    let frame = longest.and_then(|l| {
        let owners = || {
            l.reference.iter().filter_map(|r| match names::parse(r) {
                Some(names::Signal::Coord { owner, coord }) if coord.position_axis().is_some() => {
                    link_index(owner).map(|i| (owner.to_string(), i))
                }
                _ => None,
            })
        };
        owners()
            .find(|(o, _)| o != names::BASE)
            .or_else(|| owners().next())
    });
    let reference_path = match (longest, &frame) {
        (Some(l), Some((owner, link))) => {
            let ch = |c: Coord| {
                l.reference
                    .iter()
                    .position(|r| *r == names::coord(owner, c))
            };
            let axes = [ch(Coord::X), ch(Coord::Y), ch(Coord::Z)];
            frames
                .iter()
                .map(|&k| {
                    let r = &l.records[k];
                    let logged = geometry::pose7(&r.poses[*link]);
                    let mut p = [0.0; 3];
                    for (a, (slot, c)) in p.iter_mut().zip(axes).enumerate() {
                        *slot = round(c.map_or(logged[a], |ri| r.reference[ri]));
                    }
                    p
                })
                .collect()
        }
        _ => Vec::new(),
    };
    let runs_out = runs
        .runs
        .iter()
        .enumerate()
        .map(|(i, (label, log))| ReplayRun {
            label: label.clone(),
            colour: COLOURS[i % COLOURS.len()].1,
            poses: frames
                .iter()
                .filter_map(|&k| log.records.get(k))
                .map(|r| {
                    r.poses
                        .iter()
                        .map(|p| geometry::pose7(p).map(round))
                        .collect()
                })
                .collect(),
        })
        .collect();
    Some(Replay {
        links: geometry::parts(robot),
        root: robot.root,
        planar: runs.study.scenario().plant.root == crate::robot::RootJoint::Planar,
        t,
        runs: runs_out,
        reference_path,
        tracked: frame.map_or(robot.links.len().saturating_sub(1), |f| f.1),
    })
}

/// The page of `runs` with `table` as its summary.
pub fn page(runs: &Runs, table: &Table) -> Page {
    let fig = figure(runs, false);
    let mut sections: Vec<Section> = replay(runs).map(Section::Replay).into_iter().collect();
    sections.push(Section::Table {
        title: "Summary".into(),
        table: table.clone(),
    });
    sections.push(Section::Figure(fig.clone()));
    Page {
        title: fig.title,
        sections,
    }
}

/// Escapes text for HTML element content.
fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
}

/// The page as one HTML document.
pub fn render(page: &Page) -> String {
    // `</` may not appear inside a script element; JSON allows `<\/`.
    let data = serde_json::to_string(page)
        .unwrap_or_else(|_| "{}".into())
        .replace("</", "<\\/");
    TEMPLATE
        .replace("{{title}}", &escape(&page.title))
        .replace("/*{{uplot_css}}*/", UPLOT_CSS)
        .replace("/*{{style}}*/", STYLE)
        .replace("/*{{uplot_js}}*/", UPLOT_JS)
        .replace("/*{{data}}*/", &data)
        .replace("/*{{script}}*/", SCRIPT)
}

/// Writes `dir/report.html` of `runs`.
pub fn write(dir: &Path, runs: &Runs, table: &Table) -> Result<(), WriteError> {
    let page = page(runs, table);
    for section in &page.sections {
        if let Section::Replay(r) = section {
            for w in r.links.iter().flat_map(|l| &l.unread) {
                eprintln!("warning: report.html: {w}");
            }
        }
    }
    write_file(&dir.join("report.html"), render(&page).as_bytes())
}

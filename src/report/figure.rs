//! What the plots show, as plain data: panels of labelled series with units. The same figure is
//! drawn by [`super::plot`] (PNG and SVG) and by the HTML report (uPlot), so the two agree.
//!
//! Panels, in order: a path in the plane for each frame whose `x` and `y` are reference
//! channels (only when asked: the HTML report shows the path in its replay instead), one panel
//! per other tracked signal (output of every run over the reference), the tracking error (a
//! frame's Euclidean position error, else per signal, one panel per unit), each actuated joint's
//! effort as stairs (zero-order hold) with its bounds where they fit the effort's scale, and the
//! solve time per step on a log axis with the sample period as a line.

use crate::robot::{JointKind, RobotDescription};
use crate::sim::RunLog;
use crate::study::Study;
use mpc_controllers::names::{self, Coord, JointQuantity, Signal};
use serde::Serialize;

/// Colours of the runs, in order (then repeating): name and RGB.
pub const COLOURS: &[(&str, [u8; 3])] = &[
    ("blue", [31, 119, 180]),
    ("orange", [255, 127, 14]),
    ("green", [44, 160, 44]),
    ("red", [214, 39, 40]),
    ("purple", [148, 103, 189]),
    ("brown", [140, 86, 75]),
];

/// Colour of references.
pub const REFERENCE: [u8; 3] = [0, 0, 0];
/// Colour of bounds and the sample period.
pub const LIMIT: [u8; 3] = [150, 150, 150];

/// Tracked-signal panels shown at most; the rest are in trajectory.csv.
const MAX_SIGNAL_PANELS: usize = 4;
/// A bound is drawn when it is within this factor of the largest effort (else noted).
const BOUND_FITS: f64 = 3.0;

/// A titled grid of panels.
#[derive(Debug, Clone, Serialize)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
}

/// One chart.
#[derive(Debug, Clone, Serialize)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// y against x in the plane (a frame's path) rather than against time.
    pub path: bool,
    /// y on a log axis (solve times).
    pub log_y: bool,
    pub series: Vec<Series>,
    /// Horizontal lines: bounds, the sample period.
    pub lines: Vec<Line>,
    /// What the panel leaves out (bounds off scale, points dropped from a log axis).
    pub note: Option<String>,
}

/// One curve.
#[derive(Debug, Clone, Serialize)]
pub struct Series {
    pub label: String,
    pub colour: [u8; 3],
    /// Each value held until the next sample (zero-order hold), the last for one `hold` more.
    pub stairs: bool,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
}

/// A horizontal line across a panel.
#[derive(Debug, Clone, Serialize)]
pub struct Line {
    pub label: String,
    pub value: f64,
    pub colour: [u8; 3],
}

/// Unit of a signal: joints by their kind, coordinates by what they are ("" for quaternions);
/// none without a robot (a linear plant's signals carry no units).
pub fn unit(name: &str, robot: Option<&RobotDescription>) -> &'static str {
    let Some(robot) = robot else {
        return "";
    };
    match names::parse(name) {
        Some(Signal::Joint { joint, quantity }) => {
            let prismatic = robot
                .joints
                .iter()
                .any(|j| j.name == joint && j.kind == JointKind::Prismatic);
            match (quantity, prismatic) {
                (JointQuantity::Position, true) => "m",
                (JointQuantity::Velocity, true) => "m/s",
                (JointQuantity::Effort, true) => "N",
                (JointQuantity::Position, false) => "rad",
                (JointQuantity::Velocity, false) => "rad/s",
                (JointQuantity::Effort, false) => "N m",
            }
        }
        Some(Signal::Coord { coord, .. }) => match coord {
            Coord::X | Coord::Y | Coord::Z => "m",
            Coord::Vx | Coord::Vy | Coord::Vz => "m/s",
            Coord::Wx | Coord::Wy | Coord::Wz => "rad/s",
            Coord::Yaw | Coord::Pitch => "rad",
            Coord::Qw | Coord::Qx | Coord::Qy | Coord::Qz => "",
        },
        None => "",
    }
}

/// `name (unit)`, or the name alone for a unitless quantity.
pub fn labelled(name: &str, unit: &str) -> String {
    if unit.is_empty() {
        name.to_string()
    } else {
        format!("{name} ({unit})")
    }
}

/// The runs of one figure: a label and a log each, with the study they ran in.
pub struct Runs<'a> {
    pub study: &'a Study,
    pub runs: Vec<(String, &'a RunLog)>,
}

impl<'a> Runs<'a> {
    /// The log with the most records (its reference is drawn).
    fn longest(&self) -> Option<&'a RunLog> {
        self.runs
            .iter()
            .map(|r| r.1)
            .max_by_key(|l| l.records.len())
    }

    fn colour(i: usize) -> [u8; 3] {
        COLOURS[i % COLOURS.len()].1
    }

    /// Series label: the signal for one run, `controller: signal` for several.
    fn label(&self, run: &str, what: &str) -> String {
        if self.runs.len() == 1 {
            what.to_string()
        } else if what.is_empty() {
            run.to_string()
        } else {
            format!("{run}: {what}")
        }
    }
}

/// Reference channels that are plant signals, as (reference index, signal index) of `log`.
fn tracked(log: &RunLog) -> Vec<(usize, usize)> {
    log.reference
        .iter()
        .enumerate()
        .filter_map(|(ri, n)| log.signals.iter().position(|s| s == n).map(|si| (ri, si)))
        .collect()
}

/// Frames (not the base) whose `x` and `y` are both reference channels.
fn path_frames(log: &RunLog) -> Vec<String> {
    let has = |n: &str| log.reference.iter().any(|r| r == n);
    log.reference
        .iter()
        .filter_map(|n| match names::parse(n) {
            Some(Signal::Coord {
                owner,
                coord: Coord::X,
            }) if owner != names::BASE && has(&names::coord(owner, Coord::Y)) => {
                Some(owner.to_string())
            }
            _ => None,
        })
        .collect()
}

/// Order of the tracked-signal panels: a frame's coordinates, then positions (joints, base),
/// then rates.
fn priority(name: &str, frames: &[String]) -> u8 {
    match names::parse(name) {
        Some(Signal::Coord { owner, .. }) if frames.iter().any(|f| f == owner) => 0,
        Some(Signal::Coord { owner, coord })
            if owner != names::BASE && coord.position_axis().is_some() =>
        {
            0
        }
        Some(Signal::Joint {
            quantity: JointQuantity::Position,
            ..
        }) => 1,
        Some(Signal::Coord {
            coord: Coord::X | Coord::Y | Coord::Z | Coord::Yaw,
            ..
        }) => 1,
        _ => 2,
    }
}

fn is_path_channel(name: &str, frames: &[String]) -> bool {
    matches!(names::parse(name), Some(Signal::Coord { owner, coord: Coord::X | Coord::Y })
        if frames.iter().any(|f| f == owner))
}

/// The figure of `runs`; `paths`: draw a frame's x-y path as a panel of its own.
pub fn figure(runs: &Runs, paths: bool) -> Figure {
    let study = runs.study;
    let kinds: Vec<&str> = runs.runs.iter().map(|r| r.0.as_str()).collect();
    let title = format!("{} - {}", study.name(), kinds.join(", "));
    let mut panels = Vec::new();
    let Some(longest) = runs.longest() else {
        return Figure { title, panels };
    };
    let frames = path_frames(longest);
    let robot = (!longest.links.is_empty()).then_some(&study.scenario().plant_robot);
    if paths {
        for f in &frames {
            panels.push(path_panel(runs, longest, f));
        }
    }
    let mut candidates: Vec<(usize, usize)> = tracked(longest)
        .into_iter()
        .filter(|&(ri, _)| !(paths && is_path_channel(&longest.reference[ri], &frames)))
        .collect();
    candidates.sort_by_key(|&(ri, _)| priority(&longest.reference[ri], &frames));
    let left_out = candidates.len().saturating_sub(MAX_SIGNAL_PANELS);
    candidates.truncate(MAX_SIGNAL_PANELS);
    for &(ri, si) in &candidates {
        let name = &longest.reference[ri];
        panels.push(signal_panel(runs, longest, ri, si, unit(name, robot)));
    }
    if left_out > 0 {
        if let Some(p) = panels.last_mut() {
            p.note = Some(format!("{left_out} more tracked signals in trajectory.csv"));
        }
    }
    let shown: Vec<&str> = candidates
        .iter()
        .map(|&(ri, _)| longest.reference[ri].as_str())
        .collect();
    panels.extend(error_panels(runs, &frames, &shown, robot));
    for (j, joint) in longest.joints.iter().enumerate() {
        panels.push(effort_panel(runs, j, joint, robot));
    }
    panels.push(solve_panel(runs));
    Figure { title, panels }
}

fn times(log: &RunLog) -> Vec<f64> {
    log.records.iter().map(|r| r.t).collect()
}

fn column(log: &RunLog, si: usize) -> Vec<f64> {
    log.records.iter().map(|r| r.truth[si]).collect()
}

fn signal_index(log: &RunLog, name: &str) -> Option<usize> {
    log.signals.iter().position(|s| s == name)
}

fn reference_index(log: &RunLog, name: &str) -> Option<usize> {
    log.reference.iter().position(|s| s == name)
}

fn path_panel(runs: &Runs, longest: &RunLog, frame: &str) -> Panel {
    let (xn, yn) = (names::coord(frame, Coord::X), names::coord(frame, Coord::Y));
    let mut series = Vec::new();
    if let (Some(rx), Some(ry)) = (reference_index(longest, &xn), reference_index(longest, &yn)) {
        series.push(Series {
            label: "reference".into(),
            colour: REFERENCE,
            stairs: false,
            x: longest.records.iter().map(|r| r.reference[rx]).collect(),
            y: longest.records.iter().map(|r| r.reference[ry]).collect(),
        });
    }
    for (i, (run, log)) in runs.runs.iter().enumerate() {
        if let (Some(sx), Some(sy)) = (signal_index(log, &xn), signal_index(log, &yn)) {
            series.push(Series {
                label: runs.label(run, "plant"),
                colour: Runs::colour(i),
                stairs: false,
                x: column(log, sx),
                y: column(log, sy),
            });
        }
    }
    Panel {
        title: format!("{frame} path in the plane"),
        x_label: labelled(&xn, "m"),
        y_label: labelled(&yn, "m"),
        path: true,
        log_y: false,
        series,
        lines: Vec::new(),
        note: None,
    }
}

fn signal_panel(runs: &Runs, longest: &RunLog, ri: usize, si: usize, unit: &str) -> Panel {
    let name = &longest.signals[si];
    let mut series = vec![Series {
        label: "reference".into(),
        colour: REFERENCE,
        stairs: false,
        x: times(longest),
        y: longest.records.iter().map(|r| r.reference[ri]).collect(),
    }];
    for (i, (run, log)) in runs.runs.iter().enumerate() {
        if let Some(s) = signal_index(log, name) {
            series.push(Series {
                label: runs.label(run, "plant"),
                colour: Runs::colour(i),
                stairs: false,
                x: times(log),
                y: column(log, s),
            });
        }
    }
    Panel {
        title: format!("{name} over its reference"),
        x_label: "time (s)".into(),
        y_label: labelled(name, unit),
        path: false,
        log_y: false,
        series,
        lines: Vec::new(),
        note: None,
    }
}

/// Error panels: a frame's position error norm (m) for each path frame, then the errors of the
/// signals `shown` in panels of their own, grouped by unit.
fn error_panels(
    runs: &Runs,
    frames: &[String],
    shown: &[&str],
    robot: Option<&RobotDescription>,
) -> Vec<Panel> {
    let mut groups: Vec<(&'static str, Vec<Series>)> = Vec::new();
    let mut push = |unit: &'static str, s: Series| match groups.iter_mut().find(|g| g.0 == unit) {
        Some(g) => g.1.push(s),
        None => groups.push((unit, vec![s])),
    };
    let mut colour = 0;
    for (i, (run, log)) in runs.runs.iter().enumerate() {
        for f in frames {
            let ch: Vec<(usize, usize)> = tracked(log)
                .into_iter()
                .filter(|&(ri, _)| {
                    matches!(names::parse(&log.reference[ri]),
                        Some(Signal::Coord { owner, coord }) if owner == f && coord.position_axis().is_some())
                })
                .collect();
            let y = log
                .records
                .iter()
                .map(|r| {
                    (ch.iter())
                        .map(|&(ri, si)| (r.truth[si] - r.reference[ri]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                })
                .collect();
            push(
                "m",
                Series {
                    label: runs.label(run, &format!("|{f} position error|")),
                    colour: series_colour(runs.runs.len(), i, &mut colour),
                    stairs: false,
                    x: times(log),
                    y,
                },
            );
        }
        for (ri, si) in tracked(log) {
            let name = &log.reference[ri];
            if !shown.contains(&name.as_str()) {
                continue;
            }
            push(
                unit(name, robot),
                Series {
                    label: runs.label(run, name),
                    colour: series_colour(runs.runs.len(), i, &mut colour),
                    stairs: false,
                    x: times(log),
                    y: log
                        .records
                        .iter()
                        .map(|r| r.truth[si] - r.reference[ri])
                        .collect(),
                },
            );
        }
    }
    groups
        .into_iter()
        .map(|(unit, series)| Panel {
            title: "tracking error (plant - reference)".into(),
            x_label: "time (s)".into(),
            y_label: labelled("error", unit),
            path: false,
            log_y: false,
            series,
            lines: Vec::new(),
            note: None,
        })
        .collect()
}

/// One run: a colour per series; several runs: the run's colour.
fn series_colour(n_runs: usize, run: usize, next: &mut usize) -> [u8; 3] {
    if n_runs == 1 {
        *next += 1;
        Runs::colour(*next - 1)
    } else {
        Runs::colour(run)
    }
}

fn effort_panel(runs: &Runs, j: usize, joint: &str, robot: Option<&RobotDescription>) -> Panel {
    let unit = unit(&names::joint(joint, JointQuantity::Effort), robot);
    let mut series = Vec::new();
    let mut max_abs: f64 = 0.0;
    for (i, (run, log)) in runs.runs.iter().enumerate() {
        let Some(jl) = log.joints.iter().position(|n| n == joint) else {
            continue;
        };
        let y: Vec<f64> = log.records.iter().map(|r| r.u[jl]).collect();
        max_abs = y.iter().fold(max_abs, |m, v| m.max(v.abs()));
        series.push(Series {
            label: runs.label(run, "commanded"),
            colour: Runs::colour(i),
            stairs: true,
            x: times(log),
            y,
        });
    }
    let bound = runs.study.rig().effort_limits().get(j).copied();
    let mut lines = Vec::new();
    let mut note = None;
    if let Some(b) = bound.filter(|b| b.is_finite()) {
        if max_abs == 0.0 || b <= BOUND_FITS * max_abs {
            for v in [b, -b] {
                lines.push(Line {
                    label: format!("bounds +-{b} {unit}"),
                    value: v,
                    colour: LIMIT,
                });
            }
        } else {
            note = Some(format!(
                "bounds +-{b} {unit} off scale (largest |u| {max_abs:.3} {unit})"
            ));
        }
    }
    Panel {
        title: format!("{joint} effort (zero-order hold)"),
        x_label: "time (s)".into(),
        y_label: labelled(&format!("{joint}.u"), unit),
        path: false,
        log_y: false,
        series,
        lines,
        note,
    }
}

fn solve_panel(runs: &Runs) -> Panel {
    let mut series = Vec::new();
    let mut dropped = 0;
    for (i, (run, log)) in runs.runs.iter().enumerate() {
        let (x, y): (Vec<f64>, Vec<f64>) = (log.records.iter())
            .map(|r| (r.t, r.solve_time))
            .filter(|p| {
                let keep = p.1 > 0.0;
                dropped += usize::from(!keep);
                keep
            })
            .unzip();
        series.push(Series {
            label: runs.label(run, "solve time"),
            colour: Runs::colour(i),
            stairs: false,
            x,
            y,
        });
    }
    let period = runs.study.scenario().period;
    Panel {
        title: "controller step time (wall clock)".into(),
        x_label: "time (s)".into(),
        y_label: "solve time (s)".into(),
        path: false,
        log_y: true,
        series,
        lines: vec![Line {
            label: format!("sample period {period} s"),
            value: period,
            colour: LIMIT,
        }],
        note: (dropped > 0).then(|| format!("{dropped} steps of zero time left off the log axis")),
    }
}

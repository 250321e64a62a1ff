//! World files: TOML scenarios -> [`Scenario`]. Errors name the file, the line and the key path.
//!
//! Overrides (`--set key.path=value`) edit the TOML document before it is parsed, so an override
//! is checked exactly like the file itself.

pub mod schema;

use crate::plant::{Ground, InitialState, PlantConfig, RootMode};
use crate::robot::{load_urdf, rpy_to_rotation, Inertial, LoadOptions, RobotDescription};
use mpc_controllers::{Interpolation, Profile};
use nalgebra::{Isometry3, Matrix3, Translation3, Vector3};
pub use schema::*;
use std::path::{Path, PathBuf};

/// A bad world file (or override): names the file, the line where known, the key and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{file}{}: {key}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
pub struct WorldError {
    pub file: PathBuf,
    pub line: Option<usize>,
    /// Dotted key path, e.g. `sim.control_period`.
    pub key: String,
    pub message: String,
}

/// A world file loaded, checked and resolved: everything a run needs.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name used for output folders.
    pub name: String,
    /// The world file.
    pub file: PathBuf,
    /// The parsed file (after overrides), for controller tables and echoing.
    pub world: WorldFile,
    /// The robot as the URDF describes it (before any mismatch).
    pub robot: RobotDescription,
    /// The robot as the plant has it (after `[plant.mismatch]`).
    pub plant_robot: RobotDescription,
    /// The robot as the controller's model has it (after `[model.mismatch]`).
    pub model_robot: RobotDescription,
    pub plant: PlantConfig,
    pub initial: InitialState,
    /// Effort bound of each actuated joint (URDF, or `[plant.effort_limit]`).
    pub effort_limits: Vec<f64>,
    /// Control period (s) and physics steps per period.
    pub period: f64,
    pub substeps: usize,
    /// Number of control steps in the run.
    pub steps: usize,
    /// Reference per tracked signal, in name order (a `[plan]`'s channels after the world's).
    pub reference: Vec<(String, Profile)>,
    /// The manoeuvre of the world's `[plan]` table, planned (or read) when the world loads.
    pub plan: Option<crate::plan::PlannedManoeuvre>,
    text: String,
}

impl Scenario {
    /// Loads a world file with `key.path=value` overrides applied.
    pub fn load(path: &Path, overrides: &[String]) -> Result<Scenario, WorldError> {
        let err = |key: &str, message: String| WorldError {
            file: path.to_path_buf(),
            line: None,
            key: key.into(),
            message,
        };
        let original = std::fs::read_to_string(path)
            .map_err(|e| err("(file)", format!("cannot read: {e}")))?;
        let text = apply_overrides(&original, overrides).map_err(|(k, m)| err(&k, m))?;
        let world = parse_world(&text, path)?;
        let cx = Checker {
            file: path,
            text: &text,
        };
        let scenario = cx.resolve(world)?;
        let mut scenario = Scenario { text, ..scenario };
        crate::plan::attach(&mut scenario)?;
        Ok(scenario)
    }

    /// An error about `key`, with the key's line in the file.
    pub fn error(&self, key: &str, message: impl Into<String>) -> WorldError {
        Checker {
            file: &self.file,
            text: &self.text,
        }
        .err(key, message)
    }

    /// Folder of the world file (relative paths inside it resolve against this).
    pub fn dir(&self) -> PathBuf {
        self.file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default()
    }

    /// The effective world (after overrides) as TOML text.
    pub fn text(&self) -> &str {
        &self.text
    }
}

fn parse_world(text: &str, path: &Path) -> Result<WorldFile, WorldError> {
    let de =
        toml::Deserializer::parse(text).map_err(|e| toml_error(path, text, e, String::new()))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let key = e.path().to_string();
        toml_error(path, text, e.into_inner(), key)
    })
}

fn toml_error(path: &Path, text: &str, e: toml::de::Error, key: String) -> WorldError {
    let line = e.span().map(|s| line_of(text, s.start));
    let line = line.or_else(|| locate(text, &key));
    WorldError {
        file: path.to_path_buf(),
        line,
        key: if key.is_empty() || key == "." {
            "(document)".into()
        } else {
            key
        },
        message: e.message().trim().to_string(),
    }
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())].matches('\n').count() + 1
}

/// Line of a dotted key path in the document (the deepest part of the path that exists).
fn locate(text: &str, key: &str) -> Option<usize> {
    use toml_edit::TableLike;
    enum Node<'a> {
        Item(&'a toml_edit::Item),
        Table(&'a toml_edit::Table),
        Value(&'a toml_edit::Value),
    }
    type Found<'a> = Option<(Option<std::ops::Range<usize>>, &'a toml_edit::Item)>;
    fn keyed<'a>(t: &'a dyn TableLike, part: &str) -> Found<'a> {
        t.get_key_value(part)
            .map(|(k, v)| (k.span().or(v.span()), v))
    }
    let doc = toml_edit::Document::parse(text.to_string()).ok()?;
    let mut node = Node::Item(doc.as_item());
    let mut span = None;
    for part in key.split('.').filter(|p| !p.is_empty()) {
        let index = part.parse::<usize>().ok();
        let next = match (&node, index) {
            (Node::Item(i), Some(n)) => match (i.as_array_of_tables(), i.as_array()) {
                (Some(a), _) => a.get(n).map(|t| (t.span(), Node::Table(t))),
                (_, Some(a)) => a.get(n).map(|v| (v.span(), Node::Value(v))),
                _ => None,
            },
            (Node::Item(i), None) => i
                .as_table_like()
                .and_then(|t| keyed(t, part))
                .map(|(s, v)| (s, Node::Item(v))),
            (Node::Table(t), _) => keyed(*t, part).map(|(s, v)| (s, Node::Item(v))),
            (Node::Value(v), _) => v
                .as_inline_table()
                .and_then(|t| keyed(t, part))
                .map(|(s, v)| (s, Node::Item(v))),
        };
        let Some((s, n)) = next else { break };
        span = s.or(span);
        node = n;
    }
    span.map(|s| line_of(text, s.start))
}

/// Applies `key.path=value` overrides to TOML text. Values are TOML (`5`, `[1, 2]`, `"mpc"`);
/// anything that does not parse as TOML is taken as a string.
pub fn apply_overrides(text: &str, overrides: &[String]) -> Result<String, (String, String)> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| ("(document)".to_string(), e.to_string()))?;
    for o in overrides {
        let (key, value) = o.split_once('=').ok_or_else(|| {
            (
                o.clone(),
                "an override is written key.path=value".to_string(),
            )
        })?;
        let key = key.trim();
        let value: toml_edit::Value = value
            .trim()
            .parse()
            .unwrap_or_else(|_| toml_edit::Value::from(value.trim()));
        let parts: Vec<&str> = key.split('.').collect();
        if parts.iter().any(|p| p.is_empty()) {
            return Err((key.to_string(), "empty key segment in override".into()));
        }
        let mut table = doc.as_table_mut() as &mut dyn toml_edit::TableLike;
        for p in &parts[..parts.len() - 1] {
            if table.get(p).is_none() {
                table.insert(p, toml_edit::Item::Table(toml_edit::Table::new()));
            }
            table = table
                .get_mut(p)
                .and_then(|i| i.as_table_like_mut())
                .ok_or_else(|| (key.to_string(), format!("'{p}' is not a table")))?;
        }
        table.insert(parts[parts.len() - 1], toml_edit::Item::Value(value));
    }
    Ok(doc.to_string())
}

struct Checker<'a> {
    file: &'a Path,
    text: &'a str,
}

fn finite_positive(v: f64) -> bool {
    v.is_finite() && v > 0.0
}

impl Checker<'_> {
    fn err(&self, key: &str, message: impl Into<String>) -> WorldError {
        WorldError {
            file: self.file.to_path_buf(),
            line: locate(self.text, key),
            key: key.into(),
            message: message.into(),
        }
    }

    fn finite(&self, key: &str, values: &[f64]) -> Result<(), WorldError> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(self.err(key, format!("must be finite numbers, got {values:?}")))
        }
    }

    fn resolve(&self, w: WorldFile) -> Result<Scenario, WorldError> {
        let dir = self
            .file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let name = w.name.clone().unwrap_or_else(|| {
            self.file
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "world".into())
        });
        // Robot.
        let mut options = LoadOptions::default();
        if let Some(d) = &w.robot.default_inertial {
            if !finite_positive(d.mass) || !d.inertia.iter().all(|v| finite_positive(*v)) {
                return Err(self.err(
                    "robot.default_inertial",
                    "mass and inertia must be positive finite numbers",
                ));
            }
            options.default_inertial = Some(Inertial {
                mass: d.mass,
                origin: Isometry3::identity(),
                inertia: Matrix3::from_diagonal(&Vector3::from(d.inertia)),
            });
        }
        let urdf_path = dir.join(&w.robot.urdf);
        let robot =
            load_urdf(&urdf_path, &options).map_err(|e| self.err("robot.urdf", e.to_string()))?;
        for (side, m) in [
            ("plant.mismatch", &w.plant.mismatch),
            ("model.mismatch", &w.model.mismatch),
        ] {
            m.validate(&robot).map_err(|e| self.err(side, e))?;
        }
        let plant_robot = w.plant.mismatch.apply(&robot);
        let model_robot = w.model.mismatch.apply(&robot);
        if w.robot.root != RootMode::Fixed && plant_robot.links[plant_robot.root].inertial.is_none()
        {
            return Err(self.err(
                "robot.root",
                format!(
                    "root link '{}' has no <inertial>, so it cannot float",
                    plant_robot.links[plant_robot.root].name
                ),
            ));
        }
        // Physics and timing.
        let p = &w.physics;
        self.finite("physics.gravity", &p.gravity)?;
        if !finite_positive(p.dt) {
            return Err(self.err(
                "physics.dt",
                format!("must be a positive number of seconds, got {}", p.dt),
            ));
        }
        if p.solver_iterations == 0 {
            return Err(self.err("physics.solver_iterations", "must be at least 1"));
        }
        if let Some(g) = &p.ground {
            self.finite("physics.ground", &[g.height, g.friction])?;
            if g.friction < 0.0 {
                return Err(self.err("physics.ground.friction", "must not be negative"));
            }
        }
        let s = &w.sim;
        if !finite_positive(s.duration) {
            return Err(self.err(
                "sim.duration",
                format!("must be a positive number of seconds, got {}", s.duration),
            ));
        }
        if !finite_positive(s.control_period) {
            return Err(self.err(
                "sim.control_period",
                format!(
                    "must be a positive number of seconds, got {}",
                    s.control_period
                ),
            ));
        }
        let ratio = s.control_period / p.dt;
        let substeps = ratio.round();
        if substeps < 1.0 || (ratio - substeps).abs() > 1e-6 * ratio.max(1.0) {
            return Err(self.err(
                "sim.control_period",
                format!(
                    "must be a whole number of physics steps: {} / {} = {ratio}",
                    s.control_period, p.dt
                ),
            ));
        }
        let steps = (s.duration / s.control_period - 1e-9).ceil().max(1.0) as usize;
        // Initial state.
        let moving = robot.moving_joints();
        let names: Vec<&str> = moving
            .iter()
            .map(|&j| robot.joints[j].name.as_str())
            .collect();
        let mut q = vec![0.0; moving.len()];
        let mut v = vec![0.0; moving.len()];
        for (table, out, key) in [
            (&w.robot.initial.q, &mut q, "q"),
            (&w.robot.initial.v, &mut v, "v"),
        ] {
            for (j, val) in table {
                let k = names.iter().position(|n| n == j).ok_or_else(|| {
                    self.err(
                        &format!("robot.initial.{key}.{j}"),
                        format!(
                            "no moving joint '{j}' (moving joints: {})",
                            names.join(", ")
                        ),
                    )
                })?;
                self.finite(&format!("robot.initial.{key}.{j}"), &[*val])?;
                out[k] = *val;
            }
        }
        let i = &w.robot.initial;
        for (k, vals) in [
            ("robot.initial.base_position", &i.base_position),
            ("robot.initial.base_rpy", &i.base_rpy),
            (
                "robot.initial.base_linear_velocity",
                &i.base_linear_velocity,
            ),
            (
                "robot.initial.base_angular_velocity",
                &i.base_angular_velocity,
            ),
        ] {
            self.finite(k, vals)?;
        }
        if w.robot.root == RootMode::Fixed
            && (i.base_linear_velocity != [0.0; 3] || i.base_angular_velocity != [0.0; 3])
        {
            return Err(self.err(
                "robot.initial.base_linear_velocity",
                "a fixed root cannot have a base velocity",
            ));
        }
        let initial = InitialState {
            base_pose: Isometry3::from_parts(
                Translation3::from(Vector3::from(i.base_position)),
                rpy_to_rotation(i.base_rpy),
            ),
            base_linear_velocity: Vector3::from(i.base_linear_velocity),
            base_angular_velocity: Vector3::from(i.base_angular_velocity),
            q,
            v,
        };
        // Effort limits.
        let actuated = plant_robot.actuated_joints();
        let actuated_names: Vec<&str> = actuated
            .iter()
            .map(|&j| robot.joints[j].name.as_str())
            .collect();
        let mut effort_limits: Vec<f64> = actuated
            .iter()
            .map(|&j| plant_robot.joints[j].limits.effort.unwrap_or(f64::INFINITY))
            .collect();
        for (j, lim) in &w.plant.effort_limit {
            let key = format!("plant.effort_limit.{j}");
            let k = actuated_names.iter().position(|n| n == j).ok_or_else(|| {
                self.err(&key, format!("no actuated joint '{j}' (actuated: {}; a joint is actuated when its URDF <limit effort> is positive)", actuated_names.join(", ")))
            })?;
            if !(lim.is_finite() && *lim > 0.0) {
                return Err(self.err(&key, format!("must be a positive finite effort, got {lim}")));
            }
            effort_limits[k] = *lim;
        }
        // Reference.
        let mut reference = Vec::new();
        for (sig, spec) in flatten(&w.reference) {
            let p = spec
                .to_profile(&dir)
                .map_err(|e| self.err(&format!("reference.{sig}"), e))?;
            reference.push((sig, p));
        }
        for (k, d) in w.disturbances.iter().enumerate() {
            let (link, times) = match d {
                DisturbanceSpec::Impulse {
                    link,
                    time,
                    impulse,
                    angular_impulse,
                    point,
                } => {
                    self.finite(
                        &format!("disturbance.{k}"),
                        &[impulse.as_slice(), angular_impulse, point].concat(),
                    )?;
                    (link, vec![*time])
                }
                DisturbanceSpec::Force {
                    link,
                    start,
                    duration,
                    force,
                    torque,
                    point,
                } => {
                    self.finite(
                        &format!("disturbance.{k}"),
                        &[force.as_slice(), torque, point].concat(),
                    )?;
                    if duration.is_nan() || *duration <= 0.0 {
                        return Err(
                            self.err(&format!("disturbance.{k}.duration"), "must be positive")
                        );
                    }
                    (link, vec![*start])
                }
            };
            if robot.link_index(link).is_none() {
                return Err(self.err(
                    &format!("disturbance.{k}.link"),
                    format!("no link named '{link}'"),
                ));
            }
            self.finite(&format!("disturbance.{k}"), &times)?;
        }
        for (sig, b) in flatten(&w.failure.max_abs) {
            if b.is_nan() || b <= 0.0 {
                return Err(self.err(
                    &format!("failure.max_abs.{sig}"),
                    format!("must be a positive bound, got {b}"),
                ));
            }
        }
        for (sig, sd) in flatten(&w.sensors.noise) {
            if !(sd.is_finite() && sd >= 0.0) {
                return Err(self.err(
                    &format!("sensors.noise.{sig}"),
                    format!("must be a standard deviation >= 0, got {sd}"),
                ));
            }
        }
        for l in &w.sensors.links {
            if robot.link_index(l).is_none() {
                return Err(self.err("sensors.links", format!("no link named '{l}'")));
            }
        }
        let plant = PlantConfig {
            root: w.robot.root,
            gravity: Vector3::from(p.gravity),
            dt: p.dt,
            solver_iterations: p.solver_iterations,
            ground: p.ground.as_ref().map(|g| Ground {
                height: g.height,
                friction: g.friction,
            }),
        };
        Ok(Scenario {
            name,
            file: self.file.to_path_buf(),
            robot,
            plant_robot,
            model_robot,
            plant,
            initial,
            effort_limits,
            period: s.control_period,
            substeps: substeps as usize,
            steps,
            reference,
            plan: None,
            world: w,
            text: String::new(),
        })
    }
}

impl ProfileSpec {
    /// The profile, with CSV files read relative to `dir`.
    pub fn to_profile(&self, dir: &Path) -> Result<Profile, String> {
        let interp = |i: &InterpolationSpec| match i {
            InterpolationSpec::Linear => Interpolation::Linear,
            InterpolationSpec::Hold => Interpolation::Hold,
            InterpolationSpec::Smooth => Interpolation::Smooth,
        };
        let p = match self {
            ProfileSpec::Constant { value } => Profile::Constant(*value),
            ProfileSpec::Step {
                time,
                before,
                after,
            } => Profile::Step {
                time: *time,
                before: *before,
                after: *after,
            },
            ProfileSpec::Sinusoid {
                amplitude,
                frequency,
                phase,
                offset,
            } => Profile::Sinusoid {
                amplitude: *amplitude,
                frequency: *frequency,
                phase: *phase,
                offset: *offset,
            },
            ProfileSpec::Piecewise {
                times,
                values,
                interpolation,
            } => Profile::Table {
                times: times.clone(),
                values: values.clone(),
                interpolation: interp(interpolation),
            },
            ProfileSpec::Csv {
                file,
                column,
                interpolation,
            } => {
                let (times, values) = read_csv_column(&dir.join(file), column)?;
                Profile::Table {
                    times,
                    values,
                    interpolation: interp(interpolation),
                }
            }
        };
        let nums: Vec<f64> = match &p {
            Profile::Constant(v) => vec![*v],
            Profile::Step {
                time,
                before,
                after,
            } => vec![*time, *before, *after],
            Profile::Sinusoid {
                amplitude,
                frequency,
                phase,
                offset,
            } => vec![*amplitude, *frequency, *phase, *offset],
            Profile::Table { .. } => vec![],
        };
        if nums.iter().any(|v| !v.is_finite()) {
            return Err(format!("numbers must be finite, got {nums:?}"));
        }
        p.validate()?;
        Ok(p)
    }
}

/// Reads column `column` against column `t` of a CSV file with a header row.
pub fn read_csv_column(path: &Path, column: &str) -> Result<(Vec<f64>, Vec<f64>), String> {
    let mut r = csv::Reader::from_path(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let headers = r
        .headers()
        .map_err(|e| format!("{}: {e}", path.display()))?
        .clone();
    let find = |name: &str| {
        headers
            .iter()
            .position(|h| h.trim() == name)
            .ok_or_else(|| {
                format!(
                    "{}: no column '{name}' (columns: {})",
                    path.display(),
                    headers.iter().collect::<Vec<_>>().join(", ")
                )
            })
    };
    let (it, ic) = (find("t")?, find(column)?);
    let (mut times, mut values) = (Vec::new(), Vec::new());
    for (row, rec) in r.records().enumerate() {
        let rec = rec.map_err(|e| format!("{}: {e}", path.display()))?;
        let num = |i: usize| -> Result<f64, String> {
            rec.get(i)
                .and_then(|s| s.trim().parse::<f64>().ok())
                .ok_or_else(|| {
                    format!(
                        "{}: line {}: column {}: not a number",
                        path.display(),
                        row + 2,
                        headers.get(i).unwrap_or("?")
                    )
                })
        };
        times.push(num(it)?);
        values.push(num(ic)?);
    }
    Ok((times, values))
}

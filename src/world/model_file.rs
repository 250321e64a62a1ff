//! Model files: the input-output models `mpc-testbed identify` writes (TOML), and the step that
//! puts one in place of `controller.<kind>.model = { file = "..." }` before the world is parsed,
//! so a run's `world.toml` records the model it ran with.
//!
//! A file holds what one experiment gave: a step or impulse response, a transfer function (SISO)
//! or a CARIMA model (MIMO), a first-order-plus-delay fit, the control period it was sampled at,
//! the signals it relates and their operating point. Each classic kind takes one section:
//! `dmc` the step response, `mac` the impulse response, `gpc` the CARIMA model or the transfer
//! function, `epsac` and `ehac` the transfer function, `pfc` the first-order fit;
//! `tilt_mpc` the tilt model (`[tilt]`), whose signals are the world's own keys (none filled in).

use mpc_controllers::iomodel::{Carima, ImpulseResponse, StepResponse, TransferFunction};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

/// `K e^(-theta s) / (tau s + 1)` fitted to a step response (PFC's internal model).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FirstOrderFit {
    /// Static gain `K`.
    pub gain: f64,
    /// Time constant `tau` (s).
    pub time_constant: f64,
    /// Dead time in control periods.
    pub delay: usize,
}

/// A model file (see the module docs).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// What made it (free text).
    #[serde(default)]
    pub source: String,
    /// Sample period of the model (s): must equal the world's control period.
    pub period: f64,
    /// Actuated joints the model's inputs are.
    #[serde(default)]
    pub inputs: Vec<String>,
    /// Measured signals the model's outputs are.
    #[serde(default)]
    pub outputs: Vec<String>,
    /// Input operating point (effort the model's zero input is).
    #[serde(default)]
    pub u0: Vec<f64>,
    /// Output operating point (signal value the model's zero output is).
    #[serde(default)]
    pub y0: Vec<f64>,
    /// Figures of the fit (e.g. `nrmse_simulation`, `repeats`).
    #[serde(default)]
    pub fit: BTreeMap<String, f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub step_response: Option<StepResponse>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub impulse_response: Option<ImpulseResponse>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub transfer_function: Option<TransferFunction>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub carima: Option<Carima>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_order: Option<FirstOrderFit>,
    /// The two-state tilt model of a balancing robot (`switching` experiment).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tilt: Option<mpc_controllers::iomodel::tilt::TiltModel>,
}

/// A model file that cannot be used where the world names it: `key` is the world's key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {message}")]
pub struct ModelFileError {
    /// Key path in the world, e.g. `controller.dmc.model.file`.
    pub key: String,
    pub message: String,
}

impl ModelFile {
    /// Reads and parses a model file.
    pub fn read(path: &Path) -> Result<ModelFile, String> {
        let text = crate::bounded::read_to_string(path, crate::bounded::MAX_TEXT_BYTES)
            .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
        let de =
            toml::Deserializer::parse(&text).map_err(|e| format!("{}: {e}", path.display()))?;
        serde_path_to_error::deserialize(de).map_err(|e| {
            format!(
                "{}: {}: {}",
                path.display(),
                e.path(),
                super::source::readable_numbers(e.inner().message().trim())
            )
        })
    }

    /// As TOML text.
    pub fn to_toml(&self) -> Result<String, toml::ser::Error> {
        toml::to_string(self)
    }

    /// The model section `kind` predicts with, as a TOML value of its `model` key.
    fn section(&self, kind: &str) -> Result<toml::Value, String> {
        let missing = |what: &str| {
            format!("the file has no [{what}] section, which {kind} needs (run `identify` with an experiment that gives it)")
        };
        let v = match kind {
            "dmc" => toml::Value::try_from(
                self.step_response
                    .as_ref()
                    .ok_or(missing("step_response"))?,
            ),
            "mac" => toml::Value::try_from(
                self.impulse_response
                    .as_ref()
                    .ok_or(missing("impulse_response"))?,
            ),
            "gpc" => match (&self.carima, &self.transfer_function) {
                (Some(c), _) => toml::Value::try_from(c),
                (None, Some(tf)) => toml::Value::try_from(Carima {
                    tf: vec![vec![tf.clone()]],
                    c: Vec::new(),
                }),
                (None, None) => return Err(missing("carima] or [transfer_function")),
            },
            "epsac" | "ehac" => toml::Value::try_from(
                self.transfer_function
                    .as_ref()
                    .ok_or(missing("transfer_function"))?,
            ),
            "pfc" => {
                let f = self.first_order.as_ref().ok_or(missing("first_order"))?;
                let mut t = toml::Table::new();
                t.insert("kind".into(), "first_order".into());
                t.insert("gain".into(), f.gain.into());
                t.insert("time_constant".into(), f.time_constant.into());
                t.insert("delay".into(), (f.delay as i64).into());
                Ok(toml::Value::Table(t))
            }
            "tilt_mpc" => toml::Value::try_from(self.tilt.as_ref().ok_or(missing("tilt"))?),
            other => return Err(format!("{other} takes no model file")),
        };
        v.map_err(|e| format!("cannot convert the model: {e}"))
    }
}

/// Replaces every `controller.<kind>.model = { file = "..." }` of the classic kinds in `text` by
/// the file's section (paths relative to `dir`) and fills `controller.<kind>.signals` from the
/// file where the world leaves it out. The model's period must equal `sim.control_period`.
pub fn inline_model_files(
    text: &str,
    dir: &Path,
    kinds: &[&str],
) -> Result<String, ModelFileError> {
    let mut doc: toml_edit::DocumentMut = match text.parse() {
        Ok(d) => d,
        // A document that does not parse is reported by the parser with its line.
        Err(_) => return Ok(text.to_string()),
    };
    let period = doc
        .get("sim")
        .and_then(|s| s.get("control_period"))
        .and_then(|p| p.as_float().or(p.as_integer().map(|i| i as f64)));
    let mut changed = false;
    for kind in kinds {
        let Some(table) = doc
            .get_mut("controller")
            .and_then(|c| c.get_mut(kind))
            .and_then(|t| t.as_table_like_mut())
        else {
            continue;
        };
        let file = match table.get("model").and_then(|m| m.get("file")) {
            Some(f) => f
                .as_str()
                .map(str::to_string)
                .ok_or_else(|| ModelFileError {
                    key: format!("controller.{kind}.model.file"),
                    message: "must be a path (a string)".into(),
                })?,
            None => continue,
        };
        let key = format!("controller.{kind}.model.file");
        let err = |message: String| ModelFileError {
            key: key.clone(),
            message,
        };
        let extra: Vec<String> = table
            .get("model")
            .and_then(|m| m.as_table_like())
            .map(|m| {
                m.iter()
                    .map(|(k, _)| k.to_string())
                    .filter(|k| k != "file")
                    .collect()
            })
            .unwrap_or_default();
        if !extra.is_empty() {
            return Err(err(format!(
                "a model from a file takes no other model keys (found {})",
                extra.join(", ")
            )));
        }
        let m = ModelFile::read(&dir.join(&file)).map_err(&err)?;
        if let Some(p) = period {
            if !(m.period.is_finite() && (m.period - p).abs() <= 1e-9 * p.abs().max(1.0)) {
                return Err(err(format!(
                    "the model in {file} is sampled at {} s, the world's sim.control_period is {p} s",
                    m.period
                )));
            }
        }
        let section = m.section(kind).map_err(|e| err(format!("{file}: {e}")))?;
        table.insert("model", to_item(&section));
        if *kind != "tilt_mpc" {
            fill_signals(table, &m);
        }
        changed = true;
    }
    Ok(if changed {
        doc.to_string()
    } else {
        text.to_string()
    })
}

/// `signals.outputs`, `inputs`, `y0`, `u0` from the file where the world does not give them.
fn fill_signals(table: &mut dyn toml_edit::TableLike, m: &ModelFile) {
    let lists: [(&str, toml::Value); 4] = [
        ("outputs", m.outputs.clone().into()),
        ("inputs", m.inputs.clone().into()),
        ("y0", m.y0.clone().into()),
        ("u0", m.u0.clone().into()),
    ];
    if table.get("signals").is_none() {
        table.insert("signals", toml_edit::Item::Table(toml_edit::Table::new()));
    }
    let Some(signals) = table.get_mut("signals").and_then(|s| s.as_table_like_mut()) else {
        return;
    };
    for (key, value) in lists {
        let empty = value.as_array().is_some_and(|a| a.is_empty());
        if signals.get(key).is_none() && !empty {
            signals.insert(key, to_item(&value));
        }
    }
}

/// A `toml` value as a `toml_edit` item (through its text).
fn to_item(v: &toml::Value) -> toml_edit::Item {
    let text = format!("x = {v}");
    text.parse::<toml_edit::DocumentMut>()
        .ok()
        .and_then(|d| d.get("x").cloned())
        .unwrap_or_default()
}

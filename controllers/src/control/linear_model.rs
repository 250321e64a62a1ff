//! The linear prediction model of `lqr`, `mpc` and `ampc` from their settings: given matrices
//! (discrete or continuous, discretised here) or the controller's model linearised at an
//! operating point.

use crate::horizon::DiscreteModel;
use crate::model::Dynamics;
use crate::solve::riccati::discretize;
use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// Where the prediction model comes from (`[controller.mpc.model]`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ModelSource {
    /// `Dynamics::linearize(x0, u0, Some(period))` of the controller's model.
    Linearize,
    /// The matrices `a`, `b` (and `c`, `e`) given in the settings.
    Matrices,
}

/// The prediction model's settings.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ModelSettings {
    /// `linearize` or `matrices`.
    pub source: ModelSource,
    /// Operating-point state. For `linearize` the linearization point (default the model's
    /// neutral state: zeros with an identity base quaternion); for `matrices` default zeros.
    #[serde(default)]
    pub x0: Vec<f64>,
    /// Operating-point input (default zeros).
    #[serde(default)]
    pub u0: Vec<f64>,
    /// `matrices`: state matrix, as rows.
    #[serde(default)]
    pub a: Vec<Vec<f64>>,
    /// `matrices`: input matrix, as rows (nx rows of nu).
    #[serde(default)]
    pub b: Vec<Vec<f64>>,
    /// `matrices`: affine term (default zeros): `x' = A x + B u + e`.
    #[serde(default)]
    pub e: Vec<f64>,
    /// `matrices`: whether `a`, `b`, `e` are continuous (default true; discretised by a zero-order
    /// hold at the control period) or already discrete.
    #[serde(default = "yes")]
    pub continuous: bool,
    /// `matrices`: state names (default `x0`, `x1`, ...); `linearize`: the model's names are used.
    #[serde(default)]
    pub state_names: Vec<String>,
    /// Output matrix rows `y = C x` (optional, either source); each row named in `outputs`.
    #[serde(default)]
    pub c: Vec<Vec<f64>>,
    /// Names of the rows of `c` (measured-signal names when they are measured).
    #[serde(default)]
    pub outputs: Vec<String>,
}

fn yes() -> bool {
    true
}

fn rows_to_matrix(
    rows: &[Vec<f64>],
    ncols: Option<usize>,
    what: &str,
) -> Result<DMatrix<f64>, ControlError> {
    let nc = ncols.or_else(|| rows.first().map(|r| r.len())).unwrap_or(0);
    if rows.iter().any(|r| r.len() != nc) {
        return Err(ControlError::Config(format!(
            "{what}: every row needs {nc} entries"
        )));
    }
    if rows.iter().flatten().any(|v| !v.is_finite()) {
        return Err(ControlError::Config(format!(
            "{what}: entries must be finite"
        )));
    }
    Ok(DMatrix::from_fn(rows.len(), nc, |i, j| rows[i][j]))
}

/// A prediction model resolved from [`ModelSettings`]: discrete model at the control period,
/// names, the output map and the operating point.
#[derive(Debug, Clone)]
pub struct ResolvedModel {
    /// Discrete affine model.
    pub model: DiscreteModel,
    /// State names.
    pub state_names: Vec<String>,
    /// Output names (rows of `c`).
    pub output_names: Vec<String>,
    /// Output rows.
    pub c: DMatrix<f64>,
    /// Constant term of each output row, `y = c x + offset`: for the model's own outputs
    /// (`linearize`), `g(x0) - C x0` of the output map's linearisation; zero for given rows.
    pub offset: DVector<f64>,
    /// Operating-point state.
    pub x0: DVector<f64>,
    /// Operating-point input.
    pub u0: DVector<f64>,
}

impl ResolvedModel {
    /// Resolves the settings against the controller's dynamics (if any) at sample time `dt`.
    pub fn new(
        ms: &ModelSettings,
        dynamics: Option<&dyn Dynamics>,
        nu: usize,
        dt: f64,
    ) -> Result<Self, ControlError> {
        if !(dt.is_finite() && dt > 0.0) {
            return Err(ControlError::Config(format!(
                "control period must be > 0 (got {dt})"
            )));
        }
        let vec_or_zero = |v: &[f64], n: usize, what: &str| -> Result<DVector<f64>, ControlError> {
            if v.is_empty() {
                Ok(DVector::zeros(n))
            } else if v.len() == n && v.iter().all(|x| x.is_finite()) {
                Ok(DVector::from_column_slice(v))
            } else {
                Err(ControlError::Config(format!(
                    "model.{what}: need {n} finite values"
                )))
            }
        };
        let mut outputs = Outputs {
            names: ms.outputs.clone(),
            rows: ms.c.clone(),
            offset: vec![0.0; ms.c.len()],
        };
        let (model, state_names, x0, u0) = match ms.source {
            ModelSource::Linearize => {
                let d = dynamics.ok_or_else(|| {
                    ControlError::Config(
                        "model.source = \"linearize\" needs the controller's dynamics model".into(),
                    )
                })?;
                if d.nu() != nu {
                    return Err(ControlError::Config(format!(
                        "model has {} inputs, the robot {nu} actuated joints",
                        d.nu()
                    )));
                }
                let x0 = if ms.x0.is_empty() {
                    d.neutral_state()
                } else {
                    vec_or_zero(&ms.x0, d.nx(), "x0")?
                };
                let u0 = vec_or_zero(&ms.u0, nu, "u0")?;
                let lin = d.linearize(&x0, &u0, Some(dt)).map_err(|e| {
                    ControlError::Config(format!(
                        "model.source = \"linearize\": the model cannot be linearized at \
                         model.x0 = [{}], model.u0 = [{}]: {e}",
                        join(&x0),
                        join(&u0)
                    ))
                })?;
                let states = d.state_names();
                // The model's task-space outputs, linearised: y = y0 + C (x - x0).
                for (i, name) in d.output_names().iter().enumerate() {
                    if !states.contains(name) && !outputs.names.contains(name) {
                        outputs.names.push(name.clone());
                        outputs.rows.push(lin.c.row(i).iter().copied().collect());
                        outputs.offset.push(lin.y0[i] - (lin.c.row(i) * &x0)[0]);
                    }
                }
                (DiscreteModel::from_linearization(&lin), states, x0, u0)
            }
            ModelSource::Matrices => {
                let a = rows_to_matrix(&ms.a, None, "model.a")?;
                let nx = a.nrows();
                if nx == 0 || a.ncols() != nx {
                    return Err(ControlError::Config(
                        "model.a must be square and non-empty".into(),
                    ));
                }
                let b = rows_to_matrix(&ms.b, Some(nu), "model.b")?;
                if b.nrows() != nx {
                    return Err(ControlError::Config(format!(
                        "model.b needs {nx} rows of {nu}"
                    )));
                }
                let e = vec_or_zero(&ms.e, nx, "e")?;
                let model = if ms.continuous {
                    let (ad, bd, ed) = discretize(&a, &b, &e, dt);
                    DiscreteModel {
                        a: ad,
                        b: bd,
                        e: ed,
                    }
                } else {
                    DiscreteModel { a, b, e }
                };
                let names = if ms.state_names.is_empty() {
                    (0..nx).map(|i| format!("x{i}")).collect()
                } else if ms.state_names.len() == nx {
                    ms.state_names.clone()
                } else {
                    return Err(ControlError::Config(format!(
                        "model.state_names: need {nx} names"
                    )));
                };
                (
                    model,
                    names,
                    vec_or_zero(&ms.x0, nx, "x0")?,
                    vec_or_zero(&ms.u0, nu, "u0")?,
                )
            }
        };
        let nx = model.a.nrows();
        if ms.c.len() != ms.outputs.len() {
            return Err(ControlError::Config(format!(
                "model.c has {} rows but {} output names",
                ms.c.len(),
                ms.outputs.len()
            )));
        }
        let c = rows_to_matrix(&outputs.rows, Some(nx), "model.c")?;
        if outputs.offset.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Config(
                "model.x0: the model's outputs are not finite there".into(),
            ));
        }
        if model
            .a
            .iter()
            .chain(model.b.iter())
            .chain(model.e.iter())
            .any(|v| !v.is_finite())
        {
            return Err(ControlError::Config(
                "the prediction model is not finite".into(),
            ));
        }
        Ok(ResolvedModel {
            model,
            state_names,
            output_names: outputs.names,
            c,
            offset: DVector::from_vec(outputs.offset),
            x0,
            u0,
        })
    }

    /// The row mapping the state to a named output or state.
    pub fn row(&self, name: &str) -> Result<DVector<f64>, ControlError> {
        if let Some(i) = self.output_names.iter().position(|s| s == name) {
            return Ok(self.c.row(i).transpose());
        }
        if let Some(i) = self.state_names.iter().position(|s| s == name) {
            let mut r = DVector::zeros(self.state_names.len());
            r[i] = 1.0;
            return Ok(r);
        }
        Err(ControlError::Config(format!(
            "'{name}' is neither a model output ({}) nor a state ({})",
            self.output_names.join(", "),
            self.state_names.join(", ")
        )))
    }

    /// The constant term of a named output or state (zero for a state).
    pub fn offset_of(&self, name: &str) -> f64 {
        self.output_names
            .iter()
            .position(|s| s == name)
            .map_or(0.0, |i| self.offset[i])
    }

    /// The constant terms of named rows ([`ResolvedModel::offset_of`]).
    pub fn offsets(&self, names: &[String]) -> DVector<f64> {
        DVector::from_iterator(names.len(), names.iter().map(|n| self.offset_of(n)))
    }

    /// Stacks named rows.
    pub fn rows(&self, names: &[String]) -> Result<DMatrix<f64>, ControlError> {
        let nx = self.state_names.len();
        let mut m = DMatrix::zeros(names.len(), nx);
        for (i, n) in names.iter().enumerate() {
            m.row_mut(i).copy_from(&self.row(n)?.transpose());
        }
        Ok(m)
    }
}

/// Output rows being gathered: the settings' rows, then the model's own outputs.
struct Outputs {
    names: Vec<String>,
    rows: Vec<Vec<f64>>,
    offset: Vec<f64>,
}

/// `v` as comma-separated values.
fn join(v: &DVector<f64>) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

//! Disturbance models of a linear prediction: a constant disturbance `d` on the inputs or on
//! measured channels, estimated with the state by a Kalman filter on the augmented model, so
//! that tracking is offset-free against a constant mismatch.

use crate::horizon::DiscreteModel;
use nalgebra::{DMatrix, DVector};

/// Disturbance model for offset-free tracking.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Disturbance {
    /// None.
    #[default]
    None,
    /// Constant disturbance on each input: `x+ = A x + B (u + d)`.
    Input,
    /// Constant offset on each measured channel: `y_m = C_m x + d`.
    Output,
}

/// A [`Disturbance`] on a linear prediction: the maps of `d` into the state (`B_d`), the tracked
/// (`C_dz`), soft-bounded (`C_ds`) and measured (`C_dm`) variables, and the measurement map `C_m`
/// of the state.
#[derive(Debug, Clone)]
pub struct Augmentation {
    /// How `d` enters.
    pub kind: Disturbance,
    /// Disturbance dimension.
    pub nd: usize,
    /// `B_d` (nx x nd): the model's `B` for an input disturbance, else zero.
    pub bd: DMatrix<f64>,
    /// `C_dz` (nz x nd): `d` in the tracked variables.
    pub cd_z: DMatrix<f64>,
    /// `C_ds` (ns x nd): `d` in the soft-bounded variables.
    pub cd_s: DMatrix<f64>,
    /// `C_dm` (nm x nd): `d` in the measurements.
    pub cd_m: DMatrix<f64>,
    /// `C_m` (nm x nx): the measurements of the state.
    pub cm: DMatrix<f64>,
}

impl Augmentation {
    /// `kind` on a model with input matrix `b` measured by `cm` (rows named `measured`); an
    /// output disturbance sits on the measured channels `channels` and shifts the tracked
    /// (`track`) and soft-bounded (`soft`) variables of the same names.
    pub fn new(
        kind: Disturbance,
        b: &DMatrix<f64>,
        cm: DMatrix<f64>,
        measured: &[String],
        channels: &[String],
        track: &[String],
        soft: &[String],
    ) -> Self {
        let (nx, nu) = b.shape();
        let sel = |names: &[String]| {
            DMatrix::from_fn(names.len(), channels.len(), |i, j| {
                if names[i] == channels[j] {
                    1.0
                } else {
                    0.0
                }
            })
        };
        let nm = cm.nrows();
        let (nd, bd, cd_z, cd_s, cd_m) = match kind {
            Disturbance::None => (
                0,
                DMatrix::zeros(nx, 0),
                DMatrix::zeros(track.len(), 0),
                DMatrix::zeros(soft.len(), 0),
                DMatrix::zeros(nm, 0),
            ),
            Disturbance::Input => (
                nu,
                b.clone(),
                DMatrix::zeros(track.len(), nu),
                DMatrix::zeros(soft.len(), nu),
                DMatrix::zeros(nm, 0),
            ),
            Disturbance::Output => (
                channels.len(),
                DMatrix::zeros(nx, channels.len()),
                sel(track),
                sel(soft),
                sel(measured),
            ),
        };
        Augmentation {
            kind,
            nd,
            bd,
            cd_z,
            cd_s,
            cd_m,
            cm,
        }
    }

    /// The augmented model `(A_a, B_a, e_a, C_a)` on `(x, d)` (`d` constant) for the filter.
    pub fn augment(
        &self,
        m: &DiscreteModel,
    ) -> (DMatrix<f64>, DMatrix<f64>, DVector<f64>, DMatrix<f64>) {
        let (nx, nu) = m.b.shape();
        let nd = self.nd;
        let mut a = DMatrix::identity(nx + nd, nx + nd);
        a.view_mut((0, 0), (nx, nx)).copy_from(&m.a);
        let mut b = DMatrix::zeros(nx + nd, nu);
        b.view_mut((0, 0), (nx, nu)).copy_from(&m.b);
        let mut e = DVector::zeros(nx + nd);
        e.rows_mut(0, nx).copy_from(&m.e);
        let nm = self.cm.nrows();
        let mut c = DMatrix::zeros(nm, nx + nd);
        c.view_mut((0, 0), (nm, nx)).copy_from(&self.cm);
        match self.kind {
            Disturbance::None => {}
            Disturbance::Input => a.view_mut((0, nx), (nx, nd)).copy_from(&m.b),
            Disturbance::Output => c.view_mut((0, nx), (nm, nd)).copy_from(&self.cd_m),
        }
        (a, b, e, c)
    }
}

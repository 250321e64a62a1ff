//! Computed-torque (inverse dynamics) control of a frame's position, for fixed-base and
//! free-floating robots alike (`kind = "inverse_dynamics"`, paper 003 section V-C).
//!
//! With `x = (q, v)`, the model's `M(q)`, bias `h(q, v)` plus its viscous damping, the actuation
//! selection `S` (rows of unactuated coordinates are zero: a free-floating base is unforced), and
//! the frame's Jacobian `J` with `J' v` (its acceleration bias):
//!
//! 1. the workspace law `a_d = a_ref + Kd (v_ref - J v) + Kp (p_ref - p)` on the chosen axes;
//! 2. the unforced rows `M_uu a_u + M_ua a_a + h_u = 0` give `a_u = -M_uu^-1 (M_ua a_a + h_u)`, so
//!    the frame acceleration is `J* a_a + c` with `J* = J_a - J_u M_uu^-1 M_ua` (the generalized
//!    Jacobian in acceleration form; it equals the momentum-conserving generalized Jacobian, and it
//!    stays exact when the momentum is not zero) and `c = J' v - J_u M_uu^-1 h_u`;
//! 3. `a_a = J*^+ (a_d - c)` (damped least squares, `damping` below) and the efforts are the actuated
//!    rows of `M a + h`.
//!
//! The reference is `<frame>.x|y|z` channels; velocity channels `<frame>.vx|vy|vz` are used when the
//! reference has them, otherwise velocity and acceleration come from central differences of the
//! reference samples (preview and the previous sample), second order in the period.

use crate::control::fault::Fault;
use crate::control::settings::broadcast;
use crate::model::RigidBody;
use crate::seam::*;
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// Settings of `[controller.inverse_dynamics]`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct InverseDynamicsSettings {
    /// Controlled frame (default `tip`).
    #[serde(default = "tip")]
    pub frame: String,
    /// Controlled world axes of the frame origin, from `x`, `y`, `z` (default `["x", "y"]`).
    #[serde(default = "xy")]
    pub axes: Vec<String>,
    /// Position gains (1/s^2): one value or one per axis.
    pub kp: Vec<f64>,
    /// Velocity gains (1/s): one value or one per axis.
    pub kd: Vec<f64>,
    /// Damped-least-squares factor of the task inverse (default 1e-9, i.e. a plain inverse away
    /// from singularities).
    #[serde(default = "small")]
    pub damping: f64,
}

fn tip() -> String {
    "tip".into()
}
fn xy() -> Vec<String> {
    vec!["x".into(), "y".into()]
}
fn small() -> f64 {
    1e-9
}

/// The computed-torque controller.
pub struct InverseDynamics {
    model: Box<dyn RigidBody>,
    frame: String,
    axes: Vec<usize>,
    kp: DVector<f64>,
    kd: DVector<f64>,
    damping: f64,
    /// Reference index of each axis' position and (if present) velocity channel.
    pos_ref: Vec<usize>,
    vel_ref: Option<Vec<usize>>,
    actuated: Vec<usize>,
    unactuated: Vec<usize>,
    /// Columns of `S` by actuated coordinate: effort `j` drives velocity coordinate `actuated[j]`.
    previous_ref: Option<DVector<f64>>,
    dt: f64,
}

impl InverseDynamics {
    /// Builds the controller on the model; the reference must have `<frame>.<axis>` channels.
    pub fn new(
        signals: &Signals,
        settings: &InverseDynamicsSettings,
        model: Box<dyn RigidBody>,
    ) -> Result<InverseDynamics, ControlError> {
        let frames = model.frame_names();
        if !frames.iter().any(|f| f == &settings.frame) {
            return Err(ControlError::Config(format!(
                "frame: no frame '{}' in the model (frames: {})",
                settings.frame,
                frames.join(", ")
            )));
        }
        if settings.axes.is_empty() {
            return Err(ControlError::Config("axes: at least one axis".into()));
        }
        let axes = settings
            .axes
            .iter()
            .map(|a| match a.as_str() {
                "x" => Ok(0),
                "y" => Ok(1),
                "z" => Ok(2),
                o => Err(ControlError::Config(format!(
                    "axes: '{o}' is not one of x, y, z"
                ))),
            })
            .collect::<Result<Vec<_>, _>>()?;
        let n = axes.len();
        let kp = broadcast(&settings.kp, n, "kp")?;
        let kd = broadcast(&settings.kd, n, "kd")?;
        if kp.iter().chain(&kd).any(|g| !g.is_finite() || *g < 0.0) {
            return Err(ControlError::Config(
                "kp, kd: gains must be finite and non-negative".into(),
            ));
        }
        if !(settings.damping.is_finite() && settings.damping >= 0.0) {
            return Err(ControlError::Config(
                "damping: must be finite and non-negative".into(),
            ));
        }
        let pos_ref = settings
            .axes
            .iter()
            .map(|a| signals.reference_index(&format!("{}.{a}", settings.frame)))
            .collect::<Result<Vec<_>, _>>()?;
        let vel_ref = settings
            .axes
            .iter()
            .map(|a| {
                signals
                    .reference_index(&format!("{}.v{a}", settings.frame))
                    .ok()
            })
            .collect::<Option<Vec<_>>>();
        let s = model.actuation();
        if s.ncols() != signals.actuated.len() {
            return Err(ControlError::Config(format!(
                "the model has {} inputs, the robot {} actuated joints",
                s.ncols(),
                signals.actuated.len()
            )));
        }
        let mut actuated = Vec::new();
        for j in 0..s.ncols() {
            let col = s.column(j);
            let rows: Vec<usize> = (0..s.nrows()).filter(|&i| col[i] != 0.0).collect();
            if rows.len() != 1 || col[rows[0]] != 1.0 {
                return Err(ControlError::Config(
                    "the model's actuation is not a selection of velocity coordinates".into(),
                ));
            }
            actuated.push(rows[0]);
        }
        let unactuated = (0..model.nv()).filter(|i| !actuated.contains(i)).collect();
        if actuated.len() < n {
            return Err(ControlError::Config(format!(
                "{} actuated joints cannot control {n} axes",
                actuated.len()
            )));
        }
        Ok(InverseDynamics {
            model,
            frame: settings.frame.clone(),
            axes,
            kp,
            kd,
            damping: settings.damping,
            pos_ref,
            vel_ref,
            actuated,
            unactuated,
            previous_ref: None,
            dt: signals.period,
        })
    }

    /// Reference position, velocity and acceleration of the controlled axes.
    fn reference(&self, preview: &Preview) -> (DVector<f64>, DVector<f64>, DVector<f64>) {
        let n = self.axes.len();
        let pick = |k: usize, idx: &[usize]| {
            DVector::from_iterator(n, idx.iter().map(|&i| preview.at(k)[i]))
        };
        let dt = if preview.dt > 0.0 {
            preview.dt
        } else {
            self.dt
        };
        let p0 = pick(0, &self.pos_ref);
        let p1 = pick(1, &self.pos_ref);
        let (v, a) = match (&self.vel_ref, &self.previous_ref) {
            (Some(vi), Some(prev_v)) => {
                let v0 = pick(0, vi);
                let v1 = pick(1, vi);
                let a = (&v1 - prev_v) / (2.0 * dt);
                (v0, a)
            }
            (Some(vi), None) => {
                let v0 = pick(0, vi);
                let a = (pick(1, vi) - &v0) / dt;
                (v0, a)
            }
            (None, Some(prev)) => (
                (&p1 - prev) / (2.0 * dt),
                (&p1 - 2.0 * &p0 + prev) / (dt * dt),
            ),
            (None, None) => {
                let p2 = pick(2, &self.pos_ref);
                ((&p1 - &p0) / dt, (&p2 - 2.0 * &p1 + &p0) / (dt * dt))
            }
        };
        (p0, v, a)
    }

    /// Efforts for state `(q, v)` and the task acceleration `a_d`; also the task matrix `J*`.
    fn efforts(
        &self,
        q: &DVector<f64>,
        v: &DVector<f64>,
        a_d: &DVector<f64>,
    ) -> Result<DVector<f64>, Fault> {
        let m = self.model.mass_matrix(q)?;
        let h = self.model.bias(q, v)? + self.model.damping().component_mul(v);
        let jac = self.model.frame_jacobian(&self.frame, q)?;
        let (_, jdv) = self.model.frame_acceleration_bias(&self.frame, q, v)?;
        let n = self.axes.len();
        let rows: Vec<usize> = self.axes.iter().map(|&a| 3 + a).collect();
        let sub = |r: &[usize], c: &[usize], src: &DMatrix<f64>| {
            DMatrix::from_fn(r.len(), c.len(), |i, j| src[(r[i], c[j])])
        };
        let (ua, uu) = (&self.actuated, &self.unactuated);
        let j_a = sub(&rows, ua, &jac);
        let mut jstar = j_a;
        let mut c = DVector::from_iterator(n, self.axes.iter().map(|&a| jdv[a]));
        // a_u = G a_a + g with G = -M_uu^-1 M_ua, g = -M_uu^-1 h_u.
        let (g_mat, g_vec) = if uu.is_empty() {
            (DMatrix::zeros(0, ua.len()), DVector::zeros(0))
        } else {
            let m_uu = sub(uu, uu, &m);
            let m_ua = sub(uu, ua, &m);
            let h_u = DVector::from_iterator(uu.len(), uu.iter().map(|&i| h[i]));
            let chol = m_uu
                .cholesky()
                .ok_or("the unactuated block of M is not positive definite")?;
            (-chol.solve(&m_ua), -chol.solve(&h_u))
        };
        if !uu.is_empty() {
            let j_u = sub(&rows, uu, &jac);
            jstar += &j_u * &g_mat;
            c += &j_u * &g_vec;
        }
        // a_a = J*^T (J* J*^T + lambda I)^-1 (a_d - c).
        let jjt = &jstar * jstar.transpose() + DMatrix::identity(n, n) * self.damping;
        let y = jjt
            .lu()
            .solve(&(a_d - c))
            .ok_or("the task Jacobian is singular")?;
        let a_a = jstar.transpose() * y;
        let mut acc = DVector::zeros(self.model.nv());
        for (j, &i) in ua.iter().enumerate() {
            acc[i] = a_a[j];
        }
        if !uu.is_empty() {
            let a_u = &g_mat * &a_a + &g_vec;
            for (j, &i) in uu.iter().enumerate() {
                acc[i] = a_u[j];
            }
        }
        let tau = &m * acc + h;
        Ok(DVector::from_iterator(ua.len(), ua.iter().map(|&i| tau[i])))
    }
}

impl Controller for InverseDynamics {
    fn name(&self) -> &str {
        "inverse_dynamics"
    }

    fn preview_len(&self) -> usize {
        3
    }

    fn step(
        &mut self,
        _t: f64,
        obs: &Observation,
        reference: &Preview,
    ) -> Result<Command, ControlError> {
        let start = Instant::now();
        let (nq, nv) = (self.model.nq(), self.model.nv());
        if obs.x.len() != nq + nv {
            return Err(ControlError::Dimension(format!(
                "Observation::x has {} entries, the model {}",
                obs.x.len(),
                nq + nv
            )));
        }
        if obs.x.iter().any(|v| !v.is_finite()) {
            return Err(ControlError::Failed("measured state is not finite".into()));
        }
        let q = obs.x.rows(0, nq).into_owned();
        let v = obs.x.rows(nq, nv).into_owned();
        let (p_ref, v_ref, a_ref) = self.reference(reference);
        let n = self.axes.len();
        self.previous_ref = Some(match &self.vel_ref {
            Some(vi) => DVector::from_iterator(n, vi.iter().map(|&i| reference.at(0)[i])),
            None => p_ref.clone(),
        });
        let task = self.model.frame_position(&self.frame, &q).and_then(|p| {
            let (_, vel) = self.model.frame_velocity(&self.frame, &q, &v)?;
            Ok((p, vel))
        });
        let (result, err) = match task {
            Ok((p, vel)) => {
                let a_d = DVector::from_fn(n, |i, _| {
                    let ax = self.axes[i];
                    a_ref[i] + self.kd[i] * (v_ref[i] - vel[ax]) + self.kp[i] * (p_ref[i] - p[ax])
                });
                let err = (0..n)
                    .map(|i| (p_ref[i] - p[self.axes[i]]).powi(2))
                    .sum::<f64>()
                    .sqrt();
                (self.efforts(&q, &v, &a_d), err)
            }
            Err(e) => (Err(Fault::Model(e)), f64::NAN),
        };
        let zero = || DVector::zeros(self.actuated.len());
        let (u, status) = match result {
            Ok(u) if u.iter().all(|x| x.is_finite()) => (u, SolveStatus::NotApplicable),
            Ok(_) => (
                zero(),
                SolveStatus::Fallback("non-finite efforts; applied zero".into()),
            ),
            Err(fault) => (zero(), fault.status("zero")),
        };
        Ok(Command {
            u,
            diag: Diagnostics {
                solve_time: start.elapsed(),
                iterations: 0,
                status,
                extra: vec![("task_error", err)],
                ..Default::default()
            },
        })
    }

    fn report(&self) -> Vec<(String, f64)> {
        let mut r = Vec::new();
        for (i, &a) in self.axes.iter().enumerate() {
            let ax = ["x", "y", "z"][a];
            r.push((format!("kp_{ax}"), self.kp[i]));
            r.push((format!("kd_{ax}"), self.kd[i]));
        }
        r
    }
}

//! `mpc-testbed dynamics`: every quantity of the model at one state, as JSON, for users checking a
//! new URDF and for third parties comparing numbers.

use super::algorithms::*;
use super::build::{Model, RootJoint};
use super::{check_len, ModelError};
use crate::robot::RobotDescription;
use nalgebra::{DMatrix, Rotation3, UnitQuaternion};
use serde_json::{json, Value};

fn rows(m: &DMatrix<f64>) -> Value {
    Value::Array(
        (0..m.nrows())
            .map(|r| json!(m.row(r).iter().copied().collect::<Vec<f64>>()))
            .collect(),
    )
}

/// The model's quantities at `(q, v, tau)` as JSON (gravity `(0, 0, -9.81)`; build a [`Model`] and
/// use the algorithms directly for another gravity):
/// `coordinates` (q and v names, root parameterisation and velocity frame), `mass_matrix` (rows),
/// `bias` (`C v + g`, no passive forces), `damping` (viscous coefficient per v entry),
/// `forward_dynamics` (`qdd = M^-1 (tau - damping v - h)`), `inverse_dynamics` (RNEA of that `qdd`,
/// without damping, so it equals `tau - damping v`), `frames` (world position and quaternion
/// `[w, x, y, z]` of every link), `jacobians` (6 x nv rows per extra frame, angular rows first,
/// world axes, at the frame origin), `centroidal_momentum` (linear, and angular about the centre
/// of mass), `center_of_mass`.
///
/// `q`: nq, `v`: nv, `tau`: either nv generalized forces (the root entries are external base
/// forces, zero for a free-floating robot) or nu efforts on the actuated joints (the base and
/// passive joints get none). Wrong lengths give [`ModelError::Dimension`].
pub fn dynamics_report(
    robot: &RobotDescription,
    root: RootJoint,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
) -> Result<Value, ModelError> {
    let model = Model::new(robot, root)?;
    report_for_model(&model, q, v, tau)
}

/// [`dynamics_report`] for an already-built model (its gravity is used).
pub fn report_for_model(
    model: &Model,
    q: &[f64],
    v: &[f64],
    tau: &[f64],
) -> Result<Value, ModelError> {
    check_len(
        &format!("q ({})", model.q_names.join(", ")),
        model.nq,
        q.len(),
    )?;
    check_len(
        &format!("v ({})", model.v_names.join(", ")),
        model.nv,
        v.len(),
    )?;
    for (what, x) in [("q", q), ("v", v), ("tau", tau)] {
        if let Some(k) = x.iter().position(|e| !e.is_finite()) {
            return Err(ModelError::Invalid(format!(
                "{what}: entry {k} is {}, not a finite number",
                x[k]
            )));
        }
    }
    let tau: Vec<f64> = if tau.len() == model.nv {
        tau.to_vec()
    } else if tau.len() == model.nu {
        let mut g = vec![0.0; model.nv];
        for (k, &j) in model.actuated_v.iter().enumerate() {
            g[j] = tau[k];
        }
        g
    } else {
        return Err(ModelError::Dimension {
            what: format!(
                "tau (generalized forces on {} or efforts on the actuated joints {})",
                model.v_names.join(", "),
                model.actuated.join(", ")
            ),
            expected: model.nv,
            got: tau.len(),
        });
    };
    let mut data = Data::<f64>::new(model);
    let nv = model.nv;
    let mut m = DMatrix::zeros(nv, nv);
    crba(model, &mut data, q, &mut m)?;
    let mut h = vec![0.0; nv];
    bias(model, &mut data, q, v, &mut h)?;
    let tau_total: Vec<f64> = (0..nv).map(|i| tau[i] - model.damping[i] * v[i]).collect();
    let mut qdd = vec![0.0; nv];
    aba(model, &mut data, q, v, &tau_total, None, &mut qdd)?;
    let mut id = vec![0.0; nv];
    rnea(model, &mut data, q, v, &qdd, None, &mut id)?;

    forward_kinematics(model, &mut data, q, Some(v))?;
    let frames: Vec<Value> = (0..model.frames.len())
        .map(|i| {
            let p = frame_pose(model, &data, i);
            let quat =
                UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(p.rot));
            json!({
                "name": model.frames[i].name,
                "extra": model.frames[i].extra,
                "position": [p.trans.x, p.trans.y, p.trans.z],
                "quaternion": [quat.w, quat.i, quat.j, quat.k],
            })
        })
        .collect();
    let com = center_of_mass(model, &data);
    let hm = momentum(model, &data);
    let l_g = hm.n - com.cross(&hm.f);
    let mut jacobians = serde_json::Map::new();
    for fi in model.extra_frames() {
        let mut j = DMatrix::zeros(6, nv);
        frame_jacobian(model, &mut data, q, fi, &mut j)?;
        jacobians.insert(model.frames[fi].name.clone(), rows(&j));
    }
    let (param, frame) = match model.root {
        RootJoint::Fixed => ("none: the root link is welded to the world", "none"),
        RootJoint::Floating => (
            "position of the root link frame origin (world) and unit quaternion root->world [qw, qx, qy, qz]",
            "world-frame linear velocity of the root link frame origin, then world-frame angular velocity",
        ),
        RootJoint::Planar => (
            "x, y of the root link frame origin and yaw about world z (plane z = 0)",
            "world-frame vx, vy of the root link frame origin and wz",
        ),
    };
    Ok(json!({
        "robot": model.name,
        "root": model.root,
        "gravity": [model.gravity.x, model.gravity.y, model.gravity.z],
        "coordinates": {
            "q": model.q_names,
            "v": model.v_names,
            "actuated": model.actuated,
            "nq": model.nq,
            "nv": model.nv,
            "base_parameterisation": param,
            "base_velocity_frame": frame,
        },
        "mass_matrix": rows(&m),
        "bias": h,
        "damping": model.damping.as_slice(),
        "forward_dynamics": qdd,
        "inverse_dynamics": id,
        "frames": frames,
        "jacobians": jacobians,
        "centroidal_momentum": { "linear": [hm.f.x, hm.f.y, hm.f.z], "angular": [l_g.x, l_g.y, l_g.z] },
        "center_of_mass": [com.x, com.y, com.z],
    }))
}

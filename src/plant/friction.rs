//! Coulomb joint friction, applied by the plant itself (rapier 0.36's joint velocity motor does
//! not hold a loaded joint: see the module docs of `plant`).
//!
//! Every physics step, before the engine steps:
//!
//! 1. The joint-space mass matrix `M(q)` of the whole robot (free-base coordinates included) is
//!    assembled from the rapier bodies: `M = sum_b J_b^T diag(m_b, I_b) J_b`, with `J_b` the
//!    Jacobian of body `b`'s centre-of-mass velocity and angular velocity.
//! 2. The friction joints' velocities at the end of the step without friction are predicted:
//!    `v_free = v0 + dt (S M^-1 Q + r)`, with `Q` the generalized forces the plant knows about
//!    (gravity, joint efforts and damping, external wrenches) and `r` a residual acceleration
//!    measured over the previous step (what the model leaves out: Coriolis and centrifugal terms,
//!    contacts, joint limits, the engine's own discretisation), so a one-step lag on those only.
//! 3. The friction torques `tau` are the solution of the box-constrained problem
//!    `v_free + dt W tau = 0` with `|tau_i| <= F_i`, `W = S M^-1 S^T` (the friction joints'
//!    Delassus matrix: the inverse effective inertia, coupled between joints), by projected
//!    Gauss-Seidel on `W` (exact in one sweep for a single friction joint). A joint whose holding
//!    torque is below its `F` sticks (its end-of-step velocity is zero), otherwise it slides
//!    with `|tau| = F` opposing its end-of-step velocity (implicit, Moreau-style Coulomb friction).
//! 4. The torques are applied like efforts: internal, equal-and-opposite wrenches, constant over
//!    the step. After the step the residual `r` is updated from the measured velocities.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

/// One generalized velocity coordinate of the robot.
#[derive(Debug, Clone, Copy)]
enum Column {
    /// Translation of a free body (its centre of mass) along a world axis.
    Linear { axis: Vector3<f64> },
    /// Rotation of a free body about a world axis through its centre of mass.
    Angular { body: usize, axis: Vector3<f64> },
    /// A moving joint of the plant.
    Joint(usize),
}

/// What the friction step needs to know of a body, now.
pub(super) struct BodyNow {
    pub com: Vector3<f64>,
    pub mass: f64,
    /// World inertia about the centre of mass.
    pub inertia: Matrix3<f64>,
}

/// What the friction step needs to know of a joint, now.
pub(super) struct JointNow {
    pub axis: Vector3<f64>,
    pub anchor: Vector3<f64>,
    pub prismatic: bool,
    pub velocity: f64,
    /// The generalized force the plant applies on the joint this step (effort and damping).
    pub force: f64,
}

/// Coulomb friction of the plant's joints (see the module docs).
pub(super) struct Friction {
    /// Plant joint indices with friction, and their friction values.
    joints: Vec<usize>,
    limits: Vec<f64>,
    /// The generalized velocity coordinates.
    columns: Vec<Column>,
    /// Per body: the columns that move it.
    moved_by: Vec<Vec<usize>>,
    /// Column of each plant joint.
    joint_column: Vec<usize>,
    /// Per friction joint: residual acceleration of the last step, last friction torque, and
    /// the end-of-step velocity predicted without the residual.
    residual: Vec<f64>,
    tau: Vec<f64>,
    predicted: Vec<f64>,
    pending: bool,
}

/// How a body without a parent joint moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Freedom {
    Fixed,
    /// x, y translation and rotation about z.
    Planar,
    Free,
}

impl Friction {
    /// `parent[b]`: the plant joint whose child is body `b`, with that joint's parent body;
    /// `freedom[b]` is used for bodies without one. `friction[k]`: friction of plant joint `k`.
    /// `None` when no joint has friction.
    pub(super) fn new(
        parent: &[Option<(usize, usize)>],
        freedom: &[Freedom],
        friction: &[f64],
    ) -> Option<Friction> {
        let joints: Vec<usize> = (0..friction.len()).filter(|&k| friction[k] > 0.0).collect();
        if joints.is_empty() {
            return None;
        }
        let limits = joints.iter().map(|&k| friction[k]).collect();
        let mut columns = Vec::new();
        // Columns owned by each body (the free columns of a parentless body, or its joint).
        let mut owned: Vec<Vec<usize>> = vec![Vec::new(); parent.len()];
        let mut joint_column = vec![usize::MAX; friction.len()];
        for (b, p) in parent.iter().enumerate() {
            match p {
                Some((k, _)) => {
                    owned[b].push(columns.len());
                    joint_column[*k] = columns.len();
                    columns.push(Column::Joint(*k));
                }
                None => {
                    let (lin, ang): (&[Vector3<f64>], &[Vector3<f64>]) = match freedom[b] {
                        Freedom::Fixed => (&[], &[]),
                        Freedom::Planar => (&[Vector3::x(), Vector3::y()], &[Vector3::z()]),
                        Freedom::Free => (
                            &[Vector3::x(), Vector3::y(), Vector3::z()],
                            &[Vector3::x(), Vector3::y(), Vector3::z()],
                        ),
                    };
                    for &axis in lin {
                        owned[b].push(columns.len());
                        columns.push(Column::Linear { axis });
                    }
                    for &axis in ang {
                        owned[b].push(columns.len());
                        columns.push(Column::Angular { body: b, axis });
                    }
                }
            }
        }
        let moved_by = (0..parent.len())
            .map(|b| {
                let mut cols = Vec::new();
                let mut at = Some(b);
                // Guarded walk up the tree (a tree has fewer levels than bodies).
                for _ in 0..parent.len() {
                    let Some(c) = at else { break };
                    cols.extend_from_slice(&owned[c]);
                    at = parent[c].map(|(_, pb)| pb);
                }
                cols
            })
            .collect();
        let m = joints.len();
        Some(Friction {
            joints,
            limits,
            columns,
            moved_by,
            joint_column,
            residual: vec![0.0; m],
            tau: vec![0.0; m],
            predicted: vec![0.0; m],
            pending: false,
        })
    }

    /// Forgets the measured residual (after the state was set from outside).
    pub(super) fn reset(&mut self) {
        self.residual.iter_mut().for_each(|r| *r = 0.0);
        self.tau.iter_mut().for_each(|t| *t = 0.0);
        self.pending = false;
    }

    /// Adds the friction torques for the coming step to `totals` (per plant joint).
    /// `body_force[b]` is the known external force (gravity included) and torque about the
    /// centre of mass on body `b`.
    pub(super) fn add_torques(
        &mut self,
        bodies: &[BodyNow],
        joints: &[JointNow],
        body_force: &[(Vector3<f64>, Vector3<f64>)],
        dt: f64,
        totals: &mut [f64],
    ) {
        self.pending = false;
        if !self.solve(bodies, joints, body_force, dt) {
            // No usable mass matrix (degenerate inertia): no friction this step.
            self.tau.iter_mut().for_each(|t| *t = 0.0);
            return;
        }
        for (&k, &t) in self.joints.iter().zip(&self.tau) {
            totals[k] += t;
        }
    }

    fn solve(
        &mut self,
        bodies: &[BodyNow],
        joints: &[JointNow],
        body_force: &[(Vector3<f64>, Vector3<f64>)],
        dt: f64,
    ) -> bool {
        let nv = self.columns.len();
        let mut mass = DMatrix::<f64>::zeros(nv, nv);
        let mut q = DVector::<f64>::zeros(nv);
        // Columns of one body's Jacobian: (column, linear part, angular part).
        let mut jac: Vec<(usize, Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(nv);
        for (b, body) in bodies.iter().enumerate() {
            if body.mass <= 0.0 {
                continue;
            }
            jac.clear();
            for &c in &self.moved_by[b] {
                let (lin, ang) = match self.columns[c] {
                    Column::Linear { axis } => (axis, Vector3::zeros()),
                    Column::Angular { body: r, axis } => {
                        (axis.cross(&(body.com - bodies[r].com)), axis)
                    }
                    Column::Joint(k) => {
                        let j = &joints[k];
                        if j.prismatic {
                            (j.axis, Vector3::zeros())
                        } else {
                            (j.axis.cross(&(body.com - j.anchor)), j.axis)
                        }
                    }
                };
                jac.push((c, lin, ang));
            }
            let (f, t) = body_force[b];
            for &(ci, li, ai) in &jac {
                q[ci] += li.dot(&f) + ai.dot(&t);
                let ia = body.inertia * ai;
                for &(cj, lj, aj) in &jac {
                    mass[(ci, cj)] += body.mass * li.dot(&lj) + ia.dot(&aj);
                }
            }
        }
        for (k, j) in joints.iter().enumerate() {
            q[self.joint_column[k]] += j.force;
        }
        let scale = (0..nv).map(|i| mass[(i, i)]).fold(0.0, f64::max);
        if !(scale.is_finite() && scale > 0.0) {
            return false;
        }
        let Some(chol) = mass.clone().cholesky().or_else(|| {
            // A singular direction (a link with no inertia about its axis): regularize.
            let mut m = mass;
            for i in 0..nv {
                m[(i, i)] += 1e-12 * scale;
            }
            m.cholesky()
        }) else {
            return false;
        };
        let acc = chol.solve(&q);
        let m = self.joints.len();
        let cols: Vec<usize> = self.joints.iter().map(|&k| self.joint_column[k]).collect();
        let mut w = DMatrix::<f64>::zeros(m, m);
        let mut e = DVector::<f64>::zeros(nv);
        for (i, &ci) in cols.iter().enumerate() {
            e.fill(0.0);
            e[ci] = 1.0;
            let y = chol.solve(&e);
            for (r, &cr) in cols.iter().enumerate() {
                w[(r, i)] = y[cr];
            }
        }
        // b_i: the end-of-step velocity without friction, over dt.
        let b: Vec<f64> = (0..m)
            .map(|i| joints[self.joints[i]].velocity / dt + acc[cols[i]] + self.residual[i])
            .collect();
        if b.iter().any(|x| !x.is_finite()) || w.iter().any(|x| !x.is_finite()) {
            return false;
        }
        // Projected Gauss-Seidel on W tau = -b, |tau_i| <= F_i, warm-started from the last step.
        for i in 0..m {
            self.tau[i] = self.tau[i].clamp(-self.limits[i], self.limits[i]);
        }
        for _sweep in 0..if m == 1 { 1 } else { 100 } {
            let mut change = 0.0f64;
            for i in 0..m {
                let wt: f64 = (0..m).map(|j| w[(i, j)] * self.tau[j]).sum();
                let new =
                    (self.tau[i] - (b[i] + wt) / w[(i, i)]).clamp(-self.limits[i], self.limits[i]);
                change = change.max((new - self.tau[i]).abs() / self.limits[i]);
                self.tau[i] = new;
            }
            if change < 1e-12 {
                break;
            }
        }
        for i in 0..m {
            let wt: f64 = (0..m).map(|j| w[(i, j)] * self.tau[j]).sum();
            self.predicted[i] = joints[self.joints[i]].velocity + dt * (acc[cols[i]] + wt);
        }
        self.pending = true;
        true
    }

    /// After the step: the residual acceleration from the measured joint velocities
    /// (`velocity(k)` of plant joint `k`).
    pub(super) fn after_step(&mut self, velocity: impl Fn(usize) -> f64, dt: f64) {
        if !self.pending {
            return;
        }
        for i in 0..self.joints.len() {
            let r = (velocity(self.joints[i]) - self.predicted[i]) / dt;
            self.residual[i] = if r.is_finite() { r } else { 0.0 };
        }
        self.pending = false;
    }
}

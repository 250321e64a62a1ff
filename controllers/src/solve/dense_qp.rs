//! A dense primal-dual interior-point method for small QPs with general inequality rows.
//!
//! Problem ([`DenseQp`]): minimise `1/2 x' H x + c' x` subject to `lo <= G x <= hi`, `H`
//! symmetric positive semidefinite (n x n), `G` dense (m x n), infinite sides absent. This is the
//! shape of a condensed MPC (tens of variables, a few rows per move), where Clarabel's sparse
//! machinery costs more than the arithmetic.
//!
//! Method: Mehrotra predictor-corrector on `G x + s = b`, `s, z >= 0` (one slack per finite side),
//! the Newton system reduced to `(H + G' W G) dx = r` with `W = diag(z / s)` and solved by a dense
//! Cholesky factorisation (row-major lower triangle; the rank-one updates of `G' W G` skip each
//! row's leading and trailing zeros, so the lower-triangular rows of a condensed MPC cost a third of
//! a full product). Start point as in CVXOPT's `coneqp`. Stopping tests as Clarabel's (primal and
//! dual residuals relative to the data, absolute or relative duality gap) with the tolerances of
//! [`QpSettings`]; infeasibility from Farkas certificates on the iterates (`G'z ~ 0`, `b'z < 0`
//! for the primal; `H x ~ 0`, `G x <= 0`, `c'x < 0` for the dual). The outcome is a [`QpStatus`]
//! like Clarabel's, so callers treat both solvers alike.

use crate::solve::qp::{Qp, QpSettings, QpSolution, QpSolver, QpStatus};
use clarabel::algebra::CscMatrix;
use nalgebra::{DMatrix, DVector};
use std::time::Instant;

/// `min 1/2 x'Hx + c'x  s.t.  lo <= G x <= hi` (dense).
#[derive(Debug, Clone, PartialEq)]
pub struct DenseQp {
    /// Hessian (n x n, symmetric PSD; both triangles stored).
    pub h: DMatrix<f64>,
    /// Linear cost (n).
    pub c: DVector<f64>,
    /// Constraint rows (m x n).
    pub g: DMatrix<f64>,
    /// Lower sides (m, `-inf` for none).
    pub lo: DVector<f64>,
    /// Upper sides (m, `+inf` for none).
    pub hi: DVector<f64>,
}

impl DenseQp {
    /// An unconstrained problem in `n` variables with `m` free rows (all zero).
    pub fn zeros(n: usize, m: usize) -> Self {
        DenseQp {
            h: DMatrix::zeros(n, n),
            c: DVector::zeros(n),
            g: DMatrix::zeros(m, n),
            lo: DVector::from_element(m, f64::NEG_INFINITY),
            hi: DVector::from_element(m, f64::INFINITY),
        }
    }

    /// The same problem in the form of [`crate::solve::qp`] for Clarabel: the upper triangle of `H`
    /// (diagonal always stored), then one `<=` row per finite side (upper sides `g x <= hi`,
    /// lower sides `-g x <= -lo`, in row order), nonzeros only; built column by column, no
    /// sorting.
    pub fn to_sparse(&self) -> Qp {
        let n = self.h.nrows();
        let m = self.g.nrows();
        let mut sides = Vec::with_capacity(2 * m);
        for r in 0..m {
            if self.hi[r] < f64::INFINITY {
                sides.push((r, 1.0, self.hi[r]));
            }
            if self.lo[r] > f64::NEG_INFINITY {
                sides.push((r, -1.0, -self.lo[r]));
            }
        }
        let (mut pc, mut pr, mut pv) = (vec![0], Vec::new(), Vec::new());
        let (mut ac, mut ar, mut av) = (vec![0], Vec::new(), Vec::new());
        for j in 0..n {
            for i in 0..=j {
                let v = self.h[(i, j)];
                if v != 0.0 || i == j {
                    pr.push(i);
                    pv.push(v);
                }
            }
            pc.push(pr.len());
            for (row, &(r, sign, _)) in sides.iter().enumerate() {
                let v = self.g[(r, j)];
                if v != 0.0 {
                    ar.push(row);
                    av.push(sign * v);
                }
            }
            ac.push(ar.len());
        }
        Qp {
            p: CscMatrix::new(n, n, pc, pr, pv),
            q: self.c.as_slice().to_vec(),
            a: CscMatrix::new(sides.len(), n, ac, ar, av),
            b: sides.iter().map(|s| s.2).collect(),
            n_eq: 0,
        }
    }

    fn check(&self) -> Result<(), String> {
        let n = self.h.nrows();
        let m = self.g.nrows();
        if self.h.ncols() != n
            || self.c.len() != n
            || self.g.ncols() != n
            || self.lo.len() != m
            || self.hi.len() != m
        {
            return Err(format!(
                "dimensions: H {:?}, c {}, G {:?}, lo {}, hi {}",
                self.h.shape(),
                self.c.len(),
                self.g.shape(),
                self.lo.len(),
                self.hi.len()
            ));
        }
        if self
            .h
            .iter()
            .chain(self.c.iter())
            .chain(self.g.iter())
            .any(|v| !v.is_finite())
            || self.lo.iter().chain(self.hi.iter()).any(|v| v.is_nan())
            || self.lo.iter().any(|&v| v == f64::INFINITY)
            || self.hi.iter().any(|&v| v == f64::NEG_INFINITY)
        {
            return Err("non-finite problem data".into());
        }
        Ok(())
    }
}

/// One finite side of a row: `sign * g_row x + s = rhs`.
#[derive(Debug, Clone, Copy)]
struct Side {
    row: usize,
    sign: f64,
    rhs: f64,
}

/// The dense interior-point solver; keeps its workspace between solves.
#[derive(Debug, Clone)]
pub struct DenseQpSolver {
    settings: QpSettings,
    /// Row-major copy of `G`.
    g: Vec<f64>,
    /// Nonzero column span of each row, `[first, last)`.
    span: Vec<(usize, usize)>,
    sides: Vec<Side>,
    /// Row-major lower triangle of the reduced matrix / its Cholesky factor.
    l: Vec<f64>,
}

/// Step-to-boundary fraction.
const STEP_FRACTION: f64 = 0.99;
/// Reduced tolerances accepted (as [`QpStatus::AlmostSolved`]) when no progress is left.
const REDUCED_FEAS: f64 = 1e-4;
/// Reduced duality-gap tolerance (absolute and relative).
const REDUCED_GAP: f64 = 5e-5;

impl DenseQpSolver {
    /// A solver with the iteration limit, time limit and tolerances of `settings` (validated).
    pub fn new(settings: QpSettings) -> Result<Self, crate::ControlError> {
        settings.validate()?;
        Ok(DenseQpSolver {
            settings,
            g: Vec::new(),
            span: Vec::new(),
            sides: Vec::new(),
            l: Vec::new(),
        })
    }

    /// The settings in use.
    pub fn settings(&self) -> &QpSettings {
        &self.settings
    }

    /// Solves `qp`; never panics. `x` is the primal solution, `z` the row multipliers (upper side
    /// positive, lower side negative), `objective` `1/2 x'Hx + c'x`.
    pub fn solve(&mut self, qp: &DenseQp) -> QpSolution {
        let t0 = Instant::now();
        let n = qp.h.nrows();
        let m = qp.g.nrows();
        let mut out = QpSolution::unsolved(n, m);
        if let Err(e) = qp.check() {
            out.status = QpStatus::Setup(e);
            return out;
        }
        self.load(qp);
        let ms = self.sides.len();
        let st = &self.settings;
        let (max_iter, time_limit) = (st.max_iter, st.time_limit);
        let (tol_feas, tol_abs, tol_rel) = (st.tol_feas, st.tol_gap_abs, st.tol_gap_rel);
        let tol_infeas = 1e-8;
        let h = &qp.h;
        let c = qp.c.as_slice();
        let b_norm = self.sides.iter().fold(0.0_f64, |a, s| a.max(s.rhs.abs()));
        let c_norm = c.iter().fold(0.0_f64, |a, v| a.max(v.abs()));

        let mut x = vec![0.0; n];
        let mut s = vec![1.0; ms];
        let mut z = vec![1.0; ms];
        if !self.start_point(h, c, &mut x, &mut s, &mut z) {
            out.status = QpStatus::Failed("singular start system".into());
            return out;
        }
        let mut rp = vec![0.0; ms];
        let mut rd = vec![0.0; n];
        let mut w = vec![0.0; ms];
        let mut rc = vec![0.0; ms];
        let mut dz = vec![0.0; ms];
        let mut ds = vec![0.0; ms];
        let mut iter = 0u32;
        let mut stalls = 0u32;
        let hx_of = |x: &[f64]| -> Vec<f64> {
            let xv = DVector::from_column_slice(x);
            (h * xv).as_slice().to_vec()
        };
        let status = loop {
            // Residuals.
            let gx = self.g_times(&x);
            for (i, sd) in self.sides.iter().enumerate() {
                rp[i] = sd.sign * gx[sd.row] + s[i] - sd.rhs;
            }
            let hx = hx_of(&x);
            let zs: Vec<f64> = self.side_sum(&z);
            let gtz = self.gt_times(&zs);
            for j in 0..n {
                rd[j] = hx[j] + c[j] + gtz[j];
            }
            let xhx: f64 = x.iter().zip(&hx).map(|(a, b)| a * b).sum();
            let cx: f64 = x.iter().zip(c).map(|(a, b)| a * b).sum();
            let bz: f64 = self.sides.iter().zip(&z).map(|(sd, zi)| sd.rhs * zi).sum();
            let gap: f64 = s.iter().zip(&z).map(|(a, b)| a * b).sum();
            let pobj = 0.5 * xhx + cx;
            let dobj = -0.5 * xhx - bz;
            // Residuals relative to the terms they balance (as Clarabel).
            let pres = inf_norm(&rp) / (1.0 + b_norm).max(inf_norm(&gx)).max(inf_norm(&s));
            let dres = inf_norm(&rd) / (1.0 + c_norm).max(inf_norm(&hx)).max(inf_norm(&gtz));
            let gap_tol = pobj.abs().min(dobj.abs()).max(1.0);
            let gap_ok = gap <= tol_abs || gap <= tol_rel * gap_tol;
            if pres <= tol_feas && dres <= tol_feas && gap_ok {
                break QpStatus::Solved;
            }
            // Primal infeasibility: z >= 0 with G'z ~ 0 and b'z < 0.
            if bz < 0.0 && inf_norm(&gtz) <= tol_infeas * (-bz) {
                break QpStatus::PrimalInfeasible;
            }
            // Dual infeasibility: a descent direction with H x ~ 0 and G x <= 0.
            if cx < 0.0 && inf_norm(&hx) <= tol_infeas * (-cx) {
                let cone_ok = self
                    .sides
                    .iter()
                    .all(|sd| sd.sign * gx[sd.row] <= tol_infeas * (-cx));
                if cone_ok {
                    break QpStatus::DualInfeasible;
                }
            }
            // No progress left (complementarity at round-off): accept at reduced tolerances.
            if stalls >= 3 || gap <= 1e-15 * gap_tol {
                let reduced = pres <= REDUCED_FEAS
                    && dres <= REDUCED_FEAS
                    && (gap <= REDUCED_GAP || gap <= REDUCED_GAP * gap_tol);
                break if reduced {
                    QpStatus::AlmostSolved
                } else {
                    QpStatus::Failed("insufficient progress".into())
                };
            }
            if iter >= max_iter {
                break QpStatus::MaxIterations;
            }
            if t0.elapsed().as_secs_f64() >= time_limit {
                break QpStatus::MaxTime;
            }
            if !(pobj.is_finite() && dobj.is_finite()) {
                break QpStatus::Failed("non-finite iterate".into());
            }
            iter += 1;
            let mu = gap / ms.max(1) as f64;
            for i in 0..ms {
                w[i] = z[i] / s[i];
            }
            if !self.factor(h, &w) {
                break QpStatus::Failed("reduced KKT matrix not positive definite".into());
            }
            // Predictor (affine scaling).
            for i in 0..ms {
                rc[i] = s[i] * z[i];
            }
            let dx_aff = self.newton(&rd, &rp, &w, &s, &z, &rc, &mut dz, &mut ds);
            let a_aff = max_step(&s, &ds).min(max_step(&z, &dz)).min(1.0);
            let mu_aff = (0..ms)
                .map(|i| (s[i] + a_aff * ds[i]) * (z[i] + a_aff * dz[i]))
                .sum::<f64>()
                / ms.max(1) as f64;
            let sigma = if ms == 0 {
                0.0
            } else {
                (mu_aff / mu).clamp(0.0, 1.0).powi(3)
            };
            // Corrector.
            for i in 0..ms {
                rc[i] = s[i] * z[i] + ds[i] * dz[i] - sigma * mu;
            }
            let dx = if ms == 0 {
                dx_aff
            } else {
                self.newton(&rd, &rp, &w, &s, &z, &rc, &mut dz, &mut ds)
            };
            let alpha = (STEP_FRACTION * max_step(&s, &ds).min(max_step(&z, &dz))).min(1.0);
            stalls = if alpha < 1e-8 { stalls + 1 } else { 0 };
            for j in 0..n {
                x[j] += alpha * dx[j];
            }
            for i in 0..ms {
                s[i] = (s[i] + alpha * ds[i]).max(f64::MIN_POSITIVE);
                z[i] = (z[i] + alpha * dz[i]).max(f64::MIN_POSITIVE);
            }
        };
        self.finish(&mut out, h, c, x, &z);
        out.status = status;
        out.iterations = iter;
        out.solve_time = t0.elapsed().as_secs_f64();
        out
    }

    /// The solution of the last iterate: `x`, the signed row multipliers, the objective.
    fn finish(&self, out: &mut QpSolution, h: &DMatrix<f64>, c: &[f64], x: Vec<f64>, z: &[f64]) {
        let hx = h * DVector::from_column_slice(&x);
        out.objective = x
            .iter()
            .zip(hx.iter())
            .zip(c)
            .map(|((xi, hi), ci)| xi * (0.5 * hi + ci))
            .sum();
        out.x = x;
        out.z = vec![0.0; out.z.len()];
        for (sd, zi) in self.sides.iter().zip(z) {
            out.z[sd.row] += sd.sign * zi;
        }
    }

    /// The start point (CVXOPT): `(H + G'G) x = -c + G'b`, `s = b - G x`, `z = G x - b`, both
    /// shifted inside the cone; `false` when the start system is singular.
    fn start_point(
        &mut self,
        h: &DMatrix<f64>,
        c: &[f64],
        x: &mut [f64],
        s: &mut [f64],
        z: &mut [f64],
    ) -> bool {
        let ms = self.sides.len();
        let w = vec![1.0; ms];
        let mut rhs: Vec<f64> = c.iter().map(|v| -v).collect();
        let t: Vec<f64> = self.sides.iter().map(|sd| sd.rhs).collect();
        self.add_gt_side(&t, &mut rhs);
        if !self.factor(h, &w) {
            return false;
        }
        self.solve_factored(&mut rhs);
        x.copy_from_slice(&rhs);
        let gx = self.g_times(x);
        for (i, sd) in self.sides.iter().enumerate() {
            s[i] = sd.rhs - sd.sign * gx[sd.row];
            z[i] = -s[i];
        }
        let shift = |v: &mut [f64]| {
            let lo = v.iter().copied().fold(f64::INFINITY, f64::min);
            if lo < 1e-8 {
                let d = 1.0 - lo.min(0.0);
                v.iter_mut().for_each(|e| *e += d);
            }
        };
        shift(s);
        shift(z);
        true
    }

    /// Copies `G` row-major, finds the row spans and the finite sides.
    fn load(&mut self, qp: &DenseQp) {
        let (m, n) = qp.g.shape();
        self.g.clear();
        self.g.resize(m * n, 0.0);
        self.span.clear();
        self.sides.clear();
        for r in 0..m {
            let row = &mut self.g[r * n..(r + 1) * n];
            for (j, e) in row.iter_mut().enumerate() {
                *e = qp.g[(r, j)];
            }
            let first = row.iter().position(|&v| v != 0.0).unwrap_or(n);
            let last = row.iter().rposition(|&v| v != 0.0).map_or(first, |p| p + 1);
            self.span.push((first, last));
            if qp.hi[r] < f64::INFINITY {
                self.sides.push(Side {
                    row: r,
                    sign: 1.0,
                    rhs: qp.hi[r],
                });
            }
            if qp.lo[r] > f64::NEG_INFINITY {
                self.sides.push(Side {
                    row: r,
                    sign: -1.0,
                    rhs: -qp.lo[r],
                });
            }
        }
        self.l.clear();
        self.l.resize(n * n, 0.0);
    }

    fn n(&self) -> usize {
        (self.l.len() as f64).sqrt().round() as usize
    }

    /// `G x` per row.
    fn g_times(&self, x: &[f64]) -> Vec<f64> {
        let n = x.len();
        self.span
            .iter()
            .enumerate()
            .map(|(r, &(a, b))| dot(&self.g[r * n + a..r * n + b], &x[a..b]))
            .collect()
    }

    /// `G' y` for a per-row vector `y`.
    fn gt_times(&self, y: &[f64]) -> Vec<f64> {
        let n = self.n();
        let mut out = vec![0.0; n];
        for (r, &(a, b)) in self.span.iter().enumerate() {
            if y[r] != 0.0 {
                for (o, g) in out[a..b].iter_mut().zip(&self.g[r * n + a..r * n + b]) {
                    *o += y[r] * g;
                }
            }
        }
        out
    }

    /// Per-row sums `sum_sides sign * t_side`.
    fn side_sum(&self, t: &[f64]) -> Vec<f64> {
        let mut y = vec![0.0; self.span.len()];
        for (sd, ti) in self.sides.iter().zip(t) {
            y[sd.row] += sd.sign * ti;
        }
        y
    }

    /// `acc += G' (per-side t)`.
    fn add_gt_side(&self, t: &[f64], acc: &mut [f64]) {
        let y = self.side_sum(t);
        for (a, v) in acc.iter_mut().zip(self.gt_times(&y)) {
            *a += v;
        }
    }

    /// Factors `H + G' diag(w) G` (sides of a row add up) in `self.l`; retries with a small
    /// diagonal shift before giving up.
    fn factor(&mut self, h: &DMatrix<f64>, w: &[f64]) -> bool {
        let n = self.n();
        let mut wr = vec![0.0; self.span.len()];
        for (sd, wi) in self.sides.iter().zip(w) {
            wr[sd.row] += wi;
        }
        let dmax = (0..n).fold(0.0_f64, |a, i| a.max(h[(i, i)].abs()));
        for shift in [0.0, 1e-12, 1e-9] {
            let l = &mut self.l;
            for i in 0..n {
                for k in 0..=i {
                    l[i * n + k] = h[(i, k)];
                }
                l[i * n + i] += shift * (1.0 + dmax);
            }
            for (r, &(a, b)) in self.span.iter().enumerate() {
                let wv = wr[r];
                if wv == 0.0 {
                    continue;
                }
                let g = &self.g[r * n..(r + 1) * n];
                for i in a..b {
                    let gi = wv * g[i];
                    if gi == 0.0 {
                        continue;
                    }
                    for (lk, gk) in l[i * n + a..=i * n + i].iter_mut().zip(&g[a..=i]) {
                        *lk += gi * gk;
                    }
                }
            }
            if cholesky_in_place(l, n) {
                return true;
            }
        }
        false
    }

    /// Solves `L L' y = rhs` in place with the current factor.
    fn solve_factored(&self, y: &mut [f64]) {
        let n = y.len();
        let l = &self.l;
        for i in 0..n {
            let row = &l[i * n..i * n + i];
            let s = dot(row, &y[..i]);
            y[i] = (y[i] - s) / l[i * n + i];
        }
        for i in (0..n).rev() {
            y[i] /= l[i * n + i];
            let yi = y[i];
            for (yk, lk) in y[..i].iter_mut().zip(&l[i * n..i * n + i]) {
                *yk -= lk * yi;
            }
        }
    }

    /// One Newton direction for the residuals `rd`, `rp` and the complementarity target `rc`
    /// (`s z` part): returns `dx` and fills `dz`, `ds`.
    #[allow(clippy::too_many_arguments)]
    fn newton(
        &self,
        rd: &[f64],
        rp: &[f64],
        w: &[f64],
        s: &[f64],
        z: &[f64],
        rc: &[f64],
        dz: &mut [f64],
        ds: &mut [f64],
    ) -> Vec<f64> {
        let ms = s.len();
        let t: Vec<f64> = (0..ms).map(|i| w[i] * rp[i] - rc[i] / s[i]).collect();
        let mut dx: Vec<f64> = rd.iter().map(|v| -v).collect();
        let y = self.side_sum(&t);
        for (d, v) in dx.iter_mut().zip(self.gt_times(&y)) {
            *d -= v;
        }
        self.solve_factored(&mut dx);
        let gdx = self.g_times(&dx);
        for (i, sd) in self.sides.iter().enumerate() {
            dz[i] = w[i] * (sd.sign * gdx[sd.row] + rp[i]) - rc[i] / s[i];
            ds[i] = -(rc[i] + s[i] * dz[i]) / z[i];
        }
        dx
    }
}

/// In-place Cholesky of a row-major lower triangle; false when not positive definite.
fn cholesky_in_place(l: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let (upto, below) = l.split_at_mut((j + 1) * n);
        let rowj = &mut upto[j * n..(j + 1) * n];
        let d = rowj[j] - dot(&rowj[..j], &rowj[..j]);
        if !(d > 0.0 && d.is_finite()) {
            return false;
        }
        let djj = d.sqrt();
        rowj[j] = djj;
        let rowj = &rowj[..j];
        for ri in below.chunks_exact_mut(n) {
            let s = dot(&ri[..j], rowj);
            ri[j] = (ri[j] - s) / djj;
        }
    }
    true
}

/// Dot product with four accumulators (a single running sum is bound by the add latency).
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

/// Largest `a` in `[0, inf)` with `v + a dv >= 0`.
fn max_step(v: &[f64], dv: &[f64]) -> f64 {
    v.iter()
        .zip(dv)
        .filter(|(_, d)| **d < 0.0)
        .map(|(x, d)| -x / d)
        .fold(f64::INFINITY, f64::min)
}

fn inf_norm(v: &[f64]) -> f64 {
    v.iter().fold(0.0_f64, |a, x| a.max(x.abs()))
}

/// Solves a dense QP with Clarabel (its sparse form) and returns the multipliers as the dense
/// interior point does: one signed multiplier per row (upper side positive, lower negative).
pub fn solve_with_clarabel(qp: &DenseQp, solver: &mut QpSolver) -> QpSolution {
    let mut sol = solver.solve(&qp.to_sparse());
    // Per-side multipliers (upper, then lower, row by row) to signed row multipliers.
    let mut z = vec![0.0; qp.g.nrows()];
    let mut i = 0;
    for (r, zr) in z.iter_mut().enumerate() {
        if qp.hi[r] < f64::INFINITY {
            *zr += sol.z.get(i).copied().unwrap_or(f64::NAN);
            i += 1;
        }
        if qp.lo[r] > f64::NEG_INFINITY {
            *zr -= sol.z.get(i).copied().unwrap_or(f64::NAN);
            i += 1;
        }
    }
    sol.z = z;
    sol
}

#[cfg(test)]
mod tests;

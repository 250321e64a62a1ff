//! A dual active-set method (Goldfarb and Idnani) for the small, strictly convex QPs of the
//! classic controllers: `min 1/2 x'Hx + c'x` subject to `lo <= G x <= hi`, with `H` fixed for the
//! controller's life (so its factor `J = L^-T`, `H = L L'`, is computed once).
//!
//! The method starts at the unconstrained minimiser `x = -H^-1 c` (which the caller has already
//! computed from the gain) and adds the most violated side one at a time, keeping the active
//! multipliers non-negative (dropping a side when a partial step makes its multiplier zero),
//! with `J' N_A = [R; 0]` maintained by Givens rotations. Each change costs `O(n^2 + m n)` and
//! the number of changes is about the number of active sides, against an interior point's
//! `O(m n^2)` factorisation in each of its iterations.
//!
//! Failure (a step without bound: infeasible or a degenerate pair of sides; the change limit)
//! is reported as `Err` and the caller falls back to the interior point.

use super::dense_qp::DenseQp;
use super::qp::{QpSolution, QpStatus};
use nalgebra::{DMatrix, DVector};

/// The factor of the fixed Hessian and the workspace of one solve.
#[derive(Debug, Clone)]
pub struct ActiveSet {
    j0: DMatrix<f64>,
    j: DMatrix<f64>,
    r: DMatrix<f64>,
    /// Active sides: (row, sign).
    active: Vec<(usize, f64)>,
    u: Vec<f64>,
    d: DVector<f64>,
    z: DVector<f64>,
    np: DVector<f64>,
    rr: Vec<f64>,
    gx: DVector<f64>,
    /// Sides tried before the most violated one (a warm start's guess).
    prefer: Vec<(usize, f64)>,
    /// The Cholesky factor, row-major (workspace of [`Self::refactor`]).
    lrow: Vec<f64>,
}

impl ActiveSet {
    /// Factors `H` (symmetric positive definite); `None` when it is not.
    pub fn new(h: &DMatrix<f64>) -> Option<Self> {
        let mut a = Self::empty(h.nrows());
        a.refactor(h).then_some(a)
    }

    /// The workspace for `n` variables, with no factor yet.
    fn empty(n: usize) -> Self {
        ActiveSet {
            j0: DMatrix::zeros(n, n),
            j: DMatrix::zeros(n, n),
            r: DMatrix::zeros(n, n),
            active: Vec::with_capacity(n),
            u: Vec::with_capacity(n),
            d: DVector::zeros(n),
            z: DVector::zeros(n),
            np: DVector::zeros(n),
            rr: vec![0.0; n],
            gx: DVector::zeros(0),
            prefer: Vec::new(),
            lrow: Vec::new(),
        }
    }

    /// Factors a new `H` into the existing workspace (resized when its size changed); false
    /// when `H` is not square, symmetric positive definite and finite (the factor is then
    /// unusable until the next successful call).
    pub fn refactor(&mut self, h: &DMatrix<f64>) -> bool {
        let n = h.nrows();
        if h.ncols() != n {
            return false;
        }
        if self.j0.nrows() != n {
            *self = Self::empty(n);
        }
        // Cholesky H = L L', L row-major in `lrow` (contiguous dot products), then J0 = L^-T
        // column by column (row c of J0 is L^-1 e_c, in `rr`).
        self.lrow.clear();
        self.lrow.resize(n * n, 0.0);
        let l = &mut self.lrow;
        for j in 0..n {
            let (done, rest) = l.split_at_mut(j * n);
            let lj = &mut rest[..n];
            for i in 0..j {
                let li = &done[i * n..i * n + i];
                let v = h[(j, i)] - dot(li, &lj[..i]);
                lj[i] = v / done[i * n + i];
            }
            let dj = h[(j, j)] - dot(&lj[..j], &lj[..j]);
            if !(dj > 0.0 && dj.is_finite()) {
                return false;
            }
            lj[j] = dj.sqrt();
        }
        self.j0.fill(0.0);
        for c in 0..n {
            for i in c..n {
                let li = &l[i * n..i * n + i];
                let v = if i == c { 1.0 } else { 0.0 } - dot(&li[c..], &self.rr[c..i]);
                self.rr[i] = v / l[i * n + i];
                self.j0[(c, i)] = self.rr[i];
            }
        }
        !self.j0.iter().any(|v| !v.is_finite())
    }

    /// Sides to try first in the next solve, in order (`(row, sign)`, sign `+1` for the lower
    /// bound, `-1` for the upper): a guess of the working set, e.g. the previous solution's
    /// shifted by one sample. Any violated side may enter the dual method, so the guess changes
    /// the path, never the solution.
    pub fn set_preferred(&mut self, sides: &[(usize, f64)]) {
        self.prefer.clear();
        self.prefer.extend_from_slice(sides);
    }

    /// The active sides of the last solve (`(row, sign)` as [`Self::set_preferred`]).
    pub fn active_sides(&self) -> &[(usize, f64)] {
        &self.active
    }

    /// Solves from the unconstrained minimiser `x` (overwritten with the solution); returns the
    /// number of active-set changes, or why it stopped.
    pub fn solve(
        &mut self,
        g: &DMatrix<f64>,
        lo: &DVector<f64>,
        hi: &DVector<f64>,
        x: &mut DVector<f64>,
        max_changes: u32,
    ) -> Result<u32, String> {
        let n = x.len();
        let m = g.nrows();
        self.j.copy_from(&self.j0);
        self.r.fill(0.0);
        self.active.clear();
        self.u.clear();
        if self.gx.len() != m {
            self.gx = DVector::zeros(m);
        }
        let mut changes = 0u32;
        let slack = |gxr: f64, r: usize, sign: f64| {
            if sign > 0.0 {
                gxr - lo[r]
            } else {
                hi[r] - gxr
            }
        };
        loop {
            // Step 1: a violated preferred side, else the most violated side.
            self.gx.gemv(1.0, g, x, 0.0);
            let p = self.entering(lo, hi);
            let Some((pr, ps)) = p else {
                return Ok(changes);
            };
            for c in 0..n {
                self.np[c] = ps * g[(pr, c)];
            }
            let mut up = 0.0;
            // Step 2: move until the side is met (possibly dropping others).
            loop {
                changes += 1;
                if changes > max_changes {
                    return Err(format!("active set: more than {max_changes} changes"));
                }
                let q = self.active.len();
                self.d.gemv_tr(1.0, &self.j, &self.np, 0.0);
                self.z.fill(0.0);
                let mut zn = 0.0;
                for i in q..n {
                    self.z.axpy(self.d[i], &self.j.column(i), 1.0);
                    zn += self.d[i] * self.d[i];
                }
                // r = R^-1 d[0..q].
                for i in (0..q).rev() {
                    let mut v = self.d[i];
                    for k in i + 1..q {
                        v -= self.r[(i, k)] * self.rr[k];
                    }
                    self.rr[i] = v / self.r[(i, i)];
                }
                let (mut t1, mut kdrop) = (f64::INFINITY, usize::MAX);
                for k in 0..q {
                    if self.rr[k] > 1e-14 {
                        let tk = self.u[k] / self.rr[k];
                        if tk < t1 {
                            t1 = tk;
                            kdrop = k;
                        }
                    }
                }
                let scale = self.np.norm_squared().max(f64::MIN_POSITIVE);
                let t2 = if zn > 1e-14 * scale {
                    let s = slack(self.np.dot(x) * ps, pr, ps);
                    -s / zn
                } else {
                    f64::INFINITY
                };
                if !t1.is_finite() && !t2.is_finite() {
                    return Err("active set: no step (infeasible or degenerate sides)".into());
                }
                if !t2.is_finite() {
                    for k in 0..q {
                        self.u[k] -= t1 * self.rr[k];
                    }
                    up += t1;
                    self.drop_side(kdrop);
                    continue;
                }
                let t = t1.min(t2);
                x.axpy(t, &self.z, 1.0);
                for k in 0..q {
                    self.u[k] -= t * self.rr[k];
                }
                up += t;
                if t2 <= t1 {
                    self.add_side((pr, ps), up);
                    break;
                }
                self.drop_side(kdrop);
            }
        }
    }

    /// The side to add: the first violated preferred side, else the most violated one (`None`
    /// when every side holds to `1e-10 (1 + |bound|)`), from the row values in `self.gx`.
    fn entering(&self, lo: &DVector<f64>, hi: &DVector<f64>) -> Option<(usize, f64)> {
        let m = self.gx.len();
        // The signed violation of a side, when it is violated beyond the tolerance.
        let violation = |r: usize, sign: f64| {
            let b = if sign > 0.0 { lo[r] } else { hi[r] };
            if !b.is_finite() || self.active.contains(&(r, sign)) {
                return None;
            }
            let s = if sign > 0.0 {
                self.gx[r] - b
            } else {
                b - self.gx[r]
            };
            (s < -1e-10 * (1.0 + b.abs())).then_some(s)
        };
        if let Some(&side) = self
            .prefer
            .iter()
            .find(|&&(r, sign)| r < m && violation(r, sign).is_some())
        {
            return Some(side);
        }
        let mut best = None;
        let mut worst = 0.0;
        for r in 0..m {
            for sign in [1.0, -1.0] {
                if let Some(s) = violation(r, sign) {
                    if s < worst {
                        worst = s;
                        best = Some((r, sign));
                    }
                }
            }
        }
        best
    }

    /// `x = -H^-1 c` from the factor (`H^-1 = J0 J0'`).
    pub fn unconstrained_minimiser(&self, c: &DVector<f64>, x: &mut DVector<f64>) {
        let t = self.j0.tr_mul(c);
        x.gemv(-1.0, &self.j0, &t, 0.0);
    }

    /// The signed multiplier of each of `m` rows after a solve, as the dense interior point
    /// gives them: upper side positive, lower side negative, zero when inactive.
    pub fn row_multipliers(&self, m: usize) -> Vec<f64> {
        let mut z = vec![0.0; m];
        for (&(r, sign), &u) in self.active.iter().zip(&self.u) {
            z[r] = -sign * u;
        }
        z
    }

    /// Adds a side with `d = J' n` in `self.d`: rotates `d[q..]` onto `d[q]` (columns of `J`
    /// alike) and appends `d[0..=q]` as the new column of `R`.
    fn add_side(&mut self, side: (usize, f64), mult: f64) {
        let n = self.d.len();
        let q = self.active.len();
        for i in (q + 1..n).rev() {
            let (a, b) = (self.d[i - 1], self.d[i]);
            if b == 0.0 {
                continue;
            }
            let h = a.hypot(b);
            let (c, s) = (a / h, b / h);
            self.d[i - 1] = h;
            self.d[i] = 0.0;
            rotate_columns(&mut self.j, i - 1, i, c, s);
        }
        for i in 0..=q {
            self.r[(i, q)] = self.d[i];
        }
        self.active.push(side);
        self.u.push(mult);
    }

    /// Drops active side `k`: removes its column of `R` and restores the triangle with Givens
    /// rotations (columns of `J` alike).
    fn drop_side(&mut self, k: usize) {
        let q = self.active.len();
        self.active.remove(k);
        self.u.remove(k);
        for c in k..q - 1 {
            for i in 0..q {
                self.r[(i, c)] = self.r[(i, c + 1)];
            }
        }
        for i in k..q - 1 {
            let (a, b) = (self.r[(i, i)], self.r[(i + 1, i)]);
            if b != 0.0 {
                let h = a.hypot(b);
                let (c, s) = (a / h, b / h);
                for col in i..q - 1 {
                    let (x, y) = (self.r[(i, col)], self.r[(i + 1, col)]);
                    self.r[(i, col)] = c * x + s * y;
                    self.r[(i + 1, col)] = -s * x + c * y;
                }
                rotate_columns(&mut self.j, i, i + 1, c, s);
            }
        }
        for i in 0..q {
            self.r[(i, q - 1)] = 0.0;
        }
    }
}

/// Solves `qp` with `aset`, the factor of its Hessian: the solution with the signed row
/// multipliers, the active-set changes as iterations; `Err` as [`ActiveSet::solve`] (the caller
/// falls back to the interior point). At most `4 (n + m) + 20` changes, and at most `cap` (the QP
/// settings' `max_iter`, the one iteration cap of every QP path).
pub fn solve_dense(aset: &mut ActiveSet, qp: &DenseQp, cap: u32) -> Result<QpSolution, String> {
    let (n, m) = (qp.h.nrows(), qp.g.nrows());
    if aset.j0.nrows() != n || qp.g.ncols() != n {
        return Err(format!(
            "active set: factor of size {} for a QP in {n} variables",
            aset.j0.nrows()
        ));
    }
    let mut x = DVector::zeros(n);
    aset.unconstrained_minimiser(&qp.c, &mut x);
    let max_changes = ((4 * (n + m) + 20) as u32).min(cap);
    let changes = aset.solve(&qp.g, &qp.lo, &qp.hi, &mut x, max_changes)?;
    if x.iter().any(|v| !v.is_finite()) {
        return Err("active set: non-finite solution".into());
    }
    let objective = 0.5 * x.dot(&(&qp.h * &x)) + qp.c.dot(&x);
    Ok(QpSolution {
        z: aset.row_multipliers(m),
        x: x.as_slice().to_vec(),
        status: QpStatus::Solved,
        objective,
        iterations: changes,
        solve_time: 0.0,
    })
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `(J_a, J_b) <- (c J_a + s J_b, -s J_a + c J_b)`.
fn rotate_columns(j: &mut DMatrix<f64>, a: usize, b: usize, c: f64, s: f64) {
    for r in 0..j.nrows() {
        let (x, y) = (j[(r, a)], j[(r, b)]);
        j[(r, a)] = c * x + s * y;
        j[(r, b)] = -s * x + c * y;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::dense_qp::{DenseQp, DenseQpSolver};
    use crate::solve::qp::{QpSettings, QpStatus};
    use crate::test_rng::Rng;

    /// Random strictly convex QPs with feasible two-sided, one-sided and box rows: the same
    /// minimiser as the dense interior point at tight tolerances.
    #[test]
    fn same_minimiser_as_the_interior_point() {
        let tight = QpSettings {
            tol_gap_abs: 1e-11,
            tol_gap_rel: 1e-11,
            tol_feas: 1e-11,
            ..Default::default()
        };
        let mut ipm = DenseQpSolver::new(tight).unwrap();
        let mut rng = Rng(0xabcdef);
        let mut total_changes = 0;
        for case in 0..200 {
            let n = 1 + case % 12;
            let m = case % 40;
            let f = DMatrix::from_fn(n + 2, n, |_, _| rng.uniform());
            let mut qp = DenseQp::zeros(n, m);
            qp.h = f.transpose() * f + DMatrix::identity(n, n) * 0.01;
            qp.c = DVector::from_fn(n, |_, _| 5.0 * rng.uniform());
            qp.g = DMatrix::from_fn(m, n, |_, _| rng.uniform());
            let x0 = DVector::from_fn(n, |_, _| 0.3 * rng.uniform());
            let gx = &qp.g * &x0;
            for r in 0..m {
                match r % 3 {
                    0 => qp.hi[r] = gx[r] + 0.2 * rng.uniform().abs(),
                    1 => qp.lo[r] = gx[r] - 0.2 * rng.uniform().abs(),
                    _ => {
                        qp.lo[r] = gx[r] - 0.1 * rng.uniform().abs();
                        qp.hi[r] = gx[r] + 0.1 * rng.uniform().abs();
                    }
                }
            }
            let mut want = ipm.solve(&qp);
            let mut tol = 1e-7;
            if want.status != QpStatus::Solved {
                // The interior point at 1e-11 sometimes stalls; its defaults then.
                want = DenseQpSolver::new(QpSettings::default())
                    .unwrap()
                    .solve(&qp);
                tol = 1e-5;
            }
            assert!(want.status.is_ok(), "case {case}: {:?}", want.status);
            let mut aset = ActiveSet::new(&qp.h).unwrap();
            let mut x = -qp.h.clone().cholesky().unwrap().solve(&qp.c);
            let changes = aset.solve(&qp.g, &qp.lo, &qp.hi, &mut x, 500).unwrap();
            total_changes += changes;
            let d = x
                .iter()
                .zip(&want.x)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0, f64::max);
            assert!(d < tol, "case {case} (n {n}, m {m}): |dx| = {d:e}");
            let gx = &qp.g * &x;
            for r in 0..m {
                assert!(
                    gx[r] >= qp.lo[r] - 1e-9 && gx[r] <= qp.hi[r] + 1e-9,
                    "case {case}"
                );
            }
        }
        assert!(total_changes > 100);
    }

    /// A preferred working set changes the path, not the minimiser: random QPs solved cold,
    /// then warm from their own active set, from a wrong guess and after a refactor of a
    /// workspace of another size, against each other and the KKT conditions.
    #[test]
    fn warm_start_and_refactor_keep_the_minimiser() {
        let mut rng = Rng(0x5eed);
        let mut fewer = 0;
        for case in 0..100 {
            let n = 2 + case % 10;
            let m = 2 * n;
            let f = DMatrix::from_fn(n + 2, n, |_, _| rng.uniform());
            let h = f.transpose() * f + DMatrix::identity(n, n) * 0.05;
            let c = DVector::from_fn(n, |_, _| 5.0 * rng.uniform());
            let g = DMatrix::from_fn(m, n, |_, _| rng.uniform());
            let lo = DVector::from_fn(m, |_, _| -0.2 - 0.3 * rng.uniform().abs());
            let hi = DVector::from_fn(m, |_, _| 0.2 + 0.3 * rng.uniform().abs());
            let solve = |a: &mut ActiveSet| {
                let mut x = DVector::zeros(n);
                a.unconstrained_minimiser(&c, &mut x);
                let k = a.solve(&g, &lo, &hi, &mut x, 500).unwrap();
                (x, k)
            };
            let mut cold = ActiveSet::new(&h).unwrap();
            let (x0, k0) = solve(&mut cold);
            // KKT: H x + c = -G' z with the signed multipliers, z of the right sign per side.
            let z = DVector::from_vec(cold.row_multipliers(m));
            let stat = &h * &x0 + &c + g.transpose() * &z;
            assert!(
                stat.amax() < 1e-9,
                "case {case}: stationarity {:e}",
                stat.amax()
            );
            let mut other = ActiveSet::new(&DMatrix::identity(n + 3, n + 3)).unwrap();
            assert!(other.refactor(&h));
            let own: Vec<(usize, f64)> = cold.active_sides().to_vec();
            for guess in [own.clone(), vec![(0, 1.0), (m - 1, -1.0), (m + 5, 1.0)]] {
                other.set_preferred(&guess);
                let (x, k) = solve(&mut other);
                assert!(
                    (&x - &x0).amax() < 1e-10,
                    "case {case}: |dx| {:e}",
                    (&x - &x0).amax()
                );
                if guess == own && k < k0 {
                    fewer += 1;
                }
            }
        }
        assert!(fewer > 0, "the right working set never saved a change");
    }

    #[test]
    fn infeasible_rows_are_an_error() {
        let h = DMatrix::identity(1, 1);
        let mut aset = ActiveSet::new(&h).unwrap();
        let g = DMatrix::from_row_slice(2, 1, &[1.0, 1.0]);
        let lo = DVector::from_vec(vec![1.0, f64::NEG_INFINITY]);
        let hi = DVector::from_vec(vec![f64::INFINITY, -1.0]);
        let mut x = DVector::zeros(1);
        assert!(aset.solve(&g, &lo, &hi, &mut x, 50).is_err());
    }
}

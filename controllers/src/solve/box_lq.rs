//! Box-constrained linear-quadratic horizon problems by a Riccati recursion inside a primal
//! active-set method: the sparse (multiple-shooting) form of a linear MPC whose only
//! constraints are bounds on the inputs, solved in `O(N (nx + nu)^3)` per working set instead of
//! condensing it into a dense QP in the `N nu` moves and factoring that (`O(N^3 nu^3)`).
//!
//! Problem: given `x_0`, minimise
//! `sum_{k=0}^{N-1} (1/2 u_k' R_k u_k + r_k' u_k) + sum_{k=1}^{N} (1/2 x_k' Q_k x_k + q_k' x_k)`
//! subject to `x_{k+1} = A_k x_k + B_k u_k + e_k` and `lo_k <= u_k <= hi_k`.
//!
//! Method (Nocedal and Wright, Numerical Optimization, algorithm 16.3, on the inputs): from a
//! feasible start (the warm start clamped into the box) and a working set of inputs fixed at a
//! bound, each iteration solves the equality-constrained problem by the Riccati recursion over
//! the free inputs, steps towards its minimiser until a bound blocks (that input joins the set),
//! and at the minimiser frees the fixed input whose multiplier (its reduced gradient, by the
//! adjoint recursion) has the wrong sign, the most wrong first. When `R_k + B_k' P_{k+1} B_k` is
//! positive definite on the free inputs (e.g. every `R_k > 0`) the problem is strictly convex
//! and the method ends at its unique minimiser; an iteration cap stops cycling on degenerate
//! ties.
//!
//! Matrices are column-major slices, stage `k`'s block at `k * rows * cols`.

/// The sizes of a stage: compile-time constants for the common small models, so that the
/// kernels' loops have fixed lengths, or run-time values.
trait Dims: Copy {
    fn nx(self) -> usize;
    fn nu(self) -> usize;
}

#[derive(Clone, Copy)]
struct Fixed<const NX: usize, const NU: usize>;

impl<const NX: usize, const NU: usize> Dims for Fixed<NX, NU> {
    #[inline(always)]
    fn nx(self) -> usize {
        NX
    }
    #[inline(always)]
    fn nu(self) -> usize {
        NU
    }
}

#[derive(Clone, Copy)]
struct Runtime {
    nx: usize,
    nu: usize,
}

impl Dims for Runtime {
    #[inline(always)]
    fn nx(self) -> usize {
        self.nx
    }
    #[inline(always)]
    fn nu(self) -> usize {
        self.nu
    }
}

/// Why a box-constrained LQ problem was not solved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum BoxLqError {
    /// A bound pair is crossed or NaN: no input satisfies it.
    #[error("box lq: stage {stage} input {input}: lower bound {lo} above upper bound {hi}")]
    Infeasible {
        /// Stage of the bound.
        stage: usize,
        /// Input of the bound.
        input: usize,
        /// Lower bound.
        lo: f64,
        /// Upper bound.
        hi: f64,
    },
    /// The reduced Hessian of a stage's free inputs is not positive definite.
    #[error("box lq: stage {0}: R + B'PB is not positive definite on the free inputs")]
    NotPositiveDefinite(usize),
    /// The iteration cap was reached (cycling on degenerate bounds).
    #[error("box lq: no optimum within {0} iterations")]
    MaxIterations(u32),
    /// A non-finite value in the data or the solution.
    #[error("box lq: non-finite {0}")]
    NonFinite(&'static str),
}

/// The data, solution and workspace of one horizon's problem; sizes fixed at [`BoxLq::new`].
/// The caller fills the public data slices and calls [`BoxLq::solve`]; the previous solution
/// (shifted by [`BoxLq::shift`]) is the warm start.
#[derive(Debug, Clone)]
pub struct BoxLq {
    nx: usize,
    nu: usize,
    n: usize,
    /// `[A_k B_k]` (nx x (nx + nu)), `k = 0..N`; see [`Self::a_mut`], [`Self::b_mut`].
    pub ab: Vec<f64>,
    /// `e_k` (nx).
    pub e: Vec<f64>,
    /// `Q_k` (nx x nx) at block `k = 0..=N` (block 0 unused: `x_0` is given).
    pub q: Vec<f64>,
    /// `q_k` (nx) at block `k = 0..=N` (block 0 unused).
    pub qv: Vec<f64>,
    /// `R_k` (nu x nu).
    pub r: Vec<f64>,
    /// `r_k` (nu).
    pub rv: Vec<f64>,
    /// Lower input bounds (nu per stage, may be `-inf`).
    pub lo: Vec<f64>,
    /// Upper input bounds (may be `+inf`).
    pub hi: Vec<f64>,
    /// The initial state.
    pub x0: Vec<f64>,
    u: Vec<f64>,
    x: Vec<f64>,
    /// Per input: 0 free, -1 fixed at `lo`, +1 fixed at `hi`.
    side: Vec<i8>,
    grad: Vec<f64>,
    us: Vec<f64>,
    xs: Vec<f64>,
    gain: Vec<f64>,
    ff: Vec<f64>,
    w: Work,
}

/// The per-stage matrices of the backward recursion.
#[derive(Debug, Clone)]
struct Work {
    /// `P_{k+1}`, `p_{k+1}`, `P e_k + p`.
    p: Vec<f64>,
    pv: Vec<f64>,
    pe: Vec<f64>,
    /// `P [A B]`, `H = [A B]' P [A B] + diag(Q, R)`, `h = [A B]' (P e + p) + (q, r)`.
    pm: Vec<f64>,
    h: Vec<f64>,
    hv: Vec<f64>,
    chol: Vec<f64>,
    free: Vec<usize>,
    col: Vec<f64>,
}

impl BoxLq {
    /// Zero data for `n` stages of `nx` states and `nu` inputs, no bounds.
    pub fn new(nx: usize, nu: usize, n: usize) -> Self {
        let z = |len: usize| vec![0.0; len];
        BoxLq {
            nx,
            nu,
            n,
            ab: z(n * nx * (nx + nu)),
            e: z(n * nx),
            q: z((n + 1) * nx * nx),
            qv: z((n + 1) * nx),
            r: z(n * nu * nu),
            rv: z(n * nu),
            lo: vec![f64::NEG_INFINITY; n * nu],
            hi: vec![f64::INFINITY; n * nu],
            x0: z(nx),
            u: z(n * nu),
            x: z((n + 1) * nx),
            side: vec![0; n * nu],
            grad: z(n * nu),
            us: z(n * nu),
            xs: z((n + 1) * nx),
            gain: z(n * nu * nx),
            ff: z(n * nu),
            w: Work {
                p: z(nx * nx),
                pv: z(nx),
                pe: z(nx),
                pm: z(nx * (nx + nu)),
                h: z((nx + nu) * (nx + nu)),
                hv: z(nx + nu),
                chol: z(nu * nu),
                free: Vec::with_capacity(nu),
                col: z(nu.max(nx)),
            },
        }
    }

    /// `(nx, nu, N)`.
    pub fn dims(&self) -> (usize, usize, usize) {
        (self.nx, self.nu, self.n)
    }

    fn ab_block(&self, k: usize) -> &[f64] {
        let len = self.nx * (self.nx + self.nu);
        &self.ab[k * len..(k + 1) * len]
    }

    /// `A_k`.
    pub fn a(&self, k: usize) -> &[f64] {
        &self.ab_block(k)[..self.nx * self.nx]
    }

    /// `B_k`.
    pub fn b(&self, k: usize) -> &[f64] {
        &self.ab_block(k)[self.nx * self.nx..]
    }

    /// `A_k` to fill.
    pub fn a_mut(&mut self, k: usize) -> &mut [f64] {
        let (nx, len) = (self.nx, self.nx * (self.nx + self.nu));
        &mut self.ab[k * len..k * len + nx * nx]
    }

    /// `B_k` to fill.
    pub fn b_mut(&mut self, k: usize) -> &mut [f64] {
        let (nx, len) = (self.nx, self.nx * (self.nx + self.nu));
        &mut self.ab[k * len + nx * nx..(k + 1) * len]
    }

    /// The inputs `u_0..u_{N-1}` of the last solve (nu per stage).
    pub fn u(&self) -> &[f64] {
        &self.u
    }

    /// The states `x_0..x_N` of the last solve (nx per stage).
    pub fn x(&self) -> &[f64] {
        &self.x
    }

    /// Per input of the last solve: -1 at its lower bound, +1 at its upper, 0 free.
    pub fn sides(&self) -> &[i8] {
        &self.side
    }

    /// The gradient of the objective in the inputs at the last solution (the states eliminated):
    /// zero on free inputs, the bound's multiplier on fixed ones (`g` at a lower, `-g` at an
    /// upper bound, both `>= 0` at the optimum).
    pub fn gradient(&self) -> &[f64] {
        &self.grad
    }

    /// The objective at the last solution.
    pub fn objective(&self) -> f64 {
        let (nx, nu) = (self.nx, self.nu);
        let mut j = 0.0;
        for k in 0..self.n {
            let u = &self.u[k * nu..(k + 1) * nu];
            j += quad(&self.r[k * nu * nu..(k + 1) * nu * nu], u) * 0.5
                + dot(&self.rv[k * nu..(k + 1) * nu], u);
            let x = &self.x[(k + 1) * nx..(k + 2) * nx];
            let qk = &self.q[(k + 1) * nx * nx..(k + 2) * nx * nx];
            j += quad(qk, x) * 0.5 + dot(&self.qv[(k + 1) * nx..(k + 2) * nx], x);
        }
        j
    }

    /// Moves the solution one stage earlier (the last stage repeated): the warm start of the
    /// next horizon.
    pub fn shift(&mut self) {
        let nu = self.nu;
        if self.n > 1 {
            self.u.copy_within(nu.., 0);
            self.side.copy_within(nu.., 0);
        }
    }

    /// Forgets the warm start (no input fixed, zero inputs).
    pub fn cold_start(&mut self) {
        self.u.fill(0.0);
        self.side.fill(0);
    }

    /// Solves from the warm start; the number of Riccati recursions on success.
    pub fn solve(&mut self, max_iter: u32) -> Result<u32, BoxLqError> {
        self.check()?;
        self.start();
        // The common small models get loops of fixed length (unrolled by the compiler).
        match (self.nx, self.nu) {
            (2, 1) => self.iterate(Fixed::<2, 1>, max_iter),
            (3, 2) => self.iterate(Fixed::<3, 2>, max_iter),
            (4, 1) => self.iterate(Fixed::<4, 1>, max_iter),
            (nx, nu) => self.iterate(Runtime { nx, nu }, max_iter),
        }
    }

    /// The active-set iterations of [`Self::solve`] on sizes `d`.
    fn iterate<D: Dims>(&mut self, d: D, max_iter: u32) -> Result<u32, BoxLqError> {
        let mut solves = 0u32;
        let mut at_min = false;
        for _ in 0..max_iter.saturating_mul(2) {
            if !at_min {
                if solves == max_iter {
                    return Err(BoxLqError::MaxIterations(max_iter));
                }
                solves += 1;
                self.backward(d)?;
                self.forward(d);
                at_min = self.step_towards_minimiser();
                continue;
            }
            self.adjoint_gradient(d);
            match self.worst_multiplier() {
                Some(i) => {
                    self.side[i] = 0;
                    at_min = false;
                }
                None => {
                    if self.u.iter().chain(&self.x).any(|v| !v.is_finite()) {
                        return Err(BoxLqError::NonFinite("solution"));
                    }
                    return Ok(solves);
                }
            }
        }
        Err(BoxLqError::MaxIterations(max_iter))
    }

    fn check(&self) -> Result<(), BoxLqError> {
        for (idx, (&lo, &hi)) in self.lo.iter().zip(&self.hi).enumerate() {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(BoxLqError::Infeasible {
                    stage: idx / self.nu,
                    input: idx % self.nu,
                    lo,
                    hi,
                });
            }
        }
        let data = [
            (&self.ab, "A, B"),
            (&self.e, "e"),
            (&self.q, "Q"),
            (&self.qv, "q"),
            (&self.r, "R"),
            (&self.rv, "r"),
            (&self.x0, "x0"),
        ];
        match data.iter().find(|(v, _)| v.iter().any(|x| !x.is_finite())) {
            Some((_, what)) => Err(BoxLqError::NonFinite(what)),
            None => Ok(()),
        }
    }

    /// The warm start made feasible: inputs clamped into the box, fixed inputs at their bound
    /// (freed where that bound is infinite).
    fn start(&mut self) {
        for i in 0..self.u.len() {
            let (lo, hi) = (self.lo[i], self.hi[i]);
            match self.side[i] {
                -1 if lo.is_finite() => self.u[i] = lo,
                1 if hi.is_finite() => self.u[i] = hi,
                _ => {
                    self.side[i] = 0;
                    let u = if self.u[i].is_finite() {
                        self.u[i]
                    } else {
                        0.0
                    };
                    self.u[i] = u.clamp(lo, hi);
                }
            }
        }
    }

    /// The value a fixed input is held at.
    fn fixed_value(&self, i: usize) -> f64 {
        if self.side[i] < 0 {
            self.lo[i]
        } else {
            self.hi[i]
        }
    }

    /// From the current inputs towards the working set's minimiser (`us`, `xs`): the full step
    /// when no free input leaves the box (then `true`: at the minimiser), else the longest
    /// feasible step, the blocking input fixed at its bound.
    fn step_towards_minimiser(&mut self) -> bool {
        let mut alpha = 1.0;
        let mut block = None;
        for i in 0..self.u.len() {
            if self.side[i] != 0 {
                continue;
            }
            let (u, target) = (self.u[i], self.us[i]);
            let d = target - u;
            let (lo, hi) = (self.lo[i], self.hi[i]);
            let tol = 1e-12 * (1.0 + target.abs());
            if target > hi + tol && d > 0.0 {
                let t = ((hi - u) / d).max(0.0);
                if t < alpha {
                    alpha = t;
                    block = Some((i, 1));
                }
            } else if target < lo - tol && d < 0.0 {
                let t = ((lo - u) / d).max(0.0);
                if t < alpha {
                    alpha = t;
                    block = Some((i, -1));
                }
            }
        }
        match block {
            None => {
                self.u.copy_from_slice(&self.us);
                self.x.copy_from_slice(&self.xs);
                true
            }
            Some((i, s)) => {
                for j in 0..self.u.len() {
                    if self.side[j] == 0 {
                        self.u[j] += alpha * (self.us[j] - self.u[j]);
                    }
                }
                self.side[i] = s;
                self.u[i] = self.fixed_value(i);
                false
            }
        }
    }

    /// The fixed input whose multiplier is the most negative beyond round-off, if any.
    fn worst_multiplier(&self) -> Option<usize> {
        let scale = self
            .grad
            .iter()
            .zip(&self.side)
            .filter(|(_, s)| **s != 0)
            .fold(0.0_f64, |m, (g, _)| m.max(g.abs()));
        let tol = 1e-11 * (1.0 + scale);
        let mut worst = None;
        let mut most = tol;
        for (i, (&g, &s)) in self.grad.iter().zip(&self.side).enumerate() {
            // Multiplier g at a lower bound, -g at an upper one.
            let wrong = f64::from(s) * g;
            if s != 0 && wrong > most {
                most = wrong;
                worst = Some(i);
            }
        }
        worst
    }

    /// The backward Riccati recursion over the free inputs of the working set: per stage the
    /// affine law `u_k = K_k x_k + k_k` (fixed inputs: zero gain, their bound).
    fn backward<D: Dims>(&mut self, d: D) -> Result<(), BoxLqError> {
        let (nx, nu, n) = (d.nx(), d.nu(), self.n);
        let nv = nx + nu;
        let (bxx, buu, bab) = (nx * nx, nu * nu, nx * nv);
        let Work {
            p,
            pv,
            pe,
            pm,
            h,
            hv,
            chol,
            free,
            col,
        } = &mut self.w;
        let (p, pv, pe) = (&mut p[..bxx], &mut pv[..nx], &mut pe[..nx]);
        let (pm, h, hv) = (&mut pm[..bab], &mut h[..nv * nv], &mut hv[..nv]);
        p.copy_from_slice(&self.q[n * bxx..(n + 1) * bxx]);
        pv.copy_from_slice(&self.qv[n * nx..(n + 1) * nx]);
        for k in (0..n).rev() {
            let ab = &self.ab[k * bab..(k + 1) * bab];
            gemv(pe, p, &self.e[k * nx..(k + 1) * nx]);
            add(pe, pv);
            gemm(pm, p, ab);
            gemm_tn(h, ab, pm);
            gemv_t(hv, ab, pe);
            let r = &self.r[k * buu..(k + 1) * buu];
            for (hc, rc) in h[nx * nv..].chunks_exact_mut(nv).zip(r.chunks_exact(nu)) {
                add(&mut hc[nx..], rc);
            }
            add(&mut hv[nx..], &self.rv[k * nu..(k + 1) * nu]);
            if k > 0 {
                let q = &self.q[k * bxx..(k + 1) * bxx];
                for (hc, qc) in h.chunks_exact_mut(nv).zip(q.chunks_exact(nx)) {
                    add(&mut hc[..nx], qc);
                }
                add(&mut hv[..nx], &self.qv[k * nx..(k + 1) * nx]);
            }
            // Fixed inputs move into the linear terms: h += H[:, nx + i] u_i.
            free.clear();
            let ff = &mut self.ff[k * nu..(k + 1) * nu];
            for i in 0..nu {
                let idx = k * nu + i;
                let uc = match self.side[idx] {
                    0 => {
                        free.push(i);
                        continue;
                    }
                    s if s < 0 => self.lo[idx],
                    _ => self.hi[idx],
                };
                ff[i] = uc;
                for (hr, &hc) in hv.iter_mut().zip(&h[(nx + i) * nv..(nx + i + 1) * nv]) {
                    *hr += hc * uc;
                }
            }
            let nf = free.len();
            for (jj, &j) in free.iter().enumerate() {
                for (ii, &i) in free.iter().enumerate() {
                    chol[ii + jj * nf] = h[nx + i + (nx + j) * nv];
                }
            }
            if !cholesky(&mut chol[..nf * nf], nf) {
                return Err(BoxLqError::NotPositiveDefinite(k));
            }
            // K_f = -Huu_ff^-1 Hux_f (column by column), k_f = -Huu_ff^-1 hu_f.
            let g = &mut self.gain[k * nu * nx..(k + 1) * nu * nx];
            g.fill(0.0);
            for (c, gc) in g.chunks_exact_mut(nu).enumerate() {
                for (ii, &i) in free.iter().enumerate() {
                    col[ii] = -h[nx + i + c * nv];
                }
                chol_solve(&chol[..nf * nf], nf, &mut col[..nf]);
                for (ii, &i) in free.iter().enumerate() {
                    gc[i] = col[ii];
                }
            }
            for (ii, &i) in free.iter().enumerate() {
                col[ii] = -hv[nx + i];
            }
            chol_solve(&chol[..nf * nf], nf, &mut col[..nf]);
            for (ii, &i) in free.iter().enumerate() {
                ff[i] = col[ii];
            }
            if k == 0 {
                break;
            }
            // P = Hxx + Hux_f' K_f, p = hx + Hux_f' k_f (symmetrised).
            for c in 0..nx {
                let (hc, gc) = (&h[c * nv..(c + 1) * nv], &g[c * nu..(c + 1) * nu]);
                pv[c] = hv[c] + free.iter().map(|&i| hc[nx + i] * ff[i]).sum::<f64>();
                for r in 0..=c {
                    let hr = &h[r * nv + nx..(r + 1) * nv];
                    let v = hc[r] + free.iter().map(|&i| hr[i] * gc[i]).sum::<f64>();
                    p[r + c * nx] = v;
                    p[c + r * nx] = v;
                }
            }
        }
        Ok(())
    }

    /// The working set's minimiser `us`, `xs` from the laws of [`Self::backward`].
    fn forward<D: Dims>(&mut self, d: D) {
        let (nx, nu) = (d.nx(), d.nu());
        self.xs[..nx].copy_from_slice(&self.x0);
        for k in 0..self.n {
            let (head, tail) = self.xs.split_at_mut((k + 1) * nx);
            let xk = &head[k * nx..(k + 1) * nx];
            let uk = &mut self.us[k * nu..(k + 1) * nu];
            gemv(uk, &self.gain[k * nu * nx..(k + 1) * nu * nx], xk);
            add(uk, &self.ff[k * nu..(k + 1) * nu]);
            let next = &mut tail[..nx];
            let ab = &self.ab[k * nx * (nx + nu)..(k + 1) * nx * (nx + nu)];
            gemv(next, &ab[..nx * nx], xk);
            gemv_add(next, &ab[nx * nx..], uk);
            add(next, &self.e[k * nx..(k + 1) * nx]);
        }
    }

    /// The gradient of the objective in the inputs at (`u`, `x`) by the adjoint recursion
    /// `l_N = Q_N x_N + q_N`, `g_k = R_k u_k + r_k + B_k' l_{k+1}`,
    /// `l_k = Q_k x_k + q_k + A_k' l_{k+1}`.
    fn adjoint_gradient<D: Dims>(&mut self, d: D) {
        let (nx, nu, n) = (d.nx(), d.nu(), self.n);
        let (bxx, buu, bab) = (nx * nx, nu * nu, nx * (nx + nu));
        let Work {
            pv: lam, pe: next, ..
        } = &mut self.w;
        let (lam, next) = (&mut lam[..nx], &mut next[..nx]);
        gemv(
            lam,
            &self.q[n * bxx..(n + 1) * bxx],
            &self.x[n * nx..(n + 1) * nx],
        );
        add(lam, &self.qv[n * nx..(n + 1) * nx]);
        for k in (0..n).rev() {
            let ab = &self.ab[k * bab..(k + 1) * bab];
            let g = &mut self.grad[k * nu..(k + 1) * nu];
            gemv(
                g,
                &self.r[k * buu..(k + 1) * buu],
                &self.u[k * nu..(k + 1) * nu],
            );
            add(g, &self.rv[k * nu..(k + 1) * nu]);
            gemv_t_add(g, &ab[bxx..], lam);
            if k > 0 {
                gemv(
                    next,
                    &self.q[k * bxx..(k + 1) * bxx],
                    &self.x[k * nx..(k + 1) * nx],
                );
                add(next, &self.qv[k * nx..(k + 1) * nx]);
                gemv_t_add(next, &ab[..bxx], lam);
                lam.copy_from_slice(next);
            }
        }
    }
}

#[inline(always)]
fn add(y: &mut [f64], x: &[f64]) {
    for (a, b) in y.iter_mut().zip(x) {
        *a += b;
    }
}

#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// `x' M x` for a square column-major `M` of `x.len()` rows.
fn quad(m: &[f64], x: &[f64]) -> f64 {
    m.chunks_exact(x.len())
        .zip(x)
        .map(|(mc, xc)| xc * dot(mc, x))
        .sum()
}

/// `y = M x`, `M` column-major with `y.len()` rows and `x.len()` columns.
#[inline(always)]
fn gemv(y: &mut [f64], m: &[f64], x: &[f64]) {
    y.fill(0.0);
    gemv_add(y, m, x);
}

/// `y += M x`.
#[inline(always)]
fn gemv_add(y: &mut [f64], m: &[f64], x: &[f64]) {
    for (mc, &xc) in m.chunks_exact(y.len()).zip(x) {
        for (yr, mr) in y.iter_mut().zip(mc) {
            *yr += mr * xc;
        }
    }
}

/// `y = M' x`, `M` column-major with `x.len()` rows and `y.len()` columns.
#[inline(always)]
fn gemv_t(y: &mut [f64], m: &[f64], x: &[f64]) {
    for (yc, mc) in y.iter_mut().zip(m.chunks_exact(x.len())) {
        *yc = dot(mc, x);
    }
}

/// `y += M' x`.
#[inline(always)]
fn gemv_t_add(y: &mut [f64], m: &[f64], x: &[f64]) {
    for (yc, mc) in y.iter_mut().zip(m.chunks_exact(x.len())) {
        *yc += dot(mc, x);
    }
}

/// `C = A B` for a square `A` of `C`'s rows.
#[inline(always)]
fn gemm(c: &mut [f64], a: &[f64], b: &[f64]) {
    let rows = a.len().isqrt();
    for (cj, bj) in c.chunks_exact_mut(rows).zip(b.chunks_exact(rows)) {
        gemv(cj, a, bj);
    }
}

/// `C = A' B` for `A`, `B` of the same rows and a square `C` of `A`'s columns.
#[inline(always)]
fn gemm_tn(c: &mut [f64], a: &[f64], b: &[f64]) {
    let cols = c.len().isqrt();
    let rows = a.len() / cols;
    for (cj, bj) in c.chunks_exact_mut(cols).zip(b.chunks_exact(rows)) {
        gemv_t(cj, a, bj);
    }
}

/// In-place Cholesky `M = L L'` of an n x n column-major matrix (lower triangle); `false` when
/// not positive definite.
fn cholesky(m: &mut [f64], n: usize) -> bool {
    for j in 0..n {
        let mut d = m[j + j * n];
        for k in 0..j {
            d -= m[j + k * n] * m[j + k * n];
        }
        if !(d > 0.0) || !d.is_finite() {
            return false;
        }
        let d = d.sqrt();
        m[j + j * n] = d;
        for i in j + 1..n {
            let mut s = m[i + j * n];
            for k in 0..j {
                s -= m[i + k * n] * m[j + k * n];
            }
            m[i + j * n] = s / d;
        }
    }
    true
}

/// Solves `L L' x = b` in place with the factor of [`cholesky`].
fn chol_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i + k * n] * b[k];
        }
        b[i] = s / l[i + i * n];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k + i * n] * b[k];
        }
        b[i] = s / l[i + i * n];
    }
}

#[cfg(test)]
mod tests;

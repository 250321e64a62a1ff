//! The SQP of `nmpc`: costs, the L1 merit and its line search, the iterations to a KKT point.

use super::*;

/// How the SQP of one sample ended.
pub(super) struct SqpOutcome {
    /// The returned iterate (the plan).
    pub(super) iterate: Iterate,
    /// `Solved` at a KKT point, `MaxIterations` at the cap or a line search without decrease.
    pub(super) status: SolveStatus,
    /// SQP iterations (QPs solved).
    pub(super) iterations: u32,
    /// Interior-point iterations, summed over the QPs.
    pub(super) qp_iterations: u32,
    /// KKT residual: the infinity norm of the last full SQP step.
    pub(super) kkt: f64,
    /// The Gauss-Newton model of the cost at the returned plan.
    pub(super) cost: f64,
    /// Largest slack of the last QP.
    pub(super) slack_max: f64,
}

impl Nmpc {
    /// Input part of the cost at moves `u + alpha du` (`du` empty: at `u`).
    pub(super) fn input_cost_along(
        &self,
        u: &[DVector<f64>],
        du: &[DVector<f64>],
        alpha: f64,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> f64 {
        let at = |j: usize, i: usize| u[j][i] + du.get(j).map_or(0.0, |d| alpha * d[i]);
        let mut j = 0.0;
        for k in 0..self.np {
            let b = self.blk(k);
            for i in 0..self.nu {
                let d = at(b, i) + self.u_off[k][i] - refs.u[k][i];
                j += self.r[i] * d * d;
            }
        }
        if self.rdu.iter().any(|&v| v != 0.0) {
            for m in 0..self.nc {
                for i in 0..self.nu {
                    let prev = if m == 0 { u_prev[i] } else { at(m - 1, i) };
                    let d = at(m, i) - prev;
                    j += self.rdu[i] * d * d;
                }
            }
        }
        j
    }

    /// Input part of the cost at moves `u`.
    pub(super) fn input_cost(&self, u: &[DVector<f64>], refs: &Refs, u_prev: &DVector<f64>) -> f64 {
        self.input_cost_along(u, &[], 0.0, refs, u_prev)
    }

    /// Tracking and soft part of the cost at sample `k` from tracked values `z`, soft values `s`.
    pub(super) fn stage_cost(&self, k: usize, z: &[f64], s: &[f64], refs: &Refs) -> f64 {
        let q = self.qk(k);
        let mut j = 0.0;
        for (i, zi) in z.iter().enumerate() {
            let e = zi - refs.z[k][i];
            j += q[i] * e * e;
        }
        for (i, si) in s.iter().enumerate() {
            let v = (si - self.soft_hi[i]).max(self.soft_lo[i] - si).max(0.0);
            j += self.rho * v;
        }
        j
    }

    /// The Gauss-Newton model of the cost at `iterate + alpha step` (exact at `alpha = 0`).
    pub(super) fn model_cost(
        &self,
        it: &Iterate,
        lin: &Lin,
        step: &Step,
        alpha: f64,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> f64 {
        let mut j = self.input_cost_along(&it.u, &step.du, alpha, refs, u_prev);
        // Linearised values `v0 + C (alpha dx)` into `buf`.
        let along = |buf: &mut Vec<f64>, v0: &DVector<f64>, c: &DMatrix<f64>, dx: &DVector<f64>| {
            buf.clear();
            buf.extend(v0.iter().enumerate().map(|(i, v)| {
                v + (0..dx.len())
                    .map(|l| c[(i, l)] * (alpha * dx[l]))
                    .sum::<f64>()
            }));
        };
        let (mut z, mut s) = (Vec::new(), Vec::new());
        for k in 1..=self.np {
            along(&mut z, &lin.z[k], &lin.cz[k], &step.dx[k]);
            along(&mut s, &lin.s[k], &lin.cs[k], &step.dx[k]);
            j += self.stage_cost(k, &z, &s, refs);
        }
        j
    }

    /// The exact cost and the defects' L1 norm at an iterate (`None` if not finite).
    pub(super) fn exact_cost(
        &self,
        it: &Iterate,
        refs: &Refs,
        u_prev: &DVector<f64>,
    ) -> Option<(f64, f64)> {
        let mut j = self.input_cost(&it.u, refs, u_prev);
        let mut defect = 0.0;
        for k in 0..self.np {
            let f = self.predict(&it.x[k], &self.input(&it.u, k)).ok()?;
            if f.len() != self.nx {
                return None;
            }
            defect += (f - &it.x[k + 1]).lp_norm(1);
            let x = &it.x[k + 1];
            let y = if self.need_outputs {
                let y = self.dynamics.output(x).ok()?;
                if y.len() != self.ny {
                    return None;
                }
                Some(y)
            } else {
                None
            };
            let (z, _) = self.select(&self.track, x, y.as_ref(), None);
            let (s, _) = self.select(&self.soft, x, y.as_ref(), None);
            j += self.stage_cost(k + 1, z.as_slice(), s.as_slice(), refs);
        }
        (j.is_finite() && defect.is_finite()).then_some((j, defect))
    }

    pub(super) fn advance(it: &Iterate, step: &Step, alpha: f64) -> Iterate {
        Iterate {
            x: it
                .x
                .iter()
                .zip(&step.dx)
                .map(|(x, d)| x + d * alpha)
                .collect(),
            u: it
                .u
                .iter()
                .zip(&step.du)
                .map(|(u, d)| u + d * alpha)
                .collect(),
        }
    }

    /// The SQP from the iterate `it`; `Err` with the reason for a fallback.
    pub(super) fn sqp(
        &mut self,
        mut it: Iterate,
        refs: &Refs,
        u_prev: &DVector<f64>,
        cold: bool,
    ) -> Result<SqpOutcome, Fault> {
        // RTI without a previous solution to shift iterates like `converged`.
        let rti = self.mode == NmpcMode::Rti && !cold;
        let max_iter = if rti { 1 } else { self.max_iter };
        let mut qp_iters = 0u32;
        let mut mu = 1.0_f64;
        let mut status = SolveStatus::MaxIterations;
        let (mut kkt, mut cost, mut slack) = (f64::NAN, f64::NAN, 0.0);
        let mut iters = 0u32;
        while iters < max_iter {
            iters += 1;
            let t = Instant::now();
            let lin = self.linearize(&it)?;
            self.timing[0] += t.elapsed().as_secs_f64();
            let t = Instant::now();
            let step = self.solve_qp(&it, &lin, refs, u_prev);
            self.timing[1] += t.elapsed().as_secs_f64();
            let step = step.map_err(|e| format!("QP at SQP iteration {iters}: {e}"))?;
            qp_iters += step.iterations;
            kkt = step
                .du
                .iter()
                .chain(&step.dx)
                .fold(0.0_f64, |m, v| m.max(inf_norm(v)));
            slack = step.eps_max;
            if rti || kkt <= self.kkt_tol || !self.line_search {
                cost = self.model_cost(&it, &lin, &step, 1.0, refs, u_prev);
                it = Self::advance(&it, &step, 1.0);
                if rti || kkt <= self.kkt_tol {
                    status = SolveStatus::Solved;
                    break;
                }
                continue;
            }
            // Line search on the L1 merit.
            let c_l1: f64 = (0..self.np).map(|k| lin.models.at(k).e.lp_norm(1)).sum();
            let m0 = self.model_cost(&it, &lin, &step, 0.0, refs, u_prev);
            let md = self.model_cost(&it, &lin, &step, 1.0, refs, u_prev);
            let pred_cost = m0 - md;
            // Raise mu only for defects above round-off (else it would chase noise).
            let x_scale = it.x.iter().fold(1.0_f64, |m, x| m.max(inf_norm(x)));
            if c_l1 > 1e-12 * x_scale * (self.nx * self.np) as f64 {
                mu = mu.max(-pred_cost / (0.9 * c_l1) * 1.1);
            }
            let pred = pred_cost + mu * c_l1;
            let phi0 = m0 + mu * c_l1;
            let roundoff = 1e-12 * phi0.abs().max(1.0);
            if pred <= roundoff {
                // Nothing left to gain at this precision: take the step.
                cost = md;
                it = Self::advance(&it, &step, 1.0);
                continue;
            }
            let t = Instant::now();
            let mut alpha = 1.0;
            let mut accepted = None;
            for _ in 0..30 {
                let cand = Self::advance(&it, &step, alpha);
                if let Some((j, d)) = self.exact_cost(&cand, refs, u_prev) {
                    if j + mu * d <= phi0 - 1e-4 * alpha * pred + roundoff {
                        accepted = Some((cand, alpha));
                        break;
                    }
                }
                alpha *= 0.5;
            }
            self.timing[2] += t.elapsed().as_secs_f64();
            match accepted {
                Some((cand, a)) => {
                    cost = self.model_cost(&it, &lin, &step, a, refs, u_prev);
                    it = cand;
                }
                None => {
                    // No decrease along the step: keep the iterate, stop.
                    cost = m0;
                    status = SolveStatus::MaxIterations;
                    break;
                }
            }
        }
        Ok(SqpOutcome {
            iterate: it,
            status,
            iterations: iters,
            qp_iterations: qp_iters,
            kkt,
            cost,
            slack_max: slack,
        })
    }
}

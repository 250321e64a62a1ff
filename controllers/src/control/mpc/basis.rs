//! A basis for the input moves of the condensed linear MPC (`basis = { kind = "laguerre", pole =
//! a, terms = N }`): the moves over the control horizon are a weighted sum of `N` discrete
//! Laguerre functions per input (L. Wang, *Model Predictive Control System Design and
//! Implementation Using MATLAB*, 2009, ch. 3), `dU_j = L(j)' eta`, so the QP has `N nu` move
//! variables instead of `Nc nu`.
//!
//! The functions follow `L(k + 1) = A_l L(k)` from `L(0) = sqrt(beta) (1, -a, a^2, ...,
//! (-a)^(N-1))`, `beta = 1 - a^2`, with `A_l` lower triangular: `a` on the diagonal and
//! `(-a)^(i-j-1) beta` below it. They are orthonormal over an infinite horizon; with `a = 0`
//! they are the unit pulses, and `N = Nc` gives back the plain move parameterisation.
//!
//! The condensed QP's variables are the absolute inputs `v = (U_0, .., U_{Nc-1})` (plain
//! condensing), then the slacks. With `U_j = u_prev + sum_{m <= j} dU_m` the change of variables
//! is `v = v0 + M eta` (`v0` repeats `u_prev`, `M` the running sums of the Laguerre functions),
//! slacks unchanged: `H_eta = M' H M`, `c_eta = M' (c + H v0)`, `G_eta = G M` with the sides
//! shifted by `G v0`. `M` and the products with `H` and `G` are formed once per model.

use crate::solve::dense_qp::DenseQp;
use crate::ControlError;
use nalgebra::{DMatrix, DVector};

/// `basis` of `[controller.mpc]` / `[controller.ampc]`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum BasisSettings {
    /// Discrete Laguerre functions with pole `pole` (in [0, 1)) and `terms` functions per input.
    Laguerre {
        /// The pole `a`: 0 gives pulses (the plain moves), near 1 slowly decaying moves.
        pole: f64,
        /// Functions per input (`1..=Nc`).
        terms: usize,
    },
}

/// The first `n` samples of the `terms` discrete Laguerre functions with pole `a`: column `k`
/// is `L(k)`.
pub fn laguerre_functions(a: f64, terms: usize, n: usize) -> DMatrix<f64> {
    let beta = 1.0 - a * a;
    let mut al = DMatrix::<f64>::zeros(terms, terms);
    for i in 0..terms {
        al[(i, i)] = a;
        for j in 0..i {
            al[(i, j)] = (-a).powi((i - j - 1) as i32) * beta;
        }
    }
    let mut l = DMatrix::<f64>::zeros(terms, n);
    if n == 0 {
        return l;
    }
    for i in 0..terms {
        l[(i, 0)] = beta.sqrt() * (-a).powi(i as i32);
    }
    for k in 1..n {
        let next = &al * l.column(k - 1);
        l.set_column(k, &next);
    }
    l
}

/// The change of variables of one problem size and its reduced QP.
#[derive(Debug, Clone)]
pub struct MoveBasis {
    /// `M` (`Nc nu` x `N nu`): input `i` at sample `j` is row `j nu + i`, function `n` of input
    /// `i` column `i N + n`.
    m: DMatrix<f64>,
    /// The reduced QP: `eta`, then the slacks.
    qp: DenseQp,
    nu: usize,
}

impl MoveBasis {
    /// The basis of `settings` for `nc` moves of `nu` inputs; errors name `prefix.basis.<key>`.
    pub fn new(
        settings: &BasisSettings,
        nc: usize,
        nu: usize,
        prefix: &str,
    ) -> Result<Self, ControlError> {
        let BasisSettings::Laguerre { pole, terms } = *settings;
        if !(pole.is_finite() && (0.0..1.0).contains(&pole)) {
            return Err(ControlError::Config(format!(
                "{prefix}.basis.pole: must be in [0, 1), got {pole}"
            )));
        }
        if terms == 0 || terms > nc {
            return Err(ControlError::Config(format!(
                "{prefix}.basis.terms: must be in 1..={nc} (the control horizon nc), got {terms}"
            )));
        }
        let l = laguerre_functions(pole, terms, nc);
        let mut m = DMatrix::<f64>::zeros(nc * nu, terms * nu);
        for i in 0..nu {
            let mut sum = DVector::<f64>::zeros(terms);
            for j in 0..nc {
                sum += l.column(j);
                for n in 0..terms {
                    m[(j * nu + i, i * terms + n)] = sum[n];
                }
            }
        }
        Ok(MoveBasis {
            m,
            qp: DenseQp::zeros(0, 0),
            nu,
        })
    }

    /// Move variables of the reduced QP (`N nu`).
    pub fn size(&self) -> usize {
        self.m.ncols()
    }

    /// Forms the fixed parts (`H`, `G`) of the reduced QP from the condensed QP `full` of a new
    /// model or terminal weight.
    pub fn rebuild(&mut self, full: &DenseQp) {
        let (nv, nb) = self.m.shape();
        let n = full.h.nrows();
        let ns = n - nv;
        let mut qp = DenseQp::zeros(nb + ns, full.g.nrows());
        let mth = self.m.transpose() * full.h.view((0, 0), (nv, nv)) * &self.m;
        qp.h.view_mut((0, 0), (nb, nb)).copy_from(&mth);
        if ns > 0 {
            let cross = self.m.transpose() * full.h.view((0, nv), (nv, ns));
            qp.h.view_mut((0, nb), (nb, ns)).copy_from(&cross);
            qp.h.view_mut((nb, 0), (ns, nb))
                .copy_from(&cross.transpose());
            qp.h.view_mut((nb, nb), (ns, ns))
                .copy_from(&full.h.view((nv, nv), (ns, ns)));
            qp.g.columns_mut(nb, ns).copy_from(&full.g.columns(nv, ns));
        }
        qp.h = (&qp.h + qp.h.transpose()) * 0.5;
        qp.g.columns_mut(0, nb)
            .copy_from(&(full.g.columns(0, nv) * &self.m));
        self.qp = qp;
    }

    /// The reduced QP for the refreshed linear cost and sides of `full` and the previous input.
    pub fn reduce(&mut self, full: &DenseQp, u_prev: &DVector<f64>) -> &DenseQp {
        let (nv, nb) = self.m.shape();
        let v0 = self.v0(u_prev);
        // c + H v0 over all variables; the move block maps through M'.
        let mut cv = full.c.clone();
        cv += full.h.columns(0, nv) * &v0;
        let ns = cv.len() - nv;
        self.qp
            .c
            .rows_mut(0, nb)
            .copy_from(&(self.m.transpose() * cv.rows(0, nv)));
        if ns > 0 {
            self.qp.c.rows_mut(nb, ns).copy_from(&cv.rows(nv, ns));
        }
        let shift = full.g.columns(0, nv) * &v0;
        self.qp.lo = &full.lo - &shift;
        self.qp.hi = &full.hi - &shift;
        &self.qp
    }

    /// The full variables `(v, slacks)` of the reduced solution `(eta, slacks)`.
    pub fn expand(&self, x: &[f64], u_prev: &DVector<f64>) -> Vec<f64> {
        let (nv, nb) = self.m.shape();
        let eta = DVector::from_column_slice(&x[..nb]);
        let v = self.v0(u_prev) + &self.m * eta;
        let mut out = v.as_slice().to_vec();
        out.extend_from_slice(&x[nb..]);
        debug_assert_eq!(out.len(), nv + x.len() - nb);
        out
    }

    fn v0(&self, u_prev: &DVector<f64>) -> DVector<f64> {
        let nv = self.m.nrows();
        DVector::from_fn(nv, |r, _| u_prev[r % self.nu])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn laguerre_functions_are_orthonormal_over_a_long_horizon() {
        let l = laguerre_functions(0.6, 4, 400);
        let gram = &l * l.transpose();
        assert!((gram - DMatrix::<f64>::identity(4, 4)).amax() < 1e-12);
        // Wang's closed form of the first function: sqrt(beta) a^k.
        for k in 0..10 {
            let want = (1.0 - 0.36_f64).sqrt() * 0.6_f64.powi(k as i32);
            assert!((l[(0, k)] - want).abs() < 1e-14);
        }
    }

    #[test]
    fn pole_zero_gives_unit_pulses() {
        let l = laguerre_functions(0.0, 5, 5);
        assert_eq!(l, DMatrix::<f64>::identity(5, 5));
    }

    #[test]
    fn bad_settings_name_the_key() {
        let b = |pole, terms| {
            MoveBasis::new(&BasisSettings::Laguerre { pole, terms }, 10, 1, "mpc")
                .unwrap_err()
                .to_string()
        };
        assert!(b(1.0, 3).contains("mpc.basis.pole"));
        assert!(b(-0.1, 3).contains("mpc.basis.pole"));
        assert!(b(0.5, 0).contains("mpc.basis.terms"));
        assert!(b(0.5, 11).contains("mpc.basis.terms"));
    }
}

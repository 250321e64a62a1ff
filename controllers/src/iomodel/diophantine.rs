//! The Diophantine recursion of GPC, with the `T` (or `C`) filter.
//!
//! For `A~ = A Delta` (monic) and a monic `T`, `j = 1 .. n`:
//!
//! `T = E_j A~ + z^-j F_j`, `deg E_j = j - 1`,
//!
//! by the recursion `E_1 = 1`, `F_1 = z (T - A~)`, `E_(j+1) = E_j + f_(j,0) z^-j`,
//! `F_(j+1) = z (F_j - f_(j,0) A~)` (`E_j` is the series of `T / A~` cut after `j` terms).
//! For each input's delayed numerator `Bd = z^-d B` the future and past parts of `E_j Bd` split as
//!
//! `E_j Bd = G_j T + z^-(j+1) Gamma_j`, `deg G_j = j`, `G_j = sum_(k=1..j) g_k z^-k`,
//!
//! where `g_k` is the step response of `Bd / A` (the first `j + 1` terms of `E_j Bd / T` are those
//! of `Bd / A~`). With `y_f = y / T` and `Delta u_f = Delta u / T` the `j`-step prediction is
//!
//! `y^(t+j|t) = sum_(k=1..j) g_k Delta u(t+j-k) + F_j y_f(t) + Gamma_j Delta u_f(t-1)`,
//!
//! the first sum over the moves from `t` on, the rest the free response. With `T = 1` the
//! filtered signals are the signals themselves.

use super::{check_monic, poly, MisoRow, ModelError};

/// `E_j`, `F_j` of `T = E_j A~ + z^-j F_j`, `j = 1 ..= n`.
#[derive(Debug, Clone, PartialEq)]
pub struct Diophantine {
    /// `A~ = A Delta` (monic).
    pub a_tilde: Vec<f64>,
    /// `T` (monic).
    pub t: Vec<f64>,
    /// `e[j - 1] = E_j` (`j` coefficients).
    pub e: Vec<Vec<f64>>,
    /// `f[j - 1] = F_j`, all of one length `max(len A~, len T) - 1`.
    pub f: Vec<Vec<f64>>,
}

impl Diophantine {
    /// The recursion for `A~ = A Delta` (`A` monic, key `a`; `T` monic, key `t`), `n >= 1`.
    pub fn new(a: &[f64], t: &[f64], n: usize) -> Result<Self, ModelError> {
        check_monic(a, "a", "A")?;
        Diophantine::with_a_tilde(&poly::mul(a, &poly::DELTA), t, n)
    }

    /// The recursion for a given monic `A~` (e.g. `A Delta` already formed).
    pub fn with_a_tilde(a_tilde: &[f64], t: &[f64], n: usize) -> Result<Self, ModelError> {
        check_monic(a_tilde, "a", "A Delta")?;
        check_monic(t, "t", "T")?;
        if n == 0 {
            return Err(ModelError::new("n2", "the horizon must be >= 1"));
        }
        let len = a_tilde.len().max(t.len()).max(2) - 1;
        let at = |k: usize| a_tilde.get(k).copied().unwrap_or(0.0);
        let mut f = Vec::with_capacity(n);
        let mut e = Vec::with_capacity(n);
        let first: Vec<f64> = (0..len)
            .map(|k| t.get(k + 1).copied().unwrap_or(0.0) - at(k + 1))
            .collect();
        e.push(vec![1.0]);
        f.push(first);
        for j in 1..n {
            let fj = &f[j - 1];
            let f0 = fj[0];
            let mut ej = e[j - 1].clone();
            ej.push(f0);
            let next: Vec<f64> = (0..len)
                .map(|k| fj.get(k + 1).copied().unwrap_or(0.0) - f0 * at(k + 1))
                .collect();
            e.push(ej);
            f.push(next);
        }
        Ok(Diophantine {
            a_tilde: a_tilde.to_vec(),
            t: t.to_vec(),
            e,
            f,
        })
    }

    /// Horizon `n`.
    pub fn horizon(&self) -> usize {
        self.e.len()
    }

    /// `max |E_j A~ + z^-j F_j - T|` over the coefficients (zero up to round-off).
    pub fn residual(&self, j: usize) -> f64 {
        let lhs = poly::add(
            &poly::mul(&self.e[j - 1], &self.a_tilde),
            &poly::shift(&self.f[j - 1], j),
        );
        poly::sub(&lhs, &self.t)
            .iter()
            .fold(0.0, |a, v| a.max(v.abs()))
    }
}

/// The predictor of one output of a CARIMA model over a horizon: the Diophantine polynomials,
/// the step response `g` of each input and the `Gamma_j` of each input (see the module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct Predictor {
    /// `E_j`, `F_j` for `A~ = A Delta` and `T`.
    pub dioph: Diophantine,
    /// Delayed numerators `Bd` of the inputs.
    pub bd: Vec<Vec<f64>>,
    /// `g[l][k - 1] = g_k`, `k = 1 ..= n`: step response from input `l`.
    pub g: Vec<Vec<f64>>,
    /// `gamma[l][j - 1] = Gamma_j` of input `l`, all of one length.
    pub gamma: Vec<Vec<Vec<f64>>>,
}

impl Predictor {
    /// The predictor of `row` with the filter `t` (monic) over `n` steps.
    pub fn new(row: &MisoRow, t: &[f64], n: usize) -> Result<Self, ModelError> {
        let dioph = Diophantine::new(&row.a, t, n)?;
        let mut g = Vec::with_capacity(row.bd.len());
        let mut gamma = Vec::with_capacity(row.bd.len());
        for bd in &row.bd {
            // g_0 .. g_n of Bd / A~ (g_0 = 0: the delay is at least one).
            let series = poly::series(bd, &dioph.a_tilde, n + 1);
            let mut gl = Vec::with_capacity(n);
            let mut per_j = Vec::with_capacity(n);
            for j in 1..=n {
                let gj = &series[..=j];
                let diff = poly::sub(&poly::mul(&dioph.e[j - 1], bd), &poly::mul(gj, t));
                per_j.push(diff.get(j + 1..).map(|s| s.to_vec()).unwrap_or_default());
            }
            gl.extend_from_slice(&series[1..=n]);
            let width = per_j.iter().map(|v| v.len()).max().unwrap_or(0);
            for v in per_j.iter_mut() {
                v.resize(width, 0.0);
            }
            g.push(gl);
            gamma.push(per_j);
        }
        Ok(Predictor {
            dioph,
            bd: row.bd.clone(),
            g,
            gamma,
        })
    }

    /// Length of the filtered-output history the free response needs (`len F_j`).
    pub fn f_len(&self) -> usize {
        self.dioph.f[0].len()
    }

    /// Length of the filtered-move history of input `l` (`len Gamma_j`).
    pub fn gamma_len(&self, l: usize) -> usize {
        self.gamma[l].first().map_or(0, |v| v.len())
    }

    /// `max |E_j Bd - G_j T - z^-(j+1) Gamma_j|` for input `l` (zero up to round-off).
    pub fn split_residual(&self, l: usize, j: usize) -> f64 {
        let mut gj = vec![0.0];
        gj.extend_from_slice(&self.g[l][..j]);
        let rhs = poly::add(
            &poly::mul(&gj, &self.dioph.t),
            &poly::shift(&self.gamma[l][j - 1], j + 1),
        );
        poly::sub(&poly::mul(&self.dioph.e[j - 1], &self.bd[l]), &rhs)
            .iter()
            .fold(0.0, |a, v| a.max(v.abs()))
    }
}

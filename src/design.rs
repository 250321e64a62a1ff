//! `mpc-testbed design gpc|dmc`: the unconstrained control law of a model, without a world.
//!
//! `gpc` takes a CARIMA model (`A`, `B`, delay, optional `T`) or a step response (then the model
//! is the finite impulse response `B = h`, `A = 1`, delay 1, whose step response is the given one
//! held after its last sample). `dmc` takes a step response. Both print the law
//!
//! `R(z^-1) du(t) = -S(z^-1) y(t) + sum_j t_j w(t+j)`
//!
//! with `gain` the first row of `(G'G + lambda I)^-1 G'` over the costed samples. DMC's law in
//! that form is GPC's on the same finite impulse response (`T = A = 1`: DMC's constant output
//! disturbance is GPC's `1 / Delta` noise), while its `gain` comes from DMC's own dynamic matrix.

use mpc_controllers::control::classic::{
    DmcDesign, DmcSettings, GpcDesign, GpcSettings, PerChannel, RstLaw,
};
use mpc_controllers::iomodel::{convert, Carima, StepResponse, TransferFunction};
use mpc_controllers::ControlError;

/// What `design` is given: a CARIMA model or a step response, and the horizons.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignInput {
    /// `A(z^-1)`, monic (with `b`).
    pub a: Option<Vec<f64>>,
    /// `B(z^-1)` (with `a`).
    pub b: Option<Vec<f64>>,
    /// Input delay `d >= 1`.
    pub delay: usize,
    /// Step response `g_1, g_2, ...` (instead of `a`, `b`).
    pub step: Option<Vec<f64>>,
    /// Settling length `N` of the step response (default: all but its last sample, which is
    /// the evidence that it has settled; DMC checks it).
    pub settling: Option<usize>,
    /// `T(z^-1)` (GPC), monic.
    pub t: Option<Vec<f64>>,
    pub n1: usize,
    pub n2: usize,
    pub nu: usize,
    pub lambda: f64,
}

/// Bad `design` input; `flag` names the command-line flag.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("--{flag}: {message}")]
pub struct DesignError {
    pub flag: String,
    pub message: String,
}

fn derr(flag: &str, message: impl Into<String>) -> DesignError {
    DesignError {
        flag: flag.into(),
        message: message.into(),
    }
}

/// A controller error as the flag it is about (`gpc.nu: ...` -> `--nu`).
fn flag_of(e: ControlError) -> DesignError {
    let text = match &e {
        ControlError::Config(m) => m.clone(),
        other => other.to_string(),
    };
    match text.split_once(": ") {
        Some((path, rest)) => {
            let last = path.rsplit('.').next().unwrap_or(path);
            let flag = match last {
                "n1" | "n2" | "nu" | "lambda" | "delay" | "t" => last.to_string(),
                "settling" => "settling".into(),
                "g" => "step".into(),
                k if k.starts_with('a') => "a".into(),
                k if k.starts_with('b') => "b".into(),
                _ => path.replace("gpc.", "").replace("dmc.", ""),
            };
            derr(&flag, rest)
        }
        None => derr("model", text),
    }
}

impl DesignInput {
    /// The settling length of `g`.
    fn settling(&self, g: &[f64]) -> Result<usize, DesignError> {
        let n = self.settling.unwrap_or(g.len().saturating_sub(1).max(1));
        if n < 1 || n > g.len() {
            return Err(derr(
                "settling",
                format!("must be in 1..={} (the samples given), got {n}", g.len()),
            ));
        }
        Ok(n)
    }

    /// The finite impulse response of the first `settling` samples of `g`.
    fn fir(&self, g: &[f64]) -> Result<Carima, DesignError> {
        if g.is_empty() {
            return Err(derr("step", "give at least one coefficient"));
        }
        let g = &g[..self.settling(g)?];
        Carima::new(
            vec![vec![TransferFunction {
                b: convert::step_to_impulse(g),
                a: vec![1.0],
                delay: 1,
            }]],
            Vec::new(),
        )
        .map_err(|e| derr("step", e.to_string()))
    }

    fn carima(&self) -> Result<Carima, DesignError> {
        match (&self.a, &self.b, &self.step) {
            (_, _, Some(g)) if self.a.is_none() && self.b.is_none() => self.fir(g),
            (Some(a), Some(b), None) => Carima::siso(a.clone(), b.clone(), self.delay, Vec::new())
                .map_err(|e| {
                    let flag = match e.key.rsplit('.').next().unwrap_or("") {
                        "delay" => "delay",
                        "a" => "a",
                        _ => "b",
                    };
                    derr(flag, e.message)
                }),
            (None, None, None) => Err(derr("a", "give --a and --b, or --step")),
            _ => Err(derr("step", "give either --a and --b or --step, not both")),
        }
    }

    fn lambda(&self) -> Result<PerChannel, DesignError> {
        if self.lambda.is_finite() && self.lambda >= 0.0 {
            Ok(PerChannel::All(self.lambda))
        } else {
            Err(derr(
                "lambda",
                format!("must be finite and >= 0, got {}", self.lambda),
            ))
        }
    }

    /// The GPC law.
    pub fn gpc(&self) -> Result<RstLaw, DesignError> {
        let mut s = GpcSettings::new(self.carima()?);
        s.n1 = self.n1;
        s.n2 = self.n2;
        s.nu = self.nu;
        s.lambda = self.lambda()?;
        if let Some(t) = &self.t {
            s.t = vec![t.clone()];
        }
        GpcDesign::new(&s).and_then(|d| d.rst()).map_err(flag_of)
    }

    /// The DMC law: its own gain row, and the R-S-T form of the same law (see the module docs).
    pub fn dmc(&self) -> Result<RstLaw, DesignError> {
        let Some(g) = &self.step else {
            return Err(derr(
                "step",
                "dmc needs the step response (--step g1,g2,...)",
            ));
        };
        if self.t.is_some() || self.a.is_some() || self.b.is_some() {
            return Err(derr("step", "dmc takes only --step (no --a, --b, --t)"));
        }
        let model = StepResponse::siso(g.clone(), self.settling(g)?)
            .map_err(|e| derr("step", e.to_string()))?;
        let mut s = DmcSettings::new(model);
        s.n1 = self.n1;
        s.n2 = self.n2;
        s.nu = self.nu;
        s.lambda = self.lambda()?;
        let d = DmcDesign::new(&s).map_err(flag_of)?;
        let gain: Vec<f64> = d.gain().row(0).iter().copied().collect();
        let mut law = self.gpc()?;
        law.gain = gain;
        Ok(law)
    }
}

/// The law as text, one line per polynomial and the difference equation.
pub fn law_text(kind: &str, law: &RstLaw) -> String {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.8}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut out =
        format!("{kind} unconstrained law: R(z^-1) du(t) = -S(z^-1) y(t) + sum_j t_j w(t+j)\n");
    out += &format!("  gain  [{}]\n", list(&law.gain));
    out += &format!("  R     [{}]\n", list(&law.r));
    out += &format!("  S     [{}]\n", list(&law.s));
    out += &format!("  t     [{}]\n", list(&law.t));
    if law.t_filter.len() > 1 {
        out += &format!(
            "  T     [{}] (acts on the reference term)\n",
            list(&law.t_filter)
        );
    }
    out
}

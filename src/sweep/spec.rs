//! A sweep's definition (what varies, over which controllers) and the cases it expands to.
//!
//! Every varied value is an override `key=value` on the world, applied by the same mechanism as
//! `--set` ([`crate::world::apply_overrides`]), so a swept key is checked exactly like the file.

use super::SweepError;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::Distribution;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// One varied key of a grid: evenly spaced numbers or listed values (override text).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Axis {
    /// `n` values from `lo` to `hi` (both included).
    Grid {
        key: String,
        lo: f64,
        hi: f64,
        n: usize,
    },
    /// The values as written (each TOML, else a string, as `--set` takes them).
    Values { key: String, values: Vec<String> },
}

impl Axis {
    pub fn key(&self) -> &str {
        match self {
            Axis::Grid { key, .. } | Axis::Values { key, .. } => key,
        }
    }

    /// How many values the axis has.
    pub fn count(&self) -> usize {
        match self {
            Axis::Grid { n, .. } => *n,
            Axis::Values { values, .. } => values.len(),
        }
    }

    /// The axis's values as override text.
    pub fn values(&self) -> Vec<String> {
        match self {
            Axis::Grid { lo, hi, n, .. } => (0..*n)
                .map(|i| {
                    let v = if *n == 1 {
                        *lo
                    } else {
                        lo + (hi - lo) * i as f64 / (*n - 1) as f64
                    };
                    // 12 significant digits: 0.9 to 1.1 in 3 gives 1.0, not 1.0000000000000002.
                    number(format!("{v:.11e}").parse().unwrap_or(v))
                })
                .collect(),
            Axis::Values { values, .. } => values.clone(),
        }
    }
}

/// A number as override text: the shortest text that reads back to the same f64. A whole number
/// has no decimal point, so that it suits an integer key (`controller.mpc.np=10:30:3`) as well
/// as a float one (TOML integers read as floats).
fn number(v: f64) -> String {
    format!("{v}")
}

/// The most cases a sweep may have: its cases are listed in memory and each leaves a folder.
pub const MAX_SWEEP_CASES: usize = 1_000_000;

/// A distribution a Monte Carlo sweep draws a key from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Dist {
    Normal { mu: f64, sd: f64 },
    Uniform { lo: f64, hi: f64 },
}

/// `--monte-carlo N --seed S --dist KEY=...`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MonteCarlo {
    pub cases: usize,
    pub seed: u64,
    /// Key and distribution, drawn in this order for every case.
    pub dists: Vec<(String, Dist)>,
}

/// What a sweep runs: the world, its fixed overrides, the controllers and what varies. Written
/// as `sweep.json`, it reproduces the sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SweepDef {
    /// The world file.
    pub world: PathBuf,
    /// Controller names (`[controller.<kind>]` tables of the world).
    pub controllers: Vec<String>,
    /// Overrides every case gets (`--set`), before the varied ones.
    #[serde(default)]
    pub set: Vec<String>,
    /// Grid axes (their Cartesian product, the first axis varying slowest).
    #[serde(default)]
    pub axes: Vec<Axis>,
    #[serde(default)]
    pub monte_carlo: Option<MonteCarlo>,
    /// The column ranked and plotted (a metric of [`super::METRICS`]).
    #[serde(default = "default_metric")]
    pub metric: String,
}

fn default_metric() -> String {
    "error_mean".into()
}

/// One case: its index in the sweep, its folder name and the overrides that make it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Case {
    pub index: usize,
    pub id: String,
    /// Varied key and value (override text), in the definition's order.
    pub params: Vec<(String, String)>,
}

impl Case {
    /// The overrides of this case: `key=value` for each parameter.
    pub fn overrides(&self) -> Vec<String> {
        self.params
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect()
    }
}

/// A deterministic slice of the cases: case `i` belongs to shard `i mod count`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// 0-based.
    pub index: usize,
    pub count: usize,
}

impl Shard {
    pub fn contains(&self, case: usize) -> bool {
        case % self.count == self.index
    }
}

/// Environment variables a scheduler sets to a shard index (`--shard env/N`).
pub const SHARD_VARIABLES: [&str; 2] = ["SLURM_ARRAY_TASK_ID", "JOB_COMPLETION_INDEX"];

/// Parses `--shard I/N`, or `env/N` (I from SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX).
pub fn parse_shard(text: &str, env: impl Fn(&str) -> Option<String>) -> Result<Shard, SweepError> {
    let bad = |m: String| SweepError::Arg {
        arg: "--shard".into(),
        message: m,
    };
    let (i, n) = text
        .split_once('/')
        .ok_or_else(|| bad(format!("'{text}' is not I/N (or env/N)")))?;
    let count: usize = n
        .trim()
        .parse()
        .map_err(|_| bad(format!("'{n}' is not a count")))?;
    let index_text = if i.trim() == "env" {
        let found: Vec<(&str, String)> = SHARD_VARIABLES
            .iter()
            .filter_map(|v| env(v).map(|x| (*v, x)))
            .collect();
        match found.as_slice() {
            [] => {
                return Err(bad(format!(
                    "env/N reads the shard index from {}; neither is set",
                    SHARD_VARIABLES.join(" or ")
                )))
            }
            [(_, x)] => x.clone(),
            [(a, x), (b, y)] if x != y => {
                return Err(bad(format!("{a}={x} and {b}={y} disagree")));
            }
            [(_, x), ..] => x.clone(),
        }
    } else {
        i.to_string()
    };
    let index: usize = index_text
        .trim()
        .parse()
        .map_err(|_| bad(format!("shard index '{index_text}' is not a whole number")))?;
    if count == 0 || index >= count {
        return Err(bad(format!(
            "shard index {index} of {count}: the index is 0-based and below the count"
        )));
    }
    Ok(Shard { index, count })
}

fn arg_error(arg: &str, message: String) -> SweepError {
    SweepError::Arg {
        arg: arg.into(),
        message,
    }
}

fn split_key<'a>(arg: &str, text: &'a str) -> Result<(&'a str, &'a str), SweepError> {
    let (k, v) = text
        .split_once('=')
        .ok_or_else(|| arg_error(arg, format!("'{text}' is not KEY=...")))?;
    let k = k.trim();
    if k.is_empty() || k.split('.').any(str::is_empty) {
        return Err(arg_error(arg, format!("'{k}' is not a key path")));
    }
    Ok((k, v.trim()))
}

fn float(arg: &str, key: &str, text: &str) -> Result<f64, SweepError> {
    text.trim()
        .parse::<f64>()
        .ok()
        .filter(|v| v.is_finite())
        .ok_or_else(|| arg_error(arg, format!("{key}: '{text}' is not a finite number")))
}

/// `--grid KEY=LO:HI:N`.
pub fn parse_grid(text: &str) -> Result<Axis, SweepError> {
    let (key, range) = split_key("--grid", text)?;
    let parts: Vec<&str> = range.split(':').collect();
    let [lo, hi, n] = parts.as_slice() else {
        return Err(arg_error(
            "--grid",
            format!("{key}: '{range}' is not LO:HI:N"),
        ));
    };
    let n: usize = n
        .trim()
        .parse()
        .ok()
        .filter(|&n| n >= 1)
        .ok_or_else(|| arg_error("--grid", format!("{key}: N '{n}' is not a count >= 1")))?;
    Ok(Axis::Grid {
        key: key.into(),
        lo: float("--grid", key, lo)?,
        hi: float("--grid", key, hi)?,
        n,
    })
}

/// `--values KEY=v1,v2,...` (commas inside brackets, braces or quotes belong to a value).
pub fn parse_values(text: &str) -> Result<Axis, SweepError> {
    let (key, list) = split_key("--values", text)?;
    let mut values = Vec::new();
    let (mut depth, mut quote, mut start) = (0i32, None, 0);
    for (i, c) in list.char_indices() {
        match (c, quote) {
            ('"' | '\'', None) => quote = Some(c),
            (c, Some(q)) if c == q => quote = None,
            (_, Some(_)) => {}
            ('[' | '{', None) => depth += 1,
            (']' | '}', None) => depth -= 1,
            (',', None) if depth == 0 => {
                values.push(list[start..i].trim().to_string());
                start = i + 1;
            }
            _ => {}
        }
    }
    values.push(list[start..].trim().to_string());
    if values.iter().any(String::is_empty) {
        return Err(arg_error(
            "--values",
            format!("{key}: an empty value in '{list}'"),
        ));
    }
    Ok(Axis::Values {
        key: key.into(),
        values,
    })
}

/// `--dist KEY=normal(mu,sd)` or `KEY=uniform(lo,hi)`.
pub fn parse_dist(text: &str) -> Result<(String, Dist), SweepError> {
    let (key, d) = split_key("--dist", text)?;
    let bad = |m: &str| arg_error("--dist", format!("{key}: '{d}': {m}"));
    let (name, rest) = d
        .split_once('(')
        .ok_or_else(|| bad("not normal(mu,sd) or uniform(lo,hi)"))?;
    let args = rest
        .strip_suffix(')')
        .ok_or_else(|| bad("no closing parenthesis"))?;
    let nums: Vec<f64> = args
        .split(',')
        .map(|a| float("--dist", key, a))
        .collect::<Result<_, _>>()?;
    let [a, b] = nums.as_slice() else {
        return Err(bad("takes two numbers"));
    };
    let dist = match name.trim() {
        "normal" if *b >= 0.0 => Dist::Normal { mu: *a, sd: *b },
        "normal" => return Err(bad("the standard deviation is negative")),
        "uniform" if a < b => Dist::Uniform { lo: *a, hi: *b },
        "uniform" => return Err(bad("lo is not below hi")),
        _ => return Err(bad("not normal(mu,sd) or uniform(lo,hi)")),
    };
    Ok((key.into(), dist))
}

impl SweepDef {
    /// Checks what the definition alone can tell (the world checks each case's values).
    pub fn check(&self) -> Result<(), SweepError> {
        if self.controllers.is_empty() {
            return Err(arg_error("--controllers", "no controller given".into()));
        }
        for c in &self.controllers {
            c.parse::<crate::world::ControllerKind>()
                .map_err(|e| arg_error("--controllers", e.to_string()))?;
        }
        if self.axes.is_empty() == self.monte_carlo.is_none() {
            return Err(arg_error(
                "--grid/--values/--monte-carlo",
                "give grid axes (--grid, --values) or --monte-carlo with --dist, not both".into(),
            ));
        }
        if let Some(mc) = &self.monte_carlo {
            if mc.cases == 0 || mc.dists.is_empty() {
                return Err(arg_error(
                    "--monte-carlo",
                    "needs N >= 1 and at least one --dist".into(),
                ));
            }
        }
        let keys: Vec<&str> = match &self.monte_carlo {
            Some(mc) => mc.dists.iter().map(|d| d.0.as_str()).collect(),
            None => self.axes.iter().map(Axis::key).collect(),
        };
        for (i, k) in keys.iter().enumerate() {
            if keys[..i].contains(k) {
                return Err(arg_error(
                    "--grid/--values/--dist",
                    format!("{k} given twice"),
                ));
            }
        }
        if self.len() > MAX_SWEEP_CASES {
            return Err(arg_error(
                "--grid/--values/--monte-carlo",
                format!(
                    "{} cases is beyond the largest sweep of {MAX_SWEEP_CASES} cases (shard a \
                     larger study into several sweeps)",
                    if self.len() == usize::MAX {
                        "more than 2^64".to_string()
                    } else {
                        self.len().to_string()
                    }
                ),
            ));
        }
        if !super::METRICS.contains(&self.metric.as_str()) {
            return Err(arg_error(
                "--metric",
                format!(
                    "'{}' is not one of {}",
                    self.metric,
                    super::METRICS.join(", ")
                ),
            ));
        }
        Ok(())
    }

    /// The varied keys, in column order.
    pub fn keys(&self) -> Vec<String> {
        match &self.monte_carlo {
            Some(mc) => mc.dists.iter().map(|d| d.0.clone()).collect(),
            None => self.axes.iter().map(|a| a.key().to_string()).collect(),
        }
    }

    /// Number of cases (saturating: [`SweepDef::check`] refuses more than
    /// [`MAX_SWEEP_CASES`]).
    pub fn len(&self) -> usize {
        match &self.monte_carlo {
            Some(mc) => mc.cases,
            None => self
                .axes
                .iter()
                .fold(1usize, |n, a| n.saturating_mul(a.count())),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Every case, in index order. A Monte Carlo case draws from its own generator (the seed,
    /// stream = its index), so a case's values depend on nothing but the seed and its index.
    pub fn cases(&self) -> Vec<Case> {
        let n = self.len();
        let width = n.saturating_sub(1).to_string().len().max(4);
        let id = |i: usize| format!("c{i:0width$}");
        match &self.monte_carlo {
            Some(mc) => (0..n)
                .map(|i| {
                    let mut rng = ChaCha8Rng::seed_from_u64(mc.seed);
                    rng.set_stream(i as u64);
                    let params = mc
                        .dists
                        .iter()
                        .map(|(k, d)| (k.clone(), number(draw(d, &mut rng))))
                        .collect();
                    Case {
                        index: i,
                        id: id(i),
                        params,
                    }
                })
                .collect(),
            None => {
                let values: Vec<Vec<String>> = self.axes.iter().map(Axis::values).collect();
                (0..n)
                    .map(|i| {
                        let mut rest = i;
                        let mut params = vec![(String::new(), String::new()); values.len()];
                        for (a, vals) in values.iter().enumerate().rev() {
                            params[a] = (
                                self.axes[a].key().to_string(),
                                vals[rest % vals.len()].clone(),
                            );
                            rest /= vals.len();
                        }
                        Case {
                            index: i,
                            id: id(i),
                            params,
                        }
                    })
                    .collect()
            }
        }
    }
}

fn draw(d: &Dist, rng: &mut ChaCha8Rng) -> f64 {
    match *d {
        Dist::Normal { mu, sd } => rand_distr::Normal::new(mu, sd)
            .map(|n| n.sample(rng))
            .unwrap_or(mu),
        Dist::Uniform { lo, hi } => rand_distr::Uniform::new(lo, hi)
            .map(|u| u.sample(rng))
            .unwrap_or(lo),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn def(axes: Vec<Axis>) -> SweepDef {
        SweepDef {
            world: "w.toml".into(),
            controllers: vec!["pid".into()],
            set: vec![],
            axes,
            monte_carlo: None,
            metric: default_metric(),
        }
    }

    #[test]
    fn grid_is_the_product_with_the_first_axis_slowest() {
        let d = def(vec![
            parse_grid("a.b=0:1:3").unwrap(),
            parse_values("c=x,[1, 2],\"p,q\"").unwrap(),
        ]);
        let cases = d.cases();
        assert_eq!(cases.len(), 9);
        assert_eq!(cases[1].overrides(), ["a.b=0", "c=[1, 2]"]);
        assert_eq!(cases[5].overrides(), ["a.b=0.5", "c=\"p,q\""]);
        assert_eq!(cases[8].overrides(), ["a.b=1", "c=\"p,q\""]);
        assert_eq!(cases[8].id, "c0008");
    }

    #[test]
    fn monte_carlo_draws_depend_on_the_seed_and_index_only() {
        let mc = |n| {
            let mut d = def(vec![]);
            d.monte_carlo = Some(MonteCarlo {
                cases: n,
                seed: 7,
                dists: vec![parse_dist("k=uniform(2,3)").unwrap()],
            });
            d.cases()
        };
        let (few, many) = (mc(3), mc(50));
        assert_eq!(few[..], many[..3]);
        let v: Vec<f64> = many
            .iter()
            .map(|c| c.params[0].1.parse().unwrap())
            .collect();
        assert!(v.iter().all(|x| (2.0..3.0).contains(x)));
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        // Uniform(2, 3): mean 2.5, sd of the mean of 50 draws 0.041.
        assert!((mean - 2.5).abs() < 0.15, "{mean}");
    }

    #[test]
    fn bad_arguments_name_the_flag() {
        assert!(parse_grid("a=1:2").is_err());
        assert!(parse_grid("a=1:x:3").is_err());
        assert!(parse_dist("a=normal(1,-1)").is_err());
        assert!(parse_dist("a=uniform(2,1)").is_err());
        assert!(parse_values("a=1,,2").is_err());
        let e = parse_shard("3/3", |_| None).unwrap_err().to_string();
        assert!(e.contains("--shard"), "{e}");
        let env = |v: &str| (v == "JOB_COMPLETION_INDEX").then(|| "2".to_string());
        assert_eq!(
            parse_shard("env/4", env).unwrap(),
            Shard { index: 2, count: 4 }
        );
        assert!(parse_shard("env/4", |_| None).is_err());
    }
}

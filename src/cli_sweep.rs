//! The `sweep` and `merge` commands of the CLI (arguments -> [`mpc_testbed::sweep`]).

use mpc_testbed::sweep::{self, Options, SweepDef, SweepError, SweepRow};
use std::path::PathBuf;
use std::time::Duration;

/// `mpc-testbed sweep` arguments.
#[derive(clap::Args)]
pub struct SweepArgs {
    /// World file (TOML).
    world: PathBuf,
    /// Controllers, comma separated (each with its [controller.<kind>] table in the world).
    #[arg(long, value_delimiter = ',', required = true)]
    controllers: Vec<String>,
    /// A grid axis: KEY=LO:HI:N (N values, both ends included; repeatable: their product).
    #[arg(long, value_name = "KEY=LO:HI:N")]
    grid: Vec<String>,
    /// A grid axis of listed values: KEY=v1,v2,... (TOML values, as --set takes them).
    #[arg(long, value_name = "KEY=V1,V2,..")]
    values: Vec<String>,
    /// A Monte Carlo sample of N cases (with --seed and --dist).
    #[arg(long, value_name = "N")]
    monte_carlo: Option<usize>,
    /// Seed of the Monte Carlo draws (case i draws from stream i).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// A drawn key: KEY=normal(mu,sd) or KEY=uniform(lo,hi) (repeatable).
    #[arg(long, value_name = "KEY=DIST")]
    dist: Vec<String>,
    /// Override any world value in every case: key.path=value (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    set: Vec<String>,
    /// Metric ranked and plotted: error_mean, error_max, effort_rms, settling_time_s,
    /// steady_state_error.
    #[arg(long, default_value = "error_mean")]
    metric: String,
    /// Cases run at once (default: the machine's cores).
    #[arg(long)]
    jobs: Option<usize>,
    /// Output folder (default runs/<world>-sweep).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Run the slice I/N (0-based: case k when k mod N = I); `env/N` takes I from
    /// SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX.
    #[arg(long, value_name = "I/N")]
    shard: Option<String>,
    /// Keep the finished cases in the output folder and run the rest.
    #[arg(long)]
    resume: bool,
    /// Record a case still running after SECS as `timeout` and go on.
    #[arg(long, value_name = "SECS")]
    case_timeout: Option<f64>,
}

/// `mpc-testbed merge` arguments.
#[derive(clap::Args)]
pub struct MergeArgs {
    /// Shard folders of one sweep (each written by `sweep --shard`).
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// The merged folder.
    #[arg(long)]
    out: PathBuf,
}

/// Bad input (exit 2), runs that did not end ok (exit 1), or a stop on SIGINT / SIGTERM
/// (exit 130).
pub enum Outcome {
    Input(String),
    Failed(String),
    Interrupted(String),
}

fn input(e: SweepError) -> Outcome {
    Outcome::Input(e.to_string())
}

/// [`input`], with a folder that cannot be written named as such.
fn written(out: &std::path::Path, e: SweepError) -> Outcome {
    match e {
        SweepError::Write(w) => {
            Outcome::Input(format!("{}: cannot write results: {w}", out.display()))
        }
        e => input(e),
    }
}

fn each<T>(texts: &[String], f: impl Fn(&str) -> Result<T, SweepError>) -> Result<Vec<T>, Outcome> {
    texts
        .iter()
        .map(|t| f(t))
        .collect::<Result<_, _>>()
        .map_err(input)
}

/// Runs `sweep`, prints sweep.md and where the folder is.
pub fn sweep(a: SweepArgs) -> Result<(), Outcome> {
    let mut axes = each(&a.grid, sweep::parse_grid)?;
    axes.extend(each(&a.values, sweep::parse_values)?);
    let monte_carlo = match a.monte_carlo {
        Some(cases) => Some(sweep::MonteCarlo {
            cases,
            seed: a.seed,
            dists: each(&a.dist, sweep::parse_dist)?,
        }),
        None if !a.dist.is_empty() => {
            return Err(Outcome::Input("--dist: needs --monte-carlo N".into()))
        }
        None => None,
    };
    let def = SweepDef {
        world: a.world.clone(),
        controllers: a.controllers,
        set: a.set,
        axes,
        monte_carlo,
        metric: a.metric,
    };
    let shard = match &a.shard {
        Some(s) => Some(sweep::parse_shard(s, |v| std::env::var(v).ok()).map_err(input)?),
        None => None,
    };
    let case_timeout = match a.case_timeout {
        Some(s) if s.is_finite() && s > 0.0 => Some(Duration::from_secs_f64(s)),
        Some(s) => {
            return Err(Outcome::Input(format!(
                "--case-timeout: {s} is not a positive number of seconds"
            )))
        }
        None => None,
    };
    let stem = a
        .world
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "world".into());
    let out = a
        .out
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{stem}-sweep")));
    let opts = Options {
        jobs: a.jobs,
        shard,
        case_timeout,
        out: Some(out.clone()),
        resume: a.resume,
    };
    let result = sweep::run(&def, &opts).map_err(|e| written(&out, e))?;
    print!("{}", sweep::aggregate::markdown(&def, &result.rows));
    println!(
        "\n{} cases ({} run now, {:.1} s), {} runs failed; written {}",
        result.cases,
        result.ran,
        result.wall_time_s,
        result.failed(),
        out.display()
    );
    if let Some(why) = result.interrupted {
        return Err(Outcome::Interrupted(why));
    }
    outcome(&result.rows)
}

fn outcome(rows: &[SweepRow]) -> Result<(), Outcome> {
    match rows.iter().filter(|r| !r.ok()).count() {
        0 => Ok(()),
        n => Err(Outcome::Failed(format!(
            "{n} of {} runs did not end ok (sweep.csv has why)",
            rows.len()
        ))),
    }
}

/// Runs `merge`, prints the merged sweep.md.
pub fn merge(a: MergeArgs) -> Result<(), Outcome> {
    let rows = sweep::folder::merge(&a.dirs, &a.out).map_err(|e| written(&a.out, e))?;
    let text = std::fs::read_to_string(a.out.join("sweep.md")).unwrap_or_default();
    print!("{text}");
    println!(
        "\nmerged {} folders; written {}",
        a.dirs.len(),
        a.out.display()
    );
    outcome(&rows)
}

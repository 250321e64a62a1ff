//! `mpc-testbed`: run worlds, inspect robot dynamics.

mod cli_sweep;

use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use mpc_testbed::robot::RootJoint;
use mpc_testbed::study::Study;
use mpc_testbed::world::{ControllerKind, Scenario};
use mpc_testbed::{progress, report, sim};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(
    name = "mpc-testbed",
    version,
    about = "Model-based controllers against a rapier3d plant built from URDF"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a world: writes DIR/trajectory.csv, DIR/summary.json, DIR/solve_times.csv, DIR/plot.png,
    /// DIR/plot.svg and DIR/report.html, and prints a table.
    Run {
        /// World file (TOML).
        world: PathBuf,
        /// Output folder (default runs/<world>-<controller>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Controller to run instead of `controller.kind`.
        #[arg(long, value_enum)]
        controller: Option<ControllerKind>,
        /// Override any world value: key.path=value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the summary as JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Run one world with several controllers: DIR/<kind>/{summary.json,trajectory.csv}, and
    /// DIR/compare.md, compare.csv, compare.png, compare.svg, report.html; prints the markdown table.
    Compare {
        /// World file (TOML).
        world: PathBuf,
        /// Controllers, comma separated (each with its [controller.<kind>] table in the world).
        #[arg(long, value_enum, value_delimiter = ',', required = true)]
        controllers: Vec<ControllerKind>,
        /// Output folder (default runs/<world>-compare).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override any world value: key.path=value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Plan a world's `[plan]` manoeuvre: writes DIR/plan.csv (re-simulated at a fine step: the
    /// reference a run tracks), DIR/plan_knots.csv and DIR/plan.json; prints the figures.
    Plan {
        /// World file (TOML) with a [plan] table.
        world: PathBuf,
        /// Output folder (default runs/<world>-plan).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override any world value: key.path=value (repeatable), e.g. plan.method=shooting.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Run a world over a grid or a Monte Carlo sample of overrides with several controllers, in
    /// parallel: DIR/cases/<case>/<controller>/ (run folders), DIR/sweep.json, sweep.csv,
    /// sweep.md, sweep.png, sweep.svg and report.html; prints sweep.md. Exit 1 if a run failed.
    Sweep(cli_sweep::SweepArgs),
    /// Merge the shard folders of one sweep (`sweep --shard I/N`) into one sweep folder.
    Merge(cli_sweep::MergeArgs),
    /// Run the world's [identify] experiment on its plant: writes DIR/model.toml (a model file
    /// a world names as `controller.<kind>.model = { file = "..." }`) and DIR/response.csv.
    Identify {
        /// World file (TOML) with an [identify] table.
        world: PathBuf,
        /// Output folder (default runs/<world>-identify).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override any world value: key.path=value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// Print the unconstrained control law of a classic predictive controller (R-S-T form and the
    /// gain row); `--json` prints {"gain", "r", "s", "t", "t_filter"}.
    Design {
        /// `gpc` or `dmc`.
        #[arg(value_enum)]
        kind: DesignKind,
        #[command(flatten)]
        args: DesignArgs,
    },
    /// Print the path of a run or compare folder's report.html (the summary, interactive plots
    /// and the robot replayed; one self-contained file).
    View {
        /// A folder written by `run` or `compare`.
        dir: PathBuf,
        /// Also open it in a browser ($BROWSER, else xdg-open).
        #[arg(long)]
        open: bool,
    },
    /// Print the model's dynamics at a state as JSON: coordinates, mass matrix, bias, damping,
    /// forward and inverse dynamics, frames, Jacobians, centroidal momentum, centre of mass.
    Dynamics {
        /// URDF file.
        urdf: PathBuf,
        /// Root joint of the model.
        #[arg(long, value_enum)]
        root: RootJoint,
        /// Configuration q, comma separated (default: neutral, i.e. zeros and identity orientation).
        #[arg(long, allow_hyphen_values = true)]
        q: Option<String>,
        /// Velocity v, comma separated (default zeros).
        #[arg(long, allow_hyphen_values = true)]
        v: Option<String>,
        /// Actuated efforts, comma separated (default zeros).
        #[arg(long, allow_hyphen_values = true)]
        tau: Option<String>,
        /// World file whose [model.mismatch] and gravity are applied.
        #[arg(long)]
        world: Option<PathBuf>,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum DesignKind {
    Gpc,
    Dmc,
}

#[derive(clap::Args)]
struct DesignArgs {
    /// A(z^-1), comma separated, monic (gpc).
    #[arg(long, allow_hyphen_values = true)]
    a: Option<String>,
    /// B(z^-1), comma separated (gpc).
    #[arg(long, allow_hyphen_values = true)]
    b: Option<String>,
    /// Input delay in samples, >= 1 (gpc).
    #[arg(long, default_value_t = 1)]
    delay: usize,
    /// Step response g1,g2,... (dmc; gpc on its finite impulse response).
    #[arg(long, allow_hyphen_values = true)]
    step: Option<String>,
    /// Settling length of the step response (default: all but its last sample).
    #[arg(long)]
    settling: Option<usize>,
    /// T(z^-1) filter, monic (gpc).
    #[arg(long, allow_hyphen_values = true)]
    t: Option<String>,
    /// First costed sample.
    #[arg(long, default_value_t = 1)]
    n1: usize,
    /// Last costed sample.
    #[arg(long)]
    n2: usize,
    /// Free moves.
    #[arg(long)]
    nu: usize,
    /// Move weight.
    #[arg(long, allow_hyphen_values = true, default_value_t = 1.0)]
    lambda: f64,
    /// Print the law as JSON.
    #[arg(long)]
    json: bool,
}

fn design(kind: DesignKind, a: &DesignArgs) -> Result<(), Failure> {
    let input = mpc_testbed::design::DesignInput {
        a: parse_list("a", &a.a)?,
        b: parse_list("b", &a.b)?,
        delay: a.delay,
        step: parse_list("step", &a.step)?,
        settling: a.settling,
        t: parse_list("t", &a.t)?,
        n1: a.n1,
        n2: a.n2,
        nu: a.nu,
        lambda: a.lambda,
    };
    let (name, law) = match kind {
        DesignKind::Gpc => ("gpc", input.gpc()),
        DesignKind::Dmc => ("dmc", input.dmc()),
    };
    let law = law.map_err(input_error)?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&law).unwrap_or_default());
    } else {
        print!("{}", mpc_testbed::design::law_text(name, &law));
    }
    Ok(())
}

fn identify(world: &Path, out: Option<PathBuf>, set: &[String]) -> Result<(), Failure> {
    let study = Study::load(world, set).map_err(input)?;
    let dir =
        out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-identify", study.name())));
    report::publish::check(&dir, "model.toml").map_err(|e| unwritable(&dir, e))?;
    let period = study.scenario().period;
    let csv = |u: &[f64], y: &[f64]| {
        let mut csv = String::from("t,u,y\n");
        for (k, (u, y)) in u.iter().zip(y).enumerate() {
            csv += &format!("{},{u},{y}\n", k as f64 * period);
        }
        csv
    };
    let id = match mpc_testbed::identify::identify(study.scenario(), study.rig()) {
        Ok(id) => id,
        Err(mpc_testbed::identify::IdentifyError::Failed { message, u, y }) => {
            // A failed experiment, as a failed run: its record and status, exit 1.
            let status = format!("failed: {message}\n");
            report::publish::publish(&dir, "model.toml", |tmp| {
                report::write_file(&tmp.join("status.txt"), status.as_bytes())?;
                report::write_file(&tmp.join("response.csv"), csv(&u, &y).as_bytes())
            })
            .map_err(|e| unwritable(&dir, e))?;
            return Err(Failure::Run(format!("identification {status}")));
        }
        Err(e) => return Err(input(e)),
    };
    let text = id.model.to_toml().map_err(input)?;
    let csv = csv(&id.u, &id.y);
    report::publish::publish(&dir, "model.toml", |tmp| {
        report::write_file(&tmp.join("model.toml"), text.as_bytes())?;
        report::write_file(&tmp.join("response.csv"), csv.as_bytes())
    })
    .map_err(|e| unwritable(&dir, e))?;
    println!("  {:<24} {}", "source", id.model.source);
    for (k, v) in &id.model.fit {
        println!("  {k:<24} {v}");
    }
    let has = |b: bool, name: &str| if b { format!("{name} ") } else { String::new() };
    let m = &id.model;
    println!(
        "  {:<24} {}{}{}{}{}",
        "sections",
        has(m.step_response.is_some(), "step_response"),
        has(m.impulse_response.is_some(), "impulse_response"),
        has(m.transfer_function.is_some(), "transfer_function"),
        has(m.first_order.is_some(), "first_order"),
        has(m.tilt.is_some(), "tilt")
    );
    println!("  {:<24} {}", "written", dir.display());
    Ok(())
}

/// An output folder that cannot be written: bad input (exit 2), nothing left behind.
fn unwritable(dir: &Path, e: impl std::fmt::Display) -> Failure {
    Failure::Input(format!("{}: cannot write results: {e}", dir.display()))
}

fn input_error(e: impl std::fmt::Display) -> Failure {
    Failure::Input(e.to_string())
}

fn parse_list(flag: &str, text: &Option<String>) -> Result<Option<Vec<f64>>, Failure> {
    let Some(t) = text else { return Ok(None) };
    t.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| match s.trim().parse::<f64>() {
            Ok(x) if x.is_finite() => Ok(x),
            Ok(_) => Err(Failure::Input(format!(
                "--{flag}: '{s}' is not a finite number"
            ))),
            Err(_) => Err(Failure::Input(format!("--{flag}: '{s}' is not a number"))),
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

enum Failure {
    /// Bad input: exit 2.
    Input(String),
    /// The run failed: exit 1.
    Run(String),
    /// SIGINT or SIGTERM stopped the run (its files are written): exit 130.
    Interrupted(String),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() { 2 } else { 0 };
            let _ = e.print();
            return ExitCode::from(code);
        }
    };
    if std::io::stderr().is_terminal() && std::io::stdout().is_terminal() {
        // A sweep's cases run in parallel: only the sweep's own bar is drawn.
        let only = matches!(cli.command, Command::Sweep(_)).then_some("sweep");
        progress::install(Box::new(Bars { only }));
    }
    // Only the commands that stop cleanly on a request take the signals; the others (short, or
    // writing their folder at the end) keep the default action: the process ends at once.
    let stoppable = matches!(
        cli.command,
        Command::Run { .. } | Command::Compare { .. } | Command::Sweep(_)
    );
    if stoppable {
        if let Err(e) = mpc_testbed::interrupt::install() {
            eprintln!("warning: SIGINT and SIGTERM keep their default action: {e}");
        }
    }
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Interrupted(m)) => {
            eprintln!("interrupted: {m}");
            ExitCode::from(130)
        }
        Err(Failure::Input(m)) => {
            eprintln!("error: {m}");
            ExitCode::from(2)
        }
        Err(Failure::Run(m)) => {
            eprintln!("run failed: {m}");
            ExitCode::from(1)
        }
    }
}

fn failure(o: cli_sweep::Outcome) -> Failure {
    match o {
        cli_sweep::Outcome::Input(m) => Failure::Input(m),
        cli_sweep::Outcome::Failed(m) => Failure::Run(m),
        cli_sweep::Outcome::Interrupted(m) => Failure::Interrupted(m),
    }
}

fn input(e: impl std::fmt::Display) -> Failure {
    Failure::Input(e.to_string())
}

fn execute(cmd: Command) -> Result<(), Failure> {
    match cmd {
        Command::Dynamics {
            urdf,
            root,
            q,
            v,
            tau,
            world,
        } => dynamics(&urdf, root, &q, &v, &tau, world.as_deref()),
        Command::Plan { world, out, set } => plan(&world, out, &set),
        Command::Design { kind, args } => design(kind, &args),
        Command::View { dir, open } => view(&dir, open),
        Command::Identify { world, out, set } => identify(&world, out, &set),
        Command::Sweep(args) => cli_sweep::sweep(args).map_err(failure),
        Command::Merge(args) => cli_sweep::merge(args).map_err(failure),
        Command::Compare {
            world,
            controllers,
            out,
            set,
        } => compare(&world, &controllers, out, &set),
        Command::Run {
            world,
            out,
            controller,
            set,
            json,
        } => run(&world, out, controller, &set, json),
    }
}

fn dynamics(
    urdf: &Path,
    root: RootJoint,
    q: &Option<String>,
    v: &Option<String>,
    tau: &Option<String>,
    world: Option<&Path>,
) -> Result<(), Failure> {
    use mpc_testbed::model::{report_for_model, Model};
    let robot = mpc_testbed::robot::load_urdf(urdf, &Default::default()).map_err(input)?;
    let (robot, gravity) = match world {
        Some(w) => {
            let scenario = Scenario::load(w, mpc_testbed::world::NO_OVERRIDES).map_err(input)?;
            let m = &scenario.world.model.mismatch;
            m.validate(&robot)
                .map_err(|e| Failure::Input(format!("{}: model.mismatch: {e}", w.display())))?;
            (m.apply(&robot), scenario.plant.gravity)
        }
        None => (robot, nalgebra::Vector3::new(0.0, 0.0, -9.81)),
    };
    let model = Model::new(&robot, root)
        .map_err(|e| Failure::Input(format!("{}: {e}", urdf.display())))?
        .with_gravity(gravity);
    let q = parse_list("q", q)?.unwrap_or_else(|| model.neutral().as_slice().to_vec());
    let v = parse_list("v", v)?.unwrap_or_else(|| vec![0.0; model.nv]);
    let tau = parse_list("tau", tau)?.unwrap_or_else(|| vec![0.0; model.nu]);
    let json = report_for_model(&model, &q, &v, &tau).map_err(input)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&json).unwrap_or_default()
    );
    Ok(())
}

fn plan(world: &Path, out: Option<PathBuf>, set: &[String]) -> Result<(), Failure> {
    const MARKER: &str = "plan.csv";
    let out_or = |name: &str| {
        out.clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(name))
    };
    // The planner runs while the study loads: a bad --out is refused before it.
    if let Some(d) = &out {
        report::publish::check(d, MARKER).map_err(|e| unwritable(d, e))?;
    }
    let study = Study::load(world, set).map_err(input)?;
    let Some(plan) = study.plan() else {
        return Err(Failure::Input(format!(
            "{}: the world has no [plan] table",
            world.display()
        )));
    };
    let dir = out_or(&format!("{}-plan", study.name()));
    report::publish::publish(&dir, MARKER, |tmp| {
        report::write_file(&tmp.join("plan.csv"), &plan.dense.to_csv())?;
        if let Some(k) = &plan.knots {
            report::write_file(&tmp.join("plan_knots.csv"), &k.to_csv())?;
        }
        if let Some(r) = &plan.report {
            let json = serde_json::to_string_pretty(r).unwrap_or_default();
            report::write_file(&tmp.join("plan.json"), json.as_bytes())?;
        }
        Ok(())
    })
    .map_err(|e| unwritable(&dir, e))?;
    if let Some(r) = &plan.report {
        print!("{}", report::plan_table(r));
    }
    println!("  {:<24} {}", "written", dir.display());
    match &plan.report {
        Some(r) if !r.converged => Err(Failure::Run(format!(
            "the planner did not converge: {}",
            r.status
        ))),
        _ => Ok(()),
    }
}

fn compare(
    world: &Path,
    kinds: &[ControllerKind],
    out: Option<PathBuf>,
    set: &[String],
) -> Result<(), Failure> {
    let study = Study::load(world, set).map_err(input)?;
    let dir =
        out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-compare", study.name())));
    let c = report::compare::compare(&study, kinds, &dir).map_err(|e| match e {
        report::compare::CompareError::Write(e) => unwritable(&dir, e),
        e => input(e),
    })?;
    print!("{}", c.markdown);
    println!("\nwritten {}", c.dir.display());
    if let Some(why) = c.interrupted {
        Err(Failure::Interrupted(why))
    } else if c.all_ok {
        Ok(())
    } else {
        Err(Failure::Run(
            "at least one controller's run did not end ok (see the table)".into(),
        ))
    }
}

fn run(
    world: &Path,
    out: Option<PathBuf>,
    controller: Option<ControllerKind>,
    set: &[String],
    json: bool,
) -> Result<(), Failure> {
    let study = Study::load(world, set).map_err(input)?;
    let kind = controller.unwrap_or(study.default_controller());
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{kind}", study.name())));
    report::publish::check(&dir, report::RUN_MARKER).map_err(|e| unwritable(&dir, e))?;
    let log = study.run(kind).map_err(input)?;
    let summary = report::summarize(&study, &log);
    report::write_run_folder(&dir, &study, &log, &summary).map_err(|e| unwritable(&dir, e))?;
    if json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary).unwrap_or_default()
        );
    } else {
        print!("{}", report::table(&summary));
        println!("  {:<24} {}", "written", dir.display());
    }
    match log.status {
        sim::RunStatus::Ok => Ok(()),
        sim::RunStatus::Interrupted(ref r) => Err(Failure::Interrupted(r.clone())),
        ref s => Err(Failure::Run(s.text())),
    }
}

fn view(dir: &Path, open: bool) -> Result<(), Failure> {
    let page = dir.join("report.html");
    if !page.is_file() {
        return Err(Failure::Input(format!(
            "{}: no report.html here (`run` and `compare` write one into their folder)",
            dir.display()
        )));
    }
    let page = page
        .canonicalize()
        .map_err(|e| Failure::Input(format!("{}: {e}", page.display())))?;
    println!("{}", page.display());
    if open {
        let browser = std::env::var("BROWSER").unwrap_or_else(|_| "xdg-open".into());
        std::process::Command::new(&browser)
            .arg(&page)
            .spawn()
            .map_err(|e| Failure::Run(format!("cannot start the browser '{browser}': {e}")))?;
    }
    Ok(())
}

/// Terminal progress bars (installed only when stdout and stderr are terminals); with `only`,
/// just the tasks of that name.
struct Bars {
    only: Option<&'static str>,
}

/// A task not drawn.
struct Hidden;

impl progress::Sink for Hidden {
    fn set(&self, _done: u64) {}
}

impl progress::Observer for Bars {
    fn start(&self, name: &str, total: Option<u64>) -> Box<dyn progress::Sink> {
        if self.only.is_some_and(|o| o != name) {
            return Box::new(Hidden);
        }
        let bar = match total {
            Some(n) => ProgressBar::new(n).with_style(
                ProgressStyle::with_template(
                    "{msg:24} [{bar:32}] {pos}/{len} {elapsed_precise}, ETA {eta}",
                )
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> "),
            ),
            None => {
                let b = ProgressBar::new_spinner().with_style(
                    ProgressStyle::with_template("{spinner} {msg} {elapsed_precise}")
                        .unwrap_or_else(|_| ProgressStyle::default_spinner()),
                );
                b.enable_steady_tick(std::time::Duration::from_millis(120));
                b
            }
        };
        bar.set_message(name.to_string());
        Box::new(BarSink(bar))
    }
}

struct BarSink(ProgressBar);

impl progress::Sink for BarSink {
    fn set(&self, done: u64) {
        self.0.set_position(done);
    }
    fn message(&self, text: &str) {
        self.0.set_message(text.to_string());
    }
}

impl Drop for BarSink {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

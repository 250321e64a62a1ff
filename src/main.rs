//! `mpc-testbed`: run worlds, inspect robot dynamics.

use clap::{Parser, Subcommand};
use mpc_testbed::{report, sim, world::Scenario};
use std::path::PathBuf;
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
    /// Run a world: writes DIR/trajectory.csv, DIR/summary.json, DIR/solve_times.csv and prints a table.
    Run {
        /// World file (TOML).
        world: PathBuf,
        /// Output folder (default runs/<world>-<controller>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Controller to run instead of `controller.kind`.
        #[arg(long)]
        controller: Option<String>,
        /// Override any world value: key.path=value (repeatable).
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Print the summary as JSON instead of the table.
        #[arg(long)]
        json: bool,
    },
    /// Run one world with several controllers: DIR/<kind>/{summary.json,trajectory.csv}, and
    /// DIR/compare.md, compare.csv, compare.png, compare.svg; prints the markdown table.
    Compare {
        /// World file (TOML).
        world: PathBuf,
        /// Controllers, comma separated (each with its [controller.<kind>] table in the world).
        #[arg(long, value_delimiter = ',', required = true)]
        controllers: Vec<String>,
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
    /// Print the model's dynamics at a state as JSON: coordinates, mass matrix, bias, damping,
    /// forward and inverse dynamics, frames, Jacobians, centroidal momentum, centre of mass.
    Dynamics {
        /// URDF file.
        urdf: PathBuf,
        /// Root joint of the model.
        #[arg(long, value_parser = ["fixed", "floating", "planar"])]
        root: String,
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

fn parse_list(flag: &str, text: &Option<String>) -> Result<Option<Vec<f64>>, Failure> {
    let Some(t) = text else { return Ok(None) };
    t.split(',')
        .filter(|s| !s.trim().is_empty())
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .map_err(|_| Failure::Input(format!("--{flag}: '{s}' is not a number")))
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

enum Failure {
    /// Bad input: exit 2.
    Input(String),
    /// The run failed: exit 1.
    Run(String),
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
    match execute(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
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

fn execute(cmd: Command) -> Result<(), Failure> {
    match cmd {
        Command::Dynamics {
            urdf,
            root,
            q,
            v,
            tau,
            world,
        } => {
            use mpc_testbed::model::{report_for_model, Model, RootJoint};
            let root = match root.as_str() {
                "fixed" => RootJoint::Fixed,
                "floating" => RootJoint::Floating,
                _ => RootJoint::Planar,
            };
            let robot = mpc_testbed::robot::load_urdf(&urdf, &Default::default())
                .map_err(|e| Failure::Input(e.to_string()))?;
            let (robot, gravity) = match &world {
                Some(w) => {
                    let scenario =
                        Scenario::load(w, &[]).map_err(|e| Failure::Input(e.to_string()))?;
                    let m = &scenario.world.model.mismatch;
                    m.validate(&robot).map_err(|e| {
                        Failure::Input(format!("{}: model.mismatch: {e}", w.display()))
                    })?;
                    (m.apply(&robot), scenario.plant.gravity)
                }
                None => (robot, nalgebra::Vector3::new(0.0, 0.0, -9.81)),
            };
            let model = Model::new(&robot, root)
                .map_err(|e| Failure::Input(format!("{}: {e}", urdf.display())))?
                .with_gravity(gravity);
            let mut neutral = vec![0.0; model.nq];
            if root == RootJoint::Floating {
                neutral[3] = 1.0;
            }
            let q = parse_list("q", &q)?.unwrap_or(neutral);
            let v = parse_list("v", &v)?.unwrap_or_else(|| vec![0.0; model.nv]);
            let tau = parse_list("tau", &tau)?.unwrap_or_else(|| vec![0.0; model.nu]);
            let json = report_for_model(&model, &q, &v, &tau)
                .map_err(|e| Failure::Input(e.to_string()))?;
            println!(
                "{}",
                serde_json::to_string_pretty(&json).unwrap_or_default()
            );
            Ok(())
        }
        Command::Plan { world, out, set } => {
            let scenario =
                Scenario::load(&world, &set).map_err(|e| Failure::Input(e.to_string()))?;
            let Some(plan) = &scenario.plan else {
                return Err(Failure::Input(format!(
                    "{}: the world has no [plan] table",
                    world.display()
                )));
            };
            let dir = out
                .unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-plan", scenario.name)));
            let write = |name: &str, bytes: &[u8]| {
                report::write_atomic(&dir.join(name), bytes).map_err(|e| {
                    Failure::Input(format!("{}: cannot write: {e}", dir.join(name).display()))
                })
            };
            write("plan.csv", &plan.dense.to_csv())?;
            if let Some(k) = &plan.knots {
                write("plan_knots.csv", &k.to_csv())?;
            }
            if let Some(r) = &plan.report {
                let json = serde_json::to_string_pretty(r).unwrap_or_default();
                write("plan.json", json.as_bytes())?;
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
        Command::Compare {
            world,
            controllers,
            out,
            set,
        } => {
            let scenario =
                Scenario::load(&world, &set).map_err(|e| Failure::Input(e.to_string()))?;
            let kinds: Vec<String> = controllers
                .iter()
                .map(|c| c.trim().to_string())
                .filter(|c| !c.is_empty())
                .collect();
            let dir = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("{}-compare", scenario.name))
            });
            let c = report::compare::compare(&scenario, &kinds, &dir).map_err(Failure::Input)?;
            print!("{}", c.markdown);
            println!("\nwritten {}", c.dir.display());
            if c.all_ok {
                Ok(())
            } else {
                Err(Failure::Run(
                    "at least one controller's run did not end ok (see the table)".into(),
                ))
            }
        }
        Command::Run {
            world,
            out,
            controller,
            set,
            json,
        } => {
            let scenario =
                Scenario::load(&world, &set).map_err(|e| Failure::Input(e.to_string()))?;
            let kind = controller.unwrap_or_else(|| scenario.world.controller.kind.clone());
            let log = sim::run(&scenario, &kind).map_err(|e| Failure::Input(e.to_string()))?;
            let summary = report::summarize(&scenario, &log);
            let dir = out.unwrap_or_else(|| {
                PathBuf::from("runs").join(format!("{}-{}", scenario.name, kind))
            });
            report::write_run(&dir, &log, &summary).map_err(|e| {
                Failure::Input(format!("{}: cannot write results: {e}", dir.display()))
            })?;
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
                ref s => Err(Failure::Run(s.text())),
            }
        }
    }
}

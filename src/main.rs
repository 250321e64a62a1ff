//! `mpc-testbed`: run worlds, inspect robot dynamics.

use clap::{Parser, Subcommand};
use mpc_testbed::{report, sim, world::Scenario};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "mpc-testbed", version, about = "Model-based controllers against a rapier3d plant built from URDF")]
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
        Command::Run { world, out, controller, set, json } => {
            let scenario = Scenario::load(&world, &set).map_err(|e| Failure::Input(e.to_string()))?;
            let kind = controller.unwrap_or_else(|| scenario.world.controller.kind.clone());
            let log = sim::run(&scenario, &kind).map_err(|e| Failure::Input(e.to_string()))?;
            let summary = report::summarize(&scenario, &log);
            let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("{}-{}", scenario.name, kind)));
            report::write_run(&dir, &log, &summary)
                .map_err(|e| Failure::Input(format!("{}: cannot write results: {e}", dir.display())))?;
            if json {
                println!("{}", serde_json::to_string_pretty(&summary).unwrap_or_default());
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

//! `uavtraj`: the command-line program of the workspace.
//!
//! * `uavtraj solve [SCENARIO]` — one solve of a scenario (the lab by default), a readable summary,
//!   `--json`, `--out DIR` (trajectory CSV and SVG top view), `--check-derivatives`.
//! * `uavtraj batch SPEC --out DIR` — sweeps and Monte Carlo batches in worker processes, or in
//!   threads when every run uses the built-in linear solver (`--executor`).

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod batch;
mod bench;
mod common;
mod run;
mod solve;

/// Minimum-time UAV trajectories around moving obstacles: the paper's Chebyshev pseudospectral
/// planner with a smooth obstacle constraint, exact derivatives, Ipopt and an APF correction.
#[derive(Debug, Parser)]
#[command(name = "uavtraj", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Solve a scenario once and report the plan.
    Solve(solve::SolveArgs),
    /// Run the closed loop (by default the paper's 150 s lab experiment in simulated time).
    Run(run::RunArgs),
    /// Measure solve times and rates against the paper's 10 Hz / 60 Hz.
    Bench(bench::BenchArgs),
    /// Sweeps and Monte Carlo batches in parallel worker processes or threads, resumable and
    /// shardable (`batch SPEC.toml --out DIR`, `batch merge DIR... --out DIR`).
    Batch(batch::BatchArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Run(args) => run::run(args),
        Command::Batch(args) => batch::run(args),
        Command::Bench(args) => bench::run(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("uavtraj: error: {e}");
            let mut source = std::error::Error::source(&*e);
            while let Some(s) = source {
                eprintln!("  caused by: {s}");
                source = s.source();
            }
            ExitCode::from(2)
        }
    }
}

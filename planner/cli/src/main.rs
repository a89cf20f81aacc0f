//! `uavtraj`: the command-line program of the workspace.
//!
//! * `uavtraj solve [SCENARIO]` — one solve of a scenario (the lab by default), a readable summary,
//!   `--json`, `--out DIR` (trajectory CSV and SVG top view), `--check-derivatives`.
//! * `uavtraj batch SPEC --out DIR` — sweeps and Monte Carlo batches in worker processes, or in
//!   threads when every run uses the built-in linear solver (`--executor`).
//!
//! Exit codes: 0 success; 1 a result to check (a collision, a solve that did not converge, a
//! batch whose every run failed); 2 an error (bad input, IO); 3 `run` never adopted a plan
//! (every solve failed); 141 standard output was closed.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod batch;
mod bench;
mod common;
mod peer;
mod run;
mod solve;

/// mimalloc (its v2 line) is the allocator of the whole process: the `override` feature makes
/// it `malloc` and `free` as well, and Ipopt allocates and frees its vectors at every iteration.
/// With glibc's allocator `malloc`/`free` were about 9 % of `perf record` samples of `uavtraj run
/// --duration 30`; `uavtraj bench --quick` measured Ipopt's own part of a cold N = 16 solve at
/// 19.0 ms with glibc's and 11.4 ms with this one (medians of 4 alternating runs,
/// docs/performance-log.md, fifth step). The v2 line because v3 kept 31 MiB resident in that
/// run against v2's 20 MiB (glibc: 14 MiB) at the same speed. Only the program does this; the libraries leave the
/// allocator to whoever links them.
#[global_allocator]
static GLOBAL: mimalloc::MiMalloc = mimalloc::MiMalloc;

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
    /// The receding-horizon sequence with its per-step problems and starting points as JSON, for
    /// the peer benchmark (`scripts/bench-peer`).
    #[command(hide = true)]
    PeerSequence(peer::SequenceArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Solve(args) => solve::run(args),
        Command::Run(args) => run::run(args),
        Command::Batch(args) => batch::run(args),
        Command::Bench(args) => bench::run(args),
        Command::PeerSequence(args) => peer::run_sequence(args),
    };
    match result {
        Ok(code) => code,
        Err(e) => report(&*e),
    }
}

/// Prints an error and its causes once each (a cause whose text the message already holds, as
/// for TOML and IO errors, is not repeated); a closed standard output ends quietly.
fn report(e: &(dyn std::error::Error + 'static)) -> ExitCode {
    use std::io::Write;
    if let Some(out) = e.downcast_ref::<common::StdoutError>() {
        if out.0.kind() == std::io::ErrorKind::BrokenPipe {
            // The reader went away (`uavtraj … | head`): nothing to say, and nowhere to say it.
            return ExitCode::from(141);
        }
    }
    let mut err = std::io::stderr().lock();
    let mut shown = e.to_string();
    let _ = writeln!(err, "uavtraj: error: {shown}");
    let mut source = e.source();
    while let Some(s) = source {
        let text = s.to_string();
        if !shown.contains(&text) {
            let _ = writeln!(err, "  caused by: {text}");
            shown.push('\n');
            shown.push_str(&text);
        }
        source = s.source();
    }
    ExitCode::from(2)
}

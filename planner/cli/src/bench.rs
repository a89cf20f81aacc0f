//! `uavtraj bench`: a benchmark report against the paper's rates that needs nothing but the binary.

use clap::Args;
use lab::bench::{run_report, BenchSettings};
use std::io::IsTerminal;
use std::process::ExitCode;

/// Arguments of `uavtraj bench`.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// N = 8, 16, 32 and a 20 s loop instead of N up to 64 and the 150 s lab loop.
    #[arg(long)]
    pub quick: bool,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Degree of the coarse start of the cold solves at each N, 0 = off (every cold solve from
    /// the fresh guess; default: the lab scenario's solver.coarse_degree, 16).
    #[arg(long, value_name = "C")]
    pub coarse_degree: Option<u32>,
}

pub fn run(args: BenchArgs) -> Result<ExitCode, Box<dyn std::error::Error>> {
    let mut settings = if args.quick {
        BenchSettings::quick()
    } else {
        BenchSettings::full()
    };
    if let Some(c) = args.coarse_degree {
        let mut s = sim::scenario::Scenario::lab();
        s.solver.coarse_degree = c;
        s.validate()?;
        settings.coarse_degree = Some(c);
    }
    let terminal = std::io::stderr().is_terminal();
    let report = run_report(&settings, |what| {
        if terminal {
            eprintln!("  measuring {what} …");
        }
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        println!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}

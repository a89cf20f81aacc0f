//! Options shared by the subcommands that take a scenario.

use clap::Args;
use planner::scenario::{ConstraintVariant, Scenario};
use std::path::PathBuf;

/// Which scenario, and overrides of its most used fields.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the built-in lab scenario, DESIGN §7).
    pub scenario: Option<PathBuf>,
    /// Select exactly the paper's choices (eq. 5 constraint, pure-time cost, u(0) command).
    #[arg(long)]
    pub paper: bool,
    /// Nodes per phase N (overrides transcription.nodes).
    #[arg(long)]
    pub nodes: Option<usize>,
    /// Obstacle constraint: paper, paper-squared or segment (overrides transcription.constraint).
    #[arg(long, value_parser = parse_variant)]
    pub constraint: Option<ConstraintVariant>,
    /// Use the limited-memory (L-BFGS) Hessian instead of the exact one.
    #[arg(long)]
    pub lbfgs: bool,
    /// Linear solver behind Ipopt: mumps (Debian's) or builtin (the workspace's sparse LDLᵀ).
    /// Default: the scenario's `solver.linear_solver`, itself builtin when its library is found.
    #[arg(long, value_parser = parse_linear)]
    pub linear_solver: Option<planner::scenario::LinearSolverKind>,
}

fn parse_linear(s: &str) -> Result<planner::scenario::LinearSolverKind, String> {
    match s {
        "mumps" => Ok(planner::scenario::LinearSolverKind::Mumps),
        "builtin" => Ok(planner::scenario::LinearSolverKind::Builtin),
        other => Err(format!("unknown linear solver `{other}` (mumps, builtin)")),
    }
}

fn parse_variant(s: &str) -> Result<ConstraintVariant, String> {
    match s {
        "paper" => Ok(ConstraintVariant::Paper),
        "paper-squared" => Ok(ConstraintVariant::PaperSquared),
        "segment" => Ok(ConstraintVariant::Segment),
        other => Err(format!(
            "unknown constraint `{other}` (paper, paper-squared, segment)"
        )),
    }
}

impl ScenarioArgs {
    /// Loads the scenario and applies the overrides (validated again afterwards).
    pub fn load(&self) -> Result<Scenario, Box<dyn std::error::Error>> {
        let mut s = match &self.scenario {
            Some(path) => Scenario::from_file(path)?,
            None => Scenario::lab(),
        };
        if self.paper {
            s.transcription.paper = true;
        }
        if let Some(n) = self.nodes {
            s.transcription.nodes = n;
        }
        if let Some(v) = self.constraint {
            s.transcription.constraint = v;
        }
        if self.lbfgs {
            s.solver.hessian = planner::scenario::HessianKind::Lbfgs;
        }
        if let Some(l) = self.linear_solver {
            s.solver.linear_solver = l;
        }
        s.validate()?;
        Ok(s)
    }

    /// A short name for output folders.
    pub fn name(&self, s: &Scenario) -> String {
        if s.name.is_empty() {
            self.scenario
                .as_ref()
                .and_then(|p| p.file_stem())
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_else(|| "lab".into())
        } else {
            s.name.clone()
        }
    }
}

//! Options shared by the subcommands that take a scenario.

use clap::Args;
use planner::scenario::{ConstraintVariant, CostKind, Scenario};
use std::path::PathBuf;

/// Which scenario, and overrides of its most used fields.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the built-in lab scenario, DESIGN §7).
    pub scenario: Option<PathBuf>,
    /// Select exactly the paper's choices (eq. 5 constraint, pure-time cost, u(0) command).
    #[arg(long)]
    pub paper: bool,
    /// Polynomial degree N per phase, i.e. N + 1 nodes (overrides transcription.nodes).
    #[arg(long, visible_alias = "degree", value_name = "N")]
    pub nodes: Option<usize>,
    /// Obstacle constraint: paper, paper-squared or segment (overrides transcription.constraint).
    #[arg(long, value_parser = parse_variant)]
    pub constraint: Option<ConstraintVariant>,
    /// Cost: time or regularized (overrides transcription.cost).
    #[arg(long, value_parser = parse_cost)]
    pub cost: Option<CostKind>,
    /// CPU-time cap of each solve, seconds (overrides solver.max_time_s).
    #[arg(long)]
    pub max_time: Option<f64>,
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

fn parse_cost(s: &str) -> Result<CostKind, String> {
    match s {
        "time" => Ok(CostKind::Time),
        "regularized" => Ok(CostKind::Regularized),
        other => Err(format!("unknown cost `{other}` (time, regularized)")),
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
        if let Some(c) = self.cost {
            s.transcription.cost = c;
        }
        if let Some(t) = self.max_time {
            s.solver.max_time_s = t;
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

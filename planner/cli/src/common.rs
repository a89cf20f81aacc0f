//! Options shared by the subcommands that take a scenario.

use clap::Args;
use planner::constraints::ConstraintVariant;
use planner::transcription::CostKind;
use sim::scenario::Scenario;
use std::io::Write;
use std::path::{Path, PathBuf};

/// `println!` that returns [`StdoutError`] from the enclosing function instead of panicking when
/// standard output cannot be written (a full disk, a closed pipe).
macro_rules! outln {
    ($($arg:tt)*) => {
        $crate::common::write_stdout(format_args!($($arg)*))?
    };
}
pub(crate) use outln;

/// Standard output could not be written.
#[derive(Debug)]
pub struct StdoutError(pub std::io::Error);

impl std::fmt::Display for StdoutError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "cannot write to standard output: {}", self.0)
    }
}

impl std::error::Error for StdoutError {}

/// Writes one line to standard output (see [`outln!`]).
pub fn write_stdout(args: std::fmt::Arguments<'_>) -> Result<(), StdoutError> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush())
        .map_err(StdoutError)
}

/// A file system error with the path it happened on.
#[derive(Debug)]
pub struct PathError {
    /// What was being done, e.g. `cannot create folder`.
    pub what: &'static str,
    /// The file or folder.
    pub path: PathBuf,
    /// The cause.
    pub source: std::io::Error,
}

impl std::fmt::Display for PathError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{} {}: {}", self.what, self.path.display(), self.source)
    }
}

impl std::error::Error for PathError {}

/// Maps an IO error on `path` to a [`PathError`].
pub fn at_path<'a>(
    what: &'static str,
    path: &'a Path,
) -> impl FnOnce(std::io::Error) -> PathError + 'a {
    move |source| PathError {
        what,
        path: path.to_path_buf(),
        source,
    }
}

/// A scenario name made safe as one file name: characters other than ASCII letters, digits, `-`,
/// `_` and `.` become `_`, a leading `.` becomes `_` (no `..`, no hidden folder, no separator),
/// at most 100 characters; `None` if nothing is left.
pub fn safe_file_name(name: &str) -> Option<String> {
    let mut s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.') {
                c
            } else {
                '_'
            }
        })
        .take(100)
        .collect();
    if s.starts_with('.') {
        s.replace_range(0..1, "_");
    }
    (!s.is_empty()).then_some(s)
}

/// Which scenario, and overrides of its most used fields.
#[derive(Debug, Args)]
pub struct ScenarioArgs {
    /// Scenario TOML file (default: the built-in lab scenario, docs/design.md §7).
    pub scenario: Option<PathBuf>,
    /// Select exactly the paper's choices (eq. 5 constraint, pure-time cost, u(0) command).
    #[arg(long)]
    pub paper: bool,
    /// Polynomial degree N per phase, i.e. N + 1 nodes (overrides transcription.nodes).
    #[arg(
        long,
        visible_alias = "degree",
        value_name = "N",
        allow_negative_numbers = true
    )]
    pub nodes: Option<usize>,
    /// Obstacle constraint: paper, paper-squared or segment (overrides transcription.constraint).
    #[arg(long, value_parser = parse_variant)]
    pub constraint: Option<ConstraintVariant>,
    /// Cost: time or regularized (overrides transcription.cost).
    #[arg(long, value_parser = parse_cost)]
    pub cost: Option<CostKind>,
    /// CPU-time cap of each solve, seconds (overrides solver.max_time_s).
    #[arg(long, allow_negative_numbers = true)]
    pub max_time: Option<f64>,
    /// Iteration cap of a cold solve, each attempt (overrides solver.max_iterations).
    #[arg(long, value_name = "N")]
    pub max_iterations: Option<u32>,
    /// Iteration cap of a warm re-solve (overrides solver.warm_max_iterations).
    #[arg(long, value_name = "N")]
    pub warm_max_iterations: Option<u32>,
    /// Re-solves with inflated obstacles that make a plan's clearance certificate hold, 0..=10
    /// (overrides solver.max_refinements; 0 solves the plain NLP and only reports the
    /// certificate).
    #[arg(long, value_name = "R")]
    pub max_refinements: Option<u32>,
    /// No elastic re-solve and no escape plan when the plain NLP fails (sets
    /// solver.elastic = false): a failed solve then gives no plan.
    #[arg(long)]
    pub no_elastic: bool,
    /// Degree of the coarse start of cold solves, 0 = off (overrides solver.coarse_degree): a
    /// cold solve of degree N >= 4C first solves at degree C, then at N from that solution.
    #[arg(long, value_name = "C")]
    pub coarse_degree: Option<u32>,
    /// Use the limited-memory (L-BFGS) Hessian instead of the exact one.
    #[arg(long)]
    pub lbfgs: bool,
    /// Linear solver behind Ipopt: mumps (Debian's), builtin (the workspace's sparse LDLᵀ) or
    /// auto (builtin when its library is found). Default: the scenario's `solver.linear_solver`,
    /// itself auto.
    #[arg(long, value_parser = parse_linear)]
    pub linear_solver: Option<planner::planner::LinearSolverKind>,
    /// An Ipopt option for every solve, cold and warm, NAME=VALUE (repeatable; sets
    /// solver.ipopt.NAME). Merged last over the planner's own options, so it wins, the
    /// iteration caps included when NAME is `max_iter`. The value's type follows how it is
    /// written: `100` an integer, `1e-6` or `1.0` a number, anything else a string; Ipopt checks
    /// name, type and range before the first solve. `print_level` above 0 writes Ipopt's log to
    /// standard output, ahead of any JSON document; `output_file=PATH` with `file_print_level=5`
    /// keeps it apart.
    #[arg(long = "ipopt-option", value_name = "NAME=VALUE", value_parser = parse_ipopt_option)]
    pub ipopt_options: Vec<(String, ipopt::OptionValue)>,
    /// An Ipopt option for warm re-solves only, NAME=VALUE (repeatable; sets
    /// solver.warm_ipopt.NAME), merged over the planner's warm options (`mu_init 1e-9`, the
    /// warm-start pushes; see `planner::warm`) and over `--ipopt-option`.
    #[arg(long = "warm-option", value_name = "NAME=VALUE", value_parser = parse_ipopt_option)]
    pub warm_options: Vec<(String, ipopt::OptionValue)>,
}

/// `NAME=VALUE` as an Ipopt option: an integer if VALUE is one (digits, an optional sign), a
/// number if it parses as one, else a string.
fn parse_ipopt_option(s: &str) -> Result<(String, ipopt::OptionValue), String> {
    let (name, value) = s
        .split_once('=')
        .ok_or_else(|| format!("`{s}` is not NAME=VALUE (e.g. mu_strategy=adaptive)"))?;
    let name = name.trim();
    let value = value.trim();
    if name.is_empty() || name.contains(char::is_whitespace) {
        return Err(format!("`{name}` is not an Ipopt option name"));
    }
    if value.is_empty() {
        return Err(format!("option `{name}` has no value"));
    }
    if name == "linear_solver" {
        // Ipopt's own option would bypass the loading of the built-in library
        // (`ipopt::Options::with_linear_solver`).
        return Err("use --linear-solver to choose the linear solver".into());
    }
    let digits = value.strip_prefix(['+', '-']).unwrap_or(value);
    let v = if !digits.is_empty() && digits.bytes().all(|b| b.is_ascii_digit()) {
        ipopt::OptionValue::Int(
            value
                .parse::<i32>()
                .map_err(|_| format!("option `{name}`: {value} does not fit an Ipopt integer"))?,
        )
    } else if let Ok(x) = value.parse::<f64>() {
        if !x.is_finite() {
            return Err(format!("option `{name}`: {value} is not a finite number"));
        }
        ipopt::OptionValue::Num(x)
    } else {
        ipopt::OptionValue::Str(value.to_owned())
    };
    Ok((name.to_owned(), v))
}

fn parse_linear(s: &str) -> Result<planner::planner::LinearSolverKind, String> {
    match s {
        "mumps" => Ok(planner::planner::LinearSolverKind::Mumps),
        "builtin" => Ok(planner::planner::LinearSolverKind::Builtin),
        "auto" => Ok(planner::planner::LinearSolverKind::Auto),
        other => Err(format!(
            "unknown linear solver `{other}` (auto, mumps, builtin)"
        )),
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
        if let Some(n) = self.max_iterations {
            s.solver.max_iterations = n;
        }
        if let Some(n) = self.warm_max_iterations {
            s.solver.warm_max_iterations = n;
        }
        if let Some(r) = self.max_refinements {
            s.solver.max_refinements = r;
        }
        if self.no_elastic {
            s.solver.elastic = false;
        }
        if let Some(c) = self.coarse_degree {
            s.solver.coarse_degree = c;
        }
        if self.lbfgs {
            s.solver.hessian = planner::planner::HessianKind::Lbfgs;
        }
        if let Some(l) = self.linear_solver {
            s.solver.linear_solver = l;
        }
        for (name, value) in &self.ipopt_options {
            s.solver.ipopt.insert(name.clone(), value.clone().into());
        }
        for (name, value) in &self.warm_options {
            s.solver
                .warm_ipopt
                .insert(name.clone(), value.clone().into());
        }
        s.validate()?;
        Ok(s)
    }

    /// A short name for reports: the scenario's name, else the file stem, else `lab`.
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

    /// The name of the default output folder `out/<name>`: [`ScenarioArgs::name`] made a safe
    /// file name ([`safe_file_name`]), so that a free-text name such as `../../x` or `/tmp/x`
    /// cannot write outside `out/`.
    pub fn folder_name(&self, s: &Scenario) -> String {
        safe_file_name(&self.name(s)).unwrap_or_else(|| "scenario".into())
    }
}

use crate::linear_solver::LinearSolver;
use std::path::PathBuf;

/// The value of an Ipopt option, with Ipopt's own three types.
#[derive(Debug, Clone, PartialEq)]
pub enum OptionValue {
    /// A string option (`mu_strategy adaptive`).
    Str(String),
    /// A numeric option (`tol 1e-8`).
    Num(f64),
    /// An integer option (`max_iter 100`).
    Int(i32),
}

impl OptionValue {
    /// The type's name as Ipopt's documentation writes it.
    pub fn type_name(&self) -> &'static str {
        match self {
            Self::Str(_) => "string",
            Self::Num(_) => "number",
            Self::Int(_) => "integer",
        }
    }
}

impl From<&str> for OptionValue {
    fn from(v: &str) -> Self {
        Self::Str(v.to_owned())
    }
}
impl From<String> for OptionValue {
    fn from(v: String) -> Self {
        Self::Str(v)
    }
}
impl From<f64> for OptionValue {
    fn from(v: f64) -> Self {
        Self::Num(v)
    }
}
impl From<i32> for OptionValue {
    fn from(v: i32) -> Self {
        Self::Int(v)
    }
}

impl std::fmt::Display for OptionValue {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Str(s) => f.write_str(s),
            Self::Num(v) => write!(f, "{v:e}"),
            Self::Int(v) => write!(f, "{v}"),
        }
    }
}

/// Ipopt options by Ipopt's own names and types, applied in insertion order (a later setting of
/// the same name replaces the earlier one).
///
/// Defaults this crate sets before yours (you can override each): `print_level 0` and `sb yes`
/// (a library stays quiet), and no options file (see [`Options::option_file`]).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Options {
    entries: Vec<(String, OptionValue)>,
    option_file: Option<PathBuf>,
    linear_solver: Option<LinearSolver>,
}

impl Options {
    /// No options beyond the crate's quiet defaults.
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets an option (builder style).
    pub fn with(mut self, name: &str, value: impl Into<OptionValue>) -> Self {
        self.set(name, value);
        self
    }

    /// Sets an option, replacing an earlier value of the same name.
    pub fn set(&mut self, name: &str, value: impl Into<OptionValue>) -> &mut Self {
        let value = value.into();
        if let Some(entry) = self.entries.iter_mut().find(|(n, _)| n == name) {
            entry.1 = value;
        } else {
            self.entries.push((name.to_owned(), value));
        }
        self
    }

    /// Removes an option; returns its value if it was set.
    pub fn remove(&mut self, name: &str) -> Option<OptionValue> {
        let pos = self.entries.iter().position(|(n, _)| n == name)?;
        Some(self.entries.remove(pos).1)
    }

    /// The value set for `name`, if any.
    pub fn get(&self, name: &str) -> Option<&OptionValue> {
        self.entries.iter().find(|(n, _)| n == name).map(|(_, v)| v)
    }

    /// All options in the order they are applied.
    pub fn iter(&self) -> impl Iterator<Item = (&str, &OptionValue)> {
        self.entries.iter().map(|(n, v)| (n.as_str(), v))
    }

    /// Reads Ipopt options from this file on every solve (Ipopt's `option_file_name`).
    ///
    /// By default no file is read, not even a stray `ipopt.opt` in the working directory, which
    /// Ipopt itself would pick up silently.
    pub fn option_file(mut self, path: impl Into<PathBuf>) -> Self {
        self.option_file = Some(path.into());
        self
    }

    /// The options file set by [`Options::option_file`].
    pub fn option_file_path(&self) -> Option<&std::path::Path> {
        self.option_file.as_deref()
    }

    /// Selects the linear solver ([`LinearSolver::Mumps`] unless set). This is the way to use
    /// the built-in thread-safe solver or a real HSL library: it loads the library once per
    /// process and sets `linear_solver` (and, for [`LinearSolver::Builtin`],
    /// `linear_system_scaling none`). Setting Ipopt's `linear_solver` option by hand instead
    /// bypasses the loading and is not supported.
    pub fn with_linear_solver(mut self, solver: LinearSolver) -> Self {
        self.linear_solver = Some(solver);
        self
    }

    /// The linear solver chosen by [`Options::with_linear_solver`], if any.
    pub fn linear_solver(&self) -> Option<&LinearSolver> {
        self.linear_solver.as_ref()
    }

    /// Adds every option of `other` (later wins).
    pub fn merge(&mut self, other: &Options) -> &mut Self {
        for (n, v) in other.iter() {
            self.set(n, v.clone());
        }
        if other.option_file.is_some() {
            self.option_file.clone_from(&other.option_file);
        }
        if other.linear_solver.is_some() {
            self.linear_solver.clone_from(&other.linear_solver);
        }
        self
    }
}

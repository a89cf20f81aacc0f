//! Option validation against the linked Ipopt's own registry.
//!
//! Ipopt's `Add*Option` only answers yes or no. To tell the user *why* an option was refused, the
//! refused name is looked up in the option documentation that this Ipopt prints about itself
//! (`print_options_documentation`), read once per process and only when an option was refused.

use crate::error::SolveError;
use crate::options::{OptionValue, Options};
use crate::raw::{to_c_options, with_ipopt_lock, Application, CValue, ProblemGuard};
use std::collections::HashMap;
use std::ffi::CString;
use std::sync::OnceLock;

#[derive(Debug, Clone, PartialEq)]
enum Kind {
    Str { default: String },
    Numeric { default: String, range: String },
}

/// Checks every option on a scratch problem.
pub(crate) fn validate(options: &Options) -> Result<(), SolveError> {
    let c = to_c_options(options)?;
    if c.is_empty() {
        return Ok(());
    }
    let (rejected, _) = with_ipopt_lock(|| {
        let mut probe = muted_application()?;
        Ok::<_, SolveError>(c.iter().position(|(n, v)| !probe.set(n, v)))
    });
    match rejected? {
        None => Ok(()),
        Some(i) => {
            let (name, value) = options
                .iter()
                .nth(i)
                .map(|(n, v)| (n.to_owned(), v.clone()))
                .unwrap_or((String::new(), OptionValue::Int(0)));
            Err(explain(&name, &value))
        }
    }
}

/// Turns a refusal by `Add*Option` into an error that says what is wrong.
pub(crate) fn explain_rejection(name: &str, value: &CValue) -> SolveError {
    let value = match value {
        CValue::Str(s) => OptionValue::Str(s.to_string_lossy().into_owned()),
        CValue::Num(v) => OptionValue::Num(*v),
        CValue::Int(v) => OptionValue::Int(*v),
    };
    explain(name, &value)
}

fn explain(name: &str, value: &OptionValue) -> SolveError {
    let Some(kind) = documented().get(name) else {
        return SolveError::UnknownOption {
            name: name.to_owned(),
        };
    };
    let reason = match (kind, value) {
        (Kind::Str { default }, OptionValue::Str(s)) => {
            format!("\"{s}\" is not one of its settings (default \"{default}\")")
        }
        (Kind::Str { .. }, other) => format!("expects a string, got {} {other}", other.type_name()),
        (Kind::Numeric { default, range }, given) => {
            let expected = if numeric_is_real(name, default) {
                "number"
            } else {
                "integer"
            };
            if given.type_name() == expected {
                format!("{given} is outside its range {range} (default {default})")
            } else {
                format!(
                    "expects {} {expected}, got {} {given}",
                    article(expected),
                    given.type_name()
                )
            }
        }
    };
    SolveError::InvalidOption {
        name: name.to_owned(),
        reason,
    }
}

fn article(word: &str) -> &'static str {
    if word.starts_with(['a', 'e', 'i', 'o', 'u']) {
        "an"
    } else {
        "a"
    }
}

/// The documentation prints numbers and integers alike; a real default such as `1e-08` gives it
/// away, otherwise ask Ipopt whether it takes the default as a number.
fn numeric_is_real(name: &str, default: &str) -> bool {
    if default.contains(['.', 'e', 'E']) {
        return true;
    }
    let Ok(v) = default.parse::<f64>() else {
        return true;
    };
    let (Ok(key), value) = (CString::new(name), CValue::Num(v)) else {
        return true;
    };
    let (ok, _) = with_ipopt_lock(|| {
        muted_application()
            .map(|mut p| p.set(&key, &value))
            .unwrap_or(true)
    });
    ok
}

/// An application to try options on that prints nothing: Ipopt writes the refusal of an option,
/// with the option's documentation, to standard output as soon as it is set, which would land
/// in the middle of a program's own output (`uavtraj solve --json`, a C client's). Its solves
/// never run.
fn muted_application() -> Result<Application, SolveError> {
    let mut app = Application::new(false)?;
    app.mute()?;
    Ok(app)
}

fn documented() -> &'static HashMap<String, Kind> {
    static DOC: OnceLock<HashMap<String, Kind>> = OnceLock::new();
    DOC.get_or_init(|| read_documentation().unwrap_or_default())
}

fn read_documentation() -> Option<HashMap<String, Kind>> {
    static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
    let k = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let path =
        std::env::temp_dir().join(format!("ipopt-rs-options-{}-{k}.txt", std::process::id()));
    let c_path = CString::new(path.to_str()?).ok()?;
    let opts = to_c_options(
        &Options::new()
            .with("print_level", 0)
            .with("sb", "yes")
            .with("option_file_name", "")
            .with("print_options_documentation", "yes")
            .with("max_iter", 0),
    )
    .ok()?;
    with_ipopt_lock(|| {
        let p = scratch_problem().ok()?;
        for (n, v) in &opts {
            p.set(n, v);
        }
        let mut x = [0.5];
        let (mut zl, mut zu, mut obj) = ([0.0], [0.0], 0.0);
        // SAFETY: a live problem with n = 1, m = 0; the file name is a valid C string; arrays
        // have length n (null g and mult_g are allowed for m = 0 on a cold start).
        unsafe {
            ipopt_sys::OpenIpoptOutputFile(p.0, c_path.as_ptr() as *mut _, 5);
            ipopt_sys::IpoptSolve(
                p.0,
                x.as_mut_ptr(),
                std::ptr::null_mut(),
                &mut obj,
                std::ptr::null_mut(),
                zl.as_mut_ptr(),
                zu.as_mut_ptr(),
                std::ptr::null_mut(),
            );
        }
        Some(())
    })
    .0?;
    let text = std::fs::read_to_string(&path).ok();
    let _ = std::fs::remove_file(&path);
    Some(parse_documentation(&text?))
}

/// Parses lines such as `tol   0 <  (  1e-08) <  +inf` and `mu_strategy   ("monotone")`.
fn parse_documentation(text: &str) -> HashMap<String, Kind> {
    let mut out = HashMap::new();
    for line in text.lines() {
        if line.starts_with([' ', '\t', '#']) || line.is_empty() {
            continue;
        }
        let mut parts = line.splitn(2, char::is_whitespace);
        let (Some(name), Some(rest)) = (parts.next(), parts.next()) else {
            continue;
        };
        if !name.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            continue;
        }
        let rest = rest.trim();
        if let Some(s) = rest.strip_prefix("(\"") {
            let default = s.trim_end_matches(')').trim_end_matches('"').to_owned();
            out.insert(name.to_owned(), Kind::Str { default });
        } else if let (Some(open), Some(close)) = (rest.find('('), rest.find(')')) {
            if open < close {
                let default = rest[open + 1..close].trim().to_owned();
                let range = rest.split_whitespace().collect::<Vec<_>>().join(" ");
                out.insert(name.to_owned(), Kind::Numeric { default, range });
            }
        }
    }
    out
}

/// A one-variable problem whose solve prints Ipopt's documentation of its options (see
/// [`read_documentation`]). Its callbacks are never called.
fn scratch_problem() -> Result<ProblemGuard, SolveError> {
    unsafe extern "C" fn f(
        _: i32,
        x: *mut f64,
        _: i32,
        o: *mut f64,
        _: *mut std::ffi::c_void,
    ) -> i32 {
        // SAFETY: Ipopt passes one variable and one output.
        unsafe { *o = (*x) * (*x) };
        1
    }
    unsafe extern "C" fn gf(
        _: i32,
        x: *mut f64,
        _: i32,
        o: *mut f64,
        _: *mut std::ffi::c_void,
    ) -> i32 {
        // SAFETY: as above.
        unsafe { *o = 2.0 * (*x) };
        1
    }
    let (mut xl, mut xu) = ([-1.0], [1.0]);
    // SAFETY: n = 1 with bounds of length 1, m = 0, no Hessian (the documentation run stops at
    // iteration 0 and never asks for one; option probing never solves).
    let raw = unsafe {
        ipopt_sys::CreateIpoptProblem(
            1,
            xl.as_mut_ptr(),
            xu.as_mut_ptr(),
            0,
            std::ptr::null_mut(),
            std::ptr::null_mut(),
            0,
            0,
            0,
            Some(f),
            None,
            Some(gf),
            None,
            None,
        )
    };
    if raw.is_null() {
        Err(SolveError::CreateFailed)
    } else {
        Ok(ProblemGuard(raw))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_both_kinds_of_entry() {
        let doc = "tol                                    0 <  (      1e-08) <  +inf      \n   Desired.\nmu_strategy                   (\"monotone\")\n   Update.\n";
        let m = parse_documentation(doc);
        assert_eq!(
            m.get("mu_strategy"),
            Some(&Kind::Str {
                default: "monotone".into()
            })
        );
        match m.get("tol") {
            Some(Kind::Numeric { default, .. }) => assert_eq!(default, "1e-08"),
            other => panic!("{other:?}"),
        }
        assert_eq!(m.len(), 2);
    }
}

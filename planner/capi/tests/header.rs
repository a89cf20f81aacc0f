//! The committed header `include/uavtraj.h` is exactly what cbindgen generates from this crate.
//!
//! Regenerate it with `UAVTRAJ_BLESS=1 cargo test -p uavtraj --test header`.

use std::path::{Path, PathBuf};

const REGENERATE: &str = "UAVTRAJ_BLESS=1 cargo test -p uavtraj --test header";

fn crate_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn header_path() -> PathBuf {
    crate_dir().join("../../include/uavtraj.h")
}

/// The header as cbindgen generates it (parsing the sources only: no `cargo metadata`, which
/// would need cargo's locks while `cargo test` holds them).
fn generate() -> String {
    let dir = crate_dir();
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml"))
        .unwrap_or_else(|e| panic!("cannot read cbindgen.toml: {e}"));
    let bindings = cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .unwrap_or_else(|e| panic!("cbindgen failed: {e}"));
    let mut out = Vec::new();
    bindings.write(&mut out);
    String::from_utf8(out).expect("cbindgen writes UTF-8")
}

fn first_difference(a: &str, b: &str) -> String {
    let (la, lb): (Vec<_>, Vec<_>) = (a.lines().collect(), b.lines().collect());
    for i in 0..la.len().max(lb.len()) {
        let (x, y) = (la.get(i).copied(), lb.get(i).copied());
        if x != y {
            return format!(
                "first difference at line {}:\n  committed: {}\n  generated: {}",
                i + 1,
                x.unwrap_or("<end of file>"),
                y.unwrap_or("<end of file>")
            );
        }
    }
    "the files differ only in line endings".into()
}

#[test]
fn committed_header_is_up_to_date() {
    let generated = generate();
    let path = header_path();
    if std::env::var_os("UAVTRAJ_BLESS").is_some() {
        std::fs::write(&path, &generated).expect("write the header");
        eprintln!("wrote {}", path.display());
        return;
    }
    let committed = std::fs::read_to_string(&path).unwrap_or_default();
    if committed != generated {
        let hint = first_difference(&committed, &generated);
        panic!(
            "{} is out of date with the Rust sources of planner/capi.\n{hint}\n\
             Regenerate it with:\n    {REGENERATE}\n\
             (then review `git diff include/uavtraj.h` and commit it)",
            Path::new("include/uavtraj.h").display()
        );
    }
}

#[test]
fn version_macros_match_the_crate_version() {
    let v = env!("CARGO_PKG_VERSION");
    assert_eq!(uavtraj::UAVTRAJ_VERSION, v);
    let parts: Vec<u32> = v.split('.').map(|p| p.parse().unwrap()).collect();
    assert_eq!(
        parts,
        [
            uavtraj::UAVTRAJ_VERSION_MAJOR,
            uavtraj::UAVTRAJ_VERSION_MINOR,
            uavtraj::UAVTRAJ_VERSION_PATCH
        ]
    );
    // SAFETY: `uavtraj_version` returns a static NUL-terminated string.
    let runtime = unsafe { std::ffi::CStr::from_ptr(uavtraj::uavtraj_version()) };
    assert_eq!(runtime.to_str().unwrap(), v);
    let header = generate();
    for (name, value) in [
        ("MAJOR", parts[0]),
        ("MINOR", parts[1]),
        ("PATCH", parts[2]),
    ] {
        assert!(header.contains(&format!("#define UAVTRAJ_VERSION_{name} {value}\n")));
    }
    assert!(header.contains("#define UAVTRAJ_VERSION \\\n"));
}

//! Builds `examples/c/lab.c` against the cdylib of this crate (already built by cargo before the
//! integration tests run, next to the test binary's `deps/` directory), flies the lab closed loop
//! without a collision, and runs it under valgrind when valgrind is installed.
//!
//! The tests never run cargo themselves (`cargo test` holds the build lock): they call
//! `make -C examples/c CARGO= LIBDIR=<the cdylib's directory> BUILD=<a temp dir>`.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::Mutex;

/// The two runs share the 2 cores with each other badly (the loop paces itself to the wall
/// clock): run them one at a time.
static SERIAL: Mutex<()> = Mutex::new(());

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The directory holding the `libuavtraj.so` of this build. The test binary is in
/// `target/<profile>/deps/`; `cargo test` builds the cdylib there (`cargo build` also copies it up
/// to `target/<profile>/`, which may then be stale), so `deps/` comes first.
fn lib_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("current_exe");
    let deps = exe
        .parent()
        .expect("the test binary lives in target/<profile>/deps")
        .to_path_buf();
    let candidates = [deps.clone(), deps.parent().unwrap_or(&deps).to_path_buf()];
    candidates
        .iter()
        .find(|d| d.join("libuavtraj.so").exists())
        .unwrap_or_else(|| {
            panic!(
                "no libuavtraj.so (the cdylib of the uavtraj package) in {} or its parent",
                deps.display()
            )
        })
        .clone()
}

fn have(tool: &str) -> bool {
    Command::new(tool)
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
}

fn text(o: &Output) -> String {
    format!(
        "status {}\n--- stdout\n{}\n--- stderr\n{}",
        o.status,
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    )
}

/// Builds the example into its own directory and returns the program's path.
fn build(name: &str) -> PathBuf {
    for tool in ["make", "cc"] {
        assert!(
            have(tool),
            "`{tool}` is needed to build the C example (scripts/ensure-deps installs it)"
        );
    }
    let build = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
    let o = Command::new("make")
        .arg("-C")
        .arg(root().join("examples/c"))
        .arg("all")
        .arg("CARGO=")
        .arg(format!("LIBDIR={}", lib_dir().display()))
        .arg(format!("BUILD={}", build.display()))
        .output()
        .expect("run make");
    assert!(
        o.status.success(),
        "building the C example failed:\n{}",
        text(&o)
    );
    build.join("lab")
}

fn scenario() -> PathBuf {
    root().join("scenarios/lab.toml")
}

fn summary_line(stdout: &str) -> Option<(f64, u64)> {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("minimum clearance"))?;
    // "minimum clearance 0.210 m, collision steps 0"
    let words: Vec<&str> = line.split_whitespace().collect();
    Some((words.get(2)?.parse().ok()?, words.last()?.parse().ok()?))
}

#[test]
fn c_example_flies_the_lab_without_collision() {
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let lab = build("c-example");
    // 20 s of simulated flight in 10 s of wall time (the loop sleeps 1/120 s per 1/60 s step).
    // cargo's LD_LIBRARY_PATH for tests lists target/<profile>/ as well, where a `cargo build`
    // may have left an older libuavtraj.so that would win over the rpath: point it at this build.
    let o = Command::new(&lab)
        .env("LD_LIBRARY_PATH", lib_dir())
        .arg(scenario())
        .args(["--duration", "20", "--speed", "2"])
        .output()
        .expect("run the C example");
    let out = text(&o);
    println!("{out}");
    let (clearance, collisions) =
        summary_line(&String::from_utf8_lossy(&o.stdout)).expect("summary line");
    assert_eq!(collisions, 0, "collisions:\n{out}");
    assert!(clearance > 0.0);
    assert!(o.status.success(), "{out}");
    assert!(out.contains("initial plan: converged"), "{out}");
}

#[test]
fn c_example_is_clean_under_valgrind() {
    if !have("valgrind") {
        eprintln!("note: valgrind is not installed; skipping the memory check of the C example");
        return;
    }
    let _serial = SERIAL.lock().unwrap_or_else(|e| e.into_inner());
    let lab = build("c-example-valgrind");
    let supp = root().join("examples/c/valgrind.supp");
    // Under valgrind a solve runs ~50x slower: lift the scenario's CPU-time cap so that the
    // plans still converge and the memory check covers the whole path (plan, loop, commands).
    let lab_toml = std::fs::read_to_string(scenario()).expect("read lab.toml");
    // N = 8 instead of 16 keeps the run short; the code paths are the same.
    let slow = lab_toml
        .replace("max_time_s = 1.0", "max_time_s = 120.0")
        .replace("nodes = 16", "nodes = 8");
    assert_ne!(
        slow, lab_toml,
        "lab.toml has no `max_time_s = 1.0` line any more"
    );
    let slow_path = Path::new(env!("CARGO_TARGET_TMPDIR")).join("lab-valgrind.toml");
    std::fs::write(&slow_path, slow).expect("write the valgrind scenario");
    let o = Command::new("valgrind")
        .env("LD_LIBRARY_PATH", lib_dir())
        .args([
            "--leak-check=full",
            "--error-exitcode=3",
            "--errors-for-leak-kinds=definite",
            "--show-leak-kinds=definite",
        ])
        .arg(format!("--suppressions={}", supp.display()))
        .arg(&lab)
        .arg(&slow_path)
        .args(["--duration", "2"])
        .output()
        .expect("run valgrind");
    let out = text(&o);
    println!("{out}");
    assert_ne!(o.status.code(), Some(3), "valgrind found errors:\n{out}");
    assert!(o.status.success(), "{out}");
    assert!(out.contains("initial plan: converged"), "{out}");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        stderr.contains("ERROR SUMMARY: 0 errors"),
        "valgrind reported errors:\n{out}"
    );
    assert!(
        !stderr.contains("definitely lost: ") || stderr.contains("definitely lost: 0 bytes"),
        "{out}"
    );
}

/// A C program that links `libuavtraj.so` (here: opens it with `dlopen(RTLD_LOCAL)`, as Python's
/// ctypes does) gets the built-in linear solver without `UAVTRAJ_HSL_LIB`: it is found next to
/// `libuavtraj.so`, and Ipopt's HSL loader is reached through libipopt itself. Before, the
/// search looked only next to the executable (C programs silently got MUMPS), and with
/// RTLD_LOCAL every create failed with "this Ipopt has no HSL loader".
#[test]
fn a_c_program_finds_the_builtin_solver_next_to_libuavtraj() {
    assert!(
        have("cc"),
        "`cc` is needed (scripts/ensure-deps installs it)"
    );
    let dir = lib_dir();
    assert!(
        dir.join("libhsl.so").exists() || dir.join("deps/libhsl.so").exists(),
        "no libhsl.so beside {}: `cargo test --workspace` builds it (package hsl)",
        dir.display()
    );
    let build = Path::new(env!("CARGO_TARGET_TMPDIR")).join("dlopen-local");
    std::fs::create_dir_all(&build).unwrap();
    let exe = build.join("dlopen_local");
    let o = Command::new("cc")
        .args(["-O1", "-Wall", "-Wextra", "-Werror", "-std=gnu11", "-I"])
        .arg(root().join("include"))
        .arg("-o")
        .arg(&exe)
        .arg(root().join("examples/c/dlopen_local.c"))
        .arg("-ldl")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    // The built-in solver is asked for by name: if it is not found, the create fails.
    let lab = std::fs::read_to_string(scenario())
        .unwrap()
        .replace("[solver]\n", "[solver]\nlinear_solver = \"builtin\"\n")
        .replace("nodes = 16", "nodes = 8");
    assert!(lab.contains("linear_solver = \"builtin\""));
    let toml = build.join("lab-builtin.toml");
    std::fs::write(&toml, lab).unwrap();
    let o = Command::new(&exe)
        .arg(dir.join("libuavtraj.so"))
        .arg(&toml)
        .env_remove("UAVTRAJ_HSL_LIB")
        .current_dir(&build)
        .output()
        .unwrap();
    let out = text(&o);
    assert!(o.status.success(), "{out}");
    // UAVTRAJ_LINEAR_SOLVER_BUILTIN = 1.
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("converged 1 linear_solver 1 "),
        "{out}"
    );
}

/// `libuavtraj.so` has a SONAME, and the static recipe (`pkg-config --libs uavtraj-static`, the
/// Makefile's `lab-static`) gives a program that does not need `libuavtraj.so` at all. Before,
/// the library had no SONAME, and `pkg-config --static --libs uavtraj` linked the shared library
/// into a binary without an rpath.
#[test]
fn the_library_has_a_soname_and_static_linking_needs_no_shared_library() {
    assert!(have("readelf"), "`readelf` (binutils) is needed");
    let so = lib_dir().join("libuavtraj.so");
    let o = Command::new("readelf").arg("-d").arg(&so).output().unwrap();
    let dynamic = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        dynamic.contains("Library soname: [libuavtraj.so]"),
        "{dynamic}"
    );
    assert!(
        lib_dir().join("libuavtraj.a").exists(),
        "no libuavtraj.a beside {}",
        so.display()
    );
    let build = Path::new(env!("CARGO_TARGET_TMPDIR")).join("c-example-static");
    let o = Command::new("make")
        .arg("-C")
        .arg(root().join("examples/c"))
        .arg("lab-static")
        .arg("CARGO=")
        .arg(format!("LIBDIR={}", lib_dir().display()))
        .arg(format!("BUILD={}", build.display()))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", text(&o));
    let exe = build.join("lab-static");
    let o = Command::new("readelf")
        .arg("-d")
        .arg(&exe)
        .output()
        .unwrap();
    let needed = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(needed.contains("libipopt"), "{needed}");
    assert!(!needed.contains("libuavtraj"), "{needed}");
}

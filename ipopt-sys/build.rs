//! Finds the system Ipopt and links its shared library.
//!
//! Debian's `ipopt.pc` lists Ipopt's *static* dependencies (lapack, blas, dmumps_seq, gfortran…) in
//! `Libs:`, so asking pkg-config to emit the link line fails unless all their `-dev` packages are
//! installed. The shared `libipopt.so` already records those dependencies itself, so we only use
//! pkg-config for the version and the include/library directories and link `ipopt` alone.
//!
//! It also compiles `src/shim.cpp` (with the `cc` crate, linking libstdc++): a persistent
//! `IpoptApplication` behind a small C ABI, against Ipopt's C++ headers (see `shim` in lib.rs).

use std::env;
use std::path::Path;

const APT_HINT: &str = "install it with `sudo apt-get install -y coinor-libipopt-dev pkg-config` \
                        (Debian/Ubuntu), or point PKG_CONFIG_PATH at an Ipopt 3.11/3.12/3.13 install";

fn main() {
    println!("cargo:rerun-if-env-changed=PKG_CONFIG_PATH");
    println!("cargo:rerun-if-env-changed=IPOPT_LIB_DIR");
    println!("cargo:rerun-if-env-changed=IPOPT_INCLUDE_DIR");
    println!("cargo:rerun-if-changed=src/shim.cpp");

    // An explicit override skips pkg-config entirely (for hand-built Ipopts without a .pc file).
    if let Ok(dir) = env::var("IPOPT_LIB_DIR") {
        let include = env::var("IPOPT_INCLUDE_DIR").unwrap_or_else(|_| {
            Path::new(&dir)
                .join("../include/coin")
                .display()
                .to_string()
        });
        compile_shim(Path::new(&include));
        println!("cargo:rustc-link-search=native={dir}");
        println!("cargo:rustc-link-lib=dylib=ipopt");
        return;
    }

    let lib = match pkg_config::Config::new()
        .cargo_metadata(false)
        .env_metadata(false)
        .probe("ipopt")
    {
        Ok(lib) => lib,
        Err(err) => {
            let header = Path::new("/usr/include/coin/IpStdCInterface.h");
            let found = if header.exists() {
                "the header exists but pkg-config cannot find ipopt.pc (is `pkg-config` installed?)"
            } else {
                "Ipopt is not installed"
            };
            panic!(
                "\n\nipopt-sys: could not find the system Ipopt library: {found}.\n  {APT_HINT}.\n  \
                 pkg-config said: {err}\n\n"
            );
        }
    };

    let version = lib.version.clone();
    let mut parts = version.split('.').map(|p| p.parse::<u32>().unwrap_or(0));
    let (major, minor) = (parts.next().unwrap_or(0), parts.next().unwrap_or(0));
    // Ipopt 3.14 changed the C interface: `Bool` became C's `bool` (1 byte) in every callback, and
    // IpoptSolve's types moved to ipopt_index/ipopt_number. These bindings encode the 3.11 ABI
    // (`Bool` = 4-byte int). Linking them against 3.14 would compile and then corrupt the stack at
    // the first callback, so refuse to build instead.
    if major != 3 || !(11..14).contains(&minor) {
        panic!(
            "\n\nipopt-sys: found Ipopt {version}, but these bindings are for the C ABI of Ipopt \
             3.11–3.13 (where `Bool` is a 4-byte int). Ipopt 3.14 changed the callback ABI to C `bool`.\n  \
             Install Debian's 3.11.9 (`apt-get install coinor-libipopt-dev`) or set PKG_CONFIG_PATH to a \
             3.11–3.13 build.\n\n"
        );
    }

    let include = env::var("IPOPT_INCLUDE_DIR")
        .map(std::path::PathBuf::from)
        .ok()
        .or_else(|| lib.include_paths.first().cloned())
        .unwrap_or_else(|| Path::new("/usr/include/coin").to_path_buf());
    compile_shim(&include);

    for dir in &lib.link_paths {
        println!("cargo:rustc-link-search=native={}", dir.display());
    }
    println!("cargo:rustc-link-lib=dylib=ipopt");
    // Exposed to dependents' build scripts as DEP_IPOPT_VERSION / DEP_IPOPT_INCLUDE.
    println!("cargo:version={version}");
    if let Some(inc) = lib.include_paths.first() {
        println!("cargo:include={}", inc.display());
    }
    println!("cargo:rustc-env=IPOPT_SYS_LINKED_VERSION={version}");
}

/// Compiles the C++ shim into a static library (cc also links libstdc++) against the Ipopt
/// headers in `include` (the directory holding `IpIpoptApplication.hpp`).
fn compile_shim(include: &Path) {
    if !include.join("IpIpoptApplication.hpp").exists() {
        panic!(
            "\n\nipopt-sys: Ipopt's C++ headers are not in {} (IpIpoptApplication.hpp is \
             missing); {APT_HINT}, or set IPOPT_INCLUDE_DIR.\n\n",
            include.display()
        );
    }
    cc::Build::new()
        .cpp(true)
        .file("src/shim.cpp")
        .include(include)
        // IpSmartPtr.hpp includes <cstddef> (for NULL) only when this is defined, as Ipopt's own
        // build does.
        .define("HAVE_CSTDDEF", None)
        .warnings(false)
        .compile("uavtraj_ipopt_shim");
}

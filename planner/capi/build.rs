//! Gives the C library the SONAME `libuavtraj.so`, so that a program linked against it records
//! that name (not the build path) and the library can be installed and found like any other.
//! The name carries no version suffix: cargo builds no `libuavtraj.so.0` link, and a packager
//! who installs versioned files relinks with their own `-soname`.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libuavtraj.so");
    }
}

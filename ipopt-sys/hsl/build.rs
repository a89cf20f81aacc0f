//! Gives the cdylib the SONAME `libhsl.so`, so that once it is loaded (by absolute path, with
//! `RTLD_GLOBAL`) Ipopt's own `dlopen("libhsl.so")` finds it without any `LD_LIBRARY_PATH`.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if std::env::var("CARGO_CFG_TARGET_OS").as_deref() == Ok("linux") {
        println!("cargo:rustc-cdylib-link-arg=-Wl,-soname,libhsl.so");
    }
}

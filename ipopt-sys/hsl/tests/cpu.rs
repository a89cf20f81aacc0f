//! The CPU the kernels run on. The numeric kernels are compiled twice, for the x86-64 baseline
//! and for AVX2 + FMA, and the copy the CPU can run is picked at the first call (the crate's
//! *CPU features*). On a machine with AVX2 the rest of the suite only exercises the AVX2 copies;
//! `scripts/test-baseline-cpu` runs this crate's tests again under `qemu-x86_64 -cpu Westmere`
//! (no AVX2) with `UAVTRAJ_EXPECT_CPU=baseline`, so the baseline copies pass the same tests.
//! This test makes sure the emulated CPU is the one asked for: were AVX2 visible there, the
//! second run would test the AVX2 copies twice and prove nothing about the others.

/// `UAVTRAJ_EXPECT_CPU=baseline`: AVX2 must not be detected; `avx2`: it must be. Unset: nothing
/// is expected (and the test says which copy runs here).
#[test]
fn the_cpu_is_the_one_the_run_expects() {
    let avx2 = cpu_has_avx2();
    match std::env::var("UAVTRAJ_EXPECT_CPU").as_deref() {
        Ok("baseline") => assert!(!avx2, "AVX2 detected on a CPU expected without it"),
        Ok("avx2") => assert!(avx2, "AVX2 not detected on a CPU expected with it"),
        Ok(other) => panic!("UAVTRAJ_EXPECT_CPU={other}: expected `baseline` or `avx2`"),
        Err(_) => eprintln!(
            "kernels run their {} copies here",
            if avx2 { "AVX2" } else { "baseline" }
        ),
    }
}

#[cfg(target_arch = "x86_64")]
fn cpu_has_avx2() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

#[cfg(not(target_arch = "x86_64"))]
fn cpu_has_avx2() -> bool {
    false
}

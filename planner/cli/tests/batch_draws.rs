//! The Monte Carlo draws of a batch (issue 17, item 6): ChaCha12 streams keyed by (seed, run
//! index, parameter, "mc-draws"), rand's `Uniform` and rand_distr's `Normal`.
//!
//! The uniform draws are checked against a ChaCha12 written here from the cipher's definition
//! (and checked against the reference value in rand_chacha's documentation), so they hold on any
//! platform and fail if the key layout, the generator or the uniform mapping changes; the normal
//! draws against the moments of a Gaussian. The generator is recorded in `batch.json`, and
//! results of another generator are not mixed in.

use lab::batch::BatchSpec;
use sim::world::GENERATOR;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenarios")
}

/// A fresh folder for one test.
fn tmp(name: &str) -> PathBuf {
    let d = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("batch-draws-{name}"));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

// ---- ChaCha, from its definition (D. J. Bernstein; RFC 8439 §2.1–2.3 with a 64-bit counter
// ---- and a 64-bit nonce, as in the original cipher) ---------------------------------------

fn quarter_round(x: &mut [u32; 16], a: usize, b: usize, c: usize, d: usize) {
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(16);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(12);
    x[a] = x[a].wrapping_add(x[b]);
    x[d] = (x[d] ^ x[a]).rotate_left(8);
    x[c] = x[c].wrapping_add(x[d]);
    x[b] = (x[b] ^ x[c]).rotate_left(7);
}

/// Block `counter` of ChaCha with `rounds` rounds, key `key` and nonce 0.
fn chacha_block(key: &[u8; 32], counter: u64, rounds: usize) -> [u32; 16] {
    let mut s = [0u32; 16];
    // "expand 32-byte k"
    s[..4].copy_from_slice(&[0x6170_7865, 0x3320_646e, 0x7962_2d32, 0x6b20_6574]);
    for i in 0..8 {
        s[4 + i] = u32::from_le_bytes([key[4 * i], key[4 * i + 1], key[4 * i + 2], key[4 * i + 3]]);
    }
    s[12] = counter as u32;
    s[13] = (counter >> 32) as u32;
    let mut x = s;
    for _ in 0..rounds / 2 {
        quarter_round(&mut x, 0, 4, 8, 12);
        quarter_round(&mut x, 1, 5, 9, 13);
        quarter_round(&mut x, 2, 6, 10, 14);
        quarter_round(&mut x, 3, 7, 11, 15);
        quarter_round(&mut x, 0, 5, 10, 15);
        quarter_round(&mut x, 1, 6, 11, 12);
        quarter_round(&mut x, 2, 7, 8, 13);
        quarter_round(&mut x, 3, 4, 9, 14);
    }
    for (xi, si) in x.iter_mut().zip(s) {
        *xi = xi.wrapping_add(si);
    }
    x
}

/// The first 64-bit output of ChaCha12 with `key`: words 0 (low) and 1 (high) of block 0.
fn chacha12_first_u64(key: &[u8; 32]) -> u64 {
    let b = chacha_block(key, 0, 12);
    u64::from(b[0]) | (u64::from(b[1]) << 32)
}

/// The key of a draw: seed, run index, parameter index (little-endian u64s) and "mc-draws".
fn draw_key(seed: u64, index: u64, k: u64) -> [u8; 32] {
    let mut key = [0u8; 32];
    key[..8].copy_from_slice(&seed.to_le_bytes());
    key[8..16].copy_from_slice(&index.to_le_bytes());
    key[16..24].copy_from_slice(&k.to_le_bytes());
    key[24..].copy_from_slice(b"mc-draws");
    key
}

/// rand's uniform float on `[low, high)` from one 64-bit output: the top 52 bits as the
/// fraction of a number in `[0, 1)`, times `high − low`, plus `low` (for bounds where
/// `(high − low)(1 − 2⁻⁵²) + low < high` holds exactly, as for the ones used here).
fn uniform_from(w: u64, low: f64, high: f64) -> f64 {
    let unit = (w >> 12) as f64 / (1u64 << 52) as f64;
    unit * (high - low) + low
}

#[test]
fn the_reference_chacha_matches_rand_chacha_s_documented_value() {
    // rand_chacha's crate documentation: ChaCha12Rng::from_seed([0; 32]).next_u64().
    assert_eq!(chacha12_first_u64(&[0; 32]), 0x53f9_5507_6a9a_f49b);
}

#[test]
fn uniform_draws_are_the_chacha12_stream_of_seed_run_and_parameter() {
    let s = BatchSpec::from_toml_str(
        "run = \"solve\"\n[[sweep]]\npath = \"obstacles[0].angular_speed\"\nvalues = [0.5, 1.0]\n\
         [monte_carlo]\ncount = 25\nseed = 12345\n\
         [[monte_carlo.param]]\npath = \"obstacles[0].phase\"\ndist = \"uniform\"\nlow = -2.0\nhigh = 2.0\n\
         [[monte_carlo.param]]\npath = \"experiment.latency_s\"\ndist = \"uniform\"\nlow = 0.0\nhigh = 0.25\n",
        &scenarios(),
    )
    .unwrap();
    assert_eq!(s.run_count(), 50);
    for i in 0..50u64 {
        let j = s.job(i as usize);
        let phase = uniform_from(chacha12_first_u64(&draw_key(12345, i, 0)), -2.0, 2.0);
        let latency = uniform_from(chacha12_first_u64(&draw_key(12345, i, 1)), 0.0, 0.25);
        assert_eq!(j.draws["obstacles[0].phase"], phase, "run {i}");
        assert_eq!(j.draws["experiment.latency_s"], latency, "run {i}");
        // ... and they are the run's scenario.
        let sc = j.scenario.as_ref().unwrap();
        assert_eq!(sc.experiment.latency_s, latency);
    }
}

#[test]
fn normal_draws_over_runs_have_the_distribution_s_moments() {
    let s = BatchSpec::from_toml_str(
        "run = \"solve\"\n[monte_carlo]\ncount = 8000\nseed = 99\n\
         [[monte_carlo.param]]\npath = \"obstacles[0].phase\"\ndist = \"normal\"\nmean = 2.0\nstd = 0.5\n\
         [[monte_carlo.param]]\npath = \"experiment.apf_eta\"\ndist = \"uniform\"\nlow = 0.0\nhigh = 1.0\n",
        &scenarios(),
    )
    .unwrap();
    let n = s.run_count();
    let (mut zs, mut us) = (Vec::with_capacity(n), Vec::with_capacity(n));
    for i in 0..n {
        // The draws alone (run ids need them; the scenario is not built).
        let r = s.record(i, lab::batch::Outcome::failed("not run"));
        zs.push(r.draws["obstacles[0].phase"]);
        us.push(r.draws["experiment.apf_eta"]);
    }
    let nf = n as f64;
    let mean = zs.iter().sum::<f64>() / nf;
    let std = (zs.iter().map(|z| (z - mean).powi(2)).sum::<f64>() / nf).sqrt();
    let within = zs.iter().filter(|z| ((*z - 2.0) / 0.5).abs() < 1.0).count() as f64 / nf;
    // n = 8000: standard errors 0.5/√n = 0.0056 (mean), 0.5/√(2n) = 0.0040 (std),
    // √(0.6827 × 0.3173 / n) = 0.0052 (the fraction within 1σ, 0.6827 for a Gaussian).
    assert!((mean - 2.0).abs() < 0.025, "mean {mean}");
    assert!((std - 0.5).abs() < 0.02, "std {std}");
    assert!((within - 0.6827).abs() < 0.025, "within 1σ: {within}");
    // Uniform on [0, 1): mean 1/2 (standard error 0.0032), every draw inside.
    assert!(us.iter().all(|u| (0.0..1.0).contains(u)));
    let umean = us.iter().sum::<f64>() / nf;
    assert!((umean - 0.5).abs() < 0.015, "uniform mean {umean}");
    // The two parameters are drawn from different streams: not the same uniforms.
    let corr = zs
        .iter()
        .zip(&us)
        .map(|(z, u)| (z - mean) * (u - umean))
        .sum::<f64>()
        / nf
        / (std * (1.0f64 / 12.0).sqrt());
    assert!(corr.abs() < 0.05, "correlation {corr}");
}

#[test]
fn a_parameter_s_draws_do_not_depend_on_the_other_parameters() {
    let with = |extra: &str| {
        BatchSpec::from_toml_str(
            &format!(
                "run = \"solve\"\n[monte_carlo]\ncount = 20\nseed = 4\n\
                 [[monte_carlo.param]]\npath = \"obstacles[0].phase\"\ndist = \"uniform\"\nlow = 0.0\nhigh = 1.0\n{extra}"
            ),
            &scenarios(),
        )
        .unwrap()
    };
    let (one, two) = (
        with(""),
        with("[[monte_carlo.param]]\npath = \"experiment.apf_eta\"\ndist = \"normal\"\nmean = 1.0\nstd = 0.1\n"),
    );
    for i in 0..20 {
        assert_eq!(
            one.job(i).draws["obstacles[0].phase"],
            two.job(i).draws["obstacles[0].phase"],
            "run {i}"
        );
    }
    // Another seed, other draws.
    let other = BatchSpec::from_toml_str(
        "run = \"solve\"\n[monte_carlo]\ncount = 20\nseed = 5\n\
         [[monte_carlo.param]]\npath = \"obstacles[0].phase\"\ndist = \"uniform\"\nlow = 0.0\nhigh = 1.0\n",
        &scenarios(),
    )
    .unwrap();
    assert!((0..20).all(|i| other.job(i).draws != one.job(i).draws));
}

/// The `major.minor` of a package as `Cargo.lock` locks it for the generator's crate (sim).
fn locked_minor(lock: &str, name: &str) -> String {
    let packages: Vec<&str> = lock.split("[[package]]").collect();
    let field = |p: &str, key: &str| -> Option<String> {
        p.lines()
            .find_map(|l| l.strip_prefix(&format!("{key} = \"")))
            .map(|v| v.trim_end_matches('"').to_string())
    };
    // The generator's crate (sim, world::Rng) names the version when several are locked.
    let sim = packages
        .iter()
        .find(|p| field(p, "name").as_deref() == Some("sim"))
        .expect("sim in Cargo.lock");
    let dep = sim
        .lines()
        .map(|l| l.trim().trim_matches(|c| c == '"' || c == ','))
        .find(|l| *l == name || l.starts_with(&format!("{name} ")))
        .unwrap_or_else(|| panic!("sim does not depend on {name}"));
    let version = match dep.split_once(' ') {
        Some((_, v)) => v.to_string(),
        None => packages
            .iter()
            .find(|p| field(p, "name").as_deref() == Some(name))
            .and_then(|p| field(p, "version"))
            .unwrap_or_else(|| panic!("{name} not in Cargo.lock")),
    };
    let mut parts = version.split('.');
    format!("{}.{}", parts.next().unwrap(), parts.next().unwrap())
}

#[test]
fn the_recorded_generator_names_the_locked_versions() {
    let lock =
        std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../Cargo.lock"))
            .unwrap();
    for name in ["rand_chacha", "rand", "rand_distr"] {
        let want = format!("{name} {}", locked_minor(&lock, name));
        assert!(
            GENERATOR.contains(&format!("{want} ")) || GENERATOR.contains(&format!("{want})")),
            "GENERATOR does not name {want}: {GENERATOR}"
        );
    }
    assert!(GENERATOR.starts_with("ChaCha12"));
}

fn uavtraj(args: &[&str]) -> Output {
    Command::new(BIN).args(args).output().unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn the_generator_is_recorded_and_results_of_another_are_not_mixed_in() {
    let d = tmp("generator");
    let spec = d.join("g.batch.toml");
    std::fs::write(
        &spec,
        format!(
            "run = \"solve\"\nbase = \"{}\"\n[overrides]\n\"transcription.nodes\" = 8\n\
             \"solver.max_time_s\" = 60.0\n\
             [[sweep]]\npath = \"obstacles[0].phase\"\nvalues = [0.0, 1.0]\n",
            scenarios().join("lab.toml").display()
        ),
    )
    .unwrap();
    let s = |p: &Path| p.to_str().unwrap().to_string();
    let (a, b, m) = (d.join("a"), d.join("b"), d.join("m"));
    for (dir, shard) in [(&a, "1/2"), (&b, "2/2")] {
        let o = uavtraj(&["batch", &s(&spec), "--out", &s(dir), "--shard", shard]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        assert_eq!(json(&dir.join("batch.json"))["generator"], GENERATOR);
        assert_eq!(
            json(&dir.join("summary.json"))["meta"]["generator"],
            GENERATOR
        );
    }
    let o = uavtraj(&["batch", "merge", &s(&a), &s(&b), "--out", &s(&m)]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(json(&m.join("batch.json"))["generator"], GENERATOR);

    // A folder written before the generator was recorded (the one before ChaCha12).
    let meta_path = b.join("batch.json");
    let mut meta = json(&meta_path);
    meta.as_object_mut().unwrap().remove("generator");
    std::fs::write(&meta_path, serde_json::to_string_pretty(&meta).unwrap()).unwrap();
    let o = uavtraj(&[
        "batch",
        &s(&spec),
        "--out",
        &s(&b),
        "--shard",
        "2/2",
        "--resume",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("the generator before ChaCha12") && err.contains("do not mix"),
        "{err}"
    );
    let o = uavtraj(&["batch", "merge", &s(&a), &s(&b), "--out", &s(&d.join("m2"))]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("do not mix"), "{err}");
}

//! SIGINT on `uavtraj run` (issue 15, item 9): what was flown is written, marked interrupted,
//! and the exit code says so (130). Before, the process died and left nothing on disk.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

#[test]
fn sigint_writes_what_was_flown() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("interrupt");
    let _ = std::fs::remove_dir_all(&out);
    // 10 000 s of simulated flight at N = 6: far longer than the test waits.
    let child = Command::new(BIN)
        .args([
            "run",
            "--duration",
            "10000",
            "--nodes",
            "6",
            "--json",
            "--out",
        ])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // The handler is installed right after the output folder is made.
    let begun = Instant::now();
    while !out.exists() {
        assert!(
            begun.elapsed() < Duration::from_secs(60),
            "no output folder"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(1500));
    let kill = Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(130), "{stderr}");
    assert!(stderr.contains("interrupted at t ="), "{stderr}");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["interrupted"], true);
    let flown = summary["sim_time_s"].as_f64().unwrap();
    assert!(flown > 0.0 && flown < 10000.0, "{flown}");
    // One CSV row per control step flown (60 Hz), plus the header.
    let rows = std::fs::read_to_string(out.join("trajectory.csv"))
        .unwrap()
        .lines()
        .count()
        - 1;
    let expected = (flown * 60.0).round() as usize;
    assert!(rows.abs_diff(expected) <= 1, "{rows} rows for {flown} s");
}

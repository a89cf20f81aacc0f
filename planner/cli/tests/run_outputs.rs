//! `uavtraj run` writes one `solves.csv` row per optimizer slot, beside `trajectory.csv`; with
//! `--summary-only` it writes the summary alone and says so.

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

#[test]
fn solves_csv_has_one_row_per_slot_with_the_fixed_latency() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-outputs");
    let _ = std::fs::remove_dir_all(&out);
    // 3 s of the lab at N = 6 with the lab's fixed latency of 0.1 s.
    let o = Command::new(BIN)
        .args(["run", "--duration", "3", "--nodes", "6", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let text = std::fs::read_to_string(out.join("solves.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(header.len(), 16, "{header:?}");
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines.map(|l| l.split(',').collect()).collect();
    assert_eq!(rows.len() as u64, summary["solves"].as_u64().unwrap());
    // The first plan is made before take-off (t = 0, no latency); then a slot starts at the first
    // control step (1/60 s) and every 0.1 s after, each available 0.1 s after it started, while
    // t < 3: 1 + 30 slots.
    assert_eq!(rows.len(), 31);
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r.len(), header.len(), "{r:?}");
        let started: f64 = r[col("started_at")].parse().unwrap();
        let available: f64 = r[col("available_at")].parse().unwrap();
        let (start, latency) = if k == 0 {
            (0.0, 0.0)
        } else {
            (1.0 / 60.0 + 0.1 * (k - 1) as f64, 0.1)
        };
        assert!((started - start).abs() < 2e-4, "row {k}: {r:?}");
        assert!(
            (available - started - latency).abs() < 2e-4,
            "row {k}: {r:?}"
        );
    }
    // The lab's circling drone never manoeuvres: no manoeuvre margin, none given up.
    assert!(rows
        .iter()
        .all(|r| r[col("soft_margins_given_up")] == "false"));
    assert_eq!(summary["manoeuvre_margin_m"].as_f64(), Some(0.0));
    let converged = rows
        .iter()
        .filter(|r| r[col("converged")] == "true")
        .count();
    let failed = summary["solve_failures"].as_u64().unwrap() as usize;
    let dropped = summary["solves_dropped"].as_u64().unwrap() as usize;
    assert_eq!(converged + failed, rows.len() - dropped);
}

#[test]
fn summary_only_writes_and_names_the_summary_alone() {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("run-summary-only");
    let _ = std::fs::remove_dir_all(&out);
    let o = Command::new(BIN)
        .args([
            "run",
            "--duration",
            "0.5",
            "--nodes",
            "6",
            "--summary-only",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    let mut written: Vec<String> = std::fs::read_dir(&out)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    written.sort();
    assert_eq!(written, ["summary.json"]);
    let line = stdout.lines().find(|l| l.contains("wrote")).unwrap();
    assert!(line.contains("summary.json"), "{line}");
    assert!(!line.contains("trajectory.csv"), "{line}");
}

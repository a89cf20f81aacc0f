//! `uavtraj run --paper` with a flag beside it: the flag wins over the paper's choice (it was
//! silently ignored, so `--paper --no-apf` flew with the APF on).

use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_uavtraj");

fn summary(args: &[&str]) -> serde_json::Value {
    let out = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("paper-flags");
    let o = Command::new(BIN)
        .args([
            "run",
            "--duration",
            "0.5",
            "--summary-only",
            "--json",
            "--nodes",
            "6",
        ])
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        o.status.code().is_some_and(|c| c == 0 || c == 1),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_slice(&o.stdout).unwrap()
}

#[test]
fn flags_beside_paper_win() {
    let paper = summary(&["--paper"]);
    assert_eq!(paper["apf"], true);
    assert_eq!(paper["safety_filter"], false);
    assert_eq!(summary(&[])["safety_filter"], true);
    assert_eq!(summary(&["--no-safety-filter"])["safety_filter"], false);
    assert_eq!(paper["predictor"], "static");
    assert_eq!(paper["u_opt"], "initial");
    let s = summary(&[
        "--paper",
        "--no-apf",
        "--predictor",
        "turn-rate",
        "--u-opt",
        "adopted",
    ]);
    assert_eq!(s["apf"], false);
    assert_eq!(s["predictor"], "turn-rate");
    assert_eq!(s["u_opt"], "adopted");
    assert_eq!(s["constraint_variant"], "paper");
    assert_eq!(s["cost"], "time");
}

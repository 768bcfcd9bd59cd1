//! `replay`: a recorded episode comes out of every step function bit for bit, and a log
//! that does not is named.

use crate::cli::{episode_into, it2track, scratch_dir, stdout_json};
use it2track_services::log::{read_binary, write_log, BINARY_FILE};
use std::path::Path;

fn replay(dir: &Path) -> std::process::Output {
    it2track(&["replay", dir.to_str().unwrap(), "--json"])
}

#[test]
fn sim_and_pipeline_logs_are_reproduced_bit_for_bit() {
    let dir = scratch_dir("replay");
    for (command, config) in [
        ("sim", "paper/star-robust"),
        ("run", "paper/infinity-robust"),
    ] {
        let out = dir.join(command);
        episode_into(command, config, &out);
        let json = stdout_json(&replay(&out));
        assert_eq!(json["reproduced"], true, "{json}");
        for service in ["reference", "plant", "disturbance", "controller", "logger"] {
            assert!(
                json["services"][service]["checked"].as_u64().unwrap() > 0,
                "{service}"
            );
        }
        let (header, rows) = read_binary(&out.join(BINARY_FILE)).unwrap();
        assert_eq!(json["ticks"], rows.len());
        assert_eq!(header.scenario, config.trim_start_matches("paper/"));
        // The binary log holds exactly what the CSV holds.
        let csv = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
        assert_eq!(csv.lines().count(), rows.len() + 1);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_changed_or_broken_log_is_named() {
    let dir = scratch_dir("replay-bad");
    let out = dir.join("sim");
    assert!(it2track(&[
        "sim",
        "--config",
        "paper/star",
        "--no-plots",
        "--out",
        out.to_str().unwrap()
    ])
    .status
    .success());
    let path = out.join(BINARY_FILE);
    let (header, rows) = read_binary(&path).unwrap();

    // One command changed in its last bit: the controller's check fails at that tick.
    let mut records: Vec<_> = rows.iter().map(|r| r.record()).collect();
    let c = &mut records[42].controller.command.right;
    *c = f64::from_bits(c.to_bits() ^ 1);
    let tampered = dir.join("tampered");
    write_log(&tampered, &header, &records).unwrap();
    let output = replay(&tampered);
    assert!(!output.status.success());
    let json: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(json["reproduced"], false);
    assert_eq!(json["services"]["controller"]["mismatches"], 1);
    assert!(json["services"]["controller"]["first"]
        .as_str()
        .unwrap()
        .starts_with("tick 42:"));
    assert!(String::from_utf8_lossy(&output.stderr).contains("not reproduced"));

    // A crash mid-record loses that record only.
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 5]).unwrap();
    let json = stdout_json(&replay(&out));
    assert_eq!(json["ticks"], rows.len() - 1);
    assert_eq!(json["reproduced"], true);

    // Not a log at all.
    std::fs::write(&path, b"hello").unwrap();
    let output = replay(&out);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("not an it2track binary log"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

//! `replay`: a recorded episode comes out of every step function bit for bit, and a log
//! that does not is named.

use crate::cli::{episode_into, it2track, scratch_dir, stdout_json};
use it2track_services::record::{read_binary, write_log, BINARY_FILE};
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
        ("run", "estimator/star-robust-noisy"),
    ] {
        let out = dir.join(command);
        episode_into(command, config, &out);
        let json = stdout_json(&replay(&out));
        assert_eq!(json["reproduced"], true, "{json}");
        // The estimator's poses are not logged: its replay feeds the controller's.
        let estimating = config.starts_with("estimator/");
        assert_eq!(json["services"]["estimator"]["checked"] == 0, estimating);
        assert_eq!(json["services"]["estimator"].is_null(), !estimating);
        for service in ["reference", "plant", "disturbance", "controller", "logger"] {
            assert!(
                json["services"][service]["checked"].as_u64().unwrap() > 0,
                "{service}"
            );
        }
        let log = read_binary(&out.join(BINARY_FILE)).unwrap();
        let (header, rows) = (log.header, log.records);
        assert_eq!(json["ticks"], rows.len());
        assert_eq!(json["complete"], true);
        assert_eq!(log.end.map(|e| e.ticks), Some(rows.len() as u64));
        assert_eq!(Some(header.scenario.as_str()), config.split('/').nth(1));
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
    let log = read_binary(&path).unwrap();
    let (header, rows, end) = (log.header, log.records, log.end.unwrap());

    // One command changed in its last bit: the controller's check fails at that tick.
    let mut records = rows.clone();
    let c = &mut records[42].controller.command.right;
    *c = f64::from_bits(c.to_bits() ^ 1);
    let tampered = dir.join("tampered");
    write_log(&tampered, &header, &records, end).unwrap();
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

    // A controller that saw another error than its measured pose gives is caught too.
    let mut records = rows.clone();
    records[10].controller.error.y += 1e-3;
    let seen = dir.join("seen");
    write_log(&seen, &header, &records, end).unwrap();
    let json: serde_json::Value = serde_json::from_slice(&replay(&seen).stdout).unwrap();
    assert_eq!(json["services"]["controller"]["mismatches"], 1);

    // A log cut short (a crash, half a file): incomplete, refused unless --prefix is given.
    let bytes = std::fs::read(&path).unwrap();
    for (cut, ticks_kept) in [
        (bytes.len() - 2, rows.len()),
        (bytes.len() / 2, rows.len() / 2),
        (100, 0),
    ] {
        std::fs::write(&path, &bytes[..cut]).unwrap();
        let output = replay(&out);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "cut at {cut}");
        assert!(
            stderr.contains("incomplete:") && stderr.contains("--prefix"),
            "{stderr}"
        );
        let output = it2track(&["replay", out.to_str().unwrap(), "--json", "--prefix"]);
        let json = stdout_json(&output);
        assert_eq!(json["complete"], false);
        assert_eq!(json["reproduced"], true);
        let ticks = json["ticks"].as_u64().unwrap() as usize;
        assert!(
            ticks.abs_diff(ticks_kept) <= 2,
            "cut at {cut}: {ticks} ticks"
        );
    }

    // Not a log at all, and garbage after a valid start.
    for garbage in [&b"hello"[..], &[0xff; 64][..]] {
        std::fs::write(&path, garbage).unwrap();
        let output = replay(&out);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success());
        assert!(stderr.contains("not an it2track binary log"), "{stderr}");
        assert!(
            !stderr.contains("panicked") && !stderr.contains("Utf8"),
            "{stderr}"
        );
    }
    // The end entry of 600 ticks takes 6 bytes (variant, varint 600, 0 lost, not diverged);
    // an unknown variant in its place is damage, not a cut.
    let mut damaged = bytes.clone();
    let end_at = damaged.len() - 6;
    damaged[end_at] = 7;
    std::fs::write(&path, &damaged).unwrap();
    let stderr = String::from_utf8_lossy(&replay(&out).stderr).to_string();
    assert!(stderr.contains("the file is damaged"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn open_loop_drives_the_plant_with_a_logs_commands_to_its_poses_bit_for_bit() {
    let dir = scratch_dir("open-loop");
    for config in ["paper/star-robust", "dynamic/infinity"] {
        let out = dir.join(config.replace('/', "-"));
        episode_into("sim", config, &out);
        let ticks = out.join("ticks.csv");
        let poses = out.join("poses.csv");
        let json = stdout_json(&it2track(&[
            "open-loop",
            "--config",
            config,
            "--commands",
            ticks.to_str().unwrap(),
            "--compare",
            ticks.to_str().unwrap(),
            "--out",
            poses.to_str().unwrap(),
            "--json",
        ]));
        let logged = std::fs::read_to_string(&ticks).unwrap().lines().count() - 1;
        assert_eq!(json["commands"], logged, "{json}");
        assert_eq!(json["compared"]["ticks"], logged, "{json}");
        assert_eq!(json["compared"]["position_rms_m"], 0.0, "{config}: {json}");
        assert_eq!(json["compared"]["final_heading_error_rad"], 0.0);
        let written = std::fs::read_to_string(&poses).unwrap();
        assert_eq!(written.lines().next(), Some("tick,x,y,theta"));
        assert_eq!(written.lines().count(), logged + 2);
    }
    for (text, problem) in [
        (
            "right,left\n0.1,0.2\n0.1,nan\n",
            "row 2, left: \"nan\" is not a finite number",
        ),
        (
            "right,left\n0.1,abc\n",
            "row 1, left: \"abc\" is not a finite number",
        ),
        (
            "speed_r,speed_l\n0.1,0.2\n",
            "the header must have the columns right,left or applied_right,applied_left",
        ),
    ] {
        let commands = dir.join("commands.csv");
        std::fs::write(&commands, text).unwrap();
        let output = it2track(&[
            "open-loop",
            "--config",
            "paper/star",
            "--commands",
            commands.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success());
        assert!(stderr.contains(problem), "{stderr}");
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

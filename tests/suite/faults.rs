//! Supervision and process faults, end to end: every service killed at a random tick in
//! both clock modes, a stopped service found by its deadline, restart budgets, and
//! `it2track fault` against a running pipeline.

use crate::cli::{it2track, run_json, scratch_dir, sim_json, stdout_json};
use crate::wait::{assert_near_deadline, until};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

const SERVICES: [&str; 5] = ["reference", "plant", "disturbance", "controller", "logger"];
/// The services that rejoin a paced episode after a restart.
const REJOINABLE: [&str; 3] = ["reference", "disturbance", "controller"];

/// The star scenario with `extra` TOML appended, written into `dir`.
fn scenario(dir: &Path, name: &str, extra: &str) -> String {
    let base = include_str!("../../configs/paper/star.toml");
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("{base}\n{extra}\n")).unwrap();
    path.display().to_string()
}

fn kill_at(service: &str, tick: u64) -> String {
    format!("[[faults]]\nservice = \"{service}\"\naction = \"kill\"\ntick = {tick}\n")
}

/// Ticks of a tick log CSV, in order.
pub fn logged_ticks(csv: &Path) -> Vec<u64> {
    let text = std::fs::read_to_string(csv).unwrap_or_else(|e| panic!("{}: {e}", csv.display()));
    text.lines()
        .skip(1)
        .map(|l| l.split(',').next().unwrap().parse().unwrap())
        .collect()
}

/// The run's orchestrator pid, from the iceoryx2 prefix `it2t<pid>_` in its config.
pub fn orchestrator_pid(run_dir: &Path) -> u32 {
    let config = std::fs::read_to_string(run_dir.join("iceoryx2.toml")).unwrap();
    let start = config.find("it2t").unwrap() + 4;
    let digits: String = config[start..]
        .chars()
        .take_while(char::is_ascii_digit)
        .collect();
    digits.parse().unwrap()
}

/// No process started by that orchestrator and no shared-memory file of its run is left.
pub fn assert_nothing_left(orchestrator: u32) {
    let marker = format!("IT2TRACK_ORCHESTRATOR_PID={orchestrator}");
    for entry in std::fs::read_dir("/proc").unwrap().flatten() {
        if let Ok(environ) = std::fs::read(entry.path().join("environ")) {
            let holds = environ.split(|b| *b == 0).any(|v| v == marker.as_bytes());
            assert!(!holds, "process {:?} of the run is left", entry.file_name());
        }
    }
    let prefix = format!("it2t{orchestrator}_");
    for entry in std::fs::read_dir("/dev/shm").unwrap().flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        assert!(!name.starts_with(&prefix), "/dev/shm/{name} is left");
    }
}

fn service<'a>(run: &'a Value, name: &str) -> &'a Value {
    run["supervision"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("{name} missing from {run}"))
}

#[test]
fn every_service_killed_at_a_random_tick_is_restarted_in_both_clock_modes() {
    let dir = scratch_dir("faults-kill");
    let nominal = sim_json(&dir, "paper/star", None);
    let mut rng = ChaCha8Rng::seed_from_u64(2026);
    for (mode, clock) in [("lockstep", &[][..]), ("paced", &["--tick-ms", "2"][..])] {
        for name in SERVICES {
            let tick: u64 = rng.random_range(1..550);
            let config = scenario(&dir, &format!("{mode}-{name}"), &kill_at(name, tick));
            let out = dir.join(format!("{mode}-{name}"));
            let run = run_json(&config, &out, clock);
            let what = format!("{mode}, {name} killed at tick {tick}");
            assert_eq!(run["completed"], true, "{what}");
            for other in SERVICES {
                let expected = u64::from(other == name);
                assert_eq!(
                    service(&run, other)["restarts"],
                    expected,
                    "{what}: {other}"
                );
            }
            let faults = run["supervision"]["faults"].as_array().unwrap();
            assert_eq!(faults.len(), 1, "{what}: {faults:?}");
            let fault = &faults[0];
            assert_eq!(fault["service"], name);
            assert_eq!(fault["tick"], tick, "{what}");
            assert!(
                fault["cause"].as_str().unwrap().contains("SIGKILL"),
                "{what}"
            );
            assert!(fault["detect_s"].as_f64().unwrap() >= 0.0, "{what}");
            let logged = logged_ticks(&out.join("ticks.csv"));
            if mode == "paced" && REJOINABLE.contains(&name) {
                // The episode goes on; the ticks until the replacement joins are lost, listed
                // in gaps.csv, and the plant's watchdog stops the robot meanwhile.
                let lost = fault["ticks_lost"].as_u64().unwrap();
                assert!(lost >= 1, "{what}");
                assert_eq!(run["lost_ticks"], lost, "{what}");
                let action = fault["action"].as_str().unwrap();
                assert!(
                    action.contains("rejoined the episode at tick"),
                    "{what}: {action}"
                );
                let gaps = std::fs::read_to_string(out.join("gaps.csv")).unwrap();
                let gap_ticks: Vec<u64> = gaps
                    .lines()
                    .skip(1)
                    .map(|l| l.split(',').next().unwrap().parse().unwrap())
                    .collect();
                assert_eq!(gap_ticks, (tick..tick + lost).collect::<Vec<_>>(), "{what}");
                let expected: Vec<u64> = (0..600).filter(|t| !gap_ticks.contains(t)).collect();
                assert_eq!(logged, expected, "{what}: every other tick is logged");
                let poses: Vec<&str> = gaps
                    .lines()
                    .skip(1)
                    .map(|l| l.split_once(',').unwrap().1.split_once(',').unwrap().1)
                    .collect();
                // Three periods on the held command, then standing still. (A pose the logger's
                // full buffer overwrote while nothing completed is listed empty.)
                // A fast replacement leaves no stopped ticks to look at.
                let still: Vec<&&str> = poses.iter().skip(3).filter(|p| **p != ",,").collect();
                if lost > 4 {
                    assert!(!still.is_empty(), "{what}: no pose while stopped; {}", gaps);
                }
                for pose in &still {
                    assert_eq!(pose, &still[0], "{what}: the wheels are stopped");
                }
            } else {
                // The episode ran again from tick 0 and equals an undisturbed one.
                assert_eq!(run["mse"], nominal["mse"], "{what}");
                assert_eq!(fault["ticks_lost"], tick, "{what}");
                let attempt = logged_ticks(Path::new(fault["attempt_log"].as_str().unwrap()));
                assert_eq!(attempt, (0..tick).collect::<Vec<_>>(), "{what}");
                assert_eq!(logged, (0..600).collect::<Vec<_>>(), "{what}");
            }
            assert_nothing_left(orchestrator_pid(&out));
        }
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// The optional sixth service under the same policy: in lockstep the episode runs again and
/// equals an undisturbed one; paced, a replacement rejoins, and the ticks without an estimate
/// are lost (the plant's watchdog holds the robot meanwhile).
#[test]
fn a_killed_estimator_is_restarted_in_both_clock_modes() {
    let dir = scratch_dir("faults-estimator");
    let estimating = "[estimator]\nmeasurement_noise_std = [0.005, 0.005, 0.005]\n";
    let nominal_config = scenario(&dir, "nominal", estimating);
    let nominal = sim_json(&dir, &nominal_config, None);
    for (mode, clock) in [("lockstep", &[][..]), ("paced", &["--tick-ms", "2"][..])] {
        let kill = format!("{estimating}{}", kill_at("estimator", 100));
        let config = scenario(&dir, mode, &kill);
        let out = dir.join(mode);
        let run = run_json(&config, &out, clock);
        assert_eq!(run["completed"], true, "{mode}");
        for other in [
            "reference",
            "plant",
            "disturbance",
            "estimator",
            "controller",
            "logger",
        ] {
            let expected = u64::from(other == "estimator");
            assert_eq!(
                service(&run, other)["restarts"],
                expected,
                "{mode}: {other}"
            );
        }
        let fault = &run["supervision"]["faults"][0];
        assert_eq!(fault["service"], "estimator", "{mode}");
        let action = fault["action"].as_str().unwrap();
        if mode == "paced" {
            assert!(action.contains("rejoined the episode at tick"), "{action}");
            let lost = fault["ticks_lost"].as_u64().unwrap();
            assert!(lost >= 1, "{mode}");
            assert_eq!(run["lost_ticks"], lost, "{mode}");
        } else {
            assert!(
                action.contains("the episode runs again from tick 0"),
                "{action}"
            );
            assert_eq!(run["mse"], nominal["mse"], "{mode}");
            assert_eq!(fault["ticks_lost"], 100, "{mode}");
        }
        assert_nothing_left(orchestrator_pid(&out));
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_stopped_service_is_found_by_its_deadline_and_replaced() {
    let dir = scratch_dir("faults-stop");
    let config = scenario(
        &dir,
        "stop",
        "[services.controller]\ndeadline_ms = 300\n\n[[faults]]\nservice = \"controller\"\naction = \"stop\"\ntick = 100\n",
    );
    let out = dir.join("run");
    let run = run_json(&config, &out, &[]);
    assert_eq!(run["completed"], true);
    let fault = &run["supervision"]["faults"][0];
    assert!(
        fault["cause"].as_str().unwrap().starts_with("hung"),
        "{fault}"
    );
    assert_eq!(fault["injected"], "stop");
    // The deadline runs from the last heartbeat, at most one interval (0.1 s) before the stop.
    assert_near_deadline(
        "the hung controller's detection",
        fault["detect_s"].as_f64().unwrap(),
        Duration::from_millis(300),
        Duration::from_millis(100),
    );
    assert_eq!(service(&run, "controller")["restarts"], 1);
    assert_nothing_left(orchestrator_pid(&out));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_service_out_of_restarts_stops_the_run_or_ends_it_when_not_required() {
    let dir = scratch_dir("faults-budget");
    let cases = [
        (
            "never",
            format!(
                "[services.controller]\nrestart = \"never\"\n\n{}",
                kill_at("controller", 50)
            ),
            "its restart policy is never",
        ),
        (
            "budget",
            format!(
                "[services.plant]\nmax_restarts = 1\n\n{}\n{}",
                kill_at("plant", 50),
                kill_at("plant", 120)
            ),
            "it used its 1 restarts within 60 s",
        ),
    ];
    for (name, extra, reason) in cases {
        let config = scenario(&dir, name, &extra);
        let out = dir.join(name);
        let run = it2track(&[
            "run",
            "--config",
            &config,
            "--no-plots",
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success(), "{name}");
        assert!(stderr.contains(reason), "{name}: {stderr}");
        assert!(stderr.contains("exited (signal: 9 (SIGKILL))"), "{stderr}");
        assert_nothing_left(orchestrator_pid(&out));
    }
    let config = scenario(
        &dir,
        "optional",
        &format!(
            "[services.logger]\nrestart = \"never\"\nrequired = false\n\n{}",
            kill_at("logger", 30)
        ),
    );
    let out = dir.join("optional");
    let run = run_json(&config, &out, &[]);
    assert_eq!(run["completed"], false);
    let action = run["supervision"]["faults"][0]["action"].as_str().unwrap();
    assert!(action.starts_with("failed for good"), "{action}");
    assert_nothing_left(orchestrator_pid(&out));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_fault_command_kills_a_service_of_a_running_pipeline() {
    let dir = scratch_dir("faults-cli");
    let out = dir.join("run");
    let child = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["run", "--config", "paper/star", "--tick-ms", "10", "--json"])
        .args(["--no-plots", "--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let run_pid = child.id().to_string();
    // A service of the run, by name, in `it2track ps`.
    let row = |name: &str| -> Option<Value> {
        let ps = stdout_json(&it2track(&["ps", "--json"]));
        ps["services"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["run"].as_u64() == Some(child.id().into()) && r["name"] == name)
            .cloned()
    };
    until("the run past tick 20", || {
        row("controller").filter(|r| r["tick"].as_u64().unwrap_or(0) > 20)
    });
    let bad = it2track(&["fault", "kill", "planet", "--run", &run_pid]);
    assert!(String::from_utf8_lossy(&bad.stderr).contains("no service \"planet\""));
    let kill = it2track(&["fault", "kill", "controller", "--run", &run_pid]);
    assert!(
        kill.status.success(),
        "{}",
        String::from_utf8_lossy(&kill.stderr)
    );
    // A plain SIGKILL from outside, once the controller is back.
    until("the controller restarted and running", || {
        row("controller")
            .filter(|r| r["restarts"] == 1 && r["state"] == "running" && r["fault"].is_null())
    });
    let disturbance = row("disturbance").unwrap()["pid"].to_string();
    assert!(Command::new("kill")
        .args(["-KILL", &disturbance])
        .status()
        .unwrap()
        .success());
    let run: Value = serde_json::from_slice(&child.wait_with_output().unwrap().stdout).unwrap();
    assert_eq!(run["completed"], true);
    assert_eq!(service(&run, "controller")["restarts"], 1);
    // `it2track fault` notes what it sends, so the fault is known and timed.
    let fault = &run["supervision"]["faults"][0];
    assert_eq!(fault["injected"], "kill", "{fault}");
    assert_eq!(fault["injected_by"], "it2track fault", "{fault}");
    assert_near_deadline(
        "the killed controller's detection",
        fault["detect_s"].as_f64().unwrap(),
        Duration::ZERO,
        Duration::ZERO,
    );
    // A signal's kind shows in the exit status; when it was sent does not.
    let signalled = &run["supervision"]["faults"][1];
    assert_eq!(signalled["service"], "disturbance", "{signalled}");
    assert_eq!(signalled["injected"], "kill", "{signalled}");
    assert_eq!(signalled["injected_by"], "signal", "{signalled}");
    assert_eq!(signalled["detect_s"], Value::Null, "{signalled}");
    let lost = it2track(&["fault", "kill", "controller", "--run", &run_pid]);
    assert!(String::from_utf8_lossy(&lost.stderr).contains("no running pipeline"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_soak_benchmark_recovers_every_cycle_and_leaves_nothing() {
    let json = stdout_json(&it2track(&["bench", "--soak", "10"]));
    let soak = &json["soak"];
    assert_eq!(soak["recovered"], 10, "{soak}");
    assert_eq!(soak["ticks_missing_from_logs"], 0);
    assert_eq!(soak["ticks_rerun"], 10 * 30);
    assert_eq!(soak["leftover_processes"], 0);
    assert_eq!(soak["leftover_shm_files"], 0);
    for s in soak["restarts"].as_array().unwrap() {
        assert_eq!(s["restarts"], 2, "{s}");
    }
}

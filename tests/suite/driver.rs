//! A plant driver in another language (examples/python/plant_driver.py, written from
//! docs/interfaces.md alone) replaces the Rust plant, started by the orchestrator or
//! connecting on its own as hardware does.

use crate::cli::{it2track, scratch_dir, stdout_json};
use crate::wait::{assert_near_deadline, until, until_true, PATIENCE};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn driver() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/python/plant_driver.py")
        .canonicalize()
        .unwrap()
}

/// The star robustness scenario with `services` appended.
fn scenario(dir: &Path, services: &str) -> String {
    let path = dir.join("star-robust.toml");
    let base = include_str!("../../configs/paper/star-robust.toml");
    std::fs::write(&path, format!("{base}\n{services}\n")).unwrap();
    path.display().to_string()
}

fn sim_mse() -> Value {
    let dir = scratch_dir("driver-sim");
    let sim = stdout_json(&it2track(&[
        "sim",
        "--config",
        "paper/star-robust",
        "--json",
        "--no-plots",
        "--out",
        dir.to_str().unwrap(),
    ]));
    std::fs::remove_dir_all(dir).unwrap();
    sim["mse"].clone()
}

fn assert_same_mse(run: &Value, sim: &Value) {
    for axis in ["x", "y", "theta", "path"] {
        let (a, b) = (run[axis].as_f64().unwrap(), sim[axis].as_f64().unwrap());
        assert!(
            (a - b).abs() <= 1e-12,
            "{axis}: python plant {a}, rust plant {b}"
        );
    }
}

/// Wheel commands the plant must refuse or miss: NaN, repeated, and skipped.
pub const WHEEL_FAULTS: &str = r#"
[[disturbance.data_faults]]
signal = "wheels"
kind = "nan"
from_tick = 100
ticks = 2

[[disturbance.data_faults]]
signal = "wheels"
kind = "stuck"
from_tick = 200
ticks = 2

[[disturbance.data_faults]]
signal = "wheels"
kind = "drop"
from_tick = 300
ticks = 3
"#;

/// A service's (refused, missing) counts in a run's or sim's JSON.
pub fn counts(json: &Value, service: &str) -> (u64, u64) {
    let services = json
        .get("supervision")
        .map_or(&json["services"], |s| &s["services"]);
    let s = services
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == service)
        .unwrap();
    (
        s["rejected"].as_u64().unwrap(),
        s["missing"].as_u64().unwrap(),
    )
}

#[test]
fn the_python_plant_gives_the_rust_plants_mse_in_a_paced_run() {
    let dir = scratch_dir("driver");
    let config = scenario(
        &dir,
        &format!(
            "[services.plant]\ncommand = [{:?}, {:?}]",
            crate::cli::python(),
            driver()
        ),
    );
    let out = dir.join("run");
    let run = crate::cli::run_json(&config, &out, &["--tick-ms", "5"]);
    assert_eq!(run["clock"]["mode"], "realtime");
    assert_same_mse(&run["mse"], &sim_mse());
    // Its heartbeats carry its pid.
    let plant = &run["supervision"]["services"][1];
    assert_eq!(plant["name"], "plant");
    assert!(plant["heartbeat_time_s"].is_f64(), "{plant}");
    assert!(plant["pid"].as_u64().unwrap() > 0, "{plant}");
    let replay = stdout_json(&it2track(&["replay", out.to_str().unwrap(), "--json"]));
    assert_eq!(replay["services"]["plant"]["mismatches"], 0, "{replay}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_python_plant_refuses_and_counts_bad_commands_as_the_rust_plant_does() {
    let dir = scratch_dir("driver-faults");
    let rust = scenario(&dir, WHEEL_FAULTS);
    let sim = crate::cli::sim_json(&dir, &rust, None);
    let python = dir.join("python.toml");
    std::fs::write(
        &python,
        format!(
            "{}\n[services.plant]\ncommand = [{:?}, {:?}]\n",
            std::fs::read_to_string(&rust).unwrap(),
            crate::cli::python(),
            driver()
        ),
    )
    .unwrap();
    let run = crate::cli::run_json(
        python.to_str().unwrap(),
        &dir.join("run"),
        &["--tick-ms", "5"],
    );
    assert_same_mse(&run["mse"], &sim["mse"]);
    assert_eq!(run["lost_ticks"], sim["lost_ticks"]);
    // NaN x2 and stuck x2 (repeats) refused; the stuck and dropped ticks' commands missing.
    assert_eq!(counts(&sim, "plant"), (4, 5));
    assert_eq!(counts(&run, "plant"), counts(&sim, "plant"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_external_plant_is_waited_for_and_the_clock_is_paced() {
    let dir = scratch_dir("driver-external");
    let (orchestrator, mut plant, _) = start_external(&dir, "5");
    let output = orchestrator.wait_with_output().unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert!(
        String::from_utf8_lossy(&output.stderr).contains("waiting for external service(s) plant")
    );
    let run: Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(
        run["clock"]["mode"], "realtime",
        "an external service forces a paced clock"
    );
    assert_same_mse(&run["mse"], &sim_mse());
    assert!(
        plant.wait().unwrap().success(),
        "the driver leaves on the shutdown tick"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// Waits for the run's iceoryx2 config, which an external driver loads.
fn iceoryx2_config_of(out: &Path) -> PathBuf {
    let iox = out.join("iceoryx2.toml");
    until_true("the run's iceoryx2 config", || iox.exists());
    iox
}

/// Starts a run paced at `tick_ms` with an external plant, and the Python driver on its own
/// (hardware is not a child of the orchestrator); returns both and the run directory.
fn start_external(dir: &Path, tick_ms: &str) -> (Child, Child, PathBuf) {
    let config = scenario(dir, "[services.plant]\nexternal = true");
    let out = dir.join("run");
    let orchestrator = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["run", "--config", &config, "--tick-ms", tick_ms, "--json"])
        .args(["--no-plots", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let iox = iceoryx2_config_of(&out);
    let plant = Command::new(crate::cli::python())
        .arg(driver())
        .env("IT2TRACK_SERVICE", "plant")
        .env("IT2TRACK_IOX_CONFIG", &iox)
        .env("IT2TRACK_RUN_DIR", &out)
        .spawn()
        .unwrap();
    (orchestrator, plant, out)
}

#[test]
fn an_external_plant_that_dies_stops_the_run_naming_it() {
    let dir = scratch_dir("driver-external-dies");
    let (orchestrator, mut plant, out) = start_external(&dir, "5");
    // Let the run get going, then pull the plug on the "hardware".
    wait_for_ticks(&out, 50);
    plant.kill().unwrap();
    plant.wait().unwrap();
    let output = orchestrator.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains("service plant (external) left: its node is dead"),
        "{stderr}"
    );
    assert!(stderr.contains("cannot restart it"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// Waits until the run has logged `ticks` ticks.
pub fn wait_for_ticks(out: &Path, ticks: usize) {
    let log = out.join("ticks.csv");
    until_true(&format!("{ticks} lines in {}", log.display()), || {
        std::fs::read_to_string(&log).map_or(0, |t| t.lines().count()) >= ticks
    });
}

#[test]
fn a_stopped_external_plant_is_found_by_its_heartbeats_and_comes_back() {
    let dir = scratch_dir("driver-external-stopped");
    // 10 ms ticks, paced. Resumed, the plant's data can end the episode within milliseconds,
    // before its next heartbeat: the orchestrator waits for that up to its deadline.
    let (orchestrator, mut plant, out) = start_external(&dir, "10");
    wait_for_ticks(&out, 50);
    let pid = orchestrator.id().to_string();
    let listed = stdout_json(&it2track(&["ps", "--json"]));
    let row = listed["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|r| r["run"] == orchestrator.id() && r["name"] == "plant")
        .cloned()
        .unwrap_or_else(|| panic!("ps lists no plant of run {pid}: {listed}"));
    assert_eq!(row["pid"], plant.id(), "{row}");
    let fault = |action: &str| {
        let output = it2track(&["fault", action, "plant", "--run", &pid]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
    };
    fault("stop");
    // Resumed once the orchestrator has found it hung and the clock has gone on past what
    // its tick input holds: those ticks are lost.
    let held = it2track_iceoryx2::SUBSCRIBER_BUFFER as u64;
    until("the stopped plant found hung, the clock gone on", || {
        let ps = stdout_json(&it2track(&["ps", "--json"]));
        ps["services"].as_array().unwrap().iter().find_map(|r| {
            let ours = r["run"] == orchestrator.id() && r["name"] == "plant";
            let hung = r["fault"]
                .as_str()
                .is_some_and(|f| f.contains("no heartbeat"));
            let on = r["clock_tick"].as_u64().unwrap_or(0) > r["tick"].as_u64()? + 2 * held;
            (ours && hung && on).then_some(())
        })
    });
    fault("cont");
    let output = orchestrator.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    let run: Value = serde_json::from_slice(&output.stdout).unwrap();
    let faults = run["supervision"]["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{run}");
    let f = &faults[0];
    assert_eq!(f["service"], "plant");
    assert_eq!(f["injected"], "stop");
    assert_eq!(f["injected_by"], "it2track fault");
    assert!(f["cause"].as_str().unwrap().contains("no heartbeat"), "{f}");
    // Found at its deadline (1 s after its last heartbeat, up to 100 ms before the stop),
    // back when resumed; the ticks it missed are lost and listed.
    assert_near_deadline(
        "the stopped plant's detection",
        f["detect_s"].as_f64().unwrap(),
        Duration::from_secs(1),
        Duration::from_millis(100),
    );
    assert!(f["action"].as_str().unwrap().contains("came back"), "{f}");
    assert!(f["ticks_lost"].as_u64().unwrap() >= 1, "{f}");
    let lost = run["lost_ticks"].as_u64().unwrap();
    assert!(lost >= 1, "{run}");
    let gaps = std::fs::read_to_string(out.join("gaps.csv")).unwrap();
    assert_eq!(gaps.lines().count() as u64, lost + 1, "{gaps}");
    let listed = &run["supervision"]["services"][1];
    assert_eq!(listed["external"], true);
    assert_eq!(listed["pid"], plant.id());
    assert_eq!(listed["restarts"], 0);
    assert!(plant.wait().unwrap().success());
    std::fs::remove_dir_all(dir).unwrap();
}

/// Starts a run whose plant is external and never comes, with `[scenario] start_timeout_s`.
fn start_without_plant(dir: &Path, start_timeout_s: u64) -> Child {
    let config = scenario(dir, "[services.plant]\nexternal = true");
    let text = std::fs::read_to_string(&config).unwrap().replace(
        "[scenario]\n",
        &format!("[scenario]\nstart_timeout_s = {start_timeout_s}\n"),
    );
    std::fs::write(&config, text).unwrap();
    Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["run", "--config", &config, "--no-plots", "--out"])
        .arg(dir.join("run"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

#[test]
fn an_external_plant_that_never_comes_times_out_naming_it() {
    let dir = scratch_dir("driver-external-absent");
    let started = Instant::now();
    let orchestrator = start_without_plant(&dir, 2);
    let pid = orchestrator.id();
    let output = orchestrator.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    // It waited out its start timeout, and gave up.
    let waited = started.elapsed();
    assert!(
        (Duration::from_secs(2)..PATIENCE).contains(&waited),
        "{waited:?}"
    );
    assert!(
        stderr.contains("connected within 2 s (not connected: plant)"),
        "{stderr}"
    );
    crate::faults::assert_nothing_left(pid);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn ctrl_c_while_waiting_for_an_external_plant_says_so() {
    let dir = scratch_dir("driver-external-interrupted");
    let mut orchestrator = start_without_plant(&dir, 300);
    // Interrupted once it says it is waiting.
    let mut stderr = BufReader::new(orchestrator.stderr.take().unwrap());
    let mut said = String::new();
    while !said.contains("waiting for external service(s) plant") {
        let read = stderr.read_line(&mut said).unwrap();
        assert!(read > 0, "the orchestrator ended without waiting: {said}");
    }
    let pid = orchestrator.id();
    nix::sys::signal::kill(
        nix::unistd::Pid::from_raw(pid as i32),
        nix::sys::signal::SIGINT,
    )
    .unwrap();
    stderr.read_to_string(&mut said).unwrap();
    let status = orchestrator.wait().unwrap();
    assert!(!status.success());
    assert!(
        said.contains("interrupted during start-up while waiting for external service(s) plant"),
        "{said}"
    );
    crate::faults::assert_nothing_left(pid);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_plant_slow_to_come_back_does_not_make_the_others_look_hung() {
    // The replacement takes 1.5 s to connect, longer than the others' heartbeat deadline
    // (1 s): the orchestrator keeps taking in their heartbeats meanwhile.
    let dir = scratch_dir("driver-slow-restart");
    let command = format!("sleep 1.5; exec {:?} {:?}", crate::cli::python(), driver());
    let config = scenario(
        &dir,
        &format!(
            "[services.plant]\ncommand = [\"sh\", \"-c\", {command:?}]\n\n\
             [[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = 100\n"
        ),
    );
    let run = crate::cli::run_json(&config, &dir.join("run"), &[]);
    let services = run["supervision"]["services"].as_array().unwrap();
    for s in services {
        let expected = u64::from(s["name"] == "plant");
        assert_eq!(s["restarts"], expected, "{run}");
    }
    assert_same_mse(&run["mse"], &sim_mse());
    std::fs::remove_dir_all(dir).unwrap();
}

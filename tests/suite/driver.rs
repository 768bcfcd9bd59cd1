//! A plant driver in another language (examples/python/plant_driver.py, written from
//! docs/interfaces.md alone) replaces the Rust plant, started by the orchestrator or
//! connecting on its own as hardware does.

use crate::cli::{it2track, scratch_dir, stdout_json};
use serde_json::Value;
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
    let replay = stdout_json(&it2track(&["replay", out.to_str().unwrap(), "--json"]));
    assert_eq!(replay["services"]["plant"]["mismatches"], 0, "{replay}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_external_plant_is_waited_for_and_the_clock_is_paced() {
    let dir = scratch_dir("driver-external");
    let (orchestrator, mut plant, _) = start_external(&dir);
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

/// Starts a paced run with an external plant, and the Python driver on its own (hardware
/// is not a child of the orchestrator); returns both and the run directory.
fn start_external(dir: &Path) -> (Child, Child, PathBuf) {
    let config = scenario(dir, "[services.plant]\nexternal = true");
    let out = dir.join("run");
    let orchestrator = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["run", "--config", &config, "--tick-ms", "5", "--json"])
        .args(["--no-plots", "--out"])
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let iox = out.join("iceoryx2.toml");
    let started = Instant::now();
    while !iox.exists() {
        assert!(
            started.elapsed() < Duration::from_secs(20),
            "no iceoryx2 config"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    let plant = Command::new(crate::cli::python())
        .arg(driver())
        .env("IT2TRACK_SERVICE", "plant")
        .env("IT2TRACK_IOX_CONFIG", &iox)
        .env("IT2TRACK_RUN_DIR", &out)
        .env("IT2TRACK_CONFIG", &config)
        .spawn()
        .unwrap();
    (orchestrator, plant, out)
}

#[test]
fn an_external_plant_that_dies_stops_the_run_naming_it() {
    let dir = scratch_dir("driver-external-dies");
    let (orchestrator, mut plant, out) = start_external(&dir);
    // Let the run get going, then pull the plug on the "hardware".
    let ticks = out.join("ticks.csv");
    let started = Instant::now();
    while std::fs::read_to_string(&ticks).map_or(0, |t| t.lines().count()) < 50 {
        assert!(
            started.elapsed() < Duration::from_secs(30),
            "the run never got going"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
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

//! A robot on another host that nothing can confuse, each test in a network namespace of its
//! own on fixed ports: a remote absent past `zenoh.wait_s` after a fault is handled by the
//! restart policy, a remote outlives a killed run and serves the next, a remote with another
//! scenario is refused naming the keys, one without a scenario takes the run's, a second
//! remote is refused before it publishes, remote faults are timed and shown; and the Python
//! plant driver on Zenoh (examples/zenoh) gives the local plant's log bit for bit, killed,
//! stopped or left over from a killed run.

use crate::cli::{scratch_dir, stdout_json};
use crate::driver::{counts, wait_for_ticks, WHEEL_FAULTS};
use crate::netns::Netns;
use crate::wait::{assert_near_deadline, until, until_true};
use crate::zenoh::{endpoint, remote_plant_scenario, PORT};
use serde_json::Value;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A remote process whose stderr is collected as it comes.
struct Remote {
    child: Child,
    said: Arc<Mutex<String>>,
}

impl Remote {
    fn start(mut command: Command) -> Remote {
        let mut child = command
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the remote starts");
        let said = Arc::new(Mutex::new(String::new()));
        let into = said.clone();
        let stderr = child.stderr.take().unwrap();
        std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                let mut text = into.lock().unwrap();
                text.push_str(&line);
                text.push('\n');
            }
        });
        Remote { child, said }
    }

    fn said(&self) -> String {
        self.said.lock().unwrap().clone()
    }

    fn signal(&self, signal: &str) {
        signal_pid(signal, self.child.id());
    }

    /// Its exit, and what it said.
    fn finish(mut self) -> (bool, String) {
        let status = self.child.wait().unwrap();
        // The reader thread ends with the pipe.
        until_true("the remote's stderr closed", || {
            Arc::strong_count(&self.said) == 1
        });
        (status.success(), self.said())
    }
}

impl Drop for Remote {
    fn drop(&mut self) {
        signal_pid("-CONT", self.child.id());
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn signal_pid(signal: &str, pid: u32) {
    let _ = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status();
}

/// `it2track service plant` on the remote host: with `config`, or taking the run's.
fn rust_plant(netns: &Netns, config: Option<&str>, namespace: &str) -> Remote {
    let mut command = netns.it2track();
    command.args(["service", "plant"]);
    if let Some(config) = config {
        command.args(["--config", config]);
    }
    command.args(["--zenoh", &endpoint(PORT), "--namespace", namespace]);
    Remote::start(command)
}

/// examples/zenoh/plant_driver.py on the remote host.
fn python_plant(netns: &Netns, namespace: &str) -> Remote {
    let driver = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/zenoh/plant_driver.py")
        .canonicalize()
        .unwrap();
    let mut command = netns.command(crate::cli::python());
    command
        .arg(driver)
        .args(["--connect", &endpoint(PORT), "--namespace", namespace]);
    Remote::start(command)
}

/// A paced run (ticks of `tick_ms`) of `config` into `out`, its output piped.
fn start_run(netns: &Netns, config: &str, out: &Path, tick_ms: &str) -> Child {
    netns
        .it2track()
        .args(["run", "--config", config, "--json", "--no-plots"])
        .args(["--tick-ms", tick_ms, "--out"])
        .arg(out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// A remote-plant scenario in `dir` with `service` lines under `[services.plant]` and
/// `tail` (more `[zenoh]` keys, or other tables) at its end.
fn scenario(dir: &Path, namespace: &str, service: &str, tail: &str) -> String {
    let path = remote_plant_scenario(dir, namespace, PORT, service);
    let text = std::fs::read_to_string(&path).unwrap() + tail;
    std::fs::write(&path, text).unwrap();
    path
}

/// The run's row of `service` in `it2track ps --json`.
fn ps_row(run: u32, service: &str) -> Option<Value> {
    let ps = stdout_json(&crate::cli::it2track(&["ps", "--json"]));
    ps["services"]
        .as_array()?
        .iter()
        .find(|r| r["run"] == run && r["name"] == service)
        .cloned()
}

/// Waits until the run's plant row satisfies `check`; fails at once if the run ends first.
fn until_plant(run: &mut Child, what: &str, check: impl Fn(&Value) -> bool) -> Value {
    let pid = run.id();
    until(what, || {
        if let Some(status) = run.try_wait().unwrap() {
            let mut stderr = String::new();
            run.stderr
                .take()
                .unwrap()
                .read_to_string(&mut stderr)
                .unwrap();
            panic!("{what}: the run ended first ({status}): {stderr}");
        }
        ps_row(pid, "plant").filter(|r| check(r))
    })
}

fn json_of(output: &Output) -> Value {
    serde_json::from_slice(&output.stdout).unwrap_or_else(|e| {
        panic!(
            "no JSON on stdout ({e}): {}",
            String::from_utf8_lossy(&output.stderr)
        )
    })
}

/// No line of `stderr` calls anything an error.
fn assert_no_error_line(stderr: &str) {
    assert!(
        !stderr.lines().any(|l| l.starts_with("error:")),
        "a recovered run printed an error: {stderr}"
    );
}

fn faults(run: &Value) -> Vec<Value> {
    run["supervision"]["faults"].as_array().unwrap().clone()
}

/// The in-process simulator's log of `config` (its [services] ignored): what a run with the
/// local plant logs bit for bit.
fn sim_ticks(dir: &Path, config: &str) -> (String, Value) {
    let sim = crate::cli::sim_json(dir, config, None);
    let out = dir.join(format!("sim-{}", config.replace('/', "-")));
    (read(out.join("ticks.csv")), sim)
}

fn read(path: impl AsRef<Path>) -> String {
    std::fs::read_to_string(path.as_ref())
        .unwrap_or_else(|e| panic!("{}: {e}", path.as_ref().display()))
}

struct Case {
    dir: PathBuf,
    netns: Netns,
    namespace: String,
}

fn case(label: &str) -> Case {
    Case {
        dir: scratch_dir(&format!("remote-{label}")),
        netns: Netns::new(&format!("r-{label}")),
        namespace: format!("test-{}-{label}", std::process::id()),
    }
}

// Issue 32, point 1: the restart policy governs a remote's absence.
#[test]
fn a_remote_away_past_wait_s_after_a_fault_is_restarted_under_the_policy() {
    let c = case("away");
    let config = scenario(&c.dir, &c.namespace, "", "wait_s = 1.0\n");
    let first = rust_plant(&c.netns, Some(&config), &c.namespace);
    let out = c.dir.join("run");
    let mut run = start_run(&c.netns, &config, &out, "10");
    wait_for_ticks(&out, 50);
    let bridge = ps_row(run.id(), "plant").unwrap()["pid"].clone();
    drop(first);
    // Away for longer than wait_s: its restarted bridge gave up once at least, and the
    // next one waits; ps shows it waiting, with its own pid.
    let waiting = until_plant(
        &mut run,
        "the plant's bridge restarted twice, waiting",
        |r| r["state"] == "waiting" && r["restarts"].as_u64() >= Some(2) && r["pid"] != bridge,
    );
    assert_eq!(waiting["remote"], true, "{waiting}");
    let second = rust_plant(&c.netns, Some(&config), &c.namespace);
    let output = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert_no_error_line(&stderr);
    let report = json_of(&output);
    assert_eq!(report["completed"], true, "{report}");
    let faults = faults(&report);
    assert!(faults.len() >= 2, "{report}");
    assert!(
        faults[0]["cause"]
            .as_str()
            .unwrap()
            .starts_with("(remote) left"),
        "{report}"
    );
    let absent = &faults[1];
    assert!(
        absent["cause"]
            .as_str()
            .unwrap()
            .starts_with("(remote) absent"),
        "{report}"
    );
    assert!(
        faults.last().unwrap()["action"]
            .as_str()
            .unwrap()
            .contains("the episode runs again from tick 0"),
        "{report}"
    );
    // Every absence was a restart.
    let plant = &report["supervision"]["services"][1];
    assert_eq!(plant["restarts"], faults.len() as u64, "{report}");
    assert!(second.finish().0);
    std::fs::remove_dir_all(&c.dir).unwrap();
}

// Issue 32, point 1: the run fails only when the policy says so, and writes its JSON.
#[test]
fn a_remote_that_stays_away_fails_the_run_when_its_restarts_are_used_up() {
    let c = case("gone");
    let config = scenario(&c.dir, &c.namespace, "max_restarts = 2", "wait_s = 1.0\n");
    let plant = rust_plant(&c.netns, Some(&config), &c.namespace);
    let out = c.dir.join("run");
    let run = start_run(&c.netns, &config, &out, "10");
    wait_for_ticks(&out, 50);
    drop(plant);
    let output = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    let report = json_of(&output);
    assert_eq!(report["completed"], false, "{report}");
    let error = report["error"].as_str().unwrap();
    assert!(error.contains("used its 2 restarts"), "{report}");
    let faults = faults(&report);
    assert_eq!(faults.len(), 3, "{report}");
    assert!(
        faults[2]["action"]
            .as_str()
            .unwrap()
            .starts_with("failed for good"),
        "{report}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

/// Kills the run once it has logged 50 ticks, and waits until `remote` says its run is gone.
fn kill_run_under(remote: &Remote, netns: &Netns, config: &str, dir: &Path, tick_ms: &str) {
    let out = dir.join("killed");
    let mut run = start_run(netns, config, &out, tick_ms);
    wait_for_ticks(&out, 50);
    run.kill().unwrap();
    run.wait().unwrap();
    until_true("the remote noticed its run is gone", || {
        remote.said().contains("is gone")
    });
}

// Issue 32, point 2: a remote outlives its run and serves the next.
#[test]
fn a_remote_left_over_from_a_killed_run_serves_the_next() {
    let c = case("outlives");
    let config = scenario(&c.dir, &c.namespace, "", "");
    let plant = rust_plant(&c.netns, Some(&config), &c.namespace);
    kill_run_under(&plant, &c.netns, &config, &c.dir, "10");
    let next = start_run(&c.netns, &config, &c.dir.join("next"), "10");
    let output = next.wait_with_output().unwrap();
    let report = stdout_json(&output);
    assert_eq!(report["completed"], true, "{report}");
    let (ok, said) = plant.finish();
    assert!(ok, "{said}");
    // Two runs, told apart by their ids.
    let runs: Vec<&str> = said
        .lines()
        .filter_map(|l| l.strip_prefix("plant serving run "))
        .collect();
    assert_eq!(runs.len(), 2, "{said}");
    assert_ne!(runs[0][..16], runs[1][..16], "{said}");
    assert!(
        runs[1].starts_with(report["supervision"]["run_id"].as_str().unwrap()),
        "{said}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

// Issue 32, point 3: a robot with another scenario is refused, naming the keys.
#[test]
fn a_remote_with_another_scenario_is_refused_naming_the_keys() {
    let c = case("other");
    let config = scenario(&c.dir, &c.namespace, "", "wait_s = 2.0\n");
    let other = c.dir.join("other.toml");
    std::fs::write(&other, read(&config) + "[plant]\nhalf_wheelbase = 0.12\n").unwrap();
    let plant = rust_plant(&c.netns, other.to_str(), &c.namespace);
    let output = start_run(&c.netns, &config, &c.dir.join("run"), "10")
        .wait_with_output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    let differs = "plant.half_wheelbase (the run: 0.1, the remote: 0.12)";
    assert!(!output.status.success(), "{stderr}");
    assert!(stderr.contains(differs), "{stderr}");
    assert_eq!(json_of(&output)["completed"], false);
    let (ok, said) = plant.finish();
    assert!(!ok, "{said}");
    assert!(
        said.contains("refused this process") && said.contains(differs),
        "{said}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

// Issue 32, point 4: a remote without a scenario takes the run's, resolved, from Zenoh.
#[test]
fn a_remote_without_a_scenario_takes_the_runs() {
    let c = case("takes");
    // A wheelbase of its own: a remote on the defaults would give another log.
    let config = scenario(&c.dir, &c.namespace, "", "[plant]\nhalf_wheelbase = 0.12\n");
    let plant = rust_plant(&c.netns, None, &c.namespace);
    let out = c.dir.join("run");
    let report = stdout_json(
        &start_run(&c.netns, &config, &out, "20")
            .wait_with_output()
            .unwrap(),
    );
    let (ticks, sim) = sim_ticks(&c.dir, &config);
    assert_eq!(report["mse"], sim["mse"], "{report}");
    assert_eq!(read(out.join("ticks.csv")), ticks);
    let (ok, said) = plant.finish();
    assert!(ok, "{said}");
    std::fs::remove_dir_all(&c.dir).unwrap();
}

// Issue 32, point 5: a second remote is refused and reported before it publishes.
#[test]
fn a_second_remote_of_the_same_service_is_refused_before_it_publishes() {
    let c = case("twice");
    let config = scenario(&c.dir, &c.namespace, "", "");
    let plants = [
        rust_plant(&c.netns, Some(&config), &c.namespace),
        rust_plant(&c.netns, Some(&config), &c.namespace),
    ];
    let output = start_run(&c.netns, &config, &c.dir.join("run"), "10")
        .wait_with_output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr).to_string();
    let report = stdout_json(&output);
    assert!(stderr.contains("refused remote plant"), "{stderr}");
    // Nothing of the second reached the run: no duplicate pose was refused.
    for service in ["disturbance", "logger"] {
        assert_eq!(counts(&report, service), (0, 0), "{report}");
    }
    let ends: Vec<(bool, String)> = plants.into_iter().map(Remote::finish).collect();
    let refused: Vec<&(bool, String)> = ends.iter().filter(|(ok, _)| !ok).collect();
    assert_eq!(refused.len(), 1, "{ends:?}");
    assert!(
        refused[0].1.contains("is already served by remote"),
        "{ends:?}"
    );
    std::fs::remove_dir_all(&c.dir).unwrap();
}

// Issue 32, point 6: a remote fault is timed, shown as waiting, and not called an error once
// the run recovered.
#[test]
fn a_stopped_remote_is_found_at_its_deadline_and_comes_back() {
    let c = case("stopped");
    let config = scenario(&c.dir, &c.namespace, "", "");
    let plant = rust_plant(&c.netns, Some(&config), &c.namespace);
    let out = c.dir.join("run");
    let mut run = start_run(&c.netns, &config, &out, "10");
    wait_for_ticks(&out, 50);
    plant.signal("-STOP");
    until_plant(&mut run, "the stopped remote's bridge waiting", |r| {
        r["state"] == "waiting" && r["restarts"] == 1
    });
    plant.signal("-CONT");
    let output = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "{stderr}");
    assert_no_error_line(&stderr);
    let report = json_of(&output);
    let faults = faults(&report);
    assert_eq!(faults.len(), 1, "{report}");
    // Found by its token's lease or its heartbeat deadline, both 1 s after its last sign.
    assert_near_deadline(
        "the stopped remote's detection",
        faults[0]["detect_s"].as_f64().unwrap(),
        Duration::from_secs(1),
        Duration::from_millis(100),
    );
    assert!(plant.finish().0);
    std::fs::remove_dir_all(&c.dir).unwrap();
}

/// The Python Zenoh driver's run of the robust star under every wheel fault, beside the
/// local plant's log.
struct PythonCase {
    c: Case,
    config: String,
    ticks: String,
}

fn python_case(label: &str) -> PythonCase {
    let c = case(label);
    let config = scenario(&c.dir, &c.namespace, "", &format!("{WHEEL_FAULTS}\n"));
    let (ticks, _) = sim_ticks(&c.dir, &config);
    PythonCase { c, config, ticks }
}

impl PythonCase {
    /// The run's report, once its log is the local plant's bit for bit.
    fn assert_local_log(&self, output: Output, out: &Path) -> Value {
        let report = stdout_json(&output);
        assert_eq!(report["completed"], true, "{report}");
        assert_eq!(read(out.join("ticks.csv")), self.ticks, "{report}");
        report
    }
}

/// Python ticks: a Python plant on a loaded machine needs more than 10 ms to answer in time.
const PYTHON_TICK_MS: &str = "20";

#[test]
fn the_python_zenoh_plant_logs_the_local_plants_ticks_bit_for_bit() {
    let p = python_case("py");
    let plant = python_plant(&p.c.netns, &p.c.namespace);
    let out = p.c.dir.join("run");
    let output = start_run(&p.c.netns, &p.config, &out, PYTHON_TICK_MS)
        .wait_with_output()
        .unwrap();
    let report = p.assert_local_log(output, &out);
    // NaN x2 and stuck x2 refused, the stuck and dropped ticks' commands missing.
    assert_eq!(counts(&report, "plant"), (4, 5), "{report}");
    let (ok, said) = plant.finish();
    assert!(ok, "{said}");
    std::fs::remove_dir_all(&p.c.dir).unwrap();
}

#[test]
fn the_python_zenoh_plant_killed_and_restarted() {
    let p = python_case("py-killed");
    let first = python_plant(&p.c.netns, &p.c.namespace);
    let out = p.c.dir.join("run");
    let mut run = start_run(&p.c.netns, &p.config, &out, PYTHON_TICK_MS);
    wait_for_ticks(&out, 50);
    drop(first);
    until_plant(&mut run, "the killed plant's bridge waiting", |r| {
        r["state"] == "waiting"
    });
    let second = python_plant(&p.c.netns, &p.c.namespace);
    let output = run.wait_with_output().unwrap();
    p.assert_local_log(output, &out);
    assert!(second.finish().0);
    std::fs::remove_dir_all(&p.c.dir).unwrap();
}

#[test]
fn the_python_zenoh_plant_stopped_and_resumed() {
    let p = python_case("py-stopped");
    let plant = python_plant(&p.c.netns, &p.c.namespace);
    let out = p.c.dir.join("run");
    let mut run = start_run(&p.c.netns, &p.config, &out, PYTHON_TICK_MS);
    wait_for_ticks(&out, 50);
    plant.signal("-STOP");
    until_plant(&mut run, "the stopped plant's bridge waiting", |r| {
        r["state"] == "waiting"
    });
    plant.signal("-CONT");
    let output = run.wait_with_output().unwrap();
    let report = p.assert_local_log(output, &out);
    assert_eq!(faults(&report).len(), 1, "{report}");
    let (ok, said) = plant.finish();
    assert!(ok && said.contains("is gone"), "{said}");
    std::fs::remove_dir_all(&p.c.dir).unwrap();
}

#[test]
fn the_python_zenoh_plant_left_over_from_a_killed_run_serves_the_next() {
    let p = python_case("py-outlives");
    let plant = python_plant(&p.c.netns, &p.c.namespace);
    kill_run_under(&plant, &p.c.netns, &p.config, &p.c.dir, PYTHON_TICK_MS);
    let out = p.c.dir.join("next");
    let output = start_run(&p.c.netns, &p.config, &out, PYTHON_TICK_MS)
        .wait_with_output()
        .unwrap();
    p.assert_local_log(output, &out);
    assert!(plant.finish().0);
    std::fs::remove_dir_all(&p.c.dir).unwrap();
}

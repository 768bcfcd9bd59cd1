//! The multi-process pipeline end to end: real processes through the orchestrator.

use crate::cli::{it2track, scratch_dir, stdout_json};
use crate::wait::{until, until_true};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn json_of(output: &std::process::Output) -> Value {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).unwrap()
}

/// Shared-memory files of the orchestrator with this pid.
fn shm_leftovers(pid: u32) -> Vec<String> {
    let prefix = format!("it2t{pid}_");
    std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().to_string())
        .filter(|n| n.starts_with(&prefix))
        .collect()
}

/// Live processes whose command line mentions `needle`.
fn processes_mentioning(needle: &str) -> Vec<u32> {
    std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| e.file_name().to_string_lossy().parse::<u32>().ok())
        .filter(|pid| {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let state = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap_or_default();
            String::from_utf8_lossy(&cmdline).contains(needle) && !state.contains(") Z ")
        })
        .collect()
}

/// Starts a 20 s paced run and returns once it has logged a few ticks.
fn start_slow_run(out: &Path) -> std::process::Child {
    start_slow_run_in(out, &std::env::temp_dir())
}

/// [`start_slow_run`] with its runs root under `tmp` (`TMPDIR`).
fn start_slow_run_in(out: &Path, tmp: &Path) -> std::process::Child {
    let child = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .env("TMPDIR", tmp)
        .args([
            "run",
            "--config",
            "paper/infinity",
            "--tick-ms",
            "20",
            "--out",
        ])
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    until_true("the slow run started", || {
        std::fs::read_to_string(out.join("ticks.csv")).map_or(0, |t| t.lines().count()) >= 5
    });
    child
}

fn assert_same_results(run: &Value, sim: &Value) {
    for key in [
        "mse",
        "mse_global",
        "max_error",
        "final_pose",
        "diverged",
        "steps",
    ] {
        assert_eq!(run[key], sim[key], "{key} differs between run and sim");
    }
}

#[test]
fn pipeline_is_bit_identical_to_the_simulator_on_every_paper_config_and_with_the_estimator() {
    for config in [
        "paper/star",
        "paper/infinity",
        "paper/infinity-aligned",
        "paper/star-robust",
        "paper/infinity-robust",
        "estimator/star-robust-noisy",
        "estimator/infinity-robust-noisy",
    ] {
        let name = config.replace('/', "-");
        let dir = scratch_dir(&format!("bits-{name}"));
        let (run_dir, sim_dir) = (dir.join("run"), dir.join("sim"));
        let run = json_of(&it2track(&[
            "run",
            "--config",
            config,
            "--json",
            "--out",
            run_dir.to_str().unwrap(),
        ]));
        let sim = json_of(&it2track(&[
            "sim",
            "--config",
            config,
            "--json",
            "--out",
            sim_dir.to_str().unwrap(),
        ]));
        assert_same_results(&run, &sim);
        assert_eq!(run["clock"]["mode"], "lockstep");
        // The estimator runs only when the scenario asks for it.
        let services: Vec<&str> = run["supervision"]["services"]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s["name"].as_str().unwrap())
            .collect();
        assert_eq!(
            services.contains(&"estimator"),
            config.starts_with("estimator/"),
            "{services:?}"
        );
        let run_csv = std::fs::read(run_dir.join("ticks.csv")).unwrap();
        assert_eq!(
            run_csv,
            std::fs::read(sim_dir.join("ticks.csv")).unwrap(),
            "{name}: ticks.csv differs"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn realtime_run_paces_ticks_and_gives_the_same_result() {
    let dir = scratch_dir("realtime");
    let out = dir.join("run");
    let start = Instant::now();
    let run = json_of(&it2track(&[
        "run",
        "--config",
        "paper/star",
        "--tick-ms",
        "2",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ]));
    // 601 ticks at 2 ms cannot finish faster than 1.2 s.
    assert!(
        start.elapsed() >= Duration::from_millis(1200),
        "{:?}",
        start.elapsed()
    );
    assert_eq!(run["clock"]["mode"], "realtime");
    assert_eq!(run["clock"]["timing"]["period_s"], 0.002);
    let sim = json_of(&it2track(&[
        "sim",
        "--config",
        "paper/star",
        "--json",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]));
    assert_same_results(&run, &sim);
    std::fs::remove_dir_all(dir).unwrap();
}

fn interrupt_with(signal: &str) {
    let dir = scratch_dir(&format!("signal-{signal}"));
    let out = dir.join("run");
    let child = start_slow_run(&out);
    let pid = child.id();
    let status = Command::new("kill")
        .args([signal, &pid.to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        !output.status.success(),
        "an interrupted run must not report success"
    );
    assert!(stderr.contains("interrupted"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    let canonical = out.canonicalize().unwrap().display().to_string();
    assert_eq!(
        processes_mentioning(&canonical),
        Vec::<u32>::new(),
        "service processes left behind; stderr: {stderr}"
    );
    assert_eq!(
        shm_leftovers(pid),
        Vec::<String>::new(),
        "shared memory left behind; stderr: {stderr}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn sigint_shuts_everything_down_cleanly() {
    interrupt_with("-INT");
}

#[test]
fn sigterm_shuts_everything_down_cleanly() {
    interrupt_with("-TERM");
}

#[test]
fn two_runs_at_once_do_not_interfere() {
    let dir = scratch_dir("parallel");
    let spawn = |config: &str, out: &Path| {
        Command::new(env!("CARGO_BIN_EXE_it2track"))
            .args([
                "run",
                "--config",
                config,
                "--json",
                "--out",
                out.to_str().unwrap(),
            ])
            .output()
    };
    let (a_dir, b_dir) = (dir.join("a"), dir.join("b"));
    let (a, b) = std::thread::scope(|s| {
        let a = s.spawn(|| spawn("paper/star-robust", &a_dir).unwrap());
        let b = s.spawn(|| spawn("paper/infinity-aligned", &b_dir).unwrap());
        (a.join().unwrap(), b.join().unwrap())
    });
    for (output, config) in [(a, "paper/star-robust"), (b, "paper/infinity-aligned")] {
        let run = json_of(&output);
        let sim = json_of(&it2track(&[
            "sim",
            "--config",
            config,
            "--json",
            "--out",
            dir.join("sim").to_str().unwrap(),
        ]));
        assert_same_results(&run, &sim);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_orchestrators_leftovers_are_cleaned_by_the_next_start() {
    let dir = scratch_dir("stale");
    // Its own runs root: other tests' runs clean the dead runs of theirs at start.
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let out = dir.join("killed");
    let mut child = start_slow_run_in(&out, &tmp);
    let pid = child.id();
    child.kill().unwrap();
    child.wait().unwrap();
    let root = tmp
        .join(format!("it2track-iox-{}", nix::unistd::getuid()))
        .join(pid.to_string());
    assert!(root.exists(), "a SIGKILLed orchestrator leaves its root");
    assert!(
        !shm_leftovers(pid).is_empty(),
        "a SIGKILLed orchestrator leaves its shared memory"
    );
    // The orphaned services notice their parent is gone and leave.
    let canonical = out.canonicalize().unwrap().display().to_string();
    until_true("the orphaned services gone", || {
        processes_mentioning(&canonical).is_empty()
    });
    let next = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .env("TMPDIR", &tmp)
        .args(["run", "--config", "paper/star", "--json", "--out"])
        .arg(dir.join("next"))
        .output()
        .unwrap();
    assert_eq!(json_of(&next)["steps"], 600);
    assert_eq!(
        shm_leftovers(pid),
        Vec::<String>::new(),
        "the next start did not clean up"
    );
    assert!(
        !root.exists(),
        "the next start did not remove the dead run's root"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// `ps --json` rows of the run whose orchestrator is `pid`.
fn ps_rows(pid: u32) -> Vec<Value> {
    let output = it2track(&["ps", "--json"]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let ps: Value = serde_json::from_slice(&output.stdout).unwrap();
    let rows = ps["services"].as_array().unwrap();
    rows.iter().filter(|r| r["run"] == pid).cloned().collect()
}

#[test]
fn ps_lists_a_running_pipeline_and_sees_a_stopped_service() {
    let dir = scratch_dir("ps");
    let mut child = start_slow_run(&dir.join("run"));
    let pid = child.id();
    let rows = until("ps showing five running services", || {
        let rows = ps_rows(pid);
        let running = rows
            .iter()
            .all(|r| r["state"] == "running" && r["tick"].is_u64());
        (rows.len() == 5 && running).then_some(rows)
    });
    let names: Vec<&str> = rows.iter().map(|r| r["name"].as_str().unwrap()).collect();
    assert_eq!(
        names,
        ["reference", "plant", "disturbance", "controller", "logger"]
    );
    for r in &rows {
        assert_eq!(r["restarts"], 0);
        assert!(r["pid"].as_u64().unwrap() > 0);
    }
    let controller = rows[3]["pid"].to_string();
    assert!(Command::new("kill")
        .args(["-STOP", &controller])
        .status()
        .unwrap()
        .success());
    // SIGSTOP takes effect when the kernel next handles the process, not when kill returns.
    until_true("ps showing the controller stopped", || {
        ps_rows(pid)
            .iter()
            .any(|r| r["name"] == "controller" && r["state"] == "stopped")
    });
    assert!(Command::new("kill")
        .args(["-CONT", &controller])
        .status()
        .unwrap()
        .success());
    let later = ps_rows(pid);
    assert!(later[0]["tick"].as_u64() >= rows[0]["tick"].as_u64());
    let interrupt = Command::new("kill")
        .args(["-INT", &pid.to_string()])
        .status();
    assert!(interrupt.unwrap().success());
    child.wait().unwrap();
    assert_eq!(shm_leftovers(pid), Vec::<String>::new());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_orchestrators_leftovers_are_listed_and_cleaned() {
    let dir = scratch_dir("dead-run");
    // Its own runs root: other tests' runs clean the dead runs of theirs at start.
    let tmp = dir.join("tmp");
    std::fs::create_dir_all(&tmp).unwrap();
    let it2track = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_it2track"))
            .env("TMPDIR", &tmp)
            .args(args)
            .output()
            .unwrap()
    };
    let ps_rows = |pid: u32| -> Vec<Value> {
        let ps = stdout_json(&it2track(&["ps", "--json"]));
        let rows = ps["services"].as_array().unwrap();
        rows.iter().filter(|r| r["run"] == pid).cloned().collect()
    };
    let mut child = start_slow_run_in(&dir.join("run"), &tmp);
    let pid = child.id();
    until_true("ps listing the run's five services", || {
        ps_rows(pid).len() == 5
    });
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        !shm_leftovers(pid).is_empty(),
        "a SIGKILL leaves shared memory"
    );
    // Dead once its services, which outlive the orchestrator by a moment, have stopped too.
    let dead_run = || {
        let ps = stdout_json(&it2track(&["ps", "--json"]));
        let dead = ps["dead_runs"].as_array().unwrap();
        dead.iter().find(|d| d["run"] == pid).cloned()
    };
    until_true("ps listing the dead run", || dead_run().is_some());
    let dead = dead_run().expect("a dead run stays dead");
    assert!(dead["shared_memory_files"].as_u64().unwrap() > 0, "{dead}");
    let text = String::from_utf8(it2track(&["ps"]).stdout).unwrap();
    assert!(
        text.contains(&format!("dead run {pid}")) && text.contains("it2track clean"),
        "{text}"
    );
    let cleaned = stdout_json(&it2track(&["clean", "--json"]));
    let listed = cleaned.as_array().unwrap().iter().any(|c| c["run"] == pid);
    assert!(listed, "{cleaned}");
    assert_eq!(shm_leftovers(pid), Vec::<String>::new());
    let root = dead["root"].as_str().map(std::path::PathBuf::from);
    assert!(
        root.is_none_or(|r| !r.exists()),
        "the run's root is removed"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

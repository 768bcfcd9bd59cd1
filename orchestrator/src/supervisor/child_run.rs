//! `it2track run` as a child process: a scenario run in its own processes and shared memory,
//! its JSON and log kept, what it left behind counted. Campaigns and studies run cases so.

use super::isolation::leftovers_of;
use anyhow::{Context, Result};
use nix::sys::signal::{kill, Signal};
use nix::unistd::Pid;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// What one `it2track run` left: its exit, its JSON, its run directory and its leftovers.
pub struct Outcome {
    pub exit_code: Option<i32>,
    pub json: Option<serde_json::Value>,
    pub error: Option<String>,
    pub run_dir: PathBuf,
    pub duration: Duration,
    pub leftovers: Vec<String>,
}

/// Runs `scenario` (TOML) as `it2track run` with `options` in `dir`, stopped after `timeout`.
pub fn run_scenario(
    scenario: &str,
    dir: &Path,
    options: &[String],
    timeout: Duration,
) -> Result<Outcome> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let config = dir.join("case.toml");
    std::fs::write(&config, scenario)
        .with_context(|| format!("cannot write {}", config.display()))?;
    let run_dir = dir.join("run");
    let stdout = dir.join("run.json");
    let stderr = dir.join("run.log");
    let mut command = Command::new(std::env::current_exe()?);
    command
        .arg("run")
        .arg("--config")
        .arg(&config)
        .args(["--json", "--no-plots", "--out"])
        .arg(&run_dir)
        .args(options);
    let started = Instant::now();
    let mut child = command
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&stdout)?)
        .stderr(std::fs::File::create(&stderr)?)
        .spawn()
        .context("cannot start it2track run")?;
    let pid = child.id();
    let deadline = started + timeout;
    let mut timed_out = false;
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        if Instant::now() > deadline && !timed_out {
            timed_out = true;
            let _ = kill(Pid::from_raw(pid as i32), Signal::SIGTERM);
            let grace = Instant::now() + Duration::from_secs(5);
            while child.try_wait()?.is_none() && Instant::now() < grace {
                std::thread::sleep(Duration::from_millis(20));
            }
            let _ = child.kill();
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let duration = started.elapsed();
    let json = std::fs::read_to_string(&stdout)
        .ok()
        .and_then(|t| serde_json::from_str(t.trim()).ok());
    let log = std::fs::read_to_string(&stderr).unwrap_or_default();
    let error = if timed_out {
        Some(format!("stopped after {} s", timeout.as_secs()))
    } else if status.success() {
        None
    } else {
        Some(
            log.lines()
                .rev()
                .find(|l| !l.trim().is_empty())
                .unwrap_or("exited without a message")
                .to_string(),
        )
    };
    Ok(Outcome {
        exit_code: status.code(),
        json,
        error,
        run_dir,
        duration,
        leftovers: leftovers_of(pid),
    })
}

//! The run's status for `it2track ps`, rewritten every [`STATUS_INTERVAL`] beside the run's
//! iceoryx2 resources.

use anyhow::Result;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// How often a running pipeline rewrites its status.
pub const STATUS_INTERVAL: Duration = Duration::from_millis(200);

/// What `it2track ps` reads.
#[derive(serde::Serialize, serde::Deserialize)]
pub struct RunStatus {
    pub orchestrator_pid: u32,
    /// The run's id (16 hex digits), which its episode resets and remote keys carry.
    #[serde(default)]
    pub run_id: String,
    pub run_dir: PathBuf,
    pub iox_config: PathBuf,
    pub episode: u64,
    /// The last tick the logger completed, if any.
    pub tick: Option<u64>,
    /// Seconds since the Unix epoch when `tick` completed.
    pub tick_time_s: f64,
    /// The last tick the clock sent, if any.
    #[serde(default)]
    pub clock_tick: Option<u64>,
    pub services: Vec<ServiceStatus>,
}

#[derive(serde::Serialize, serde::Deserialize, Clone, Debug)]
pub struct ServiceStatus {
    pub name: String,
    /// 0 for an external service that has not sent a heartbeat.
    pub pid: u32,
    /// Started by someone else: the orchestrator knows it by its heartbeats and its node.
    #[serde(default)]
    pub external: bool,
    /// On another host, through Zenoh: `pid` is its bridge's.
    #[serde(default)]
    pub remote: bool,
    pub restarts: u32,
    /// Seconds since the Unix epoch of the last heartbeat seen, if any.
    pub heartbeat_time_s: Option<f64>,
    /// Samples the service refused in its latest episode (from its heartbeats).
    #[serde(default)]
    pub rejected: u64,
    /// Ticks of its latest episode for which a sample never reached it.
    #[serde(default)]
    pub missing: u64,
    /// The fault the supervisor is handling, until the service is back.
    #[serde(default)]
    pub fault: Option<String>,
}

/// Seconds since the Unix epoch.
pub fn epoch_s() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

impl RunStatus {
    /// Replaces `file` with this status at once (a reader never sees half of it).
    pub fn write(&mut self, file: &Path) -> Result<()> {
        self.tick_time_s = epoch_s();
        let tmp = file.with_extension("tmp");
        std::fs::write(&tmp, serde_json::to_string(self)?)?;
        std::fs::rename(&tmp, file)?;
        Ok(())
    }
}

/// The kernel's one-letter state of a process, as a word; `gone` if it does not exist.
pub fn process_state(pid: u32) -> &'static str {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return "gone";
    };
    // The state follows the command name, which is in parentheses and may hold spaces.
    match stat
        .rsplit_once(')')
        .and_then(|(_, rest)| rest.trim().chars().next())
    {
        Some('R') => "running",
        Some('S') | Some('D') | Some('I') => "sleeping",
        Some('T') | Some('t') => "stopped",
        Some('Z') => "zombie",
        _ => "unknown",
    }
}

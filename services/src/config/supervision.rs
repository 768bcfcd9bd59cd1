//! How the orchestrator provides and supervises each service, and the process faults it injects.

use super::error::Whole;
use super::ros2::Ros2Robot;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// When the orchestrator restarts a service that exited or hung.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    /// After a crash, a non-zero exit or a hang.
    #[default]
    OnFailure,
    /// After any exit during the run, a clean one too.
    Always,
}

/// How the orchestrator provides one service: its own `it2track service NAME` unless told
/// otherwise, and how it supervises it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceSpec {
    /// Program and arguments to start instead (a driver in any language).
    pub command: Option<Vec<String>>,
    /// Extra arguments after `command`.
    pub args: Vec<String>,
    /// Extra environment variables.
    pub env: BTreeMap<String, String>,
    /// Started by someone else (hardware): the orchestrator waits for it and paces the clock.
    pub external: bool,
    /// Runs on another host and reaches the run through Zenoh: the orchestrator starts
    /// `it2track bridge NAME` in its place, waits for it and paces the clock.
    pub remote: bool,
    /// The plant only: a ROS 2 robot on rmw_zenoh, driven through its Zenoh router by
    /// `it2track service plant --ros2`, which the orchestrator starts; the clock is paced.
    pub ros2: Option<Ros2Robot>,
    /// Default on-failure; an external service cannot be restarted.
    pub restart: Option<RestartPolicy>,
    /// Restarts allowed within `restart_window_s`; the next failure is for good.
    pub max_restarts: u32,
    pub restart_window_s: f64,
    /// Delay before a restart; it doubles with each earlier restart in the window, up to
    /// [`MAX_RESTART_DELAY_MS`].
    pub restart_delay_ms: u64,
    /// A service whose heartbeats stop for this long is hung: killed and restarted. 0 turns
    /// hang detection off; a service that never sends heartbeats is not checked.
    pub deadline_ms: u64,
    /// When the service fails for good: true stops the run with an error, false ends the
    /// episode early and reports it incomplete.
    pub required: bool,
}

/// Longest delay before a restart.
pub const MAX_RESTART_DELAY_MS: u64 = 5000;
pub const RESTART_DELAY_MS: Whole = Whole::new(0, MAX_RESTART_DELAY_MS);
pub const MAX_RESTARTS: Whole = Whole::new(0, 1000);

impl Default for ServiceSpec {
    fn default() -> Self {
        ServiceSpec {
            command: None,
            args: Vec::new(),
            env: BTreeMap::new(),
            external: false,
            remote: false,
            ros2: None,
            restart: None,
            max_restarts: 5,
            restart_window_s: 60.0,
            restart_delay_ms: 50,
            deadline_ms: 1000,
            required: true,
        }
    }
}

impl ServiceSpec {
    pub fn restart_policy(&self) -> RestartPolicy {
        match (self.external, self.restart) {
            (true, _) => RestartPolicy::Never,
            (false, policy) => policy.unwrap_or_default(),
        }
    }

    /// The delay before a restart that follows `earlier` restarts within the window.
    pub fn restart_delay(&self, earlier: u32) -> std::time::Duration {
        let factor = 1u64 << earlier.min(16);
        std::time::Duration::from_millis(
            self.restart_delay_ms
                .saturating_mul(factor)
                .min(MAX_RESTART_DELAY_MS),
        )
    }

    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        match (&self.command, self.external) {
            (Some(c), _) if c.is_empty() || c[0].is_empty() => {
                return Err(("command", "must name a program".into()))
            }
            (Some(_), true) => {
                return Err((
                    "command",
                    "an external service is not started, so it takes no command".into(),
                ))
            }
            (Some(_), false) if self.remote => {
                return Err((
                    "command",
                    "a remote service's place is taken by its bridge, so it takes no command"
                        .into(),
                ))
            }
            _ => {}
        }
        if let Some(robot) = &self.ros2 {
            let other = [
                (self.command.is_some(), "command"),
                (self.external, "external"),
                (self.remote, "remote"),
            ];
            if let Some((_, key)) = other.iter().find(|(set, _)| *set) {
                return Err((
                    "ros2",
                    format!("a ROS 2 robot's plant is it2track's own, so it takes no {key}"),
                ));
            }
            robot.validate()?;
        }
        if self.external && self.remote {
            return Err((
                "remote",
                "a service is either external (on this host's shared memory) or remote (through Zenoh), not both".into(),
            ));
        }
        if self.external && self.restart.is_some_and(|r| r != RestartPolicy::Never) {
            return Err((
                "restart",
                "an external service is not started by the orchestrator, so it cannot be restarted"
                    .into(),
            ));
        }
        MAX_RESTARTS
            .check(u64::from(self.max_restarts))
            .map_err(|p| ("max_restarts", p))?;
        if !(self.restart_window_s > 0.0 && self.restart_window_s.is_finite()) {
            return Err((
                "restart_window_s",
                format!("must be positive (got {})", self.restart_window_s),
            ));
        }
        RESTART_DELAY_MS
            .check(self.restart_delay_ms)
            .map_err(|p| ("restart_delay_ms", p))?;
        let shortest = 2 * it2track_types::messages::HEARTBEAT_INTERVAL_MS;
        if self.deadline_ms != 0 && self.deadline_ms < shortest {
            return Err((
                "deadline_ms",
                format!(
                    "must be 0 (off) or at least {shortest}, two heartbeat intervals (got {})",
                    self.deadline_ms
                ),
            ));
        }
        Ok(())
    }
}

/// A process fault the orchestrator injects, once, just before it sends `tick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessFault {
    pub service: String,
    pub action: FaultAction,
    pub tick: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultAction {
    /// SIGKILL: a crash.
    Kill,
    /// SIGSTOP: a hang, found by the heartbeat deadline.
    Stop,
}

//! Process faults: the ones a scenario schedules, the ones `it2track fault` sends from
//! outside (it leaves a note in the run's root first), and the record of each failure the
//! supervisor handled.

use super::status::epoch_s;
use anyhow::{Context, Result};
use it2track_services::config::supervision::{FaultAction, ProcessFault};
use std::path::{Path, PathBuf};

/// What went wrong with a service and what the orchestrator did about it.
#[derive(serde::Serialize, Clone, Debug)]
pub struct FaultRecord {
    pub service: String,
    /// `exited (...)`, or `hung (no heartbeat for ... ms)`.
    pub cause: String,
    /// The fault injected, if it was one.
    pub injected: Option<FaultAction>,
    /// Who injected it: `schedule` (`[[faults]]`), `it2track fault`, or `signal` (a signal
    /// from outside, known from the exit status or the process state; its time is not).
    pub injected_by: Option<&'static str>,
    /// The tick in flight when the failure was found.
    pub tick: u64,
    /// Seconds from the injection to the detection (where the injection's time is known);
    /// for a remote service, from its last heartbeat (the latest the fault began).
    pub detect_s: Option<f64>,
    /// Seconds from the detection until the replacement was connected (or an external
    /// service was back).
    pub recover_s: Option<f64>,
    /// Ticks of the interrupted attempt that are run again, or lost while it was away.
    pub ticks_lost: u64,
    /// Where the interrupted attempt's ticks were kept.
    pub attempt_log: Option<String>,
    /// `restarted`, or `failed for good` with the reason.
    pub action: String,
}

/// An injection whose failure is not yet accounted for: what, by whom, and when (seconds
/// since the Unix epoch, where known).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Injection {
    pub action: FaultAction,
    pub by: &'static str,
    pub at_s: Option<f64>,
}

impl FaultRecord {
    /// The record of `cause` in `service`, found at `detected_s` (epoch seconds) while `tick`
    /// was in flight; `since_s`, when the fault began at the latest, where no injection
    /// says when; the outcome fields are filled in as the supervisor acts.
    pub fn new(
        service: &str,
        cause: &str,
        tick: u64,
        injection: Option<Injection>,
        detected_s: f64,
        since_s: Option<f64>,
    ) -> Self {
        FaultRecord {
            service: service.to_string(),
            cause: cause.to_string(),
            injected: injection.map(|i| i.action),
            injected_by: injection.map(|i| i.by),
            tick,
            detect_s: injection
                .and_then(|i| i.at_s)
                .or(since_s)
                .map(|at| (detected_s - at).max(0.0)),
            recover_s: None,
            ticks_lost: 0,
            attempt_log: None,
            action: String::new(),
        }
    }
}

/// A fault scheduled for the current episode: it fires once, in whichever attempt reaches
/// its tick first.
pub struct Scheduled<'a> {
    pub fault: &'a ProcessFault,
    pub fired: bool,
    /// When it fired (epoch seconds), until the failure it caused is handled.
    pub injected_s: Option<f64>,
}

impl<'a> Scheduled<'a> {
    pub fn all(faults: &'a [ProcessFault]) -> Vec<Scheduled<'a>> {
        faults
            .iter()
            .map(|fault| Scheduled {
                fault,
                fired: false,
                injected_s: None,
            })
            .collect()
    }
}

/// The scheduled fault behind a failure of `service`, if one fired and is not yet
/// accounted for.
pub fn take_scheduled(scheduled: &mut [Scheduled], service: &str) -> Option<Injection> {
    let s = scheduled
        .iter_mut()
        .find(|s| s.fault.service == service && s.injected_s.is_some())?;
    s.injected_s.take().map(|at| Injection {
        action: s.fault.action,
        by: "schedule",
        at_s: Some(at),
    })
}

/// Where `it2track fault` notes what it sends to a run's service.
pub fn note_path(run_root: &Path, service: &str) -> PathBuf {
    run_root.join(format!("fault-{service}.json"))
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Note {
    action: FaultAction,
    pid: u32,
    time_s: f64,
}

/// Notes, for the run at `run_root`, that `action` is about to be sent to `service` (`pid`).
pub fn write_note(run_root: &Path, service: &str, pid: u32, action: FaultAction) -> Result<()> {
    let path = note_path(run_root, service);
    let note = Note {
        action,
        pid,
        time_s: epoch_s(),
    };
    std::fs::write(&path, serde_json::to_string(&note)?)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// The fault `it2track fault` sent to `service` (`pid`), if its note is there; the note is
/// consumed.
pub fn take_note(run_root: &Path, service: &str, pid: u32) -> Option<Injection> {
    let path = note_path(run_root, service);
    let note: Note = serde_json::from_str(&std::fs::read_to_string(&path).ok()?).ok()?;
    let _ = std::fs::remove_file(&path);
    (note.pid == pid).then_some(Injection {
        action: note.action,
        by: "it2track fault",
        at_s: Some(note.time_s),
    })
}

/// The injection a failure shows by itself: death by SIGKILL, or a stopped process.
pub fn seen_signal(status: Option<std::process::ExitStatus>, pid: u32) -> Option<Injection> {
    use std::os::unix::process::ExitStatusExt;
    let action = match status.and_then(|s| s.signal()) {
        Some(9) => FaultAction::Kill,
        Some(_) => return None,
        None if process_stopped(pid) => FaultAction::Stop,
        None => return None,
    };
    Some(Injection {
        action,
        by: "signal",
        at_s: None,
    })
}

/// Whether the kernel has `pid` stopped (SIGSTOP).
fn process_stopped(pid: u32) -> bool {
    super::status::process_state(pid) == "stopped"
}

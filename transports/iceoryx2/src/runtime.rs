//! One process's connection to a run: the run's iceoryx2 config, its node, and when to stop.

use crate::TransportError;
use iceoryx2::prelude::*;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, OnceLock};

/// Set once SIGINT or SIGTERM arrives; the handler is installed on first use. iceoryx2's own
/// signal handling is disabled on every node and wait set, so this is the only one.
pub fn stop_flag() -> Result<Arc<AtomicBool>, TransportError> {
    static FLAG: OnceLock<Result<Arc<AtomicBool>, String>> = OnceLock::new();
    FLAG.get_or_init(|| {
        let stop = Arc::new(AtomicBool::new(false));
        let flag = stop.clone();
        ctrlc::set_handler(move || flag.store(true, Ordering::SeqCst))
            .map_err(|e| format!("cannot install the signal handler: {e}"))?;
        Ok(stop)
    })
    .clone()
    .map_err(TransportError)
}

/// Loads the run's iceoryx2 config as the global one, before anything else touches it.
pub fn load_run_config(path: &Path) -> Result<Config, TransportError> {
    let text = path
        .to_str()
        .ok_or_else(|| TransportError(format!("{}: not a UTF-8 path", path.display())))?;
    let file =
        FilePath::new(text.as_bytes()).map_err(|e| TransportError(format!("{text}: {e:?}")))?;
    Config::setup_global_config_from_file(&file)
        .cloned()
        .map_err(|e| TransportError(format!("{text}: cannot load the iceoryx2 config: {e:?}")))
}

/// Environment variable with the pid of the orchestrator that started this process.
pub const ORCHESTRATOR_PID_VAR: &str = "IT2TRACK_ORCHESTRATOR_PID";

/// Environment variable with the id of the run that started this process (16 hex digits).
pub const RUN_ID_VAR: &str = "IT2TRACK_RUN_ID";

/// Whether the orchestrator that started this process is gone (it is no longer the parent).
pub fn orchestrator_gone() -> bool {
    std::os::unix::process::parent_id() != orchestrator_pid()
}

/// The process whose exit ends this one: the orchestrator named in the environment (so a
/// child that starts after its orchestrator died notices), else the parent at start.
fn orchestrator_pid() -> u32 {
    std::env::var(ORCHESTRATOR_PID_VAR)
        .ok()
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(std::os::unix::process::parent_id)
}

/// One process's connection to the run.
pub struct Runtime {
    pub node: Node<ipc::Service>,
    pub config: Config,
    stop: Arc<AtomicBool>,
    parent: u32,
}

impl Runtime {
    /// Loads the run config, installs the SIGINT/SIGTERM flag and creates the node `name`.
    pub fn start(iox_config: &Path, name: &str) -> Result<Runtime, TransportError> {
        set_log_level(LogLevel::Warn);
        let config = load_run_config(iox_config)?;
        let stop = stop_flag()?;
        let node = NodeBuilder::new()
            .name(
                &NodeName::new(name)
                    .map_err(|e| TransportError(format!("node name {name}: {e:?}")))?,
            )
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError(format!("cannot create node {name}: {e:?}")))?;
        Ok(Runtime {
            node,
            config,
            stop,
            parent: orchestrator_pid(),
        })
    }

    /// True once SIGINT/SIGTERM arrived or the parent (the orchestrator) is gone.
    pub fn should_stop(&self) -> bool {
        self.stop_requested() || std::os::unix::process::parent_id() != self.parent
    }

    /// True once SIGINT/SIGTERM arrived.
    pub fn stop_requested(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }
}

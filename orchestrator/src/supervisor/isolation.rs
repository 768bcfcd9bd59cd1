//! A run's isolation: its own iceoryx2 prefix and root path, owner-only, removed at the
//! end; and the leftovers of runs whose orchestrator died, which `ps` lists and `clean`
//! removes.

use anyhow::{bail, Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The run's status for `it2track ps`, beside its iceoryx2 resources.
pub const STATUS_FILE: &str = "status.json";

/// The root under which this user's runs keep their iceoryx2 resources, one directory per
/// orchestrator pid.
pub fn runs_root() -> PathBuf {
    std::env::temp_dir().join(format!("it2track-iox-{}", nix::unistd::getuid()))
}

/// Creates `dir` and its missing parents for this user alone (mode 0700).
fn create_private_dir(dir: &Path) -> Result<()> {
    use std::os::unix::fs::{DirBuilderExt, PermissionsExt};
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .with_context(|| format!("cannot create {}", dir.display()))?;
    let mode = std::fs::metadata(dir)?.permissions().mode();
    if mode & 0o077 != 0 {
        bail!(
            "{} is open to other users (mode {:o}): remove it or restrict it to its owner",
            dir.display(),
            mode & 0o777
        );
    }
    Ok(())
}

/// Prefix of every iceoryx2 resource of a run of this orchestrator process.
pub fn prefix_for(pid: u32) -> String {
    format!("it2t{pid}_")
}

/// What a run left in shared memory and under its root, by orchestrator pid.
#[derive(Debug, Default, Clone, serde::Serialize)]
pub struct Leftovers {
    /// `/dev/shm` files of the run.
    pub shared_memory: Vec<PathBuf>,
    /// The run's root directory, if it is still there.
    pub root: Option<PathBuf>,
}

/// Every it2track file in `/dev/shm`, with the orchestrator pid of the run it belongs to.
fn shared_memory_files() -> Vec<(u32, PathBuf)> {
    let mut files = Vec::new();
    for entry in std::fs::read_dir("/dev/shm")
        .into_iter()
        .flatten()
        .flatten()
    {
        let name = entry.file_name().to_string_lossy().to_string();
        let pid = name
            .strip_prefix("it2t")
            .and_then(|rest| rest.split_once('_'))
            .and_then(|(p, _)| p.parse::<u32>().ok());
        if let Some(pid) = pid {
            files.push((pid, entry.path()));
        }
    }
    files
}

/// The shared-memory files of the run of orchestrator `pid`.
pub fn shared_memory_of(pid: u32) -> Vec<PathBuf> {
    shared_memory_files()
        .into_iter()
        .filter(|(run, _)| *run == pid)
        .map(|(_, path)| path)
        .collect()
}

fn is_alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Every live service process, with the orchestrator pid it was started by.
pub fn service_processes() -> Vec<(String, u32)> {
    let marker = format!("{}=", it2track_iceoryx2::ORCHESTRATOR_PID_VAR);
    let mut services = Vec::new();
    for entry in std::fs::read_dir("/proc").into_iter().flatten().flatten() {
        let Ok(environ) = std::fs::read(entry.path().join("environ")) else {
            continue;
        };
        let orchestrator = environ
            .split(|b| *b == 0)
            .find_map(|v| v.strip_prefix(marker.as_bytes()))
            .and_then(|p| std::str::from_utf8(p).ok()?.parse::<u32>().ok());
        if let Some(orchestrator) = orchestrator {
            services.push((
                entry.file_name().to_string_lossy().to_string(),
                orchestrator,
            ));
        }
    }
    services
}

/// The resources of every run under this user's runs root whose orchestrator and services no
/// longer exist: its root and its shared memory. A run whose services are still stopping is
/// not dead yet: they may still write under its root.
pub fn dead_runs() -> BTreeMap<u32, Leftovers> {
    let mut runs: BTreeMap<u32, Leftovers> = BTreeMap::new();
    let serving: Vec<u32> = service_processes().into_iter().map(|(_, o)| o).collect();
    if let Ok(roots) = std::fs::read_dir(runs_root()) {
        for root in roots.flatten() {
            let pid = root.file_name().to_string_lossy().parse::<u32>().ok();
            if let Some(pid) = pid.filter(|p| !is_alive(*p) && !serving.contains(p)) {
                runs.entry(pid).or_default().root = Some(root.path());
            }
        }
    }
    for (pid, file) in shared_memory_files() {
        if let Some(leftovers) = runs.get_mut(&pid) {
            leftovers.shared_memory.push(file);
        }
    }
    for leftovers in runs.values_mut() {
        leftovers.shared_memory.sort();
    }
    runs
}

/// What the run of orchestrator `pid` left once it exited: its services' processes (by the
/// orchestrator pid they were started with), its shared-memory files and its root.
pub fn leftovers_of(pid: u32) -> Vec<String> {
    let mut left: Vec<String> = service_processes()
        .into_iter()
        .filter(|(_, orchestrator)| *orchestrator == pid)
        .map(|(process, _)| format!("process {process}"))
        .collect();
    left.extend(
        shared_memory_of(pid)
            .into_iter()
            .map(|f| f.display().to_string()),
    );
    let root = runs_root().join(pid.to_string());
    if root.exists() {
        left.push(root.display().to_string());
    }
    left
}

/// Removes the leftovers of runs whose orchestrator no longer exists; returns what it found.
pub fn clean_dead_runs() -> BTreeMap<u32, Leftovers> {
    let runs = dead_runs();
    for leftovers in runs.values() {
        for file in &leftovers.shared_memory {
            let _ = std::fs::remove_file(file);
        }
        if let Some(root) = &leftovers.root {
            let _ = std::fs::remove_dir_all(root);
        }
    }
    runs
}

/// The run's iceoryx2 resources: a prefix and a root path nobody else uses.
pub struct Isolation {
    pid: u32,
    root: PathBuf,
    pub config_file: PathBuf,
}

impl Isolation {
    pub fn create(run_dir: &Path) -> Result<Isolation> {
        let pid = std::process::id();
        let prefix = prefix_for(pid);
        create_private_dir(&runs_root())?;
        let root = runs_root().join(pid.to_string());
        create_private_dir(&root)?;
        let config_file = run_dir.join("iceoryx2.toml");
        std::fs::write(
            &config_file,
            format!(
                "[global]\nprefix = \"{prefix}\"\nroot-path = \"{}/\"\n",
                root.display()
            ),
        )?;
        Ok(Isolation {
            pid,
            root,
            config_file,
        })
    }

    /// The run's root directory: its iceoryx2 root path, status and fault notes.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Where `it2track ps` finds the run's status.
    pub fn status_file(&self) -> PathBuf {
        self.root.join(STATUS_FILE)
    }

    /// Makes every shared-memory file of the run owner-only. iceoryx2 creates its management
    /// segment (a node counter) open to all users; everything else is owner-only already.
    pub fn restrict(&self) -> Result<()> {
        use std::os::unix::fs::PermissionsExt;
        for file in shared_memory_of(self.pid) {
            std::fs::set_permissions(&file, std::fs::Permissions::from_mode(0o600))
                .with_context(|| format!("cannot restrict {}", file.display()))?;
        }
        Ok(())
    }

    /// Deletes every shared-memory file and the root directory of the run.
    pub fn remove(&self) {
        for file in shared_memory_of(self.pid) {
            let _ = std::fs::remove_file(file);
        }
        let _ = std::fs::remove_dir_all(&self.root);
    }
}

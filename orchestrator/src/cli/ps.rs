//! `it2track ps`: the services of every running pipeline on this machine, from each run's
//! status file, the processes' states and the run's iceoryx2 node list.

use crate::supervisor::isolation::{runs_root, STATUS_FILE};
use crate::supervisor::status::{epoch_s, process_state, RunStatus};
use anyhow::Result;
use iceoryx2::prelude::*;
use serde_json::{json, Value};
use std::collections::BTreeMap;
use std::path::Path;

/// iceoryx2's view of the run's nodes: name -> alive or dead.
fn node_states(iox_config: &Path) -> BTreeMap<String, &'static str> {
    let Some(text) = iox_config.to_str() else {
        return BTreeMap::new();
    };
    let Ok(file) = FilePath::new(text.as_bytes()) else {
        return BTreeMap::new();
    };
    match Config::from_file(&file) {
        Ok(config) => it2track_iceoryx2::node_states(&config),
        Err(_) => BTreeMap::new(),
    }
}

/// The status of every run whose orchestrator is alive.
pub fn runs() -> Vec<RunStatus> {
    let Ok(entries) = std::fs::read_dir(runs_root()) else {
        return Vec::new();
    };
    let mut runs: Vec<RunStatus> = entries
        .flatten()
        .filter_map(|e| std::fs::read_to_string(e.path().join(STATUS_FILE)).ok())
        .filter_map(|text| serde_json::from_str::<RunStatus>(&text).ok())
        .filter(|r| process_state(r.orchestrator_pid) != "gone")
        .collect();
    runs.sort_by_key(|r| r.orchestrator_pid);
    runs
}

/// `it2track clean`: removes what dead runs left behind.
pub fn clean(json_output: bool) -> Result<()> {
    let removed = crate::supervisor::isolation::clean_dead_runs();
    if json_output {
        let runs: Vec<Value> = removed
            .iter()
            .map(|(pid, l)| json!({"run": pid, "shared_memory_files": l.shared_memory.len(), "root": l.root}))
            .collect();
        println!("{}", Value::Array(runs));
        return Ok(());
    }
    if removed.is_empty() {
        println!("nothing to clean: no run of this user left resources behind");
    }
    for (pid, l) in &removed {
        println!(
            "removed dead run {pid}: {} shared-memory files{}",
            l.shared_memory.len(),
            l.root
                .as_ref()
                .map_or(String::new(), |r| format!(" and {}", r.display()))
        );
    }
    Ok(())
}

pub fn run(json_output: bool) -> Result<()> {
    let now = epoch_s();
    let mut rows: Vec<Value> = Vec::new();
    for run in runs() {
        let nodes = node_states(&run.iox_config);
        for s in &run.services {
            // An external service that has sent no heartbeat is known by its node alone.
            let process = if s.pid == 0 {
                "unknown"
            } else {
                process_state(s.pid)
            };
            let node = nodes.get(&s.name).copied().unwrap_or("missing");
            // A process the kernel stopped, or whose node iceoryx2 sees dead, is not serving;
            // a remote service's bridge opens its node once its remote has joined.
            let state = match (process, node) {
                ("unknown", "missing") => "waiting",
                ("gone", _) | (_, "dead") => "dead",
                ("stopped", _) => "stopped",
                ("zombie", _) => "exited",
                (_, "alive") => "running",
                (_, "missing") if s.remote => "waiting",
                _ => "starting",
            };
            rows.push(json!({
                "run": run.orchestrator_pid,
                "run_id": run.run_id,
                "run_dir": run.run_dir.display().to_string(),
                "name": s.name,
                "external": s.external,
                "remote": s.remote,
                "pid": s.pid,
                "state": state,
                "process": process,
                "node": node,
                "episode": run.episode,
                "tick": run.tick,
                "clock_tick": run.clock_tick,
                "restarts": s.restarts,
                "fault": s.fault,
                "last_heartbeat_s": s.heartbeat_time_s.map(|t| now - t),
                "last_tick_s": run.tick.map(|_| now - run.tick_time_s),
            }));
        }
    }
    let dead: Vec<Value> = crate::supervisor::isolation::dead_runs()
        .into_iter()
        .map(|(pid, l)| {
            json!({"run": pid, "shared_memory_files": l.shared_memory.len(),
                   "root": l.root.map(|r| r.display().to_string())})
        })
        .collect();
    if json_output {
        println!("{}", json!({"services": rows, "dead_runs": dead}));
        return Ok(());
    }
    for d in &dead {
        println!(
            "dead run {}: its orchestrator is gone, {} shared-memory files{} remain; remove them with `it2track clean`",
            d["run"],
            d["shared_memory_files"],
            d["root"]
                .as_str()
                .map_or(String::new(), |r| format!(" and {r}"))
        );
    }
    if rows.is_empty() {
        println!("no running it2track pipelines");
        return Ok(());
    }
    println!(
        "{:<8} {:<12} {:>8} {:<9} {:>8} {:>6} {:>9} {:>14}",
        "run", "service", "pid", "state", "episode", "tick", "restarts", "heartbeat"
    );
    for r in &rows {
        let text = |key: &str| match &r[key] {
            Value::String(s) => s.clone(),
            other => other.to_string(),
        };
        println!(
            "{:<8} {:<12} {:>8} {:<9} {:>8} {:>6} {:>9} {:>14}{}",
            text("run"),
            text("name"),
            text("pid"),
            text("state"),
            text("episode"),
            text("tick"),
            text("restarts"),
            r["last_heartbeat_s"]
                .as_f64()
                .map_or("-".to_string(), |a| format!("{a:.2} ago")),
            r["fault"]
                .as_str()
                .map_or(String::new(), |f| format!("  being handled: {f}"))
        );
    }
    Ok(())
}

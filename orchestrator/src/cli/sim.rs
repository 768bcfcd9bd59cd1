//! `it2track sim`: one scenario in-process, through the same nodes and logger as the
//! pipeline.

use super::{load_scenario, plot_note, run::absolute_arg, EpisodeArgs};
use crate::output::report;
use anyhow::Result;
use it2track_services::config::scenario::Scenario;
use it2track_services::node::Counts;
use it2track_services::record::{EpisodeResult, EpisodeSource};
use it2track_services::sim::simulate_into;
use it2track_types::graph::Service;
use serde_json::json;
use std::path::{Path, PathBuf};

/// Runs `scenario` in-process, writing its run directory (ticks, gaps, result, MCAP) to `dir`.
pub fn sim_to_dir(
    scenario: &Scenario,
    source: EpisodeSource,
    dir: &Path,
) -> Result<(EpisodeResult, Vec<(Service, Counts)>)> {
    let done = simulate_into(scenario, dir, source)?;
    crate::output::mcap_log::write(dir)?;
    Ok(done)
}

/// Every service's counts, as `run --json` gives them under `supervision.services`.
pub fn counts_json(counts: &[(Service, Counts)]) -> serde_json::Value {
    counts
        .iter()
        .map(|(s, c)| json!({"name": s.name(), "rejected": c.rejected, "missing": c.missing}))
        .collect()
}

pub fn run(a: EpisodeArgs) -> Result<()> {
    let EpisodeArgs {
        config,
        gains,
        json,
        out,
        no_plots,
    } = a;
    let scenario = load_scenario(&config, gains.as_ref())?;
    if let Some(warning) = scenario.pipeline_only_warning() {
        eprintln!("{warning}");
    }
    let dir = out.unwrap_or_else(|| PathBuf::from("runs").join(format!("sim-{}", scenario.name)));
    let source = EpisodeSource {
        config: Some(absolute_arg(&config)),
        gains: gains.map(|g| absolute_arg(&g.display().to_string())),
        ..EpisodeSource::default()
    };
    let (result, counts) = sim_to_dir(&scenario, source, &dir)?;
    let note = plot_note(&dir, &scenario.name, no_plots)?;
    if json {
        let mut value = report::json(&scenario, &result);
        value["services"] = counts_json(&counts);
        println!("{value}");
    } else {
        print!("{}", report::table(&scenario, &result));
        println!("per-tick log: {}", dir.join("ticks.csv").display());
        print!("{note}");
    }
    Ok(())
}

//! One module per command; they share the loading of a scenario and its figures.

pub mod campaign;
pub mod config;
pub mod fault;
pub mod fis;
pub mod open_loop;
pub mod plot;
pub mod ps;
pub mod replay;
pub mod report;
pub mod run;
pub mod service;
pub mod sim;

use anyhow::{bail, Result};
use it2track_services::config::scenario::Scenario;
use it2track_services::config::source::DEFAULT_SCENARIO;
use it2track_services::node::plan::Plan;
use it2track_services::record::EpisodeSource;
use it2track_services::tune::config::Tuning;
use std::path::{Path, PathBuf};

/// What `sim` and `run` take alike.
#[derive(clap::Args)]
pub struct EpisodeArgs {
    /// Scenario file, or the name of an embedded one (paper/star, paper/infinity,
    /// paper/infinity-aligned, paper/star-robust, paper/infinity-robust).
    #[arg(long, default_value = DEFAULT_SCENARIO)]
    pub config: String,
    /// Gain-set file replacing the scenario's gains, or the name of an embedded set
    /// (table2, tuned-star, tuned-star-robust, tuned-infinity, kanayama-star, ...).
    #[arg(long)]
    pub gains: Option<PathBuf>,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Output directory (default runs/sim-<scenario> for sim, runs/<scenario>-<pid> for run).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Skip writing the figures.
    #[arg(long)]
    pub no_plots: bool,
}

/// Loads a scenario and applies a `--gains` override.
pub fn load_scenario(config: &str, gains: Option<&PathBuf>) -> Result<Scenario> {
    let scenario = Scenario::load(config)?;
    let scenario = match gains {
        Some(path) => scenario.with_gains_arg(&path.display().to_string())?,
        None => scenario,
    };
    if let Some(warning) = scenario.reducer_warning() {
        eprintln!("{warning}");
    }
    Ok(scenario)
}

/// The scenarios an episode source names: a scenario (with its gains), or a tuner config's.
pub fn plan_of(source: &EpisodeSource) -> Result<Plan> {
    Ok(match (&source.config, &source.tuning) {
        (Some(config), _) => {
            let gains = source.gains.as_ref().map(PathBuf::from);
            Plan::single(load_scenario(config, gains.as_ref())?)
        }
        (None, Some(tuning)) => Tuning::load(tuning)?.objective.plan(),
        (None, None) => bail!("neither a scenario nor a tuner config is named"),
    })
}

/// Writes a run directory's figures; the note says where they went.
pub fn plot_note(dir: &Path, title: &str, skip: bool) -> Result<String> {
    if skip {
        return Ok(String::new());
    }
    let paths = crate::output::plot::plot_dir(dir, Some(title))?;
    Ok(format!(
        "figures: {} ({} files)\n",
        dir.join("plots").display(),
        paths.len()
    ))
}

//! Studies beyond the paper's single runs; each is one command and one report section.

pub mod monte_carlo;
pub mod objectives;
pub mod physics;
pub mod reducers;
pub mod tuners;
pub mod type1;

use anyhow::{Context, Result};
use std::path::PathBuf;

/// What every study takes: its seed and where its results go.
#[derive(clap::Args, Clone)]
pub struct StudyOutput {
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Output directory (default: under runs/, named after the study).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Print the results as one JSON object.
    #[arg(long)]
    pub json: bool,
}

impl StudyOutput {
    pub fn at(dir: PathBuf) -> Self {
        StudyOutput {
            seed: 1,
            out: Some(dir),
            json: false,
        }
    }

    /// The output directory, created: `--out`, or `runs/<default>`.
    pub fn dir(&self, default: &str) -> Result<PathBuf> {
        let dir = self
            .out
            .clone()
            .unwrap_or_else(|| PathBuf::from("runs").join(default));
        std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
        Ok(dir)
    }
}

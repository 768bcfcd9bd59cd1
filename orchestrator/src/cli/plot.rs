//! `it2track plot`: figures for a run or tuner directory, or for one IT2 block.

use crate::output::plot;
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

pub fn run(dir: Option<PathBuf>, fis: bool, config: Option<&str>, out: &Path) -> Result<()> {
    let paths = match (dir, fis) {
        (_, true) => plot::save_all(&plot::fis_figures(&super::fis::fis_config(config)?)?, out)?,
        (Some(dir), false) => plot::plot_dir(&dir, None)?,
        (None, false) => bail!("give a run directory, or --fis"),
    };
    for p in paths {
        println!("{}", p.display());
    }
    Ok(())
}

//! `it2track config`: the configs compiled into the binary, so that a driver in another
//! language (or a person) can read the scenario an embedded name stands for.

use anyhow::{bail, Result};
use it2track_services::config::resolved::resolved_json;
use it2track_services::config::source::{Catalogue, CAMPAIGNS, GAINS, SCENARIOS, TUNERS};

#[derive(clap::Subcommand)]
pub enum ConfigCommand {
    /// Print the TOML of an embedded scenario, gain set or tuner config.
    Show { name: String },
    /// Print a scenario (file or embedded name) resolved, every default applied, as the JSON
    /// a driver gets in IT2TRACK_SCENARIO_JSON.
    Resolve {
        scenario: String,
        /// The gain set the run would use (file or embedded name).
        #[arg(long)]
        gains: Option<std::path::PathBuf>,
    },
    /// List the embedded configs by kind.
    List,
}

const CATALOGUES: [&Catalogue; 4] = [&SCENARIOS, &GAINS, &TUNERS, &CAMPAIGNS];

pub fn run(command: &ConfigCommand) -> Result<()> {
    match command {
        ConfigCommand::Show { name } => {
            let found: Vec<(&str, &str)> = CATALOGUES
                .iter()
                .filter_map(|c| c.embedded(name).map(|(_, text)| (c.what, text)))
                .collect();
            match found.as_slice() {
                [(_, text)] => print!("{text}"),
                [] => bail!(
                    "{name}: no embedded config of that name (list them with `it2track config list`)"
                ),
                many => bail!(
                    "{name}: names more than one embedded config ({})",
                    many.iter().map(|(w, _)| *w).collect::<Vec<_>>().join(", ")
                ),
            }
        }
        ConfigCommand::Resolve { scenario, gains } => {
            let scenario = super::load_scenario(scenario, gains.as_ref())?;
            println!("{}", resolved_json(&scenario));
        }
        ConfigCommand::List => {
            for c in CATALOGUES {
                println!("{}s: {}", c.what, c.names().join(", "));
            }
        }
    }
    Ok(())
}

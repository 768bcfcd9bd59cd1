//! Where a config comes from: a file, or one compiled into the binary, looked up by name in
//! one way for scenarios, gain sets and tuner configs.

use super::error::ConfigError;
use std::path::{Path, PathBuf};

/// `("DIR/NAME", contents of configs/DIR/NAME.toml)` for each name.
macro_rules! embed_configs {
    ($dir:literal: $($name:literal),* $(,)?) => {
        [$((
            concat!($dir, "/", $name),
            include_str!(concat!("../../../configs/", $dir, "/", $name, ".toml")),
        )),*]
    };
}

/// Where a config came from; relative references in it resolve against its directory.
#[derive(Debug, Clone, PartialEq)]
pub enum Origin {
    File(PathBuf),
    Embedded(String),
}

impl Origin {
    /// How errors name it: the path, or `embedded:NAME`.
    pub fn label(&self) -> String {
        match self {
            Origin::File(p) => p.display().to_string(),
            Origin::Embedded(n) => format!("embedded:{n}"),
        }
    }

    /// The directory relative references resolve against (the working directory for an
    /// embedded config).
    pub fn dir(&self) -> &Path {
        match self {
            Origin::File(p) => p.parent().unwrap_or(Path::new(".")),
            Origin::Embedded(_) => Path::new("."),
        }
    }
}

/// A config's text and origin.
#[derive(Debug, Clone)]
pub struct Located {
    pub text: String,
    pub origin: Origin,
}

/// The configs of one kind compiled into the binary.
pub struct Catalogue {
    /// What they are, for messages: "scenario", "gain set", "tuner config".
    pub what: &'static str,
    /// Prefix of their names that may be left out (`gains/table2` is also `table2`).
    pub short: &'static str,
    pub entries: &'static [(&'static str, &'static str)],
}

const SCENARIO_ENTRIES: [(&str, &str); 23] = {
    let [a, b, c, d, e] = embed_configs!("paper": "star", "infinity", "infinity-aligned", "star-robust", "infinity-robust");
    let [f, g, h, i] =
        embed_configs!("feedforward": "star", "star-robust", "infinity-aligned", "infinity-robust");
    let [j, k, l, m] = embed_configs!("robust-starts": "star-a", "star-b", "star-c", "star-d");
    let [n, o, p, q] =
        embed_configs!("type1": "star", "star-robust", "infinity-aligned", "infinity-robust");
    let [r, s, t, u] =
        embed_configs!("dynamic": "star", "star-robust", "infinity", "infinity-robust");
    let [v, w] = embed_configs!("estimator": "star-robust-noisy", "infinity-robust-noisy");
    [
        a, b, c, d, e, f, g, h, i, j, k, l, m, n, o, p, q, r, s, t, u, v, w,
    ]
};

const GAIN_ENTRIES: [(&str, &str); 31] = embed_configs!("gains":
    "table2", "tuned-star", "tuned-star-robust", "tuned-star-monte-carlo", "tuned-star-ff",
    "tuned-star-physics", "tuned-star-physics-ff", "tuned-star-held-out",
    "tuned-infinity", "tuned-infinity-monte-carlo", "tuned-infinity-ff", "tuned-infinity-physics",
    "tuned-infinity-physics-ff", "tuned-infinity-held-out",
    "type1-star-robust", "type1-star-monte-carlo", "type1-infinity-monte-carlo",
    "type1-star-held-out", "type1-infinity-held-out", "type1-star-physics", "type1-infinity-physics",
    "type1-star-physics-ff", "type1-infinity-physics-ff",
    "kanayama-star", "kanayama-star-monte-carlo", "kanayama-star-physics", "kanayama-star-held-out",
    "kanayama-infinity", "kanayama-infinity-monte-carlo", "kanayama-infinity-physics",
    "kanayama-infinity-held-out",
);

const TUNER_ENTRIES: [(&str, &str); 38] = embed_configs!("tune":
    "star", "star-de", "star-cma-es", "star-ff", "star-robust", "star-monte-carlo", "star-physics",
    "star-held-out", "star-physics-ff",
    "infinity", "infinity-de", "infinity-cma-es", "infinity-ff", "infinity-monte-carlo", "infinity-physics",
    "infinity-held-out", "infinity-physics-ff",
    "kanayama-star", "kanayama-star-monte-carlo", "kanayama-star-physics", "kanayama-star-held-out",
    "kanayama-infinity", "kanayama-infinity-monte-carlo", "kanayama-infinity-physics",
    "kanayama-infinity-held-out",
    "paper-star", "paper-star-pairwise", "paper-star-de", "paper-star-random",
    "type1-star-robust", "type1-star-monte-carlo", "type1-infinity-monte-carlo",
    "type1-star-held-out", "type1-infinity-held-out", "type1-star-physics", "type1-infinity-physics",
    "type1-star-physics-ff", "type1-infinity-physics-ff",
);

const CAMPAIGN_ENTRIES: [(&str, &str); 3] =
    embed_configs!("campaigns": "star-lockstep", "star-paced", "star-data-faults");

pub const SCENARIOS: Catalogue = Catalogue {
    what: "scenario",
    short: "",
    entries: &SCENARIO_ENTRIES,
};

pub const GAINS: Catalogue = Catalogue {
    what: "gain set",
    short: "gains/",
    entries: &GAIN_ENTRIES,
};

pub const TUNERS: Catalogue = Catalogue {
    what: "tuner config",
    short: "",
    entries: &TUNER_ENTRIES,
};

pub const CAMPAIGNS: Catalogue = Catalogue {
    what: "campaign",
    short: "campaigns/",
    entries: &CAMPAIGN_ENTRIES,
};

/// The scenario `it2track` runs when none is named.
pub const DEFAULT_SCENARIO: &str = "paper/star";

impl Catalogue {
    /// The names a user can give, as listed in messages.
    pub fn names(&self) -> Vec<&'static str> {
        self.entries
            .iter()
            .map(|(n, _)| n.strip_prefix(self.short).unwrap_or(n))
            .collect()
    }

    /// The embedded text of `name`, if there is one.
    pub fn embedded(&self, name: &str) -> Option<(&'static str, &'static str)> {
        self.entries
            .iter()
            .find(|(n, _)| *n == name || n.strip_prefix(self.short) == Some(name))
            .copied()
    }

    /// `name` as a file relative to `dir` if one exists there, else the embedded config of
    /// that name. `file` and `key` say where the name was given, for the error.
    pub fn locate(
        &self,
        name: &str,
        dir: &Path,
        file: &str,
        key: &str,
    ) -> Result<Located, ConfigError> {
        let path = dir.join(name);
        if path.is_file() {
            let text = std::fs::read_to_string(&path).map_err(|e| {
                ConfigError::new(file, key, format!("cannot read {}: {e}", path.display()))
            })?;
            return Ok(Located {
                text,
                origin: Origin::File(path),
            });
        }
        match self.embedded(name) {
            Some((full, text)) => Ok(Located {
                text: text.to_string(),
                origin: Origin::Embedded(full.to_string()),
            }),
            None => Err(ConfigError::new(
                file,
                key,
                format!(
                    "no file {} and no embedded {} named {name:?} (embedded: {})",
                    path.display(),
                    self.what,
                    self.names().join(", ")
                ),
            )),
        }
    }

    /// `name` given on the command line (`--config`, `--gains`): a file relative to the
    /// working directory, else an embedded config.
    pub fn locate_arg(&self, name: &str, flag: &str) -> Result<Located, ConfigError> {
        self.locate(name, Path::new("."), name, flag).map_err(|e| {
            let problem = if e.problem.starts_with("cannot read") {
                e.problem
            } else {
                format!(
                    "no such file, and no embedded {} of that name (embedded: {})",
                    self.what,
                    self.names().join(", ")
                )
            };
            ConfigError::new(name, flag, problem)
        })
    }
}

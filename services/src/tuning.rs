//! Tuner configs (TOML) and the objective a candidate gain set is scored on.

use crate::fuzzy::FisConfig;
use crate::gains::GainFile;
use crate::optimize::{Algorithm, Boundary, Optimizer, SearchBox, Settings};
use crate::scenario::{
    load_gain_file, parse_toml, ConfigError, ControllerSpec, Scenario, EMBEDDED_GAINS,
};
use crate::sim::{simulate, EpisodeResult};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Tuner configs compiled into the binary, by name.
pub const EMBEDDED_TUNERS: [(&str, &str); 14] = crate::embed_configs!("tune":
    "star", "star-de", "star-ff", "star-robust", "infinity", "infinity-de", "infinity-ff",
    "kanayama-star", "kanayama-infinity",
    "paper-star", "paper-star-pairwise", "paper-star-de", "paper-star-random",
    "type1-star-robust",
);

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunerSection {
    pub name: String,
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// Candidates per generation (the paper's n).
    #[serde(default = "default_population")]
    pub population: usize,
    /// The paper's 700 iterations.
    #[serde(default = "default_generations")]
    pub generations: usize,
}

fn default_seed() -> u64 {
    1
}
fn default_population() -> usize {
    20
}
fn default_generations() -> usize {
    700
}

/// A candidate placed in the initial population: a gain set (embedded name or file) or
/// the raw values.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StartPoint {
    GainSet(String),
    Values(Vec<f64>),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SearchSection {
    #[serde(default = "default_init")]
    pub init: [f64; 2],
    #[serde(default = "default_bounds")]
    pub bounds: [f64; 2],
    #[serde(default = "default_boundary")]
    pub boundary: Boundary,
    #[serde(default)]
    pub start: Vec<StartPoint>,
}

fn default_init() -> [f64; 2] {
    [-1.0, 1.0]
}
fn default_bounds() -> [f64; 2] {
    [-6.0, 6.0]
}
fn default_boundary() -> Boundary {
    Boundary::Clip
}

impl Default for SearchSection {
    fn default() -> Self {
        SearchSection {
            init: default_init(),
            bounds: default_bounds(),
            boundary: default_boundary(),
            start: Vec::new(),
        }
    }
}

/// Which controller's parameters are searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TunedController {
    /// The 24 Table II gains of each scenario's IT2 PID.
    #[default]
    It2Pid,
    /// Kanayama's k_x, k_y, k_theta, replacing each scenario's controller.
    Kanayama,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelLimit {
    /// Commanded wheel speed (m/s) above which the penalty starts.
    pub speed: f64,
    /// Penalty per (m/s)^2 of the largest excess.
    pub weight: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectiveTerm {
    /// Scenario file (relative to the tuner file) or embedded scenario name.
    pub config: String,
    #[serde(default = "default_weight")]
    pub weight: f64,
}

fn default_weight() -> f64 {
    1.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectiveSection {
    #[serde(default)]
    pub controller: TunedController,
    /// Added as `penalty * (unfinished fraction of the episode)` when a run diverges.
    #[serde(default = "default_divergence_penalty")]
    pub divergence_penalty: f64,
    pub wheel_limit: Option<WheelLimit>,
    /// Replaces the fuzzy-block options of every scenario's IT2 PID (for example
    /// `centre_spread = 0` to tune the type-1 controller on the same scenarios).
    pub fis: Option<FisConfig>,
    pub scenario: Vec<ObjectiveTerm>,
}

fn default_divergence_penalty() -> f64 {
    10.0
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunerFile {
    pub tuner: TunerSection,
    #[serde(default)]
    pub algorithm: Algorithm,
    #[serde(default)]
    pub search: SearchSection,
    pub objective: ObjectiveSection,
}

/// The weighted scenarios a candidate is scored on.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub controller: TunedController,
    pub terms: Vec<(Scenario, f64)>,
    pub divergence_penalty: f64,
    pub wheel_limit: Option<WheelLimit>,
}

/// A candidate's score and the episodes behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub cost: f64,
    pub episodes: Vec<EpisodeResult>,
}

impl Objective {
    pub fn dimension(&self) -> usize {
        self.parameter_names().len()
    }

    pub fn parameter_names(&self) -> &'static [&'static str] {
        self.terms[0].0.parameter_names()
    }

    /// Term `index`'s scenario with the candidate's parameters.
    pub fn scenario(&self, index: usize, candidate: &[f64]) -> Scenario {
        self.terms[index].0.with_parameters(candidate)
    }

    /// The cost of a candidate whose episodes ended as `episodes` (one per term, in
    /// order). Every backend scores through this.
    pub fn cost(&self, episodes: &[EpisodeResult]) -> f64 {
        let cost: f64 = self
            .terms
            .iter()
            .zip(episodes)
            .map(|((scenario, weight), e)| {
                let unfinished = 1.0 - e.metrics.steps as f64 / scenario.steps as f64;
                let mut term = e.metrics.mse.path;
                if e.diverged {
                    term += self.divergence_penalty * unfinished;
                }
                if let Some(limit) = self.wheel_limit {
                    let excess = (e.metrics.max_wheel_speed - limit.speed).max(0.0);
                    term += limit.weight * excess * excess;
                }
                weight * term
            })
            .sum();
        if cost.is_nan() {
            f64::INFINITY
        } else {
            cost
        }
    }

    /// Runs the candidate in-process on every term.
    pub fn evaluate(&self, candidate: &[f64]) -> Result<Evaluation, String> {
        let episodes = (0..self.terms.len())
            .map(|i| simulate(&self.scenario(i, candidate), |_| {}))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Evaluation {
            cost: self.cost(&episodes),
            episodes,
        })
    }
}

/// A validated tuner config.
#[derive(Debug, Clone)]
pub struct Tuning {
    pub file: TunerFile,
    /// The config text, kept in checkpoints so a resume needs nothing else.
    pub text: String,
    pub source: String,
    pub objective: Objective,
    pub start: Vec<Vec<f64>>,
}

fn error(file: &str, key: &str, problem: impl Into<String>) -> ConfigError {
    ConfigError {
        file: file.to_string(),
        key: key.to_string(),
        problem: problem.into(),
    }
}

/// A file next to the tuner file, else the name as given (embedded or relative to the
/// working directory).
fn beside(base: Option<&Path>, name: &str) -> String {
    match base.and_then(Path::parent) {
        Some(dir) if dir.join(name).exists() => dir.join(name).display().to_string(),
        _ => name.to_string(),
    }
}

impl Tuning {
    /// Reads a tuner config from `path`, or the embedded one of that name.
    pub fn load(path_or_name: &str) -> Result<Tuning, ConfigError> {
        let path = Path::new(path_or_name);
        if path.exists() {
            let text = std::fs::read_to_string(path)
                .map_err(|e| error(path_or_name, "file", format!("cannot read: {e}")))?;
            return Tuning::parse(&text, path_or_name, Some(path));
        }
        match EMBEDDED_TUNERS.iter().find(|(n, _)| *n == path_or_name) {
            Some((name, text)) => Tuning::parse(text, &format!("embedded:{name}"), None),
            None => {
                let known: Vec<&str> = EMBEDDED_TUNERS.iter().map(|(n, _)| *n).collect();
                Err(error(
                    path_or_name,
                    "file",
                    format!(
                        "no such file, and no embedded tuner config of that name (embedded: {})",
                        known.join(", ")
                    ),
                ))
            }
        }
    }

    /// Parses tuner text; `path` is where relative references resolve.
    pub fn parse(text: &str, label: &str, path: Option<&Path>) -> Result<Tuning, ConfigError> {
        let file: TunerFile = parse_toml(text, label)?;
        let fail = |key: &str, problem: String| error(label, key, problem);
        let t = &file.tuner;
        if !(4..=10_000).contains(&t.population) {
            return Err(fail(
                "tuner.population",
                format!("must be between 4 and 10000 (got {})", t.population),
            ));
        }
        if !(1..=1_000_000).contains(&t.generations) {
            return Err(fail(
                "tuner.generations",
                format!("must be between 1 and 1000000 (got {})", t.generations),
            ));
        }
        file.algorithm
            .validate()
            .map_err(|(k, p)| fail(&format!("algorithm.{k}"), p))?;
        let space = SearchBox {
            init: file.search.init,
            bounds: file.search.bounds,
            boundary: file.search.boundary,
        };
        space
            .validate()
            .map_err(|(k, p)| fail(&format!("search.{k}"), p))?;
        let o = &file.objective;
        if o.scenario.is_empty() {
            return Err(fail(
                "objective.scenario",
                "needs at least one [[objective.scenario]]".into(),
            ));
        }
        if !(o.divergence_penalty >= 0.0 && o.divergence_penalty.is_finite()) {
            return Err(fail(
                "objective.divergence_penalty",
                format!("must be finite and >= 0 (got {})", o.divergence_penalty),
            ));
        }
        if let Some(w) = o.wheel_limit {
            if !(w.speed > 0.0 && w.speed.is_finite() && w.weight >= 0.0 && w.weight.is_finite()) {
                return Err(fail(
                    "objective.wheel_limit",
                    format!("speed must be positive and weight >= 0, both finite (got {w:?})"),
                ));
            }
        }
        let mut terms = Vec::new();
        for (i, term) in o.scenario.iter().enumerate() {
            let key = format!("objective.scenario[{i}]");
            if !(term.weight > 0.0 && term.weight.is_finite()) {
                return Err(fail(
                    &format!("{key}.weight"),
                    format!("must be positive and finite (got {})", term.weight),
                ));
            }
            let scenario = Scenario::load(&beside(path, &term.config))
                .map_err(|e| fail(&format!("{key}.config"), e.to_string()))?;
            let mut scenario = scenario;
            if let (Some(options), ControllerSpec::It2Pid { fis, .. }) =
                (o.fis, &mut scenario.controller)
            {
                options.build().map_err(|p| fail("objective.fis", p))?;
                *fis = options;
            }
            let scenario = match (o.controller, &scenario.controller) {
                (TunedController::Kanayama, _) => scenario.with_kanayama(),
                (TunedController::It2Pid, ControllerSpec::It2Pid { .. }) => scenario,
                (TunedController::It2Pid, ControllerSpec::Kanayama(_)) => {
                    return Err(fail(
                        &format!("{key}.config"),
                        format!(
                            "{} has a kanayama controller; set objective.controller = \"kanayama\" to tune it",
                            term.config
                        ),
                    ))
                }
            };
            terms.push((scenario, term.weight));
        }
        let objective = Objective {
            controller: o.controller,
            terms,
            divergence_penalty: o.divergence_penalty,
            wheel_limit: o.wheel_limit,
        };
        let dimension = objective.dimension();
        let mut start = Vec::new();
        for (i, point) in file.search.start.iter().enumerate() {
            let key = format!("search.start[{i}]");
            let values = match point {
                StartPoint::Values(v) => v.clone(),
                StartPoint::GainSet(name) => {
                    let probe = objective.terms[0].0.clone();
                    let gain_file =
                        if let Some((_, text)) = EMBEDDED_GAINS.iter().find(|(n, _)| n == name) {
                            parse_toml::<GainFile>(text, name)?
                        } else {
                            load_gain_file(&PathBuf::from(beside(path, name)))
                                .map_err(|e| fail(&key, e.to_string()))?
                        };
                    probe
                        .with_gain_file(&gain_file)
                        .map_err(|e| fail(&key, format!("{name}: {e}")))?
                        .parameters()
                }
            };
            if values.len() != dimension || !values.iter().all(|v| v.is_finite()) {
                return Err(fail(
                    &key,
                    format!("needs {dimension} finite values (got {})", values.len()),
                ));
            }
            start.push(values);
        }
        if start.len() > t.population {
            return Err(fail(
                "search.start",
                format!("at most tuner.population = {} entries", t.population),
            ));
        }
        Ok(Tuning {
            file,
            text: text.to_string(),
            source: label.to_string(),
            objective,
            start,
        })
    }

    pub fn search_box(&self) -> SearchBox {
        SearchBox {
            init: self.file.search.init,
            bounds: self.file.search.bounds,
            boundary: self.file.search.boundary,
        }
    }

    /// A fresh optimiser for `seed`.
    pub fn optimizer(&self, seed: u64) -> Result<Optimizer, String> {
        let settings = Settings {
            algorithm: self.file.algorithm,
            space: self.search_box(),
            dimension: self.objective.dimension(),
            population_size: self.file.tuner.population,
            generations: self.file.tuner.generations,
            seed,
        };
        Optimizer::new(settings, self.start.clone())
    }
}

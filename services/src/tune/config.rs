//! Tuner configs (TOML): the search, the algorithm and the objective's scenarios.

use super::objective::{Objective, TunedController, WheelLimit};
use super::optimize::{Algorithm, Boundary, Optimizer, Schedule, SearchBox, Settings};
use crate::config::error::{only_keys, parse, ConfigError, RangeTable, Whole};
use crate::config::gain_file::GainFile;
use crate::config::scenario::{ControllerSpec, Scenario};
use crate::config::source::{Origin, TUNERS};
use crate::model::fuzzy::FisConfig;
use crate::model::Invalid;
use serde::{Deserialize, Serialize};

pub const POPULATION: Whole = Whole::new(4, 10_000);
pub const GENERATIONS: Whole = Whole::new(1, 1_000_000);

const RANGES: RangeTable = &[
    ("tuner.population", POPULATION),
    ("tuner.generations", GENERATIONS),
];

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
    pub algorithm: AlgorithmSection,
    #[serde(default)]
    pub search: SearchSection,
    pub objective: ObjectiveSection,
}

/// `[algorithm]` as written: every algorithm's keys, of which a kind takes its own.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlgorithmSection {
    #[serde(default)]
    pub kind: AlgorithmKind,
    pub schedule: Option<Schedule>,
    pub gamma: Option<f64>,
    pub alpha: Option<f64>,
    pub beta0: Option<f64>,
    pub beta_min: Option<f64>,
    pub alpha_decay: Option<bool>,
    pub weight: Option<f64>,
    pub crossover: Option<f64>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmKind {
    #[default]
    Firefly,
    DifferentialEvolution,
    Random,
}

impl AlgorithmSection {
    fn build(&self) -> Result<Algorithm, (String, String)> {
        let (name, keys): (&str, &[&str]) = match self.kind {
            AlgorithmKind::Firefly => (
                "firefly",
                &[
                    "schedule",
                    "gamma",
                    "alpha",
                    "beta0",
                    "beta_min",
                    "alpha_decay",
                ],
            ),
            AlgorithmKind::DifferentialEvolution => {
                ("differential-evolution", &["weight", "crossover"])
            }
            AlgorithmKind::Random => ("random", &[]),
        };
        only_keys(self, "algorithm", &format!("{name} algorithm"), keys)
            .map_err(|p| (p.key, p.problem))?;
        let Algorithm::Firefly { gamma, alpha, .. } = Algorithm::default() else {
            unreachable!("the default algorithm is the firefly")
        };
        let Algorithm::DifferentialEvolution { weight, crossover } = Algorithm::DE_DEFAULT else {
            unreachable!("DE_DEFAULT is differential evolution")
        };
        let algorithm = match self.kind {
            AlgorithmKind::Firefly => Algorithm::Firefly {
                schedule: self.schedule.unwrap_or(Schedule::Yang),
                gamma: self.gamma.unwrap_or(gamma),
                alpha: self.alpha.unwrap_or(alpha),
                beta0: self.beta0,
                beta_min: self.beta_min,
                alpha_decay: self.alpha_decay,
            },
            AlgorithmKind::DifferentialEvolution => Algorithm::DifferentialEvolution {
                weight: self.weight.unwrap_or(weight),
                crossover: self.crossover.unwrap_or(crossover),
            },
            AlgorithmKind::Random => Algorithm::Random,
        };
        algorithm
            .validate()
            .map_err(|(k, p)| (format!("algorithm.{k}"), p))?;
        Ok(algorithm)
    }
}

/// A validated tuner config.
#[derive(Debug, Clone)]
pub struct Tuning {
    pub file: TunerFile,
    pub algorithm: Algorithm,
    /// The config text, kept in checkpoints so a resume needs nothing else.
    pub text: String,
    pub source: String,
    pub objective: Objective,
    pub start: Vec<Vec<f64>>,
}

impl Tuning {
    /// A tuner config named on the command line: a file, or an embedded config's name.
    pub fn load(path_or_name: &str) -> Result<Tuning, ConfigError> {
        let located = TUNERS.locate_arg(path_or_name, "--config")?;
        Tuning::parse(&located.text, &located.origin)
    }

    /// Parses tuner text; relative references resolve against the working directory.
    pub fn from_toml(text: &str, label: &str) -> Result<Tuning, ConfigError> {
        Tuning::parse(text, &Origin::Embedded(label.to_string()))
    }

    /// Parses tuner text from `origin`, against whose directory relative references resolve.
    pub fn parse(text: &str, origin: &Origin) -> Result<Tuning, ConfigError> {
        let label = origin.label();
        let file: TunerFile = parse(text, &label, RANGES)?;
        let fail = |key: &str, problem: String| ConfigError::new(&label, key, problem);
        let t = &file.tuner;
        POPULATION
            .check(t.population as u64)
            .map_err(|p| fail("tuner.population", p))?;
        GENERATIONS
            .check(t.generations as u64)
            .map_err(|p| fail("tuner.generations", p))?;
        let algorithm = file.algorithm.build().map_err(|(k, p)| fail(&k, p))?;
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
            let mut scenario =
                Scenario::locate(&term.config, origin.dir(), &label, &format!("{key}.config"))?;
            if let (Some(options), ControllerSpec::It2Pid { fis, .. }) =
                (o.fis, &mut scenario.controller)
            {
                options.build().map_err(|p| fail("objective.fis", p.0))?;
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
                    objective.candidate_of(GainFile::locate(name, origin.dir(), &label, &key)?)?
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
            algorithm,
            text: text.to_string(),
            source: label,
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
    pub fn optimizer(&self, seed: u64) -> Result<Optimizer, Invalid> {
        let settings = Settings {
            algorithm: self.algorithm,
            space: self.search_box(),
            dimension: self.objective.dimension(),
            population_size: self.file.tuner.population,
            generations: self.file.tuner.generations,
            seed,
        };
        Optimizer::new(settings, self.start.clone())
    }
}

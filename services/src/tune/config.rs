//! Tuner configs (TOML): the search, the algorithm and the objective's scenarios.

use super::monte_carlo::{draw, Aggregate, PhysicsSpread, Spread};
use super::objective::{MonteCarloTerm, Objective, TunedController, WheelLimit};
use super::optimize::{Algorithm, Boundary, Optimizer, Schedule, SearchBox, Settings, POPULATION};
use crate::config::error::{only_keys, parse, ConfigError, RangeTable, Whole};
use crate::config::gain_file::GainFile;
use crate::config::scenario::{ControllerSpec, Scenario};
use crate::config::source::{Origin, TUNERS};
use crate::config::zenoh::ZenohSection;
use crate::model::fuzzy::FisConfig;
use crate::model::plant::PlantModel;
use crate::model::Invalid;
use crate::sim::simulate;
use serde::{Deserialize, Serialize};

pub const GENERATIONS: Whole = Whole::new(1, 1_000_000);

const RANGES: RangeTable = &[
    ("tuner.population", POPULATION),
    ("tuner.generations", GENERATIONS),
    ("algorithm.population", POPULATION),
    ("objective.monte_carlo.draws", DRAWS),
    ("objective.monte_carlo.seed", Whole::new(0, u64::MAX)),
    (
        "objective.monte_carlo.validation_seed",
        Whole::new(0, u64::MAX),
    ),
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
    #[serde(default = "default_init", with = "crate::config::arrays")]
    pub init: [f64; 2],
    #[serde(default = "default_bounds", with = "crate::config::arrays")]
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
    /// Sets `[controller] feed_forward` of every scenario's IT2 PID.
    pub feed_forward: Option<bool>,
    pub scenario: Vec<ObjectiveTerm>,
    /// Random draws around one scenario, summed up into one weighted term.
    pub monte_carlo: Option<MonteCarloSection>,
}

/// `[objective.monte_carlo]`: draws around `config`, the same for every candidate, and as
/// many held-out draws from `validation_seed` that the search never sees.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MonteCarloSection {
    pub config: String,
    #[serde(default = "default_draws")]
    pub draws: u64,
    #[serde(default = "default_draw_seed")]
    pub seed: u64,
    /// Default: `seed + 1`.
    pub validation_seed: Option<u64>,
    #[serde(default = "default_position_spread")]
    pub position_spread: f64,
    #[serde(default = "default_heading_spread")]
    pub heading_spread: f64,
    #[serde(default = "default_true")]
    pub random_phase: bool,
    #[serde(default)]
    pub wheel_scale_spread: f64,
    #[serde(default)]
    pub wheelbase_spread: f64,
    #[serde(default)]
    pub pose_noise_std: f64,
    /// Ranges of the robot's physics, for a scenario on the dynamic plant.
    #[serde(default)]
    pub physics: PhysicsSpread,
    #[serde(default)]
    pub aggregate: Aggregate,
    /// The quantile, or where CVaR's tail starts.
    #[serde(default = "default_level")]
    pub level: f64,
    #[serde(default = "default_weight")]
    pub weight: f64,
}

fn default_draws() -> u64 {
    32
}
fn default_draw_seed() -> u64 {
    1
}
fn default_position_spread() -> f64 {
    0.2
}
fn default_heading_spread() -> f64 {
    0.3
}
fn default_true() -> bool {
    true
}
fn default_level() -> f64 {
    0.9
}

/// Monte Carlo draws a term may have.
pub const DRAWS: Whole = Whole::new(1, 100_000);

/// The Monte Carlo term of `m` around `base`, checked.
fn monte_carlo_term(
    m: &MonteCarloSection,
    base: Scenario,
) -> Result<MonteCarloTerm, (String, String)> {
    let fail = |key: &str, problem: String| Err((key.to_string(), problem));
    DRAWS.check(m.draws).map_err(|p| ("draws".to_string(), p))?;
    for (key, v) in [
        ("position_spread", m.position_spread),
        ("heading_spread", m.heading_spread),
        ("pose_noise_std", m.pose_noise_std),
    ] {
        if !(v >= 0.0 && v.is_finite()) {
            return fail(key, format!("must be finite and >= 0 (got {v})"));
        }
    }
    for (key, v) in [
        ("wheel_scale_spread", m.wheel_scale_spread),
        ("wheelbase_spread", m.wheelbase_spread),
    ] {
        if !(0.0..1.0).contains(&v) {
            return fail(key, format!("must be in [0, 1) (got {v})"));
        }
    }
    if !(m.level > 0.0 && m.level < 1.0) {
        return fail("level", format!("must be in (0, 1) (got {})", m.level));
    }
    if !(m.weight > 0.0 && m.weight.is_finite()) {
        return fail(
            "weight",
            format!("must be positive and finite (got {})", m.weight),
        );
    }
    m.physics
        .validate()
        .map_err(|(k, p)| (format!("physics.{k}"), p))?;
    if !m.physics.is_empty() && base.plant.model != PlantModel::Dynamic {
        return fail(
            "physics",
            format!(
                "ranges of the robot's physics need a dynamic plant, and {} has [plant] model = \"kinematic\"",
                m.config
            ),
        );
    }
    let spread = m.spread();
    let draws = |seed: u64| {
        (0..m.draws)
            .map(|i| draw(&base, &spread, seed, i))
            .collect()
    };
    Ok(MonteCarloTerm {
        draws: hardest_first(draws(m.seed)),
        validation: draws(m.validation_seed.unwrap_or(m.seed.wrapping_add(1))),
        centre: base,
        spread,
        aggregate: m.aggregate,
        level: m.level,
        weight: m.weight,
    })
}

impl MonteCarloSection {
    fn spread(&self) -> Spread {
        let m = self;
        Spread {
            position: m.position_spread,
            heading: m.heading_spread,
            random_phase: m.random_phase,
            wheel_scale: m.wheel_scale_spread,
            wheelbase: m.wheelbase_spread,
            pose_noise_std: m.pose_noise_std,
            physics: m.physics,
        }
    }
}

/// The draws ordered by the cost of their own scenario's gains, highest first. The worst draws
/// are much the same for any good gain set, so a trial scored in this order passes its bound
/// (`Optimizer::bounds`) after a few of them; every aggregate is independent of the order.
fn hardest_first(draws: Vec<Scenario>) -> Vec<Scenario> {
    let cost = |s: &Scenario| match simulate(s) {
        Ok(e) if !e.diverged => e.metrics.mse.path,
        _ => f64::INFINITY,
    };
    let mut keyed: Vec<(f64, Scenario)> = draws.into_iter().map(|s| (cost(&s), s)).collect();
    keyed.sort_by(|a, b| b.0.total_cmp(&a.0));
    keyed.into_iter().map(|(_, s)| s).collect()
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
    /// Where the tuning workers are, for `tune --workers-at`.
    #[serde(default)]
    pub zenoh: ZenohSection,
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
    pub sigma0: Option<f64>,
    pub population: Option<usize>,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AlgorithmKind {
    #[default]
    Firefly,
    DifferentialEvolution,
    Random,
    CmaEs,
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
            AlgorithmKind::CmaEs => ("cma-es", &["sigma0", "population"]),
        };
        only_keys(self, "algorithm", &format!("{name} algorithm"), keys)
            .map_err(|p| (p.key, p.problem))?;
        let Algorithm::Firefly { gamma, alpha, .. } = Algorithm::default() else {
            unreachable!("the default algorithm is the firefly")
        };
        let Algorithm::DifferentialEvolution { weight, crossover } = Algorithm::DE_DEFAULT else {
            unreachable!("DE_DEFAULT is differential evolution")
        };
        let Algorithm::CmaEs { sigma0, .. } = Algorithm::CMA_ES_DEFAULT else {
            unreachable!("CMA_ES_DEFAULT is CMA-ES")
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
            AlgorithmKind::CmaEs => Algorithm::CmaEs {
                sigma0: self.sigma0.unwrap_or(sigma0),
                population: self.population,
            },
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

/// The search's start points: values, or gain sets turned into candidates; at most one per
/// member of the population.
fn start_points(
    file: &TunerFile,
    objective: &Objective,
    origin: &Origin,
) -> Result<Vec<Vec<f64>>, ConfigError> {
    let label = origin.label();
    let fail = |key: &str, problem: String| ConfigError::new(&label, key, problem);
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
    if start.len() > file.tuner.population {
        return Err(fail(
            "search.start",
            format!(
                "at most tuner.population = {} entries",
                file.tuner.population
            ),
        ));
    }
    Ok(start)
}

/// Scenario `name` of the objective as it scores it: its fuzzy options, feed-forward and
/// controller replaced; one that sets external services is refused.
fn objective_scenario(
    o: &ObjectiveSection,
    name: &str,
    key: &str,
    origin: &Origin,
) -> Result<Scenario, ConfigError> {
    let label = origin.label();
    let fail = |key: &str, problem: String| ConfigError::new(&label, key, problem);
    let mut scenario = Scenario::locate(name, origin.dir(), &label, key)?;
    if let Some(service) = scenario.services.keys().next() {
        return Err(fail(
            key,
            format!(
                "{name} sets [services.{service}], which the tuner does not run: every \
                 backend evaluates the built-in services; drop the table, or tune on a \
                 robot with dynamics with [plant] model = \"dynamic\""
            ),
        ));
    }
    if let (Some(options), ControllerSpec::It2Pid { fis, .. }) = (o.fis, &mut scenario.controller) {
        options.build().map_err(|p| fail("objective.fis", p.0))?;
        *fis = options;
    }
    if let (Some(on), ControllerSpec::It2Pid { feed_forward, .. }) =
        (o.feed_forward, &mut scenario.controller)
    {
        *feed_forward = on;
    }
    match (o.controller, &scenario.controller) {
        (TunedController::Kanayama, _) => Ok(scenario.with_kanayama()),
        (TunedController::It2Pid, ControllerSpec::It2Pid { .. }) => Ok(scenario),
        (TunedController::It2Pid, ControllerSpec::Kanayama(_)) => Err(fail(
            key,
            format!(
                "{name} has a kanayama controller; set objective.controller = \"kanayama\" to tune it"
            ),
        )),
    }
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
        file.zenoh
            .validate()
            .map_err(|(k, p)| fail(&format!("zenoh.{k}"), p))?;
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
        if o.controller == TunedController::Kanayama {
            for (key, set) in [
                ("objective.fis", o.fis.is_some()),
                ("objective.feed_forward", o.feed_forward.is_some()),
            ] {
                if set {
                    return Err(fail(
                        key,
                        "applies to the IT2 PID, not to objective.controller = \"kanayama\"".into(),
                    ));
                }
            }
        }
        let prepare = |name: &str, key: &str| objective_scenario(o, name, key, origin);
        let mut terms = Vec::new();
        for (i, term) in o.scenario.iter().enumerate() {
            let key = format!("objective.scenario[{i}]");
            if !(term.weight > 0.0 && term.weight.is_finite()) {
                return Err(fail(
                    &format!("{key}.weight"),
                    format!("must be positive and finite (got {})", term.weight),
                ));
            }
            terms.push((
                prepare(&term.config, &format!("{key}.config"))?,
                term.weight,
            ));
        }
        let monte_carlo = match &o.monte_carlo {
            None => None,
            Some(m) => Some(
                monte_carlo_term(m, prepare(&m.config, "objective.monte_carlo.config")?)
                    .map_err(|(k, p)| fail(&format!("objective.monte_carlo.{k}"), p))?,
            ),
        };
        let objective = Objective {
            controller: o.controller,
            terms,
            monte_carlo,
            divergence_penalty: o.divergence_penalty,
            wheel_limit: o.wheel_limit,
        };
        let start = start_points(&file, &objective, origin)?;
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::source::SCENARIOS;

    fn tuner(algorithm: &str) -> String {
        format!(
            "[tuner]\nname = \"t\"\n[algorithm]\n{algorithm}\n\
             [[objective.scenario]]\nconfig = \"paper/star\"\n"
        )
    }

    #[test]
    fn cma_es_takes_its_step_size_and_population() {
        let t = Tuning::from_toml(&tuner("kind = \"cma-es\""), "t.toml").unwrap();
        assert_eq!(t.algorithm, Algorithm::CMA_ES_DEFAULT);
        let text = tuner("kind = \"cma-es\"\nsigma0 = 0.1\npopulation = 40");
        let t = Tuning::from_toml(&text, "t.toml").unwrap();
        assert_eq!(
            t.algorithm,
            Algorithm::CmaEs {
                sigma0: 0.1,
                population: Some(40)
            }
        );
    }

    #[test]
    fn the_cma_es_examples_search_their_de_counterparts_objective_on_the_same_budget() {
        for path in ["star", "infinity"] {
            let cma = Tuning::load(&format!("tune/{path}-cma-es")).unwrap();
            let de = Tuning::load(&format!("tune/{path}-de")).unwrap();
            assert_eq!(cma.algorithm, Algorithm::CMA_ES_DEFAULT);
            assert_eq!(cma.file.objective, de.file.objective);
            assert_eq!(cma.start, de.start);
            let budget = |t: &Tuning| t.file.tuner.population * t.file.tuner.generations;
            assert_eq!(budget(&cma), budget(&de));
        }
    }

    #[test]
    fn a_malformed_cma_es_section_names_its_key() {
        for (algorithm, expected) in [
            (
                "weight = 0.5",
                "algorithm.weight: not a key of the cma-es algorithm (its keys: sigma0, population)",
            ),
            ("sigma0 = 0.0", "algorithm.sigma0: out of range (got 0)"),
            ("sigma0 = -0.2", "algorithm.sigma0: out of range (got -0.2)"),
            ("sigma0 = nan", "algorithm.sigma0: out of range (got NaN)"),
            ("sigma0 = inf", "algorithm.sigma0: out of range (got inf)"),
            (
                "population = 2",
                "algorithm.population: must be a whole number from 4 to 10,000 (got 2)",
            ),
            (
                "population = -3",
                "algorithm.population: expected a whole number from 4 to 10,000, got -3",
            ),
            ("lambda = 10", "algorithm.lambda: unknown key"),
        ] {
            let text = tuner(&format!("kind = \"cma-es\"\n{algorithm}"));
            let e = Tuning::from_toml(&text, "t.toml").unwrap_err().to_string();
            assert!(e.contains(expected), "{algorithm}: {e}");
            assert!(e.contains("t.toml"), "{e}");
        }
    }

    #[test]
    fn every_embedded_scenario_loads() {
        for name in SCENARIOS.names() {
            if let Err(e) = Scenario::load(name) {
                panic!("{name}: {e}");
            }
        }
    }

    #[test]
    fn the_physics_tuners_draw_robots_in_their_ranges_on_the_dynamic_plant() {
        for name in ["tune/star-physics", "tune/infinity-physics"] {
            let tuning = Tuning::load(name).unwrap();
            let m = tuning.objective.monte_carlo.as_ref().unwrap();
            let ranges = tuning.file.objective.monte_carlo.as_ref().unwrap().physics;
            let frictions: Vec<f64> = m.draws.iter().map(|s| s.plant.robot().friction).collect();
            for s in m.draws.iter().chain(&m.validation) {
                assert_eq!(s.plant.model, PlantModel::Dynamic, "{name}");
                let robot = s.plant.robot();
                for (value, (key, range)) in [
                    robot.friction,
                    robot.force_limit,
                    robot.payload_mass,
                    robot.actuator_gain,
                ]
                .into_iter()
                .zip(ranges.ranges())
                {
                    let [low, high] = range.unwrap();
                    assert!((low..=high).contains(&value), "{name}: {key} {value}");
                }
            }
            assert!(frictions.iter().any(|f| *f != frictions[0]), "{name}");
        }
    }
}

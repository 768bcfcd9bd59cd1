//! Scenario files (TOML): parsing, validation and the embedded paper experiments.

use crate::controller::{Controller, DerivativeStart, It2Pid, KanayamaGains};
use crate::disturbance::DisturbanceConfig;
use crate::fuzzy::FisConfig;
use crate::gains::{GainFile, Gains, GAIN_NAMES, KANAYAMA_GAIN_NAMES};
use crate::metrics::Mse;
use crate::plant::PlantConfig;
use crate::trajectory::{Reference, Trajectory};
use crate::validate::Limits;
use it2track_types::Pose;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A problem with a config file, naming the file, the key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {problem}")]
pub struct ConfigError {
    pub file: String,
    pub key: String,
    pub problem: String,
}

/// `("DIR/NAME", contents of configs/DIR/NAME.toml)` for each name.
#[macro_export]
macro_rules! embed_configs {
    ($dir:literal: $($name:literal),* $(,)?) => {
        [$((
            concat!($dir, "/", $name),
            include_str!(concat!("../../configs/", $dir, "/", $name, ".toml")),
        )),*]
    };
}

/// Scenario files compiled into the binary, by name.
pub const EMBEDDED_SCENARIOS: [(&str, &str); 15] = {
    let [a, b, c, d, e] = embed_configs!("paper": "star", "infinity", "infinity-aligned", "star-robust", "infinity-robust");
    let [f, g, h, i] =
        embed_configs!("feedforward": "star", "star-robust", "infinity-aligned", "infinity-robust");
    let [j, k, l, m] = embed_configs!("robust-starts": "star-a", "star-b", "star-c", "star-d");
    let [n, o] = embed_configs!("type1": "star", "star-robust");
    [a, b, c, d, e, f, g, h, i, j, k, l, m, n, o]
};

/// Gain sets compiled into the binary, by name (without the `gains/` directory).
pub const EMBEDDED_GAINS: [(&str, &str); 9] = [
    ("table2", include_str!("../../configs/gains/table2.toml")),
    (
        "tuned-star",
        include_str!("../../configs/gains/tuned-star.toml"),
    ),
    (
        "tuned-star-robust",
        include_str!("../../configs/gains/tuned-star-robust.toml"),
    ),
    (
        "type1-star-robust",
        include_str!("../../configs/gains/type1-star-robust.toml"),
    ),
    (
        "tuned-infinity",
        include_str!("../../configs/gains/tuned-infinity.toml"),
    ),
    (
        "tuned-star-ff",
        include_str!("../../configs/gains/tuned-star-ff.toml"),
    ),
    (
        "tuned-infinity-ff",
        include_str!("../../configs/gains/tuned-infinity-ff.toml"),
    ),
    (
        "kanayama-star",
        include_str!("../../configs/gains/kanayama-star.toml"),
    ),
    (
        "kanayama-infinity",
        include_str!("../../configs/gains/kanayama-infinity.toml"),
    ),
];

/// The scenario `it2track` runs when none is named.
pub const DEFAULT_SCENARIO: &str = "paper/star";

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioSection {
    pub name: String,
    pub steps: u64,
    #[serde(default = "default_period")]
    pub period: f64,
    /// `[x, y, theta]` at tick 0.
    pub initial_pose: [f64; 3],
    /// The episode stops as diverged once the position error exceeds this (m).
    #[serde(default = "default_divergence_limit")]
    pub divergence_limit: f64,
    /// How long the orchestrator waits for a tick to complete before it takes the tick as
    /// lost (a sample dropped or refused) and sends the next (ms).
    #[serde(default = "default_tick_deadline_ms")]
    pub tick_deadline_ms: u64,
}

fn default_tick_deadline_ms() -> u64 {
    1000
}

fn default_period() -> f64 {
    0.1
}

fn default_divergence_limit() -> f64 {
    10.0
}

/// A gain set: the name of an embedded one or a file path (relative to the scenario
/// file), or the 24 gains inline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GainsRef {
    Named(String),
    Inline(BTreeMap<String, f64>),
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ControllerSection {
    It2Pid {
        gains: GainsRef,
        #[serde(default)]
        fis: FisConfig,
        #[serde(default = "default_derivative_start")]
        derivative_start: DerivativeStart,
        /// Add the reference's own wheel speeds to the command (not in the paper).
        #[serde(default)]
        feed_forward: bool,
    },
    Kanayama {
        #[serde(default)]
        gains: KanayamaGains,
    },
}

fn default_derivative_start() -> DerivativeStart {
    DerivativeStart::Zero
}

/// When the orchestrator restarts a service that exited or hung.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    /// After a crash, a non-zero exit or a hang.
    #[default]
    OnFailure,
    /// After any exit during the run, a clean one too.
    Always,
}

/// How the orchestrator provides one service: its own `it2track service NAME` unless told
/// otherwise, and how it supervises it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServiceSpec {
    /// Program and arguments to start instead (a driver in any language).
    pub command: Option<Vec<String>>,
    /// Extra arguments after `command`.
    pub args: Vec<String>,
    /// Extra environment variables.
    pub env: BTreeMap<String, String>,
    /// Started by someone else (hardware): the orchestrator waits for it and paces the clock.
    pub external: bool,
    /// Default on-failure; an external service cannot be restarted.
    pub restart: Option<RestartPolicy>,
    /// Restarts allowed within `restart_window_s`; the next failure is for good.
    pub max_restarts: u32,
    pub restart_window_s: f64,
    /// Delay before a restart; it doubles with each earlier restart in the window, up to
    /// [`MAX_RESTART_DELAY_MS`].
    pub restart_delay_ms: u64,
    /// A service whose heartbeats stop for this long is hung: killed and restarted. 0 turns
    /// hang detection off; a service that never sends heartbeats is not checked.
    pub deadline_ms: u64,
    /// When the service fails for good: true stops the run with an error, false ends the
    /// episode early and reports it incomplete.
    pub required: bool,
}

/// Longest delay before a restart.
pub const MAX_RESTART_DELAY_MS: u64 = 5000;

impl Default for ServiceSpec {
    fn default() -> Self {
        ServiceSpec {
            command: None,
            args: Vec::new(),
            env: BTreeMap::new(),
            external: false,
            restart: None,
            max_restarts: 5,
            restart_window_s: 60.0,
            restart_delay_ms: 50,
            deadline_ms: 1000,
            required: true,
        }
    }
}

impl ServiceSpec {
    pub fn restart_policy(&self) -> RestartPolicy {
        match (self.external, self.restart) {
            (true, _) => RestartPolicy::Never,
            (false, policy) => policy.unwrap_or_default(),
        }
    }

    /// The delay before a restart that follows `earlier` restarts within the window.
    pub fn restart_delay(&self, earlier: u32) -> std::time::Duration {
        let factor = 1u64 << earlier.min(16);
        std::time::Duration::from_millis(
            self.restart_delay_ms
                .saturating_mul(factor)
                .min(MAX_RESTART_DELAY_MS),
        )
    }

    fn validate(&self) -> Result<(), (&'static str, String)> {
        match (&self.command, self.external) {
            (Some(c), _) if c.is_empty() || c[0].is_empty() => {
                return Err(("command", "must name a program".into()))
            }
            (Some(_), true) => {
                return Err((
                    "command",
                    "an external service is not started, so it takes no command".into(),
                ))
            }
            _ => {}
        }
        if self.external && self.restart.is_some_and(|r| r != RestartPolicy::Never) {
            return Err((
                "restart",
                "an external service is not started by the orchestrator, so it cannot be restarted"
                    .into(),
            ));
        }
        if self.max_restarts > 1000 {
            return Err((
                "max_restarts",
                format!("must be at most 1000 (got {})", self.max_restarts),
            ));
        }
        if !(self.restart_window_s > 0.0 && self.restart_window_s.is_finite()) {
            return Err((
                "restart_window_s",
                format!("must be positive (got {})", self.restart_window_s),
            ));
        }
        if self.restart_delay_ms > MAX_RESTART_DELAY_MS {
            return Err((
                "restart_delay_ms",
                format!(
                    "must be at most {MAX_RESTART_DELAY_MS} (got {})",
                    self.restart_delay_ms
                ),
            ));
        }
        let shortest = 2 * it2track_types::messages::HEARTBEAT_INTERVAL_MS;
        if self.deadline_ms != 0 && self.deadline_ms < shortest {
            return Err((
                "deadline_ms",
                format!(
                    "must be 0 (off) or at least {shortest}, two heartbeat intervals (got {})",
                    self.deadline_ms
                ),
            ));
        }
        Ok(())
    }
}

/// A process fault the orchestrator injects, once, just before it sends `tick`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProcessFault {
    pub service: String,
    pub action: FaultAction,
    pub tick: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultAction {
    /// SIGKILL: a crash.
    Kill,
    /// SIGSTOP: a hang, found by the heartbeat deadline.
    Stop,
}

/// The paper's reported values for this experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperValues {
    pub source: String,
    pub mse: Mse,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ScenarioFile {
    pub scenario: ScenarioSection,
    pub trajectory: Trajectory,
    #[serde(default)]
    pub plant: PlantConfig,
    pub controller: ControllerSection,
    #[serde(default)]
    pub disturbance: DisturbanceConfig,
    /// What receivers accept.
    #[serde(default)]
    pub limits: Limits,
    pub paper: Option<PaperValues>,
    #[serde(default)]
    pub services: BTreeMap<String, ServiceSpec>,
    /// Process faults to inject (`[[faults]]`).
    #[serde(default)]
    pub faults: Vec<ProcessFault>,
}

/// The controller with its gains resolved.
#[allow(clippy::large_enum_variant)] // built once per episode
#[derive(Debug, Clone, PartialEq)]
pub enum ControllerSpec {
    It2Pid {
        gains: Gains,
        fis: FisConfig,
        derivative_start: DerivativeStart,
        feed_forward: bool,
    },
    Kanayama(KanayamaGains),
}

/// A validated scenario, ready to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    /// Where it came from: a path, or `embedded:NAME`.
    pub source: String,
    pub steps: u64,
    pub period: f64,
    pub initial_pose: Pose,
    pub divergence_limit: f64,
    pub tick_deadline_ms: u64,
    pub trajectory: Trajectory,
    pub plant: PlantConfig,
    pub controller: ControllerSpec,
    pub disturbance: DisturbanceConfig,
    pub limits: Limits,
    pub paper: Option<PaperValues>,
    /// The reducer recorded in the gain file's provenance, if any.
    pub gains_reducer: Option<String>,
    /// How services are provided and supervised, where not by default.
    pub services: BTreeMap<String, ServiceSpec>,
    pub faults: Vec<ProcessFault>,
}

/// Where relative references in a config resolve.
#[derive(Debug, Clone)]
enum Origin {
    File(PathBuf),
    Embedded(String),
}

impl Origin {
    fn label(&self) -> String {
        match self {
            Origin::File(p) => p.display().to_string(),
            Origin::Embedded(n) => format!("embedded:{n}"),
        }
    }
}

fn error(file: &str, key: &str, problem: impl Into<String>) -> ConfigError {
    ConfigError {
        file: file.to_string(),
        key: key.to_string(),
        problem: problem.into(),
    }
}

pub(crate) fn parse_toml<T: serde::de::DeserializeOwned>(
    text: &str,
    file: &str,
) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        // Serde names the offending key in backticks; syntax errors name none.
        let names_key = ["unknown field", "unknown variant", "missing field"]
            .iter()
            .any(|p| e.message().starts_with(p));
        let key = names_key
            .then(|| e.message().split('`').nth(1))
            .flatten()
            .unwrap_or("toml");
        let location = e
            .span()
            .map(|s| {
                let line = text[..s.start.min(text.len())].matches('\n').count() + 1;
                format!("line {line}: ")
            })
            .unwrap_or_default();
        error(file, key, format!("{location}{}", e.message().trim()))
    })
}

/// Loads a gain-set file from disk; its gains are checked against the controller they are applied to.
pub fn load_gain_file(path: &Path) -> Result<GainFile, ConfigError> {
    let label = path.display().to_string();
    let text = std::fs::read_to_string(path)
        .map_err(|e| error(&label, "file", format!("cannot read: {e}")))?;
    parse_toml(&text, &label)
}

/// A gain file by path, or an embedded gain set by name.
pub fn gain_file(path_or_name: &str) -> Result<GainFile, ConfigError> {
    let path = Path::new(path_or_name);
    if path.exists() {
        return load_gain_file(path);
    }
    match EMBEDDED_GAINS.iter().find(|(n, _)| *n == path_or_name) {
        Some((name, text)) => parse_toml(text, &format!("embedded:gains/{name}")),
        None => Err(error(
            path_or_name,
            "file",
            format!(
                "no such file, and no embedded gain set of that name (embedded: {})",
                EMBEDDED_GAINS
                    .iter()
                    .map(|(n, _)| *n)
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        )),
    }
}

/// Splits a `key: problem` message into a [`ConfigError`] of `file`.
pub fn keyed_error(file: &str, message: &str) -> ConfigError {
    let (key, problem) = message.split_once(": ").unwrap_or(("gains", message));
    error(file, key, problem)
}

fn resolve_gains(reference: &GainsRef, origin: &Origin) -> Result<(GainFile, String), ConfigError> {
    let label = origin.label();
    match reference {
        GainsRef::Inline(map) => Ok((
            GainFile {
                provenance: toml::Table::new(),
                gains: map.clone(),
            },
            label,
        )),
        GainsRef::Named(name) => {
            if let Some((_, text)) = EMBEDDED_GAINS.iter().find(|(n, _)| n == name) {
                let embedded = format!("embedded:gains/{name}");
                return Ok((parse_toml(text, &embedded)?, embedded));
            }
            let path = match origin {
                Origin::File(p) => p.parent().unwrap_or(Path::new(".")).join(name),
                Origin::Embedded(_) => PathBuf::from(name),
            };
            if !path.exists() {
                let known: Vec<&str> = EMBEDDED_GAINS.iter().map(|(n, _)| *n).collect();
                return Err(error(
                    &label,
                    "controller.gains",
                    format!(
                        "no gain file {} and no embedded gain set named {name:?} (embedded: {})",
                        path.display(),
                        known.join(", ")
                    ),
                ));
            }
            let file = load_gain_file(&path)?;
            Ok((file, path.display().to_string()))
        }
    }
}

impl Scenario {
    /// Reads a scenario from `path`, or from the embedded scenario of that name when no
    /// such file exists.
    pub fn load(path_or_name: &str) -> Result<Scenario, ConfigError> {
        let path = Path::new(path_or_name);
        if path.exists() {
            let text = std::fs::read_to_string(path)
                .map_err(|e| error(path_or_name, "file", format!("cannot read: {e}")))?;
            return Scenario::parse(&text, Origin::File(path.to_path_buf()));
        }
        match EMBEDDED_SCENARIOS.iter().find(|(n, _)| *n == path_or_name) {
            Some((name, text)) => Scenario::parse(text, Origin::Embedded(name.to_string())),
            None => {
                let known: Vec<&str> = EMBEDDED_SCENARIOS.iter().map(|(n, _)| *n).collect();
                Err(error(
                    path_or_name,
                    "file",
                    format!(
                        "no such file, and no embedded scenario of that name (embedded: {})",
                        known.join(", ")
                    ),
                ))
            }
        }
    }

    /// Parses scenario text; relative gain paths resolve against the working directory.
    pub fn from_toml(text: &str, label: &str) -> Result<Scenario, ConfigError> {
        Scenario::parse(text, Origin::Embedded(label.to_string()))
    }

    fn parse(text: &str, origin: Origin) -> Result<Scenario, ConfigError> {
        let label = origin.label();
        let mut file: ScenarioFile = parse_toml(text, &label)?;
        let fail = |key: &str, problem: String| error(&label, key, problem);
        let s = &file.scenario;
        if s.steps == 0 || s.steps > 10_000_000 {
            return Err(fail(
                "scenario.steps",
                format!("must be between 1 and 10000000 (got {})", s.steps),
            ));
        }
        if !(s.period > 0.0 && s.period <= 10.0) {
            return Err(fail(
                "scenario.period",
                format!("must be in (0, 10] seconds (got {})", s.period),
            ));
        }
        if !s.initial_pose.iter().all(|v| v.is_finite()) {
            return Err(fail(
                "scenario.initial_pose",
                format!("must be finite (got {:?})", s.initial_pose),
            ));
        }
        if !(s.divergence_limit > 0.0) {
            return Err(fail(
                "scenario.divergence_limit",
                format!("must be positive (got {})", s.divergence_limit),
            ));
        }
        if !(10..=60_000).contains(&s.tick_deadline_ms) {
            return Err(fail(
                "scenario.tick_deadline_ms",
                format!("must be between 10 and 60000 (got {})", s.tick_deadline_ms),
            ));
        }
        if let Trajectory::Waypoints {
            points,
            file: Some(csv),
        } = &mut file.trajectory
        {
            if !points.is_empty() {
                return Err(fail(
                    "trajectory",
                    "give the waypoints as points or as a file, not both".into(),
                ));
            }
            let path = match &origin {
                Origin::File(p) => p.parent().unwrap_or(Path::new(".")).join(&*csv),
                Origin::Embedded(_) => PathBuf::from(&*csv),
            };
            *points =
                crate::trajectory::read_waypoints(&path).map_err(|p| fail("trajectory.file", p))?;
        }
        file.trajectory
            .validate()
            .map_err(|p| fail("trajectory", p))?;
        file.plant
            .validate()
            .map_err(|(k, p)| fail(&format!("plant.{k}"), p))?;
        file.disturbance
            .validate()
            .map_err(|(k, p)| fail(&format!("disturbance.{k}"), p))?;
        file.limits
            .validate()
            .map_err(|(k, p)| fail(&format!("limits.{k}"), p))?;
        let (controller, gains_reducer) = match &file.controller {
            ControllerSection::It2Pid {
                gains,
                fis,
                derivative_start,
                feed_forward,
            } => {
                fis.build().map_err(|p| fail("controller.fis", p))?;
                let (gain_file, gain_label) = resolve_gains(gains, &origin)?;
                let values = gain_file
                    .gains()
                    .map_err(|p| error(&gain_label, "gains", p))?;
                (
                    ControllerSpec::It2Pid {
                        gains: values,
                        fis: *fis,
                        derivative_start: *derivative_start,
                        feed_forward: *feed_forward,
                    },
                    gain_file.reducer().map(str::to_string),
                )
            }
            ControllerSection::Kanayama { gains } => {
                let g = gains;
                if ![g.k_x, g.k_y, g.k_theta].iter().all(|v| v.is_finite())
                    || !(g.half_wheelbase > 0.0)
                {
                    return Err(fail(
                        "controller.gains",
                        format!("gains must be finite and half_wheelbase positive (got {g:?})"),
                    ));
                }
                (ControllerSpec::Kanayama(*g), None)
            }
        };
        for (name, spec) in &file.services {
            let key = format!("services.{name}");
            if !crate::processes::SERVICES.contains(&name.as_str()) {
                return Err(fail(
                    &key,
                    format!(
                        "unknown service (services: {})",
                        crate::processes::SERVICES.join(", ")
                    ),
                ));
            }
            spec.validate()
                .map_err(|(field, problem)| fail(&format!("{key}.{field}"), problem))?;
        }
        for (i, fault) in file.faults.iter().enumerate() {
            if !crate::processes::SERVICES.contains(&fault.service.as_str()) {
                return Err(fail(
                    &format!("faults[{i}].service"),
                    format!(
                        "unknown service {:?} (services: {})",
                        fault.service,
                        crate::processes::SERVICES.join(", ")
                    ),
                ));
            }
            if file
                .services
                .get(&fault.service)
                .is_some_and(|s| s.external)
            {
                return Err(fail(
                    &format!("faults[{i}].service"),
                    "an external service is not the orchestrator's to signal".into(),
                ));
            }
            if fault.tick > s.steps {
                return Err(fail(
                    &format!("faults[{i}].tick"),
                    format!("must be at most steps ({}) (got {})", s.steps, fault.tick),
                ));
            }
        }
        let [x, y, theta] = s.initial_pose;
        Ok(Scenario {
            name: s.name.clone(),
            source: label,
            steps: s.steps,
            period: s.period,
            initial_pose: Pose { x, y, theta },
            divergence_limit: s.divergence_limit,
            tick_deadline_ms: s.tick_deadline_ms,
            trajectory: file.trajectory,
            plant: file.plant,
            controller,
            disturbance: file.disturbance,
            limits: file.limits,
            paper: file.paper,
            gains_reducer,
            services: file.services,
            faults: file.faults,
        })
    }

    /// Replaces the controller's gains with a gain file's (from `--gains`): the 24 IT2
    /// gains, or `k_x`, `k_y`, `k_theta`, which make the controller Kanayama's.
    pub fn with_gain_file(self, file: &GainFile) -> Result<Scenario, String> {
        let kanayama_file = file
            .gains
            .keys()
            .all(|k| KANAYAMA_GAIN_NAMES.contains(&k.as_str()));
        let mut s = match self.controller {
            ControllerSpec::It2Pid { .. } if kanayama_file => self.with_kanayama(),
            _ => self,
        };
        match &mut s.controller {
            ControllerSpec::It2Pid { gains, .. } => {
                *gains = file.gains()?;
                s.gains_reducer = file.reducer().map(str::to_string);
            }
            ControllerSpec::Kanayama(g) => *g = file.kanayama(*g)?,
        }
        Ok(s)
    }

    /// The controller's tunable parameters, in gain-file order.
    pub fn parameters(&self) -> Vec<f64> {
        match &self.controller {
            ControllerSpec::It2Pid { gains, .. } => gains.0.to_vec(),
            ControllerSpec::Kanayama(g) => vec![g.k_x, g.k_y, g.k_theta],
        }
    }

    /// Names of [`Scenario::parameters`].
    pub fn parameter_names(&self) -> &'static [&'static str] {
        match &self.controller {
            ControllerSpec::It2Pid { .. } => &GAIN_NAMES,
            ControllerSpec::Kanayama(_) => &KANAYAMA_GAIN_NAMES,
        }
    }

    /// This scenario with its controller's parameters set to `values` (in
    /// [`Scenario::parameters`] order; extra values are ignored).
    pub fn with_parameters(&self, values: &[f64]) -> Scenario {
        let mut s = self.clone();
        match &mut s.controller {
            ControllerSpec::It2Pid { gains, .. } => {
                for (g, v) in gains.0.iter_mut().zip(values) {
                    *g = *v;
                }
            }
            ControllerSpec::Kanayama(g) => {
                for (slot, v) in [&mut g.k_x, &mut g.k_y, &mut g.k_theta]
                    .into_iter()
                    .zip(values)
                {
                    *slot = *v;
                }
            }
        }
        s
    }

    /// This scenario driven by a Kanayama controller with default gains and the plant's wheelbase.
    pub fn with_kanayama(&self) -> Scenario {
        let mut s = self.clone();
        s.controller = ControllerSpec::Kanayama(KanayamaGains {
            half_wheelbase: self.plant.half_wheelbase,
            ..KanayamaGains::default()
        });
        s.gains_reducer = None;
        s
    }

    /// A warning when the gains were tuned under another type reducer.
    pub fn reducer_warning(&self) -> Option<String> {
        let (ControllerSpec::It2Pid { fis, .. }, Some(tuned)) =
            (&self.controller, &self.gains_reducer)
        else {
            return None;
        };
        (tuned != fis.reducer.name()).then(|| {
            format!(
                "warning: the gains were tuned under reducer {tuned} but the scenario uses {}; gains do not carry over between reducers",
                fis.reducer.name()
            )
        })
    }

    pub fn reference(&self) -> Reference {
        Reference::new(
            &self.trajectory,
            self.period,
            self.steps as usize,
            self.initial_pose.theta,
        )
    }

    pub fn controller(&self) -> Result<Controller, String> {
        Ok(match &self.controller {
            ControllerSpec::It2Pid {
                gains,
                fis,
                derivative_start,
                feed_forward,
            } => Controller::It2Pid(Box::new(It2Pid::new(
                *gains,
                fis,
                self.period,
                *derivative_start,
                feed_forward.then_some(self.plant.half_wheelbase),
            )?)),
            ControllerSpec::Kanayama(g) => Controller::Kanayama(*g),
        })
    }

    pub fn is_divergent(&self, reference: &Pose, pose: &Pose) -> bool {
        !pose.is_finite()
            || (reference.x - pose.x).hypot(reference.y - pose.y) > self.divergence_limit
    }
}

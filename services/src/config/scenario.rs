//! Scenario files (TOML): parsing and validation into the [`Scenario`] a run simulates.

use super::error::{only_keys, parse, ConfigError, KeyProblem, RangeTable, Whole};
use super::gain_file::GainFile;
use super::source::{Located, Origin, SCENARIOS};
use super::supervision::{ProcessFault, ServiceSpec, MAX_RESTARTS, RESTART_DELAY_MS};
use super::zenoh::ZenohSection;
use crate::model::actuator::ActuatorConfig;
use crate::model::controller::{
    tracking_error, Controller, DerivativeStart, HeadingError, It2Pid, Law,
};
use crate::model::disturbance::{DisturbanceConfig, DATA_FAULT_TICKS, DELAY_TICKS};
use crate::model::estimator::EstimatorConfig;
use crate::model::fuzzy::{FisConfig, GRID_POINTS};
use crate::model::gains::{Gains, KanayamaGains, GAIN_NAMES, KANAYAMA_GAIN_NAMES};
use crate::model::limits::Limits;
use crate::model::metrics::MetricWindow;
use crate::model::metrics::Mse;
use crate::model::plant::{PlantConfig, PlantModel};
use crate::model::trajectory::{Infinity, Reference, Star, Trajectory};
use crate::model::Invalid;
use it2track_types::graph::Service;
use it2track_types::{Pose, TrackingError};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

pub const STEPS: Whole = Whole::new(1, 10_000_000);
pub const TICK_DEADLINE_MS: Whole = Whole::new(10, 60_000);
pub const START_TIMEOUT_S: Whole = Whole::new(1, 86_400);
/// How long the orchestrator waits for a tick before it takes the tick as lost.
pub const DEFAULT_TICK_DEADLINE_MS: u64 = 1000;

/// The whole-number keys of a scenario and their ranges.
const RANGES: RangeTable = &[
    ("scenario.steps", STEPS),
    ("scenario.tick_deadline_ms", TICK_DEADLINE_MS),
    ("scenario.start_timeout_s", START_TIMEOUT_S),
    ("controller.fis.grid_points", Whole::of(GRID_POINTS)),
    (
        "disturbance.data_faults[*].ticks",
        Whole::of(DATA_FAULT_TICKS),
    ),
    (
        "disturbance.data_faults[*].delay_ticks",
        Whole::of(DELAY_TICKS),
    ),
    ("services.*.max_restarts", MAX_RESTARTS),
    ("services.*.restart_delay_ms", RESTART_DELAY_MS),
];

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioSection {
    name: String,
    steps: u64,
    #[serde(default = "default_period")]
    period: f64,
    /// `[x, y, theta]` at tick 0.
    #[serde(with = "super::arrays")]
    initial_pose: [f64; 3],
    #[serde(default = "default_divergence_limit")]
    divergence_limit: f64,
    #[serde(default = "default_heading_divergence_limit")]
    heading_divergence_limit: f64,
    #[serde(default)]
    heading_error: HeadingError,
    #[serde(default)]
    metric_window: MetricWindow,
    #[serde(default = "default_tick_deadline_ms")]
    tick_deadline_ms: u64,
    #[serde(default = "default_start_timeout_s")]
    start_timeout_s: u64,
}

fn default_start_timeout_s() -> u64 {
    300
}

fn default_tick_deadline_ms() -> u64 {
    DEFAULT_TICK_DEADLINE_MS
}

fn default_period() -> f64 {
    0.1
}

fn default_divergence_limit() -> f64 {
    10.0
}

/// Two turns beyond the reference: a spin.
fn default_heading_divergence_limit() -> f64 {
    4.0 * std::f64::consts::PI
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum TrajectoryKind {
    Infinity,
    Star,
    Circle,
    Line,
    Waypoints,
}

/// `[trajectory]` as written: every kind's keys, of which a kind takes its own.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct TrajectorySection {
    kind: TrajectoryKind,
    centre_x: Option<f64>,
    amplitude_x: Option<f64>,
    amplitude_y: Option<f64>,
    period: Option<f64>,
    amplitude: Option<f64>,
    period_x: Option<f64>,
    period_y: Option<f64>,
    #[serde(default, with = "super::arrays::option")]
    centre: Option<[f64; 2]>,
    radius: Option<f64>,
    #[serde(default, with = "super::arrays::option")]
    start: Option<[f64; 2]>,
    heading: Option<f64>,
    speed: Option<f64>,
    #[serde(default, with = "super::arrays::list")]
    points: Option<Vec<[f64; 3]>>,
    file: Option<String>,
}

impl TrajectorySection {
    fn build(self, origin: &Origin) -> Result<Trajectory, KeyProblem> {
        let (kind_name, keys): (&str, &[&str]) = match self.kind {
            TrajectoryKind::Infinity => (
                "infinity",
                &["centre_x", "amplitude_x", "amplitude_y", "period"],
            ),
            TrajectoryKind::Star => ("star", &["amplitude", "period_x", "period_y"]),
            TrajectoryKind::Circle => ("circle", &["centre", "radius", "period"]),
            TrajectoryKind::Line => ("line", &["start", "heading", "speed"]),
            TrajectoryKind::Waypoints => ("waypoints", &["points", "file"]),
        };
        only_keys(
            &self,
            "trajectory",
            &format!("{kind_name} trajectory"),
            keys,
        )?;
        fn required<T>(value: Option<T>, key: &str, kind: &str) -> Result<T, KeyProblem> {
            value.ok_or_else(|| {
                KeyProblem::new(
                    &format!("trajectory.{key}"),
                    format!("missing (a {kind} trajectory needs it)"),
                )
            })
        }
        let trajectory = match self.kind {
            TrajectoryKind::Infinity => {
                let paper = Infinity::PAPER;
                Trajectory::Infinity(Infinity {
                    centre_x: self.centre_x.unwrap_or(paper.centre_x),
                    amplitude_x: self.amplitude_x.unwrap_or(paper.amplitude_x),
                    amplitude_y: self.amplitude_y.unwrap_or(paper.amplitude_y),
                    period: self.period.unwrap_or(paper.period),
                })
            }
            TrajectoryKind::Star => {
                let paper = Star::PAPER;
                Trajectory::Star(Star {
                    amplitude: self.amplitude.unwrap_or(paper.amplitude),
                    period_x: self.period_x.unwrap_or(paper.period_x),
                    period_y: self.period_y.unwrap_or(paper.period_y),
                })
            }
            TrajectoryKind::Circle => Trajectory::Circle {
                centre: required(self.centre, "centre", kind_name)?,
                radius: required(self.radius, "radius", kind_name)?,
                period: required(self.period, "period", kind_name)?,
            },
            TrajectoryKind::Line => Trajectory::Line {
                start: required(self.start, "start", kind_name)?,
                heading: required(self.heading, "heading", kind_name)?,
                speed: required(self.speed, "speed", kind_name)?,
            },
            TrajectoryKind::Waypoints => {
                let points = match (self.points, self.file) {
                    (Some(_), Some(_)) => {
                        return Err(KeyProblem::new(
                            "trajectory",
                            "give the waypoints as points or as a file, not both",
                        ))
                    }
                    (Some(points), None) => points,
                    (None, Some(csv)) => {
                        crate::model::trajectory::read_waypoints(&origin.dir().join(csv))
                            .map_err(|p| KeyProblem::new("trajectory.file", p))?
                    }
                    (None, None) => {
                        return Err(KeyProblem::new(
                            "trajectory.points",
                            "missing (a waypoints trajectory needs points or a file)",
                        ))
                    }
                };
                Trajectory::Waypoints { points }
            }
        };
        trajectory
            .validate()
            .map_err(|p| KeyProblem::new("trajectory", p))?;
        Ok(trajectory)
    }
}

/// A gain set: the name of an embedded one or a file path (relative to the scenario
/// file), or the gains inline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GainsRef {
    Named(String),
    Inline(BTreeMap<String, f64>),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
enum ControllerKind {
    #[default]
    It2Pid,
    Kanayama,
}

/// `[controller]` as written; everything has a default (the paper's IT2 PID with Table II).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ControllerSection {
    #[serde(default)]
    kind: ControllerKind,
    gains: Option<GainsRef>,
    fis: Option<FisConfig>,
    derivative_start: Option<DerivativeStart>,
    /// Add the reference's own wheel speeds to the command (not in the paper).
    feed_forward: Option<bool>,
    /// The actuators' limits the controller respects (not in the paper).
    actuator: Option<ActuatorConfig>,
}

/// The gain set a `[controller]` without `gains` uses.
pub const DEFAULT_GAINS: &str = "table2";

/// The paper's reported values for this experiment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperValues {
    pub source: String,
    pub mse: Mse,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    scenario: ScenarioSection,
    trajectory: TrajectorySection,
    #[serde(default)]
    plant: PlantConfig,
    #[serde(default)]
    controller: ControllerSection,
    #[serde(default)]
    disturbance: DisturbanceConfig,
    #[serde(default)]
    limits: Limits,
    estimator: Option<EstimatorConfig>,
    paper: Option<PaperValues>,
    #[serde(default)]
    services: BTreeMap<String, ServiceSpec>,
    #[serde(default)]
    faults: Vec<ProcessFault>,
    #[serde(default)]
    zenoh: ZenohSection,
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
    /// Largest |theta_r - theta| (unwrapped) before the robot counts as spinning: diverged.
    pub heading_divergence_limit: f64,
    pub heading_error: HeadingError,
    pub metric_window: MetricWindow,
    pub tick_deadline_ms: u64,
    /// How long the orchestrator waits for external services to connect (s).
    pub start_timeout_s: u64,
    pub trajectory: Trajectory,
    pub plant: PlantConfig,
    pub controller: ControllerSpec,
    /// What the controller knows of the actuators (`[controller] actuator`).
    pub actuator: ActuatorConfig,
    pub disturbance: DisturbanceConfig,
    pub limits: Limits,
    /// The pose estimator between the measured pose and the controller, if any.
    pub estimator: Option<EstimatorConfig>,
    pub paper: Option<PaperValues>,
    /// The reducer recorded in the gain file's provenance, if any.
    pub gains_reducer: Option<String>,
    /// How services are provided and supervised, where not by default.
    pub services: BTreeMap<String, ServiceSpec>,
    pub faults: Vec<ProcessFault>,
    /// How remote services and their bridges reach each other.
    pub zenoh: ZenohSection,
}

/// A problem with the gains of `file_label`: keyed under `controller.` when the gains are
/// inline in the scenario.
fn gains_problem(p: KeyProblem, file_label: &str, scenario_label: &str) -> ConfigError {
    let key = if file_label == scenario_label {
        format!("controller.{}", p.key)
    } else {
        p.key
    };
    ConfigError::new(file_label, &key, p.problem)
}

impl ControllerSection {
    fn build(
        self,
        origin: &Origin,
        plant: &PlantConfig,
    ) -> Result<(ControllerSpec, Option<String>), ConfigError> {
        let label = origin.label();
        let gains = self
            .gains
            .clone()
            .unwrap_or_else(|| GainsRef::Named(DEFAULT_GAINS.to_string()));
        let gain_file = |gains: GainsRef| match gains {
            GainsRef::Inline(map) => Ok((
                GainFile {
                    provenance: toml::Table::new(),
                    gains: map,
                },
                label.clone(),
            )),
            GainsRef::Named(name) => {
                GainFile::locate(&name, origin.dir(), &label, "controller.gains")
            }
        };
        match self.kind {
            ControllerKind::It2Pid => {
                let fis = self.fis.unwrap_or_default();
                fis.build()
                    .map_err(|p| ConfigError::new(&label, "controller.fis", p))?;
                let (file, file_label) = gain_file(gains)?;
                let values = file
                    .gains()
                    .map_err(|p| gains_problem(p, &file_label, &label))?;
                Ok((
                    ControllerSpec::It2Pid {
                        gains: values,
                        fis,
                        derivative_start: self
                            .derivative_start
                            .unwrap_or(DerivativeStart::FirstDeZero),
                        feed_forward: self.feed_forward.unwrap_or(false),
                    },
                    file.reducer().map(str::to_string),
                ))
            }
            ControllerKind::Kanayama => {
                only_keys(
                    &self,
                    "controller",
                    "kanayama controller",
                    &["gains", "actuator"],
                )
                .map_err(|p| p.in_file(&label))?;
                let base = KanayamaGains {
                    half_wheelbase: plant.half_wheelbase,
                    ..KanayamaGains::default()
                };
                let gains = match gains {
                    GainsRef::Named(name) if name == DEFAULT_GAINS => {
                        return Ok((ControllerSpec::Kanayama(base), None))
                    }
                    other => other,
                };
                let (mut file, file_label) = gain_file(gains)?;
                let half_wheelbase = file.gains.remove("half_wheelbase");
                let mut g = file
                    .kanayama(base)
                    .map_err(|p| gains_problem(p, &file_label, &label))?;
                if let Some(h) = half_wheelbase {
                    if !(h > 0.0 && h.is_finite()) {
                        return Err(ConfigError::new(
                            &file_label,
                            "controller.gains.half_wheelbase",
                            format!("must be positive and finite (got {h})"),
                        ));
                    }
                    g.half_wheelbase = h;
                }
                Ok((ControllerSpec::Kanayama(g), None))
            }
        }
    }
}

/// The `[services]` tables (known services, valid specs, a ROS 2 robot only as the
/// kinematic plant), `[zenoh]`, and the faults (known, the orchestrator's, within the
/// episode).
fn validate_services(
    services: &BTreeMap<String, ServiceSpec>,
    faults: &[ProcessFault],
    zenoh: &ZenohSection,
    plant: &PlantConfig,
    steps: u64,
    label: &str,
) -> Result<(), ConfigError> {
    let fail = |key: &str, problem: String| ConfigError::new(label, key, problem);
    let known = Service::names().join(", ");
    for (name, spec) in services {
        let key = format!("services.{name}");
        if Service::from_name(name).is_none() {
            return Err(fail(&key, format!("unknown service (services: {known})")));
        }
        spec.validate()
            .map_err(|(field, problem)| fail(&format!("{key}.{field}"), problem))?;
        if spec.ros2.is_some() && name != Service::Plant.name() {
            return Err(fail(
                &format!("{key}.ros2"),
                "only the plant can be a ROS 2 robot".into(),
            ));
        }
        if spec.ros2.is_some() && plant.model != PlantModel::Kinematic {
            return Err(fail(
                "plant.model",
                "a ROS 2 robot is its own plant: no model to simulate".into(),
            ));
        }
    }
    zenoh
        .validate()
        .map_err(|(k, p)| fail(&format!("zenoh.{k}"), p))?;
    let fault_ticks = Whole::new(1, steps);
    for (i, fault) in faults.iter().enumerate() {
        if Service::from_name(&fault.service).is_none() {
            return Err(fail(
                &format!("faults[{i}].service"),
                format!("unknown service {:?} (services: {known})", fault.service),
            ));
        }
        if services.get(&fault.service).is_some_and(|s| s.external) {
            return Err(fail(
                &format!("faults[{i}].service"),
                "an external service is not the orchestrator's to signal".into(),
            ));
        }
        fault_ticks.check(fault.tick).map_err(|p| {
            fail(
                &format!("faults[{i}].tick"),
                format!("{p}: the ticks of the episode, up to steps"),
            )
        })?;
    }
    Ok(())
}

impl Scenario {
    /// A scenario named on the command line: a file, or an embedded scenario's name.
    pub fn load(path_or_name: &str) -> Result<Scenario, ConfigError> {
        Scenario::from_located(SCENARIOS.locate_arg(path_or_name, "--config")?)
    }

    /// A scenario named at `key` of `file` (relative to `dir`, or embedded).
    pub fn locate(name: &str, dir: &Path, file: &str, key: &str) -> Result<Scenario, ConfigError> {
        Scenario::from_located(SCENARIOS.locate(name, dir, file, key)?)
    }

    /// Parses scenario text; relative gain paths resolve against the working directory.
    pub fn from_toml(text: &str, label: &str) -> Result<Scenario, ConfigError> {
        Scenario::parse(text, Origin::Embedded(label.to_string()))
    }

    fn from_located(located: Located) -> Result<Scenario, ConfigError> {
        Scenario::parse(&located.text, located.origin)
    }

    fn parse(text: &str, origin: Origin) -> Result<Scenario, ConfigError> {
        let label = origin.label();
        let file: ScenarioFile = parse(text, &label, RANGES)?;
        let fail = |key: &str, problem: String| ConfigError::new(&label, key, problem);
        let at = |p: KeyProblem| p.in_file(&label);
        let s = &file.scenario;
        STEPS
            .check(s.steps)
            .map_err(|p| fail("scenario.steps", p))?;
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
        if !(s.heading_divergence_limit > 0.0) {
            return Err(fail(
                "scenario.heading_divergence_limit",
                format!("must be positive (got {})", s.heading_divergence_limit),
            ));
        }
        TICK_DEADLINE_MS
            .check(s.tick_deadline_ms)
            .map_err(|p| fail("scenario.tick_deadline_ms", p))?;
        START_TIMEOUT_S
            .check(s.start_timeout_s)
            .map_err(|p| fail("scenario.start_timeout_s", p))?;
        let trajectory = file.trajectory.build(&origin).map_err(at)?;
        file.plant
            .validate()
            .map_err(|(k, p)| fail(&format!("plant.{k}"), p))?;
        file.plant
            .start(Pose::default(), s.period)
            .map_err(|p| fail("plant.mujoco.timestep", p))?;
        file.disturbance
            .validate(s.steps)
            .map_err(|(k, p)| fail(&format!("disturbance.{k}"), p))?;
        file.limits
            .validate()
            .map_err(|(k, p)| fail(&format!("limits.{k}"), p))?;
        if let Some(Err((k, p))) = file.estimator.map(|e| e.validate()) {
            return Err(fail(&format!("estimator.{k}"), p));
        }
        let actuator = file.controller.actuator.unwrap_or_default();
        actuator
            .validate()
            .map_err(|(k, p)| fail(&format!("controller.actuator.{k}"), p))?;
        let (controller, gains_reducer) = file.controller.build(&origin, &file.plant)?;
        validate_services(
            &file.services,
            &file.faults,
            &file.zenoh,
            &file.plant,
            s.steps,
            &label,
        )?;
        let [x, y, theta] = s.initial_pose;
        let scenario = Scenario {
            name: s.name.clone(),
            source: label,
            steps: s.steps,
            period: s.period,
            initial_pose: Pose { x, y, theta },
            divergence_limit: s.divergence_limit,
            heading_divergence_limit: s.heading_divergence_limit,
            heading_error: s.heading_error,
            metric_window: s.metric_window,
            tick_deadline_ms: s.tick_deadline_ms,
            start_timeout_s: s.start_timeout_s,
            trajectory,
            plant: file.plant,
            controller,
            actuator,
            disturbance: file.disturbance,
            limits: file.limits,
            estimator: file.estimator,
            paper: file.paper,
            gains_reducer,
            services: file.services,
            faults: file.faults,
            zenoh: file.zenoh,
        };
        scenario.services_named_run()?;
        Ok(scenario)
    }

    /// Refuses a service entry or a fault naming an optional service it does not run.
    fn services_named_run(&self) -> Result<(), ConfigError> {
        let entries = self.services.keys().map(|n| (format!("services.{n}"), n));
        let faults = self.faults.iter().enumerate();
        let faults = faults.map(|(i, f)| (format!("faults[{i}].service"), &f.service));
        for (key, name) in entries.chain(faults) {
            if let Some(s) = Service::from_name(name).filter(|s| !self.asks_for(*s)) {
                return Err(ConfigError::new(
                    &self.source,
                    &key,
                    format!(
                        "the {name} does not run in this scenario: it runs with [{}]",
                        s.name()
                    ),
                ));
            }
        }
        Ok(())
    }

    /// Whether its episodes need `service`: an optional one only when configured.
    pub fn asks_for(&self, service: Service) -> bool {
        match service {
            Service::Estimator => self.estimator.is_some(),
            _ => !service.wiring().optional,
        }
    }

    /// Replaces the controller's gains with a gain file's (from `--gains`): the 24 IT2
    /// gains, or `k_x`, `k_y`, `k_theta`, which make the controller Kanayama's.
    pub fn with_gain_file(self, file: &GainFile) -> Result<Scenario, KeyProblem> {
        let mut s = match self.controller {
            ControllerSpec::It2Pid { .. } if file.is_kanayama() => self.with_kanayama(),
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

    /// This scenario with the gain set `name` given on the command line (`--gains`).
    pub fn with_gains_arg(self, name: &str) -> Result<Scenario, ConfigError> {
        let (file, label) = GainFile::locate_arg(name)?;
        self.with_gain_file(&file).map_err(|p| p.in_file(&label))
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

    /// A warning when the scenario configures the pipeline, which `sim` does not run.
    pub fn pipeline_only_warning(&self) -> Option<String> {
        let mut keys = Vec::new();
        if !self.services.is_empty() {
            keys.push("[services]");
        }
        if !self.faults.is_empty() {
            keys.push("[[faults]]");
        }
        (!keys.is_empty()).then(|| {
            format!(
                "warning: {}: {} configure the pipeline (it2track run); the in-process simulator ignores them",
                self.source,
                keys.join(" and ")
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

    pub fn controller(&self) -> Result<Controller, Invalid> {
        let law = match &self.controller {
            ControllerSpec::It2Pid {
                gains,
                fis,
                derivative_start,
                feed_forward,
            } => Law::It2Pid(Box::new(It2Pid::new(
                *gains,
                fis,
                self.period,
                *derivative_start,
                self.heading_error,
                feed_forward.then_some(self.plant.half_wheelbase),
            )?)),
            ControllerSpec::Kanayama(g) => Law::Kanayama(*g, self.heading_error),
        };
        Ok(Controller::new(law, self.actuator, self.period))
    }

    /// Beyond the position limit, spinning beyond the heading limit, or not finite.
    pub fn is_divergent(&self, reference: &Pose, pose: &Pose) -> bool {
        !pose.is_finite()
            || (reference.x - pose.x).hypot(reference.y - pose.y) > self.divergence_limit
            || (reference.theta - pose.theta).abs() > self.heading_divergence_limit
    }

    /// The robot-frame tracking error as this scenario forms it.
    pub fn tracking_error(&self, reference: &Pose, pose: &Pose) -> TrackingError {
        tracking_error(reference, pose, self.heading_error)
    }
}

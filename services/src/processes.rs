//! The five service processes: each wires its step function to its topics.

use crate::controller::Controller;
use crate::disturbance::Disturbance;
use crate::ipc::{serve, Admit, ClockEvent, Input, Output, Runtime, Sequence};
use crate::log::{EpisodeSource, LogHeader, TickLog};
use crate::metrics::MetricsAccumulator;
use crate::scenario::Scenario;
use crate::sim::{EpisodeResult, TickRecord};
use crate::tuning::Objective;
use it2track_types::messages::{
    tick_kind, topics, ControlMsg, EpisodeReset, EpisodeResultMsg, PoseMsg, ReferenceMsg, Tick,
    TickDone, WheelMsg,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The service processes, by the name the orchestrator and `docs/interfaces.md` use.
pub use it2track_types::messages::SERVICE_NAMES as SERVICES;

/// What a run's episodes are drawn from.
#[derive(Debug, Clone)]
pub enum Plan {
    /// One scenario (`it2track run`).
    Scenario(Box<Scenario>),
    /// The tuner's objective: each episode is one of its scenarios with a candidate's gains.
    Objective(Box<Objective>),
}

impl Plan {
    /// The scenario an episode reset asks for.
    pub fn scenario(&self, reset: &EpisodeReset) -> Result<Scenario, String> {
        let base = match self {
            Plan::Scenario(s) if reset.scenario == 0 => s.as_ref(),
            Plan::Objective(o) if (reset.scenario as usize) < o.terms.len() => {
                &o.terms[reset.scenario as usize].0
            }
            _ => {
                return Err(format!(
                    "episode {}: no scenario {} in this run",
                    reset.episode, reset.scenario
                ))
            }
        };
        let count = reset.parameter_count as usize;
        if count == 0 {
            return Ok(base.clone());
        }
        let expected = base.parameter_names().len();
        let values = &reset.parameters[..count.min(reset.parameters.len())];
        if count != expected || !values.iter().all(|v| v.is_finite()) {
            return Err(format!(
                "episode {}: needs {expected} finite parameters, got {count}",
                reset.episode
            ));
        }
        Ok(base.with_parameters(values))
    }
}

/// Where a service finds its plan, the run directory and the run's iceoryx2 config.
pub struct ServiceArgs {
    pub plan: Plan,
    /// The arguments the plan came from, recorded in the binary log.
    pub source: EpisodeSource,
    pub run_dir: PathBuf,
    pub iox_config: PathBuf,
}

pub fn run_service(name: &str, args: ServiceArgs) -> Result<(), String> {
    let rt = Runtime::start(&args.iox_config, name)?;
    match name {
        "reference" => reference(&rt, &args.plan),
        "plant" => plant(&rt, &args.plan),
        "disturbance" => disturbance(&rt, &args.plan),
        "controller" => controller(&rt, &args.plan),
        "logger" => logger(&rt, &args.plan, &args.source, &args.run_dir),
        other => Err(format!(
            "unknown service {other:?} (services: {})",
            SERVICES.join(", ")
        )),
    }
}

fn reference(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let out = Output::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let mut reference = None;
    serve(rt, "reference", &ticks, &[], |events| {
        for event in events {
            match event {
                ClockEvent::Reset(r) => reference = Some(plan.scenario(r)?.reference()),
                ClockEvent::Tick(t) => {
                    let reference = reference.as_ref().ok_or("reference: tick before reset")?;
                    out.send(ReferenceMsg {
                        episode: t.episode,
                        tick: t.tick,
                        reference: reference.sample(t.tick as usize),
                    })?;
                }
            }
        }
        Ok(())
    })
}

/// A sample of an input stream, with its episode and tick.
trait Stamped {
    fn stamp(&self) -> (u64, u64);
}

macro_rules! stamped {
    ($($t:ty),*) => {$(impl Stamped for $t {
        fn stamp(&self) -> (u64, u64) {
            (self.episode, self.tick)
        }
    })*};
}
stamped!(ReferenceMsg, PoseMsg, ControlMsg, WheelMsg);

/// The samples of the current episode, in order; earlier episodes' are dropped.
fn admitted<T: Stamped>(
    service: &str,
    topic: &str,
    sequence: &mut Sequence,
    samples: Vec<T>,
) -> Result<Vec<T>, String> {
    let mut current = Vec::with_capacity(samples.len());
    for s in samples {
        let (episode, tick) = s.stamp();
        if sequence.admit(service, topic, episode, tick)? == Admit::Current {
            current.push(s);
        }
    }
    Ok(current)
}

/// Samples received but not yet handled, kept until their episode starts.
struct Inbox<T> {
    waiting: Vec<T>,
    sequence: Sequence,
}

impl<T: Stamped> Inbox<T> {
    fn new() -> Self {
        Inbox {
            waiting: Vec::new(),
            sequence: Sequence::default(),
        }
    }

    fn reset(&mut self, service: &str, episode: u64) -> Result<(), String> {
        self.waiting.retain(|s| s.stamp().0 >= episode);
        self.sequence.reset(service, episode)
    }

    fn receive(&mut self, samples: Vec<T>) {
        self.waiting.extend(samples);
    }

    /// The waiting samples of the current episode, in order.
    fn take(&mut self, service: &str, topic: &str) -> Result<Vec<T>, String> {
        let Some(episode) = self.sequence.episode() else {
            return Ok(Vec::new());
        };
        let (now, later): (Vec<T>, Vec<T>) = std::mem::take(&mut self.waiting)
            .into_iter()
            .partition(|s| s.stamp().0 <= episode);
        self.waiting = later;
        admitted(service, topic, &mut self.sequence, now)
    }
}

fn plant(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let wheels = Input::<WheelMsg>::open(rt, topics::WHEELS)?;
    let out = Output::<PoseMsg>::open(rt, topics::POSE)?;
    let mut inbox = Inbox::new();
    let mut state: Option<(Scenario, it2track_types::Pose)> = None;
    // The clock wakes the plant; the wheels of tick k wait for tick k+1.
    serve(rt, "plant", &ticks, &[], |events| {
        inbox.receive(wheels.drain()?);
        for event in events {
            match event {
                ClockEvent::Reset(r) => {
                    let scenario = plan.scenario(r)?;
                    let pose = scenario.initial_pose;
                    state = Some((scenario, pose));
                    inbox.reset("plant", r.episode)?;
                }
                ClockEvent::Tick(t) => {
                    let (scenario, pose) = state.as_mut().ok_or("plant: tick before reset")?;
                    // The command of tick k arrives before tick k+1: integrate it first.
                    for w in inbox.take("plant", topics::WHEELS)? {
                        *pose = scenario.plant.step(*pose, w.command, scenario.period);
                    }
                    out.send(PoseMsg {
                        episode: t.episode,
                        tick: t.tick,
                        pose: *pose,
                    })?;
                }
            }
        }
        Ok(())
    })
}

fn disturbance(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let poses = Input::<PoseMsg>::open(rt, topics::POSE)?;
    let commands = Input::<ControlMsg>::open(rt, topics::CONTROL)?;
    let measured = Output::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let wheels = Output::<WheelMsg>::open(rt, topics::WHEELS)?;
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let mut injector = None;
    let (mut pose_inbox, mut command_inbox) = (Inbox::new(), Inbox::new());
    serve(rt, "disturbance", &ticks, &[&poses, &commands], |events| {
        for event in events {
            if let ClockEvent::Reset(r) = event {
                let scenario = plan.scenario(r)?;
                injector = Some(Disturbance::new(scenario.disturbance, scenario.period));
                pose_inbox.reset("disturbance", r.episode)?;
                command_inbox.reset("disturbance", r.episode)?;
            }
        }
        pose_inbox.receive(poses.drain()?);
        command_inbox.receive(commands.drain()?);
        let Some(injector) = injector.as_mut() else {
            return Ok(());
        };
        for p in pose_inbox.take("disturbance", topics::POSE)? {
            let pose = injector.measure(p.tick, p.pose);
            measured.send(PoseMsg { pose, ..p })?;
        }
        for c in command_inbox.take("disturbance", topics::CONTROL)? {
            let command = injector.disturb_command(c.tick, c.command);
            wheels.send(WheelMsg {
                episode: c.episode,
                tick: c.tick,
                command,
            })?;
        }
        Ok(())
    })
}

fn controller(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let references = Input::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let measured = Input::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let out = Output::<ControlMsg>::open(rt, topics::CONTROL)?;
    let mut controller: Option<Controller> = None;
    let (mut reference_inbox, mut pose_inbox) = (Inbox::new(), Inbox::new());
    let mut pending_reference: BTreeMap<u64, ReferenceMsg> = BTreeMap::new();
    let mut pending_pose: BTreeMap<u64, PoseMsg> = BTreeMap::new();
    serve(
        rt,
        "controller",
        &ticks,
        &[&references, &measured],
        |events| {
            for event in events {
                if let ClockEvent::Reset(r) = event {
                    controller = Some(plan.scenario(r)?.controller()?);
                    reference_inbox.reset("controller", r.episode)?;
                    pose_inbox.reset("controller", r.episode)?;
                    pending_reference.clear();
                    pending_pose.clear();
                }
            }
            reference_inbox.receive(references.drain()?);
            pose_inbox.receive(measured.drain()?);
            let Some(controller) = controller.as_mut() else {
                return Ok(());
            };
            for r in reference_inbox.take("controller", topics::REFERENCE)? {
                pending_reference.insert(r.tick, r);
            }
            for p in pose_inbox.take("controller", topics::MEASURED_POSE)? {
                pending_pose.insert(p.tick, p);
            }
            // Step every tick for which both inputs are here, in order.
            while let Some((&tick, _)) = pending_reference.first_key_value() {
                let Some(pose) = pending_pose.remove(&tick) else {
                    break;
                };
                let reference = pending_reference.remove(&tick).expect("key just seen");
                let o = controller.step(&reference.reference, &pose.pose);
                out.send(ControlMsg {
                    episode: reference.episode,
                    tick,
                    command: o.command,
                    error: o.error,
                    signals: o.signals,
                })?;
            }
            Ok(())
        },
    )
}

/// Everything the logger needs for one tick.
#[derive(Default)]
struct TickParts {
    kind: Option<u32>,
    reference: Option<ReferenceMsg>,
    pose: Option<PoseMsg>,
    measured: Option<PoseMsg>,
    control: Option<ControlMsg>,
    wheels: Option<WheelMsg>,
}

/// The logger's file with the last episode's result.
pub const RESULT_FILE: &str = "result.json";

impl From<&EpisodeResultMsg> for EpisodeResult {
    fn from(m: &EpisodeResultMsg) -> Self {
        use crate::metrics::{EpisodeMetrics, MaxError, Mse};
        let mse = |v: [f64; 4]| Mse {
            x: v[0],
            y: v[1],
            theta: v[2],
            path: v[3],
        };
        EpisodeResult {
            metrics: EpisodeMetrics {
                mse: mse(m.mse),
                mse_global: mse(m.mse_global),
                max_error: MaxError {
                    x: m.max_error[0],
                    y: m.max_error[1],
                    theta: m.max_error[2],
                    position: m.max_error[3],
                },
                max_wheel_speed: m.max_wheel_speed,
                steps: m.steps,
            },
            diverged: m.diverged != 0,
            final_pose: m.final_pose,
        }
    }
}

impl EpisodeResult {
    pub fn message(&self, episode: u64) -> EpisodeResultMsg {
        let m = &self.metrics;
        let mse = |v: &crate::metrics::Mse| [v.x, v.y, v.theta, v.path];
        EpisodeResultMsg {
            episode,
            steps: m.steps,
            diverged: self.diverged as u32,
            reserved: 0,
            mse: mse(&m.mse),
            mse_global: mse(&m.mse_global),
            max_error: [
                m.max_error.x,
                m.max_error.y,
                m.max_error.theta,
                m.max_error.position,
            ],
            max_wheel_speed: m.max_wheel_speed,
            final_pose: self.final_pose,
        }
    }
}

/// The logger's state within one episode.
struct LoggerEpisode {
    episode: u64,
    scenario: Scenario,
    log: TickLog,
    metrics: MetricsAccumulator,
    parts: BTreeMap<u64, TickParts>,
    next: u64,
    over: bool,
}

/// Inboxes of the logger's five data inputs.
struct LoggerInboxes {
    references: Inbox<ReferenceMsg>,
    poses: Inbox<PoseMsg>,
    measured: Inbox<PoseMsg>,
    controls: Inbox<ControlMsg>,
    wheels: Inbox<WheelMsg>,
}

fn logger(rt: &Runtime, plan: &Plan, source: &EpisodeSource, run_dir: &Path) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let references = Input::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let poses = Input::<PoseMsg>::open(rt, topics::POSE)?;
    let measured = Input::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let controls = Input::<ControlMsg>::open(rt, topics::CONTROL)?;
    let wheels = Input::<WheelMsg>::open(rt, topics::WHEELS)?;
    let done = Output::<TickDone>::open(rt, topics::TICK_DONE)?;
    let results = Output::<EpisodeResultMsg>::open(rt, topics::EPISODE_RESULT)?;
    let mut inbox = LoggerInboxes {
        references: Inbox::new(),
        poses: Inbox::new(),
        measured: Inbox::new(),
        controls: Inbox::new(),
        wheels: Inbox::new(),
    };
    let mut current: Option<LoggerEpisode> = None;
    // The wheels of tick k are its last sample: everything else of tick k was published
    // before them (the controller and the disturbance needed it), so they alone wake the logger.
    serve(rt, "logger", &ticks, &[&wheels], |events| {
        for event in events {
            match event {
                ClockEvent::Reset(r) => {
                    let scenario = plan.scenario(r)?;
                    let count = (r.parameter_count as usize).min(r.parameters.len());
                    let header = LogHeader::new(
                        r.episode,
                        &scenario.name,
                        scenario.period,
                        EpisodeSource {
                            scenario_index: r.scenario,
                            parameters: r.parameters[..count].to_vec(),
                            ..source.clone()
                        },
                    );
                    current = Some(LoggerEpisode {
                        episode: r.episode,
                        log: TickLog::create(run_dir, &header)?,
                        scenario,
                        metrics: MetricsAccumulator::default(),
                        parts: BTreeMap::new(),
                        next: 0,
                        over: false,
                    });
                    inbox.references.reset("logger", r.episode)?;
                    inbox.poses.reset("logger", r.episode)?;
                    inbox.measured.reset("logger", r.episode)?;
                    inbox.controls.reset("logger", r.episode)?;
                    inbox.wheels.reset("logger", r.episode)?;
                }
                ClockEvent::Tick(t) => {
                    let e = current.as_mut().ok_or("logger: tick before reset")?;
                    e.parts.entry(t.tick).or_default().kind = Some(t.kind);
                }
            }
        }
        inbox.references.receive(references.drain()?);
        inbox.poses.receive(poses.drain()?);
        inbox.measured.receive(measured.drain()?);
        inbox.controls.receive(controls.drain()?);
        inbox.wheels.receive(wheels.drain()?);
        let Some(e) = current.as_mut() else {
            return Ok(());
        };
        for r in inbox.references.take("logger", topics::REFERENCE)? {
            e.parts.entry(r.tick).or_default().reference = Some(r);
        }
        for p in inbox.poses.take("logger", topics::POSE)? {
            e.parts.entry(p.tick).or_default().pose = Some(p);
        }
        for m in inbox.measured.take("logger", topics::MEASURED_POSE)? {
            e.parts.entry(m.tick).or_default().measured = Some(m);
        }
        for c in inbox.controls.take("logger", topics::CONTROL)? {
            e.parts.entry(c.tick).or_default().control = Some(c);
        }
        for w in inbox.wheels.take("logger", topics::WHEELS)? {
            e.parts.entry(w.tick).or_default().wheels = Some(w);
        }
        record_complete_ticks(e, run_dir, &done, &results)
    })
}

/// Records every tick whose parts are all in, in order, and ends the episode on its final
/// tick or on divergence.
fn record_complete_ticks(
    e: &mut LoggerEpisode,
    run_dir: &Path,
    done: &Output<TickDone>,
    results: &Output<EpisodeResultMsg>,
) -> Result<(), String> {
    while !e.over {
        let Some(p) = e.parts.get(&e.next) else {
            break;
        };
        let (Some(kind), Some(reference), Some(pose)) = (p.kind, p.reference, p.pose) else {
            break;
        };
        let diverged = e
            .scenario
            .is_divergent(&reference.reference.pose, &pose.pose);
        if kind == tick_kind::FINAL || diverged {
            let result = EpisodeResult {
                metrics: e.metrics.finish(),
                diverged,
                final_pose: pose.pose,
            };
            let text = serde_json::to_string_pretty(&result).map_err(|e| e.to_string())?;
            std::fs::write(run_dir.join(RESULT_FILE), text)
                .map_err(|err| format!("{}: {err}", run_dir.display()))?;
            results.send(result.message(e.episode))?;
            done.send(TickDone {
                episode: e.episode,
                tick: e.next,
                episode_over: 1,
                diverged: diverged as u32,
            })?;
            e.over = true;
            e.parts.clear();
            break;
        }
        let (Some(m), Some(c), Some(w)) = (p.measured, p.control, p.wheels) else {
            break;
        };
        let error = crate::controller::tracking_error(&reference.reference.pose, &pose.pose);
        e.metrics
            .record(&error, &reference.reference.pose, &pose.pose, &c.command);
        let record = TickRecord {
            tick: e.next,
            reference: reference.reference,
            pose: pose.pose,
            measured: m.pose,
            error,
            controller: crate::controller::ControllerOutput {
                command: c.command,
                error: c.error,
                signals: c.signals,
            },
            applied: w.command,
        };
        e.log.append(&record)?;
        done.send(TickDone {
            episode: e.episode,
            tick: e.next,
            episode_over: 0,
            diverged: 0,
        })?;
        e.parts.remove(&e.next);
        e.next += 1;
    }
    Ok(())
}

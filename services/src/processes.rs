//! The five service processes: each wires its step function to its topics.

use crate::config::scenario::Scenario;
use crate::controller::Controller;
use crate::disturbance::Disturbance;
use crate::ipc::{serve, Admit, ClockEvent, Input, Output, Payload, Runtime, Sequence};
use crate::metrics::MetricsAccumulator;
use crate::plant::Watchdog;
use crate::record::{EpisodeSource, LogEnd, LogHeader, TickLog, TickRecord};
use crate::sim::EpisodeResult;
use crate::tuning::Objective;
use crate::validate::Rejections;
use it2track_types::messages::{
    tick_kind, topics, ControlMsg, EpisodeReset, EpisodeResultMsg, PoseMsg, ReferenceMsg, TickDone,
    WheelMsg,
};
use std::collections::{BTreeMap, VecDeque};
use std::path::{Path, PathBuf};
use std::time::Duration;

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
    let out = Output::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let mut reference = None;
    serve(rt, "reference", &[], |events, _| {
        for event in events {
            match event {
                ClockEvent::Reset(r, _) => reference = Some(plan.scenario(r)?.reference()),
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

/// Samples received but not yet handled, kept until their episode starts.
struct Inbox<T> {
    waiting: Vec<T>,
    /// What the last [`Inbox::take`] handed out, kept to reuse its allocation.
    taken: Vec<T>,
    sequence: Sequence,
}

impl<T: Stamped + Payload> Inbox<T> {
    fn new() -> Self {
        Inbox {
            waiting: Vec::new(),
            taken: Vec::new(),
            sequence: Sequence::default(),
        }
    }

    /// Enters `episode` at tick `from`; older samples are dropped.
    fn reset(&mut self, service: &str, episode: u64, from: u64) -> Result<(), String> {
        self.waiting.retain(|s| s.stamp() >= (episode, from));
        self.sequence.reset_from(service, episode, from)
    }

    /// Takes in everything `input` received.
    fn receive(&mut self, input: &Input<T>) -> Result<(), String> {
        input.drain_into(&mut self.waiting)
    }

    /// The waiting samples of the current episode, in order; earlier episodes' (stale),
    /// repeats and late ones are refused and counted in `counts`, and so are skipped ticks.
    fn take(
        &mut self,
        service: &str,
        topic: &str,
        counts: &mut Rejections,
    ) -> Result<&[T], String> {
        self.taken.clear();
        let Some(current_episode) = self.sequence.episode() else {
            return Ok(&self.taken);
        };
        let mut later = 0;
        for i in 0..self.waiting.len() {
            let s = self.waiting[i];
            let (episode, tick) = s.stamp();
            if episode > current_episode {
                self.waiting[later] = s;
                later += 1;
                continue;
            }
            match self.sequence.admit(service, topic, episode, tick)? {
                Admit::Current { missing } => {
                    counts.missing += missing;
                    self.taken.push(s);
                }
                Admit::Stale | Admit::OutOfOrder => counts.rejected += 1,
            }
        }
        self.waiting.truncate(later);
        Ok(&self.taken)
    }
}

fn plant(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let wheels = Input::<WheelMsg>::open_passive(rt, topics::WHEELS)?;
    let out = Output::<PoseMsg>::open(rt, topics::POSE)?;
    let mut inbox = Inbox::new();
    let mut state: Option<(Scenario, it2track_types::Pose, Watchdog)> = None;
    // The clock wakes the plant; the wheels of tick k wait for tick k+1.
    serve(rt, "plant", &[], |events, counts| {
        inbox.receive(&wheels)?;
        for event in events {
            match event {
                ClockEvent::Reset(r, from) => {
                    let scenario = plan.scenario(r)?;
                    let pose = scenario.initial_pose;
                    state = Some((scenario, pose, Watchdog::default()));
                    inbox.reset("plant", r.episode, *from)?;
                }
                ClockEvent::Tick(t) => {
                    let (scenario, pose, watchdog) =
                        state.as_mut().ok_or("plant: tick before reset")?;
                    // The command of tick k arrives before tick k+1: integrate it first.
                    if t.tick > 0 {
                        let mut fresh = None;
                        for &w in inbox.take("plant", topics::WHEELS, counts)? {
                            if w.tick + 1 == t.tick && scenario.limits.wheels_ok(&w.command) {
                                fresh = Some(w.command);
                            } else {
                                counts.rejected += 1;
                            }
                        }
                        let command = watchdog.command(fresh, scenario.plant.watchdog_ticks);
                        *pose = scenario.plant.step(*pose, command, scenario.period);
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
    let mut state: Option<(Disturbance, crate::validate::Limits)> = None;
    let (mut pose_inbox, mut command_inbox) = (Inbox::new(), Inbox::new());
    serve(rt, "disturbance", &[&poses, &commands], |events, counts| {
        for event in events {
            if let ClockEvent::Reset(r, from) = event {
                let scenario = plan.scenario(r)?;
                state = Some((
                    Disturbance::new(scenario.disturbance, scenario.period),
                    scenario.limits,
                ));
                pose_inbox.reset("disturbance", r.episode, *from)?;
                command_inbox.reset("disturbance", r.episode, *from)?;
            }
        }
        pose_inbox.receive(&poses)?;
        command_inbox.receive(&commands)?;
        let Some((injector, limits)) = state.as_mut() else {
            return Ok(());
        };
        for &p in pose_inbox.take("disturbance", topics::POSE, counts)? {
            if !limits.pose_ok(&p.pose) {
                counts.rejected += 1;
                continue;
            }
            for &(tick, pose) in injector.pose_samples(p.tick, p.pose) {
                measured.send(PoseMsg { tick, pose, ..p })?;
            }
        }
        for &c in command_inbox.take("disturbance", topics::CONTROL, counts)? {
            if !limits.wheels_ok(&c.command) {
                counts.rejected += 1;
                continue;
            }
            for &(tick, command) in injector.command_samples(c.tick, c.command) {
                wheels.send(WheelMsg {
                    episode: c.episode,
                    tick,
                    command,
                })?;
            }
        }
        Ok(())
    })
}

/// The controller's inputs of one episode: references and valid measured poses, each in the
/// order of their ticks (their inboxes admit them so).
#[derive(Default)]
struct ControllerInputs {
    references: VecDeque<ReferenceMsg>,
    poses: VecDeque<PoseMsg>,
    /// The latest tick of any measured pose admitted, valid or not.
    poses_through: Option<u64>,
    /// The latest tick of any reference admitted.
    references_through: Option<u64>,
}

impl ControllerInputs {
    /// Whether the latest measured pose's reference is due but not here: the previous tick's
    /// came (or none has yet). A reference stream that stopped earlier is not waited for.
    fn reference_is_late(&self) -> bool {
        match (self.poses_through, self.references_through) {
            (Some(pose), Some(reference)) => pose == reference + 1,
            (Some(_), None) => true,
            (None, _) => false,
        }
    }

    /// The next tick with both inputs, in order; a reference whose measured pose was
    /// skipped or refused is dropped (that tick is lost), and so is a pose whose reference
    /// was (a later reference came first).
    fn next(&mut self) -> Option<(ReferenceMsg, PoseMsg)> {
        while let Some(tick) = self.references.front().map(|r| r.tick) {
            while self.poses.front().is_some_and(|p| p.tick < tick) {
                self.poses.pop_front();
            }
            if self.poses.front().is_some_and(|p| p.tick == tick) {
                return self.references.pop_front().zip(self.poses.pop_front());
            }
            if self.poses_through.is_some_and(|t| t >= tick) {
                self.references.pop_front();
                continue;
            }
            break;
        }
        None
    }
}

/// How long the controller waits for the reference of a measured pose that came first.
const LATE_REFERENCE_WAIT: Duration = Duration::from_millis(2);

/// The measured pose wakes the controller: the reference of the same tick went out at the
/// tick itself, so it is normally here already; if not, the controller waits for it briefly.
fn controller(rt: &Runtime, plan: &Plan) -> Result<(), String> {
    let references = Input::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let measured = Input::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let out = Output::<ControlMsg>::open(rt, topics::CONTROL)?;
    let mut state: Option<(Controller, crate::validate::Limits)> = None;
    let (mut reference_inbox, mut pose_inbox) = (Inbox::new(), Inbox::new());
    let mut inputs = ControllerInputs::default();
    serve(rt, "controller", &[&measured], |events, counts| {
        for event in events {
            if let ClockEvent::Reset(r, from) = event {
                let scenario = plan.scenario(r)?;
                state = Some((scenario.controller()?, scenario.limits));
                reference_inbox.reset("controller", r.episode, *from)?;
                pose_inbox.reset("controller", r.episode, *from)?;
                inputs = ControllerInputs::default();
            }
        }
        let Some((controller, limits)) = state.as_mut() else {
            return Ok(());
        };
        let mut waited = false;
        loop {
            reference_inbox.receive(&references)?;
            pose_inbox.receive(&measured)?;
            for &r in reference_inbox.take("controller", topics::REFERENCE, counts)? {
                inputs.references_through = Some(r.tick);
                inputs.references.push_back(r);
            }
            for &p in pose_inbox.take("controller", topics::MEASURED_POSE, counts)? {
                inputs.poses_through = Some(p.tick);
                if limits.pose_ok(&p.pose) {
                    inputs.poses.push_back(p);
                } else {
                    counts.rejected += 1;
                }
            }
            // Step every tick for which both inputs are here, in order.
            while let Some((reference, pose)) = inputs.next() {
                let o = controller.step(&reference.reference, &pose.pose);
                out.send(ControlMsg {
                    episode: reference.episode,
                    tick: reference.tick,
                    command: o.command,
                    error: o.error,
                    signals: o.signals,
                })?;
            }
            if waited || !inputs.reference_is_late() {
                return Ok(());
            }
            references.wait(LATE_REFERENCE_WAIT)?;
            waited = true;
        }
    })
}

/// Everything the logger needs for one tick.
#[derive(Default, Clone, Copy)]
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
            lost_ticks: u64::from(m.lost_ticks),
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
            lost_ticks: self.lost_ticks.min(u64::from(u32::MAX)) as u32,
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
    lost_ticks: u64,
}

/// Inboxes of the logger's five data inputs.
struct LoggerInboxes {
    references: Inbox<ReferenceMsg>,
    poses: Inbox<PoseMsg>,
    measured: Inbox<PoseMsg>,
    controls: Inbox<ControlMsg>,
    wheels: Inbox<WheelMsg>,
}

/// The logger's list of ticks it could not record, beside the tick log.
pub const GAPS_FILE: &str = "gaps.csv";

fn logger(rt: &Runtime, plan: &Plan, source: &EpisodeSource, run_dir: &Path) -> Result<(), String> {
    let references = Input::<ReferenceMsg>::open_passive(rt, topics::REFERENCE)?;
    let poses = Input::<PoseMsg>::open_passive(rt, topics::POSE)?;
    let measured = Input::<PoseMsg>::open_passive(rt, topics::MEASURED_POSE)?;
    let controls = Input::<ControlMsg>::open_passive(rt, topics::CONTROL)?;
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
    serve(rt, "logger", &[&wheels], |events, counts| {
        for event in events {
            match event {
                ClockEvent::Reset(r, from) => {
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
                    let _ = std::fs::remove_file(run_dir.join(GAPS_FILE));
                    current = Some(LoggerEpisode {
                        episode: r.episode,
                        log: TickLog::create(run_dir, &header).map_err(|e| e.to_string())?,
                        scenario,
                        metrics: MetricsAccumulator::default(),
                        parts: BTreeMap::new(),
                        next: 0,
                        over: false,
                        lost_ticks: 0,
                    });
                    inbox.references.reset("logger", r.episode, *from)?;
                    inbox.poses.reset("logger", r.episode, *from)?;
                    inbox.measured.reset("logger", r.episode, *from)?;
                    inbox.controls.reset("logger", r.episode, *from)?;
                    inbox.wheels.reset("logger", r.episode, *from)?;
                }
                ClockEvent::Tick(t) => {
                    let e = current.as_mut().ok_or("logger: tick before reset")?;
                    e.parts.entry(t.tick).or_default().kind = Some(t.kind);
                }
            }
        }
        inbox.references.receive(&references)?;
        inbox.poses.receive(&poses)?;
        inbox.measured.receive(&measured)?;
        inbox.controls.receive(&controls)?;
        inbox.wheels.receive(&wheels)?;
        let Some(e) = current.as_mut() else {
            return Ok(());
        };
        let limits = e.scenario.limits;
        for &r in inbox.references.take("logger", topics::REFERENCE, counts)? {
            e.parts.entry(r.tick).or_default().reference = Some(r);
        }
        for &p in inbox.poses.take("logger", topics::POSE, counts)? {
            e.parts.entry(p.tick).or_default().pose = Some(p);
        }
        let measured = inbox
            .measured
            .take("logger", topics::MEASURED_POSE, counts)?;
        let controls = inbox.controls.take("logger", topics::CONTROL, counts)?;
        let wheels = inbox.wheels.take("logger", topics::WHEELS, counts)?;
        let mut refuse = |ok: bool| {
            if !ok {
                counts.rejected += 1;
            }
            ok
        };
        for &m in measured {
            if refuse(limits.pose_ok(&m.pose)) {
                e.parts.entry(m.tick).or_default().measured = Some(m);
            }
        }
        for &c in controls {
            if refuse(limits.wheels_ok(&c.command)) {
                e.parts.entry(c.tick).or_default().control = Some(c);
            }
        }
        for &w in wheels {
            if refuse(limits.wheels_ok(&w.command)) {
                e.parts.entry(w.tick).or_default().wheels = Some(w);
            }
        }
        record_complete_ticks(e, run_dir, &done, &results)
    })
}

impl TickParts {
    /// Whether the tick can be recorded, or ends the episode (a final tick needs only the
    /// reference and the pose).
    fn complete(&self) -> bool {
        let ends = self.kind == Some(tick_kind::FINAL);
        self.kind.is_some()
            && self.reference.is_some()
            && self.pose.is_some()
            && (ends
                || (self.measured.is_some() && self.control.is_some() && self.wheels.is_some()))
    }

    /// The samples still missing, by name.
    fn missing(&self) -> String {
        [
            ("clock", self.kind.is_none()),
            ("reference", self.reference.is_none()),
            ("pose", self.pose.is_none()),
            ("measured_pose", self.measured.is_none()),
            ("control", self.control.is_none()),
            ("wheels", self.wheels.is_none()),
        ]
        .iter()
        .filter(|(_, missing)| *missing)
        .map(|(name, _)| *name)
        .collect::<Vec<_>>()
        .join(" ")
    }
}

/// Appends a lost tick to the gap list: what was missing, and the true pose if it came.
fn record_gap(run_dir: &Path, tick: u64, parts: &TickParts) -> Result<(), String> {
    use std::io::Write;
    let path = run_dir.join(GAPS_FILE);
    let fresh = !path.exists();
    let mut file = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(&path)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    let header = if fresh {
        "tick,missing,x,y,theta\n"
    } else {
        ""
    };
    let pose = parts.pose.map_or(",,".to_string(), |p| {
        format!("{:?},{:?},{:?}", p.pose.x, p.pose.y, p.pose.theta)
    });
    writeln!(file, "{header}{tick},{},{pose}", parts.missing())
        .map_err(|e| format!("{}: {e}", path.display()))
}

/// Records every tick whose parts are all in, in order, and ends the episode on its final
/// tick or on divergence. A tick still incomplete when a later one is complete is lost: its
/// samples come in order, so the missing ones will not come.
fn record_complete_ticks(
    e: &mut LoggerEpisode,
    run_dir: &Path,
    done: &Output<TickDone>,
    results: &Output<EpisodeResultMsg>,
) -> Result<(), String> {
    while !e.over {
        // A tick of which nothing arrived (every sample lost, or overwritten in a full
        // buffer) is lost like a partial one.
        let p = e.parts.get(&e.next).copied().unwrap_or_default();
        if let (Some(kind), Some(reference), Some(pose)) = (p.kind, p.reference, p.pose) {
            let diverged = e
                .scenario
                .is_divergent(&reference.reference.pose, &pose.pose);
            if kind == tick_kind::FINAL || diverged {
                let result = EpisodeResult {
                    metrics: e.metrics.finish(),
                    diverged,
                    final_pose: pose.pose,
                    lost_ticks: e.lost_ticks,
                };
                e.log
                    .finish(LogEnd {
                        ticks: result.metrics.steps,
                        lost_ticks: e.lost_ticks,
                        diverged,
                    })
                    .map_err(|e| e.to_string())?;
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
        }
        let (Some(reference), Some(pose), Some(m), Some(c), Some(w)) =
            (p.reference, p.pose, p.measured, p.control, p.wheels)
        else {
            let later_complete = e
                .parts
                .range(e.next + 1..)
                .any(|(_, later)| later.complete());
            if !later_complete {
                break;
            }
            record_gap(run_dir, e.next, &p)?;
            e.lost_ticks += 1;
            e.parts.remove(&e.next);
            e.next += 1;
            continue;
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
        e.log.append(&record).map_err(|e| e.to_string())?;
        // A tick is acknowledged once it is written: a crash of the logger never loses one.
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

#[cfg(test)]
mod tests {
    use super::*;

    fn reference(tick: u64) -> ReferenceMsg {
        ReferenceMsg {
            tick,
            ..ReferenceMsg::default()
        }
    }

    fn pose(tick: u64) -> PoseMsg {
        PoseMsg {
            tick,
            ..PoseMsg::default()
        }
    }

    #[test]
    fn a_measured_pose_waits_for_its_reference_and_then_pairs_with_it() {
        let mut inputs = ControllerInputs::default();
        assert!(!inputs.reference_is_late());
        inputs.poses_through = Some(0);
        inputs.poses.push_back(pose(0));
        assert!(inputs.reference_is_late());
        assert!(inputs.next().is_none());
        inputs.references_through = Some(0);
        inputs.references.push_back(reference(0));
        assert!(!inputs.reference_is_late());
        let (r, p) = inputs.next().unwrap();
        assert_eq!((r.tick, p.tick), (0, 0));
        // A reference whose measured pose was skipped is dropped once a later pose is in.
        inputs.references.push_back(reference(1));
        inputs.references.push_back(reference(2));
        inputs.references_through = Some(2);
        inputs.poses_through = Some(2);
        inputs.poses.push_back(pose(2));
        let (r, _) = inputs.next().unwrap();
        assert_eq!(r.tick, 2);
        assert!(inputs.references.is_empty());
        // The reference of tick 3 is due; once tick 4's pose is in without it, the reference
        // stream has stopped (its service is restarting) and is not waited for.
        inputs.poses_through = Some(3);
        assert!(inputs.reference_is_late());
        inputs.poses_through = Some(4);
        assert!(!inputs.reference_is_late());
        // A pose whose reference was lost is dropped once a later reference is in.
        inputs.poses.extend([pose(5), pose(6)]);
        inputs.poses_through = Some(6);
        inputs.references.push_back(reference(6));
        inputs.references_through = Some(6);
        let (r, p) = inputs.next().unwrap();
        assert_eq!((r.tick, p.tick), (6, 6));
        assert!(inputs.poses.is_empty() && inputs.references.is_empty());
    }
}

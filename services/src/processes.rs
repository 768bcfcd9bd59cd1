//! The five service processes: each wires its step function to its topics.

use crate::controller::Controller;
use crate::disturbance::Disturbance;
use crate::ipc::{check_order, serve, Input, Output, Runtime};
use crate::log::TickLog;
use crate::metrics::MetricsAccumulator;
use crate::scenario::Scenario;
use crate::sim::{EpisodeResult, TickRecord};
use it2track_types::messages::{
    tick_kind, topics, ControlMsg, PoseMsg, ReferenceMsg, Tick, TickDone, WheelMsg,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The service processes, by the name the orchestrator and `docs/interfaces.md` use.
pub const SERVICES: [&str; 5] = ["reference", "plant", "disturbance", "controller", "logger"];

/// Where a service finds its scenario, the run directory and the run's iceoryx2 config.
pub struct ServiceArgs {
    pub scenario: Scenario,
    pub run_dir: PathBuf,
    pub iox_config: PathBuf,
}

pub fn run_service(name: &str, args: ServiceArgs) -> Result<(), String> {
    let rt = Runtime::start(&args.iox_config, name)?;
    match name {
        "reference" => reference(&rt, &args.scenario),
        "plant" => plant(&rt, &args.scenario),
        "disturbance" => disturbance(&rt, &args.scenario),
        "controller" => controller(&rt, &args.scenario),
        "logger" => logger(&rt, &args.scenario, &args.run_dir),
        other => Err(format!(
            "unknown service {other:?} (services: {})",
            SERVICES.join(", ")
        )),
    }
}

fn reference(rt: &Runtime, scenario: &Scenario) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let out = Output::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let reference = scenario.reference();
    serve(rt, "reference", &ticks, &[], |steps| {
        for t in steps {
            out.send(ReferenceMsg {
                episode: t.episode,
                tick: t.tick,
                reference: reference.sample(t.tick as usize),
            })?;
        }
        Ok(())
    })
}

fn plant(rt: &Runtime, scenario: &Scenario) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let wheels = Input::<WheelMsg>::open(rt, topics::WHEELS)?;
    let out = Output::<PoseMsg>::open(rt, topics::POSE)?;
    let mut pose = scenario.initial_pose;
    let mut expected_wheels = 0;
    serve(rt, "plant", &ticks, &[wheels.listener()], |steps| {
        // The command of tick k arrives before tick k+1: integrate it first.
        for w in wheels.drain()? {
            check_order(
                "plant",
                topics::WHEELS,
                &mut expected_wheels,
                w.episode,
                w.tick,
            )?;
            pose = scenario.plant.step(pose, w.command, scenario.period);
        }
        for t in steps {
            out.send(PoseMsg {
                episode: t.episode,
                tick: t.tick,
                pose,
            })?;
        }
        Ok(())
    })
}

fn disturbance(rt: &Runtime, scenario: &Scenario) -> Result<(), String> {
    let poses = Input::<PoseMsg>::open(rt, topics::POSE)?;
    let commands = Input::<ControlMsg>::open(rt, topics::CONTROL)?;
    let measured = Output::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let wheels = Output::<WheelMsg>::open(rt, topics::WHEELS)?;
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let mut injector = Disturbance::new(scenario.disturbance, scenario.period);
    let (mut expected_pose, mut expected_command) = (0, 0);
    serve(
        rt,
        "disturbance",
        &ticks,
        &[poses.listener(), commands.listener()],
        |_| {
            for p in poses.drain()? {
                check_order(
                    "disturbance",
                    topics::POSE,
                    &mut expected_pose,
                    p.episode,
                    p.tick,
                )?;
                let pose = injector.measure(p.tick, p.pose);
                measured.send(PoseMsg { pose, ..p })?;
            }
            for c in commands.drain()? {
                check_order(
                    "disturbance",
                    topics::CONTROL,
                    &mut expected_command,
                    c.episode,
                    c.tick,
                )?;
                let command = injector.disturb_command(c.tick, c.command);
                wheels.send(WheelMsg {
                    episode: c.episode,
                    tick: c.tick,
                    command,
                })?;
            }
            Ok(())
        },
    )
}

fn controller(rt: &Runtime, scenario: &Scenario) -> Result<(), String> {
    let references = Input::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let measured = Input::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let out = Output::<ControlMsg>::open(rt, topics::CONTROL)?;
    let mut controller: Controller = scenario.controller()?;
    let mut pending_reference: BTreeMap<u64, ReferenceMsg> = BTreeMap::new();
    let mut pending_pose: BTreeMap<u64, PoseMsg> = BTreeMap::new();
    let (mut expected_reference, mut expected_pose) = (0, 0);
    serve(
        rt,
        "controller",
        &ticks,
        &[references.listener(), measured.listener()],
        |_| {
            for r in references.drain()? {
                check_order(
                    "controller",
                    topics::REFERENCE,
                    &mut expected_reference,
                    r.episode,
                    r.tick,
                )?;
                pending_reference.insert(r.tick, r);
            }
            for p in measured.drain()? {
                check_order(
                    "controller",
                    topics::MEASURED_POSE,
                    &mut expected_pose,
                    p.episode,
                    p.tick,
                )?;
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

/// The logger's file with the episode's result.
pub const RESULT_FILE: &str = "result.json";

fn logger(rt: &Runtime, scenario: &Scenario, run_dir: &Path) -> Result<(), String> {
    let ticks = Input::<Tick>::open(rt, topics::TICK)?;
    let references = Input::<ReferenceMsg>::open(rt, topics::REFERENCE)?;
    let poses = Input::<PoseMsg>::open(rt, topics::POSE)?;
    let measured = Input::<PoseMsg>::open(rt, topics::MEASURED_POSE)?;
    let controls = Input::<ControlMsg>::open(rt, topics::CONTROL)?;
    let wheels = Input::<WheelMsg>::open(rt, topics::WHEELS)?;
    let done = Output::<TickDone>::open(rt, topics::TICK_DONE)?;
    let mut log = TickLog::create(run_dir)?;
    let mut metrics = MetricsAccumulator::default();
    let mut parts: BTreeMap<u64, TickParts> = BTreeMap::new();
    let mut next = 0u64;
    let listeners = [
        references.listener(),
        poses.listener(),
        measured.listener(),
        controls.listener(),
        wheels.listener(),
    ];
    serve(rt, "logger", &ticks, &listeners, |steps| {
        for t in steps {
            parts.entry(t.tick).or_default().kind = Some(t.kind);
        }
        for r in references.drain()? {
            parts.entry(r.tick).or_default().reference = Some(r);
        }
        for p in poses.drain()? {
            parts.entry(p.tick).or_default().pose = Some(p);
        }
        for m in measured.drain()? {
            parts.entry(m.tick).or_default().measured = Some(m);
        }
        for c in controls.drain()? {
            parts.entry(c.tick).or_default().control = Some(c);
        }
        for w in wheels.drain()? {
            parts.entry(w.tick).or_default().wheels = Some(w);
        }
        if let Some(stale) = parts.keys().find(|&&k| k < next) {
            return Err(format!(
                "logger: a sample for tick {stale} arrived after that tick was closed"
            ));
        }
        while let Some(p) = parts.get(&next) {
            let (Some(kind), Some(reference), Some(pose)) = (p.kind, p.reference, p.pose) else {
                break;
            };
            let over = |diverged: bool| -> Result<(), String> {
                let result = EpisodeResult {
                    metrics: metrics.finish(),
                    diverged,
                    final_pose: pose.pose,
                };
                let text = serde_json::to_string_pretty(&result).map_err(|e| e.to_string())?;
                std::fs::write(run_dir.join(RESULT_FILE), text)
                    .map_err(|e| format!("{}: {e}", run_dir.display()))?;
                done.send(TickDone {
                    episode: 0,
                    tick: next,
                    episode_over: 1,
                    diverged: diverged as u32,
                })
            };
            if kind == tick_kind::FINAL {
                over(false)?;
                parts.clear();
                break;
            }
            if scenario.is_divergent(&reference.reference.pose, &pose.pose) {
                over(true)?;
                parts.clear();
                break;
            }
            let (Some(m), Some(c), Some(w)) = (p.measured, p.control, p.wheels) else {
                break;
            };
            let error = crate::controller::tracking_error(&reference.reference.pose, &pose.pose);
            metrics.record(&error, &reference.reference.pose, &pose.pose);
            let record = TickRecord {
                tick: next,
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
            log.append(&record, scenario.period)?;
            done.send(TickDone {
                episode: 0,
                tick: next,
                episode_over: 0,
                diverged: 0,
            })?;
            parts.remove(&next);
            next += 1;
        }
        Ok(())
    })
}

//! `it2track replay RUN_DIR`: feeds every logged tick's inputs back through each service's
//! node, one at a time, and checks that its logged outputs come out bit for bit.

use anyhow::{anyhow, bail, Context, Result};
use it2track_services::episode_clock::EpisodeClock;
use it2track_services::node::runner::NodeRunner;
use it2track_services::node::{with_node, Node, NodeError, NodeVisitor, Outbox, Records};
use it2track_services::record::{
    read_binary, BinaryLog, EpisodeResult, EpisodeSource, LogEnd, LogError, LogHeader, RecordSink,
    TickRecord, BINARY_FILE,
};
use it2track_types::graph::{Sample, Service};
use it2track_types::messages::{ControlMsg, EpisodeReset, PoseMsg, ReferenceMsg, WheelMsg};
use it2track_types::Pose;
use serde_json::{json, Value};
use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

/// Mismatches of one service's outputs.
#[derive(Default)]
struct Check {
    checked: u64,
    mismatches: u64,
    first: Option<String>,
}

impl Check {
    /// Compares `replayed` with `logged` bit for bit: their bytes, and what to show of them.
    fn compare(
        &mut self,
        tick: u64,
        what: &str,
        replayed: Option<(&[u8], &dyn std::fmt::Debug)>,
        logged: (&[u8], &dyn std::fmt::Debug),
    ) {
        self.checked += 1;
        if replayed.is_some_and(|(bytes, _)| bytes == logged.0) {
            return;
        }
        self.mismatches += 1;
        self.first.get_or_insert_with(|| match replayed {
            Some((_, r)) => format!("tick {tick}: {what} logged {:?}, replayed {r:?}", logged.1),
            None => format!(
                "tick {tick}: {what} logged {:?}, nothing replayed",
                logged.1
            ),
        });
    }

    fn json(&self) -> Value {
        json!({"checked": self.checked, "mismatches": self.mismatches, "first": self.first})
    }
}

/// The samples of a logged tick, in the order they travel within it.
fn logged_samples(episode: u64, row: &TickRecord) -> [Sample; 5] {
    let (tick, c) = (row.tick, &row.controller);
    let pose = |pose: Pose| PoseMsg {
        episode,
        tick,
        pose,
    };
    [
        Sample::Reference(ReferenceMsg {
            episode,
            tick,
            reference: row.reference,
        }),
        Sample::Pose(pose(row.pose)),
        Sample::MeasuredPose(pose(row.measured)),
        Sample::Control(ControlMsg {
            episode,
            tick,
            command: c.command,
            error: c.error,
            signals: c.signals,
        }),
        Sample::Wheels(WheelMsg {
            episode,
            tick,
            command: row.applied,
        }),
    ]
}

/// Where a replayed node's samples go: kept, to be compared with the log's.
#[derive(Default)]
struct Collected(Vec<Sample>);

impl Outbox for Collected {
    fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
        self.0.push(sample);
        Ok(())
    }
}

/// The logger's records, kept to be compared with the log's.
#[derive(Default, Clone)]
struct Captured(Rc<RefCell<Vec<TickRecord>>>);

impl RecordSink for Captured {
    fn begin(&mut self, _: &LogHeader) -> Result<(), LogError> {
        Ok(())
    }
    fn record(&mut self, record: &TickRecord) -> Result<(), LogError> {
        self.0.borrow_mut().push(*record);
        Ok(())
    }
    fn gap(&mut self, _: u64, _: &str, _: Option<Pose>) -> Result<(), LogError> {
        Ok(())
    }
    fn finish(&mut self, _: LogEnd, _: &EpisodeResult) -> Result<(), LogError> {
        Ok(())
    }
}

/// One service's node run through the logged episode: each tick's clock and the logged
/// samples it subscribes to go in, in their order, then those of earlier services' replays
/// that the log does not hold (the estimator's poses); what it publishes that the log holds is
/// compared with the log, and the rest is handed on.
struct Replay<'a> {
    clock: EpisodeClock,
    reset: EpisodeReset,
    rows: &'a [TickRecord],
    /// Per tick, the unlogged samples replayed so far.
    unlogged: &'a mut [Vec<Sample>],
}

impl NodeVisitor for Replay<'_> {
    type Output = Result<Check, NodeError>;

    fn visit<N: Node>(self, node: N) -> Self::Output {
        let wiring = N::SERVICE.wiring();
        let (mut runner, mut out, mut check) = (
            NodeRunner::new(node),
            Collected::default(),
            Check::default(),
        );
        for sample in self.clock.opening(self.reset) {
            runner.deliver(&sample)?;
        }
        runner.wake(&mut out)?;
        for (row, unlogged) in self.rows.iter().zip(self.unlogged.iter_mut()) {
            let k = row.tick;
            out.0.clear();
            runner.deliver(&Sample::Tick(self.clock.tick(k)))?;
            runner.wake(&mut out)?;
            let logged = logged_samples(self.reset.episode, row);
            let inputs = logged.iter().chain(unlogged.iter());
            for sample in inputs.filter(|s| wiring.input(s.topic()).is_some()) {
                runner.deliver(sample)?;
                runner.wake(&mut out)?;
            }
            for sample in logged
                .iter()
                .filter(|s| wiring.publishes.contains(&s.topic()))
            {
                let replayed = out.0.iter().find(|r| r.topic() == sample.topic());
                check.compare(
                    k,
                    sample.topic().name(),
                    replayed.map(|r| (r.bytes(), r as &dyn std::fmt::Debug)),
                    (sample.bytes(), sample),
                );
            }
            let is_logged = |s: &Sample| logged.iter().any(|l| l.topic() == s.topic());
            unlogged.extend(out.0.drain(..).filter(|s| !is_logged(s)));
        }
        Ok(check)
    }
}

pub fn run(dir: &Path, json_output: bool, prefix: bool) -> Result<()> {
    let path = dir.join(BINARY_FILE);
    let log = read_binary(&path)?;
    replayable(&log, dir, prefix)?;
    let checks = replay_services(&log).map_err(|e| anyhow!("{}: {e:#}", path.display()))?;
    if !report(&path, &log, &checks, json_output) {
        bail!("{}: the log is not reproduced", path.display());
    }
    Ok(())
}

/// Refuses a log that cannot be replayed tick by tick: cut short (unless `prefix`),
/// inconsistent, or with lost ticks.
fn replayable(log: &BinaryLog, dir: &Path, prefix: bool) -> Result<()> {
    let path = dir.join(BINARY_FILE);
    let rows = &log.records;
    match log.end {
        None if !prefix => bail!(
            "{}: incomplete: {} ticks and no end entry (the episode was cut short, or the log \
             is still being written); replay --prefix checks the ticks it has",
            path.display(),
            rows.len()
        ),
        Some(end) if end.ticks != rows.len() as u64 => bail!(
            "{}: inconsistent: its end entry counts {} ticks, but it holds {}",
            path.display(),
            end.ticks,
            rows.len()
        ),
        _ => {}
    }
    if let Some((i, row)) = rows.iter().enumerate().find(|(i, r)| r.tick != *i as u64) {
        bail!(
            "{}: tick {i} is not in the log (the next logged tick is {}); an episode with lost \
             ticks (see {}) cannot be replayed step by step",
            path.display(),
            row.tick,
            dir.join(it2track_services::record::GAPS_FILE).display()
        );
    }
    Ok(())
}

/// Every service's node the logged run ran through the log, its checks in graph order.
fn replay_services(log: &BinaryLog) -> Result<Vec<(Service, Check)>> {
    let (header, rows) = (&log.header, &log.records);
    let source = &header.source;
    let plan =
        std::sync::Arc::new(super::plan_of(source).context("cannot rebuild the logged episode")?);
    let reset =
        EpisodeReset::with_parameters(header.episode, source.scenario_index, &source.parameters)
            .ok_or_else(|| anyhow!("too many parameters in its header"))?;
    let steps = plan.scenario(&reset)?.steps;
    let records = Captured::default();
    let mut checks = Vec::with_capacity(Service::COUNT);
    let mut unlogged = vec![Vec::new(); rows.len()];
    for service in plan.services() {
        let replay = Replay {
            clock: EpisodeClock::new(&reset, steps),
            reset,
            rows,
            unlogged: &mut unlogged,
        };
        let sink = Records {
            sink: records.clone(),
            source: EpisodeSource::default(),
        };
        let check = with_node(service, plan.clone(), sink, replay)
            .and_then(|replayed| replayed)
            .map_err(|e| anyhow!("replaying {}: {e}", service.name()))?;
        checks.push((service, check));
    }
    // The logger's outputs are the records themselves.
    let (_, logger) = checks
        .iter_mut()
        .find(|(s, _)| *s == Service::Logger)
        .ok_or_else(|| anyhow!("no logger in the run"))?;
    let recorded = records.0.borrow();
    let bytes = |r: &TickRecord| -> Vec<u8> {
        r.error
            .as_array()
            .iter()
            .flat_map(|v| v.to_bits().to_le_bytes())
            .collect()
    };
    for (i, row) in rows.iter().enumerate() {
        let replayed = recorded.get(i).map(|r| (bytes(r), r.error));
        logger.compare(
            row.tick,
            "tracking error",
            replayed
                .as_ref()
                .map(|(b, e)| (b.as_slice(), e as &dyn std::fmt::Debug)),
            (&bytes(row), &row.error),
        );
    }
    drop(recorded);
    Ok(checks)
}

/// Prints the checks; true if the log is reproduced.
fn report(path: &Path, log: &BinaryLog, checks: &[(Service, Check)], json_output: bool) -> bool {
    let (header, rows) = (&log.header, &log.records);
    let checks: Vec<(&str, &Check)> = checks.iter().map(|(s, c)| (s.name(), c)).collect();
    let reproduced = checks.iter().all(|(_, c)| c.mismatches == 0);
    if json_output {
        let services: serde_json::Map<String, Value> = checks
            .iter()
            .map(|(n, c)| (n.to_string(), c.json()))
            .collect();
        println!(
            "{}",
            json!({"log": path.display().to_string(), "scenario": header.scenario,
                   "episode": header.episode, "ticks": rows.len(), "complete": log.end.is_some(),
                   "reproduced": reproduced, "services": services})
        );
    } else {
        println!(
            "{}: episode {} of {}, {} ticks{}",
            path.display(),
            header.episode,
            header.scenario,
            rows.len(),
            if log.end.is_some() {
                ""
            } else {
                " (incomplete: checked as a prefix)"
            }
        );
        for (name, c) in checks {
            println!(
                "  {name:<12} {} checks, {} mismatches{}",
                c.checked,
                c.mismatches,
                c.first
                    .as_ref()
                    .map_or(String::new(), |f| format!("; first: {f}"))
            );
        }
        println!(
            "{}",
            if reproduced {
                "reproduced bit for bit"
            } else {
                "NOT reproduced"
            }
        );
    }
    reproduced
}

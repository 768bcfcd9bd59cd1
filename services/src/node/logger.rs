//! The logger: it assembles each tick from every service's sample, records complete ticks
//! in order, lists the ticks it could not record, computes the episode's metrics and
//! acknowledges each recorded tick.

use super::inbox::{EpisodeInput, Inbox};
use super::plan::Plan;
use super::{unexpected, Build, Counts, Io, Node, NodeError, Outbox, Records, Wake};
use crate::config::scenario::Scenario;
use crate::model::controller::ControllerOutput;
use crate::model::limits::Limits;
use crate::model::metrics::MetricsAccumulator;
use crate::record::{EpisodeResult, EpisodeSource, LogEnd, LogHeader, RecordSink, TickRecord};
use it2track_types::graph::{Sample, Service, Topic};
use it2track_types::messages::{
    ControlMsg, EpisodeReset, PoseMsg, ReferenceMsg, Tick, TickDone, TickKind, WheelMsg,
};
use std::collections::VecDeque;
use std::sync::Arc;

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

impl TickParts {
    /// Whether the tick can be recorded, or ends the episode (a final tick needs only the
    /// reference and the pose).
    fn complete(&self) -> bool {
        let ends = self.kind == Some(TickKind::Final as u32);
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

/// The logger's state within one episode.
struct LoggerEpisode {
    episode: u64,
    scenario: Scenario,
    metrics: MetricsAccumulator,
    /// The parts of tick `next + i` at `i`.
    parts: VecDeque<TickParts>,
    next: u64,
    over: bool,
    lost_ticks: u64,
    /// Ticks written to the log.
    recorded: u64,
}

impl LoggerEpisode {
    /// The parts of `tick`, unless it is already recorded or lost.
    fn part(&mut self, tick: u64) -> Option<&mut TickParts> {
        let at = usize::try_from(tick.checked_sub(self.next)?).ok()?;
        if at >= self.parts.len() {
            self.parts.resize(at + 1, TickParts::default());
        }
        self.parts.get_mut(at)
    }
}

pub struct LoggerNode<S: RecordSink> {
    plan: Arc<Plan>,
    sink: S,
    /// What the run's episodes come from, recorded in each log's header.
    source: EpisodeSource,
    current: Option<LoggerEpisode>,
    references: Inbox<ReferenceMsg>,
    poses: Inbox<PoseMsg>,
    measured: Inbox<PoseMsg>,
    controls: Inbox<ControlMsg>,
    wheels: Inbox<WheelMsg>,
}

impl<S: RecordSink> LoggerNode<S> {
    pub fn new(plan: Arc<Plan>, sink: S, source: EpisodeSource) -> Self {
        let service = Service::Logger;
        LoggerNode {
            plan,
            sink,
            source,
            current: None,
            references: Inbox::new(service, Topic::Reference),
            poses: Inbox::new(service, Topic::Pose),
            measured: Inbox::new(service, Topic::MeasuredPose),
            controls: Inbox::new(service, Topic::Control),
            wheels: Inbox::new(service, Topic::Wheels),
        }
    }
}

impl<S: RecordSink> LoggerNode<S> {
    /// Places an admitted sample in its tick's parts, if `valid` holds for the episode's
    /// limits (a refused one is counted) and the tick is not already recorded or lost.
    #[inline]
    fn place(
        &mut self,
        tick: u64,
        counts: &mut Counts,
        valid: impl FnOnce(&Limits) -> bool,
        put: impl FnOnce(&mut TickParts),
    ) {
        let Some(e) = self.current.as_mut() else {
            return;
        };
        if !valid(&e.scenario.limits) {
            counts.rejected += 1;
        } else if let Some(part) = e.part(tick) {
            put(part);
        }
    }
}

impl<S: RecordSink> Build<S> for LoggerNode<S> {
    fn build(plan: Arc<Plan>, records: &mut Option<Records<S>>) -> Result<Self, NodeError> {
        let Records { sink, source } = records
            .take()
            .ok_or_else(|| NodeError::Plan("a second logger: its records are taken".into()))?;
        Ok(LoggerNode::new(plan, sink, source))
    }
}

impl<S: RecordSink> Node for LoggerNode<S> {
    const SERVICE: Service = Service::Logger;

    fn reset(&mut self, reset: &EpisodeReset) -> Result<(), NodeError> {
        let scenario = self.plan.scenario(reset)?;
        let header = LogHeader::new(
            reset.episode,
            &scenario.name,
            scenario.period,
            EpisodeSource {
                scenario_index: reset.scenario,
                parameters: reset.parameters().to_vec(),
                ..self.source.clone()
            },
        );
        self.sink.begin(&header)?;
        self.current = Some(LoggerEpisode {
            episode: reset.episode,
            scenario,
            metrics: MetricsAccumulator::default(),
            parts: VecDeque::new(),
            next: 0,
            over: false,
            lost_ticks: 0,
            recorded: 0,
        });
        Ok(())
    }

    fn inboxes(&mut self) -> Vec<&mut dyn EpisodeInput> {
        vec![
            &mut self.references,
            &mut self.poses,
            &mut self.measured,
            &mut self.controls,
            &mut self.wheels,
        ]
    }

    fn tick<O: Outbox>(&mut self, tick: &Tick, _io: &mut Io<O>) -> Result<(), NodeError> {
        let e = self
            .current
            .as_mut()
            .ok_or_else(|| NodeError::Protocol("logger: tick before reset".into()))?;
        if let Some(part) = e.part(tick.tick) {
            part.kind = Some(tick.kind);
        }
        Ok(())
    }

    #[inline(always)]
    fn receive(&mut self, sample: &Sample, counts: &mut Counts) -> Result<(), NodeError> {
        let any = |_: &Limits| true;
        match *sample {
            Sample::Reference(r) => {
                if let Some(r) = self.references.admit(r, counts)? {
                    self.place(r.tick, counts, any, |p| p.reference = Some(r));
                }
            }
            Sample::Pose(p) => {
                if let Some(p) = self.poses.admit(p, counts)? {
                    self.place(p.tick, counts, any, |t| t.pose = Some(p));
                }
            }
            Sample::MeasuredPose(m) => {
                if let Some(m) = self.measured.admit(m, counts)? {
                    let valid = |l: &Limits| l.pose_ok(&m.pose);
                    self.place(m.tick, counts, valid, |p| p.measured = Some(m));
                }
            }
            Sample::Control(c) => {
                if let Some(c) = self.controls.admit(c, counts)? {
                    let valid = |l: &Limits| l.wheels_ok(&c.command);
                    self.place(c.tick, counts, valid, |p| p.control = Some(c));
                }
            }
            Sample::Wheels(w) => {
                if let Some(w) = self.wheels.admit(w, counts)? {
                    let valid = |l: &Limits| l.wheels_ok(&w.command);
                    self.place(w.tick, counts, valid, |p| p.wheels = Some(w));
                }
            }
            ref other => return Err(unexpected(Self::SERVICE, other)),
        }
        Ok(())
    }

    fn wake<O: Outbox>(&mut self, io: &mut Io<O>) -> Result<Wake, NodeError> {
        if let Some(e) = self.current.as_mut() {
            record_complete_ticks(e, &mut self.sink, io.out)?;
        }
        Ok(Wake::Done)
    }
}

/// Records every tick whose parts are all in, in order, and ends the episode on its final
/// tick or on divergence. A tick still incomplete when a later one is complete is lost: its
/// samples come in order, so the missing ones will not come.
fn record_complete_ticks<S: RecordSink, O: Outbox>(
    e: &mut LoggerEpisode,
    sink: &mut S,
    out: &mut O,
) -> Result<(), NodeError> {
    while !e.over {
        // Samples come in order: a tick without any part has no later one either.
        let Some(p) = e.parts.front() else {
            break;
        };
        if let (Some(kind), Some(reference), Some(pose)) = (p.kind, &p.reference, &p.pose) {
            let diverged = e
                .scenario
                .is_divergent(&reference.reference.pose, &pose.pose);
            let last = kind == TickKind::Final as u32;
            if last || diverged {
                if last && !diverged && e.scenario.metric_window.counts(e.next, true) {
                    let error = e
                        .scenario
                        .tracking_error(&reference.reference.pose, &pose.pose);
                    e.metrics
                        .record(&error, &reference.reference.pose, &pose.pose, None);
                }
                let result = EpisodeResult {
                    metrics: e.metrics.finish(),
                    diverged,
                    final_pose: pose.pose,
                    lost_ticks: e.lost_ticks,
                };
                let end = LogEnd {
                    ticks: e.recorded,
                    lost_ticks: e.lost_ticks,
                    diverged,
                };
                sink.finish(end, &result)?;
                out.send(Sample::EpisodeResult(Box::new(result.message(e.episode))))?;
                out.send(Sample::TickDone(TickDone {
                    episode: e.episode,
                    tick: e.next,
                    episode_over: 1,
                    diverged: diverged as u32,
                }))?;
                e.over = true;
                e.parts.clear();
                break;
            }
        }
        let (Some(reference), Some(pose), Some(m), Some(c), Some(w)) =
            (&p.reference, &p.pose, &p.measured, &p.control, &p.wheels)
        else {
            // A tick still incomplete when a later one is complete is lost.
            let later_complete = e.parts.iter().skip(1).any(TickParts::complete);
            if !later_complete {
                break;
            }
            sink.gap(e.next, &p.missing(), p.pose.map(|p| p.pose))?;
            e.lost_ticks += 1;
            e.parts.pop_front();
            e.next += 1;
            continue;
        };
        let error = e
            .scenario
            .tracking_error(&reference.reference.pose, &pose.pose);
        if e.scenario.metric_window.counts(e.next, false) {
            e.metrics.record(
                &error,
                &reference.reference.pose,
                &pose.pose,
                Some(&c.command),
            );
        }
        e.recorded += 1;
        sink.record(&TickRecord {
            tick: e.next,
            reference: reference.reference,
            pose: pose.pose,
            measured: m.pose,
            error,
            controller: ControllerOutput {
                command: c.command,
                error: c.error,
                signals: c.signals,
            },
            applied: w.command,
        })?;
        // A tick is acknowledged once it is written: a crash of the logger never loses one.
        out.send(Sample::TickDone(TickDone {
            episode: e.episode,
            tick: e.next,
            episode_over: 0,
            diverged: 0,
        }))?;
        e.parts.pop_front();
        e.next += 1;
    }
    Ok(())
}

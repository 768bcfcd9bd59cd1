//! The in-process simulator: the five nodes the service processes run, driven through an
//! in-memory bus with the pipeline's lockstep clock. A published sample reaches its
//! subscribers as the service graph says, a waking one wakes them, and a tick is over when
//! nothing is left to deliver, as a lockstep tick is when the logger acknowledges it or its
//! deadline passes. While the orchestrator waits out a deadline, the pipeline's services
//! wake on their own and read what they have; the simulator then does the same.

use crate::config::scenario::Scenario;
use crate::node::controller::ControllerNode;
use crate::node::disturbance::DisturbanceNode;
use crate::node::logger::LoggerNode;
use crate::node::plan::Plan;
use crate::node::plant::PlantNode;
use crate::node::reference::ReferenceNode;
use crate::node::runner::NodeRunner;
use crate::node::{Counts, NodeError, Outbox};
use crate::record::{Discard, EpisodeResult, EpisodeSource, RecordSink, RunDirectory};
use it2track_types::graph::{participants, Sample, Service, Topic, Wakes};
use it2track_types::messages::{EpisodeReset, EpisodeResultMsg, Tick, TickDone, TickKind};
use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;

/// Consecutive ticks without an acknowledgement after which a lockstep episode stops:
/// nothing gets through.
pub const MAX_CONSECUTIVE_LOST: u64 = 100;

/// Samples published during one node's wake, routed once it returns.
#[derive(Default)]
struct Published(Vec<Sample>);

impl Outbox for Published {
    fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
        self.0.push(sample);
        Ok(())
    }
}

/// The five nodes, by their place on the bus.
struct Nodes<S: RecordSink> {
    reference: NodeRunner<ReferenceNode>,
    plant: NodeRunner<PlantNode>,
    disturbance: NodeRunner<DisturbanceNode>,
    controller: NodeRunner<ControllerNode>,
    logger: NodeRunner<LoggerNode<S>>,
}

impl<S: RecordSink> Nodes<S> {
    #[inline]
    fn deliver(&mut self, service: Service, sample: &Sample) -> Result<(), NodeError> {
        match service {
            Service::Reference => self.reference.deliver(sample),
            Service::Plant => self.plant.deliver(sample),
            Service::Disturbance => self.disturbance.deliver(sample),
            Service::Controller => self.controller.deliver(sample),
            Service::Logger => self.logger.deliver(sample),
        }
    }

    /// A node's wish to wait for a late input is moot here: everything sent is delivered.
    fn wake(&mut self, service: Service, out: &mut Published) -> Result<(), NodeError> {
        match service {
            Service::Reference => self.reference.wake(out),
            Service::Plant => self.plant.wake(out),
            Service::Disturbance => self.disturbance.wake(out),
            Service::Controller => self.controller.wake(out),
            Service::Logger => self.logger.wake(out),
        }
        .map(|_| ())
    }
}

/// The five nodes and the bus between them.
pub struct Simulation<S: RecordSink> {
    nodes: Nodes<S>,
    /// Per topic, who subscribes (a service, or the orchestrator) and whether it wakes them.
    routes: Vec<Vec<(Option<Service>, bool)>>,
    /// Nodes to wake, in order, and which of them are queued.
    scheduled: VecDeque<Service>,
    queued: [bool; 5],
    /// Nodes with samples they have not acted on.
    unread: [bool; 5],
    published: Published,
    /// What reached the orchestrator.
    orchestrator: Vec<Sample>,
    next_episode: u64,
}

impl<S: RecordSink> Simulation<S> {
    pub fn new(plan: Arc<Plan>, sink: S, source: EpisodeSource) -> Self {
        let routes = Topic::ALL
            .iter()
            .map(|topic| {
                participants()
                    .filter_map(|w| {
                        let input = w.subscribes.iter().find(|input| input.topic == *topic)?;
                        Some((Service::from_name(w.name), input.wakes == Wakes::Always))
                    })
                    .collect()
            })
            .collect();
        Simulation {
            nodes: Nodes {
                reference: NodeRunner::new(ReferenceNode::new(plan.clone())),
                plant: NodeRunner::new(PlantNode::new(plan.clone())),
                disturbance: NodeRunner::new(DisturbanceNode::new(plan.clone())),
                controller: NodeRunner::new(ControllerNode::new(plan.clone())),
                logger: NodeRunner::new(LoggerNode::new(plan, sink, source)),
            },
            routes,
            scheduled: VecDeque::new(),
            queued: [false; 5],
            unread: [false; 5],
            published: Published::default(),
            orchestrator: Vec::new(),
            next_episode: 0,
        }
    }

    /// Hands `sample` to its subscribers and schedules those it wakes.
    #[inline]
    fn route(&mut self, sample: &Sample) -> Result<(), NodeError> {
        let topic = sample.topic() as usize;
        for i in 0..self.routes[topic].len() {
            let (subscriber, wakes) = self.routes[topic][i];
            match subscriber {
                None => self.orchestrator.push(sample.clone()),
                Some(service) => self.hand(service, wakes, sample)?,
            }
        }
        Ok(())
    }

    #[inline]
    fn hand(&mut self, service: Service, wakes: bool, sample: &Sample) -> Result<(), NodeError> {
        self.nodes.deliver(service, sample)?;
        let at = service as usize;
        self.unread[at] = true;
        if wakes && !self.queued[at] {
            self.queued[at] = true;
            self.scheduled.push_back(service);
        }
        Ok(())
    }

    fn wake(&mut self, service: Service) -> Result<(), NodeError> {
        self.unread[service as usize] = false;
        self.nodes.wake(service, &mut self.published)?;
        let mut published = std::mem::take(&mut self.published.0);
        let routed = published.iter().try_for_each(|sample| self.route(sample));
        published.clear();
        self.published.0 = published;
        routed?;
        Ok(())
    }

    /// The orchestrator publishes `sample`; every node it wakes acts, and every node they
    /// wake, until the bus is quiet.
    fn publish(&mut self, sample: Sample) -> Result<(), NodeError> {
        self.route(&sample)?;
        self.settle()
    }

    fn settle(&mut self) -> Result<(), NodeError> {
        while let Some(service) = self.scheduled.pop_front() {
            self.queued[service as usize] = false;
            self.wake(service)?;
        }
        Ok(())
    }

    /// What the pipeline's services do while the orchestrator waits out a tick's deadline:
    /// each wakes on its own and reads what it has not acted on. False if none had anything.
    fn poll(&mut self) -> Result<bool, NodeError> {
        let mut polled = false;
        while let Some(p) = self.unread.iter().position(|u| *u) {
            self.wake(Service::ALL[p])?;
            self.settle()?;
            polled = true;
        }
        Ok(polled)
    }

    /// The acknowledgement of tick `k` of `episode` (or of the episode's end), if it came.
    fn acknowledgement(&self, episode: u64, k: u64) -> Option<TickDone> {
        self.orchestrator.iter().find_map(|s| match s {
            Sample::TickDone(d) if d.episode == episode && (d.tick == k || d.episode_over == 1) => {
                Some(*d)
            }
            _ => None,
        })
    }

    /// Runs one episode of scenario `reset.scenario` (its episode id is the simulation's own)
    /// in lockstep: the reset, `steps` step ticks and the final tick.
    pub fn episode(&mut self, reset: EpisodeReset, steps: u64) -> Result<EpisodeResult, NodeError> {
        let episode = self.next_episode;
        self.next_episode += 1;
        let reset = EpisodeReset { episode, ..reset };
        self.publish(Sample::Episode(Box::new(reset)))?;
        self.publish(Sample::Tick(Tick::new(episode, 0, TickKind::Reset)))?;
        let mut unacknowledged = 0;
        for k in 0..=steps {
            let kind = if k == steps {
                TickKind::Final
            } else {
                TickKind::Step
            };
            self.orchestrator.clear();
            self.publish(Sample::Tick(Tick::new(episode, k, kind)))?;
            let mut done = self.acknowledgement(episode, k);
            while done.is_none() && self.poll()? {
                done = self.acknowledgement(episode, k);
            }
            match done {
                Some(d) if d.episode_over == 1 => {
                    return self.result(episode).ok_or_else(|| {
                        NodeError::Protocol(format!(
                            "episode {episode} ended without the logger's result"
                        ))
                    })
                }
                Some(_) => unacknowledged = 0,
                None => {
                    unacknowledged += 1;
                    if unacknowledged >= MAX_CONSECUTIVE_LOST {
                        return Err(NodeError::NothingGetsThrough {
                            from: k + 1 - unacknowledged,
                            to: k,
                        });
                    }
                }
            }
        }
        Err(NodeError::Protocol(format!(
            "episode {episode} did not end at its final tick"
        )))
    }

    fn result(&self, episode: u64) -> Option<EpisodeResult> {
        self.orchestrator.iter().find_map(|s| match s {
            Sample::EpisodeResult(r) if r.episode == episode => {
                Some(EpisodeResult::from(&**r as &EpisodeResultMsg))
            }
            _ => None,
        })
    }

    /// Every service's counts in the last episode, in graph order.
    pub fn counts(&self) -> [(Service, Counts); 5] {
        let n = &self.nodes;
        [
            (Service::Reference, n.reference.counts()),
            (Service::Plant, n.plant.counts()),
            (Service::Disturbance, n.disturbance.counts()),
            (Service::Controller, n.controller.counts()),
            (Service::Logger, n.logger.counts()),
        ]
    }
}

/// Runs a whole episode of `scenario` in-process; nothing is written.
pub fn simulate(scenario: &Scenario) -> Result<EpisodeResult, NodeError> {
    let plan = Arc::new(Plan::single(scenario.clone()));
    Simulation::new(plan, Discard, EpisodeSource::default())
        .episode(EpisodeReset::default(), scenario.steps)
}

/// Runs a whole episode of `scenario` in-process, writing its run directory (`ticks.csv`,
/// `ticks.bin`, `gaps.csv`, `result.json`) as the pipeline's logger does; returns the result
/// and every service's counts.
pub fn simulate_into(
    scenario: &Scenario,
    dir: &Path,
    source: EpisodeSource,
) -> Result<(EpisodeResult, [(Service, Counts); 5]), NodeError> {
    let plan = Arc::new(Plan::single(scenario.clone()));
    let mut simulation = Simulation::new(plan, RunDirectory::new(dir), source);
    let result = simulation.episode(EpisodeReset::default(), scenario.steps)?;
    Ok((result, simulation.counts()))
}

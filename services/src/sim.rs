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
use crate::node::{Counts, Node, NodeError, Outbox};
use crate::record::{Discard, EpisodeResult, EpisodeSource, RecordSink, RunDirectory};
use it2track_types::graph::{Sample, Service, Topic, Wakes, ORCHESTRATOR};
use it2track_types::messages::{EpisodeReset, EpisodeResultMsg, Tick, TickDone, TickKind};
use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;

/// Consecutive ticks without an acknowledgement after which a lockstep episode stops:
/// nothing gets through.
pub const MAX_CONSECUTIVE_LOST: u64 = 100;

/// Who a topic's samples reach, from the service graph: a bit per service, in
/// [`Service::ALL`] order.
#[derive(Clone, Copy)]
struct Route {
    receives: u8,
    wakes: u8,
    orchestrator: bool,
}

impl Route {
    const fn of(topic: Topic) -> Route {
        let mut route = Route {
            receives: 0,
            wakes: 0,
            orchestrator: ORCHESTRATOR.input(topic).is_some(),
        };
        let mut s = 0;
        while s < Service::ALL.len() {
            let bit = 1 << s;
            if let Some(input) = Service::ALL[s].wiring().input(topic) {
                route.receives |= bit;
                if matches!(input.wakes, Wakes::Always) {
                    route.wakes |= bit;
                }
            }
            s += 1;
        }
        route
    }

    #[inline(always)]
    const fn reaches(self, service: Service) -> bool {
        self.receives & (1 << service as u8) != 0
    }

    #[inline(always)]
    const fn wakes(self, service: Service) -> bool {
        self.wakes & (1 << service as u8) != 0
    }
}

/// Every topic's route, by [`Topic::ALL`] index, known when the binary is built: a node's
/// send of a sample of a known topic compiles to the hand-overs to its subscribers.
const ROUTES: [Route; Topic::ALL.len()] = {
    let mut routes = [Route::of(Topic::ALL[0]); Topic::ALL.len()];
    let mut t = 1;
    while t < routes.len() {
        routes[t] = Route::of(Topic::ALL[t]);
        t += 1;
    }
    routes
};

/// The five nodes, by their place on the bus.
struct Nodes<S: RecordSink> {
    reference: NodeRunner<ReferenceNode>,
    plant: NodeRunner<PlantNode>,
    disturbance: NodeRunner<DisturbanceNode>,
    controller: NodeRunner<ControllerNode>,
    logger: NodeRunner<LoggerNode<S>>,
}

/// Everything on the bus but the nodes: the wake schedule, and what reached the orchestrator.
struct Traffic {
    /// Nodes to wake, in order, and which of them are queued.
    scheduled: VecDeque<Service>,
    queued: [bool; 5],
    /// Nodes with samples they have not acted on.
    unread: [bool; 5],
    orchestrator: Vec<Sample>,
}

impl Traffic {
    #[inline(always)]
    fn received(&mut self, service: Service, wakes: bool) {
        let at = service as usize;
        self.unread[at] = true;
        if wakes && !self.queued[at] {
            self.queued[at] = true;
            self.scheduled.push_back(service);
        }
    }
}

/// The bus as a publisher sees it: every node but the publisher itself, which is taken out
/// while it acts. A published sample reaches its subscribers at once, in graph order.
struct Bus<'a, S: RecordSink> {
    reference: Option<&'a mut NodeRunner<ReferenceNode>>,
    plant: Option<&'a mut NodeRunner<PlantNode>>,
    disturbance: Option<&'a mut NodeRunner<DisturbanceNode>>,
    controller: Option<&'a mut NodeRunner<ControllerNode>>,
    logger: Option<&'a mut NodeRunner<LoggerNode<S>>>,
    traffic: &'a mut Traffic,
}

/// Hands `sample` to `runner` if `route` reaches it, and notes whether that wakes it.
#[inline(always)]
fn hand<N: Node>(
    runner: &mut Option<&mut NodeRunner<N>>,
    traffic: &mut Traffic,
    route: Route,
    sample: &Sample,
) -> Result<(), NodeError> {
    if !route.reaches(N::SERVICE) {
        return Ok(());
    }
    let runner = runner.as_deref_mut().ok_or_else(|| {
        NodeError::Protocol(format!(
            "{} subscribes to {}, which it publishes",
            N::SERVICE.name(),
            sample.topic().name()
        ))
    })?;
    runner.deliver(sample)?;
    traffic.received(N::SERVICE, route.wakes(N::SERVICE));
    Ok(())
}

impl<S: RecordSink> Outbox for Bus<'_, S> {
    #[inline(always)]
    fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
        let route = ROUTES[sample.topic() as usize];
        hand(&mut self.reference, self.traffic, route, &sample)?;
        hand(&mut self.plant, self.traffic, route, &sample)?;
        hand(&mut self.disturbance, self.traffic, route, &sample)?;
        hand(&mut self.controller, self.traffic, route, &sample)?;
        hand(&mut self.logger, self.traffic, route, &sample)?;
        if route.orchestrator {
            self.traffic.orchestrator.push(sample);
        }
        Ok(())
    }
}

/// Lets `runner` act on what it has, publishing on `bus`. A node's wish to wait for a late
/// input is moot here: everything sent is delivered.
fn act<N: Node, O: Outbox>(
    runner: Option<&mut NodeRunner<N>>,
    bus: &mut O,
) -> Result<(), NodeError> {
    match runner {
        Some(runner) => runner.wake(bus).map(|_| ()),
        None => Ok(()),
    }
}

/// The five nodes and the bus between them.
pub struct Simulation<S: RecordSink> {
    nodes: Nodes<S>,
    traffic: Traffic,
    next_episode: u64,
}

impl<S: RecordSink> Simulation<S> {
    pub fn new(plan: Arc<Plan>, sink: S, source: EpisodeSource) -> Self {
        Simulation {
            nodes: Nodes {
                reference: NodeRunner::new(ReferenceNode::new(plan.clone())),
                plant: NodeRunner::new(PlantNode::new(plan.clone())),
                disturbance: NodeRunner::new(DisturbanceNode::new(plan.clone())),
                controller: NodeRunner::new(ControllerNode::new(plan.clone())),
                logger: NodeRunner::new(LoggerNode::new(plan, sink, source)),
            },
            traffic: Traffic {
                scheduled: VecDeque::with_capacity(Service::ALL.len()),
                queued: [false; 5],
                unread: [false; 5],
                orchestrator: Vec::new(),
            },
            next_episode: 0,
        }
    }

    fn bus(&mut self) -> Bus<'_, S> {
        let Nodes {
            reference,
            plant,
            disturbance,
            controller,
            logger,
        } = &mut self.nodes;
        Bus {
            reference: Some(reference),
            plant: Some(plant),
            disturbance: Some(disturbance),
            controller: Some(controller),
            logger: Some(logger),
            traffic: &mut self.traffic,
        }
    }

    fn wake(&mut self, service: Service) -> Result<(), NodeError> {
        self.traffic.unread[service as usize] = false;
        let mut bus = self.bus();
        match service {
            Service::Reference => act(bus.reference.take(), &mut bus),
            Service::Plant => act(bus.plant.take(), &mut bus),
            Service::Disturbance => act(bus.disturbance.take(), &mut bus),
            Service::Controller => act(bus.controller.take(), &mut bus),
            Service::Logger => act(bus.logger.take(), &mut bus),
        }
    }

    /// The orchestrator publishes `sample`; every node it wakes acts, and every node they
    /// wake, until the bus is quiet.
    fn publish(&mut self, sample: Sample) -> Result<(), NodeError> {
        self.bus().send(sample)?;
        self.settle()
    }

    fn settle(&mut self) -> Result<(), NodeError> {
        while let Some(service) = self.traffic.scheduled.pop_front() {
            self.traffic.queued[service as usize] = false;
            self.wake(service)?;
        }
        Ok(())
    }

    /// What the pipeline's services do while the orchestrator waits out a tick's deadline:
    /// each wakes on its own and reads what it has not acted on. False if none had anything.
    fn poll(&mut self) -> Result<bool, NodeError> {
        let mut polled = false;
        while let Some(p) = self.traffic.unread.iter().position(|u| *u) {
            self.wake(Service::ALL[p])?;
            self.settle()?;
            polled = true;
        }
        Ok(polled)
    }

    /// The acknowledgement of tick `k` of `episode` (or of the episode's end), if it came.
    fn acknowledgement(&self, episode: u64, k: u64) -> Option<TickDone> {
        self.traffic.orchestrator.iter().find_map(|s| match s {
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
            self.traffic.orchestrator.clear();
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
        self.traffic.orchestrator.iter().find_map(|s| match s {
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

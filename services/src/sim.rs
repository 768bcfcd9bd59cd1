//! The in-process simulator: the nodes the service processes run, driven through an
//! in-memory bus with the pipeline's lockstep clock. A published sample reaches its
//! subscribers as the service graph says, a waking one wakes them, and a tick is over when
//! nothing is left to deliver, as a lockstep tick is when the logger acknowledges it or its
//! deadline passes. While the orchestrator waits out a deadline, the pipeline's services
//! wake on their own and read what they have; the simulator then does the same.

use crate::config::scenario::Scenario;
use crate::episode_clock::{EpisodeClock, Progress};
use crate::node::controller::ControllerNode;
use crate::node::disturbance::DisturbanceNode;
use crate::node::estimator::EstimatorNode;
use crate::node::logger::LoggerNode;
use crate::node::plan::Plan;
use crate::node::plant::PlantNode;
use crate::node::reference::ReferenceNode;
use crate::node::runner::NodeRunner;
use crate::node::{Build, Counts, Node, NodeError, Outbox, Records};
use crate::record::{Discard, EpisodeResult, EpisodeSource, RecordSink, RunDirectory};
use it2track_types::graph::{Sample, Service, Topic, Wakes, ORCHESTRATOR};
use it2track_types::messages::{EpisodeReset, EpisodeResultMsg, TickDone};
use std::collections::VecDeque;
use std::path::Path;
use std::sync::Arc;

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

macro_rules! simulation_nodes {
    ($($(#[$doc:meta])* $variant:ident = $wire:literal, $field:ident: $node:ty { $($wiring:tt)* })*) => {
        /// Every service's node, by its place on the bus.
        struct Nodes<S: RecordSink> {
            $($field: NodeRunner<$node>,)*
        }

        /// The bus as a publisher sees it: every node but the publisher itself, which is taken
        /// out while it acts. A published sample reaches its subscribers at once, in graph order.
        struct Bus<'a, S: RecordSink> {
            $($field: Option<&'a mut NodeRunner<$node>>,)*
            traffic: &'a mut Traffic,
        }

        impl<S: RecordSink> Nodes<S> {
            fn build(plan: Arc<Plan>, records: Records<S>) -> Result<Self, NodeError> {
                let mut records = Some(records);
                Ok(Nodes {
                    $($field: NodeRunner::new(<$node as Build<S>>::build(plan.clone(), &mut records)?),)*
                })
            }

            fn bus<'a>(&'a mut self, traffic: &'a mut Traffic) -> Bus<'a, S> {
                Bus {
                    $($field: Some(&mut self.$field),)*
                    traffic,
                }
            }

            fn counts(&self) -> [(Service, Counts); Service::COUNT] {
                [$((Service::$variant, self.$field.counts())),*]
            }
        }

        impl<S: RecordSink> Outbox for Bus<'_, S> {
            #[inline(always)]
            fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
                let route = ROUTES[sample.topic() as usize];
                $(hand(&mut self.$field, self.traffic, route, &sample)?;)*
                if route.orchestrator {
                    self.traffic.orchestrator.push(sample);
                }
                Ok(())
            }
        }

        impl<S: RecordSink> Bus<'_, S> {
            /// Lets `service`'s node act on what it has, publishing on the rest of the bus.
            fn wake(&mut self, service: Service) -> Result<(), NodeError> {
                match service {
                    $(Service::$variant => act(self.$field.take(), self),)*
                }
            }
        }
    };
}

it2track_types::service_table!(simulation_nodes);

/// Everything on the bus but the nodes: the wake schedule, and what reached the orchestrator.
struct Traffic {
    /// Nodes to wake, in order, and which of them are queued.
    scheduled: VecDeque<Service>,
    queued: [bool; Service::COUNT],
    /// Nodes with samples they have not acted on.
    unread: [bool; Service::COUNT],
    /// The services the plan runs: an optional one no scenario asks for is off the bus.
    running: [bool; Service::COUNT],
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

/// Hands `sample` to `runner` if `route` reaches it, and notes whether that wakes it.
#[inline(always)]
fn hand<N: Node>(
    runner: &mut Option<&mut NodeRunner<N>>,
    traffic: &mut Traffic,
    route: Route,
    sample: &Sample,
) -> Result<(), NodeError> {
    if !route.reaches(N::SERVICE) || !traffic.running[N::SERVICE.position()] {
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

/// The nodes and the bus between them.
pub struct Simulation<S: RecordSink> {
    nodes: Nodes<S>,
    traffic: Traffic,
    next_episode: u64,
}

impl<S: RecordSink> Simulation<S> {
    pub fn new(plan: Arc<Plan>, sink: S, source: EpisodeSource) -> Result<Self, NodeError> {
        let services = plan.services();
        Ok(Simulation {
            nodes: Nodes::build(plan, Records { sink, source })?,
            traffic: Traffic {
                scheduled: VecDeque::with_capacity(Service::COUNT),
                queued: [false; Service::COUNT],
                unread: [false; Service::COUNT],
                running: Service::ALL.map(|s| services.contains(&s)),
                orchestrator: Vec::new(),
            },
            next_episode: 0,
        })
    }

    fn bus(&mut self) -> Bus<'_, S> {
        self.nodes.bus(&mut self.traffic)
    }

    fn wake(&mut self, service: Service) -> Result<(), NodeError> {
        self.traffic.unread[service.position()] = false;
        self.bus().wake(service)
    }

    /// The orchestrator publishes `sample`; every node it wakes acts, and every node they
    /// wake, until the bus is quiet.
    fn publish(&mut self, sample: Sample) -> Result<(), NodeError> {
        self.bus().send(sample)?;
        self.settle()
    }

    fn settle(&mut self) -> Result<(), NodeError> {
        while let Some(service) = self.traffic.scheduled.pop_front() {
            self.traffic.queued[service.position()] = false;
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

    /// What completes tick `k` on `clock`, if it came.
    fn acknowledgement(&self, clock: &EpisodeClock, k: u64) -> Option<TickDone> {
        self.traffic.orchestrator.iter().find_map(|s| match s {
            Sample::TickDone(d) if clock.completes(d, k) => Some(*d),
            _ => None,
        })
    }

    /// Runs one episode of scenario `reset.scenario` (its episode id is the simulation's own)
    /// in lockstep: the reset, `steps` step ticks and the final tick.
    pub fn episode(&mut self, reset: EpisodeReset, steps: u64) -> Result<EpisodeResult, NodeError> {
        let reset = EpisodeReset {
            episode: self.next_episode,
            ..reset
        };
        self.next_episode += 1;
        let mut clock = EpisodeClock::new(&reset, steps);
        for sample in clock.opening(reset) {
            self.publish(sample)?;
        }
        for k in clock.ticks() {
            self.traffic.orchestrator.clear();
            self.publish(Sample::Tick(clock.tick(k)))?;
            let mut done = self.acknowledgement(&clock, k);
            while done.is_none() && self.poll()? {
                done = self.acknowledgement(&clock, k);
            }
            if clock.settle(k, done.as_ref(), false)? == Progress::Over {
                let episode = clock.episode();
                return self.result(episode).ok_or_else(|| {
                    NodeError::Protocol(format!(
                        "episode {episode} ended without the logger's result"
                    ))
                });
            }
        }
        Err(NodeError::Protocol(format!(
            "episode {} did not end at its final tick",
            clock.episode()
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

    /// The counts of every service the plan runs in the last episode, in graph order.
    pub fn counts(&self) -> Vec<(Service, Counts)> {
        let running = self.traffic.running;
        self.nodes
            .counts()
            .into_iter()
            .filter(|(s, _)| running[s.position()])
            .collect()
    }
}

/// Runs a whole episode of `scenario` in-process; nothing is written.
pub fn simulate(scenario: &Scenario) -> Result<EpisodeResult, NodeError> {
    let plan = Arc::new(Plan::single(scenario.clone()));
    Simulation::new(plan, Discard, EpisodeSource::default())?
        .episode(EpisodeReset::default(), scenario.steps)
}

/// Runs a whole episode of `scenario` in-process, writing its run directory (`ticks.csv`,
/// `ticks.bin`, `gaps.csv`, `result.json`) as the pipeline's logger does; returns the result
/// and every service's counts.
pub fn simulate_into(
    scenario: &Scenario,
    dir: &Path,
    source: EpisodeSource,
) -> Result<(EpisodeResult, Vec<(Service, Counts)>), NodeError> {
    let plan = Arc::new(Plan::single(scenario.clone()));
    let mut simulation = Simulation::new(plan, RunDirectory::new(dir), source)?;
    let result = simulation.episode(EpisodeReset::default(), scenario.steps)?;
    Ok((result, simulation.counts()))
}

//! A participant's ports, opened from its row in the service graph, and a node's process on
//! them.

use crate::port::{open_topic, Input, Output};
use crate::wait::{wait_on, waitset, Waitable};
use crate::{Runtime, TransportError};
use iceoryx2::node::NodeView;
use iceoryx2::prelude::*;
use it2track_services::node::host::{serve, Transport};
use it2track_services::node::{Node, NodeError, Outbox};
use it2track_types::graph::{
    subscribers_among, Payload, Sample, Service, Topic, TopicVisitor, Wakes, Wiring,
};
use it2track_types::messages::TickKind;
use std::collections::BTreeMap;
use std::time::Duration;

/// An output, whatever its payload.
trait AnyOutput {
    fn send(&self, sample: &Sample) -> Result<(), TransportError>;
}

impl<T: Payload> AnyOutput for Output<T> {
    fn send(&self, sample: &Sample) -> Result<(), TransportError> {
        Output::send(self, bytemuck::pod_read_unaligned::<T>(sample.bytes()))
    }
}

/// An input, whatever its payload.
trait AnyInput: Waitable {
    fn drain_into(&self, topic: Topic, into: &mut Vec<Sample>) -> Result<(), TransportError>;
    fn wait(&self, timeout: Duration) -> Result<(), TransportError>;
}

impl<T: Payload> AnyInput for Input<T> {
    fn drain_into(&self, topic: Topic, into: &mut Vec<Sample>) -> Result<(), TransportError> {
        let mut wrong = false;
        self.drain_with(
            |v| match Sample::from_bytes(topic, bytemuck::bytes_of(&v)) {
                Some(sample) => into.push(sample),
                None => wrong = true,
            },
        )?;
        if wrong {
            return Err(TransportError(format!(
                "{}: a sample of the wrong size",
                topic.name()
            )));
        }
        Ok(())
    }

    fn wait(&self, timeout: Duration) -> Result<(), TransportError> {
        Input::wait(self, timeout)
    }
}

struct OpenOutput<'a>(&'a Runtime);

impl TopicVisitor for OpenOutput<'_> {
    type Output = Result<Box<dyn AnyOutput>, TransportError>;
    fn visit<T: Payload>(self, topic: Topic) -> Self::Output {
        Ok(Box::new(Output::<T>::open(self.0, topic.name())?))
    }
}

struct OpenInput<'a>(&'a Runtime, bool);

impl TopicVisitor for OpenInput<'_> {
    type Output = Result<Box<dyn AnyInput>, TransportError>;
    fn visit<T: Payload>(self, topic: Topic) -> Self::Output {
        Ok(Box::new(Input::<T>::create(self.0, topic.name(), self.1)?))
    }
}

/// One participant's inputs and outputs, as its row in the service graph says, on its
/// connection to the run.
pub struct Ports {
    wiring: &'static Wiring,
    outputs: Vec<(Topic, Box<dyn AnyOutput>)>,
    inputs: Vec<(Topic, Wakes, Box<dyn AnyInput>)>,
    // Dropped after the ports it made.
    rt: Runtime,
}

impl Ports {
    /// Opens the inputs first, then the outputs: once the orchestrator sees every subscriber,
    /// no sample is lost.
    pub fn open(rt: Runtime, wiring: &'static Wiring) -> Result<Self, TransportError> {
        let mut inputs = Vec::new();
        for input in wiring.subscribes {
            let listens = input.wakes != Wakes::Never;
            inputs.push((
                input.topic,
                input.wakes,
                input.topic.visit(OpenInput(&rt, listens))?,
            ));
        }
        let mut outputs = Vec::new();
        for &topic in wiring.publishes {
            outputs.push((topic, topic.visit(OpenOutput(&rt))?));
        }
        Ok(Ports {
            rt,
            wiring,
            outputs,
            inputs,
        })
    }

    pub fn send(&self, sample: &Sample) -> Result<(), TransportError> {
        let topic = sample.topic();
        match self.outputs.iter().find(|(t, _)| *t == topic) {
            Some((_, output)) => output.send(sample),
            None => Err(TransportError(format!(
                "{} does not publish {}",
                self.wiring.name,
                topic.name()
            ))),
        }
    }

    /// Everything received since the last call, input by input in graph order. An episode's
    /// reset is published before its reset or join tick, and the tick input comes first, so
    /// the episode input is read only when such a tick came (one receive less per wake).
    pub fn receive(&self, into: &mut Vec<Sample>) -> Result<(), TransportError> {
        let first = into.len();
        for (topic, _, input) in &self.inputs {
            if *topic == Topic::Episode && !starts_an_episode(&into[first..]) {
                continue;
            }
            input.drain_into(*topic, into)?;
        }
        Ok(())
    }

    /// What `topic`'s input received since the last call, oldest first.
    pub fn receive_from(&self, topic: Topic, into: &mut Vec<Sample>) -> Result<(), TransportError> {
        match self.inputs.iter().find(|(t, _, _)| *t == topic) {
            Some((_, _, input)) => input.drain_into(topic, into),
            None => Err(TransportError(format!(
                "{} does not subscribe to {}",
                self.wiring.name,
                topic.name()
            ))),
        }
    }

    fn input(&self, topic: Topic) -> Result<&dyn AnyInput, TransportError> {
        self.inputs
            .iter()
            .find(|(t, wakes, _)| *t == topic && *wakes != Wakes::Never)
            .map(|(_, _, input)| input.as_ref())
            .ok_or_else(|| {
                TransportError(format!(
                    "{} cannot wait for {}",
                    self.wiring.name,
                    topic.name()
                ))
            })
    }

    /// Waits up to `timeout` for samples on `topic` alone: polls briefly, then blocks.
    pub fn wait_for(&self, topic: Topic, timeout: Duration) -> Result<(), TransportError> {
        self.input(topic)?.wait(timeout)
    }

    pub fn runtime(&self) -> &Runtime {
        &self.rt
    }
}

/// What a node sleeps on: a wait set with the listeners of its inputs attached.
struct Sleep<'a> {
    waitset: &'a WaitSet<ipc::Service>,
    inputs: Vec<&'a dyn Waitable>,
}

/// A node's ports with their waking listeners attached to one wait set, and for each input
/// the node may await, one with that input's listener attached too.
struct Attached<'a> {
    ports: &'a Ports,
    waking: Sleep<'a>,
    awaiting: Vec<(Topic, Sleep<'a>)>,
    slept: bool,
}

impl Outbox for Attached<'_> {
    fn send(&mut self, sample: Sample) -> Result<(), NodeError> {
        Ok(self.ports.send(&sample)?)
    }
}

impl Transport for Attached<'_> {
    fn receive(&mut self, into: &mut Vec<Sample>) -> Result<(), NodeError> {
        Ok(self.ports.receive(into)?)
    }

    fn wait(&mut self, awaited: Option<Topic>, timeout: Duration) -> Result<(), NodeError> {
        let sleep = match awaited {
            None => &self.waking,
            Some(topic) => self
                .awaiting
                .iter()
                .find(|(t, _)| *t == topic)
                .map(|(_, sleep)| sleep)
                .ok_or_else(|| {
                    TransportError(format!(
                        "{} cannot wait for {}",
                        self.ports.wiring.name,
                        topic.name()
                    ))
                })?,
        };
        self.slept = wait_on(sleep.waitset, &sleep.inputs, timeout)?;
        Ok(())
    }

    /// The parent is checked when the process slept; a busy process checks the flag alone.
    fn should_stop(&self) -> bool {
        if self.slept {
            self.ports.rt.should_stop()
        } else {
            self.ports.rt.stop_requested()
        }
    }
}

/// Runs `node` in this process on the run's shared memory, until a shutdown tick, a signal
/// or the loss of the orchestrator.
pub fn host<N: Node>(rt: Runtime, node: N) -> Result<(), NodeError> {
    attached(rt, N::SERVICE.wiring(), |transport| serve(transport, node))?
}

/// Calls `run` with `wiring`'s ports on the run's shared memory, as a transport.
pub fn attach<R>(
    rt: Runtime,
    wiring: &'static Wiring,
    run: impl FnOnce(&mut dyn Transport) -> R,
) -> Result<R, NodeError> {
    attached(rt, wiring, |transport| run(transport))
}

fn attached<R>(
    rt: Runtime,
    wiring: &'static Wiring,
    run: impl FnOnce(&mut Attached<'_>) -> R,
) -> Result<R, NodeError> {
    let ports = Ports::open(rt, wiring)?;
    let inputs = |wakes: &dyn Fn(Topic, Wakes) -> bool| -> Vec<&dyn Waitable> {
        ports
            .inputs
            .iter()
            .filter(|(topic, w, _)| wakes(*topic, *w))
            .map(|(_, _, input)| input.as_ref() as &dyn Waitable)
            .collect()
    };
    let awaitable: Vec<Topic> = ports
        .inputs
        .iter()
        .filter(|(_, wakes, _)| *wakes == Wakes::WhenAwaited)
        .map(|(topic, _, _)| *topic)
        .collect();
    let waitsets = (0..=awaitable.len())
        .map(|_| waitset())
        .collect::<Result<Vec<_>, _>>()?;
    let waking = Sleep {
        waitset: &waitsets[0],
        inputs: inputs(&|_, w| w == Wakes::Always),
    };
    let awaiting: Vec<(Topic, Sleep)> = awaitable
        .iter()
        .zip(&waitsets[1..])
        .map(|(&awaited, waitset)| {
            let inputs = inputs(&|t, w| w == Wakes::Always || t == awaited);
            (awaited, Sleep { waitset, inputs })
        })
        .collect();
    let _guards = std::iter::once(&waking)
        .chain(awaiting.iter().map(|(_, sleep)| sleep))
        .flat_map(|sleep| {
            sleep.inputs.iter().map(|input| {
                let listener = input.waking_listener()?;
                sleep
                    .waitset
                    .attach_notification(listener)
                    .map_err(|e| TransportError(format!("cannot attach listener: {e:?}")))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut transport = Attached {
        ports: &ports,
        waking,
        awaiting,
        slept: false,
    };
    Ok(run(&mut transport))
}

/// The first topic still short of its subscribers: (topic, have, need); `None` once every
/// topic has all of them, after which no sample is lost.
pub fn missing_subscribers(
    rt: &Runtime,
    services: &[Service],
) -> Result<Option<(Topic, usize, usize)>, TransportError> {
    struct Count<'a>(&'a Runtime);
    impl TopicVisitor for Count<'_> {
        type Output = Result<usize, TransportError>;
        fn visit<T: Payload>(self, topic: Topic) -> Self::Output {
            let service = open_topic::<T>(&self.0.node, topic.name())?;
            Ok(service.data.dynamic_config().number_of_subscribers())
        }
    }
    for topic in Topic::ALL {
        let (have, need) = (topic.visit(Count(rt))?, subscribers_among(topic, services));
        if have < need {
            return Ok(Some((topic, have, need)));
        }
    }
    Ok(None)
}

/// The nodes of the run `config` belongs to: name -> alive, dead or inaccessible.
pub fn node_states(config: &Config) -> BTreeMap<String, &'static str> {
    let mut states = BTreeMap::new();
    let _ = iceoryx2::node::Node::<ipc::Service>::list(config, |node| {
        let (details, state) = match &node {
            NodeState::Alive(view) => (view.details().clone(), "alive"),
            NodeState::Dead(view) => (view.details().clone(), "dead"),
            _ => (None, "inaccessible"),
        };
        if let Some(d) = details {
            states.insert(d.name().to_string(), state);
        }
        CallbackProgression::Continue
    });
    states
}

fn starts_an_episode(received: &[Sample]) -> bool {
    received.iter().any(|s| {
        matches!(s, Sample::Tick(t)
            if matches!(TickKind::try_from(t.kind), Ok(TickKind::Reset | TickKind::Join)))
    })
}

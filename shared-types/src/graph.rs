//! The service graph as data: the topics and their payloads, and per service what it
//! publishes, what it subscribes to, which inputs wake it, and whether it can rejoin a
//! running episode. Every transport, the simulator, the orchestrator's readiness check,
//! `ps` and the topic table of `docs/interfaces.md` follow this one table.

use crate::messages::{
    ControlMsg, EpisodeReset, EpisodeResultMsg, Heartbeat, PoseMsg, ReferenceMsg, Tick, TickDone,
    WheelMsg,
};

/// What a topic's payload is: a fixed layout without padding, so its bytes are its wire form.
#[cfg(feature = "iceoryx2")]
pub trait Payload:
    bytemuck::Pod + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static
{
}
#[cfg(feature = "iceoryx2")]
impl<T: bytemuck::Pod + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static> Payload for T {}
/// What a topic's payload is: a fixed layout without padding, so its bytes are its wire form.
#[cfg(not(feature = "iceoryx2"))]
pub trait Payload: bytemuck::Pod + std::fmt::Debug + 'static {}
#[cfg(not(feature = "iceoryx2"))]
impl<T: bytemuck::Pod + std::fmt::Debug + 'static> Payload for T {}

/// Code that needs a topic's payload type: [`Topic::visit`] calls it with that type.
pub trait TopicVisitor {
    type Output;
    fn visit<T: Payload>(self, topic: Topic) -> Self::Output;
}

macro_rules! topics {
    ($($(#[$doc:meta])* $variant:ident: $payload:ident $([$boxed:ident])? = $name:literal,)*) => {
        /// A topic: a publish-subscribe service and an event service of the same name.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Topic {
            $($(#[$doc])* $variant,)*
        }

        impl Topic {
            pub const ALL: [Topic; [$(stringify!($variant)),*].len()] = [$(Topic::$variant),*];

            /// The topic's name on every transport.
            pub const fn name(self) -> &'static str {
                match self {
                    $(Topic::$variant => $name,)*
                }
            }

            /// The payload's type name, which iceoryx2 checks between processes.
            pub const fn payload_type_name(self) -> &'static str {
                match self {
                    $(Topic::$variant => concat!("it2track::", stringify!($payload)),)*
                }
            }

            /// The payload's size in bytes.
            pub const fn payload_size(self) -> usize {
                match self {
                    $(Topic::$variant => std::mem::size_of::<$payload>(),)*
                }
            }

            /// Calls `visitor` with this topic's payload type.
            pub fn visit<V: TopicVisitor>(self, visitor: V) -> V::Output {
                match self {
                    $(Topic::$variant => visitor.visit::<$payload>(self),)*
                }
            }
        }

        /// One sample, by the topic it travels on. The two large payloads, sent once per
        /// episode, are boxed, so that the samples of every tick stay small to move.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Sample {
            $($variant(topics!(@held $payload $($boxed)?)),)*
        }

        impl Sample {
            #[inline]
            pub fn topic(&self) -> Topic {
                match self {
                    $(Sample::$variant(_) => Topic::$variant,)*
                }
            }

            /// The payload's bytes: its wire form.
            pub fn bytes(&self) -> &[u8] {
                match self {
                    $(Sample::$variant(v) => bytemuck::bytes_of::<$payload>(v),)*
                }
            }

            /// The sample of `topic` carrying `payload`; `None` if it is not the topic's payload.
            pub fn of<T: Payload>(topic: Topic, payload: &T) -> Option<Sample> {
                Sample::from_bytes(topic, bytemuck::bytes_of(payload))
            }

            /// The sample of `topic` whose payload is `bytes`; `None` if the size is wrong.
            pub fn from_bytes(topic: Topic, bytes: &[u8]) -> Option<Sample> {
                if bytes.len() != topic.payload_size() {
                    return None;
                }
                Some(match topic {
                    $(Topic::$variant => Sample::$variant(
                        bytemuck::pod_read_unaligned::<$payload>(bytes).into(),
                    ),)*
                })
            }
        }
    };
    (@held $payload:ident boxed) => { Box<$payload> };
    (@held $payload:ident) => { $payload };
}

topics! {
    /// The orchestrator's clock: one tick each period (or lockstep).
    Tick: Tick = "it2track/tick",
    /// The orchestrator's episode settings, before each reset or join tick.
    Episode: EpisodeReset [boxed] = "it2track/episode",
    /// The reference trajectory's sample of a tick.
    Reference: ReferenceMsg = "it2track/reference",
    /// The plant's true pose.
    Pose: PoseMsg = "it2track/plant/pose",
    /// The pose the controller measures (after the disturbance injector).
    MeasuredPose: PoseMsg = "it2track/disturbance/measured_pose",
    /// The estimator's pose, which the controller uses instead when the scenario has one.
    PoseEstimate: PoseMsg = "it2track/estimator/pose",
    /// The controller's command and diagnostics.
    Control: ControlMsg = "it2track/controller/command",
    /// The wheel speeds the plant applies (after the disturbance injector).
    Wheels: WheelMsg = "it2track/disturbance/wheels",
    /// The logger's acknowledgement of a recorded tick.
    TickDone: TickDone = "it2track/logger/tick_done",
    /// The logger's summary of a finished episode.
    EpisodeResult: EpisodeResultMsg [boxed] = "it2track/logger/episode_result",
    /// Every service's sign of life.
    Heartbeat: Heartbeat = "it2track/heartbeat",
}

/// Whether an input's samples wake its subscriber.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wakes {
    /// Every sample wakes it.
    Always,
    /// Read when something else wakes it.
    Never,
    /// Read when something else wakes it, and wakes it while the node awaits it.
    WhenAwaited,
}

/// One subscription.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Input {
    pub topic: Topic,
    pub wakes: Wakes,
}

const fn waking(topic: Topic) -> Input {
    Input {
        topic,
        wakes: Wakes::Always,
    }
}

const fn passive(topic: Topic) -> Input {
    Input {
        topic,
        wakes: Wakes::Never,
    }
}

const fn awaited(topic: Topic) -> Input {
    Input {
        topic,
        wakes: Wakes::WhenAwaited,
    }
}

/// One participant's place in the graph.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Wiring {
    pub name: &'static str,
    pub publishes: &'static [Topic],
    /// Its inputs, in the order it reads them.
    pub subscribes: &'static [Input],
    /// Whether a replacement can join a running (paced) episode: it keeps no state that the
    /// episode cannot do without.
    pub rejoinable: bool,
    /// Whether it runs only when a scenario of the run asks for it.
    pub optional: bool,
}

impl Wiring {
    /// Its subscription to `topic`, if it has one.
    pub const fn input(&self, topic: Topic) -> Option<Input> {
        let mut i = 0;
        while i < self.subscribes.len() {
            if self.subscribes[i].topic as u8 == topic as u8 {
                return Some(self.subscribes[i]);
            }
            i += 1;
        }
        None
    }
}

/// The orchestrator: it drives the clock and supervises.
pub const ORCHESTRATOR: Wiring = Wiring {
    name: "orchestrator",
    publishes: &[Topic::Tick, Topic::Episode],
    subscribes: &[
        waking(Topic::TickDone),
        passive(Topic::EpisodeResult),
        passive(Topic::Heartbeat),
    ],
    rejoinable: false,
    optional: false,
};

/// The service table: per service, in the order a tick passes through them, its number on
/// the wire (fixed, whatever its place here), its node's field and type in the services crate,
/// and its wiring. The service enum, its names, heartbeat numbers, the graph, the simulator's
/// nodes and every process's dispatch derive from it: `service_table!(callback)` hands the
/// rows to `callback!`.
#[macro_export]
macro_rules! service_table {
    ($callback:ident) => {
        $callback! {
            /// The reference trajectory's generator.
            Reference = 0, reference: ReferenceNode {
                name: "reference",
                publishes: [Reference, Heartbeat],
                subscribes: [waking(Tick), passive(Episode)],
                rejoinable: true,
                optional: false,
            }
            /// The robot, simulated or a driver.
            Plant = 1, plant: PlantNode {
                name: "plant",
                publishes: [Pose, Heartbeat],
                subscribes: [waking(Tick), passive(Episode), passive(Wheels)],
                rejoinable: false,
                optional: false,
            }
            /// The disturbance injector between the plant and the controller.
            Disturbance = 2, disturbance: DisturbanceNode {
                name: "disturbance",
                publishes: [MeasuredPose, Wheels, Heartbeat],
                subscribes: [passive(Tick), passive(Episode), waking(Pose), waking(Control)],
                rejoinable: true,
                optional: false,
            }
            /// The state estimator between the measured pose and the controller, when a
            /// scenario of the run has an `[estimator]`.
            Estimator = 5, estimator: EstimatorNode {
                name: "estimator",
                publishes: [PoseEstimate, Heartbeat],
                subscribes: [passive(Tick), passive(Episode), passive(Control), waking(MeasuredPose)],
                rejoinable: true,
                optional: true,
            }
            /// The tracking controller.
            Controller = 3, controller: ControllerNode {
                name: "controller",
                publishes: [Control, Heartbeat],
                subscribes: [
                    passive(Tick),
                    passive(Episode),
                    awaited(Reference),
                    waking(MeasuredPose),
                    waking(PoseEstimate),
                ],
                rejoinable: true,
                optional: false,
            }
            /// The logger: the run's records and each tick's acknowledgement.
            Logger = 4, logger: LoggerNode<S> {
                name: "logger",
                publishes: [TickDone, EpisodeResult, Heartbeat],
                subscribes: [
                    passive(Tick),
                    passive(Episode),
                    passive(Reference),
                    passive(Pose),
                    passive(MeasuredPose),
                    passive(Control),
                    waking(Wheels),
                ],
                rejoinable: false,
                optional: false,
            }
        }
    };
}

macro_rules! define_services {
    ($($(#[$doc:meta])* $variant:ident = $wire:literal, $field:ident: $node:ty {
        name: $name:literal,
        publishes: [$($published:ident),* $(,)?],
        subscribes: [$($wakes:ident($subscribed:ident)),* $(,)?],
        rejoinable: $rejoinable:literal,
        optional: $optional:literal $(,)?
    })*) => {
        /// The services, in the order a tick passes through them.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Service {
            $($(#[$doc])* $variant,)*
        }

        const WIRINGS: [Wiring; Service::COUNT] = [$(Wiring {
            name: $name,
            publishes: &[$(Topic::$published),*],
            subscribes: &[$($wakes(Topic::$subscribed)),*],
            rejoinable: $rejoinable,
            optional: $optional,
        }),*];

        impl Service {
            pub const COUNT: usize = [$(Service::$variant),*].len();
            pub const ALL: [Service; Service::COUNT] = [$(Service::$variant),*];

            /// The number heartbeats carry.
            pub const fn wire_number(self) -> u32 {
                match self {
                    $(Service::$variant => $wire,)*
                }
            }

            pub const fn from_wire_number(number: u32) -> Option<Service> {
                match number {
                    $($wire => Some(Service::$variant),)*
                    _ => None,
                }
            }
        }
    };
}

service_table!(define_services);

const _: () = {
    let mut a = 0;
    while a < Service::COUNT {
        let mut b = a + 1;
        while b < Service::COUNT {
            assert!(
                Service::ALL[a].wire_number() != Service::ALL[b].wire_number(),
                "two services share a wire number"
            );
            b += 1;
        }
        a += 1;
    }
};

impl Service {
    pub const fn wiring(self) -> &'static Wiring {
        &WIRINGS[self.position()]
    }

    #[inline]
    pub const fn name(self) -> &'static str {
        self.wiring().name
    }

    /// Its place in [`Service::ALL`].
    #[inline(always)]
    pub const fn position(self) -> usize {
        self as usize
    }

    pub fn from_name(name: &str) -> Option<Service> {
        Service::ALL.into_iter().find(|s| s.name() == name)
    }

    /// The names of every service, for messages.
    pub fn names() -> [&'static str; Service::COUNT] {
        Service::ALL.map(Service::name)
    }
}

/// Everyone in the graph: the orchestrator, then the services.
pub fn participants() -> impl Iterator<Item = &'static Wiring> {
    std::iter::once(&ORCHESTRATOR).chain(WIRINGS.iter())
}

/// How many subscribers `topic` has once everyone is connected.
pub fn subscribers(topic: Topic) -> usize {
    subscribers_among(topic, &Service::ALL)
}

/// How many subscribers `topic` has once the orchestrator and `services` are connected.
pub fn subscribers_among(topic: Topic, services: &[Service]) -> usize {
    std::iter::once(&ORCHESTRATOR)
        .chain(services.iter().map(|s| s.wiring()))
        .filter(|w| w.input(topic).is_some())
        .count()
}

/// Who publishes `topic`.
pub fn publishers(topic: Topic) -> impl Iterator<Item = &'static Wiring> {
    participants().filter(move |w| w.publishes.contains(&topic))
}

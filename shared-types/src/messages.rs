//! The samples the processes exchange over iceoryx2, the services that carry them, and
//! the one function that opens a service, so that every process agrees on its QoS.
//! `docs/interfaces.md` documents the layout of each payload.

use crate::{Pose, ReferenceSample, TrackingError, WheelCommand};
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

/// Version of the interface in `docs/interfaces.md`.
pub const INTERFACE_VERSION: u32 = 3;

/// What a tick asks of the services.
pub mod tick_kind {
    /// Run one control step.
    pub const STEP: u32 = 0;
    /// Publish the final state of the episode; no control step is recorded.
    pub const FINAL: u32 = 1;
    /// Leave the loop and exit.
    pub const SHUTDOWN: u32 = 2;
    /// Start episode `episode` (tick 0 follows); its [`super::EpisodeReset`] is already
    /// on [`super::topics::EPISODE`].
    pub const RESET: u32 = 3;
    /// A restarted service joins the running episode `episode` at tick `tick` (which
    /// follows); its [`super::EpisodeReset`] is on [`super::topics::EPISODE`] again. A service
    /// already in that episode ignores it.
    pub const JOIN: u32 = 4;
}

/// Most parameters an episode reset carries (the IT2 PID's 24 gains).
pub const MAX_PARAMETERS: usize = 24;

/// Episode control, sent by the orchestrator before each episode's reset tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::EpisodeReset")]
pub struct EpisodeReset {
    pub episode: u64,
    /// Which of the run's scenarios (0 for a single-scenario run).
    pub scenario: u32,
    /// How many of `parameters` are set; 0 keeps the scenario's own gains.
    pub parameter_count: u32,
    /// The controller's gains in gain-file order (Table II for the IT2 PID).
    pub parameters: [f64; MAX_PARAMETERS],
}

/// The logger's summary of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::EpisodeResultMsg")]
pub struct EpisodeResultMsg {
    pub episode: u64,
    /// Ticks recorded.
    pub steps: u64,
    pub diverged: u32,
    /// Ticks of the episode the logger could not record (a sample missing or rejected).
    pub lost_ticks: u32,
    /// Robot-frame MSE x, y, theta, path.
    pub mse: [f64; 4],
    /// Global-frame MSE x, y, theta, path.
    pub mse_global: [f64; 4],
    /// Largest robot-frame |error| x, y, theta, and position distance.
    pub max_error: [f64; 4],
    pub max_wheel_speed: f64,
    pub final_pose: Pose,
}

/// The clock: sent by the orchestrator, one per tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::Tick")]
pub struct Tick {
    pub episode: u64,
    pub tick: u64,
    /// One of [`tick_kind`].
    pub kind: u32,
    pub reserved: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::ReferenceMsg")]
pub struct ReferenceMsg {
    pub episode: u64,
    pub tick: u64,
    pub reference: ReferenceSample,
}

/// A pose: the plant's true pose, or the pose the controller measures.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::PoseMsg")]
pub struct PoseMsg {
    pub episode: u64,
    pub tick: u64,
    pub pose: Pose,
}

/// The controller's output with its diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::ControlMsg")]
pub struct ControlMsg {
    pub episode: u64,
    pub tick: u64,
    pub command: WheelCommand,
    /// The error the controller saw, robot frame.
    pub error: TrackingError,
    /// u_x, u_y, u_theta (IT2 PID) or v, omega, 0 (Kanayama).
    pub signals: [f64; 3],
}

/// Wheel speeds as the plant must apply them (after the disturbance injector).
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::WheelMsg")]
pub struct WheelMsg {
    pub episode: u64,
    pub tick: u64,
    pub command: WheelCommand,
}

/// The logger's acknowledgement that a tick is recorded: the end of a lockstep tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::TickDone")]
pub struct TickDone {
    pub episode: u64,
    pub tick: u64,
    /// 1 once the episode is over (finished or diverged), else 0.
    pub episode_over: u32,
    /// 1 if the robot left the divergence limit, else 0.
    pub diverged: u32,
}

/// The service processes, in the order of [`Heartbeat::service`].
pub const SERVICE_NAMES: [&str; 5] = ["reference", "plant", "disturbance", "controller", "logger"];

/// A service's sign of life: sent at least every [`HEARTBEAT_INTERVAL_MS`] while it
/// runs, and whenever its counts change. The orchestrator counts a service whose
/// heartbeats stop for its deadline as hung.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
#[type_name("it2track::Heartbeat")]
pub struct Heartbeat {
    /// Index into [`SERVICE_NAMES`].
    pub service: u32,
    pub pid: u32,
    /// The episode the service is in (`u64::MAX` before the first reset).
    pub episode: u64,
    /// Heartbeats this process has sent, from 1.
    pub count: u64,
    /// Samples of this episode the service refused: not finite, out of range, repeated or
    /// out of order.
    pub rejected: u64,
    /// Ticks of this episode for which an expected sample never arrived.
    pub missing: u64,
}

/// Longest pause between two heartbeats of a waiting service.
pub const HEARTBEAT_INTERVAL_MS: u64 = 100;

// The sizes `docs/interfaces.md` gives.
const _: () = {
    use std::mem::size_of;
    assert!(size_of::<Tick>() == 24);
    assert!(size_of::<EpisodeReset>() == 208);
    assert!(size_of::<ReferenceMsg>() == 56);
    assert!(size_of::<PoseMsg>() == 40);
    assert!(size_of::<ControlMsg>() == 80);
    assert!(size_of::<WheelMsg>() == 32);
    assert!(size_of::<TickDone>() == 24);
    assert!(size_of::<EpisodeResultMsg>() == 152);
    assert!(size_of::<Heartbeat>() == 40);
};

/// The services of one run, by topic: each is a publish-subscribe service and an event
/// service of the same name (the event wakes the subscribers).
pub mod topics {
    pub const TICK: &str = "it2track/tick";
    pub const REFERENCE: &str = "it2track/reference";
    pub const POSE: &str = "it2track/plant/pose";
    pub const MEASURED_POSE: &str = "it2track/disturbance/measured_pose";
    pub const CONTROL: &str = "it2track/controller/command";
    pub const WHEELS: &str = "it2track/disturbance/wheels";
    pub const TICK_DONE: &str = "it2track/logger/tick_done";
    pub const EPISODE: &str = "it2track/episode";
    pub const EPISODE_RESULT: &str = "it2track/logger/episode_result";
    pub const HEARTBEAT: &str = "it2track/heartbeat";
}

/// Publishers a topic admits: one per topic, plus room for a restarted process before its
/// dead predecessor is cleaned; every service publishes heartbeats.
pub fn max_publishers(topic: &str) -> usize {
    if topic == topics::HEARTBEAT {
        16
    } else {
        4
    }
}

/// Samples a subscriber can hold before the oldest is overwritten; lockstep needs one
/// per tick, the slack absorbs real-time jitter.
pub const SUBSCRIBER_BUFFER: usize = 16;

/// A topic's two halves.
pub struct Topic<T: std::fmt::Debug + ZeroCopySend + 'static> {
    pub data: publish_subscribe::PortFactory<ipc::Service, T, ()>,
    pub event: event::PortFactory<ipc::Service>,
}

/// Opens (or creates) a topic with the QoS every process uses.
pub fn open_topic<T: std::fmt::Debug + ZeroCopySend + 'static>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<Topic<T>, String> {
    let service_name = ServiceName::new(name).map_err(|e| format!("{name}: {e:?}"))?;
    let data = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .max_publishers(max_publishers(name))
        .max_subscribers(8)
        .max_nodes(16)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(|e| format!("{name}: cannot open publish-subscribe service: {e:?}"))?;
    let event = node
        .service_builder(&service_name)
        .event()
        .max_notifiers(8)
        .max_listeners(8)
        .max_nodes(16)
        .open_or_create()
        .map_err(|e| format!("{name}: cannot open event service: {e:?}"))?;
    Ok(Topic { data, event })
}

//! The samples the services exchange: fixed `repr(C)` layouts, little-endian, without padding,
//! so that every transport carries the same bytes. `docs/interfaces.md` documents each one.

use crate::{Pose, TrackingError, WheelCommand};
use bytemuck::{Pod, Zeroable};
#[cfg(feature = "iceoryx2")]
use iceoryx2::prelude::ZeroCopySend;

/// Version of the interface in `docs/interfaces.md`.
pub const INTERFACE_VERSION: u32 = 5;

/// What a tick asks of the services (`Tick::kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum TickKind {
    /// Run one control step.
    Step = 0,
    /// Publish the final state of the episode; no control step is recorded.
    Final = 1,
    /// Leave the loop and exit.
    Shutdown = 2,
    /// Start episode `episode` (tick 0 follows); its [`EpisodeReset`] is already out.
    Reset = 3,
    /// A restarted service joins the running episode `episode` at tick `tick` (which follows);
    /// its [`EpisodeReset`] is out again. A service already in that episode ignores it.
    Join = 4,
}

impl TryFrom<u32> for TickKind {
    type Error = u32;

    #[inline]
    fn try_from(kind: u32) -> Result<Self, u32> {
        Ok(match kind {
            0 => TickKind::Step,
            1 => TickKind::Final,
            2 => TickKind::Shutdown,
            3 => TickKind::Reset,
            4 => TickKind::Join,
            other => return Err(other),
        })
    }
}

/// Most parameters an episode reset carries (the IT2 PID's 24 gains).
pub const MAX_PARAMETERS: usize = 24;

/// Episode control, sent by the orchestrator before each episode's reset tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::EpisodeReset")
)]
#[repr(C)]
pub struct EpisodeReset {
    pub episode: u64,
    /// Which of the run's scenarios (0 for a single-scenario run).
    pub scenario: u32,
    /// How many of `parameters` are set; 0 keeps the scenario's own gains.
    pub parameter_count: u32,
    /// The controller's gains in gain-file order (Table II for the IT2 PID).
    pub parameters: [f64; MAX_PARAMETERS],
    /// The run's id, random for each run: a service that outlives a run tells the next
    /// one from its own past by it.
    pub run: u64,
}

impl EpisodeReset {
    /// The reset of `episode` of scenario `scenario` with the controller's `parameters`
    /// (none: the scenario's own gains); `None` if there are too many of them.
    pub fn with_parameters(episode: u64, scenario: u32, parameters: &[f64]) -> Option<Self> {
        let mut reset = EpisodeReset {
            episode,
            scenario,
            parameter_count: u32::try_from(parameters.len()).ok()?,
            ..EpisodeReset::default()
        };
        reset
            .parameters
            .get_mut(..parameters.len())?
            .copy_from_slice(parameters);
        Some(reset)
    }

    /// The parameters set (at most [`MAX_PARAMETERS`]).
    pub fn parameters(&self) -> &[f64] {
        &self.parameters[..(self.parameter_count as usize).min(MAX_PARAMETERS)]
    }
}

/// The logger's summary of a finished episode.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::EpisodeResultMsg")
)]
#[repr(C)]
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
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::Tick")
)]
#[repr(C)]
pub struct Tick {
    pub episode: u64,
    pub tick: u64,
    /// One of [`TickKind`].
    pub kind: u32,
    pub reserved: u32,
}

impl Tick {
    pub fn new(episode: u64, tick: u64, kind: TickKind) -> Self {
        Tick {
            episode,
            tick,
            kind: kind as u32,
            reserved: 0,
        }
    }

    /// The tick that asks every service to exit.
    pub const SHUTDOWN: Tick = Tick {
        episode: u64::MAX,
        tick: u64::MAX,
        kind: TickKind::Shutdown as u32,
        reserved: 0,
    };
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::ReferenceMsg")
)]
#[repr(C)]
pub struct ReferenceMsg {
    pub episode: u64,
    pub tick: u64,
    pub reference: crate::ReferenceSample,
}

/// A pose: the plant's true pose, or the pose the controller measures.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::PoseMsg")
)]
#[repr(C)]
pub struct PoseMsg {
    pub episode: u64,
    pub tick: u64,
    pub pose: Pose,
}

/// The controller's output with its diagnostics.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::ControlMsg")
)]
#[repr(C)]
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
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::WheelMsg")
)]
#[repr(C)]
pub struct WheelMsg {
    pub episode: u64,
    pub tick: u64,
    pub command: WheelCommand,
}

/// The logger's acknowledgement that a tick is recorded: the end of a lockstep tick.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::TickDone")
)]
#[repr(C)]
pub struct TickDone {
    pub episode: u64,
    pub tick: u64,
    /// 1 once the episode is over (finished or diverged), else 0.
    pub episode_over: u32,
    /// 1 if the robot left the divergence limit, else 0.
    pub diverged: u32,
}

/// A service's sign of life: sent at least every [`HEARTBEAT_INTERVAL_MS`] while it
/// runs, whenever its counts change, and a last time when it leaves on the shutdown tick. The
/// orchestrator counts a service whose heartbeats stop for its deadline as hung, and takes a
/// run's final counts from the last heartbeats.
#[derive(Debug, Clone, Copy, PartialEq, Default, Pod, Zeroable)]
#[cfg_attr(
    feature = "iceoryx2",
    derive(ZeroCopySend),
    type_name("it2track::Heartbeat")
)]
#[repr(C)]
pub struct Heartbeat {
    /// The service, by its [`crate::graph::Service::wire_number`].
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
    /// 1 in the last heartbeat, sent on the shutdown tick once every sample that came
    /// before it is counted; else 0.
    pub leaving: u32,
    pub reserved: u32,
}

/// Longest pause between two heartbeats of a waiting service.
pub const HEARTBEAT_INTERVAL_MS: u64 = 100;

// The sizes `docs/interfaces.md` gives.
const _: () = {
    use std::mem::size_of;
    assert!(size_of::<Tick>() == 24);
    assert!(size_of::<EpisodeReset>() == 216);
    assert!(size_of::<ReferenceMsg>() == 56);
    assert!(size_of::<PoseMsg>() == 40);
    assert!(size_of::<ControlMsg>() == 80);
    assert!(size_of::<WheelMsg>() == 32);
    assert!(size_of::<TickDone>() == 24);
    assert!(size_of::<EpisodeResultMsg>() == 152);
    assert!(size_of::<Heartbeat>() == 48);
};

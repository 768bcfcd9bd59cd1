//! The per-tick record and its one layout, [`COLUMNS`]: the columns of `ticks.csv`, the
//! values of each `ticks.bin` entry, the MCAP channels and what plots and replay read.

use crate::model::controller::ControllerOutput;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};

/// Everything that happened at one tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TickRecord {
    pub tick: u64,
    pub reference: ReferenceSample,
    /// True pose at the tick.
    pub pose: Pose,
    /// Pose the controller saw.
    pub measured: Pose,
    /// Tracking error of the true pose, robot frame (the metric's).
    pub error: TrackingError,
    /// What the controller computed from the measured pose, and the error it saw.
    pub controller: ControllerOutput,
    /// Command after the disturbance, as the plant received it.
    pub applied: WheelCommand,
}

/// A group of columns published as one MCAP channel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Channel {
    pub topic: &'static str,
    pub schema: &'static str,
}

pub const CHANNELS: [Channel; 7] = [
    Channel {
        topic: "/reference",
        schema: "it2track.Reference",
    },
    Channel {
        topic: "/pose",
        schema: "it2track.Pose",
    },
    Channel {
        topic: "/measured_pose",
        schema: "it2track.Pose",
    },
    Channel {
        topic: "/error",
        schema: "it2track.TrackingError",
    },
    Channel {
        topic: "/controller_error",
        schema: "it2track.TrackingError",
    },
    Channel {
        topic: "/control",
        schema: "it2track.Control",
    },
    Channel {
        topic: "/wheels",
        schema: "it2track.Wheels",
    },
];

/// One value of a tick: its CSV name, its channel (index into [`CHANNELS`]) and field there,
/// and where it lives in a [`TickRecord`].
pub struct Column {
    pub name: &'static str,
    pub channel: usize,
    pub field: &'static str,
    pub get: fn(&TickRecord) -> f64,
    pub set: fn(&mut TickRecord, f64),
}

macro_rules! column {
    ($name:literal, $channel:literal, $field:literal, $($path:tt)+) => {
        Column {
            name: $name,
            channel: $channel,
            field: $field,
            get: |r| r.$($path)+,
            set: |r, v| r.$($path)+ = v,
        }
    };
}

/// Number of values in a record, the tick aside.
pub const WIDTH: usize = 24;

/// Every value of a tick record, in the order of `ticks.csv` (after `tick` and `time`).
pub const COLUMNS: [Column; WIDTH] = [
    column!("ref_x", 0, "x", reference.pose.x),
    column!("ref_y", 0, "y", reference.pose.y),
    column!("ref_theta", 0, "theta", reference.pose.theta),
    column!("ref_v", 0, "v", reference.v),
    column!("ref_omega", 0, "omega", reference.omega),
    column!("x", 1, "x", pose.x),
    column!("y", 1, "y", pose.y),
    column!("theta", 1, "theta", pose.theta),
    column!("measured_x", 2, "x", measured.x),
    column!("measured_y", 2, "y", measured.y),
    column!("measured_theta", 2, "theta", measured.theta),
    column!("error_x", 3, "x", error.x),
    column!("error_y", 3, "y", error.y),
    column!("error_theta", 3, "theta", error.theta),
    column!("seen_error_x", 4, "x", controller.error.x),
    column!("seen_error_y", 4, "y", controller.error.y),
    column!("seen_error_theta", 4, "theta", controller.error.theta),
    column!("u_x", 5, "u_x", controller.signals[0]),
    column!("u_y", 5, "u_y", controller.signals[1]),
    column!("u_theta", 5, "u_theta", controller.signals[2]),
    column!("command_right", 5, "right", controller.command.right),
    column!("command_left", 5, "left", controller.command.left),
    column!("applied_right", 6, "right", applied.right),
    column!("applied_left", 6, "left", applied.left),
];

impl TickRecord {
    pub fn values(&self) -> [f64; WIDTH] {
        std::array::from_fn(|i| (COLUMNS[i].get)(self))
    }

    pub fn from_values(tick: u64, values: &[f64; WIDTH]) -> TickRecord {
        let mut r = TickRecord {
            tick,
            ..TickRecord::default()
        };
        for (c, v) in COLUMNS.iter().zip(values) {
            (c.set)(&mut r, *v);
        }
        r
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_column_reads_back_what_it_wrote() {
        let values: [f64; WIDTH] = std::array::from_fn(|i| i as f64 + 0.5);
        let record = TickRecord::from_values(7, &values);
        assert_eq!(record.values(), values);
        let names: std::collections::BTreeSet<_> = COLUMNS.iter().map(|c| c.name).collect();
        assert_eq!(names.len(), WIDTH, "column names are unique");
    }
}

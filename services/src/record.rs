//! The per-tick record and its one layout: the columns of `ticks.csv`, the values of each
//! `ticks.bin` record, the MCAP channels and what plots and replay read all come from
//! [`COLUMNS`]. `ticks.bin` is a bincode header, one entry per recorded tick and an end entry
//! once the episode is over, so that a log cut short is known to be incomplete.

use crate::controller::ControllerOutput;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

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

pub const CSV_FILE: &str = "ticks.csv";
pub const BINARY_FILE: &str = "ticks.bin";
/// First field of every binary log.
pub const BINARY_MAGIC: &str = "it2track tick log";
pub const BINARY_VERSION: u32 = 2;

/// What the episode ran, so that `replay` can rebuild it.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct EpisodeSource {
    /// Scenario file (absolute) or embedded name, for a single run.
    pub config: Option<String>,
    /// `--gains` file (absolute), if any.
    pub gains: Option<String>,
    /// Tuner config, for an episode of a tuning run.
    pub tuning: Option<String>,
    /// The episode reset: scenario index and parameters (empty: the scenario's own gains).
    pub scenario_index: u32,
    pub parameters: Vec<f64>,
}

/// The binary log's header.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LogHeader {
    pub magic: String,
    pub version: u32,
    pub interface_version: u32,
    pub episode: u64,
    pub scenario: String,
    pub period: f64,
    pub source: EpisodeSource,
}

impl LogHeader {
    pub fn new(episode: u64, scenario: &str, period: f64, source: EpisodeSource) -> Self {
        LogHeader {
            magic: BINARY_MAGIC.into(),
            version: BINARY_VERSION,
            interface_version: it2track_types::messages::INTERFACE_VERSION,
            episode,
            scenario: scenario.into(),
            period,
            source,
        }
    }
}

/// How an episode ended, as its log's last entry records it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LogEnd {
    /// Ticks recorded.
    pub ticks: u64,
    /// Ticks lost (see `gaps.csv`).
    pub lost_ticks: u64,
    pub diverged: bool,
}

/// One entry of `ticks.bin` after the header.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
enum LogEntry {
    Tick { tick: u64, values: [f64; WIDTH] },
    End(LogEnd),
}

/// A problem with a tick log.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: {problem}")]
    Format { path: PathBuf, problem: String },
}

impl LogError {
    fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LogError + '_ {
        move |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    fn format(path: &Path, problem: impl Into<String>) -> LogError {
        LogError::Format {
            path: path.to_path_buf(),
            problem: problem.into(),
        }
    }
}

/// A binary log as read back.
#[derive(Debug, Clone, PartialEq)]
pub struct BinaryLog {
    pub header: LogHeader,
    pub records: Vec<TickRecord>,
    /// `None` when the log stops before its end entry: the episode was cut short, or the
    /// file is still being written.
    pub end: Option<LogEnd>,
    /// Bytes after the last whole entry (a record cut short).
    pub trailing_bytes: u64,
}

/// Reads a binary log: its header, every whole record and the end entry, if there is one.
pub fn read_binary(path: &Path) -> Result<BinaryLog, LogError> {
    let bytes = std::fs::read(path).map_err(LogError::io(path))?;
    let config = bincode::config::standard();
    let not_a_log = || {
        LogError::format(
            path,
            format!("not an it2track binary log of version {BINARY_VERSION} (its header cannot be read)"),
        )
    };
    let (header, mut at): (LogHeader, usize) =
        bincode::serde::decode_from_slice(&bytes, config).map_err(|_| not_a_log())?;
    if header.magic != BINARY_MAGIC {
        return Err(not_a_log());
    }
    if header.version != BINARY_VERSION {
        return Err(LogError::format(
            path,
            format!(
                "a binary log of version {} (this it2track reads version {BINARY_VERSION})",
                header.version
            ),
        ));
    }
    let mut records = Vec::new();
    let mut end = None;
    while at < bytes.len() && end.is_none() {
        match bincode::serde::decode_from_slice::<LogEntry, _>(&bytes[at..], config) {
            Ok((LogEntry::Tick { tick, values }, used)) => {
                records.push(TickRecord::from_values(tick, &values));
                at += used;
            }
            Ok((LogEntry::End(e), used)) => {
                end = Some(e);
                at += used;
            }
            Err(bincode::error::DecodeError::UnexpectedEnd { .. }) => break,
            Err(_) => {
                return Err(LogError::format(
                    path,
                    format!(
                        "entry {} cannot be read: the file is damaged",
                        records.len()
                    ),
                ))
            }
        }
    }
    Ok(BinaryLog {
        header,
        records,
        end,
        trailing_bytes: (bytes.len() - at) as u64,
    })
}

/// Reads `ticks.csv` back: each row's time and record, by the column names of its header.
pub fn read_csv(path: &Path) -> Result<Vec<(f64, TickRecord)>, LogError> {
    let mut reader =
        csv::Reader::from_path(path).map_err(|e| LogError::format(path, e.to_string()))?;
    let headers = reader
        .headers()
        .map_err(|e| LogError::format(path, e.to_string()))?
        .clone();
    let position = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .ok_or_else(|| LogError::format(path, format!("no column {name:?}")))
    };
    let (tick_at, time_at) = (position("tick")?, position("time")?);
    let value_at = COLUMNS
        .iter()
        .map(|c| position(c.name))
        .collect::<Result<Vec<_>, _>>()?;
    let mut rows = Vec::new();
    for (i, row) in reader.records().enumerate() {
        let bad = |what: &str| LogError::format(path, format!("row {}: {what}", i + 2));
        let row = row.map_err(|e| bad(&e.to_string()))?;
        let number = |at: usize| -> Result<f64, LogError> {
            row.get(at)
                .and_then(|v| v.parse().ok())
                .ok_or_else(|| bad(&format!("{:?} is not a number", row.get(at).unwrap_or(""))))
        };
        let tick: u64 = row
            .get(tick_at)
            .and_then(|v| v.parse().ok())
            .ok_or_else(|| bad("the tick is not a whole number"))?;
        let mut values = [0.0; WIDTH];
        for (v, &at) in values.iter_mut().zip(&value_at) {
            *v = number(at)?;
        }
        rows.push((number(time_at)?, TickRecord::from_values(tick, &values)));
    }
    Ok(rows)
}

/// Writes the per-tick records and the episode's end as `ticks.csv` and `ticks.bin` under `dir`.
pub fn write_log(
    dir: &Path,
    header: &LogHeader,
    records: &[TickRecord],
    end: LogEnd,
) -> Result<(), LogError> {
    let mut log = TickLog::create(dir, header)?;
    for r in records {
        log.append(r)?;
    }
    log.finish(end)
}

/// The most an entry takes in bincode's standard encoding: the variant, a varint tick and
/// the values.
const MAX_ENTRY_BYTES: usize = 1 + 9 + WIDTH * 8;

/// `ticks.csv` and `ticks.bin` being written, both flushed after every tick so a crash
/// loses at most one tick.
pub struct TickLog {
    csv: csv::Writer<std::fs::File>,
    binary: std::fs::File,
    period: f64,
    dir: PathBuf,
}

impl TickLog {
    pub fn create(dir: &Path, header: &LogHeader) -> Result<TickLog, LogError> {
        std::fs::create_dir_all(dir).map_err(LogError::io(dir))?;
        let csv_path = dir.join(CSV_FILE);
        let csv_error = |e: csv::Error| LogError::format(&csv_path, e.to_string());
        let mut csv = csv::Writer::from_path(&csv_path).map_err(csv_error)?;
        let names = ["tick", "time"]
            .into_iter()
            .chain(COLUMNS.iter().map(|c| c.name));
        csv.write_record(names).map_err(csv_error)?;
        csv.flush().map_err(LogError::io(&csv_path))?;
        let bin_path = dir.join(BINARY_FILE);
        let mut binary = std::fs::File::create(&bin_path).map_err(LogError::io(&bin_path))?;
        bincode::serde::encode_into_std_write(header, &mut binary, bincode::config::standard())
            .map_err(|e| LogError::format(&bin_path, e.to_string()))?;
        Ok(TickLog {
            csv,
            binary,
            period: header.period,
            dir: dir.to_path_buf(),
        })
    }

    pub fn append(&mut self, record: &TickRecord) -> Result<(), LogError> {
        let csv_path = self.dir.join(CSV_FILE);
        let values = record.values();
        let csv_error = |e: csv::Error| LogError::format(&csv_path, e.to_string());
        self.csv
            .write_field(itoa::Buffer::new().format(record.tick))
            .map_err(csv_error)?;
        let mut text = ryu::Buffer::new();
        for v in std::iter::once(record.tick as f64 * self.period).chain(values) {
            self.csv.write_field(text.format(v)).map_err(csv_error)?;
        }
        self.csv.write_record(None::<&[u8]>).map_err(csv_error)?;
        self.csv.flush().map_err(LogError::io(&csv_path))?;
        self.write_entry(&LogEntry::Tick {
            tick: record.tick,
            values,
        })
    }

    /// Records the episode's end; a log without it is incomplete.
    pub fn finish(&mut self, end: LogEnd) -> Result<(), LogError> {
        self.write_entry(&LogEntry::End(end))
    }

    /// One write per entry, so a crash leaves whole entries and at most one partial.
    fn write_entry(&mut self, entry: &LogEntry) -> Result<(), LogError> {
        let path = self.dir.join(BINARY_FILE);
        let mut bytes = [0u8; MAX_ENTRY_BYTES];
        let length =
            bincode::serde::encode_into_slice(entry, &mut bytes, bincode::config::standard())
                .map_err(|e| LogError::format(&path, e.to_string()))?;
        self.binary
            .write_all(&bytes[..length])
            .map_err(LogError::io(&path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_entry_fits_the_write_buffer() {
        let entry = LogEntry::Tick {
            tick: u64::MAX,
            values: [f64::MAX; WIDTH],
        };
        let bytes = bincode::serde::encode_to_vec(entry, bincode::config::standard()).unwrap();
        assert_eq!(bytes.len(), MAX_ENTRY_BYTES);
    }

    #[test]
    fn every_column_reads_back_what_it_wrote() {
        let values: [f64; WIDTH] = std::array::from_fn(|i| i as f64 + 0.5);
        let record = TickRecord::from_values(7, &values);
        assert_eq!(record.values(), values);
        let names: std::collections::BTreeSet<_> = COLUMNS.iter().map(|c| c.name).collect();
        assert_eq!(names.len(), WIDTH, "column names are unique");
    }
}

//! The per-tick log, the same from the simulator and the logger: `ticks.csv` for pandas and
//! spreadsheets, and `ticks.bin`, a bincode header then one record per tick, which `replay`
//! reads back bit for bit.

use crate::controller::ControllerOutput;
use crate::sim::TickRecord;
use it2track_types::{Pose, ReferenceSample, TrackingError, WheelCommand};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::Path;

pub const CSV_FILE: &str = "ticks.csv";
pub const BINARY_FILE: &str = "ticks.bin";
/// First field of every binary log.
pub const BINARY_MAGIC: &str = "it2track tick log";
pub const BINARY_VERSION: u32 = 1;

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

/// One tick of the binary log: [`TickRecord`] as plain arrays.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LogRow {
    pub tick: u64,
    /// x, y, theta, v, omega.
    pub reference: [f64; 5],
    pub pose: [f64; 3],
    pub measured: [f64; 3],
    pub error: [f64; 3],
    pub signals: [f64; 3],
    /// right, left.
    pub command: [f64; 2],
    pub applied: [f64; 2],
}

fn pose_of([x, y, theta]: [f64; 3]) -> Pose {
    Pose { x, y, theta }
}

impl From<&TickRecord> for LogRow {
    fn from(r: &TickRecord) -> Self {
        let p = |p: &Pose| [p.x, p.y, p.theta];
        let c = &r.controller;
        LogRow {
            tick: r.tick,
            reference: [
                r.reference.pose.x,
                r.reference.pose.y,
                r.reference.pose.theta,
                r.reference.v,
                r.reference.omega,
            ],
            pose: p(&r.pose),
            measured: p(&r.measured),
            error: r.error.as_array(),
            signals: c.signals,
            command: [c.command.right, c.command.left],
            applied: [r.applied.right, r.applied.left],
        }
    }
}

impl LogRow {
    pub fn record(&self) -> TickRecord {
        let [x, y, theta, v, omega] = self.reference;
        let [ex, ey, etheta] = self.error;
        TickRecord {
            tick: self.tick,
            reference: ReferenceSample {
                pose: Pose { x, y, theta },
                v,
                omega,
            },
            pose: pose_of(self.pose),
            measured: pose_of(self.measured),
            error: TrackingError {
                x: ex,
                y: ey,
                theta: etheta,
            },
            controller: ControllerOutput {
                command: WheelCommand {
                    right: self.command[0],
                    left: self.command[1],
                },
                error: TrackingError {
                    x: ex,
                    y: ey,
                    theta: etheta,
                },
                signals: self.signals,
            },
            applied: WheelCommand {
                right: self.applied[0],
                left: self.applied[1],
            },
        }
    }
}

/// Reads a binary log: its header and every complete record (a record cut short by a crash
/// ends the log).
pub fn read_binary(path: &Path) -> Result<(LogHeader, Vec<LogRow>), String> {
    let label = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|e| format!("{label}: {e}"))?;
    let mut reader = std::io::BufReader::new(file);
    let config = bincode::config::standard();
    let header: LogHeader = bincode::serde::decode_from_std_read(&mut reader, config)
        .map_err(|e| format!("{label}: not an it2track binary log ({e})"))?;
    if header.magic != BINARY_MAGIC || header.version != BINARY_VERSION {
        return Err(format!(
            "{label}: not an it2track binary log of version {BINARY_VERSION} (magic {:?}, version {})",
            header.magic, header.version
        ));
    }
    let mut rows = Vec::new();
    loop {
        match bincode::serde::decode_from_std_read::<LogRow, _, _>(&mut reader, config) {
            Ok(row) => rows.push(row),
            Err(bincode::error::DecodeError::UnexpectedEnd { .. }) => break,
            Err(bincode::error::DecodeError::Io { inner, .. })
                if inner.kind() == std::io::ErrorKind::UnexpectedEof =>
            {
                break
            }
            Err(e) => return Err(format!("{label}: record {}: {e}", rows.len())),
        }
    }
    Ok((header, rows))
}

pub const CSV_HEADER: [&str; 23] = [
    "tick",
    "time",
    "ref_x",
    "ref_y",
    "ref_theta",
    "ref_v",
    "ref_omega",
    "x",
    "y",
    "theta",
    "measured_x",
    "measured_y",
    "measured_theta",
    "error_x",
    "error_y",
    "error_theta",
    "u_x",
    "u_y",
    "u_theta",
    "command_right",
    "command_left",
    "applied_right",
    "applied_left",
];

/// Writes one record as a CSV row in [`CSV_HEADER`] order, formatting without allocation.
fn write_csv_row(
    csv: &mut csv::Writer<std::fs::File>,
    record: &TickRecord,
    period: f64,
) -> csv::Result<()> {
    let r = record;
    let c = &r.controller;
    csv.write_field(itoa::Buffer::new().format(r.tick))?;
    let values = [
        r.tick as f64 * period,
        r.reference.pose.x,
        r.reference.pose.y,
        r.reference.pose.theta,
        r.reference.v,
        r.reference.omega,
        r.pose.x,
        r.pose.y,
        r.pose.theta,
        r.measured.x,
        r.measured.y,
        r.measured.theta,
        r.error.x,
        r.error.y,
        r.error.theta,
        c.signals[0],
        c.signals[1],
        c.signals[2],
        c.command.right,
        c.command.left,
        r.applied.right,
        r.applied.left,
    ];
    let mut text = ryu::Buffer::new();
    for v in values {
        csv.write_field(text.format(v))?;
    }
    csv.write_record(None::<&[u8]>)
}

/// Writes the per-tick records as `ticks.csv` and `ticks.bin` under `dir`.
pub fn write_log(dir: &Path, header: &LogHeader, records: &[TickRecord]) -> Result<(), String> {
    let mut log = TickLog::create(dir, header)?;
    for r in records {
        log.append(r)?;
    }
    Ok(())
}

/// The most a [`LogRow`] takes in bincode's standard encoding: 21 doubles and a varint tick.
const MAX_RECORD_BYTES: usize = 21 * 8 + 9;

/// `ticks.csv` and `ticks.bin` being written, both flushed after every tick so a crash
/// loses at most one tick.
pub struct TickLog {
    csv: csv::Writer<std::fs::File>,
    binary: std::fs::File,
    period: f64,
    dir: String,
}

impl TickLog {
    pub fn create(dir: &Path, header: &LogHeader) -> Result<TickLog, String> {
        let label = dir.display().to_string();
        let fail = |e: &dyn std::fmt::Display| format!("{label}: {e}");
        std::fs::create_dir_all(dir).map_err(|e| fail(&e))?;
        let mut csv = csv::Writer::from_path(dir.join(CSV_FILE)).map_err(|e| fail(&e))?;
        csv.write_record(CSV_HEADER).map_err(|e| fail(&e))?;
        csv.flush().map_err(|e| fail(&e))?;
        let mut binary = std::fs::File::create(dir.join(BINARY_FILE)).map_err(|e| fail(&e))?;
        bincode::serde::encode_into_std_write(header, &mut binary, bincode::config::standard())
            .map_err(|e| fail(&e))?;
        Ok(TickLog {
            csv,
            binary,
            period: header.period,
            dir: label,
        })
    }

    pub fn append(&mut self, record: &TickRecord) -> Result<(), String> {
        let fail = |e: &dyn std::fmt::Display| format!("{}: {e}", self.dir);
        write_csv_row(&mut self.csv, record, self.period).map_err(|e| fail(&e))?;
        self.csv.flush().map_err(|e| fail(&e))?;
        // One write per record, so a crash leaves whole records and at most one partial.
        let mut bytes = [0u8; MAX_RECORD_BYTES];
        let length = bincode::serde::encode_into_slice(
            LogRow::from(record),
            &mut bytes,
            bincode::config::standard(),
        )
        .map_err(|e| fail(&e))?;
        self.binary
            .write_all(&bytes[..length])
            .map_err(|e| fail(&e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_largest_record_fits_the_write_buffer() {
        let row = LogRow {
            tick: u64::MAX,
            reference: [f64::MAX; 5],
            pose: [f64::MIN; 3],
            measured: [f64::NAN; 3],
            error: [1.0; 3],
            signals: [-1.0; 3],
            command: [0.5; 2],
            applied: [f64::INFINITY; 2],
        };
        let bytes = bincode::serde::encode_to_vec(row, bincode::config::standard()).unwrap();
        assert_eq!(bytes.len(), MAX_RECORD_BYTES);
    }
}

//! The tick logs: `ticks.csv` and `ticks.bin` (a bincode header, one entry per recorded tick
//! and an end entry once the episode is over, so that a log cut short is known to be
//! incomplete), the gap list and the result, written as the logger records.

use super::result::EpisodeResult;
use super::tick::{TickRecord, COLUMNS, WIDTH};
use it2track_types::Pose;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};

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
    pub(crate) fn io(path: &Path) -> impl FnOnce(std::io::Error) -> LogError + '_ {
        move |source| LogError::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn format(path: &Path, problem: impl Into<String>) -> LogError {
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

/// The logger's list of ticks it could not record, beside the tick log.
pub const GAPS_FILE: &str = "gaps.csv";
/// The last episode's result.
pub const RESULT_FILE: &str = "result.json";

/// Where the logger's records go.
pub trait RecordSink {
    /// An episode starts.
    fn begin(&mut self, header: &LogHeader) -> Result<(), LogError>;
    fn record(&mut self, record: &TickRecord) -> Result<(), LogError>;
    /// Tick `tick` is lost: `missing` names what did not come, `pose` is the true pose if it did.
    fn gap(&mut self, tick: u64, missing: &str, pose: Option<Pose>) -> Result<(), LogError>;
    fn finish(&mut self, end: LogEnd, result: &EpisodeResult) -> Result<(), LogError>;
}

/// Records kept nowhere: an evaluation needs only the result.
pub struct Discard;

impl RecordSink for Discard {
    fn begin(&mut self, _: &LogHeader) -> Result<(), LogError> {
        Ok(())
    }
    fn record(&mut self, _: &TickRecord) -> Result<(), LogError> {
        Ok(())
    }
    fn gap(&mut self, _: u64, _: &str, _: Option<Pose>) -> Result<(), LogError> {
        Ok(())
    }
    fn finish(&mut self, _: LogEnd, _: &EpisodeResult) -> Result<(), LogError> {
        Ok(())
    }
}

/// A run directory: `ticks.csv`, `ticks.bin`, `gaps.csv` and `result.json`.
pub struct RunDirectory {
    dir: PathBuf,
    log: Option<TickLog>,
}

impl RunDirectory {
    pub fn new(dir: &Path) -> Self {
        RunDirectory {
            dir: dir.to_path_buf(),
            log: None,
        }
    }

    fn log(&mut self) -> Result<&mut TickLog, LogError> {
        let dir = &self.dir;
        self.log
            .as_mut()
            .ok_or_else(|| LogError::format(dir, "a record before the episode began"))
    }
}

impl RecordSink for RunDirectory {
    fn begin(&mut self, header: &LogHeader) -> Result<(), LogError> {
        let gaps = self.dir.join(GAPS_FILE);
        match std::fs::remove_file(&gaps) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(LogError::io(&gaps)(e))
            }
            _ => {}
        }
        self.log = Some(TickLog::create(&self.dir, header)?);
        Ok(())
    }

    fn record(&mut self, record: &TickRecord) -> Result<(), LogError> {
        self.log()?.append(record)
    }

    fn gap(&mut self, tick: u64, missing: &str, pose: Option<Pose>) -> Result<(), LogError> {
        let path = self.dir.join(GAPS_FILE);
        let fresh = !path.exists();
        let mut file = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .map_err(LogError::io(&path))?;
        let header = if fresh {
            "tick,missing,x,y,theta\n"
        } else {
            ""
        };
        let pose = pose.map_or(",,".to_string(), |p| {
            format!("{:?},{:?},{:?}", p.x, p.y, p.theta)
        });
        writeln!(file, "{header}{tick},{missing},{pose}").map_err(LogError::io(&path))
    }

    fn finish(&mut self, end: LogEnd, result: &EpisodeResult) -> Result<(), LogError> {
        self.log()?.finish(end)?;
        let path = self.dir.join(RESULT_FILE);
        let text = serde_json::to_string_pretty(result)
            .map_err(|e| LogError::format(&path, e.to_string()))?;
        std::fs::write(&path, text).map_err(LogError::io(&path))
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
}

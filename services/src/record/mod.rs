//! What an episode leaves: the per-tick record and its one layout ([`COLUMNS`]: the columns
//! of `ticks.csv`, the values of each `ticks.bin` entry, the MCAP channels and what plots and
//! replay read), the logs themselves, and the episode's result.

mod log;
mod result;
mod tick;

pub use log::{
    read_binary, read_csv, write_log, BinaryLog, Discard, EpisodeSource, LogEnd, LogError,
    LogHeader, RecordSink, RunDirectory, TickLog, BINARY_FILE, BINARY_MAGIC, BINARY_VERSION,
    CSV_FILE, GAPS_FILE, RESULT_FILE,
};
pub use result::EpisodeResult;
pub use tick::{Channel, Column, TickRecord, CHANNELS, COLUMNS, WIDTH};

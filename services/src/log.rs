//! The per-tick log: one CSV row per tick, the same from the simulator and the logger.

use crate::sim::TickRecord;
use std::path::Path;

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

pub fn csv_row(record: &TickRecord, period: f64) -> [String; 23] {
    let r = record;
    let c = &r.controller;
    [
        r.tick.to_string(),
        (r.tick as f64 * period).to_string(),
        r.reference.pose.x.to_string(),
        r.reference.pose.y.to_string(),
        r.reference.pose.theta.to_string(),
        r.reference.v.to_string(),
        r.reference.omega.to_string(),
        r.pose.x.to_string(),
        r.pose.y.to_string(),
        r.pose.theta.to_string(),
        r.measured.x.to_string(),
        r.measured.y.to_string(),
        r.measured.theta.to_string(),
        r.error.x.to_string(),
        r.error.y.to_string(),
        r.error.theta.to_string(),
        c.signals[0].to_string(),
        c.signals[1].to_string(),
        c.signals[2].to_string(),
        c.command.right.to_string(),
        c.command.left.to_string(),
        r.applied.right.to_string(),
        r.applied.left.to_string(),
    ]
}

/// Writes the per-tick records as `ticks.csv` under `dir`.
pub fn write_csv(dir: &Path, records: &[TickRecord], period: f64) -> Result<(), String> {
    let mut log = TickLog::create(dir)?;
    for r in records {
        log.append(r, period)?;
    }
    Ok(())
}

/// `ticks.csv` being written, flushed after every row so a crash loses at most one tick.
pub struct TickLog {
    writer: csv::Writer<std::fs::File>,
    path: String,
}

impl TickLog {
    pub fn create(dir: &Path) -> Result<TickLog, String> {
        let path = dir.join("ticks.csv");
        let label = path.display().to_string();
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let mut writer = csv::Writer::from_path(&path).map_err(|e| format!("{label}: {e}"))?;
        writer
            .write_record(CSV_HEADER)
            .map_err(|e| format!("{label}: {e}"))?;
        Ok(TickLog {
            writer,
            path: label,
        })
    }

    pub fn append(&mut self, record: &TickRecord, period: f64) -> Result<(), String> {
        self.writer
            .write_record(csv_row(record, period))
            .and_then(|_| self.writer.flush().map_err(csv::Error::from))
            .map_err(|e| format!("{}: {e}", self.path))
    }
}

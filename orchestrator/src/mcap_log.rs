//! `ticks.mcap`: the binary tick log as MCAP, the format ROS 2 records by default, so a run
//! opens in Foxglove and similar tools. One JSON channel per signal, each with a JSON schema.

use anyhow::{anyhow, Context, Result};
use it2track_services::log::{read_binary, LogRow, BINARY_FILE};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const MCAP_FILE: &str = "ticks.mcap";

/// A channel: topic, schema name, field names, and the row's values for them.
type ChannelDef = (
    &'static str,
    &'static str,
    &'static [&'static str],
    fn(&LogRow) -> Vec<f64>,
);

/// Every channel of the MCAP log; the logger's signals, in the order of `ticks.csv`.
pub const CHANNELS: [ChannelDef; 6] = [
    (
        "/reference",
        "it2track.Reference",
        &["x", "y", "theta", "v", "omega"],
        |r| r.reference.to_vec(),
    ),
    ("/pose", "it2track.Pose", &["x", "y", "theta"], |r| {
        r.pose.to_vec()
    }),
    (
        "/measured_pose",
        "it2track.Pose",
        &["x", "y", "theta"],
        |r| r.measured.to_vec(),
    ),
    (
        "/error",
        "it2track.TrackingError",
        &["x", "y", "theta"],
        |r| r.error.to_vec(),
    ),
    (
        "/control",
        "it2track.Control",
        &["u_x", "u_y", "u_theta", "right", "left"],
        |r| [r.signals.as_slice(), r.command.as_slice()].concat(),
    ),
    ("/wheels", "it2track.Wheels", &["right", "left"], |r| {
        r.applied.to_vec()
    }),
];

fn schema(fields: &[&str]) -> Value {
    let mut properties = Map::new();
    properties.insert("tick".into(), json!({"type": "integer"}));
    for f in fields {
        properties.insert(f.to_string(), json!({"type": "number"}));
    }
    json!({"type": "object", "properties": properties})
}

/// Writes `<dir>/ticks.mcap` from `<dir>/ticks.bin`.
pub fn write(dir: &Path) -> Result<PathBuf> {
    let (header, rows) = read_binary(&dir.join(BINARY_FILE)).map_err(|e| anyhow!(e))?;
    let path = dir.join(MCAP_FILE);
    let file = std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?;
    let fail = |e: mcap::McapError| anyhow!("{}: {e}", path.display());
    let mut writer = mcap::Writer::new(std::io::BufWriter::new(file)).map_err(fail)?;
    let mut ids = Vec::new();
    for (topic, name, fields, _) in CHANNELS {
        let schema_id = writer
            .add_schema(name, "jsonschema", schema(fields).to_string().as_bytes())
            .map_err(fail)?;
        let metadata = BTreeMap::from([("scenario".to_string(), header.scenario.clone())]);
        ids.push(
            writer
                .add_channel(schema_id, topic, "json", &metadata)
                .map_err(fail)?,
        );
    }
    for row in &rows {
        let time = (row.tick as f64 * header.period * 1e9).round() as u64;
        for ((_, _, fields, values), id) in CHANNELS.iter().zip(&ids) {
            let mut message = Map::new();
            message.insert("tick".into(), json!(row.tick));
            for (f, v) in fields.iter().zip(values(row)) {
                message.insert(f.to_string(), json!(v));
            }
            let header = mcap::records::MessageHeader {
                channel_id: *id,
                sequence: row.tick as u32,
                log_time: time,
                publish_time: time,
            };
            writer
                .write_to_known_channel(&header, Value::Object(message).to_string().as_bytes())
                .map_err(fail)?;
        }
    }
    writer.finish().map_err(fail)?;
    Ok(path)
}

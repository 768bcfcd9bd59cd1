//! `ticks.mcap`: the binary tick log as MCAP, the format ROS 2 records by default, so a run
//! opens in Foxglove and similar tools. One JSON channel per group of the record's columns,
//! each with a JSON schema.

use anyhow::{anyhow, Context, Result};
use it2track_services::record::{read_binary, BINARY_FILE, CHANNELS, COLUMNS};
use serde_json::{json, Map, Value};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

pub const MCAP_FILE: &str = "ticks.mcap";

/// The columns of channel `index`, in record order.
fn fields(index: usize) -> impl Iterator<Item = (usize, &'static str)> {
    COLUMNS
        .iter()
        .enumerate()
        .filter(move |(_, c)| c.channel == index)
        .map(|(i, c)| (i, c.field))
}

fn schema(index: usize) -> Value {
    let mut properties = Map::new();
    properties.insert("tick".into(), json!({"type": "integer"}));
    for (_, f) in fields(index) {
        properties.insert(f.to_string(), json!({"type": "number"}));
    }
    json!({"type": "object", "properties": properties})
}

/// Writes `<dir>/ticks.mcap` from `<dir>/ticks.bin`.
pub fn write(dir: &Path) -> Result<PathBuf> {
    let log = read_binary(&dir.join(BINARY_FILE))?;
    let path = dir.join(MCAP_FILE);
    let file = std::fs::File::create(&path).with_context(|| format!("{}", path.display()))?;
    let fail = |e: mcap::McapError| anyhow!("{}: {e}", path.display());
    let mut writer = mcap::Writer::new(std::io::BufWriter::new(file)).map_err(fail)?;
    let mut ids = Vec::new();
    for (index, channel) in CHANNELS.iter().enumerate() {
        let schema_id = writer
            .add_schema(
                channel.schema,
                "jsonschema",
                schema(index).to_string().as_bytes(),
            )
            .map_err(fail)?;
        let metadata = BTreeMap::from([("scenario".to_string(), log.header.scenario.clone())]);
        ids.push(
            writer
                .add_channel(schema_id, channel.topic, "json", &metadata)
                .map_err(fail)?,
        );
    }
    for record in &log.records {
        let time = (record.tick as f64 * log.header.period * 1e9).round() as u64;
        let values = record.values();
        for (index, id) in ids.iter().enumerate() {
            let mut message = Map::new();
            message.insert("tick".into(), json!(record.tick));
            for (at, field) in fields(index) {
                message.insert(field.to_string(), json!(values[at]));
            }
            let header = mcap::records::MessageHeader {
                channel_id: *id,
                sequence: record.tick as u32,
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

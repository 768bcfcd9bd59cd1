//! The MCAP log, read back with the `mcap` crate: every channel has a schema, and every
//! message matches the binary log.

use crate::cli::{episode_into, scratch_dir};
use it2track_services::record::{read_binary, BINARY_FILE};
use std::collections::BTreeMap;

#[test]
fn the_mcap_log_has_every_channel_and_every_tick_of_the_log() {
    let dir = scratch_dir("mcap");
    for (command, config) in [("sim", "paper/star-robust"), ("run", "paper/star")] {
        let out = dir.join(command);
        episode_into(command, config, &out);
        let rows = read_binary(&out.join(BINARY_FILE)).unwrap().records;
        let bytes = std::fs::read(out.join("ticks.mcap")).unwrap();
        let mut counts: BTreeMap<String, usize> = BTreeMap::new();
        for message in mcap::MessageStream::new(&bytes).unwrap() {
            let message = message.unwrap();
            let schema = message
                .channel
                .schema
                .as_ref()
                .expect("every channel has a schema");
            assert_eq!(schema.encoding, "jsonschema");
            assert_eq!(message.channel.message_encoding, "json");
            let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            let row = &rows[value["tick"].as_u64().unwrap() as usize];
            if message.channel.topic == "/wheels" {
                assert_eq!(value["right"].as_f64().unwrap(), row.applied.right);
                assert_eq!(value["left"].as_f64().unwrap(), row.applied.left);
            }
            if message.channel.topic == "/pose" {
                assert_eq!(value["theta"].as_f64().unwrap(), row.pose.theta);
            }
            *counts.entry(message.channel.topic.clone()).or_default() += 1;
        }
        let topics: Vec<&str> = counts.keys().map(String::as_str).collect();
        assert_eq!(
            topics,
            [
                "/control",
                "/controller_error",
                "/error",
                "/measured_pose",
                "/pose",
                "/reference",
                "/wheels"
            ]
        );
        assert!(
            counts.values().all(|&n| n == rows.len()),
            "{counts:?} vs {} ticks",
            rows.len()
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

//! `it2track replay RUN_DIR`: feeds every logged tick's inputs back through each service's
//! step function and checks that its logged outputs come out bit for bit.

use anyhow::{anyhow, bail, Context, Result};
use it2track_services::model::disturbance::Disturbance;
use it2track_services::model::plant::PlantModel;
use it2track_services::record::{read_binary, TickRecord, BINARY_FILE};
use it2track_types::graph::Service;
use it2track_types::messages::EpisodeReset;
use serde_json::{json, Value};
use std::path::Path;

/// Mismatches of one service's outputs.
#[derive(Default)]
struct Check {
    checked: u64,
    mismatches: u64,
    first: Option<String>,
}

impl Check {
    /// Compares `replayed` with `logged` bit for bit (NaN equals NaN of the same bits).
    fn compare(&mut self, tick: u64, what: &str, replayed: &[f64], logged: &[f64]) {
        self.checked += 1;
        let same = replayed
            .iter()
            .zip(logged)
            .all(|(a, b)| a.to_bits() == b.to_bits());
        if !same {
            self.mismatches += 1;
            self.first.get_or_insert_with(|| {
                format!("tick {tick}: {what} logged {logged:?}, replayed {replayed:?}")
            });
        }
    }

    fn json(&self) -> Value {
        json!({"checked": self.checked, "mismatches": self.mismatches, "first": self.first})
    }
}

pub fn run(dir: &Path, json_output: bool, prefix: bool) -> Result<()> {
    let path = dir.join(BINARY_FILE);
    let log = read_binary(&path)?;
    let (header, rows) = (&log.header, &log.records);
    match log.end {
        None if !prefix => bail!(
            "{}: incomplete: {} ticks and no end entry (the episode was cut short, or the log \
             is still being written); replay --prefix checks the ticks it has",
            path.display(),
            rows.len()
        ),
        Some(end) if end.ticks != rows.len() as u64 => bail!(
            "{}: inconsistent: its end entry counts {} ticks, but it holds {}",
            path.display(),
            end.ticks,
            rows.len()
        ),
        _ => {}
    }
    if let Some((i, row)) = rows.iter().enumerate().find(|(i, r)| r.tick != *i as u64) {
        bail!(
            "{}: tick {i} is not in the log (the next logged tick is {}); an episode with lost \
             ticks (see {}) cannot be replayed step by step",
            path.display(),
            row.tick,
            dir.join(it2track_services::record::GAPS_FILE).display()
        );
    }
    let source = &header.source;
    let plan = super::plan_of(source)
        .with_context(|| format!("{}: cannot rebuild the logged episode", path.display()))?;
    let reset =
        EpisodeReset::with_parameters(header.episode, source.scenario_index, &source.parameters)
            .ok_or_else(|| anyhow!("{}: too many parameters in its header", path.display()))?;
    let scenario = plan.scenario(&reset)?;
    let reference = scenario.reference();
    let mut controller = scenario.controller()?;
    let mut disturbance = Disturbance::new(scenario.disturbance.clone(), scenario.period);
    let mut checks: [Check; Service::COUNT] = Default::default();
    let mut previous: Option<&TickRecord> = None;
    let mut plant = scenario
        .plant
        .start(scenario.initial_pose, scenario.period)
        .map_err(|e| anyhow!("{}: {e}", path.display()))?;
    let pose = |p: &it2track_types::Pose| [p.x, p.y, p.theta];
    for row in rows {
        let k = row.tick;
        let r = reference.sample(k as usize);
        let logged = &row.reference;
        checks[Service::Reference.position()].compare(
            k,
            "reference",
            &[r.pose.x, r.pose.y, r.pose.theta, r.v, r.omega],
            &[
                logged.pose.x,
                logged.pose.y,
                logged.pose.theta,
                logged.v,
                logged.omega,
            ],
        );
        // The kinematic plant's step from each logged pose; the dynamic plant's motion
        // (velocities, wheel speeds) is not logged, so its replay carries its own.
        let expected_pose = match previous {
            None => scenario.initial_pose,
            Some(p) if scenario.plant.model == PlantModel::Kinematic => {
                scenario.plant.step(p.pose, p.applied, scenario.period)
            }
            Some(p) => plant.step(&scenario.plant, p.applied, scenario.period),
        };
        checks[Service::Plant.position()].compare(
            k,
            "pose",
            &pose(&expected_pose),
            &pose(&row.pose),
        );
        let measured = disturbance.measure(k, row.pose);
        checks[Service::Disturbance.position()].compare(
            k,
            "measured pose",
            &pose(&measured),
            &pose(&row.measured),
        );
        let out = controller.step(&row.reference, &row.measured);
        let flat = |o: &it2track_services::model::controller::ControllerOutput| {
            let mut v = vec![o.command.right, o.command.left];
            v.extend(o.error.as_array());
            v.extend(o.signals);
            v
        };
        checks[Service::Controller.position()].compare(
            k,
            "command, error seen and signals",
            &flat(&out),
            &flat(&row.controller),
        );
        let applied = disturbance.disturb_command(k, row.controller.command);
        checks[Service::Disturbance.position()].compare(
            k,
            "applied command",
            &[applied.right, applied.left],
            &[row.applied.right, row.applied.left],
        );
        let error = scenario.tracking_error(&row.reference.pose, &row.pose);
        checks[Service::Logger.position()].compare(
            k,
            "tracking error",
            &error.as_array(),
            &row.error.as_array(),
        );
        previous = Some(row);
    }
    let checks: Vec<(&str, &Check)> = Service::ALL.iter().map(|s| s.name()).zip(&checks).collect();
    let reproduced = checks.iter().all(|(_, c)| c.mismatches == 0);
    if json_output {
        let services: serde_json::Map<String, Value> = checks
            .iter()
            .map(|(n, c)| (n.to_string(), c.json()))
            .collect();
        println!(
            "{}",
            json!({"log": path.display().to_string(), "scenario": header.scenario,
                   "episode": header.episode, "ticks": rows.len(), "complete": log.end.is_some(),
                   "reproduced": reproduced, "services": services})
        );
    } else {
        println!(
            "{}: episode {} of {}, {} ticks{}",
            path.display(),
            header.episode,
            header.scenario,
            rows.len(),
            if log.end.is_some() {
                ""
            } else {
                " (incomplete: checked as a prefix)"
            }
        );
        for (name, c) in checks {
            println!(
                "  {name:<12} {} checks, {} mismatches{}",
                c.checked,
                c.mismatches,
                c.first
                    .as_ref()
                    .map_or(String::new(), |f| format!("; first: {f}"))
            );
        }
        println!(
            "{}",
            if reproduced {
                "reproduced bit for bit"
            } else {
                "NOT reproduced"
            }
        );
    }
    if !reproduced {
        bail!("{}: the log is not reproduced", path.display());
    }
    Ok(())
}

//! `it2track open-loop`: a scenario's Rust plant (kinematic or dynamic) driven by a sequence of
//! wheel commands from its initial pose, without a controller: the Rust side of
//! examples/mujoco/replay.py, and a check of a logged run's poses.

use anyhow::{bail, Context, Result};
use it2track_services::config::scenario::Scenario;
use it2track_types::{Pose, WheelCommand};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args)]
pub struct OpenLoopArgs {
    /// Scenario file or embedded name: its plant, initial pose and period.
    #[arg(long)]
    pub config: String,
    /// CSV of wheel commands (m/s), row k driven over period k: columns `right,left`, or a
    /// run's ticks.csv (its `applied_right,applied_left`, the commands the plant received).
    #[arg(long)]
    pub commands: PathBuf,
    /// CSV written: `tick,x,y,theta`, the initial pose at tick 0 and the pose after each period.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Poses to compare with (`x,y,theta` per tick from 0: replay.py's output or a run's
    /// ticks.csv): position RMS and final heading error over the ticks both have.
    #[arg(long)]
    pub compare: Option<PathBuf>,
    #[arg(long)]
    pub json: bool,
}

/// The rows of `path` with the columns `names` (the first group of names found in the
/// header), each value finite.
fn columns<const N: usize>(path: &Path, groups: &[[&str; N]]) -> Result<Vec<[f64; N]>> {
    let mut reader =
        csv::Reader::from_path(path).with_context(|| format!("reading {}", path.display()))?;
    let header = reader.headers()?.clone();
    let Some((names, indices)) = groups.iter().find_map(|names| {
        let indices: Option<Vec<usize>> = names
            .iter()
            .map(|n| header.iter().position(|h| h.trim() == *n))
            .collect();
        indices.map(|i| (names, i))
    }) else {
        let wanted: Vec<String> = groups.iter().map(|g| g.join(",")).collect();
        bail!(
            "{}: the header must have the columns {}",
            path.display(),
            wanted.join(" or ")
        );
    };
    let mut rows = Vec::new();
    for (k, record) in reader.records().enumerate() {
        let record = record.with_context(|| format!("{}: row {}", path.display(), k + 1))?;
        let mut row = [0.0; N];
        for (slot, (&i, name)) in row.iter_mut().zip(indices.iter().zip(names.iter())) {
            let text = record.get(i).unwrap_or("").trim();
            *slot = text
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .with_context(|| {
                    format!(
                        "{}: row {}, {name}: {text:?} is not a finite number",
                        path.display(),
                        k + 1
                    )
                })?;
        }
        rows.push(row);
    }
    Ok(rows)
}

/// The poses of the scenario's plant under `commands`: the initial pose, then one per command.
pub fn drive(scenario: &Scenario, commands: &[[f64; 2]]) -> Result<Vec<Pose>> {
    let mut plant = scenario
        .plant
        .start(scenario.initial_pose, scenario.period)
        .map_err(anyhow::Error::msg)?;
    let mut poses = vec![plant.pose()];
    for &[right, left] in commands {
        poses.push(plant.step(
            &scenario.plant,
            WheelCommand { right, left },
            scenario.period,
        ));
    }
    Ok(poses)
}

/// Position RMS (m) over the ticks both have, and the final heading error (rad, ours minus
/// theirs) at the last of them.
fn compare(ours: &[Pose], theirs: &[[f64; 3]]) -> (f64, f64, usize) {
    let n = ours.len().min(theirs.len());
    let squares: f64 = ours
        .iter()
        .zip(theirs)
        .map(|(p, [x, y, _])| (p.x - x).powi(2) + (p.y - y).powi(2))
        .sum();
    let heading = ours[n - 1].theta - theirs[n - 1][2];
    ((squares / n as f64).sqrt(), heading, n)
}

pub fn run(args: &OpenLoopArgs) -> Result<()> {
    let scenario = Scenario::load(&args.config)?;
    let commands = columns(
        &args.commands,
        &[["right", "left"], ["applied_right", "applied_left"]],
    )?;
    let poses = drive(&scenario, &commands)?;
    if let Some(out) = &args.out {
        let mut writer =
            csv::Writer::from_path(out).with_context(|| format!("writing {}", out.display()))?;
        writer.write_record(["tick", "x", "y", "theta"])?;
        for (tick, p) in poses.iter().enumerate() {
            writer.write_record([
                tick.to_string(),
                p.x.to_string(),
                p.y.to_string(),
                p.theta.to_string(),
            ])?;
        }
        writer.flush()?;
    }
    let last = poses[poses.len() - 1];
    let mut summary = json!({
        "scenario": scenario.name, "plant": scenario.plant.model, "commands": commands.len(),
        "final_pose": [last.x, last.y, last.theta],
    });
    let compared = match &args.compare {
        Some(path) => {
            let theirs = columns(path, &[["x", "y", "theta"]])?;
            if theirs.is_empty() {
                bail!("{}: no poses to compare with", path.display());
            }
            let (rms, heading, ticks) = compare(&poses, &theirs);
            summary["compared"] = json!({"against": path.display().to_string(), "ticks": ticks,
                "position_rms_m": rms, "final_heading_error_rad": heading});
            Some((path, rms, heading, ticks))
        }
        None => None,
    };
    if args.json {
        println!("{summary}");
        return Ok(());
    }
    println!(
        "{} ({:?} plant): {} commands, final pose [{}, {}, {}]",
        scenario.name,
        scenario.plant.model,
        commands.len(),
        last.x,
        last.y,
        last.theta
    );
    if let Some((path, rms, heading, ticks)) = compared {
        println!(
            "against {}: position RMS {rms:.4e} m over {ticks} ticks, final heading error \
             {heading:.4e} rad",
            path.display()
        );
    }
    Ok(())
}

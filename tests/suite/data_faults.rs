//! Data faults, end to end: dropped, delayed, stuck, NaN, infinite and out-of-range samples
//! are refused and counted at every receiver, the lost ticks are listed, the plant's
//! watchdog stops the wheels, and the simulator reproduces the pipeline bit for bit, for any
//! schedule of faults.

use crate::cli::{run_json, scratch_dir, sim_json};
use proptest::prelude::*;
use serde_json::Value;
use std::path::Path;

const STAR: &str = include_str!("../../configs/paper/star.toml");

/// One fault of every kind on both of the injector's outputs, none overlapping.
const FAULTS: &str = r#"
[[disturbance.data_faults]]
signal = "pose"
kind = "drop"
from_tick = 50
ticks = 3

[[disturbance.data_faults]]
signal = "wheels"
kind = "nan"
from_tick = 100
ticks = 2

[[disturbance.data_faults]]
signal = "pose"
kind = "delay"
from_tick = 150
delay_ticks = 2

[[disturbance.data_faults]]
signal = "wheels"
kind = "stuck"
from_tick = 200
ticks = 2

[[disturbance.data_faults]]
signal = "pose"
kind = "out-of-range"
from_tick = 250

[[disturbance.data_faults]]
signal = "wheels"
kind = "infinite"
from_tick = 300

[[disturbance.data_faults]]
signal = "wheels"
kind = "drop"
from_tick = 400
ticks = 10
"#;

/// The lockstep tick deadline of these runs: each lost tick waits it out, and it is far above
/// the slowest completed tick seen on a loaded 2-core machine (45 ms, with four busy loops and
/// six pipelines at once: the runs' `clock.slowest_tick_s`), so only the faults lose ticks.
const TICK_DEADLINE: &str = "tick_deadline_ms = 500";

/// The star with `steps` steps and the tick deadline above.
fn star(steps: u64) -> String {
    STAR.replace("steps = 600", &format!("steps = {steps}\n{TICK_DEADLINE}"))
}

fn write_config(dir: &Path) -> String {
    let path = dir.join("faults.toml");
    let star = star(600);
    std::fs::write(&path, format!("{star}\n{FAULTS}")).unwrap();
    path.display().to_string()
}

fn counts(run: &Value, service: &str) -> (u64, u64) {
    let s = run["supervision"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == service)
        .unwrap();
    (
        s["rejected"].as_u64().unwrap(),
        s["missing"].as_u64().unwrap(),
    )
}

/// `gaps.csv`: tick, what was missing, and the true pose.
fn gaps(dir: &Path) -> Vec<(u64, String, [f64; 3])> {
    let text = std::fs::read_to_string(dir.join("gaps.csv")).unwrap();
    text.lines()
        .skip(1)
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            let pose = [f[2], f[3], f[4]].map(|v| v.parse().unwrap());
            (f[0].parse().unwrap(), f[1].to_string(), pose)
        })
        .collect()
}

#[test]
fn every_data_fault_is_refused_counted_and_reproduced_in_process() {
    let dir = scratch_dir("data-faults");
    let config = write_config(&dir);
    let sim = sim_json(&dir, &config, None);
    let out = dir.join("run");
    let run = run_json(&config, &out, &[]);
    assert_eq!(
        run["mse"], sim["mse"],
        "the pipeline and the simulator agree"
    );
    assert_eq!(run["final_pose"], sim["final_pose"]);
    assert_eq!(sim["lost_ticks"], 20);
    assert_eq!(run["lost_ticks"], 20);
    assert_eq!(run["steps"], 600 - 20);
    // Refused: NaN x2, stuck x2 (repeats), infinite at the plant; the late delayed pose and
    // the out-of-range one at the controller; the logger refuses both kinds.
    assert_eq!(counts(&run, "plant"), (5, 17));
    assert_eq!(counts(&run, "controller"), (2, 4));
    assert_eq!(counts(&run, "disturbance"), (0, 5));
    assert_eq!(counts(&run, "logger"), (7, 26));
    assert_eq!(counts(&run, "reference"), (0, 0));
    let lost: Vec<u64> = gaps(&out).iter().map(|g| g.0).collect();
    let mut expected = vec![50, 51, 52, 100, 101, 150, 200, 201, 250, 300];
    expected.extend(400..410);
    assert_eq!(lost, expected);
    let listed = gaps(&out);
    assert_eq!(listed[0].1, "measured_pose control wheels");
    assert_eq!(listed[3].1, "wheels");
    let replay = crate::cli::it2track(&["replay", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&replay.stderr);
    assert!(!replay.status.success());
    assert!(stderr.contains("tick 50 is not in the log"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_plant_stops_the_wheels_when_commands_stop_in_real_time() {
    let dir = scratch_dir("watchdog");
    let config = write_config(&dir);
    let out = dir.join("run");
    let run = run_json(&config, &out, &["--tick-ms", "5"]);
    assert_eq!(run["clock"]["mode"], "realtime");
    // Wheel commands of ticks 400..409 never arrive; the watchdog (3 ticks) holds the last
    // one over three periods, then stops: the pose of tick 403 stays until a command returns.
    let poses: std::collections::BTreeMap<u64, [f64; 3]> =
        gaps(&out).into_iter().map(|(t, _, p)| (t, p)).collect();
    assert_ne!(
        poses[&402], poses[&403],
        "still driving on the held command"
    );
    for tick in 404..410 {
        assert_eq!(
            poses[&tick], poses[&403],
            "tick {tick}: the wheels are stopped"
        );
    }
    let text = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let pose_at = |tick: u64| -> [f64; 3] {
        let row = text
            .lines()
            .find(|l| l.starts_with(&format!("{tick},")))
            .unwrap();
        let f: Vec<&str> = row.split(',').collect();
        [f[7], f[8], f[9]].map(|v| v.parse().unwrap())
    };
    assert_eq!(
        pose_at(410),
        poses[&403],
        "stopped until the command of tick 410"
    );
    assert_ne!(pose_at(411), pose_at(410), "moving again");
    std::fs::remove_dir_all(dir).unwrap();
}

/// A data fault: signal, kind, gap before it, ticks, and for delays how late.
type FaultDraw = (&'static str, &'static str, u64, u64, u64);

fn any_fault() -> impl Strategy<Value = FaultDraw> {
    let kinds = ["drop", "delay", "stuck", "nan", "infinite", "out-of-range"];
    (
        prop::sample::select(vec!["pose", "wheels"]),
        prop::sample::select(kinds.to_vec()),
        0u64..12,
        1u64..4,
        1u64..8,
    )
}

/// The data-fault tables of `draws`, laid one after another on each signal (faults on one
/// signal may not overlap; a delay lasts until its samples are out), within `steps`.
fn fault_tables(draws: &[FaultDraw], steps: u64) -> String {
    let mut next_free = std::collections::HashMap::new();
    let mut tables = String::new();
    for &(signal, kind, gap, ticks, delay) in draws {
        let cursor = next_free.entry(signal).or_insert(1u64);
        let from_tick = *cursor + gap;
        if from_tick >= steps {
            continue;
        }
        let late = if kind == "delay" { delay } else { 0 };
        *cursor = from_tick + ticks + late;
        let delay = if kind == "delay" {
            format!("delay_ticks = {delay}\n")
        } else {
            String::new()
        };
        tables += &format!(
            "[[disturbance.data_faults]]\nsignal = \"{signal}\"\nkind = \"{kind}\"\n\
             from_tick = {from_tick}\nticks = {ticks}\n{delay}\n"
        );
    }
    tables
}

fn services(json: &Value) -> &Value {
    json.get("supervision")
        .map_or(&json["services"], |s| &s["services"])
}

/// Per service: name, refused and missing.
fn service_counts(json: &Value) -> Vec<(String, u64, u64)> {
    services(json)
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["name"].as_str().unwrap().to_string(),
                s["rejected"].as_u64().unwrap(),
                s["missing"].as_u64().unwrap(),
            )
        })
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 12, failure_persistence: None, ..ProptestConfig::default() })]

    /// Any schedule of faults, delays longer than the fault included, with the estimator or
    /// without: the simulator and the lockstep pipeline agree on every count, every lost tick
    /// and every logged value.
    #[test]
    fn any_data_fault_schedule_runs_the_same_in_process_and_through_the_pipeline(
        faults in prop::collection::vec(any_fault(), 1..6),
        estimator in any::<bool>(),
    ) {
        let dir = scratch_dir("fault-schedule");
        let star = star(40);
        let config = dir.join("faults.toml");
        let estimator = if estimator {
            "[estimator]\nmeasurement_noise_std = [0.005, 0.005, 0.005]\n"
        } else {
            ""
        };
        std::fs::write(&config, format!("{star}\n{estimator}{}", fault_tables(&faults, 40))).unwrap();
        let config = config.display().to_string();
        let sim_dir = dir.join("sim");
        let sim = crate::cli::stdout_json(&crate::cli::it2track(&[
            "sim", "--config", &config, "--json", "--no-plots", "--out", sim_dir.to_str().unwrap(),
        ]));
        let run_dir = dir.join("run");
        let run = run_json(&config, &run_dir, &[]);
        for key in ["mse", "final_pose", "lost_ticks", "steps", "diverged"] {
            prop_assert_eq!(&run[key], &sim[key], "{}", key);
        }
        prop_assert_eq!(service_counts(&run), service_counts(&sim));
        let services = service_counts(&run).len();
        prop_assert_eq!(services, if estimator.is_empty() { 5 } else { 6 });
        for file in ["gaps.csv", "ticks.csv"] {
            let read = |d: &Path| std::fs::read_to_string(d.join(file)).unwrap();
            prop_assert_eq!(read(&run_dir), read(&sim_dir), "{}", file);
        }
        std::fs::remove_dir_all(dir).unwrap();
    }
}

/// The estimator refuses a bad measured pose and publishes its prediction in its place: the
/// controller still commands the robot on those ticks (only the measurement is missing from
/// the log), where without it the command is lost too.
#[test]
fn the_estimator_drives_the_controller_through_refused_measurements() {
    let dir = scratch_dir("estimator-faults");
    let faults = "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"nan\"\nfrom_tick = 100\nticks = 3\n\n\
                  [[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"out-of-range\"\nfrom_tick = 250\n";
    let mut missing = Vec::new();
    for estimator in ["", "[estimator]\n"] {
        let config = dir.join(format!("faults-{}.toml", estimator.len()));
        std::fs::write(&config, format!("{}\n{estimator}{faults}", star(600))).unwrap();
        let out = dir.join(format!("sim-{}", estimator.len()));
        let sim = crate::cli::stdout_json(&crate::cli::it2track(&[
            "sim",
            "--config",
            config.to_str().unwrap(),
            "--json",
            "--no-plots",
            "--out",
            out.to_str().unwrap(),
        ]));
        let listed = gaps(&out);
        assert_eq!(
            listed.iter().map(|g| g.0).collect::<Vec<_>>(),
            [100, 101, 102, 250]
        );
        missing.push(listed[0].1.clone());
        let rejected = |name: &str| {
            service_counts(&sim)
                .into_iter()
                .find(|s| s.0 == name)
                .map(|s| s.1)
        };
        if estimator.is_empty() {
            assert_eq!(rejected("controller"), Some(4));
            assert_eq!(rejected("estimator"), None);
        } else {
            assert_eq!(rejected("controller"), Some(0));
            assert_eq!(rejected("estimator"), Some(4));
        }
    }
    assert_eq!(missing, ["measured_pose control wheels", "measured_pose"]);
    std::fs::remove_dir_all(dir).unwrap();
}

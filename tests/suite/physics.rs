//! The physics-engine plant (examples/mujoco): the MuJoCo robot against the kinematic model on
//! its own, and in the pipeline in place of the plant: it tracks the star from the paper's start
//! with Table II gains when its tyres grip well enough, diverges with the default robot's, and
//! a killed driver is restarted and its episode runs again.

use crate::cli::{run_json, scratch_dir};
use crate::faults::{logged_ticks, orchestrator_pid};
use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The kinematic check's tolerance on every relative error (examples/mujoco/kinematic_check.py).
const KINEMATIC_TOLERANCE: f64 = 0.05;

/// The bound on MSE_path of the star with the grippy robot: measured 4.78e-3 (robot frame;
/// 3.33e-3 for the kinematic plant with `integration = "exact-arc"`, 6.16e-5 with the
/// default Euler step), so three times that.
const STAR_MSE_PATH_BOUND: f64 = 0.015;

/// Tyres and motors with which the robot can follow the paper's star start, which asks for
/// more than 10 m/s^2 at once (the default robot's friction of 1 gives at most 9.81).
const GRIPPY: &[(&str, &str)] = &[("friction", "2.0"), ("force_limit", "3.0")];

fn example(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../examples/mujoco")
        .join(name)
        .canonicalize()
        .unwrap()
}

/// Where a physics scenario's robot is simulated.
#[derive(Clone, Copy)]
enum Engine {
    /// The MuJoCo driver, started by the venv's Python at its absolute path.
    Mujoco,
    /// The Rust dynamic plant (`[plant] model = "dynamic"`) with the same robot.
    Dynamic,
}

/// The plant table of configs/physics/*-mujoco.toml.
const MUJOCO_PLANT: &str =
    "[services.plant]\ncommand = [\".venv/bin/python3\", \"examples/mujoco/plant_driver.py\"]";

/// configs/physics/star-mujoco.toml on `engine`, `robot` replacing entries of its
/// [plant.mujoco] table and `extra` appended.
fn scenario(dir: &Path, name: &str, robot: &[(&str, &str)], extra: &str) -> String {
    let base = include_str!("../../configs/physics/star-mujoco.toml");
    physics_scenario(base, Engine::Mujoco, dir, name, robot, extra)
}

fn physics_scenario(
    base: &str,
    engine: Engine,
    dir: &Path,
    name: &str,
    robot: &[(&str, &str)],
    extra: &str,
) -> String {
    assert!(
        base.contains(MUJOCO_PLANT),
        "the config's plant command changed"
    );
    let plant = match engine {
        Engine::Mujoco => format!(
            "[services.plant]\ncommand = [{:?}, {:?}]",
            crate::cli::python(),
            example("plant_driver.py")
        ),
        Engine::Dynamic => "[plant]\nmodel = \"dynamic\"".to_string(),
    };
    let mut text = base.replace(MUJOCO_PLANT, &plant);
    for (key, value) in robot {
        let prefix = format!("{key} = ");
        let line = text
            .lines()
            .find(|l| l.starts_with(&prefix))
            .unwrap_or_else(|| panic!("no {key} in [plant.mujoco]"))
            .to_string();
        text = text.replace(&line, &format!("{key} = {value}"));
    }
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(&path, format!("{text}\n{extra}\n")).unwrap();
    path.display().to_string()
}

/// The episodes the driver recorded in the run's mujoco.json.
fn mujoco_json(out: &Path) -> Value {
    let text = std::fs::read_to_string(out.join("mujoco.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn service<'a>(run: &'a Value, name: &str) -> &'a Value {
    run["supervision"]["services"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == name)
        .unwrap_or_else(|| panic!("{name} missing from {run}"))
}

#[test]
fn the_mujoco_robot_drives_and_turns_as_the_kinematic_model_at_low_speed() {
    let dir = scratch_dir("physics-kinematic-check");
    let resolved = dir.join("star.json");
    let json = crate::cli::it2track(&["config", "resolve", "paper/star"]);
    assert!(
        json.status.success(),
        "{}",
        String::from_utf8_lossy(&json.stderr)
    );
    std::fs::write(&resolved, &json.stdout).unwrap();
    let output = Command::new(crate::cli::python())
        .arg(example("kinematic_check.py"))
        .arg("--scenario")
        .arg(&resolved)
        .args(["--tolerance", &KINEMATIC_TOLERANCE.to_string()])
        .output()
        .unwrap();
    std::fs::remove_dir_all(dir).unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let check: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(check["passed"], true, "{check}");
    assert_eq!(check["steps_per_tick"], 50, "{check}");
    for case in ["straight", "turn", "spin"] {
        let c = &check["cases"][case];
        for error in ["v_rel_error", "omega_rel_error"] {
            let e = c[error].as_f64().unwrap();
            assert!(e <= KINEMATIC_TOLERANCE, "{case} {error}: {c}");
        }
        // Measured past the start-up, with the motors below their limit.
        assert_eq!(c["saturated_steps_measured"], 0, "{case}: {c}");
    }
    // The paper's sign convention: the faster left wheel turns the robot positively.
    for case in ["turn", "spin"] {
        let omega = check["cases"][case]["omega"].as_f64().unwrap();
        assert!(omega > 0.0, "{case}: {}", check["cases"][case]);
    }
}

#[test]
fn the_mujoco_plant_tracks_the_star_with_grippy_tyres_and_table2_gains() {
    let dir = scratch_dir("physics-star");
    let config = scenario(&dir, "star", GRIPPY, "");
    let out = dir.join("run");
    let run = run_json(&config, &out, &[]);
    assert_eq!(run["clock"]["mode"], "lockstep");
    assert_eq!(run["completed"], true, "{run}");
    assert_eq!(run["diverged"], false, "{run}");
    assert_eq!(run["lost_ticks"], 0, "{run}");
    let mse = run["mse"]["path"].as_f64().unwrap();
    assert!(mse < STAR_MSE_PATH_BOUND, "MSE_path {mse}");
    let plant = service(&run, "plant");
    assert!(plant["heartbeat_time_s"].is_f64(), "{plant}");
    let stats = mujoco_json(&out);
    assert_eq!(stats["steps_per_tick"], 50, "{stats}");
    let episodes = stats["episodes"].as_array().unwrap();
    assert_eq!(episodes.len(), 1, "{stats}");
    assert_eq!(episodes[0]["reached_final_tick"], true, "{stats}");
    assert_eq!(episodes[0]["ticks_driven"], 600, "{stats}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_default_mujoco_robot_cannot_follow_the_papers_star_start() {
    // The first commands ask for more acceleration than tyres with friction 1 give: the wheels
    // slip, the motors saturate and the controller winds up until the robot is lost.
    let dir = scratch_dir("physics-default");
    let config = scenario(&dir, "star-default", &[], "");
    let out = dir.join("run");
    let run = run_json(&config, &out, &[]);
    assert_eq!(run["diverged"], true, "{run}");
    let stats = mujoco_json(&out);
    let episode = &stats["episodes"][0];
    assert_eq!(episode["reached_final_tick"], false, "{stats}");
    let driven = episode["ticks_driven"].as_u64().unwrap();
    let saturated = episode["saturated_ticks"].as_u64().unwrap();
    assert!(driven < 600 && 2 * saturated >= driven, "{stats}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_mujoco_plant_is_restarted_and_its_episode_runs_again() {
    let dir = scratch_dir("physics-kill");
    let tick = 100;
    let kill = format!("[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = {tick}\n");
    let killed = scenario(&dir, "killed", GRIPPY, &kill);
    let out = dir.join("killed");
    let run = run_json(&killed, &out, &[]);
    assert_eq!(run["completed"], true, "{run}");
    assert_eq!(run["diverged"], false, "{run}");
    for name in ["reference", "plant", "disturbance", "controller", "logger"] {
        let expected = u64::from(name == "plant");
        assert_eq!(service(&run, name)["restarts"], expected, "{name}: {run}");
    }
    let faults = run["supervision"]["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{faults:?}");
    let fault = &faults[0];
    assert_eq!(fault["service"], "plant");
    assert_eq!(fault["tick"], tick);
    assert!(
        fault["cause"].as_str().unwrap().contains("SIGKILL"),
        "{fault}"
    );
    // In lockstep the episode ran again from tick 0 under a new id; the interrupted attempt's
    // ticks are kept, and the new one is the undisturbed run (MuJoCo is deterministic).
    assert_eq!(fault["ticks_lost"], tick, "{fault}");
    let attempt = logged_ticks(Path::new(fault["attempt_log"].as_str().unwrap()));
    assert_eq!(attempt, (0..tick).collect::<Vec<_>>());
    assert_eq!(
        logged_ticks(&out.join("ticks.csv")),
        (0..600).collect::<Vec<_>>()
    );
    let stats = mujoco_json(&out);
    let episodes = stats["episodes"].as_array().unwrap();
    assert_eq!(
        episodes.len(),
        1,
        "the killed driver wrote nothing: {stats}"
    );
    assert_eq!(episodes[0]["episode"], 1, "{stats}");
    assert_eq!(episodes[0]["reached_final_tick"], true, "{stats}");
    crate::faults::assert_nothing_left(orchestrator_pid(&out));
    let undisturbed = run_json(
        &scenario(&dir, "undisturbed", GRIPPY, ""),
        &dir.join("undisturbed"),
        &[],
    );
    assert_eq!(run["mse"], undisturbed["mse"]);
    std::fs::remove_dir_all(dir).unwrap();
}

/// MSE_path of the dynamic plant within this fraction of the MuJoCo robot's, where both track.
const FIDELITY: f64 = 0.25;

#[test]
fn the_dynamic_plant_agrees_with_mujoco_on_the_infinity_and_the_pipeline_with_the_simulator() {
    let dir = scratch_dir("physics-dynamic");
    let base = include_str!("../../configs/physics/infinity-mujoco.toml");
    for (robot, label) in [(GRIPPY, "grippy"), (&[][..], "default")] {
        let mujoco = physics_scenario(base, Engine::Mujoco, &dir, label, robot, "");
        let reference = run_json(&mujoco, &dir.join(format!("{label}-mujoco")), &[]);
        let dynamic = physics_scenario(base, Engine::Dynamic, &dir, label, robot, "");
        let run_dir = dir.join(format!("{label}-run"));
        let run = run_json(&dynamic, &run_dir, &[]);
        for result in [&reference, &run] {
            assert_eq!(result["completed"], true, "{result}");
            assert_eq!(result["diverged"], false, "{result}");
        }
        let (m, d) = (
            reference["mse"]["path"].as_f64().unwrap(),
            run["mse"]["path"].as_f64().unwrap(),
        );
        assert!(
            (d - m).abs() <= FIDELITY * m,
            "{label}: dynamic {d}, MuJoCo {m}"
        );

        let sim_dir = dir.join(format!("{label}-sim"));
        let sim = crate::cli::stdout_json(&crate::cli::it2track(&[
            "sim",
            "--config",
            &dynamic,
            "--json",
            "--no-plots",
            "--out",
            sim_dir.to_str().unwrap(),
        ]));
        assert_eq!(sim["mse"], run["mse"], "{label}");
        assert_eq!(
            std::fs::read(sim_dir.join("ticks.csv")).unwrap(),
            std::fs::read(run_dir.join("ticks.csv")).unwrap(),
            "{label}: ticks.csv differs between sim and run"
        );
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_dynamic_default_robot_cannot_follow_the_papers_star_start_either() {
    let dir = scratch_dir("physics-dynamic-default");
    let base = include_str!("../../configs/physics/star-mujoco.toml");
    let config = physics_scenario(base, Engine::Dynamic, &dir, "star", &[], "");
    let run = run_json(&config, &dir.join("run"), &[]);
    assert_eq!(run["diverged"], true, "{run}");
    let grippy = physics_scenario(base, Engine::Dynamic, &dir, "grippy", GRIPPY, "");
    let run = run_json(&grippy, &dir.join("grippy"), &[]);
    assert_eq!(run["diverged"], false, "{run}");
    assert!(
        run["mse"]["path"].as_f64().unwrap() < STAR_MSE_PATH_BOUND,
        "{run}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// Table II's wheel commands limited to 5 m/s^2, half what friction 1 gives.
const ACTUATOR_AWARE: &str = "gains = \"table2\"\nactuator = { max_wheel_acceleration = 5.0, anti_windup = \"conditional\" }";

#[test]
fn an_actuator_aware_controller_holds_the_star_on_the_default_robot() {
    // The same controller without the limits is lost within seconds (the test above).
    let dir = scratch_dir("physics-actuator");
    let base = include_str!("../../configs/physics/star-mujoco.toml");
    assert!(base.contains("gains = \"table2\""));
    let aware = base.replace("gains = \"table2\"", ACTUATOR_AWARE);
    for engine in [Engine::Mujoco, Engine::Dynamic] {
        let config = physics_scenario(&aware, engine, &dir, "aware", &[], "");
        let run = run_json(&config, &dir.join("aware"), &[]);
        assert_eq!(run["diverged"], false, "{run}");
        assert!(
            run["mse"]["path"].as_f64().unwrap() < STAR_MSE_PATH_BOUND,
            "{run}"
        );
    }
    // Limited without anti-windup, the integrators wind up and the robot is lost.
    let windup = aware.replace(", anti_windup = \"conditional\"", "");
    let config = physics_scenario(&windup, Engine::Dynamic, &dir, "windup", &[], "");
    let run = run_json(&config, &dir.join("windup"), &[]);
    assert_eq!(run["diverged"], true, "{run}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// The largest position RMS and final heading error of the dynamic plant driven open loop by
/// the grippy MuJoCo star's wheel commands, against MuJoCo's poses: measured 0.092 m and
/// -0.012 rad over the 60 s, so about twice that.
const OPEN_LOOP_RMS: f64 = 0.2;
const OPEN_LOOP_HEADING: f64 = 0.03;

#[test]
fn mujocos_wheel_commands_drive_the_dynamic_plant_and_replay_py_open_loop() {
    let dir = scratch_dir("physics-open-loop");
    let base = include_str!("../../configs/physics/star-mujoco.toml");
    let mujoco = physics_scenario(base, Engine::Mujoco, &dir, "mujoco", GRIPPY, "");
    let run_dir = dir.join("run");
    let run = run_json(&mujoco, &run_dir, &[]);
    assert_eq!(run["diverged"], false, "{run}");
    let ticks = run_dir.join("ticks.csv");
    let open_loop = |config: &str| {
        crate::cli::stdout_json(&crate::cli::it2track(&[
            "open-loop",
            "--config",
            config,
            "--commands",
            ticks.to_str().unwrap(),
            "--compare",
            ticks.to_str().unwrap(),
            "--json",
        ]))
    };
    let dynamic = physics_scenario(base, Engine::Dynamic, &dir, "dynamic", GRIPPY, "");
    let compared = open_loop(&dynamic)["compared"].clone();
    let rms = compared["position_rms_m"].as_f64().unwrap();
    let heading = compared["final_heading_error_rad"].as_f64().unwrap();
    assert_eq!(compared["ticks"], 600, "{compared}");
    assert!(rms > 0.0 && rms <= OPEN_LOOP_RMS, "{compared}");
    assert!(heading.abs() <= OPEN_LOOP_HEADING, "{compared}");

    // examples/mujoco/replay.py drives the MuJoCo robot with the same commands: the run's poses.
    let mut reader = csv::Reader::from_path(&ticks).unwrap();
    let header = reader.headers().unwrap().clone();
    let column = |name: &str| header.iter().position(|h| h == name).unwrap();
    let [right, left, x, y, theta] =
        ["applied_right", "applied_left", "x", "y", "theta"].map(column);
    let rows: Vec<csv::StringRecord> = reader.records().map(Result::unwrap).collect();
    let commands: String = rows
        .iter()
        .map(|r| format!("{},{}\n", &r[right], &r[left]))
        .collect();
    std::fs::write(dir.join("commands.csv"), format!("right,left\n{commands}")).unwrap();
    let resolved = crate::cli::it2track(&["config", "resolve", &mujoco]);
    assert!(resolved.status.success());
    std::fs::write(dir.join("mujoco.json"), &resolved.stdout).unwrap();
    let output = Command::new(crate::cli::python())
        .arg(example("replay.py"))
        .arg("--scenario")
        .arg(dir.join("mujoco.json"))
        .arg("--commands")
        .arg(dir.join("commands.csv"))
        .arg("--out")
        .arg(dir.join("poses.csv"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let mut replayed = csv::Reader::from_path(dir.join("poses.csv")).unwrap();
    let poses: Vec<csv::StringRecord> = replayed.records().map(Result::unwrap).collect();
    assert_eq!(poses.len(), rows.len() + 1);
    let value = |r: &csv::StringRecord, i: usize| r[i].parse::<f64>().unwrap();
    let worst = rows
        .iter()
        .zip(&poses)
        .map(|(logged, p)| {
            [(x, 1), (y, 2), (theta, 3)]
                .map(|(l, i)| (value(logged, l) - value(p, i)).abs())
                .into_iter()
                .fold(0.0, f64::max)
        })
        .fold(0.0, f64::max);
    assert!(
        worst <= 1e-9,
        "replay.py strays {worst} from the run's poses"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

/// `study physics` from the repository root, as a user runs it: every controller on every
/// robot, both paths, nominal and robust starts, on MuJoCo and the dynamic plant beside it. The
/// set tuned for the robot holds where the kinematic Monte Carlo set leaves the robot.
#[test]
fn the_physics_study_runs_every_case_on_both_engines_and_the_physics_set_holds() {
    let dir = scratch_dir("study-physics");
    let output = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
        .args(["study", "physics", "--json", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let json = crate::cli::stdout_json(&output);
    let runs = json["runs"].as_array().unwrap();
    // 4 scenarios x 4 robots x 9 controllers.
    assert_eq!(runs.len(), 144);
    let tracked = |controller: &str| {
        runs.iter()
            .filter(|r| r["controller"] == controller && r["diverged"] == false)
            .count()
    };
    for row in json["summary"].as_array().unwrap() {
        let controller = row[0].as_str().unwrap();
        assert_eq!(
            row[1],
            format!("{} of 16", tracked(controller)),
            "{controller}"
        );
    }
    assert!(tracked("IT2, tuned-*-physics, actuator-aware") >= 14);
    // The feed-forward IT2 set tracks every row within 2x of the better Kanayama set there.
    let feed_forward = "IT2 + feed-forward, tuned-*-physics-ff, actuator-aware";
    assert_eq!(tracked(feed_forward), 16);
    for run in runs.iter().filter(|r| r["controller"] == feed_forward) {
        let best_kanayama = runs
            .iter()
            .filter(|k| k["scenario"] == run["scenario"] && k["robot"] == run["robot"])
            .filter(|k| k["controller"].as_str().unwrap().starts_with("Kanayama"))
            .filter(|k| k["diverged"] == false)
            .filter_map(|k| k["mse_path"].as_f64())
            .fold(f64::INFINITY, f64::min);
        let mse = run["mse_path"].as_f64().unwrap();
        assert!(
            mse <= 2.0 * best_kanayama,
            "{run}: Kanayama {best_kanayama}"
        );
    }
    assert!(tracked("IT2, tuned-*-monte-carlo") <= 2);
    assert_eq!(tracked("Kanayama, kanayama-*-physics, actuator-aware"), 16);
    for run in runs {
        // Agreement: both diverge, or both track within 25%.
        let (mse, dynamic) = (
            run["mse_path"].as_f64(),
            run["dynamic"]["mse_path"].as_f64(),
        );
        let close = mse
            .zip(dynamic)
            .is_some_and(|(m, d)| (d - m).abs() <= 0.25 * m);
        let agrees =
            run["diverged"] == run["dynamic"]["diverged"] && (run["diverged"] == true || close);
        assert_eq!(run["dynamic"]["agrees"], agrees, "{run}");
    }
    for name in ["physics-star", "physics-star-robust", "physics-infinity"] {
        crate::plots::assert_figure(&dir.join("plots"), name);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

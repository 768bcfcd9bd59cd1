//! The `it2track` command line, run as a user runs it.

use serde_json::Value;
use std::path::PathBuf;
use std::process::{Command, Output};

pub fn it2track(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(args)
        .output()
        .expect("it2track runs")
}

/// The Python of the project's virtual environment, which `tests/run` makes from
/// `tests/requirements.txt`.
pub fn python() -> PathBuf {
    let venv = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.venv/bin/python3"));
    assert!(
        venv.is_file(),
        "{} is missing: run the test suite with tests/run, which makes the virtual environment",
        venv.display()
    );
    venv
}

pub fn scratch_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("it2track-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

pub fn stdout_json(output: &Output) -> Value {
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_slice(&output.stdout).expect("one JSON object")
}

/// `it2track sim --json` on `config` (with `gains`), its log under `dir`.
pub fn sim_json(dir: &std::path::Path, config: &str, gains: Option<&str>) -> Value {
    let out = dir.join(format!("sim-{}", config.replace('/', "-")));
    let mut args = vec![
        "sim",
        "--config",
        config,
        "--json",
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ];
    if let Some(g) = gains {
        args.extend(["--gains", g]);
    }
    stdout_json(&it2track(&args))
}

/// `it2track run --json` on `config` into `out`, with `extra` arguments.
pub fn run_json(config: &str, out: &std::path::Path, extra: &[&str]) -> Value {
    let mut args = vec!["run", "--config", config, "--json", "--no-plots"];
    args.extend(["--out", out.to_str().unwrap()]);
    args.extend(extra);
    stdout_json(&it2track(&args))
}

#[test]
fn sim_json_has_the_documented_keys_and_writes_the_csv() {
    let dir = scratch_dir("sim");
    let out = dir.to_str().unwrap();
    let json = stdout_json(&it2track(&[
        "sim",
        "--config",
        "paper/star",
        "--json",
        "--out",
        out,
    ]));
    for key in [
        "scenario",
        "steps",
        "mse",
        "mse_global",
        "max_error",
        "diverged",
        "final_pose",
    ] {
        assert!(json.get(key).is_some(), "missing {key} in {json}");
    }
    assert_eq!(json["scenario"], "star");
    assert_eq!(json["steps"], 600);
    let mse = &json["mse"];
    let sum = ["x", "y", "theta"]
        .iter()
        .map(|k| mse[k].as_f64().unwrap())
        .sum::<f64>();
    assert!((sum - mse["path"].as_f64().unwrap()).abs() < 1e-18);
    let csv = std::fs::read_to_string(dir.join("ticks.csv")).unwrap();
    let lines: Vec<&str> = csv.lines().collect();
    assert_eq!(lines.len(), 601);
    assert!(lines[0].starts_with("tick,time,ref_x"));
    // The CSV's errors of ticks 1..599 and the final pose's (the lap closes where it began)
    // reproduce the printed MSE, averaged over k = 1..600.
    let header: Vec<&str> = lines[0].split(',').collect();
    let column = |row: &str, name: &str| -> f64 {
        let col = header.iter().position(|h| *h == name).unwrap();
        row.split(',').nth(col).unwrap().parse().unwrap()
    };
    let logged: f64 = lines[2..]
        .iter()
        .map(|l| column(l, "error_x").powi(2))
        .sum();
    let pose = &json["final_pose"];
    let (x, y, theta) = (
        pose["x"].as_f64().unwrap(),
        pose["y"].as_f64().unwrap(),
        pose["theta"].as_f64().unwrap(),
    );
    let (rx, ry) = (column(lines[1], "ref_x"), column(lines[1], "ref_y"));
    let final_x = theta.cos() * (rx - x) + theta.sin() * (ry - y);
    let mse_x = (logged + final_x * final_x) / 600.0;
    assert!((mse_x / mse["x"].as_f64().unwrap() - 1.0).abs() < 1e-9);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn sim_table_shows_the_paper_values() {
    let dir = scratch_dir("table");
    let output = it2track(&[
        "sim",
        "--config",
        "paper/infinity-aligned",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(output.status.success());
    let text = String::from_utf8(output.stdout).unwrap();
    assert!(
        text.contains("Table III, path 1") && text.contains("5.0333e-7"),
        "{text}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn fis_prints_the_block_output() {
    let json = stdout_json(&it2track(&["fis", "--input", "-0.5,0.2", "--json"]));
    assert!((json["crisp"].as_f64().unwrap() - 0.150392932868).abs() < 1e-9);
    assert!((json["c_l"].as_f64().unwrap() - -0.462447384152).abs() < 1e-9);
    assert!((json["c_r"].as_f64().unwrap() - 0.763233249888).abs() < 1e-9);
    let surface = it2track(&["fis", "--surface", "5"]);
    assert!(surface.status.success());
    assert_eq!(
        String::from_utf8(surface.stdout).unwrap().lines().count(),
        26
    );
}

#[test]
fn bad_input_gives_a_clear_error_and_no_panic() {
    let cases: [(&[&str], &str); 5] = [
        (&["fis", "--input", "0.5"], "E,DE"),
        (&["fis", "--input", "x,0.1"], "not a number"),
        (&["fis", "--input", "nan,0.1"], "not finite"),
        (&["sim", "--config", "does/not/exist.toml"], "no such file"),
        (
            &["sim", "--gains", "missing-gains.toml"],
            "missing-gains.toml",
        ),
    ];
    for (args, expected) in cases {
        let output = it2track(args);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{args:?} succeeded");
        assert!(stderr.contains(expected), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
    }
}

#[test]
fn bench_reports_the_maths_and_the_pipeline_beside_the_raw_ring() {
    let output = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["bench", "--repeats", "3"])
        .env("IT2TRACK_PYTHON", python())
        .output()
        .expect("it2track runs");
    let json = stdout_json(&output);
    for inputs in [
        "block_evaluation_101_points",
        "block_evaluation_101_points_first_visit",
        "block_evaluation_101_points_along_a_path",
    ] {
        let seconds = json[inputs]["centroid-km"]["median_s"].as_f64();
        assert!(seconds.is_some_and(|s| s > 0.0), "{inputs}: {json}");
    }
    let pipeline = &json["pipeline"];
    for key in [
        "lockstep_ticks_per_s",
        "pipeline_vs_raw_ring",
        "pipeline_vs_inproc_episode",
    ] {
        let v = pipeline[key].as_f64().unwrap_or(f64::NAN);
        assert!(v.is_finite() && v > 0.0, "{key}: {pipeline}");
    }
    assert!(
        pipeline["raw_ring_6_hops"]["cycles_per_s"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    // CI installs PyIT2FLS, so the peer library is timed on the same block.
    let peer = &json["pyit2fls_0_9_block_km"];
    assert!(
        peer["times_centroid_km"].as_f64().is_some_and(|r| r > 1.0),
        "{peer}"
    );
}

/// Runs `sim` or `run` on `config` into `out` without figures; panics with stderr on failure.
pub fn episode_into(command: &str, config: &str, out: &std::path::Path) {
    let output = it2track(&[
        command,
        "--config",
        config,
        "--no-plots",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
}

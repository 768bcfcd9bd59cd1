//! The metric: the MSEs average the poses after control (k = 1..N), and a spinning robot is
//! diverged; the earlier forms stay as options. (The wrapped heading error's short turn is
//! tested at the controller, in services/src/model/controller.rs.)

use crate::cli::{scratch_dir, sim_json};
use serde_json::Value;
use std::path::Path;

/// A straight reference along x at 0.1 m/s from the origin, `steps` ticks, from `pose`.
fn line_scenario(dir: &Path, name: &str, steps: u64, pose: [f64; 3], extra: &str) -> String {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "[scenario]\nname = \"{name}\"\nsteps = {steps}\ninitial_pose = {pose:?}\n{extra}\n\
             [trajectory]\nkind = \"line\"\nstart = [0.0, 0.0]\nheading = 0.0\nspeed = 0.1\n"
        ),
    )
    .unwrap();
    path.display().to_string()
}

fn rows(dir: &Path, config: &str) -> Vec<Vec<f64>> {
    let out = dir.join(format!("sim-{}", config.replace('/', "-")));
    let csv = std::fs::read_to_string(out.join("ticks.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<String> = lines.next().unwrap().split(',').map(String::from).collect();
    let wanted = ["tick", "x", "y", "theta", "ref_x", "ref_y", "ref_theta"];
    let at: Vec<usize> = wanted
        .iter()
        .map(|w| {
            header
                .iter()
                .position(|h| h == w)
                .unwrap_or_else(|| panic!("{w}"))
        })
        .collect();
    lines
        .map(|l| {
            let f: Vec<&str> = l.split(',').collect();
            at.iter().map(|i| f[*i].parse().unwrap()).collect()
        })
        .collect()
}

/// Robot-frame squared errors (x, y, theta) of a pose against a reference.
fn squared_errors(pose: [f64; 3], reference: [f64; 3]) -> [f64; 3] {
    let (dx, dy) = (reference[0] - pose[0], reference[1] - pose[1]);
    let (s, c) = pose[2].sin_cos();
    let ex = c * dx + s * dy;
    let ey = -s * dx + c * dy;
    let et = reference[2] - pose[2];
    [ex * ex, ey * ey, et * et]
}

#[test]
fn the_mse_averages_the_poses_after_control_computed_by_hand() {
    let dir = scratch_dir("metric-window");
    let config = line_scenario(&dir, "three", 3, [0.0, 0.05, 0.1], "");
    let json = sim_json(&dir, &config, None);
    let logged = rows(&dir, &config);
    assert_eq!(logged.len(), 3, "ticks 0, 1 and 2 are logged");
    let pose = &json["final_pose"];
    let last = [
        pose["x"].as_f64().unwrap(),
        pose["y"].as_f64().unwrap(),
        pose["theta"].as_f64().unwrap(),
    ];
    // The reference at t = 3T of the line, its heading the chord's (0).
    let samples = [
        squared_errors(
            [logged[1][1], logged[1][2], logged[1][3]],
            [logged[1][4], logged[1][5], logged[1][6]],
        ),
        squared_errors(
            [logged[2][1], logged[2][2], logged[2][3]],
            [logged[2][4], logged[2][5], logged[2][6]],
        ),
        squared_errors(last, [0.1 * 0.3, 0.0, 0.0]),
    ];
    let mse = &json["mse"];
    for (axis, name) in ["x", "y", "theta"].iter().enumerate() {
        let by_hand = samples.iter().map(|s| s[axis]).sum::<f64>() / 3.0;
        let reported = mse[name].as_f64().unwrap();
        assert!(
            (by_hand - reported).abs() <= 1e-15 + 1e-12 * reported,
            "{name}: {by_hand} vs {reported}"
        );
    }
    assert_eq!(json["steps"], 3);
    // The earlier window: k = 0..N-1, from the untouched start.
    let config = line_scenario(
        &dir,
        "three-from-start",
        3,
        [0.0, 0.05, 0.1],
        "metric_window = \"from-start\"",
    );
    let json = sim_json(&dir, &config, None);
    let logged = rows(&dir, &config);
    let by_hand: f64 = logged
        .iter()
        .map(|r| squared_errors([r[1], r[2], r[3]], [r[4], r[5], r[6]])[2])
        .sum::<f64>()
        / 3.0;
    let reported = json["mse"]["theta"].as_f64().unwrap();
    assert!(
        (by_hand - reported).abs() <= 1e-12 * reported,
        "{by_hand} vs {reported}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

fn final_heading(json: &Value) -> f64 {
    json["final_pose"]["theta"].as_f64().unwrap()
}

#[test]
fn a_spinning_robot_is_diverged() {
    let dir = scratch_dir("metric-spin");
    // tuned-star on the robust infinity start, with the unwrapped error: the robot turned the
    // long way and spins (to thousands of radians) while its position stays near the path.
    let text = include_str!("../../configs/paper/infinity-robust.toml").replace(
        "[scenario]\n",
        "[scenario]\nheading_error = \"unwrapped\"\n",
    );
    let config = dir.join("spin.toml");
    std::fs::write(&config, &text).unwrap();
    let config = config.display().to_string();
    let spin = sim_json(&dir, &config, Some("tuned-star"));
    assert_eq!(spin["diverged"], true, "{spin}");
    // With the spin limit out of reach the run ends at its final tick, far off in heading.
    let text = text.replace(
        "[scenario]\n",
        "[scenario]\nheading_divergence_limit = 1e9\n",
    );
    std::fs::write(dir.join("spin.toml"), &text).unwrap();
    let unlimited = sim_json(&dir, &config, Some("tuned-star"));
    assert_eq!(unlimited["diverged"], false);
    assert!(final_heading(&unlimited).abs() > 100.0, "{unlimited}");
    std::fs::remove_dir_all(dir).unwrap();
}

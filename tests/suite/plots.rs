//! Figures: every file exists, is a valid SVG or PNG of sensible size, and bad input is
//! named.

use crate::cli::{it2track, scratch_dir, stdout_json};
use std::path::Path;

const PNG_SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Checks `<dir>/<name>.svg` and `.png`: SVG text with plotted paths, a PNG of the
/// expected width whose pixels are not all one colour.
pub fn assert_figure(dir: &Path, name: &str) {
    let svg = std::fs::read_to_string(dir.join(format!("{name}.svg")))
        .unwrap_or_else(|e| panic!("{name}.svg: {e}"));
    assert!(
        svg.contains("<svg") && svg.trim_end().ends_with("</svg>"),
        "{name}.svg"
    );
    assert!(
        svg.matches("<polyline").count() + svg.matches("<polygon").count() >= 2,
        "{name}.svg has no curves"
    );
    assert!(svg.contains("<text"), "{name}.svg has no labels");
    let png = std::fs::read(dir.join(format!("{name}.png"))).unwrap();
    assert_eq!(png[..8], PNG_SIGNATURE, "{name}.png");
    let width = u32::from_be_bytes(png[16..20].try_into().unwrap());
    let height = u32::from_be_bytes(png[20..24].try_into().unwrap());
    assert_eq!(width, 1000, "{name}.png");
    assert!((700..=1440).contains(&height), "{name}.png height {height}");
    assert!(png.len() > 20_000, "{name}.png is only {} bytes", png.len());
}

#[test]
fn sim_writes_the_paper_figures() {
    let dir = scratch_dir("plots-sim");
    let out = it2track(&[
        "sim",
        "--config",
        "paper/star-robust",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("figures:"));
    let plots = dir.join("plots");
    for name in ["path", "states", "wheels", "errors", "mse"] {
        assert_figure(&plots, name);
    }
    let svg = std::fs::read_to_string(plots.join("states.svg")).unwrap();
    for label in ["time (s)", "x (m)", "theta (rad)", "star-robust"] {
        assert!(svg.contains(label), "states.svg lacks {label:?}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn plot_draws_a_block_and_a_tuner_history() {
    let dir = scratch_dir("plots-fis");
    let out = it2track(&["plot", "--fis", "--out", dir.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_figure(&dir, "fis-footprint");
    assert_figure(&dir, "fis-surface");
    let tune = dir.join("tune");
    std::fs::create_dir_all(&tune).unwrap();
    std::fs::write(
        tune.join("history.csv"),
        "generation,evaluations,best,mean,elapsed_s\n1,20,1e-2,5e-1,0.1\n2,40,5e-3,1e-1,0.2\n3,60,4e-3,2e-2,0.3\n",
    )
    .unwrap();
    let out = it2track(&["plot", tune.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_figure(&tune.join("plots"), "convergence");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn plot_names_what_it_cannot_read() {
    let dir = scratch_dir("plots-bad");
    let out = it2track(&["plot", dir.to_str().unwrap()]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("nothing to plot"));
    std::fs::write(dir.join("ticks.csv"), "tick,time\n0,0.0\n").unwrap();
    let out = it2track(&["plot", dir.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("ticks.csv: no column \"ref_x\""),
        "{stderr}"
    );
    let sim = dir.join("sim");
    assert!(
        it2track(&["sim", "--no-plots", "--out", sim.to_str().unwrap()])
            .status
            .success()
    );
    let csv = std::fs::read_to_string(sim.join("ticks.csv")).unwrap();
    let mut lines: Vec<String> = csv.lines().map(str::to_string).collect();
    lines[2] = lines[2].replacen(",", ",zero,", 1);
    std::fs::write(sim.join("ticks.csv"), lines.join("\n")).unwrap();
    let out = it2track(&["plot", sim.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("ticks.csv: row 3"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_monte_carlo_study_compares_gain_sets_on_the_same_draws() {
    let dir = scratch_dir("monte-carlo");
    let report = stdout_json(&it2track(&[
        "study",
        "monte-carlo",
        "--config",
        "paper/star-robust",
        "--gains",
        "table2",
        "--gains",
        "kanayama-star",
        "--runs",
        "12",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let sets = report["sets"].as_array().unwrap();
    assert_eq!(sets.len(), 2);
    for s in sets {
        let m = &s["mse_path"];
        assert!(m["p5"].as_f64().unwrap() <= m["p50"].as_f64().unwrap());
        assert!(m["p50"].as_f64().unwrap() <= m["max"].as_f64().unwrap());
    }
    let csv = std::fs::read_to_string(dir.join("monte-carlo.csv")).unwrap();
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    assert_eq!(rows.len(), 24);
    // Both gain sets start from the same 12 poses.
    for i in 0..12 {
        assert_eq!(rows[i][2..5], rows[i + 12][2..5]);
    }
    assert!(
        rows[..12].iter().any(|r| r[2..5] != rows[0][2..5]),
        "the starts vary"
    );
    assert_figure(&dir.join("plots"), "monte-carlo");
    let bad = it2track(&[
        "study",
        "monte-carlo",
        "--gains",
        "no-such-gains",
        "--runs",
        "2",
    ]);
    assert!(String::from_utf8_lossy(&bad.stderr)
        .contains("no-such-gains: --gains: no such file, and no embedded gain set of that name"));
    std::fs::remove_dir_all(dir).unwrap();
}

//! The HTML report and the studies: every figure valid, the page's numbers equal to the
//! runs' JSON, and the page rendered by headless Chromium.

use crate::cli::{it2track, scratch_dir, sim_json, stdout_json};
use crate::plots::assert_figure;
use serde_json::Value;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Debian's Chromium; `.ci/run` installs it.
const CHROMIUM: &str = "/usr/bin/chromium";

const PAPER_CONFIGS: [&str; 5] = [
    "paper/star",
    "paper/star-robust",
    "paper/infinity",
    "paper/infinity-aligned",
    "paper/infinity-robust",
];

/// Every `data-key="K" data-value="V"` pair of the page.
fn data_values(html: &str) -> BTreeMap<String, f64> {
    let mut values = BTreeMap::new();
    for chunk in html.split("data-key=\"").skip(1) {
        let (key, rest) = chunk.split_once('"').expect("closed key");
        let value = rest
            .strip_prefix(" data-value=\"")
            .and_then(|r| r.split_once('"'))
            .map(|(v, _)| v.parse::<f64>().expect("a number"))
            .unwrap_or_else(|| panic!("{key} has no data-value"));
        assert!(
            values.insert(key.to_string(), value).is_none(),
            "{key} twice"
        );
    }
    values
}

/// The rendered page's `data-figures-rendered` mark, set once every image has decoded.
fn figures_rendered_in_chromium(page: &Path, profile: &Path) -> String {
    assert!(
        Path::new(CHROMIUM).exists(),
        "{CHROMIUM} is missing: install Debian's chromium package (.ci/run does)"
    );
    let out = Command::new(CHROMIUM)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-quic",
            "--no-first-run",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--virtual-time-budget=20000",
            "--dump-dom",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .arg(format!("file://{}", page.display()))
        .output()
        .expect("chromium runs");
    let dom = String::from_utf8_lossy(&out.stdout);
    dom.split("data-figures-rendered=\"")
        .nth(1)
        .and_then(|r| r.split('"').next())
        .unwrap_or_else(|| {
            panic!(
                "the page never finished loading in chromium: {}",
                String::from_utf8_lossy(&out.stderr)
            )
        })
        .to_string()
}

#[test]
fn the_report_equals_the_runs_and_renders_in_chromium() {
    let dir = scratch_dir("report");
    let out = dir.join("report");
    let report = it2track(&[
        "report",
        "--out",
        out.to_str().unwrap(),
        "--study-runs",
        "6",
    ]);
    assert!(
        report.status.success(),
        "{}",
        String::from_utf8_lossy(&report.stderr)
    );
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let data: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("report.json")).unwrap()).unwrap();
    let values = data_values(&html);

    for (i, config) in PAPER_CONFIGS.iter().enumerate() {
        let mut run = sim_json(&dir, config, None);
        // The per-service counts are the run's, not the report's.
        assert!(run.as_object_mut().unwrap().remove("services").is_some());
        assert_eq!(data["experiments"][i]["run"], run, "{config}");
        let name = run["scenario"].as_str().unwrap();
        for axis in ["x", "y", "theta", "path"] {
            let expected = run["mse"][axis].as_f64().unwrap();
            assert_eq!(
                values[&format!("{name}:mse.{axis}")],
                expected,
                "{name} {axis}"
            );
            assert_eq!(values[&format!("{name}/table2:mse.{axis}")], expected);
        }
        let plots = out
            .join("runs")
            .join(config.replace('/', "-"))
            .join("plots");
        for figure in ["path", "states", "wheels", "errors", "mse"] {
            assert_figure(&plots, figure);
        }
    }
    let kanayama = sim_json(&dir, "paper/star-robust", Some("kanayama-star"));
    assert_eq!(
        values["star-robust/kanayama-star:mse.path"],
        kanayama["mse"]["path"].as_f64().unwrap()
    );
    // Table II and the tuned sets on each experiment, four MSEs each, plus the paper tables.
    assert_eq!(values.len(), 4 * (4 + 4 + 3 + 3 + 3) + 4 * 5);
    assert_figure(&out.join("fis"), "fis-footprint");
    assert_figure(&out.join("fis"), "fis-surface");
    assert_figure(&out.join("studies/monte-carlo/plots"), "monte-carlo");
    assert_figure(&out.join("studies/it2-vs-type1/plots"), "it2-vs-type1");
    for section in [
        "Table IV",
        "IT2 against type-1",
        "Monte Carlo robustness",
        "Type reducers",
    ] {
        assert!(html.contains(section), "the page lacks {section:?}");
    }
    assert!(data["machine"]["logical_cores"].as_u64().unwrap() >= 1);

    let images = html.matches("<img ").count();
    assert_eq!(images, 5 * 5 + 2 + 2, "figures embedded");
    assert_eq!(
        figures_rendered_in_chromium(&out.join("report.html"), &dir.join("chromium")),
        format!("{images}/{images}")
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_it2_against_type1_study_is_seeded_and_sweeps_every_condition() {
    let dir = scratch_dir("study-type1");
    let run = |seed: &str, name: &str| {
        let out = dir.join(name);
        let json = stdout_json(&it2track(&[
            "study",
            "it2-vs-type1",
            "--runs",
            "3",
            "--seed",
            seed,
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]));
        let csv = std::fs::read_to_string(out.join("it2-vs-type1.csv")).unwrap();
        (json, csv)
    };
    let (json, csv) = run("1", "a");
    let conditions = json["conditions"].as_array().unwrap();
    assert_eq!(conditions.len(), 13);
    for c in conditions {
        let medians = c["median_mse_path"].as_array().unwrap();
        assert_eq!(medians.len(), 4);
        assert!(medians.iter().all(|m| m.as_f64().unwrap() > 0.0));
        assert!(c["it2_tuned_better"].as_u64().unwrap() <= 3);
    }
    assert_eq!(csv.lines().count(), 1 + 13 * 4 * 3);
    // With the estimator, 1 cm of pose noise harms the tuned sets less (about 5x over 200
    // draws).
    let median = |label: &str, contender: usize| {
        let c = conditions.iter().find(|c| c["condition"] == label).unwrap();
        c["median_mse_path"][contender].as_f64().unwrap()
    };
    for contender in 0..2 {
        assert!(
            median("pose noise std 0.01, estimator", contender)
                < median("pose noise std 0.01", contender),
            "contender {contender}"
        );
    }
    assert_eq!(run("1", "b").1, csv, "the same seed gives the same draws");
    assert_ne!(run("2", "c").1, csv, "another seed gives other draws");
    assert_figure(&dir.join("a/plots"), "it2-vs-type1");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_reducer_study_finds_the_iterative_reducers_exact() {
    let dir = scratch_dir("study-reducers");
    let json = stdout_json(&it2track(&[
        "study",
        "reducers",
        "--inputs",
        "300",
        "--repeats",
        "3",
        "--json",
        "--out",
        dir.to_str().unwrap(),
    ]));
    let reducers = json["reducers"].as_array().unwrap();
    assert_eq!(reducers.len(), 6);
    let by_name = |name: &str| {
        reducers
            .iter()
            .find(|r| r["reducer"] == name)
            .unwrap_or_else(|| panic!("{name} missing"))
    };
    let km = by_name("centroid-km");
    for name in ["centroid-km", "centroid-ekm", "centroid-eiasc"] {
        let r = by_name(name);
        for key in ["crisp", "c_l", "c_r"] {
            assert!(
                r["max_error"][key].as_f64().unwrap() <= 1e-15,
                "{name} {key}"
            );
        }
        assert_eq!(r["mse_path"], km["mse_path"], "{name} closes the same loop");
    }
    for name in ["centroid-nie-tan", "centroid-wu-mendel", "centre-of-sets"] {
        assert!(by_name(name)["max_error"]["crisp"].as_f64().unwrap() > 1e-6);
    }
    assert!(reducers
        .iter()
        .all(|r| r["block_s"].as_f64().unwrap() > 0.0 && r["episode_s"].as_f64().unwrap() > 0.0));
    std::fs::remove_dir_all(dir).unwrap();
}

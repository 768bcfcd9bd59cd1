//! Fault-injection campaigns end to end: expectations that hold pass, one that cannot fails
//! naming itself and its measured value in the table, the JSON and the JUnit file; sweeps
//! expand with seeded ticks; `--jobs 2` gives what `--jobs 1` gives; bad files are refused
//! before anything runs; the example campaigns pass.

use crate::cli::{it2track, scratch_dir};
use serde_json::Value;
use std::path::Path;

const PASSING: &str = r#"
[campaign]
name = "small"
scenario = "paper/star"
steps = 120
tick_deadline_ms = 400

[[case]]
name = "kill-controller"
faults = [{ service = "controller", action = "kill", tick = 60 }]
expect = ["completed = true", "restarts.controller = 1", "mse_path = baseline", "leftovers = 0"]

[[case]]
name = "commands-stop"
data_faults = [{ signal = "wheels", kind = "drop", from_tick = 40, ticks = 8 }]
expect = ["lost_ticks = 8", "missing.plant = 8", "plant.stopped_within_ticks <= 3"]

[[sweep]]
name = "kill"
services = ["plant", "logger"]
random_ticks = 2
seed = 3
expect = ["completed = true", "restarts = 1", "mse_path <= 1.0 * baseline"]
"#;

fn campaign(dir: &Path, text: &str, extra: &[&str]) -> (std::process::Output, Value, String) {
    let file = dir.join("campaign.toml");
    std::fs::write(&file, text).unwrap();
    let out = dir.join("out");
    let junit = dir.join("junit.xml");
    let mut args = vec![
        "campaign",
        file.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--junit",
        junit.to_str().unwrap(),
    ];
    args.extend(extra);
    let output = it2track(&args);
    let summary = std::fs::read_to_string(out.join("campaign.json"))
        .unwrap_or_else(|_| panic!("{}", String::from_utf8_lossy(&output.stderr)));
    let junit = std::fs::read_to_string(junit).unwrap();
    (output, serde_json::from_str(&summary).unwrap(), junit)
}

/// The JUnit file parsed back: (case name, failure message) per testcase.
fn junit_cases(xml: &str) -> Vec<(String, Option<String>)> {
    let doc = roxmltree::Document::parse(xml).expect("well-formed XML");
    let suites = doc.root_element();
    assert_eq!(suites.tag_name().name(), "testsuites");
    suites
        .descendants()
        .filter(|n| n.has_tag_name("testcase"))
        .map(|case| {
            let failure = case
                .children()
                .find(|c| c.has_tag_name("failure"))
                .map(|f| f.attribute("message").unwrap_or("").to_string());
            (case.attribute("name").unwrap().to_string(), failure)
        })
        .collect()
}

#[test]
fn a_campaign_whose_expectations_hold_passes() {
    let dir = scratch_dir("campaign-pass");
    let (output, summary, junit) = campaign(&dir, PASSING, &[]);
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    assert_eq!(summary["passed"], 6);
    assert_eq!(summary["failed"], 0);
    let names: Vec<&str> = summary["cases"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["name"].as_str().unwrap())
        .collect();
    assert_eq!(names[..2], ["kill-controller", "commands-stop"]);
    // The sweep: each service at two ticks drawn from the seed, the same on every load.
    assert_eq!(names.len(), 2 + 4, "{names:?}");
    assert!(
        names[2].starts_with("kill/kill-plant-at-") && names[5].starts_with("kill/kill-logger-at-")
    );
    let stopped = &summary["cases"][1]["metrics"]["plant.stopped_within_ticks"];
    assert_eq!(stopped, 3.0, "the watchdog's three periods");
    assert!(stdout.contains("6 of 6 cases passed"), "{stdout}");
    let cases = junit_cases(&junit);
    assert_eq!(cases.len(), 6);
    assert!(cases.iter().all(|(_, failure)| failure.is_none()));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_expectation_that_cannot_hold_fails_naming_its_value() {
    let dir = scratch_dir("campaign-fail");
    let text = PASSING.replace("\"restarts.controller = 1\"", "\"restarts.controller = 5\"");
    let (output, summary, junit) = campaign(&dir, &text, &["--jobs", "2"]);
    assert!(!output.status.success());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("1 of 6 cases of campaign small failed"),
        "{stderr}"
    );
    let stdout = String::from_utf8_lossy(&output.stdout);
    let row = stdout
        .lines()
        .find(|l| l.contains("restarts.controller = 5"))
        .unwrap_or_else(|| panic!("{stdout}"));
    assert!(row.contains("<- fails"), "{row}");
    assert!(
        stdout
            .lines()
            .any(|l| l.starts_with("kill-controller") && l.contains("FAIL")),
        "{stdout}"
    );
    let case = &summary["cases"][0];
    assert_eq!(case["passed"], false);
    let failed: Vec<&Value> = case["expectations"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["passed"] == false)
        .collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0]["expect"], "restarts.controller = 5");
    assert_eq!(failed[0]["measured"], 1.0);
    assert_eq!(failed[0]["bound"], 5.0);
    let cases = junit_cases(&junit);
    assert_eq!(
        cases[0],
        (
            "kill-controller".to_string(),
            Some("restarts.controller = 5: measured 1, bound 5".to_string())
        )
    );
    assert!(cases[1..].iter().all(|(_, f)| f.is_none()));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn two_jobs_give_what_one_job_gives() {
    let timing = ["detect_s", "recover_s"];
    let metrics = |jobs: &str| {
        let dir = scratch_dir(&format!("campaign-jobs-{jobs}"));
        let (output, summary, _) = campaign(&dir, PASSING, &["--jobs", jobs, "--json"]);
        let failed: Vec<&Value> = summary["cases"]
            .as_array()
            .unwrap()
            .iter()
            .filter(|c| c["passed"] == false)
            .collect();
        assert!(output.status.success(), "--jobs {jobs}: {failed:#?}");
        let stdout: Value = serde_json::from_slice(&output.stdout).unwrap();
        assert_eq!(stdout["cases"], summary["cases"]);
        let cases: Vec<(Value, Value)> = summary["cases"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| {
                let mut m = c["metrics"].clone();
                for key in timing {
                    m.as_object_mut().unwrap().remove(key);
                }
                (c["name"].clone(), m)
            })
            .collect();
        std::fs::remove_dir_all(dir).unwrap();
        cases
    };
    assert_eq!(metrics("1"), metrics("2"));
}

#[test]
fn a_bad_campaign_is_refused_before_anything_runs() {
    let dir = scratch_dir("campaign-bad");
    for (body, message) in [
        (
            PASSING.replace("tick = 60", "tick = 500"),
            "campaign.toml: case[0].faults[0].tick: must be a whole number from 1 to 120 (got 500)",
        ),
        (
            PASSING.replace("\"lost_ticks = 8\"", "\"lost = 8\""),
            "campaign.toml: case[1].expect[0]: \"lost = 8\": unknown metric \"lost\"",
        ),
        (
            PASSING.replace("random_ticks = 2", "random_ticks = 0"),
            "campaign.toml: sweep[0].random_ticks: must be a whole number from 1 to 10,000 (got 0)",
        ),
        (
            PASSING.replace("scenario = \"paper/star\"", "scenario = \"nosuch\""),
            "campaign.toml: campaign.scenario: no file",
        ),
    ] {
        let file = dir.join("campaign.toml");
        std::fs::write(&file, body).unwrap();
        let out = dir.join("out");
        let output = it2track(&[
            "campaign",
            file.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success());
        assert!(stderr.contains(message), "{stderr}");
        assert!(!out.exists(), "nothing runs");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Runs the example campaign `name` with `jobs` at once; panics with its output on failure.
fn example_campaign_passes(name: &str, jobs: &str) {
    let dir = scratch_dir(&format!("campaign-{}", name.replace('/', "-")));
    let output = it2track(&[
        "campaign",
        name,
        "--jobs",
        jobs,
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{name}:\n{}\n{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_example_lockstep_campaign_passes() {
    example_campaign_passes("campaigns/star-lockstep", "2");
}

#[test]
fn the_example_data_fault_campaign_passes() {
    example_campaign_passes("campaigns/star-data-faults", "2");
}

#[test]
fn the_example_paced_campaign_passes() {
    example_campaign_passes("campaigns/star-paced", "1");
}

//! `it2track campaign`: runs a fault-injection campaign's baseline and cases, each a real
//! `it2track run` in its own processes and shared memory, checks every expectation, and
//! reports in a table, JSON and JUnit XML. Exits non-zero unless every case passes.

use crate::supervisor::child_run::{run_scenario, Outcome};
use anyhow::{bail, Context, Result};
use it2track_services::campaign::expect::{Checked, Metrics, Value};
use it2track_services::campaign::{case_dir, Campaign, Clock};
use serde_json::json;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::{Duration, Instant};

#[derive(clap::Args)]
pub struct CampaignArgs {
    /// Campaign file, or the name of an embedded one (campaigns/star-lockstep,
    /// campaigns/star-paced, campaigns/star-data-faults).
    pub campaign: String,
    /// Print one JSON object instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write a JUnit XML report here (one testcase per case).
    #[arg(long)]
    pub junit: Option<PathBuf>,
    /// Cases run at once.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..=64))]
    pub jobs: u16,
    /// Output directory (default runs/campaign-<name>-<pid>): a run directory per case and
    /// campaign.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

struct CaseReport {
    name: String,
    outcome: Outcome,
    metrics: Metrics,
    checked: Vec<Checked>,
}

impl CaseReport {
    fn passed(&self) -> bool {
        self.checked.iter().all(|c| c.passed)
    }
}

/// Runs case `i` of `campaign` into its directory under `out` and checks its expectations.
fn case_report(
    campaign: &Campaign,
    i: usize,
    out: &Path,
    baseline_metrics: &Metrics,
) -> Result<CaseReport> {
    let case = &campaign.cases[i];
    let outcome = run_case(campaign, &case.scenario, &case_dir(out, i + 1, &case.name))?;
    let metrics = metrics(&outcome);
    let checked = case
        .expectations
        .iter()
        .map(|e| e.check(&metrics, Some(baseline_metrics)))
        .collect();
    let report = CaseReport {
        name: case.name.clone(),
        outcome,
        metrics,
        checked,
    };
    eprintln!(
        "case {}/{} {}: {} ({:.1} s)",
        i + 1,
        campaign.cases.len(),
        report.name,
        if report.passed() { "pass" } else { "FAIL" },
        report.outcome.duration.as_secs_f64()
    );
    Ok(report)
}

pub fn run(args: &CampaignArgs) -> Result<()> {
    let campaign = Campaign::load(&args.campaign)?;
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("campaign-{}-{}", campaign.name, std::process::id()))
    });
    std::fs::create_dir_all(&out).with_context(|| format!("cannot create {}", out.display()))?;
    let started = Instant::now();
    let total = campaign.cases.len();
    eprintln!(
        "campaign {}: {total} cases, {} clock, baseline first",
        campaign.name,
        clock_name(campaign.clock)
    );
    let baseline = run_case(&campaign, &campaign.baseline, &out.join("baseline"))?;
    let baseline_metrics = metrics(&baseline);
    if campaign.uses_baseline() && baseline.json.is_none() {
        eprintln!(
            "the baseline did not complete ({}): expectations against it fail",
            baseline.error.as_deref().unwrap_or("no result")
        );
    }
    let next = AtomicUsize::new(0);
    let reports: Mutex<Vec<Option<CaseReport>>> = Mutex::new((0..total).map(|_| None).collect());
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..args.jobs.min(total as u16).max(1) {
            scope.spawn(|| loop {
                let i = next.fetch_add(1, Ordering::Relaxed);
                if i >= total || failure.lock().is_ok_and(|f| f.is_some()) {
                    return;
                }
                match case_report(&campaign, i, &out, &baseline_metrics) {
                    Ok(report) => {
                        if let Ok(mut r) = reports.lock() {
                            r[i] = Some(report);
                        }
                    }
                    Err(e) => {
                        if let Ok(mut f) = failure.lock() {
                            *f = Some(e);
                        }
                    }
                }
            });
        }
    });
    if let Some(e) = failure.into_inner().ok().flatten() {
        return Err(e);
    }
    let reports: Vec<CaseReport> = reports
        .into_inner()
        .map_err(|_| anyhow::anyhow!("a case runner panicked"))?
        .into_iter()
        .flatten()
        .collect();
    let elapsed = started.elapsed();
    let failed = reports.iter().filter(|r| !r.passed()).count();
    let summary = json_report(&campaign, &baseline, &baseline_metrics, &reports, elapsed);
    let summary_file = out.join("campaign.json");
    std::fs::write(&summary_file, serde_json::to_string_pretty(&summary)?)
        .with_context(|| format!("cannot write {}", summary_file.display()))?;
    if let Some(path) = &args.junit {
        write_junit(path, &campaign, &reports, elapsed)?;
    }
    if args.json {
        println!("{summary}");
    } else {
        print!("{}", table(&campaign, &baseline_metrics, &reports));
        println!(
            "{} of {total} cases passed in {:.1} s; {}",
            total - failed,
            elapsed.as_secs_f64(),
            summary_file.display()
        );
    }
    if failed > 0 {
        bail!(
            "{failed} of {total} cases of campaign {} failed",
            campaign.name
        );
    }
    Ok(())
}

fn clock_name(clock: Clock) -> &'static str {
    match clock {
        Clock::Lockstep => "lockstep",
        Clock::Paced => "paced",
    }
}

/// The `it2track run` options of a campaign's cases: its gains and clock.
fn run_options(campaign: &Campaign) -> Vec<String> {
    let mut options = Vec::new();
    if let Some(gains) = &campaign.gains {
        options.extend(["--gains".to_string(), gains.clone()]);
    }
    match (campaign.clock, campaign.tick_ms) {
        (Clock::Lockstep, _) => {}
        (Clock::Paced, Some(ms)) => options.extend(["--tick-ms".to_string(), ms.to_string()]),
        (Clock::Paced, None) => options.push("--realtime".to_string()),
    }
    options
}

fn run_case(campaign: &Campaign, scenario: &str, dir: &Path) -> Result<Outcome> {
    run_scenario(
        scenario,
        dir,
        &run_options(campaign),
        Duration::from_secs(campaign.case_timeout_s),
    )
}

/// The metrics of one run, from its JSON, its `gaps.csv` and what it left.
fn metrics(outcome: &Outcome) -> Metrics {
    let mut m = Metrics::new();
    let number = |v: &serde_json::Value| v.as_f64().map(Value::Number);
    m.insert(
        "exit_code".into(),
        Value::Number(outcome.exit_code.map_or(-1.0, f64::from)),
    );
    m.insert(
        "leftovers".into(),
        Value::Number(outcome.leftovers.len() as f64),
    );
    let Some(json) = &outcome.json else {
        m.insert("completed".into(), Value::Flag(false));
        return m;
    };
    m.insert(
        "completed".into(),
        Value::Flag(json["completed"].as_bool().unwrap_or(false)),
    );
    if let Some(d) = json["diverged"].as_bool() {
        m.insert("diverged".into(), Value::Flag(d));
    }
    for (name, value) in [
        ("steps", &json["steps"]),
        ("lost_ticks", &json["lost_ticks"]),
        ("mse_path", &json["mse"]["path"]),
        ("mse_x", &json["mse"]["x"]),
        ("mse_y", &json["mse"]["y"]),
        ("mse_theta", &json["mse"]["theta"]),
        ("max_position_error", &json["max_error"]["position"]),
    ] {
        if let Some(v) = number(value) {
            m.insert(name.into(), v);
        }
    }
    let overruns = json["clock"]["timing"]["overruns"].as_f64().unwrap_or(0.0);
    m.insert("overruns".into(), Value::Number(overruns));
    let supervision = &json["supervision"];
    let faults = supervision["faults"]
        .as_array()
        .cloned()
        .unwrap_or_default();
    m.insert("faults".into(), Value::Number(faults.len() as f64));
    for (metric, key) in [
        ("detect_s", "detect_s"),
        ("recover_s", "recover_s"),
        ("fault_ticks_lost", "ticks_lost"),
    ] {
        let most = faults
            .iter()
            .filter_map(|f| f[key].as_f64())
            .fold(None, |a: Option<f64>, v| Some(a.map_or(v, |a| a.max(v))));
        if let Some(v) = most {
            m.insert(metric.into(), Value::Number(v));
        }
    }
    let mut restarts = 0.0;
    for s in supervision["services"].as_array().into_iter().flatten() {
        let Some(name) = s["name"].as_str() else {
            continue;
        };
        for key in ["restarts", "rejected", "missing"] {
            if let Some(v) = s[key].as_f64() {
                m.insert(format!("{key}.{name}"), Value::Number(v));
            }
        }
        restarts += s["restarts"].as_f64().unwrap_or(0.0);
    }
    m.insert("restarts".into(), Value::Number(restarts));
    if let Some(j) = stopped_within_ticks(&outcome.run_dir.join("gaps.csv")) {
        m.insert("plant.stopped_within_ticks".into(), Value::Number(j as f64));
    }
    m
}

/// In the first run of consecutive lost ticks of `gaps.csv`, how many ticks pass before the
/// true pose stops changing for the rest of the run (at least two equal poses).
fn stopped_within_ticks(gaps: &Path) -> Option<usize> {
    let text = std::fs::read_to_string(gaps).ok()?;
    let mut poses: Vec<Option<String>> = Vec::new();
    let mut last_tick = None;
    for line in text.lines().skip(1) {
        let mut fields = line.splitn(3, ',');
        let tick: u64 = fields.next()?.parse().ok()?;
        if last_tick.is_some_and(|t: u64| t + 1 != tick) {
            break;
        }
        last_tick = Some(tick);
        let pose = fields.nth(1).filter(|p| !p.split(',').all(str::is_empty));
        poses.push(pose.map(str::to_string));
    }
    let last = poses.last()?.clone()?;
    let stopped = poses
        .iter()
        .rposition(|p| p.as_ref() != Some(&last))
        .map_or(0, |i| i + 1);
    (poses.len() - stopped >= 2).then_some(stopped)
}

fn json_report(
    campaign: &Campaign,
    baseline: &Outcome,
    baseline_metrics: &Metrics,
    reports: &[CaseReport],
    elapsed: Duration,
) -> serde_json::Value {
    let cases: Vec<serde_json::Value> = reports
        .iter()
        .map(|r| {
            json!({
                "name": r.name,
                "passed": r.passed(),
                "duration_s": r.outcome.duration.as_secs_f64(),
                "run_dir": r.outcome.run_dir.display().to_string(),
                "error": r.outcome.error,
                "leftovers": r.outcome.leftovers,
                "expectations": r.checked,
                "metrics": r.metrics,
            })
        })
        .collect();
    let failed = reports.iter().filter(|r| !r.passed()).count();
    json!({
        "campaign": campaign.name,
        "source": campaign.source,
        "scenario": campaign.scenario,
        "clock": clock_name(campaign.clock),
        "baseline": {
            "run_dir": baseline.run_dir.display().to_string(),
            "error": baseline.error,
            "metrics": baseline_metrics,
        },
        "cases": cases,
        "passed": reports.len() - failed,
        "failed": failed,
        "duration_s": elapsed.as_secs_f64(),
    })
}

fn table(campaign: &Campaign, baseline: &Metrics, reports: &[CaseReport]) -> String {
    let shown = |v: Option<Value>| v.map_or_else(|| "-".to_string(), |v| v.to_string());
    let mut rows = vec![[
        "case".to_string(),
        "result".into(),
        "expectation".into(),
        "measured".into(),
        "bound".into(),
    ]];
    for r in reports {
        let result = if r.passed() { "pass" } else { "FAIL" };
        if r.checked.is_empty() {
            rows.push([
                r.name.clone(),
                result.into(),
                "(none)".into(),
                "".into(),
                "".into(),
            ]);
        }
        for (k, c) in r.checked.iter().enumerate() {
            let (name, result) = if k == 0 {
                (r.name.clone(), result.to_string())
            } else {
                (String::new(), String::new())
            };
            let mark = if c.passed { "" } else { "  <- fails" };
            let note = c
                .note
                .as_ref()
                .map_or_else(String::new, |n| format!(" ({n})"));
            rows.push([
                name,
                result,
                c.expect.clone(),
                format!("{}{note}", shown(c.measured)),
                format!("{}{mark}", shown(c.bound)),
            ]);
        }
        if let Some(e) = &r.outcome.error {
            rows.push([
                String::new(),
                String::new(),
                format!("run: {e}"),
                String::new(),
                String::new(),
            ]);
        }
    }
    let widths: Vec<usize> = (0..5)
        .map(|c| rows.iter().map(|r| r[c].chars().count()).max().unwrap_or(0))
        .collect();
    let mut out = format!(
        "campaign {} ({}), {} clock; baseline mse_path {}\n",
        campaign.name,
        campaign.source,
        clock_name(campaign.clock),
        shown(baseline.get("mse_path").copied())
    );
    for row in rows {
        let line: Vec<String> = row
            .iter()
            .zip(&widths)
            .map(|(cell, w)| format!("{cell:<w$}"))
            .collect();
        out += line.join("  ").trim_end();
        out.push('\n');
    }
    out
}

fn write_junit(
    path: &Path,
    campaign: &Campaign,
    reports: &[CaseReport],
    elapsed: Duration,
) -> Result<()> {
    use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};
    let mut suite = TestSuite::new(campaign.name.as_str());
    for r in reports {
        let status = if r.passed() {
            TestCaseStatus::success()
        } else {
            let failed: Vec<String> = r
                .checked
                .iter()
                .filter(|c| !c.passed)
                .map(Checked::describe)
                .collect();
            let mut status = TestCaseStatus::non_success(NonSuccessKind::Failure);
            status.set_message(failed.join("; "));
            let mut description = failed.join("\n");
            if let Some(e) = &r.outcome.error {
                description += &format!("\nrun: {e}");
            }
            status.set_description(description);
            status
        };
        let mut case = TestCase::new(r.name.as_str(), status);
        case.set_classname(format!("it2track.campaign.{}", campaign.name));
        case.set_time(r.outcome.duration);
        case.set_assertions(r.checked.len());
        suite.add_test_case(case);
    }
    suite.set_time(elapsed);
    let mut report = Report::new("it2track campaign");
    report.set_time(elapsed);
    report.add_test_suite(suite);
    let xml = report
        .to_string()
        .context("cannot write the JUnit report")?;
    std::fs::write(path, xml).with_context(|| format!("cannot write {}", path.display()))
}

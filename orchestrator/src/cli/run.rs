//! `it2track run`: one scenario through the multi-process pipeline, and its report.

use crate::supervisor::faults::FaultRecord;
use crate::supervisor::services::Launch;
use crate::supervisor::Pipeline;
use anyhow::Result;
use it2track_services::config::resolved::resolved_json;
use it2track_services::config::scenario::Scenario;
use it2track_services::node::plan::Plan;
use it2track_types::messages::EpisodeReset;
use serde_json::json;
use std::path::{Path, PathBuf};
use std::time::Duration;

pub struct RunOptions {
    pub config: String,
    pub gains: Option<PathBuf>,
    pub json: bool,
    pub out: Option<PathBuf>,
    pub no_plots: bool,
    pub realtime: bool,
    pub tick_ms: Option<u64>,
}

/// A path argument made absolute for the children, or an embedded name as it is.
pub fn absolute_arg(path_or_name: &str) -> String {
    match Path::new(path_or_name).canonicalize() {
        Ok(p) => p.display().to_string(),
        Err(_) => path_or_name.to_string(),
    }
}

/// The run's services, each given the scenario (and gain set) by absolute path.
fn launch(options: &RunOptions, scenario: &Scenario) -> Launch {
    let config = absolute_arg(&options.config);
    let mut plan_args = vec!["--config".to_string(), config.clone()];
    if let Some(g) = &options.gains {
        plan_args.extend([
            "--gains".to_string(),
            absolute_arg(&g.display().to_string()),
        ]);
    }
    Launch {
        plan_args,
        config: Some(config),
        scenario_json: Some(resolved_json(scenario).to_string()),
        services: scenario.services.clone(),
        running: Plan::single(scenario.clone()).services(),
        source: scenario.source.clone(),
    }
}

pub fn run(options: RunOptions) -> Result<()> {
    let scenario = super::load_scenario(&options.config, options.gains.as_ref())?;
    let run_dir = options.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("{}-{}", scenario.name, std::process::id()))
    });
    let launch = launch(&options, &scenario);
    let failed = |error: anyhow::Error, run_dir: &Path, supervision: serde_json::Value| {
        // The run's JSON on every exit, a failed run's too.
        if options.json {
            println!(
                "{}",
                json!({"scenario": scenario.name, "completed": false,
                       "error": format!("{error:#}"),
                       "run_dir": run_dir.display().to_string(),
                       "supervision": supervision})
            );
        }
        error
    };
    let mut pipeline = Pipeline::start(
        &launch,
        &run_dir,
        Duration::from_secs(scenario.start_timeout_s),
    )
    .map_err(|e| failed(e, &run_dir, json!({"services": [], "faults": []})))?;
    pipeline.tick_deadline = Duration::from_millis(scenario.tick_deadline_ms);
    let period = options
        .tick_ms
        .map(|ms| ms as f64 / 1000.0)
        .unwrap_or(scenario.period);
    // Hardware keeps its own time: with an external or remote service the clock is always paced.
    let paced = options.realtime || options.tick_ms.is_some() || !launch.awaited().is_empty();
    let pacing = paced.then_some(period);
    let outcome = match pipeline.episode(
        EpisodeReset::default(),
        scenario.steps,
        pacing,
        &scenario.faults,
    ) {
        Ok(outcome) => outcome,
        Err(e) => {
            let supervision = json!({"services": pipeline.services(), "faults": pipeline.faults,
                                     "run_id": pipeline.run_id()});
            return Err(failed(e, &pipeline.run_dir, supervision));
        }
    };
    let run_dir = pipeline.run_dir.clone();
    let faults = pipeline.faults.clone();
    let run_id = pipeline.run_id();
    let services = pipeline.finish()?;
    let supervision = json!({"services": services, "faults": faults, "run_id": run_id});
    let Some((result, timing)) = outcome else {
        let failed = faults.last().map_or("a service", |f| f.service.as_str());
        if options.json {
            println!(
                "{}",
                json!({"scenario": scenario.name, "completed": false,
                                  "run_dir": run_dir.display().to_string(),
                                  "supervision": supervision})
            );
        } else {
            println!(
                "scenario {}: incomplete, {failed} failed for good and is not required",
                scenario.name
            );
            print!("{}", fault_lines(&faults));
        }
        return Ok(());
    };
    crate::output::mcap_log::write(&run_dir)?;
    let note = super::plot_note(&run_dir, &scenario.name, options.no_plots)?;
    if options.json {
        let mut value = crate::output::report::json(&scenario, &result);
        value["completed"] = json!(true);
        value["run_dir"] = json!(run_dir.display().to_string());
        value["clock"] = timing;
        value["supervision"] = supervision;
        println!("{value}");
    } else {
        print!("{}", crate::output::report::table(&scenario, &result));
        print!("{}", fault_lines(&faults));
        println!(
            "run directory: {} (ticks.csv, ticks.bin, ticks.mcap, result.json)",
            run_dir.display()
        );
        print!("{note}");
    }
    Ok(())
}

/// One line per fault the supervisor handled.
fn fault_lines(faults: &[FaultRecord]) -> String {
    faults
        .iter()
        .map(|f| {
            format!(
                "fault: {} {} at tick {}: {}{}\n",
                f.service,
                f.cause,
                f.tick,
                f.action,
                f.attempt_log.as_ref().map_or(String::new(), |l| format!(
                    " (interrupted attempt kept in {l})"
                ))
            )
        })
        .collect()
}

//! What scores a batch of candidates: the simulator on this host's cores, the live pipeline,
//! or tuning workers on other hosts.

use super::Backend;
use anyhow::{Context, Result};
use it2track_services::tune::objective::{Evaluation, Objective, Trial};
use it2track_types::messages::EpisodeReset;
use rayon::prelude::*;
use std::path::Path;

/// Scores batches of trials.
pub trait Evaluator {
    fn evaluate(&mut self, batch: &[Trial]) -> Result<Vec<Evaluation>>;

    /// A line for the progress bar, if there is more to say than the rate.
    fn status(&self) -> Option<String> {
        None
    }

    /// What the result file calls this evaluator.
    fn name(&self) -> &'static str;

    /// What the result file says of the hosts that evaluated, if there is more than a name.
    fn hosts(&self) -> serde_json::Value {
        serde_json::Value::Null
    }
}

/// This host's simulator or pipeline, as `backend` says.
pub fn local(
    backend: Backend,
    objective: &Objective,
    config_source: &str,
    pipeline_dir: &Path,
    threads: usize,
) -> Result<Box<dyn Evaluator>> {
    Ok(match backend {
        Backend::Pipeline => Box::new(ThroughPipeline {
            pipeline: crate::supervisor::Pipeline::start(
                &crate::supervisor::services::Launch::plan(vec![
                    "--tuning".to_string(),
                    crate::cli::run::absolute_arg(config_source),
                ])
                .running(objective.plan().services()),
                pipeline_dir,
                crate::supervisor::START_TIMEOUT,
            )?,
            objective: objective.clone(),
        }),
        Backend::Inproc => Box::new(Inproc {
            pool: rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .context("cannot start the worker threads")?,
            objective: objective.clone(),
        }),
    })
}

/// The in-process simulator on a pool of worker threads; order is preserved, so the
/// result is the same for any pool size.
struct Inproc {
    pool: rayon::ThreadPool,
    objective: Objective,
}

impl Evaluator for Inproc {
    fn evaluate(&mut self, batch: &[Trial]) -> Result<Vec<Evaluation>> {
        let objective = &self.objective;
        Ok(self.pool.install(|| {
            batch
                .par_iter()
                .map(|trial| objective.evaluate_trial(trial))
                .collect::<Result<Vec<_>, _>>()
        })?)
    }

    fn name(&self) -> &'static str {
        "inproc"
    }
}

/// The live pipeline: each candidate's episodes are resets of the running services.
struct ThroughPipeline {
    pipeline: crate::supervisor::Pipeline,
    objective: Objective,
}

impl Evaluator for ThroughPipeline {
    fn evaluate(&mut self, batch: &[Trial]) -> Result<Vec<Evaluation>> {
        let steps: Vec<u64> = self.objective.scenarios().map(|s| s.steps).collect();
        let pipeline = &mut self.pipeline;
        batch
            .iter()
            .map(|trial| {
                self.objective.score(trial.bound, |index| {
                    // The pipeline numbers the episodes.
                    let reset = EpisodeReset::with_parameters(0, index as u32, &trial.candidate)
                        .context("more parameters than an episode reset carries")?;
                    Ok(pipeline.complete_episode(reset, steps[index], None)?.0)
                })
            })
            .collect()
    }

    fn name(&self) -> &'static str {
        "pipeline"
    }
}

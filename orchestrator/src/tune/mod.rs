//! `it2track tune`: searches the controller's gains, checkpointing every generation.

pub mod evaluators;
pub mod worker;

use crate::output::report::controller_label;
use anyhow::{bail, Context, Result};
use evaluators::Evaluator;
use indicatif::{ProgressBar, ProgressStyle};
use it2track_iceoryx2::stop_flag;
use it2track_services::config::gain_file::GainFile;
use it2track_services::config::zenoh::ZenohSection;
use it2track_services::tune::config::Tuning;
use it2track_services::tune::objective::{Evaluation, Trial, Validation};
use it2track_services::tune::optimize::{GenerationSummary, Optimizer};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

#[derive(Clone, Copy, PartialEq, Eq, Debug, clap::ValueEnum, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The in-process simulator, in parallel on the workers.
    Inproc,
    /// Every episode runs through the live multi-process pipeline, one after another.
    Pipeline,
}

#[derive(clap::Args)]
pub struct TuneArgs {
    /// Tuner config file, or the name of an embedded one (tune/NAME; `it2track config list`
    /// names them).
    #[arg(long, default_value = "tune/star", conflicts_with = "resume")]
    config: String,
    /// Seed (default: the config's).
    #[arg(long, conflicts_with = "resume")]
    seed: Option<u64>,
    #[arg(long, value_enum, default_value = "inproc")]
    backend: Backend,
    /// Farm every batch out to the tuning workers at these Zenoh endpoints
    /// (`it2track worker`), as the config's [zenoh] section does when it has endpoints.
    #[arg(long, value_delimiter = ',', value_name = "ENDPOINT[,ENDPOINT...]")]
    workers_at: Vec<String>,
    /// Parallel evaluations (default: one per core). Results do not depend on it.
    #[arg(long, value_parser = clap::value_parser!(u64).range(1..=256))]
    workers: Option<u64>,
    /// Continue the run whose checkpoint is in this directory.
    #[arg(long)]
    resume: Option<PathBuf>,
    /// Output directory (default runs/tune-<name>-s<seed>).
    #[arg(long, conflicts_with = "resume")]
    out: Option<PathBuf>,
    /// Also write the best gains to this file.
    #[arg(long)]
    gains_out: Option<PathBuf>,
    /// Stop after this many generations in total, keeping the checkpoint for --resume.
    #[arg(long)]
    stop_after: Option<usize>,
    /// Run every episode of every trial. By default a trial stops once its cost has passed
    /// that of the member it challenges, which it then cannot replace: the same run, faster.
    #[arg(long)]
    exact_costs: bool,
    /// Print one JSON object at the end.
    #[arg(long)]
    json: bool,
    /// Tune nothing: measure this gain set (file or embedded name) on the config's objective
    /// and print its cost and every scenario's MSE_path as JSON.
    #[arg(long, conflicts_with_all = ["resume", "stop_after", "gains_out"])]
    evaluate: Option<String>,
}

/// Everything needed to continue a run exactly.
#[derive(Serialize, Deserialize)]
struct Checkpoint {
    format: u32,
    config_source: String,
    config_text: String,
    seed: u64,
    optimizer: Optimizer,
    history: Vec<HistoryRow>,
    elapsed_s: f64,
}

const CHECKPOINT_FORMAT: u32 = 1;
const CHECKPOINT_FILE: &str = "checkpoint.json";
const HISTORY_FILE: &str = "history.csv";
const GAINS_FILE: &str = "gains.toml";
const RESULT_FILE: &str = "result.json";

#[derive(Serialize, Deserialize, Clone, Copy)]
struct HistoryRow {
    #[serde(flatten)]
    summary: GenerationSummary,
    elapsed_s: f64,
}

fn write_atomically(path: &Path, text: &str) -> Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text).with_context(|| format!("{}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("{}", path.display()))
}

fn write_history(dir: &Path, history: &[HistoryRow]) -> Result<()> {
    let mut text = String::from("generation,evaluations,best,mean,elapsed_s\n");
    for r in history {
        let s = r.summary;
        text += &format!(
            "{},{},{:e},{:e},{:.3}\n",
            s.generation, s.evaluations, s.best, s.mean, r.elapsed_s
        );
    }
    write_atomically(&dir.join(HISTORY_FILE), &text)
}

fn load_checkpoint(dir: &Path) -> Result<Checkpoint> {
    let path = dir.join(CHECKPOINT_FILE);
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("{}: cannot read the checkpoint", path.display()))?;
    let checkpoint: Checkpoint = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a valid checkpoint", path.display()))?;
    if checkpoint.format != CHECKPOINT_FORMAT {
        bail!(
            "{}: checkpoint format {} (this it2track reads {CHECKPOINT_FORMAT})",
            path.display(),
            checkpoint.format
        );
    }
    Ok(checkpoint)
}

/// The run's state: from a fresh config or from a checkpoint.
fn start(args: &TuneArgs) -> Result<(Tuning, Checkpoint, PathBuf)> {
    if let Some(dir) = &args.resume {
        let checkpoint = load_checkpoint(dir)?;
        let tuning = Tuning::load(&checkpoint.config_source)?;
        if tuning.text != checkpoint.config_text {
            bail!(
                "{}: the config changed since the checkpoint in {} was written; resume needs the same config",
                checkpoint.config_source,
                dir.display()
            );
        }
        return Ok((tuning, checkpoint, dir.clone()));
    }
    let tuning = Tuning::load(&args.config)?;
    let seed = args.seed.unwrap_or(tuning.file.tuner.seed);
    let optimizer = tuning.optimizer(seed)?;
    let dir = args.out.clone().unwrap_or_else(|| {
        PathBuf::from("runs").join(format!("tune-{}-s{seed}", tuning.file.tuner.name))
    });
    let checkpoint = Checkpoint {
        format: CHECKPOINT_FORMAT,
        config_source: tuning.source.trim_start_matches("embedded:").to_string(),
        config_text: tuning.text.clone(),
        seed,
        optimizer,
        history: Vec::new(),
        elapsed_s: 0.0,
    };
    Ok((tuning, checkpoint, dir))
}

fn progress_bar(optimizer: &Optimizer) -> ProgressBar {
    let (done, total, unit) = optimizer.progress();
    let bar = ProgressBar::new(total);
    bar.set_style(
        ProgressStyle::with_template(&format!(
            "{{elapsed_precise}} [{{bar:30}}] {unit} {{pos}}/{{len}}  {{msg}}  eta {{eta}}"
        ))
        .expect("a valid template")
        .progress_chars("=> "),
    );
    bar.set_position(done);
    bar
}

/// The `[zenoh]` session that reaches the workers, if the batches go to workers.
fn workers_at(args: &TuneArgs, tuning: &Tuning) -> Result<Option<ZenohSection>> {
    let mut section = tuning.file.zenoh.clone();
    if !args.workers_at.is_empty() {
        section.connect = args.workers_at.clone();
        section
            .validate()
            .map_err(|(_, problem)| anyhow::anyhow!("--workers-at: {problem}"))?;
    }
    let farmed = !(section.connect.is_empty() && section.listen.is_empty());
    Ok(farmed.then_some(section))
}

pub fn run(args: TuneArgs) -> Result<()> {
    if let Some(gains) = &args.evaluate {
        return evaluate(&args.config, gains);
    }
    let (tuning, mut state, dir) = start(&args)?;
    std::fs::create_dir_all(&dir).with_context(|| format!("{}", dir.display()))?;
    let workers = args.workers.map_or_else(
        || std::thread::available_parallelism().map_or(1, |n| n.get()),
        |w| w as usize,
    );
    let mut evaluator = match workers_at(&args, &tuning)? {
        Some(section) => crate::remote::workers(&section, &tuning)?,
        None => evaluators::local(
            args.backend,
            &tuning.objective,
            &state.config_source,
            &dir.join("pipeline"),
            workers,
        )?,
    };
    let started = Instant::now();
    let evaluations_before = state.optimizer.evaluations();
    let search = search(&args, &tuning, &mut state, &dir, evaluator.as_mut())?;
    let wall_s = started.elapsed().as_secs_f64();
    let Some((best, cost)) = state.optimizer.best() else {
        bail!("stopped before any candidate was evaluated; nothing to save");
    };
    let best = best.to_vec();
    let evaluation = match search.best_episodes {
        Some(e) => e,
        None => tuning.objective.evaluate(&best)?,
    };
    let validation = match search.validation {
        Some(v) => Some(v),
        None => tuning.objective.validate(&best)?,
    };
    let report = Report {
        tuning: &tuning,
        state: &state,
        best: &best,
        cost,
        evaluation: &evaluation,
        validation: validation.as_ref(),
        backend: evaluator.name(),
        workers,
        hosts: evaluator.hosts(),
        wall_s,
        evaluations_this_run: state.optimizer.evaluations() - evaluations_before,
        episodes_run: search.episodes_run,
        interrupted: search.interrupted,
    };
    report.write(&dir, &args)?;
    if search.interrupted {
        bail!(
            "interrupted after generation {}; the best so far is in {}; continue with --resume {}",
            state.optimizer.generation(),
            dir.join(GAINS_FILE).display(),
            dir.display()
        );
    }
    Ok(())
}

/// What a search leaves besides its checkpoint.
struct Search {
    /// The best candidate's evaluation, from the batch that found it.
    best_episodes: Option<Evaluation>,
    /// The best candidate on the held-out draws, measured whenever the best changes.
    validation: Option<Validation>,
    episodes_run: u64,
    interrupted: bool,
}

/// Runs generations until the budget, `--stop-after` or a Ctrl-C, checkpointing each.
fn search(
    args: &TuneArgs,
    tuning: &Tuning,
    state: &mut Checkpoint,
    dir: &Path,
    evaluator: &mut dyn Evaluator,
) -> Result<Search> {
    let stop = stop_flag()?;
    if state.history.is_empty() {
        write_atomically(&dir.join(CHECKPOINT_FILE), &serde_json::to_string(&state)?)?;
    }
    let bar = progress_bar(&state.optimizer);
    let started = Instant::now();
    let elapsed_before = state.elapsed_s;
    let evaluations_before = state.optimizer.evaluations();
    let limit = args.stop_after.unwrap_or(usize::MAX);
    let mut best_episodes: Option<Evaluation> = None;
    let mut episodes_run = 0u64;
    // The best candidate on the held-out draws, measured whenever the best changes.
    let mut validation: Option<Validation> = None;
    let mut interrupted = false;
    while state.optimizer.generation() < limit {
        if stop.load(Ordering::SeqCst) {
            interrupted = true;
            break;
        }
        let Some(candidates) = state.optimizer.ask() else {
            break;
        };
        let bounds = match args.exact_costs {
            true => vec![f64::INFINITY; candidates.len()],
            false => state.optimizer.bounds(),
        };
        let batch = Trial::batch(candidates, &bounds);
        let evaluations = match evaluator.evaluate(&batch) {
            // A Ctrl-C also reaches the pipeline's services; the batch is dropped.
            Err(_) if stop.load(Ordering::SeqCst) => {
                interrupted = true;
                break;
            }
            other => other.map_err(|e| {
                anyhow::anyhow!(
                    "{e:#}\nthe checkpoint keeps the {} finished generation(s): continue with --resume {}",
                    state.optimizer.generation(),
                    dir.display()
                )
            })?,
        };
        let costs: Vec<f64> = evaluations.iter().map(|e| e.cost).collect();
        episodes_run += evaluations
            .iter()
            .map(|e| e.episodes.len() as u64)
            .sum::<u64>();
        let best_before = state.optimizer.best().map(|b| b.1);
        let summary = state.optimizer.tell(&costs)?;
        if state.optimizer.best().map(|b| b.1) != best_before {
            let (best, _) = state.optimizer.best().expect("a best after a tell");
            validation = tuning.objective.validate(best)?;
            best_episodes = batch
                .iter()
                .zip(evaluations)
                .find(|(t, _)| t.candidate.as_slice() == best)
                .map(|(_, e)| e);
        }
        if let Some(summary) = summary {
            let elapsed_s = elapsed_before + started.elapsed().as_secs_f64();
            state.history.push(HistoryRow { summary, elapsed_s });
            state.elapsed_s = elapsed_s;
            write_atomically(&dir.join(CHECKPOINT_FILE), &serde_json::to_string(&state)?)?;
            write_history(dir, &state.history)?;
            let rate = (state.optimizer.evaluations() - evaluations_before) as f64
                / started.elapsed().as_secs_f64();
            let held_out = validation.as_ref().map_or(String::new(), |v| {
                format!("  held-out {:.4e} ({} diverged)", v.aggregate, v.diverged)
            });
            let status = evaluator
                .status()
                .map_or(String::new(), |s| format!("  {s}"));
            bar.set_message(format!(
                "best {:.4e}{held_out}  {rate:.0} eval/s{status}",
                summary.best
            ));
            bar.set_position(state.optimizer.progress().0);
        }
    }
    bar.finish_and_clear();
    Ok(Search {
        best_episodes,
        validation,
        episodes_run,
        interrupted,
    })
}

struct Report<'a> {
    tuning: &'a Tuning,
    state: &'a Checkpoint,
    best: &'a [f64],
    cost: f64,
    evaluation: &'a Evaluation,
    validation: Option<&'a Validation>,
    backend: &'static str,
    workers: usize,
    /// The evaluator's account of its hosts (the Zenoh workers: alive, lost, re-sent).
    hosts: serde_json::Value,
    wall_s: f64,
    evaluations_this_run: u64,
    /// Episodes this run ran; the rest were trials' episodes past their bound.
    episodes_run: u64,
    interrupted: bool,
}

impl Report<'_> {
    /// Writes the gain file (and `--gains-out`) and the result file, and prints the result.
    fn write(&self, dir: &Path, args: &TuneArgs) -> Result<()> {
        let gains_text = toml::to_string(&self.gain_file())?;
        write_atomically(&dir.join(GAINS_FILE), &gains_text)?;
        if let Some(path) = &args.gains_out {
            if let Some(parent) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
                std::fs::create_dir_all(parent)?;
            }
            write_atomically(path, &gains_text)?;
        }
        let result = self.json(dir);
        write_atomically(
            &dir.join(RESULT_FILE),
            &serde_json::to_string_pretty(&result)?,
        )?;
        if args.json {
            println!("{result}");
        } else {
            print!("{}", self.table(dir));
        }
        std::io::stdout().flush()?;
        Ok(())
    }

    fn scenarios(&self) -> Vec<serde_json::Value> {
        self.tuning
            .objective
            .terms
            .iter()
            .zip(&self.evaluation.episodes)
            .map(|((s, weight), e)| {
                json!({
                    "scenario": s.name,
                    "weight": weight,
                    "mse": e.metrics.mse,
                    "diverged": e.diverged,
                    "max_wheel_speed": e.metrics.max_wheel_speed,
                })
            })
            .collect()
    }

    fn command(&self) -> String {
        format!(
            "it2track tune --config {} --seed {}",
            self.state.config_source, self.state.seed
        )
    }

    fn gain_file(&self) -> GainFile {
        let o = self.state.optimizer.algorithm();
        let mut provenance = toml::Table::new();
        let mut put = |k: &str, v: toml::Value| {
            provenance.insert(k.to_string(), v);
        };
        put("source", "it2track tune".into());
        put("command", self.command().into());
        put("config", self.state.config_source.clone().into());
        put("seed", (self.state.seed as i64).into());
        put("algorithm", o.name().into());
        put(
            "population",
            (self.tuning.file.tuner.population as i64).into(),
        );
        put(
            "generations",
            (self.state.optimizer.generation() as i64).into(),
        );
        put(
            "evaluations",
            (self.state.optimizer.evaluations() as i64).into(),
        );
        put("objective", self.cost.into());
        put(
            "controller",
            controller_label(&self.tuning.objective.terms[0].0).into(),
        );
        if let it2track_services::config::scenario::ControllerSpec::It2Pid { fis, .. } =
            &self.tuning.objective.terms[0].0.controller
        {
            put("reducer", fis.reducer.name().into());
        }
        let mut mse = toml::Table::new();
        for ((s, _), e) in self
            .tuning
            .objective
            .terms
            .iter()
            .zip(&self.evaluation.episodes)
        {
            mse.insert(s.name.clone(), e.metrics.mse.path.into());
        }
        put("mse_path", mse.into());
        if let Some(v) = self.validation {
            let mut held_out = toml::Table::new();
            held_out.insert("aggregate".into(), v.aggregate.into());
            held_out.insert("median_mse_path".into(), v.median_mse_path.into());
            held_out.insert("p95_mse_path".into(), v.p95_mse_path.into());
            held_out.insert("max_mse_path".into(), v.max_mse_path.into());
            held_out.insert("diverged".into(), (v.diverged as i64).into());
            put("validation", held_out.into());
        }
        GainFile::new(
            self.tuning.objective.parameter_names(),
            self.best,
            provenance,
        )
    }

    fn rate(&self) -> f64 {
        self.evaluations_this_run as f64 / self.wall_s.max(1e-9)
    }

    /// Episodes this run did not need to run.
    fn episodes_skipped(&self) -> u64 {
        let per_candidate = self.tuning.objective.scenarios().count() as u64;
        (self.evaluations_this_run * per_candidate).saturating_sub(self.episodes_run)
    }

    fn json(&self, dir: &Path) -> serde_json::Value {
        let names = self.tuning.objective.parameter_names();
        json!({
            "config": self.state.config_source,
            "seed": self.state.seed,
            "algorithm": self.state.optimizer.algorithm().name(),
            "backend": self.backend,
            "workers": self.workers,
            "hosts": self.hosts,
            "generations": self.state.optimizer.generation(),
            "evaluations": self.state.optimizer.evaluations(),
            "best_cost": self.cost,
            "wall_s": self.wall_s,
            "evaluations_per_s": self.rate(),
            "episodes_run": self.episodes_run,
            "episodes_skipped": self.episodes_skipped(),
            "interrupted": self.interrupted,
            "complete": self.state.optimizer.is_done(),
            "gains": names.iter().zip(self.best).map(|(n, v)| (n.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
            "scenarios": self.scenarios(),
            "validation": self.validation,
            "out": dir.display().to_string(),
        })
    }

    fn table(&self, dir: &Path) -> String {
        let o = &self.state.optimizer;
        let mut out = format!(
            "{} on {} (seed {}): {} {}/{}, {} evaluations ({} episodes run, {} skipped past their bound), {:.1} s, {:.0} eval/s on {} worker(s){}\n",
            o.algorithm().name(),
            self.state.config_source,
            self.state.seed,
            o.progress().2,
            o.progress().0,
            o.progress().1,
            o.evaluations(),
            self.episodes_run,
            self.episodes_skipped(),
            self.wall_s,
            self.rate(),
            self.workers,
            if self.interrupted { ", INTERRUPTED" } else { "" }
        );
        out += &format!("best objective {:.6e}\n", self.cost);
        out += &format!(
            "{:<20} {:>7} {:>12} {:>12} {:>12} {:>12}\n",
            "scenario", "weight", "mse x", "mse y", "mse theta", "mse path"
        );
        for ((s, w), e) in self
            .tuning
            .objective
            .terms
            .iter()
            .zip(&self.evaluation.episodes)
        {
            let m = e.metrics.mse;
            out += &format!(
                "{:<20} {:>7} {:>12.4e} {:>12.4e} {:>12.4e} {:>12.4e}{}\n",
                s.name,
                w,
                m.x,
                m.y,
                m.theta,
                m.path,
                if e.diverged { "  DIVERGED" } else { "" }
            );
        }
        if let Some(v) = self.validation {
            out += &format!(
                "held-out draws: aggregate {:.4e}, median {:.4e}, p95 {:.4e}, max {:.4e}, {} diverged\n",
                v.aggregate, v.median_mse_path, v.p95_mse_path, v.max_mse_path, v.diverged
            );
        }
        out += &format!(
            "gains: {}\nhistory: {}\ncheckpoint: {} (continue with --resume {})\n",
            dir.join(GAINS_FILE).display(),
            dir.join(HISTORY_FILE).display(),
            dir.join(CHECKPOINT_FILE).display(),
            dir.display()
        );
        out
    }
}

/// `tune --evaluate`: one gain set on a tuner config's objective.
fn evaluate(config: &str, gains: &str) -> Result<()> {
    let tuning = Tuning::load(config)?;
    let candidate = tuning
        .objective
        .candidate_of(GainFile::locate_arg(gains)?)?;
    let evaluation = tuning.objective.evaluate(&candidate)?;
    let mut mse = serde_json::Map::new();
    let mut diverged = Vec::new();
    for ((scenario, _), episode) in tuning.objective.terms.iter().zip(&evaluation.episodes) {
        mse.insert(scenario.name.clone(), episode.metrics.mse.path.into());
        if episode.diverged {
            diverged.push(scenario.name.clone());
        }
    }
    println!(
        "{}",
        serde_json::json!({"config": tuning.source, "gains": gains, "objective": evaluation.cost,
                           "mse_path": mse, "diverged": diverged})
    );
    Ok(())
}

//! The objective a candidate gain set is scored on.

use crate::config::error::ConfigError;
use crate::config::gain_file::GainFile;
use crate::config::scenario::Scenario;
use crate::episode_clock::MAX_CONSECUTIVE_LOST;
use crate::model::metrics::EpisodeMetrics;
use crate::node::plan::Plan;
use crate::node::NodeError;
use crate::record::EpisodeResult;
use crate::sim::simulate;
use crate::tune::monte_carlo::{draw, quantile, Aggregate, Spread};
use it2track_types::Pose;
use serde::{Deserialize, Serialize};

/// Which controller's parameters are searched.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum TunedController {
    /// The 24 Table II gains of each scenario's IT2 PID.
    #[default]
    It2Pid,
    /// Kanayama's k_x, k_y, k_theta, replacing each scenario's controller.
    Kanayama,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelLimit {
    /// Commanded wheel speed (m/s) above which the penalty starts.
    pub speed: f64,
    /// Penalty per (m/s)^2 of the largest excess.
    pub weight: f64,
}

/// The weighted scenarios a candidate is scored on.
#[derive(Debug, Clone, PartialEq)]
pub struct Objective {
    pub controller: TunedController,
    pub terms: Vec<(Scenario, f64)>,
    pub monte_carlo: Option<MonteCarloTerm>,
    pub divergence_penalty: f64,
    pub wheel_limit: Option<WheelLimit>,
}

/// Random draws around a scenario, their costs summed up into one weighted term; and as
/// many held-out draws, never scored, to validate on.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloTerm {
    pub draws: Vec<Scenario>,
    pub validation: Vec<Scenario>,
    /// The scenario the draws stray from, and how far.
    pub centre: Scenario,
    pub spread: Spread,
    pub aggregate: Aggregate,
    pub level: f64,
    pub weight: f64,
}

impl MonteCarloTerm {
    /// `runs` more draws of the term's kind, from `seed`.
    pub fn more_draws(&self, seed: u64, runs: u64) -> Vec<Scenario> {
        (0..runs)
            .map(|i| draw(&self.centre, &self.spread, seed, i))
            .collect()
    }
}

/// A candidate on the held-out draws.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Validation {
    /// The Monte Carlo term's aggregate over the held-out draws (unweighted).
    pub aggregate: f64,
    pub median_mse_path: f64,
    pub p95_mse_path: f64,
    pub max_mse_path: f64,
    pub diverged: usize,
}

/// A candidate to score, and the cost above which its exact cost is not needed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Trial {
    pub candidate: Vec<f64>,
    pub bound: f64,
}

impl Trial {
    /// The candidates of a batch with their bounds (see `Optimizer::bounds`).
    pub fn batch(candidates: Vec<Vec<f64>>, bounds: &[f64]) -> Vec<Trial> {
        candidates
            .into_iter()
            .zip(bounds)
            .map(|(candidate, &bound)| Trial { candidate, bound })
            .collect()
    }
}

/// A candidate's score and the episodes behind it: all of them, or those run until its cost
/// passed its trial's bound (then `cost` is a lower bound above it).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Evaluation {
    pub cost: f64,
    pub episodes: Vec<EpisodeResult>,
}

impl Objective {
    pub fn dimension(&self) -> usize {
        self.parameter_names().len()
    }

    pub fn parameter_names(&self) -> &'static [&'static str] {
        self.terms[0].0.parameter_names()
    }

    /// Every scenario a candidate runs, in order: the terms', then the Monte Carlo draws.
    pub fn scenarios(&self) -> impl Iterator<Item = &Scenario> {
        let draws = self.monte_carlo.iter().flat_map(|m| m.draws.iter());
        self.terms.iter().map(|(s, _)| s).chain(draws)
    }

    /// Its scenarios as a run's plan.
    pub fn plan(&self) -> Plan {
        Plan {
            scenarios: self.scenarios().cloned().collect(),
        }
    }

    /// Episode `index` of [`Objective::scenarios`] with the candidate's parameters.
    pub fn scenario(&self, index: usize, candidate: &[f64]) -> Scenario {
        let scenario = match index.checked_sub(self.terms.len()) {
            None => &self.terms[index].0,
            Some(draw) => &self.monte_carlo.as_ref().expect("a Monte Carlo term").draws[draw],
        };
        scenario.with_parameters(candidate)
    }

    /// One episode's cost before weighting: its MSE_path, and the penalties.
    fn episode_cost(&self, scenario: &Scenario, e: &EpisodeResult) -> f64 {
        let unfinished = 1.0 - e.metrics.steps as f64 / scenario.steps as f64;
        let mut cost = e.metrics.mse.path;
        if e.diverged {
            cost += self.divergence_penalty * unfinished;
        }
        if let Some(limit) = self.wheel_limit {
            let excess = (e.metrics.max_wheel_speed - limit.speed).max(0.0);
            cost += limit.weight * excess * excess;
        }
        cost
    }

    /// The cost of a candidate whose episodes ended as `episodes` (one per scenario of
    /// [`Objective::scenarios`], in order). Every backend scores through this. Given the first
    /// episodes only, the cost of the rest taken as zero: a lower bound, since no episode
    /// costs less and every aggregate grows with each draw's cost.
    pub fn cost(&self, episodes: &[EpisodeResult]) -> f64 {
        let mut cost: f64 = self
            .terms
            .iter()
            .zip(episodes)
            .map(|((scenario, weight), e)| weight * self.episode_cost(scenario, e))
            .sum();
        if let Some(m) = &self.monte_carlo {
            let ran = episodes.get(self.terms.len()..).unwrap_or_default();
            let mut draws: Vec<f64> = m
                .draws
                .iter()
                .zip(ran)
                .map(|(s, e)| self.episode_cost(s, e))
                .collect();
            draws.resize(m.draws.len(), 0.0);
            cost += m.weight * m.aggregate.of(&draws, m.level);
        }
        if cost.is_nan() {
            f64::INFINITY
        } else {
            cost
        }
    }

    /// The candidate on the held-out draws, in-process (None without a Monte Carlo term).
    pub fn validate(&self, candidate: &[f64]) -> Result<Option<Validation>, NodeError> {
        self.monte_carlo
            .as_ref()
            .map(|m| self.held_out(&m.validation, candidate))
            .transpose()
    }

    /// The candidate on draws it was not scored on, in-process: its MSE_path statistics, and
    /// the Monte Carlo term's aggregate of their costs (their mean without a term).
    pub fn held_out(&self, draws: &[Scenario], candidate: &[f64]) -> Result<Validation, NodeError> {
        let episodes = draws
            .iter()
            .map(|s| simulate(&s.with_parameters(candidate)))
            .collect::<Result<Vec<_>, _>>()?;
        let costs: Vec<f64> = draws
            .iter()
            .zip(&episodes)
            .map(|(s, e)| self.episode_cost(s, e))
            .collect();
        let aggregate = match &self.monte_carlo {
            Some(m) => m.aggregate.of(&costs, m.level),
            None => Aggregate::Mean.of(&costs, 0.0),
        };
        let mut mse: Vec<f64> = episodes.iter().map(|e| e.metrics.mse.path).collect();
        mse.sort_by(f64::total_cmp);
        Ok(Validation {
            aggregate,
            median_mse_path: quantile(&mse, 0.5),
            p95_mse_path: quantile(&mse, 0.95),
            max_mse_path: quantile(&mse, 1.0),
            diverged: episodes.iter().filter(|e| e.diverged).count(),
        })
    }

    /// A gain set (and its label, for errors) as a candidate of this objective.
    pub fn candidate_of(&self, (file, label): (GainFile, String)) -> Result<Vec<f64>, ConfigError> {
        Ok(self.terms[0]
            .0
            .clone()
            .with_gain_file(&file)
            .map_err(|p| p.in_file(&label))?
            .parameters())
    }

    /// Runs the candidate in-process on every term.
    pub fn evaluate(&self, candidate: &[f64]) -> Result<Evaluation, NodeError> {
        self.evaluate_trial(&Trial {
            candidate: candidate.to_vec(),
            bound: f64::INFINITY,
        })
    }

    /// Runs the trial in-process until its cost is known or has passed its bound. A
    /// candidate whose every command (or pose) is refused from some tick on has lost the
    /// loop there: its episode counts as diverged at that tick.
    pub fn evaluate_trial(&self, trial: &Trial) -> Result<Evaluation, NodeError> {
        self.score(trial.bound, |i| {
            match simulate(&self.scenario(i, &trial.candidate)) {
                Err(NodeError::NothingGetsThrough { from, .. }) => Ok(EpisodeResult {
                    metrics: EpisodeMetrics {
                        steps: from,
                        ..EpisodeMetrics::default()
                    },
                    diverged: true,
                    final_pose: Pose::default(),
                    lost_ticks: MAX_CONSECUTIVE_LOST,
                }),
                other => other,
            }
        })
    }

    /// Scores a candidate whose episode `i` `run(i)` runs: one after another, until all ran or
    /// the cost has passed `bound`.
    pub fn score<E>(
        &self,
        bound: f64,
        mut run: impl FnMut(usize) -> Result<EpisodeResult, E>,
    ) -> Result<Evaluation, E> {
        let count = self.scenarios().count();
        let mut episodes = Vec::with_capacity(count);
        loop {
            episodes.push(run(episodes.len())?);
            let cost = self.cost(&episodes);
            if episodes.len() == count || cost > bound {
                return Ok(Evaluation { cost, episodes });
            }
        }
    }
}

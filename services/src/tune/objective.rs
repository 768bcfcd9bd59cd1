//! The objective a candidate gain set is scored on.

use crate::config::error::ConfigError;
use crate::config::gain_file::GainFile;
use crate::config::scenario::Scenario;
use crate::node::NodeError;
use crate::record::EpisodeResult;
use crate::sim::simulate;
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
    pub divergence_penalty: f64,
    pub wheel_limit: Option<WheelLimit>,
}

/// A candidate's score and the episodes behind it.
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

    /// Term `index`'s scenario with the candidate's parameters.
    pub fn scenario(&self, index: usize, candidate: &[f64]) -> Scenario {
        self.terms[index].0.with_parameters(candidate)
    }

    /// The cost of a candidate whose episodes ended as `episodes` (one per term, in
    /// order). Every backend scores through this.
    pub fn cost(&self, episodes: &[EpisodeResult]) -> f64 {
        let cost: f64 = self
            .terms
            .iter()
            .zip(episodes)
            .map(|((scenario, weight), e)| {
                let unfinished = 1.0 - e.metrics.steps as f64 / scenario.steps as f64;
                let mut term = e.metrics.mse.path;
                if e.diverged {
                    term += self.divergence_penalty * unfinished;
                }
                if let Some(limit) = self.wheel_limit {
                    let excess = (e.metrics.max_wheel_speed - limit.speed).max(0.0);
                    term += limit.weight * excess * excess;
                }
                weight * term
            })
            .sum();
        if cost.is_nan() {
            f64::INFINITY
        } else {
            cost
        }
    }

    /// Runs the candidate in-process on every term.
    /// A gain set (and its label, for errors) as a candidate of this objective.
    pub fn candidate_of(&self, (file, label): (GainFile, String)) -> Result<Vec<f64>, ConfigError> {
        Ok(self.terms[0]
            .0
            .clone()
            .with_gain_file(&file)
            .map_err(|p| p.in_file(&label))?
            .parameters())
    }

    pub fn evaluate(&self, candidate: &[f64]) -> Result<Evaluation, NodeError> {
        let episodes = (0..self.terms.len())
            .map(|i| simulate(&self.scenario(i, candidate)))
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Evaluation {
            cost: self.cost(&episodes),
            episodes,
        })
    }
}

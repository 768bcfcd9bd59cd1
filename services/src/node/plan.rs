//! What a run's episodes are drawn from: its scenarios, of which each episode reset names one
//! and may set the controller's parameters.

use super::NodeError;
use crate::config::scenario::Scenario;
use it2track_types::graph::Service;
use it2track_types::messages::EpisodeReset;

/// The scenarios of a run: one for `it2track run`, the objective's terms for a tuning run.
#[derive(Debug, Clone)]
pub struct Plan {
    pub scenarios: Vec<Scenario>,
}

impl Plan {
    pub fn single(scenario: Scenario) -> Plan {
        Plan {
            scenarios: vec![scenario],
        }
    }

    /// The services the run's episodes need: every one but an optional one that no scenario
    /// asks for.
    pub fn services(&self) -> Vec<Service> {
        Service::ALL
            .into_iter()
            .filter(|s| !s.wiring().optional || self.scenarios.iter().any(|c| c.asks_for(*s)))
            .collect()
    }

    /// The scenario an episode reset asks for.
    pub fn scenario(&self, reset: &EpisodeReset) -> Result<Scenario, NodeError> {
        let base = self.scenarios.get(reset.scenario as usize).ok_or_else(|| {
            NodeError::Plan(format!(
                "episode {}: no scenario {} in this run ({} scenarios)",
                reset.episode,
                reset.scenario,
                self.scenarios.len()
            ))
        })?;
        let values = reset.parameters();
        if values.is_empty() {
            return Ok(base.clone());
        }
        let expected = base.parameter_names().len();
        if values.len() != expected || !values.iter().all(|v| v.is_finite()) {
            return Err(NodeError::Plan(format!(
                "episode {}: needs {expected} finite parameters, got {} ({:?})",
                reset.episode, reset.parameter_count, values
            )));
        }
        Ok(base.with_parameters(values))
    }
}

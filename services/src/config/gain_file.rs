//! Gain-set files: the gains by name, and a free-form record of where they came from.

use super::error::{parse, ConfigError, KeyProblem};
use super::source::{Located, Origin, GAINS};
use crate::model::gains::{Gains, KanayamaGains, GAIN_NAMES, KANAYAMA_GAIN_NAMES};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GainFile {
    /// Free-form record of origin: source, command, seed, algorithm, reducer, MSEs.
    #[serde(default)]
    pub provenance: toml::Table,
    pub gains: BTreeMap<String, f64>,
}

impl GainFile {
    /// A file of `values` under `names`.
    pub fn new(names: &[&str], values: &[f64], provenance: toml::Table) -> Self {
        GainFile {
            provenance,
            gains: names
                .iter()
                .zip(values)
                .map(|(n, v)| (n.to_string(), *v))
                .collect(),
        }
    }

    /// The gains named `names`, in that order; every name must be present and finite, and
    /// no other name may appear.
    fn values<const N: usize>(&self, names: &[&str; N]) -> Result<[f64; N], KeyProblem> {
        if let Some(unknown) = self.gains.keys().find(|k| !names.contains(&k.as_str())) {
            return Err(KeyProblem::new(
                &format!("gains.{unknown}"),
                format!("unknown gain (gains here: {})", names.join(", ")),
            ));
        }
        let mut values = [0.0; N];
        for (slot, name) in values.iter_mut().zip(names) {
            let key = format!("gains.{name}");
            let v = *self
                .gains
                .get(*name)
                .ok_or_else(|| KeyProblem::new(&key, "missing (required)"))?;
            if !v.is_finite() {
                return Err(KeyProblem::new(&key, format!("must be finite (got {v})")));
            }
            *slot = v;
        }
        Ok(values)
    }

    /// The 24 gains.
    pub fn gains(&self) -> Result<Gains, KeyProblem> {
        self.values(&GAIN_NAMES).map(Gains)
    }

    /// Whether the file holds Kanayama's gains rather than the IT2 PID's.
    pub fn is_kanayama(&self) -> bool {
        self.gains
            .keys()
            .all(|k| KANAYAMA_GAIN_NAMES.contains(&k.as_str()))
    }

    /// Kanayama's `k_x`, `k_y`, `k_theta`, over `base`.
    pub fn kanayama(&self, base: KanayamaGains) -> Result<KanayamaGains, KeyProblem> {
        let [k_x, k_y, k_theta] = self.values(&KANAYAMA_GAIN_NAMES)?;
        Ok(KanayamaGains {
            k_x,
            k_y,
            k_theta,
            ..base
        })
    }

    /// The type reducer the gains were tuned under, if recorded.
    pub fn reducer(&self) -> Option<&str> {
        self.provenance.get("reducer").and_then(|v| v.as_str())
    }
}

impl GainFile {
    /// The gain set `name` (a file relative to `dir`, or an embedded set) and its label;
    /// `file` and `key` say where it was named.
    pub fn locate(
        name: &str,
        dir: &Path,
        file: &str,
        key: &str,
    ) -> Result<(GainFile, String), ConfigError> {
        let located = GAINS.locate(name, dir, file, key)?;
        Self::from_located(located)
    }

    /// A gain set named on the command line (`--gains`).
    pub fn locate_arg(name: &str) -> Result<(GainFile, String), ConfigError> {
        Self::from_located(GAINS.locate_arg(name, "--gains")?)
    }

    /// A gain set's TOML text, as another host read it; `label` names it in errors.
    pub fn from_toml(text: &str, label: &str) -> Result<GainFile, ConfigError> {
        Ok(Self::from_located(Located {
            text: text.to_string(),
            origin: Origin::Embedded(label.to_string()),
        })?
        .0)
    }

    fn from_located(located: Located) -> Result<(GainFile, String), ConfigError> {
        let label = located.origin.label();
        Ok((parse(&located.text, &label, &[])?, label))
    }
}

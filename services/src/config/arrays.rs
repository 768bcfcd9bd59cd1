//! Fixed-size arrays in config files hold exactly their number of values: serde's own arrays
//! take the first N values of a longer TOML array and drop the rest. Use with
//! `#[serde(with = "crate::config::arrays")]`, or `arrays::option` and `arrays::list` for an
//! optional array and a list of arrays.

use serde::de::Error;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `values` as an array of exactly N, or serde's error for a sequence of the wrong length
/// (which `ConfigError` words as "expected an array of N values, got M").
fn exact<E: Error, const N: usize>(values: Vec<f64>) -> Result<[f64; N], E> {
    let len = values.len();
    values
        .try_into()
        .map_err(|_| E::invalid_length(len, &format!("an array of length {N}").as_str()))
}

pub fn serialize<S: Serializer, const N: usize>(v: &[f64; N], s: S) -> Result<S::Ok, S::Error> {
    v.as_slice().serialize(s)
}

pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    exact(Vec::deserialize(d)?)
}

/// An optional array of exactly N values.
pub mod option {
    use super::*;

    pub fn serialize<S: Serializer, const N: usize>(
        v: &Option<[f64; N]>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        v.as_ref().map(|a| a.as_slice()).serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<Option<[f64; N]>, D::Error> {
        Option::<Vec<f64>>::deserialize(d)?.map(exact).transpose()
    }
}

/// An optional list of arrays of exactly N values each.
pub mod list {
    use super::*;

    pub fn serialize<S: Serializer, const N: usize>(
        v: &Option<Vec<[f64; N]>>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        v.as_ref()
            .map(|rows| rows.iter().map(|r| r.as_slice()).collect::<Vec<_>>())
            .serialize(s)
    }

    pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(
        d: D,
    ) -> Result<Option<Vec<[f64; N]>>, D::Error> {
        let Some(rows) = Option::<Vec<Vec<f64>>>::deserialize(d)? else {
            return Ok(None);
        };
        rows.into_iter()
            .enumerate()
            .map(|(i, row)| {
                exact(row).map_err(|e: D::Error| D::Error::custom(format!("[{i}]: {e}")))
            })
            .collect::<Result<Vec<_>, _>>()
            .map(Some)
    }
}

//! Expectations over a case's result: `metric op bound`, the bound a number, a boolean, or a
//! multiple of the baseline's value (`mse_path <= 1.0 * baseline`).

use serde::Serialize;
use std::collections::BTreeMap;

/// Metrics a case measures, by name; a missing one was not measured.
pub type Metrics = BTreeMap<String, Value>;

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Value {
    Number(f64),
    Flag(bool),
}

impl std::fmt::Display for Value {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Value::Number(n) => write!(f, "{n}"),
            Value::Flag(b) => write!(f, "{b}"),
        }
    }
}

/// The metrics an expectation may name; `restarts.`, `rejected.` and `missing.` take a
/// service name.
pub const METRICS: &[(&str, &str)] = &[
    ("completed", "the episode ran to its end (true/false)"),
    (
        "diverged",
        "the robot left the divergence limit (true/false)",
    ),
    ("exit_code", "the run's exit code"),
    ("steps", "ticks recorded"),
    ("lost_ticks", "ticks not recorded"),
    ("mse_path", "robot-frame MSE of the path"),
    ("mse_x", "robot-frame MSE of x"),
    ("mse_y", "robot-frame MSE of y"),
    ("mse_theta", "robot-frame MSE of theta"),
    ("max_position_error", "largest position error (m)"),
    ("faults", "faults the supervisor handled"),
    ("restarts", "restarts of all services"),
    ("restarts.SERVICE", "restarts of one service"),
    ("rejected.SERVICE", "samples one service refused"),
    (
        "missing.SERVICE",
        "ticks whose sample one service never got",
    ),
    ("detect_s", "longest time from a fault to its detection (s)"),
    (
        "recover_s",
        "longest time from a detection to the recovery (s)",
    ),
    ("fault_ticks_lost", "most ticks one fault cost"),
    (
        "plant.stopped_within_ticks",
        "in the first run of lost ticks, ticks until the true pose stops changing",
    ),
    ("overruns", "late ticks of a paced clock"),
    (
        "leftovers",
        "processes and shared-memory files left after the case",
    ),
];

fn known_metric(name: &str) -> bool {
    METRICS.iter().any(|(m, _)| *m == name)
        || ["restarts.", "rejected.", "missing."].iter().any(|p| {
            name.strip_prefix(p)
                .is_some_and(|s| it2track_types::graph::Service::from_name(s).is_some())
        })
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Op {
    #[serde(rename = "=")]
    Equal,
    #[serde(rename = "!=")]
    NotEqual,
    #[serde(rename = "<=")]
    AtMost,
    #[serde(rename = "<")]
    Below,
    #[serde(rename = ">=")]
    AtLeast,
    #[serde(rename = ">")]
    Above,
}

impl Op {
    const ALL: [(&'static str, Op); 7] = [
        ("<=", Op::AtMost),
        (">=", Op::AtLeast),
        ("!=", Op::NotEqual),
        ("==", Op::Equal),
        ("=", Op::Equal),
        ("<", Op::Below),
        (">", Op::Above),
    ];

    fn holds(self, measured: Value, bound: Value) -> bool {
        match (measured, bound) {
            (Value::Number(m), Value::Number(b)) => match self {
                Op::Equal => m == b,
                Op::NotEqual => m != b,
                Op::AtMost => m <= b,
                Op::Below => m < b,
                Op::AtLeast => m >= b,
                Op::Above => m > b,
            },
            (Value::Flag(m), Value::Flag(b)) => match self {
                Op::Equal => m == b,
                Op::NotEqual => m != b,
                _ => false,
            },
            _ => false,
        }
    }
}

/// The right-hand side of an expectation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bound {
    Fixed(Value),
    /// This many times the baseline's value of the same metric.
    Baseline(f64),
}

/// One parsed expectation, with its text.
#[derive(Debug, Clone, PartialEq)]
pub struct Expectation {
    pub text: String,
    pub metric: String,
    pub op: Op,
    pub bound: Bound,
}

impl Expectation {
    /// Parses `metric op bound`; the problem in words if it is not one.
    pub fn parse(text: &str) -> Result<Expectation, String> {
        let (at, symbol, op) = Op::ALL
            .iter()
            .filter_map(|(s, op)| text.find(s).map(|at| (at, *s, *op)))
            .min_by_key(|(at, s, _)| (*at, std::cmp::Reverse(s.len())))
            .ok_or_else(|| {
                format!("{text:?}: expected `metric op bound` with op one of =, !=, <=, <, >=, >")
            })?;
        let metric = text[..at].trim();
        let bound = text[at + symbol.len()..].trim();
        if !known_metric(metric) {
            let names: Vec<&str> = METRICS.iter().map(|(m, _)| *m).collect();
            return Err(format!(
                "{text:?}: unknown metric {metric:?} (metrics: {})",
                names.join(", ")
            ));
        }
        let bound = parse_bound(bound).ok_or_else(|| {
            format!("{text:?}: the bound {bound:?} is not a number, true, false, baseline or N * baseline")
        })?;
        let flag = matches!(metric, "completed" | "diverged");
        let bound_is_flag = matches!(bound, Bound::Fixed(Value::Flag(_)));
        if flag != bound_is_flag {
            return Err(format!(
                "{text:?}: {metric} is {}",
                if flag { "true or false" } else { "a number" }
            ));
        }
        if flag && !matches!(op, Op::Equal | Op::NotEqual) {
            return Err(format!("{text:?}: {metric} takes = or != only"));
        }
        Ok(Expectation {
            text: text.to_string(),
            metric: metric.to_string(),
            op,
            bound,
        })
    }

    pub fn uses_baseline(&self) -> bool {
        matches!(self.bound, Bound::Baseline(_))
    }

    /// Checks the expectation against a case's metrics (and the baseline's).
    pub fn check(&self, metrics: &Metrics, baseline: Option<&Metrics>) -> Checked {
        let measured = metrics.get(&self.metric).copied();
        let bound = match self.bound {
            Bound::Fixed(v) => Ok(v),
            Bound::Baseline(factor) => match baseline.and_then(|b| b.get(&self.metric)) {
                Some(Value::Number(b)) => Ok(Value::Number(factor * b)),
                _ => Err("the baseline did not measure it".to_string()),
            },
        };
        let (passed, note) = match (&measured, &bound) {
            (None, _) => (false, Some("not measured".to_string())),
            (_, Err(e)) => (false, Some(e.clone())),
            (Some(m), Ok(b)) => (self.op.holds(*m, *b), None),
        };
        Checked {
            expect: self.text.clone(),
            metric: self.metric.clone(),
            op: self.op,
            measured,
            bound: bound.ok(),
            passed,
            note,
        }
    }
}

fn parse_bound(text: &str) -> Option<Bound> {
    match text {
        "true" => return Some(Bound::Fixed(Value::Flag(true))),
        "false" => return Some(Bound::Fixed(Value::Flag(false))),
        "baseline" => return Some(Bound::Baseline(1.0)),
        _ => {}
    }
    let number = |s: &str| s.trim().parse::<f64>().ok().filter(|v| v.is_finite());
    match text.split_once('*') {
        Some((factor, base)) if base.trim() == "baseline" => number(factor).map(Bound::Baseline),
        Some(_) => None,
        None => number(text).map(|v| Bound::Fixed(Value::Number(v))),
    }
}

/// An expectation checked: what was measured against what bound.
#[derive(Debug, Clone, Serialize)]
pub struct Checked {
    pub expect: String,
    pub metric: String,
    pub op: Op,
    pub measured: Option<Value>,
    pub bound: Option<Value>,
    pub passed: bool,
    /// Why it could not be checked.
    pub note: Option<String>,
}

impl Checked {
    /// "lost_ticks <= 5: measured 20, bound 5".
    pub fn describe(&self) -> String {
        let measured = self
            .measured
            .map_or_else(|| "nothing".to_string(), |m| m.to_string());
        let bound = self
            .bound
            .map_or_else(|| "-".to_string(), |b| b.to_string());
        let note = self
            .note
            .as_ref()
            .map_or_else(String::new, |n| format!(" ({n})"));
        format!("{}: measured {measured}, bound {bound}{note}", self.expect)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn expectations_parse_and_check() {
        let e = Expectation::parse("lost_ticks <= 5").unwrap();
        assert_eq!((e.metric.as_str(), e.op), ("lost_ticks", Op::AtMost));
        let mut m = Metrics::new();
        m.insert("lost_ticks".into(), Value::Number(3.0));
        assert!(e.check(&m, None).passed);
        m.insert("lost_ticks".into(), Value::Number(6.0));
        let c = e.check(&m, None);
        assert!(!c.passed);
        assert_eq!(c.describe(), "lost_ticks <= 5: measured 6, bound 5");

        let e = Expectation::parse("mse_path<=2 * baseline").unwrap();
        assert_eq!(e.bound, Bound::Baseline(2.0));
        let mut base = Metrics::new();
        base.insert("mse_path".into(), Value::Number(1.0));
        m.insert("mse_path".into(), Value::Number(2.0));
        assert!(e.check(&m, Some(&base)).passed);
        assert!(!e.check(&m, None).passed);

        let e = Expectation::parse("completed = true").unwrap();
        m.insert("completed".into(), Value::Flag(true));
        assert!(e.check(&m, None).passed);
        assert!(Expectation::parse("restarts.controller >= 1").is_ok());
        assert!(Expectation::parse("restarts.nobody >= 1").is_err());
        assert!(Expectation::parse("completed <= true").is_err());
        assert!(Expectation::parse("completed = 1").is_err());
        assert!(Expectation::parse("lost_ticks <= many").is_err());
        assert!(Expectation::parse("lost_ticks").is_err());
        assert!(Expectation::parse("speed <= 1")
            .unwrap_err()
            .contains("unknown metric"));
    }
}

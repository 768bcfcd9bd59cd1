//! The resolved scenario a driver in another language needs, every default applied
//! (`IT2TRACK_SCENARIO_JSON`, docs/interfaces.md), its fingerprint, and how two of them
//! differ, key by key: a remote service whose scenario is not the run's is refused by it.

use super::scenario::Scenario;
use crate::model::robot::RobotShape;
use serde_json::{json, Value};
use sha2::{Digest, Sha256};

/// The resolved scenario as JSON.
pub fn resolved_json(scenario: &Scenario) -> Value {
    let p = scenario.initial_pose;
    let robot = scenario.plant.robot();
    let mut resolved = json!({
        "name": scenario.name,
        "period": scenario.period,
        "steps": scenario.steps,
        "initial_pose": [p.x, p.y, p.theta],
        "plant": scenario.plant,
        "robot": robot,
        "robot_shape": RobotShape::of(&robot, scenario.plant.half_wheelbase),
        "limits": scenario.limits,
    });
    if let Some(estimator) = scenario.estimator {
        resolved["estimator"] = json!(estimator);
    }
    resolved
}

/// SHA-256 (hex) of a resolved scenario's JSON text.
pub fn fingerprint(resolved: &Value) -> String {
    Sha256::digest(resolved.to_string())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// Every key path at which `theirs` differs from `ours`, with both values:
/// `plant.half_wheelbase (the run: 0.1, the remote: 0.12)`. Numbers are compared as
/// doubles, so `1` and `1.0` are the same.
pub fn differences(ours: &Value, theirs: &Value) -> Vec<String> {
    let mut found = Vec::new();
    differ("", ours, theirs, &mut found);
    found
}

fn differ(path: &str, ours: &Value, theirs: &Value, found: &mut Vec<String>) {
    match (ours, theirs) {
        (Value::Object(a), Value::Object(b)) => {
            let mut keys: Vec<&String> = a.keys().chain(b.keys()).collect();
            keys.sort();
            keys.dedup();
            let missing = Value::String("(missing)".into());
            for key in keys {
                let at = match path {
                    "" => key.clone(),
                    _ => format!("{path}.{key}"),
                };
                let (x, y) = (a.get(key), b.get(key));
                differ(&at, x.unwrap_or(&missing), y.unwrap_or(&missing), found);
            }
        }
        (Value::Array(a), Value::Array(b)) if a.len() == b.len() => {
            for (i, (x, y)) in a.iter().zip(b).enumerate() {
                differ(&format!("{path}[{i}]"), x, y, found);
            }
        }
        (Value::Number(a), Value::Number(b)) if a.as_f64() == b.as_f64() => {}
        _ if ours == theirs => {}
        _ => found.push(format!(
            "{} (the run: {ours}, the remote: {theirs})",
            if path.is_empty() {
                "the scenario"
            } else {
                path
            }
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_every_key_path_with_both_values() {
        let run =
            json!({"period": 0.1, "plant": {"half_wheelbase": 0.1, "wheel_scale": [1.0, 1.0]}});
        let remote = json!({"period": 0.1, "plant": {"half_wheelbase": 0.12, "wheel_scale": [1.0, 0.9]}, "extra": 1});
        assert_eq!(
            differences(&run, &remote),
            [
                "extra (the run: \"(missing)\", the remote: 1)",
                "plant.half_wheelbase (the run: 0.1, the remote: 0.12)",
                "plant.wheel_scale[1] (the run: 1.0, the remote: 0.9)",
            ]
        );
        assert!(differences(&run, &run).is_empty());
        assert!(differences(&json!({"a": 1}), &json!({"a": 1.0})).is_empty());
        assert_eq!(differences(&json!([1]), &json!([1, 2])).len(), 1);
    }

    #[test]
    fn a_scenario_and_its_fingerprint() {
        let star = Scenario::load("paper/star").unwrap();
        let resolved = resolved_json(&star);
        assert_eq!(resolved["plant"]["half_wheelbase"], 0.1);
        assert_eq!(fingerprint(&resolved), fingerprint(&resolved_json(&star)));
        let mut other = star.clone();
        other.plant.half_wheelbase = 0.12;
        assert_ne!(fingerprint(&resolved), fingerprint(&resolved_json(&other)));
        let found = differences(&resolved, &resolved_json(&other));
        assert_eq!(
            found[0],
            "plant.half_wheelbase (the run: 0.1, the remote: 0.12)"
        );
        // The robot's shape follows from the wheelbase: its lengths differ too.
        assert!(
            found[1..].iter().all(|d| d.starts_with("robot_shape.")),
            "{found:?}"
        );
        assert_eq!(found.len(), 7, "{found:?}");
    }
}

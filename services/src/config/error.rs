//! Config errors: every one names the file, the full key path and the problem in words.

use serde::de::DeserializeOwned;

/// A problem with a config file, naming the file, the key and what is wrong.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{file}: {key}: {problem}")]
pub struct ConfigError {
    pub file: String,
    pub key: String,
    pub problem: String,
}

impl ConfigError {
    pub fn new(file: &str, key: &str, problem: impl Into<String>) -> Self {
        ConfigError {
            file: file.to_string(),
            key: key.to_string(),
            problem: problem.into(),
        }
    }
}

/// A problem at a key, before the file it belongs to is known.
#[derive(Debug, Clone, PartialEq)]
pub struct KeyProblem {
    pub key: String,
    pub problem: String,
}

impl KeyProblem {
    pub fn new(key: &str, problem: impl Into<String>) -> Self {
        KeyProblem {
            key: key.to_string(),
            problem: problem.into(),
        }
    }

    pub fn in_file(self, file: &str) -> ConfigError {
        ConfigError {
            file: file.to_string(),
            key: self.key,
            problem: self.problem,
        }
    }
}

impl From<(&'static str, String)> for KeyProblem {
    fn from((key, problem): (&'static str, String)) -> Self {
        KeyProblem::new(key, problem)
    }
}

/// Checks that `section` (at `path`, a `what` such as "star trajectory") sets no key but
/// `kind` and the `allowed` ones.
pub fn only_keys<S: serde::Serialize>(
    section: &S,
    path: &str,
    what: &str,
    allowed: &[&str],
) -> Result<(), KeyProblem> {
    let table = toml::Table::try_from(section).map_err(|e| KeyProblem::new(path, e.to_string()))?;
    match table
        .keys()
        .find(|k| k.as_str() != "kind" && !allowed.contains(&k.as_str()))
    {
        Some(key) => Err(KeyProblem::new(
            &format!("{path}.{key}"),
            if allowed.is_empty() {
                format!("not a key of the {what}, which takes none")
            } else {
                format!("not a key of the {what} (its keys: {})", allowed.join(", "))
            },
        )),
        None => Ok(()),
    }
}

/// A whole-number setting's accepted range; the validator and the type error both say it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Whole {
    pub min: u64,
    pub max: u64,
}

impl Whole {
    pub const fn new(min: u64, max: u64) -> Self {
        Whole { min, max }
    }

    pub const fn of(range: std::ops::RangeInclusive<u64>) -> Self {
        Whole::new(*range.start(), *range.end())
    }

    /// "a whole number from 1 to 10,000,000".
    pub fn describe(&self) -> String {
        format!(
            "a whole number from {} to {}",
            thousands(self.min),
            thousands(self.max)
        )
    }

    /// The value if it lies in the range, else the problem.
    pub fn check(&self, value: u64) -> Result<u64, String> {
        if (self.min..=self.max).contains(&value) {
            Ok(value)
        } else {
            Err(format!("must be {} (got {value})", self.describe()))
        }
    }
}

fn thousands(v: u64) -> String {
    let digits = v.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// Where a key path (array indices and service names as `*`) takes a whole number in a range.
pub type RangeTable = &'static [(&'static str, Whole)];

/// Parses `text` (from `file`) as `T`. `ranges` describes the whole-number keys, so that a
/// value of the wrong type is told what is expected.
pub fn parse<T: DeserializeOwned>(
    text: &str,
    file: &str,
    ranges: RangeTable,
) -> Result<T, ConfigError> {
    let deserializer = toml::Deserializer::parse(text).map_err(|e| {
        let at = e.span().map_or(0, |s| s.start);
        let problem = match e.message().trim() {
            "duplicate key" => "defined twice".to_string(),
            other => other.to_string(),
        };
        ConfigError::new(file, &key_at(text, at), located(problem, text, Some(at)))
    })?;
    serde_path_to_error::deserialize(deserializer).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let (key, problem) = explain(&path, inner.message().trim(), ranges);
        let at = inner.span().map(|s| s.start);
        ConfigError::new(file, &key, located(problem, text, at))
    })
}

fn located(problem: String, text: &str, at: Option<usize>) -> String {
    match at {
        Some(at) => format!(
            "{problem} (line {})",
            text[..at.min(text.len())].matches('\n').count() + 1
        ),
        None => problem,
    }
}

/// The key at byte `at`: the table header of its line, or the enclosing table and the key
/// before the line's `=` (an array of tables counted from 0).
fn key_at(text: &str, at: usize) -> String {
    let at = at.min(text.len());
    let line_start = text[..at].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    if let Some(header) = header_name(line) {
        return header;
    }
    let table = text[..line_start]
        .lines()
        .rev()
        .find_map(|l| header_name(l.trim()).map(|h| (h, l.trim().starts_with("[["))));
    let key = line
        .split_once('=')
        .map(|(k, _)| k.trim().trim_matches('"').to_string())
        .filter(|k| !k.is_empty());
    let table = table.map(|(name, array)| {
        if !array {
            return name;
        }
        let header = format!("[[{name}]]");
        let index = text[..line_start]
            .lines()
            .filter(|l| l.trim() == header)
            .count();
        format!("{name}[{}]", index.saturating_sub(1))
    });
    match (table, key) {
        (Some(t), Some(k)) => format!("{t}.{k}"),
        (Some(t), None) => t,
        (None, Some(k)) => k,
        (None, None) => "toml".to_string(),
    }
}

fn header_name(line: &str) -> Option<String> {
    let inner = line
        .strip_prefix("[[")
        .and_then(|l| l.split("]]").next())
        .or_else(|| line.strip_prefix('[').and_then(|l| l.split(']').next()))?;
    Some(inner.trim().replace([' ', '"'], ""))
}

fn join(path: &str, key: &str) -> String {
    if path.is_empty() || path == "." {
        key.to_string()
    } else {
        format!("{path}.{key}")
    }
}

/// The names serde puts in backticks, in order.
fn quoted(message: &str) -> Vec<&str> {
    message.split('`').skip(1).step_by(2).collect()
}

/// The key and the problem in words, from serde's message at `path`.
fn explain(path: &str, message: &str, ranges: RangeTable) -> (String, String) {
    let names = quoted(message);
    if let Some(rest) = message.strip_prefix("missing field ") {
        let field = rest.trim_matches('`');
        return (join(path, field), "missing (required)".into());
    }
    if message.starts_with("unknown field") {
        let field = names.first().copied().unwrap_or("?");
        // The path already ends at the unknown key.
        let key = if path == field || path.ends_with(&format!(".{field}")) {
            path.to_string()
        } else {
            join(path, field)
        };
        let known = if names.len() > 1 {
            format!(" (keys here: {})", names[1..].join(", "))
        } else {
            String::new()
        };
        return (key, format!("unknown key{known}"));
    }
    if message.starts_with("unknown variant") {
        let value = names.first().copied().unwrap_or("?");
        return (
            path.to_string(),
            format!(
                "unknown value {value:?} (choices: {})",
                names[1..].join(", ")
            ),
        );
    }
    if let Some(rest) = message.strip_prefix("invalid length ") {
        let (got, expected) = rest.split_once(", expected ").unwrap_or((rest, "?"));
        let expected = expected
            .strip_prefix("an array of length ")
            .map_or(expected.to_string(), |n| format!("an array of {n} values"));
        return (
            path.to_string(),
            format!("expected {expected}, got {got} values"),
        );
    }
    if message.starts_with("data did not match any variant of untagged enum") {
        let what = match message.rsplit(' ').next() {
            Some("GainsRef") => {
                "the name of an embedded gain set, the path of a gain file, or a table of gains"
            }
            Some("StartPoint") => "the name or path of a gain set, or an array of numbers",
            _ => "another kind of value",
        };
        return (path.to_string(), format!("expected {what}"));
    }
    let typed = message
        .strip_prefix("invalid type: ")
        .or_else(|| message.strip_prefix("invalid value: "));
    if let Some((got, expected)) = typed.and_then(|t| t.split_once(", expected ")) {
        let expected = ranges
            .iter()
            .find(|(pattern, _)| matches_pattern(pattern, path))
            .map_or_else(|| in_words(expected), |(_, range)| range.describe());
        return (
            path.to_string(),
            format!("expected {expected}, got {}", value_in_words(got)),
        );
    }
    (path.to_string(), message.to_string())
}

/// Whether `path` (`faults[3].tick`, `services.plant.deadline_ms`) fits `pattern`, in which
/// `*` stands for one service name or one array index.
fn matches_pattern(pattern: &str, path: &str) -> bool {
    let normal = |p: &str| -> Vec<String> {
        p.split('.')
            .flat_map(|part| {
                let mut pieces = vec![];
                let (name, index) = part.split_once('[').unwrap_or((part, ""));
                pieces.push(name.to_string());
                if !index.is_empty() {
                    pieces.push(format!("[{index}"));
                }
                pieces
            })
            .collect()
    };
    let (pattern, path) = (normal(pattern), normal(path));
    pattern.len() == path.len()
        && pattern.iter().zip(&path).all(|(a, b)| {
            a == b || (a == "*" && !b.starts_with('[')) || (a == "[*]" && b.starts_with('['))
        })
}

fn in_words(expected: &str) -> String {
    match expected {
        "u8" | "u16" | "u32" | "u64" | "usize" => "a whole number, 0 or more".into(),
        "i8" | "i16" | "i32" | "i64" | "isize" => "a whole number".into(),
        "f32" | "f64" => "a number".into(),
        "a boolean" => "true or false".into(),
        "a string" | "a borrowed string" => "a string in quotes".into(),
        "a sequence" => "an array".into(),
        "a map" => "a table".into(),
        other if other.starts_with("struct ") || other.starts_with("enum ") => "a table".into(),
        other if other.starts_with("an array of length ") => {
            format!(
                "an array of {} values",
                &other["an array of length ".len()..]
            )
        }
        other => other.to_string(),
    }
}

fn value_in_words(got: &str) -> String {
    let inner = quoted(got).first().map(|s| s.to_string());
    if let Some(s) = got.strip_prefix("string ") {
        return format!("the string {s}");
    }
    match (got.split(' ').next(), inner) {
        (Some("integer"), Some(v)) => v,
        (Some("floating"), Some(v)) => v.to_lowercase(),
        (Some("boolean"), Some(v)) => v,
        (Some("map"), _) => "a table".into(),
        (Some("sequence"), _) => "an array".into(),
        _ => got.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_found_from_the_line_of_a_syntax_error() {
        let text = "[scenario]\nsteps = 3\n[[faults]]\ntick = 1\n[[faults]]\ntick = = 2\n";
        assert_eq!(key_at(text, text.find("= = 2").unwrap()), "faults[1].tick");
        assert_eq!(key_at(text, 2), "scenario");
        assert_eq!(key_at(text, text.find("steps").unwrap()), "scenario.steps");
    }

    #[test]
    fn patterns_stand_for_names_and_indices() {
        assert!(matches_pattern(
            "services.*.deadline_ms",
            "services.plant.deadline_ms"
        ));
        assert!(matches_pattern("faults[*].tick", "faults[12].tick"));
        assert!(!matches_pattern("faults[*].tick", "faults.tick"));
        assert_eq!(thousands(10_000_000), "10,000,000");
        assert_eq!(thousands(999), "999");
    }
}

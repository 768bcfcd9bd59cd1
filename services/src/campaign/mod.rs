//! Fault-injection campaigns: a base scenario, a clock, and cases that add process faults,
//! data faults or replaced services to it, each with expectations over its result. Sweeps
//! generate cases over services, fault kinds and (seeded) ticks. Everything is checked here,
//! before anything runs.

pub mod expect;

use crate::config::error::{parse, ConfigError, RangeTable, Whole};
use crate::config::scenario::Scenario;
use crate::config::source::{Origin, CAMPAIGNS, GAINS, SCENARIOS};
use crate::config::supervision::FaultAction;
use crate::model::disturbance::{DataFaultKind, FaultSignal};
use expect::Expectation;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Longest a case may run before it is stopped and failed.
pub const CASE_TIMEOUT_S: Whole = Whole::new(1, 86_400);
/// Random ticks one sweep row may draw.
pub const RANDOM_TICKS: Whole = Whole::new(1, 10_000);

const RANGES: RangeTable = &[
    ("campaign.case_timeout_s", CASE_TIMEOUT_S),
    ("campaign.tick_ms", Whole::new(1, 60_000)),
    ("campaign.steps", Whole::new(1, 10_000_000)),
    ("campaign.tick_deadline_ms", Whole::new(1, 3_600_000)),
    ("case[*].faults[*].tick", Whole::new(1, 10_000_000)),
    ("case[*].faults[*].seed", Whole::new(0, u64::MAX)),
    ("sweep[*].random_ticks", RANDOM_TICKS),
    ("sweep[*].fault_ticks", Whole::new(1, 1_000_000)),
    ("sweep[*].seed", Whole::new(0, u64::MAX)),
];

/// How the pipeline's clock runs the cases.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Clock {
    /// The next tick when the last is done: bit-identical results.
    #[default]
    Lockstep,
    /// Ticks on a schedule of `tick_ms` (the scenario's period if not given).
    Paced,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CampaignFile {
    campaign: Header,
    #[serde(default)]
    case: Vec<CaseSpec>,
    #[serde(default)]
    sweep: Vec<SweepSpec>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct Header {
    name: String,
    scenario: String,
    gains: Option<String>,
    #[serde(default)]
    clock: Clock,
    tick_ms: Option<u64>,
    steps: Option<u64>,
    tick_deadline_ms: Option<u64>,
    #[serde(default = "default_case_timeout_s")]
    case_timeout_s: u64,
}

fn default_case_timeout_s() -> u64 {
    600
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseSpec {
    name: String,
    #[serde(default)]
    faults: Vec<CaseFault>,
    #[serde(default)]
    data_faults: Vec<toml::Table>,
    #[serde(default)]
    services: toml::Table,
    #[serde(default)]
    expect: Vec<String>,
}

/// A process fault at `tick`, or at a tick drawn from `seed`.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct CaseFault {
    service: String,
    action: FaultAction,
    tick: Option<u64>,
    seed: Option<u64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepSpec {
    name: String,
    #[serde(default)]
    services: Vec<String>,
    #[serde(default)]
    actions: Vec<FaultAction>,
    #[serde(default)]
    signals: Vec<FaultSignal>,
    #[serde(default)]
    kinds: Vec<DataFaultKind>,
    #[serde(default = "one_tick")]
    fault_ticks: u64,
    #[serde(default)]
    ticks: Vec<u64>,
    random_ticks: Option<u64>,
    #[serde(default)]
    seed: u64,
    #[serde(default)]
    expect: Vec<String>,
}

fn one_tick() -> u64 {
    1
}

/// A campaign, checked and expanded into its cases.
#[derive(Debug, Clone)]
pub struct Campaign {
    pub name: String,
    /// Where it came from, for messages.
    pub source: String,
    /// The base scenario, as named.
    pub scenario: String,
    /// `--gains` for every run: a file's absolute path or an embedded set's name.
    pub gains: Option<String>,
    pub clock: Clock,
    pub tick_ms: Option<u64>,
    pub case_timeout_s: u64,
    /// The base scenario's TOML, run once as the baseline.
    pub baseline: String,
    pub cases: Vec<Case>,
}

/// One case: its scenario (the base with the case's additions) and what must hold.
#[derive(Debug, Clone)]
pub struct Case {
    pub name: String,
    pub scenario: String,
    pub expectations: Vec<Expectation>,
}

impl Campaign {
    /// A campaign named on the command line: a file, or an embedded campaign's name.
    pub fn load(path_or_name: &str) -> Result<Campaign, ConfigError> {
        let located = CAMPAIGNS.locate_arg(path_or_name, "campaign")?;
        Campaign::parse(&located.text, &located.origin)
    }

    fn parse(text: &str, origin: &Origin) -> Result<Campaign, ConfigError> {
        let label = origin.label();
        let fail = |key: &str, problem: String| ConfigError::new(&label, key, problem);
        let file: CampaignFile = parse(text, &label, RANGES)?;
        let h = &file.campaign;
        CASE_TIMEOUT_S
            .check(h.case_timeout_s)
            .map_err(|p| fail("campaign.case_timeout_s", p))?;
        if h.tick_ms.is_some() && h.clock != Clock::Paced {
            return Err(fail(
                "campaign.tick_ms",
                "only a paced clock takes it (clock = \"paced\")".into(),
            ));
        }
        // The base scenario's own errors name its file.
        Scenario::locate(&h.scenario, origin.dir(), &label, "campaign.scenario")?;
        let located = SCENARIOS.locate(&h.scenario, origin.dir(), &label, "campaign.scenario")?;
        let mut base: toml::Table = toml::from_str(&located.text)
            .map_err(|e| fail("campaign.scenario", format!("not TOML: {e}")))?;
        if let Origin::File(path) = &located.origin {
            anchor_files(&mut base, path.parent().unwrap_or(Path::new(".")));
        }
        for (key, value) in [("steps", h.steps), ("tick_deadline_ms", h.tick_deadline_ms)] {
            if let Some(v) = value {
                section(&mut base, "scenario").insert(key.into(), toml::Value::from(v as i64));
            }
        }
        let baseline =
            toml::to_string(&base).map_err(|e| fail("campaign.scenario", e.to_string()))?;
        let scenario = Scenario::from_toml(&baseline, "").map_err(|e| ConfigError {
            file: label.clone(),
            key: e.key.replace("scenario.", "campaign."),
            problem: e.problem,
        })?;
        let gains = match &h.gains {
            None => None,
            Some(name) => Some(gains_arg(name, origin, &label)?),
        };
        let counts = BaseCounts::of(&base);
        let mut cases = Vec::new();
        for (i, spec) in file.case.iter().enumerate() {
            let at = format!("case[{i}]");
            let additions = Additions {
                faults: case_faults(spec, &at, scenario.steps, &label)?,
                data_faults: spec.data_faults.clone(),
                services: spec.services.clone(),
            };
            cases.push(case(
                &label,
                &at,
                &spec.name,
                &spec.expect,
                &base,
                counts,
                additions,
            )?);
        }
        for (i, sweep) in file.sweep.iter().enumerate() {
            let at = format!("sweep[{i}]");
            for (name, additions) in
                expand(sweep, &at, scenario.steps).map_err(|(k, p)| fail(&k, p))?
            {
                cases.push(case(
                    &label,
                    &at,
                    &name,
                    &sweep.expect,
                    &base,
                    counts,
                    additions,
                )?);
            }
        }
        if cases.is_empty() {
            return Err(fail(
                "case",
                "the campaign has no [[case]] and no [[sweep]]".into(),
            ));
        }
        for (i, c) in cases.iter().enumerate() {
            if let Some(j) = cases[..i].iter().position(|o| o.name == c.name) {
                return Err(fail(
                    "case",
                    format!("two cases are named {:?} (cases {j} and {i})", c.name),
                ));
            }
        }
        Ok(Campaign {
            name: h.name.clone(),
            source: label,
            scenario: h.scenario.clone(),
            gains,
            clock: h.clock,
            tick_ms: h.tick_ms,
            case_timeout_s: h.case_timeout_s,
            baseline,
            cases,
        })
    }

    /// True if any expectation compares with the baseline.
    pub fn uses_baseline(&self) -> bool {
        self.cases
            .iter()
            .any(|c| c.expectations.iter().any(Expectation::uses_baseline))
    }
}

/// Makes the files a scenario names relative to itself absolute, so that the case scenarios,
/// written elsewhere, find them.
fn anchor_files(scenario: &mut toml::Table, dir: &Path) {
    for (table, key) in [("trajectory", "file"), ("controller", "gains")] {
        let value = scenario
            .get_mut(table)
            .and_then(|t| t.get_mut(key))
            .and_then(|v| match v {
                toml::Value::String(s) => Some(s),
                _ => None,
            });
        if let Some(name) = value {
            if let Ok(path) = dir.join(&*name).canonicalize() {
                if path.is_file() {
                    *name = path.display().to_string();
                }
            }
        }
    }
}

/// What a case adds to the base scenario.
struct Additions {
    faults: Vec<(String, FaultAction, u64)>,
    data_faults: Vec<toml::Table>,
    services: toml::Table,
}

/// A case's process faults, each at its tick or at a random tick drawn from its seed.
fn case_faults(
    spec: &CaseSpec,
    at: &str,
    steps: u64,
    label: &str,
) -> Result<Vec<(String, FaultAction, u64)>, ConfigError> {
    let mut faults = Vec::new();
    for (j, f) in spec.faults.iter().enumerate() {
        let tick = match (f.tick, f.seed) {
            (Some(tick), None) => tick,
            (None, Some(seed)) => random_ticks(seed, 1, steps)[0],
            _ => {
                return Err(ConfigError::new(
                    label,
                    &format!("{at}.faults[{j}]"),
                    "give tick or seed (a random tick), one of them",
                ))
            }
        };
        faults.push((f.service.clone(), f.action, tick));
    }
    Ok(faults)
}

/// The `--gains` argument of the campaign's gain set: an absolute path, or an embedded name.
fn gains_arg(name: &str, origin: &Origin, label: &str) -> Result<String, ConfigError> {
    let gains = GAINS.locate(name, origin.dir(), label, "campaign.gains")?;
    Ok(match gains.origin {
        Origin::File(path) => path.canonicalize().unwrap_or(path).display().to_string(),
        Origin::Embedded(_) => name.to_string(),
    })
}

/// How many faults the base scenario has already, so that a case's errors count its own.
#[derive(Clone, Copy)]
struct BaseCounts {
    faults: usize,
    data_faults: usize,
}

impl BaseCounts {
    fn of(base: &toml::Table) -> BaseCounts {
        let len = |v: Option<&toml::Value>| v.and_then(|v| v.as_array()).map_or(0, |a| a.len());
        BaseCounts {
            faults: len(base.get("faults")),
            data_faults: len(base.get("disturbance").and_then(|d| d.get("data_faults"))),
        }
    }
}

fn section<'a>(table: &'a mut toml::Table, key: &str) -> &'a mut toml::Table {
    let entry = table
        .entry(key)
        .or_insert_with(|| toml::Value::Table(toml::Table::new()));
    if !entry.is_table() {
        *entry = toml::Value::Table(toml::Table::new());
    }
    entry.as_table_mut().expect("made a table above")
}

fn array<'a>(table: &'a mut toml::Table, key: &str) -> &'a mut Vec<toml::Value> {
    let entry = table
        .entry(key)
        .or_insert_with(|| toml::Value::Array(Vec::new()));
    if !entry.is_array() {
        *entry = toml::Value::Array(Vec::new());
    }
    entry.as_array_mut().expect("made an array above")
}

/// The case `name` (from `at` of `file`): the base with `additions`, checked as a scenario.
fn case(
    file: &str,
    at: &str,
    name: &str,
    expect: &[String],
    base: &toml::Table,
    counts: BaseCounts,
    additions: Additions,
) -> Result<Case, ConfigError> {
    let mut table = base.clone();
    for (service, action, tick) in additions.faults {
        let mut fault = toml::Table::new();
        fault.insert("service".into(), service.into());
        fault.insert(
            "action".into(),
            toml::Value::try_from(action).expect("an enum name"),
        );
        fault.insert("tick".into(), toml::Value::from(tick as i64));
        array(&mut table, "faults").push(fault.into());
    }
    for fault in additions.data_faults {
        array(section(&mut table, "disturbance"), "data_faults").push(fault.into());
    }
    for (service, spec) in additions.services {
        section(&mut table, "services").insert(service, spec);
    }
    let scenario = toml::to_string(&table)
        .map_err(|e| ConfigError::new(file, at, format!("cannot write its scenario: {e}")))?;
    Scenario::from_toml(&scenario, "").map_err(|e| ConfigError {
        file: file.to_string(),
        key: case_key(at, name, &e.key, counts),
        problem: e.problem,
    })?;
    let expectations = expect
        .iter()
        .enumerate()
        .map(|(k, text)| {
            Expectation::parse(text)
                .map_err(|p| ConfigError::new(file, &format!("{at}.expect[{k}]"), p))
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Case {
        name: name.to_string(),
        scenario,
        expectations,
    })
}

/// A scenario key of a case's scenario as a key of the campaign file.
fn case_key(at: &str, name: &str, key: &str, counts: BaseCounts) -> String {
    let shifted = |rest: &str, own: &str, offset: usize| -> Option<String> {
        let (index, tail) = rest.strip_prefix('[')?.split_once(']')?;
        let index: usize = index.parse().ok()?;
        let index = index.checked_sub(offset)?;
        Some(format!("{at}.{own}[{index}]{tail}"))
    };
    let mapped = if let Some(rest) = key.strip_prefix("disturbance.data_faults") {
        shifted(rest, "data_faults", counts.data_faults)
    } else if let Some(rest) = key.strip_prefix("faults") {
        shifted(rest, "faults", counts.faults)
    } else {
        key.strip_prefix("services.")
            .map(|rest| format!("{at}.services.{rest}"))
    };
    mapped.unwrap_or_else(|| format!("{at} ({name}) {key}"))
}

/// `count` distinct ticks in 1..steps drawn from `seed`, in order.
fn random_ticks(seed: u64, count: u64, steps: u64) -> Vec<u64> {
    let span = steps.saturating_sub(1).max(1) as usize;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut ticks: Vec<u64> = rand::seq::index::sample(&mut rng, span, (count as usize).min(span))
        .into_iter()
        .map(|t| t as u64 + 1)
        .collect();
    ticks.sort_unstable();
    ticks
}

/// A sweep's cases: each service x action (process faults) or each signal x kind (data
/// faults), at each tick, the ticks given or drawn per row from the seed.
fn expand(
    sweep: &SweepSpec,
    at: &str,
    steps: u64,
) -> Result<Vec<(String, Additions)>, (String, String)> {
    let process = !sweep.services.is_empty() || !sweep.actions.is_empty();
    let data = !sweep.signals.is_empty() || !sweep.kinds.is_empty();
    let fail = |key: &str, problem: &str| Err((format!("{at}.{key}"), problem.to_string()));
    if process == data {
        return fail(
            "services",
            "give services (process faults) or signals and kinds (data faults), not both",
        );
    }
    if data && (sweep.signals.is_empty() || sweep.kinds.is_empty()) {
        return fail("signals", "a data-fault sweep needs both signals and kinds");
    }
    if process && sweep.services.is_empty() {
        return fail("services", "a process-fault sweep needs services");
    }
    let ticks_for = |row: u64| -> Result<Vec<u64>, (String, String)> {
        match (sweep.ticks.is_empty(), sweep.random_ticks) {
            (false, None) => Ok(sweep.ticks.clone()),
            (true, Some(n)) => {
                let n = RANDOM_TICKS
                    .check(n)
                    .map_err(|p| (format!("{at}.random_ticks"), p))?;
                Ok(random_ticks(sweep.seed.wrapping_add(row), n, steps))
            }
            _ => Err((
                format!("{at}.ticks"),
                "give ticks or random_ticks, one of them".to_string(),
            )),
        }
    };
    let mut cases = Vec::new();
    if process {
        let actions = if sweep.actions.is_empty() {
            vec![FaultAction::Kill]
        } else {
            sweep.actions.clone()
        };
        let mut row = 0;
        for service in &sweep.services {
            for action in &actions {
                let verb = toml::Value::try_from(action).expect("an enum name");
                let verb = verb.as_str().unwrap_or("fault");
                for tick in ticks_for(row)? {
                    cases.push((
                        format!("{}/{verb}-{service}-at-{tick}", sweep.name),
                        Additions {
                            faults: vec![(service.clone(), *action, tick)],
                            data_faults: Vec::new(),
                            services: toml::Table::new(),
                        },
                    ));
                }
                row += 1;
            }
        }
    } else {
        let mut row = 0;
        for signal in &sweep.signals {
            for kind in &sweep.kinds {
                for tick in ticks_for(row)? {
                    let mut fault = toml::Table::new();
                    fault.insert("signal".into(), signal.name().into());
                    fault.insert("kind".into(), kind.name().into());
                    fault.insert("from_tick".into(), toml::Value::from(tick as i64));
                    fault.insert("ticks".into(), toml::Value::from(sweep.fault_ticks as i64));
                    cases.push((
                        format!("{}/{}-{}-at-{tick}", sweep.name, kind.name(), signal.name()),
                        Additions {
                            faults: Vec::new(),
                            data_faults: vec![fault],
                            services: toml::Table::new(),
                        },
                    ));
                }
                row += 1;
            }
        }
    }
    Ok(cases)
}

/// The directory a case's run is written to, under the campaign's: its number and name.
pub fn case_dir(out: &Path, index: usize, name: &str) -> std::path::PathBuf {
    let safe: String = name
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '-'
            }
        })
        .collect();
    out.join(format!("{index:03}-{safe}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn from_text(text: &str) -> Result<Campaign, ConfigError> {
        Campaign::parse(text, &Origin::File("c.toml".into()))
    }

    const HEAD: &str = "[campaign]\nname = \"t\"\nscenario = \"paper/star\"\nsteps = 100\n";

    #[test]
    fn a_sweep_expands_to_every_service_at_seeded_ticks() {
        let c = from_text(&format!(
            "{HEAD}[[sweep]]\nname = \"kill\"\nservices = [\"plant\", \"logger\"]\nrandom_ticks = 3\nseed = 7\n"
        ))
        .unwrap();
        assert_eq!(c.cases.len(), 6);
        assert!(c.cases[0].name.starts_with("kill/kill-plant-at-"));
        assert!(c.cases[3].name.starts_with("kill/kill-logger-at-"));
        let again = from_text(&format!(
            "{HEAD}[[sweep]]\nname = \"kill\"\nservices = [\"plant\", \"logger\"]\nrandom_ticks = 3\nseed = 7\n"
        ))
        .unwrap();
        let names = |c: &Campaign| c.cases.iter().map(|c| c.name.clone()).collect::<Vec<_>>();
        assert_eq!(names(&c), names(&again), "seeded");
        for case in &c.cases {
            let tick: u64 = case.name.rsplit('-').next().unwrap().parse().unwrap();
            assert!((1..100).contains(&tick));
            assert!(
                case.scenario.contains(&format!("tick = {tick}")),
                "{}",
                case.scenario
            );
        }
    }

    #[test]
    fn a_data_sweep_crosses_signals_kinds_and_ticks() {
        let c = from_text(&format!(
            "{HEAD}[[sweep]]\nname = \"d\"\nsignals = [\"pose\", \"wheels\"]\nkinds = [\"nan\", \"drop\", \"stuck\"]\nticks = [10, 20]\nfault_ticks = 2\n"
        ))
        .unwrap();
        assert_eq!(c.cases.len(), 12);
        assert_eq!(c.cases[0].name, "d/nan-pose-at-10");
        assert!(c.cases[0].scenario.contains("ticks = 2"));
    }

    #[test]
    fn a_file_scenarios_own_files_are_found_from_the_cases() {
        let dir = std::env::temp_dir().join(format!("it2track-campaign-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let (_, star) = SCENARIOS.embedded("paper/star").unwrap();
        let (_, table2) = GAINS.embedded("table2").unwrap();
        std::fs::write(dir.join("gains.toml"), table2).unwrap();
        std::fs::write(
            dir.join("base.toml"),
            star.replace("gains = \"table2\"", "gains = \"gains.toml\""),
        )
        .unwrap();
        let file = dir.join("c.toml");
        std::fs::write(
            &file,
            "[campaign]\nname = \"t\"\nscenario = \"base.toml\"\n[[case]]\nname = \"a\"\n",
        )
        .unwrap();
        let c = Campaign::load(file.to_str().unwrap()).unwrap();
        let gains = dir.join("gains.toml").canonicalize().unwrap();
        assert!(c.cases[0]
            .scenario
            .contains(&format!("gains = \"{}\"", gains.display())));
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn bad_campaigns_name_the_key() {
        let err = |body: &str| from_text(&format!("{HEAD}{body}")).unwrap_err().to_string();
        assert_eq!(
            err("[[case]]\nname = \"a\"\nfaults = [{ service = \"plant\", action = \"kill\", tick = 500 }]\n"),
            "c.toml: case[0].faults[0].tick: must be a whole number from 1 to 100 (got 500): the ticks of the episode, up to steps"
        );
        assert!(err("[[case]]\nname = \"a\"\nexpect = [\"lost <= 1\"]\n")
            .starts_with("c.toml: case[0].expect[0]: \"lost <= 1\": unknown metric"));
        assert!(err(
            "[[case]]\nname = \"a\"\nfaults = [{ service = \"plant\", action = \"kill\" }]\n"
        )
        .contains("case[0].faults[0]: give tick or seed"));
        assert!(err("[[case]]\nname = \"a\"\ndata_faults = [{ signal = \"pose\", kind = \"nan\", from_tick = 5, delay_ticks = 2 }]\n")
            .contains("case[0].data_faults[0].delay_ticks"));
        assert!(
            err("[[case]]\nname = \"a\"\nservices = { nobody = { external = true } }\n")
                .contains("case[0].services.nobody")
        );
        assert!(err("[[sweep]]\nname = \"s\"\nservices = [\"plant\"]\n")
            .contains("sweep[0].ticks: give ticks or random_ticks"));
        assert!(err("[[case]]\nname = \"a\"\n[[case]]\nname = \"a\"\n")
            .contains("two cases are named \"a\""));
        assert!(err("").contains("no [[case]] and no [[sweep]]"));
        assert!(from_text(
            "[campaign]\nname = \"t\"\nscenario = \"nosuch\"\n[[case]]\nname = \"a\"\n"
        )
        .unwrap_err()
        .to_string()
        .contains("campaign.scenario: no file"));
    }
}

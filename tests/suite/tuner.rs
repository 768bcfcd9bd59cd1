//! The tuner: its algorithms on standard test functions, determinism across workers and
//! resumes, interruption, and bad configs.

use crate::cli::{it2track, scratch_dir, stdout_json};
use it2track_services::config::gain_file::GainFile;
use it2track_services::sim::simulate;
use it2track_services::tune::config::Tuning;
use it2track_services::tune::optimize::{
    Algorithm, Boundary, Optimizer, Schedule, SearchBox, Settings,
};
use serde_json::Value;
use std::path::Path;
use std::process::{Command, Stdio};

type TestFunction = fn(&[f64]) -> f64;

fn sphere(x: &[f64]) -> f64 {
    x.iter().map(|v| v * v).sum()
}

fn rastrigin(x: &[f64]) -> f64 {
    10.0 * x.len() as f64
        + x.iter()
            .map(|v| v * v - 10.0 * (2.0 * std::f64::consts::PI * v).cos())
            .sum::<f64>()
}

fn ackley(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let squares = x.iter().map(|v| v * v).sum::<f64>() / n;
    let cosines = x
        .iter()
        .map(|v| (2.0 * std::f64::consts::PI * v).cos())
        .sum::<f64>()
        / n;
    -20.0 * (-0.2 * squares.sqrt()).exp() - cosines.exp() + 20.0 + std::f64::consts::E
}

fn firefly(schedule: Schedule) -> Algorithm {
    Algorithm::Firefly {
        schedule,
        gamma: 1.0,
        alpha: 0.5,
        beta0: None,
        beta_min: None,
        alpha_decay: None,
    }
}

/// Minimises `f` in 5 dimensions, 20 candidates x 300 generations, over `[-r, r]`.
fn minimise(algorithm: Algorithm, f: TestFunction, r: f64, seed: u64) -> f64 {
    let space = SearchBox {
        init: [-r, r],
        bounds: [-r, r],
        boundary: Boundary::Clip,
    };
    let mut opt = Optimizer::new(
        Settings {
            algorithm,
            space,
            dimension: 5,
            population_size: 20,
            generations: 300,
            seed,
        },
        Vec::new(),
    )
    .unwrap();
    while let Some(batch) = opt.ask() {
        let costs: Vec<f64> = batch.iter().map(|x| f(x)).collect();
        opt.tell(&costs).unwrap();
    }
    opt.best().unwrap().1
}

#[test]
fn firefly_finds_the_optimum_of_standard_test_functions() {
    // Documented tolerances (docs/tuning.md, "Is the firefly worth it?"): the worst of three
    // seeds, 5-D, 20 x 300 evaluations. Rastrigin's tolerance admits a few unit local minima;
    // random search with the same budget must do clearly worse on each function.
    let cases: [(&str, TestFunction, f64, f64); 3] = [
        ("sphere", sphere, 5.12, 1e-5),
        ("rastrigin", rastrigin, 5.12, 6.0),
        ("ackley", ackley, 32.0, 1e-2),
    ];
    for (name, f, r, tolerance) in cases {
        let worst = |algorithm: Algorithm| {
            (1..=3)
                .map(|seed| minimise(algorithm, f, r, seed))
                .fold(0.0f64, f64::max)
        };
        let fa = worst(firefly(Schedule::Yang));
        let random = worst(Algorithm::Random);
        println!("{name}: firefly-yang {fa:.3e}, random {random:.3e} (worst of 3 seeds)");
        assert!(fa <= tolerance, "{name}: {fa} > {tolerance}");
        assert!(fa < random / 2.0, "{name}: firefly {fa} vs random {random}");
    }
}

#[test]
fn every_algorithm_improves_on_its_initial_population() {
    for algorithm in [
        firefly(Schedule::Yang),
        firefly(Schedule::Paper),
        Algorithm::DifferentialEvolution {
            weight: 0.5,
            crossover: 0.9,
        },
        Algorithm::Random,
    ] {
        let space = SearchBox {
            init: [-5.12, 5.12],
            bounds: [-5.12, 5.12],
            boundary: Boundary::Reflect,
        };
        let mut opt = Optimizer::new(
            Settings {
                algorithm,
                space,
                dimension: 5,
                population_size: 20,
                generations: 50,
                seed: 7,
            },
            Vec::new(),
        )
        .unwrap();
        let first = opt.ask().unwrap();
        let initial_best = first
            .iter()
            .map(|x| sphere(x))
            .fold(f64::INFINITY, f64::min);
        opt.tell(&first.iter().map(|x| sphere(x)).collect::<Vec<_>>())
            .unwrap();
        while let Some(batch) = opt.ask() {
            assert!(batch.iter().flatten().all(|v| v.abs() <= 5.12));
            opt.tell(&batch.iter().map(|x| sphere(x)).collect::<Vec<_>>())
                .unwrap();
        }
        let best = opt.best().unwrap().1;
        println!("{}: {initial_best:.3e} -> {best:.3e}", algorithm.name());
        assert!(best < initial_best / 10.0, "{}", algorithm.name());
    }
}

#[test]
fn a_wrong_number_of_costs_is_refused() {
    let space = SearchBox {
        init: [-1.0, 1.0],
        bounds: [-1.0, 1.0],
        boundary: Boundary::Clip,
    };
    let mut opt = Optimizer::new(
        Settings {
            algorithm: Algorithm::Random,
            space,
            dimension: 3,
            population_size: 4,
            generations: 2,
            seed: 1,
        },
        Vec::new(),
    )
    .unwrap();
    let batch = opt.ask().unwrap();
    assert!(opt.tell(&[1.0]).unwrap_err().0.contains("expected 4 costs"));
    opt.tell(&vec![1.0; batch.len()]).unwrap();
}

/// A small tuner config: 6 fireflies on a 150-step star.
fn small_config(dir: &Path, label: &str, algorithm: &str, generations: usize) -> String {
    std::fs::write(
        dir.join("short-star.toml"),
        "[scenario]\nname = \"short-star\"\nsteps = 150\ninitial_pose = [0.2, 0.1, -4.1243]\n\
         [trajectory]\nkind = \"star\"\n[controller]\nkind = \"it2-pid\"\ngains = \"table2\"\n\
         [disturbance]\nwheel_sine = { amplitude = 0.1, angular_frequency = 2.0 }\n",
    )
    .unwrap();
    let path = dir.join(format!("tune-{label}.toml"));
    std::fs::write(
        &path,
        format!(
            "[tuner]\nname = \"small\"\nseed = 3\npopulation = 6\ngenerations = {generations}\n\
             [algorithm]\n{algorithm}\n[search]\nstart = [\"table2\"]\n\
             [objective]\nwheel_limit = {{ speed = 1.0, weight = 0.1 }}\n\
             [[objective.scenario]]\nconfig = \"short-star.toml\"\n"
        ),
    )
    .unwrap();
    path.display().to_string()
}

const YANG: &str = "kind = \"firefly\"\nschedule = \"yang\"";
const PAPER: &str = "kind = \"firefly\"\nschedule = \"paper\"";
const DE: &str = "kind = \"differential-evolution\"";
/// Four samples a generation: six generations in the budget of 6 x 4.
const CMA_ES: &str = "kind = \"cma-es\"\npopulation = 4";

fn tune(args: &[&str]) -> Value {
    let mut all = vec!["tune", "--json"];
    all.extend_from_slice(args);
    stdout_json(&it2track(&all))
}

fn read(path: impl AsRef<Path>) -> String {
    std::fs::read_to_string(path.as_ref())
        .unwrap_or_else(|e| panic!("{}: {e}", path.as_ref().display()))
}

/// A run of `config` into `out` stopped after `generations` and resumed to its end.
fn stopped_and_resumed(config: &str, out: &Path, generations: usize) -> Value {
    let partial = it2track(&[
        "tune",
        "--config",
        config,
        "--out",
        out.to_str().unwrap(),
        "--stop-after",
        &generations.to_string(),
    ]);
    assert!(
        partial.status.success(),
        "{}",
        String::from_utf8_lossy(&partial.stderr)
    );
    tune(&["--resume", out.to_str().unwrap()])
}

/// The history without its wall-clock column.
fn history(dir: &Path) -> Vec<String> {
    read(dir.join("history.csv"))
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

#[test]
fn results_do_not_depend_on_the_number_of_workers() {
    let dir = scratch_dir("tune-workers");
    for (label, algorithm) in [("yang", YANG), ("cma-es", CMA_ES)] {
        let config = small_config(&dir, label, algorithm, 4);
        let one = dir.join(format!("one-{label}"));
        let two = dir.join(format!("two-{label}"));
        let a = tune(&[
            "--config",
            &config,
            "--workers",
            "1",
            "--out",
            one.to_str().unwrap(),
        ]);
        let b = tune(&[
            "--config",
            &config,
            "--workers",
            "3",
            "--out",
            two.to_str().unwrap(),
        ]);
        assert_eq!(a["evaluations"], 24, "{label}");
        assert_eq!(a["gains"], b["gains"], "{label}");
        assert_eq!(a["best_cost"], b["best_cost"], "{label}");
        assert_eq!(read(one.join("gains.toml")), read(two.join("gains.toml")));
        assert_eq!(history(&one), history(&two), "{label}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_resumed_run_equals_an_uninterrupted_one() {
    let dir = scratch_dir("tune-resume");
    for (label, algorithm, generations) in [
        ("yang", YANG, 4),
        ("paper", PAPER, 4),
        ("de", DE, 4),
        ("cma-es", CMA_ES, 6),
    ] {
        let config = small_config(&dir, label, algorithm, 4);
        let whole = dir.join(format!("whole-{label}"));
        let split = dir.join(format!("split-{label}"));
        let full = tune(&["--config", &config, "--out", whole.to_str().unwrap()]);
        let resumed = stopped_and_resumed(&config, &split, 2);
        assert_eq!(resumed["generations"], generations, "{algorithm}");
        assert_eq!(resumed["complete"], true, "{algorithm}");
        assert_eq!(full["gains"], resumed["gains"], "{algorithm}");
        assert_eq!(full["evaluations"], resumed["evaluations"], "{algorithm}");
        assert_eq!(history(&whole), history(&split), "{algorithm}");
        let state = |d: &Path| {
            let v: Value = serde_json::from_str(&read(d.join("checkpoint.json"))).unwrap();
            v["optimizer"].clone()
        };
        assert_eq!(state(&whole), state(&split), "{algorithm}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_evaluation_budget_is_the_configured_one() {
    let dir = scratch_dir("tune-budget");
    let random = small_config(&dir, "random", "kind = \"random\"", 3);
    assert_eq!(
        tune(&[
            "--config",
            &random,
            "--out",
            dir.join("r").to_str().unwrap()
        ])["evaluations"],
        18
    );
    let paper = small_config(&dir, "paper", PAPER, 3);
    let evaluations = tune(&["--config", &paper, "--out", dir.join("p").to_str().unwrap()])
        ["evaluations"]
        .as_u64()
        .unwrap();
    // The initial population, then per generation at most n(n-1) moves and n random
    // moves, and at least the brightest firefly's random move.
    assert!(
        (6 + 2..=6 + 2 * (30 + 6)).contains(&evaluations),
        "{evaluations}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn tuned_gains_are_accepted_by_sim() {
    let dir = scratch_dir("tune-gains");
    let config = small_config(&dir, "yang", YANG, 2);
    let out = dir.join("out");
    let gains_out = dir.join("gains/best.toml");
    let tuned = tune(&[
        "--config",
        &config,
        "--out",
        out.to_str().unwrap(),
        "--gains-out",
        gains_out.to_str().unwrap(),
    ]);
    assert_eq!(read(out.join("gains.toml")), read(&gains_out));
    let sim = stdout_json(&it2track(&[
        "sim",
        "--config",
        dir.join("short-star.toml").to_str().unwrap(),
        "--gains",
        gains_out.to_str().unwrap(),
        "--json",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]));
    assert_eq!(sim["mse"]["path"], tuned["scenarios"][0]["mse"]["path"]);
    assert!(read(&gains_out).contains("algorithm = \"firefly-yang\""));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn ctrl_c_stops_the_tuner_with_the_best_so_far_saved() {
    let dir = scratch_dir("tune-ctrl-c");
    let config = small_config(&dir, "yang", YANG, 100_000);
    let out = dir.join("out");
    let child = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["tune", "--config", &config, "--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let checkpoint = out.join("checkpoint.json");
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(60);
    while !checkpoint.exists() {
        assert!(
            std::time::Instant::now() < deadline,
            "no checkpoint after 60 s"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let pid = child.id().to_string();
    assert!(Command::new("kill")
        .args(["-INT", &pid])
        .status()
        .unwrap()
        .success());
    let output = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(stderr.contains("interrupted after generation"), "{stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(read(out.join("gains.toml")).contains("[gains]"));
    let resumed = it2track(&[
        "tune",
        "--resume",
        out.to_str().unwrap(),
        "--stop-after",
        "1",
    ]);
    assert!(
        resumed.status.success(),
        "{}",
        String::from_utf8_lossy(&resumed.stderr)
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_pipeline_backend_equals_the_in_process_one() {
    let dir = scratch_dir("tune-pipeline");
    for (label, algorithm) in [("yang", YANG), ("cma-es", CMA_ES)] {
        let config = small_config(&dir, label, algorithm, 2);
        let inproc_dir = dir.join(format!("inproc-{label}"));
        let pipeline_dir = dir.join(format!("pipeline-{label}"));
        let inproc = tune(&["--config", &config, "--out", inproc_dir.to_str().unwrap()]);
        let pipeline = tune(&[
            "--config",
            &config,
            "--backend",
            "pipeline",
            "--out",
            pipeline_dir.to_str().unwrap(),
        ]);
        assert_eq!(pipeline["backend"], "pipeline");
        assert_eq!(inproc["gains"], pipeline["gains"], "{label}");
        assert_eq!(inproc["best_cost"], pipeline["best_cost"], "{label}");
        assert_eq!(inproc["scenarios"], pipeline["scenarios"], "{label}");
        assert_eq!(history(&inproc_dir), history(&pipeline_dir), "{label}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_tuner_configs_are_rejected_clearly() {
    let dir = scratch_dir("tune-bad");
    let base = read(small_config(&dir, "base", YANG, 2));
    let cases: [(&str, &str, &str); 13] = [
        (
            "population = 6",
            "population = 2",
            "tuner.population: must be a whole number from 4 to 10,000 (got 2)",
        ),
        (
            "population = 6",
            "population = \"six\"",
            "tuner.population: expected a whole number from 4 to 10,000, got the string \"six\"",
        ),
        (
            "seed = 3",
            "seed = 3\ncolour = 1",
            "tuner.colour: unknown key",
        ),
        (
            "schedule = \"yang\"",
            "schedule = \"lazy\"",
            "algorithm.schedule: unknown value \"lazy\" (choices: yang, paper)",
        ),
        (
            "schedule = \"yang\"",
            "schedule = \"yang\"\nweight = 0.5",
            "algorithm.weight: not a key of the firefly algorithm",
        ),
        (
            "[[objective.scenario]]\nconfig = \"short-star.toml\"",
            "",
            "objective.scenario: missing (required)",
        ),
        (
            "start = [\"table2\"]",
            "start = [\"nosuch\"]",
            "search.start[0]: no file",
        ),
        (
            "[search]",
            "[search]\nbounds = [1.0, -1.0]",
            "search.bounds: must be [low, high]",
        ),
        (
            "[search]",
            "[search]\ninit = [-9.0, 9.0]",
            "search.init: [-9.0, 9.0] must lie within bounds",
        ),
        (
            "start = [\"table2\"]",
            "start = [[1.0, 2.0]]",
            "search.start[0]: needs 24 finite values",
        ),
        (
            "config = \"short-star.toml\"",
            "config = \"nowhere.toml\"",
            "objective.scenario[0].config",
        ),
        (
            "[[objective.scenario]]",
            "[algorithm.extra]\n[[objective.scenario]]",
            "algorithm.extra: unknown key",
        ),
        (
            "config = \"short-star.toml\"",
            concat!(
                "config = \"",
                env!("CARGO_MANIFEST_DIR"),
                "/../configs/physics/star-mujoco.toml\""
            ),
            "star-mujoco.toml sets [services.plant], which the tuner does not run",
        ),
    ];
    for (from, to, expected) in cases {
        let path = dir.join("bad.toml");
        assert!(base.contains(from), "{from}");
        std::fs::write(&path, base.replacen(from, to, 1)).unwrap();
        let output = it2track(&["tune", "--config", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success(), "{to}");
        assert!(stderr.contains(expected), "{to}: {stderr}");
        assert!(
            stderr.contains("bad.toml"),
            "the error names the file: {stderr}"
        );
        assert!(!stderr.contains("panicked"), "{stderr}");
    }
    let output = it2track(&[
        "tune",
        "--resume",
        dir.join("nothing-here").to_str().unwrap(),
    ]);
    assert!(String::from_utf8_lossy(&output.stderr).contains("cannot read the checkpoint"));
    std::fs::remove_dir_all(dir).unwrap();
}

/// Table II's cost on the tuner objective `text`.
fn table2_cost(text: &str) -> f64 {
    let tuning = it2track_services::tune::config::Tuning::from_toml(text, "t.toml").unwrap();
    let table2 = it2track_services::model::gains::TABLE_II.to_vec();
    tuning.objective.evaluate(&table2).unwrap().cost
}

/// The simulated MSE_path of scenario `name`.
fn simulated_mse(name: &str) -> f64 {
    let scenario = it2track_services::config::scenario::Scenario::load(name).unwrap();
    it2track_services::sim::simulate(&scenario)
        .unwrap()
        .metrics
        .mse
        .path
}

#[test]
fn the_objective_can_replace_every_scenarios_fuzzy_options() {
    let text = "[tuner]\nname = \"t1\"\n[objective]\nfis = { centre_spread = 0.0 }\n\
                [[objective.scenario]]\nconfig = \"paper/star\"\n";
    assert_eq!(table2_cost(text), simulated_mse("type1/star"));
    let bad = text.replace("centre_spread = 0.0", "grid_points = 1");
    let e = it2track_services::tune::config::Tuning::from_toml(&bad, "t1.toml").unwrap_err();
    assert!(e.to_string().contains("objective.fis"), "{e}");
}

#[test]
fn the_objective_can_turn_on_every_scenarios_feed_forward() {
    let text = "[tuner]\nname = \"ff\"\n[objective]\nfeed_forward = true\n\
                [[objective.scenario]]\nconfig = \"paper/star\"\n";
    let cost = table2_cost(text);
    assert_eq!(cost, simulated_mse("feedforward/star"));
    assert_ne!(cost, simulated_mse("paper/star"));
    let kanayama = text.replace("[objective]\n", "[objective]\ncontroller = \"kanayama\"\n");
    let e = it2track_services::tune::config::Tuning::from_toml(&kanayama, "ff.toml").unwrap_err();
    assert!(e.to_string().contains("objective.feed_forward"), "{e}");
}

#[test]
fn evaluate_measures_a_committed_set_on_its_tuning_objective() {
    let json = stdout_json(&it2track(&[
        "tune",
        "--config",
        "tune/star-robust",
        "--evaluate",
        "tuned-star-robust",
    ]));
    let text = include_str!("../../configs/gains/tuned-star-robust.toml");
    let recorded: toml::Table = toml::from_str(text).unwrap();
    let mse = recorded["provenance"]["mse_path"].as_table().unwrap();
    assert_eq!(json["mse_path"].as_object().unwrap().len(), mse.len());
    for (name, value) in mse {
        assert_eq!(json["mse_path"][name], value.as_float().unwrap(), "{name}");
    }
    assert_eq!(json["diverged"], serde_json::json!([]));
    assert!(json["objective"].as_f64().unwrap() > 0.0);
    let bad = it2track(&["tune", "--config", "tune/star", "--evaluate", "nosuch"]);
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("nosuch"));
}

/// `small_config` with a Monte Carlo term of `draws` draws around the short star.
fn monte_carlo_config(dir: &Path, label: &str, generations: usize, draws: u64) -> String {
    let path = small_config(dir, label, DE, generations);
    let text = read(&path)
        + &format!(
            "\n[objective.monte_carlo]\nconfig = \"short-star.toml\"\ndraws = {draws}\nseed = 5\n\
             wheel_scale_spread = 0.02\naggregate = \"cvar\"\nlevel = 0.5\nweight = 2.0\n"
        );
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_monte_carlo_objective_is_the_same_on_any_workers_and_both_backends_and_resumes() {
    let dir = scratch_dir("tune-monte-carlo");
    let config = monte_carlo_config(&dir, "mc", 3, 4);
    let run = |name: &str, extra: &[&str]| {
        let out = dir.join(name);
        let mut args = vec!["--config", &config, "--out", out.to_str().unwrap()];
        args.extend_from_slice(extra);
        (tune(&args), out)
    };
    let (one, one_dir) = run("one", &["--workers", "1"]);
    let (two, _) = run("two", &["--workers", "2"]);
    let (pipeline, _) = run("pipeline", &["--backend", "pipeline"]);
    let (exact, exact_dir) = run("exact", &["--exact-costs"]);
    for other in [&two, &pipeline, &exact] {
        assert_eq!(one["gains"], other["gains"]);
        assert_eq!(one["best_cost"], other["best_cost"]);
        assert_eq!(one["validation"], other["validation"]);
    }
    assert_eq!(history(&one_dir), history(&exact_dir));
    // Six candidates a generation, three generations, five episodes each (a term, four draws);
    // trials past the member they challenge stop early, the same ones on every backend.
    assert_eq!(one["evaluations"], 18);
    let episodes =
        |r: &Value| [&r["episodes_run"], &r["episodes_skipped"]].map(|v| v.as_u64().unwrap());
    let [ran, skipped] = episodes(&one);
    assert_eq!(ran + skipped, 18 * 5, "{one}");
    assert!(skipped > 0, "{one}");
    assert_eq!(episodes(&pipeline), [ran, skipped]);
    assert_eq!(episodes(&two), [ran, skipped]);
    assert_eq!(episodes(&exact), [18 * 5, 0]);
    // The held-out draws are reported, in the result and the gain file's provenance.
    let validation = &one["validation"];
    assert!(validation["aggregate"].as_f64().unwrap() > 0.0, "{one}");
    assert!(validation["median_mse_path"].as_f64().unwrap() > 0.0);
    let gains: toml::Table = toml::from_str(&read(one_dir.join("gains.toml"))).unwrap();
    assert_eq!(
        gains["provenance"]["validation"]["median_mse_path"].as_float(),
        validation["median_mse_path"].as_f64()
    );
    // The draws' term counts: the same search without it ends elsewhere.
    let plain = small_config(&dir, "plain", DE, 3);
    let without = tune(&[
        "--config",
        &plain,
        "--out",
        dir.join("plain").to_str().unwrap(),
    ]);
    assert_ne!(without["best_cost"], one["best_cost"]);
    // Stopped after one generation and resumed: the same run.
    let split = dir.join("split");
    let resumed = stopped_and_resumed(&config, &split, 1);
    assert_eq!(resumed["gains"], one["gains"]);
    assert_eq!(resumed["validation"], one["validation"]);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_partial_cost_is_a_lower_bound_that_grows_with_each_episode() {
    let tuning = Tuning::load("tune/star-monte-carlo").unwrap();
    let objective = &tuning.objective;
    let table2 = objective
        .candidate_of(GainFile::locate_arg("table2").unwrap())
        .unwrap();
    // The draws come hardest first, by their own (Table II) gains' cost.
    let own: Vec<f64> = objective
        .monte_carlo
        .as_ref()
        .unwrap()
        .draws
        .iter()
        .map(|s| simulate(s).unwrap().metrics.mse.path)
        .collect();
    assert!(own.windows(2).all(|w| w[0] >= w[1]), "{own:?}");
    let episodes = objective.evaluate(&table2).unwrap().episodes;
    assert_eq!(episodes.len(), 34);
    let bounds: Vec<f64> = (0..=34).map(|k| objective.cost(&episodes[..k])).collect();
    assert_eq!(bounds[0], 0.0);
    assert!(bounds.windows(2).all(|w| w[0] <= w[1]), "{bounds:?}");
    // Past a bound the scoring stops, with a cost above it; below the exact cost it never does.
    let exact = bounds[34];
    let stopped = objective
        .score(bounds[5], |i| Ok::<_, ()>(episodes[i]))
        .unwrap();
    assert!(stopped.cost > bounds[5] && stopped.episodes.len() < 34);
    let full = objective
        .score(exact, |i| Ok::<_, ()>(episodes[i]))
        .unwrap();
    assert_eq!((full.cost, full.episodes.len()), (exact, 34));
}

#[test]
fn a_candidate_whose_commands_are_all_refused_is_scored_as_diverged() {
    // Kanayama gains of tens command wheel speeds beyond [limits] within a few ticks of the
    // star's first corner; the run goes on, and those candidates cost the divergence penalty.
    let dir = scratch_dir("tune-refused");
    let out = dir.join("k");
    let result = tune(&[
        "--config",
        "tune/kanayama-star",
        "--stop-after",
        "1",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(result["evaluations"], 20, "{result}");
    assert!(result["best_cost"].as_f64().unwrap() < 1.0, "{result}");
    let mean: f64 = history(&out)[1].split(',').nth(3).unwrap().parse().unwrap();
    assert!(mean > 1.0, "some candidates cost the penalty: {mean}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_bad_monte_carlo_term_names_its_key() {
    let dir = scratch_dir("tune-monte-carlo-bad");
    for (from, to, message) in [
        ("draws = 4", "draws = 0", "objective.monte_carlo.draws"),
        (
            "level = 0.5",
            "level = 1.5",
            "objective.monte_carlo.level: must be in (0, 1)",
        ),
        (
            "aggregate = \"cvar\"",
            "aggregate = \"worst\"",
            "objective.monte_carlo.aggregate",
        ),
        (
            "wheel_scale_spread = 0.02",
            "wheel_scale_spread = 2.0",
            "objective.monte_carlo.wheel_scale_spread",
        ),
        (
            "wheel_scale_spread = 0.02",
            "physics = { friction = [2.0, 0.8] }",
            "objective.monte_carlo.physics.friction: must be [low, high]",
        ),
        (
            "wheel_scale_spread = 0.02",
            "physics = { payload_mass = [0.0, 1.0] }",
            "objective.monte_carlo.physics: ranges of the robot's physics need a dynamic plant",
        ),
    ] {
        let config = monte_carlo_config(&dir, "bad", 1, 4);
        std::fs::write(&config, read(&config).replace(from, to)).unwrap();
        let output = it2track(&[
            "tune",
            "--config",
            &config,
            "--out",
            dir.join("o").to_str().unwrap(),
        ]);
        let stderr = String::from_utf8_lossy(&output.stderr);
        assert!(!output.status.success());
        assert!(stderr.contains(message), "{stderr}");
    }
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_tuners_study_runs_every_algorithm_on_one_budget() {
    let dir = scratch_dir("study-tuners");
    let config = small_config(&dir, "de", DE, 4);
    let study = |name: &str, workers: &str| {
        let out = dir.join(name);
        let json = stdout_json(&it2track(&[
            "study",
            "tuners",
            "--config",
            &config,
            "--seeds",
            "2",
            "--workers",
            workers,
            "--held-out-runs",
            "6",
            "--json",
            "--out",
            out.to_str().unwrap(),
        ]));
        (json, out)
    };
    let (one, one_dir) = study("one", "1");
    // The config's population x generations.
    assert_eq!(one["evaluations"], 24);
    assert!(one_dir.join("plots/study-tuners.png").exists());
    let algorithms = one["algorithms"].as_array().unwrap();
    let names: Vec<&str> = algorithms
        .iter()
        .map(|a| a["algorithm"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "firefly-yang",
            "firefly-paper",
            "differential-evolution",
            "random",
            "cma-es"
        ]
    );
    let number = |v: &Value| v.as_f64().unwrap();
    for algorithm in algorithms {
        let bests: Vec<f64> = algorithm["runs"]
            .as_array()
            .unwrap()
            .iter()
            .map(|r| number(&r["best_cost"]))
            .collect();
        assert_eq!(bests.len(), 2);
        let curve = algorithm["curve"].as_array().unwrap();
        let end = curve.last().unwrap();
        assert_eq!(end["evaluations"], 24);
        assert_eq!(number(&end["min"]), bests[0].min(bests[1]), "{algorithm}");
        assert_eq!(number(&end["max"]), bests[0].max(bests[1]), "{algorithm}");
        assert_eq!(number(&end["median"]), (bests[0] + bests[1]) / 2.0);
        let medians: Vec<f64> = curve.iter().filter_map(|p| p["median"].as_f64()).collect();
        assert!(medians.windows(2).all(|w| w[1] <= w[0]), "{algorithm}");
    }
    // A DE run of the study is the tuner's run of that seed.
    let tuned = tune(&[
        "--config",
        &config,
        "--seed",
        "1",
        "--out",
        dir.join("tune").to_str().unwrap(),
    ]);
    assert_eq!(algorithms[2]["runs"][0]["best_cost"], tuned["best_cost"]);
    // Its held-out statistics are those of `study monte-carlo` on its gain file, seed 3.
    let held_out = &algorithms[2]["runs"][0]["held_out"];
    let monte_carlo = stdout_json(&it2track(&[
        "study",
        "monte-carlo",
        "--config",
        dir.join("short-star.toml").to_str().unwrap(),
        "--gains",
        dir.join("tune/gains.toml").to_str().unwrap(),
        "--runs",
        "6",
        "--seed",
        "3",
        "--json",
        "--out",
        dir.join("monte-carlo").to_str().unwrap(),
    ]));
    let mse = &monte_carlo["sets"][0]["mse_path"];
    assert_eq!(held_out["median_mse_path"], mse["p50"], "{held_out} {mse}");
    assert_eq!(held_out["p95_mse_path"], mse["p95"]);
    assert_eq!(held_out["max_mse_path"], mse["max"]);
    assert_eq!(held_out["diverged"], monte_carlo["sets"][0]["diverged"]);
    // The number of workers changes nothing but the times.
    let (two, _) = study("two", "2");
    let without_times = |v: &Value| {
        let mut v = v["algorithms"].clone();
        for a in v.as_array_mut().unwrap() {
            for r in a["runs"].as_array_mut().unwrap() {
                r.as_object_mut().unwrap().remove("wall_s");
            }
        }
        v
    };
    assert_eq!(without_times(&one), without_times(&two));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn the_objectives_study_tunes_each_aggregate_and_number_of_draws() {
    let dir = scratch_dir("study-objectives");
    let plain = small_config(&dir, "random", "kind = \"random\"", 3);
    let config = dir.join("tune-random-monte-carlo.toml");
    std::fs::write(
        &config,
        std::fs::read_to_string(&plain).unwrap()
            + "[objective.monte_carlo]\nconfig = \"short-star.toml\"\ndraws = 3\n\
               aggregate = \"cvar\"\nlevel = 0.5\n",
    )
    .unwrap();
    let config = config.to_str().unwrap();
    let json = stdout_json(&it2track(&[
        "study",
        "objectives",
        "--config",
        config,
        "--aggregates",
        "mean,max",
        "--draws",
        "2,3",
        "--seeds",
        "1",
        "--held-out-runs",
        "4",
        "--json",
        "--out",
        dir.join("study").to_str().unwrap(),
    ]));
    let rows = json["objectives"].as_array().unwrap();
    let names: Vec<(&str, u64)> = rows
        .iter()
        .map(|r| {
            (
                r["objective"].as_str().unwrap(),
                r["draws"].as_u64().unwrap(),
            )
        })
        .collect();
    // The config's own first, then each asked for once.
    assert_eq!(
        names,
        [("CVaR 0.5", 3), ("mean", 3), ("max", 3), ("CVaR 0.5", 2)]
    );
    let best = |i: usize| rows[i]["runs"][0]["best_cost"].as_f64().unwrap();
    // The config's own row is the tuner's run.
    let tuned = tune(&[
        "--config",
        config,
        "--seed",
        "1",
        "--out",
        dir.join("tune").to_str().unwrap(),
    ]);
    assert_eq!(tuned["best_cost"].as_f64().unwrap(), best(0));
    // Random search asks for the same candidates whatever their costs: on the same draws the
    // max costs at least the CVaR, which costs at least the mean.
    assert!(best(2) >= best(0) && best(0) >= best(1), "{json}");
    for row in rows {
        let held_out = &row["runs"][0]["held_out"];
        assert!(held_out["max_mse_path"].as_f64().unwrap() > 0.0, "{row}");
    }
    let without = it2track(&["study", "objectives", "--config", &plain]);
    let stderr = String::from_utf8_lossy(&without.stderr);
    assert!(!without.status.success());
    assert!(stderr.contains("and the config has none"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

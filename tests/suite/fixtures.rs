//! The reconstruction's numeric fixtures (shared/paper/RECONSTRUCTION.md).

use it2track_services::config::scenario::{ControllerSpec, Scenario};
use it2track_services::model::fuzzy::FisConfig;
use it2track_services::sim::simulate;

/// `(E, DE, crisp, c_l, c_r)` of one IT2 block under the default options.
const BLOCK: [[f64; 5]; 5] = [
    [0.0, 0.0, 0.0, -0.205797349287, 0.205797349287],
    [0.3, 0.3, -0.285936682783, -0.481232818615, -0.090640546951],
    [-0.5, 0.2, 0.150392932868, -0.462447384152, 0.763233249888],
    [0.7, -0.4, -0.114460541841, -0.926746410813, 0.697825327131],
    [1.0, 1.0, -0.800898943776, -0.921409648666, -0.680388238886],
];

#[test]
fn one_block_matches_the_fixture_table() {
    let mut fis = FisConfig::default().build().unwrap();
    for [e, de, crisp, c_l, c_r] in BLOCK {
        let out = fis.evaluate(e, de);
        // The fixtures are printed to 12 decimals.
        for (got, want) in [(out.crisp, crisp), (out.c_l, c_l), (out.c_r, c_r)] {
            assert!((got - want).abs() < 1e-9, "({e}, {de}): {got} vs {want}");
        }
    }
}

fn path_mse(name: &str) -> (f64, f64) {
    let scenario = Scenario::load(name).unwrap();
    let result = simulate(&scenario).unwrap();
    assert!(!result.diverged, "{name} diverged");
    (result.metrics.mse.path, scenario.paper.unwrap().mse.path)
}

#[test]
fn table_ii_gains_land_within_3x_of_table_iii() {
    for name in ["paper/star", "paper/infinity-aligned"] {
        let (ours, paper) = path_mse(name);
        assert!(
            ours / paper < 3.0 && paper / ours < 3.0,
            "{name}: {ours} vs paper {paper}"
        );
    }
}

#[test]
fn closed_loop_matches_the_independent_reconstruction() {
    // RECONSTRUCTION.md: star about 6.2e-5, aligned infinity about 1.1e-6, printed
    // infinity start about 3.6e-3 (a looser match: its start-up transient is sensitive).
    for (name, expected, tolerance) in [
        ("paper/star", 6.2e-5, 0.02),
        ("paper/infinity-aligned", 1.1e-6, 0.05),
        ("paper/infinity", 3.6e-3, 0.3),
    ] {
        let (ours, _) = path_mse(name);
        assert!(
            (ours / expected - 1.0).abs() < tolerance,
            "{name}: {ours} vs {expected}"
        );
    }
}

#[test]
fn simulation_is_deterministic_with_noise() {
    let text = include_str!("../../configs/paper/star-robust.toml").replace(
        "[disturbance]",
        "[disturbance]\nseed = 9\nwheel_noise_std = 0.02\npose_noise_std = [0.001, 0.001, 0.002]",
    );
    let scenario = Scenario::from_toml(&text, "noisy-star").unwrap();
    let a = simulate(&scenario).unwrap();
    let b = simulate(&scenario).unwrap();
    assert_eq!(a.metrics.mse.path.to_bits(), b.metrics.mse.path.to_bits());
    assert_eq!(a.final_pose, b.final_pose);
    let clean = simulate(&Scenario::load("paper/star-robust").unwrap()).unwrap();
    assert_ne!(a.metrics.mse.path, clean.metrics.mse.path);
}

/// The MSE_path of an embedded scenario under a committed gain set.
fn mse_with(scenario: &str, gains: &str) -> f64 {
    let scenario = Scenario::load(scenario)
        .unwrap()
        .with_gains_arg(&format!("../configs/gains/{gains}.toml"))
        .unwrap();
    mse_of(scenario)
}

/// [`mse_with`] with the controller its tuner scored: every block's footprint at zero for a
/// type-1 set (`type1-*`), reference feed-forward on for a feed-forward set (`*-ff`).
fn mse_as_tuned(scenario: &str, gains: &str) -> f64 {
    let mut scenario = Scenario::load(scenario)
        .unwrap()
        .with_gains_arg(&format!("../configs/gains/{gains}.toml"))
        .unwrap();
    match &mut scenario.controller {
        ControllerSpec::It2Pid {
            fis, feed_forward, ..
        } => {
            if gains.starts_with("type1-") {
                fis.centre_spread = 0.0;
            }
            if gains.ends_with("-ff") {
                *feed_forward = true;
            }
        }
        ControllerSpec::Kanayama(_) => {}
    }
    mse_of(scenario)
}

fn mse_of(scenario: Scenario) -> f64 {
    let result = simulate(&scenario).unwrap();
    assert!(!result.diverged);
    result.metrics.mse.path
}

#[test]
fn committed_gain_sets_reproduce_their_provenance_and_beat_the_paper() {
    // (gain set, nominal scenario, robust scenario, paper nominal, paper robust)
    let cases = [
        (
            "tuned-star",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "tuned-star-monte-carlo",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "type1-star-monte-carlo",
            "type1/star",
            "type1/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "tuned-infinity",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "type1-infinity-monte-carlo",
            "type1/infinity-aligned",
            "type1/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "tuned-infinity-monte-carlo",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "tuned-star-ff",
            "feedforward/star",
            "feedforward/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "tuned-infinity-ff",
            "feedforward/infinity-aligned",
            "feedforward/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "kanayama-star",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "kanayama-infinity",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "kanayama-star-monte-carlo",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "kanayama-infinity-monte-carlo",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "tuned-star-held-out",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "type1-star-held-out",
            "type1/star",
            "type1/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "kanayama-star-held-out",
            "paper/star",
            "paper/star-robust",
            3.0401e-5,
            4.135e-3,
        ),
        (
            "tuned-infinity-held-out",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "type1-infinity-held-out",
            "type1/infinity-aligned",
            "type1/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
        (
            "kanayama-infinity-held-out",
            "paper/infinity-aligned",
            "paper/infinity-robust",
            5.0333e-7,
            1.793e-3,
        ),
    ];
    for (gains, nominal, robust, paper_nominal, paper_robust) in cases {
        let text = std::fs::read_to_string(format!("../configs/gains/{gains}.toml")).unwrap();
        let recorded: toml::Table = toml::from_str(&text).unwrap();
        let mse = recorded["provenance"]["mse_path"].as_table().unwrap();
        for (scenario, paper) in [(nominal, paper_nominal), (robust, paper_robust)] {
            let ours = mse_with(scenario, gains);
            // A type-1 set was tuned on the paper's scenarios with the footprint set to zero.
            let name = Scenario::load(scenario).unwrap().name;
            let name = name.trim_end_matches("-type1").to_string();
            assert_eq!(
                ours,
                mse[&name].as_float().unwrap(),
                "{gains} on {scenario}"
            );
            assert!(
                ours < paper,
                "{gains} on {scenario}: {ours} vs paper {paper}"
            );
        }
    }
}

/// Kinematic scenarios and the MSE_path each must stay below.
type KinematicBounds = &'static [(&'static str, f64)];

#[test]
fn the_physics_sets_reproduce_their_provenance_and_hold_the_papers_cases_on_the_kinematic_plant() {
    let star = ["dynamic/star", "dynamic/star-robust", "paper/star"];
    let infinity = [
        "dynamic/infinity",
        "dynamic/infinity-robust",
        "paper/infinity-aligned",
    ];
    // (gain set, the scenarios its tuner recorded, kinematic cases and the MSE_path each stays
    // below: the paper's, except the nominal star of `tuned-star-physics`, which stays below
    // Table II's 6.1557e-5 and misses the paper's 3.0401e-5 by 8%: docs/physics.md; the
    // feed-forward sets on the paper's cases with feed-forward on, configs/feedforward)
    let star_ff: KinematicBounds = &[
        ("feedforward/star", 3.0401e-5),
        ("feedforward/star-robust", 4.135e-3),
    ];
    let infinity_ff: KinematicBounds = &[
        ("feedforward/infinity-aligned", 5.0333e-7),
        ("feedforward/infinity-robust", 1.793e-3),
    ];
    let cases: [(&str, [&str; 3], KinematicBounds); 10] = [
        (
            "tuned-star-physics",
            star,
            &[("paper/star", 6.1557e-5), ("paper/star-robust", 4.135e-3)],
        ),
        (
            "tuned-infinity-physics",
            infinity,
            &[
                ("paper/infinity-aligned", 5.0333e-7),
                ("paper/infinity-robust", 1.793e-3),
            ],
        ),
        ("tuned-star-physics-ff", star, star_ff),
        ("tuned-infinity-physics-ff", infinity, infinity_ff),
        ("type1-star-physics-ff", star, star_ff),
        ("type1-infinity-physics-ff", infinity, infinity_ff),
        ("kanayama-star-physics", star, &[]),
        ("kanayama-infinity-physics", infinity, &[]),
        ("type1-star-physics", star, &[]),
        ("type1-infinity-physics", infinity, &[]),
    ];
    for (gains, recorded_on, bounds) in cases {
        let text = std::fs::read_to_string(format!("../configs/gains/{gains}.toml")).unwrap();
        let recorded: toml::Table = toml::from_str(&text).unwrap();
        let mse = recorded["provenance"]["mse_path"].as_table().unwrap();
        for scenario in recorded_on {
            let name = Scenario::load(scenario).unwrap().name;
            assert_eq!(
                mse_as_tuned(scenario, gains),
                mse[&name].as_float().unwrap(),
                "{gains} on {scenario}"
            );
        }
        for &(scenario, bound) in bounds {
            let ours = mse_as_tuned(scenario, gains);
            assert!(ours < bound, "{gains} on {scenario}: {ours} vs {bound}");
        }
    }
}

#[test]
fn feed_forward_tracks_the_nominal_paths_exactly() {
    for name in ["feedforward/star", "feedforward/infinity-aligned"] {
        let (ours, _) = path_mse(name);
        assert!(ours < 1e-9, "{name}: {ours}");
    }
}

#[test]
fn the_monte_carlo_tuned_sets_hold_up_on_draws_they_were_not_tuned_on() {
    // Each was tuned on 32 draws of seed 1 and validated on seed 2; seed 3 is new. The
    // paper's two cases must meet the targets too: (nominal, its target, robust, its target).
    for (tuned, nominal, nominal_target, scenario, robust_target) in [
        (
            "tuned-star-monte-carlo",
            "paper/star",
            2.0e-5,
            "paper/star-robust",
            1.5e-3,
        ),
        (
            "tuned-infinity-monte-carlo",
            "paper/infinity-aligned",
            3.0e-7,
            "paper/infinity-robust",
            9.0e-4,
        ),
    ] {
        assert!(
            mse_with(nominal, tuned) <= nominal_target,
            "{tuned} on {nominal}"
        );
        assert!(
            mse_with(scenario, tuned) <= robust_target,
            "{tuned} on {scenario}"
        );
        let dir = crate::cli::scratch_dir("held-out");
        let json = held_out_against_table2(scenario, tuned, &dir);
        let [table2, tuned] = [0, 1].map(|i| json["sets"][i].clone());
        let q = |set: &serde_json::Value, k: &str| set["mse_path"][k].as_f64().unwrap();
        assert_eq!(tuned["diverged"], 0, "{json}");
        assert!(q(&tuned, "p95") <= q(&table2, "p95"), "{json}");
        assert!(q(&tuned, "max") <= q(&table2, "max"), "{json}");
        assert!(q(&tuned, "p50") <= 0.5 * q(&table2, "p50"), "{json}");
        std::fs::remove_dir_all(dir).unwrap();
    }
}

#[test]
fn the_physics_sets_hold_up_on_a_kinematic_monte_carlo_they_were_not_tuned_on() {
    // Tuned on the dynamic plant (draws of seed 1, validated on seed 2); here the kinematic
    // plant on 200 draws of seed 3: no worse than Table II (without feed-forward, as in the
    // paper) in p95 and max, none diverged. Per case: the set with the `[controller] actuator`
    // it was tuned with or without it, and Table II with it or without (the paper's).
    // Without the actuator table the infinity sets' p95 is 5x (tuned-infinity-physics) and
    // 1.06x (tuned-infinity-physics-ff) Table II's (docs/physics.md).
    let actuator = "gains = \"table2\"\nactuator = { max_wheel_acceleration = 5.0, anti_windup = \"conditional\" }";
    for (tuned, scenario, actuator_aware, table2_actuator_aware) in [
        ("tuned-star-physics", "star-robust", false, false),
        ("tuned-star-physics", "star-robust", true, true),
        ("tuned-infinity-physics", "infinity-robust", true, true),
        ("tuned-star-physics-ff", "star-robust", false, false),
        ("tuned-star-physics-ff", "star-robust", true, false),
        ("tuned-infinity-physics-ff", "infinity-robust", true, false),
    ] {
        let dir = crate::cli::scratch_dir("held-out-physics");
        let paper = std::fs::read_to_string(format!("../configs/paper/{scenario}.toml")).unwrap();
        let with_actuator = |on: bool| {
            if on {
                paper.replace("gains = \"table2\"", actuator)
            } else {
                paper.clone()
            }
        };
        let tuned_text = with_actuator(actuator_aware);
        let tuned_text = if tuned.ends_with("-ff") {
            tuned_text.replace(
                "gains = \"table2\"",
                "gains = \"table2\"\nfeed_forward = true",
            )
        } else {
            tuned_text
        };
        let runs = [
            ("table2", with_actuator(table2_actuator_aware)),
            (tuned, tuned_text),
        ];
        let [table2, tuned_set] = runs.map(|(set, text)| {
            let config = dir.join(format!("{set}.toml"));
            std::fs::write(&config, text).unwrap();
            held_out(config.to_str().unwrap(), &[set], 3, &dir)["sets"][0].clone()
        });
        let q = |set: &serde_json::Value, k: &str| set["mse_path"][k].as_f64().unwrap();
        let case = format!("{tuned} on {scenario}, actuator-aware {actuator_aware}");
        assert_eq!(tuned_set["diverged"], 0, "{case}: {tuned_set}");
        assert!(
            q(&tuned_set, "p95") <= q(&table2, "p95"),
            "{case}: {tuned_set} {table2}"
        );
        assert!(
            q(&tuned_set, "max") <= q(&table2, "max"),
            "{case}: {tuned_set} {table2}"
        );
        std::fs::remove_dir_all(dir).unwrap();
    }
}

/// The star set is above the best Kanayama set by 7% in median and by 4-10% in max, and below
/// it in p95 (measured on seeds 3 / 4: 1.072 / 1.067, 0.933 / 0.924, 1.042 / 1.099).
const STAR_MOST: [f64; 3] = [1.08, 1.0, 1.10];

/// The infinity set is below every Kanayama set in all three, by 2x in median and 2.5-4x in
/// p95 and max (seeds 3 / 4: 0.507 / 0.526, 0.301 / 0.253, 0.258 / 0.403).
const INFINITY_MOST: [f64; 3] = [0.55, 0.35, 0.45];

/// Held-out statistics of `study monte-carlo`, in its JSON's keys.
const STATISTICS: [&str; 3] = ["p50", "p95", "max"];

#[test]
fn the_held_out_sets_against_every_kanayama_set_on_two_seeds_no_tuning_used() {
    // Tuned on draws of seed 1 and validated on seed 2; 200 draws of seeds 3 and 4 here. Per
    // path, the most the IT2 PID set may be above the best Kanayama set in median, p95 and
    // max (1.0: at most equal; docs/tuning.md gives the measured ratios).
    for (tuned, scenario, kanayama, most) in [
        (
            "tuned-star-held-out",
            "paper/star-robust",
            [
                "kanayama-star",
                "kanayama-star-monte-carlo",
                "kanayama-star-physics",
                "kanayama-star-held-out",
            ],
            STAR_MOST,
        ),
        (
            "tuned-infinity-held-out",
            "paper/infinity-robust",
            [
                "kanayama-infinity",
                "kanayama-infinity-monte-carlo",
                "kanayama-infinity-physics",
                "kanayama-infinity-held-out",
            ],
            INFINITY_MOST,
        ),
    ] {
        for seed in [3, 4] {
            let dir = crate::cli::scratch_dir("held-out-kanayama");
            let mut sets = vec![tuned];
            sets.extend(kanayama);
            let json = held_out(scenario, &sets, seed, &dir);
            let all = json["sets"].as_array().unwrap();
            let q = |set: &serde_json::Value, k: &str| set["mse_path"][k].as_f64().unwrap();
            for set in all {
                assert_eq!(set["diverged"], 0, "{seed}: {set}");
            }
            for (statistic, most) in STATISTICS.into_iter().zip(most) {
                let best = all[1..]
                    .iter()
                    .map(|s| q(s, statistic))
                    .fold(f64::INFINITY, f64::min);
                let ratio = q(&all[0], statistic) / best;
                assert!(
                    ratio <= most,
                    "{tuned}, seed {seed}, {statistic}: {ratio} x the best Kanayama set"
                );
            }
            std::fs::remove_dir_all(dir).unwrap();
        }
    }
}

/// `study monte-carlo` of Table II and `tuned` on 200 draws of seed 3 (a seed no tuning or
/// validation used) around `config`, as JSON.
fn held_out_against_table2(config: &str, tuned: &str, dir: &std::path::Path) -> serde_json::Value {
    held_out(config, &["table2", tuned], 3, dir)
}

/// `study monte-carlo` of `sets` on 200 draws of `seed` around `config`, as JSON.
fn held_out(config: &str, sets: &[&str], seed: u64, dir: &std::path::Path) -> serde_json::Value {
    let seed = seed.to_string();
    let mut args = vec!["study", "monte-carlo", "--config", config];
    for set in sets {
        args.extend(["--gains", set]);
    }
    args.extend(["--runs", "200", "--seed", &seed, "--json", "--out"]);
    args.push(dir.to_str().unwrap());
    crate::cli::stdout_json(&crate::cli::it2track(&args))
}

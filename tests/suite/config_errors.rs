//! Bad scenario and gain files: each gets an error naming the file, the full key path and
//! the problem in words, and an enum's error lists the accepted values.

use it2track_services::config::scenario::Scenario;

const BASE: &str = include_str!("../../configs/paper/star.toml");

/// Applies `edit` to the star scenario and returns the error text.
fn error_of(edit: impl Fn(&str) -> String) -> String {
    match Scenario::from_toml(&edit(BASE), "bad.toml") {
        Ok(_) => panic!("the edited config was accepted:\n{}", edit(BASE)),
        Err(e) => e.to_string(),
    }
}

/// The message names the file, then `key`, and mentions every one of `parts`.
fn assert_error(message: &str, key: &str, parts: &[&str]) {
    let prefix = format!("embedded:bad.toml: {key}: ");
    assert!(
        message.starts_with(&prefix),
        "{message:?} does not start with {prefix:?}"
    );
    for part in parts {
        assert!(
            message.contains(part),
            "{message:?} does not mention {part:?}"
        );
    }
}

fn replaced(from: &'static str, to: &'static str) -> impl Fn(&str) -> String {
    move |s| {
        assert!(s.contains(from), "the base config has no {from:?}");
        s.replacen(from, to, 1)
    }
}

fn appended(table: &'static str) -> impl Fn(&str) -> String {
    move |s| format!("{s}\n{table}\n")
}

#[test]
fn the_base_config_is_valid() {
    Scenario::from_toml(BASE, "bad.toml").unwrap();
}

#[test]
fn malformed_toml_names_the_line_and_the_key() {
    let e = error_of(replaced("steps = 600", "steps = = 600"));
    assert_error(&e, "scenario.steps", &["line 4"]);
}

#[test]
fn a_wrong_type_says_what_was_expected_in_words() {
    let range = "expected a whole number from 1 to 10,000,000";
    let cases: [(&str, &str); 6] = [
        ("steps = \"600\"", "got the string \"600\""),
        ("steps = -1", "got -1"),
        ("steps = 18446744073709551616", "got 18446744073709551616"),
        ("steps = nan", "got nan"),
        ("steps = 600.0", "got 600.0"),
        ("steps = true", "got true"),
    ];
    for (to, got) in cases {
        let e = error_of(|s| s.replace("steps = 600", to));
        assert_error(&e, "scenario.steps", &[range, got, "line 4"]);
    }
    let e = error_of(replaced("[0.0, 0.0, -4.1243]", "[0.0, 0.0]"));
    assert_error(
        &e,
        "scenario.initial_pose",
        &["expected an array of 3 values, got 2"],
    );
    let e = error_of(replaced("name = \"star\"", "name = 5"));
    assert_error(&e, "scenario.name", &["expected a string in quotes, got 5"]);
    let e = error_of(appended("[services]\nplant = 5"));
    assert_error(&e, "services.plant", &["expected a table, got 5"]);
    let e = error_of(appended("[services.plant]\nmax_restarts = -1"));
    assert_error(
        &e,
        "services.plant.max_restarts",
        &["expected a whole number from 0 to 1,000, got -1"],
    );
    let e = error_of(appended("[services.plant]\nrequired = \"yes\""));
    assert_error(
        &e,
        "services.plant.required",
        &["expected true or false, got the string \"yes\""],
    );
}

#[test]
fn a_table_defined_twice_is_named() {
    let e = error_of(appended(
        "[services.plant]\nmax_restarts = 1\n\n[services.plant]\nmax_restarts = 2",
    ));
    assert_error(&e, "services.plant", &["defined twice", "line"]);
}

#[test]
fn unknown_keys_are_rejected() {
    let e = error_of(replaced("steps = 600", "steps = 600\nstepz = 3"));
    assert_error(&e, "scenario.stepz", &["unknown key", "steps"]);
    let e = error_of(appended("[extra]\na = 1"));
    assert_error(&e, "extra", &["unknown key", "trajectory"]);
    let e = error_of(replaced("kind = \"star\"", "kind = \"star\"\nradius = 2.0"));
    assert_error(
        &e,
        "trajectory.radius",
        &[
            "not a key of the star trajectory",
            "amplitude, period_x, period_y",
        ],
    );
    let e = error_of(replaced(
        "kind = \"star\"",
        "kind = \"star\"\nperiodx = 2.0",
    ));
    assert_error(&e, "trajectory.periodx", &["unknown key"]);
    let e = error_of(appended("[services.plant]\ncmd = [\"x\"]"));
    assert_error(&e, "services.plant.cmd", &["unknown key", "command"]);
}

#[test]
fn unknown_values_list_the_choices() {
    let e = error_of(replaced("kind = \"star\"", "kind = \"spiral\""));
    assert_error(
        &e,
        "trajectory.kind",
        &[
            "unknown value \"spiral\"",
            "choices: infinity, star, circle, line, waypoints",
        ],
    );
    let e = error_of(replaced(
        "[paper]",
        "[controller.fis]\nreducer = \"fastest\"\n\n[paper_]",
    ));
    assert_error(
        &e,
        "controller.fis.reducer",
        &["unknown value \"fastest\"", "centroid-km", "centre-of-sets"],
    );
    let e = error_of(replaced("kind = \"it2-pid\"", "kind = \"lqr\""));
    assert_error(&e, "controller.kind", &["\"lqr\"", "it2-pid, kanayama"]);
    let e = error_of(appended("[services.plant]\nrestart = \"sometimes\""));
    assert_error(
        &e,
        "services.plant.restart",
        &["\"sometimes\"", "never, on-failure, always"],
    );
    let e = error_of(appended(
        "[[faults]]\nservice = \"plant\"\naction = \"explode\"\ntick = 3",
    ));
    assert_error(&e, "faults[0].action", &["\"explode\"", "kill, stop"]);
    let e = error_of(appended(
        "[[disturbance.data_faults]]\nsignal = \"speed\"\nkind = \"drop\"\nfrom_tick = 5",
    ));
    assert_error(
        &e,
        "disturbance.data_faults[0].signal",
        &["\"speed\"", "wheels, pose"],
    );
}

#[test]
fn the_controller_defaults_to_the_papers_it2_pid_with_table_ii() {
    let reference = Scenario::from_toml(BASE, "bad.toml").unwrap();
    let without_gains = BASE.replace("gains = \"table2\"\n", "");
    let without_section =
        BASE.replace("[controller]\nkind = \"it2-pid\"\ngains = \"table2\"\n", "");
    assert_ne!(without_section, BASE);
    for text in [without_gains, without_section] {
        let s = Scenario::from_toml(&text, "bad.toml").unwrap();
        assert_eq!(s.controller, reference.controller);
    }
}

#[test]
fn out_of_range_values_are_rejected() {
    let cases: [(&str, &str, &str, &str); 11] = [
        (
            "gains = \"table2\"",
            "gains = \"table2\"\nactuator = { max_wheel_acceleration = -2.0 }",
            "controller.actuator.max_wheel_acceleration",
            "must be positive and finite (got -2)",
        ),
        (
            "gains = \"table2\"",
            "gains = \"table2\"\nactuator = { anti_windup = \"conditional\" }",
            "controller.actuator.anti_windup",
            "needs a limit to act on",
        ),
        (
            "steps = 600",
            "steps = 0",
            "scenario.steps",
            "a whole number from 1 to 10,000,000 (got 0)",
        ),
        (
            "steps = 600",
            "steps = 600\nperiod = -0.1",
            "scenario.period",
            "(0, 10]",
        ),
        (
            "steps = 600",
            "steps = 600\nperiod = 0.0",
            "scenario.period",
            "(0, 10]",
        ),
        (
            "steps = 600",
            "steps = 600\ntick_deadline_ms = 5",
            "scenario.tick_deadline_ms",
            "from 10 to 60,000",
        ),
        (
            "[0.0, 0.0, -4.1243]",
            "[0.0, nan, -4.1243]",
            "scenario.initial_pose",
            "finite",
        ),
        (
            "kind = \"star\"",
            "kind = \"star\"\nperiod_x = 0.0",
            "trajectory",
            "period_x",
        ),
        (
            "[controller]",
            "[plant]\nhalf_wheelbase = 0.0\n\n[controller]",
            "plant.half_wheelbase",
            "positive",
        ),
        (
            "[controller]",
            "[disturbance]\nwheel_noise_std = -1.0\n\n[controller]",
            "disturbance.wheel_noise_std",
            "non-negative",
        ),
        (
            "[controller]",
            "[plant]\nmax_wheel_speed = -2.0\n\n[controller]",
            "plant.max_wheel_speed",
            "positive",
        ),
    ];
    for (from, to, key, part) in cases {
        assert_error(&error_of(replaced(from, to)), key, &[part]);
    }
}

#[test]
fn bad_fuzzy_options_are_rejected() {
    fn with_fis(fis: &'static str) -> impl Fn(&str) -> String {
        move |s| s.replace("[paper]", &format!("[controller.fis]\n{fis}\n\n[paper]"))
    }
    assert_error(
        &error_of(with_fis("grid_points = 1")),
        "controller.fis",
        &["grid_points", "from 2 to 100000"],
    );
    assert_error(
        &error_of(with_fis("grid_points = -3")),
        "controller.fis.grid_points",
        &["expected a whole number from 2 to 100,000, got -3"],
    );
    assert_error(
        &error_of(with_fis("sigma = -0.1")),
        "controller.fis",
        &["sigma"],
    );
    assert_error(
        &error_of(with_fis("centre_spread = -0.2")),
        "controller.fis",
        &["centre_low"],
    );
    assert_error(
        &error_of(with_fis("shape = \"trapezoidal\"\ntrapezoid_plateau = 0.8")),
        "controller.fis",
        &["trapezoid_plateau"],
    );
    let kanayama = error_of(|s| {
        s.replace(
            "kind = \"it2-pid\"\ngains = \"table2\"",
            "kind = \"kanayama\"",
        )
        .replace("[paper]", "[controller.fis]\nsigma = 0.2\n\n[paper]")
    });
    assert_error(
        &kanayama,
        "controller.fis",
        &["not a key of the kanayama controller (its keys: gains, actuator)"],
    );
}

#[test]
fn bad_waypoints_are_rejected() {
    let e = error_of(replaced(
        "kind = \"star\"",
        "kind = \"waypoints\"\npoints = [[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]]",
    ));
    assert_error(&e, "trajectory", &["points[1]"]);
    let e = error_of(replaced(
        "kind = \"star\"",
        "kind = \"circle\"\nradius = 1.0",
    ));
    assert_error(&e, "trajectory.centre", &["missing", "circle"]);
}

#[test]
fn bad_gain_sets_are_rejected() {
    let missing = error_of(replaced(
        "gains = \"table2\"",
        "gains = \"no/such/gains.toml\"",
    ));
    assert_error(
        &missing,
        "controller.gains",
        &["no/such/gains.toml", "no embedded gain set named", "table2"],
    );
    let partial = error_of(|s| {
        s.replace("gains = \"table2\"", "")
            .replace("[paper]", "[controller.gains]\nk_px1 = 1.0\n\n[paper]")
    });
    assert_error(&partial, "controller.gains.k_dx1", &["missing"]);
    let typed = error_of(replaced("gains = \"table2\"", "gains = 3"));
    assert_error(&typed, "controller.gains", &["a table of gains"]);
    let dir = crate::cli::scratch_dir("gains-nan");
    let file = dir.join("nan.toml");
    let text = include_str!("../../configs/gains/table2.toml").replace("k_x = 1.1452", "k_x = nan");
    std::fs::write(&file, text).unwrap();
    let e = error_of(|s| {
        s.replace(
            "gains = \"table2\"",
            &format!("gains = {:?}", file.display().to_string()),
        )
    });
    assert!(
        e.starts_with(&format!("{}: gains.k_x: must be finite", file.display())),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_missing_file_is_named() {
    let e = Scenario::load("configs/paper/nope.toml")
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("configs/paper/nope.toml: --config: no such file, and no embedded scenario")
            && e.contains("paper/star"),
        "{e}"
    );
}

#[test]
fn bad_service_entries_are_rejected() {
    let e = error_of(appended("[services.planet]\ncommand = [\"x\"]"));
    assert_error(&e, "services.planet", &["unknown service", "plant"]);
    let e = error_of(appended("[services.plant]\ncommand = []"));
    assert_error(&e, "services.plant.command", &["must name a program"]);
    let e = error_of(appended(
        "[services.plant]\ncommand = [\"x\"]\nexternal = true",
    ));
    assert_error(&e, "services.plant.command", &["takes no command"]);
    let e = error_of(appended(
        "[plant]\nmodel = \"dynamic\"\n[services.plant]\nros2 = { router = \"tcp/h:7447\" }",
    ));
    assert_error(&e, "plant.model", &["ROS 2 robot", "no model"]);
    let e = error_of(appended(
        "[plant]\nmodel = \"dynamic\"\nintegration = \"exact-arc\"",
    ));
    assert_error(&e, "plant.integration", &["kinematic model only"]);
    let e = error_of(appended(
        "[plant]\nmodel = \"dynamic\"\n[plant.mujoco]\ntimestep = 0.003",
    ));
    assert_error(
        &e,
        "plant.mujoco.timestep",
        &["whole number of physics steps", "0.003"],
    );
}

#[test]
fn bad_supervision_and_fault_entries_are_rejected() {
    let cases: [(&str, &str, &[&str]); 14] = [
        (
            "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"drop\"\nfrom_tick = 5\nticks = 3\n\n[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"nan\"\nfrom_tick = 7",
            "disturbance.data_faults[1]",
            &["overlaps data_faults[0]"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"drop\"\nfrom_tick = 5\nticks = 0",
            "disturbance.data_faults[0].ticks",
            &["from 1 to 1000000 (got 0)"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"drop\"\nfrom_tick = 5000",
            "disturbance.data_faults[0].from_tick",
            &["a tick of the episode, 0 to 599 (got 5000)"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"wheels\"\nkind = \"drop\"\nfrom_tick = 5\ndelay_ticks = 2",
            "disturbance.data_faults[0].delay_ticks",
            &["only a delay fault takes it, not a drop fault"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"wheels\"\nkind = \"delay\"\nfrom_tick = 5\ndelay_ticks = 0",
            "disturbance.data_faults[0].delay_ticks",
            &["from 1 to 1000"],
        ),
        ("[limits]\nmax_wheel_speed = 0.0", "limits.max_wheel_speed", &["positive"]),
        ("[services.plant]\ndeadline_ms = 50", "services.plant.deadline_ms", &["at least 200"]),
        (
            "[services.plant]\nexternal = true\nrestart = \"always\"",
            "services.plant.restart",
            &["cannot be restarted"],
        ),
        ("[services.plant]\nrestart_window_s = 0.0", "services.plant.restart_window_s", &["positive"]),
        (
            "[services.plant]\nrestart_delay_ms = 600000",
            "services.plant.restart_delay_ms",
            &["from 0 to 5,000 (got 600000)"],
        ),
        (
            "[[faults]]\nservice = \"planet\"\naction = \"kill\"\ntick = 3",
            "faults[0].service",
            &["planet", "controller"],
        ),
        (
            "[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = 601",
            "faults[0].tick",
            &["from 1 to 600 (got 601)"],
        ),
        (
            "[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = 0",
            "faults[0].tick",
            &["from 1 to 600 (got 0)"],
        ),
        (
            "[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = 3\n\n[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = = 4",
            "faults[1].tick",
            &["line"],
        ),
    ];
    for (table, key, parts) in cases {
        let e = error_of(|s| format!("{s}\n{table}\n"));
        assert_error(&e, key, parts);
    }
}

#[test]
fn a_missing_driver_program_fails_before_anything_starts() {
    let dir = crate::cli::scratch_dir("missing-driver");
    let config = dir.join("star.toml");
    std::fs::write(
        &config,
        format!("{BASE}\n[services.plant]\ncommand = [\"/nonexistent/plant-driver\"]\n"),
    )
    .unwrap();
    let output = crate::cli::it2track(&[
        "run",
        "--config",
        config.to_str().unwrap(),
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success());
    assert!(
        stderr.contains(&format!(
            "{}: services.plant.command: cannot start \"/nonexistent/plant-driver\": no such program",
            config.canonicalize().unwrap().display()
        )),
        "{stderr}"
    );
    assert!(!dir.join("run/ticks.csv").exists(), "nothing may have run");
    let sim = crate::cli::it2track(&[
        "sim",
        "--config",
        config.to_str().unwrap(),
        "--no-plots",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]);
    assert!(sim.status.success());
    assert!(
        String::from_utf8_lossy(&sim.stderr).contains("[services] configure the pipeline"),
        "sim warns that it ignores [services]"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn waypoints_load_from_a_csv_file_beside_the_scenario() {
    let dir = crate::cli::scratch_dir("waypoints-csv");
    let scenario = |trajectory: &str| {
        let path = dir.join("square.toml");
        std::fs::write(
            &path,
            BASE.replace("kind = \"star\"", trajectory)
                .replace("steps = 600", "steps = 200"),
        )
        .unwrap();
        Scenario::load(path.to_str().unwrap())
    };
    std::fs::write(
        dir.join("square.csv"),
        "t,x,y\n0,0,0\n5,1,0\n10,1,1\n15,0,1\n20,0,0\n",
    )
    .unwrap();
    let from_file = scenario("kind = \"waypoints\"\nfile = \"square.csv\"").unwrap();
    let inline = scenario(
        "kind = \"waypoints\"\npoints = [[0, 0, 0], [5, 1, 0], [10, 1, 1], [15, 0, 1], [20, 0, 0]]",
    )
    .unwrap();
    assert_eq!(
        from_file.reference().samples(),
        inline.reference().samples()
    );

    std::fs::write(dir.join("square.csv"), "t,x,y\n0,0,0\n5,one,0\n").unwrap();
    let e = scenario("kind = \"waypoints\"\nfile = \"square.csv\"")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("trajectory.file") && e.contains("square.csv: row 3"),
        "{e}"
    );
    std::fs::write(dir.join("square.csv"), "time,x,y\n0,0,0\n").unwrap();
    let e = scenario("kind = \"waypoints\"\nfile = \"square.csv\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("the header must be t,x,y"), "{e}");
    let e = scenario("kind = \"waypoints\"\nfile = \"missing.csv\"")
        .unwrap_err()
        .to_string();
    assert!(e.contains("missing.csv"), "{e}");
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn fixed_size_arrays_refuse_extra_values_naming_the_key() {
    let too_long = "expected an array of 3 values, got 4";
    for (edit, key, message) in [
        (
            replaced("[0.0, 0.0, -4.1243]", "[0.0, 0.0, -4.1243, 1.0]"),
            "scenario.initial_pose",
            too_long,
        ),
        (
            replaced("[0.0, 0.0, -4.1243]", "[0.0, 0.0, -4.1243, 1.0, 2.0]"),
            "scenario.initial_pose",
            "expected an array of 3 values, got 5",
        ),
    ] {
        assert_error(&error_of(edit), key, &[message]);
    }
    let two_of_three = "expected an array of 2 values, got 3";
    for (table, key, message) in [
        (
            "[plant]\nwheel_scale = [1.0, 1.0, 1.0]",
            "plant.wheel_scale",
            two_of_three,
        ),
        (
            "[disturbance]\nwheel_bias = [0.0, 0.0, 0.0]",
            "disturbance.wheel_bias",
            two_of_three,
        ),
        (
            "[disturbance]\npose_noise_std = [0.0, 0.0, 0.0, 0.0]",
            "disturbance.pose_noise_std",
            too_long,
        ),
        (
            "[disturbance]\npose_bias = [0.0, 0.0, 0.0, 0.0]",
            "disturbance.pose_bias",
            too_long,
        ),
        (
            "[disturbance]\nwheel_step = { tick = 5, value = [0.1, 0.1, 0.1] }",
            "disturbance.wheel_step.value",
            two_of_three,
        ),
        (
            "[disturbance]\npose_step = { tick = 5, value = [0.1, 0.1, 0.1, 0.1] }",
            "disturbance.pose_step.value",
            too_long,
        ),
    ] {
        assert_error(&error_of(appended(table)), key, &[message]);
    }
    for (trajectory, key, message) in [
        (
            "kind = \"circle\"\nradius = 1.0\ncentre = [0.0, 0.0, 0.0]",
            "trajectory.centre",
            two_of_three,
        ),
        (
            "kind = \"line\"\nstart = [0.0, 0.0, 0.0]",
            "trajectory.start",
            two_of_three,
        ),
        (
            "kind = \"waypoints\"\npoints = [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]]",
            "trajectory.points",
            "[1]: invalid length 4",
        ),
    ] {
        let e = error_of(replaced("kind = \"star\"", trajectory));
        assert_error(&e, key, &[message]);
    }
    // A tuner file.
    let tuner = "[tuner]\nname = \"t\"\n[search]\nbounds = [-6.0, 6.0, 1.0]\n\
                 [objective]\n[[objective.scenario]]\nconfig = \"paper/star\"\n";
    for (from, key) in [("bounds", "search.bounds"), ("init", "search.init")] {
        let text = tuner.replace("bounds", from);
        let Err(e) = it2track_services::tune::config::Tuning::from_toml(&text, "bad.toml") else {
            panic!("a three-value search box was accepted");
        };
        let e = e.to_string();
        assert_error(&e, key, &[two_of_three]);
    }
    // A campaign, through its scenario.
    let dir = crate::cli::scratch_dir("too-long-array");
    std::fs::write(
        dir.join("bad.toml"),
        BASE.replace("[0.0, 0.0, -4.1243]", "[0.0, 0.0, -4.1243, 1.0]"),
    )
    .unwrap();
    let campaign = dir.join("campaign.toml");
    std::fs::write(
        &campaign,
        "[campaign]\nname = \"c\"\nscenario = \"bad.toml\"\n\n[[case]]\nname = \"a\"\nexpect = [\"completed = true\"]\n",
    )
    .unwrap();
    let Err(e) = it2track_services::campaign::Campaign::load(campaign.to_str().unwrap()) else {
        panic!("a campaign on a scenario with a four-value pose was accepted");
    };
    let e = e.to_string();
    assert!(
        e.contains("bad.toml: scenario.initial_pose: ") && e.contains(too_long),
        "{e}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_estimator_entries_are_rejected() {
    let cases: [(&'static str, &str, &str); 3] = [
        (
            "[estimator]\nmeasurement_noise_std = [0.01, 0.0, 0.01]",
            "estimator.measurement_noise_std",
            "positive and finite (got [0.01, 0.0, 0.01])",
        ),
        (
            "[estimator]\nprocess_noise_std = [0.01, nan, 0.01]",
            "estimator.process_noise_std",
            "positive and finite",
        ),
        (
            "[estimator]\nkind = \"particle\"",
            "estimator.kind",
            "unknown key",
        ),
    ];
    for (table, key, part) in cases {
        assert_error(&error_of(appended(table)), key, &[part]);
    }
    // Supervising or faulting an estimator the scenario does not run is refused.
    for (table, key) in [
        (
            "[services.estimator]\nmax_restarts = 2",
            "services.estimator",
        ),
        (
            "[[faults]]\nservice = \"estimator\"\naction = \"kill\"\ntick = 5",
            "faults[0].service",
        ),
    ] {
        assert_error(
            &error_of(appended(table)),
            key,
            &["the estimator does not run in this scenario: it runs with [estimator]"],
        );
        let with = format!("{BASE}\n[estimator]\n{table}\n");
        assert!(Scenario::from_toml(&with, "on.toml").is_ok(), "{with}");
    }
    let on = Scenario::from_toml(&appended("[estimator]")(BASE), "on.toml").unwrap();
    assert_eq!(on.estimator, Some(Default::default()));
    assert_eq!(
        Scenario::from_toml(BASE, "off.toml").unwrap().estimator,
        None
    );
}

//! Bad scenario and gain files: each gets an error naming the file, the key and the problem.

use it2track_services::scenario::Scenario;

const BASE: &str = include_str!("../../configs/paper/star.toml");

/// Applies `edit` to the star scenario and returns the error text.
fn error_of(edit: impl Fn(&str) -> String) -> String {
    match Scenario::from_toml(&edit(BASE), "bad.toml") {
        Ok(_) => panic!("the edited config was accepted:\n{}", edit(BASE)),
        Err(e) => e.to_string(),
    }
}

fn assert_names(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(
            message.contains(part),
            "{message:?} does not mention {part:?}"
        );
    }
    assert!(
        message.starts_with("embedded:bad.toml: "),
        "{message:?} does not name the file"
    );
}

#[test]
fn the_base_config_is_valid() {
    Scenario::from_toml(BASE, "bad.toml").unwrap();
}

#[test]
fn malformed_toml_names_the_line() {
    let e = error_of(|s| s.replace("steps = 600", "steps = = 600"));
    assert_names(&e, &["line 4"]);
}

#[test]
fn unknown_keys_are_rejected() {
    assert_names(
        &error_of(|s| s.replace("steps = 600", "steps = 600\nstepz = 3")),
        &["stepz"],
    );
    assert_names(&error_of(|s| format!("{s}\n[extra]\na = 1\n")), &["extra"]);
    assert_names(
        &error_of(|s| s.replace("kind = \"star\"", "kind = \"star\"\nradius = 2.0")),
        &["radius"],
    );
}

#[test]
fn unknown_names_list_the_choices() {
    assert_names(
        &error_of(|s| s.replace("kind = \"star\"", "kind = \"spiral\"")),
        &["spiral", "infinity"],
    );
    assert_names(
        &error_of(|s| {
            format!("{s}\n[controller.fis]\nreducer = \"fastest\"\n").replace("[paper]", "[paper_]")
        }),
        &["fastest"],
    );
}

#[test]
fn out_of_range_values_are_rejected() {
    let cases: [(&str, &str, &str); 8] = [
        ("steps = 600", "steps = 0", "scenario.steps"),
        (
            "steps = 600",
            "steps = 600\nperiod = -0.1",
            "scenario.period",
        ),
        (
            "steps = 600",
            "steps = 600\nperiod = 0.0",
            "scenario.period",
        ),
        (
            "[0.0, 0.0, -4.1243]",
            "[0.0, nan, -4.1243]",
            "scenario.initial_pose",
        ),
        (
            "kind = \"star\"",
            "kind = \"star\"\nperiod_x = 0.0",
            "period_x",
        ),
        (
            "[controller]",
            "[plant]\nhalf_wheelbase = 0.0\n\n[controller]",
            "plant.half_wheelbase",
        ),
        (
            "[controller]",
            "[disturbance]\nwheel_noise_std = -1.0\n\n[controller]",
            "disturbance.wheel_noise_std",
        ),
        (
            "[controller]",
            "[plant]\nmax_wheel_speed = -2.0\n\n[controller]",
            "plant.max_wheel_speed",
        ),
    ];
    for (from, to, key) in cases {
        assert_names(&error_of(|s| s.replace(from, to)), &[key]);
    }
}

#[test]
fn bad_fuzzy_options_are_rejected() {
    fn with_fis(fis: &'static str) -> impl Fn(&str) -> String {
        move |s| s.replace("[paper]", &format!("[controller.fis]\n{fis}\n\n[paper]"))
    }
    assert_names(
        &error_of(with_fis("grid_points = 1")),
        &["controller.fis", "grid_points"],
    );
    assert_names(
        &error_of(with_fis("sigma = -0.1")),
        &["controller.fis", "sigma"],
    );
    assert_names(
        &error_of(with_fis("centre_spread = -0.2")),
        &["controller.fis", "centre_low"],
    );
    assert_names(
        &error_of(with_fis("shape = \"trapezoidal\"\ntrapezoid_plateau = 0.8")),
        &["controller.fis", "trapezoid_plateau"],
    );
}

#[test]
fn bad_waypoints_are_rejected() {
    let e = error_of(|s| {
        s.replace(
            "kind = \"star\"",
            "kind = \"waypoints\"\npoints = [[0.0, 0.0, 0.0], [0.0, 1.0, 1.0]]",
        )
    });
    assert_names(&e, &["trajectory", "points[1]"]);
}

#[test]
fn bad_gain_sets_are_rejected() {
    let missing = error_of(|s| s.replace("gains = \"table2\"", "gains = \"no/such/gains.toml\""));
    assert_names(&missing, &["controller.gains", "no/such/gains.toml"]);
    let inline = "[controller.gains]\nk_px1 = 1.0";
    let partial = error_of(|s| {
        s.replace("gains = \"table2\"", "")
            .replace("[paper]", &format!("{inline}\n\n[paper]"))
    });
    assert_names(&partial, &["gains", "k_dx1", "missing"]);
    let dir = std::env::temp_dir().join(format!("it2track-gains-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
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
        e.contains("nan.toml") && e.contains("gains.k_x") && e.contains("finite"),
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
        e.contains("configs/paper/nope.toml") && e.contains("no such file"),
        "{e}"
    );
}

#[test]
fn bad_service_entries_are_rejected() {
    fn with(table: &'static str) -> impl Fn(&str) -> String {
        move |s| format!("{s}\n{table}\n")
    }
    let e = error_of(with("[services.planet]\ncommand = [\"x\"]"));
    assert_names(&e, &["services.planet", "unknown service", "plant"]);
    let e = error_of(with("[services.plant]\ncommand = []"));
    assert_names(&e, &["services.plant.command", "must name a program"]);
    let e = error_of(with("[services.plant]\ncommand = [\"x\"]\nexternal = true"));
    assert_names(&e, &["services.plant", "takes no command"]);
    let e = error_of(with("[services.plant]\ncmd = [\"x\"]"));
    assert_names(&e, &["unknown field `cmd`"]);
}

#[test]
fn bad_supervision_and_fault_entries_are_rejected() {
    fn with(table: &'static str) -> impl Fn(&str) -> String {
        move |s| format!("{s}\n{table}\n")
    }
    let cases: [(&str, &[&str]); 13] = [
        (
            "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"drop\"\nfrom_tick = 5\nticks = 3\n\n[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"nan\"\nfrom_tick = 7",
            &["disturbance.data_faults", "overlap"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"pose\"\nkind = \"drop\"\nfrom_tick = 5\nticks = 0",
            &["disturbance.data_faults", "ticks must be between 1"],
        ),
        (
            "[[disturbance.data_faults]]\nsignal = \"speed\"\nkind = \"drop\"\nfrom_tick = 5",
            &["speed", "wheels"],
        ),
        (
            "[limits]\nmax_wheel_speed = 0.0",
            &["limits.max_wheel_speed", "positive"],
        ),
        (
            "[services.plant]\ndeadline_ms = 50",
            &["services.plant.deadline_ms", "at least 200"],
        ),
        (
            "[services.plant]\nrestart = \"sometimes\"",
            &["sometimes", "on-failure"],
        ),
        (
            "[services.plant]\nexternal = true\nrestart = \"always\"",
            &["services.plant.restart", "cannot be restarted"],
        ),
        (
            "[services.plant]\nrestart_window_s = 0.0",
            &["services.plant.restart_window_s", "positive"],
        ),
        (
            "[services.plant]\nrestart_delay_ms = 600000",
            &["services.plant.restart_delay_ms", "at most 5000"],
        ),
        (
            "[services.plant]\nmax_restarts = -1",
            &["line", "invalid value: integer `-1`, expected u32"],
        ),
        (
            "[[faults]]\nservice = \"planet\"\naction = \"kill\"\ntick = 3",
            &["faults[0].service", "planet", "controller"],
        ),
        (
            "[[faults]]\nservice = \"plant\"\naction = \"kill\"\ntick = 601",
            &["faults[0].tick", "at most steps (600)"],
        ),
        (
            "[[faults]]\nservice = \"plant\"\naction = \"explode\"\ntick = 3",
            &["explode", "kill"],
        ),
    ];
    for (table, parts) in cases {
        assert_names(&error_of(with(table)), parts);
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
        stderr.contains("cannot start service plant (/nonexistent/plant-driver)"),
        "{stderr}"
    );
    assert!(!dir.join("run/ticks.csv").exists(), "nothing may have run");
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

//! A run's shared memory belongs to its user: another user can neither read it nor join the
//! run to publish commands into it.

use crate::cli::{scratch_dir, sim_json};
use crate::wait::until_true;
use std::os::unix::fs::PermissionsExt;
use std::path::Path;
use std::process::{Command, Stdio};

/// A uid no account uses: the second user.
const INTRUDER_UID: &str = "64123";

fn mode(path: &Path) -> u32 {
    std::fs::metadata(path).unwrap().permissions().mode() & 0o777
}

/// `command` run as the second user (setpriv needs root; `sudo -n` provides it otherwise).
fn as_second_user(program: &str, args: &[&str]) -> std::process::Output {
    let setpriv = [
        "setpriv",
        &format!("--reuid={INTRUDER_UID}"),
        &format!("--regid={INTRUDER_UID}"),
        "--clear-groups",
        program,
    ]
    .map(str::to_string);
    let root = nix::unistd::getuid().is_root();
    let mut command = if root {
        Command::new(&setpriv[0])
    } else {
        let mut c = Command::new("sudo");
        c.args(["-n", &setpriv[0]]);
        c
    };
    let out = command.args(&setpriv[1..]).args(args).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        !stderr.contains("setpriv: setresuid failed") && !stderr.contains("sudo:"),
        "switching to a second uid needs root (CI runs as root) or passwordless sudo: {stderr}"
    );
    out
}

#[test]
fn another_user_cannot_join_a_run() {
    let dir = scratch_dir("security");
    let out = dir.join("run");
    let nominal = sim_json(&dir, "paper/star", None);
    // Paced at 20 ms, the run lasts 12 s at least: the checks below run while it is going,
    // which the end of the test checks.
    let mut run = Command::new(env!("CARGO_BIN_EXE_it2track"))
        .args(["run", "--config", "paper/star", "--tick-ms", "20", "--json"])
        .args(["--no-plots", "--out", out.to_str().unwrap()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = run.id();
    let iox_config = out.join("iceoryx2.toml");
    until_true("the run's first ticks", || {
        std::fs::read_to_string(out.join("ticks.csv")).is_ok_and(|t| t.lines().count() > 5)
    });
    let prefix = format!("it2t{pid}_");
    let shared: Vec<_> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .filter(|e| e.file_name().to_string_lossy().starts_with(&prefix))
        .collect();
    assert!(!shared.is_empty(), "the run has no shared memory");
    for e in &shared {
        assert_eq!(
            mode(&e.path()) & 0o077,
            0,
            "{:?} is open to others",
            e.path()
        );
    }
    let root = std::env::temp_dir().join(format!("it2track-iox-{}", nix::unistd::getuid()));
    assert_eq!(mode(&root), 0o700);
    assert_eq!(mode(&root.join(pid.to_string())), 0o700);

    // The second user tries to join as a controller, which publishes wheel commands.
    let intruder = as_second_user(
        env!("CARGO_BIN_EXE_it2track"),
        &[
            "service",
            "controller",
            "--config",
            "paper/star",
            "--run-dir",
            dir.to_str().unwrap(),
            "--iox-config",
            iox_config.to_str().unwrap(),
        ],
    );
    let stderr = String::from_utf8_lossy(&intruder.stderr);
    assert!(!intruder.status.success(), "the second user joined");
    assert!(stderr.contains("cannot create node controller"), "{stderr}");
    for e in &shared {
        let read = as_second_user("cat", &[e.path().to_str().unwrap()]);
        assert!(
            !read.status.success(),
            "the second user read {:?}",
            e.path()
        );
    }

    assert!(
        run.try_wait().unwrap().is_none() && shared.iter().all(|e| e.path().exists()),
        "the run ended before the checks were done: they prove nothing"
    );
    let result: serde_json::Value =
        serde_json::from_slice(&run.wait_with_output().unwrap().stdout).unwrap();
    assert_eq!(result["mse"], nominal["mse"], "the run was disturbed");
    assert_eq!(result["supervision"]["faults"], serde_json::json!([]));
    std::fs::remove_dir_all(dir).unwrap();
}

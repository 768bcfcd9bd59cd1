//! Beyond one host, on Zenoh over the loopback interface of a network namespace of each
//! test's own (so its fixed ports are nobody else's): tuning workers give the in-process
//! result bit for bit, also when one is killed and another hangs mid-run; a worker refuses
//! another config's requests; a remote plant gives the local plant's MSE, and its loss is
//! reported.

use crate::cli::{it2track, scratch_dir, stdout_json};
use crate::driver::wait_for_ticks;
use crate::netns::Netns;
use crate::wait::until_true;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStderr, Command, Stdio};

/// The first port a test's hosts listen on, in its own namespace.
pub const PORT: u16 = 7447;

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// A tuner config of `generations` x 6 candidates on a `steps`-step star, in `dir`.
fn tuner_config(dir: &Path, label: &str, steps: u64, generations: usize) -> String {
    std::fs::write(
        dir.join(format!("star-{steps}.toml")),
        format!(
            "[scenario]\nname = \"star-{steps}\"\nsteps = {steps}\ninitial_pose = [0.2, 0.1, -4.1243]\n\
             [trajectory]\nkind = \"star\"\n[controller]\nkind = \"it2-pid\"\ngains = \"table2\"\n\
             [disturbance]\nwheel_sine = {{ amplitude = 0.1, angular_frequency = 2.0 }}\n"
        ),
    )
    .unwrap();
    let path = dir.join(format!("tune-{label}.toml"));
    std::fs::write(
        &path,
        format!(
            "[tuner]\nname = \"{label}\"\nseed = 5\npopulation = 6\ngenerations = {generations}\n\
             [search]\nstart = [\"table2\"]\n\
             [objective]\n[[objective.scenario]]\nconfig = \"star-{steps}.toml\"\n"
        ),
    )
    .unwrap();
    path.display().to_string()
}

/// A worker process, killed when dropped.
struct Worker {
    child: Child,
    /// A pipeline worker's run.
    out: std::path::PathBuf,
    /// Kept open: the worker reports refusals on it.
    _stderr: BufReader<ChildStderr>,
}

impl Worker {
    fn start(netns: &Netns, config: &str, port: u16, namespace: &str) -> Worker {
        Worker::on(netns, config, port, namespace, "inproc")
    }

    /// Started in `netns`, and serving once this returns.
    fn on(netns: &Netns, config: &str, port: u16, namespace: &str, backend: &str) -> Worker {
        let out = std::env::temp_dir().join(format!("it2track-test-worker-{namespace}-{port}"));
        let mut child = netns
            .it2track()
            .args([
                "worker",
                "--config",
                config,
                "--threads",
                "1",
                "--backend",
                backend,
            ])
            .args([
                "--listen",
                &endpoint(port),
                "--namespace",
                namespace,
                "--out",
            ])
            .arg(&out)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("a worker starts");
        let mut stderr = BufReader::new(child.stderr.take().unwrap());
        let mut line = String::new();
        stderr.read_line(&mut line).unwrap();
        assert!(
            line.contains("serving") && line.contains(backend),
            "the worker said {line:?}"
        );
        Worker {
            child,
            out,
            _stderr: stderr,
        }
    }

    fn signal(&self, signal: &str) {
        let status = Command::new("kill")
            .args([signal, &self.child.id().to_string()])
            .status()
            .unwrap();
        assert!(status.success());
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.signal("-CONT");
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_dir_all(&self.out);
    }
}

fn read(path: impl AsRef<Path>) -> String {
    std::fs::read_to_string(path.as_ref())
        .unwrap_or_else(|e| panic!("{}: {e}", path.as_ref().display()))
}

/// The history without its wall-clock column.
fn history(dir: &Path) -> Vec<String> {
    read(dir.join("history.csv"))
        .lines()
        .map(|l| l.rsplit_once(',').unwrap().0.to_string())
        .collect()
}

/// A tuning run in `netns` (in process, or on workers there).
fn tune(netns: &Netns, config: &str, out: &Path, extra: &[&str]) -> Command {
    let mut command = netns.it2track();
    command
        .args(["tune", "--json", "--config", config, "--out"])
        .arg(out)
        .args(extra);
    command
}

/// `config` with a `[zenoh]` namespace of its own, which keeps parallel tests apart.
fn in_namespace(config: &str, namespace: &str) -> String {
    let path = format!("{}-{namespace}.toml", config.trim_end_matches(".toml"));
    std::fs::write(
        &path,
        read(config) + &format!("[zenoh]\nnamespace = \"{namespace}\"\n"),
    )
    .unwrap();
    path
}

fn same_run(a: &Value, a_dir: &Path, b: &Value, b_dir: &Path) {
    assert_eq!(a["gains"], b["gains"]);
    assert_eq!(a["best_cost"], b["best_cost"]);
    assert_eq!(a["scenarios"], b["scenarios"]);
    assert_eq!(a["evaluations"], b["evaluations"]);
    assert_eq!(history(a_dir), history(b_dir));
    assert_eq!(
        read(a_dir.join("gains.toml")),
        read(b_dir.join("gains.toml"))
    );
}

/// One worker evaluates in process, the other through a live pipeline of its own.
#[test]
fn two_workers_give_the_in_process_run_bit_for_bit() {
    let dir = scratch_dir("zenoh-workers");
    let netns = Netns::new("two");
    let namespace = format!("test-{}-two", std::process::id());
    let config = in_namespace(&tuner_config(&dir, "two", 150, 5), &namespace);
    let ports = [PORT, PORT + 1];
    let _workers = [
        Worker::on(&netns, &config, ports[0], &namespace, "inproc"),
        Worker::on(&netns, &config, ports[1], &namespace, "pipeline"),
    ];
    // The workers serve the objective, whatever the algorithm: the firefly, then CMA-ES.
    let cma_es = config.replace(".toml", "-cma-es.toml");
    std::fs::write(
        &cma_es,
        read(&config).replacen(
            "[search]",
            "[algorithm]\nkind = \"cma-es\"\npopulation = 4\n[search]",
            1,
        ),
    )
    .unwrap();
    let at = format!("{},{}", endpoint(ports[0]), endpoint(ports[1]));
    for (label, config) in [("firefly-yang", &config), ("cma-es", &cma_es)] {
        let local = dir.join(format!("local-{label}"));
        let farmed = dir.join(format!("farmed-{label}"));
        let a = stdout_json(&tune(&netns, config, &local, &[]).output().unwrap());
        let b = stdout_json(
            &tune(&netns, config, &farmed, &["--workers-at", &at])
                .output()
                .unwrap(),
        );
        assert_eq!(b["backend"], "zenoh-workers", "{b}");
        assert_eq!(b["algorithm"], label, "{b}");
        same_run(&a, &local, &b, &farmed);
    }
    std::fs::remove_dir_all(dir).unwrap();
}

/// Waits until the run in `out` has finished `generations` generations.
fn wait_for_generations(out: &Path, generations: usize) {
    until_true(
        &format!("{generations} generations in {}", out.display()),
        || {
            std::fs::read_to_string(out.join("history.csv"))
                .map_or(0, |h| h.lines().count().saturating_sub(1))
                >= generations
        },
    );
}

#[test]
fn a_killed_and_a_hung_worker_leave_the_result_unchanged() {
    let dir = scratch_dir("zenoh-faults");
    let netns = Netns::new("faults");
    let namespace = format!("test-{}-faults", std::process::id());
    let config = in_namespace(&tuner_config(&dir, "faults", 1000, 40), &namespace);
    let ports = [PORT, PORT + 1, PORT + 2];
    let workers: Vec<Worker> = ports
        .iter()
        .map(|&p| Worker::start(&netns, &config, p, &namespace))
        .collect();
    let local = dir.join("local");
    let farmed = dir.join("farmed");
    let at: Vec<String> = ports.iter().map(|&p| endpoint(p)).collect();
    let run = tune(&netns, &config, &farmed, &["--workers-at", &at.join(",")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_generations(&farmed, 3);
    // The tuner held still while the faults are made, so they fall within its run.
    let signal = |signal: &str, pid: u32| {
        let sent = Command::new("kill")
            .args([signal, &pid.to_string()])
            .status();
        assert!(sent.unwrap().success());
    };
    signal("-STOP", run.id());
    workers[0].signal("-KILL");
    workers[1].signal("-STOP");
    signal("-CONT", run.id());
    let b = stdout_json(&run.wait_with_output().unwrap());
    let a = stdout_json(&tune(&netns, &config, &local, &[]).output().unwrap());
    assert_eq!(b["complete"], true, "{b}");
    same_run(&a, &local, &b, &farmed);
    // Both faults were met: the killed and the hung worker are known gone.
    let hosts = b["hosts"]["workers"].as_array().unwrap();
    let lost = hosts.iter().filter(|w| w["alive"] == false).count();
    assert_eq!((hosts.len(), lost), (3, 2), "{b}");
    drop(workers);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn with_no_worker_left_the_run_stops_with_a_checkpoint_to_resume() {
    let dir = scratch_dir("zenoh-none-left");
    let config = tuner_config(&dir, "alone", 1000, 30);
    let netns = Netns::new("alone");
    let namespace = format!("test-{}-alone", std::process::id());
    let port = PORT;
    let worker = Worker::start(&netns, &config, port, &namespace);
    let farmed = dir.join("farmed");
    let with_short_wait = in_namespace(&config, &namespace);
    std::fs::write(&with_short_wait, read(&with_short_wait) + "wait_s = 1.0\n").unwrap();
    let run = tune(
        &netns,
        &with_short_wait,
        &farmed,
        &["--workers-at", &endpoint(port)],
    )
    .stdout(Stdio::piped())
    .stderr(Stdio::piped())
    .spawn()
    .unwrap();
    wait_for_generations(&farmed, 2);
    worker.signal("-KILL");
    let out = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("no tuning worker left (none is alive)"),
        "{stderr}"
    );
    assert!(
        stderr.contains(&format!("--resume {}", farmed.display())),
        "{stderr}"
    );
    // Resumed here, in process: the same run as one never farmed out.
    let resumed = stdout_json(&it2track(&[
        "tune",
        "--json",
        "--resume",
        farmed.to_str().unwrap(),
    ]));
    let local = dir.join("local");
    let a = stdout_json(
        &tune(&netns, &with_short_wait, &local, &[])
            .output()
            .unwrap(),
    );
    same_run(&a, &local, &resumed, &farmed);
    drop(worker);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_worker_refuses_another_configs_requests() {
    let dir = scratch_dir("zenoh-refused");
    let served = tuner_config(&dir, "served", 150, 3);
    let other = tuner_config(&dir, "other", 200, 3);
    let netns = Netns::new("refused");
    let namespace = format!("test-{}-refused", std::process::id());
    let port = PORT;
    let _worker = Worker::start(&netns, &served, port, &namespace);
    let with_short_wait = in_namespace(&other, &namespace);
    std::fs::write(&with_short_wait, read(&with_short_wait) + "wait_s = 1.0\n").unwrap();
    let out = tune(
        &netns,
        &with_short_wait,
        &dir.join("out"),
        &["--workers-at", &endpoint(port)],
    )
    .output()
    .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        stderr.contains("refused: the request's objective"),
        "{stderr}"
    );
    assert!(
        stderr.contains("start the worker with the tuner's config"),
        "{stderr}"
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn bad_zenoh_settings_name_their_key() {
    let dir = scratch_dir("zenoh-bad");
    let config = tuner_config(&dir, "bad", 150, 2);
    for (line, key) in [
        ("connect = [\"udp/127.0.0.1:7447\"]", "zenoh.connect"),
        ("namespace = \"a/*\"", "zenoh.namespace"),
        ("lease_ms = 10", "zenoh.lease_ms"),
        ("listen = 3", "zenoh.listen"),
    ] {
        let path = dir.join("bad-zenoh.toml");
        std::fs::write(&path, read(&config) + &format!("[zenoh]\n{line}\n")).unwrap();
        let out = it2track(&["tune", "--config", path.to_str().unwrap()]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(stderr.contains(key), "{line}: {stderr}");
    }
    let out = it2track(&[
        "tune",
        "--config",
        &config,
        "--workers-at",
        "127.0.0.1:7447",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("--workers-at") && stderr.contains("tcp/HOST:PORT"),
        "{stderr}"
    );
    let out = it2track(&["worker", "--config", &config]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("needs --listen or --connect"), "{stderr}");
    std::fs::remove_dir_all(dir).unwrap();
}

/// The paper's robust star with its plant on "another host", reached through Zenoh.
pub fn remote_plant_scenario(dir: &Path, namespace: &str, port: u16, plant: &str) -> String {
    let path = dir.join("star-robust-remote.toml");
    let base = include_str!("../../configs/paper/star-robust.toml");
    std::fs::write(
        &path,
        format!(
            "{base}\n[services.plant]\nremote = true\n{plant}\n\
             [zenoh]\nnamespace = \"{namespace}\"\nlisten = [\"{}\"]\n",
            endpoint(port)
        ),
    )
    .unwrap();
    path.display().to_string()
}

/// `it2track service plant` on the remote host, reaching the run's bridge at `port`.
pub fn remote_plant(netns: &Netns, config: &str, port: u16) -> Child {
    netns
        .it2track()
        .args([
            "service",
            "plant",
            "--config",
            config,
            "--zenoh",
            &endpoint(port),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the remote plant starts")
}

pub fn paced_run(netns: &Netns, config: &str, out: &Path) -> Command {
    let mut command = netns.it2track();
    command
        .args([
            "run",
            "--config",
            config,
            "--json",
            "--no-plots",
            "--tick-ms",
            "10",
            "--out",
        ])
        .arg(out);
    command
}

#[test]
fn a_remote_plant_gives_the_local_plants_mse() {
    let dir = scratch_dir("zenoh-remote-plant");
    let netns = Netns::new("remote");
    let namespace = format!("test-{}-remote", std::process::id());
    let port = PORT;
    let config = remote_plant_scenario(&dir, &namespace, port, "");
    let mut plant = remote_plant(&netns, &config, port);
    let remote_run = paced_run(&netns, &config, &dir.join("remote"))
        .output()
        .unwrap();
    // The remote plant's exit after the shutdown tick is its normal end, not a loss.
    let stderr = String::from_utf8_lossy(&remote_run.stderr);
    assert!(!stderr.contains("left"), "{stderr}");
    let remote = stdout_json(&remote_run);
    let local = stdout_json(
        &paced_run(&netns, "paper/star-robust", &dir.join("local"))
            .output()
            .unwrap(),
    );
    assert_eq!(remote["lost_ticks"], 0, "{remote}");
    assert_eq!(remote["mse"], local["mse"]);
    assert_eq!(remote["steps"], local["steps"]);
    // The shutdown tick reached the remote host too.
    assert!(plant.wait().unwrap().success());
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_killed_remote_plant_is_reported_and_ends_the_episode_as_configured() {
    let dir = scratch_dir("zenoh-remote-killed");
    let netns = Netns::new("killed");
    let namespace = format!("test-{}-killed", std::process::id());
    let port = PORT;
    let config = remote_plant_scenario(
        &dir,
        &namespace,
        port,
        "restart = \"never\"\nrequired = false",
    );
    let mut plant = remote_plant(&netns, &config, port);
    let out = dir.join("run");
    let run = paced_run(&netns, &config, &out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    wait_for_ticks(&out, 50);
    plant.kill().unwrap();
    plant.wait().unwrap();
    let output = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        stderr.contains("bridge plant: the remote plant ")
            && stderr.contains(" left: its liveliness token"),
        "{stderr}"
    );
    let report: Value =
        serde_json::from_slice(&output.stdout).unwrap_or_else(|e| panic!("{e}: {stderr}"));
    let faults = report["supervision"]["faults"].as_array().unwrap();
    assert_eq!(faults.len(), 1, "{report}");
    assert_eq!(faults[0]["service"], "plant", "{report}");
    assert!(
        faults[0]["cause"]
            .as_str()
            .unwrap()
            .starts_with("(remote) left: its liveliness token is gone"),
        "{report}"
    );
    // 50 lines of ticks.csv: its header and 49 ticks.
    assert!(faults[0]["tick"].as_u64().unwrap() >= 49, "{report}");
    assert_eq!(report["completed"], false, "{report}");
    let plant = &report["supervision"]["services"][1];
    assert_eq!(
        (&plant["name"], &plant["remote"]),
        (&"plant".into(), &true.into())
    );
    std::fs::remove_dir_all(dir).unwrap();
}

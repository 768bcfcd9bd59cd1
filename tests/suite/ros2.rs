//! A ROS 2 robot on rmw_zenoh as the plant. The wire against golden values and against
//! fixtures from PyPI rosbags (an independent implementation), the type hashes recomputed from
//! their canonical type descriptions; then whole runs against a strict emulated robot
//! (orchestrator/assets/ros2_robot.py) on Zenoh 1.4 and 1.6, each in a network namespace of
//! its own, and the plant's refusals of a robot it cannot drive.

use crate::cli::{python, scratch_dir, stdout_json};
use crate::netns::Netns;
use crate::wait::until_true;
use it2track_services::config::ros2::Ros2Robot;
use it2track_services::config::scenario::Scenario;
use it2track_services::model::odometry::Placement;
use it2track_types::Pose;
use it2track_zenoh::ros2::wire::{
    self, data_key, Attachment, AttachmentForm, EntityKind, MessageType, Odometry, Qos, Token,
    TokenTopic, Twist, TwistStamped,
};
use serde_json::Value;
use sha2::{Digest, Sha256};
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};

const FIXTURES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/ros2");

fn fixtures() -> Value {
    let text = std::fs::read_to_string(format!("{FIXTURES}/messages.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn unhex(text: &str) -> Vec<u8> {
    (0..text.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&text[i..i + 2], 16).unwrap())
        .collect()
}

fn vector(v: &Value) -> wire::Vector3 {
    let c = |i: usize| v[i].as_f64().unwrap();
    wire::Vector3 {
        x: c(0),
        y: c(1),
        z: c(2),
    }
}

fn twist_of(case: &Value) -> Twist {
    Twist {
        linear: vector(&case["linear"]),
        angular: vector(&case["angular"]),
    }
}

#[test]
fn data_keys_carry_the_domain_the_namespaced_topic_and_the_type_hash() {
    let robot = |namespace: &str| Ros2Robot {
        router: "tcp/192.0.2.1:7447".into(),
        namespace: namespace.into(),
        ..Ros2Robot::default()
    };
    let twist = "geometry_msgs::msg::dds_::Twist_/RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a";
    let cases = [
        (0, "", "cmd_vel", format!("0/cmd_vel/{twist}")),
        (
            30,
            "robot1",
            "cmd_vel",
            format!("30/robot1/cmd_vel/{twist}"),
        ),
        (
            7,
            "/fleet/robot1/",
            "base/cmd_vel",
            format!("7/fleet/robot1/base/cmd_vel/{twist}"),
        ),
        (0, "robot1", "/cmd_vel", format!("0/cmd_vel/{twist}")),
    ];
    for (domain, namespace, topic, key) in cases {
        let resolved = robot(namespace).topic(topic);
        assert_eq!(data_key(domain, &resolved, MessageType::Twist), key);
    }
    assert_eq!(
        data_key(0, "/odom", MessageType::Odometry),
        "0/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
    );
}

#[test]
fn qos_strings_leave_rmw_zenohs_defaults_empty() {
    assert_eq!(Qos::DEFAULT.key(), "::,10:,:,:,,");
    let other = Qos {
        best_effort: true,
        transient_local: true,
        keep_all: true,
        depth: 42,
    };
    assert_eq!(other.key(), "2:1:2,:,:,:,,");
    for q in [Qos::DEFAULT, other] {
        assert_eq!(Qos::parse(&q.key()), Ok(q));
    }
    // Written with every value, as an rmw_zenoh peer may write them.
    let explicit = Qos::parse("1:2:1,5:9223372036,854775807:,:1,,").unwrap();
    assert_eq!((explicit.best_effort, explicit.depth), (false, 5));
    for bad in [
        "::,10:,:,:",
        "::10:,:,:,,",
        "7::,10:,:,:,,",
        "::,x:,:,:,,",
        "::,10:,:,:2,,",
    ] {
        assert!(Qos::parse(bad).is_err(), "{bad}");
    }
}

fn token(kind: EntityKind, id: &str, topic: Option<(&str, MessageType)>) -> Token {
    Token {
        domain: 30,
        zid: "a1b2c3".into(),
        nid: "0".into(),
        id: id.into(),
        kind,
        enclave: "/".into(),
        namespace: "/robot1".into(),
        node: "it2track".into(),
        topic: topic.map(|(name, m)| TokenTopic {
            name: name.into(),
            type_name: m.dds_name().into(),
            hash: m.hash().into(),
            qos: Qos::DEFAULT,
        }),
    }
}

#[test]
fn tokens_are_written_and_read_as_rmw_zenoh_validates_them() {
    let node = token(EntityKind::Node, "0", None);
    assert_eq!(node.key(), "@ros2_lv/30/a1b2c3/0/0/NN/%/%robot1/it2track");
    let publisher = token(
        EntityKind::Publisher,
        "1",
        Some(("/robot1/cmd_vel", MessageType::TwistStamped)),
    );
    assert_eq!(
        publisher.key(),
        "@ros2_lv/30/a1b2c3/0/1/MP/%/%robot1/it2track/%robot1%cmd_vel/\
         geometry_msgs::msg::dds_::TwistStamped_/\
         RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64/::,10:,:,:,,"
    );
    let subscription = token(
        EntityKind::Subscription,
        "2",
        Some(("/odom", MessageType::Odometry)),
    );
    for t in [&node, &publisher, &subscription] {
        assert_eq!(Token::parse(&t.key()).as_ref(), Ok(t));
    }
    // An empty namespace and enclave are `%`: no field of a token may be empty.
    let root = Token {
        namespace: "/".into(),
        ..node.clone()
    };
    assert_eq!(root.key(), "@ros2_lv/30/a1b2c3/0/0/NN/%/%/it2track");
    let key = subscription.key();
    for bad in [
        key.replace("@ros2_lv", "@ros2_xx"),
        key.replace("/MS/", "/XX/"),
        key.replace("/%/%robot1", "//%robot1"),
        key.replace("/30/", "/thirty/"),
        "@ros2_lv/30/a1b2c3/0/2/MS/%/%robot1/it2track/%odom".into(),
        "@ros2_lv/30/a1b2c3/0/0/NN/%".into(),
        key.replace("::,10:,:,:,,", "::,10"),
    ] {
        assert!(Token::parse(&bad).is_err(), "{bad}");
    }
}

#[test]
fn attachments_in_both_forms() {
    let a = Attachment {
        sequence: 7,
        timestamp_ns: 1_767_225_600_123_456_789,
        gid: *b"0123456789abcdef",
    };
    let current = a.encode(AttachmentForm::Current);
    assert_eq!(
        hex(&current),
        "0700000000000000\
         15cd55f551728618\
         10\
         30313233343536373839616263646566"
    );
    let older = a.encode(AttachmentForm::Older);
    assert_eq!(older.len(), 77);
    assert_eq!(
        hex(&older),
        format!(
            "0f{}0700000000000000\
             10{}15cd55f551728618\
             0a{}1030313233343536373839616263646566",
            hex(b"sequence_number"),
            hex(b"source_timestamp"),
            hex(b"source_gid")
        )
    );
    assert_eq!(
        Attachment::decode(&current),
        Some((a, AttachmentForm::Current))
    );
    assert_eq!(Attachment::decode(&older), Some((a, AttachmentForm::Older)));
    for bad in [
        &current[..32],
        &older[..76],
        &[current.clone(), vec![0]].concat()[..],
        &[],
    ] {
        assert_eq!(Attachment::decode(bad), None, "{}", hex(bad));
    }
}

#[test]
fn twist_and_twist_stamped_bytes_match_rosbags() {
    let f = fixtures();
    for case in f["twist"].as_array().unwrap() {
        let twist = twist_of(case);
        let bytes = wire::encode(&twist);
        assert_eq!(bytes.len(), 52);
        assert_eq!(hex(&bytes), case["cdr"], "{case}");
        assert_eq!(wire::decode::<Twist>(&bytes), Ok(twist));
    }
    for case in f["twist_stamped"].as_array().unwrap() {
        let message = TwistStamped {
            header: wire::Header {
                stamp: wire::Time {
                    sec: case["sec"].as_i64().unwrap() as i32,
                    nanosec: case["nanosec"].as_u64().unwrap() as u32,
                },
                frame_id: case["frame_id"].as_str().unwrap().into(),
            },
            twist: twist_of(case),
        };
        let bytes = wire::encode(&message);
        assert_eq!(hex(&bytes), case["cdr"], "{case}");
        assert_eq!(wire::decode::<TwistStamped>(&bytes), Ok(message));
    }
}

#[test]
fn odometry_from_rosbags_decodes_in_both_byte_orders() {
    let f = fixtures();
    for case in f["odometry"].as_array().unwrap() {
        let numbers = |key: &str| -> Vec<f64> {
            case[key]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect()
        };
        for key in ["cdr", "cdr_big_endian"] {
            let o: Odometry = wire::decode(&unhex(case[key].as_str().unwrap())).unwrap();
            assert_eq!(o.header.frame_id, case["frame_id"]);
            assert_eq!(o.child_frame_id, case["child_frame_id"]);
            assert_eq!(o.header.stamp.sec as u64, case["sec"].as_u64().unwrap());
            assert_eq!(
                o.header.stamp.nanosec as u64,
                case["nanosec"].as_u64().unwrap()
            );
            let p = o.pose.pose;
            assert_eq!(
                vec![p.position.x, p.position.y, p.position.z],
                numbers("position")
            );
            let q = p.orientation;
            assert_eq!(vec![q.x, q.y, q.z, q.w], numbers("orientation"));
            assert_eq!(o.pose.covariance.concat(), numbers("pose_covariance"));
            assert_eq!(o.twist.covariance.concat(), numbers("twist_covariance"));
            assert_eq!(o.twist.twist, twist_of(case));
            if key == "cdr" {
                // The encoder writes what rosbags wrote.
                assert_eq!(hex(&wire::encode(&o)), case[key]);
            }
        }
    }
    let header = wire::decode::<Odometry>(&[0x01, 0x00, 0x00, 0x00, 0, 0, 0, 0]);
    assert!(header.unwrap_err().contains("not plain CDR"));
}

#[test]
fn the_fixtures_are_what_rosbags_writes() {
    let out = Command::new(python())
        .arg(format!("{FIXTURES}/make_fixtures.py"))
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "make_fixtures.py failed (tests/run installs rosbags into .venv):\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let committed = std::fs::read_to_string(format!("{FIXTURES}/messages.json")).unwrap();
    assert_eq!(String::from_utf8(out.stdout).unwrap(), committed);
}

/// A canonical type description (REP 2011; rosidl's `type_description_interfaces`), its keys
/// in rosidl's order, defaults left out as `calculate_type_hash` leaves them out.
#[derive(serde::Serialize)]
struct FieldType {
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: &'static str,
}

#[derive(serde::Serialize)]
struct Field {
    name: &'static str,
    r#type: FieldType,
}

#[derive(serde::Serialize)]
struct Individual {
    type_name: &'static str,
    fields: Vec<Field>,
}

#[derive(serde::Serialize)]
struct Description {
    type_description: Individual,
    referenced_type_descriptions: Vec<Individual>,
}

// rosidl's FieldType ids.
const NESTED: u8 = 1;
const INT32: u8 = 6;
const UINT32: u8 = 7;
const DOUBLE: u8 = 11;
const STRING: u8 = 17;
const DOUBLE_ARRAY: u8 = DOUBLE + 48;

fn field(name: &'static str, type_id: u8, capacity: u64, nested: &'static str) -> Field {
    Field {
        name,
        r#type: FieldType {
            type_id,
            capacity,
            string_capacity: 0,
            nested_type_name: nested,
        },
    }
}

/// Every type the three messages refer to, as rosidl describes it.
fn individual(name: &str) -> Individual {
    let doubles = |names: &[&'static str]| names.iter().map(|n| field(n, DOUBLE, 0, "")).collect();
    let (type_name, fields) = match name {
        "builtin_interfaces/msg/Time" => (
            "builtin_interfaces/msg/Time",
            vec![field("sec", INT32, 0, ""), field("nanosec", UINT32, 0, "")],
        ),
        "std_msgs/msg/Header" => (
            "std_msgs/msg/Header",
            vec![
                field("stamp", NESTED, 0, "builtin_interfaces/msg/Time"),
                field("frame_id", STRING, 0, ""),
            ],
        ),
        "geometry_msgs/msg/Vector3" => ("geometry_msgs/msg/Vector3", doubles(&["x", "y", "z"])),
        "geometry_msgs/msg/Point" => ("geometry_msgs/msg/Point", doubles(&["x", "y", "z"])),
        "geometry_msgs/msg/Quaternion" => (
            "geometry_msgs/msg/Quaternion",
            doubles(&["x", "y", "z", "w"]),
        ),
        "geometry_msgs/msg/Twist" => (
            "geometry_msgs/msg/Twist",
            vec![
                field("linear", NESTED, 0, "geometry_msgs/msg/Vector3"),
                field("angular", NESTED, 0, "geometry_msgs/msg/Vector3"),
            ],
        ),
        "geometry_msgs/msg/TwistStamped" => (
            "geometry_msgs/msg/TwistStamped",
            vec![
                field("header", NESTED, 0, "std_msgs/msg/Header"),
                field("twist", NESTED, 0, "geometry_msgs/msg/Twist"),
            ],
        ),
        "geometry_msgs/msg/Pose" => (
            "geometry_msgs/msg/Pose",
            vec![
                field("position", NESTED, 0, "geometry_msgs/msg/Point"),
                field("orientation", NESTED, 0, "geometry_msgs/msg/Quaternion"),
            ],
        ),
        "geometry_msgs/msg/PoseWithCovariance" => (
            "geometry_msgs/msg/PoseWithCovariance",
            vec![
                field("pose", NESTED, 0, "geometry_msgs/msg/Pose"),
                field("covariance", DOUBLE_ARRAY, 36, ""),
            ],
        ),
        "geometry_msgs/msg/TwistWithCovariance" => (
            "geometry_msgs/msg/TwistWithCovariance",
            vec![
                field("twist", NESTED, 0, "geometry_msgs/msg/Twist"),
                field("covariance", DOUBLE_ARRAY, 36, ""),
            ],
        ),
        "nav_msgs/msg/Odometry" => (
            "nav_msgs/msg/Odometry",
            vec![
                field("header", NESTED, 0, "std_msgs/msg/Header"),
                field("child_frame_id", STRING, 0, ""),
                field("pose", NESTED, 0, "geometry_msgs/msg/PoseWithCovariance"),
                field("twist", NESTED, 0, "geometry_msgs/msg/TwistWithCovariance"),
            ],
        ),
        other => panic!("no description of {other}"),
    };
    Individual { type_name, fields }
}

/// RIHS01 as rosidl's `calculate_type_hash` computes it: the sha256 of the type description
/// and the types it refers to (sorted by name) as JSON with `, ` and `: ` separators.
fn rihs01(name: &str) -> String {
    let mut references = std::collections::BTreeSet::new();
    let mut queue = vec![name.to_string()];
    while let Some(next) = queue.pop() {
        for f in individual(&next).fields {
            let nested = f.r#type.nested_type_name;
            if !nested.is_empty() && references.insert(nested) {
                queue.push(nested.to_string());
            }
        }
    }
    let description = Description {
        type_description: individual(name),
        referenced_type_descriptions: references.iter().map(|r| individual(r)).collect(),
    };
    struct Spaced;
    impl serde_json::ser::Formatter for Spaced {
        fn begin_array_value<W: ?Sized + std::io::Write>(
            &mut self,
            w: &mut W,
            first: bool,
        ) -> std::io::Result<()> {
            if first {
                Ok(())
            } else {
                w.write_all(b", ")
            }
        }
        fn begin_object_key<W: ?Sized + std::io::Write>(
            &mut self,
            w: &mut W,
            first: bool,
        ) -> std::io::Result<()> {
            self.begin_array_value(w, first)
        }
        fn begin_object_value<W: ?Sized + std::io::Write>(
            &mut self,
            w: &mut W,
        ) -> std::io::Result<()> {
            w.write_all(b": ")
        }
    }
    let mut text = Vec::new();
    serde::Serialize::serialize(
        &description,
        &mut serde_json::Serializer::with_formatter(&mut text, Spaced),
    )
    .unwrap();
    format!("RIHS01_{}", hex(&Sha256::digest(&text)))
}

#[test]
fn type_hashes_are_recomputed_from_the_canonical_type_descriptions() {
    let f = fixtures();
    for m in MessageType::ALL {
        assert_eq!(rihs01(m.name()), m.hash(), "{}", m.name());
        assert_eq!(f["hashes"][m.name()], m.hash(), "rosbags: {}", m.name());
    }
}

#[test]
fn bad_ros2_settings_name_their_key() {
    let base = include_str!("../../configs/paper/star.toml");
    for (services, key) in [
        (
            "[services.plant]\nros2 = { router = \"udp/10.0.0.1:7447\" }",
            "services.plant.ros2.router",
        ),
        (
            "[services.plant]\nros2 = { domain = 3 }",
            "services.plant.ros2.router",
        ),
        (
            "[services.plant]\nros2 = { router = \"tcp/h:7447\", cmd_vel = \"cmd vel\" }",
            "services.plant.ros2.cmd_vel",
        ),
        (
            "[services.plant]\nros2 = { router = \"tcp/h:7447\", speed = 1 }",
            "services.plant.ros2",
        ),
        (
            "[services.plant]\nremote = true\nros2 = { router = \"tcp/h:7447\" }",
            "services.plant.ros2",
        ),
        (
            "[services.controller]\nros2 = { router = \"tcp/h:7447\" }",
            "services.controller.ros2",
        ),
    ] {
        let text = format!("{base}\n{services}\n");
        let e = Scenario::from_toml(&text, "star-ros2").unwrap_err();
        assert!(e.key.starts_with(key), "{services}: {e}");
        eprintln!("{e}");
    }
}

// Whole runs against the emulated robot.

/// The router's port, in each test's own namespace.
const PORT: u16 = 7447;

/// A short circle under the Kanayama controller, the plant a ROS 2 robot: 80 ticks of
/// 100 ms, the wheel commands of ticks 30 to 34 dropped (more than the watchdog's 3 ticks).
/// A lost tick is given up after 90 ms, so the clock keeps its schedule and the robot
/// integrates each command over a period.
fn scenario(dir: &Path, ros2: &str) -> PathBuf {
    let path = dir.join("circle-ros2.toml");
    std::fs::write(
        &path,
        format!(
            "[scenario]\nname = \"circle-ros2\"\nsteps = {STEPS}\nperiod = 0.1\ntick_deadline_ms = 90\n\
             initial_pose = [1.0, 0.0, 1.5707963267948966]\n\
             [trajectory]\nkind = \"circle\"\ncentre = [0.0, 0.0]\nradius = 1.0\nperiod = 20.0\n\
             [controller]\nkind = \"kanayama\"\n\
             [[disturbance.data_faults]]\nsignal = \"wheels\"\nkind = \"drop\"\n\
             from_tick = {DROP_FROM}\nticks = {DROP_TICKS}\n\
             [services.plant]\nros2 = {{ router = \"tcp/127.0.0.1:{PORT}\", {ros2} }}\n"
        ),
    )
    .unwrap();
    path
}

const STEPS: u64 = 80;
const DROP_FROM: u64 = 30;
const DROP_TICKS: u64 = 5;
const WATCHDOG_TICKS: u64 = 3;

/// The emulated robot, in `netns`, on the Zenoh of `venv`; stopped when dropped.
struct EmulatedRobot {
    child: Child,
    log: PathBuf,
}

impl EmulatedRobot {
    fn start(netns: &Netns, venv: &str, log: PathBuf, args: &[&str]) -> EmulatedRobot {
        let python = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../{venv}/bin/python3"));
        assert!(
            python.is_file(),
            "{} is missing: tests/run makes it from tests/requirements-{}.txt",
            python.display(),
            venv.trim_start_matches(".venv-")
        );
        let script = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/ros2_robot.py");
        let mut child = netns
            .command(python)
            .arg(script)
            .args(["--router", &format!("tcp/127.0.0.1:{PORT}"), "--log"])
            .arg(&log)
            .args(args)
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("the emulated robot starts");
        let mut line = String::new();
        BufReader::new(child.stdout.take().unwrap())
            .read_line(&mut line)
            .unwrap();
        assert_eq!(line.trim(), "ready", "the emulated robot did not start");
        EmulatedRobot { child, log }
    }

    fn events(&self, kind: &str) -> Vec<Value> {
        std::fs::read_to_string(&self.log)
            .unwrap_or_default()
            .lines()
            .map(|l| serde_json::from_str::<Value>(l).unwrap())
            .filter(|e| e["event"] == kind)
            .collect()
    }
}

impl Drop for EmulatedRobot {
    fn drop(&mut self) {
        // `ip netns exec` passes the signal on to the robot.
        let _ = Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status();
        let _ = self.child.wait();
    }
}

fn run(netns: &Netns, config: &Path, out: &Path) -> Output {
    netns
        .it2track()
        .args(["run", "--json", "--no-plots", "--config"])
        .arg(config)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// The rows of a run's ticks.csv, by column name.
fn ticks(out: &Path) -> Vec<std::collections::HashMap<String, f64>> {
    let mut reader = csv::Reader::from_path(out.join("ticks.csv")).unwrap();
    let names: Vec<String> = reader.headers().unwrap().iter().map(String::from).collect();
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            names
                .iter()
                .cloned()
                .zip(r.iter().map(|v| v.parse().unwrap()))
                .collect()
        })
        .collect()
}

/// A whole episode on the robot: it completes, every command is the project's diff-drive
/// formula applied to the wheels of the tick before, in sequence from 1, zero once the
/// watchdog runs out and at the end, and every pose the plant gave is one of the robot's odom
/// poses moved onto the scenario's start.
fn episode_on_the_robot(
    label: &str,
    venv: &str,
    ros2: &str,
    command: MessageType,
    robot_args: &[&str],
) {
    let dir = scratch_dir(&format!("ros2-{label}"));
    let netns = Netns::new(&format!("ros2-{label}"));
    let start = Pose {
        x: 3.0,
        y: -1.0,
        theta: 2.5,
    };
    let start_arg = format!("{},{},{}", start.x, start.y, start.theta);
    let robot_args = [robot_args, &["--start", &start_arg]].concat();
    let robot = EmulatedRobot::start(&netns, venv, dir.join("robot.jsonl"), &robot_args);
    let config = scenario(&dir, ros2);
    let out = dir.join("run");
    let report = stdout_json(&run(&netns, &config, &out));
    until_true("the robot logs the plant's last stop", || {
        robot.events("cmd").len() as u64 > STEPS
    });
    assert_eq!(report["completed"], true, "{report}");
    assert_eq!(report["lost_ticks"], DROP_TICKS, "{report}");
    assert_eq!(report["diverged"], false, "{report}");
    assert_eq!(report["clock"]["mode"], "realtime", "{report}");
    assert!(
        robot.events("dropped").is_empty(),
        "{:?}",
        robot.events("dropped")
    );

    let rows = ticks(&out);
    let commands = robot.events("cmd");
    let sequences: Vec<u64> = commands
        .iter()
        .map(|c| c["sequence"].as_u64().unwrap())
        .collect();
    assert_eq!(
        sequences,
        (1..=sequences.len() as u64).collect::<Vec<_>>(),
        "sequence numbers from 1, one more each time"
    );
    assert!(sequences.len() as u64 > STEPS, "{}", sequences.len());
    let gids: std::collections::BTreeSet<&str> = commands
        .iter()
        .map(|c| c["gid"].as_str().unwrap())
        .collect();
    assert_eq!(gids.len(), 1, "one stable GID: {gids:?}");
    // The command of sequence k is the one the plant applied at tick k: tick k-1's wheels,
    // held by the watchdog for 3 ticks when they are missing, then zero.
    let wheels_of = |tick: u64| {
        rows.iter()
            .find(|r| r["tick"] as u64 == tick)
            .map(|r| (r["applied_right"], r["applied_left"]))
    };
    let mut held = None;
    let mut missed = 0;
    let mut stops = 0;
    for (c, k) in commands.iter().zip(1u64..) {
        let got = (c["v"].as_f64().unwrap(), c["omega"].as_f64().unwrap());
        let expected = if k >= STEPS {
            (0.0, 0.0)
        } else {
            match wheels_of(k - 1) {
                Some(w) => {
                    held = Some(w);
                    missed = 0;
                }
                None => missed += 1,
            }
            match held.filter(|_| missed <= WATCHDOG_TICKS) {
                // The project's own formula (services/src/model/plant.rs), L = 0.1 m.
                Some((right, left)) => (0.5 * (left + right), (left - right) / (2.0 * 0.1)),
                None => {
                    stops += 1;
                    (0.0, 0.0)
                }
            }
        };
        assert_eq!(got, expected, "command {k}");
    }
    assert_eq!(stops, DROP_TICKS - WATCHDOG_TICKS, "the watchdog's stops");
    assert!(
        (DROP_FROM..DROP_FROM + DROP_TICKS).all(|k| wheels_of(k).is_none()),
        "the dropped ticks are missing from ticks.csv"
    );

    let scenario_start = Pose {
        x: 1.0,
        y: 0.0,
        theta: std::f64::consts::FRAC_PI_2,
    };
    let placement = Placement::new(start, scenario_start);
    let odom: Vec<Pose> = robot
        .events("odom")
        .iter()
        .map(|o| {
            placement.apply(Pose {
                x: o["x"].as_f64().unwrap(),
                y: o["y"].as_f64().unwrap(),
                theta: o["yaw"].as_f64().unwrap(),
            })
        })
        .collect();
    for r in &rows {
        let pose = Pose {
            x: r["x"],
            y: r["y"],
            theta: r["theta"],
        };
        assert!(
            odom.iter().any(|o| (o.x - pose.x).abs() < 1e-9
                && (o.y - pose.y).abs() < 1e-9
                && (o.theta - pose.theta).abs() < 1e-9),
            "tick {}: {pose:?} is none of the robot's odom poses",
            r["tick"]
        );
    }
    assert_eq!(
        (rows[0]["x"], rows[0]["y"], rows[0]["theta"]),
        (1.0, 0.0, std::f64::consts::FRAC_PI_2)
    );
    // It tracked the circle: 1.26 m of arc in 4 s.
    let last = rows.last().unwrap();
    assert!((last["x"] - 1.0).hypot(last["y"]) > 0.8, "{last:?}");
    assert!(
        report["max_error"]["position"].as_f64().unwrap() < 0.2,
        "{report}"
    );

    // The robot's graph shows it2track: its node, its publisher and its subscription.
    let ours: Vec<Token> = robot
        .events("token")
        .iter()
        .filter(|t| t["put"] == true)
        .filter_map(|t| Token::parse(t["key"].as_str().unwrap()).ok())
        .filter(|t| t.node == "it2track")
        .collect();
    assert_eq!(ours.len(), 3, "{ours:?}");
    for kind in [
        EntityKind::Node,
        EntityKind::Publisher,
        EntityKind::Subscription,
    ] {
        assert!(ours.iter().any(|t| t.kind == kind), "no {kind:?}: {ours:?}");
    }
    let publisher = ours
        .iter()
        .find(|t| t.kind == EntityKind::Publisher)
        .unwrap();
    let topic = publisher.topic.as_ref().unwrap();
    assert_eq!(
        (topic.type_name.as_str(), topic.hash.as_str()),
        (command.dds_name(), command.hash())
    );
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn an_episode_on_a_robot_with_zenoh_1_6_twist_stamped_and_current_attachments() {
    episode_on_the_robot(
        "z16",
        ".venv-zenoh16",
        "domain = 0, wait_s = 20.0",
        MessageType::TwistStamped,
        &[],
    );
}

#[test]
fn an_episode_on_a_namespaced_robot_with_zenoh_1_4_twist_and_older_attachments() {
    episode_on_the_robot(
        "z14",
        ".venv-zenoh14",
        "domain = 30, namespace = \"robot1\", wait_s = 20.0",
        MessageType::Twist,
        &[
            "--domain",
            "30",
            "--namespace",
            "robot1",
            "--cmd-type",
            "twist",
            "--attachment",
            "older",
        ],
    );
}

/// A run against a robot the plant must refuse: it fails naming `problem`, and the robot
/// got no command.
fn refused(label: &str, robot_args: &[&str], ros2: &str, problem: &str) {
    let dir = scratch_dir(&format!("ros2-refused-{label}"));
    let netns = Netns::new(&format!("ros2-{label}"));
    let robot = EmulatedRobot::start(&netns, ".venv-zenoh16", dir.join("robot.jsonl"), robot_args);
    let out = run(&netns, &scenario(&dir, ros2), &dir.join("run"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains(problem), "{stderr}");
    assert!(robot.events("cmd").is_empty(), "{:?}", robot.events("cmd"));
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_robot_whose_cmd_vel_has_another_hash_is_refused() {
    let humble = "TypeHashNotSupported";
    refused(
        "hash",
        &["--cmd-hash", humble],
        "wait_s = 20.0",
        &format!(
            "the robot's subscription to /cmd_vel takes geometry_msgs::msg::dds_::TwistStamped_ with hash {humble}"
        ),
    );
}

#[test]
fn a_robot_whose_cmd_vel_has_another_type_is_refused() {
    refused(
        "type",
        &["--cmd-type-name", "geometry_msgs::msg::dds_::Vector3_"],
        "wait_s = 20.0",
        "takes geometry_msgs::msg::dds_::Vector3_ with hash",
    );
}

#[test]
fn a_robot_without_a_cmd_vel_subscription_or_attachments_is_refused() {
    refused(
        "no-subscription",
        &["--no-subscription"],
        "wait_s = 2.0",
        "no subscription to /cmd_vel on ROS 2 domain 0 within",
    );
    refused(
        "no-attachment",
        &["--odom-attachment", "none"],
        "wait_s = 2.0",
        "without an attachment of a known form (none)",
    );
}

/// What the emulated robot refuses, as rmw_zenoh does: without it, the runs above would not
/// show that the plant's samples are well formed.
#[test]
fn the_emulated_robot_drops_what_rmw_zenoh_drops() {
    let dir = scratch_dir("ros2-strict");
    let netns = Netns::new("ros2-strict");
    let robot = EmulatedRobot::start(&netns, ".venv-zenoh16", dir.join("robot.jsonl"), &[]);
    let payload = fixtures()["twist_stamped"][1]["cdr"]
        .as_str()
        .unwrap()
        .to_string();
    let good = data_key(0, "/cmd_vel", MessageType::TwistStamped);
    let other = data_key(0, "/cmd_vel", MessageType::Twist);
    let attachment = hex(&Attachment {
        sequence: 1,
        timestamp_ns: 0,
        gid: [7; 16],
    }
    .encode(AttachmentForm::Current));
    let older = hex(&Attachment {
        sequence: 1,
        timestamp_ns: 0,
        gid: [7; 16],
    }
    .encode(AttachmentForm::Older));
    // Each put but the last is dropped, for the reason beside it.
    let script = format!(
        r#"
import zenoh
c = zenoh.Config()
c.insert_json5("mode", '"client"')
c.insert_json5("connect/endpoints", '["tcp/127.0.0.1:{PORT}"]')
c.insert_json5("scouting/multicast/enabled", "false")
s = zenoh.open(c)
good, other = "{good}", "{other}"
p, a = bytes.fromhex("{payload}"), bytes.fromhex("{attachment}")
s.put(good, p)                                    # no attachment
s.put(good, p, attachment=bytes.fromhex("{older}"))  # the other form
s.put(good, bytes([1, 0, 0, 0]) + p[4:], attachment=a)  # not plain CDR
s.put(other, p, attachment=a)                     # another type and hash
s.put(good, p[:12], attachment=a)                 # truncated
s.put(good, p, attachment=a)                      # taken
s.close()
"#
    );
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv-zenoh16/bin/python3");
    let out = netns
        .command(python)
        .args(["-c", &script])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    until_true("the robot logs six samples", || {
        robot.events("dropped").len() + robot.events("cmd").len() >= 6
    });
    let reasons: Vec<String> = robot
        .events("dropped")
        .iter()
        .map(|d| d["reason"].as_str().unwrap().to_string())
        .collect();
    assert_eq!(reasons.len(), 5, "{reasons:?}");
    for (reason, expected) in reasons.iter().zip([
        "attachment",
        "attachment",
        "CDR header",
        "key of another type or hash",
        "CDR",
    ]) {
        assert!(reason.starts_with(expected), "{reasons:?}");
    }
    let taken = robot.events("cmd");
    assert_eq!(taken.len(), 1, "{taken:?}");
    assert_eq!(taken[0]["v"], -0.1);
    std::fs::remove_dir_all(dir).unwrap();
}

#[test]
fn a_robot_whose_odometry_stops_is_stopped_and_the_run_ends() {
    let dir = scratch_dir("ros2-lost");
    let netns = Netns::new("ros2-lost");
    let robot = EmulatedRobot::start(
        &netns,
        ".venv-zenoh16",
        dir.join("robot.jsonl"),
        &["--odom-for", "4"],
    );
    let config = scenario(&dir, "wait_s = 20.0, odom_timeout_ms = 300");
    let text = std::fs::read_to_string(&config).unwrap() + "restart = \"never\"\n";
    std::fs::write(&config, text).unwrap();
    let out = run(&netns, &config, &dir.join("run"));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(
            "no finite odometry from the robot on /odom for more than 300 ms \
             (ros2.odom_timeout_ms): the robot was told to stop"
        ),
        "{stderr}"
    );
    assert!(stderr.contains("its restart policy is never"), "{stderr}");
    let commands = robot.events("cmd");
    let moving = commands.iter().filter(|c| c["v"] != 0.0).count();
    assert!(moving > 10, "it drove before the loss: {commands:?}");
    let last = commands.last().unwrap();
    assert_eq!((&last["v"], &last["omega"]), (&0.0.into(), &0.0.into()));
    std::fs::remove_dir_all(dir).unwrap();
}

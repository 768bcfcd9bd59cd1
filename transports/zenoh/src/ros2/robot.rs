//! A ROS 2 robot on rmw_zenoh as the plant's body: a Zenoh session in client mode to the
//! robot's router, the robot's cmd_vel subscription and attachment form found before
//! anything is published, velocity commands out and odometry in.

use super::wire::{
    any_type_key, data_key, decode, encode, tokens_of, Attachment, AttachmentForm, EntityKind,
    Header, MessageType, Odometry, Qos, Time, Token, TokenTopic, Twist, TwistStamped, Vector3,
};
use crate::session::{configured, ZenohError};
use it2track_services::config::ros2::Ros2Robot;
use it2track_services::config::scenario::Scenario;
use it2track_services::model::odometry::{yaw, Placement, Unwrap};
use it2track_services::node::plant::Body;
use it2track_services::node::NodeError;
use it2track_types::{Pose, WheelCommand};
use serde_json::json;
use sha2::{Digest, Sha256};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};
use zenoh::liveliness::LivelinessToken;
use zenoh::pubsub::{Publisher, Subscriber};
use zenoh::sample::{Sample, SampleKind};
use zenoh::{Session, Wait};

/// This node's name, as `ros2 node list` shows it.
pub const NODE: &str = "it2track";

/// The frame a TwistStamped command is given in.
const COMMAND_FRAME: &str = "base_link";

/// The robot is not there, or not one the plant can drive.
#[derive(Debug, thiserror::Error)]
pub enum Ros2Error {
    #[error(transparent)]
    Zenoh(#[from] ZenohError),
    #[error(
        "no subscription to {topic} on ROS 2 domain {domain} within {waited_s:.1} s ({seen}): \
         is the robot's controller running with RMW_IMPLEMENTATION=rmw_zenoh_cpp, \
         ROS_DOMAIN_ID={domain}, connected to the router {router}?"
    )]
    NoSubscription {
        topic: String,
        domain: u32,
        router: String,
        waited_s: f64,
        seen: String,
    },
    #[error(
        "the robot's subscription to {topic} takes {type_name} with hash {hash}; the plant \
         sends {} ({}) or {} ({}) only",
        MessageType::Twist.dds_name(), MessageType::Twist.hash(),
        MessageType::TwistStamped.dds_name(), MessageType::TwistStamped.hash()
    )]
    UnknownCommandType {
        topic: String,
        type_name: String,
        hash: String,
    },
    #[error(
        "no usable odometry on {topic} within {waited_s:.1} s: {problem}; the plant learns \
         the robot's attachment form from its odom samples and publishes nothing before"
    )]
    NoOdometry {
        topic: String,
        waited_s: f64,
        problem: String,
    },
}

fn declare(what: String) -> impl FnOnce(zenoh::Error) -> ZenohError {
    move |e| ZenohError::Declare {
        what,
        problem: e.to_string(),
    }
}

/// A session in client mode to `router`, waiting up to `wait` for it: nothing else is
/// reached, and nothing is scouted.
fn open_client(router: &str, wait: Duration) -> Result<Session, ZenohError> {
    let config = configured([
        ("mode", json!("client")),
        ("scouting/multicast/enabled", json!(false)),
        ("connect/endpoints", json!([router])),
        ("connect/timeout_ms", json!(wait.as_millis() as u64)),
        ("connect/exit_on_failure", json!(true)),
    ])?;
    zenoh::open(config).wait().map_err(|e| ZenohError::Open {
        listen: Vec::new(),
        connect: vec![router.to_string()],
        problem: e.to_string(),
    })
}

/// The robot's latest odometry, as its samples arrive.
#[derive(Default)]
struct Odom {
    /// Its pose (heading unwrapped), when it came, and the sample's attachment form.
    latest: Option<(Pose, Instant, AttachmentForm)>,
    unwrap: Unwrap,
    /// Why the last sample refused was refused.
    refused: Option<String>,
}

impl Odom {
    fn take(&mut self, sample: &Sample) {
        match read_odometry(sample) {
            Ok((odometry, form)) => {
                let p = odometry.pose.pose;
                let q = p.orientation;
                let pose = Pose {
                    x: p.position.x,
                    y: p.position.y,
                    theta: self.unwrap.next(yaw(q.x, q.y, q.z, q.w)),
                };
                self.latest = Some((pose, Instant::now(), form));
            }
            Err(problem) => self.refused = Some(problem),
        }
    }
}

/// An odom sample's message and attachment form, checked as an rmw_zenoh subscriber would.
fn read_odometry(sample: &Sample) -> Result<(Odometry, AttachmentForm), String> {
    let key = sample.key_expr().as_str();
    let mut chunks = key.rsplit('/');
    let (hash, type_name) = (chunks.next(), chunks.next());
    let odometry = MessageType::Odometry;
    if (type_name, hash) != (Some(odometry.dds_name()), Some(odometry.hash())) {
        return Err(format!(
            "samples on {key}, not of {} ({})",
            odometry.name(),
            odometry.hash()
        ));
    }
    let attachment = sample.attachment().map(|a| a.to_bytes().to_vec());
    let Some((_, form)) = attachment.as_deref().and_then(Attachment::decode) else {
        return Err(format!(
            "samples on {key} without an attachment of a known form ({})",
            attachment.map_or("none".into(), |a| format!("{} bytes", a.len()))
        ));
    };
    let message = decode(&sample.payload().to_bytes()).map_err(|e| format!("{key}: {e}"))?;
    Ok((message, form))
}

/// Waits until `deadline` for the robot's subscription to `topic`: the command type it takes.
fn find_subscription(
    session: &Session,
    settings: &Ros2Robot,
    topic: &str,
    deadline: Instant,
) -> Result<MessageType, Ros2Error> {
    let (sender, tokens) = mpsc::channel();
    let _watch = session
        .liveliness()
        .declare_subscriber(tokens_of(settings.domain))
        .history(true)
        .callback(move |s| {
            if s.kind() == SampleKind::Put {
                let _ = sender.send(s.key_expr().as_str().to_string());
            }
        })
        .wait()
        .map_err(declare(format!(
            "a liveliness subscriber on {}",
            tokens_of(settings.domain)
        )))?;
    let started = Instant::now();
    let (mut seen, mut unreadable) = (0usize, 0usize);
    while let Ok(key) = tokens.recv_timeout(deadline.saturating_duration_since(Instant::now())) {
        seen += 1;
        let Ok(token) = Token::parse(&key) else {
            unreadable += 1;
            continue;
        };
        let Some(t) = token.topic.filter(|t| t.name == topic) else {
            continue;
        };
        if token.kind != EntityKind::Subscription {
            continue;
        }
        return [MessageType::Twist, MessageType::TwistStamped]
            .into_iter()
            .find(|m| t.type_name == m.dds_name() && t.hash == m.hash())
            .ok_or(Ros2Error::UnknownCommandType {
                topic: topic.to_string(),
                type_name: t.type_name,
                hash: t.hash,
            });
    }
    Err(Ros2Error::NoSubscription {
        topic: topic.to_string(),
        domain: settings.domain,
        router: settings.router.clone(),
        waited_s: started.elapsed().as_secs_f64(),
        seen: match seen {
            0 => format!("no liveliness token at all under {}", tokens_of(settings.domain)),
            n => format!("{n} token(s) on the domain, {unreadable} not rmw_zenoh's, none a subscription to {topic}"),
        },
    })
}

/// The stable id of the publisher whose token is `token`.
fn gid_of(token: &str) -> [u8; 16] {
    let digest = Sha256::digest(token.as_bytes());
    let mut gid = [0; 16];
    gid.copy_from_slice(&digest[..16]);
    gid
}

/// A ROS 2 robot, found and ready to drive.
pub struct Robot {
    settings: Ros2Robot,
    command: MessageType,
    form: AttachmentForm,
    publisher: Publisher<'static>,
    gid: [u8; 16],
    /// The sequence number of the last command sent.
    sequence: i64,
    odom: Arc<Mutex<Odom>>,
    /// The odom pose at the episode's reset onto the scenario's start.
    placement: Option<Placement>,
    _odom_subscriber: Subscriber<()>,
    _tokens: Vec<LivelinessToken>,
    session: Session,
}

impl Robot {
    /// Connects to the robot's router and finds its cmd_vel subscription and attachment
    /// form, then declares this node's publisher, subscription and their tokens; nothing is
    /// published yet.
    pub fn connect(settings: &Ros2Robot) -> Result<Robot, Ros2Error> {
        let wait = Duration::from_secs_f64(settings.wait_s);
        let started = Instant::now();
        let deadline = started + wait;
        let session = open_client(&settings.router, wait)?;
        let (cmd_vel, odom_topic) = (
            settings.topic(&settings.cmd_vel),
            settings.topic(&settings.odom),
        );
        let odom = Arc::new(Mutex::new(Odom::default()));
        let into = odom.clone();
        let odom_key = any_type_key(settings.domain, &odom_topic);
        let odom_subscriber = session
            .declare_subscriber(odom_key.clone())
            .callback(move |s| into.lock().unwrap_or_else(|e| e.into_inner()).take(&s))
            .wait()
            .map_err(declare(format!("a subscriber on {odom_key}")))?;
        let command = find_subscription(&session, settings, &cmd_vel, deadline)?;
        let form = loop {
            let seen = odom.lock().unwrap_or_else(|e| e.into_inner());
            if let Some((_, _, form)) = seen.latest {
                break form;
            }
            if Instant::now() >= deadline {
                return Err(Ros2Error::NoOdometry {
                    topic: odom_topic,
                    waited_s: started.elapsed().as_secs_f64(),
                    problem: seen
                        .refused
                        .clone()
                        .unwrap_or_else(|| format!("no sample on {odom_key}")),
                });
            }
            drop(seen);
            std::thread::sleep(Duration::from_millis(5));
        };
        let zid = session.zid().to_string();
        let namespace = settings.node_namespace();
        let token = |id: &str, kind, topic: Option<(&str, MessageType)>| Token {
            domain: settings.domain,
            zid: zid.clone(),
            nid: "0".into(),
            id: id.into(),
            kind,
            enclave: "/".into(),
            namespace: namespace.clone(),
            node: NODE.into(),
            topic: topic.map(|(name, m)| TokenTopic {
                name: name.into(),
                type_name: m.dds_name().into(),
                hash: m.hash().into(),
                qos: Qos::DEFAULT,
            }),
        };
        let keys = [
            token("0", EntityKind::Node, None).key(),
            token("1", EntityKind::Publisher, Some((&cmd_vel, command))).key(),
            token(
                "2",
                EntityKind::Subscription,
                Some((&odom_topic, MessageType::Odometry)),
            )
            .key(),
        ];
        let key = data_key(settings.domain, &cmd_vel, command);
        let publisher = session
            .declare_publisher(key.clone())
            .wait()
            .map_err(declare(format!("a publisher on {key}")))?;
        let tokens = keys
            .iter()
            .map(|k| {
                session
                    .liveliness()
                    .declare_token(k.clone())
                    .wait()
                    .map_err(declare(format!("the token {k}")))
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok(Robot {
            settings: settings.clone(),
            command,
            form,
            publisher,
            gid: gid_of(&keys[1]),
            sequence: 0,
            odom,
            placement: None,
            _odom_subscriber: odom_subscriber,
            _tokens: tokens,
            session,
        })
    }

    /// What was found, for the log.
    pub fn describe(&self) -> String {
        format!(
            "the ROS 2 robot at {} (domain {}): {} on {} ({:?} attachments), odometry on {}",
            self.settings.router,
            self.settings.domain,
            self.command.name(),
            self.settings.topic(&self.settings.cmd_vel),
            self.form,
            self.settings.topic(&self.settings.odom)
        )
    }

    /// Publishes one velocity command: `v` (m/s, forward) and `omega` (rad/s,
    /// counter-clockwise), with the next sequence number.
    fn publish(&mut self, v: f64, omega: f64) -> Result<(), NodeError> {
        let since_epoch = SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap_or_default();
        let twist = Twist {
            linear: Vector3 {
                x: v,
                ..Vector3::default()
            },
            angular: Vector3 {
                z: omega,
                ..Vector3::default()
            },
        };
        let payload = match self.command {
            MessageType::TwistStamped => encode(&TwistStamped {
                header: Header {
                    stamp: Time {
                        sec: since_epoch.as_secs() as i32,
                        nanosec: since_epoch.subsec_nanos(),
                    },
                    frame_id: COMMAND_FRAME.into(),
                },
                twist,
            }),
            _ => encode(&twist),
        };
        self.sequence += 1;
        let attachment = Attachment {
            sequence: self.sequence,
            timestamp_ns: since_epoch.as_nanos() as i64,
            gid: self.gid,
        };
        self.publisher
            .put(payload)
            .attachment(attachment.encode(self.form))
            .wait()
            .map_err(|e| {
                NodeError::Transport(format!(
                    "zenoh: cannot put on {}: {e}",
                    self.publisher.key_expr()
                ))
            })
    }

    /// The latest odom pose, if it is recent; else the robot is stopped and the error says why.
    fn fresh_odom(&mut self) -> Result<Pose, NodeError> {
        let timeout = Duration::from_millis(self.settings.odom_timeout_ms);
        let latest = self
            .odom
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .latest
            .filter(|(pose, _, _)| pose.is_finite());
        match latest {
            Some((pose, at, _)) if at.elapsed() <= timeout => Ok(pose),
            _ => {
                let _ = self.publish(0.0, 0.0);
                Err(NodeError::Transport(format!(
                    "no finite odometry from the robot on {} for more than {} ms (ros2.odom_timeout_ms): the robot was told to stop",
                    self.settings.topic(&self.settings.odom),
                    self.settings.odom_timeout_ms
                )))
            }
        }
    }
}

impl Body for Robot {
    fn reset(&mut self, scenario: &Scenario) -> Result<(), NodeError> {
        let pose = self.fresh_odom()?;
        self.placement = Some(Placement::new(pose, scenario.initial_pose));
        Ok(())
    }

    fn advance(
        &mut self,
        scenario: &Scenario,
        command: Option<WheelCommand>,
        last: bool,
    ) -> Result<Pose, NodeError> {
        let pose = self.fresh_odom()?;
        match command {
            // The episode is over: nothing commands the robot any more.
            _ if last => self.publish(0.0, 0.0)?,
            Some(wheels) => {
                let (v, omega) = scenario.plant.velocities(wheels);
                let limit = scenario.limits.max_wheel_speed;
                let turn_limit = limit / scenario.plant.half_wheelbase;
                self.publish(v.clamp(-limit, limit), omega.clamp(-turn_limit, turn_limit))?;
            }
            None => {}
        }
        let placement = self
            .placement
            .ok_or_else(|| NodeError::Protocol("plant: tick before reset".into()))?;
        Ok(placement.apply(pose))
    }
}

impl Drop for Robot {
    /// However the plant ends, the robot is told to stop.
    fn drop(&mut self) {
        let _ = self.publish(0.0, 0.0);
        let _ = self.session.close().wait();
    }
}

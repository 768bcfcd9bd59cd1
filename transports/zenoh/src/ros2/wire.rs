//! rmw_zenoh's wire, written once: the data keys, the liveliness tokens and their QoS
//! strings, the attachment every sample carries, and the CDR payloads of the three message
//! types the ros2 plant speaks (docs/ros2.md; ros2/rmw_zenoh `liveliness_utils.cpp`,
//! `attachment_helpers.cpp`, `qos.cpp`).
//!
//! The payloads are serde structs mirroring the `.msg` definitions, encoded by
//! `cdr-encoding` (rustdds's CDR); the attachment is Zenoh's own serialisation
//! (`zenoh-ext`), which rmw_zenoh's `zenoh::ext::Serializer` writes.

use byteorder::{BigEndian, LittleEndian};
use serde::{Deserialize, Serialize};
use zenoh_ext::{ZDeserializer, ZSerializer};

/// The prefix of every rmw_zenoh liveliness token.
pub const ADMIN_SPACE: &str = "@ros2_lv";

/// What rmw_zenoh writes in place of `/` inside a token's fields.
const SLASH: char = '%';

/// The message types the ros2 plant reads or writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageType {
    Twist,
    TwistStamped,
    Odometry,
}

impl MessageType {
    pub const ALL: [MessageType; 3] = [
        MessageType::Twist,
        MessageType::TwistStamped,
        MessageType::Odometry,
    ];

    /// The ROS 2 name, as `ros2 topic info` prints it.
    pub const fn name(self) -> &'static str {
        match self {
            MessageType::Twist => "geometry_msgs/msg/Twist",
            MessageType::TwistStamped => "geometry_msgs/msg/TwistStamped",
            MessageType::Odometry => "nav_msgs/msg/Odometry",
        }
    }

    /// The name in keys and tokens.
    pub const fn dds_name(self) -> &'static str {
        match self {
            MessageType::Twist => "geometry_msgs::msg::dds_::Twist_",
            MessageType::TwistStamped => "geometry_msgs::msg::dds_::TwistStamped_",
            MessageType::Odometry => "nav_msgs::msg::dds_::Odometry_",
        }
    }

    /// The RIHS01 type hash (REP 2011), the same in Humble's definitions, Jazzy and Kilted.
    pub const fn hash(self) -> &'static str {
        match self {
            MessageType::Twist => {
                "RIHS01_9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a"
            }
            MessageType::TwistStamped => {
                "RIHS01_5f0fcd4f81d5d06ad9b4c4c63e3ea51b82d6ae4d0558f1d475229b1121db6f64"
            }
            MessageType::Odometry => {
                "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0"
            }
        }
    }
}

/// The key a topic's samples are put on: `<domain>/<topic>/<type>/<hash>`, the topic without
/// its leading and trailing `/` (inner ones stay).
pub fn data_key(domain: u32, topic: &str, message: MessageType) -> String {
    format!(
        "{domain}/{}/{}/{}",
        topic.trim_start_matches('/').trim_end_matches('/'),
        message.dds_name(),
        message.hash()
    )
}

/// The key expression of every sample on `topic`, whatever its type and hash.
pub fn any_type_key(domain: u32, topic: &str) -> String {
    format!(
        "{domain}/{}/*/*",
        topic.trim_start_matches('/').trim_end_matches('/')
    )
}

/// The key expression of every token of `domain`.
pub fn tokens_of(domain: u32) -> String {
    format!("{ADMIN_SPACE}/{domain}/**")
}

fn mangle(name: &str) -> String {
    name.replace('/', &SLASH.to_string())
}

fn demangle(field: &str) -> String {
    field.replace(SLASH, "/")
}

/// A QoS profile as a token carries it: `rel:dur:hist,depth:deadline:lifespan:liveliness`,
/// each field empty where it is rmw_zenoh's default (reliable, volatile, keep-last, depth
/// 42, infinite durations, automatic liveliness).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Qos {
    pub best_effort: bool,
    pub transient_local: bool,
    pub keep_all: bool,
    pub depth: u64,
}

/// rmw_zenoh's default depth, written as an empty field.
const DEFAULT_DEPTH: u64 = 42;

impl Qos {
    /// Reliable, volatile, keep-last 10: ROS 2's default profile.
    pub const DEFAULT: Qos = Qos {
        best_effort: false,
        transient_local: false,
        keep_all: false,
        depth: 10,
    };

    pub fn key(&self) -> String {
        let policy = |set: bool, value: u8| {
            if set {
                value.to_string()
            } else {
                String::new()
            }
        };
        let depth = match self.depth {
            DEFAULT_DEPTH => String::new(),
            d => d.to_string(),
        };
        format!(
            "{}:{}:{},{depth}:,:,:,,",
            policy(self.best_effort, 2),
            policy(self.transient_local, 1),
            policy(self.keep_all, 2),
        )
    }

    /// Reads a token's QoS field as rmw_zenoh's `keyexpr_to_qos` does; the problem otherwise.
    pub fn parse(field: &str) -> Result<Qos, String> {
        let parts: Vec<&str> = field.split(':').collect();
        let bad = |what: &str| Err(format!("QoS {field:?}: {what}"));
        if parts.len() < 6 {
            return bad("fewer than 6 ':'-separated fields");
        }
        let widths = [(2, 2), (3, 2), (4, 2), (5, 3)];
        for (i, n) in widths {
            if parts[i].split(',').count() < n {
                return bad(&format!(
                    "field {} has fewer than {n} ','-separated parts",
                    i + 1
                ));
            }
        }
        let number = |s: &str| s.is_empty() || s.parse::<u64>().is_ok();
        for part in parts[3..6].iter().flat_map(|p| p.split(',')) {
            if !number(part) {
                return bad(&format!("{part:?} is not a number"));
            }
        }
        let (history, depth) = parts[2].split_once(',').unwrap_or((parts[2], ""));
        // The values of rmw/types.h that rmw_zenoh maps back (0 is the system default).
        let policy = |s: &str, known: &[u8]| {
            s.is_empty() || s.parse::<u8>().is_ok_and(|v| known.contains(&v))
        };
        let kinds = [0, 1, 2, 3];
        let liveliness = parts[5].split(',').next().unwrap_or("");
        let known = policy(parts[0], &kinds)
            && policy(parts[1], &kinds)
            && policy(history, &kinds)
            && policy(liveliness, &[0, 1, 3, 4, 5]);
        if !known {
            return bad("a policy value rmw_zenoh does not know");
        }
        Ok(Qos {
            best_effort: parts[0] == "2",
            transient_local: parts[1] == "1",
            keep_all: history == "2",
            depth: match depth {
                "" => DEFAULT_DEPTH,
                d => d
                    .parse()
                    .map_err(|_| format!("QoS {field:?}: depth {d:?}"))?,
            },
        })
    }
}

/// What an entity is, in its token.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EntityKind {
    Node,
    Publisher,
    Subscription,
    Service,
    Client,
}

impl EntityKind {
    const ALL: [(EntityKind, &'static str); 5] = [
        (EntityKind::Node, "NN"),
        (EntityKind::Publisher, "MP"),
        (EntityKind::Subscription, "MS"),
        (EntityKind::Service, "SS"),
        (EntityKind::Client, "SC"),
    ];

    fn code(self) -> &'static str {
        EntityKind::ALL.iter().find(|(k, _)| *k == self).unwrap().1
    }

    fn from_code(code: &str) -> Option<EntityKind> {
        EntityKind::ALL
            .iter()
            .find(|(_, c)| *c == code)
            .map(|(k, _)| *k)
    }
}

/// The topic of a publisher's or subscription's token.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TokenTopic {
    /// Fully qualified, e.g. `/cmd_vel`.
    pub name: String,
    /// As in keys, e.g. `geometry_msgs::msg::dds_::Twist_`.
    pub type_name: String,
    pub hash: String,
    pub qos: Qos,
}

/// An rmw_zenoh liveliness token:
/// `@ros2_lv/<domain>/<zid>/<nid>/<id>/<kind>/<enclave>/<namespace>/<node>` and, for a
/// publisher or subscription, `/<topic>/<type>/<hash>/<qos>`; `/` inside a field is `%`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Token {
    pub domain: u32,
    /// The session's Zenoh id.
    pub zid: String,
    /// The node's id within its context, and the entity's (the node's own for a node).
    pub nid: String,
    pub id: String,
    pub kind: EntityKind,
    /// Absolute, `/` when none.
    pub enclave: String,
    /// Absolute, `/` for the root.
    pub namespace: String,
    pub node: String,
    pub topic: Option<TokenTopic>,
}

impl Token {
    /// The token's key expression.
    pub fn key(&self) -> String {
        let mut key = format!(
            "{ADMIN_SPACE}/{}/{}/{}/{}/{}/{}/{}/{}",
            self.domain,
            self.zid,
            self.nid,
            self.id,
            self.kind.code(),
            mangle(&self.enclave),
            mangle(&self.namespace),
            mangle(&self.node)
        );
        if let Some(t) = &self.topic {
            key += &format!(
                "/{}/{}/{}/{}",
                mangle(&t.name),
                mangle(&t.type_name),
                mangle(&t.hash),
                t.qos.key()
            );
        }
        key
    }

    /// Reads a token as rmw_zenoh's `Entity::make` validates it; the problem otherwise.
    pub fn parse(key: &str) -> Result<Token, String> {
        let parts: Vec<&str> = key.split('/').collect();
        let bad = |what: String| Err(format!("token {key}: {what}"));
        if parts.len() < 9 {
            return bad(format!("{} fields, fewer than 9", parts.len()));
        }
        if parts.iter().any(|p| p.is_empty()) {
            return bad("an empty field".into());
        }
        if parts[0] != ADMIN_SPACE {
            return bad(format!("not under {ADMIN_SPACE}"));
        }
        let Some(kind) = EntityKind::from_code(parts[5]) else {
            return bad(format!("unknown entity kind {:?}", parts[5]));
        };
        let Ok(domain) = parts[1].parse() else {
            return bad(format!("domain {:?} is not a number", parts[1]));
        };
        let topic = match kind {
            EntityKind::Node => None,
            _ if parts.len() < 13 => {
                return bad(format!("{} fields, fewer than a topic's 13", parts.len()))
            }
            _ => Some(TokenTopic {
                name: demangle(parts[9]),
                type_name: demangle(parts[10]),
                hash: demangle(parts[11]),
                qos: Qos::parse(parts[12]).map_err(|p| format!("token {key}: {p}"))?,
            }),
        };
        Ok(Token {
            domain,
            zid: parts[2].into(),
            nid: parts[3].into(),
            id: parts[4].into(),
            kind,
            enclave: demangle(parts[6]),
            namespace: demangle(parts[7]),
            node: demangle(parts[8]),
            topic,
        })
    }
}

/// The two attachment forms rmw_zenoh has used.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AttachmentForm {
    /// 33 bytes: sequence number, timestamp, GID (Rolling, Kilted, Jazzy from rmw_zenoh 0.2.5,
    /// Humble from 0.1.2).
    Current,
    /// 77 bytes, each value after its name (older Jazzy, rmw_zenoh 0.2.3 and before).
    Older,
}

/// The attachment's named fields in the older form.
const OLDER_NAMES: [&str; 3] = ["sequence_number", "source_timestamp", "source_gid"];

/// What every rmw_zenoh sample carries: an rmw_zenoh subscriber drops a sample without it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment {
    /// From 1, one more for each sample of the publisher.
    pub sequence: i64,
    /// When it was published (ns since the Unix epoch).
    pub timestamp_ns: i64,
    /// The publisher's id, the same in all its samples.
    pub gid: [u8; 16],
}

impl Attachment {
    pub fn encode(&self, form: AttachmentForm) -> Vec<u8> {
        let mut s = ZSerializer::new();
        match form {
            AttachmentForm::Current => {
                s.serialize(self.sequence);
                s.serialize(self.timestamp_ns);
                s.serialize(self.gid);
            }
            AttachmentForm::Older => {
                s.serialize(OLDER_NAMES[0]);
                s.serialize(self.sequence);
                s.serialize(OLDER_NAMES[1]);
                s.serialize(self.timestamp_ns);
                s.serialize(OLDER_NAMES[2]);
                s.serialize(self.gid);
            }
        }
        s.finish().to_bytes().to_vec()
    }

    /// The attachment and its form, if `bytes` is one, whole.
    pub fn decode(bytes: &[u8]) -> Option<(Attachment, AttachmentForm)> {
        let bytes = zenoh::bytes::ZBytes::from(bytes.to_vec());
        let current = || {
            let mut d = ZDeserializer::new(&bytes);
            let a = Attachment {
                sequence: d.deserialize().ok()?,
                timestamp_ns: d.deserialize().ok()?,
                gid: d.deserialize().ok()?,
            };
            d.done().then_some(a)
        };
        let older = || {
            let mut d = ZDeserializer::new(&bytes);
            let a = Attachment {
                sequence: named(&mut d, OLDER_NAMES[0])?,
                timestamp_ns: named(&mut d, OLDER_NAMES[1])?,
                gid: named(&mut d, OLDER_NAMES[2])?,
            };
            d.done().then_some(a)
        };
        older()
            .map(|a| (a, AttachmentForm::Older))
            .or_else(|| current().map(|a| (a, AttachmentForm::Current)))
    }
}

/// The value after `name` in an older-form attachment.
fn named<T: zenoh_ext::Deserialize>(d: &mut ZDeserializer<'_>, name: &str) -> Option<T> {
    let found: String = d.deserialize().ok()?;
    (found == name).then_some(())?;
    d.deserialize().ok()
}

/// The 4-byte encapsulation header of a little-endian plain CDR payload (`00 00 ..` is the
/// big-endian one).
pub const CDR_LITTLE_ENDIAN: [u8; 4] = [0, 1, 0, 0];

// The messages, field for field as in their .msg files.

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

/// geometry_msgs/msg/Twist.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}

/// builtin_interfaces/msg/Time.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

/// std_msgs/msg/Header.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

/// geometry_msgs/msg/TwistStamped.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistStamped {
    pub header: Header,
    pub twist: Twist,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

/// A `float64[36]` covariance, row-major 6 x 6: on the wire the same 36 doubles.
pub type Covariance = [[f64; 6]; 6];

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    pub covariance: Covariance,
}

/// nav_msgs/msg/Odometry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}

/// A message as an rmw_zenoh payload: the little-endian CDR header, then the message.
pub fn encode<T: Serialize>(message: &T) -> Vec<u8> {
    let mut payload = CDR_LITTLE_ENDIAN.to_vec();
    payload.extend(
        cdr_encoding::to_vec::<T, LittleEndian>(message)
            .expect("the messages here are plain structs, numbers and strings: CDR encodes them"),
    );
    payload
}

/// The message in an rmw_zenoh payload; the problem otherwise.
pub fn decode<T: for<'de> Deserialize<'de>>(payload: &[u8]) -> Result<T, String> {
    let (header, body) = payload
        .split_at_checked(4)
        .ok_or_else(|| format!("{} bytes, shorter than the CDR header", payload.len()))?;
    let decoded = match header[..2] {
        [0, 1] => cdr_encoding::from_bytes::<T, LittleEndian>(body),
        [0, 0] => cdr_encoding::from_bytes::<T, BigEndian>(body),
        _ => return Err(format!("CDR header {header:02x?} is not plain CDR")),
    };
    decoded
        .map(|(message, _)| message)
        .map_err(|e| format!("CDR: {e}"))
}

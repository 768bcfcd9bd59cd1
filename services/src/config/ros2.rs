//! `[services.plant] ros2 = { ... }`: a ROS 2 robot on rmw_zenoh as the plant, reached
//! through its Zenoh router (docs/ros2.md). Names follow ROS 2's rules; a relative topic
//! resolves in `namespace`, as a node started in that namespace would resolve it.

use super::zenoh::is_tcp_endpoint;
use serde::{Deserialize, Serialize};

/// The largest `ROS_DOMAIN_ID` ROS 2 accepts.
pub const MAX_DOMAIN: u32 = 232;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ros2Robot {
    /// The robot's Zenoh router (`rmw_zenohd`), `tcp/HOST:PORT`.
    pub router: String,
    /// The robot's `ROS_DOMAIN_ID`.
    pub domain: u32,
    /// The namespace the robot's topics (and this node) live in; empty for the root.
    pub namespace: String,
    /// The topic the robot takes velocity commands on.
    pub cmd_vel: String,
    /// The topic the robot publishes its odometry on.
    pub odom: String,
    /// How long to wait for the router, the robot's cmd_vel subscription and its first odom
    /// sample (s).
    pub wait_s: f64,
    /// Odometry older than this stops the robot and the run (ms).
    pub odom_timeout_ms: u64,
}

impl Default for Ros2Robot {
    fn default() -> Self {
        Ros2Robot {
            router: String::new(),
            domain: 0,
            namespace: String::new(),
            cmd_vel: "cmd_vel".into(),
            odom: "odom".into(),
            wait_s: 10.0,
            odom_timeout_ms: 500,
        }
    }
}

/// Why `name` is not a ROS 2 name (`rcl_validate_topic_name`'s rules, without `~` and `{}`
/// substitutions), if it is not.
fn name_problem(name: &str, may_be_empty: bool) -> Option<String> {
    if name.is_empty() {
        return (!may_be_empty).then(|| "must not be empty".into());
    }
    if let Some(c) = name
        .chars()
        .find(|c| !(c.is_ascii_alphanumeric() || *c == '_' || *c == '/'))
    {
        return Some(format!(
            "{name:?} has {c:?}: a ROS 2 name takes letters, digits, '_' and '/' only"
        ));
    }
    if name.contains("//") || (name.len() > 1 && name.ends_with('/')) || name == "/" {
        return Some(format!(
            "{name:?} has an empty part: no double '/' and no trailing '/'"
        ));
    }
    if let Some(part) = name
        .split('/')
        .find(|p| p.starts_with(|c: char| c.is_ascii_digit()))
    {
        return Some(format!(
            "{name:?}: the part {part:?} starts with a digit, which ROS 2 refuses"
        ));
    }
    None
}

impl Ros2Robot {
    /// The first problem, as (key under `ros2.`, problem).
    pub fn validate(&self) -> Result<(), (&'static str, String)> {
        if self.router.is_empty() {
            return Err((
                "ros2.router",
                "missing: the robot's Zenoh router (rmw_zenohd), tcp/HOST:PORT".into(),
            ));
        }
        if !is_tcp_endpoint(&self.router) {
            return Err((
                "ros2.router",
                format!(
                    "{:?} is not an endpoint of the form tcp/HOST:PORT (the robot's rmw_zenohd, usually port 7447)",
                    self.router
                ),
            ));
        }
        if self.domain > MAX_DOMAIN {
            return Err((
                "ros2.domain",
                format!(
                    "must be a ROS_DOMAIN_ID from 0 to {MAX_DOMAIN} (got {})",
                    self.domain
                ),
            ));
        }
        if let Some(p) = name_problem(&self.namespace, true) {
            return Err(("ros2.namespace", p));
        }
        for (key, topic) in [("ros2.cmd_vel", &self.cmd_vel), ("ros2.odom", &self.odom)] {
            if let Some(p) = name_problem(topic, false) {
                return Err((key, p));
            }
        }
        if self.topic(&self.cmd_vel) == self.topic(&self.odom) {
            return Err((
                "ros2.odom",
                format!(
                    "is the same topic as cmd_vel ({})",
                    self.topic(&self.cmd_vel)
                ),
            ));
        }
        if !(self.wait_s > 0.0 && self.wait_s <= 86_400.0) {
            return Err((
                "ros2.wait_s",
                format!("must be above 0 and at most 86,400 s (got {})", self.wait_s),
            ));
        }
        if !(10..=60_000).contains(&self.odom_timeout_ms) {
            return Err((
                "ros2.odom_timeout_ms",
                format!(
                    "must be from 10 to 60,000 ms (got {})",
                    self.odom_timeout_ms
                ),
            ));
        }
        Ok(())
    }

    /// The node's namespace, absolute: `/` for the root.
    pub fn node_namespace(&self) -> String {
        format!("/{}", self.namespace.trim_matches('/'))
    }

    /// `name` resolved as ROS 2 resolves a topic name: absolute as it is, relative in the
    /// namespace.
    pub fn topic(&self, name: &str) -> String {
        if name.starts_with('/') {
            return name.to_string();
        }
        match self.namespace.trim_matches('/') {
            "" => format!("/{name}"),
            ns => format!("/{ns}/{name}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Ros2Robot {
        Ros2Robot {
            router: "tcp/192.0.2.7:7447".into(),
            ..Ros2Robot::default()
        }
    }

    #[test]
    fn names_resolve_in_the_namespace() {
        let mut robot = robot();
        assert_eq!(robot.validate(), Ok(()));
        assert_eq!(robot.topic("cmd_vel"), "/cmd_vel");
        assert_eq!(robot.node_namespace(), "/");
        robot.namespace = "/robot1".into();
        assert_eq!(robot.topic("cmd_vel"), "/robot1/cmd_vel");
        assert_eq!(robot.topic("/odom"), "/odom");
        assert_eq!(robot.node_namespace(), "/robot1");
        robot.namespace = "fleet/robot1".into();
        assert_eq!(robot.topic("base/cmd_vel"), "/fleet/robot1/base/cmd_vel");
    }

    #[test]
    fn bad_settings_name_their_key() {
        type Spoil = fn(&mut Ros2Robot);
        let cases: [(Spoil, &str); 10] = [
            (|r| r.router = String::new(), "ros2.router"),
            (|r| r.router = "udp/1.2.3.4:7447".into(), "ros2.router"),
            (|r| r.domain = 233, "ros2.domain"),
            (|r| r.namespace = "a//b".into(), "ros2.namespace"),
            (|r| r.namespace = "1robot".into(), "ros2.namespace"),
            (|r| r.cmd_vel = "cmd vel".into(), "ros2.cmd_vel"),
            (|r| r.odom = "~/odom".into(), "ros2.odom"),
            (|r| r.odom = "/cmd_vel".into(), "ros2.odom"),
            (|r| r.wait_s = 0.0, "ros2.wait_s"),
            (|r| r.odom_timeout_ms = 1, "ros2.odom_timeout_ms"),
        ];
        for (spoil, key) in cases {
            let mut robot = robot();
            spoil(&mut robot);
            assert_eq!(robot.validate().unwrap_err().0, key, "{robot:?}");
        }
    }
}

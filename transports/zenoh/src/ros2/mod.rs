//! A ROS 2 robot on rmw_zenoh as the plant, with no ROS 2 installed: the wire format
//! ([`wire`]) and the robot as the plant node's body ([`robot`]).

pub mod robot;
pub mod wire;

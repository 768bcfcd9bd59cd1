//! Config files (TOML): scenarios and gain sets, where every config comes from, and errors
//! that name the file, the key and the problem.

pub mod arrays;
pub mod error;
pub mod gain_file;
pub mod resolved;
pub mod ros2;
pub mod scenario;
pub mod source;
pub mod supervision;
pub mod zenoh;

pub use error::ConfigError;

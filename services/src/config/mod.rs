//! Config files (TOML): scenarios, gain sets and tuner configs, where each comes from, and
//! errors that name the file, the key and the problem.

pub mod error;
pub mod gain_file;
pub mod scenario;
pub mod source;
pub mod supervision;
pub mod tuner;

pub use error::ConfigError;

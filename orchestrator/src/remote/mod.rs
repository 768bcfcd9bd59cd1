//! Everything beyond one host goes over Zenoh, which the `zenoh` feature builds in
//! (`cargo build --release --features zenoh`; tests/run and CI build with it). The rest of the
//! orchestrator reaches Zenoh only through here; without the feature each of these refuses,
//! saying how to build it in.

#[cfg(feature = "zenoh")]
mod enabled;
#[cfg(feature = "zenoh")]
pub use enabled::*;

#[cfg(not(feature = "zenoh"))]
mod disabled;
#[cfg(not(feature = "zenoh"))]
pub use disabled::*;

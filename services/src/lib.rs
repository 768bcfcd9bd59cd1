//! The logic of every it2track service: the maths ([`model`]), the configs, the five
//! services as transport-free nodes ([`node`]), the in-process simulator that drives them
//! ([`sim`]) on the orchestrator's clock ([`episode_clock`]), the records an episode leaves, and tuning.

// `!(a > b)` is used on purpose: it is true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod campaign;
pub mod config;
pub mod episode_clock;
pub mod model;
pub mod node;
pub mod record;
pub mod sim;
pub mod tune;

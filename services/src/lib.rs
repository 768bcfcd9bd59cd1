//! The logic of every it2track service as plain step functions, and the in-process
//! simulator that composes them.

// `!(a > b)` is used on purpose: it is true for NaN, which must be rejected.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod config;
pub mod controller;
pub mod disturbance;
pub mod fuzzy;
pub mod gains;
pub mod ipc;
pub mod metrics;
pub mod optimize;
pub mod plant;
pub mod processes;
pub mod record;
pub mod sim;
pub mod trajectory;
pub mod tuning;
pub mod validate;

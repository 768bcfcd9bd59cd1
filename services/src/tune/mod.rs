//! Tuning: tuner configs, the minimisers in ask/tell form and the objective a candidate is
//! scored on.

pub mod cma_es;
pub mod config;
pub mod monte_carlo;
pub mod objective;
pub mod optimize;

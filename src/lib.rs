//! unspool: a batch simulator of a thread (a thin solar-sail blade) unwinding
//! from a bobbin, after the lumped-mass model of `MODEL.md`.
//!
//! The physics ([`model`], [`dynamics`], [`integrator`], [`metrics`],
//! [`stability`]) knows nothing of files; the [`runner`] owns the loop and
//! feeds observers; [`scenario`] turns TOML into validated parameters;
//! [`output`] writes Parquet; [`sweep`] runs the grid in parallel.

pub mod bench;
pub mod cases;
pub mod dynamics;
pub mod integrator;
pub mod math;
pub mod metrics;
pub mod model;
pub mod output;
pub mod plan;
pub mod plot;
pub mod record;
pub mod runner;
pub mod scenario;
pub mod scene;
pub mod stability;
pub mod sweep;
pub mod tradeoff;

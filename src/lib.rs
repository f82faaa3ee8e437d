//! unspool: a batch simulator of a thread (a thin solar-sail blade) unwinding
//! from a bobbin, after the lumped-mass model of `MODEL.md`.
//!
//! The layers, each using only those above it:
//! - [`math`], [`names`]: the number and vector types, named choices;
//! - [`model`]: the physics — parameters, state, the right-hand side and its
//!   Jacobian, the quantities a run reports; pure, no I/O;
//! - [`integrate`]: the methods that step the model (RK4, SDIRK) and their
//!   step control;
//! - [`run`]: one simulation — the loop (steps, descent events, samples,
//!   termination), the observer protocol, the run's record and summary;
//! - [`scenario`]: TOML files → validated parameters and a run plan, every
//!   key defined once;
//! - [`output`]: the files (Parquet tables, MCAP replay, figures), as observers;
//! - [`batch`]: a scenario run with its outputs, grids of them (sweeps,
//!   shards, resume), the speed/accuracy study, cost estimates and benchmarks.

pub mod names;

pub mod batch;
pub mod integrate;
pub mod math;
pub mod model;
pub mod output;
pub mod run;
pub mod scenario;

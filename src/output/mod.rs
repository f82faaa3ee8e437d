//! The files of a run and of a grid: the Parquet tables, the MCAP replay and
//! the figures. A run's files are written by observers of its samples
//! ([`run_sinks`]); every file is written whole or not at all ([`atomic`]).

pub mod atomic;
pub mod mcap;
pub mod plot;
pub mod proto;
pub mod tables;

use std::path::{Path, PathBuf};

use crate::run::Observer;
use crate::scenario::Scenario;

pub use atomic::{AtomicFile, PARTIAL_SUFFIX, PendingRename};

/// Why an output could not be written.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Parquet {
        path: PathBuf,
        #[source]
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: {message}")]
    Mcap { path: PathBuf, message: String },
    #[error("{path}: {source}")]
    Arrow {
        path: PathBuf,
        #[source]
        source: arrow::error::ArrowError,
    },
}

/// The files one run writes into `dir` (`runs/<run_id>/`), as its scenario
/// asks: one line per sink. They are finished in this order.
pub fn run_sinks(scenario: &Scenario, run_id: &str, dir: &Path) -> Vec<Box<dyn Observer>> {
    let mut sinks: Vec<Box<dyn Observer>> = Vec::new();
    if let Some(settings) = scenario.mcap {
        sinks.push(Box::new(mcap::McapRecorder::new(
            &dir.join("states.mcap"),
            scenario,
            settings,
            run_id,
        )));
    }
    sinks.push(Box::new(tables::TimeseriesWriter::new(
        &dir.join("timeseries.parquet"),
        scenario,
        run_id,
    )));
    sinks
}

//! The Parquet tables of a run and of a grid: `summary.parquet` (one row per
//! run), `timeseries.parquet` (one row per sample) and `nodes.parquet` (one
//! row per node per sample). Each column is declared once, with its type,
//! unit and meaning, next to the code that fills it; the documentation under
//! `schemas/` is generated from these declarations.
//!
//! - [`columns`]: the machinery ([`Column`], [`Cell`], [`Kind`]) every table,
//!   `tradeoff.parquet`'s included, is declared with;
//! - `summary`, `timeseries`, `nodes`: each table's row and its column list;
//! - `parquet`: the files written and read;
//! - `sinks`: the observers that write a run's per-sample tables.

pub mod columns;
mod nodes;
mod parquet;
mod sinks;
mod summary;
mod timeseries;

pub use columns::{Cell, Column, Kind, column_named, columns_markdown};
pub use nodes::{NodeRow, nodes_columns};
pub use parquet::{read_batches, write_batches, write_summary, write_table};
pub use sinks::{NodesWriter, TimeseriesWriter};
pub use summary::{SummaryRecord, summary_columns};
pub use timeseries::{Sampled, timeseries_columns};

pub(crate) use summary::METHOD_RUN;

//! The Parquet tables: `summary.parquet` (one row per run),
//! `timeseries.parquet` (one row per sample), `nodes.parquet` (one row per
//! node per sample) and `tradeoff.parquet` (one row per setting of a study).
//! Each column is declared once, with its type, unit and meaning, next to the
//! code that fills it; the documentation under `schemas/` is generated from
//! these declarations.
//!
//! - [`columns`]: the machinery ([`Column`], [`Cell`], [`Kind`]) every table
//!   is declared with;
//! - `summary`, `timeseries`, `nodes`, `tradeoff`: each table's row and its
//!   column list;
//! - `parquet`: the files written and read;
//! - `sinks`: the observers that write a run's per-sample tables.

pub mod columns;
mod nodes;
mod parquet;
mod sinks;
mod summary;
mod timeseries;
mod tradeoff;

pub use columns::{Cell, Column, Kind, columns_markdown};
pub use nodes::{NodeRow, nodes_columns};
pub use parquet::{read_batches, write_batches, write_summary, write_table};
pub use sinks::{NodesWriter, TimeseriesWriter};
pub use summary::{SummaryRecord, summary_columns};
pub use timeseries::{Sampled, timeseries_columns};
pub use tradeoff::{tradeoff_columns, write_tradeoff};

#[cfg(test)]
mod tests {
    use super::*;

    /// A name in two tables means one quantity (a join or duckdb's `NATURAL
    /// JOIN` pairs them): at least its unit is the same.
    #[test]
    fn a_name_in_two_tables_has_one_unit() {
        fn units<R>(columns: &[Column<R>]) -> Vec<(&'static str, &'static str)> {
            columns.iter().map(|c| (c.name, c.unit)).collect()
        }
        let tables = [
            ("summary", units(&summary_columns())),
            ("timeseries", units(&timeseries_columns())),
            ("nodes", units(&nodes_columns())),
            ("tradeoff", units(&tradeoff_columns())),
        ];
        for (i, (a, of_a)) in tables.iter().enumerate() {
            for (b, of_b) in &tables[i + 1..] {
                for (name, unit) in of_a {
                    if let Some((_, other)) = of_b.iter().find(|(n, _)| n == name) {
                        assert_eq!(unit, other, "{name}: {unit} in {a}, {other} in {b}");
                    }
                }
            }
        }
    }

    /// A name twice in a table is refused by polars and duckdb, and a
    /// parameter column is named by its key's last part, which two keys may share.
    #[test]
    fn no_table_has_a_column_name_twice() {
        fn names<R>(columns: &[Column<R>]) -> Vec<&'static str> {
            columns.iter().map(|c| c.name).collect()
        }
        for (table, names) in [
            ("summary", names(&summary_columns())),
            ("timeseries", names(&timeseries_columns())),
            ("nodes", names(&nodes_columns())),
            ("tradeoff", names(&tradeoff_columns())),
        ] {
            for (i, name) in names.iter().enumerate() {
                assert!(!names[..i].contains(name), "{table}: {name} twice");
            }
        }
    }
}

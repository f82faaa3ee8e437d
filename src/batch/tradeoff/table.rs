//! `tradeoff.parquet`: one row per rung of a study, declared with the
//! output layer's column machinery. The table is declared here, beside the
//! rung it reads, rather than in `output`: a rung is the study's result, and
//! `output` does not know the layer above it.

use std::path::Path;

use super::Rung;
use crate::names::Named;
use crate::output::tables::columns::{f, float, int, opt, status_column};
use crate::output::tables::{Cell, Column, Kind, METHOD_RUN, write_table};
use crate::output::{CommitGate, OutputError};

/// The columns of `tradeoff.parquet`: one row per rung of the ladder.
pub fn tradeoff_columns() -> Vec<Column<Rung>> {
    let mut columns = setting_columns();
    columns.extend(run_columns());
    columns.extend(score_columns());
    columns
}

/// The rung's setting: the run, its point, and the knobs a study varies.
fn setting_columns() -> Vec<Column<Rung>> {
    vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "hash of the resolved scenario (as in summary.parquet)",
            |r: &Rung| Cell::Str(r.run_id.clone()),
        ),
        Column::new(
            "point",
            Kind::Utf8,
            "-",
            "the varied keys and their values at this rung (\"reference\" for the reference run when it is not a rung)",
            |r: &Rung| {
                Cell::Str(if r.scenario.sweep_point.is_empty() {
                    "reference".into()
                } else {
                    r.scenario
                        .sweep_point
                        .iter()
                        .map(|(k, v)| format!("{k}={v}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                })
            },
        ),
        Column::new(
            "reference",
            Kind::Boolean,
            "-",
            "whether this is the reference run",
            |r: &Rung| Cell::Bool(r.reference),
        ),
        Column::new(
            "method",
            Kind::Utf8,
            "-",
            "integrator.method",
            |r: &Rung| Cell::Str(r.scenario.method().name().into()),
        ),
        Column::new("method_run", Kind::Utf8, "-", METHOD_RUN, |r: &Rung| {
            Cell::Str(r.summary.method_run.name().into())
        }),
        Column::new(
            "descent_events",
            Kind::Utf8,
            "-",
            "integrator.descent_events",
            |r: &Rung| Cell::Str(r.scenario.stepping.descent_events.name().into()),
        ),
        float(
            "step",
            "s",
            "integrator.step as used (adaptive steps: the first)",
            |r: &Rung| f(r.scenario.plan.step()),
        ),
        float(
            "tolerance",
            "1",
            "integrator.tolerance of adaptive steps (null for a fixed step)",
            |r: &Rung| opt(r.scenario.plan.error_scales().map(|s| s.tolerance)),
        ),
        float("stiffness", "N/m", "thread.stiffness", |r: &Rung| {
            f(r.scenario.model.thread.stiffness)
        }),
        Column::new("nodes", Kind::Int64, "-", "thread.nodes", |r: &Rung| {
            int(r.scenario.model.nodes() as u64)
        }),
    ]
}

/// How the rung ran: its end, its wall time and its work.
fn run_columns() -> Vec<Column<Rung>> {
    vec![
        status_column(|r: &Rung| r.summary.status),
        Column::new(
            "message",
            Kind::Utf8,
            "-",
            "how the run ended",
            |r: &Rung| Cell::Str(r.summary.message.clone()),
        ),
        float(
            "wall_s",
            "s",
            "wall time of the run, on one core",
            |r: &Rung| f(r.summary.wall_s),
        ),
        Column::new(
            "node_steps",
            Kind::Int64,
            "-",
            "integrator steps x nodes",
            |r: &Rung| int(r.summary.integrator_steps * r.scenario.model.nodes() as u64),
        ),
        float(
            "newton_iterations_mean",
            "-",
            "sdirk2, sdirk3: mean Newton iterations per stage",
            |r: &Rung| opt(r.summary.newton_iterations_mean),
        ),
        Column::new(
            "rejected_steps",
            Kind::Int64,
            "-",
            "adaptive steps rejected and taken again shorter (as in summary.parquet)",
            |r: &Rung| int(r.summary.rejected_steps),
        ),
    ]
}

/// The rung scored against the reference, beside the run's own estimates.
fn score_columns() -> Vec<Column<Rung>> {
    vec![
        float(
            "speedup",
            "1",
            "the reference's wall time over this run's",
            |r: &Rung| opt(r.speedup),
        ),
        float(
            "dv_rms_err_deg",
            "deg",
            "RMS of dv(t) - dv_ref(t) over this run's samples (reference interpolated linearly)",
            |r: &Rung| opt(r.error.map(|e| e.dv_rms_deg)),
        ),
        float(
            "dv_max_err_deg",
            "deg",
            "largest |dv(t) - dv_ref(t)| over those samples",
            |r: &Rung| opt(r.error.map(|e| e.dv_max_deg)),
        ),
        float(
            "spin_rate_final",
            "rad/s",
            "spin rate Omega at the end",
            |r: &Rung| opt(r.summary.spin_rate_final),
        ),
        float(
            "spin_rate_final_rel_err",
            "1",
            "|Omega_final - Omega_final,ref| / Omega_final,ref",
            |r: &Rung| opt(r.error.and_then(|e| e.spin_rate_final_rel)),
        ),
        float(
            "dv_amp_max_deg",
            "deg",
            "largest oscillation amplitude of dv after the transient (as in summary.parquet)",
            |r: &Rung| opt(r.summary.dv_amp_max_deg),
        ),
        float(
            "dv_amp_max_err_deg",
            "deg",
            "|dv_amp_max_deg - that of the reference|",
            |r: &Rung| opt(r.error.and_then(|e| e.dv_amp_max_deg)),
        ),
        float(
            "angmom_drift_max",
            "1",
            "max relative angular-momentum drift between events (as in summary.parquet)",
            |r: &Rung| opt(r.summary.angmom_drift_max),
        ),
        float(
            "dv_err_est_deg",
            "deg",
            "run.error_estimate: the run's own estimate of its dv RMS error, to be read against dv_rms_err_deg (as in summary.parquet)",
            |r: &Rung| opt(r.summary.dv_err_est_deg),
        ),
        float(
            "spin_rate_final_rel_err_est",
            "1",
            "run.error_estimate: its estimate of spin_rate_final_rel_err (spin_rate_final_err_est / |Omega_final|)",
            |r: &Rung| {
                opt(r
                    .summary
                    .spin_rate_final_err_est
                    .zip(r.summary.spin_rate_final)
                    .map(|(e, w)| e / w.abs()))
            },
        ),
        float(
            "angmom_drift_err_est",
            "1",
            "run.error_estimate: its estimate of angmom_drift_max (as in summary.parquet)",
            |r: &Rung| opt(r.summary.angmom_drift_err_est),
        ),
        float(
            "error_estimate_wall_s",
            "s",
            "run.error_estimate: wall time of the estimate's run, beside wall_s",
            |r: &Rung| opt(r.summary.error_estimate_wall_s),
        ),
        Column::new(
            "pareto",
            Kind::Boolean,
            "-",
            "on the (wall_s, dv_rms_err_deg) Pareto front: no other run is as fast and as accurate and better in one",
            |r: &Rung| Cell::Bool(r.pareto),
        ),
    ]
}

/// Writes `tradeoff.parquet` with the scenario file's text, the `--vary`
/// lists and the reference's overrides in its metadata.
pub fn write_tradeoff(
    path: &Path,
    rungs: &[Rung],
    source: &str,
    vary: &[String],
    reference: &[String],
) -> Result<(), OutputError> {
    write_table(
        path,
        &tradeoff_columns(),
        rungs,
        vec![
            ("unspool.scenario_source".into(), source.to_string()),
            ("unspool.tradeoff_vary".into(), vary.join(" ")),
            ("unspool.tradeoff_reference".into(), reference.join(" ")),
        ],
        &CommitGate::open(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::tables::{nodes_columns, summary_columns, timeseries_columns};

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

//! The Parquet tables: `summary.parquet` (one row per run) and
//! `timeseries.parquet` (one row per sample). Each column is declared once,
//! with its type, unit and meaning, next to the code that fills it; the
//! documentation under `schemas/` is generated from these declarations.

use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, RecordBatchReader, StringArray,
};
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::{AtomicFile, OutputError};
use crate::batch::tradeoff::Rung;
use crate::run::record::{Row, Summary};
use crate::run::{Observer, ObserverError, RunEnd, Sample};
use crate::scenario::{MODEL_VERSION, Scenario};

/// A column's Parquet/Arrow type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `double`, nullable.
    Float64,
    /// `int64`, nullable.
    Int64,
    /// UTF-8 string.
    Utf8,
    /// boolean.
    Boolean,
}

impl Kind {
    fn data_type(self) -> DataType {
        match self {
            Kind::Float64 => DataType::Float64,
            Kind::Int64 => DataType::Int64,
            Kind::Utf8 => DataType::Utf8,
            Kind::Boolean => DataType::Boolean,
        }
    }

    /// The name used in the documentation.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Float64 => "float64",
            Kind::Int64 => "int64",
            Kind::Utf8 => "string",
            Kind::Boolean => "bool",
        }
    }
}

/// One value of a column.
#[derive(Debug, Clone, PartialEq)]
pub enum Cell {
    F64(Option<f64>),
    I64(Option<i64>),
    Str(String),
    Bool(bool),
}

/// A column of a table of `R`s.
pub struct Column<R> {
    pub name: &'static str,
    pub kind: Kind,
    pub unit: &'static str,
    pub doc: &'static str,
    pub get: fn(&R) -> Cell,
}

fn float<R>(
    name: &'static str,
    unit: &'static str,
    doc: &'static str,
    get: fn(&R) -> Cell,
) -> Column<R> {
    Column {
        name,
        kind: Kind::Float64,
        unit,
        doc,
        get,
    }
}

/// A run in `summary.parquet`: its id, its resolved scenario and its results.
#[derive(Debug, Clone)]
pub struct SummaryRecord {
    pub run_id: String,
    pub scenario: Scenario,
    pub summary: Summary,
}

fn f(x: f64) -> Cell {
    Cell::F64(Some(x))
}

fn opt(x: Option<f64>) -> Cell {
    Cell::F64(x)
}

fn int(x: u64) -> Cell {
    Cell::I64(Some(x as i64))
}

fn spacecraft<T>(r: &SummaryRecord, get: impl Fn(&crate::model::Spacecraft) -> T) -> Option<T> {
    r.scenario.model.spacecraft.as_ref().map(get)
}

/// The columns of `summary.parquet`.
pub fn summary_columns() -> Vec<Column<SummaryRecord>> {
    type R = SummaryRecord;
    vec![
        Column {
            name: "run_id",
            kind: Kind::Utf8,
            unit: "-",
            doc: "stable hash of the resolved parameters and the model version",
            get: |r: &R| Cell::Str(r.run_id.to_string()),
        },
        Column {
            name: "scenario",
            kind: Kind::Utf8,
            unit: "-",
            doc: "scenario name",
            get: |r: &R| Cell::Str(r.scenario.name.clone()),
        },
        Column {
            name: "status",
            kind: Kind::Utf8,
            unit: "-",
            doc: "completed | diverged | interrupted | error",
            get: |r: &R| Cell::Str(r.summary.status.name().into()),
        },
        Column {
            name: "message",
            kind: Kind::Utf8,
            unit: "-",
            doc: "how the run ended (time and node for a divergence)",
            get: |r: &R| Cell::Str(r.summary.message.clone()),
        },
        // resolved parameters, under their key path's last name
        float("length", "m", "thread.length", |r: &R| {
            f(r.scenario.model.thread.length)
        }),
        float(
            "linear_density",
            "kg/m",
            "thread.linear_density",
            |r: &R| f(r.scenario.model.thread.linear_density),
        ),
        float("tip_mass", "kg", "thread.tip_mass", |r: &R| {
            f(r.scenario.model.thread.tip_mass)
        }),
        Column {
            name: "nodes",
            kind: Kind::Int64,
            unit: "-",
            doc: "thread.nodes",
            get: |r: &R| int(r.scenario.model.nodes() as u64),
        },
        float("stiffness", "N/m", "thread.stiffness", |r: &R| {
            f(r.scenario.model.thread.stiffness)
        }),
        float("damping", "N*s/m", "thread.damping", |r: &R| {
            f(r.scenario.model.thread.damping)
        }),
        Column {
            name: "boundary",
            kind: Kind::Utf8,
            unit: "-",
            doc: "thread.boundary",
            get: |r: &R| Cell::Str(r.scenario.model.thread.boundary.name().into()),
        },
        Column {
            name: "velocity_turn",
            kind: Kind::Utf8,
            unit: "-",
            doc: "thread.velocity_turn",
            get: |r: &R| Cell::Str(r.scenario.model.thread.velocity_turn.name().into()),
        },
        float("epsilon", "m", "thread.epsilon", |r: &R| {
            f(r.scenario.model.thread.epsilon)
        }),
        float("radius", "m", "bobbin.radius", |r: &R| {
            f(r.scenario.model.bobbin.radius)
        }),
        Column {
            name: "law",
            kind: Kind::Utf8,
            unit: "-",
            doc: "bobbin.law: constant | ramp | profile | expression",
            get: |r: &R| Cell::Str(r.scenario.model.bobbin.law.kind().name().into()),
        },
        float(
            "rate",
            "rad/s",
            "bobbin.rate for a constant law; the largest rate of the others",
            |r: &R| f(r.scenario.model.bobbin.law.max_rate()),
        ),
        Column {
            name: "forces",
            kind: Kind::Utf8,
            unit: "-",
            doc: "the [[forces]] kinds, comma-separated (\"\" for none)",
            get: |r: &R| Cell::Str(r.scenario.force_kinds()),
        },
        Column {
            name: "links",
            kind: Kind::Utf8,
            unit: "-",
            doc: "thread.links: linear | tension_only",
            get: |r: &R| Cell::Str(r.scenario.model.thread.links.name().into()),
        },
        Column {
            name: "release",
            kind: Kind::Boolean,
            unit: "-",
            doc: "run.release",
            get: |r: &R| Cell::Bool(r.scenario.model.release),
        },
        float(
            "inertia",
            "kg*m^2",
            "spacecraft.inertia (null without a spacecraft)",
            |r: &R| opt(spacecraft(r, |s| s.inertia)),
        ),
        float(
            "spin_rate",
            "rad/s",
            "spacecraft.spin_rate, the initial spin rate (null without a spacecraft)",
            |r: &R| opt(spacecraft(r, |s| s.spin_rate)),
        ),
        float(
            "hub_offset",
            "m",
            "spacecraft.hub_offset (null without a spacecraft)",
            |r: &R| opt(spacecraft(r, |s| s.hub_offset)),
        ),
        Column {
            name: "blades",
            kind: Kind::Int64,
            unit: "-",
            doc: "spacecraft.blades (null without a spacecraft)",
            get: |r: &R| Cell::I64(spacecraft(r, |s| s.blades as i64)),
        },
        Column {
            name: "method",
            kind: Kind::Utf8,
            unit: "-",
            doc: "integrator.method",
            get: |r: &R| Cell::Str(r.scenario.stepping.method.kind().name().into()),
        },
        Column {
            name: "bobbin_nodes",
            kind: Kind::Utf8,
            unit: "-",
            doc: "integrator.bobbin_nodes",
            get: |r: &R| Cell::Str(r.scenario.stepping.bobbin_nodes.name().into()),
        },
        Column {
            name: "descent_events",
            kind: Kind::Utf8,
            unit: "-",
            doc: "integrator.descent_events",
            get: |r: &R| Cell::Str(r.scenario.stepping.descent_events.name().into()),
        },
        float("step", "s", "integrator.step as used", |r: &R| {
            f(r.scenario.plan.step())
        }),
        Column {
            name: "step_auto",
            kind: Kind::Boolean,
            unit: "-",
            doc: "whether the step was picked by step = \"auto\"",
            get: |r: &R| {
                Cell::Bool(matches!(
                    r.scenario.step_choice,
                    crate::scenario::StepChoice::Auto
                ))
            },
        },
        Column {
            name: "allow_unstable",
            kind: Kind::Boolean,
            unit: "-",
            doc: "integrator.allow_unstable",
            get: |r: &R| Cell::Bool(r.scenario.allow_unstable),
        },
        float(
            "step_bound",
            "s",
            "largest stable RK4 step of the linearised chain",
            |r: &R| f(r.scenario.bounds.rk4_step),
        ),
        float(
            "end_time",
            "s",
            "run.end_time as given (null: full deployment)",
            |r: &R| opt(r.scenario.end_time),
        ),
        float("sample_interval", "s", "output.sample_interval", |r: &R| {
            f(r.scenario.sample_interval)
        }),
        Column {
            name: "mcap",
            kind: Kind::Boolean,
            unit: "-",
            doc: "output.mcap",
            get: |r: &R| Cell::Bool(r.scenario.mcap),
        },
        Column {
            name: "node",
            kind: Kind::Int64,
            unit: "-",
            doc: "metrics.node (1 = the tip)",
            get: |r: &R| int(r.scenario.metrics.node as u64),
        },
        float(
            "amplitude_window",
            "s",
            "metrics.amplitude_window",
            |r: &R| f(r.scenario.metrics.amplitude_window),
        ),
        float("transient", "s", "metrics.transient", |r: &R| {
            f(r.scenario.metrics.transient)
        }),
        float(
            "l0",
            "m",
            "nominal link length L/(n-1) (derived)",
            |r: &R| f(r.scenario.model.l0),
        ),
        float(
            "delta_phi",
            "rad",
            "node spacing on the bobbin L/(r(n-1)) (derived)",
            |r: &R| f(r.scenario.model.delta_phi),
        ),
        // results
        float("t_end", "s", "time reached", |r: &R| f(r.summary.t_end)),
        Column {
            name: "steps",
            kind: Kind::Int64,
            unit: "-",
            doc: "steps of integrator.step taken",
            get: |r: &R| int(r.summary.steps),
        },
        Column {
            name: "integrator_steps",
            kind: Kind::Int64,
            unit: "-",
            doc: "integrator steps: steps plus the splits at exact descent times and the halves of failed implicit steps",
            get: |r: &R| int(r.summary.integrator_steps),
        },
        float(
            "newton_iterations_mean",
            "-",
            "sdirk2: mean Newton iterations per stage (null for rk4)",
            |r: &R| opt(r.summary.newton_iterations_mean),
        ),
        Column {
            name: "newton_iterations_max",
            kind: Kind::Int64,
            unit: "-",
            doc: "sdirk2: most Newton iterations of one stage (null for rk4)",
            get: |r: &R| Cell::I64(r.summary.newton_iterations_max.map(i64::from)),
        },
        Column {
            name: "newton_refactorisations",
            kind: Kind::Int64,
            unit: "-",
            doc: "sdirk2: matrix factorisations beyond one per step, for slow contraction (null for rk4)",
            get: |r: &R| Cell::I64(r.summary.newton_refactorisations.map(|n| n as i64)),
        },
        Column {
            name: "halvings",
            kind: Kind::Int64,
            unit: "-",
            doc: "sdirk2: steps retried as two halves after their Newton iteration failed",
            get: |r: &R| int(r.summary.halvings),
        },
        Column {
            name: "descents",
            kind: Kind::Int64,
            unit: "-",
            doc: "nodes that left the bobbin during the run",
            get: |r: &R| int(r.summary.descents as u64),
        },
        float(
            "spin_rate_final",
            "rad/s",
            "spin rate Omega at the end",
            |r: &R| opt(r.summary.spin_rate_final),
        ),
        float(
            "spin_rate_final_eq18",
            "rad/s",
            "Omega_18 of MODEL.md (18) at the end's deployed length",
            |r: &R| opt(r.summary.spin_rate_final_eq18),
        ),
        float(
            "spin_rate_rel_err",
            "1",
            "|Omega - Omega_18| / Omega_18 at the end",
            |r: &R| opt(r.summary.spin_rate_rel_err),
        ),
        float(
            "angmom_drift_max",
            "1",
            "max over samples of |H - H(0) - sum of event jumps| / |H(0)| (absolute, kg*m^2/s, if H(0) = 0)",
            |r: &R| opt(r.summary.angmom_drift_max),
        ),
        float(
            "angmom_event_jumps",
            "1",
            "sum of the angular-momentum jumps at descent events / |H(0)|",
            |r: &R| opt(r.summary.angmom_event_jumps),
        ),
        float(
            "dv_final_deg",
            "deg",
            "angle dv (19) of the chosen node at the end",
            |r: &R| opt(r.summary.dv_final_deg),
        ),
        float(
            "dv_mean_deg",
            "deg",
            "mean dv over the samples with t >= transient",
            |r: &R| opt(r.summary.dv_mean_deg),
        ),
        float(
            "dv_max_deg",
            "deg",
            "largest dv over the samples with t >= transient",
            |r: &R| opt(r.summary.dv_max_deg),
        ),
        float(
            "dv_amp_max_deg",
            "deg",
            "largest |dv - centred moving average over amplitude_window| with t >= transient, where the whole window fits in the run",
            |r: &R| opt(r.summary.dv_amp_max_deg),
        ),
        float(
            "dv_amp_rel",
            "1",
            "dv_amp_max_deg / the moving average at the same sample",
            |r: &R| opt(r.summary.dv_amp_rel),
        ),
        float(
            "max_offline_max",
            "m",
            "largest distance of a descended node from the line y = 0, z = r over the samples",
            |r: &R| f(r.summary.max_offline_max),
        ),
        float("wall_s", "s", "wall time of the run", |r: &R| {
            f(r.summary.wall_s)
        }),
        float(
            "ns_per_node_step",
            "ns",
            "wall time per node per integrator step",
            |r: &R| f(r.summary.ns_per_node_step),
        ),
    ]
}

/// The columns of `timeseries.parquet`.
/// A sample of a run as written to `timeseries.parquet`.
pub struct Sampled<'a> {
    pub run_id: &'a str,
    pub row: &'a Row,
}

pub fn timeseries_columns<'a>() -> Vec<Column<Sampled<'a>>> {
    vec![
        Column {
            name: "run_id",
            kind: Kind::Utf8,
            unit: "-",
            doc: "the run (as in summary.parquet), for joins over a directory of runs",
            get: |s: &Sampled<'_>| Cell::Str(s.run_id.to_string()),
        },
        float("t", "s", "simulated time", |s: &Sampled<'_>| f(s.row.t)),
        Column {
            name: "step",
            kind: Kind::Int64,
            unit: "-",
            doc: "RK4 steps taken",
            get: |s: &Sampled<'_>| int(s.row.step),
        },
        float("phi", "rad", "bobbin angle phi", |s: &Sampled<'_>| {
            f(s.row.phi)
        }),
        float("deployed_length", "m", "r*phi", |s: &Sampled<'_>| {
            f(s.row.deployed_length)
        }),
        Column {
            name: "descended",
            kind: Kind::Int64,
            unit: "-",
            doc: "number of nodes off the bobbin D (free + boundary)",
            get: |s: &Sampled<'_>| int(s.row.descended as u64),
        },
        float(
            "spin_rate",
            "rad/s",
            "body spin rate Omega (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.spin_rate),
        ),
        float(
            "spin_rate_eq18",
            "rad/s",
            "Omega_18(r*phi) of MODEL.md (18) (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.spin_rate_eq18),
        ),
        float(
            "spin_angle",
            "rad",
            "body spin angle psi (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.spin_angle),
        ),
        float(
            "torque",
            "N*m",
            "torque of the blades on the body (15) (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.torque),
        ),
        float(
            "dv_deg",
            "deg",
            "angle dv (19) of the chosen node at Q from +X1 (null while that node is on the bobbin)",
            |s: &Sampled<'_>| opt(s.row.dv_deg),
        ),
        float(
            "lag_deg",
            "deg",
            "signed in-plane lag atan2(-y, x) of the chosen node (null while it is on the bobbin)",
            |s: &Sampled<'_>| opt(s.row.lag_deg),
        ),
        float(
            "angmom",
            "kg*m^2/s",
            "angular momentum H about the spin axis, inertial (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.angmom),
        ),
        float(
            "angmom_drift",
            "1",
            "(H - H(0) - sum of event jumps so far) / |H(0)| (null without a spacecraft)",
            |s: &Sampled<'_>| opt(s.row.angmom_drift),
        ),
        float(
            "tip_x",
            "m",
            "x of node 1 (the tip) in the bobbin frame",
            |s: &Sampled<'_>| f(s.row.tip[0]),
        ),
        float("tip_y", "m", "y of node 1", |s: &Sampled<'_>| {
            f(s.row.tip[1])
        }),
        float("tip_z", "m", "z of node 1", |s: &Sampled<'_>| {
            f(s.row.tip[2])
        }),
        float(
            "boundary_tension",
            "N",
            "axial force of the boundary node's link, positive in tension",
            |s: &Sampled<'_>| f(s.row.boundary_tension),
        ),
        float(
            "max_offline",
            "m",
            "largest distance of a descended node from the line y = 0, z = r",
            |s: &Sampled<'_>| f(s.row.max_offline),
        ),
    ]
}

fn schema_of<R>(columns: &[Column<R>]) -> Arc<Schema> {
    Arc::new(Schema::new(
        columns
            .iter()
            .map(|c| {
                Field::new(
                    c.name,
                    c.kind.data_type(),
                    !matches!(c.kind, Kind::Utf8 | Kind::Boolean),
                )
            })
            .collect::<Vec<_>>(),
    ))
}

fn array_of<R>(column: &Column<R>, rows: &[R]) -> ArrayRef {
    let cells = rows.iter().map(|r| (column.get)(r));
    let mismatch = |c: Cell| -> ! {
        panic!(
            "column {} declared {:?} but filled with {c:?}",
            column.name, column.kind
        )
    };
    match column.kind {
        Kind::Float64 => Arc::new(
            cells
                .map(|c| match c {
                    Cell::F64(v) => v,
                    other => mismatch(other),
                })
                .collect::<Float64Array>(),
        ),
        Kind::Int64 => Arc::new(
            cells
                .map(|c| match c {
                    Cell::I64(v) => v,
                    other => mismatch(other),
                })
                .collect::<Int64Array>(),
        ),
        Kind::Utf8 => Arc::new(
            cells
                .map(|c| match c {
                    Cell::Str(v) => Some(v),
                    other => mismatch(other),
                })
                .collect::<StringArray>(),
        ),
        Kind::Boolean => Arc::new(
            cells
                .map(|c| match c {
                    Cell::Bool(v) => Some(v),
                    other => mismatch(other),
                })
                .collect::<BooleanArray>(),
        ),
    }
}

/// The columns of `tradeoff.parquet`: one row per rung of the ladder.
pub fn tradeoff_columns() -> Vec<Column<Rung>> {
    vec![
        Column {
            name: "run_id",
            kind: Kind::Utf8,
            unit: "-",
            doc: "hash of the resolved scenario (as in summary.parquet)",
            get: |r: &Rung| Cell::Str(r.run_id.clone()),
        },
        Column {
            name: "point",
            kind: Kind::Utf8,
            unit: "-",
            doc: "the varied keys and their values at this rung (\"reference\" for the reference run when it is not a rung)",
            get: |r: &Rung| {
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
        },
        Column {
            name: "reference",
            kind: Kind::Boolean,
            unit: "-",
            doc: "whether this is the reference run",
            get: |r: &Rung| Cell::Bool(r.reference),
        },
        Column {
            name: "method",
            kind: Kind::Utf8,
            unit: "-",
            doc: "integrator.method",
            get: |r: &Rung| Cell::Str(r.scenario.stepping.method.kind().name().into()),
        },
        Column {
            name: "descent_events",
            kind: Kind::Utf8,
            unit: "-",
            doc: "integrator.descent_events",
            get: |r: &Rung| Cell::Str(r.scenario.stepping.descent_events.name().into()),
        },
        float("step", "s", "integrator.step as used", |r: &Rung| {
            f(r.scenario.plan.step())
        }),
        float("stiffness", "N/m", "thread.stiffness", |r: &Rung| {
            f(r.scenario.model.thread.stiffness)
        }),
        Column {
            name: "nodes",
            kind: Kind::Int64,
            unit: "-",
            doc: "thread.nodes",
            get: |r: &Rung| int(r.scenario.model.nodes() as u64),
        },
        Column {
            name: "status",
            kind: Kind::Utf8,
            unit: "-",
            doc: "completed | diverged | interrupted | error",
            get: |r: &Rung| Cell::Str(r.summary.status.name().into()),
        },
        Column {
            name: "message",
            kind: Kind::Utf8,
            unit: "-",
            doc: "how the run ended",
            get: |r: &Rung| Cell::Str(r.summary.message.clone()),
        },
        float(
            "wall_s",
            "s",
            "wall time of the run, on one core",
            |r: &Rung| f(r.summary.wall_s),
        ),
        Column {
            name: "node_steps",
            kind: Kind::Int64,
            unit: "-",
            doc: "integrator steps x nodes",
            get: |r: &Rung| int(r.summary.integrator_steps * r.scenario.model.nodes() as u64),
        },
        float(
            "newton_iterations_mean",
            "-",
            "sdirk2: mean Newton iterations per stage",
            |r: &Rung| opt(r.summary.newton_iterations_mean),
        ),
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
        Column {
            name: "pareto",
            kind: Kind::Boolean,
            unit: "-",
            doc: "on the (wall_s, dv_rms_err_deg) Pareto front: no other run is as fast and as accurate and better in one",
            get: |r: &Rung| Cell::Bool(r.pareto),
        },
    ]
}

/// Writes `rows` as one Parquet file at `path` (atomically), zstd-compressed,
/// with `metadata` key-value pairs plus the tool and model versions.
pub fn write_table<R>(
    path: &Path,
    columns: &[Column<R>],
    rows: &[R],
    metadata: Vec<(String, String)>,
) -> Result<(), OutputError> {
    let schema = schema_of(columns);
    let arrays: Vec<ArrayRef> = columns.iter().map(|c| array_of(c, rows)).collect();
    let batch =
        RecordBatch::try_new(schema.clone(), arrays).map_err(|source| OutputError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
    write_batches(path, schema, &[batch], metadata)
}

/// Writes `batches` (all of `schema`) as one Parquet file at `path`
/// (atomically), zstd-compressed, with `metadata` plus the tool and model versions.
pub fn write_batches(
    path: &Path,
    schema: Arc<Schema>,
    batches: &[RecordBatch],
    metadata: Vec<(String, String)>,
) -> Result<(), OutputError> {
    let mut kv = vec![
        KeyValue::new(
            "unspool.version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        KeyValue::new("unspool.model_version".into(), MODEL_VERSION.to_string()),
    ];
    kv.extend(metadata.into_iter().map(|(k, v)| KeyValue::new(k, v)));
    let props = WriterProperties::builder()
        .set_compression(Compression::ZSTD(
            ZstdLevel::try_new(3).expect("3 is a valid zstd level"),
        ))
        .set_key_value_metadata(Some(kv))
        .build();
    let pq = |source| OutputError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let mut file = AtomicFile::create(path)?;
    let mut writer = ArrowWriter::try_new(file.writer(), schema, Some(props)).map_err(pq)?;
    for batch in batches {
        writer.write(batch).map_err(pq)?;
    }
    writer.close().map_err(pq)?;
    file.commit()?;
    Ok(())
}

/// Reads every record batch of the Parquet file at `path`.
pub fn read_batches(path: &Path) -> Result<(Arc<Schema>, Vec<RecordBatch>), OutputError> {
    let file = std::fs::File::open(path).map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let pq = |source| OutputError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let reader = parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder::try_new(file)
        .map_err(pq)?
        .build()
        .map_err(pq)?;
    let schema = reader.schema();
    let batches = reader
        .collect::<Result<Vec<_>, _>>()
        .map_err(|source| OutputError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
    Ok((schema, batches))
}

/// The sink of `runs/<run_id>/timeseries.parquet`: a row per sample, the
/// file written at the finish with the resolved scenario and how the run
/// ended (`completed`, or why the samples stop early) in its metadata.
pub struct TimeseriesWriter {
    path: std::path::PathBuf,
    run_id: String,
    resolved: String,
    rows: Vec<Row>,
    written: bool,
}

impl TimeseriesWriter {
    /// The writer of `scenario`'s run `run_id` into `path`.
    pub fn new(path: &Path, scenario: &Scenario, run_id: &str) -> TimeseriesWriter {
        TimeseriesWriter {
            path: path.to_path_buf(),
            run_id: run_id.to_string(),
            resolved: scenario.resolved_toml(),
            rows: Vec::new(),
            written: false,
        }
    }
}

impl Observer for TimeseriesWriter {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.rows.push(Row::of(s));
        Ok(())
    }

    fn finish(&mut self, end: &RunEnd) -> Result<(), ObserverError> {
        if std::mem::replace(&mut self.written, true) {
            return Ok(());
        }
        let run_id = self.run_id.as_str();
        let sampled: Vec<Sampled<'_>> = self
            .rows
            .iter()
            .map(|row| Sampled { run_id, row })
            .collect();
        write_table(
            &self.path,
            &timeseries_columns(),
            &sampled,
            vec![
                ("unspool.run_id".into(), run_id.to_string()),
                ("unspool.status".into(), end.status.name().to_string()),
                ("unspool.scenario".into(), self.resolved.clone()),
            ],
        )?;
        Ok(())
    }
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
    )
}

/// Writes `summary.parquet`; `source` is the scenario file's text and the
/// overrides that were applied.
pub fn write_summary(
    path: &Path,
    records: &[SummaryRecord],
    source: &str,
    overrides: &[String],
) -> Result<(), OutputError> {
    write_table(
        path,
        &summary_columns(),
        records,
        vec![
            ("unspool.scenario".into(), source.to_string()),
            ("unspool.overrides".into(), overrides.join("\n")),
        ],
    )
}

/// The documentation of a table's columns as a Markdown table.
pub fn columns_markdown<R>(columns: &[Column<R>]) -> String {
    let mut out = String::from("| column | type | unit | meaning |\n|---|---|---|---|\n");
    for c in columns {
        let (name, kind, unit) = (c.name, c.kind.name(), c.unit);
        let doc = c.doc.replace('|', "\\|");
        out.push_str(&format!("| `{name}` | {kind} | {unit} | {doc} |\n"));
    }
    out
}

//! The Parquet tables: `summary.parquet` (one row per run) and
//! `timeseries.parquet` (one row per sample). Each column is declared once,
//! with its type, unit and meaning, next to the code that fills it; the
//! documentation under `schemas/` is generated from these declarations.

use std::borrow::Cow;
use std::collections::HashMap;
use std::path::Path;
use std::sync::Arc;

use arrow::array::{
    ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, RecordBatchReader,
    StringBuilder, StringDictionaryBuilder,
};
use arrow::datatypes::Int32Type;
use arrow::datatypes::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::basic::{Compression, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::WriterProperties;

use super::{AtomicFile, OutputError};
use crate::batch::tradeoff::Rung;
use crate::names::Named;
use crate::run::record::{Row, Summary};
use crate::run::{Observer, ObserverError, RunEnd, Sample, Status};
use crate::scenario::keys::{Key, ValueKind};
use crate::scenario::{MODEL_VERSION, Scenario, StepChoice};

/// A column's Parquet/Arrow type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// `double`, nullable.
    Float64,
    /// `int64`, nullable.
    Int64,
    /// UTF-8 string.
    Utf8,
    /// A UTF-8 string of few values, dictionary-encoded (`int32` keys): a
    /// category in pandas and polars.
    Dictionary,
    /// boolean.
    Boolean,
}

impl Kind {
    fn data_type(self) -> DataType {
        match self {
            Kind::Float64 => DataType::Float64,
            Kind::Int64 => DataType::Int64,
            Kind::Utf8 => DataType::Utf8,
            Kind::Dictionary => {
                DataType::Dictionary(Box::new(DataType::Int32), Box::new(DataType::Utf8))
            }
            Kind::Boolean => DataType::Boolean,
        }
    }

    /// The name used in the documentation.
    pub fn name(self) -> &'static str {
        match self {
            Kind::Float64 => "float64",
            Kind::Int64 => "int64",
            Kind::Utf8 => "string",
            Kind::Dictionary => "dictionary",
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
    /// A string known at compile time (no allocation per row).
    Name(&'static str),
    /// A string shared by many rows (a run id: no allocation per row).
    Shared(Arc<str>),
    Bool(bool),
    /// A string that may be null.
    Text(Option<String>),
    /// A boolean that may be null.
    Flag(Option<bool>),
}

/// A column of a table of `R`s: its name, type, unit and meaning, and how a
/// row's value is read.
pub struct Column<R> {
    pub name: &'static str,
    pub kind: Kind,
    pub unit: &'static str,
    pub doc: Cow<'static, str>,
    /// Whether the column may hold nulls (numbers always may).
    pub nullable: bool,
    get: Box<dyn Fn(&R) -> Cell>,
}

impl<R: 'static> Column<R> {
    /// A column whose value `get` reads from a row.
    pub fn new(
        name: &'static str,
        kind: Kind,
        unit: &'static str,
        doc: impl Into<Cow<'static, str>>,
        get: impl Fn(&R) -> Cell + 'static,
    ) -> Column<R> {
        Column {
            name,
            kind,
            unit,
            doc: doc.into(),
            nullable: matches!(kind, Kind::Float64 | Kind::Int64),
            get: Box::new(get),
        }
    }

    /// The same column, nullable whatever its type.
    fn nullable(self) -> Column<R> {
        Column {
            nullable: true,
            ..self
        }
    }
}

impl<R> Column<R> {
    /// The value of this column in `row`.
    pub fn value(&self, row: &R) -> Cell {
        (self.get)(row)
    }
}

fn float<R: 'static>(
    name: &'static str,
    unit: &'static str,
    doc: &'static str,
    get: fn(&R) -> Cell,
) -> Column<R> {
    Column::new(name, Kind::Float64, unit, doc, get)
}

/// How a run ended, of the row `status` reads.
fn status_column<R: 'static>(status: fn(&R) -> Status) -> Column<R> {
    Column::new(
        "status",
        Kind::Dictionary,
        "-",
        Status::NAMES.join(" | "),
        move |r: &R| Cell::Name(status(r).name()),
    )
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

/// The summary column of a scenario key: named by [`Key::column_name`], its
/// meaning and unit from the key's definition, its value the resolved one
/// (null where the key does not apply: a table that is not there, an option
/// the run does not use).
fn parameter_column(key: &'static Key) -> Column<SummaryRecord> {
    let kind = match key.kind {
        ValueKind::Number { .. } | ValueKind::SecondsOrAuto => Kind::Float64,
        ValueKind::Integer { .. } => Kind::Int64,
        ValueKind::Choice(_) | ValueKind::Text => Kind::Utf8,
        ValueKind::Boolean => Kind::Boolean,
        ValueKind::Vector | ValueKind::Pairs => {
            unreachable!("{}: a list is not a summary column", key.path)
        }
    };
    let doc = format!("{}: {}", key.path, key.doc);
    Column::new(
        key.column_name(),
        kind,
        key.unit,
        doc,
        move |r: &SummaryRecord| {
            let value = r.scenario.value_of(key);
            match kind {
                Kind::Float64 => Cell::F64(value.and_then(|v| match v {
                    toml::Value::Float(x) => Some(x),
                    toml::Value::Integer(i) => Some(i as f64),
                    _ => None,
                })),
                Kind::Int64 => Cell::I64(value.and_then(|v| v.as_integer())),
                Kind::Utf8 | Kind::Dictionary => {
                    Cell::Text(value.and_then(|v| v.as_str().map(String::from)))
                }
                Kind::Boolean => Cell::Flag(value.and_then(|v| v.as_bool())),
            }
        },
    )
    .nullable()
}

/// The `method_run` columns' meaning.
const METHOD_RUN: &str = "the method that integrated the run: integrator.method, or for \"auto\" the one it ran (the message says why)";

/// The columns of `summary.parquet`.
pub fn summary_columns() -> Vec<Column<SummaryRecord>> {
    type R = SummaryRecord;
    let mut columns = vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "stable hash of the resolved parameters and the model version",
            |r: &R| Cell::Str(r.run_id.to_string()),
        ),
        Column::new("scenario", Kind::Utf8, "-", "scenario name", |r: &R| {
            Cell::Str(r.scenario.name.clone())
        }),
        status_column(|r: &R| r.summary.status),
        Column::new(
            "message",
            Kind::Utf8,
            "-",
            "how the run ended (time and node for a divergence)",
            |r: &R| Cell::Str(r.summary.message.clone()),
        ),
    ];
    // the resolved parameters: every key with a column, in key order
    columns.extend(
        crate::scenario::all_keys()
            .filter(|k| k.summary)
            .map(parameter_column),
    );
    // parameters derived from them
    columns.extend([
        float(
            "rate",
            "rad/s",
            "the largest bobbin rate of the law (bobbin.rate for a constant law)",
            |r: &R| f(r.scenario.model.bobbin.law.max_rate()),
        ),
        float(
            "pitch",
            "m",
            "bobbin.pitch: radial growth of the winding per turn (0: one radius)",
            |r: &R| f(r.scenario.model.bobbin.pitch),
        ),
        float(
            "outer_radius",
            "m",
            "radius of the outermost turn, where the unwinding starts (bobbin.radius at pitch 0)",
            |r: &R| f(r.scenario.model.winding.outer_radius),
        ),
        Column::new(
            "forces",
            Kind::Utf8,
            "-",
            "the [[forces]] kinds, comma-separated (\"\" for none)",
            |r: &R| Cell::Str(r.scenario.force_kinds()),
        ),
        Column::new(
            "constants",
            Kind::Utf8,
            "-",
            "the [constants] as name=value, comma-separated in name order (\"\" for none): a swept constant tells the runs apart here",
            |r: &R| Cell::Str(r.scenario.constants_text()),
        ),
        Column::new(
            "step_auto",
            Kind::Boolean,
            "-",
            "whether the step was picked by step = \"auto\"",
            |r: &R| Cell::Bool(r.scenario.step_choice == StepChoice::Auto),
        ),
        Column::new(
            "error_estimate",
            Kind::Boolean,
            "-",
            "run.error_estimate: whether the run was also integrated at a tighter setting to estimate its error",
            |r: &R| Cell::Bool(r.scenario.error_estimate.is_some()),
        ),
        float(
            "step_bound",
            "s",
            "largest stable RK4 step of the linearised chain",
            |r: &R| f(r.scenario.bounds.rk4_step),
        ),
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
    ]);
    columns.extend([
        // results
        Column::new(
            "method_run",
            Kind::Utf8,
            "-",
            METHOD_RUN,
            |r: &R| Cell::Str(r.summary.method_run.name().into()),
        ),
        float("t_end", "s", "time reached", |r: &R| f(r.summary.t_end)),
        Column::new(
            "steps",
            Kind::Int64,
            "-",
            "steps of integrator.step taken",
            |r: &R| int(r.summary.steps),
        ),
        Column::new(
            "integrator_steps",
            Kind::Int64,
            "-",
            "integrator steps: steps plus the splits at exact descent times and the halves of failed implicit steps",
            |r: &R| int(r.summary.integrator_steps),
        ),
        float(
            "newton_iterations_mean",
            "-",
            "sdirk2, sdirk3: mean Newton iterations per stage (null for rk4)",
            |r: &R| opt(r.summary.newton_iterations_mean),
        ),
        Column::new(
            "newton_iterations_max",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3: most Newton iterations of one stage (null for rk4)",
            |r: &R| Cell::I64(r.summary.newton_iterations_max.map(i64::from)),
        ),
        Column::new(
            "newton_refactorisations",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3: matrix factorisations beyond one per step, for slow contraction (null for rk4)",
            |r: &R| Cell::I64(r.summary.newton_refactorisations.map(|n| n as i64)),
        ),
        Column::new(
            "halvings",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3 at a fixed step: steps retried as two halves after their Newton iteration failed",
            |r: &R| int(r.summary.halvings),
        ),
        Column::new(
            "rejected_steps",
            Kind::Int64,
            "-",
            "sdirk2, sdirk3 at adaptive steps: steps rejected (local error over its share of integrator.tolerance, a hundredth, or a failed Newton iteration) and taken again shorter",
            |r: &R| int(r.summary.rejected_steps),
        ),
        Column::new(
            "descents",
            Kind::Int64,
            "-",
            "nodes that left the bobbin during the run",
            |r: &R| int(r.summary.descents as u64),
        ),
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
            "energy_drift_max",
            "1",
            "run.energy_account: largest |E - E(0) - W - jumps| over the samples, over the account's largest size, the sum of its terms' magnitudes (the energy by kind: kinetic, elastic, potential, each |E_k(0)| + |E_k - E_k(0)|; |W_drive|, |W_damping|, |W_forces|, |jumps|): the integration error (and a method's numerical dissipation); E the inertial kinetic + elastic + gravity's potential (fixed frame) + a dynamic reel's energy (null when off)",
            |r: &R| opt(r.summary.energy_drift_max),
        ),
        float(
            "drive_work",
            "J",
            "run.energy_account: work put in by the bobbin's drive through the boundary link (prescribed law: -Q*phi_dot integrated) or by a dynamic reel's torque (tau*phi_dot), all blades, to the end",
            |r: &R| opt(r.summary.drive_work),
        ),
        float(
            "damping_work",
            "J",
            "run.energy_account: work of the links' damping (-d*zeta^2 integrated, <= 0), all blades, to the end",
            |r: &R| opt(r.summary.damping_work),
        ),
        float(
            "forces_work",
            "J",
            "run.energy_account: work of the forces without a potential (drag, sunlight, expressions, uniform loads, gravity on a spinning body) at the nodes' inertial velocities, all blades, to the end",
            |r: &R| opt(r.summary.forces_work),
        ),
        float(
            "energy_event_jumps",
            "J",
            "run.energy_account: sum of the energy's jumps at descent events (the node joining, the velocity turn, the links regrouped)",
            |r: &R| opt(r.summary.energy_event_jumps),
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
        float(
            "dv_err_est_deg",
            "deg",
            "run.error_estimate: estimated RMS over the samples of the error of dv(t): the RMS difference from the run at the tighter setting (half the fixed step; a tenth of the tolerance, with sdirk3 for sdirk2) over 1 - the error ratio it is expected to bring (2^-order, 1/2 with end-of-step descents; 1/10) (null when off or when that run did not complete)",
            |r: &R| opt(r.summary.dv_err_est_deg),
        ),
        float(
            "spin_rate_final_err_est",
            "rad/s",
            "run.error_estimate: estimated error of spin_rate_final, from the same difference (null without a spacecraft)",
            |r: &R| opt(r.summary.spin_rate_final_err_est),
        ),
        float(
            "angmom_drift_err_est",
            "1",
            "run.error_estimate: estimated largest error over the samples of the relative angular-momentum drift (H - H(0) - jumps)/|H(0)|, from the same difference; to be read against angmom_drift_max (null without a spacecraft)",
            |r: &R| opt(r.summary.angmom_drift_err_est),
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
        float(
            "error_estimate_wall_s",
            "s",
            "run.error_estimate: wall time of the run at the tighter setting, beside wall_s (null when off)",
            |r: &R| opt(r.summary.error_estimate_wall_s),
        ),
    ]);
    columns
}

/// A sample of a run as written to `timeseries.parquet`: the run's id and the row.
pub struct Sampled {
    pub run_id: Arc<str>,
    /// The sample's index in the run, from 0.
    pub sample: u64,
    pub row: Row,
}

/// The columns of `timeseries.parquet`.
pub fn timeseries_columns() -> Vec<Column<Sampled>> {
    vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "the run (as in summary.parquet), for joins over a directory of runs",
            |s: &Sampled| Cell::Shared(s.run_id.clone()),
        ),
        Column::new(
            "sample",
            Kind::Int64,
            "-",
            "the sample's index in the run, from 0: the key of a sample across the per-sample tables (t is a float)",
            |s: &Sampled| int(s.sample),
        ),
        float("t", "s", "simulated time", |s: &Sampled| f(s.row.t)),
        Column::new(
            "steps",
            Kind::Int64,
            "-",
            "steps of integrator.step taken up to this sample (as the summary's steps counts them)",
            |s: &Sampled| int(s.row.step),
        ),
        float("phi", "rad", "bobbin angle phi", |s: &Sampled| f(s.row.phi)),
        float("deployed_length", "m", "r*phi", |s: &Sampled| {
            f(s.row.deployed_length)
        }),
        Column::new(
            "descended",
            Kind::Int64,
            "-",
            "number of nodes off the bobbin D (free + boundary)",
            |s: &Sampled| int(s.row.descended as u64),
        ),
        float(
            "spin_rate",
            "rad/s",
            "body spin rate Omega (null without a spacecraft)",
            |s: &Sampled| opt(s.row.spin_rate),
        ),
        float(
            "spin_rate_eq18",
            "rad/s",
            "Omega_18(r*phi) of MODEL.md (18) (null without a spacecraft)",
            |s: &Sampled| opt(s.row.spin_rate_eq18),
        ),
        float(
            "spin_angle",
            "rad",
            "body spin angle psi (null without a spacecraft)",
            |s: &Sampled| opt(s.row.spin_angle),
        ),
        float(
            "torque",
            "N*m",
            "torque of the blades on the body (15) (null without a spacecraft; between adaptive steps linear between the step ends', as boundary_tension)",
            |s: &Sampled| opt(s.row.torque),
        ),
        float(
            "dv_deg",
            "deg",
            "angle dv (19) of the chosen node at Q from +X1 (null while that node is on the bobbin)",
            |s: &Sampled| opt(s.row.dv_deg),
        ),
        float(
            "lag_deg",
            "deg",
            "signed in-plane lag atan2(-y, x) of the chosen node (null while it is on the bobbin)",
            |s: &Sampled| opt(s.row.lag_deg),
        ),
        float(
            "angmom",
            "kg*m^2/s",
            "angular momentum H about the spin axis, inertial (null without a spacecraft)",
            |s: &Sampled| opt(s.row.angmom),
        ),
        float(
            "angmom_drift",
            "1",
            "(H - H(0) - sum of event jumps so far) / |H(0)| (null without a spacecraft)",
            |s: &Sampled| opt(s.row.angmom_drift),
        ),
        float(
            "energy",
            "J",
            "run.energy_account: the energy E (inertial kinetic + elastic + gravity's potential in a fixed frame + a dynamic reel's), all blades (null when off)",
            |s: &Sampled| opt(s.row.energy),
        ),
        float(
            "energy_drift",
            "J",
            "run.energy_account: E - E(0) - W - sum of event jumps so far, the integration error (null when off)",
            |s: &Sampled| opt(s.row.energy_drift),
        ),
        float(
            "tip_x",
            "m",
            "x of node 1 (the tip) in the bobbin frame",
            |s: &Sampled| f(s.row.tip[0]),
        ),
        float("tip_y", "m", "y of node 1", |s: &Sampled| f(s.row.tip[1])),
        float("tip_z", "m", "z of node 1", |s: &Sampled| f(s.row.tip[2])),
        float(
            "boundary_tension",
            "N",
            "axial force of the boundary node's link, positive in tension (at samples between adaptive steps: linear in time between the step ends' tensions; a stiff link's stretch is below the interpolant's error)",
            |s: &Sampled| f(s.row.boundary_tension),
        ),
        float(
            "max_offline",
            "m",
            "largest distance of a descended node from the line y = 0, z = r",
            |s: &Sampled| f(s.row.max_offline),
        ),
    ]
}

/// The Arrow schema of a table: each field with its unit and meaning in its
/// metadata (`unit`, `description`: the schemas/*.md tables, from the same
/// declaration).
fn schema_of<R>(columns: &[Column<R>]) -> Arc<Schema> {
    Arc::new(Schema::new(
        columns
            .iter()
            .map(|c| {
                Field::new(c.name, c.kind.data_type(), c.nullable).with_metadata(HashMap::from([
                    ("unit".to_string(), c.unit.to_string()),
                    ("description".to_string(), c.doc.to_string()),
                ]))
            })
            .collect::<Vec<_>>(),
    ))
}

fn array_of<R>(column: &Column<R>, rows: &[R]) -> ArrayRef {
    let cells = rows.iter().map(|r| column.value(r));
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
        Kind::Utf8 | Kind::Dictionary => {
            let mut plain = StringBuilder::new();
            let mut dictionary = StringDictionaryBuilder::<Int32Type>::new();
            for cell in cells {
                let text = match &cell {
                    Cell::Str(v) => Some(v.as_str()),
                    Cell::Name(v) => Some(*v),
                    Cell::Shared(v) => Some(&**v),
                    Cell::Text(v) => v.as_deref(),
                    _ => mismatch(cell),
                };
                match column.kind {
                    Kind::Dictionary => dictionary.append_option(text),
                    _ => plain.append_option(text),
                }
            }
            match column.kind {
                Kind::Dictionary => Arc::new(dictionary.finish()),
                _ => Arc::new(plain.finish()),
            }
        }
        Kind::Boolean => Arc::new(
            cells
                .map(|c| match c {
                    Cell::Bool(v) => Some(v),
                    Cell::Flag(v) => v,
                    other => mismatch(other),
                })
                .collect::<BooleanArray>(),
        ),
    }
}

/// The columns of `tradeoff.parquet`: one row per rung of the ladder.
pub fn tradeoff_columns() -> Vec<Column<Rung>> {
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
    let mut kv = version_metadata();
    kv.extend(metadata.into_iter().map(|(k, v)| KeyValue::new(k, v)));
    let props = properties().set_key_value_metadata(Some(kv)).build();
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

/// The tool's and the model's versions, in every table's metadata.
fn version_metadata() -> Vec<KeyValue> {
    vec![
        KeyValue::new(
            "unspool.version".into(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        KeyValue::new("unspool.model_version".into(), MODEL_VERSION.to_string()),
    ]
}

/// The metadata of a run's per-sample table: the run, how it ended, and its
/// resolved scenario (which reproduces it).
fn run_metadata(run_id: &str, end: &RunEnd, resolved: &str) -> Vec<(String, String)> {
    vec![
        ("unspool.run_id".into(), run_id.to_string()),
        ("unspool.status".into(), end.status.name().to_string()),
        ("unspool.scenario".into(), resolved.to_string()),
    ]
}

/// The writer settings of every table: zstd level 3.
fn properties() -> parquet::file::properties::WriterPropertiesBuilder {
    WriterProperties::builder().set_compression(Compression::ZSTD(
        ZstdLevel::try_new(3).expect("3 is a valid zstd level"),
    ))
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
    run_id: Arc<str>,
    resolved: String,
    rows: Vec<Sampled>,
    written: bool,
}

impl TimeseriesWriter {
    /// The writer of `scenario`'s run `run_id` into `path`.
    pub fn new(path: &Path, scenario: &Scenario, run_id: &str) -> TimeseriesWriter {
        TimeseriesWriter {
            path: path.to_path_buf(),
            run_id: run_id.into(),
            resolved: scenario.resolved_toml(),
            rows: Vec::new(),
            written: false,
        }
    }
}

impl Observer for TimeseriesWriter {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.rows.push(Sampled {
            run_id: self.run_id.clone(),
            sample: self.rows.len() as u64,
            row: Row::of(s),
        });
        Ok(())
    }

    fn finish(&mut self, end: &RunEnd) -> Result<(), ObserverError> {
        if std::mem::replace(&mut self.written, true) {
            return Ok(());
        }
        write_table(
            &self.path,
            &timeseries_columns(),
            &self.rows,
            run_metadata(&self.run_id, end, &self.resolved),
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

/// A node at a sample, as written to `nodes.parquet`.
pub struct NodeRow {
    pub run_id: Arc<str>,
    /// The sample's index in the run, from 0 (as in `timeseries.parquet`).
    pub sample: u64,
    /// Time [s].
    pub t: f64,
    /// The node, 1 (the tip) to n.
    pub node: u64,
    pub group: i32,
    /// Position [m] and velocity [m/s] in the bobbin frame.
    pub pos: [f64; 3],
    pub vel: [f64; 3],
    /// The tension of the node's link towards the bobbin [N] (`None` on the bobbin).
    pub tension: Option<f64>,
}

/// The names of the node groups in `nodes.parquet`, of `proto::NODE_GROUP` in its order.
const GROUP_NAMES: [&str; 3] = ["bobbin", "boundary", "free"];

/// The columns of `nodes.parquet`.
pub fn nodes_columns() -> Vec<Column<NodeRow>> {
    type R = NodeRow;
    let groups = GROUP_NAMES
        .iter()
        .zip(super::proto::NODE_GROUP)
        .map(|(name, (_, value, _))| format!("{name} ({value} in /thread/nodes)"))
        .collect::<Vec<_>>()
        .join(", ");
    vec![
        Column::new(
            "run_id",
            Kind::Utf8,
            "-",
            "the run (as in summary.parquet)",
            |r: &R| Cell::Shared(r.run_id.clone()),
        ),
        Column::new(
            "sample",
            Kind::Int64,
            "-",
            "the sample's index in the run, from 0 (as in timeseries.parquet)",
            |r: &R| int(r.sample),
        ),
        float("t", "s", "simulated time", |r: &R| f(r.t)),
        Column::new(
            "node",
            Kind::Int64,
            "-",
            "the node, 1 (the tip) to n, as metrics.node counts them",
            |r: &R| int(r.node),
        ),
        Column::new(
            "group",
            Kind::Dictionary,
            "-",
            format!("the node's group of MODEL.md section 4: {groups}"),
            |r: &R| {
                let index = super::proto::NODE_GROUP
                    .iter()
                    .position(|(_, v, _)| *v == r.group);
                Cell::Name(index.map_or("", |i| GROUP_NAMES[i]))
            },
        ),
        float("x", "m", "position x in the bobbin frame", |r: &R| {
            f(r.pos[0])
        }),
        float("y", "m", "position y", |r: &R| f(r.pos[1])),
        float("z", "m", "position z", |r: &R| f(r.pos[2])),
        float(
            "vx",
            "m/s",
            "velocity x relative to the bobbin frame",
            |r: &R| f(r.vel[0]),
        ),
        float("vy", "m/s", "velocity y", |r: &R| f(r.vel[1])),
        float("vz", "m/s", "velocity z", |r: &R| f(r.vel[2])),
        float(
            "tension",
            "N",
            "axial force of the node's link towards the bobbin, positive in tension: to the next node for a free node, to Q for the boundary node (null on the bobbin, and for the root once every node is off; between adaptive steps linear between the step ends', as boundary_tension)",
            |r: &R| opt(r.tension),
        ),
    ]
}

/// Rows of `nodes.parquet` gathered before they are written as one batch:
/// what a run holds in memory of it whatever its length.
const NODE_BATCH_ROWS: usize = 1 << 16;

/// The sink of `runs/<run_id>/nodes.parquet`: a row per node per sample,
/// written in batches as the run goes (a run of n = 400 nodes and 14 000
/// samples has 5.6 million rows) and committed at the finish with how the
/// run ended in its metadata. The float columns are byte-stream-split
/// encoded, which zstd compresses better than plain f64.
pub struct NodesWriter {
    path: std::path::PathBuf,
    run_id: Arc<str>,
    resolved: String,
    columns: Vec<Column<NodeRow>>,
    rows: Vec<NodeRow>,
    samples: u64,
    open: Option<(
        ArrowWriter<std::io::BufWriter<std::fs::File>>,
        super::PendingRename,
    )>,
}

impl NodesWriter {
    /// The writer of `scenario`'s run `run_id` into `path`.
    pub fn new(path: &Path, scenario: &Scenario, run_id: &str) -> NodesWriter {
        NodesWriter {
            path: path.to_path_buf(),
            run_id: run_id.into(),
            resolved: scenario.resolved_toml(),
            columns: nodes_columns(),
            rows: Vec::with_capacity(NODE_BATCH_ROWS + scenario.model.nodes()),
            samples: 0,
            open: None,
        }
    }

    fn parquet_error(&self) -> impl Fn(parquet::errors::ParquetError) -> OutputError + '_ {
        |source| OutputError::Parquet {
            path: self.path.clone(),
            source,
        }
    }

    /// Writes the gathered rows as one batch.
    fn flush(&mut self) -> Result<(), OutputError> {
        if self.rows.is_empty() {
            return Ok(());
        }
        let schema = schema_of(&self.columns);
        let arrays: Vec<ArrayRef> = self
            .columns
            .iter()
            .map(|c| array_of(c, &self.rows))
            .collect();
        let batch = RecordBatch::try_new(schema, arrays).map_err(|source| OutputError::Arrow {
            path: self.path.clone(),
            source,
        })?;
        self.rows.clear();
        let path = &self.path;
        let Some((writer, _)) = self.open.as_mut() else {
            unreachable!("the file is opened at the start")
        };
        writer.write(&batch).map_err(|source| OutputError::Parquet {
            path: path.clone(),
            source,
        })
    }
}

impl Observer for NodesWriter {
    fn start(&mut self) -> Result<(), ObserverError> {
        let (file, pending) = AtomicFile::create(&self.path)?.into_parts();
        let mut props = properties();
        for c in self.columns.iter().filter(|c| c.kind == Kind::Float64) {
            props = props
                .set_column_dictionary_enabled(c.name.into(), false)
                .set_column_encoding(c.name.into(), parquet::basic::Encoding::BYTE_STREAM_SPLIT);
        }
        let writer = ArrowWriter::try_new(file, schema_of(&self.columns), Some(props.build()))
            .map_err(self.parquet_error())?;
        self.open = Some((writer, pending));
        Ok(())
    }

    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let n = s.state.nodes();
        let boundary = super::boundary_node(n, s.descended);
        for i in 0..n {
            let (p, v) = (s.state.pos.get(i), s.state.vel.get(i));
            self.rows.push(NodeRow {
                run_id: self.run_id.clone(),
                sample: self.samples,
                t: s.t,
                node: i as u64 + 1,
                group: super::node_group(i, boundary),
                pos: [p.x, p.y, p.z],
                vel: [v.x, v.y, v.z],
                tension: match i {
                    i if i < s.link_tensions.len() => Some(s.link_tensions[i]),
                    i if i == boundary => Some(s.diagnostics.boundary_tension),
                    _ => None,
                },
            });
        }
        self.samples += 1;
        if self.rows.len() >= NODE_BATCH_ROWS {
            self.flush()?;
        }
        Ok(())
    }

    fn finish(&mut self, end: &RunEnd) -> Result<(), ObserverError> {
        if self.open.is_none() {
            return Ok(());
        }
        self.flush()?;
        let (mut writer, pending) = self.open.take().expect("checked above");
        let run = run_metadata(&self.run_id, end, &self.resolved);
        for kv in version_metadata()
            .into_iter()
            .chain(run.into_iter().map(|(k, v)| KeyValue::new(k, v)))
        {
            writer.append_key_value_metadata(kv);
        }
        let file = writer.into_inner().map_err(self.parquet_error())?;
        pending.commit(file)?;
        Ok(())
    }
}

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

    #[test]
    fn node_groups_are_named_as_the_protobuf_enum_names_them() {
        let names: Vec<String> = crate::output::proto::NODE_GROUP
            .iter()
            .map(|(name, _, _)| name.to_lowercase())
            .collect();
        assert_eq!(names, GROUP_NAMES);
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

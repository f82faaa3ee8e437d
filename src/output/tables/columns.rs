//! The column machinery of every table: a [`Column`] of a table of `R`s is
//! its name, [`Kind`], unit and meaning, and how a row's [`Cell`] is read;
//! the Parquet files, the schema documents and the tables printed on
//! standard output all read the same declaration.

use std::borrow::Cow;
use std::sync::Arc;

use arrow::datatypes::DataType;

use crate::names::Named;
use crate::run::Status;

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
    pub(super) fn data_type(self) -> DataType {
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
    pub(super) fn nullable(self) -> Column<R> {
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

pub(crate) fn float<R: 'static>(
    name: &'static str,
    unit: &'static str,
    doc: &'static str,
    get: fn(&R) -> Cell,
) -> Column<R> {
    Column::new(name, Kind::Float64, unit, doc, get)
}

/// How a run ended, of the row `status` reads.
pub(crate) fn status_column<R: 'static>(status: fn(&R) -> Status) -> Column<R> {
    Column::new(
        "status",
        Kind::Dictionary,
        "-",
        Status::NAMES.join(" | "),
        move |r: &R| Cell::Name(status(r).name()),
    )
}

pub(crate) fn f(x: f64) -> Cell {
    Cell::F64(Some(x))
}

pub(crate) fn opt(x: Option<f64>) -> Cell {
    Cell::F64(x)
}

pub(crate) fn int(x: u64) -> Cell {
    Cell::I64(Some(x as i64))
}

/// The column of `columns` named `name`, if there is one.
pub fn column_named<'a, R>(columns: &'a [Column<R>], name: &str) -> Option<&'a Column<R>> {
    columns.iter().find(|c| c.name == name)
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

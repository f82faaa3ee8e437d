//! The scenario keys: the public interface users write, sweep and `--set`.
//! Each key is defined once, beside its field, by [`scenario_table!`]: its
//! path, the values it takes (type, range or choices), unit, default, doc
//! and whether it may be swept. The raw form's serde fields, the validators'
//! defaults, ranges and messages, `unspool keys`, `schemas/scenario.md`, the
//! JSON Schema and the summary's parameter columns all read that definition.

use crate::names::Named;

/// What values a key takes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValueKind {
    /// A finite number; `min` (with `exclusive`) and `max` bound it.
    Number {
        min: Option<f64>,
        exclusive: bool,
        max: Option<f64>,
    },
    /// A whole number in `min..=max`.
    Integer {
        min: i64,
        max: i64,
    },
    /// One of these names.
    Choice(&'static [&'static str]),
    /// One of these names, or `true` or `false` (which name two of them).
    ChoiceOrBoolean(&'static [&'static str]),
    /// Seconds (> 0) or the string `"auto"`.
    SecondsOrAuto,
    Boolean,
    Text,
    /// Three finite numbers.
    Vector,
    /// A list of `[t, rate]` pairs.
    Pairs,
}

/// Any finite number.
pub const ANY: ValueKind = ValueKind::Number {
    min: None,
    exclusive: false,
    max: None,
};
/// A number > 0.
pub const POSITIVE: ValueKind = ValueKind::Number {
    min: Some(0.0),
    exclusive: true,
    max: None,
};
/// A number >= 0.
pub const NON_NEGATIVE: ValueKind = ValueKind::Number {
    min: Some(0.0),
    exclusive: false,
    max: None,
};
/// A number from 0 to 1.
pub const FRACTION: ValueKind = ValueKind::Number {
    min: Some(0.0),
    exclusive: false,
    max: Some(1.0),
};

/// The choices of a [`Named`] enum.
pub const fn choice<T: Named>() -> ValueKind {
    ValueKind::Choice(T::NAMES)
}

/// A key's default.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Default {
    /// No default: the key must be given.
    Required,
    /// Must be given where the text says (e.g. "for ramp", "in [spacecraft]"); not used otherwise.
    RequiredWhen(&'static str),
    Number(f64),
    Integer(i64),
    Bool(bool),
    /// A choice, by its name.
    Name(&'static str),
    Text(&'static str),
    /// Computed by the validator from other keys; the text says how.
    Derived(&'static str),
}

/// One scenario key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Dotted key path, e.g. `thread.stiffness`.
    pub path: &'static str,
    /// The values it takes.
    pub kind: ValueKind,
    /// Unit, or `-` for none.
    pub unit: &'static str,
    pub default: Default,
    /// What it is.
    pub doc: &'static str,
    /// Whether it is a model or run parameter that may be swept.
    pub sweepable: bool,
    /// Whether `summary.parquet` has a column of its resolved value.
    pub summary: bool,
    /// The name of that column where the last part of the path would mean
    /// another column of another table (see [`Key::column_name`]).
    pub column: Option<&'static str>,
}

impl Key {
    /// A sweepable key with a summary column; the path is set by [`scenario_table!`].
    pub const fn new(
        kind: ValueKind,
        unit: &'static str,
        default: Default,
        doc: &'static str,
    ) -> Key {
        Key {
            path: "",
            kind,
            unit,
            default,
            doc,
            sweepable: true,
            summary: true,
            column: None,
        }
    }

    /// The same key, its summary column named `name`.
    pub const fn column(self, name: &'static str) -> Key {
        Key {
            column: Some(name),
            ..self
        }
    }

    /// The same key, not sweepable (and so without a summary column).
    pub const fn fixed(self) -> Key {
        Key {
            sweepable: false,
            summary: false,
            ..self
        }
    }

    /// The same key, sweepable but without a summary column of its own.
    pub const fn no_column(self) -> Key {
        Key {
            summary: false,
            ..self
        }
    }

    /// The last part of the path.
    pub fn leaf(&self) -> &'static str {
        self.path.rsplit('.').next().unwrap_or(self.path)
    }

    /// The name of its summary column: the last part of the path unless
    /// given ([`Key::column`]).
    pub fn column_name(&self) -> &'static str {
        self.column.unwrap_or_else(|| self.leaf())
    }

    /// The table the key is in (`""` at the top level).
    pub fn table(&self) -> &'static str {
        self.path.rsplit_once('.').map_or("", |(table, _)| table)
    }

    /// The default as the documentation writes it.
    pub fn default_text(&self) -> String {
        match self.default {
            Default::Required if OPTIONAL_TABLES.contains(&self.table()) => {
                format!("required in [{}]", self.table())
            }
            Default::Required => "required".into(),
            Default::RequiredWhen(when) => format!("required {when}"),
            Default::Number(v) => number_text(v),
            Default::Integer(v) => v.to_string(),
            Default::Bool(v) => v.to_string(),
            Default::Name(v) => format!("\"{v}\""),
            Default::Text(v) => format!("\"{v}\""),
            Default::Derived(how) => how.into(),
        }
    }
}

/// A number as the documentation writes it: plain in `[1e-3, 1e6)`, else
/// in scientific notation.
pub fn number_text(v: f64) -> String {
    if v == 0.0 || (1e-3..1e6).contains(&v.abs()) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Defines a table of a scenario file: its raw serde struct (every field an
/// `Option` of the TOML type, unknown fields refused) and, for every field,
/// its [`Key`] as an associated constant of the same name and in `KEYS`, in
/// file order. `$table` is the table's path (`"thread"`, `"forces[]"`).
macro_rules! scenario_table {
    (
        $(#[$meta:meta])*
        $raw:ident = $table:literal {
            $($field:ident: $ty:ty => $key:expr;)+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
        #[serde(deny_unknown_fields, expecting = "a table")]
        pub struct $raw {
            $(pub $field: Option<$ty>,)+
        }

        #[allow(non_upper_case_globals)]
        impl $raw {
            $(
                #[doc = concat!("The key `", $table, ".", stringify!($field), "`.")]
                pub const $field: $crate::scenario::keys::Key = $crate::scenario::keys::Key {
                    path: concat!($table, ".", stringify!($field)),
                    ..$key
                };
            )+
            /// The keys of this table, in file order.
            pub const KEYS: &'static [$crate::scenario::keys::Key] = &[$($raw::$field),+];
        }
    };
}
pub(crate) use scenario_table;

/// The tables that may be left out as a whole (their required keys are
/// required only when the table is there); the other tables with a
/// required key are required.
pub const OPTIONAL_TABLES: &[&str] = &["spacecraft"];

/// The documented path of every `[constants]` entry.
pub const CONSTANT_PATH: &str = "constants.<name>";

/// The names a scenario file may have at its top level (`name`, then each
/// table once, in the format's order; `[sweep]` aside, which is taken out
/// before the scenario is read).
pub fn top_level_names() -> Vec<&'static str> {
    let mut names: Vec<&'static str> = Vec::new();
    for key in super::all_keys() {
        let first = key
            .path
            .split('.')
            .next()
            .unwrap_or(key.path)
            .trim_end_matches("[]");
        if !names.contains(&first) {
            names.push(first);
        }
    }
    names
}

/// The key with this dotted path (`constants.NAME` for any name).
pub fn find(path: &str) -> Option<&'static Key> {
    if let Some(name) = path.strip_prefix("constants.")
        && !name.is_empty()
        && !name.contains('.')
    {
        return super::all_keys().find(|k| k.path == CONSTANT_PATH);
    }
    super::all_keys().find(|k| k.path == path)
}

fn value_schema(k: &Key) -> serde_json::Value {
    use serde_json::json;
    let default = k.default_text();
    let description = if k.unit == "-" {
        format!("{} (default: {default})", k.doc)
    } else {
        format!("{} [{}] (default: {default})", k.doc, k.unit)
    };
    let mut schema = match k.kind {
        ValueKind::Number {
            min,
            exclusive,
            max,
        } => {
            let mut s = json!({ "type": "number" });
            if let Some(m) = min {
                s[if exclusive {
                    "exclusiveMinimum"
                } else {
                    "minimum"
                }] = json!(m);
            }
            if let Some(m) = max {
                s["maximum"] = json!(m);
            }
            s
        }
        ValueKind::Integer { min, max } => {
            json!({ "type": "integer", "minimum": min, "maximum": max })
        }
        ValueKind::Choice(values) => json!({ "type": "string", "enum": values }),
        ValueKind::ChoiceOrBoolean(values) => json!({ "oneOf": [
            { "type": "string", "enum": values },
            { "type": "boolean" }
        ] }),
        ValueKind::SecondsOrAuto => json!({ "oneOf": [
            { "type": "number", "exclusiveMinimum": 0.0 },
            { "const": "auto" }
        ] }),
        ValueKind::Boolean => json!({ "type": "boolean" }),
        ValueKind::Text => json!({ "type": "string" }),
        ValueKind::Vector => {
            json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 })
        }
        ValueKind::Pairs => json!({ "type": "array", "minItems": 1, "items": {
            "type": "array", "items": { "type": "number" }, "minItems": 2, "maxItems": 2
        } }),
    };
    schema["description"] = json!(description);
    schema
}

/// The JSON Schema (draft 2020-12) of a scenario file, as TOML parses into
/// JSON; `unspool schema` prints it and `schemas/scenario.schema.json` holds it.
pub fn json_schema() -> String {
    use serde_json::{Map, Value, json};
    let mut top = Map::new();
    let mut tables: Vec<(&str, Map<String, Value>, Vec<&str>)> = Vec::new();
    for k in super::all_keys() {
        match k.path.split_once('.') {
            None => {
                top.insert(k.path.to_string(), value_schema(k));
            }
            Some((table, leaf)) => {
                if !tables.iter().any(|(t, _, _)| *t == table) {
                    tables.push((table, Map::new(), Vec::new()));
                }
                let entry = tables
                    .iter_mut()
                    .find(|(t, _, _)| *t == table)
                    .expect("just added");
                entry.1.insert(leaf.to_string(), value_schema(k));
                if k.default == Default::Required {
                    entry.2.push(leaf);
                }
            }
        }
    }
    let mut required_tables = Vec::new();
    for (table, properties, required) in tables {
        if let Some(array) = table.strip_suffix("[]") {
            // [[forces]]: an array of tables
            top.insert(
                array.to_string(),
                json!({ "type": "array", "items": {
                    "type": "object", "additionalProperties": false, "properties": properties, "required": required
                } }),
            );
            continue;
        }
        if table == "constants" {
            // any name: a number
            let any = properties.values().next().cloned().unwrap_or(json!({}));
            top.insert(
                table.to_string(),
                json!({ "type": "object", "additionalProperties": any }),
            );
            continue;
        }
        if !required.is_empty() && !OPTIONAL_TABLES.contains(&table) {
            required_tables.push(table);
        }
        top.insert(
            table.to_string(),
            json!({ "type": "object", "additionalProperties": false, "properties": properties, "required": required }),
        );
    }
    let sweepable: Vec<&str> = super::all_keys()
        .filter(|k| k.sweepable && k.path != CONSTANT_PATH)
        .map(|k| k.path)
        .collect();
    // a constant is swept by its own name
    let constant = json!({ "type": "string", "pattern": r"^constants\.[^.]+$" });
    let names = json!({ "anyOf": [{ "enum": sweepable.iter().copied().chain(["zip"]).collect::<Vec<_>>() }, constant] });
    let zipped = json!({ "anyOf": [{ "enum": sweepable }, constant] });
    let list = json!({ "type": "array", "minItems": 1 });
    top.insert(
        "sweep".into(),
        json!({
            "description": "the grid: each key (a dotted parameter path) maps to a list of values; the runs are the cartesian product",
            "type": "object",
            "propertyNames": names,
            "properties": { "zip": {
                "description": "groups of keys whose lists (of one length) vary together",
                "type": "array",
                "items": { "type": "object", "propertyNames": zipped, "additionalProperties": list }
            } },
            "additionalProperties": list
        }),
    );
    let schema = json!({
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": "unspool scenario",
        "description": "A scenario file of unspool (TOML), as JSON. Units are in each key's description.",
        "type": "object",
        "additionalProperties": false,
        "required": required_tables,
        "properties": top
    });
    serde_json::to_string_pretty(&schema).expect("a JSON value serialises") + "\n"
}

/// What values a key takes, in words.
fn values_text(kind: &ValueKind) -> String {
    match *kind {
        ValueKind::Number {
            min,
            exclusive,
            max,
        } => match (min, max) {
            (Some(lo), Some(hi)) => format!("{} to {}", number_text(lo), number_text(hi)),
            (Some(lo), None) if exclusive => format!("> {}", number_text(lo)),
            (Some(lo), None) => format!(">= {}", number_text(lo)),
            (None, Some(hi)) => format!("<= {}", number_text(hi)),
            (None, None) => "number".into(),
        },
        ValueKind::Integer { min, max } => format!("integer {min} to {max}"),
        ValueKind::Choice(names) => names
            .iter()
            .map(|n| format!("\"{n}\""))
            .collect::<Vec<_>>()
            .join(", "),
        ValueKind::ChoiceOrBoolean(names) => {
            let names = names.iter().map(|n| format!("\"{n}\""));
            names
                .chain(["true".into(), "false".into()])
                .collect::<Vec<_>>()
                .join(", ")
        }
        ValueKind::SecondsOrAuto => "> 0 or \"auto\"".into(),
        ValueKind::Boolean => "true, false".into(),
        ValueKind::Text => "text".into(),
        ValueKind::Vector => "[x, y, z]".into(),
        ValueKind::Pairs => "[[t, rate], ...]".into(),
    }
}

/// The keys as a Markdown table.
pub fn markdown() -> String {
    let mut out =
        String::from("| key | values | unit | default | meaning |\n|---|---|---|---|---|\n");
    for k in super::all_keys() {
        let swept = if k.sweepable { "" } else { " (not sweepable)" };
        out.push_str(&format!(
            "| `{}` | {} | {} | {} | {}{swept} |\n",
            k.path,
            values_text(&k.kind),
            k.unit,
            k.default_text(),
            k.doc
        ));
    }
    out
}

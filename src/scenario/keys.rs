//! The scenario keys: the public interface users sweep over and `--set`.
//! One table documents each key's unit, default and meaning; `check`, the
//! sweep validation and the documentation read it.

/// What values a key takes (the validator's rules, for the JSON Schema).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ValueKind {
    /// A finite number; `min` with `exclusive` bounds it below.
    Number {
        min: Option<f64>,
        exclusive: bool,
    },
    /// A whole number in `min..=max`.
    Integer {
        min: i64,
        max: i64,
    },
    /// One of these strings.
    Choice(&'static [&'static str]),
    /// Seconds (> 0) or the string `"auto"`.
    SecondsOrAuto,
    Boolean,
    Text,
    /// Three finite numbers.
    Vector,
    /// A list of `[t, rate]` pairs.
    Pairs,
}

use ValueKind::{Boolean, Choice, Integer, Number, Pairs, SecondsOrAuto, Text, Vector};

/// Any finite number.
const ANY: ValueKind = Number {
    min: None,
    exclusive: false,
};
/// A number > 0.
const POSITIVE: ValueKind = Number {
    min: Some(0.0),
    exclusive: true,
};
/// A number >= 0.
const NON_NEGATIVE: ValueKind = Number {
    min: Some(0.0),
    exclusive: false,
};

/// One scenario key.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Key {
    /// Dotted key path, e.g. `thread.stiffness`.
    pub path: &'static str,
    /// Unit, or `-` for none.
    pub unit: &'static str,
    /// Default, or `required`.
    pub default: &'static str,
    /// What it is.
    pub doc: &'static str,
    /// The values it takes.
    pub kind: ValueKind,
    /// Whether it is a model or run parameter that may be swept.
    pub sweepable: bool,
}

const fn key(
    path: &'static str,
    kind: ValueKind,
    unit: &'static str,
    default: &'static str,
    doc: &'static str,
) -> Key {
    Key {
        path,
        unit,
        default,
        doc,
        kind,
        sweepable: true,
    }
}

/// Every key of a scenario file, in the order they are documented.
pub const KEYS: &[Key] = &[
    Key {
        sweepable: false,
        ..key(
            "name",
            Text,
            "-",
            "file stem",
            "scenario name; default output directory out/<name>",
        )
    },
    Key {
        sweepable: false,
        ..key("description", Text, "-", "\"\"", "free text")
    },
    key(
        "thread.length",
        POSITIVE,
        "m",
        "required",
        "thread length L",
    ),
    key(
        "thread.linear_density",
        POSITIVE,
        "kg/m",
        "required",
        "linear density rho_L",
    ),
    key(
        "thread.tip_mass",
        NON_NEGATIVE,
        "kg",
        "0",
        "tip mass m_k carried by node 1",
    ),
    key(
        "thread.nodes",
        Integer {
            min: 2,
            max: 1_000_000,
        },
        "-",
        "required",
        "number of nodes n (>= 2); l0 = L/(n-1)",
    ),
    key(
        "thread.stiffness",
        POSITIVE,
        "N/m",
        "required",
        "link stiffness c",
    ),
    key(
        "thread.damping",
        NON_NEGATIVE,
        "N*s/m",
        "0",
        "link damping d",
    ),
    key(
        "thread.links",
        Choice(&["linear", "tension_only"]),
        "-",
        "\"linear\"",
        "linear: links carry tension and compression (the paper's); tension_only: a link whose tension would be negative carries nothing (a slack thread)",
    ),
    key(
        "thread.boundary",
        Choice(&["tangent", "chord"]),
        "-",
        "\"tangent\"",
        "boundary-node link: \"tangent\" (to Q, growing rest length) or \"chord\" (to the next node on the bobbin)",
    ),
    key(
        "thread.velocity_turn",
        Choice(&["follow", "none"]),
        "-",
        "\"follow\"",
        "velocity turn at descent: \"follow\" (12) or \"none\"",
    ),
    key(
        "thread.epsilon",
        POSITIVE,
        "m",
        "1e-9*l0",
        "below this distance from Q the boundary link points along -X (11)",
    ),
    key(
        "bobbin.radius",
        POSITIVE,
        "m",
        "required",
        "winding radius r",
    ),
    key(
        "bobbin.law",
        Choice(&["constant", "ramp", "profile", "expression"]),
        "-",
        "\"constant\"",
        "the bobbin law phi(t): constant (phi = rate*t), ramp (rate rising linearly over ramp_time, then constant), profile (rate interpolated in a table, phi its exact integral), expression (phi given, phi' and phi'' by exmex's symbolic derivative); it must be non-decreasing",
    ),
    key(
        "bobbin.rate",
        NON_NEGATIVE,
        "rad/s",
        "for constant and ramp: required",
        "constant: the rate; ramp: the top rate",
    ),
    key(
        "bobbin.ramp_time",
        POSITIVE,
        "s",
        "for ramp: required",
        "ramp: time for the rate to rise from 0 to bobbin.rate",
    ),
    Key {
        sweepable: false,
        ..key(
            "bobbin.profile",
            Pairs,
            "s, rad/s",
            "for profile: required",
            "profile: [[t, rate], ...] from t = 0, times increasing, rates >= 0; the last rate holds after the last time",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "bobbin.phi",
            Text,
            "rad",
            "for expression: required",
            "expression: phi(t) in t and the [constants], phi(0) = 0, checked non-decreasing over the run",
        )
    },
    key(
        "spacecraft.inertia",
        POSITIVE,
        "kg*m^2",
        "required in [spacecraft]",
        "body moment of inertia J_KA about the spin axis",
    ),
    key(
        "spacecraft.spin_rate",
        ANY,
        "rad/s",
        "required in [spacecraft]",
        "initial spin rate Omega0",
    ),
    key(
        "spacecraft.hub_offset",
        NON_NEGATIVE,
        "m",
        "required in [spacecraft]",
        "spin axis to bobbin axis L0",
    ),
    key(
        "spacecraft.blades",
        Integer { min: 1, max: 64 },
        "-",
        "2",
        "number of blades deploying symmetrically",
    ),
    key(
        "spacecraft.centrifugal",
        Boolean,
        "-",
        "true",
        "the centrifugal term of (14) on the descended nodes (off only to study its share)",
    ),
    key(
        "spacecraft.coriolis",
        Boolean,
        "-",
        "true",
        "the Coriolis term of (14)",
    ),
    key(
        "spacecraft.euler",
        Boolean,
        "-",
        "true",
        "the Euler term of (14)",
    ),
    key(
        "integrator.method",
        Choice(&["rk4", "sdirk2"]),
        "-",
        "\"rk4\"",
        "rk4: the paper's classic RK4, stable only under a step bound that shrinks with sqrt(c); sdirk2: two-stage L-stable SDIRK (order 2), Newton on the block-tridiagonal chain, no stability bound",
    ),
    key(
        "integrator.step",
        SecondsOrAuto,
        "s",
        "\"auto\"",
        "fixed step, or \"auto\": rk4, 0.8 x its stability bound; sdirk2, the smaller of 0.05 rad of bobbin or body turn and 1 % of l0 paid out per step; either fitted to the sample interval",
    ),
    key(
        "integrator.allow_unstable",
        Boolean,
        "-",
        "false",
        "run a step above the RK4 stability bound instead of refusing it",
    ),
    key(
        "integrator.descent_events",
        Choice(&["end_of_step", "exact"]),
        "-",
        "rk4: \"end_of_step\"; sdirk2: \"exact\"",
        "end_of_step: the groups are decided at the end of each step (the reference); exact: a step is split at each node's descent time",
    ),
    key(
        "integrator.bobbin_nodes",
        Choice(&["integrated", "law"]),
        "-",
        "rk4: \"integrated\"; sdirk2: \"law\"",
        "integrated: the on-bobbin accelerations (2) are integrated like any others (MODEL.md); law: also reset to the law's position and velocity after each step (a 2nd-order method's phase lag on the circle otherwise kicks each node as it leaves)",
    ),
    key(
        "integrator.newton_tolerance",
        POSITIVE,
        "1",
        "1e-14",
        "sdirk2: a stage has converged when Newton's last update moved no node by more than this x L",
    ),
    key(
        "integrator.newton_max_iterations",
        Integer { min: 1, max: 100 },
        "-",
        "20",
        "sdirk2: Newton iterations per stage before the step is retried as two halves (10 times at most; then the run ends as diverged)",
    ),
    key(
        "run.end_time",
        POSITIVE,
        "s",
        "full deployment",
        "end time; the run also ends at full deployment",
    ),
    key(
        "run.max_node_steps",
        POSITIVE,
        "-",
        "1e13",
        "a run planned for more steps x nodes is refused (1e13 is about 6 CPU-days at 50 ns per node-step)",
    ),
    key(
        "run.release",
        Boolean,
        "-",
        "false",
        "the root node leaves at full deployment and the thread flies free (needs run.end_time)",
    ),
    key(
        "output.sample_interval",
        POSITIVE,
        "s",
        "0.01",
        "simulated time between samples",
    ),
    key(
        "output.mcap",
        Boolean,
        "-",
        "true",
        "write runs/<run_id>/states.mcap for replay in Foxglove",
    ),
    key(
        "metrics.node",
        Integer {
            min: 1,
            max: 1_000_000,
        },
        "-",
        "1",
        "node whose angle dv is reported (1 = the tip; at most thread.nodes)",
    ),
    key(
        "metrics.amplitude_window",
        POSITIVE,
        "s",
        "10",
        "window W of the centred moving average of dv",
    ),
    key(
        "metrics.transient",
        NON_NEGATIVE,
        "s",
        "amplitude_window",
        "initial time left out of the dv mean, maximum and amplitude",
    ),
    key(
        CONSTANT_KEY,
        ANY,
        "-",
        "none",
        "[constants]: a named number the expressions may use (any name)",
    ),
    Key {
        sweepable: false,
        ..key(
            "forces[].kind",
            Choice(&[
                "uniform",
                "gravity",
                "solar_pressure",
                "linear_drag",
                "expression",
            ]),
            "-",
            "required",
            "[[forces]]: one distributed force on the free and boundary nodes (never on the bobbin), per node over its length of thread (l0; l0/2 at the tip)",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].force",
            Vector,
            "N/m",
            "for uniform: required",
            "uniform: the force per length",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].acceleration",
            Vector,
            "m/s^2",
            "for gravity: required",
            "gravity: the field; m_i*g on each node (tip mass included)",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].width",
            POSITIVE,
            "m",
            "for solar_pressure: required",
            "solar_pressure: blade width (along the bobbin axis Y)",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].reflectivity",
            NON_NEGATIVE,
            "1",
            "1",
            "solar_pressure: specular reflectivity rho from 0 to 1, the rest absorbed",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].sun",
            Vector,
            "-",
            "for solar_pressure: required",
            "solar_pressure: direction towards the sun in the bobbin (body) frame",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].pressure",
            POSITIVE,
            "N/m^2",
            "4.54e-6 (1 AU)",
            "solar_pressure: radiation pressure (solar constant / c)",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].coefficient",
            NON_NEGATIVE,
            "N*s/m^2",
            "for linear_drag: required",
            "linear_drag: k in -k*v per length (a medium at rest in the frame)",
        )
    },
    Key {
        sweepable: false,
        ..key(
            "forces[].fx",
            Text,
            "N/m",
            "0",
            "expression: fx of x, y, z, vx, vy, vz, t and the [constants]",
        )
    },
    Key {
        sweepable: false,
        ..key("forces[].fy", Text, "N/m", "0", "expression: fy")
    },
    Key {
        sweepable: false,
        ..key("forces[].fz", Text, "N/m", "0", "expression: fz")
    },
];

/// The key with this dotted path.
pub fn find(path: &str) -> Option<&'static Key> {
    if let Some(name) = path.strip_prefix("constants.")
        && !name.is_empty()
        && !name.contains('.')
    {
        return KEYS.iter().find(|k| k.path == CONSTANT_KEY);
    }
    KEYS.iter().find(|k| k.path == path)
}

/// The documented path of every `[constants]` entry.
const CONSTANT_KEY: &str = "constants.<name>";

fn value_schema(k: &Key) -> serde_json::Value {
    use serde_json::json;
    let description = if k.unit == "-" {
        format!("{} (default: {})", k.doc, k.default)
    } else {
        format!("{} [{}] (default: {})", k.doc, k.unit, k.default)
    };
    let mut schema = match k.kind {
        Number { min, exclusive } => {
            let mut s = json!({ "type": "number" });
            if let Some(m) = min {
                s[if exclusive {
                    "exclusiveMinimum"
                } else {
                    "minimum"
                }] = json!(m);
            }
            s
        }
        Integer { min, max } => json!({ "type": "integer", "minimum": min, "maximum": max }),
        Choice(values) => json!({ "type": "string", "enum": values }),
        SecondsOrAuto => json!({ "oneOf": [
            { "type": "number", "exclusiveMinimum": 0.0 },
            { "const": "auto" }
        ] }),
        Boolean => json!({ "type": "boolean" }),
        Text => json!({ "type": "string" }),
        Vector => {
            json!({ "type": "array", "items": { "type": "number" }, "minItems": 3, "maxItems": 3 })
        }
        Pairs => json!({ "type": "array", "minItems": 1, "items": {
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
    for k in KEYS {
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
                if k.default.starts_with("required") {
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
        // [spacecraft] is optional as a whole; its keys are required within it
        if !required.is_empty() && table != "spacecraft" {
            required_tables.push(table);
        }
        top.insert(
            table.to_string(),
            json!({ "type": "object", "additionalProperties": false, "properties": properties, "required": required }),
        );
    }
    let sweepable: Vec<&str> = KEYS
        .iter()
        .filter(|k| k.sweepable)
        .map(|k| k.path)
        .collect();
    let list = json!({ "type": "array", "minItems": 1 });
    top.insert(
        "sweep".into(),
        json!({
            "description": "the grid: each key (a dotted parameter path) maps to a list of values; the runs are the cartesian product",
            "type": "object",
            "propertyNames": { "enum": sweepable.iter().copied().chain(["zip"]).collect::<Vec<_>>() },
            "properties": { "zip": {
                "description": "groups of keys whose lists (of one length) vary together",
                "type": "array",
                "items": { "type": "object", "propertyNames": { "enum": sweepable }, "additionalProperties": list }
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

/// The keys as a Markdown table.
pub fn markdown() -> String {
    let mut out = String::from("| key | unit | default | meaning |\n|---|---|---|---|\n");
    for k in KEYS {
        let swept = if k.sweepable { "" } else { " (not sweepable)" };
        out.push_str(&format!(
            "| `{}` | {} | {} | {}{swept} |\n",
            k.path, k.unit, k.default, k.doc
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::raw::*;

    fn leaf_paths(prefix: &str, table: &toml::Table, out: &mut Vec<String>) {
        for (k, v) in table {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(t) => leaf_paths(&path, t, out),
                toml::Value::Array(a) if a.iter().all(|x| x.is_table()) && !a.is_empty() => {
                    for x in a {
                        leaf_paths(&format!("{path}[]"), x.as_table().unwrap(), out);
                    }
                }
                _ => out.push(path),
            }
        }
    }

    #[test]
    fn every_raw_field_is_documented_and_every_documented_key_exists() {
        let full = RawScenario {
            name: Some(String::new()),
            description: Some(String::new()),
            thread: Some(RawThread {
                length: Some(1.0),
                linear_density: Some(1.0),
                tip_mass: Some(1.0),
                nodes: Some(2),
                stiffness: Some(1.0),
                damping: Some(1.0),
                boundary: Some(RawBoundary::Tangent),
                velocity_turn: Some(RawVelocityTurn::Follow),
                epsilon: Some(1.0),
                links: Some(RawLinks::Linear),
            }),
            bobbin: Some(RawBobbin {
                radius: Some(1.0),
                law: Some(RawLaw::Constant),
                rate: Some(1.0),
                ramp_time: Some(1.0),
                profile: Some(vec![[0.0, 1.0]]),
                phi: Some("t".into()),
            }),
            spacecraft: Some(RawSpacecraft {
                inertia: Some(1.0),
                spin_rate: Some(1.0),
                hub_offset: Some(1.0),
                blades: Some(2),
                centrifugal: Some(true),
                coriolis: Some(true),
                euler: Some(true),
            }),
            integrator: Some(RawIntegrator {
                method: Some(RawMethod::Rk4),
                step: Some(RawStep::Auto),
                allow_unstable: Some(false),
                descent_events: Some(RawDescentEvents::Exact),
                bobbin_nodes: Some(RawBobbinNodes::Law),
                newton_tolerance: Some(1.0),
                newton_max_iterations: Some(1),
            }),
            run: Some(RawRun {
                end_time: Some(1.0),
                max_node_steps: Some(1.0),
                release: Some(false),
            }),
            output: Some(RawOutput {
                sample_interval: Some(1.0),
                mcap: Some(true),
            }),
            metrics: Some(RawMetrics {
                node: Some(1),
                amplitude_window: Some(1.0),
                transient: Some(1.0),
            }),
            constants: Some([("<name>".to_string(), 1.0)].into_iter().collect()),
            forces: Some(vec![RawForce {
                kind: Some(RawForceKind::Uniform),
                force: Some([0.0; 3]),
                acceleration: Some([0.0; 3]),
                width: Some(1.0),
                reflectivity: Some(1.0),
                sun: Some([0.0; 3]),
                pressure: Some(1.0),
                coefficient: Some(1.0),
                fx: Some("0".into()),
                fy: Some("0".into()),
                fz: Some("0".into()),
            }]),
        };
        let table = toml::Table::try_from(&full).unwrap();
        let mut paths = Vec::new();
        leaf_paths("", &table, &mut paths);
        paths.sort();
        let mut documented: Vec<String> = KEYS.iter().map(|k| k.path.to_string()).collect();
        documented.sort();
        assert_eq!(paths, documented);
    }
}

//! The scenario keys: the public interface users sweep over and `--set`.
//! One table documents each key's unit, default and meaning; `check`, the
//! sweep validation and the documentation read it.

/// One scenario key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Key {
    /// Dotted key path, e.g. `thread.stiffness`.
    pub path: &'static str,
    /// Unit, or `-` for none.
    pub unit: &'static str,
    /// Default, or `required`.
    pub default: &'static str,
    /// What it is.
    pub doc: &'static str,
    /// Whether it is a model or run parameter that may be swept.
    pub sweepable: bool,
}

const fn key(
    path: &'static str,
    unit: &'static str,
    default: &'static str,
    doc: &'static str,
) -> Key {
    Key {
        path,
        unit,
        default,
        doc,
        sweepable: true,
    }
}

/// Every key of a scenario file, in the order they are documented.
pub const KEYS: &[Key] = &[
    Key {
        sweepable: false,
        ..key(
            "name",
            "-",
            "file stem",
            "scenario name; default output directory out/<name>",
        )
    },
    Key {
        sweepable: false,
        ..key("description", "-", "\"\"", "free text")
    },
    key("thread.length", "m", "required", "thread length L"),
    key(
        "thread.linear_density",
        "kg/m",
        "required",
        "linear density rho_L",
    ),
    key(
        "thread.tip_mass",
        "kg",
        "0",
        "tip mass m_k carried by node 1",
    ),
    key(
        "thread.nodes",
        "-",
        "required",
        "number of nodes n (>= 2); l0 = L/(n-1)",
    ),
    key("thread.stiffness", "N/m", "required", "link stiffness c"),
    key("thread.damping", "N*s/m", "0", "link damping d"),
    key(
        "thread.boundary",
        "-",
        "\"tangent\"",
        "boundary-node link: \"tangent\" (to Q, growing rest length) or \"chord\" (to the next node on the bobbin)",
    ),
    key(
        "thread.velocity_turn",
        "-",
        "\"follow\"",
        "velocity turn at descent: \"follow\" (12) or \"none\"",
    ),
    key(
        "thread.epsilon",
        "m",
        "1e-9*l0",
        "below this distance from Q the boundary link points along -X (11)",
    ),
    key("bobbin.radius", "m", "required", "winding radius r"),
    key(
        "bobbin.rate",
        "rad/s",
        "required",
        "bobbin rate; phi = rate*t",
    ),
    key(
        "spacecraft.inertia",
        "kg*m^2",
        "required in [spacecraft]",
        "body moment of inertia J_KA about the spin axis",
    ),
    key(
        "spacecraft.spin_rate",
        "rad/s",
        "required in [spacecraft]",
        "initial spin rate Omega0",
    ),
    key(
        "spacecraft.hub_offset",
        "m",
        "required in [spacecraft]",
        "spin axis to bobbin axis L0",
    ),
    key(
        "spacecraft.blades",
        "-",
        "2",
        "number of blades deploying symmetrically",
    ),
    key("integrator.method", "-", "\"rk4\"", "integration method"),
    key(
        "integrator.step",
        "s",
        "\"auto\"",
        "fixed step, or \"auto\": 0.8 x the RK4 stability bound, fitted to the sample interval",
    ),
    key(
        "integrator.allow_unstable",
        "-",
        "false",
        "run a step above the RK4 stability bound instead of refusing it",
    ),
    key(
        "run.end_time",
        "s",
        "full deployment",
        "end time; the run also ends at full deployment",
    ),
    key(
        "output.sample_interval",
        "s",
        "0.01",
        "simulated time between samples",
    ),
    key(
        "output.mcap",
        "-",
        "true",
        "write runs/<run_id>/states.mcap for replay in Foxglove",
    ),
    key(
        "metrics.node",
        "-",
        "1",
        "node whose angle dv is reported (1 = the tip)",
    ),
    key(
        "metrics.amplitude_window",
        "s",
        "10",
        "window W of the centred moving average of dv",
    ),
    key(
        "metrics.transient",
        "s",
        "amplitude_window",
        "initial time left out of the dv mean, maximum and amplitude",
    ),
];

/// The key with this dotted path.
pub fn find(path: &str) -> Option<&'static Key> {
    KEYS.iter().find(|k| k.path == path)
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
            }),
            bobbin: Some(RawBobbin {
                radius: Some(1.0),
                rate: Some(1.0),
            }),
            spacecraft: Some(RawSpacecraft {
                inertia: Some(1.0),
                spin_rate: Some(1.0),
                hub_offset: Some(1.0),
                blades: Some(2),
            }),
            integrator: Some(RawIntegrator {
                method: Some(RawMethod::Rk4),
                step: Some(RawStep::Auto),
                allow_unstable: Some(false),
            }),
            run: Some(RawRun {
                end_time: Some(1.0),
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

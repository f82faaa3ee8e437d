//! The raw form of a scenario file: exactly the TOML keys, with serde types and
//! nothing checked beyond the types. [`super::validate`] turns it into typed,
//! unit-carrying parameters.

use serde::de::{self, Deserializer, Visitor};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawScenario {
    pub name: Option<String>,
    pub description: Option<String>,
    pub thread: Option<RawThread>,
    pub bobbin: Option<RawBobbin>,
    pub spacecraft: Option<RawSpacecraft>,
    pub integrator: Option<RawIntegrator>,
    pub run: Option<RawRun>,
    pub output: Option<RawOutput>,
    pub metrics: Option<RawMetrics>,
    /// Named numbers the expressions may use.
    pub constants: Option<std::collections::BTreeMap<String, f64>>,
    /// `[[forces]]`: distributed forces on the descended thread.
    pub forces: Option<Vec<RawForce>>,
}

/// One `[[forces]]` entry; which fields apply depends on `kind`.
#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawForce {
    pub kind: Option<RawForceKind>,
    pub force: Option<[f64; 3]>,
    pub acceleration: Option<[f64; 3]>,
    pub width: Option<f64>,
    pub reflectivity: Option<f64>,
    pub sun: Option<[f64; 3]>,
    pub pressure: Option<f64>,
    pub coefficient: Option<f64>,
    pub fx: Option<String>,
    pub fy: Option<String>,
    pub fz: Option<String>,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawForceKind {
    Uniform,
    Gravity,
    SolarPressure,
    LinearDrag,
    Expression,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawLinks {
    Linear,
    TensionOnly,
}

#[derive(Debug, Clone, Copy, PartialEq, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawLaw {
    Constant,
    Ramp,
    Profile,
    Expression,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawThread {
    pub length: Option<f64>,
    pub linear_density: Option<f64>,
    pub tip_mass: Option<f64>,
    pub nodes: Option<i64>,
    pub stiffness: Option<f64>,
    pub damping: Option<f64>,
    pub boundary: Option<RawBoundary>,
    pub velocity_turn: Option<RawVelocityTurn>,
    pub epsilon: Option<f64>,
    pub links: Option<RawLinks>,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawBoundary {
    Tangent,
    Chord,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawVelocityTurn {
    Follow,
    None,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawBobbin {
    pub radius: Option<f64>,
    pub law: Option<RawLaw>,
    pub rate: Option<f64>,
    pub ramp_time: Option<f64>,
    pub profile: Option<Vec<[f64; 2]>>,
    pub phi: Option<String>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawSpacecraft {
    pub inertia: Option<f64>,
    pub spin_rate: Option<f64>,
    pub hub_offset: Option<f64>,
    pub blades: Option<i64>,
    pub centrifugal: Option<bool>,
    pub coriolis: Option<bool>,
    pub euler: Option<bool>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawIntegrator {
    pub method: Option<RawMethod>,
    pub step: Option<RawStep>,
    pub allow_unstable: Option<bool>,
    pub descent_events: Option<RawDescentEvents>,
    pub bobbin_nodes: Option<RawBobbinNodes>,
    pub newton_tolerance: Option<f64>,
    pub newton_max_iterations: Option<i64>,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawBobbinNodes {
    Integrated,
    Law,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawDescentEvents {
    EndOfStep,
    Exact,
}

#[derive(Debug, Clone, Copy, Deserialize, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RawMethod {
    Rk4,
    Sdirk2,
}

/// `integrator.step`: seconds, or the string `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RawStep {
    Auto,
    Seconds(f64),
}

impl Serialize for RawStep {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            RawStep::Auto => s.serialize_str("auto"),
            RawStep::Seconds(v) => s.serialize_f64(*v),
        }
    }
}

impl<'de> Deserialize<'de> for RawStep {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct StepVisitor;
        impl Visitor<'_> for StepVisitor {
            type Value = RawStep;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a step in seconds or \"auto\"")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v as f64))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<RawStep, E> {
                Ok(RawStep::Seconds(v as f64))
            }
            fn visit_str<E: de::Error>(self, v: &str) -> Result<RawStep, E> {
                if v == "auto" {
                    Ok(RawStep::Auto)
                } else {
                    Err(E::invalid_value(de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(StepVisitor)
    }
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawRun {
    pub end_time: Option<f64>,
    pub max_node_steps: Option<f64>,
    pub release: Option<bool>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawOutput {
    pub sample_interval: Option<f64>,
    pub mcap: Option<bool>,
}

#[derive(Debug, Clone, Default, Deserialize, Serialize)]
#[serde(deny_unknown_fields)]
pub struct RawMetrics {
    pub node: Option<i64>,
    pub amplitude_window: Option<f64>,
    pub transient: Option<f64>,
}

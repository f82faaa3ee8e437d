//! Scenario files: TOML text → raw form (with `--set` overrides and the
//! `[sweep]` grid applied) → validated, typed [`Scenario`]s, one per grid point.
//!
//! Every failure is a [`ScenarioError`] naming the file, the key and the rule.

pub mod keys;
pub mod raw;

use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};
use toml::{Table, Value};

use crate::cases::default_epsilon;
use crate::integrator::{Method, NewtonSettings};
use crate::math::Real;
use crate::math::Vec3;
use crate::model::{
    Bobbin, BobbinLaw, Boundary, FrameTerms, Links, Model, PhiLaw, RateProfile, Spacecraft, Thread,
    VelocityTurn,
};
use crate::runner::{BobbinNodes, RunPlan, Stepping};
use crate::scene::{Component, Expression, FORCE_INPUTS, Force, SOLAR_PRESSURE_1AU};
use crate::stability::{StabilityBounds, fit_to_interval};
use raw::*;

/// The version of the model equations; part of every `run_id`.
pub const MODEL_VERSION: &str = "unspool-model-1";

/// Why a scenario was refused.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("{file}: cannot read the scenario: {source}")]
    Read {
        file: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: TOML syntax error at line {line}, column {column}: {message}")]
    Syntax {
        file: PathBuf,
        line: usize,
        column: usize,
        message: String,
    },
    #[error("{file}: {key}: {reason}")]
    Invalid {
        file: PathBuf,
        key: String,
        reason: String,
    },
    /// A command-line option, e.g. `--set KEY=VALUE`, as typed.
    #[error("{argument}: {reason}")]
    Override { argument: String, reason: String },
}

/// How `integrator.step` was given.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepChoice {
    /// Picked from the stability bound.
    Auto,
    /// Given [s].
    Seconds(Real),
}

/// One validated run: the model, the step, the sampling and the metrics settings.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub model: Model,
    pub step_choice: StepChoice,
    /// The method and the timing of descent events.
    pub stepping: Stepping,
    /// The step used [s].
    pub step: Real,
    pub allow_unstable: bool,
    /// Given end time [s], if any.
    pub end_time: Option<Real>,
    /// Simulated time between samples [s].
    pub sample_interval: Real,
    /// A run planned for more steps × nodes is refused.
    pub max_node_steps: Real,
    /// Whether each run records `states.mcap`.
    pub mcap: bool,
    /// Node whose `Δυ` is reported, 1-based.
    pub metrics_node: usize,
    /// Window `W` of the moving average of `Δυ` [s].
    pub amplitude_window: Real,
    /// Initial time left out of the `Δυ` statistics [s].
    pub transient: Real,
    pub bounds: StabilityBounds,
    pub plan: RunPlan,
    /// The swept keys and their values at this grid point.
    pub sweep_point: Vec<(String, Value)>,
    /// `[[forces]]` as resolved (defaults filled in), for the resolved scenario.
    pub forces: Vec<RawForce>,
    /// `[constants]`.
    pub constants: std::collections::BTreeMap<String, Real>,
}

/// A scenario file parsed, with its overrides applied, ready to expand.
#[derive(Debug, Clone)]
pub struct ScenarioFile {
    pub path: PathBuf,
    base: Table,
    axes: Vec<Axis>,
}

/// One dimension of the grid: a plain sweep key, or a `[[sweep.zip]]` group
/// whose keys take their k-th values together.
#[derive(Debug, Clone)]
struct Axis {
    keys: Vec<String>,
    /// `rows[k][j]`: the k-th value of `keys[j]`.
    rows: Vec<Vec<Value>>,
}

fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, column)
}

/// Sets `path` (dotted) in `table`, creating tables on the way.
fn set_path(table: &mut Table, path: &str, value: Value) -> Result<(), String> {
    let mut parts = path.split('.').peekable();
    let mut current = table;
    while let Some(part) = parts.next() {
        if part.is_empty() {
            return Err(format!("`{path}` is not a key path"));
        }
        if parts.peek().is_none() {
            current.insert(part.to_string(), value);
            return Ok(());
        }
        let entry = current
            .entry(part.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        current = match entry {
            Value::Table(t) => t,
            _ => return Err(format!("`{part}` in `{path}` is a value, not a table")),
        };
    }
    Err(format!("`{path}` is not a key path"))
}

/// Parses a `--set` value as a TOML value; a bare word is taken as a string.
fn parse_value(text: &str) -> Value {
    toml::from_str::<Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(text.to_string()))
}

impl ScenarioFile {
    /// Reads and parses `path`, then applies `overrides` (`KEY=VALUE`; a key
    /// `sweep.K` sets the sweep list of `K`).
    pub fn load(path: &Path, overrides: &[String]) -> Result<ScenarioFile, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read {
            file: path.to_path_buf(),
            source,
        })?;
        ScenarioFile::parse(path, &text, overrides)
    }

    /// Parses scenario `text` (read from `path`) and applies `overrides`.
    pub fn parse(
        path: &Path,
        text: &str,
        overrides: &[String],
    ) -> Result<ScenarioFile, ScenarioError> {
        let mut base: Table = toml::from_str(text).map_err(|e: toml::de::Error| {
            let (line, column) = e.span().map_or((0, 0), |s| line_column(text, s.start));
            ScenarioError::Syntax {
                file: path.to_path_buf(),
                line,
                column,
                message: e.message().trim().to_string(),
            }
        })?;
        let invalid = |key: &str, reason: String| ScenarioError::Invalid {
            file: path.to_path_buf(),
            key: key.to_string(),
            reason,
        };
        let mut sweep_table = match base.remove("sweep") {
            None => Table::new(),
            Some(Value::Table(t)) => t,
            Some(_) => return Err(invalid("sweep", "must be a table of key = [values]".into())),
        };
        let mut zips: Vec<Table> = match sweep_table.remove("zip") {
            None => Vec::new(),
            Some(Value::Array(groups)) => groups
                .into_iter()
                .map(|g| match g {
                    Value::Table(t) => Ok(t),
                    _ => Err(invalid(
                        "sweep.zip",
                        "must be an array of tables ([[sweep.zip]])".into(),
                    )),
                })
                .collect::<Result<_, _>>()?,
            Some(_) => {
                return Err(invalid(
                    "sweep.zip",
                    "must be an array of tables ([[sweep.zip]])".into(),
                ));
            }
        };
        for argument in overrides {
            let override_error = |reason: String| ScenarioError::Override {
                argument: format!("--set {argument}"),
                reason,
            };
            let (key, value) = argument
                .split_once('=')
                .ok_or_else(|| override_error("expected KEY=VALUE".into()))?;
            let (key, value) = (key.trim(), parse_value(value.trim()));
            if let Some(swept) = key.strip_prefix("sweep.") {
                let swept = swept.trim_matches('"');
                for group in &mut zips {
                    group.remove(swept);
                }
                sweep_table.insert(swept.to_string(), value);
            } else {
                // a key set on the command line is no longer swept
                sweep_table.remove(key);
                for group in &mut zips {
                    group.remove(key);
                }
                set_path(&mut base, key, value).map_err(override_error)?;
            }
        }
        let list =
            |sweep_key: &str, key: &str, values: Value| -> Result<Vec<Value>, ScenarioError> {
                if !keys::find(key).is_some_and(|k| k.sweepable) {
                    return Err(invalid(
                        sweep_key,
                        format!("`{key}` is not a scenario parameter (see `unspool keys`)"),
                    ));
                }
                match values {
                    Value::Array(v) if !v.is_empty() => Ok(v),
                    _ => Err(invalid(
                        sweep_key,
                        "must be a non-empty array of values".into(),
                    )),
                }
            };
        let mut axes = Vec::new();
        for (key, values) in sweep_table {
            let values = list(&format!("sweep.\"{key}\""), &key, values)?;
            axes.push(Axis {
                rows: values.into_iter().map(|v| vec![v]).collect(),
                keys: vec![key],
            });
        }
        for (g, group) in zips.into_iter().enumerate().filter(|(_, g)| !g.is_empty()) {
            let mut keys = Vec::new();
            let mut columns: Vec<Vec<Value>> = Vec::new();
            for (key, values) in group {
                let values = list(&format!("sweep.zip[{g}].\"{key}\""), &key, values)?;
                if let Some(first) = columns.first()
                    && first.len() != values.len()
                {
                    return Err(invalid(
                        &format!("sweep.zip[{g}].\"{key}\""),
                        format!(
                            "has {} values where `{}` has {}: keys zipped together need lists of one length",
                            values.len(),
                            keys[0],
                            first.len()
                        ),
                    ));
                }
                keys.push(key);
                columns.push(values);
            }
            let rows = (0..columns[0].len())
                .map(|k| columns.iter().map(|c| c[k].clone()).collect())
                .collect();
            axes.push(Axis { keys, rows });
        }
        Ok(ScenarioFile {
            path: path.to_path_buf(),
            base,
            axes,
        })
    }

    /// Number of grid points.
    pub fn grid_size(&self) -> usize {
        self.axes.iter().map(|a| a.rows.len()).product()
    }

    /// The swept keys, in expansion order (the last varies fastest; keys of one
    /// `[[sweep.zip]]` group vary together).
    pub fn swept_keys(&self) -> impl Iterator<Item = &str> {
        self.axes
            .iter()
            .flat_map(|a| a.keys.iter().map(String::as_str))
    }

    /// Every grid point, validated, in a deterministic order: the cartesian
    /// product of the axes — the plain `[sweep]` keys in sorted order, then the
    /// `[[sweep.zip]]` groups in file order — the last axis varying fastest.
    /// Fails on the first invalid point.
    pub fn expand(&self) -> Result<Vec<Scenario>, ScenarioError> {
        (0..self.grid_size()).map(|i| self.point(i)).collect()
    }

    fn point(&self, mut index: usize) -> Result<Scenario, ScenarioError> {
        let mut table = self.base.clone();
        let mut chosen = Vec::with_capacity(self.axes.len());
        for axis in self.axes.iter().rev() {
            chosen.push(&axis.rows[index % axis.rows.len()]);
            index /= axis.rows.len();
        }
        chosen.reverse();
        let mut point = Vec::new();
        for (axis, values) in self.axes.iter().zip(chosen) {
            for (key, value) in axis.keys.iter().zip(values) {
                set_path(&mut table, key, value.clone()).map_err(|reason| {
                    ScenarioError::Invalid {
                        file: self.path.clone(),
                        key: key.clone(),
                        reason,
                    }
                })?;
                point.push((key.clone(), value.clone()));
            }
        }
        let raw: RawScenario = serde_path_to_error::deserialize(table).map_err(
            |e: serde_path_to_error::Error<toml::de::Error>| {
                let path = e.path().to_string();
                let inner = e.into_inner();
                ScenarioError::Invalid {
                    file: self.path.clone(),
                    key: if path == "." {
                        "(top level)".into()
                    } else {
                        path
                    },
                    reason: inner.message().trim().to_string(),
                }
            },
        )?;
        validate(&self.path, raw, point)
    }
}

/// Checks of one value: finite and within a range.
struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    fn fail(&self, key: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    fn required<T>(&self, key: &str, v: Option<T>) -> Result<T, ScenarioError> {
        v.ok_or_else(|| self.fail(key, "is required"))
    }

    fn finite(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.fail(key, format!("must be a finite number, got {v}")))
        }
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        let v = self.finite(key, v)?;
        if v > 0.0 {
            Ok(v)
        } else {
            Err(self.fail(key, format!("must be > 0, got {v}")))
        }
    }

    fn non_negative(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        let v = self.finite(key, v)?;
        if v >= 0.0 {
            Ok(v)
        } else {
            Err(self.fail(key, format!("must be >= 0, got {v}")))
        }
    }
}

/// `integrator.newton_tolerance` by default. The straight free thread of
/// MODEL.md §10 carries no tension, and a compressed linear link buckles: at
/// 1e-12 a stage's residual stretch (1e-12·L ≈ 5e-12 m, 0.05 N at c = 1e10 N/m)
/// was enough to move the paper's free-unwinding blade 3.8e-4 m off its line
/// over the deployment; at 1e-14 it stays within 5e-10 m, for the same
/// iteration count (Newton converges quadratically: 2.006 vs 2.008 a stage).
pub const DEFAULT_NEWTON_TOLERANCE: Real = 1e-14;

/// `run.max_node_steps` by default: about 6 CPU-days at 50 ns per node-step.
pub const DEFAULT_MAX_NODE_STEPS: Real = 1e13;

/// `step = "auto"` with `sdirk2`: the step turns the bobbin (or the body) by
/// this angle [rad] at most.
pub const SDIRK_AUTO_TURN: Real = 0.05;

/// `step = "auto"` with `sdirk2`: the step pays out at most this fraction of `l0`.
pub const SDIRK_AUTO_PAYOUT: Real = 0.01;

/// The `sdirk2` step for `step = "auto"` [s], before fitting to the sample
/// interval: accuracy-bound, not stability-bound. On the paper's case it is
/// 5 ms (the turn rule at Ω0 = 6 rad/s), measured at 0.0015° RMS from RK4 at c = 1e9.
fn sdirk_auto_step(model: &Model, sample_interval: Real) -> Real {
    let rate = model.bobbin.law.max_rate();
    let fastest_turn = rate.max(model.spacecraft.as_ref().map_or(0.0, |s| s.spin_rate.abs()));
    let mut h = sample_interval;
    if fastest_turn > 0.0 {
        h = h.min(SDIRK_AUTO_TURN / fastest_turn);
    }
    let payout_speed = model.bobbin.radius * rate;
    if payout_speed > 0.0 {
        h = h.min(SDIRK_AUTO_PAYOUT * model.l0 / payout_speed);
    }
    h
}

/// Points of the law's φ̇ sampled to check that it never reverses.
const LAW_SAMPLES: usize = 10_000;

/// The bobbin law of `bb`, checked: `φ(0) = 0`, finite, non-decreasing up to the
/// end (`end_time`, or the full deployment at `full_angle` [rad]).
fn bobbin_law(
    ck: &Checker<'_>,
    bb: &RawBobbin,
    constants: &[(String, Real)],
    full_angle: Real,
    end_time: Option<Real>,
) -> Result<BobbinLaw, ScenarioError> {
    let kind = bb.law.unwrap_or(RawLaw::Constant);
    let name = match kind {
        RawLaw::Constant => "constant",
        RawLaw::Ramp => "ramp",
        RawLaw::Profile => "profile",
        RawLaw::Expression => "expression",
    };
    let not_used = |key: &str, present: bool| -> Result<(), ScenarioError> {
        if present {
            Err(ck.fail(key, format!("is not used by bobbin.law = \"{name}\"")))
        } else {
            Ok(())
        }
    };
    not_used(
        "bobbin.rate",
        bb.rate.is_some() && !matches!(kind, RawLaw::Constant | RawLaw::Ramp),
    )?;
    not_used(
        "bobbin.ramp_time",
        bb.ramp_time.is_some() && kind != RawLaw::Ramp,
    )?;
    not_used(
        "bobbin.profile",
        bb.profile.is_some() && kind != RawLaw::Profile,
    )?;
    not_used("bobbin.phi", bb.phi.is_some() && kind != RawLaw::Expression)?;
    match kind {
        RawLaw::Constant => Ok(BobbinLaw::Constant {
            rate: ck.non_negative("bobbin.rate", ck.required("bobbin.rate", bb.rate)?)?,
        }),
        RawLaw::Ramp => Ok(BobbinLaw::Ramp {
            rate: ck.non_negative("bobbin.rate", ck.required("bobbin.rate", bb.rate)?)?,
            ramp_time: ck.positive(
                "bobbin.ramp_time",
                ck.required("bobbin.ramp_time", bb.ramp_time)?,
            )?,
        }),
        RawLaw::Profile => {
            let points = ck.required("bobbin.profile", bb.profile.clone())?;
            if points.is_empty() {
                return Err(ck.fail("bobbin.profile", "needs at least one [t, rate] point"));
            }
            for (k, &[t, rate]) in points.iter().enumerate() {
                let key = format!("bobbin.profile[{k}]");
                ck.non_negative(&key, t)?;
                if rate < 0.0 || !rate.is_finite() {
                    return Err(ck.fail(
                        &key,
                        format!(
                            "rate {rate} rad/s: the bobbin cannot reverse (rates must be >= 0)"
                        ),
                    ));
                }
                if k == 0 && t != 0.0 {
                    return Err(ck.fail(&key, format!("must start at t = 0, got {t}")));
                }
                if k > 0 && t <= points[k - 1][0] {
                    return Err(ck.fail(
                        &key,
                        format!("times must increase, got {t} after {}", points[k - 1][0]),
                    ));
                }
            }
            Ok(BobbinLaw::Profile(RateProfile::new(
                points.iter().map(|p| p[0]).collect(),
                points.iter().map(|p| p[1]).collect(),
            )))
        }
        RawLaw::Expression => {
            let text = ck.required("bobbin.phi", bb.phi.clone())?;
            let inputs = ["t"];
            let parse = |text: &str| Expression::parse(text, &inputs, constants);
            let phi = parse(&text).map_err(|e| ck.fail("bobbin.phi", e))?;
            let phi_dot = phi
                .derivative(0, &inputs)
                .map_err(|e| ck.fail("bobbin.phi", e))?;
            let phi_ddot = phi_dot
                .derivative(0, &inputs)
                .map_err(|e| ck.fail("bobbin.phi", e))?;
            let at_zero = phi.eval(&[0.0]);
            let starts_at_zero = at_zero.abs() <= 1e-12;
            if !starts_at_zero {
                return Err(ck.fail(
                    "bobbin.phi",
                    format!("`{text}` is {at_zero} at t = 0; the law starts at phi(0) = 0"),
                ));
            }
            let mut law = PhiLaw {
                phi,
                phi_dot,
                phi_ddot,
                max_rate: Real::INFINITY,
            };
            let horizon = match end_time {
                Some(e) => e,
                None => BobbinLaw::Expression(Box::new(law.clone()))
                    .time_of_angle(full_angle)
                    .ok_or_else(|| {
                        ck.fail(
                            "bobbin.phi",
                            format!(
                                "`{text}` never reaches full deployment ({full_angle} rad); give a run.end_time"
                            ),
                        )
                    })?,
            };
            let mut max_rate: Real = 0.0;
            let mut min_rate = (Real::INFINITY, 0.0);
            for k in 0..=LAW_SAMPLES {
                let t = horizon * k as Real / LAW_SAMPLES as Real;
                let (p, v, a) = (
                    law.phi.eval(&[t]),
                    law.phi_dot.eval(&[t]),
                    law.phi_ddot.eval(&[t]),
                );
                if !(p.is_finite() && v.is_finite() && a.is_finite()) {
                    return Err(ck.fail(
                        "bobbin.phi",
                        format!("`{text}` or its derivatives are not finite at t = {t} s (phi = {p}, phi' = {v}, phi'' = {a})"),
                    ));
                }
                max_rate = max_rate.max(v);
                if v < min_rate.0 {
                    min_rate = (v, t);
                }
            }
            if min_rate.0 < -1e-9 * max_rate.max(Real::MIN_POSITIVE) {
                return Err(ck.fail(
                    "bobbin.phi",
                    format!(
                        "`{text}` reverses: phi' = {} rad/s at t = {} s; the bobbin law must be non-decreasing",
                        min_rate.0, min_rate.1
                    ),
                ));
            }
            law.max_rate = max_rate;
            Ok(BobbinLaw::Expression(Box::new(law)))
        }
    }
}

/// A vector key of a `[[forces]]` entry, finite.
fn finite_vector(ck: &Checker<'_>, key: &str, v: [f64; 3]) -> Result<Vec3, ScenarioError> {
    for x in v {
        ck.finite(key, x)?;
    }
    Ok(Vec3::new(v[0], v[1], v[2]))
}

/// The `[[forces]]` entries, checked, and as resolved (defaults filled in).
/// Expressions are evaluated at two states the run passes through (the tip at
/// `Q` at t = 0, and the free-unwinding line at half the run) and refused if
/// not finite there.
fn external_forces(
    ck: &Checker<'_>,
    raw: &[RawForce],
    constants: &[(String, Real)],
    model: &Model,
    end_time: Option<Real>,
) -> Result<(Vec<Force>, Vec<RawForce>), ScenarioError> {
    let mut forces = Vec::new();
    let mut resolved = Vec::new();
    for (k, entry) in raw.iter().enumerate() {
        let key = |field: &str| format!("forces[{k}].{field}");
        let kind = ck.required(&key("kind"), entry.kind)?;
        let fields = [
            (
                "force",
                entry.force.is_some(),
                kind == RawForceKind::Uniform,
            ),
            (
                "acceleration",
                entry.acceleration.is_some(),
                kind == RawForceKind::Gravity,
            ),
            (
                "width",
                entry.width.is_some(),
                kind == RawForceKind::SolarPressure,
            ),
            (
                "reflectivity",
                entry.reflectivity.is_some(),
                kind == RawForceKind::SolarPressure,
            ),
            (
                "sun",
                entry.sun.is_some(),
                kind == RawForceKind::SolarPressure,
            ),
            (
                "pressure",
                entry.pressure.is_some(),
                kind == RawForceKind::SolarPressure,
            ),
            (
                "coefficient",
                entry.coefficient.is_some(),
                kind == RawForceKind::LinearDrag,
            ),
            ("fx", entry.fx.is_some(), kind == RawForceKind::Expression),
            ("fy", entry.fy.is_some(), kind == RawForceKind::Expression),
            ("fz", entry.fz.is_some(), kind == RawForceKind::Expression),
        ];
        if let Some((field, _, _)) = fields.iter().find(|(_, present, used)| *present && !*used) {
            return Err(ck.fail(
                &key(field),
                format!("is not used by a force of kind {:?}", kind),
            ));
        }
        let mut entry = entry.clone();
        let force = match kind {
            RawForceKind::Uniform => Force::Uniform {
                per_length: finite_vector(
                    ck,
                    &key("force"),
                    ck.required(&key("force"), entry.force)?,
                )?,
            },
            RawForceKind::Gravity => Force::Gravity {
                acceleration: finite_vector(
                    ck,
                    &key("acceleration"),
                    ck.required(&key("acceleration"), entry.acceleration)?,
                )?,
            },
            RawForceKind::LinearDrag => Force::LinearDrag {
                coefficient: ck.non_negative(
                    &key("coefficient"),
                    ck.required(&key("coefficient"), entry.coefficient)?,
                )?,
            },
            RawForceKind::SolarPressure => {
                let width = ck.positive(&key("width"), ck.required(&key("width"), entry.width)?)?;
                let reflectivity =
                    ck.non_negative(&key("reflectivity"), entry.reflectivity.unwrap_or(1.0))?;
                if reflectivity > 1.0 {
                    return Err(ck.fail(
                        &key("reflectivity"),
                        format!("must be from 0 to 1, got {reflectivity}"),
                    ));
                }
                let sun = finite_vector(ck, &key("sun"), ck.required(&key("sun"), entry.sun)?)?;
                if sun.norm() == 0.0 {
                    return Err(ck.fail(&key("sun"), "must be a direction, got [0, 0, 0]"));
                }
                let pressure = ck.positive(
                    &key("pressure"),
                    entry.pressure.unwrap_or(SOLAR_PRESSURE_1AU),
                )?;
                entry.reflectivity = Some(reflectivity);
                entry.pressure = Some(pressure);
                Force::SolarPressure {
                    width,
                    reflectivity,
                    sun: sun.normalize(),
                    pressure,
                }
            }
            RawForceKind::Expression => {
                let parts = [
                    ("fx", &mut entry.fx),
                    ("fy", &mut entry.fy),
                    ("fz", &mut entry.fz),
                ];
                let mut parsed = Vec::new();
                for (field, text) in parts {
                    let text = text.get_or_insert_with(|| "0".into()).clone();
                    let e = Expression::parse(&text, &FORCE_INPUTS, constants)
                        .map_err(|e| ck.fail(&key(field), e))?;
                    for (label, inputs) in expression_test_points(model, end_time) {
                        let v = e.eval(&inputs);
                        if !v.is_finite() {
                            return Err(ck.fail(
                                &key(field),
                                format!("`{text}` is {v} at {label} (x, y, z, vx, vy, vz, t = {inputs:?})"),
                            ));
                        }
                    }
                    parsed.push(e);
                }
                let [fx, fy, fz]: [Expression; 3] = parsed.try_into().expect("three components");
                Force::Expression(Box::new([fx, fy, fz].map(Component::of)))
            }
        };
        forces.push(force);
        resolved.push(entry);
    }
    Ok((forces, resolved))
}

/// Two states a run passes through, for checking expressions at load.
fn expression_test_points(model: &Model, end_time: Option<Real>) -> [(&'static str, [Real; 7]); 2] {
    let r = model.bobbin.radius;
    let start = model.bobbin.law.kinematics(0.0);
    let half = 0.5 * end_time.or(model.full_deployment_time()).unwrap_or(1.0);
    let k = model.bobbin.law.kinematics(half);
    [
        (
            "the tip at Q at t = 0",
            [0.0, 0.0, r, r * start.phi_dot, 0.0, 0.0, 0.0],
        ),
        (
            "the tip of the free-unwinding line at half the run",
            [r * k.phi, 0.0, r, r * k.phi_dot, 0.0, 0.0, half],
        ),
    ]
}

fn validate(
    file: &Path,
    raw: RawScenario,
    sweep_point: Vec<(String, Value)>,
) -> Result<Scenario, ScenarioError> {
    let ck = Checker { file };
    let name = raw.name.unwrap_or_else(|| {
        file.file_stem()
            .map_or("scenario".into(), |s| s.to_string_lossy().into_owned())
    });
    if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
        return Err(ck.fail("name", format!("`{name}` cannot name an output directory")));
    }
    let th = ck.required("thread", raw.thread)?;
    let length = ck.positive("thread.length", ck.required("thread.length", th.length)?)?;
    let linear_density = ck.positive(
        "thread.linear_density",
        ck.required("thread.linear_density", th.linear_density)?,
    )?;
    let tip_mass = ck.non_negative("thread.tip_mass", th.tip_mass.unwrap_or(0.0))?;
    let nodes = ck.required("thread.nodes", th.nodes)?;
    if !(2..=1_000_000).contains(&nodes) {
        return Err(ck.fail(
            "thread.nodes",
            format!("must be from 2 to 1000000, got {nodes}"),
        ));
    }
    let nodes = nodes as usize;
    let stiffness = ck.positive(
        "thread.stiffness",
        ck.required("thread.stiffness", th.stiffness)?,
    )?;
    let damping = ck.non_negative("thread.damping", th.damping.unwrap_or(0.0))?;
    let epsilon = match th.epsilon {
        Some(e) => ck.positive("thread.epsilon", e)?,
        None => default_epsilon(length, nodes),
    };
    let bb = ck.required("bobbin", raw.bobbin)?;
    let radius = ck.positive("bobbin.radius", ck.required("bobbin.radius", bb.radius)?)?;
    let spacecraft = match raw.spacecraft {
        None => None,
        Some(sc) => {
            let blades = sc.blades.unwrap_or(2);
            if !(1..=64).contains(&blades) {
                return Err(ck.fail(
                    "spacecraft.blades",
                    format!("must be from 1 to 64, got {blades}"),
                ));
            }
            Some(Spacecraft {
                inertia: ck.positive(
                    "spacecraft.inertia",
                    ck.required("spacecraft.inertia", sc.inertia)?,
                )?,
                spin_rate: ck.finite(
                    "spacecraft.spin_rate",
                    ck.required("spacecraft.spin_rate", sc.spin_rate)?,
                )?,
                hub_offset: ck.non_negative(
                    "spacecraft.hub_offset",
                    ck.required("spacecraft.hub_offset", sc.hub_offset)?,
                )?,
                blades: blades as u32,
                terms: FrameTerms {
                    centrifugal: sc.centrifugal.unwrap_or(true),
                    coriolis: sc.coriolis.unwrap_or(true),
                    euler: sc.euler.unwrap_or(true),
                },
            })
        }
    };
    let constants: Vec<(String, Real)> = raw
        .constants
        .clone()
        .unwrap_or_default()
        .into_iter()
        .map(|(name, value)| {
            Ok((
                name.clone(),
                ck.finite(&format!("constants.{name}"), value)?,
            ))
        })
        .collect::<Result<_, ScenarioError>>()?;
    let run = raw.run.unwrap_or_default();
    let end_time = run
        .end_time
        .map(|t| ck.positive("run.end_time", t))
        .transpose()?;
    let release = run.release.unwrap_or(false);
    if release && end_time.is_none() {
        return Err(ck.fail(
            "run.release",
            "needs a run.end_time: the released thread flies on after full deployment",
        ));
    }
    let law = bobbin_law(&ck, &bb, &constants, length / radius, end_time)?;
    let mut model = Model::new(
        Thread {
            length,
            linear_density,
            tip_mass,
            nodes,
            stiffness,
            damping,
            boundary: match th.boundary.unwrap_or(RawBoundary::Tangent) {
                RawBoundary::Tangent => Boundary::Tangent,
                RawBoundary::Chord => Boundary::Chord,
            },
            velocity_turn: match th.velocity_turn.unwrap_or(RawVelocityTurn::Follow) {
                RawVelocityTurn::Follow => VelocityTurn::Follow,
                RawVelocityTurn::None => VelocityTurn::None,
            },
            links: match th.links.unwrap_or(RawLinks::Linear) {
                RawLinks::Linear => Links::Linear,
                RawLinks::TensionOnly => Links::TensionOnly,
            },
            epsilon,
        },
        Bobbin { radius, law },
        spacecraft,
    );
    model.release = release;
    let raw_forces = raw.forces.clone().unwrap_or_default();
    let (forces, resolved_forces) =
        external_forces(&ck, &raw_forces, &constants, &model, end_time)?;
    model.forces = forces;

    let full = model.full_deployment_time();
    let (end, ends_fully_deployed) = match (full, end_time) {
        (_, Some(e)) if release => (e, false),
        (Some(f), Some(e)) if f <= e => (f, true),
        (_, Some(e)) => (e, false),
        (Some(f), None) => (f, true),
        (None, None) => {
            return Err(ck.fail(
                "run.end_time",
                "is required when the bobbin never pays the whole thread out",
            ));
        }
    };

    let output = raw.output.unwrap_or_default();
    let sample_interval = ck.positive(
        "output.sample_interval",
        output.sample_interval.unwrap_or(0.01),
    )?;
    let metrics = raw.metrics.unwrap_or_default();
    let metrics_node = metrics.node.unwrap_or(1);
    if metrics_node < 1 || metrics_node as usize > nodes {
        return Err(ck.fail(
            "metrics.node",
            format!("must be a node from 1 to thread.nodes = {nodes}, got {metrics_node}"),
        ));
    }
    let amplitude_window = ck.positive(
        "metrics.amplitude_window",
        metrics.amplitude_window.unwrap_or(10.0),
    )?;
    let transient = ck.non_negative(
        "metrics.transient",
        metrics.transient.unwrap_or(amplitude_window),
    )?;

    let integrator = raw.integrator.unwrap_or_default();
    let method = match integrator.method.unwrap_or(RawMethod::Rk4) {
        RawMethod::Rk4 => Method::Rk4,
        RawMethod::Sdirk2 => {
            let max_iterations = integrator.newton_max_iterations.unwrap_or(20);
            if !(1..=100).contains(&max_iterations) {
                return Err(ck.fail(
                    "integrator.newton_max_iterations",
                    format!("must be from 1 to 100, got {max_iterations}"),
                ));
            }
            let tolerance = ck.positive(
                "integrator.newton_tolerance",
                integrator
                    .newton_tolerance
                    .unwrap_or(DEFAULT_NEWTON_TOLERANCE),
            )?;
            if tolerance < 1e-15 {
                return Err(ck.fail(
                    "integrator.newton_tolerance",
                    format!(
                        "{tolerance:e} is below the round-off of the positions (1e-15 x L); \
                         the iteration could never meet it"
                    ),
                ));
            }
            Method::Sdirk2(NewtonSettings {
                tolerance,
                max_iterations: max_iterations as u32,
            })
        }
    };
    if matches!(method, Method::Sdirk2(_)) && model.thread.boundary == Boundary::Chord {
        return Err(ck.fail(
            "thread.boundary",
            format!(
                "\"chord\" with integrator.method = \"sdirk2\": the chord link starts at \
                 2r*sin(dphi/2) = {:e} m against its rest length l0 = {:e} m, a stage equation \
                 sdirk2's Newton iteration cannot solve; use integrator.method = \"rk4\"",
                2.0 * radius * (0.5 * model.delta_phi).sin().abs(),
                model.l0
            ),
        ));
    }
    let exact_descents = match integrator.descent_events {
        Some(RawDescentEvents::Exact) => true,
        Some(RawDescentEvents::EndOfStep) => false,
        None => method != Method::Rk4,
    };
    let bobbin_nodes = match integrator.bobbin_nodes {
        Some(RawBobbinNodes::Integrated) => BobbinNodes::Integrated,
        Some(RawBobbinNodes::Law) => BobbinNodes::Law,
        None if method == Method::Rk4 => BobbinNodes::Integrated,
        None => BobbinNodes::Law,
    };
    let allow_unstable = integrator.allow_unstable.unwrap_or(false);
    let bounds = StabilityBounds::of(&model);
    let step_choice = match integrator.step.unwrap_or(RawStep::Auto) {
        RawStep::Auto => StepChoice::Auto,
        RawStep::Seconds(h) => StepChoice::Seconds(ck.positive("integrator.step", h)?),
    };
    let step = match (step_choice, method) {
        (StepChoice::Auto, Method::Rk4) => bounds.auto_step(sample_interval),
        (StepChoice::Auto, Method::Sdirk2(_)) => {
            fit_to_interval(sdirk_auto_step(&model, sample_interval), sample_interval)
        }
        (StepChoice::Seconds(h), Method::Rk4) => {
            if h > bounds.rk4_step && !allow_unstable {
                return Err(ck.fail(
                    "integrator.step",
                    format!(
                        "{h:e} s exceeds the RK4 stability bound {:e} s (c = {stiffness:e} N/m, \
                         d = {damping:e} N*s/m, m_min = {:e} kg); use step = \"auto\", a smaller step, \
                         integrator.method = \"sdirk2\", or integrator.allow_unstable = true",
                        bounds.rk4_step, bounds.m_min
                    ),
                ));
            }
            h
        }
        (StepChoice::Seconds(h), Method::Sdirk2(_)) => h,
    };
    let sample_every = ((sample_interval / step).round() as u64).max(1);
    let plan = RunPlan {
        step,
        end_time: end,
        ends_fully_deployed,
        sample_every,
    };
    let max_node_steps = ck.positive(
        "run.max_node_steps",
        run.max_node_steps.unwrap_or(DEFAULT_MAX_NODE_STEPS),
    )?;
    let node_steps = plan.steps() as Real * nodes as Real;
    if node_steps > max_node_steps {
        return Err(ck.fail(
            "run.max_node_steps",
            format!(
                "the run is {} steps of {step:e} s over {end:e} s with {nodes} nodes: {node_steps:.2e} \
                 node-steps, over the limit {max_node_steps:e} (about {:.0} CPU-hours at 50 ns per \
                 node-step); use integrator.method = \"sdirk2\", a lower thread.stiffness, a \
                 run.end_time, or raise run.max_node_steps",
                plan.steps(),
                node_steps * 50e-9 / 3600.0
            ),
        ));
    }
    Ok(Scenario {
        name,
        description: raw.description.unwrap_or_default(),
        model,
        step_choice,
        stepping: Stepping {
            method,
            exact_descents,
            bobbin_nodes,
        },
        step,
        allow_unstable,
        end_time,
        sample_interval,
        max_node_steps,
        mcap: output.mcap.unwrap_or(true),
        metrics_node: metrics_node as usize,
        amplitude_window,
        transient,
        bounds,
        plan,
        sweep_point,
        forces: resolved_forces,
        constants: constants.into_iter().collect(),
    })
}

impl Scenario {
    /// The scenario with every value resolved (defaults filled in, the step
    /// as used), in raw form.
    pub fn resolved(&self) -> RawScenario {
        let m = &self.model;
        let th = &m.thread;
        let mut bobbin = RawBobbin {
            radius: Some(m.bobbin.radius),
            law: Some(match m.bobbin.law {
                BobbinLaw::Constant { .. } => RawLaw::Constant,
                BobbinLaw::Ramp { .. } => RawLaw::Ramp,
                BobbinLaw::Profile(_) => RawLaw::Profile,
                BobbinLaw::Expression(_) => RawLaw::Expression,
            }),
            ..RawBobbin::default()
        };
        match &m.bobbin.law {
            BobbinLaw::Constant { rate } => bobbin.rate = Some(*rate),
            BobbinLaw::Ramp { rate, ramp_time } => {
                bobbin.rate = Some(*rate);
                bobbin.ramp_time = Some(*ramp_time);
            }
            BobbinLaw::Profile(p) => {
                bobbin.profile = Some(
                    p.times
                        .iter()
                        .zip(&p.rates)
                        .map(|(&t, &r)| [t, r])
                        .collect(),
                )
            }
            BobbinLaw::Expression(e) => bobbin.phi = Some(e.phi.text().to_string()),
        }
        let newton = match self.stepping.method {
            Method::Rk4 => None,
            Method::Sdirk2(settings) => Some(settings),
        };
        RawScenario {
            name: Some(self.name.clone()),
            description: Some(self.description.clone()),
            thread: Some(RawThread {
                length: Some(th.length),
                linear_density: Some(th.linear_density),
                tip_mass: Some(th.tip_mass),
                nodes: Some(th.nodes as i64),
                stiffness: Some(th.stiffness),
                damping: Some(th.damping),
                boundary: Some(match th.boundary {
                    Boundary::Tangent => RawBoundary::Tangent,
                    Boundary::Chord => RawBoundary::Chord,
                }),
                velocity_turn: Some(match th.velocity_turn {
                    VelocityTurn::Follow => RawVelocityTurn::Follow,
                    VelocityTurn::None => RawVelocityTurn::None,
                }),
                epsilon: Some(th.epsilon),
                links: Some(match th.links {
                    Links::Linear => RawLinks::Linear,
                    Links::TensionOnly => RawLinks::TensionOnly,
                }),
            }),
            bobbin: Some(bobbin),
            spacecraft: m.spacecraft.as_ref().map(|sc| RawSpacecraft {
                inertia: Some(sc.inertia),
                spin_rate: Some(sc.spin_rate),
                hub_offset: Some(sc.hub_offset),
                blades: Some(sc.blades as i64),
                centrifugal: Some(sc.terms.centrifugal),
                coriolis: Some(sc.terms.coriolis),
                euler: Some(sc.terms.euler),
            }),
            integrator: Some(RawIntegrator {
                method: Some(match self.stepping.method {
                    Method::Rk4 => RawMethod::Rk4,
                    Method::Sdirk2(_) => RawMethod::Sdirk2,
                }),
                step: Some(RawStep::Seconds(self.step)),
                allow_unstable: Some(self.allow_unstable),
                descent_events: Some(if self.stepping.exact_descents {
                    RawDescentEvents::Exact
                } else {
                    RawDescentEvents::EndOfStep
                }),
                bobbin_nodes: Some(match self.stepping.bobbin_nodes {
                    BobbinNodes::Integrated => RawBobbinNodes::Integrated,
                    BobbinNodes::Law => RawBobbinNodes::Law,
                }),
                newton_tolerance: newton.map(|n| n.tolerance),
                newton_max_iterations: newton.map(|n| i64::from(n.max_iterations)),
            }),
            run: Some(RawRun {
                end_time: self.end_time,
                max_node_steps: Some(self.max_node_steps),
                release: Some(m.release),
            }),
            output: Some(RawOutput {
                sample_interval: Some(self.sample_interval),
                mcap: Some(self.mcap),
            }),
            metrics: Some(RawMetrics {
                node: Some(self.metrics_node as i64),
                amplitude_window: Some(self.amplitude_window),
                transient: Some(self.transient),
            }),
            constants: (!self.constants.is_empty()).then(|| self.constants.clone()),
            forces: (!self.forces.is_empty()).then(|| self.forces.clone()),
        }
    }

    /// The `[[forces]]` kinds, comma-separated ("" for none).
    pub fn force_kinds(&self) -> String {
        self.forces
            .iter()
            .filter_map(|f| f.kind)
            .map(|k| match k {
                RawForceKind::Uniform => "uniform",
                RawForceKind::Gravity => "gravity",
                RawForceKind::SolarPressure => "solar_pressure",
                RawForceKind::LinearDrag => "linear_drag",
                RawForceKind::Expression => "expression",
            })
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The resolved scenario as TOML text (written into every output's metadata).
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.resolved()).expect("a resolved scenario always serialises")
    }

    /// A stable id: a hash of the resolved parameters (not the name or
    /// description) and [`MODEL_VERSION`].
    pub fn run_id(&self) -> String {
        let mut params = self.resolved();
        params.name = None;
        params.description = None;
        let text = toml::to_string(&params).expect("a resolved scenario always serialises");
        let digest = Sha256::new()
            .chain_update(MODEL_VERSION.as_bytes())
            .chain_update([0u8])
            .chain_update(text.as_bytes())
            .finalize();
        digest[..6].iter().map(|b| format!("{b:02x}")).collect()
    }
}

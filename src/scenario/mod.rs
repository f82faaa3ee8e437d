//! Scenario files: TOML text → raw form (with `--set` overrides and the
//! `[sweep]` grid applied, [`file`]) → validated, typed [`Scenario`]s, one
//! per grid point. Each table has its module, which defines its keys
//! ([`keys::scenario_table!`]) and validates them; the raw form, with every
//! default filled in as it is validated, is the resolved scenario that each
//! output records and `run_id` hashes.
//!
//! Every failure is a [`ScenarioError`] naming the file, the key and the rule.

mod bobbin;
mod file;
mod forces;
mod integrator;
pub mod keys;
mod metrics;
mod output;
mod run;
mod spacecraft;
mod thread;

pub use file::ScenarioFile;
pub(crate) use file::{did_you_mean, raw_error};
pub use integrator::{
    AUTO_IMPLICIT, DEFAULT_TOLERANCE, FIXED_STEP_NEWTON_TOLERANCE, MAX_NEWTON_TOLERANCE,
    NEWTON_KAPPA, RawMethod, RawStep, StepChoice, derived_newton_tolerance,
};

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use toml::Value;

use crate::integrate::{MethodKind, Stepping};
use crate::math::Real;
use crate::model::stability::StabilityBounds;
use crate::model::{Bobbin, Model};
use crate::names::Named;
use crate::run::RunPlan;
use crate::run::estimate::EstimateMethod;
use crate::run::record::MetricsSettings;
use keys::{Default, Key, ValueKind};

pub use bobbin::RawBobbin;
pub use forces::RawForce;
pub use integrator::RawIntegrator;
pub use metrics::RawMetrics;
pub use output::{McapCodec, McapSettings, RawOutput};
pub use run::RawRun;
pub use spacecraft::RawSpacecraft;
pub use thread::RawThread;

/// The version of what a run computes and writes; part of every `run_id`,
/// so a directory written by a binary of another version is not resumed or
/// merged with this one's runs. It changes whenever a run's outputs would:
/// the model's equations, the methods' arithmetic, the files' contents
/// (`tests/outputs.rs` refuses to bless changed outputs under unchanged ids).
///
/// 2: the implicit methods' results since 0.1.0 (adaptive steps, the
/// chain's Schur complements by LU solves, the first guesses after a
/// descent) and the outputs' new columns. 3: the chain solved from both
/// ends (the implicit methods' round-off). 4: summary.parquet's
/// `method_run` column (`integrator.method = "auto"`). 5: the
/// `integrator.error_norm` column of summary.parquet. 6:
/// `integrator.tolerance` states the run's global error, each step held
/// to a hundredth of it (the default's runs are bitwise 5's; a tolerance
/// given by hand is another run). 7: the chain's solves by the pivots' LU
/// factors (the implicit methods' results; RK4's are bitwise 6's). 8: a
/// fixed step's error estimate against a half and a quarter of the step;
/// `bobbin.phi`'s rates by jets (to rounding); a non-finite result ends a
/// run diverged; the summary's column notes. 9: a stage whose first Newton
/// update is far from the tolerance is refactored at its first iterate
/// (the implicit methods' results, at the Newton tolerance's level; RK4's
/// are bitwise 8's); the run id without the output file settings; the
/// time series' `steps_done` and the summary's `dv_node` (were `steps` and
/// `node`). 10: a run whose error estimate misses its tolerance is redone
/// or probed (`run.redo`) and may end `inaccurate` or `unresolved`; the
/// summary's `tolerance_run`, `*_spread` and `whip_index` columns (the
/// time series of runs without an estimate are bitwise 9's). 11: the
/// summary's `payout_speed_max` and `payout_speed_final` (the runs are
/// bitwise 10's). 12: `integrator.newton_tolerance` derived from
/// `integrator.tolerance` at adaptive steps (1e-10 at the default), the spin
/// rate in Newton's convergence test, the iteration matrix's transverse
/// stiffness at the step's start tension. 13: the links paid out at a
/// descent at the old boundary link's tension in the iteration matrix (the
/// implicit methods' results, at the Newton tolerance's level); the samples'
/// interpolant by precomputed weights and the wound nodes placed by the
/// angle-difference identity (the samples of runs on `integrator.bobbin_nodes
/// = "law"`, to rounding). 14: `run.error_estimate = "auto"` by default:
/// sdirk2 and sdirk3 runs at adaptive steps carry their global error (the
/// summary's estimate columns filled in, `error_estimate` the method's
/// name) and are redone or marked where it misses; the runs themselves
/// are bitwise 13's. 15: `"auto"` at adaptive steps that cannot carry the
/// error (a dynamic reel, say) estimates it against companions where the
/// blade whips (`error_estimate = "when_whipping"`).
pub const MODEL_VERSION: &str = "unspool-model-15";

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
    /// A value of scenario `file` refused at `key`, which the `--set`
    /// `argument` (as typed) gave it: the message names the argument.
    #[error("{argument}: {key}: {reason}")]
    FromSet {
        argument: String,
        file: PathBuf,
        key: String,
        reason: String,
    },
}

/// The raw form of a scenario file: exactly its TOML keys, each table's
/// struct from its module. After validation every default is filled in:
/// the resolved scenario.
#[derive(Debug, Clone, Default, PartialEq, Deserialize, Serialize)]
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

/// The top-level keys.
const TOP: &[Key] = &[
    Key {
        path: "name",
        ..Key::new(
            ValueKind::Text,
            "-",
            Default::Derived("file stem"),
            "scenario name; default output directory out/<name>",
        )
        .fixed()
    },
    Key {
        path: "description",
        ..Key::new(ValueKind::Text, "-", Default::Text(""), "free text").fixed()
    },
];

/// Every key of a scenario file, in the order they are documented.
pub fn all_keys() -> impl Iterator<Item = &'static Key> {
    TOP.iter()
        .chain(RawThread::KEYS)
        .chain(RawBobbin::KEYS)
        .chain(RawSpacecraft::KEYS)
        .chain(RawIntegrator::KEYS)
        .chain(RawRun::KEYS)
        .chain(RawOutput::KEYS)
        .chain(RawMetrics::KEYS)
        .chain(std::iter::once(&forces::CONSTANT))
        .chain(RawForce::KEYS)
}

/// One validated run: the model, how it is integrated, sampled and ended,
/// and how its metrics are taken.
#[derive(Debug, Clone)]
pub struct Scenario {
    pub name: String,
    pub description: String,
    pub model: Model,
    pub step_choice: StepChoice,
    /// The method and the timing of descent events.
    pub stepping: Stepping,
    pub allow_unstable: bool,
    /// Given end time [s], if any.
    pub end_time: Option<Real>,
    /// Simulated time between samples [s], as given.
    pub sample_interval: Real,
    /// A run planned for more steps × nodes is refused.
    pub max_node_steps: Real,
    /// How each run's global error is estimated (`run.error_estimate`;
    /// none when off or where `"auto"` has none).
    pub error_estimate: Option<EstimateMethod>,
    /// Whether a run whose error estimate misses its tolerance is integrated
    /// again at a tighter one (`run.redo`, with the estimate).
    pub redo: bool,
    /// Whether and how each run records `states.mcap`.
    pub mcap: Option<McapSettings>,
    /// Whether each run writes `nodes.parquet`.
    pub nodes_table: bool,
    pub metrics: MetricsSettings,
    pub bounds: StabilityBounds,
    pub plan: RunPlan,
    /// `integrator.method = "auto"`: the same scenario with RK4 at its
    /// stable step, which this run ([`AUTO_IMPLICIT`]) gives way to where
    /// its Newton iterations pass twice RK4's steps; `Err`, why RK4 was
    /// refused (this run then goes on whatever its work). `None` for a
    /// method named.
    pub rk4_alternative: Option<Result<Box<Scenario>, String>>,
    /// The swept keys and their values at this grid point.
    pub sweep_point: Vec<(String, Value)>,
    /// Every key's value as used (defaults filled in, the step as used).
    resolved: RawScenario,
}

/// Checks of one value against its key's definition, with the file and the
/// key path in every refusal. A value not given takes the key's default,
/// written back into the raw form (which so becomes the resolved scenario).
pub(crate) struct Checker<'a> {
    file: &'a Path,
}

impl Checker<'_> {
    pub(crate) fn fail(&self, key: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            file: self.file.to_path_buf(),
            key: key.to_string(),
            reason: reason.into(),
        }
    }

    /// A value that must be given (whatever the key's default says).
    pub(crate) fn required<T: Clone>(
        &self,
        key: &Key,
        value: &Option<T>,
    ) -> Result<T, ScenarioError> {
        value
            .clone()
            .ok_or_else(|| self.fail(key.path, "is required"))
    }

    /// `v` within the range of `kind`, a number kind (at `path`: a key, or
    /// an element of a list).
    pub(crate) fn in_range(
        &self,
        kind: ValueKind,
        path: &str,
        v: f64,
    ) -> Result<f64, ScenarioError> {
        let ValueKind::Number {
            min,
            exclusive,
            max,
        } = kind
        else {
            unreachable!("{path} is not a number key")
        };
        if !v.is_finite() {
            return Err(self.fail(path, format!("must be a finite number, got {v}")));
        }
        let low = min.is_some_and(|m| if exclusive { v <= m } else { v < m });
        let high = max.is_some_and(|m| v > m);
        if !(low || high) {
            return Ok(v);
        }
        Err(self.fail(
            path,
            match (min, max) {
                (Some(lo), Some(hi)) => format!("must be from {lo} to {hi}, got {v}"),
                (Some(lo), None) if exclusive => format!("must be > {lo}, got {v}"),
                (Some(lo), None) => format!("must be >= {lo}, got {v}"),
                (None, Some(hi)) => format!("must be <= {hi}, got {v}"),
                (None, None) => unreachable!("an unbounded number is out of range"),
            },
        ))
    }

    /// A number key: its default where not given, its range checked.
    pub(crate) fn number(&self, key: &Key, value: &mut Option<f64>) -> Result<f64, ScenarioError> {
        self.number_at(key, key.path, value)
    }

    /// [`number`](Self::number) for the key at `path` (an entry of an array of tables).
    pub(crate) fn number_at(
        &self,
        key: &Key,
        path: &str,
        value: &mut Option<f64>,
    ) -> Result<f64, ScenarioError> {
        let v = match (*value, key.default) {
            (Some(v), _) => v,
            (None, Default::Number(d)) => d,
            (None, _) => return Err(self.fail(path, "is required")),
        };
        *value = Some(v);
        self.in_range(key.kind, path, v)
    }

    /// A number key whose default `derived` the validator computes.
    pub(crate) fn number_or(
        &self,
        key: &Key,
        value: &mut Option<f64>,
        derived: f64,
    ) -> Result<f64, ScenarioError> {
        let v = *value.get_or_insert(derived);
        self.in_range(key.kind, key.path, v)
    }

    /// A number key without a default, checked when given.
    pub(crate) fn optional_number(
        &self,
        key: &Key,
        value: Option<f64>,
    ) -> Result<Option<f64>, ScenarioError> {
        value
            .map(|v| self.in_range(key.kind, key.path, v))
            .transpose()
    }

    /// An integer key: its default where not given, its range checked.
    pub(crate) fn integer(&self, key: &Key, value: &mut Option<i64>) -> Result<i64, ScenarioError> {
        let v = match (*value, key.default) {
            (Some(v), _) => v,
            (None, Default::Integer(d)) => d,
            (None, _) => return Err(self.fail(key.path, "is required")),
        };
        *value = Some(v);
        let ValueKind::Integer { min, max } = key.kind else {
            unreachable!("{} is not an integer key", key.path)
        };
        if (min..=max).contains(&v) {
            Ok(v)
        } else {
            Err(self.fail(key.path, format!("must be from {min} to {max}, got {v}")))
        }
    }

    /// A number key the scenario's other choices leave unused (rk4's
    /// Newton settings, a fixed step's tolerance): its range checked where
    /// given, then dropped from the resolved form, so that it neither
    /// splits a run id nor fills a summary column, and a sweep may set it
    /// for every point.
    pub(crate) fn unused_number(
        &self,
        key: &Key,
        value: &mut Option<f64>,
    ) -> Result<(), ScenarioError> {
        self.optional_number(key, value.take()).map(drop)
    }

    /// [`unused_number`](Self::unused_number) for an integer key.
    pub(crate) fn unused_integer(
        &self,
        key: &Key,
        value: &mut Option<i64>,
    ) -> Result<(), ScenarioError> {
        if value.is_some() {
            self.integer(key, value)?;
        }
        *value = None;
        Ok(())
    }

    /// A boolean key: its default where not given.
    pub(crate) fn flag(&self, key: &Key, value: &mut Option<bool>) -> Result<bool, ScenarioError> {
        match (*value, key.default) {
            (Some(v), _) | (None, Default::Bool(v)) => {
                *value = Some(v);
                Ok(v)
            }
            (None, _) => Err(self.fail(key.path, "is required")),
        }
    }

    /// A choice key: its default where not given.
    pub(crate) fn choice<T: Named>(
        &self,
        key: &Key,
        value: &mut Option<T>,
    ) -> Result<T, ScenarioError> {
        let v = match (*value, key.default) {
            (Some(v), _) => v,
            (None, Default::Name(name)) => {
                T::from_name(name).expect("a key's default is one of its choices")
            }
            (None, _) => return Err(self.fail(key.path, "is required")),
        };
        *value = Some(v);
        Ok(v)
    }

    /// Refuses `key` if it is given where the rest of the scenario does not use it.
    pub(crate) fn unused(&self, path: &str, given: bool, why: &str) -> Result<(), ScenarioError> {
        if given {
            Err(self.fail(path, format!("is not used by {why}")))
        } else {
            Ok(())
        }
    }
}

/// The longest name of a file or directory on the usual file systems [bytes].
const MAX_NAME_BYTES: usize = 255;

/// The spacing of `f64` values at `x`.
fn ulp(x: Real) -> Real {
    let x = x.abs();
    x.next_up() - x
}

/// Of the bobbin's radius and the links' rest length, the fraction that
/// positions must still resolve.
const RESOLUTION: Real = 1e-6;

/// Refuses a scene that `f64` cannot resolve: the model holds, its
/// arithmetic does not, and a run would end "completed" with noise.
/// - A link's force is `c·(ℓ − l0)` with `ℓ` from coordinates of size up to
///   `L + r`: its round-off `c·ulp(L + r)` above the scene's force scale
///   ([`Model::force_scale`]) leaves the forces the run integrates as noise
///   (sdirk2 on free unwinding at c = 1e13: 6 cm off the exact line, where
///   1e9 is 7e-10 m off).
/// - Forces that stretch the thread by `n·F/c` so far that its coordinates
///   no longer resolve the bobbin (`ulp` above [`RESOLUTION`] of `min(r, l0)`):
///   under a field of 1e200 m/s² the tip moved by less than its position's
///   spacing and stayed put.
fn conditioning(
    ck: &Checker<'_>,
    model: &Model,
    end_time: Option<Real>,
) -> Result<(), ScenarioError> {
    let (c, r) = (model.thread.stiffness, model.bobbin.radius);
    let extent = model.thread.length + r;
    let scale = model.force_scale(end_time);
    // each part checked on its own: the scale's max() would drop a NaN
    let (spin_pull, bobbin_pull) = (model.spin_pull(), model.bobbin_pull());
    if !(spin_pull.is_finite() && bobbin_pull.is_finite() && scale.is_finite()) {
        // the part that overflowed, by the key that makes it
        let (key, what) = if let (Some(sc), Some(f)) =
            (model.spacecraft.as_ref(), model.spin_pull_factors())
            && !spin_pull.is_finite()
        {
            let th = &model.thread;
            // the larger factor of the product that overflowed: the spin
            // squared, or the mass moment it pulls on (a length, a mass)
            let key = if !(sc.hub_offset + th.length).powi(2).is_finite() {
                if sc.hub_offset >= th.length {
                    RawSpacecraft::hub_offset.path
                } else {
                    RawThread::length.path
                }
            } else if f.spin_squared >= f.tip_moment + f.blade_moment {
                RawSpacecraft::spin_rate.path
            } else if f.tip_moment >= f.blade_moment {
                RawThread::tip_mass.path
            } else {
                RawThread::linear_density.path
            };
            (
                key,
                format!(
                    "the centrifugal pull at the root, spin_rate^2 x (tip_mass x (hub_offset + L) \
                     + linear_density x ((hub_offset + L)^2 - hub_offset^2) / 2), is {spin_pull} N \
                     with spin_rate = {:e} rad/s, tip_mass = {:e} kg, linear_density = {:e} kg/m, \
                     hub_offset = {:e} m, L = {:e} m",
                    sc.spin_rate, th.tip_mass, th.linear_density, sc.hub_offset, th.length
                ),
            )
        } else if !bobbin_pull.is_finite() {
            (
                "bobbin",
                format!(
                    "the bobbin's pull on a node, m x R x rate^2, is {bobbin_pull} N (R = {:e} m, \
                     the fastest rate {:e} rad/s)",
                    model.winding.outer_radius,
                    model.bobbin.law.max_rate()
                ),
            )
        } else {
            (
                "forces",
                format!("the scene's forces are {scale} N over the thread"),
            )
        };
        return Err(ck.fail(key, format!("{what}: beyond f64")));
    }
    let roundoff = c * ulp(extent);
    if roundoff > scale {
        return Err(ck.fail(
            RawThread::stiffness.path,
            format!(
                "c = {c:e} N/m: the links' force round-off c*ulp(L + r) = {roundoff:.2e} N exceeds \
                 the largest force of the scene, {scale:.2e} N (spin, the bobbin's pull, the \
                 [[forces]]): in f64 the run would integrate noise; use a stiffness below {:.1e} N/m",
                scale / ulp(extent)
            ),
        ));
    }
    let stretch = model.nodes() as Real * scale / c;
    let finest = r.min(model.l0);
    if ulp(extent + stretch) > RESOLUTION * finest {
        let strongest = model
            .forces
            .iter()
            .enumerate()
            .map(|(k, f)| (k, f.bound(model, end_time)))
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .filter(|&(_, bound)| bound >= scale);
        let key = match strongest {
            Some((k, _)) => format!("forces[{k}]"),
            None => RawThread::stiffness.path.to_string(),
        };
        return Err(ck.fail(
            &key,
            format!(
                "the scene's forces ({scale:.2e} N) stretch the thread by up to n*F/c = {stretch:.2e} m: \
                 at that size f64 positions are {:.2e} m apart, coarser than {RESOLUTION:e} of the \
                 bobbin's radius or a link ({finest:.2e} m); the run could not resolve its geometry",
                ulp(extent + stretch)
            ),
        ));
    }
    Ok(())
}

/// Validates one grid point's raw form (`sweep_point`: its swept keys and values).
fn validate(
    file: &Path,
    mut raw: RawScenario,
    sweep_point: Vec<(String, Value)>,
) -> Result<Scenario, ScenarioError> {
    let ck = Checker { file };
    let name = raw
        .name
        .get_or_insert_with(|| {
            file.file_stem()
                .map_or("scenario".into(), |s| s.to_string_lossy().into_owned())
        })
        .clone();
    if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
        return Err(ck.fail("name", format!("`{name}` cannot name an output directory")));
    }
    if let Some(c) = name.chars().find(|c| c.is_control()) {
        return Err(ck.fail(
            "name",
            format!("{name:?} holds a control character ({c:?}); a directory name cannot"),
        ));
    }
    if name.len() > MAX_NAME_BYTES {
        return Err(ck.fail(
            "name",
            format!(
                "is {} bytes long; a file name holds at most {MAX_NAME_BYTES}",
                name.len()
            ),
        ));
    }
    let description = raw.description.get_or_insert_with(String::new).clone();
    let th = raw
        .thread
        .as_mut()
        .ok_or_else(|| ck.fail("thread", "is required"))?;
    let thread = thread::validate(&ck, th)?;
    let bb = raw
        .bobbin
        .as_mut()
        .ok_or_else(|| ck.fail("bobbin", "is required"))?;
    let radius = ck.number(&RawBobbin::radius, &mut bb.radius)?;
    let winding = bobbin::winding(&ck, bb, radius, thread.length)?;
    let constants = forces::constants(&ck, &mut raw.constants)?;
    let spacecraft = raw
        .spacecraft
        .as_mut()
        .map(|sc| spacecraft::validate(&ck, sc, &constants))
        .transpose()?;
    let run = raw.run.get_or_insert_with(RawRun::default);
    let end_time = ck.optional_number(&RawRun::end_time, run.end_time)?;
    let release = run::release(&ck, run, end_time)?;
    let full_angle = if winding.pitch == 0.0 {
        thread.length / radius
    } else {
        winding.angle_of(thread.length)
    };
    let law = bobbin::law(&ck, bb, &constants, &winding, full_angle, end_time)?;
    let pitch = winding.pitch;
    let mut model = Model::new(thread, Bobbin { radius, pitch, law }, spacecraft);
    model.release = release;
    model.forces = forces::validate(&ck, &mut raw.forces, &constants, &model, end_time)?;
    model.energy_account = run::energy_account(&ck, run, &model)?;
    conditioning(&ck, &model, end_time)?;

    let (end, ends_fully_deployed) = run::end(&model, end_time, release)
        .map_err(|reason| ck.fail(RawRun::end_time.path, reason))?;
    let out = raw.output.get_or_insert_with(RawOutput::default);
    let (sample_interval, mcap, nodes_table) = output::validate(&ck, out)?;
    let metrics = metrics::validate(
        &ck,
        raw.metrics.get_or_insert_with(RawMetrics::default),
        model.nodes(),
    )?;
    let bounds = StabilityBounds::of(&model);
    let integration = integrator::validate(
        &ck,
        raw.integrator.get_or_insert_with(RawIntegrator::default),
        &model,
        &bounds,
        sample_interval,
        end,
    )?;
    let plan = RunPlan {
        steps: integration.steps,
        end_time: end,
        ends_fully_deployed,
    };
    let run = raw.run.as_mut().expect("filled in above");
    let auto = matches!(integration.choice, StepChoice::Auto);
    let max_node_steps = run::node_step_limit(&ck, run, &plan, auto, model.nodes())?;
    let error_estimate = run::error_estimate(
        &ck,
        run,
        &model,
        (&plan.steps, &integration.stepping),
        plan.sample_interval(),
    )?;
    let redo = run::redo(&ck, run, error_estimate.is_some())?;
    // the RK4 alternative of "auto": the resolved scenario, RK4's
    let rk4_alternative = (raw.integrator.as_ref().and_then(|i| i.method) == Some(RawMethod::Auto))
        .then(|| {
            let mut rk4 = raw.clone();
            rk4.integrator.as_mut().expect("filled in above").method =
                Some(RawMethod::Given(MethodKind::Rk4));
            validate(file, rk4, sweep_point.clone())
                .map(Box::new)
                .map_err(|e| e.to_string())
        });
    Ok(Scenario {
        name,
        description,
        model,
        step_choice: integration.choice,
        stepping: integration.stepping,
        allow_unstable: integration.allow_unstable,
        end_time,
        sample_interval,
        max_node_steps,
        error_estimate,
        redo,
        mcap,
        nodes_table,
        metrics,
        bounds,
        plan,
        rk4_alternative,
        sweep_point,
        resolved: raw,
    })
}

impl Scenario {
    /// With `run.error_estimate`'s companions, the runs it estimates its
    /// error against (their steps and methods, no estimate of their own),
    /// to be run: their resolved form and run id stay the run's.
    pub fn companion_runs(&self) -> Vec<Scenario> {
        let companions = self.error_estimate.as_ref().map(EstimateMethod::companions);
        companions
            .unwrap_or_default()
            .iter()
            .map(|companion| {
                let mut run = self.clone();
                run.plan.steps = companion.steps;
                run.stepping = companion.stepping;
                run.error_estimate = None;
                run.rk4_alternative = None;
                run
            })
            .collect()
    }

    /// An `integrator.method = "auto"` scenario as its implicit method
    /// alone, whatever its work (its own id and resolved form).
    pub fn without_method_choice(&self) -> Scenario {
        Scenario {
            rk4_alternative: None,
            ..self.clone()
        }
    }

    /// The scenario with every value resolved (defaults filled in, the step
    /// as used), in raw form.
    pub fn resolved(&self) -> &RawScenario {
        &self.resolved
    }

    /// `integrator.method` as given (or by default): a method, or "auto".
    pub fn method(&self) -> RawMethod {
        self.resolved
            .integrator
            .as_ref()
            .and_then(|i| i.method)
            .expect("validation fills integrator.method in")
    }

    /// The resolved scenario as TOML text (written into every output's metadata).
    pub fn resolved_toml(&self) -> String {
        toml::to_string(&self.resolved).expect("a resolved scenario always serialises")
    }

    /// The resolved value of `key` (`None` where it does not apply: a key of
    /// a table that is not there, or an option the run does not use).
    pub fn value_of(&self, key: &Key) -> Option<Value> {
        let mut value = Value::try_from(&self.resolved).ok()?;
        for part in key.path.split('.') {
            value = value.as_table_mut()?.remove(part)?;
        }
        Some(value)
    }

    /// The `[constants]` as `name=value`, comma-separated in name order
    /// ("" for none).
    pub fn constants_text(&self) -> String {
        self.resolved
            .constants
            .iter()
            .flatten()
            .map(|(name, value)| format!("{name}={value}"))
            .collect::<Vec<_>>()
            .join(",")
    }

    /// The `[[forces]]` kinds, comma-separated ("" for none).
    pub fn force_kinds(&self) -> String {
        self.model
            .forces
            .iter()
            .map(|f| f.kind().name())
            .collect::<Vec<_>>()
            .join(",")
    }

    /// A stable id: a hash of the resolved parameters (not the name or
    /// description, nor which files the run writes: the physics and the
    /// integrator) and [`MODEL_VERSION`].
    pub fn run_id(&self) -> String {
        let mut params = self.resolved.clone();
        params.name = None;
        params.description = None;
        params.output = params.output.as_ref().map(RawOutput::identity);
        let text = toml::to_string(&params).expect("a resolved scenario always serialises");
        let digest = Sha256::new()
            .chain_update(MODEL_VERSION.as_bytes())
            .chain_update([0u8])
            .chain_update(text.as_bytes())
            .finalize();
        digest[..6].iter().map(|b| format!("{b:02x}")).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_key_has_one_path_and_a_default_it_can_take() {
        let keys: Vec<&Key> = all_keys().collect();
        for (i, k) in keys.iter().enumerate() {
            assert!(
                keys[..i].iter().all(|other| other.path != k.path),
                "{} twice",
                k.path
            );
            if let (ValueKind::Choice(names), Default::Name(name)) = (k.kind, k.default) {
                assert!(names.contains(&name), "{}: default {name}", k.path);
            }
            match (k.kind, k.default) {
                (ValueKind::Number { .. }, Default::Number(_))
                | (ValueKind::Integer { .. }, Default::Integer(_))
                | (ValueKind::Boolean, Default::Bool(_))
                | (ValueKind::Choice(_) | ValueKind::ChoiceOrBoolean(_), Default::Name(_))
                | (ValueKind::Text, Default::Text(_))
                | (ValueKind::SecondsOrAuto, Default::Name("auto"))
                | (_, Default::Required | Default::RequiredWhen(_) | Default::Derived(_)) => {}
                (kind, default) => panic!("{}: a {kind:?} key with default {default:?}", k.path),
            }
            assert!(
                !k.summary || k.sweepable,
                "{}: a column needs a parameter",
                k.path
            );
        }
    }
}

//! Speed against accuracy: a ladder of settings run against a reference,
//! each scored by its CPU time and by its error in what users read off a run
//! (`Δυ(t)`, the final spin rate, the oscillation amplitude, the angular
//! momentum drift). Format-agnostic: `output` writes the rows.

use std::path::Path;
use std::sync::atomic::AtomicBool;

use rayon::prelude::*;

use crate::batch::sweep::SweepError;
use crate::batch::{Run, pool};
use crate::math::Real;
use crate::model::metrics::compare_series;
use crate::run::Status;
use crate::run::record::Summary;
use crate::scenario::{Scenario, ScenarioError, ScenarioFile};

/// One setting of the ladder, run and compared with the reference.
#[derive(Debug, Clone)]
pub struct Rung {
    pub run_id: String,
    pub scenario: Scenario,
    pub summary: Summary,
    /// Whether this is the reference run.
    pub reference: bool,
    /// The comparison with the reference (`None` if either run did not complete).
    pub error: Option<RungError>,
    /// Reference wall time over this run's.
    pub speedup: Option<Real>,
    /// Whether no other completed rung is both as fast and as accurate (in
    /// `Δυ` RMS), and strictly better in one of them.
    pub pareto: bool,
}

/// A rung's error against the reference.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct RungError {
    /// RMS of `Δυ(t) − Δυ_ref(t)` over the run's samples where both are defined
    /// (the reference interpolated linearly to the run's sample times) [deg].
    pub dv_rms_deg: Real,
    /// The largest `|Δυ(t) − Δυ_ref(t)|` over those samples [deg].
    pub dv_max_deg: Real,
    /// Samples compared.
    pub samples: usize,
    /// `|Ω_final − Ω_final,ref| / Ω_final,ref` (with a spacecraft).
    pub spin_rate_final_rel: Option<Real>,
    /// `|dv_amp_max − dv_amp_max,ref|` [deg].
    pub dv_amp_max_deg: Option<Real>,
}

/// A study as asked: the `--vary` lists, the reference's keys, and the
/// overrides of every run, turned into the overrides of the ladder and of
/// the reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Request {
    /// The overrides of the ladder: `--set` and each `--vary` as a sweep list.
    pub ladder: Vec<String>,
    /// The overrides of the reference: `--set`, each varied key at its
    /// reference value, then `--reference`.
    pub reference: Vec<String>,
}

impl Request {
    /// The request of `--vary KEY=V1,V2,...` (each), `--reference KEY=VALUE`
    /// and `--set KEY=VALUE`. A varied key the reference does not name takes
    /// its default reference value: `rk4` for the method, end-of-step
    /// descents, the auto step when the method is varied (else the smallest
    /// step listed), the largest stiffness and node count listed, else the
    /// first value listed.
    pub fn new(
        vary: &[String],
        reference: &[String],
        set: &[String],
    ) -> Result<Request, ScenarioError> {
        let varied: Vec<(String, Vec<String>)> = vary
            .iter()
            .map(|v| vary_override(v))
            .collect::<Result<_, _>>()?;
        let mut ladder = set.to_vec();
        ladder.extend(
            varied
                .iter()
                .map(|(k, values)| format!("sweep.{k}=[{}]", values.join(", "))),
        );
        let method_varied = varied.iter().any(|(k, _)| k == "integrator.method");
        let mut reference_overrides = set.to_vec();
        for (key, values) in &varied {
            if !reference
                .iter()
                .any(|r| r.split('=').next().map(str::trim) == Some(key))
            {
                reference_overrides.push(format!(
                    "{key}={}",
                    default_reference(key, values, method_varied)
                ));
            }
        }
        // the reference is what errors are measured against: no estimate of
        // its own unless asked for
        reference_overrides.push("run.error_estimate=false".into());
        reference_overrides.extend(reference.iter().cloned());
        Ok(Request {
            ladder,
            reference: reference_overrides,
        })
    }

    /// The ladder and the reference of the scenario at `path`; the reference
    /// must be a single run.
    pub fn load(&self, path: &Path) -> Result<(Vec<Scenario>, Scenario), ScenarioError> {
        let ladder = ScenarioFile::load(path, &self.ladder)?.expand()?;
        let mut references = ScenarioFile::load(path, &self.reference)?.expand()?;
        if references.len() != 1 {
            return Err(ScenarioError::Override {
                argument: format!("--reference {}", self.reference.join(" --reference ")),
                reason: format!(
                    "the reference is {} runs: the scenario sweeps {}; fix those keys with --set or --reference",
                    references.len(),
                    references[0]
                        .sweep_point
                        .iter()
                        .map(|(k, _)| k.as_str())
                        .collect::<Vec<_>>()
                        .join(", ")
                ),
            });
        }
        Ok((ladder, references.remove(0)))
    }
}

/// A `--vary KEY=V1,V2` as the key and its values as TOML (each value a
/// number or boolean if it parses as one, else a string).
fn vary_override(vary: &str) -> Result<(String, Vec<String>), ScenarioError> {
    let refused = |reason: &str| ScenarioError::Override {
        argument: format!("--vary {vary}"),
        reason: reason.into(),
    };
    let (key, values) = vary
        .split_once('=')
        .ok_or_else(|| refused("expected KEY=V1,V2,..."))?;
    let values: Vec<String> = values
        .split(',')
        .map(|v| v.trim())
        .filter(|v| !v.is_empty())
        .map(|v| {
            if v.parse::<f64>().is_ok() || v == "true" || v == "false" {
                v.to_string()
            } else {
                format!("\"{v}\"")
            }
        })
        .collect();
    if values.is_empty() {
        return Err(refused("no values"));
    }
    Ok((key.trim().to_string(), values))
}

/// The reference's value of a varied key when the user names none.
fn default_reference(key: &str, values: &[String], method_varied: bool) -> String {
    let numbers = || values.iter().filter_map(|v| v.parse::<f64>().ok());
    let pick = |best: Option<f64>| best.map_or_else(|| values[0].clone(), |v| format!("{v:e}"));
    match key {
        "integrator.method" => "\"rk4\"".into(),
        "integrator.descent_events" => "\"end_of_step\"".into(),
        "integrator.step" if method_varied => "\"auto\"".into(),
        "integrator.step" => pick(numbers().reduce(f64::min)),
        "thread.nodes" => numbers()
            .reduce(f64::max)
            .map_or_else(|| values[0].clone(), |v| format!("{}", v as i64)),
        "thread.stiffness" => pick(numbers().reduce(f64::max)),
        _ => values[0].clone(),
    }
}

/// Runs `reference` and every one of `ladder` (the reference first, one run
/// per worker of `workers`), and scores each against the reference. A
/// ladder entry with the reference's `run_id` is the reference.
pub fn run(
    ladder: &[Scenario],
    reference: &Scenario,
    workers: usize,
    stop: &AtomicBool,
) -> Result<Vec<Rung>, SweepError> {
    let reference_id = reference.run_id();
    let mut jobs: Vec<(&Scenario, bool)> = vec![(reference, true)];
    jobs.extend(
        ladder
            .iter()
            .filter(|s| s.run_id() != reference_id)
            .map(|s| (s, false)),
    );
    let results: Vec<(Summary, Vec<(Real, Real)>)> = pool(workers)?.install(|| {
        jobs.par_iter()
            .map(|(scenario, _)| {
                let report = Run::new(scenario).execute(&mut [], stop);
                (report.summary, report.record.dv_deg)
            })
            .collect()
    });
    let (reference_summary, reference_rows) = &results[0];
    let reference_completed = reference_summary.status == Status::Completed;
    let mut rungs: Vec<Rung> = jobs
        .iter()
        .zip(&results)
        .map(|((scenario, is_reference), (summary, rows))| {
            let completed = summary.status == Status::Completed;
            let error = (completed && reference_completed)
                .then(|| compare_series(rows, reference_rows))
                .flatten()
                .map(|(dv_rms_deg, dv_max_deg, samples)| RungError {
                    dv_rms_deg,
                    dv_max_deg,
                    samples,
                    spin_rate_final_rel: summary
                        .spin_rate_final
                        .zip(reference_summary.spin_rate_final)
                        .map(|(w, w_ref)| ((w - w_ref) / w_ref).abs()),
                    dv_amp_max_deg: summary
                        .dv_amp_max_deg
                        .zip(reference_summary.dv_amp_max_deg)
                        .map(|(a, a_ref)| (a - a_ref).abs()),
                });
            Rung {
                run_id: scenario.run_id(),
                scenario: (*scenario).clone(),
                summary: summary.clone(),
                reference: *is_reference,
                error,
                speedup: (completed && summary.wall_s > 0.0)
                    .then(|| reference_summary.wall_s / summary.wall_s),
                pareto: false,
            }
        })
        .collect();
    mark_pareto(&mut rungs);
    Ok(rungs)
}

/// Marks the rungs on the (wall time, `Δυ` RMS error) Pareto front.
fn mark_pareto(rungs: &mut [Rung]) {
    let scored: Vec<Option<(Real, Real)>> = rungs
        .iter()
        .map(|r| r.error.map(|e| (r.summary.wall_s, e.dv_rms_deg)))
        .collect();
    for (i, rung) in rungs.iter_mut().enumerate() {
        let Some((time, err)) = scored[i] else {
            continue;
        };
        rung.pareto = !scored.iter().enumerate().any(|(j, other)| {
            j != i && other.is_some_and(|(t, e)| t <= time && e <= err && (t < time || e < err))
        });
    }
}

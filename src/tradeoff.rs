//! Speed against accuracy: a ladder of settings run against a reference,
//! each scored by its CPU time and by its error in what users read off a run
//! (`Δυ(t)`, the final spin rate, the oscillation amplitude, the angular
//! momentum drift). Format-agnostic: `output` writes the rows.

use std::sync::atomic::AtomicBool;

use rayon::prelude::*;

use crate::math::Real;
use crate::record::{Row, SampleLog, Summary};
use crate::runner::{Observer, Simulation};
use crate::scenario::Scenario;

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
#[derive(Debug, Clone, Copy, PartialEq)]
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

/// `Δυ` of `run` against `reference` on the run's sample times.
pub fn compare_dv(run: &[Row], reference: &[Row]) -> Option<(Real, Real, usize)> {
    let reference: Vec<(Real, Real)> = reference
        .iter()
        .filter_map(|r| r.dv_deg.map(|a| (r.t, a)))
        .collect();
    let (mut sum_sq, mut max, mut count) = (0.0, 0.0 as Real, 0usize);
    let mut k = 0;
    for row in run {
        let Some(dv) = row.dv_deg else { continue };
        while k + 1 < reference.len() && reference[k + 1].0 < row.t {
            k += 1;
        }
        let Some(&(t0, a0)) = reference.get(k) else {
            break;
        };
        let Some(&(t1, a1)) = reference.get(k + 1) else {
            // the last reference sample: compare only at its own time
            if (row.t - t0).abs() <= 1e-9 * t0.abs().max(1.0) {
                let e = dv - a0;
                sum_sq += e * e;
                max = max.max(e.abs());
                count += 1;
            }
            continue;
        };
        if row.t < t0 || row.t > t1 {
            continue;
        }
        let reference_dv = a0 + (a1 - a0) * (row.t - t0) / (t1 - t0);
        let e = dv - reference_dv;
        sum_sq += e * e;
        max = max.max(e.abs());
        count += 1;
    }
    (count > 0).then(|| ((sum_sq / count as Real).sqrt(), max, count))
}

/// Runs `reference` and every one of `ladder` (the reference first, one run
/// per thread of the current rayon pool), and scores each against the
/// reference. A ladder entry with the reference's `run_id` is the reference.
pub fn run(ladder: &[Scenario], reference: &Scenario, stop: &AtomicBool) -> Vec<Rung> {
    let reference_id = reference.run_id();
    let mut jobs: Vec<(&Scenario, bool)> = vec![(reference, true)];
    jobs.extend(
        ladder
            .iter()
            .filter(|s| s.run_id() != reference_id)
            .map(|s| (s, false)),
    );
    let results: Vec<(Summary, Vec<Row>)> = jobs
        .par_iter()
        .map(|(scenario, _)| simulate(scenario, stop))
        .collect();
    let (reference_summary, reference_rows) = &results[0];
    let reference_completed = reference_summary.status == "completed";
    let mut rungs: Vec<Rung> = jobs
        .iter()
        .zip(&results)
        .map(|((scenario, is_reference), (summary, rows))| {
            let completed = summary.status == "completed";
            let error = (completed && reference_completed)
                .then(|| compare_dv(rows, reference_rows))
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
    rungs
}

fn simulate(scenario: &Scenario, stop: &AtomicBool) -> (Summary, Vec<Row>) {
    let mut log = SampleLog::default();
    let outcome = {
        let mut observers: Vec<&mut dyn Observer> = vec![&mut log];
        Simulation::new(
            &scenario.model,
            scenario.stepping,
            scenario.metrics_node - 1,
        )
        .run(&scenario.plan, &mut observers, stop)
    };
    (Summary::of(scenario, &log, &outcome), log.rows)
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

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: Real, dv: Option<Real>) -> Row {
        Row {
            t,
            step: 0,
            phi: 0.0,
            deployed_length: 0.0,
            descended: 1,
            spin_rate: None,
            spin_rate_eq18: None,
            spin_angle: None,
            torque: None,
            dv_deg: dv,
            lag_deg: None,
            angmom: None,
            angmom_drift: None,
            tip: [0.0; 3],
            boundary_tension: 0.0,
            max_offline: 0.0,
        }
    }

    #[test]
    fn dv_error_interpolates_the_reference_at_the_run_times() {
        // reference Δυ = 2t sampled every 0.1 s; a run at 0.25-s samples of 2t + 0.5
        let reference: Vec<Row> = (0..=10)
            .map(|k| row(k as Real * 0.1, Some(0.2 * k as Real)))
            .collect();
        let run: Vec<Row> = (0..=4)
            .map(|k| row(k as Real * 0.25, Some(0.5 * k as Real + 0.5)))
            .collect();
        let (rms, max, n) = compare_dv(&run, &reference).unwrap();
        assert_eq!(n, 5);
        assert!((rms - 0.5).abs() < 1e-12 && (max - 0.5).abs() < 1e-12);
        // samples without a Δυ are skipped
        let partial = vec![row(0.0, None), row(0.5, Some(1.0))];
        assert_eq!(compare_dv(&partial, &reference).unwrap().2, 1);
    }
}

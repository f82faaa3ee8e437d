//! `unspool plan`: what a grid will cost before it runs — steps and
//! node-steps per run, CPU time from a short calibration on this machine,
//! output size, and the wall time on `jobs` workers.

use crate::batch::bench::step_cost;
use crate::math::Real;
use crate::scenario::Scenario;

/// A grid that would run longer than this [s] on the chosen workers is warned
/// about: 12 h, one night.
pub const WALL_LIMIT_S: Real = 12.0 * 3600.0;

/// A grid that would write more than this [bytes] is warned about: 50 GB.
pub const OUTPUT_LIMIT_BYTES: Real = 50e9;

/// Bytes per `timeseries.parquet` row, measured on the bundled scenarios
/// (1 665 375 B for 14 287 rows, zstd): an estimate, the real size depends
/// on how well the columns compress.
pub const BYTES_PER_SAMPLE: Real = 120.0;

/// Bytes per run besides its samples (its summary row, marker, Parquet footers).
pub const BYTES_PER_RUN: Real = 20e3;

/// The estimate of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunEstimate {
    pub run_id: String,
    pub steps: u64,
    pub node_steps: u64,
    /// Calibrated cost [ns per node-step].
    pub ns_per_node_step: Real,
    /// Estimated CPU time [s].
    pub cpu_s: Real,
    /// Estimated output [bytes].
    pub output_bytes: Real,
}

/// The estimate of a grid.
#[derive(Debug, Clone, PartialEq)]
pub struct GridEstimate {
    pub runs: Vec<RunEstimate>,
    pub jobs: usize,
    /// Sum of the runs' CPU time [s].
    pub cpu_s: Real,
    /// Wall time on `jobs` workers, longest runs first [s].
    pub wall_s: Real,
    pub output_bytes: Real,
    /// What exceeds [`WALL_LIMIT_S`] or [`OUTPUT_LIMIT_BYTES`].
    pub warnings: Vec<String>,
}

/// Calibrates the cost per node-step once per node count and frame (the cost
/// depends on both, and on the deployed fraction: it is averaged over 10 %,
/// 50 % and 90 %), then estimates every run.
pub fn estimate(scenarios: &[Scenario], jobs: usize) -> GridEstimate {
    let mut calibrated: Vec<((usize, bool, &str), Real)> = Vec::new();
    let runs: Vec<RunEstimate> = scenarios
        .iter()
        .map(|s| {
            let key = (
                s.model.nodes(),
                s.model.spacecraft.is_some(),
                s.stepping.method.kind().name(),
            );
            let ns = match calibrated.iter().find(|(k, _)| *k == key) {
                Some(&(_, ns)) => ns,
                None => {
                    let ns = [0.1, 0.5, 0.9]
                        .iter()
                        .map(|&f| step_cost(s, f, 3_000_000, 1).cpu_ns)
                        .sum::<Real>()
                        / 3.0;
                    calibrated.push((key, ns));
                    ns
                }
            };
            let steps = s.plan.expected_steps(0.0);
            let node_steps = steps * s.model.nodes() as u64;
            let samples = (s.plan.end_time / s.plan.sample_interval()).floor() + 2.0;
            RunEstimate {
                run_id: s.run_id(),
                steps,
                node_steps,
                ns_per_node_step: ns,
                cpu_s: node_steps as Real * ns * 1e-9,
                output_bytes: samples * BYTES_PER_SAMPLE + BYTES_PER_RUN,
            }
        })
        .collect();
    let cpu_s = runs.iter().map(|r| r.cpu_s).sum();
    let output_bytes = runs.iter().map(|r| r.output_bytes).sum();
    let wall_s = longest_first_makespan(runs.iter().map(|r| r.cpu_s).collect(), jobs);
    let mut warnings = Vec::new();
    if wall_s > WALL_LIMIT_S {
        warnings.push(format!(
            "the grid would take about {:.1} h on {jobs} worker(s), more than the {:.0} h of a night",
            wall_s / 3600.0,
            WALL_LIMIT_S / 3600.0
        ));
    }
    if output_bytes > OUTPUT_LIMIT_BYTES {
        warnings.push(format!(
            "the grid would write about {:.1} GB, more than {:.0} GB; raise output.sample_interval",
            output_bytes / 1e9,
            OUTPUT_LIMIT_BYTES / 1e9
        ));
    }
    GridEstimate {
        runs,
        jobs,
        cpu_s,
        wall_s,
        output_bytes,
        warnings,
    }
}

/// Wall time of running `costs` [s] on `jobs` workers, each run given to the
/// first free worker in descending order of cost (what the runner does).
fn longest_first_makespan(mut costs: Vec<Real>, jobs: usize) -> Real {
    costs.sort_by(|a, b| b.total_cmp(a));
    let mut workers = vec![0.0 as Real; jobs.max(1)];
    for c in costs {
        let free = workers
            .iter_mut()
            .min_by(|a, b| a.total_cmp(b))
            .expect("at least one worker");
        *free += c;
    }
    workers.into_iter().fold(0.0, Real::max)
}

#[cfg(test)]
mod tests {
    use super::longest_first_makespan;

    #[test]
    fn makespan_of_longest_first() {
        assert_eq!(longest_first_makespan(vec![3.0, 1.0, 1.0, 1.0], 2), 3.0);
        assert_eq!(longest_first_makespan(vec![2.0, 2.0, 2.0], 2), 4.0);
        assert_eq!(longest_first_makespan(vec![5.0, 1.0], 1), 6.0);
    }
}

//! Runs the points of a scenario grid in parallel (rayon, one run per core),
//! each with its observers, and writes their results.

use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;

use crate::output::tables::{SummaryRecord, write_summary, write_timeseries};
use crate::output::{OutputError, remove_partials};
use crate::record::{SampleLog, Summary};
use crate::runner::{Observer, ObserverError, Outcome, Sample, Simulation, Termination};
use crate::scenario::Scenario;

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Progress {
    /// A bar on the terminal (standard error).
    Bar,
    /// One plain line per finished run on standard error.
    Lines,
    /// Nothing.
    Quiet,
}

/// Why a sweep could not be carried out at all (a single run's failure is
/// recorded in its status instead).
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("grid points {first} and {second} resolve to the same parameters (run_id {run_id})")]
    DuplicateRun {
        first: usize,
        second: usize,
        run_id: String,
    },
    #[error("cannot start {jobs} worker threads: {message}")]
    Threads { jobs: usize, message: String },
    #[error(transparent)]
    Output(#[from] OutputError),
    #[error("cannot clean {path}: {source}")]
    Clean {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
}

/// The inputs of a sweep.
pub struct Sweep<'a> {
    /// The grid points, in grid order.
    pub scenarios: &'a [Scenario],
    /// Output directory.
    pub out_dir: &'a Path,
    /// Worker threads (`None`: all cores).
    pub jobs: Option<usize>,
    pub progress: Progress,
    /// The scenario file's text and the overrides, for the summary's metadata.
    pub source: &'a str,
    pub overrides: &'a [String],
}

/// Advances a progress bar by node-steps at every sample.
struct ProgressObserver<'a> {
    bar: &'a ProgressBar,
    nodes: u64,
    last_step: u64,
}

impl Observer for ProgressObserver<'_> {
    fn on_sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        self.bar.inc((s.step - self.last_step) * self.nodes);
        self.last_step = s.step;
        Ok(())
    }
}

/// Runs one grid point into `out_dir/runs/<run_id>/` and returns its summary.
fn run_one(
    scenario: &Scenario,
    run_id: &str,
    out_dir: &Path,
    bar: &ProgressBar,
    stop: &AtomicBool,
) -> Summary {
    let model = &scenario.model;
    let mut log = SampleLog::default();
    let mut progress = ProgressObserver {
        bar,
        nodes: model.nodes() as u64,
        last_step: 0,
    };
    let simulated = std::panic::catch_unwind(AssertUnwindSafe(|| {
        Simulation::new(model, scenario.metrics_node - 1).run(
            &scenario.plan,
            &mut [&mut log, &mut progress],
            stop,
        )
    }));
    let outcome = match simulated {
        Ok(outcome) => outcome,
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".into());
            Outcome {
                termination: Termination::Panicked { message },
                t_end: log.rows.last().map_or(0.0, |r| r.t),
                steps: log.rows.last().map_or(0, |r| r.step),
                descents: 0,
                wall: Default::default(),
                angular_momentum: None,
            }
        }
    };
    let mut summary = Summary::of(scenario, &log, &outcome);
    let path = out_dir.join("runs").join(run_id).join("timeseries.parquet");
    if let Err(e) = write_timeseries(&path, scenario, run_id, &log.rows) {
        summary.status = "error".into();
        summary.message = format!("{e}; the run itself: {}", summary.message);
    }
    summary
}

fn progress_bar(progress: Progress, total_node_steps: u64) -> ProgressBar {
    match progress {
        Progress::Bar => {
            let bar =
                ProgressBar::with_draw_target(Some(total_node_steps), ProgressDrawTarget::stderr());
            bar.set_style(
                ProgressStyle::with_template(
                    "{elapsed_precise} [{bar:40}] {percent:>3}% node-steps, ETA {eta} {msg}",
                )
                .expect("a valid template")
                .progress_chars("=> "),
            );
            bar
        }
        Progress::Lines | Progress::Quiet => ProgressBar::hidden(),
    }
}

/// Runs every grid point and writes `summary.parquet`; returns the records in
/// grid order. The longest runs start first.
pub fn execute(sweep: &Sweep<'_>, stop: &AtomicBool) -> Result<Vec<SummaryRecord>, SweepError> {
    let run_ids: Vec<String> = sweep.scenarios.iter().map(Scenario::run_id).collect();
    for (i, id) in run_ids.iter().enumerate() {
        if let Some(j) = run_ids[..i].iter().position(|other| other == id) {
            return Err(SweepError::DuplicateRun {
                first: j,
                second: i,
                run_id: id.clone(),
            });
        }
    }
    remove_partials(sweep.out_dir).map_err(|source| SweepError::Clean {
        path: sweep.out_dir.to_path_buf(),
        source,
    })?;
    let cost = |s: &Scenario| s.plan.steps() * s.model.nodes() as u64;
    let mut order: Vec<usize> = (0..sweep.scenarios.len()).collect();
    order.sort_by_key(|&i| std::cmp::Reverse(cost(&sweep.scenarios[i])));
    let bar = progress_bar(sweep.progress, sweep.scenarios.iter().map(cost).sum());
    let jobs = sweep
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs)
        .build()
        .map_err(|e| SweepError::Threads {
            jobs,
            message: e.to_string(),
        })?;
    let total = sweep.scenarios.len();
    let done = std::sync::atomic::AtomicUsize::new(0);
    let mut results: Vec<(usize, Summary)> = pool.install(|| {
        // par_bridge hands the runs out one at a time in `order`, so the
        // longest start first (a split range would start one worker mid-list).
        order
            .into_iter()
            .par_bridge()
            .map(|i| {
                let scenario = &sweep.scenarios[i];
                let summary = run_one(scenario, &run_ids[i], sweep.out_dir, &bar, stop);
                let finished = done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
                let line = format!(
                    "[{finished}/{total}] run {} {}: {} (t = {:.3} s, {} steps, {:.1} s wall)",
                    run_ids[i],
                    summary.status,
                    summary.message,
                    summary.t_end,
                    summary.steps,
                    summary.wall_s
                );
                match sweep.progress {
                    Progress::Bar => bar.println(line),
                    Progress::Lines => eprintln!("{line}"),
                    Progress::Quiet => {}
                }
                (i, summary)
            })
            .collect()
    });
    bar.finish_and_clear();
    results.sort_by_key(|(i, _)| *i);
    let records: Vec<SummaryRecord> = results
        .into_iter()
        .map(|(i, summary)| SummaryRecord {
            run_id: run_ids[i].clone(),
            scenario: sweep.scenarios[i].clone(),
            summary,
        })
        .collect();
    write_summary(
        &sweep.out_dir.join("summary.parquet"),
        &records,
        sweep.source,
        sweep.overrides,
    )?;
    Ok(records)
}

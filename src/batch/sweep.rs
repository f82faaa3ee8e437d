//! Runs the points of a scenario grid in parallel (rayon, one run per core,
//! longest first), each with its observers, into one directory layout that
//! shards share; skips runs already complete; merges the summaries.
//!
//! ```text
//! DIR/grid.toml                     the grid: scenario, source, run_ids in grid order
//! DIR/runs/<run_id>/timeseries.parquet
//! DIR/runs/<run_id>/summary.parquet  the run's row of the summary
//! DIR/runs/<run_id>/complete.toml    written last: the run is done (status inside)
//! DIR/summary.parquet               every run's row in grid order, once all are done
//! ```

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::batch::shard::Shard;
use crate::batch::{Run, pool, workers};
use crate::output::tables::{SummaryRecord, read_batches, write_batches, write_summary};
use crate::output::{AtomicFile, OutputError, remove_partials, run_sinks};
use crate::run::record::Summary;
use crate::run::{Observer, ObserverError, Sample, Status};
use crate::scenario::{MODEL_VERSION, Scenario};

/// How progress is shown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    /// An overall bar and a line per active run on the terminal (standard error).
    Bar,
    /// One plain line per finished run and a heartbeat every `Duration`, on standard error.
    Lines(Duration),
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
    #[error("{path}: {message}")]
    Layout { path: PathBuf, message: String },
}

/// The inputs of a sweep.
pub struct Sweep<'a> {
    /// The whole grid, in grid order.
    pub scenarios: &'a [Scenario],
    /// Output directory.
    pub out_dir: &'a Path,
    /// Worker threads (`None`: all cores).
    pub jobs: Option<NonZeroUsize>,
    pub progress: Progress,
    /// The scenario file's text and the overrides, for the summary's metadata.
    pub source: &'a str,
    pub overrides: &'a [String],
    /// Run only this shard's runs.
    pub shard: Option<Shard>,
    /// Rerun runs that are already complete.
    pub force: bool,
    /// Rerun runs that diverged or failed.
    pub retry_failed: bool,
}

/// `DIR/grid.toml`: what the directory is meant to hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GridFile {
    pub scenario: String,
    pub model_version: String,
    pub source: String,
    pub overrides: Vec<String>,
    /// Every run of the grid, in grid order.
    pub runs: Vec<String>,
}

/// `runs/<run_id>/complete.toml`, written after the run's other files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub run_id: String,
    pub status: Status,
    pub message: String,
}

/// What became of each run of a sweep.
#[derive(Debug, Clone, PartialEq)]
pub enum RunFate {
    /// Run now.
    Ran(Box<Summary>),
    /// Already done in the directory (its marker); not run again.
    Skipped(Marker),
    /// Another shard's.
    OtherShard,
    /// Not started: the sweep was stopped first.
    NotStarted,
}

/// The result of a sweep.
#[derive(Debug)]
pub struct SweepReport {
    /// Per grid point, in grid order: its run_id and fate.
    pub runs: Vec<(String, RunFate)>,
    /// The merge of the directory after the sweep.
    pub merge: MergeReport,
}

/// The result of merging a directory's runs into `summary.parquet`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct MergeReport {
    /// Runs of the grid with a completion marker.
    pub complete: usize,
    /// Runs of the grid without one.
    pub missing: Vec<String>,
    /// Run directories with a marker that are not in the grid (another scenario's).
    pub extra: Vec<String>,
    /// Run directories whose marker names another run_id (a copied directory).
    pub mismatched: Vec<String>,
    /// Runs whose status is not `completed`.
    pub failed: Vec<String>,
    /// Whether `summary.parquet` was written.
    pub written: bool,
}

fn layout_error(path: &Path, message: impl Into<String>) -> SweepError {
    SweepError::Layout {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn write_toml<T: Serialize>(path: &Path, value: &T) -> Result<(), SweepError> {
    let text = toml::to_string(value).map_err(|e| layout_error(path, e.to_string()))?;
    let mut file = AtomicFile::create(path)?;
    std::io::Write::write_all(file.writer(), text.as_bytes()).map_err(|source| {
        OutputError::Io {
            path: path.to_path_buf(),
            source,
        }
    })?;
    file.commit()?;
    Ok(())
}

fn read_toml<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<Option<T>, SweepError> {
    match std::fs::read_to_string(path) {
        Ok(text) => toml::from_str(&text)
            .map(Some)
            .map_err(|e| layout_error(path, format!("unreadable: {}", e.message()))),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(OutputError::Io {
            path: path.to_path_buf(),
            source,
        }
        .into()),
    }
}

fn run_dir(out_dir: &Path, run_id: &str) -> PathBuf {
    out_dir.join("runs").join(run_id)
}

fn marker_path(out_dir: &Path, run_id: &str) -> PathBuf {
    run_dir(out_dir, run_id).join("complete.toml")
}

/// Advances the progress display at every sample, by simulated time: the
/// overall bar counts each run's expected node-steps in proportion to the
/// time it has covered.
struct ProgressObserver<'a> {
    overall: &'a ProgressBar,
    run: &'a ProgressBar,
    /// The run's expected node-steps.
    cost: u64,
    /// What this run has added to the overall bar so far.
    counted: u64,
    end_time: f64,
    started: Instant,
    heartbeat: &'a Heartbeat,
}

/// The periodic progress line off a terminal.
struct Heartbeat {
    every: Option<Duration>,
    last: Mutex<Instant>,
    started: Instant,
    runs_done: AtomicUsize,
    runs_total: usize,
}

impl Heartbeat {
    fn beat(&self, overall: &ProgressBar) {
        let Some(every) = self.every else { return };
        let Ok(mut last) = self.last.try_lock() else {
            return;
        };
        if last.elapsed() < every {
            return;
        }
        *last = Instant::now();
        let fraction = overall.position() as f64 / overall.length().unwrap_or(1).max(1) as f64;
        eprintln!(
            "heartbeat: {}/{} runs done, {:.1} % of node-steps, {:.0} s elapsed",
            self.runs_done.load(Ordering::Relaxed),
            self.runs_total,
            100.0 * fraction,
            self.started.elapsed().as_secs_f64()
        );
    }
}

impl Observer for ProgressObserver<'_> {
    fn sample(&mut self, s: &Sample<'_>) -> Result<(), ObserverError> {
        let covered = (s.t / self.end_time).clamp(0.0, 1.0);
        let reached = (covered * self.cost as f64) as u64;
        self.overall.inc(reached.saturating_sub(self.counted));
        self.counted = self.counted.max(reached);
        let rate = s.step as f64 / self.started.elapsed().as_secs_f64().max(1e-9);
        self.run.set_message(format!(
            "t = {:.2}/{:.2} s, {:.2e} steps/s",
            s.t, self.end_time, rate
        ));
        self.heartbeat.beat(self.overall);
        Ok(())
    }
}

/// The expected cost of a run [node-steps], for the order and the progress.
fn cost(scenario: &Scenario) -> u64 {
    scenario.plan.expected_steps(0.0) * scenario.model.nodes() as u64
}

/// Runs one grid point into `out_dir/runs/<run_id>/` and returns its summary.
fn run_one(
    scenario: &Scenario,
    run_id: &str,
    out_dir: &Path,
    bars: (&ProgressBar, &ProgressBar),
    heartbeat: &Heartbeat,
    stop: &AtomicBool,
) -> Summary {
    let mut progress = ProgressObserver {
        overall: bars.0,
        run: bars.1,
        cost: cost(scenario),
        counted: 0,
        end_time: scenario.plan.end_time,
        started: Instant::now(),
        heartbeat,
    };
    let mut sinks = run_sinks(scenario, run_id, &run_dir(out_dir, run_id));
    let mut observers: Vec<&mut dyn Observer> = vec![&mut progress];
    observers.extend(sinks.iter_mut().map(|s| &mut **s as &mut dyn Observer));
    Run::new(scenario).execute(&mut observers, stop).summary
}

/// Writes the run's summary row and then its completion marker; an
/// interrupted run gets no marker: it is not done, and a rerun runs it.
fn finish_run(
    sweep: &Sweep<'_>,
    scenario: &Scenario,
    run_id: &str,
    summary: &Summary,
) -> Result<(), SweepError> {
    let record = SummaryRecord {
        run_id: run_id.to_string(),
        scenario: scenario.clone(),
        summary: summary.clone(),
    };
    write_summary(
        &run_dir(sweep.out_dir, run_id).join("summary.parquet"),
        std::slice::from_ref(&record),
        sweep.source,
        sweep.overrides,
    )?;
    if summary.status == Status::Interrupted {
        return Ok(());
    }
    write_toml(
        &marker_path(sweep.out_dir, run_id),
        &Marker {
            run_id: run_id.to_string(),
            status: summary.status,
            message: summary.message.clone(),
        },
    )
}

fn bars(progress: Progress, total_node_steps: u64) -> (MultiProgress, ProgressBar) {
    let multi = MultiProgress::with_draw_target(match progress {
        Progress::Bar => ProgressDrawTarget::stderr(),
        _ => ProgressDrawTarget::hidden(),
    });
    let overall = multi.add(ProgressBar::new(total_node_steps));
    overall.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:40}] {percent:>3}% of node-steps, ETA {eta} {msg}",
        )
        .expect("a valid template")
        .progress_chars("=> "),
    );
    (multi, overall)
}

/// Runs the grid points this process owns that are not done yet, then merges
/// the directory. The longest runs start first.
pub fn execute(sweep: &Sweep<'_>, stop: &AtomicBool) -> Result<SweepReport, SweepError> {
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
    remove_partials(sweep.out_dir).map_err(|source| OutputError::Io {
        path: sweep.out_dir.to_path_buf(),
        source,
    })?;
    write_toml(
        &sweep.out_dir.join("grid.toml"),
        &GridFile {
            scenario: sweep.scenarios[0].name.clone(),
            model_version: MODEL_VERSION.to_string(),
            source: sweep.source.to_string(),
            overrides: sweep.overrides.to_vec(),
            runs: run_ids.clone(),
        },
    )?;

    // What to run: this shard's runs, less those already done.
    let mut fates: Vec<Option<RunFate>> = vec![None; run_ids.len()];
    let mut todo = Vec::new();
    for (i, id) in run_ids.iter().enumerate() {
        if sweep.shard.is_some_and(|s| !s.owns(id)) {
            fates[i] = Some(RunFate::OtherShard);
            continue;
        }
        let marker: Option<Marker> = read_toml(&marker_path(sweep.out_dir, id))?;
        match marker {
            Some(m)
                if m.run_id == *id
                    && !sweep.force
                    && (m.status == Status::Completed || !sweep.retry_failed) =>
            {
                fates[i] = Some(RunFate::Skipped(m));
            }
            Some(_) => {
                // rerun: the old marker goes first, so a crash leaves the run undone
                let path = marker_path(sweep.out_dir, id);
                std::fs::remove_file(&path).map_err(|source| OutputError::Io { path, source })?;
                todo.push(i);
            }
            None => todo.push(i),
        }
    }
    todo.sort_by_key(|&i| std::cmp::Reverse(cost(&sweep.scenarios[i])));

    let (multi, overall) = bars(
        sweep.progress,
        todo.iter().map(|&i| cost(&sweep.scenarios[i])).sum(),
    );
    let heartbeat = Heartbeat {
        every: match sweep.progress {
            Progress::Lines(every) => Some(every),
            _ => None,
        },
        last: Mutex::new(Instant::now()),
        started: Instant::now(),
        runs_done: AtomicUsize::new(0),
        runs_total: todo.len(),
    };
    let pool = pool(workers(sweep.jobs))?;
    let total = todo.len();
    let results: Vec<Option<Result<(usize, Summary), SweepError>>> = pool.install(|| {
        // par_bridge hands the runs out one at a time in cost order, so the
        // longest start first (a split range would start one worker mid-list).
        todo.into_iter()
            .par_bridge()
            .map(|i| {
                if stop.load(Ordering::Relaxed) {
                    return None;
                }
                let (scenario, id) = (&sweep.scenarios[i], &run_ids[i]);
                let bar = multi.add(ProgressBar::new_spinner());
                bar.set_prefix(id.clone());
                bar.set_style(
                    ProgressStyle::with_template("  run {prefix} {msg}").expect("a valid template"),
                );
                let summary = run_one(
                    scenario,
                    id,
                    sweep.out_dir,
                    (&overall, &bar),
                    &heartbeat,
                    stop,
                );
                bar.finish_and_clear();
                multi.remove(&bar);
                if let Err(e) = finish_run(sweep, scenario, id, &summary) {
                    return Some(Err(e));
                }
                let done = heartbeat.runs_done.fetch_add(1, Ordering::Relaxed) + 1;
                let line = format!(
                    "[{done}/{total}] run {id} {}: {} (t = {:.3} s, {} steps, {:.1} s wall)",
                    summary.status, summary.message, summary.t_end, summary.steps, summary.wall_s
                );
                match sweep.progress {
                    Progress::Bar => overall.println(line),
                    Progress::Lines(_) => eprintln!("{line}"),
                }
                Some(Ok((i, summary)))
            })
            .collect()
    });
    overall.finish_and_clear();
    for result in results.into_iter().flatten() {
        let (i, summary) = result?;
        fates[i] = Some(RunFate::Ran(Box::new(summary)));
    }
    for fate in &mut fates {
        fate.get_or_insert(RunFate::NotStarted);
    }
    let merge = merge(sweep.out_dir)?;
    Ok(SweepReport {
        runs: run_ids
            .into_iter()
            .zip(fates.into_iter().map(|f| f.expect("every run has a fate")))
            .collect(),
        merge,
    })
}

/// (Re)builds `DIR/summary.parquet` from `DIR/runs/*` in the order of
/// `DIR/grid.toml`, when every run of the grid is done; says which are missing,
/// which do not belong, and which failed.
pub fn merge(dir: &Path) -> Result<MergeReport, SweepError> {
    let grid_path = dir.join("grid.toml");
    let grid: GridFile = read_toml(&grid_path)?.ok_or_else(|| {
        layout_error(
            &grid_path,
            "not found: is this an `unspool run` output directory?",
        )
    })?;
    let mut report = MergeReport::default();
    let mut present = Vec::new();
    for id in &grid.runs {
        match read_toml::<Marker>(&marker_path(dir, id))? {
            Some(m) if m.run_id == *id => {
                if m.status != Status::Completed {
                    report.failed.push(id.clone());
                }
                present.push(id.clone());
            }
            Some(_) => report.mismatched.push(id.clone()),
            None => report.missing.push(id.clone()),
        }
    }
    report.complete = present.len();
    if let Ok(entries) = std::fs::read_dir(dir.join("runs")) {
        let mut extra: Vec<String> = entries
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter(|name| !grid.runs.contains(name) && marker_path(dir, name).exists())
            .collect();
        extra.sort();
        report.extra = extra;
    }
    if report.missing.is_empty() && report.mismatched.is_empty() {
        let mut schema = None;
        let mut batches = Vec::new();
        for id in &present {
            let (s, b) = read_batches(&run_dir(dir, id).join("summary.parquet"))?;
            schema.get_or_insert(s);
            batches.extend(b);
        }
        if let Some(schema) = schema {
            write_batches(
                &dir.join("summary.parquet"),
                schema,
                &batches,
                vec![
                    ("unspool.scenario".into(), grid.source.clone()),
                    ("unspool.overrides".into(), grid.overrides.join("\n")),
                ],
            )?;
            report.written = true;
        }
    } else {
        // an old summary would describe another grid or a partial one
        let stale = dir.join("summary.parquet");
        if stale.exists() {
            std::fs::remove_file(&stale).map_err(|source| OutputError::Io {
                path: stale,
                source,
            })?;
        }
    }
    Ok(report)
}

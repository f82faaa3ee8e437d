//! The `unspool` command: a thin layer over the library. Exit codes are
//! decided here alone (see [`ExitCode`]).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};

use std::time::Duration;

use unspool::output::tables::{
    columns_markdown, summary_columns, timeseries_columns, tradeoff_columns, write_table,
};
use unspool::record::Summary;
use unspool::scenario::{Scenario, ScenarioError, ScenarioFile, StepChoice, keys};
use unspool::sweep::{self, Marker, Progress, RunFate, Sweep};

/// Exit codes of `unspool`.
#[repr(u8)]
#[derive(Debug, Clone, Copy)]
enum ExitCode {
    /// Every run completed.
    Success = 0,
    /// An I/O or internal error stopped the command.
    Failure = 1,
    /// The scenario or the command line was refused; nothing was run or written.
    InvalidInput = 2,
    /// The command ran, but some runs diverged or failed.
    RunsFailed = 3,
    /// `merge`: runs of the grid are missing (or a run directory is not its run's).
    Incomplete = 4,
    /// `run` was stopped by SIGINT or SIGTERM; what was written is whole, the
    /// runs cut short are `interrupted` and a rerun completes them.
    Interrupted = 130,
}

/// Raised by the first SIGINT/SIGTERM; runs stop at their next step.
static STOP: AtomicBool = AtomicBool::new(false);

/// The first signal asks the runs to stop; a second exits at once.
fn install_stop_handler() -> anyhow::Result<()> {
    ctrlc::set_handler(|| {
        if STOP.swap(true, std::sync::atomic::Ordering::SeqCst) {
            std::process::exit(ExitCode::Interrupted as i32);
        }
        eprintln!(
            "stopping: the runs end at their next step and their files are closed (again to exit at once)"
        );
    })
    .context("installing the SIGINT/SIGTERM handler")
}

#[derive(Parser)]
#[command(
    name = "unspool",
    version,
    about = "Simulate a thread unwinding from a bobbin (MODEL.md)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Clone, Copy, ValueEnum)]
enum ProgressArg {
    Auto,
    Always,
    Never,
}

#[derive(Subcommand)]
enum Command {
    /// Run a scenario and every point of its [sweep] grid.
    Run {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// Output directory [default: out/<name>].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override a key, e.g. --set thread.nodes=40 or --set 'sweep.thread.damping=[1e-6, 1]'.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Worker threads [default: all cores].
        #[arg(long)]
        jobs: Option<usize>,
        /// Progress display: a bar on a terminal (auto), always a bar, or plain lines.
        #[arg(long, value_enum, default_value = "auto")]
        progress: ProgressArg,
        /// Seconds between heartbeat lines when progress is plain lines.
        #[arg(long, default_value_t = 60.0)]
        heartbeat: f64,
        /// Rerun runs that are already complete in the output directory.
        #[arg(long)]
        force: bool,
        /// Rerun runs that diverged or failed (completed runs are still skipped).
        #[arg(long)]
        retry_failed: bool,
        /// Run only the runs with hash(run_id) mod COUNT == INDEX [default: from
        /// SLURM_ARRAY_TASK_ID or JOB_COMPLETION_INDEX, see the README].
        #[arg(long, requires = "shard_count")]
        shard_index: Option<u64>,
        /// Number of shards the grid is split into.
        #[arg(long, requires = "shard_index")]
        shard_count: Option<u64>,
    },
    /// Print what a grid will cost: runs, steps, CPU time (calibrated here), output, wall time.
    Plan {
        /// The scenario file (TOML).
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Worker threads the estimate is for [default: all cores].
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// (Re)build DIR/summary.parquet from DIR/runs/* and check that no run is missing.
    Merge {
        /// An output directory of `unspool run`.
        dir: PathBuf,
    },
    /// Validate a scenario and print its resolved parameters and derived quantities.
    Check {
        /// The scenario file (TOML).
        scenario: PathBuf,
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// List the scenario keys, or the Parquet columns, with units.
    Keys {
        /// What to list.
        #[arg(value_enum, default_value = "scenario")]
        what: KeysArg,
    },
    /// Draw the paper's figures from an output directory (summary + time series).
    Plot {
        /// An output directory of `unspool run`.
        dir: PathBuf,
        /// Where the figures go [default: DIR/figures].
        #[arg(long)]
        out: Option<PathBuf>,
        #[arg(long, value_enum, default_value = "png")]
        format: FormatArg,
        /// Only runs with this value in a summary column, e.g. --select damping=0.001.
        #[arg(long, value_name = "KEY=VALUE")]
        select: Vec<String>,
    },
    /// Run a ladder of settings against a reference run and report CPU time
    /// against the error of dv(t), Omega_final, the oscillation amplitude and H drift.
    Tradeoff {
        /// The scenario file (TOML).
        scenario: PathBuf,
        /// A knob and its values, e.g. --vary integrator.step=1e-3,4e-3 (repeat for
        /// several: the ladder is their cartesian product).
        #[arg(long, value_name = "KEY=V1,V2,...", required = true)]
        vary: Vec<String>,
        /// The reference's value of a key [default: integrator.method = rk4 with
        /// step = auto when the method is varied, else the smallest step listed;
        /// the largest stiffness and node count listed; exact descents off].
        #[arg(long = "reference", value_name = "KEY=VALUE")]
        reference: Vec<String>,
        /// Override a key of the scenario for every run.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
        /// Output directory [default: out/<name>-tradeoff].
        #[arg(long)]
        out: Option<PathBuf>,
        /// Worker threads [default: all cores].
        #[arg(long)]
        jobs: Option<usize>,
    },
    /// Print the JSON Schema of the scenario format.
    Schema,
    /// Measure the cost per node per step of the heliogyro RHS + RK4.
    Bench {
        /// Node counts.
        #[arg(long, value_delimiter = ',', default_value = "20,100,400")]
        nodes: Vec<usize>,
        /// Node-steps timed per measurement.
        #[arg(long, default_value_t = 40_000_000)]
        node_steps: u64,
        /// Repeats (the median is reported).
        #[arg(long, default_value_t = 3)]
        repeats: usize,
        /// The blade in a fixed frame (no spacecraft): what the spacecraft terms cost.
        #[arg(long)]
        fixed_frame: bool,
        /// Measure sdirk2 at this step [s] instead of RK4 at its auto step.
        #[arg(long, value_name = "SECONDS")]
        sdirk2_step: Option<f64>,
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum FormatArg {
    Svg,
    Png,
}

#[derive(Clone, Copy, ValueEnum)]
enum KeysArg {
    Scenario,
    Summary,
    Timeseries,
    Tradeoff,
}

fn main() -> std::process::ExitCode {
    let cli = Cli::parse();
    let code = match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.chain().any(|c| c.is::<ScenarioError>()) {
                ExitCode::InvalidInput
            } else {
                ExitCode::Failure
            }
        }
    };
    std::process::ExitCode::from(code as u8)
}

fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run {
            scenario,
            out,
            set,
            jobs,
            progress,
            heartbeat,
            force,
            retry_failed,
            shard_index,
            shard_count,
        } => {
            let shard = match (shard_index, shard_count) {
                (Some(index), Some(count)) => Some((index, count)),
                _ => shard_from_env()?,
            };
            let shard = shard
                .map(|(index, count)| {
                    anyhow::ensure!(
                        count >= 1 && index < count,
                        "shard index {index} is not below the shard count {count}"
                    );
                    Ok(sweep::Shard { index, count })
                })
                .transpose()?;
            anyhow::ensure!(heartbeat > 0.0, "--heartbeat must be positive");
            let options = RunOptions {
                jobs,
                progress,
                heartbeat: Duration::from_secs_f64(heartbeat),
                force,
                retry_failed,
                shard,
            };
            run(&scenario, out, &set, &options)
        }
        Command::Plan {
            scenario,
            set,
            jobs,
        } => plan(&scenario, &set, jobs),
        Command::Tradeoff {
            scenario,
            vary,
            reference,
            set,
            out,
            jobs,
        } => tradeoff(&scenario, &vary, &reference, &set, out, jobs),
        Command::Schema => {
            print!("{}", keys::json_schema());
            Ok(ExitCode::Success)
        }
        Command::Plot {
            dir,
            out,
            format,
            select,
        } => {
            let format = match format {
                FormatArg::Svg => unspool::plot::Format::Svg,
                FormatArg::Png => unspool::plot::Format::Png,
            };
            let out = out.unwrap_or_else(|| dir.join("figures"));
            match unspool::plot::plot(&dir, &out, format, &select) {
                Ok(files) => {
                    for f in files {
                        println!("{}", f.display());
                    }
                    Ok(ExitCode::Success)
                }
                Err(
                    e @ (unspool::plot::PlotError::NoRuns(_)
                    | unspool::plot::PlotError::NoMatch(..)
                    | unspool::plot::PlotError::BadSelect(_)),
                ) => {
                    eprintln!("error: {e}");
                    Ok(ExitCode::InvalidInput)
                }
                Err(e) => Err(e.into()),
            }
        }
        Command::Merge { dir } => {
            let report = sweep::merge(&dir)?;
            Ok(report_merge(&dir, &report))
        }
        Command::Check { scenario, set } => check(&scenario, &set),
        Command::Keys { what } => {
            print!(
                "{}",
                match what {
                    KeysArg::Scenario => keys::markdown(),
                    KeysArg::Summary => columns_markdown(&summary_columns()),
                    KeysArg::Timeseries => columns_markdown(&timeseries_columns()),
                    KeysArg::Tradeoff => columns_markdown(&tradeoff_columns()),
                }
            );
            Ok(ExitCode::Success)
        }
        Command::Bench {
            nodes,
            node_steps,
            repeats,
            fixed_frame,
            sdirk2_step,
        } => {
            let case = unspool::bench::BenchCase {
                spinning: !fixed_frame,
                sdirk2_step,
            };
            println!(
                "{} (Table IV.1, c = 1e7 N/m, d = 1e-3 N*s/m), RHS + {}, ns per node-step (median of {repeats}):",
                if fixed_frame {
                    "the blade in a fixed frame"
                } else {
                    "heliogyro"
                },
                sdirk2_step.map_or("RK4 at its auto step".to_string(), |h| format!(
                    "sdirk2 at {h} s"
                ))
            );
            println!(
                "{:>6} {:>14} {:>14} {:>14}",
                "nodes", "deployed 0%", "deployed 50%", "deployed 95%"
            );
            for n in nodes {
                anyhow::ensure!(
                    n >= 2,
                    "--nodes: every node count must be at least 2, got {n}"
                );
                let cost = |f| unspool::bench::paper_step_cost(case, n, f, node_steps, repeats);
                println!(
                    "{n:>6} {:>14.1} {:>14.1} {:>14.1}",
                    cost(0.0),
                    cost(0.5),
                    cost(0.95)
                );
            }
            Ok(ExitCode::Success)
        }
    }
}

fn load(path: &Path, set: &[String]) -> anyhow::Result<(ScenarioFile, Vec<Scenario>)> {
    let file = ScenarioFile::load(path, set)?;
    let scenarios = file.expand()?;
    Ok((file, scenarios))
}

struct RunOptions {
    jobs: Option<usize>,
    progress: ProgressArg,
    heartbeat: Duration,
    force: bool,
    retry_failed: bool,
    shard: Option<sweep::Shard>,
}

/// The shard from a Slurm job array (`SLURM_ARRAY_TASK_ID`, `_MIN`, `_STEP`,
/// `_COUNT`) or a Kubernetes Indexed Job (`JOB_COMPLETION_INDEX`, with the
/// count in `UNSPOOL_SHARD_COUNT`).
fn shard_from_env() -> anyhow::Result<Option<(u64, u64)>> {
    let var = |name: &str| -> anyhow::Result<Option<u64>> {
        match std::env::var(name) {
            Ok(v) => v
                .trim()
                .parse()
                .map(Some)
                .with_context(|| format!("{name}={v} is not a whole number")),
            Err(_) => Ok(None),
        }
    };
    if let Some(id) = var("SLURM_ARRAY_TASK_ID")? {
        let min = var("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = var("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let count = var("SLURM_ARRAY_TASK_COUNT")?
            .context("SLURM_ARRAY_TASK_ID is set but SLURM_ARRAY_TASK_COUNT is not")?;
        anyhow::ensure!(
            id >= min,
            "SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}"
        );
        return Ok(Some(((id - min) / step, count)));
    }
    if let Some(index) = var("JOB_COMPLETION_INDEX")? {
        let count = var("UNSPOOL_SHARD_COUNT")?.context(
            "JOB_COMPLETION_INDEX is set: set UNSPOOL_SHARD_COUNT to the Job's completions",
        )?;
        return Ok(Some((index, count)));
    }
    Ok(None)
}

/// A `--vary KEY=V1,V2` as the `--set sweep.KEY=[V1, V2]` override, each value
/// a TOML number or boolean if it parses as one, else a string.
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

fn tradeoff(
    path: &Path,
    vary: &[String],
    reference: &[String],
    set: &[String],
    out: Option<PathBuf>,
    jobs: Option<usize>,
) -> anyhow::Result<ExitCode> {
    let varied: Vec<(String, Vec<String>)> = vary
        .iter()
        .map(|v| vary_override(v))
        .collect::<Result<_, _>>()?;
    let mut ladder_overrides = set.to_vec();
    ladder_overrides.extend(
        varied
            .iter()
            .map(|(k, values)| format!("sweep.{k}=[{}]", values.join(", "))),
    );
    let (_, ladder) = load(path, &ladder_overrides)?;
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
    reference_overrides.extend(reference.iter().cloned());
    let (_, references) = load(path, &reference_overrides)?;
    if references.len() != 1 {
        return Err(ScenarioError::Override {
            argument: format!("--reference {}", reference.join(" --reference ")),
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
        }
        .into());
    }
    if jobs == Some(0) {
        anyhow::bail!("--jobs must be at least 1");
    }
    let out_dir =
        out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-tradeoff", ladder[0].name)));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    eprintln!(
        "{} setting(s) and the reference ({}), {} thread(s); results into {}",
        ladder.len(),
        reference_overrides.join(" "),
        jobs.unwrap_or_else(rayon::current_num_threads),
        out_dir.display()
    );
    install_stop_handler()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.unwrap_or(0))
        .build()
        .context("starting the worker threads")?;
    let rungs = pool.install(|| unspool::tradeoff::run(&ladder, &references[0], &STOP));
    let source =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let table = out_dir.join("tradeoff.parquet");
    write_table(
        &table,
        &tradeoff_columns(),
        &rungs,
        vec![
            ("unspool.scenario_source".into(), source),
            ("unspool.tradeoff_vary".into(), vary.join(" ")),
            (
                "unspool.tradeoff_reference".into(),
                reference_overrides.join(" "),
            ),
        ],
    )?;
    print_tradeoff(&rungs);
    println!("results: {}", table.display());
    Ok(if STOP.load(std::sync::atomic::Ordering::SeqCst) {
        ExitCode::Interrupted
    } else if rungs.iter().any(|r| r.summary.status != "completed") {
        ExitCode::RunsFailed
    } else {
        ExitCode::Success
    })
}

fn print_tradeoff(rungs: &[unspool::tradeoff::Rung]) {
    println!(
        "{:<44} {:<7} {:>9} {:>8} {:>5} {:<10} {:>8} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} P",
        "point",
        "method",
        "step s",
        "c N/m",
        "n",
        "status",
        "wall s",
        "speedup",
        "dv rms°",
        "dv max°",
        "Omega err",
        "amp err°",
        "H drift"
    );
    for r in rungs {
        let e = r.error;
        let point = if r.reference {
            "reference".to_string()
        } else {
            r.scenario
                .sweep_point
                .iter()
                .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
                .collect::<Vec<_>>()
                .join(" ")
        };
        println!(
            "{:<44} {:<7} {:>9.3e} {:>8.1e} {:>5} {:<10} {:>8.2} {:>8} {:>8} {:>8} {:>9} {:>8} {:>8} {}",
            point,
            r.scenario.stepping.method.name(),
            r.scenario.step,
            r.scenario.model.thread.stiffness,
            r.scenario.model.nodes(),
            r.summary.status,
            r.summary.wall_s,
            cell(r.speedup, 1),
            e.map_or("-".into(), |e| format!("{:.4}", e.dv_rms_deg)),
            e.map_or("-".into(), |e| format!("{:.4}", e.dv_max_deg)),
            e.and_then(|e| e.spin_rate_final_rel)
                .map_or("-".into(), |v| format!("{v:.1e}")),
            e.and_then(|e| e.dv_amp_max_deg)
                .map_or("-".into(), |v| format!("{v:.4}")),
            r.summary
                .angmom_drift_max
                .map_or("-".into(), |v| format!("{v:.1e}")),
            if r.pareto { "*" } else { "" }
        );
    }
}

fn run(
    path: &Path,
    out: Option<PathBuf>,
    set: &[String],
    options: &RunOptions,
) -> anyhow::Result<ExitCode> {
    let (_, scenarios) = load(path, set)?;
    if options.jobs == Some(0) {
        anyhow::bail!("--jobs must be at least 1");
    }
    let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(&scenarios[0].name));
    let source =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let progress = match options.progress {
        ProgressArg::Always => Progress::Bar,
        ProgressArg::Never => Progress::Lines(options.heartbeat),
        ProgressArg::Auto if std::io::stderr().is_terminal() => Progress::Bar,
        ProgressArg::Auto => Progress::Lines(options.heartbeat),
    };
    let shard_text = options.shard.map_or(String::new(), |s| {
        format!(", shard {} of {}", s.index, s.count)
    });
    eprintln!(
        "{} run(s) in the grid into {}{shard_text}",
        scenarios.len(),
        out_dir.display()
    );
    install_stop_handler()?;
    let report = sweep::execute(
        &Sweep {
            scenarios: &scenarios,
            out_dir: &out_dir,
            jobs: options.jobs,
            progress,
            source: &source,
            overrides: set,
            shard: options.shard,
            force: options.force,
            retry_failed: options.retry_failed,
        },
        &STOP,
    )?;
    let ran: Vec<(&Scenario, &str, &Summary)> = scenarios
        .iter()
        .zip(&report.runs)
        .filter_map(|(s, (id, fate))| match fate {
            RunFate::Ran(summary) => Some((s, id.as_str(), summary.as_ref())),
            _ => None,
        })
        .collect();
    let skipped: Vec<&Marker> = report
        .runs
        .iter()
        .filter_map(|(_, fate)| match fate {
            RunFate::Skipped(m) => Some(m),
            _ => None,
        })
        .collect();
    print_summary(&ran);
    if !skipped.is_empty() {
        println!(
            "skipped {} run(s) already done in {} (--force reruns them{})",
            skipped.len(),
            out_dir.display(),
            if skipped.iter().any(|m| m.status != "completed") {
                ", --retry-failed the failed ones"
            } else {
                ""
            }
        );
    }
    let merge = &report.merge;
    if merge.written {
        println!("results: {}", out_dir.join("summary.parquet").display());
    } else {
        println!(
            "{} of {} runs of the grid are done; `unspool merge {}` builds summary.parquet once all shards have run",
            merge.complete,
            merge.complete + merge.missing.len(),
            out_dir.display()
        );
    }
    let failed = ran.iter().any(|(_, _, s)| s.status != "completed")
        || skipped.iter().any(|m| m.status != "completed");
    Ok(if STOP.load(std::sync::atomic::Ordering::SeqCst) {
        let pending = report
            .runs
            .iter()
            .filter(|(_, fate)| matches!(fate, RunFate::NotStarted))
            .count();
        eprintln!(
            "stopped: {pending} run(s) not started; rerun the same command to complete the grid"
        );
        ExitCode::Interrupted
    } else if failed {
        ExitCode::RunsFailed
    } else {
        ExitCode::Success
    })
}

fn report_merge(dir: &Path, report: &sweep::MergeReport) -> ExitCode {
    for id in &report.missing {
        println!("missing: run {id} has no completion marker");
    }
    for id in &report.mismatched {
        println!("mismatched: runs/{id}/complete.toml names another run");
    }
    for id in &report.extra {
        println!("not in the grid (ignored): runs/{id}");
    }
    for id in &report.failed {
        println!("failed: run {id} did not complete (see its status)");
    }
    if report.written {
        println!(
            "{}: {} runs",
            dir.join("summary.parquet").display(),
            report.complete
        );
    }
    if !report.missing.is_empty() || !report.mismatched.is_empty() {
        ExitCode::Incomplete
    } else if !report.failed.is_empty() {
        ExitCode::RunsFailed
    } else {
        ExitCode::Success
    }
}

fn plan(path: &Path, set: &[String], jobs: Option<usize>) -> anyhow::Result<ExitCode> {
    let (_, scenarios) = load(path, set)?;
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    anyhow::ensure!(jobs >= 1, "--jobs must be at least 1");
    eprintln!("calibrating on this machine...");
    let estimate = unspool::plan::estimate(&scenarios, jobs);
    println!(
        "{} run(s), in grid order (they start longest first):",
        scenarios.len()
    );
    println!(
        "{:<12} {:<34} {:>12} {:>14} {:>9} {:>10} {:>10}",
        "run_id", "point", "steps", "node-steps", "ns/n-s", "CPU s", "output MB"
    );
    for (s, r) in scenarios.iter().zip(&estimate.runs) {
        println!(
            "{:<12} {:<34} {:>12} {:>14} {:>9.1} {:>10.1} {:>10.1}",
            r.run_id,
            point_text(s),
            r.steps,
            r.node_steps,
            r.ns_per_node_step,
            r.cpu_s,
            r.output_bytes / 1e6
        );
    }
    println!(
        "total: {:.3e} node-steps, {:.0} s CPU, {:.1} MB; wall on {} worker(s): {:.0} s ({:.2} h)",
        estimate
            .runs
            .iter()
            .map(|r| r.node_steps as f64)
            .sum::<f64>(),
        estimate.cpu_s,
        estimate.output_bytes / 1e6,
        estimate.jobs,
        estimate.wall_s,
        estimate.wall_s / 3600.0
    );
    for w in &estimate.warnings {
        println!("warning: {w}");
    }
    Ok(ExitCode::Success)
}

fn point_text(s: &Scenario) -> String {
    let point = s
        .sweep_point
        .iter()
        .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
        .collect::<Vec<_>>()
        .join(" ");
    if point.is_empty() { "-".into() } else { point }
}

fn cell(x: Option<f64>, precision: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.precision$}"))
}

fn print_summary(runs: &[(&Scenario, &str, &Summary)]) {
    if runs.is_empty() {
        return;
    }
    println!(
        "{:<12} {:<28} {:<10} {:>9} {:>10} {:>10} {:>9} {:>9} {:>9} {:>8}",
        "run_id",
        "point",
        "status",
        "t_end s",
        "Omega",
        "Omega_18",
        "dv_mean",
        "dv_amp",
        "H drift",
        "wall s"
    );
    for (scenario, run_id, s) in runs {
        println!(
            "{:<12} {:<28} {:<10} {:>9.3} {:>10} {:>10} {:>9} {:>9} {:>9} {:>8.1}",
            run_id,
            point_text(scenario),
            s.status,
            s.t_end,
            cell(s.spin_rate_final, 6),
            cell(s.spin_rate_final_eq18, 6),
            cell(s.dv_mean_deg, 3),
            cell(s.dv_amp_rel, 4),
            s.angmom_drift_max
                .map_or("-".into(), |v| format!("{v:.1e}")),
            s.wall_s
        );
    }
}

fn check(path: &Path, set: &[String]) -> anyhow::Result<ExitCode> {
    let (file, scenarios) = load(path, set)?;
    let swept: Vec<&str> = file.swept_keys().collect();
    println!("{}: valid; {} run(s)", path.display(), scenarios.len());
    if !swept.is_empty() {
        println!("swept keys (last varies fastest): {}", swept.join(", "));
    }
    let first = &scenarios[0];
    println!(
        "\nresolved scenario (first point):\n{}",
        first.resolved_toml()
    );
    println!("per point:");
    println!(
        "{:<12} {:<28} {:>11} {:>11} {:>11} {:>12} {:>12} {:>10} {:>14}",
        "run_id",
        "point",
        "l0 m",
        "dphi rad",
        "m_min kg",
        "step bound s",
        "step s",
        "end s",
        "steps"
    );
    let mut node_steps = 0u128;
    for s in &scenarios {
        let m = &s.model;
        let steps = s.plan.steps();
        node_steps += steps as u128 * m.nodes() as u128;
        println!(
            "{:<12} {:<28} {:>11.4e} {:>11.4e} {:>11.4e} {:>12.4e} {:>12.4e}{} {:>10.4} {:>14}",
            s.run_id(),
            point_text(s),
            m.l0,
            m.delta_phi,
            s.bounds.m_min,
            s.bounds.rk4_step,
            s.step,
            if matches!(s.step_choice, StepChoice::Auto) {
                "a"
            } else {
                " "
            },
            s.plan.end_time,
            steps
        );
    }
    let m = &first.model;
    let n = m.nodes();
    println!("\nfirst point, derived:");
    println!(
        "  node masses: tip m_1 = {:.6e} kg, interior = {:.6e} kg, root m_n = {:.6e} kg",
        m.mass[0],
        if n > 2 { m.mass[1] } else { f64::NAN },
        m.mass[n - 1]
    );
    let b = &first.bounds;
    println!(
        "  stability: omega_max = {:.4e} rad/s; RK4 bound {:.4e} s; MODEL.md rules 2.8/omega = {:.4e} s, 2.7 m/(4d) = {:.4e} s",
        b.omega_max, b.rk4_step, b.rule_of_thumb_spring, b.rule_of_thumb_damping
    );
    println!(
        "  end: {} at t = {:.6} s; sample every {} steps ({:.6} s)",
        if first.plan.ends_fully_deployed {
            "full deployment"
        } else {
            "given end time"
        },
        first.plan.end_time,
        first.plan.sample_every,
        first.plan.sample_every as f64 * first.step
    );
    println!("total node-steps: {:.3e}", node_steps as f64);
    println!(
        "(a = step picked by step = \"auto\": {} x the bound, fitted to the sample interval)",
        unspool::stability::AUTO_SAFETY
    );
    Ok(ExitCode::Success)
}

//! The `unspool` command: parses the command line, hands each subcommand to
//! the library, prints what it returns, and decides the exit code — here
//! alone ([`ExitCode`], [`exit_code_of`]).

mod cli;

use std::io::IsTerminal;
use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use anyhow::Context;
use clap::{CommandFactory, FromArgMatches};

use cli::args::{Cli, Command, FormatArg, KeysArg, ProgressArg, Report, StdoutFormat};
use cli::{json, print};
use unspool::batch::bench::{BenchCase, paper_step_cost};
use unspool::batch::directory::DirectoryError;
use unspool::batch::shard::{Shard, ShardError};
use unspool::batch::sweep::{self, RunFate, Sweep, SweepError};
use unspool::batch::tradeoff::{self, Request};
use unspool::output::plot::{self, PlotError};
use unspool::output::tables::{self, columns_markdown};
use unspool::run::Status;
use unspool::scenario::{Scenario, ScenarioError, ScenarioFile, keys};

/// Declares [`ExitCode`] with every code's meaning, and [`ExitCode::ALL`],
/// from one list (so `--help` cannot leave a code out).
macro_rules! exit_codes {
    ($($variant:ident = $code:literal => $meaning:expr;)+) => {
        /// Exit codes of `unspool` (what each means: [`ExitCode::meaning`]).
        #[repr(u8)]
        #[derive(Debug, Clone, Copy)]
        enum ExitCode {
            $($variant = $code,)+
        }

        impl ExitCode {
            /// Every exit code, in order.
            const ALL: &[ExitCode] = &[$(ExitCode::$variant),+];

            /// What the code says, as `--help` and the manual page list it.
            fn meaning(self) -> &'static str {
                match self {
                    $(ExitCode::$variant => $meaning,)+
                }
            }
        }
    };
}

exit_codes! {
    Success = 0 =>
        "every run completed (merge: the grid is complete; verify: every output is intact)";
    Failure = 1 => "an I/O or internal error stopped the command";
    InvalidInput = 2 =>
        "the input was refused (the scenario, the command line, the shard environment, the \
         directory's other grid, a grid whose points are one run, a plot that selects nothing); \
         nothing was run or written";
    RunsFailed = 3 =>
        "the command ran, but some runs diverged or failed (their rows say which and why)";
    Incomplete = 4 => "merge, verify: runs of the grid are missing or damaged";
    Interrupted = 130 =>
        "stopped by SIGINT or SIGTERM: what was written is whole, the runs cut short are \
         interrupted, and a rerun completes them";
}

/// The command line, its exit codes listed under the help.
fn command() -> clap::Command {
    let codes: String = ExitCode::ALL
        .iter()
        .map(|&code| format!("  {:>3}  {}\n", code as u8, code.meaning()))
        .collect();
    Cli::command().after_help(format!("Exit codes:\n{codes}"))
}

/// The exit code of a command that failed: a refusal of its input (the
/// scenario, a command-line value, the shard environment, a grid whose points
/// coincide, a plot request that selects nothing) is 2; anything else is 1.
fn exit_code_of(e: &anyhow::Error) -> ExitCode {
    let other_grid = |d: &DirectoryError| {
        matches!(
            d,
            DirectoryError::GridDiffers { .. } | DirectoryError::GridUnreadable { .. }
        )
    };
    // (a transparent variant is its inner error in the chain: both are matched)
    let refused = e.chain().any(|c| {
        c.is::<ScenarioError>()
            || c.is::<ShardError>()
            || c.downcast_ref::<DirectoryError>().is_some_and(other_grid)
            || matches!(c.downcast_ref(), Some(SweepError::Directory(d)) if other_grid(d))
            || matches!(
                c.downcast_ref(),
                Some(PlotError::NoRuns(_) | PlotError::NoMatch(..) | PlotError::BadSelect(_))
            )
    });
    if refused {
        ExitCode::InvalidInput
    } else {
        ExitCode::Failure
    }
}

/// The exit code of a command that ran: interrupted, some run not completed, or all well.
fn exit_code_after(statuses: impl IntoIterator<Item = Status>) -> ExitCode {
    if STOP.load(Ordering::SeqCst) {
        ExitCode::Interrupted
    } else if statuses.into_iter().any(|s| s != Status::Completed) {
        ExitCode::RunsFailed
    } else {
        ExitCode::Success
    }
}

/// Raised by the first SIGINT/SIGTERM; runs stop at their next step.
static STOP: AtomicBool = AtomicBool::new(false);

/// The first signal asks the runs to stop; a second exits at once.
fn install_stop_handler() -> anyhow::Result<()> {
    ctrlc::set_handler(|| {
        if STOP.swap(true, Ordering::SeqCst) {
            std::process::exit(ExitCode::Interrupted as i32);
        }
        eprintln!(
            "stopping: the runs end at their next step and their files are closed (again to exit at once)"
        );
    })
    .context("installing the SIGINT/SIGTERM handler")
}

/// The error and its causes on one line, each cause once: the library's
/// errors already end their message with their source's (so that a run's
/// error, stored as text, is whole), which anyhow's `{:#}` would repeat.
fn error_text(e: &anyhow::Error) -> String {
    let mut text = e.to_string();
    for cause in e.chain().skip(1) {
        let cause = cause.to_string();
        if !text.ends_with(&cause) {
            text.push_str(": ");
            text.push_str(&cause);
        }
    }
    text
}

fn main() -> std::process::ExitCode {
    // A closed standard output (`unspool keys | head`) ends the process
    // quietly, as for any Unix filter, instead of a panic on the write.
    // SAFETY: restoring a signal's default disposition at start-up, before
    // any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::from_arg_matches(&command().get_matches()).unwrap_or_else(|e| e.exit());
    let code = dispatch(cli).unwrap_or_else(|e| {
        eprintln!("error: {}", error_text(&e));
        exit_code_of(&e)
    });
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
            quiet,
            heartbeat,
            force,
            retry_failed,
            verify,
            replace_grid,
            shard_index,
            shard_count,
            shard_env,
            report,
        } => {
            let shard = Shard::resolve(shard_index.zip(shard_count), |name| shard_env.var(name))?;
            let progress = match progress {
                _ if quiet => sweep::Progress::Quiet,
                ProgressArg::Always => sweep::Progress::AlwaysBar,
                ProgressArg::Auto if std::io::stderr().is_terminal() => sweep::Progress::Bar,
                ProgressArg::Auto | ProgressArg::Never => sweep::Progress::Lines(heartbeat),
            };
            let (_, scenarios) = load(&scenario, &set)?;
            let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(&scenarios[0].name));
            let sweep = Sweep {
                scenarios: &scenarios,
                out_dir: &out_dir,
                jobs,
                progress,
                source: &read(&scenario)?,
                overrides: &set,
                shard,
                force,
                retry_failed,
                verify,
                replace_grid,
            };
            run(&sweep, report)
        }
        Command::Plan {
            scenario,
            set,
            jobs,
            report,
        } => {
            let (_, scenarios) = load(&scenario, &set)?;
            eprintln!("calibrating on this machine...");
            let estimate =
                unspool::batch::plan::estimate(&scenarios, unspool::batch::workers(jobs));
            match report.format {
                StdoutFormat::Text => print::plan(&scenarios, &estimate),
                StdoutFormat::Json => json::print(json::plan(&scenarios, &estimate)),
            }
            Ok(ExitCode::Success)
        }
        Command::Tradeoff {
            scenario,
            vary,
            reference,
            set,
            out,
            jobs,
            report,
        } => study(&scenario, &vary, &reference, &set, out, jobs, report),
        Command::Schema => {
            print!("{}", keys::json_schema());
            Ok(ExitCode::Success)
        }
        Command::Completions { shell } => {
            clap_complete::generate(shell, &mut command(), "unspool", &mut std::io::stdout());
            Ok(ExitCode::Success)
        }
        Command::Man => {
            clap_mangen::Man::new(command()).render(&mut std::io::stdout())?;
            Ok(ExitCode::Success)
        }
        Command::Plot {
            dir,
            out,
            format,
            width,
            height,
            select,
        } => {
            let format = match format {
                FormatArg::Svg => plot::Format::Svg,
                FormatArg::Png => plot::Format::Png,
            };
            let out = out.unwrap_or_else(|| dir.join("figures"));
            let size = plot::Size { width, height };
            for f in plot::plot(&dir, &out, format, size, &select)? {
                println!("{}", f.display());
            }
            Ok(ExitCode::Success)
        }
        Command::Merge { dir, report: to } => {
            let report = sweep::merge(&dir)?;
            match to.format {
                StdoutFormat::Text => print::merge(&dir, &report),
                StdoutFormat::Json => json::print(json::merge(&dir, &report)),
            }
            Ok(
                if !report.missing.is_empty() || !report.damaged.is_empty() {
                    ExitCode::Incomplete
                } else if !report.failed.is_empty() {
                    ExitCode::RunsFailed
                } else {
                    ExitCode::Success
                },
            )
        }
        Command::Verify { dir, report: to } => {
            let report = sweep::verify(&dir)?;
            match to.format {
                StdoutFormat::Text => print::verify(&dir, &report),
                StdoutFormat::Json => json::print(json::verify(&dir, &report)),
            }
            Ok(if report.damaged.is_empty() && report.missing.is_empty() {
                ExitCode::Success
            } else {
                ExitCode::Incomplete
            })
        }
        Command::Check {
            scenario,
            set,
            report,
        } => {
            let (file, scenarios) = load(&scenario, &set)?;
            match report.format {
                StdoutFormat::Text => print::check(&scenario, &file, &scenarios),
                StdoutFormat::Json => json::print(json::check(&scenario, &file, &scenarios)),
            }
            Ok(ExitCode::Success)
        }
        Command::Keys { what } => {
            print!(
                "{}",
                match what {
                    KeysArg::Scenario => keys::markdown(),
                    KeysArg::Summary => columns_markdown(&tables::summary_columns()),
                    KeysArg::Timeseries => columns_markdown(&tables::timeseries_columns()),
                    KeysArg::Nodes => columns_markdown(&tables::nodes_columns()),
                    KeysArg::Tradeoff => columns_markdown(&tradeoff::tradeoff_columns()),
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
            let case = BenchCase {
                spinning: !fixed_frame,
                sdirk2_step,
            };
            print::bench_heading(fixed_frame, sdirk2_step, repeats);
            for n in nodes {
                let costs: Vec<_> = print::BENCH_FRACTIONS
                    .iter()
                    .map(|&f| paper_step_cost(case, n as usize, f, node_steps, repeats))
                    .collect();
                print::bench_row(n, &costs);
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

fn read(path: &Path) -> anyhow::Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))
}

fn run(sweep: &Sweep<'_>, to: Report) -> anyhow::Result<ExitCode> {
    let shard_text = sweep.shard.map_or(String::new(), |s| {
        format!(", shard {} of {}", s.index, s.count)
    });
    let quiet = sweep.progress == sweep::Progress::Quiet;
    if !quiet {
        eprintln!(
            "{} run(s) in the grid into {}{shard_text}",
            sweep.scenarios.len(),
            sweep.out_dir.display()
        );
    }
    install_stop_handler()?;
    let report = sweep::execute(sweep, &STOP)?;
    let stopped = STOP.load(Ordering::SeqCst);
    match to.format {
        StdoutFormat::Json => json::print(json::sweep(sweep, &report, stopped)),
        StdoutFormat::Text if !quiet => print::sweep(sweep, &report, stopped),
        StdoutFormat::Text => {}
    }
    Ok(exit_code_after(report.runs.iter().filter_map(
        |(_, fate)| match fate {
            RunFate::Ran(summary) => Some(summary.status),
            RunFate::Skipped(marker) => Some(marker.status),
            RunFate::OtherShard | RunFate::Elsewhere | RunFate::NotStarted => None,
        },
    )))
}

fn study(
    path: &Path,
    vary: &[String],
    reference: &[String],
    set: &[String],
    out: Option<PathBuf>,
    jobs: Option<NonZeroUsize>,
    to: Report,
) -> anyhow::Result<ExitCode> {
    let request = Request::new(vary, reference, set)?;
    let (ladder, reference_run) = request.load(path)?;
    let source = read(path)?;
    let out_dir =
        out.unwrap_or_else(|| PathBuf::from("out").join(format!("{}-tradeoff", ladder[0].name)));
    std::fs::create_dir_all(&out_dir).with_context(|| format!("creating {}", out_dir.display()))?;
    let workers = unspool::batch::workers(jobs);
    eprintln!(
        "{} setting(s) and the reference ({}), {workers} thread(s); results into {}",
        ladder.len(),
        request.reference.join(" "),
        out_dir.display()
    );
    install_stop_handler()?;
    let rungs = tradeoff::run(&ladder, &reference_run, workers, &STOP)?;
    let table = out_dir.join("tradeoff.parquet");
    tradeoff::write_tradeoff(&table, &rungs, &source, vary, &request.reference)?;
    match to.format {
        StdoutFormat::Text => {
            print::tradeoff(&rungs);
            println!("results: {}", table.display());
        }
        StdoutFormat::Json => json::print(json::tradeoff(&rungs, &table)),
    }
    Ok(exit_code_after(rungs.iter().map(|r| r.summary.status)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every command and every option of every command has a help line.
    #[test]
    fn every_option_says_what_it_is() {
        fn check(command: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for arg in command.get_arguments() {
                if arg.get_help().is_none() && !matches!(arg.get_id().as_str(), "help" | "version")
                {
                    missing.push(format!("{path} {}", arg.get_id()));
                }
            }
            for sub in command.get_subcommands() {
                if sub.get_about().is_none() {
                    missing.push(format!("{path} {}", sub.get_name()));
                }
                check(sub, &format!("{path} {}", sub.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        let mut command = command();
        command.build();
        check(&command, "unspool", &mut missing);
        assert!(missing.is_empty(), "no help: {missing:?}");
    }
}

//! The `unspool` command: a thin layer over the library. Exit codes are
//! decided here alone (see [`ExitCode`]).

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;

use anyhow::Context;
use clap::{Parser, Subcommand, ValueEnum};

use unspool::output::tables::{
    SummaryRecord, columns_markdown, summary_columns, timeseries_columns,
};
use unspool::scenario::{Scenario, ScenarioError, ScenarioFile, StepChoice, keys};
use unspool::sweep::{self, Progress, Sweep};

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
    },
}

#[derive(Clone, Copy, ValueEnum)]
enum KeysArg {
    Scenario,
    Summary,
    Timeseries,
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
        } => run(&scenario, out, &set, jobs, progress),
        Command::Check { scenario, set } => check(&scenario, &set),
        Command::Keys { what } => {
            print!(
                "{}",
                match what {
                    KeysArg::Scenario => keys::markdown(),
                    KeysArg::Summary => columns_markdown(&summary_columns()),
                    KeysArg::Timeseries => columns_markdown(&timeseries_columns()),
                }
            );
            Ok(ExitCode::Success)
        }
        Command::Bench {
            nodes,
            node_steps,
            repeats,
        } => {
            println!(
                "heliogyro (Table IV.1, c = 1e7 N/m, d = 1e-3 N*s/m), RHS + RK4, ns per node-step (median of {repeats}):"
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
                let cost = |f| {
                    unspool::bench::heliogyro_step_cost(n, f, node_steps, repeats).ns_per_node_step
                };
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

fn run(
    path: &Path,
    out: Option<PathBuf>,
    set: &[String],
    jobs: Option<usize>,
    progress: ProgressArg,
) -> anyhow::Result<ExitCode> {
    let (_, scenarios) = load(path, set)?;
    if jobs == Some(0) {
        anyhow::bail!("--jobs must be at least 1");
    }
    let out_dir = out.unwrap_or_else(|| PathBuf::from("out").join(&scenarios[0].name));
    let source =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let progress = match progress {
        ProgressArg::Always => Progress::Bar,
        ProgressArg::Never => Progress::Lines,
        ProgressArg::Auto if std::io::stderr().is_terminal() => Progress::Bar,
        ProgressArg::Auto => Progress::Lines,
    };
    eprintln!("{} run(s) into {}", scenarios.len(), out_dir.display());
    let stop = AtomicBool::new(false);
    let records = sweep::execute(
        &Sweep {
            scenarios: &scenarios,
            out_dir: &out_dir,
            jobs,
            progress,
            source: &source,
            overrides: set,
        },
        &stop,
    )?;
    print_summary(&records);
    println!("results: {}", out_dir.join("summary.parquet").display());
    Ok(if records.iter().all(|r| r.summary.status == "completed") {
        ExitCode::Success
    } else {
        ExitCode::RunsFailed
    })
}

fn cell(x: Option<f64>, precision: usize) -> String {
    x.map_or("-".into(), |v| format!("{v:.precision$}"))
}

fn print_summary(records: &[SummaryRecord]) {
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
    for r in records {
        let s = &r.summary;
        let point = r
            .scenario
            .sweep_point
            .iter()
            .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
            .collect::<Vec<_>>()
            .join(" ");
        println!(
            "{:<12} {:<28} {:<10} {:>9.3} {:>10} {:>10} {:>9} {:>9} {:>9} {:>8.1}",
            r.run_id,
            if point.is_empty() { "-".into() } else { point },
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
        let point = s
            .sweep_point
            .iter()
            .map(|(k, v)| format!("{}={v}", k.rsplit('.').next().unwrap_or(k)))
            .collect::<Vec<_>>()
            .join(" ");
        let steps = s.plan.steps();
        node_steps += steps as u128 * m.nodes() as u128;
        println!(
            "{:<12} {:<28} {:>11.4e} {:>11.4e} {:>11.4e} {:>12.4e} {:>12.4e}{} {:>10.4} {:>14}",
            s.run_id(),
            if point.is_empty() { "-".into() } else { point },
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

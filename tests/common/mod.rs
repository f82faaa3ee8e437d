//! Scenarios and helpers shared by the integration tests (each test crate
//! uses some of them).
#![allow(dead_code)]

use std::path::Path;
use std::process::{Command, Output};

/// The first point of scenario `text` with `overrides` (`key=value`), which
/// must validate.
pub fn scenario(text: &str, overrides: &[String]) -> unspool::scenario::Scenario {
    unspool::scenario::ScenarioFile::parse(Path::new("test.toml"), text, overrides)
        .and_then(|f| f.expand())
        .unwrap_or_else(|e| panic!("{e}"))
        .remove(0)
}

/// Runs the binary with `args` and `env`, clear of any shard variables of the caller's environment.
pub fn unspool(args: &[&str], env: &[(&str, &str)]) -> Output {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_unspool"));
    cmd.args(args)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX");
    for (k, v) in env {
        cmd.env(k, v);
    }
    cmd.output().expect("the binary runs")
}

/// `unspool run SCENARIO --out OUT --progress never EXTRA…`.
pub fn run_into(scenario: &Path, out: &Path, extra: &[&str], env: &[(&str, &str)]) -> Output {
    let (s, o) = (scenario.display().to_string(), out.display().to_string());
    let mut args = vec![
        "run",
        s.as_str(),
        "--out",
        o.as_str(),
        "--progress",
        "never",
    ];
    args.extend_from_slice(extra);
    unspool(&args, env)
}

/// A small spinning case (0.5 m, 6 nodes, soft links): full deployment in
/// 14.3 s of simulated time, well under a second of wall time.
pub const SMALL: &str = r#"
name = "small"
[thread]
length = 0.5
linear_density = 0.000735
tip_mass = 0.0005
nodes = 6
stiffness = 1e3
damping = 1e-3
[bobbin]
radius = 0.01
rate = 3.5
[spacecraft]
inertia = 0.004
spin_rate = 6.0
hub_offset = 0.05
[metrics]
amplitude_window = 2.0
"#;

/// The paper's blade, spinning (Table IV.1 with c = 1e7 N/m).
pub const SPINNING: &str = r#"
[thread]
length = 5.0
linear_density = 0.000735
tip_mass = 0.0005
nodes = 20
stiffness = 1e7
damping = 1e-3
[bobbin]
radius = 0.01
rate = 3.5
[spacecraft]
inertia = 0.004
spin_rate = 6.0
hub_offset = 0.05
"#;

/// [`SPINNING`] with the bobbin at 1e3 rad/s under a 60 rad/s spin: the
/// Coriolis-dominated corner of tests/extremes.rs, where sdirk2 at the
/// default tolerance takes 3.6 times RK4's steps.
pub fn coriolis() -> String {
    SPINNING.replacen("rate = 3.5", "rate = 1e3", 1).replacen(
        "spin_rate = 6.0",
        "spin_rate = 60.0",
        1,
    )
}

/// [`SMALL`] without its spacecraft: the same thread in a fixed frame.
pub fn small_fixed() -> String {
    let (before, rest) = SMALL
        .split_once("[spacecraft]")
        .expect("SMALL has a spacecraft");
    let after = &rest[rest.find("\n[").expect("a table follows [spacecraft]")..];
    format!("{before}{after}")
}

/// The temporaries (`*.partial`) left anywhere under `dir`.
pub fn partials_under(dir: &Path) -> Vec<std::path::PathBuf> {
    let mut found = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let path = entry.path();
            if entry.file_type().is_ok_and(|t| t.is_dir()) {
                stack.push(path);
            } else if path.to_string_lossy().ends_with(".partial") {
                found.push(path);
            }
        }
    }
    found
}

/// RK4 with exact descents: the reference the implicit methods are held to.
pub const RK4_EXACT: unspool::integrate::Stepping = unspool::integrate::Stepping {
    method: unspool::integrate::Method::Rk4,
    descent_events: unspool::integrate::DescentEvents::Exact,
    bobbin_nodes: unspool::integrate::BobbinNodes::Integrated,
};

/// The implicit method `kind` with its defaults but for `descent_events`
/// and at most `max_iterations` Newton iterations a stage (tolerance 1e-14).
pub fn implicit(
    kind: unspool::integrate::MethodKind,
    descent_events: unspool::integrate::DescentEvents,
    max_iterations: u32,
) -> unspool::integrate::Stepping {
    unspool::integrate::Stepping {
        method: unspool::integrate::Method::Implicit {
            kind,
            newton: unspool::integrate::NewtonSettings {
                tolerance: 1e-14,
                max_iterations,
            },
        },
        descent_events,
        bobbin_nodes: unspool::integrate::BobbinNodes::Law,
    }
}

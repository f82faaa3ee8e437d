//! The binary: bad input is refused with the file, the key and the rule, exit
//! code 2 and no output; good input writes the documented tables.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::Output;

use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::record::RowAccessor;

mod common;
use common::SMALL;

fn unspool(args: &[&str]) -> Output {
    common::unspool(args, &[])
}

struct Case {
    dir: tempfile::TempDir,
}

impl Case {
    fn new(scenario: &str) -> Case {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("s.toml"), scenario).unwrap();
        Case { dir }
    }
    fn scenario(&self) -> String {
        self.dir.path().join("s.toml").display().to_string()
    }
    fn out(&self) -> PathBuf {
        self.dir.path().join("out")
    }
    fn run(&self, extra: &[&str]) -> Output {
        common::run_into(&self.dir.path().join("s.toml"), &self.out(), extra, &[])
    }
}

/// Runs `scenario` (with `extra` arguments) and checks that it is refused:
/// exit code 2, no panic, every `needles` in the message, no output written.
fn refused(scenario: &str, extra: &[&str], needles: &[&str]) {
    let case = Case::new(scenario);
    let out = case.run(extra);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "stderr: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    if extra.is_empty() {
        assert!(stderr.contains("s.toml"), "no file named: {stderr}");
    }
    for needle in needles {
        assert!(stderr.contains(needle), "expected `{needle}` in: {stderr}");
    }
    assert!(
        !case.out().exists(),
        "output was created for a refused scenario"
    );
}

fn with(line_from: &str, line_to: &str) -> String {
    assert!(SMALL.contains(line_from));
    SMALL.replacen(line_from, line_to, 1)
}

#[test]
fn syntax_error_names_line_and_column() {
    refused(
        &with("nodes = 6", "nodes = = 6"),
        &[],
        &["line 7, column 9"],
    );
}

#[test]
fn a_tolerance_the_method_cannot_control_is_refused() {
    // a local share (a hundredth: 1e-13 of 1e-11) under a hundredfold of
    // the Newton tolerance (1e-14), or a tenth of a radian of dv and more
    for (tolerance, needle) in [("1e-11", "newton_tolerance"), ("0.5", "tenth")] {
        refused(
            SMALL,
            &[
                "--set",
                "integrator.method=sdirk3",
                "--set",
                &format!("integrator.tolerance={tolerance}"),
            ],
            &["integrator.tolerance", needle],
        );
    }
}

#[test]
fn a_key_the_scenario_leaves_unused_is_still_checked() {
    // rk4 (SMALL's method) leaves the tolerance and the Newton keys unused,
    // a fixed step the tolerance, a run without MCAP its MCAP keys, and
    // uncompressed MCAP the zstd level: each is dropped from the resolved
    // scenario, but a value out of its range is refused all the same
    for (sets, needle) in [
        (
            &["integrator.tolerance=-1"][..],
            "integrator.tolerance: must be > 0",
        ),
        (
            &[
                "integrator.method=sdirk2",
                "integrator.step=0.01",
                "integrator.tolerance=0",
            ],
            "integrator.tolerance: must be > 0",
        ),
        (
            &["integrator.newton_tolerance=-1e-14"],
            "integrator.newton_tolerance: must be > 0",
        ),
        (
            &["integrator.newton_max_iterations=0"],
            "integrator.newton_max_iterations: must be from",
        ),
        (
            &["output.mcap=false", "output.mcap_interval=-1"],
            "output.mcap_interval: must be > 0",
        ),
        (
            &["output.mcap=false", "output.mcap_zstd_level=99"],
            "output.mcap_zstd_level: must be from",
        ),
        (
            &[
                "output.mcap_compression=\"none\"",
                "output.mcap_zstd_level=99",
            ],
            "output.mcap_zstd_level: must be from",
        ),
        (
            &["output.mcap=false", "output.epoch=\"noon\""],
            "output.epoch",
        ),
    ] {
        let extra: Vec<&str> = sets.iter().flat_map(|s| ["--set", *s]).collect();
        refused(SMALL, &extra, &[needle]);
    }
}

#[test]
fn an_angular_momentum_norm_without_a_spin_axis_is_refused() {
    refused(
        &common::small_fixed(),
        &[
            "--set",
            "integrator.method=sdirk2",
            "--set",
            "integrator.error_norm=\"thread_angular_momentum\"",
        ],
        &["integrator.error_norm", "[spacecraft]"],
    );
}

#[test]
fn unknown_key_is_refused() {
    refused(
        &with("stiffness = 1e3", "stifness = 1e3"),
        &[],
        &["thread", "unknown field `stifness`"],
    );
}

#[test]
fn a_typo_in_a_key_gets_the_key_it_was_likely_meant_to_be() {
    refused(
        &with("stiffness = 1e3", "stifness = 1e3"),
        &[],
        &["unknown field `stifness`", "did you mean `stiffness`?"],
    );
    refused(
        SMALL,
        &["--set", "sweep.thread.nodez=[6, 9]"],
        &["did you mean `thread.nodes`?"],
    );
    refused(
        SMALL,
        &["--set", "threads.nodes=6"],
        &["did you mean `thread`?"],
    );
    // nothing near enough: no guess
    let case = Case::new(&with("stiffness = 1e3", "colour = 1e3"));
    let stderr = String::from_utf8_lossy(&case.run(&[]).stderr).to_string();
    assert!(
        stderr.contains("unknown field `colour`") && !stderr.contains("did you mean"),
        "{stderr}"
    );
}

#[test]
fn a_refused_set_is_blamed_on_the_set_not_the_file() {
    for (set, needles) in [
        (
            "thread.nodes=1",
            &["--set thread.nodes=1: thread.nodes: must be from 2"][..],
        ),
        (
            "thread.nodez=6",
            &["--set thread.nodez=6: thread.nodez: unknown field"],
        ),
        (
            "sweep.thread.nodes=[1, 6]",
            &["--set sweep.thread.nodes=[1, 6]: thread.nodes: must be from 2"],
        ),
        // an unclosed array is a TOML error, not a string of the wrong type
        (
            "thread.nodes=[6",
            &["--set thread.nodes=[6: `[6` is not a TOML value: unclosed array"],
        ),
    ] {
        let case = Case::new(SMALL);
        let out = case.run(&["--set", set]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{stderr}");
        assert!(!stderr.contains("s.toml"), "blamed on the file: {stderr}");
        for needle in needles {
            assert!(stderr.contains(needle), "expected `{needle}` in: {stderr}");
        }
    }
}

#[test]
fn run_help_lists_the_format_among_the_options_not_the_shard_variables() {
    let help = String::from_utf8(unspool(&["run", "--help"]).stdout).unwrap();
    let (format, shards) = (
        help.find("--format"),
        help.find("Shards from the environment:"),
    );
    assert!(format.is_some() && shards.is_some(), "{help}");
    assert!(format < shards, "{help}");
}

#[test]
fn an_output_directory_that_is_a_file_is_refused_as_input() {
    let case = Case::new(SMALL);
    let file = case.out();
    std::fs::write(&file, "not a directory").unwrap();
    let out = unspool(&[
        "run",
        &case.scenario(),
        "--out",
        &file.display().to_string(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("not a directory"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a directory");
}

#[test]
fn a_choice_given_a_number_is_refused_as_not_a_string() {
    // (serde's derived enums said "invalid type: unit variant, expected string only")
    for key in [
        "integrator.error_norm",
        "integrator.descent_events",
        "thread.links",
    ] {
        let set = format!("{key}=5");
        refused(
            SMALL,
            &["--set", "integrator.method=sdirk2", "--set", &set],
            &[key, "invalid type: integer `5`, expected a string"],
        );
    }
}

#[test]
fn a_sweep_whose_points_are_one_run_is_refused_by_check_and_run() {
    // RK4 does not use integrator.tolerance (it is left out of its
    // resolved scenario): the two points are one run
    let swept = format!("{SMALL}\n[sweep]\n\"integrator.tolerance\" = [1e-6, 1e-7]\n");
    let needles = [
        "s.toml",
        "integrator.tolerance",
        "grid points 0 and 1 differ only in integrator.tolerance (1e-6 and 1e-7) and are one run",
    ];
    refused(&swept, &[], &needles);
    let case = Case::new(&swept);
    let out = unspool(&["check", &case.scenario()]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "check: {stderr}");
    for needle in needles {
        assert!(
            stderr.contains(needle),
            "check: expected `{needle}` in: {stderr}"
        );
    }
    // a value listed twice
    let twice = format!("{SMALL}\n[sweep]\n\"thread.damping\" = [1e-3, 1e-2, 1e-3]\n");
    refused(
        &twice,
        &[],
        &["sweep", "grid points 0 and 2 are one run", "listed twice"],
    );
}

#[test]
fn unknown_table_is_refused() {
    refused(
        &format!("{SMALL}\n[bobin]\nradius = 1.0\n"),
        &[],
        // the expected names include the grid's table, which serde never sees
        &["unknown field `bobin`", "`forces`, `sweep`"],
    );
}

#[test]
fn wrong_type_is_refused() {
    refused(
        &with("stiffness = 1e3", "stiffness = \"stiff\""),
        &[],
        &["thread.stiffness", "invalid type"],
    );
}

#[test]
fn a_step_or_an_end_time_f64_cannot_run_names_the_key_given() {
    // a step given longer than the whole run named run.end_time; an end
    // time too short for f64 named integrator.step (the step was "auto")
    for (set, key, needle) in [
        (
            "integrator.step=1e308",
            "integrator.step:",
            "before its first step",
        ),
        (
            "run.end_time=5e-324",
            "run.end_time:",
            "too short for f64 times",
        ),
    ] {
        refused(
            SMALL,
            &["--set", "integrator.method=\"sdirk2\"", "--set", set],
            &[key, needle],
        );
    }
}

#[test]
fn a_centrifugal_pull_beyond_f64_names_the_key_that_overflows_it() {
    // both said "forces: the scene's forces are inf N", in files without [[forces]]
    for (set, key) in [
        ("spacecraft.spin_rate=1e308", "spacecraft.spin_rate:"),
        ("thread.tip_mass=1e308", "thread.tip_mass:"),
        // (hub_offset + L)^2 - hub_offset^2 is inf - inf, a NaN
        ("spacecraft.hub_offset=1e200", "spacecraft.hub_offset:"),
    ] {
        refused(
            SMALL,
            &["--set", set],
            &[key, "centrifugal pull", "beyond f64"],
        );
    }
}

#[test]
fn a_table_given_a_number_is_refused_as_not_a_table() {
    // said "expected struct RawIntegrator", a name of the code's
    let case = Case::new(SMALL);
    let out = case.run(&["--set", "integrator=5"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains("integrator: invalid type: integer `5`, expected a table"),
        "{stderr}"
    );
    assert!(!stderr.contains("Raw"), "{stderr}");
    assert!(!case.out().exists());
}

#[test]
fn fractional_node_count_is_refused() {
    refused(
        &with("nodes = 6", "nodes = 6.5"),
        &[],
        &["thread.nodes", "invalid type"],
    );
}

#[test]
fn non_finite_value_is_refused() {
    refused(
        &with("stiffness = 1e3", "stiffness = nan"),
        &[],
        &["thread.stiffness", "finite"],
    );
    refused(
        &with("rate = 3.5", "rate = inf"),
        &[],
        &["bobbin.rate", "finite"],
    );
}

#[test]
fn fewer_than_two_nodes_is_refused() {
    refused(
        &with("nodes = 6", "nodes = 1"),
        &[],
        &["thread.nodes", "from 2"],
    );
}

#[test]
fn non_positive_radius_is_refused() {
    refused(
        &with("radius = 0.01", "radius = 0.0"),
        &[],
        &["bobbin.radius", "> 0"],
    );
    refused(
        &with("radius = 0.01", "radius = -0.01"),
        &[],
        &["bobbin.radius", "> 0"],
    );
}

#[test]
fn negative_mass_and_damping_are_refused() {
    refused(
        &with("tip_mass = 0.0005", "tip_mass = -0.1"),
        &[],
        &["thread.tip_mass", ">= 0"],
    );
    refused(
        &with("linear_density = 0.000735", "linear_density = -1.0"),
        &[],
        &["thread.linear_density", "> 0"],
    );
    refused(
        &with("damping = 1e-3", "damping = -1e-3"),
        &[],
        &["thread.damping", ">= 0"],
    );
    refused(
        &with("inertia = 0.004", "inertia = 0.0"),
        &[],
        &["spacecraft.inertia", "> 0"],
    );
}

#[test]
fn missing_required_key_is_refused() {
    refused(
        &with("length = 0.5", ""),
        &[],
        &["thread.length", "required"],
    );
}

#[test]
fn sweep_key_that_is_not_a_parameter_is_refused() {
    refused(
        &format!("{SMALL}\n[sweep]\n\"thread.dampin\" = [1e-3, 1e-2]\n"),
        &[],
        &["thread.dampin", "not a scenario parameter"],
    );
    refused(
        &format!("{SMALL}\n[sweep]\n\"name\" = [\"a\", \"b\"]\n"),
        &[],
        &["not a scenario parameter"],
    );
    refused(
        &format!("{SMALL}\n[sweep]\n\"thread.damping\" = []\n"),
        &[],
        &["non-empty array"],
    );
}

#[test]
fn invalid_value_in_a_sweep_is_refused_before_anything_runs() {
    refused(
        &format!("{SMALL}\n[sweep]\n\"thread.damping\" = [1e-3, -1.0]\n"),
        &[],
        &["thread.damping", ">= 0"],
    );
}

#[test]
fn step_above_the_stability_bound_is_refused_with_the_bound() {
    refused(
        &format!("{SMALL}\n[integrator]\nstep = 0.01\n"),
        &[],
        &["integrator.step", "stability bound", "allow_unstable"],
    );
}

#[test]
fn bad_override_is_refused() {
    refused(
        SMALL,
        &["--set", "thread.nodes"],
        &["--set thread.nodes", "KEY=VALUE"],
    );
    refused(
        SMALL,
        &["--set", "thread.nodes=1"],
        &["thread.nodes", "from 2"],
    );
    refused(
        SMALL,
        &["--set", "thread.colour=red"],
        &["unknown field `colour`"],
    );
}

#[test]
fn missing_file_is_refused() {
    let out = unspool(&["run", "/nonexistent/s.toml", "--out", "/nonexistent/out"]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("/nonexistent/s.toml"), "{stderr}");
    // the OS's reason once, not again for each link of the error's chain
    assert_eq!(
        stderr.matches("No such file or directory").count(),
        1,
        "{stderr}"
    );
}

#[test]
fn a_run_too_long_for_its_sample_interval_names_the_interval() {
    // the auto step is at most a sample interval: 1e-12 s samples make the
    // steps (and the rows) many, whatever the stability bound
    refused(
        &format!("{SMALL}[output]\nsample_interval = 1e-12\n"),
        &[],
        &["run.max_node_steps", "a larger output.sample_interval"],
    );
    // a stiff thread at ordinary samples: the interval is not named
    let stiff = Case::new(&with("stiffness = 1e3", "stiffness = 1e9"));
    let out = stiff.run(&["--set", "run.max_node_steps=1e7"]);
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("run.max_node_steps"), "{stderr}");
    assert!(!stderr.contains("output.sample_interval"), "{stderr}");
}

#[test]
fn the_shard_environment_is_read_and_refused_by_name() {
    let case = Case::new(SMALL);
    for (var, value, reason) in [
        (
            "SLURM_ARRAY_TASK_ID",
            "x",
            "SLURM_ARRAY_TASK_ID=x is not a whole number",
        ),
        ("JOB_COMPLETION_INDEX", "1", "set UNSPOOL_SHARD_COUNT"),
    ] {
        let out = common::run_into(
            &case.dir.path().join("s.toml"),
            &case.out(),
            &[],
            &[(var, value)],
        );
        assert_eq!(out.status.code(), Some(2), "{var}");
        assert!(
            String::from_utf8_lossy(&out.stderr).contains(reason),
            "{var}"
        );
        assert!(!case.out().exists());
    }
    // the help names every variable, as clap reads them
    let help = String::from_utf8(unspool(&["run", "--help"]).stdout).unwrap();
    for var in [
        "SLURM_ARRAY_TASK_ID",
        "SLURM_ARRAY_TASK_MIN",
        "SLURM_ARRAY_TASK_STEP",
        "SLURM_ARRAY_TASK_COUNT",
        "JOB_COMPLETION_INDEX",
        "UNSPOOL_SHARD_COUNT",
    ] {
        assert!(help.contains(&format!("[env: {var}")), "{var}");
    }
}

fn reader(path: &Path) -> SerializedFileReader<File> {
    SerializedFileReader::new(File::open(path).unwrap()).unwrap()
}

fn metadata(reader: &SerializedFileReader<File>, key: &str) -> Option<String> {
    reader
        .metadata()
        .file_metadata()
        .key_value_metadata()?
        .iter()
        .find(|kv| kv.key == key)
        .and_then(|kv| kv.value.clone())
}

fn column_names(reader: &SerializedFileReader<File>) -> Vec<String> {
    reader
        .metadata()
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect()
}

#[test]
fn a_run_writes_the_documented_tables_with_metadata() {
    let case = Case::new(&format!(
        "{SMALL}\n[sweep]\n\"thread.damping\" = [1e-3, 1e-2]\n"
    ));
    let out = case.run(&[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary = reader(&case.out().join("summary.parquet"));
    assert_eq!(summary.metadata().file_metadata().num_rows(), 2);
    let documented: Vec<String> = unspool::output::tables::summary_columns()
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    assert_eq!(column_names(&summary), documented);
    assert!(
        metadata(&summary, "unspool.scenario")
            .unwrap()
            .contains("[sweep]")
    );
    let runs: Vec<PathBuf> = std::fs::read_dir(case.out().join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(runs.len(), 2);
    for run in runs {
        let id = run.file_name().unwrap().to_string_lossy().into_owned();
        let ts = reader(&case.out().join("timeseries").join(format!("{id}.parquet")));
        let documented: Vec<String> = unspool::output::tables::timeseries_columns()
            .iter()
            .map(|c| c.name.to_string())
            .collect();
        assert_eq!(column_names(&ts), documented);
        // full deployment at 0.5/(0.01·3.5) = 14.29 s: t = 0, every 0.01 s, and the end
        let rows = ts.metadata().file_metadata().num_rows();
        assert_eq!(
            rows,
            1 + (0.5f64 / (0.01 * 3.5) / 0.01).floor() as i64 + 1,
            "samples"
        );
        let resolved = metadata(&ts, "unspool.scenario").unwrap();
        assert!(resolved.contains("stiffness = 1000.0"), "{resolved}");
        assert_eq!(
            metadata(&ts, "unspool.version").as_deref(),
            Some(env!("CARGO_PKG_VERSION"))
        );
        let run_id = run.file_name().unwrap().to_string_lossy().to_string();
        assert_eq!(metadata(&ts, "unspool.run_id"), Some(run_id));
    }
    // nothing left under a temporary name
    assert_eq!(common::partials_under(&case.out()), Vec::<PathBuf>::new());
}

#[test]
fn the_help_says_what_the_exit_codes_of_a_refusal_and_a_divergence_mean() {
    // the code each ends with, looked up in `unspool --help`
    let help = unspool(&["--help"]);
    assert_eq!(help.status.code(), Some(0));
    let help = String::from_utf8_lossy(&help.stdout);
    let meaning = |code: i32| {
        let codes = help.split("Exit codes:").nth(1).expect("an exit-code list");
        codes
            .lines()
            .find_map(|l| l.trim_start().strip_prefix(&format!("{code}  ")))
            .unwrap_or_else(|| panic!("exit code {code} not listed in: {help}"))
            .to_string()
    };
    let diverged = Case::new(&format!(
        "{SMALL}\n[integrator]\nstep = 0.002\nallow_unstable = true\n"
    ))
    .run(&[]);
    assert!(meaning(diverged.status.code().unwrap()).contains("diverged"));
    let refused = Case::new(&with("nodes = 6", "nodes = 1")).run(&[]);
    assert!(meaning(refused.status.code().unwrap()).contains("refused"));
}

#[test]
fn a_forced_divergence_is_recorded_and_exits_3() {
    let case = Case::new(&format!(
        "{SMALL}\n[integrator]\nstep = 0.002\nallow_unstable = true\n"
    ));
    let out = case.run(&[]);
    assert_eq!(
        out.status.code(),
        Some(3),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("diverged"), "{stdout}");
    let summary = reader(&case.out().join("summary.parquet"));
    let row = summary.get_row_iter(None).unwrap().next().unwrap().unwrap();
    let text = row.to_string();
    assert!(text.contains("status: \"diverged\""), "{text}");
    assert!(
        text.contains("non-finite") && text.contains("node"),
        "{text}"
    );
}

#[test]
fn run_ids_are_stable_and_depend_on_parameters_only() {
    let a = Case::new(SMALL);
    let b = Case::new(&SMALL.replace("name = \"small\"", "name = \"renamed\""));
    let c = Case::new(&with("damping = 1e-3", "damping = 2e-3"));
    let id = |case: &Case| {
        let out = unspool(&["check", &case.scenario()]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout).to_string();
        let mut lines = text.lines().skip_while(|l| !l.starts_with("run_id"));
        lines
            .nth(1)
            .unwrap()
            .split_whitespace()
            .next()
            .unwrap()
            .to_string()
    };
    assert_eq!(id(&a), id(&b));
    assert_ne!(id(&a), id(&c));
}

#[test]
fn tradeoff_scores_each_setting_against_the_reference() {
    use arrow::array::{Array, BooleanArray, Float64Array, StringArray};
    let case = Case::new(SMALL);
    let out_dir = case.out().display().to_string();
    let out = unspool(&[
        "tradeoff",
        &case.scenario(),
        "--set",
        "integrator.method=sdirk2",
        "--vary",
        "integrator.step=1e-3,4e-3",
        "--reference",
        "integrator.method=rk4",
        "--reference",
        "integrator.step=auto",
        "--out",
        &out_dir,
        "--jobs",
        "2",
    ]);
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains("reference") && stdout.contains("sdirk2"),
        "{stdout}"
    );
    let (_, batches) =
        unspool::output::tables::read_batches(&case.out().join("tradeoff.parquet")).unwrap();
    let batch = &batches[0];
    assert_eq!(batch.num_rows(), 3);
    let column = |name: &str| batch.column_by_name(name).unwrap().clone();
    let method = column("method");
    let method = method.as_any().downcast_ref::<StringArray>().unwrap();
    let reference = column("reference");
    let reference = reference.as_any().downcast_ref::<BooleanArray>().unwrap();
    let step = column("step");
    let step = step.as_any().downcast_ref::<Float64Array>().unwrap();
    let rms = column("dv_rms_err_deg");
    let rms = rms.as_any().downcast_ref::<Float64Array>().unwrap();
    let pareto = column("pareto");
    let pareto = pareto.as_any().downcast_ref::<BooleanArray>().unwrap();
    // the reference first, RK4, no error against itself, on the front
    assert!(reference.value(0) && method.value(0) == "rk4");
    assert_eq!(rms.value(0), 0.0);
    assert!(pareto.value(0));
    // sdirk2 is second order: four times the step, about sixteen times the error
    let (fine, coarse) = if step.value(1) < step.value(2) {
        (rms.value(1), rms.value(2))
    } else {
        (rms.value(2), rms.value(1))
    };
    assert!(
        fine > 0.0 && coarse > 4.0 * fine,
        "dv RMS {fine} vs {coarse}"
    );
    assert!((1..3).all(|i| !reference.value(i) && method.value(i) == "sdirk2"));
    assert!(!rms.is_null(1) && !rms.is_null(2));
    // and the slope of the error against the step, printed, is that order
    let slope: f64 = stdout
        .split("dv RMS error against integrator.step (sdirk2): slope ")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| panic!("no slope in {stdout}"));
    assert!((slope - 2.0).abs() < 0.5, "observed order {slope}");
}

#[test]
fn tradeoff_needs_a_single_reference_run() {
    let case = Case::new(&format!(
        "{SMALL}\n[sweep]\n\"thread.damping\" = [1e-3, 1e-2]\n"
    ));
    let out = unspool(&[
        "tradeoff",
        &case.scenario(),
        "--vary",
        "integrator.step=1e-4,2e-4",
        "--out",
        &case.out().display().to_string(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("thread.damping"), "{stderr}");
    assert!(!case.out().exists());
}

#[test]
fn bad_force_expressions_are_refused_with_the_expression_and_the_reason() {
    let force = |fx: &str| format!("{SMALL}\n[[forces]]\nkind = \"expression\"\nfx = \"{fx}\"\n");
    refused(
        &force("k*x"),
        &[],
        &["forces[0].fx", "unknown name `k`", "x, y, z, vx, vy, vz, t"],
    );
    refused(&force("x*(1+"), &[], &["forces[0].fx", "`x*(1+`"]);
    refused(
        &force("1/(2-2)"),
        &[],
        &["forces[0].fx", "`1/(2-2)`", "inf", "at the tip at Q"],
    );
    refused(&force("sqrt(-1-x)"), &[], &["forces[0].fx", "NaN"]);
    // a field another kind uses, and a missing one
    refused(
        &format!("{SMALL}\n[[forces]]\nkind = \"gravity\"\nforce = [0.0, 0.0, 1.0]\n"),
        &[],
        &["forces[0].force", "is not used"],
    );
    refused(
        &format!("{SMALL}\n[[forces]]\nkind = \"uniform\"\n"),
        &[],
        &["forces[0].force", "is required"],
    );
    // named constants are known
    let case = Case::new(&format!(
        "{SMALL}\n[constants]\nk = 1e-4\n[[forces]]\nkind = \"expression\"\nfy = \"k*vx\"\n[run]\nend_time = 0.5\n"
    ));
    let out = case.run(&["--set", "output.mcap=false"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn bobbin_laws_that_reverse_or_do_not_start_at_zero_are_refused() {
    let law = |lines: &str| SMALL.replace("rate = 3.5\n", lines);
    refused(
        &law("law = \"expression\"\nphi = \"3.5*t + 5*sin(t)\"\n"),
        &[],
        &[
            "bobbin.phi",
            "`3.5*t + 5*sin(t)` reverses",
            "non-decreasing",
        ],
    );
    refused(
        &law("law = \"expression\"\nphi = \"sin(t)\"\n"),
        &[],
        &["bobbin.phi", "never reaches full deployment"],
    );
    refused(
        &law("law = \"expression\"\nphi = \"t + 1\"\n"),
        &[],
        &["bobbin.phi", "phi(0) = 0"],
    );
    refused(
        &law("law = \"profile\"\nprofile = [[0.0, 3.5], [1.0, -1.0]]\n"),
        &[],
        &["bobbin.profile[1]", "cannot reverse"],
    );
    refused(
        &law("law = \"profile\"\nprofile = [[1.0, 3.5]]\n"),
        &[],
        &["bobbin.profile[0]", "must start at t = 0"],
    );
    refused(
        &law("law = \"ramp\"\nrate = 3.5\n"),
        &[],
        &["bobbin.ramp_time", "is required"],
    );
    refused(
        &law("law = \"profile\"\nrate = 3.5\nprofile = [[0.0, 3.5]]\n"),
        &[],
        &["bobbin.rate", "is not used by bobbin.law = \"profile\""],
    );
    refused(
        &format!("{SMALL}\n[run]\nrelease = true\n"),
        &[],
        &["run.release", "run.end_time"],
    );
    // a good expression law runs: φ = 3.5·t + 0.1·t², its rates by exmex
    let case = Case::new(&law("law = \"expression\"\nphi = \"3.5*t + 0.1*t^2\"\n"));
    let out = case.run(&["--set", "output.mcap=false"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn the_version_names_the_commit() {
    let out = unspool(&["--version"]);
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let version = format!("unspool {} (", env!("CARGO_PKG_VERSION"));
    assert!(text.starts_with(&version), "{text}");
    // in a clone: the commit's 12 hex digits, as git names HEAD
    let head = std::process::Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .ok()
        .filter(|o| o.status.success());
    if let Some(head) = head {
        let sha = String::from_utf8(head.stdout).unwrap();
        assert!(text.contains(sha.trim()), "{text} does not name {sha}");
    }
}

#[test]
fn completions_and_the_manual_cover_every_command() {
    let commands = [
        "run", "plan", "merge", "verify", "check", "keys", "plot", "tradeoff",
    ];
    for shell in ["bash", "zsh", "fish"] {
        let out = unspool(&["completions", shell]);
        assert!(out.status.success(), "{shell}");
        let script = String::from_utf8(out.stdout).unwrap();
        for command in commands {
            assert!(script.contains(command), "{shell}: {command}");
        }
        assert!(script.contains("shard-index"), "{shell}");
    }
    let out = unspool(&["man"]);
    assert!(out.status.success());
    let page = String::from_utf8(out.stdout).unwrap();
    assert!(
        page.starts_with(".ie") || page.contains(".TH unspool"),
        "{page}"
    );
    for command in commands {
        assert!(page.contains(&format!("unspool\\-{command}")), "{command}");
    }
}

#[test]
fn progress_always_draws_the_bar_when_stderr_is_not_a_terminal() {
    let case = Case::new(SMALL);
    let (s, o) = (case.scenario(), case.out().display().to_string());
    // stderr is a pipe here: `auto` writes plain lines, `always` the bar
    for (progress, bar) in [("auto", false), ("always", true)] {
        let out = unspool(&["run", &s, "--out", &o, "--force", "--progress", progress]);
        assert!(out.status.success(), "{progress}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(err.contains("% of node-steps"), bar, "{progress}: {err}");
        assert!(err.contains("completed"), "{progress}: {err}");
    }
}

#[test]
fn an_epoch_that_is_no_time_is_refused() {
    refused(
        SMALL,
        &["--set", "output.epoch=\"2000-02-30T00:00:00Z\""],
        &["output.epoch", "YYYY-MM-DDTHH:MM:SSZ"],
    );
}

#[test]
fn quiet_prints_nothing_and_the_exit_code_tells() {
    let case = Case::new(SMALL);
    let (s, o) = (case.scenario(), case.out().display().to_string());
    let out = unspool(&["run", &s, "--out", &o, "--quiet"]);
    assert!(out.status.success());
    assert!(out.stdout.is_empty() && out.stderr.is_empty(), "{out:?}");
    assert!(case.out().join("summary.parquet").is_file());
    // an error still speaks
    let out = unspool(&["run", &s, "--out", &o, "-q", "--set", "thread.nodes=1"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("thread.nodes"));
    let out = unspool(&["run", &s, "--quiet", "--progress", "never"]);
    assert_eq!(
        out.status.code(),
        Some(2),
        "--quiet and --progress conflict"
    );
}

#[test]
fn run_says_when_rk4_would_have_been_faster() {
    // the paper's blade spinning on a 1 m bobbin: each descent sets the links
    // ringing, and sdirk2's steps shrink to resolve the torque's ringing
    // (plan names it too: tests/adaptive.rs); on the Coriolis-dominated
    // corner of tests/extremes.rs sdirk3's steps are longer than RK4's but
    // its Newton iterations more than twice RK4's steps; on the
    // paper's 1 cm bobbin, and for RK4 itself, there is nothing to say (the
    // advice is of the cost: no error estimate, which on the corner, whose
    // blade whips, would end the run inaccurate)
    let blade = |radius: &str, rate: &str, spin: &str, method: &str| {
        format!(
            "[thread]\nlength = 5.0\nlinear_density = 0.000735\ntip_mass = 0.0005\n\
             nodes = 20\nstiffness = 1e7\ndamping = 1e-3\n[bobbin]\nradius = {radius}\n\
             rate = {rate}\n[spacecraft]\ninertia = 0.004\nspin_rate = {spin}\n\
             hub_offset = 0.05\n[integrator]\nmethod = \"{method}\"\n[run]\nend_time = 0.1\n\
             error_estimate = false\n[output]\nmcap = false\n"
        )
    };
    let advice = |scenario: String| {
        let case = Case::new(&scenario);
        let out = unspool(&[
            "run",
            &case.scenario(),
            "--out",
            &case.out().display().to_string(),
            "--progress",
            "never",
        ]);
        let stderr = String::from_utf8_lossy(&out.stderr).to_string();
        assert_eq!(out.status.code(), Some(0), "{stderr}");
        stderr
            .lines()
            .find(|l| l.contains("integrator.method = \"rk4\" would be faster"))
            .map(str::to_string)
    };
    let named = advice(blade("1.0", "3.5", "6.0", "sdirk2"))
        .expect("no advice for sdirk2 on the 1 m bobbin");
    assert!(named.contains("more than twice the"), "{named}");
    assert!(advice(blade("0.01", "1e3", "60.0", "sdirk3")).is_some());
    assert_eq!(advice(blade("0.01", "3.5", "6.0", "sdirk2")), None);
    assert_eq!(advice(blade("1.0", "3.5", "6.0", "rk4")), None);
}

#[test]
fn auto_writes_the_run_of_the_method_it_ran_and_nothing_of_the_other() {
    // the Coriolis-dominated corner: sdirk2 gives way to RK4 at t = 0.07 s
    // of 0.5; the small scene at c = 1e8: sdirk2 throughout
    for (scenario, ran) in [
        (common::coriolis(), "rk4"),
        (with("stiffness = 1e3", "stiffness = 1e8"), "sdirk2"),
    ] {
        let case = Case::new(&format!("{scenario}\n[integrator]\nmethod = \"auto\"\n"));
        let out = case.run(&["--format", "json"]);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{stderr}");
        // no advice to use RK4: auto has chosen
        assert!(!stderr.contains("would be faster"), "{stderr}");
        let document: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let summary = &document["runs"][0]["summary"];
        assert_eq!(summary["method_run"], ran, "{summary}");
        let message = summary["message"].as_str().unwrap();
        assert!(message.contains(&format!("ran {ran}")), "{message}");
        // the run's files whole, none of the first attempt's left behind
        assert_eq!(common::partials_under(&case.out()), Vec::<PathBuf>::new());
        let id = document["runs"][0]["run_id"].as_str().unwrap();
        let run = case.out().join("runs").join(id);
        for file in ["states.mcap", "summary.parquet", "complete.toml"] {
            assert!(run.join(file).is_file(), "{file} missing");
        }
        let series = case.out().join("timeseries").join(format!("{id}.parquet"));
        assert!(series.is_file(), "{} missing", series.display());
        // the table's parameter says what was asked, its result what ran
        let summary = reader(&case.out().join("summary.parquet"));
        let names = column_names(&summary);
        let row = summary.get_row_iter(None).unwrap().next().unwrap().unwrap();
        let text = |name: &str| {
            let i = names.iter().position(|n| n == name).unwrap();
            row.get_string(i).unwrap().clone()
        };
        assert_eq!(
            (text("method"), text("method_run")),
            ("auto".into(), ran.into())
        );
    }
}

/// A directory of [`SMALL`] run for 0.2 s without MCAP, its grid complete.
fn finished_small() -> Case {
    let case = Case::new(SMALL);
    let out = case.run(&["--set", "run.end_time=0.2", "--set", "output.mcap=false"]);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    case
}

#[test]
fn a_standard_output_that_cannot_be_written_is_an_error_not_a_panic() {
    // /dev/full fails every write with ENOSPC: the command ends with the
    // error on standard error and exit 1, never a panic (exit 101); a
    // standard error that cannot be written loses its lines, not the command
    let full = Path::new("/dev/full");
    if !full.exists() {
        eprintln!("skipped: this system has no /dev/full");
        return;
    }
    let case = finished_small();
    let dir = case.out().display().to_string();
    let to = |stdout: bool, args: &[&str]| {
        let file = File::options().write(true).open(full).unwrap();
        let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_unspool"));
        command.args(args);
        if stdout {
            command.stdout(file);
        } else {
            command.stderr(file);
        }
        command.output().unwrap()
    };
    for args in [
        &["verify", &dir][..],
        &["keys"],
        &["check", &case.scenario()],
    ] {
        let out = to(true, args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{args:?}: {stderr}");
        assert!(!stderr.contains("panicked"), "{args:?}: {stderr}");
        assert!(
            stderr.contains("writing to standard output"),
            "{args:?}: {stderr}"
        );
    }
    // verify's own code survives a standard error that cannot be written
    let out = to(false, &["verify", &dir]);
    assert_eq!(out.status.code(), Some(0));
    std::fs::remove_file(case.out().join("summary.parquet")).unwrap();
    let scenario = case.scenario();
    let rerun = [
        &scenario,
        "--out",
        &dir,
        "--set",
        "run.end_time=0.2",
        "--set",
        "output.mcap=false",
    ];
    let run = to(false, &[&["run"][..], &rerun].concat());
    assert_eq!(run.status.code(), Some(0));
    assert!(case.out().join("summary.parquet").exists());
}

/// `unspool run` of [`SMALL`] into `out` (two runs on two workers, no MCAP
/// unless `mcap`) under the resource limit `resource` of `bytes`.
fn run_under_limit(
    resource: libc::__rlimit_resource_t,
    bytes: u64,
    out: &Path,
    mcap: bool,
) -> Output {
    use std::os::unix::process::CommandExt;
    let scenario = out.with_extension("toml");
    std::fs::write(&scenario, SMALL).unwrap();
    let mut command = std::process::Command::new(env!("CARGO_BIN_EXE_unspool"));
    command.args([
        "run",
        &scenario.display().to_string(),
        "--out",
        &out.display().to_string(),
    ]);
    command.args([
        "--jobs",
        "2",
        "--set",
        "sweep.\"thread.damping\"=[1e-3, 1e-2]",
    ]);
    command.args(["--set", &format!("output.mcap={mcap}")]);
    // SAFETY: setrlimit is async-signal-safe, called in the child before exec
    unsafe {
        command.pre_exec(move || {
            let limit = libc::rlimit {
                rlim_cur: bytes,
                rlim_max: bytes,
            };
            if libc::setrlimit(resource, &limit) == 0 {
                Ok(())
            } else {
                Err(std::io::Error::last_os_error())
            }
        });
    }
    command.output().unwrap()
}

#[test]
fn an_address_space_limit_is_met_or_named_never_an_abort() {
    // under `ulimit -v` the command either runs (a grid of two runs on two
    // workers needs some 40 MB of address space; a 64 MB stack for the
    // expression parser and glibc's 64 MB arena per thread made it need
    // 100-150 MB, and abort under less) or ends with exit 1 and a message
    // naming the limit, never an abort (134) or a panic (101)
    let dir = tempfile::tempdir().unwrap();
    let out = run_under_limit(libc::RLIMIT_AS, 80 << 20, &dir.path().join("roomy"), false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
    let tight = dir.path().join("tight");
    let out = run_under_limit(libc::RLIMIT_AS, 35 << 20, &tight, false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    // the allocation that fails (here at 35 MB), or under a little less the
    // worker threads' stacks: the process ends naming the limit (exit 1);
    // or zstd's own allocation (C's malloc, not Rust's allocator) fails in
    // a table's writer, and that run ends in `error`, naming it, while the
    // command goes on (exit 3). Which fails first depends on the layout: it
    // moved from the first to the second with the byte-stream-split tables
    // and the stripped binary, which came in together.
    match out.status.code() {
        Some(1) => assert!(
            stderr.contains("out of memory") && stderr.contains("ulimit -v")
                || stderr.contains("cannot start 2 worker threads"),
            "{stderr}"
        ),
        Some(3) => assert!(
            stderr.contains(" error: ") && stderr.contains("out of memory"),
            "{stderr}"
        ),
        code => panic!("exit {code:?}: {stderr}"),
    }
    assert!(!stderr.contains("panicked"), "{stderr}");
    // and what it wrote is whole: with room, a rerun completes the grid
    let out = run_under_limit(libc::RLIMIT_AS, 80 << 20, &tight, false);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(0), "{stderr}");
}

#[test]
fn a_file_past_the_size_limit_is_a_named_write_error_not_a_silent_kill() {
    // `ulimit -f` of 8 KB, under a run's MCAP and tables: SIGXFSZ killed the
    // process silently (exit 153); now the write fails with EFBIG, named
    let dir = tempfile::tempdir().unwrap();
    let out = run_under_limit(libc::RLIMIT_FSIZE, 8 << 10, &dir.path().join("big"), true);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        matches!(out.status.code(), Some(1 | 3)),
        "{:?}: {stderr}",
        out.status
    );
    assert!(stderr.contains("File too large"), "{stderr}");
}

#[test]
fn merge_and_verify_of_an_unreadable_grid_suggest_what_exists() {
    // --replace-grid is run's: merge and verify lack it, and said to use it
    let case = finished_small();
    std::fs::write(case.out().join("grid.toml"), "runs = [").unwrap();
    let dir = case.out().display().to_string();
    for command in ["merge", "verify"] {
        let done = unspool(&[command, &dir]);
        let stderr = String::from_utf8_lossy(&done.stderr);
        assert_eq!(done.status.code(), Some(2), "{command}: {stderr}");
        assert!(
            stderr.contains("grid.toml: unreadable"),
            "{command}: {stderr}"
        );
        assert!(
            stderr.contains("`unspool run`") && !stderr.contains("use --replace-grid"),
            "{command}: {stderr}"
        );
    }
}

#[test]
fn man_writes_a_page_for_every_subcommand_the_top_page_refers_to() {
    let dir = tempfile::tempdir().unwrap();
    let out = unspool(&["man", "--out", &dir.path().display().to_string()]);
    assert_eq!(out.status.code(), Some(0));
    let top = std::fs::read_to_string(dir.path().join("unspool.1")).unwrap();
    // roff escapes the dash: "unspool\-run(1)"
    let referred: Vec<&str> = top
        .split("unspool\\-")
        .skip(1)
        .filter_map(|rest| rest.split_once("(1)").map(|(name, _)| name))
        .collect();
    assert!(
        referred.contains(&"run") && referred.contains(&"plot"),
        "{referred:?}"
    );
    for name in referred {
        let page = dir.path().join(format!("unspool-{name}.1"));
        assert!(
            page.is_file(),
            "unspool.1 refers to unspool-{name}(1), not written"
        );
    }
    // and man reads them, where it is installed
    if let Ok(rendered) = std::process::Command::new("man")
        .args([
            "-l",
            &dir.path().join("unspool-run.1").display().to_string(),
        ])
        .env("MANPAGER", "cat")
        .env("MANWIDTH", "100")
        .output()
    {
        let text = String::from_utf8_lossy(&rendered.stdout);
        assert!(text.contains("--replace-grid"), "{text}");
    }
}

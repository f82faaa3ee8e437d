//! Every output of the bundled scenarios, shortened, against committed
//! digests: a change that is meant to leave the results alone (a refactoring,
//! a faster kernel with the same arithmetic) must leave this test green.
//!
//! Per file: the SHA-256 of its bytes, except for the tables that carry wall
//! times (`summary.parquet`, `tradeoff.parquet`), whose digest covers the
//! schema, the key-value metadata and every value of every other column, and
//! the completion markers, whose digest leaves out the process that wrote
//! them and the recorded checksum of those tables. The claims (`.claims/`)
//! name processes and are left out.
//! `UNSPOOL_BLESS=1 cargo test --release --test outputs` rewrites the digests
//! after an intended change; the commit that does so says why. It refuses
//! where a run's outputs changed under the same run id: a change of what a
//! run writes bumps `MODEL_VERSION`, which is in every run id, so that a
//! directory written before it is not resumed or merged with the new runs.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};

use arrow::array::{Array, AsArray};
use arrow::datatypes::{DataType, Float64Type, Int64Type, UInt32Type, UInt64Type};
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use sha2::{Digest, Sha256};

mod common;

/// Columns that measure the machine, not the model.
const TIMING: &[&str] = &["wall_s", "ns_per_node_step", "speedup", "pareto"];

/// One case: a bundled scenario and the arguments that shorten it.
struct Case {
    label: &'static str,
    scenario: &'static str,
    args: &'static [&'static str],
}

/// The bundled scenarios, each cut to a second or so of wall time, with
/// enough simulated time for descents, velocity turns and (with sdirk2)
/// exact descent events to happen.
const CASES: &[Case] = &[
    Case {
        label: "quickstart",
        scenario: "quickstart.toml",
        args: &["--set", "run.end_time=2.0", "--set", "bobbin.rate=35.0"],
    },
    Case {
        label: "paper-free-unwind",
        scenario: "paper-free-unwind.toml",
        args: &["--set", "run.end_time=1.5"],
    },
    Case {
        label: "paper-heliogyro",
        scenario: "paper-heliogyro.toml",
        args: &["--set", "run.end_time=0.2"],
    },
    Case {
        label: "paper-stiffness",
        scenario: "paper-stiffness.toml",
        args: &["--set", "run.end_time=0.1"],
    },
    Case {
        label: "ground-test-gravity",
        scenario: "ground-test-gravity.toml",
        args: &[],
    },
    Case {
        label: "sunlit-heliogyro",
        scenario: "sunlit-heliogyro.toml",
        args: &[],
    },
    Case {
        label: "spiral-film",
        scenario: "spiral-film.toml",
        args: &["--set", "run.end_time=300.0"],
    },
    Case {
        label: "spin-deploy-brake",
        scenario: "spin-deploy-brake.toml",
        args: &["--set", "run.end_time=2.0"],
    },
];

fn sha(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The digest of a Parquet table without its timing columns.
fn table_digest(path: &Path) -> String {
    let builder = ParquetRecordBatchReaderBuilder::try_new(File::open(path).unwrap()).unwrap();
    let mut hasher = Sha256::new();
    let mut kv: Vec<(String, String)> = builder
        .metadata()
        .file_metadata()
        .key_value_metadata()
        .map(|kv| {
            kv.iter()
                .map(|e| (e.key.clone(), e.value.clone().unwrap_or_default()))
                .collect()
        })
        .unwrap_or_default();
    kv.sort();
    for (k, v) in kv {
        hasher.update(format!("kv {k}={v}\n"));
    }
    let schema = builder.schema().clone();
    for field in schema.fields() {
        hasher.update(format!(
            "field {} {:?} {}\n",
            field.name(),
            field.data_type(),
            field.is_nullable()
        ));
    }
    for batch in builder.build().unwrap() {
        let batch = batch.unwrap();
        for (field, column) in schema.fields().iter().zip(batch.columns()) {
            if TIMING.contains(&field.name().as_str()) {
                continue;
            }
            hasher.update(format!("column {}\n", field.name()));
            for i in 0..column.len() {
                if column.is_null(i) {
                    hasher.update(b"null;");
                    continue;
                }
                let cell = match column.data_type() {
                    DataType::Float64 => {
                        format!(
                            "{:016x}",
                            column.as_primitive::<Float64Type>().value(i).to_bits()
                        )
                    }
                    DataType::Int64 => column.as_primitive::<Int64Type>().value(i).to_string(),
                    DataType::UInt64 => column.as_primitive::<UInt64Type>().value(i).to_string(),
                    DataType::UInt32 => column.as_primitive::<UInt32Type>().value(i).to_string(),
                    DataType::Utf8 => column.as_string::<i32>().value(i).to_string(),
                    DataType::Boolean => column.as_boolean().value(i).to_string(),
                    DataType::Dictionary(_, _) => {
                        let dict = column.as_any_dictionary();
                        let key = dict.normalized_keys()[i];
                        dict.values().as_string::<i32>().value(key).to_string()
                    }
                    other => panic!("{}: no digest for a {other:?} column", path.display()),
                };
                hasher.update(cell.as_bytes());
                hasher.update(b";");
            }
        }
    }
    hasher
        .finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// The digest of a completion marker without the process that wrote it and
/// without the checksum of the run's summary table (it holds wall times).
fn marker_digest(path: &Path) -> String {
    let mut marker: toml::Table = toml::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    marker.remove("computed_by");
    if let Some(toml::Value::Array(outputs)) = marker.get_mut("outputs") {
        for output in outputs.iter_mut().filter_map(toml::Value::as_table_mut) {
            if output.get("file").and_then(toml::Value::as_str) == Some("summary.parquet") {
                output.remove("bytes");
                output.remove("blake3");
            }
        }
    }
    sha(toml::to_string(&marker).unwrap().as_bytes())
}

/// Every file under `dir`, relative path → digest.
fn digests(dir: &Path, prefix: &str, out: &mut BTreeMap<String, String>) {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for path in entries {
        let name = path.file_name().unwrap().to_string_lossy().to_string();
        let key = format!("{prefix}/{name}");
        if path.is_dir() {
            if !name.starts_with('.') {
                digests(&path, &key, out);
            }
        } else if name == "complete.toml" {
            out.insert(key, format!("marker {}", marker_digest(&path)));
        } else if name == "summary.parquet" || name == "tradeoff.parquet" {
            out.insert(key, format!("table {}", table_digest(&path)));
        } else {
            out.insert(
                key,
                format!("bytes {}", sha(&std::fs::read(&path).unwrap())),
            );
        }
    }
}

/// A digest table's text as file → digest.
fn parse_digests(text: &str) -> BTreeMap<&str, &str> {
    text.lines().filter_map(|l| l.split_once(' ')).collect()
}

/// The files of a digest table that changed (or came or went) from `old` to `new`.
fn changed_files<'a>(old: &'a str, new: &'a str) -> Vec<&'a str> {
    let (old, new) = (parse_digests(old), parse_digests(new));
    let mut changed: Vec<&str> = old
        .keys()
        .chain(new.keys())
        .filter(|k| old.get(*k) != new.get(*k))
        .copied()
        .collect();
    changed.sort_unstable();
    changed.dedup();
    changed
}

/// The files of one run (under `/runs/<id>/`, or its `/timeseries/<id>.parquet`)
/// whose digest differs between `old` and `new` while the run id is the
/// same in both: outputs that changed under an unchanged run id.
fn changed_under_same_run_id<'a>(old: &'a str, new: &'a str) -> Vec<&'a str> {
    let new = parse_digests(new);
    parse_digests(old)
        .into_iter()
        .filter(|(file, digest)| {
            (file.starts_with("/runs/") || file.starts_with("/timeseries/"))
                && new.get(file).is_some_and(|d| d != digest)
        })
        .map(|(file, _)| file)
        .collect()
}

fn check(out: &Path, expected: &Path, what: String) {
    let mut table = BTreeMap::new();
    digests(out, "", &mut table);
    let text: String = table.iter().map(|(k, v)| format!("{k} {v}\n")).collect();
    let committed = std::fs::read_to_string(expected).unwrap_or_default();
    if std::env::var_os("UNSPOOL_BLESS").is_some() && committed != text {
        // A run id names one run's outputs (resumed sweeps and `merge` keep
        // what a directory holds under it): outputs that change must come
        // with a new MODEL_VERSION, which changes every run id.
        let same_id = changed_under_same_run_id(&committed, &text);
        assert!(
            same_id.is_empty(),
            "{what}: not blessed: {same_id:?} changed under the same run ids; a change of a run's outputs \
             bumps MODEL_VERSION (src/scenario/mod.rs), so that directories written before it are not \
             resumed or merged with these"
        );
        std::fs::write(expected, &text).unwrap();
        return;
    }
    if committed != text {
        panic!(
            "{what}: outputs differ from {} in {:?} (UNSPOOL_BLESS=1 rewrites it after an intended change)",
            expected.display(),
            changed_files(&committed, &text)
        );
    }
}

fn golden(label: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/golden")
        .join(format!("{label}.txt"))
}

#[test]
fn bundled_scenarios_write_the_committed_outputs() {
    let scenarios = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
    let tmp = tempfile::tempdir().unwrap();
    for case in CASES {
        let out = tmp.path().join(case.label);
        let run = common::run_into(
            &scenarios.join(case.scenario),
            &out,
            &[case.args, &["--jobs", "2"]].concat(),
            &[],
        );
        assert!(
            run.status.success(),
            "{}: {}",
            case.label,
            String::from_utf8_lossy(&run.stderr)
        );
        check(
            &out,
            &golden(case.label),
            format!("scenario {}", case.label),
        );
    }
}

#[test]
fn a_tradeoff_writes_the_committed_table() {
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/quickstart.toml");
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("tradeoff");
    let (s, o) = (scenario.display().to_string(), out.display().to_string());
    let run = common::unspool(
        &[
            "tradeoff",
            &s,
            "--set",
            "run.end_time=1.0",
            "--set",
            "thread.damping=1e-3",
            "--vary",
            "integrator.method=rk4,sdirk2",
            "--out",
            &o,
        ],
        &[],
    );
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    check(&out, &golden("tradeoff"), "tradeoff".into());
}

//! The README's commands, run in the order a reader meets them, as written,
//! in a fresh directory holding a copy of `scenarios/`: a newcomer who
//! follows it must not be refused halfway. Each command that computes
//! (`run`, `plan`, `tradeoff`) is bounded to a short flight with one more
//! `--set run.end_time=…`, the only change made to it; `./scripts/test`
//! (this suite) and `pip install` (tests/python builds the package) are
//! left out, as are the Python blocks (tests/python runs their like).

use std::path::Path;
use std::process::Command;

/// Simulated seconds each computing command is bounded to.
const BOUND_S: &str = "0.3";

/// The shell commands of the README's indented code blocks (four spaces, a
/// blank line before, outside fenced blocks), continuation lines joined.
fn commands(readme: &str) -> Vec<String> {
    let mut commands = Vec::new();
    let (mut fenced, mut block, mut previous_blank) = (false, false, true);
    let mut pending = String::new();
    for line in readme.lines() {
        if line.starts_with("```") {
            fenced = !fenced;
            continue;
        }
        let indented = line.strip_prefix("    ");
        block = !fenced && indented.is_some() && (block || previous_blank);
        previous_blank = line.trim().is_empty();
        let Some(text) = indented.filter(|_| block) else {
            continue;
        };
        let text = text.trim_end();
        match text.strip_suffix('\\') {
            Some(part) => pending.push_str(part),
            None => {
                pending.push_str(text);
                commands.push(std::mem::take(&mut pending));
            }
        }
    }
    commands
}

/// The command as run here: `cargo run --release --` is the binary, and a
/// computing command is bounded; `None` for the ones left out.
fn as_run(command: &str) -> Option<String> {
    let command = match command.strip_prefix("cargo run --release -- ") {
        Some(rest) => format!("unspool {rest}"),
        None => command.to_string(),
    };
    let words: Vec<&str> = command.split_whitespace().collect();
    match words.as_slice() {
        ["unspool", sub, ..] => {
            // a trailing comment stays a comment: the bound goes before it
            let (code, comment) = match command.find(" #") {
                Some(at) => command.split_at(at),
                None => (command.as_str(), ""),
            };
            Some(if matches!(*sub, "run" | "plan" | "tradeoff") {
                format!("{code} --set run.end_time={BOUND_S}{comment}")
            } else {
                command.clone()
            })
        }
        _ => None,
    }
}

fn copy_tree(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for entry in std::fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        let target = to.join(entry.file_name());
        if entry.file_type().unwrap().is_dir() {
            copy_tree(&entry.path(), &target);
        } else {
            std::fs::copy(entry.path(), target).unwrap();
        }
    }
}

#[test]
fn the_readme_commands_run_in_order_in_a_fresh_directory() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let readme = std::fs::read_to_string(root.join("README.md")).unwrap();
    let all = commands(&readme);
    // the two a newcomer runs first, then the rest in order
    assert_eq!(
        all.first().map(String::as_str),
        Some("cargo run --release -- run scenarios/quickstart.toml")
    );
    assert_eq!(all.get(1).map(String::as_str), Some("./scripts/test"));
    let runnable: Vec<String> = all.iter().filter_map(|c| as_run(c)).collect();
    assert!(runnable.len() >= 10, "{runnable:#?}");

    let dir = tempfile::tempdir().unwrap();
    copy_tree(&root.join("scenarios"), &dir.path().join("scenarios"));
    let bin = dir.path().join("bin");
    std::fs::create_dir(&bin).unwrap();
    std::os::unix::fs::symlink(env!("CARGO_BIN_EXE_unspool"), bin.join("unspool")).unwrap();
    let path = format!(
        "{}:{}",
        bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    for command in &runnable {
        // exit code 5 (a run inaccurate) is a result, not a refusal: bounded
        // to 0.3 s, the tradeoff's sdirk2 at 1e-6 is 14 times its tolerance
        // off against RK4 (in full it holds it: exit 0)
        let bounded = command.contains(&format!("--set run.end_time={BOUND_S}"));
        let out = Command::new("bash")
            .args(["-c", command])
            .current_dir(dir.path())
            .env("PATH", &path)
            .env_remove("SLURM_ARRAY_TASK_ID")
            .env_remove("JOB_COMPLETION_INDEX")
            .output()
            .unwrap();
        assert!(
            out.status.success() || (bounded && out.status.code() == Some(5)),
            "the README's `{command}` failed ({}):\n{}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
    }
}

//! Many processes on one output directory, started within milliseconds of
//! each other, some killed (SIGKILL) at random moments, then a rerun: no file
//! under its final name is corrupt (each opens in the Parquet and MCAP
//! readers), no run is lost, and each run was computed to completion once
//! (counted from its claims, and its marker for a holder killed between
//! writing it and ending its claim).
//!
//! `UNSPOOL_STRESS_TRIALS` sets the number of trials (default 3; 50 take
//! 100–300 s on a 2-core machine).

use std::fs::File;
use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use parquet::file::reader::{FileReader, SerializedFileReader};

mod common;

/// 8 runs of the small case, 0.1–0.3 s each.
fn grid() -> String {
    format!(
        "{}\n[sweep]\n\"thread.damping\" = [1e-4, 1e-3, 1e-2, 1e-1]\n\"thread.nodes\" = [6, 9]\n",
        common::SMALL
            .replace("name = \"small\"", "name = \"stress\"")
            .replace("stiffness = 1e3", "stiffness = 1e5")
    )
}

/// `command` started clear of the caller's shard variables, its standard
/// error kept.
fn spawn(command: &mut Command) -> Child {
    command
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

fn start(scenario: &Path, out: &Path) -> Child {
    spawn(
        Command::new(env!("CARGO_BIN_EXE_unspool"))
            .args(["run", &scenario.display().to_string()])
            .args(["--out", &out.display().to_string()])
            .args(["--progress", "never", "--jobs", "1"]),
    )
}

/// A small deterministic generator (no dependency for a test's dice).
struct Dice(u64);

impl Dice {
    fn below(&mut self, n: u64) -> u64 {
        self.0 = self
            .0
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        (self.0 >> 33) % n
    }
}

/// Every file with a final name under `dir` opens in its reader.
fn every_file_opens(dir: &Path) -> Result<usize, String> {
    let mut checked = 0;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let path = entry.path();
            let name = path.to_string_lossy().to_string();
            if entry.file_type().unwrap().is_dir() {
                stack.push(path);
            } else if name.ends_with(".parquet") {
                let reader = SerializedFileReader::new(File::open(&path).unwrap())
                    .map_err(|e| format!("{name}: {e}"))?;
                for row in reader
                    .get_row_iter(None)
                    .map_err(|e| format!("{name}: {e}"))?
                {
                    row.map_err(|e| format!("{name}: {e}"))?;
                }
                checked += 1;
            } else if name.ends_with(".mcap") {
                let bytes = std::fs::read(&path).unwrap();
                let summary = mcap::Summary::read(&bytes)
                    .map_err(|e| format!("{name}: {e}"))?
                    .ok_or(format!("{name}: no summary"))?;
                let messages = mcap::MessageStream::new(&bytes)
                    .map_err(|e| format!("{name}: {e}"))?
                    .try_fold(0u64, |n, m| m.map(|_| n + 1))
                    .map_err(|e| format!("{name}: {e}"))?;
                let counted = summary.stats.map_or(0, |s| s.message_count);
                if messages != counted {
                    return Err(format!("{name}: {messages} messages, {counted} counted"));
                }
                checked += 1;
            } else if name.ends_with(".toml") {
                toml::from_str::<toml::Table>(&std::fs::read_to_string(&path).unwrap())
                    .map_err(|e| format!("{name}: {e}"))?;
                checked += 1;
            }
        }
    }
    Ok(checked)
}

/// How many times each run of `dir` was computed to completion.
fn completions(dir: &Path) -> Vec<usize> {
    std::fs::read_dir(dir.join("runs"))
        .unwrap()
        .map(|run| {
            let run_id = run.unwrap().file_name().to_string_lossy().into_owned();
            unspool::batch::directory::completions(dir, &run_id)
        })
        .collect()
}

#[test]
fn many_processes_on_one_directory_lose_nothing() {
    let trials: u64 = std::env::var("UNSPOOL_STRESS_TRIALS")
        .ok()
        .and_then(|t| t.parse().ok())
        .unwrap_or(3);
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("stress.toml");
    std::fs::write(&scenario, grid()).unwrap();
    let mut dice = Dice(0x5eed);
    let (mut killed, mut corrupt, mut lost, mut twice) = (0, 0, 0, 0);
    for trial in 0..trials {
        let out = dir.path().join(format!("trial{trial}"));
        let mut children: Vec<Child> = (0..4).map(|_| start(&scenario, &out)).collect();
        // two of the four are killed at random moments of the first second
        let deadlines: Vec<(usize, Duration)> = (0..2)
            .map(|k| (k, Duration::from_millis(dice.below(1000))))
            .collect();
        let started = Instant::now();
        for (k, at) in deadlines {
            while started.elapsed() < at {
                std::thread::sleep(Duration::from_millis(2));
            }
            if children[k].try_wait().unwrap().is_none() {
                children[k].kill().unwrap();
                killed += 1;
            }
        }
        for child in &mut children {
            child.wait().unwrap();
        }
        if let Err(e) = every_file_opens(&out) {
            corrupt += 1;
            eprintln!("trial {trial}, before the rerun: {e}");
        }
        let rerun = common::run_into(&scenario, &out, &["--jobs", "2"], &[]);
        assert!(
            rerun.status.success(),
            "trial {trial}: {}",
            String::from_utf8_lossy(&rerun.stderr)
        );
        if let Err(e) = every_file_opens(&out) {
            corrupt += 1;
            eprintln!("trial {trial}, after the rerun: {e}");
        }
        let verified = common::unspool(&["verify", &out.display().to_string()], &[]);
        if !verified.status.success() {
            lost += 1;
            eprintln!(
                "trial {trial}: {}",
                String::from_utf8_lossy(&verified.stdout)
            );
        }
        let counts = completions(&out);
        assert_eq!(counts.len(), 8, "trial {trial}: run directories");
        twice += counts.iter().filter(|&&c| c != 1).count();
        assert!(out.join("summary.parquet").exists(), "trial {trial}");
        assert_eq!(
            common::partials_under(&out),
            Vec::<std::path::PathBuf>::new(),
            "trial {trial}: temporaries left"
        );
    }
    eprintln!(
        "{trials} trials of 4 processes on one directory, {killed} killed: {corrupt} with a corrupt \
         file, {lost} with a lost or damaged run, {twice} runs computed other than once"
    );
    assert_eq!((corrupt, lost, twice), (0, 0, 0));
}

/// The files under `dir/runs`, each with its bytes, in name order.
fn run_files(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut files = Vec::new();
    let mut stack = vec![dir.join("runs")];
    while let Some(d) = stack.pop() {
        for entry in std::fs::read_dir(&d).unwrap().flatten() {
            let path = entry.path();
            if path.file_name().is_some_and(|n| n == ".claims") {
                continue;
            }
            if entry.file_type().unwrap().is_dir() {
                stack.push(path);
            } else {
                files.push((path.display().to_string(), std::fs::read(&path).unwrap()));
            }
        }
    }
    files.sort();
    files
}

/// A claim holder suspended past the staleness (SIGSTOP, as Slurm's
/// `scontrol suspend` or a paused VM does) is superseded by a second process,
/// which completes the grid; resumed (SIGCONT), the first finishes the run it
/// was computing and must leave the winner's outputs as they are: nothing
/// renamed over them, no summary removed, `verify` still clean. The
/// staleness is 2 s here (`UNSPOOL_CLAIM_STALE_AFTER_S`, for both).
#[test]
fn a_holder_suspended_past_the_staleness_leaves_the_winners_outputs_alone() {
    use unspool::batch::directory::STALE_AFTER_VAR;
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let quickstart = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/quickstart.toml");
    let args = |out: &Path| {
        [
            "run".to_string(),
            quickstart.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--set".into(),
            "run.end_time=40".into(),
            "--jobs".into(),
            "1".into(),
            "--progress".into(),
            "never".into(),
        ]
    };
    let env = [(STALE_AFTER_VAR, "2")];
    let first = spawn(
        Command::new(env!("CARGO_BIN_EXE_unspool"))
            .args(args(&out))
            .env(STALE_AFTER_VAR, "2"),
    );
    std::thread::sleep(Duration::from_millis(800));
    let pid = first.id() as libc::pid_t;
    // SAFETY: signals to a child of this test, which it waits for below.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGSTOP) }, 0);
    std::thread::sleep(Duration::from_millis(2600));
    let args_text = args(&out);
    let second = common::unspool(
        &args_text.iter().map(String::as_str).collect::<Vec<_>>(),
        &env,
    );
    assert!(
        second.status.success(),
        "{}",
        String::from_utf8_lossy(&second.stderr)
    );
    let verify = |what: &str| {
        let verified = common::unspool(&["verify", &out.display().to_string()], &[]);
        assert!(
            verified.status.success(),
            "{what}: {}",
            String::from_utf8_lossy(&verified.stdout)
        );
    };
    verify("after the second process");
    // the test is the case only if the second process took a run over
    let superseded = std::fs::read_dir(out.join("runs"))
        .unwrap()
        .flatten()
        .filter(|run| run.path().join(".claims/2").exists())
        .count();
    assert!(
        superseded >= 1,
        "the first process was stopped between runs"
    );
    let won = run_files(&out);
    assert!(out.join("summary.parquet").exists());
    // SAFETY: as above.
    assert_eq!(unsafe { libc::kill(pid, libc::SIGCONT) }, 0);
    let resumed = first.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&resumed.stderr);
    verify("after the suspended process resumed");
    assert!(
        run_files(&out) == won,
        "the winner's outputs changed: {stderr}"
    );
    assert!(out.join("summary.parquet").exists(), "{stderr}");
    assert!(resumed.status.success(), "{stderr}");
    assert_eq!(
        common::partials_under(&out),
        Vec::<std::path::PathBuf>::new()
    );
}

/// Two processes on one directory, each in a PID namespace of its own on one
/// host (containers with the host's network, `hostNetwork: true`): each sees
/// the other's claims under a pid that means nothing in its own namespace,
/// so none may be judged dead by its pid, and every run is computed once
/// (on a shared host name alone, each judged the other's claims dead and
/// took 7 of 8 runs over).
/// (The first starts its run after two other processes, so that the two
/// have different pids, as on a real host.) Skipped where `unshare --pid`
/// is not permitted.
#[test]
fn processes_in_two_pid_namespaces_do_not_judge_each_other_dead() {
    let probe = Command::new("unshare")
        .args(["--pid", "--fork", "--mount-proc", "true"])
        .output();
    if !probe.as_ref().is_ok_and(|o| o.status.success()) {
        eprintln!("skipped: `unshare --pid --fork --mount-proc` is not permitted here: {probe:?}");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let scenario = dir.path().join("grid.toml");
    std::fs::write(&scenario, grid()).unwrap();
    let out = dir.path().join("out");
    let command = format!(
        "{} run {} --out {} --progress never --jobs 1; status=$?; exit $status",
        env!("CARGO_BIN_EXE_unspool"),
        scenario.display(),
        out.display()
    );
    let in_namespace = |before: &str| {
        spawn(
            Command::new("unshare")
                .args(["--pid", "--fork", "--mount-proc", "sh", "-c"])
                .arg(format!("{before}{command}")),
        )
    };
    let first = in_namespace("sleep 0 & sleep 0 & wait; ");
    std::thread::sleep(Duration::from_millis(300));
    let second = in_namespace("");
    for child in [first, second] {
        let done = child.wait_with_output().unwrap();
        assert!(
            done.status.success(),
            "{}",
            String::from_utf8_lossy(&done.stderr)
        );
    }
    let verified = common::unspool(&["verify", &out.display().to_string()], &[]);
    assert!(
        verified.status.success(),
        "{}",
        String::from_utf8_lossy(&verified.stdout)
    );
    assert_eq!(completions(&out), vec![1; 8], "each run completed once");
    // and computed once: no claim was taken over from a live holder. A run
    // has a claim `n` after `n - 1` also when `n - 1` had ended (a process
    // that found the run done claims it before it looks); a takeover shows as
    // `n - 1` ended (released by the superseded holder) after `n` was made
    let modified = |path: &Path| std::fs::metadata(path).unwrap().modified().unwrap();
    let mut taken_over = Vec::new();
    for run in std::fs::read_dir(out.join("runs")).unwrap().flatten() {
        let claims = run.path().join(".claims");
        for n in 2.. {
            let claim = claims.join(n.to_string());
            if !claim.exists() {
                break;
            }
            let ended = ["completed", "released"]
                .map(|how| claims.join(format!("{}.{how}", n - 1)))
                .into_iter()
                .find(|p| p.exists())
                .expect("a claim before the latest has ended");
            if modified(&ended) > modified(&claim) {
                taken_over.push(run.file_name());
            }
        }
    }
    assert!(
        taken_over.is_empty(),
        "runs taken over from a live holder: {taken_over:?}"
    );
}

//! Files written whole or not at all, by any number of processes at once:
//! each file is written under a temporary name of its writer's own (no
//! reader globs for it, no other process uses it), flushed and synced, then
//! renamed, and the directory synced after the rename.
//!
//! A temporary is `<name>.<token>.partial`, the token naming the process
//! that writes it ([`Owner`]): a clean-up can tell a dead writer's leftovers
//! from a live one's ([`remove_stale_partials`]).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, OnceLock};
use std::time::{SystemTime, UNIX_EPOCH};

use sha2::{Digest, Sha256};

use super::OutputError;

/// Suffix of files being written; they never match `*.parquet` or `*.mcap`.
pub const PARTIAL_SUFFIX: &str = ".partial";

/// This process, as its files and claims name it: its host, its pid space,
/// its pid, when it started, and a token unique to it (the pid space's hash,
/// the pid, and a nonce).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Owner {
    pub host: String,
    /// Where its pid means this process: a hash of the host name, the boot id
    /// and the pid namespace. Two processes of one pid space can ask whether
    /// the other lives (`kill(pid, 0)`); any two others cannot (another
    /// host, a reboot since, a container of its own, even under the same
    /// host name), and judge each other by the heartbeat alone.
    pub pid_space: String,
    pub pid: u32,
    /// The process's start [s since 1970].
    pub started: u64,
    /// `unspool-<host hash>-<pid>-<nonce>`.
    pub token: String,
}

/// The first 8 hex digits of the SHA-256 of `text`.
fn short_hash(text: &str) -> String {
    Sha256::digest(text.as_bytes())[..4]
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

impl Owner {
    /// This process.
    pub fn this() -> &'static Owner {
        static THIS: OnceLock<Owner> = OnceLock::new();
        THIS.get_or_init(|| {
            let host = hostname();
            let pid_space = pid_space(&host);
            let pid = std::process::id();
            let now = SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .unwrap_or_default();
            let nonce = short_hash(&format!(
                "{host} {pid} {} {:?}",
                now.as_nanos(),
                std::thread::current().id()
            ));
            Owner {
                token: format!("unspool-{pid_space}-{pid}-{nonce}"),
                host,
                pid_space,
                pid,
                started: now.as_secs(),
            }
        })
    }

    /// Whether the process named by `token` is known to be gone: it ran in
    /// this pid space and no process of its pid lives now. (A process of
    /// another pid space cannot be asked: it is never known to be gone.)
    pub fn is_gone(token: &str) -> bool {
        let mut parts = token.strip_prefix("unspool-").unwrap_or("").split('-');
        let (Some(space), Some(pid)) = (parts.next(), parts.next().and_then(|p| p.parse().ok()))
        else {
            return false;
        };
        Owner::this().is_gone_pid(space, pid)
    }

    /// Whether process `pid` of pid space `space` is known to be gone.
    pub fn is_gone_pid(&self, space: &str, pid: u32) -> bool {
        space == self.pid_space && pid != self.pid && !process_lives(pid)
    }
}

/// The hash of this process's pid space: `host`, the kernel's boot id and
/// the pid namespace (Linux's `/proc`; elsewhere, the host alone).
fn pid_space(host: &str) -> String {
    let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").unwrap_or_default();
    let namespace = std::fs::read_link("/proc/self/ns/pid").unwrap_or_default();
    short_hash(&format!("{host}\n{}\n{}", boot.trim(), namespace.display()))
}

/// This host's name (`uname -n`).
fn hostname() -> String {
    let mut buf = [0u8; 256];
    // SAFETY: `buf` is writable for its length; gethostname writes a
    // NUL-terminated name into it (truncated if longer).
    let status = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len()) };
    if status != 0 {
        return "unknown-host".into();
    }
    let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
    String::from_utf8_lossy(&buf[..end]).into_owned()
}

/// Whether a process of this pid lives on this host: it exists and is not a
/// zombie (killed, not yet reaped: under a container's PID 1 that does not
/// reap, e.g. Docker without `--init`, one stays so indefinitely, and
/// `kill(pid, 0)` succeeds on it).
fn process_lives(pid: u32) -> bool {
    let Ok(id) = libc::pid_t::try_from(pid) else {
        return false;
    };
    // SAFETY: signal 0 sends nothing; it only asks whether the pid exists.
    let status = unsafe { libc::kill(id, 0) };
    let exists = status == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM);
    // `/proc/<pid>/stat`: "pid (comm) state ...", comm may hold ") "
    let zombie = || {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|stat| {
            stat.rsplit_once(") ")
                .is_some_and(|(_, rest)| rest.starts_with(['Z', 'X']))
        })
    };
    exists && !zombie()
}

/// The temporary name of `path` for this process.
pub fn partial_name(path: &Path) -> PathBuf {
    let mut partial = path.as_os_str().to_owned();
    partial.push(".");
    partial.push(&Owner::this().token);
    partial.push(PARTIAL_SUFFIX);
    PathBuf::from(partial)
}

/// Whether `name` is an unspool temporary's (`<name>.<token>.partial`).
pub fn is_temporary(name: &str) -> bool {
    partial_token(name).is_some()
}

/// The writer token of a temporary's file name, if it is one of ours.
fn partial_token(name: &str) -> Option<&str> {
    let stem = name.strip_suffix(PARTIAL_SUFFIX)?;
    let token = &stem[stem.rfind(".unspool-")? + 1..];
    (token.split('-').count() == 4).then_some(token)
}

/// Syncs the directory `dir` (so that a rename in it is durable).
pub fn sync_dir(dir: &Path) -> std::io::Result<()> {
    File::open(dir)?.sync_all()
}

/// Whether a writer may still give its files their final names, asked just
/// before each rename: a run's outputs may be renamed only while this
/// process holds the run's latest claim, so that a holder that was
/// suspended past the staleness and superseded cannot rename its files over
/// the winner's when it resumes. (What is left is the instant between the
/// question and the rename, a few system calls.)
#[derive(Clone)]
pub struct CommitGate(Option<Arc<dyn Fn() -> bool + Send + Sync>>);

impl CommitGate {
    /// Always open: a file that no claim guards (a grid's summary, a study's
    /// table, a figure).
    pub fn open() -> CommitGate {
        CommitGate(None)
    }

    /// Open while `allows` says so.
    pub fn new(allows: impl Fn() -> bool + Send + Sync + 'static) -> CommitGate {
        CommitGate(Some(Arc::new(allows)))
    }

    /// Whether a rename may be done now.
    pub fn allows(&self) -> bool {
        self.0.as_ref().is_none_or(|allows| allows())
    }
}

impl std::fmt::Debug for CommitGate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(if self.0.is_some() {
            "CommitGate(guarded)"
        } else {
            "CommitGate(open)"
        })
    }
}

/// A file written under its temporary name and renamed to its own by
/// [`AtomicFile::commit`]; dropped uncommitted, the temporary is removed.
#[derive(Debug)]
pub struct AtomicFile {
    writer: BufWriter<File>,
    pending: PendingRename,
}

/// The rename that makes a temporary file final; dropped unused, it removes
/// the temporary.
#[derive(Debug)]
pub struct PendingRename {
    path: PathBuf,
    partial: PathBuf,
    armed: bool,
    gate: CommitGate,
}

impl AtomicFile {
    /// Creates the temporary of `path` (and the parent directories).
    pub fn create(path: &Path) -> Result<AtomicFile, OutputError> {
        let io = |source| OutputError::Io {
            path: path.to_path_buf(),
            source,
        };
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let partial = partial_name(path);
        let file = File::create(&partial).map_err(io)?;
        Ok(AtomicFile {
            writer: BufWriter::new(file),
            pending: PendingRename {
                path: path.to_path_buf(),
                partial,
                armed: true,
                gate: CommitGate::open(),
            },
        })
    }

    /// Renamed only while `gate` allows it ([`PendingRename::commit`]).
    pub fn gated(mut self, gate: &CommitGate) -> AtomicFile {
        self.pending.gate = gate.clone();
        self
    }

    /// The writer of the temporary file.
    pub fn writer(&mut self) -> &mut BufWriter<File> {
        &mut self.writer
    }

    /// The writer, and the rename to do once it is done (for writers that
    /// take ownership of their output, like MCAP's).
    pub fn into_parts(self) -> (BufWriter<File>, PendingRename) {
        (self.writer, self.pending)
    }

    /// Flushes, syncs and renames the temporary to the final name.
    pub fn commit(self) -> Result<PathBuf, OutputError> {
        self.pending.commit(self.writer)
    }
}

impl PendingRename {
    /// The final path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Flushes and syncs `writer` (the temporary's), renames the temporary,
    /// and syncs the directory; if the gate is closed by then, removes the
    /// temporary instead ([`OutputError::Superseded`]).
    pub fn commit(mut self, mut writer: BufWriter<File>) -> Result<PathBuf, OutputError> {
        let io = |source| OutputError::Io {
            path: self.path.clone(),
            source,
        };
        writer.flush().map_err(io)?;
        let file = writer.into_inner().map_err(|e| io(e.into_error()))?;
        file.sync_all().map_err(io)?;
        drop(file);
        if !self.gate.allows() {
            return Err(OutputError::Superseded {
                path: self.path.clone(),
            });
        }
        std::fs::rename(&self.partial, &self.path).map_err(io)?;
        self.armed = false;
        if let Some(dir) = self.path.parent() {
            sync_dir(dir).map_err(io)?;
        }
        Ok(self.path.clone())
    }
}

impl Drop for PendingRename {
    fn drop(&mut self) {
        if self.armed {
            let _ = std::fs::remove_file(&self.partial);
        }
    }
}

/// The temporaries in `dir` (not below it; symbolic links are not
/// followed, and only regular files named as this tool names its
/// temporaries count), with their writers' tokens.
pub fn partials(dir: &Path) -> Vec<(PathBuf, String)> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    entries
        .filter_map(Result::ok)
        .filter(|e| e.file_type().is_ok_and(|t| t.is_file()))
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            partial_token(&name).map(|token| (e.path(), token.to_string()))
        })
        .collect()
}

/// Removes the temporaries in `dir` whose writers are gone (`any_writer`:
/// all of them — the caller knows no writer lives, e.g. it holds the claim
/// of the run they belong to). Returns how many were removed.
pub fn remove_stale_partials(dir: &Path, any_writer: bool) -> std::io::Result<usize> {
    let mut removed = 0;
    for (path, token) in partials(dir) {
        if token != Owner::this().token && (any_writer || Owner::is_gone(&token)) {
            match std::fs::remove_file(&path) {
                Ok(()) => removed += 1,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(e) => return Err(e),
            }
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_killed_process_not_yet_reaped_is_gone() {
        // a child killed and not waited for is a zombie: kill(pid, 0) still
        // succeeds on it, but it holds nothing any more
        let mut child = std::process::Command::new("sleep")
            .arg("60")
            .spawn()
            .unwrap();
        let pid = child.id();
        assert!(process_lives(pid));
        child.kill().unwrap();
        let started = std::time::Instant::now();
        while process_lives(pid) {
            assert!(
                started.elapsed().as_secs() < 10,
                "the killed child still lives"
            );
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        // a zombie until reaped: kill(pid, 0) says it exists
        // SAFETY: signal 0 sends nothing
        assert_eq!(unsafe { libc::kill(pid as libc::pid_t, 0) }, 0);
        child.wait().unwrap();
        assert!(!process_lives(pid));
    }

    #[test]
    fn temporaries_carry_their_writer_and_only_theirs_are_recognised() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.parquet");
        let partial = partial_name(&path);
        let name = partial.file_name().unwrap().to_string_lossy().into_owned();
        assert_eq!(partial_token(&name), Some(Owner::this().token.as_str()));
        assert_eq!(partial_token("notes.partial"), None);
        assert_eq!(partial_token("a.unspool-x.partial"), None);
        // a dead writer of this pid space: gone; a live one (this process): not
        let me = Owner::this();
        let dead = format!("unspool-{}-{}-0000", me.pid_space, u32::MAX - 7);
        assert!(Owner::is_gone(&dead));
        assert!(!Owner::is_gone(&me.token));
        // nor one of another host, or of this host's name in another pid
        // namespace (a container's): its pid is not this namespace's to ask
        let elsewhere = format!("unspool-{}-1-0000", short_hash("another-host"));
        assert!(!Owner::is_gone(&elsewhere));
        let container = format!("unspool-{}-{}-0000", short_hash(&me.host), u32::MAX - 7);
        assert_ne!(short_hash(&me.host), me.pid_space);
        assert!(!Owner::is_gone(&container));
        // the clean-up leaves a live writer's file and what is not ours
        std::fs::write(dir.path().join(format!("grid.toml.{dead}.partial")), "x").unwrap();
        std::fs::write(
            dir.path().join(format!("grid.toml.{elsewhere}.partial")),
            "x",
        )
        .unwrap();
        std::fs::write(dir.path().join("mine.partial"), "x").unwrap();
        assert_eq!(remove_stale_partials(dir.path(), false).unwrap(), 1);
        assert_eq!(partials(dir.path()).len(), 1);
    }
}

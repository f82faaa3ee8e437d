//! Records the commit the binary is built from, for `unspool --version`:
//! from git in a clone, from `.cargo_vcs_info.json` in a packaged crate
//! (`cargo install`), else "unknown commit".

use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=.git/HEAD");
    println!("cargo:rerun-if-changed=.git/index");
    let from_git = Command::new("git")
        .args(["rev-parse", "--short=12", "HEAD"])
        .output()
        .ok()
        .filter(|o| o.status.success())
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
        .map(|sha| {
            let dirty = Command::new("git")
                .args(["status", "--porcelain", "--untracked-files=no"])
                .output()
                .ok()
                .is_some_and(|o| !o.stdout.is_empty());
            if dirty {
                format!("{sha}, modified")
            } else {
                sha
            }
        });
    let from_package = || {
        let text = std::fs::read_to_string(".cargo_vcs_info.json").ok()?;
        let at = text.find("\"sha1\"")?;
        let rest = &text[at + 6..];
        let start = rest.find('"')? + 1;
        let sha = rest[start..].get(..12)?;
        Some(sha.to_string())
    };
    let commit = from_git
        .or_else(from_package)
        .unwrap_or_else(|| "unknown commit".into());
    println!("cargo:rustc-env=UNSPOOL_COMMIT={commit}");
}

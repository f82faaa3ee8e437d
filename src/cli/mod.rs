//! The command line of `unspool`: its definition, what each subcommand does,
//! what it prints, and how it ends.

pub mod args;
pub mod commands;
pub mod exit;
pub mod print;

use clap::CommandFactory;

use args::Cli;
use exit::ExitCode;

/// The command line, its exit codes listed under the help.
pub fn command() -> clap::Command {
    let codes: String = ExitCode::ALL
        .iter()
        .map(|&code| format!("  {:>3}  {}\n", code as u8, code.meaning()))
        .collect();
    Cli::command().after_help(format!("Exit codes:\n{codes}"))
}

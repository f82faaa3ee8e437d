//! The command line of `unspool`: its definition, what each subcommand does,
//! what it prints, and how it ends.

/// `print!` to standard output. A write that fails other than on a closed
/// pipe (which SIGPIPE ends quietly, as for any Unix filter), say a full
/// disk under `> file`, ends the command at once with the error on standard
/// error and [`exit::ExitCode::Failure`]: what it was to print is lost, and
/// its exit code must not say it was delivered.
macro_rules! out {
    ($($arg:tt)*) => {
        $crate::cli::exit::write_stdout(format_args!($($arg)*))
    };
}

/// `println!` to standard output, as [`out!`].
macro_rules! outln {
    () => {
        out!("\n")
    };
    ($($arg:tt)*) => {
        out!("{}\n", format_args!($($arg)*))
    };
}

/// `eprintln!`: a standard error that cannot be written loses the line
/// (there is nowhere to say so), never the command.
macro_rules! errln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(std::io::stderr(), $($arg)*);
    }};
}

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

//! The `unspool` command: parses the command line, hands each subcommand to
//! its handler in [`cli::commands`], and exits with the code the handler
//! returns, or the one of its error; the codes are declared in [`cli::exit`]
//! alone.

#[macro_use]
mod cli;

use clap::FromArgMatches;

use cli::args::{Cli, Command};
use cli::commands;
use cli::exit::{ExitCode, exit_code_of};

fn main() -> std::process::ExitCode {
    // A closed standard output (`unspool keys | head`) ends the process
    // quietly, as for any Unix filter, instead of a panic on the write.
    // SAFETY: restoring a signal's default disposition at start-up, before
    // any other thread exists.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    let cli = Cli::from_arg_matches(&cli::command().get_matches()).unwrap_or_else(|e| e.exit());
    let code = dispatch(cli).unwrap_or_else(|e| {
        errln!("error: {}", unspool::error_text(e.as_ref()));
        exit_code_of(&e)
    });
    std::process::ExitCode::from(code as u8)
}

/// The subcommand's handler.
fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run(args) => commands::run(args),
        Command::Plan {
            scenario,
            set,
            jobs,
            report,
        } => commands::plan(&scenario, &set, jobs, report),
        Command::Tradeoff(args) => commands::tradeoff(args),
        Command::Schema => commands::schema(),
        Command::Completions { shell } => commands::completions(shell),
        Command::Man => commands::man(),
        Command::Plot(args) => commands::plot(args),
        Command::Merge { dir, report } => commands::merge(&dir, report),
        Command::Verify { dir, report } => commands::verify(&dir, report),
        Command::Check {
            scenario,
            set,
            report,
        } => commands::check(&scenario, &set, report),
        Command::Keys { what } => commands::keys(what),
        Command::Bench(args) => commands::bench(args),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every command and every option of every command has a help line.
    #[test]
    fn every_option_says_what_it_is() {
        fn check(command: &clap::Command, path: &str, missing: &mut Vec<String>) {
            for arg in command.get_arguments() {
                if arg.get_help().is_none() && !matches!(arg.get_id().as_str(), "help" | "version")
                {
                    missing.push(format!("{path} {}", arg.get_id()));
                }
            }
            for sub in command.get_subcommands() {
                if sub.get_about().is_none() {
                    missing.push(format!("{path} {}", sub.get_name()));
                }
                check(sub, &format!("{path} {}", sub.get_name()), missing);
            }
        }
        let mut missing = Vec::new();
        let mut command = cli::command();
        command.build();
        check(&command, "unspool", &mut missing);
        assert!(missing.is_empty(), "no help: {missing:?}");
    }
}

//! The `cornerplan` command: argument handling and error reporting only.

mod cli;

use clap::{Parser, Subcommand};
use cli::Exit;
use std::process::ExitCode;

/// Plans a G-code tool path of short line segments into shaped, compensated position
/// samples `t,x,y[,z]` (Cho, Song, Lee & Kim 2018: input-shaping corner rounding).
#[derive(Debug, Parser)]
#[command(name = "cornerplan", version, about, long_about = None)]
#[command(args_conflicts_with_subcommands = true, subcommand_negates_reqs = true)]
struct Cli {
    #[command(subcommand)]
    command: Option<Sub>,

    #[command(flatten)]
    plan: cli::plan::PlanArgs,
}

#[derive(Debug, Subcommand)]
enum Sub {}

fn main() -> ExitCode {
    let parsed = match Cli::try_parse() {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() {
                Exit::Usage
            } else {
                Exit::Ok
            };
            let _ = e.print();
            return ExitCode::from(code as u8);
        }
    };
    let result = match parsed.command {
        None => cli::plan::run(parsed.plan),
    };
    match result {
        Ok(code) => ExitCode::from(code as u8),
        Err(e) => {
            eprintln!("cornerplan: {e:#}");
            ExitCode::from(Exit::InputFailed as u8)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }
}

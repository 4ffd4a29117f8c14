//! The `cornerplan` command: argument handling and error reporting only.

mod cli;

use clap::{CommandFactory, FromArgMatches, Parser, Subcommand};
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
enum Sub {
    /// Run the regression set (star, π, μ × tolerance 10, 3 × per-axis, common) against golden summaries.
    Check(cli::check::CheckArgs),
    /// Every shaper's impulses, delay and residual vibration for the machine's shaped axes.
    Shapers(cli::shapers::ShapersArgs),
    /// Simulate the planned command on the axis models: vibration, contour, distortion.
    Simulate(cli::simulate::SimulateArgs),
    /// Identify one axis's f0 and ζ from an accelerometer recording (CSV).
    Identify(cli::identify::IdentifyArgs),
    /// Print a shell completion script (bash, zsh, fish, elvish, powershell).
    Completions {
        /// The shell to complete for.
        #[arg(value_enum)]
        shell: clap_complete::Shell,
    },
    /// Print the man page (roff), e.g. `cornerplan manpage > cornerplan.1`.
    Manpage,
}

/// The command line as parsed, with every default shown in its help.
fn command() -> clap::Command {
    cli::with_defaults(Cli::command())
}

fn main() -> ExitCode {
    cli::output::install_guards();
    let argv: Vec<std::ffi::OsString> = std::env::args_os().collect();
    let names: Vec<String> = command()
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    if let Some(message) = cli::mistyped_subcommand(&argv, &names) {
        eprintln!("cornerplan: {message}");
        return ExitCode::from(Exit::Usage as u8);
    }
    let parsed = match command()
        .try_get_matches_from(&argv)
        .and_then(|m| Cli::from_arg_matches(&m))
    {
        Ok(c) => c,
        Err(e) => {
            let code = if e.use_stderr() {
                Exit::Usage
            } else {
                Exit::Ok
            };
            let printed = match e.use_stderr() {
                true => e.print(),
                false => cli::output::check_stdout().and_then(|_| e.print()),
            };
            return match printed {
                Ok(()) => ExitCode::from(code as u8),
                Err(p) if p.kind() == std::io::ErrorKind::BrokenPipe => ExitCode::SUCCESS,
                Err(p) => {
                    eprintln!("cornerplan: cannot write to standard output: {p}");
                    ExitCode::from(Exit::InputFailed as u8)
                }
            };
        }
    };
    let result = match parsed.command {
        None => match cli::preflight(&parsed.plan) {
            Ok(()) => cli::plan::run(parsed.plan),
            Err(e) => Err(e),
        },
        Some(Sub::Check(args)) => cli::check::run(args),
        Some(Sub::Shapers(args)) => cli::shapers::run(args),
        Some(Sub::Simulate(args)) => cli::simulate::run(args),
        Some(Sub::Identify(args)) => cli::identify::run(args),
        Some(Sub::Completions { shell }) => {
            let mut script = Vec::new();
            clap_complete::generate(shell, &mut command(), "cornerplan", &mut script);
            cli::output::print_bytes(&script)
                .map(|_| Exit::Ok)
                .map_err(anyhow::Error::from)
        }
        Some(Sub::Manpage) => {
            let mut page = Vec::new();
            clap_mangen::Man::new(command())
                .render(&mut page)
                .and_then(|_| cli::output::print_bytes(&page))
                .map(|_| Exit::Ok)
                .map_err(anyhow::Error::from)
        }
    };
    match result {
        Ok(code) => ExitCode::from(code as u8),
        // The reader of standard output went away (`| head`): nothing more to say.
        Err(e) if cli::output::is_broken_pipe(&e) => ExitCode::SUCCESS,
        Err(e) => match e.downcast_ref::<cli::UsageError>() {
            Some(u) => {
                eprintln!("cornerplan: {u}");
                ExitCode::from(Exit::Usage as u8)
            }
            None => {
                eprintln!("cornerplan: {e:#}");
                ExitCode::from(Exit::InputFailed as u8)
            }
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
        command().debug_assert();
    }
}

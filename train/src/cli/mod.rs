//! The `ddrmpc-train` command line: clap parses, each subcommand module
//! validates its own options and runs.

use std::process::ExitCode;

use clap::{Parser, Subcommand};

pub use crate::errors::error_report;

pub mod args;
pub mod audit;
pub mod data;
pub mod fit;
pub mod forecast;
pub mod identify;
pub mod import;
pub mod inspect;
pub mod log;
pub mod model;
pub mod retrain;
pub mod run;
pub mod simulate;

/// Offline side of data-driven robust MPC for greenhouse heating.
#[derive(Debug, Parser)]
#[command(name = "ddrmpc-train", version, about)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Build the greenhouse RC model and print its exact discretization.
    Model(model::Args),
    /// Import a site's raw weather files into hourly observations.
    Import(import::Args),
    /// Run the baseline forecaster over an observation file.
    Forecast(forecast::Args),
    /// Summarise a site's seasons: gaps, forecast bias and RMSE per lead.
    Data(data::Args),
    /// Fit and calibrate the uncertainty sets; write the artifact.
    Fit(fit::Args),
    /// The cron job: a rolling fit, a deploy gate (audit and recent coverage), an atomic replace with history.
    Retrain(retrain::Args),
    /// Print an artifact, for people or (with --json) for tools.
    Inspect(inspect::Args),
    /// Recompute and check an artifact's calibration guarantee.
    Audit(audit::Args),
    /// Closed-loop evaluation of every strategy over a season; Tables I–III.
    Simulate(simulate::Args),
    /// The main job: import → forecast → fit → audit → simulate → report.
    Run(run::Args),
    /// Fit the RC model's physical parameters to a greenhouse log; write the identified spec.
    Identify(identify::Args),
    /// Write the log of a simulated greenhouse that is not the model (thermostat, real weather).
    Log(log::Args),
}

/// A command line that clap's own checks let through but that says nothing
/// coherent (a flag that needs another one); exits 2, as clap's usage errors.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct UsageError(pub String);

/// Error that carries its own process exit code (e.g. an unusable artifact).
pub trait ExitCoded {
    fn exit_code(&self) -> u8;
}

pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(a) => model::run(a),
        Command::Import(a) => import::run(a),
        Command::Forecast(a) => forecast::run(a),
        Command::Data(a) => data::run(a),
        Command::Fit(a) => fit::run(a),
        Command::Retrain(a) => retrain::run(a),
        Command::Inspect(a) => inspect::run(a),
        Command::Audit(a) => audit::run(a),
        Command::Simulate(a) => simulate::run(a),
        Command::Run(a) => run::run(a),
        Command::Identify(a) => identify::run(a),
        Command::Log(a) => log::run(a),
    };
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("ddrmpc-train: error: {}", error_report(e.as_ref()));
            ExitCode::from(exit_code_of(&e))
        }
    }
}

/// The exit code of the first error in the chain that declares one, else 1.
fn exit_code_of(e: &anyhow::Error) -> u8 {
    for cause in e.chain() {
        if cause.downcast_ref::<UsageError>().is_some() {
            return 2;
        }
        if let Some(a) = cause.downcast_ref::<ddrmpc_online::encoding::ArtifactError>() {
            return a.exit_code();
        }
    }
    1
}

#[cfg(test)]
mod tests {
    use super::*;

    /// clap's own consistency checks over every subcommand (unique ids and
    /// groups, valid defaults); they otherwise run only when a subcommand is
    /// first parsed, i.e. in front of a user.
    #[test]
    fn every_subcommand_is_a_valid_clap_command() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }
}

//! `ddrmpc-train forecast`: run the baseline forecaster (ARCHITECTURE §3.3) over an
//! observation file and write the long-format forecast archive atomically.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::forecast::{forecast_observations, write_forecast_csv, DEFAULT_HORIZON};
use crate::observations::read_observations_csv;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Hourly observation file (`ddrmpc-train import` output).
    #[arg(long)]
    pub observations: PathBuf,
    /// Forecast archive to write (`issue_time_utc,valid_time_utc,temp_c,cloud_okta`).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of leads k = 0..H−1 issued every hour.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    pub horizon: usize,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let rows = read_observations_csv(&args.observations)?;
    let forecasts = forecast_observations(&rows, args.horizon)
        .with_context(|| format!("forecasting from {}", args.observations.display()))?;
    write_forecast_csv(&args.out, &forecasts)?;
    eprintln!(
        "wrote {}: {} forecasts ({} issues × {} leads)",
        args.out.display(),
        forecasts.len(),
        forecasts.len() / args.horizon,
        args.horizon
    );
    Ok(ExitCode::SUCCESS)
}

//! `ddrmpc-train forecast`: run the baseline forecaster (ARCHITECTURE §3.3) over an
//! observation file and write the long-format forecast archive atomically;
//! with `--post-process SITE`, its post-processing (ARCHITECTURE §3.5).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;

use crate::fit::FitOptions;
use crate::forecast::{forecast_csv, forecast_observations, write_forecast_csv, DEFAULT_HORIZON};
use crate::formats::{write_file_atomic, ForecastArchive, Observations};
use crate::mos::post_process;
use crate::site::Site;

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
    /// Write the post-processed forecast instead (fitted on this site's
    /// training season, with the calibration hours of a default fit held
    /// out), with a `ghi_w_m2` column.
    #[arg(long)]
    pub post_process: Option<PathBuf>,
    /// With --post-process: the provider's archive to post-process
    /// [default: the baseline forecaster on --observations].
    #[arg(long, requires = "post_process")]
    pub provider: Option<PathBuf>,
    /// With --post-process: the seed of the calibration draw to hold out.
    #[arg(long, default_value_t = 1, requires = "post_process")]
    pub seed: u64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    if let Some(site_path) = &args.post_process {
        return post_processed(&args, site_path);
    }
    let rows = Observations::read(&args.observations)?.rows;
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

/// `--post-process SITE`: fit on the site's training season, write the archive.
fn post_processed(args: &Args, site_path: &Path) -> anyhow::Result<ExitCode> {
    let site = Site::load(site_path)?;
    let work = args
        .out
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."))
        .to_path_buf();
    let observations = Observations::read(&args.observations)?;
    let provider = match &args.provider {
        Some(p) => ForecastArchive::read(p)?,
        None => {
            let forecasts = forecast_observations(&observations.rows, args.horizon)
                .with_context(|| format!("forecasting from {}", args.observations.display()))?;
            ForecastArchive::write(&work.join("forecasts.csv"), forecast_csv(&forecasts).as_bytes())?
        }
    };
    let options = FitOptions {
        horizon: args.horizon,
        seed: args.seed,
        ..FitOptions::default()
    };
    let pp = post_process(&site, &observations.rows, &provider, &options.mos_options())?;
    write_file_atomic(&args.out, &pp.archive_csv).with_context(|| format!("writing {}", args.out.display()))?;
    eprint!("{}", pp.report.render());
    eprintln!(
        "wrote {} (post-processed forecasts of {})",
        args.out.display(),
        provider.path().display()
    );
    Ok(ExitCode::SUCCESS)
}

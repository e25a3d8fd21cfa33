//! `ddrmpc-train audit`: recompute an artifact's calibration from the site's
//! data, check it follows the rule, and measure the sets' coverage on a
//! season. Exits 0 when every check passes, 2 when one fails; an unreadable
//! artifact exits with the loader's code.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::encoding::load;

use crate::audit::{audit, AuditSeason};
use crate::cli::fit::site_inputs;
use crate::site::Site;

/// Exit code of an audit whose recomputation or rule check failed.
pub const AUDIT_FAILED_EXIT: u8 = 2;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Season {
    Eval,
    Train,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Artifact (`*.ddrmpc`).
    pub artifact: PathBuf,
    /// Site file the artifact was fitted on.
    #[arg(long)]
    pub site: PathBuf,
    /// Season on which to measure coverage.
    #[arg(long, value_enum, default_value_t = Season::Eval)]
    pub season: Season,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Observation CSV (skips the import; needs --forecasts too).
    #[arg(long, requires = "forecasts")]
    pub observations: Option<PathBuf>,
    /// Forecast archive CSV (needs --observations too).
    #[arg(long, requires = "observations")]
    pub forecasts: Option<PathBuf>,
    /// Directory for the imported observations and forecasts.
    #[arg(long)]
    pub work: Option<PathBuf>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let artifact = load(&args.artifact)?;
    let site = Site::load(&args.site)?;
    let (observations, forecasts) = site_inputs(
        &site,
        args.observations.as_deref(),
        args.forecasts.as_deref(),
        args.work.as_deref(),
        artifact.horizon,
    )?;
    let season = match args.season {
        Season::Eval => AuditSeason::Eval,
        Season::Train => AuditSeason::Train,
    };
    let report = audit(&artifact, &site, &observations, &forecasts, season)
        .with_context(|| format!("auditing {}", args.artifact.display()))?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{report}");
    }
    if report.passed {
        Ok(ExitCode::SUCCESS)
    } else {
        eprintln!(
            "ddrmpc-train: audit of {} FAILED (see the checks marked FAIL)",
            args.artifact.display()
        );
        Ok(ExitCode::from(AUDIT_FAILED_EXIT))
    }
}

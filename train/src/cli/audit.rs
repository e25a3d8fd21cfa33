//! `ddrmpc-train audit`: recompute an artifact's calibration from the site's
//! data, check it follows the rule, and measure the sets' coverage on a
//! season. Exits 0 when every check passes, [`AUDIT_FAILED_EXIT`] (3) when
//! one fails; an unreadable artifact exits with the loader's code (10–20),
//! any other error with 1, and a bad command line with clap's 2.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::encoding::load;

use crate::audit::{audit, AuditSeason};
use crate::cli::args::SiteData;
use crate::pipeline::artifact_inputs;

/// Exit code of an audit whose recomputation or rule check failed: not 1
/// (any other error), not clap's 2 (a usage error), not 10–20 (an unusable
/// artifact).
pub const AUDIT_FAILED_EXIT: u8 = 3;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Season {
    Eval,
    Train,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Artifact (`*.ddrmpc`).
    pub artifact: PathBuf,
    /// The site and where its data come from.
    #[command(flatten)]
    pub data: SiteData,
    /// Season on which to measure coverage.
    #[arg(long, value_enum, default_value_t = Season::Eval)]
    pub season: Season,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let artifact = load(&args.artifact)?;
    // A rolling artifact is audited on the spans it learned from.
    let (site, data, forecasts) = artifact_inputs(&artifact, &args.data.files(), true)?;
    let season = match args.season {
        Season::Eval => AuditSeason::Eval,
        Season::Train => AuditSeason::Train,
    };
    let report = audit(&artifact, &site, &data.observations.rows, &forecasts, season)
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

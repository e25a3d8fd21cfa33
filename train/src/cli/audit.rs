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
use crate::pipeline::{artifact_forecasts, load_site, site_inputs, work_dir};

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
    let (site, site_file) = load_site(&args.data.site)?;
    // A rolling artifact is audited on the spans it learned from.
    let site = match crate::history::recorded_spans(&artifact) {
        Some(spans) if !spans.is_empty() => site.with_train_spans(spans),
        _ => site,
    };
    let data = site_inputs(
        &site,
        site_file,
        args.data.observations.as_deref(),
        args.data.forecasts.as_deref(),
        args.data.work.as_deref(),
        artifact.horizon,
    )?;
    // The sets of an artifact with a post-processing are about the
    // post-processed forecast: apply it to the provider's archive.
    let work = work_dir(&site, args.data.work.as_deref());
    let forecasts = artifact_forecasts(&artifact, &site, &data, &work)?;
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

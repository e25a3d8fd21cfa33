//! `ddrmpc-train import --site FILE --out DIR [--strict]`: raw weather files
//! of a site → `DIR/observations.csv` (hourly, UTC, every season of the
//! site) and `DIR/import-report.json`, both written atomically; the report
//! is also printed.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;

use crate::formats::{write_file_atomic, Observations};
use crate::import::{import_site, ImportOptions};
use crate::site::Site;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Site file (`data/sites/*.toml`).
    #[arg(long)]
    pub site: PathBuf,
    /// Output directory (created if missing).
    #[arg(long)]
    pub out: PathBuf,
    /// Refuse long gaps (cloud > 6 h, temperature > 3 h) instead of filling them.
    #[arg(long)]
    pub strict: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let site = Site::load(&args.site)?;
    let (rows, report, _) = import_site(&site, ImportOptions { strict: args.strict })
        .with_context(|| format!("importing site {}", site.name))?;
    std::fs::create_dir_all(&args.out).with_context(|| format!("creating {}", args.out.display()))?;
    let obs = args.out.join("observations.csv");
    Observations::write(&obs, rows).context("writing the observations")?;
    let json_path = args.out.join("import-report.json");
    let mut json = serde_json::to_string_pretty(&report).context("encoding the import report")?;
    json.push('\n');
    write_file_atomic(&json_path, json.as_bytes()).with_context(|| format!("writing {}", json_path.display()))?;
    print!("{report}");
    println!("wrote {} and {}", obs.display(), json_path.display());
    Ok(ExitCode::SUCCESS)
}

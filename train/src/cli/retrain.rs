//! `ddrmpc-train retrain`: the nightly job with a deploy gate (ARCHITECTURE §3.6).
//!
//! 1. A rolling fit (`--until`, `--window`, `--prior-years`) writes the
//!    candidate next to the deployed artifact (`<OUTPUT>.candidate`).
//! 2. The gate audits the candidate: every recomputation check of `audit`,
//!    and the coverage of its sets on the most recent `--gate-days` days'
//!    decision hours that it neither trained nor calibrated on (refused when
//!    the data contradict P ≥ 1 − ε).
//! 3. Only then the deployed artifact (`-o OUTPUT`) is replaced by one
//!    rename; the one it replaces is kept under `history/` next to it, named
//!    by its creation time, and the newest `--keep` of them are kept.
//!
//! A failed fit or audit leaves the deployed artifact untouched and exits
//! non-zero with the reason on one line: 1 the fit or an I/O step failed,
//! 3 the gate refused the candidate (its audit is kept as
//! `<OUTPUT>.rejected.txt`). A kill at any point leaves the deployed
//! artifact whole: the old one or the new one.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::encoding::{load, write_atomic};
use ddrmpc_online::time::HOUR_S;

use crate::audit::{audit, AuditSeason};
use crate::cli::audit::AUDIT_FAILED_EXIT;
use crate::cli::error_report;
use crate::cli::fit;
use crate::history::spans_text;
use crate::observations::write_file_atomic;
use crate::pipeline::fit_to_file;
use crate::site::Season;

#[derive(Debug, clap::Args)]
#[group(id = "RetrainArgs")]
pub struct Args {
    /// The fit's options; `-o` is the deployed artifact and `--until` is required.
    #[command(flatten)]
    pub fit: fit::Args,
    /// The gate's window: the candidate must cover the errors of these most
    /// recent days that it neither trained nor calibrated on.
    #[arg(long, default_value_t = 7)]
    pub gate_days: u32,
    /// How many replaced artifacts to keep under `history/`.
    #[arg(long, default_value_t = 7)]
    pub keep: usize,
}

/// Why the candidate was not deployed, for the one-line report.
fn refuse(code: u8, why: &str) -> ExitCode {
    eprintln!("ddrmpc-train retrain: not deployed: {why}");
    ExitCode::from(code)
}

/// `<output>.<suffix>` in the same directory.
fn beside(output: &Path, suffix: &str) -> PathBuf {
    let mut name = output.file_name().unwrap_or_default().to_os_string();
    name.push(".");
    name.push(suffix);
    output.with_file_name(name)
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let output = args.fit.output.clone();
    if args.fit.until.is_none() {
        anyhow::bail!("retrain needs --until (the time of the retraining, on the hour)");
    }
    let candidate = beside(&output, "candidate");
    let mut fit_args = args.fit;
    fit_args.output = candidate.clone();
    let done = match fit::job(&fit_args).and_then(|job| Ok(fit_to_file(&job)?)) {
        Ok(d) => d,
        Err(e) => return Ok(refuse(1, &format!("fit failed: {}", error_report(&e)))),
    };
    if let Some(report) = &done.post_processing_report {
        eprint!("{report}");
    }
    let (until, rule) = done.rolling.expect("--until was given");
    let h = done.artifact.horizon as i64;
    let unseen = Season {
        start_utc: until - args.gate_days as i64 * 86_400,
        end_utc: until - (h - 1) * HOUR_S,
    };
    let report = match audit(
        &done.artifact,
        &done.site,
        &done.observations,
        &done.forecasts,
        AuditSeason::Unseen(unseen),
    ) {
        Ok(r) => r,
        Err(e) => {
            let e = anyhow::Error::new(e);
            return Ok(refuse(1, &format!("audit failed to run: {}", error_report(&e))));
        }
    };
    if !report.passed {
        let rejected = beside(&output, "rejected.txt");
        write_file_atomic(&rejected, report.to_string().as_bytes())
            .with_context(|| format!("writing {}", rejected.display()))?;
        let first = report.failed_checks().into_iter().next().unwrap_or_default();
        let _ = std::fs::remove_file(&candidate);
        return Ok(refuse(
            AUDIT_FAILED_EXIT,
            &format!(
                "the gate refused the candidate: {first} (audit in {})",
                rejected.display()
            ),
        ));
    }

    let dir = match output.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let kept = keep_previous(&output, &dir, args.keep).with_context(|| "keeping the previous artifact")?;
    std::fs::rename(&candidate, &output)
        .with_context(|| format!("renaming {} over {}", candidate.display(), output.display()))?;
    sync_dir(&dir).with_context(|| format!("syncing {}", dir.display()))?;
    let audit_txt = beside(&output, "audit.txt");
    write_atomic(&audit_txt, report.to_string().as_bytes())
        .with_context(|| format!("writing {}", audit_txt.display()))?;
    println!(
        "deployed {} (created {}, history {rule}, spans {}, {} samples){}",
        output.display(),
        done.artifact.provenance.created_at_utc,
        spans_text(&done.site.train_spans),
        done.samples,
        kept.map_or(String::new(), |p| format!("; previous kept as {}", p.display()))
    );
    eprintln!("gate: {}", report.coverage_line());
    Ok(ExitCode::SUCCESS)
}

/// Link (or copy) the deployed artifact into `dir/history/` under its
/// creation time, then keep only the newest `keep` there.
fn keep_previous(output: &Path, dir: &Path, keep: usize) -> anyhow::Result<Option<PathBuf>> {
    if !output.exists() {
        return Ok(None);
    }
    let history = dir.join("history");
    std::fs::create_dir_all(&history).with_context(|| format!("creating {}", history.display()))?;
    let stem = output
        .file_stem()
        .map_or_else(|| "artifact".to_string(), |s| s.to_string_lossy().into_owned());
    let stamp = match load(output) {
        Ok(a) => a.provenance.created_at_utc.replace([':', '-'], ""),
        Err(_) => "unreadable".to_string(),
    };
    let mut target = history.join(format!("{stem}-{stamp}.ddrmpc"));
    let mut n = 1;
    while target.exists() {
        target = history.join(format!("{stem}-{stamp}.{n}.ddrmpc"));
        n += 1;
    }
    if std::fs::hard_link(output, &target).is_err() {
        let bytes = std::fs::read(output).with_context(|| format!("reading {}", output.display()))?;
        write_atomic(&target, &bytes).with_context(|| format!("writing {}", target.display()))?;
    }
    sync_dir(&history).with_context(|| format!("syncing {}", history.display()))?;
    let prefix = format!("{stem}-");
    let mut old: Vec<PathBuf> = std::fs::read_dir(&history)
        .with_context(|| format!("reading {}", history.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with(&prefix) && n.ends_with(".ddrmpc"))
        })
        .collect();
    // Creation stamps sort as text (YYYYMMDDTHHMMSSZ).
    old.sort();
    while old.len() > keep.max(1) {
        let p = old.remove(0);
        std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
    }
    Ok(Some(target))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn beside_appends_to_the_file_name() {
        assert_eq!(
            beside(Path::new("/srv/a.ddrmpc"), "candidate"),
            PathBuf::from("/srv/a.ddrmpc.candidate")
        );
        assert_eq!(
            beside(Path::new("a.ddrmpc"), "rejected.txt"),
            PathBuf::from("a.ddrmpc.rejected.txt")
        );
    }
}

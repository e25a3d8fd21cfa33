//! `ddrmpc-train retrain`: the nightly job with a deploy gate (ARCHITECTURE §3.6).
//!
//! 1. A rolling fit (`--until`, `--window`, `--prior-years`) writes the
//!    candidate next to the deployed artifact (`<OUTPUT>.candidate`).
//! 2. The gate audits the candidate: every recomputation check of `audit`,
//!    and the coverage of its sets on the most recent `--gate-days` days'
//!    decision hours that it neither trained nor calibrated on (refused when
//!    the data contradict P ≥ 1 − ε, and when those hours are fewer than the
//!    coverage check needs to be able to fail at all:
//!    [`crate::audit::min_testable_samples`], 2 for ε = 0.05 at the 95 %
//!    level, so `--gate-days 0` is always refused).
//! 3. Only then the deployed artifact (`-o OUTPUT`) is replaced by one
//!    rename; the one it replaces is kept under `history/` next to it, named
//!    by its creation time, and the newest `--keep` of them are kept.
//!
//! A failed fit or audit leaves the deployed artifact untouched and exits
//! non-zero with the reason on one line: 1 the fit or an I/O step failed,
//! 3 the gate refused the candidate (its audit is kept as
//! `<OUTPUT>.rejected.txt`); no exit leaves `<OUTPUT>.candidate` behind. A
//! kill at any point leaves the deployed artifact whole: the old one or the
//! new one.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::encoding::{load, write_atomic};
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use crate::audit::{audit, AuditSeason};
use crate::cli::audit::AUDIT_FAILED_EXIT;
use crate::cli::error_report;
use crate::cli::fit;
use crate::formats::write_file_atomic;
use crate::history::spans_text;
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
    /// How many replaced artifacts to keep under `history/` (the newest by
    /// creation time; 0 keeps none).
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

/// The candidate file, removed when this is dropped unless it was deployed:
/// no exit path (a refused fit or gate, an audit that cannot run, an I/O
/// error after the gate) leaves `<OUTPUT>.candidate` behind. Only a kill
/// can, and the next run overwrites it.
struct Candidate {
    path: PathBuf,
    deployed: bool,
}

impl Drop for Candidate {
    fn drop(&mut self) {
        if !self.deployed {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

fn sync_dir(dir: &Path) -> std::io::Result<()> {
    std::fs::File::open(dir)?.sync_all()
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let output = args.fit.output.clone();
    if args.fit.until.is_none() {
        anyhow::bail!("retrain needs --until (the time of the retraining, on the hour)");
    }
    let mut candidate = Candidate {
        path: beside(&output, "candidate"),
        deployed: false,
    };
    let mut fit_args = args.fit;
    fit_args.output = candidate.path.clone();
    let done = match fit::job(&fit_args).and_then(|job| Ok(fit_to_file(&job)?)) {
        Ok(d) => d,
        Err(e) => return Ok(refuse(1, &format!("fit failed: {}", error_report(e.as_ref())))),
    };
    if let Some(report) = &done.post_processing_report {
        eprint!("{report}");
    }
    let (until, rule) = done.rolling.expect("--until was given");
    let h = done.artifact.horizon as i64;
    // The last decision hour whose horizon was observed by `until` (§3.6);
    // `--gate-days 0` gives an empty window, which the gate refuses.
    let end_utc = until - (h - 1) * HOUR_S;
    let unseen = Season {
        start_utc: (until - i64::from(args.gate_days) * 86_400).min(end_utc),
        end_utc,
    };
    let report = match audit(
        &done.artifact,
        &done.site,
        &done.data.observations.rows,
        &done.forecasts,
        AuditSeason::Unseen(unseen),
    ) {
        Ok(r) => r,
        Err(e) => {
            let e = anyhow::Error::new(e);
            return Ok(refuse(1, &format!("audit failed to run: {}", error_report(e.as_ref()))));
        }
    };
    if !report.passed {
        let rejected = beside(&output, "rejected.txt");
        write_file_atomic(&rejected, report.to_string().as_bytes())
            .with_context(|| format!("writing {}", rejected.display()))?;
        let first = report.failed_checks().into_iter().next().unwrap_or_default();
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
    std::fs::rename(&candidate.path, &output)
        .with_context(|| format!("renaming {} over {}", candidate.path.display(), output.display()))?;
    candidate.deployed = true;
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

/// The stamp of an artifact whose creation time cannot be read.
const UNREADABLE: &str = "unreadable";

/// Link (or copy) the deployed artifact into `dir/history/` as
/// `<stem>-<created>.ddrmpc` (`<created>` as `YYYYMMDDTHHMMSSZ`; a second
/// artifact of the same creation time gets `.1`, a third `.2`, …), then keep
/// only the newest `keep` there: by creation time, and among equal ones the
/// later replaced. `keep = 0` keeps none.
fn keep_previous(output: &Path, dir: &Path, keep: usize) -> anyhow::Result<Option<PathBuf>> {
    if !output.exists() || keep == 0 {
        return Ok(None);
    }
    let history = dir.join("history");
    std::fs::create_dir_all(&history).with_context(|| format!("creating {}", history.display()))?;
    let stem = output
        .file_stem()
        .map_or_else(|| "artifact".to_string(), |s| s.to_string_lossy().into_owned());
    let stamp = load(output)
        .ok()
        .and_then(|a| parse_utc(&a.provenance.created_at_utc).ok())
        .map_or_else(|| UNREADABLE.to_string(), |t| format_utc(t).replace([':', '-'], ""));
    let entries = || -> anyhow::Result<Vec<(HistoryKey, PathBuf)>> {
        Ok(std::fs::read_dir(&history)
            .with_context(|| format!("reading {}", history.display()))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter_map(|p| {
                let (stamp, n) = history_entry(p.file_name()?.to_str()?, &stem)?;
                // Unreadable ones have no creation time: they go first.
                Some(((stamp != UNREADABLE, stamp.to_string(), n), p))
            })
            .collect())
    };
    // After the newest of the same creation time, not in the first free
    // place: a pruned one's name is free but older.
    let next = entries()?
        .iter()
        .filter(|((_, s, _), _)| *s == stamp)
        .map(|((_, _, n), _)| n + 1)
        .max();
    let target = match next {
        None => history.join(format!("{stem}-{stamp}.ddrmpc")),
        Some(n) => history.join(format!("{stem}-{stamp}.{n}.ddrmpc")),
    };
    if std::fs::hard_link(output, &target).is_err() {
        let bytes = std::fs::read(output).with_context(|| format!("reading {}", output.display()))?;
        write_atomic(&target, &bytes).with_context(|| format!("writing {}", target.display()))?;
    }
    sync_dir(&history).with_context(|| format!("syncing {}", history.display()))?;
    let mut old = entries()?;
    // Creation stamps sort as text (YYYYMMDDTHHMMSSZ), then the collision number.
    old.sort();
    let excess = old.len().saturating_sub(keep);
    let mut kept = Some(target);
    for (_, p) in old.into_iter().take(excess) {
        std::fs::remove_file(&p).with_context(|| format!("removing {}", p.display()))?;
        if kept.as_ref() == Some(&p) {
            // Older than every one kept: replaced without a trace.
            kept = None;
        }
    }
    Ok(kept)
}

/// How history files sort, oldest first: readable creation time (an
/// unreadable one first), the stamp, the collision number.
type HistoryKey = (bool, String, u64);

/// `(stamp, n)` of a history file `<stem>-<stamp>[.<n>].ddrmpc` of this
/// artifact (n = 0 without a suffix); `None` for anything else, such as the
/// history of another artifact `<stem>-b.ddrmpc` in the same directory.
fn history_entry<'a>(name: &'a str, stem: &str) -> Option<(&'a str, u64)> {
    let rest = name.strip_prefix(stem)?.strip_prefix('-')?.strip_suffix(".ddrmpc")?;
    let (stamp, n) = match rest.split_once('.') {
        Some((stamp, n)) if !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()) => (stamp, n.parse().ok()?),
        Some(_) => return None,
        None => (rest, 0),
    };
    let b = stamp.as_bytes();
    let is_stamp =
        b.len() == 16 && b[8] == b'T' && b[15] == b'Z' && b[..8].iter().chain(&b[9..15]).all(u8::is_ascii_digit);
    (is_stamp || stamp == UNREADABLE).then_some((stamp, n))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddrmpc_online::encoding::fixture::example_artifact;
    use ddrmpc_online::encoding::save;

    /// `dir/controller.ddrmpc`, an artifact created at `created`.
    fn deploy(dir: &Path, created: &str) -> (PathBuf, Vec<u8>) {
        let mut a = example_artifact(3);
        a.provenance.created_at_utc = created.into();
        let out = dir.join("controller.ddrmpc");
        save(&out, &a).unwrap();
        let bytes = std::fs::read(&out).unwrap();
        (out, bytes)
    }

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn history_keeps_the_newest_by_creation_time_then_by_replacement() {
        let dir = tempfile::tempdir().unwrap();
        let history = dir.path().join("history");
        std::fs::create_dir(&history).unwrap();
        // Another artifact's history in the same directory, and a note: not ours.
        let others = ["controller-b-20150101T000000Z.ddrmpc", "controller-notes.txt"];
        for n in others {
            std::fs::write(history.join(n), b"x").unwrap();
        }
        let ours = |v: &[&str]| {
            let mut all: Vec<String> = v
                .iter()
                .map(|s| format!("controller-{s}.ddrmpc"))
                .chain(others.iter().map(|s| s.to_string()))
                .collect();
            all.sort();
            all
        };
        // What the contract says after each replacement with --keep 2: the
        // same creation time deployed again (a rerun at the same --until) is
        // newer than the one it follows, the 10th before the 11th.
        let steps: [(&str, &[&str]); 5] = [
            ("2016-04-27T06:00:00Z", &["20160427T060000Z"]),
            ("2016-05-04T06:00:00Z", &["20160427T060000Z", "20160504T060000Z"]),
            ("2016-05-04T06:00:00Z", &["20160504T060000Z", "20160504T060000Z.1"]),
            ("2016-05-04T06:00:00Z", &["20160504T060000Z.1", "20160504T060000Z.2"]),
            ("2016-05-04T06:00:00Z", &["20160504T060000Z.2", "20160504T060000Z.3"]),
        ];
        for (i, (created, want)) in steps.iter().enumerate() {
            let (out, bytes) = deploy(dir.path(), created);
            let kept = keep_previous(&out, dir.path(), 2).unwrap().expect("kept");
            assert_eq!(std::fs::read(&kept).unwrap(), bytes, "step {i}");
            assert_eq!(names(&history), ours(want), "step {i}");
        }
        // Past nine collisions the numbers compare as numbers.
        for _ in 0..8 {
            let (out, _) = deploy(dir.path(), "2016-05-04T06:00:00Z");
            keep_previous(&out, dir.path(), 2).unwrap();
        }
        assert_eq!(names(&history), ours(&["20160504T060000Z.10", "20160504T060000Z.11"]));
        // An older creation time (a restored artifact) is the first to go.
        let (out, _) = deploy(dir.path(), "2016-01-01T00:00:00Z");
        assert_eq!(keep_previous(&out, dir.path(), 2).unwrap(), None);
        assert_eq!(names(&history), ours(&["20160504T060000Z.10", "20160504T060000Z.11"]));
        // --keep 0 keeps nothing and touches nothing.
        let before = names(&history);
        assert_eq!(keep_previous(&out, dir.path(), 0).unwrap(), None);
        assert_eq!(names(&history), before);
    }

    #[test]
    fn an_unreadable_artifact_is_kept_under_its_own_name_and_pruned_first() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("controller.ddrmpc");
        std::fs::write(&out, b"not an artifact").unwrap();
        let kept = keep_previous(&out, dir.path(), 2).unwrap().unwrap();
        assert_eq!(kept, dir.path().join("history/controller-unreadable.ddrmpc"));
        let (out, _) = deploy(dir.path(), "2016-04-27T06:00:00Z");
        keep_previous(&out, dir.path(), 2).unwrap();
        keep_previous(&out, dir.path(), 2).unwrap();
        assert_eq!(
            names(&dir.path().join("history")),
            [
                "controller-20160427T060000Z.1.ddrmpc",
                "controller-20160427T060000Z.ddrmpc"
            ]
        );
    }

    #[test]
    fn history_entries_are_this_artifacts_stamps_only() {
        let e = |n| history_entry(n, "controller");
        assert_eq!(e("controller-20160504T060000Z.ddrmpc"), Some(("20160504T060000Z", 0)));
        assert_eq!(
            e("controller-20160504T060000Z.12.ddrmpc"),
            Some(("20160504T060000Z", 12))
        );
        assert_eq!(e("controller-unreadable.3.ddrmpc"), Some(("unreadable", 3)));
        for other in [
            "controller-b-20160504T060000Z.ddrmpc",
            "controller-20160504T0600Z.ddrmpc",
            "controller-20160504T060000Z.x.ddrmpc",
            "controller-20160504T060000Z..ddrmpc",
            "controller-20160504T060000Z.ddrmpc.tmp",
            "controllerx-20160504T060000Z.ddrmpc",
        ] {
            assert_eq!(e(other), None, "{other}");
        }
    }

    #[test]
    fn a_candidate_is_removed_unless_deployed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("a.ddrmpc.candidate");
        std::fs::write(&path, b"x").unwrap();
        drop(Candidate {
            path: path.clone(),
            deployed: true,
        });
        assert!(path.exists());
        drop(Candidate {
            path: path.clone(),
            deployed: false,
        });
        assert!(!path.exists());
    }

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

//! The nightly job as cron runs it, on the real Chicago data (ARCHITECTURE §3.6):
//! - a rolling fit (`fit --until --window`) learns only from hours whose
//!   whole horizon was observed by `--until`: changing any observation at or
//!   after it leaves the sets bit-identical, changing one inside the window
//!   does not;
//! - `retrain` deploys a candidate that passes the gate, keeps the replaced
//!   artifact under `history/`, and refuses (exit 1 for a fit that fails,
//!   exit 3 for a candidate whose sets do not cover the recent days) with
//!   one line, leaving the deployed artifact untouched;
//! - a `retrain` killed at any point leaves the deployed artifact whole.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ddrmpc_e2e::{binary, workspace_root};
use ddrmpc_online::encoding::{load, WriteStage, ABORT_AT_ENV};
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

const UNTIL: &str = "2016-03-01T06:00:00Z";

fn site() -> PathBuf {
    workspace_root().join("data/sites/chicago-ohare.toml")
}

fn train(args: &[&str], extra: &[&Path]) -> Command {
    let mut cmd = Command::new(binary("ddrmpc-train"));
    cmd.args(args).current_dir(workspace_root());
    for p in extra {
        cmd.arg(p);
    }
    cmd
}

fn output(mut cmd: Command) -> Output {
    cmd.output().expect("run ddrmpc-train")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A rolling fit with the quick settings the end-to-end tests share.
fn rolling_fit(until: &str, work: &Path, out: &Path, extra: &[&str]) -> Output {
    let mut cmd = train(
        &["fit", "--max-train", "300", "--seed", "7", "--until", until, "--site"],
        &[&site()],
    );
    cmd.args(extra).arg("--work").arg(work).arg("-o").arg(out);
    output(cmd)
}

/// `observations.csv` with `delta` added to `temp_c` on the rows `pick` chooses.
fn shifted(src: &Path, dst: &Path, delta: f64, pick: impl Fn(i64) -> bool) -> usize {
    let text = std::fs::read_to_string(src).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap();
    let cols: Vec<&str> = header.split(',').collect();
    let ti = cols.iter().position(|c| *c == "time_utc").unwrap();
    let ci = cols.iter().position(|c| *c == "temp_c").unwrap();
    let mut out = String::from(header);
    out.push('\n');
    let mut changed = 0;
    for line in lines {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        if pick(parse_utc(&f[ti]).unwrap()) {
            f[ci] = (f[ci].parse::<f64>().unwrap() + delta).to_string();
            changed += 1;
        }
        out.push_str(&f.join(","));
        out.push('\n');
    }
    std::fs::write(dst, out).unwrap();
    changed
}

#[test]
fn a_rolling_fit_learns_only_from_what_was_observed_by_until() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let out = dir.path().join("a.ddrmpc");
    let o = rolling_fit(UNTIL, &work, &out, &["--window", "60d"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = load(&out).unwrap();
    let until = parse_utc(UNTIL).unwrap();
    let start = until - 60 * 86_400;
    let s = &a.sets.ambient;
    let hours: Vec<i64> = s.train_hours_utc.iter().chain(&s.calib_hours_utc).copied().collect();
    assert_eq!(s.calib_hours_utc.len(), 45);
    assert!(
        hours.iter().all(|&t| t >= start && t + 5 * HOUR_S <= until),
        "an hour outside the window"
    );
    let setting = |k: &str| {
        a.provenance
            .settings
            .iter()
            .find(|(n, _)| n == k)
            .map(|(_, v)| v.clone())
    };
    assert_eq!(
        setting("train_spans_utc").as_deref(),
        Some(format!("{} .. {}", format_utc(start), format_utc(until - 4 * HOUR_S)).as_str())
    );
    assert_eq!(setting("history_rule").as_deref(), Some("recent 60 d"));
    assert_eq!(a.provenance.created_at_utc, UNTIL);

    // The same fit from the files, then with every temperature at or after
    // `until` changed, then with one inside the window changed.
    let obs = work.join("observations.csv");
    let fc = work.join("forecasts.csv");
    let fit_from = |observations: &Path, name: &str| {
        let path = dir.path().join(name);
        let mut cmd = train(
            &[
                "fit",
                "--max-train",
                "300",
                "--seed",
                "7",
                "--until",
                UNTIL,
                "--window",
                "60d",
                "--forecaster",
                "baseline",
                "--site",
            ],
            &[&site()],
        );
        cmd.arg("--observations")
            .arg(observations)
            .arg("--forecasts")
            .arg(&fc)
            .arg("-o")
            .arg(&path);
        let o = output(cmd);
        assert!(o.status.success(), "{}", stderr(&o));
        load(&path).unwrap()
    };
    let base = fit_from(&obs, "base.ddrmpc");
    let later = dir.path().join("later.csv");
    assert!(shifted(&obs, &later, 7.0, |t| t >= until) > 1000);
    let after = fit_from(&later, "after.ddrmpc");
    assert_eq!(
        base.sets, after.sets,
        "an observation at or after --until reached the sets"
    );
    assert_eq!(base.rmpc_sigma, after.rmpc_sigma);
    let inside = dir.path().join("inside.csv");
    let probe = s.train_hours_utc[s.train_hours_utc.len() / 2];
    assert_eq!(shifted(&obs, &inside, 7.0, |t| t == probe + HOUR_S), 1);
    let moved = fit_from(&inside, "inside.ddrmpc");
    assert_ne!(
        base.sets, moved.sets,
        "an observation inside the window must reach the sets"
    );
}

/// The deploy tests' dates: with a 120-day history (from January on the
/// 2016 data) their candidates pass the gate on the real data; most other
/// spring weeks are refused (the sets of the weeks before do not cover the
/// days after them, which is what the gate is for).
const FIRST: &str = "2016-04-27T06:00:00Z";
const SECOND: &str = "2016-05-04T06:00:00Z";

fn retrain_with(window: &str, until: &str, deployed: &Path, work: &Path, extra: &[&str]) -> Command {
    let mut cmd = train(
        &[
            "retrain",
            "--max-train",
            "300",
            "--seed",
            "7",
            "--window",
            window,
            "--until",
            until,
            "--site",
        ],
        &[&site()],
    );
    cmd.args(extra).arg("--work").arg(work).arg("-o").arg(deployed);
    cmd
}

fn retrain(until: &str, deployed: &Path, work: &Path, extra: &[&str]) -> Command {
    retrain_with("120d", until, deployed, work, extra)
}

#[test]
fn retrain_deploys_through_the_gate_and_keeps_history() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let deployed = dir.path().join("srv/controller.ddrmpc");
    std::fs::create_dir_all(deployed.parent().unwrap()).unwrap();

    let o = output(retrain(FIRST, &deployed, &work, &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(String::from_utf8_lossy(&o.stdout).starts_with("deployed "));
    let first = std::fs::read(&deployed).unwrap();
    assert_eq!(load(&deployed).unwrap().provenance.created_at_utc, FIRST);

    let o = output(retrain(SECOND, &deployed, &work, &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    let kept = deployed
        .parent()
        .unwrap()
        .join("history/controller-20160427T060000Z.ddrmpc");
    assert_eq!(std::fs::read(&kept).unwrap(), first, "the replaced artifact is kept");
    let second = std::fs::read(&deployed).unwrap();
    assert_eq!(load(&deployed).unwrap().provenance.created_at_utc, SECOND);

    // A fit that cannot be made: 20 days hold no 45 calibration hours 24 h apart.
    let o = output(retrain_with("20d", "2016-05-11T06:00:00Z", &deployed, &work, &[]));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with("ddrmpc-train retrain: not deployed: fit failed:"),
        "{e}"
    );
    assert!(last.contains("45"), "the refusal names the numbers: {last}");
    assert_eq!(std::fs::read(&deployed).unwrap(), second);

    // A candidate whose sets miss the most recent days: the provider's
    // forecasts of the unseen hours of the last 7 days are 15 K off. The
    // probe is the same fit (same hours, same split) on the true forecasts.
    let until = parse_utc(SECOND).unwrap();
    let o = rolling_fit(
        SECOND,
        &work,
        &dir.path().join("probe.ddrmpc"),
        &["--window", "120d", "--forecaster", "baseline"],
    );
    assert!(o.status.success(), "{}", stderr(&o));
    let probe = load(dir.path().join("probe.ddrmpc")).unwrap();
    let seen: std::collections::HashSet<i64> = probe
        .sets
        .ambient
        .train_hours_utc
        .iter()
        .chain(&probe.sets.ambient.calib_hours_utc)
        .copied()
        .collect();
    let fc = work.join("forecasts.csv");
    let text = std::fs::read_to_string(&fc).unwrap();
    let mut lines = text.lines();
    let mut bad = String::from(lines.next().unwrap());
    bad.push('\n');
    let mut off = 0;
    for line in lines {
        let mut f: Vec<String> = line.split(',').map(str::to_string).collect();
        let issue = parse_utc(&f[0]).unwrap();
        if issue >= until - 7 * 86_400 && !seen.contains(&issue) {
            f[2] = (f[2].parse::<f64>().unwrap() + 15.0).to_string();
            off += 1;
        }
        bad.push_str(&f.join(","));
        bad.push('\n');
    }
    assert!(off > 50, "{off} forecast rows changed");
    let bad_fc = dir.path().join("bad-forecasts.csv");
    std::fs::write(&bad_fc, bad).unwrap();
    let mut cmd = retrain(SECOND, &deployed, &work, &["--forecaster", "baseline"]);
    cmd.arg("--observations")
        .arg(work.join("observations.csv"))
        .arg("--forecasts")
        .arg(&bad_fc);
    let o = output(cmd);
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let e = stderr(&o);
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with("ddrmpc-train retrain: not deployed: the gate refused the candidate: coverage of"),
        "{e}"
    );
    assert_eq!(
        std::fs::read(&deployed).unwrap(),
        second,
        "a refused candidate leaves the deployed artifact"
    );
    assert!(deployed.with_file_name("controller.ddrmpc.rejected.txt").is_file());
    assert!(!deployed.with_file_name("controller.ddrmpc.candidate").exists());
}

/// A `retrain` aborted before every stage of every atomic write it makes
/// (`DDRMPC_ABORT_AT`: deterministic points, not times guessed from a
/// measured run) leaves the deployed artifact whole, the old one or the new
/// one, and the next run deploys.
#[test]
fn a_killed_retrain_leaves_a_whole_artifact() {
    use std::os::unix::process::ExitStatusExt;
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let deployed = dir.path().join("controller.ddrmpc");
    let o = output(retrain(FIRST, &deployed, &work, &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    let old = std::fs::read(&deployed).unwrap();
    let reference = dir.path().join("reference.ddrmpc");
    std::fs::write(&reference, &old).unwrap();
    let o = output(retrain(SECOND, &reference, &work, &[]));
    assert!(o.status.success(), "{}", stderr(&o));
    let new = std::fs::read(&reference).unwrap();
    assert_ne!(old, new);
    let (mut aborted, mut writes) = (0, 0);
    'writes: for n in 1..100 {
        for stage in WriteStage::ALL {
            let point = format!("{n}:{}", stage.name());
            let mut cmd = retrain(SECOND, &deployed, &work, &[]);
            cmd.env(ABORT_AT_ENV, &point);
            let o = output(cmd);
            let now = std::fs::read(&deployed).unwrap();
            assert!(
                now == old || now == new,
                "abort at {point}: neither the old nor the new artifact"
            );
            load(&deployed).unwrap_or_else(|e| panic!("abort at {point}: {e}"));
            if o.status.signal() == Some(6) {
                aborted += 1;
                std::fs::write(&deployed, &old).unwrap();
                continue;
            }
            // No n-th write: the run went through and deployed.
            assert!(o.status.success(), "{point}: {}", stderr(&o));
            assert_eq!(stage, WriteStage::Create, "write {n} aborted at some stages only");
            assert_eq!(now, new, "a run that went through deployed the new artifact");
            writes = n - 1;
            break 'writes;
        }
    }
    // At least the candidate and the audit of the deployed one.
    assert!(writes >= 2, "{writes} atomic writes in a retrain");
    assert_eq!(aborted, 6 * writes);
}

/// The files beside the deployed artifact's name, sorted.
fn files_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    v.sort();
    v
}

#[test]
fn an_empty_unseen_window_is_refused_with_the_numbers() {
    // `--gate-days 0`: no decision hour to test the sets on. The gate needs
    // at least 2 for ε = 0.05 (with all n outside, the 95 % interval's upper
    // end 1 − 0.025^{1/n} drops below 0.95 only from n = 2), so it refuses.
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let srv = dir.path().join("srv");
    std::fs::create_dir_all(&srv).unwrap();
    let deployed = srv.join("controller.ddrmpc");
    let o = output(retrain(FIRST, &deployed, &work, &["--gate-days", "0"]));
    assert_eq!(o.status.code(), Some(3), "{}", stderr(&o));
    let e = stderr(&o);
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with(
            "ddrmpc-train retrain: not deployed: the gate refused the candidate: \
             the unseen window has enough decision hours to test every set and prefix: 0 decision hours"
        ),
        "{e}"
    );
    assert!(last.contains("at least 2 needed for epsilon = 0.05"), "{last}");
    // Nothing deployed, no candidate left: only the audit of the refusal.
    assert_eq!(files_in(&srv), ["controller.ddrmpc.rejected.txt"]);
    let audit = std::fs::read_to_string(srv.join("controller.ddrmpc.rejected.txt")).unwrap();
    assert!(audit.contains("not tested: 0 samples"), "{audit}");
}

#[test]
fn an_error_after_the_gate_leaves_the_deployed_artifact_and_no_candidate() {
    // A candidate that passes the gate (FIRST), but `history/` cannot be
    // made (a file of that name): the run fails with exit 1 before the
    // rename, the deployed artifact is the old one and no candidate is left.
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let srv = dir.path().join("srv");
    std::fs::create_dir_all(&srv).unwrap();
    let deployed = srv.join("controller.ddrmpc");
    let old = ddrmpc_online::encoding::fixture::example_artifact(6);
    ddrmpc_online::encoding::save(&deployed, &old).unwrap();
    let old_bytes = std::fs::read(&deployed).unwrap();
    std::fs::write(srv.join("history"), b"not a directory").unwrap();
    let o = output(retrain(FIRST, &deployed, &work, &[]));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    let last = e.lines().last().unwrap();
    assert!(
        last.starts_with("ddrmpc-train: error: keeping the previous artifact: creating"),
        "{e}"
    );
    assert_eq!(std::fs::read(&deployed).unwrap(), old_bytes);
    assert_eq!(files_in(&srv), ["controller.ddrmpc", "history"]);
}

//! The nightly job end to end with the real binaries on the Chicago site:
//! `fit` → artifact → `inspect` and `audit`; a refit is byte-identical; a
//! damaged or tampered artifact is refused by `audit` with a non-zero exit.
//!
//! Audit exit codes: 0 when the artifact is consistent with the data, 3
//! (`AUDIT_FAILED_EXIT`) when a recomputation or rule check contradicts it,
//! and for unusable inputs the loader's own code (one per refusal, 10–20) or
//! 1 for any other input error (e.g. a missing site file): three disjoint
//! groups, apart from clap's 2 for a bad command line.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use ddrmpc_e2e::{binary, workspace_root};
use ddrmpc_online::encoding::{decode, encode, load};
use ddrmpc_train::cli::audit::AUDIT_FAILED_EXIT;

fn chicago() -> PathBuf {
    workspace_root().join("data/sites/chicago-ohare.toml")
}

fn train(args: &[&str]) -> Output {
    Command::new(binary("ddrmpc-train"))
        .args(args)
        .current_dir(workspace_root())
        .output()
        .expect("run ddrmpc-train")
}

fn text(out: &Output) -> String {
    format!(
        "stdout:\n{}\nstderr:\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn fit(work: &Path, output: &Path) -> Output {
    let site = chicago();
    train(&[
        "fit",
        "--site",
        site.to_str().unwrap(),
        "--max-train",
        "300",
        "--seed",
        "7",
        "--work",
        work.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
    ])
}

fn audit(artifact: &Path, work: &Path) -> Output {
    let site = chicago();
    train(&[
        "audit",
        artifact.to_str().unwrap(),
        "--site",
        site.to_str().unwrap(),
        "--work",
        work.to_str().unwrap(),
    ])
}

#[test]
fn fit_audit_refit_and_tamper_on_chicago() {
    let dir = tempfile::tempdir().unwrap();
    let work = dir.path().join("work");
    let a_path = dir.path().join("a.ddrmpc");
    let b_path = dir.path().join("b.ddrmpc");

    let out = fit(&work, &a_path);
    assert!(out.status.success(), "fit failed\n{}", text(&out));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        stdout.contains("ambient") && stdout.contains("solar") && stdout.contains("theta"),
        "{stdout}"
    );

    let bytes_a = std::fs::read(&a_path).unwrap();
    let art = decode(&bytes_a).expect("the fitted artifact decodes");
    for set in [&art.sets.ambient, &art.sets.solar] {
        assert_eq!(set.n_train, 300);
        assert_eq!(set.n_calib, 45);
        // ε = 0.05, β = 0.10, N_calib = 45: θ is the largest calibration score (Eq. 9).
        assert_eq!(set.order_statistic_k, 45);
        assert_eq!(set.theta, *set.calibration_scores.last().unwrap());
        assert!(set.support_vectors.len() as f64 >= 0.05 * 300.0);
        let sum: f64 = set.alpha.iter().sum();
        assert!(sum <= 1.0 + 1e-9 && sum > 0.999, "Σα = {sum}");
    }
    assert_eq!(art.provenance.seed, 7);
    assert_eq!(art.rmpc_sigma.len(), 2 * art.horizon);

    // Same inputs and seed: the same bytes.
    let out = fit(&work, &b_path);
    assert!(out.status.success(), "refit failed\n{}", text(&out));
    assert!(
        bytes_a == std::fs::read(&b_path).unwrap(),
        "refit is not byte-identical"
    );

    let out = train(&["inspect", a_path.to_str().unwrap(), "--json"]);
    assert!(out.status.success(), "inspect failed\n{}", text(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("inspect --json prints JSON");
    assert_eq!(json["sets"]["ambient"]["order_statistic_k"], 45);

    let out = audit(&a_path, &work);
    assert_eq!(out.status.code(), Some(0), "audit failed\n{}", text(&out));
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        report.contains("audit passed") && !report.contains("[FAIL]"),
        "{report}"
    );

    // A flipped payload byte: the loader refuses it (checksum), audit exits non-zero.
    let mut damaged = bytes_a.clone();
    let last = damaged.len() - 1;
    damaged[last] ^= 0x01;
    let damaged_path = dir.path().join("damaged.ddrmpc");
    std::fs::write(&damaged_path, &damaged).unwrap();
    let out = audit(&damaged_path, &work);
    assert!(
        !out.status.success(),
        "audit accepted a damaged artifact\n{}",
        text(&out)
    );
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("checksum"),
        "{}",
        text(&out)
    );
    let mut unusable = vec![(
        "flipped payload byte",
        out.status.code(),
        decode(&damaged).unwrap_err().exit_code(),
    )];

    // More unusable artifacts: each exits with the loader's code for its refusal.
    let mut bad_magic = bytes_a.clone();
    bad_magic[0] ^= 0xff;
    let truncated = bytes_a[..bytes_a.len() / 2].to_vec();
    let mut extended = bytes_a.clone();
    extended.extend_from_slice(b"trailing");
    for (what, bytes) in [
        ("bad magic", bad_magic),
        ("truncated", truncated),
        ("extended", extended),
        ("empty", Vec::new()),
    ] {
        let path = dir.path().join(format!("{}.ddrmpc", what.replace(' ', "-")));
        std::fs::write(&path, &bytes).unwrap();
        let expected = load(&path).unwrap_err().exit_code();
        unusable.push((what, audit(&path, &work).status.code(), expected));
    }
    let missing = dir.path().join("missing.ddrmpc");
    unusable.push((
        "missing artifact",
        audit(&missing, &work).status.code(),
        load(&missing).unwrap_err().exit_code(),
    ));
    // A usable artifact with an unusable site file: a generic input error.
    let out = train(&[
        "audit",
        a_path.to_str().unwrap(),
        "--site",
        dir.path().join("no-such-site.toml").to_str().unwrap(),
        "--work",
        work.to_str().unwrap(),
    ]);
    unusable.push(("missing site file", out.status.code(), 1));
    for (what, got, expected) in &unusable {
        assert_eq!(*got, Some(*expected as i32), "{what}: audit exit code");
        assert!(
            *expected != 0 && *expected != AUDIT_FAILED_EXIT && *expected != 2,
            "{what}: code {expected} collides with consistent/contradicted/usage"
        );
    }
    let mut codes: Vec<u8> = unusable.iter().map(|u| u.2).collect();
    codes.sort_unstable();
    codes.dedup();
    // Every loader refusal above has its own code (plus 1 for the site file).
    assert_eq!(codes.len(), unusable.len(), "{unusable:?}");

    // A consistent file with a widened set (θ and the stored scores scaled):
    // it loads, but the recomputed scores expose it.
    let mut tampered = art.artifact().clone();
    for s in tampered.sets.ambient.calibration_scores.iter_mut() {
        *s *= 1.5;
    }
    tampered.sets.ambient.theta *= 1.5;
    let tampered_path = dir.path().join("tampered.ddrmpc");
    std::fs::write(&tampered_path, encode(&tampered)).unwrap();
    let out = audit(&tampered_path, &work);
    assert_eq!(
        out.status.code(),
        Some(AUDIT_FAILED_EXIT as i32),
        "audit did not fail on a tampered set\n{}",
        text(&out)
    );
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        report.contains("[FAIL] recomputed calibration scores equal the stored ones"),
        "{report}"
    );

    // Self-consistent stored numbers but the wrong order statistic (k* = 44,
    // θ the 44th score, a narrower set): the rule check contradicts it.
    let mut narrowed = art.artifact().clone();
    narrowed.sets.solar.order_statistic_k = 44;
    narrowed.sets.solar.theta = narrowed.sets.solar.calibration_scores[43];
    let narrowed_path = dir.path().join("narrowed.ddrmpc");
    std::fs::write(&narrowed_path, encode(&narrowed)).unwrap();
    let out = audit(&narrowed_path, &work);
    assert_eq!(
        out.status.code(),
        Some(AUDIT_FAILED_EXIT as i32),
        "audit did not fail on a wrong order statistic\n{}",
        text(&out)
    );
    let report = String::from_utf8_lossy(&out.stdout);
    assert!(
        report.contains("[FAIL] order-statistic index follows the rule")
            && !report.contains("[FAIL] recomputed calibration scores"),
        "{report}"
    );
}

/// `run --retrain nightly` over the first three days of the evaluation
/// season, with adaptive conformal scaling (ARCHITECTURE §8.3), checked
/// against the contract: one rolling fit at each local midnight of the
/// season on the recent 60 days whose horizon was observed by it, each
/// set's next-day coverage over all the days' decision hours, and the ACI
/// recursion log s_{d+1} = log s_d + γ (m_d − ε) from s_0 = 1 with m_d a
/// share of day d's 24 hours.
#[test]
fn nightly_retraining_refits_each_midnight_and_scales_by_the_misses() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let site = chicago();
    let (gamma, epsilon) = (0.05, 0.05);
    let o = train(&[
        "run",
        "--site",
        site.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--hours",
        "72",
        "--retrain",
        "nightly",
        "--window",
        "60d",
        "--aci-gamma",
        "0.05",
        "--strategies",
        "DDRMPC",
    ]);
    assert!(o.status.success(), "{}", text(&o));
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("nightly.json")).unwrap()).unwrap();
    assert_eq!(report["history_rule"], "recent 60 d");
    // The eval season starts 2017-01-01 local (UTC−6): midnights at 06:00Z.
    // H = 5: a night's history ends at m − 4 h and starts 60 days before m.
    let nights = report["nights"].as_array().unwrap();
    assert_eq!(nights.len(), 3, "{report}");
    let first = ddrmpc_online::time::parse_utc("2017-01-01T06:00:00Z").unwrap();
    for (d, night) in nights.iter().enumerate() {
        let m = first + 86_400 * d as i64;
        let fmt = ddrmpc_online::time::format_utc;
        assert_eq!(night["start_utc"], fmt(m), "night {d}");
        let spans = night["spans"].as_str().unwrap();
        assert!(
            spans.starts_with(&format!("{} .. ", fmt(m - 60 * 86_400))),
            "night {d}: {spans}"
        );
        assert!(
            spans.ends_with(&format!(" .. {}", fmt(m - 4 * 3600))),
            "night {d}: {spans}"
        );
        assert!(night["kept_previous"].is_null(), "night {d}: {night}");
        assert!(night["fit_s"].as_f64().unwrap() > 0.0);
    }
    let aci = &report["aci"][0];
    assert_eq!(aci["rule"]["gamma"], gamma);
    assert_eq!(aci["rule"]["target"], epsilon);
    for (set, key) in [
        ("ambient", "ambient"),
        ("solar", "solar"),
        ("solar (clear-sky units)", "clear_sky"),
    ] {
        let cov = aci["coverage"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["set"] == set)
            .unwrap_or_else(|| panic!("no coverage of {set}: {aci}"));
        let (inside, samples) = (cov["inside"].as_u64().unwrap(), cov["samples"].as_u64().unwrap());
        assert_eq!(samples, 72, "{set}: three days of decision hours");
        assert_eq!(cov["days"], 3);
        assert!((cov["fraction"].as_f64().unwrap() - inside as f64 / 72.0).abs() < 1e-12);
        let scales: Vec<f64> = aci["scales"][key]
            .as_array()
            .unwrap()
            .iter()
            .map(|s| s.as_f64().unwrap())
            .collect();
        assert_eq!(scales.len(), 3, "{set}");
        assert_eq!(scales[0], 1.0, "{set}: s_0 = 1");
        // Each step gives back m_d = log(s_{d+1}/s_d)/γ + ε, which must be a
        // number of day d's 24 hours (no clamp is reached from 1 in two days
        // with γ = 0.05).
        let mut misses = 0;
        let mut below = 0;
        for d in 0..2 {
            let m = (scales[d + 1] / scales[d]).ln() / gamma + epsilon;
            let hours = (24.0 * m).round();
            assert!(
                (24.0 * m - hours).abs() < 1e-6 && (0.0..=24.0).contains(&hours),
                "{set}: m_{d} = {m}"
            );
            misses += hours as u64;
            below += u64::from(m > epsilon);
        }
        // Days 0 and 1 are part of the season's misses and of its days below 1 − ε.
        assert!(
            misses <= samples - inside,
            "{set}: {misses} misses on days 0–1, {} in all",
            samples - inside
        );
        let days_below = cov["days_below_target"].as_u64().unwrap();
        assert!(
            (below..=below + 1).contains(&days_below),
            "{set}: {days_below} days below, {below} on days 0–1"
        );
    }
    let md = std::fs::read_to_string(out.join("nightly.md")).unwrap();
    assert!(md.contains("ambient") && md.contains("solar"), "{md}");
}

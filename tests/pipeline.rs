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
    let mut tampered = art.clone();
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
    let mut narrowed = art.clone();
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

//! What `ddrmpc-train` says and returns when it cannot do its job: one
//! error line, each message in it once, naming the file and the field; and
//! the exit codes of docs/guides/reliability.md's table (1 an error, 2 a usage error, 3 a
//! failed audit, 10–20 an unusable artifact). The failed audit itself (exit
//! 3 on a tampered artifact) is run by `tests/pipeline.rs`.

use std::path::{Path, PathBuf};

use assert_cmd::Command;
use ddrmpc_online::encoding::load;
use ddrmpc_train::cli::audit::AUDIT_FAILED_EXIT;

fn project() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

struct Run {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

fn train(dir: &Path, args: &[&str]) -> Run {
    let out = Command::cargo_bin("ddrmpc-train")
        .unwrap()
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap();
    Run {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    }
}

/// The stderr of a failed command: exactly one error report and nothing on
/// stdout. Returns the report (which may span lines, as TOML errors do).
fn error_report(r: &Run) -> &str {
    assert!(r.stdout.is_empty(), "stdout: {}", r.stdout);
    assert_eq!(r.stderr.matches("ddrmpc-train: error: ").count(), 1, "{}", r.stderr);
    r.stderr
        .strip_prefix("ddrmpc-train: error: ")
        .unwrap_or_else(|| panic!("stderr does not start with the error: {}", r.stderr))
}

fn once(text: &str, needle: &str) {
    assert_eq!(
        text.matches(needle).count(),
        1,
        "`{needle}` not exactly once in:\n{text}"
    );
}

#[test]
fn a_missing_site_file_is_one_line_naming_it_in_every_command() {
    let dir = tempfile::tempdir().unwrap();
    for args in [
        &["import", "--site", "nope.toml", "--out", "o"][..],
        &["data", "--site", "nope.toml", "--work", "w"],
        &["fit", "--site", "nope.toml", "-o", "a.ddrmpc"],
        &["run", "--site", "nope.toml", "--out", "o"],
    ] {
        let r = train(dir.path(), args);
        assert_eq!(r.code, Some(1), "{args:?}: {}", r.stderr);
        assert_eq!(
            error_report(&r),
            "cannot read the site file nope.toml: No such file or directory (os error 2)\n",
            "{args:?}"
        );
    }
    // Nothing was created on the way to the error.
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
}

#[test]
fn a_toml_error_is_printed_once_with_file_line_and_field() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(project().join("data/sites/chicago-ohare.toml")).unwrap();
    let path = dir.path().join("site.toml");
    std::fs::write(&path, format!("colour = \"red\"\n{text}")).unwrap();
    let r = train(dir.path(), &["fit", "--site", "site.toml", "-o", "a.ddrmpc"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    let report = error_report(&r);
    assert!(report.starts_with("site file site.toml: "), "{report}");
    once(report, "site.toml");
    once(report, "TOML parse error at line 1");
    once(report, "unknown field `colour`");
}

#[test]
fn an_invalid_value_names_the_file_and_key_once() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(project().join("data/sites/chicago-ohare.toml"))
        .unwrap()
        .replace("latitude_deg = 41.960", "latitude_deg = 141.96");
    std::fs::write(dir.path().join("site.toml"), text).unwrap();
    let r = train(dir.path(), &["import", "--site", "site.toml", "--out", "o"]);
    assert_eq!(r.code, Some(1), "{}", r.stderr);
    assert_eq!(
        error_report(&r),
        "site.toml: key `latitude_deg`: 141.96 is not a latitude in [-90, 90] degrees\n"
    );
}

#[test]
fn exit_codes_usage_input_and_artifact_are_apart_from_a_failed_audit() {
    // The exit-code table (docs/guides/reliability.md) documents 3 for a failed audit.
    assert_eq!(AUDIT_FAILED_EXIT, 3);
    let dir = tempfile::tempdir().unwrap();
    let site = project().join("data/sites/chicago-ohare.toml");
    let site = site.to_str().unwrap();

    // Usage errors are clap's 2, for audit as for any command.
    for args in [
        &["audit"][..],
        &["audit", "a.ddrmpc"],
        &["audit", "a.ddrmpc", "--site", site, "--season", "autumn"],
        &["fit", "--site", site],
        &["no-such-command"],
    ] {
        let r = train(dir.path(), args);
        assert_eq!(r.code, Some(2), "{args:?}: {}", r.stderr);
        // clap's own report, not the program's error line.
        assert!(r.stderr.starts_with("error: "), "{args:?}: {}", r.stderr);
        assert_ne!(r.code, Some(AUDIT_FAILED_EXIT as i32));
    }
    // Flags that need another flag clap cannot see (shared argument groups):
    // also 2, one line naming both, before any work.
    for (args, needs) in [
        (
            &["fit", "--site", site, "-o", "a.ddrmpc", "--window", "30d"][..],
            "--until",
        ),
        (
            &[
                "fit",
                "--site",
                site,
                "-o",
                "a.ddrmpc",
                "--until",
                "2017-03-01T00:00:00Z",
                "--prior-window",
                "30d",
            ],
            "--prior-years",
        ),
        (
            &["run", "--site", site, "--out", "o", "--prior-years", "1"],
            "--retrain nightly",
        ),
        (
            &["run", "--site", site, "--out", "o", "--aci-gamma", "0.1"],
            "--retrain nightly",
        ),
    ] {
        let r = train(dir.path(), args);
        assert_eq!(r.code, Some(2), "{args:?}: {}", r.stderr);
        once(error_report(&r), needs);
        assert!(
            !dir.path().join("a.ddrmpc").exists() && !dir.path().join("o").exists(),
            "{args:?}"
        );
    }

    // An artifact that is not there: the loader's code, the file named once.
    let missing = dir.path().join("missing.ddrmpc");
    let r = train(dir.path(), &["audit", "missing.ddrmpc", "--site", site]);
    let expected = load(&missing).unwrap_err().exit_code();
    assert_eq!(expected, 10);
    assert_eq!(r.code, Some(expected as i32), "{}", r.stderr);
    let report = error_report(&r);
    once(report, "missing.ddrmpc");
    once(report, "No such file or directory");

    // Not an artifact at all: wrong magic, 13, for inspect as for audit.
    std::fs::write(dir.path().join("text.ddrmpc"), "not an artifact\n").unwrap();
    for args in [
        &["inspect", "text.ddrmpc"][..],
        &["audit", "text.ddrmpc", "--site", site],
    ] {
        let r = train(dir.path(), args);
        assert_eq!(r.code, Some(13), "{args:?}: {}", r.stderr);
        once(error_report(&r), "not a DDRMPC artifact");
    }
}

//! End-to-end: damaged artifacts are refused before serving with the exit
//! codes of `ddrmpc_online::encoding`, and a retraining job killed at any
//! point leaves a whole, loadable artifact.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use ddrmpc_e2e::harness::*;
use ddrmpc_e2e::{binary, workspace_root};
use ddrmpc_online::artifact::FORMAT_VERSION;
use ddrmpc_online::encoding::{self, HEADER_BYTES, MAX_PAYLOAD_BYTES};

// ---------------------------------------------------------------------------
// Artifact faults: refused before serving, with encoding.rs's exit codes.

/// One refused artifact: what was done to it, its path, the documented exit
/// code and a word its message must contain.
struct Fault {
    what: String,
    path: PathBuf,
    code: i32,
    says: &'static str,
}

/// The controller must exit with `fault.code`, say why on stderr naming the
/// file, and write nothing on stdout, although a valid request waits on stdin.
fn assert_refused(fault: &Fault, request: &str) {
    let out = serve(&fault.path, &[], format!("{request}\n").into_bytes());
    let ctx = format!("{}: {}", fault.what, text(&out));
    assert_eq!(out.status.code(), Some(fault.code), "{ctx}");
    assert!(out.stdout.is_empty(), "nothing on stdout: {ctx}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&fault.path.display().to_string()),
        "the file is named: {ctx}"
    );
    assert!(
        stderr.to_lowercase().contains(fault.says),
        "the reason {:?} is given: {ctx}",
        fault.says
    );
    assert!(!stderr.contains("panicked"), "{ctx}");
}

/// The header with the payload length replaced and the checksum kept.
fn with_len(bytes: &[u8], len: u64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[12..20].copy_from_slice(&len.to_le_bytes());
    b
}

/// encoding.rs's header layout, by hand: the exit code for `bytes` (a valid
/// artifact) with byte `pos` XOR 0x01.
fn flipped_code(bytes: &[u8], pos: usize) -> i32 {
    let payload_len = (bytes.len() - HEADER_BYTES) as u64;
    match pos {
        0..=7 => 13,
        8..=11 => 14,
        12..=19 => {
            let mut len = payload_len.to_le_bytes();
            len[pos - 12] ^= 0x01;
            let len = u64::from_le_bytes(len);
            if len > MAX_PAYLOAD_BYTES {
                15
            } else if len > payload_len {
                12
            } else {
                18
            }
        }
        _ => 16,
    }
}

#[test]
fn damaged_artifacts_exit_with_their_documented_codes() {
    let f = fitted();
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(&f.path).unwrap();
    let request = day_lines(&f, false)[6].clone();
    // The good file is served: the faults below are the only difference.
    let out = serve(&f.path, &[], format!("{request}\n").into_bytes());
    assert!(out.status.success() && answers(&out).len() == 1, "{}", text(&out));

    let mut faults = Vec::new();
    let mut file = |name: &str, bytes: Vec<u8>, code: i32, says: &'static str| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        faults.push(Fault {
            what: name.to_string(),
            path,
            code,
            says,
        });
    };
    file("empty.ddrmpc", Vec::new(), 11, "empty");
    file("header-cut.ddrmpc", good[..30].to_vec(), 12, "truncated");
    file("payload-cut.ddrmpc", good[..good.len() - 100].to_vec(), 12, "truncated");
    file(
        "site.toml.ddrmpc",
        std::fs::read(workspace_root().join("data/sites/chicago-ohare.toml")).unwrap(),
        13,
        "magic",
    );
    let mut future = good.clone();
    future[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    file("future-version.ddrmpc", future, 14, "version");
    file("oversized.ddrmpc", with_len(&good, MAX_PAYLOAD_BYTES + 1), 15, "limit");
    let mut flipped = good.clone();
    let middle = HEADER_BYTES + (good.len() - HEADER_BYTES) / 2;
    flipped[middle] ^= 0x01;
    file("flipped.ddrmpc", flipped, 16, "checksum");
    // Garbage under a correct checksum: only the decoder can refuse it.
    let garbage = vec![0xff; 64];
    let mut undecodable = good[..HEADER_BYTES].to_vec();
    undecodable[12..20].copy_from_slice(&(garbage.len() as u64).to_le_bytes());
    undecodable[20..52].copy_from_slice(&encoding::sha256(&garbage));
    undecodable.extend_from_slice(&garbage);
    file("undecodable.ddrmpc", undecodable, 17, "decode");
    file(
        "trailing.ddrmpc",
        [good.clone(), b"extra".to_vec()].concat(),
        18,
        "trailing",
    );
    let mut inconsistent = f.artifact.artifact().clone();
    inconsistent.rmpc_sigma.pop();
    file("inconsistent.ddrmpc", encoding::encode(&inconsistent), 19, "rmpc_sigma");
    let mut non_finite = f.artifact.artifact().clone();
    non_finite.u_max_w = f64::NAN;
    file("non-finite.ddrmpc", encoding::encode(&non_finite), 20, "u_max_w");
    faults.push(Fault {
        what: "missing file".into(),
        path: dir.path().join("missing.ddrmpc"),
        code: 10,
        says: "no such file",
    });
    let sub = dir.path().join("a-directory.ddrmpc");
    std::fs::create_dir(&sub).unwrap();
    faults.push(Fault {
        what: "a directory".into(),
        path: sub,
        code: 10,
        says: "directory",
    });
    let mut codes: Vec<i32> = faults.iter().map(|f| f.code).collect();
    for fault in &faults {
        assert_refused(fault, &request);
    }
    // One code per kind of refusal (10 ... 20), apart from the file-level ones.
    codes.sort_unstable();
    codes.dedup();
    assert_eq!(codes, (10..=20).collect::<Vec<_>>());

    // One flipped bit anywhere: every header byte, and payload bytes spread
    // over the file including the last.
    let payload_positions = (HEADER_BYTES..good.len()).step_by((good.len() - HEADER_BYTES) / 24 + 1);
    for pos in (0..HEADER_BYTES).chain(payload_positions).chain([good.len() - 1]) {
        let mut bytes = good.clone();
        bytes[pos] ^= 0x01;
        let path = dir.path().join(format!("flip-{pos}.ddrmpc"));
        std::fs::write(&path, bytes).unwrap();
        let code = flipped_code(&good, pos);
        let says = match code {
            12 => "truncated",
            13 => "magic",
            14 => "version",
            15 => "limit",
            16 => "checksum",
            _ => "trailing",
        };
        assert_refused(
            &Fault {
                what: format!("byte {pos} flipped"),
                path,
                code,
                says,
            },
            &request,
        );
    }
}

// ---------------------------------------------------------------------------
// A retraining job killed while it runs.

/// `ddrmpc-train fit` onto an existing artifact, aborted (no unwinding, as
/// a SIGKILL) before every stage of every atomic write it makes
/// (`DDRMPC_ABORT_AT`: the import's files, the artifact; deterministic
/// points, not times guessed from a measured run): the artifact at the path
/// is always the previous one or the new one, whole, and loads; the next
/// fit completes normally.
#[test]
fn killed_retrain_leaves_the_previous_artifact_loadable() {
    use std::os::unix::process::ExitStatusExt;
    let f = fitted();
    let old = std::fs::read(&f.path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let site = workspace_root().join("data/sites/chicago-ohare.toml");
    let fit = |seed: &str, work: &Path, out: &Path| {
        let mut cmd = Command::new(binary("ddrmpc-train"));
        cmd.arg("fit")
            .arg("--site")
            .arg(&site)
            .args(["--max-train", "300", "--seed", seed, "--work"])
            .arg(work)
            .arg("-o")
            .arg(out)
            .current_dir(workspace_root())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        cmd
    };
    // The artifact the killed job would have written. Every run imports
    // into a fresh work directory, so that each writes the same files; the
    // artifact records the path of its observations, so they share one name.
    let reference = dir.path().join("reference.ddrmpc");
    let work = dir.path().join("work");
    assert!(fit("8", &work, &reference).status().unwrap().success());
    let new = std::fs::read(&reference).unwrap();
    assert_ne!(old, new, "seed 8 must give another artifact than seed 7");

    let target = dir.path().join("deployed.ddrmpc");
    std::fs::write(&target, &old).unwrap();
    let (mut aborted, mut writes) = (0, 0);
    'writes: for n in 1..100 {
        for stage in encoding::WriteStage::ALL {
            let point = format!("{n}:{}", stage.name());
            let _ = std::fs::remove_dir_all(&work);
            let mut cmd = fit("8", &work, &target);
            cmd.env(encoding::ABORT_AT_ENV, &point);
            let status = cmd.status().unwrap();
            let now = std::fs::read(&target).unwrap();
            assert!(
                now == old || now == new,
                "abort at {point}: the artifact is neither the old nor the new one ({} bytes)",
                now.len()
            );
            encoding::load(&target).unwrap_or_else(|e| panic!("abort at {point}: {e}"));
            if status.signal() == Some(6) {
                aborted += 1;
                // Put the old one back for the next abort.
                std::fs::write(&target, &old).unwrap();
                continue;
            }
            // No n-th write: the fit went through.
            assert!(status.success(), "{point}: the fit failed on its own: {status:?}");
            assert_eq!(
                stage,
                encoding::WriteStage::Create,
                "write {n} aborted at some stages only"
            );
            assert_eq!(now, new, "the fit run again after the aborts replaces the artifact");
            writes = n - 1;
            break 'writes;
        }
    }
    // At least the import's observations and forecasts and the artifact.
    assert!(writes >= 3, "{writes} atomic writes in a fit");
    assert_eq!(aborted, 6 * writes);
    eprintln!("killed retrain: aborted at each of the 6 stages of {writes} writes");
}

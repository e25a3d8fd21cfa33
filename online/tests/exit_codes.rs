//! `ddrmpc-online`'s exit codes, run as a process on the example artifact,
//! against the contract in main.rs and ARCHITECTURE §6/§7: 0 at the end of
//! input or when stdout is closed, 1 an I/O error on stdin, 2 bad arguments
//! (before the artifact is opened), 10–20 the loader's refusal.

use std::io::Write;
use std::path::Path;
use std::process::{Command, Output, Stdio};

use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, MAGIC};

fn online() -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_ddrmpc-online"));
    cmd.arg("--no-reload");
    cmd
}

/// Run with `stdin` as its input and wait.
fn run(mut cmd: Command, stdin: Stdio) -> Output {
    cmd.stdin(stdin).output().expect("run ddrmpc-online")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn artifact_file(dir: &Path) -> std::path::PathBuf {
    let path = dir.join("site.ddrmpc");
    std::fs::write(&path, encode(&example_artifact(6))).unwrap();
    path
}

#[test]
fn end_of_input_exits_zero() {
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = online();
    cmd.arg("--artifact").arg(artifact_file(dir.path()));
    let o = run(cmd, Stdio::null());
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(o.stdout.is_empty());
    assert!(
        stderr(&o).ends_with("ddrmpc-online: end of input: 0 answers, 0 errors\n"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn a_closed_output_exits_zero() {
    // The reader of stdout is gone before the request is written: the
    // answer meets a broken pipe, which ends the run normally.
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = online();
    cmd.arg("--artifact").arg(artifact_file(dir.path()));
    let mut child = cmd
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    // Lines the server answers (an error answer is still an answer); many,
    // because a process spawned by a parallel test at this moment holds a
    // copy of the read end until its exec closes it. Once the child stops,
    // the rest of this input meets a broken pipe of its own: ignored.
    let mut stdin = child.stdin.take().unwrap();
    let _ = stdin.write_all(&b"{}\n".repeat(5000));
    drop(stdin);
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("ddrmpc-online: output closed"), "{}", stderr(&o));
}

#[test]
fn an_unreadable_input_exits_one() {
    // A directory as stdin: every read fails (EISDIR).
    let dir = tempfile::tempdir().unwrap();
    let mut cmd = online();
    cmd.arg("--artifact").arg(artifact_file(dir.path()));
    let o = run(cmd, Stdio::from(std::fs::File::open(dir.path()).unwrap()));
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        stderr(&o)
            .lines()
            .last()
            .unwrap()
            .starts_with("ddrmpc-online: error: I/O:"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn bad_arguments_exit_two_before_the_artifact_is_opened() {
    for args in [
        &["--artifact"][..],
        &[],
        &["--artifact", "missing.ddrmpc", "--fast"],
        &["--artifact", "--explain"],
    ] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_ddrmpc-online"));
        cmd.args(args);
        let o = run(cmd, Stdio::null());
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(stderr(&o).starts_with("ddrmpc-online: error: "), "{args:?}");
        assert!(stderr(&o).contains("usage: ddrmpc-online"), "{args:?}");
    }
}

#[test]
fn an_unusable_artifact_exits_with_its_code() {
    let dir = tempfile::tempdir().unwrap();
    let good = encode(&example_artifact(6));
    let mut inconsistent = example_artifact(6);
    inconsistent.site.latitude_deg = 95.0;
    let mut wrong_magic = good.clone();
    wrong_magic[..MAGIC.len()].copy_from_slice(b"NOTMAGIC");
    // ARCHITECTURE §6: missing 10, empty 11, truncated 12, wrong magic 13,
    // inconsistent 19.
    let cases: [(&str, Option<Vec<u8>>, i32); 5] = [
        ("missing.ddrmpc", None, 10),
        ("empty.ddrmpc", Some(Vec::new()), 11),
        ("truncated.ddrmpc", Some(good[..good.len() / 2].to_vec()), 12),
        ("magic.ddrmpc", Some(wrong_magic), 13),
        (
            "inconsistent.ddrmpc",
            Some(ddrmpc_online::encoding::encode(&inconsistent)),
            19,
        ),
    ];
    for (name, bytes, code) in cases {
        let path = dir.path().join(name);
        if let Some(b) = bytes {
            std::fs::write(&path, b).unwrap();
        }
        let mut cmd = online();
        cmd.arg("--artifact").arg(&path);
        let o = run(cmd, Stdio::null());
        assert_eq!(o.status.code(), Some(code), "{name}: {}", stderr(&o));
        let e = stderr(&o);
        assert!(
            e.starts_with("ddrmpc-online: error: ") && e.contains(name),
            "{name}: {e}"
        );
        assert!(o.stdout.is_empty(), "{name}: answered");
    }
}

//! Helpers for the end-to-end tests: paths of the workspace and its binaries.
#![forbid(unsafe_code)]

use std::path::{Path, PathBuf};

pub mod harness;
pub mod soak;

/// The workspace root (the parent of this package's directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("workspace root")
        .to_path_buf()
}

/// Path of a workspace binary (`ddrmpc-train` or `ddrmpc-online`).
///
/// `cargo test --workspace` builds both binaries before it runs any test (they
/// are needed by the integration tests of their own packages), with the same
/// features as the tests, into the profile directory that holds this test
/// executable. Building them again from inside a test would resolve features
/// differently and compile the dependency tree a second time, so this only
/// locates them.
pub fn binary(name: &str) -> PathBuf {
    // The test executable lives in <target>/<profile>/deps/.
    let exe = std::env::current_exe().expect("current exe");
    let dir = exe.parent().and_then(Path::parent).expect("target profile dir");
    let path = dir.join(format!("{name}{}", std::env::consts::EXE_SUFFIX));
    assert!(
        path.is_file(),
        "binary {} not found: run the end-to-end tests with `cargo test --workspace`, which builds it",
        path.display()
    );
    path
}

/// Run `command` with `input` written to its stdin (then closed), collecting
/// stdout and stderr; kills it and panics if it has not exited within
/// `timeout`. The input is written from its own thread, so a child that
/// answers while it reads never blocks on a full pipe.
pub fn run_with_timeout(
    mut command: std::process::Command,
    input: Vec<u8>,
    timeout: std::time::Duration,
) -> std::process::Output {
    use std::io::{Read, Write};
    use std::process::Stdio;
    let mut child = command
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn the command");
    let mut stdin = child.stdin.take().expect("piped stdin");
    // The child may exit before reading everything (a refused artifact): a
    // broken pipe here is its business, not a test failure.
    let writer = std::thread::spawn(move || {
        let _ = stdin.write_all(&input);
    });
    let mut stdout = child.stdout.take().expect("piped stdout");
    let mut stderr = child.stderr.take().expect("piped stderr");
    let out_reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        stdout.read_to_end(&mut buf).expect("read stdout");
        buf
    });
    let err_reader = std::thread::spawn(move || {
        let mut buf = Vec::new();
        stderr.read_to_end(&mut buf).expect("read stderr");
        buf
    });
    let status = wait_or_kill(&mut child, timeout);
    writer.join().expect("stdin writer");
    std::process::Output {
        status,
        stdout: out_reader.join().expect("stdout reader"),
        stderr: err_reader.join().expect("stderr reader"),
    }
}

/// Wait for `child` to exit; kill it and panic after `timeout`.
pub fn wait_or_kill(child: &mut std::process::Child, timeout: std::time::Duration) -> std::process::ExitStatus {
    let deadline = std::time::Instant::now() + timeout;
    loop {
        if let Some(status) = child.try_wait().expect("poll the child") {
            return status;
        }
        if std::time::Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("process {} still running after {timeout:?}: killed", child.id());
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
}

/// `ddrmpc-train fit --site SITE --max-train 300 --seed 7 --work DIR/work -o DIR/fitted.ddrmpc`
/// (the quick real fit the end-to-end tests share); returns (artifact path, work dir).
/// Panics with fit's stderr when it fails.
pub fn fit_quick(site: &Path, dir: &Path) -> (PathBuf, PathBuf) {
    fit_with(site, dir, &["--max-train", "300", "--seed", "7"])
}

/// `ddrmpc-train fit --site SITE ARGS --work DIR/work -o DIR/fitted.ddrmpc`
/// (no ARGS: the defaults `run` fits with); returns (artifact path, work dir).
pub fn fit_with(site: &Path, dir: &Path, args: &[&str]) -> (PathBuf, PathBuf) {
    let work = dir.join("work");
    let out = dir.join("fitted.ddrmpc");
    let run = std::process::Command::new(binary("ddrmpc-train"))
        .arg("fit")
        .arg("--site")
        .arg(site)
        .args(args)
        .arg("--work")
        .arg(&work)
        .arg("-o")
        .arg(&out)
        .current_dir(workspace_root())
        .output()
        .expect("run ddrmpc-train fit");
    assert!(
        run.status.success(),
        "fit failed: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    (out, work)
}

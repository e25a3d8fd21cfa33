//! Helpers for the end-to-end tests: paths of the workspace and its binaries.

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

/// The workspace root (the parent of this package's directory).
pub fn workspace_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).parent().expect("workspace root").to_path_buf()
}

/// Path of a workspace binary (`ddrmpc-train` or `ddrmpc-online`), built once
/// per test process with the same cargo and profile as the tests.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
        let status = Command::new(cargo)
            .args(["build", "--quiet", "-p", "ddrmpc-train", "-p", "ddrmpc-online", "--bins"])
            .current_dir(workspace_root())
            .status()
            .expect("run cargo build for the binaries");
        assert!(status.success(), "cargo build of the binaries failed");
        // The test executable lives in <target>/<profile>/deps/.
        let exe = std::env::current_exe().expect("current exe");
        exe.parent().and_then(Path::parent).expect("target profile dir").to_path_buf()
    });
    let path = dir.join(name);
    assert!(path.is_file(), "binary {} not found", path.display());
    path
}

//! Helpers for the end-to-end tests: paths of the workspace and its binaries.

use std::path::{Path, PathBuf};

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

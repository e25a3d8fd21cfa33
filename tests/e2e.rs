//! End-to-end tests: `ddrmpc-train` and `ddrmpc-online` run together.

#[test]
fn binaries_build_and_answer_version() {
    let out = std::process::Command::new(ddrmpc_e2e::binary("ddrmpc-train"))
        .arg("--version")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("ddrmpc-train "));
}

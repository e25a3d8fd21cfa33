//! A short soak (the long one is `ddrmpc-soak`, docs/guides/reliability.md): a
//! fitted Chicago artifact, the first 400 hours of a real season replayed in
//! closed loop through the debug `ddrmpc-online` for 1500 lines (three passes),
//! 1 % malformed, every mode in turn.

use ddrmpc_e2e::soak::{run_soak, SoakOptions};
use ddrmpc_e2e::{binary, fit_quick, workspace_root};

#[test]
fn short_soak_answers_every_line_with_flat_memory() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (artifact, work) = fit_quick(&workspace_root().join("data/sites/chicago-ohare.toml"), dir.path());
    let opts = SoakOptions {
        online: binary("ddrmpc-online"),
        artifact,
        work,
        requests: 1500,
        malformed_every: 100,
        modes: ["ddrmpc", "rmpc:3", "cempc", "ddrmpc-lead", "rmpc:6"]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        rss_every: 50,
        // 400 hours replayed in a loop: the 1500 lines wrap around three
        // times, as the long soak does.
        season_hours: 400,
    };
    let r = run_soak(&opts).expect("the soak runs");
    eprintln!("{r}");
    assert_eq!(r.requests, 1500);
    assert_eq!(r.malformed, 15);
    assert_eq!(r.valid, 1485);
    assert_eq!(r.answered, r.requests, "one answer per line");
    assert!(r.passes >= 3, "{} passes", r.passes);
    assert_eq!(r.errors_for_valid, 0, "a valid line got an error: {:?}", r.first_error);
    assert_eq!(r.answers_for_malformed, 0, "a malformed line was served");
    assert!(r.exit_ok, "the controller did not exit 0 at EOF");
    assert_eq!(r.statuses.get("fallback"), None, "{:?}", r.statuses);
    // Flat memory once every controller is built: allocator noise only.
    assert!(r.rss_start_kib > 0 && r.rss_warm_kib > 0, "RSS not read from /proc");
    assert!(
        r.rss_end_kib <= r.rss_warm_kib + 2048,
        "RSS grew from {} KiB (warm) to {} KiB",
        r.rss_warm_kib,
        r.rss_end_kib
    );
}

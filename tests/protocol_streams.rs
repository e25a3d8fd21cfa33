//! End-to-end: the controller process at the edges of its stream and its
//! protocol — input ending mid-line, a closed output, bad arguments (the exit
//! codes of `online/src/main.rs`), the documented value ranges and time forms
//! at their ends, air-only requests after a gap, and the line limit.

use std::io::{BufRead, BufReader, Write};
use std::process::Stdio;
use std::time::Duration;

use ddrmpc_e2e::harness::*;
use ddrmpc_e2e::{run_with_timeout, wait_or_kill};
use ddrmpc_online::time::format_utc;
use serde_json::{json, Value};

// ---------------------------------------------------------------------------
// Stream faults.

/// End of input in the middle of a line: that last, unterminated line is
/// served like any other (answered if it is a whole request, else one error
/// line), and the process exits 0.
#[test]
fn input_ending_mid_line_is_served_and_exits_zero() {
    let f = fitted();
    let lines = day_lines(&f, false);
    let cut = &lines[1][..lines[1].len() / 3];
    let out = serve(&f.path, &[], format!("{}\n{cut}", lines[0]).into_bytes());
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), 2, "{}", text(&out));
    assert_eq!(got[0]["id"], 0);
    assert!(
        got[1]["error"].as_str().is_some_and(|m| m.contains("malformed JSON")),
        "{}",
        got[1]
    );

    let out = serve(&f.path, &[], format!("{}\n{}", lines[0], lines[1]).into_bytes());
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), 2, "{}", text(&out));
    assert_eq!((got[0]["id"].clone(), got[1]["id"].clone()), (json!(0), json!(1)));
    assert!(got[1].get("error").is_none(), "{}", got[1]);

    // No input at all.
    let out = serve(&f.path, &[], Vec::new());
    assert!(out.status.success() && out.stdout.is_empty(), "{}", text(&out));
}

/// The reader of stdout goes away (after `keep` answers): the controller
/// must notice the broken pipe, stop within seconds and exit 0 (main.rs),
/// without a panic.
fn closed_output(f: &Fitted, line: &str, keep: usize) {
    let mut child = online(&["--artifact", f.path.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn ddrmpc-online");
    let mut stdin = child.stdin.take().unwrap();
    let line = format!("{line}\n");
    // Far more requests than the pipe buffers hold; the writes fail once the
    // controller has gone, which ends this thread.
    let writer = std::thread::spawn(move || {
        for _ in 0..2000 {
            if stdin.write_all(line.as_bytes()).is_err() {
                return;
            }
        }
    });
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    for _ in 0..keep {
        let mut answer = String::new();
        stdout.read_line(&mut answer).unwrap();
        let answer: Value = serde_json::from_str(&answer).unwrap();
        assert!(answer.get("heating_w").is_some(), "{answer}");
    }
    drop(stdout);
    let mut stderr = child.stderr.take().unwrap();
    let status = wait_or_kill(&mut child, Duration::from_secs(10));
    writer.join().unwrap();
    let mut log = String::new();
    std::io::Read::read_to_string(&mut stderr, &mut log).unwrap();
    assert_eq!(status.code(), Some(0), "after {keep} answers: {log}");
    assert!(!log.contains("panicked"), "{log}");
    assert!(log.contains("output closed"), "{log}");
}

#[test]
fn closed_output_ends_the_process_cleanly() {
    let f = fitted();
    let lines = day_lines(&f, false);
    closed_output(&f, &lines[6], 0);
    closed_output(&f, &lines[6], 3);
}

// ---------------------------------------------------------------------------
// Arguments.

#[test]
fn bad_arguments_exit_2_with_the_usage() {
    // Arguments are checked before the artifact is opened (else exit 10).
    let artifact = "no-such-artifact.ddrmpc";
    let cases: [&[&str]; 6] = [
        &["--bogus"],
        &[],
        &["--explain"],
        &["--artifact"],
        &["--artifact", "--explain"],
        &["--artifact", artifact, "extra"],
    ];
    for args in cases {
        let out = run_with_timeout(online(args), Vec::new(), TIMEOUT);
        let ctx = format!("{args:?}: {}", text(&out));
        assert_eq!(out.status.code(), Some(2), "{ctx}");
        assert!(out.stdout.is_empty(), "{ctx}");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains("usage: ddrmpc-online --artifact FILE"), "{ctx}");
        assert!(stderr.contains("error:"), "{ctx}");
    }
    let out = run_with_timeout(online(&["--bogus"]), Vec::new(), TIMEOUT);
    assert!(String::from_utf8_lossy(&out.stderr).contains("\"--bogus\""));
    let out = run_with_timeout(online(&[]), Vec::new(), TIMEOUT);
    assert!(String::from_utf8_lossy(&out.stderr).contains("missing --artifact"));
    // The `--artifact=FILE` form serves like `--artifact FILE`.
    let f = fitted();
    let line = format!("{}\n", day_lines(&f, false)[6]);
    let joined_form = format!("--artifact={}", f.path.display());
    let out = run_with_timeout(online(&[&joined_form]), line.clone().into_bytes(), TIMEOUT);
    let spaced = serve(&f.path, &[], line.into_bytes());
    assert!(out.status.success(), "{}", text(&out));
    let (a, b) = (answers(&out), answers(&spaced));
    assert_eq!(a.len(), 1);
    assert_eq!(a[0]["heating_w"], b[0]["heating_w"]);
    // Asked for, the usage goes to stdout with exit 0.
    let out = run_with_timeout(online(&["--help"]), Vec::new(), TIMEOUT);
    assert!(out.status.success(), "{}", text(&out));
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("usage: ddrmpc-online"));
}

/// The documented ranges (protocol.rs) are closed intervals: their ends are
/// served, a step beyond is refused naming the field; `+00:00` is read as
/// `Z` (time.rs), other offsets and fractional seconds are refused.
#[test]
fn value_ranges_and_time_forms_at_their_edges() {
    let f = fitted();
    let h = f.artifact.horizon;
    let t = format_utc(day_start_utc() + 12 * 3600);
    let base = json!({"time_utc": t, "state_c": vec![20.0; 4], "forecast": {"temp_c": vec![-5.0; h], "ghi_w_m2": vec![100.0; h]}});
    let with = |path: &[&str], x: Value| -> Value {
        let mut r = base.clone();
        let mut at = &mut r;
        for p in &path[..path.len() - 1] {
            at = &mut at[*p];
        }
        at[path[path.len() - 1]] = x;
        r
    };
    let edge = |lo: f64, hi: f64| -> Vec<f64> { (0..h).map(|k| if k % 2 == 0 { lo } else { hi }).collect() };
    let served = [
        with(&["state_c"], json!([-60.0, 70.0, -60.0, 70.0])),
        with(&["forecast", "temp_c"], json!(edge(-60.0, 70.0))),
        with(&["forecast", "ghi_w_m2"], json!(edge(0.0, 1500.0))),
        with(
            &["forecast"],
            json!({"temp_c": vec![-5.0; h], "cloud_okta": edge(0.0, 8.0)}),
        ),
        with(&["time_utc"], json!(t.replace('Z', "+00:00"))),
        {
            let mut r = base.clone();
            r["mode"] = json!("rmpc");
            r["omega"] = json!(100.0);
            r
        },
    ];
    let refused: [(Value, &str); 8] = [
        (
            with(&["state_c"], json!([-60.01, 20.0, 20.0, 20.0])),
            "state_c[0] = -60.01 is outside",
        ),
        (
            with(&["state_c"], json!([20.0, 20.0, 70.01, 20.0])),
            "state_c[2] (roof) = 70.01 °C is outside",
        ),
        (
            with(&["forecast", "ghi_w_m2"], json!(edge(-0.01, 1500.0))),
            "forecast.ghi_w_m2[0] = -0.01",
        ),
        (
            with(&["forecast", "ghi_w_m2"], json!(edge(0.0, 1500.5))),
            "forecast.ghi_w_m2[1] = 1500.5",
        ),
        (
            with(
                &["forecast"],
                json!({"temp_c": vec![-5.0; h], "cloud_okta": edge(0.0, 8.01)}),
            ),
            "forecast.cloud_okta[1] = 8.01",
        ),
        (with(&["time_utc"], json!(t.replace('Z', "+01:00"))), "time_utc"),
        (with(&["time_utc"], json!(t.replace(":00Z", ":00.5Z"))), "time_utc"),
        (
            {
                let mut r = base.clone();
                r["mode"] = json!("rmpc");
                r["omega"] = json!(-0.5);
                r
            },
            "omega = -0.5 is outside",
        ),
    ];
    let mut input = Vec::new();
    for r in served.iter().chain(refused.iter().map(|(r, _)| r)) {
        input.extend_from_slice(format!("{r}\n").as_bytes());
    }
    let out = serve(&f.path, &[], input);
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), served.len() + refused.len(), "{}", text(&out));
    for (a, r) in got.iter().zip(&served) {
        assert!(a.get("error").is_none(), "{r} was refused: {a}");
        assert!((0.0..=f.artifact.u_max_w).contains(&num(a, "heating_w")), "{a}");
    }
    for (a, (r, says)) in got[served.len()..].iter().zip(&refused) {
        let msg = a["error"].as_str().unwrap_or_else(|| panic!("{r} was served: {a}"));
        assert!(msg.contains(says), "error {msg:?} does not say {says:?}");
    }
}

/// Air-only requests (ARCHITECTURE §7): consecutive hours advance the predictor,
/// the same hour again reuses its prediction (the same answer for the same
/// line), a skipped hour re-initialises it with a note on stderr.
#[test]
fn air_only_requests_after_a_gap_reinitialise() {
    let f = fitted();
    let lines = day_lines(&f, false);
    // Day hours 0, 1, 1 again, then 3 (hour 2 skipped): all air_c + cloud_okta.
    let input = joined(&[lines[0].clone(), lines[1].clone(), lines[1].clone(), lines[3].clone()]);
    let out = serve(&f.path, &["--explain"], input);
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    let kinds: Vec<&str> = got.iter().map(|a| a["estimator"].as_str().unwrap_or("?")).collect();
    assert_eq!(
        kinds,
        ["initialised", "predicted", "repeated", "initialised"],
        "{}",
        text(&out)
    );
    assert!(
        (num(&got[1], "heating_w") - num(&got[2], "heating_w")).abs() <= SAME_HEATING_TOL_W,
        "the repeated hour: {} vs {}",
        got[1],
        got[2]
    );
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!(
            "{}: no estimate for the previous hour",
            format_utc(day_start_utc() + 3 * 3600)
        )),
        "{stderr}"
    );
    // The re-initialised hour is answered as on a fresh controller, up to
    // the solver's tolerance: the LP is warm-started from the previous
    // steps (17 iterations here against 68 cold, 3e-4 W apart).
    let alone = serve(&f.path, &["--explain"], joined(&[lines[3].clone()]));
    let alone = answers(&alone);
    assert_eq!(alone[0]["state_c"], got[3]["state_c"]);
    assert_eq!(
        got[3]["state_c"],
        json!(vec![num(&serde_json::from_str(&lines[3]).unwrap(), "air_c"); 4])
    );
    let (fresh_w, after_gap_w) = (num(&alone[0], "heating_w"), num(&got[3], "heating_w"));
    assert!(
        (fresh_w - after_gap_w).abs() <= 1e-6 * f.artifact.u_max_w,
        "fresh {fresh_w} W, after the gap {after_gap_w} W"
    );
}

/// The line limit counts the bytes of the line without its terminator
/// (protocol.rs `read_line_limited`: "without `\n` or `\r\n`", `TooLong`
/// "terminator excluded"): a request of exactly 64 KiB must be served whether
/// it ends in LF or CRLF.
#[test]
fn line_limit_excludes_the_crlf_terminator() {
    let f = fitted();
    let line = day_lines(&f, false)[6].clone();
    let limit = ddrmpc_online::protocol::MAX_LINE_BYTES;
    let mut padded = line[..line.len() - 1].to_string();
    padded.push_str(&" ".repeat(limit - padded.len() - 1));
    padded.push('}');
    assert_eq!(padded.len(), limit);
    let out = serve(&f.path, &[], format!("{padded}\n{padded}\r\n").into_bytes());
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), 2);
    assert!(got[0].get("error").is_none(), "LF: {}", got[0]);
    assert!(got[1].get("error").is_none(), "CRLF: {}", got[1]);
}

//! The JSON Lines protocol's refusals through `serve`: bad requests answered
//! with errors naming the field, time going backwards, long, blank, CRLF and
//! non-UTF-8 lines, a closed output, and modes the artifact lacks.

use std::io::Cursor;

use ddrmpc_online::protocol::{serve, ServeEnd, ServeOptions, Server};
use serde_json::{json, Value};

mod protocol_common;
use ddrmpc_online::encoding::validate;
use protocol_common::*;

/// Each bad request gets an error naming the field, and the server goes on
/// answering the valid request that follows it.
#[test]
fn bad_requests_are_answered_with_errors_naming_the_field() {
    let good = request(t0() + 7 * 24 * 3600, "cempc");
    let with = |f: &dyn Fn(&mut Value)| {
        let mut r = request(t0(), "cempc");
        f(&mut r);
        r.to_string()
    };
    let cases: Vec<(String, &str)> = vec![
        ("{\"time_utc\": ".into(), "malformed JSON"),
        ("[1, 2]".into(), "JSON object"),
        ("{\"time_utc\": \"2018-01-05T10:00:00Z\", NaN}".into(), "malformed JSON"),
        (with(&|r| r["colour"] = json!("red")), "unknown field \"colour\""),
        (with(&|r| r["forecast"]["wind"] = json!(vec![0; H])), "forecast.wind"),
        (
            with(&|r| r["state_c"] = json!([15.0, 14.0, 5.0])),
            "state_c has 3 values, expected 4",
        ),
        (
            with(&|r| r["forecast"]["temp_c"] = json!(vec![1.0; 5])),
            "forecast.temp_c has 5 values, expected 6",
        ),
        (
            with(&|r| r["forecast"]["temp_c"][2] = json!(null)),
            "forecast.temp_c[2] is null",
        ),
        (
            with(&|r| r["forecast"]["cloud_okta"][1] = json!("NaN")),
            "forecast.cloud_okta[1] is \"NaN\"",
        ),
        (with(&|r| r["state_c"][3] = json!("inf")), "state_c[3]"),
        (
            with(&|r| r["state_c"][0] = json!(71.0)),
            "state_c[0] (air) = 71 °C is outside [-60, 70] °C",
        ),
        (with(&|r| r["forecast"]["temp_c"][0] = json!(-61)), "forecast.temp_c[0]"),
        (
            with(&|r| r["forecast"]["cloud_okta"][4] = json!(9)),
            "forecast.cloud_okta[4] = 9 is outside [0, 8]",
        ),
        (
            with(&|r| r["forecast"] = json!({"temp_c": vec![0.0; H], "ghi_w_m2": [0, 0, 0, 0, 0, 1600]})),
            "forecast.ghi_w_m2[5]",
        ),
        (with(&|r| r["forecast"]["ghi_w_m2"] = json!(vec![0.0; H])), "not both"),
        (
            with(&|r| r["forecast"] = json!({"temp_c": vec![0.0; H]})),
            "forecast.cloud_okta or forecast.ghi_w_m2",
        ),
        (
            with(&|r| r["time_utc"] = json!("2018-01-05T10:30:00Z")),
            "not on the hour",
        ),
        (with(&|r| r["time_utc"] = json!("2018-01-05 10:00")), "time_utc"),
        (
            with(&|r| r["time_utc"] = json!(1515146400)),
            "time_utc must be a string",
        ),
        (with(&|r| r["air_c"] = json!(15.0)), "either state_c or air_c"),
        (
            with(&|r| {
                r.as_object_mut().unwrap().remove("state_c");
            }),
            "missing field state_c",
        ),
        (with(&|r| r["mode"] = json!("pid")), "mode \"pid\""),
        (
            with(&|r| r["omega"] = json!(6)),
            "omega is only used with mode \"rmpc\"",
        ),
        (
            with(&|r| {
                r["mode"] = json!("rmpc");
                r["omega"] = json!(101);
            }),
            "omega = 101 is outside [0, 100]",
        ),
        (with(&|r| r["mode"] = json!("rmpc")), "needs omega"),
        (with(&|r| r["forecast"] = json!([1, 2])), "forecast must be an object"),
    ];
    let mut lines = Vec::new();
    for (line, _) in &cases {
        lines.push(line.clone());
        lines.push(good.to_string());
    }
    let answers = run(
        &mut Server::new(validate(artifact()).unwrap(), ServeOptions::default()),
        &lines,
    );
    assert_eq!(answers.len(), 2 * cases.len());
    for (i, (line, needle)) in cases.iter().enumerate() {
        let err = answers[2 * i]["error"]
            .as_str()
            .unwrap_or_else(|| panic!("no error for {line}: {}", answers[2 * i]));
        assert!(
            err.contains(needle),
            "error for {line}\n  was {err:?}\n  should contain {needle:?}"
        );
        assert!(
            answers[2 * i + 1].get("heating_w").is_some(),
            "after {line}: {}",
            answers[2 * i + 1]
        );
    }
}

#[test]
fn time_must_not_go_backwards_and_errors_echo_the_id() {
    let mut r1 = request(t0() + 3600, "cempc");
    r1["id"] = json!(1);
    let mut r0 = request(t0(), "cempc");
    r0["id"] = json!("back");
    let answers = run(
        &mut Server::new(validate(artifact()).unwrap(), ServeOptions::default()),
        &[r1.to_string(), r0.to_string(), r1.to_string()],
    );
    assert_eq!(answers[0]["id"], 1);
    assert!(
        answers[1]["error"].as_str().unwrap().contains("goes backwards"),
        "{}",
        answers[1]
    );
    assert_eq!(answers[1]["id"], "back");
    // The same hour again is fine (e.g. another mode for the same state).
    assert!(answers[2].get("heating_w").is_some(), "{}", answers[2]);
}

#[test]
fn long_lines_blank_lines_crlf_and_bad_utf8() {
    let mut input = Vec::new();
    input.extend_from_slice(b"{\"x\": \"");
    input.extend(std::iter::repeat_n(b'a', 200_000));
    input.extend_from_slice(b"\"}\n\n   \n");
    input.extend_from_slice(request(t0(), "cempc").to_string().as_bytes());
    input.extend_from_slice(b"\r\n\xff\xfe\n");
    input.extend_from_slice(request(t0(), "cempc").to_string().as_bytes());
    // The last line has no newline.
    let mut out = Vec::new();
    let mut server = Server::new(validate(artifact()).unwrap(), ServeOptions::default());
    let (end, stats) = serve(&mut server, Cursor::new(input), &mut out).unwrap();
    assert_eq!(end, ServeEnd::Eof);
    let answers: Vec<Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(answers.len(), 4, "{answers:?}");
    let e0 = answers[0]["error"].as_str().unwrap();
    assert!(e0.contains("200009 bytes") && e0.contains("limit of 65536"), "{e0}");
    assert!(answers[1].get("heating_w").is_some());
    assert!(answers[2]["error"].as_str().unwrap().contains("UTF-8"));
    assert!(answers[3].get("heating_w").is_some());
    assert_eq!((stats.answered, stats.errors), (2, 2));
    // Every line, the stream errors included, says which artifact decided.
    let id = expected_id(&artifact());
    for a in &answers {
        assert_eq!(a["artifact"], id, "{a}");
    }
}

#[test]
fn a_closed_output_ends_serving_cleanly() {
    let input = format!("{}\n{}\n", request(t0(), "cempc"), request(t0(), "cempc"));
    let mut server = Server::new(validate(artifact()).unwrap(), ServeOptions::default());
    let (end, stats) = serve(&mut server, Cursor::new(input.into_bytes()), ClosedPipe).unwrap();
    assert_eq!(end, ServeEnd::OutputClosed);
    assert_eq!(stats.answered, 1);
}

#[test]
fn clear_sky_mode_without_the_set_is_an_error_naming_it() {
    let mut a = artifact();
    a.sets.solar_clear_sky = None;
    a.sets.solar_regimes = None;
    let mut server = Server::new(validate(a).unwrap(), ServeOptions::default());
    let lines = [
        request(t0(), "ddrmpc-lead-cs").to_string(),
        request(t0() + 3600, "ddrmpc-lead").to_string(),
    ];
    let answers = run(&mut server, &lines);
    assert_eq!(answers.len(), 2);
    let err = answers[0]["error"].as_str().expect("an error for the missing set");
    assert!(err.contains("sets.solar_clear_sky"), "{err}");
    assert!(
        answers[1].get("error").is_none(),
        "the next request is served: {}",
        answers[1]
    );
}

#[test]
fn regime_mode_without_the_regimes_is_an_error_naming_them() {
    let mut a = artifact();
    a.sets.solar_regimes = None;
    let mut server = Server::new(validate(a).unwrap(), ServeOptions::default());
    let lines = [
        request(t0(), "ddrmpc-regime").to_string(),
        request(t0() + 3600, "ddrmpc-lead-cs").to_string(),
    ];
    let answers = run(&mut server, &lines);
    assert_eq!(answers.len(), 2);
    let err = answers[0]["error"].as_str().expect("an error for the missing regimes");
    assert!(err.contains("sets.solar_regimes"), "{err}");
    assert!(
        answers[1].get("error").is_none(),
        "the next request is served: {}",
        answers[1]
    );
}

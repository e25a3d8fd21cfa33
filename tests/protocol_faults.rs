//! End-to-end: what the controller process does with bad lines — malformed
//! lines between valid ones get one error each and the valid ones their
//! clean answers; out-of-range numbers are refused naming the field. Stream
//! faults, arguments and value edges are in `protocol_streams.rs`.

use ddrmpc_e2e::harness::*;
use ddrmpc_online::time::format_utc;
use serde_json::{json, Value};

// ---------------------------------------------------------------------------
// Malformed lines between the valid ones.

/// What a line sent to the controller must get.
enum Expect {
    /// Day hour `i`'s answer, as in the clean run.
    Answer(usize),
    /// One error line containing this text, echoing this id.
    Error(&'static str, Option<Value>),
    /// No line at all (blank lines).
    Nothing,
}

/// Replace the solar forecast of `req` by `key: values`.
fn with_solar(mut req: Value, key: &str, values: Value) -> Value {
    let fc = req["forecast"].as_object_mut().unwrap();
    fc.remove("cloud_okta");
    fc.remove("ghi_w_m2");
    fc.insert(key.into(), values);
    req
}

/// Replace the state of `req` by `key: value`.
fn with_state(mut req: Value, key: &str, value: Value) -> Value {
    let o = req.as_object_mut().unwrap();
    o.remove("state_c");
    o.remove("air_c");
    o.insert(key.into(), value);
    req
}

/// `req` serialised with the JSON text `raw` in place of the string "@@".
fn with_raw(req: Value, raw: &str) -> Vec<u8> {
    req.to_string().replacen("\"@@\"", raw, 1).into_bytes()
}

/// The bad lines, each made from a valid request `v` (its hour `t_utc`) and
/// tagged with `id` where it still parses as a request, with the text its
/// error must contain (the field, or what is wrong with the line).
fn bad_lines(v: &Value, t_utc: i64, h: usize) -> Vec<(Vec<u8>, &'static str, bool)> {
    assert!(h >= 4, "the cases below change leads up to 3");
    let id = |mut r: Value, j: usize| -> Value {
        r["id"] = json!(format!("bad-{j}"));
        r
    };
    let mut vs: Vec<(Value, &'static str)> = Vec::new();
    let mut raws: Vec<(Vec<u8>, &'static str)> = Vec::new();
    let line = v.to_string();
    raws.push((b"this is not json".to_vec(), "malformed JSON"));
    raws.push((line.as_bytes()[..line.len() / 2].to_vec(), "malformed JSON"));
    raws.push((b"{\"time_utc\": ".to_vec(), "malformed JSON"));
    raws.push((
        with_raw(with_state(v.clone(), "air_c", json!("@@")), "NaN"),
        "malformed JSON",
    ));
    // Out of f64 range: refused naming the field.
    let mut r = v.clone();
    r["forecast"]["temp_c"][1] = json!("@@");
    if let Some(o) = r.as_object_mut() {
        o.remove("id");
    }
    raws.push((with_raw(r, "-1e999"), "forecast.temp_c[1]"));
    raws.push((b"[1, 2, 3]".to_vec(), "must be a JSON object"));
    raws.push((b"{\"time_utc\": \"\xff\xfe\"}".to_vec(), "not UTF-8"));
    // A valid request padded past the 64 KiB line limit.
    let mut long = line.clone().into_bytes();
    long.pop();
    long.extend(std::iter::repeat_n(b' ', 70_000));
    long.push(b'}');
    raws.push((long, "above the limit of 65536 bytes"));

    let no = |key: &str| {
        let mut r = v.clone();
        r.as_object_mut().unwrap().remove(key);
        r
    };
    vs.push((no("time_utc"), "missing field time_utc"));
    vs.push((no("forecast"), "missing field forecast"));
    let mut r = v.clone();
    r.as_object_mut().unwrap().remove("state_c");
    r.as_object_mut().unwrap().remove("air_c");
    vs.push((r, "missing field state_c"));
    let mut r = v.clone();
    r["forecast"].as_object_mut().unwrap().remove("temp_c");
    vs.push((r, "missing field forecast.temp_c"));
    let mut r = v.clone();
    r["forecast"].as_object_mut().unwrap().remove("cloud_okta");
    r["forecast"].as_object_mut().unwrap().remove("ghi_w_m2");
    vs.push((r, "forecast.cloud_okta or forecast.ghi_w_m2"));
    let temps = f64s(&v["forecast"], "temp_c");
    let mut r = v.clone();
    r["forecast"]["temp_c"] = json!(temps[..h - 1]);
    vs.push((r, "forecast.temp_c has"));
    let mut r = v.clone();
    let mut longer = temps.clone();
    longer.push(-5.0);
    r["forecast"]["temp_c"] = json!(longer);
    vs.push((r, "forecast.temp_c has"));
    vs.push((
        with_state(v.clone(), "state_c", json!([20.0, 20.0, 20.0])),
        "state_c has 3 values",
    ));
    vs.push((
        with_state(v.clone(), "state_c", json!(vec![20.0; 5])),
        "state_c has 5 values",
    ));
    vs.push((
        with_solar(v.clone(), "cloud_okta", json!(vec![4.0; h + 2])),
        "forecast.cloud_okta has",
    ));
    vs.push((
        with_solar(v.clone(), "ghi_w_m2", json!(vec![0.0; h - 1])),
        "forecast.ghi_w_m2 has",
    ));
    let mut r = v.clone();
    r["forecast"]["temp_c"][2] = json!("NaN");
    vs.push((r, "forecast.temp_c[2]"));
    vs.push((
        with_state(v.clone(), "air_c", json!("Infinity")),
        "air_c is \"Infinity\"",
    ));
    vs.push((
        with_state(v.clone(), "state_c", json!([20.0, "-inf", 20.0, 20.0])),
        "state_c[1]",
    ));
    vs.push((with_state(v.clone(), "air_c", json!(-300.0)), "air_c = -300"));
    vs.push((
        with_state(v.clone(), "state_c", json!([20.0, 20.0, 20.0, -300.0])),
        "state_c[3] = -300",
    ));
    let mut r = v.clone();
    r["forecast"]["temp_c"][3] = json!(100.0);
    vs.push((r, "forecast.temp_c[3] = 100"));
    let mut okta = vec![4.0; h];
    okta[1] = 20.0;
    vs.push((
        with_solar(v.clone(), "cloud_okta", json!(okta)),
        "forecast.cloud_okta[1] = 20",
    ));
    let mut ghi = vec![0.0; h];
    ghi[0] = -5.0;
    vs.push((
        with_solar(v.clone(), "ghi_w_m2", json!(ghi)),
        "forecast.ghi_w_m2[0] = -5",
    ));
    let mut ghi = vec![0.0; h];
    ghi[3] = 2000.0;
    vs.push((
        with_solar(v.clone(), "ghi_w_m2", json!(ghi)),
        "forecast.ghi_w_m2[3] = 2000",
    ));
    let mut r = v.clone();
    r["time_utc"] = json!(format_utc(t_utc - 3600));
    vs.push((r, "goes backwards"));
    let mut r = v.clone();
    r["time_utc"] = json!(format_utc(t_utc - 86_400));
    vs.push((r, "goes backwards"));
    let mut r = v.clone();
    r["time_utc"] = json!(format_utc(t_utc + 1800));
    vs.push((r, "is not on the hour"));
    let mut r = v.clone();
    r["time_utc"] = json!("yesterday");
    vs.push((r, "time_utc"));
    let mut r = v.clone();
    r["time_utc"] = json!(1_483_596_000);
    vs.push((r, "time_utc must be a string"));
    let mut r = v.clone();
    r["heat"] = json!(1);
    vs.push((r, "unknown field \"heat\""));
    let mut r = v.clone();
    r["forecast"]["wind_m_s"] = json!([1.0]);
    vs.push((r, "forecast.wind_m_s"));
    let mut r = with_state(v.clone(), "state_c", json!(vec![20.0; 4]));
    r["air_c"] = json!(20.0);
    vs.push((r, "either state_c or air_c"));
    let mut r = with_solar(v.clone(), "cloud_okta", json!(vec![4.0; h]));
    r["forecast"]["ghi_w_m2"] = json!(vec![0.0; h]);
    vs.push((r, "either forecast.cloud_okta or forecast.ghi_w_m2"));
    let mut r = v.clone();
    r["mode"] = json!("mpc");
    vs.push((r, "mode \"mpc\""));
    let mut r = v.clone();
    r["mode"] = json!(5);
    vs.push((r, "mode must be a string"));
    let mut r = v.clone();
    r["mode"] = json!("rmpc");
    vs.push((r, "needs omega"));
    let mut r = v.clone();
    r["mode"] = json!("ddrmpc");
    r["omega"] = json!(6);
    vs.push((r, "omega is only used"));
    let mut r = v.clone();
    r["mode"] = json!("rmpc");
    r["omega"] = json!(1000);
    vs.push((r, "omega = 1000"));
    vs.push((with_state(v.clone(), "air_c", Value::Null), "air_c is null"));
    vs.push((
        with_state(v.clone(), "state_c", json!(20.0)),
        "state_c must be an array",
    ));
    let mut r = v.clone();
    r["forecast"]["temp_c"][0] = json!(true);
    vs.push((r, "forecast.temp_c[0] must be a number"));
    let mut r = v.clone();
    r["forecast"] = json!([1, 2]);
    vs.push((r, "forecast must be an object"));

    let mut out: Vec<(Vec<u8>, &'static str, bool)> = raws.into_iter().map(|(l, e)| (l, e, false)).collect();
    out.extend(
        vs.into_iter()
            .enumerate()
            .map(|(j, (r, e))| (id(r, j).to_string().into_bytes(), e, true)),
    );
    out
}

/// The recorded day with every kind of bad line spread between its hours
/// (and blank lines, CRLF endings): each bad line gets exactly one error
/// line, and every hour the answer of the clean day.
#[test]
fn malformed_lines_between_valid_ones_get_one_error_each() {
    let f = fitted();
    let h = f.artifact.horizon;
    let lines = day_lines(&f, false);
    let clean = serve(&f.path, &[], joined(&lines));
    assert!(clean.status.success(), "{}", text(&clean));
    let clean = answers(&clean);
    assert_eq!(clean.len(), DAY_HOURS);

    let t0 = day_start_utc();
    let values: Vec<Value> = lines.iter().map(|l| serde_json::from_str(l).unwrap()).collect();
    // Each bad case after the hour it was made from, round robin.
    let mut bad: Vec<Vec<(Vec<u8>, &'static str, bool)>> = vec![Vec::new(); DAY_HOURS];
    let n_cases = bad_lines(&values[0], t0, h).len();
    for j in 0..n_cases {
        let i = j % DAY_HOURS;
        let case = bad_lines(&values[i], t0 + 3600 * i as i64, h).swap_remove(j);
        bad[i].push(case);
    }
    let mut input: Vec<u8> = Vec::new();
    let mut expect: Vec<Expect> = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        input.extend_from_slice(line.as_bytes());
        input.extend_from_slice(if i % 5 == 0 { b"\r\n" } else { b"\n" });
        expect.push(Expect::Answer(i));
        if i % 7 == 3 {
            input.extend_from_slice(b"\n   \t \n\r\n");
            expect.push(Expect::Nothing);
        }
        for (bytes, contains, has_id) in &bad[i] {
            input.extend_from_slice(bytes);
            input.push(b'\n');
            let id = has_id.then(|| serde_json::from_slice::<Value>(bytes).unwrap()["id"].clone());
            expect.push(Expect::Error(contains, id));
        }
    }
    let out = serve(&f.path, &[], input);
    assert!(out.status.success(), "exit at EOF\n{}", text(&out));
    let got = answers(&out);
    let wanted: Vec<&Expect> = expect.iter().filter(|e| !matches!(e, Expect::Nothing)).collect();
    assert_eq!(
        got.len(),
        wanted.len(),
        "one line per non-blank input line ({} bad ones)\n{}",
        n_cases,
        text(&out)
    );
    let mut errors = 0;
    for (a, e) in got.iter().zip(&wanted) {
        match e {
            Expect::Answer(i) => {
                let c = &clean[*i];
                assert!(a.get("error").is_none(), "hour {i}: {a}");
                assert_eq!(a["id"], json!(i));
                let (got_w, clean_w) = (num(a, "heating_w"), num(c, "heating_w"));
                assert!(
                    (got_w - clean_w).abs() <= SAME_HEATING_TOL_W,
                    "hour {i}: {got_w} W between bad lines, {clean_w} W in the clean day"
                );
                assert_eq!(a["status"], c["status"], "hour {i}");
                assert_eq!(a.get("estimator"), c.get("estimator"), "hour {i}");
                for (x, y) in f64s(a, "predicted_air_c").iter().zip(f64s(c, "predicted_air_c")) {
                    assert!((x - y).abs() <= 1e-6, "hour {i}");
                }
            }
            Expect::Error(contains, id) => {
                errors += 1;
                let msg = a["error"]
                    .as_str()
                    .unwrap_or_else(|| panic!("expected an error line, got {a}"));
                assert!(msg.contains(contains), "error {msg:?} does not say {contains:?}");
                // The error, the artifact that answered, and the request's id if it had one.
                let keys = a.as_object().unwrap().len();
                assert!(a["artifact"]["sha256"].is_string(), "{a}");
                match id {
                    Some(id) => {
                        assert_eq!(&a["id"], id, "{msg}");
                        assert_eq!(keys, 3, "{a}");
                    }
                    None => assert_eq!(keys, 2, "{a}"),
                }
            }
            Expect::Nothing => unreachable!(),
        }
    }
    assert_eq!(errors, n_cases);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&format!("{DAY_HOURS} answers, {n_cases} errors")),
        "{stderr}"
    );
}

/// A number JSON can write but f64 cannot hold (1e999, how a client's
/// infinity often comes out) should be refused like "Infinity" is: naming the
/// field.
#[test]
fn out_of_range_number_is_refused_naming_the_field() {
    let f = fitted();
    let lines = day_lines(&f, false);
    let v: Value = serde_json::from_str(&lines[6]).unwrap(); // a state_c hour
    let line = with_raw(with_state(v, "state_c", json!(["@@", 20.0, 20.0, 20.0])), "1e999");
    let out = serve(&f.path, &[], [line, b"\n".to_vec()].concat());
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), 1, "{}", text(&out));
    let msg = got[0]["error"].as_str().expect("an error line");
    assert!(msg.contains("state_c[0]"), "error {msg:?} does not name state_c[0]");
}

//! The controller applies the artifact's post-processing of the provider's
//! forecast before each step (`measured_ghi_w_m2`, `measured_temp_c`), says
//! which forecast it planned with, and plans exactly as a controller without
//! post-processing given the post-processed forecast.

use std::io::Cursor;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::validate;
use ddrmpc_online::mos::Measured;
use ddrmpc_online::protocol::{serve, ServeOptions, Server};
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

const H: usize = 6;
const CLOUD: [f64; H] = [6.0, 5.0, 4.0, 3.0, 3.0, 2.0];
const TEMP: [f64; H] = [-5.0, -4.5, -4.0, -3.0, -2.0, -1.0];

/// 11:00 local standard time in New York: the sun is up, and was in the hour before.
fn t0() -> i64 {
    parse_utc("2018-03-05T16:00:00Z").unwrap()
}

fn answers(artifact: Artifact, lines: &[Value]) -> Vec<Value> {
    let mut server = Server::new(
        validate(artifact).unwrap(),
        ServeOptions {
            explain: true,
            ..ServeOptions::default()
        },
    );
    let input: String = lines.iter().map(|l| l.to_string() + "\n").collect();
    let mut out = Vec::new();
    serve(&mut server, Cursor::new(input.into_bytes()), &mut out).unwrap();
    String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

fn request(forecast: Value, measured: &[(&str, f64)], mode: &str) -> Value {
    let mut r = json!({
        "time_utc": format_utc(t0()),
        "state_c": [24.0, 22.0, 10.0, 9.0],
        "forecast": forecast,
        "mode": mode,
    });
    for (k, v) in measured {
        r[*k] = json!(v);
    }
    r
}

fn provider_ghi(a: &Artifact) -> Vec<f64> {
    (0..H)
        .map(|k| {
            ghi_from_cloud_w_m2(
                t0() + 3600 * k as i64,
                CLOUD[k],
                a.site.latitude_deg,
                a.site.longitude_deg,
            )
        })
        .collect()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

#[test]
fn measured_requests_plan_with_the_post_processed_forecast() {
    let with_pp = example_artifact(H);
    let pp = with_pp
        .post_processing
        .clone()
        .expect("the example carries a post-processing");
    let mut without_pp = with_pp.clone();
    without_pp.post_processing = None;
    let (g, t) = (420.0, -6.0);

    let mut temp = TEMP.to_vec();
    let mut ghi = provider_ghi(&with_pp);
    let site = (with_pp.site.latitude_deg, with_pp.site.longitude_deg);
    pp.apply(
        t0(),
        site,
        Measured {
            temp_c: Some(t),
            ghi_w_m2: Some(g),
        },
        &mut temp,
        &mut ghi,
    );
    assert_ne!(
        temp,
        TEMP.to_vec(),
        "the example post-processing changes the temperature"
    );
    assert_ne!(ghi, provider_ghi(&with_pp), "and the irradiance");

    for mode in ["ddrmpc", "ddrmpc-lead-cs", "cempc"] {
        let provider = json!({"temp_c": TEMP, "cloud_okta": CLOUD});
        let got = &answers(
            with_pp.clone(),
            &[request(
                provider,
                &[("measured_ghi_w_m2", g), ("measured_temp_c", t)],
                mode,
            )],
        )[0];
        let want = &answers(
            without_pp.clone(),
            &[request(json!({"temp_c": temp, "ghi_w_m2": ghi}), &[], mode)],
        )[0];
        assert_eq!(got["forecast"], json!("post-processed"), "{mode}: {got}");
        assert!(want.get("forecast").is_none(), "no post-processing, no note: {want}");
        assert_eq!(floats(&got["forecast_ghi_w_m2"]), ghi, "{mode}");
        for key in ["heating_w", "predicted_air_c", "worst_case_air_c", "status"] {
            assert_eq!(got[key], want[key], "{mode}: {key}");
        }
    }
}

#[test]
fn without_measurements_the_provider_forecast_is_used_and_said() {
    let with_pp = example_artifact(H);
    let mut without_pp = with_pp.clone();
    without_pp.post_processing = None;
    let provider = json!({"temp_c": TEMP, "cloud_okta": CLOUD});
    let got = &answers(with_pp.clone(), &[request(provider.clone(), &[], "ddrmpc")])[0];
    let want = &answers(without_pp, &[request(provider.clone(), &[], "ddrmpc")])[0];
    let note = got["forecast"].as_str().unwrap();
    assert!(
        note.starts_with("provider")
            && note.contains("no measured_ghi_w_m2")
            && note.contains("calibrated on post-processed"),
        "{note}"
    );
    assert_eq!(got["heating_w"], want["heating_w"]);
    assert_eq!(floats(&got["forecast_ghi_w_m2"]), provider_ghi(&with_pp));

    // Only the temperature measurement: the irradiance stays the provider's.
    let got = &answers(
        with_pp.clone(),
        &[request(provider, &[("measured_temp_c", 1.0)], "ddrmpc")],
    )[0];
    let note = got["forecast"].as_str().unwrap();
    assert!(note.starts_with("post-processed temp_c, provider ghi"), "{note}");
    assert_eq!(floats(&got["forecast_ghi_w_m2"]), provider_ghi(&with_pp));
}

#[test]
fn bad_measurements_are_refused_naming_the_field() {
    let provider = json!({"temp_c": TEMP, "cloud_okta": CLOUD});
    let cases = [
        (
            "measured_ghi_w_m2",
            json!(-5.0),
            "measured_ghi_w_m2 = -5 is outside [0, 1500] W/m²",
        ),
        (
            "measured_ghi_w_m2",
            json!("bright"),
            "measured_ghi_w_m2 must be a number",
        ),
        (
            "measured_temp_c",
            json!(99.0),
            "measured_temp_c = 99 is outside [-60, 70] °C",
        ),
        ("measured_temp_c", Value::Null, "measured_temp_c is null"),
    ];
    let mut lines = Vec::new();
    for (field, value, _) in &cases {
        let mut r = request(provider.clone(), &[], "cempc");
        r[*field] = value.clone();
        lines.push(r);
    }
    let got = answers(example_artifact(H), &lines);
    for ((_, _, says), ans) in cases.iter().zip(&got) {
        let msg = ans["error"].as_str().unwrap_or_default();
        assert!(msg.contains(says), "{msg:?} should contain {says:?}");
    }
}

#[test]
fn numbers_beyond_f64_are_out_of_range_not_strings() {
    let mut server = Server::new(validate(example_artifact(H)).unwrap(), ServeOptions::default());
    let line = format!(
        "{{\"time_utc\": \"{}\", \"air_c\": 1e400, \"forecast\": {{\"temp_c\": {TEMP:?}, \"cloud_okta\": {CLOUD:?}}}}}",
        format_utc(t0())
    );
    let ans: Value = serde_json::from_str(&server.respond(&line)).unwrap();
    let msg = ans["error"].as_str().unwrap();
    assert!(msg.contains("air_c = 1e400 is out of range"), "{msg}");
    assert!(!msg.contains("string"), "{msg}");
}

//! Answers for a climate computer the controller supervises (ARCHITECTURE
//! §7, §8.5): `pipe_setpoint_c` on a pipe-heated model, equal to one step of
//! the model computed here by hand from the artifact's matrices; with
//! `"supervise": true` the floors held over each whole step and
//! `air_margin_k` from the plan's worst case; refusals naming the field.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::protocol::{ServeOptions, Server};
use ddrmpc_online::setpoint::RISK_GAIN;
use ddrmpc_online::time::parse_utc;
use serde_json::{json, Value};

mod protocol_common;
use ddrmpc_online::encoding::validate;
use protocol_common::*;

/// The example artifact without post-processing (the forecast is the
/// request's), its last state named as a pipe rail's water when `pipe`.
fn artifact_with(pipe: bool) -> Artifact {
    let mut a = artifact();
    a.post_processing = None;
    if pipe {
        let n = a.model.states.len();
        a.model.states[n - 1] = "pipe".into();
    }
    a
}

fn answer(a: Artifact, req: &Value) -> Value {
    let mut server = Server::new(
        validate(a).unwrap(),
        ServeOptions {
            explain: true,
            ..ServeOptions::default()
        },
    );
    let out = run(&mut server, &[req.to_string()]);
    assert_eq!(out.len(), 1);
    let ans = out.into_iter().next().unwrap();
    assert!(ans.get("error").is_none(), "{ans}");
    ans
}

#[test]
fn the_pipe_setpoint_is_one_step_of_the_model_under_the_decision() {
    let a = artifact_with(true);
    for mode in ["cempc", "rmpc", "ddrmpc"] {
        let req = request(t0(), mode);
        let ans = answer(a.clone(), &req);
        let x0 = floats(&req["state_c"]);
        let u = ans["heating_w"].as_f64().unwrap();
        let ambient = req["forecast"]["temp_c"][0].as_f64().unwrap();
        let solar = floats(&ans["forecast_ghi_w_m2"])[0].max(0.0);
        // v in (solar, ambient, ground) order, by hand.
        let v = [solar, ambient, a.site.ground_c];
        let m = &a.model;
        let p = m.states.len() - 1;
        let by_hand: f64 = (0..x0.len()).map(|j| m.a[p][j] * x0[j]).sum::<f64>()
            + m.b_u[p] * u
            + (0..3).map(|j| m.b_v[p][j] * v[j]).sum::<f64>();
        let got = ans["pipe_setpoint_c"]
            .as_f64()
            .unwrap_or_else(|| panic!("{mode}: {ans}"));
        assert!((got - by_hand).abs() < 1e-9, "{mode}: {got} vs {by_hand}");
    }
    // An air-heated model has no water to set.
    let ans = answer(artifact_with(false), &request(t0(), "cempc"));
    assert!(ans.get("pipe_setpoint_c").is_none(), "{ans}");
}

#[test]
fn a_supervising_answer_holds_each_floor_to_the_end_of_its_step_and_adds_the_risk_margin() {
    // 20:00 EST (01:00Z): lead 1 ends at 22:00, when the night floor starts;
    // the plain plan checks 18 °C there, a supervisor's 25 °C (the crop
    // needs the day floor until 22:00).
    let t = parse_utc("2018-01-06T01:00:00Z").unwrap();
    let a = artifact_with(true);
    let plain = answer(a.clone(), &request(t, "ddrmpc"));
    let mut sup_req = request(t, "ddrmpc");
    sup_req["supervise"] = json!(true);
    let sup = answer(a.clone(), &sup_req);
    let (day, night) = (a.schedule.day_floor_c, a.schedule.night_floor_c);
    assert_eq!(floats(&plain["floors_c"])[..3], [day, night, night]);
    assert_eq!(floats(&sup["floors_c"])[..3], [day, day, night]);
    assert!(plain.get("air_margin_k").is_none(), "{plain}");
    // air_margin_k: κ times the plan's worst-case drop below its nominal at lead 0.
    let margin = sup["air_margin_k"].as_f64().expect("air_margin_k");
    let spread = floats(&sup["predicted_air_c"])[0] - floats(&sup["worst_case_air_c"])[0];
    assert!(spread > 0.0, "a robust plan's worst case lies below its nominal: {sup}");
    assert!(
        (margin - RISK_GAIN * spread).abs() < 1e-9,
        "{margin} vs {RISK_GAIN}·{spread}"
    );
    // CEMPC's set is {0}: no margin of its own.
    let mut cempc = request(t, "cempc");
    cempc["supervise"] = json!(true);
    assert_eq!(answer(a, &cempc)["air_margin_k"], json!(0.0));
}

#[test]
fn supervise_must_be_a_boolean() {
    let mut server = Server::new(validate(artifact_with(true)).unwrap(), ServeOptions::default());
    let mut req = request(t0(), "cempc");
    req["supervise"] = json!(1);
    let out = run(&mut server, &[req.to_string()]);
    let err = out[0]["error"]
        .as_str()
        .unwrap_or_else(|| panic!("accepted: {}", out[0]));
    assert!(err.contains("supervise must be true or false"), "{err}");
}

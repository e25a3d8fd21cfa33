//! The JSON Lines protocol through `serve`, with the real step on clarabel and
//! the example artifact: every mode's answer, forecasts, air-only requests,
//! and which artifact decided. Refusals are in `protocol_errors.rs`.

use std::io::Cursor;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, sha256, Loaded};
use ddrmpc_online::protocol::{serve_with, ServeOptions, Server};
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::format_utc;
use serde_json::{json, Value};

mod protocol_common;
use ddrmpc_online::encoding::validate;
use protocol_common::*;

#[test]
fn answers_every_mode_and_the_plan_matches_the_model() {
    let a = artifact();
    let mut server = explaining();
    let modes = [
        "ddrmpc",
        "cempc",
        "rmpc",
        "ddrmpc-lead",
        "ddrmpc-lead-cs",
        "ddrmpc-regime",
    ];
    let lines: Vec<String> = modes.iter().map(|m| request(t0(), m).to_string()).collect();
    let answers = run(&mut server, &lines);
    assert_eq!(answers.len(), modes.len());
    let mut energy = Vec::new();
    for (mode, ans) in modes.iter().zip(&answers) {
        assert!(ans.get("error").is_none(), "{mode}: {ans}");
        assert_eq!(ans["status"], "optimal", "{mode}: {ans}");
        // Only the regime mode says which regime and which set decided.
        if *mode == "ddrmpc-regime" {
            let regime = ans["regime"].as_str().expect("a regime");
            assert!(
                ["dark", "sun, forecast clear", "sun, forecast cloudy"].contains(&regime),
                "{ans}"
            );
            assert!(
                ["own", "pooled"].contains(&ans["regime_set"].as_str().unwrap()),
                "{ans}"
            );
        } else {
            assert!(
                ans.get("regime").is_none() && ans.get("regime_set").is_none(),
                "{mode}: {ans}"
            );
        }
        let heating_w = ans["heating_w"].as_f64().unwrap();
        assert!((0.0..=a.u_max_w).contains(&heating_w), "{mode}: {heating_w}");
        let h = floats(&ans["policy"]["h"]);
        assert_eq!(h.len(), H);
        assert!((h[0].clamp(0.0, a.u_max_w) - heating_w).abs() < 1e-9);
        assert_eq!(ans["policy"]["M"].as_array().unwrap().len(), H);
        // The nominal prediction, recomputed by stepping the model with the plan.
        let state = floats(&ans["state_c"]);
        let ambient = floats(&request(t0(), mode)["forecast"]["temp_c"]);
        let solar = floats(&ans["forecast_ghi_w_m2"]);
        let predicted = floats(&ans["predicted_air_c"]);
        let worst = floats(&ans["worst_case_air_c"]);
        let floors = floats(&ans["floors_c"]);
        let mut x = state.clone();
        for k in 0..H {
            x = a.model.step(&x, h[k], &[solar[k], ambient[k], a.site.ground_c]);
            assert!(
                (x[0] - predicted[k]).abs() < 1e-6,
                "{mode} k={k}: {} vs {}",
                x[0],
                predicted[k]
            );
            assert!(
                worst[k] <= predicted[k] + 1e-6,
                "{mode}: worst case above nominal at k={k}"
            );
            // Optimal means no slack: the worst case meets every floor.
            assert!(
                worst[k] >= floors[k] - 1e-4,
                "{mode} k={k}: worst {} below floor {}",
                worst[k],
                floors[k]
            );
        }
        energy.push(h.iter().sum::<f64>());
    }
    // w = 0 lies in every robust set, so the CE plan needs no more energy.
    assert!(energy.iter().all(|&e| energy[1] <= e + 1e-3), "{energy:?}");
    let cempc_worst = floats(&answers[1]["worst_case_air_c"]);
    let cempc_pred = floats(&answers[1]["predicted_air_c"]);
    assert!(cempc_worst.iter().zip(&cempc_pred).all(|(w, p)| (w - p).abs() < 1e-6));
}

#[test]
fn cloud_forecast_and_floors_follow_the_hour_and_site() {
    let a = artifact();
    let mut server = explaining();
    let ans = &run(&mut server, &[request(t0(), "cempc").to_string()])[0];
    let okta = [8.0, 7.0, 5.0, 3.0, 2.0, 2.0];
    let ghi = floats(&ans["forecast_ghi_w_m2"]);
    for k in 0..H {
        let t = t0() + 3600 * k as i64;
        let expected = ghi_from_cloud_w_m2(t, okta[k], a.site.latitude_deg, a.site.longitude_deg);
        assert_eq!(ghi[k], expected);
    }
    // 05:00–11:00 EST in January: dark for the first hours, then sun.
    assert_eq!(ghi[0], 0.0);
    assert!(ghi[5] > 50.0, "{ghi:?}");
    let floors = floats(&ans["floors_c"]);
    assert_eq!(floors, vec![25.0; H]);
    // Without --explain only the protocol fields are present.
    let mut plain = Server::new(validate(a).unwrap(), ServeOptions::default());
    let ans = &run(&mut plain, &[request(t0(), "cempc").to_string()])[0];
    let mut keys: Vec<&str> = ans.as_object().unwrap().keys().map(String::as_str).collect();
    keys.sort_unstable();
    // The example artifact carries a post-processing, so the answer also
    // says which forecast the step planned with.
    assert_eq!(
        keys,
        [
            "artifact",
            "forecast",
            "heating_w",
            "iterations",
            "predicted_air_c",
            "solve_ms",
            "status",
            "worst_case_air_c"
        ]
    );
}

#[test]
fn ghi_forecast_is_used_directly() {
    let mut server = explaining();
    let mut r = request(t0(), "ddrmpc");
    r["forecast"] = json!({"temp_c": vec![0.0; H], "ghi_w_m2": [0.0, 10.0, 100.0, 200.0, 300.0, 400.0]});
    r["id"] = json!({"seq": 7});
    let ans = &run(&mut server, &[r.to_string()])[0];
    assert_eq!(
        floats(&ans["forecast_ghi_w_m2"]),
        vec![0.0, 10.0, 100.0, 200.0, 300.0, 400.0]
    );
    assert_eq!(ans["id"], json!({"seq": 7}));
}

#[test]
fn air_only_requests_run_the_kalman_predictor() {
    let a = artifact();
    let mut server = explaining();
    let mut x_true = vec![19.0, 16.0, 2.0, 1.0];
    let forecast = json!({"temp_c": vec![-5.0; H], "ghi_w_m2": vec![0.0; H]});
    let mut first_error = 0.0;
    let mut errors = Vec::new();
    for hour in 0..48 {
        let t = t0() + 3600 * hour;
        let r = json!({"time_utc": format_utc(t), "air_c": x_true[0], "forecast": forecast, "mode": "cempc"});
        let ans = &run(&mut server, &[r.to_string()])[0];
        assert_eq!(
            ans["estimator"],
            if hour == 0 { "initialised" } else { "predicted" },
            "{ans}"
        );
        let est = floats(&ans["state_c"]);
        assert_eq!(est[0], x_true[0]);
        let error = est.iter().zip(&x_true).map(|(e, x)| (e - x).abs()).fold(0.0, f64::max);
        if hour == 0 {
            first_error = error;
        }
        errors.push(error);
        // The plant is the plan model driven by the forecast itself.
        x_true = a.model.step(
            &x_true,
            ans["heating_w"].as_f64().unwrap(),
            &[0.0, -5.0, a.site.ground_c],
        );
    }
    let last = *errors.last().unwrap();
    assert!(first_error > 10.0 && last < 0.01 * first_error, "errors {errors:?}");
    // Same hour again reuses its prediction; a gap re-initialises.
    let t_last = t0() + 3600 * 47;
    let again = json!({"time_utc": format_utc(t_last), "air_c": 20.0, "forecast": forecast, "mode": "cempc"});
    let gap = json!({"time_utc": format_utc(t_last + 5 * 3600), "air_c": 20.0, "forecast": forecast, "mode": "cempc"});
    let answers = run(&mut server, &[again.to_string(), gap.to_string()]);
    assert_eq!(answers[0]["estimator"], "repeated");
    assert_eq!(answers[1]["estimator"], "initialised");
    assert_eq!(floats(&answers[1]["state_c"]), vec![20.0; 4]);
}

/// After a full-state request, an air-only request an hour later predicts from it.
#[test]
fn full_state_then_air_only_predicts_from_the_known_state() {
    let a = artifact();
    let mut server = explaining();
    let first = request(t0(), "cempc");
    let ans0 = run(&mut server, &[first.to_string()]).remove(0);
    let u = ans0["heating_w"].as_f64().unwrap();
    let solar0 = floats(&ans0["forecast_ghi_w_m2"])[0];
    let x1 = a
        .model
        .step(&[15.0, 14.0, 5.0, 4.0], u, &[solar0, -5.0, a.site.ground_c]);
    let mut next = request(t0() + 3600, "cempc");
    next.as_object_mut().unwrap().remove("state_c");
    next["air_c"] = json!(x1[0]);
    let ans1 = run(&mut server, &[next.to_string()]).remove(0);
    assert_eq!(ans1["estimator"], "predicted");
    let est = floats(&ans1["state_c"]);
    for (e, x) in est.iter().zip(&x1) {
        assert!((e - x).abs() < 1e-9, "{est:?} vs {x1:?}");
    }
}

#[test]
fn every_answer_says_which_artifact_decided() {
    let a = artifact();
    let id = expected_id(&a);
    assert_eq!(id["created_at_utc"], "2018-04-01T00:00:00Z");
    let mut bad_mode = request(t0(), "cempc");
    bad_mode["mode"] = json!("nonsense");
    bad_mode["id"] = json!(9);
    let answers = run(
        &mut Server::new(validate(a).unwrap(), ServeOptions::default()),
        &[
            request(t0(), "ddrmpc").to_string(),
            "not json".into(),
            bad_mode.to_string(),
        ],
    );
    assert!(answers[0].get("heating_w").is_some(), "{}", answers[0]);
    assert!(answers[1]["error"].is_string() && answers[2]["error"].is_string());
    assert_eq!(answers[2]["id"], 9);
    for ans in &answers {
        assert_eq!(ans["artifact"], id, "{ans}");
    }
}

/// A replacement server is checked and built before `serve_with`'s hook
/// swaps it in: the answer after the swap is the new artifact's, the
/// time rule carries over, and an incompatible artifact is refused.
#[test]
fn a_replacement_swapped_between_requests_answers_the_next_one() {
    let old = artifact();
    let mut new = artifact();
    new.provenance.created_at_utc = "2018-05-01T00:00:00Z".into();
    new.site.ground_c = 5.0;
    let loaded = |a: &Artifact| Loaded {
        artifact: validate(a.clone()).unwrap(),
        file_sha256: sha256(&encode(a)),
    };
    let server = Server::new(validate(old.clone()).unwrap(), ServeOptions::default());
    let short = example_artifact(3);
    let err = server
        .replacement(loaded(&short))
        .err()
        .expect("another horizon is refused");
    assert!(err.contains("incompatible: horizon H = 3"), "{err}");
    // A mode in use must build from the replacement.
    let mut server = Server::new(validate(old.clone()).unwrap(), ServeOptions::default());
    let ans: Value = serde_json::from_str(&server.respond(&request(t0(), "ddrmpc-lead-cs").to_string())).unwrap();
    assert!(ans.get("heating_w").is_some(), "{ans}");
    let mut no_cs = new.clone();
    no_cs.sets.solar_clear_sky = None;
    no_cs.sets.solar_regimes = None;
    let err = server
        .replacement(loaded(&no_cs))
        .err()
        .expect("a mode in use must build");
    assert!(err.contains("cannot build the ddrmpc-lead-cs controller"), "{err}");

    let mut server = Server::new(validate(old.clone()).unwrap(), ServeOptions::default());
    let lines = [
        request(t0(), "rmpc").to_string(),
        request(t0() + 3600, "ddrmpc").to_string(),
        request(t0(), "cempc").to_string(),
    ];
    let mut seen = 0;
    let mut out = Vec::new();
    let input = lines.join("\n") + "\n";
    serve_with(&mut server, Cursor::new(input.into_bytes()), &mut out, |s| {
        seen += 1;
        if seen == 2 {
            *s = s.replacement(loaded(&new)).expect("a compatible artifact");
        }
    })
    .unwrap();
    let answers: Vec<Value> = String::from_utf8(out)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(answers.len(), 3);
    assert_eq!(answers[0]["artifact"], expected_id(&old));
    assert_eq!(answers[1]["artifact"], expected_id(&new));
    let fresh = Server::new(validate(new.clone()).unwrap(), ServeOptions::default()).respond(&lines[1]);
    let fresh: Value = serde_json::from_str(&fresh).unwrap();
    let heating = |v: &Value| v["heating_w"].as_f64().unwrap();
    assert!(
        (heating(&answers[1]) - heating(&fresh)).abs() <= 1e-3,
        "{} vs {fresh}",
        answers[1]
    );
    assert!(
        answers[2]["error"]
            .as_str()
            .is_some_and(|e| e.contains("goes backwards")),
        "{}",
        answers[2]
    );
    assert_eq!(answers[2]["artifact"], expected_id(&new));
}

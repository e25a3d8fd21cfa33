//! End-to-end tests: `ddrmpc-train` and `ddrmpc-online` run together on the
//! recorded winter day.
//!
//! The frozen controller is driven as a process through its JSON Lines
//! protocol (ARCHITECTURE §7, `ddrmpc_online::protocol`), with an artifact written
//! by the real `ddrmpc-train fit` on the Chicago O'Hare site (NOAA ISD-Lite):
//! a recorded winter day (`tests/fixtures/`, see its PROVENANCE.md) answered
//! hour by hour, with measured requests, and across input kinds and modes.
//! The faults are in `protocol_faults.rs` and `artifact_faults.rs`.

use std::collections::HashMap;
use std::process::Command;

use ddrmpc_e2e::binary;
use ddrmpc_e2e::harness::*;
use ddrmpc_e2e::soak::plant_step;
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

#[test]
fn binaries_build_and_answer_version() {
    for name in ["ddrmpc-train", "ddrmpc-online"] {
        let out = Command::new(binary(name)).arg("--version").output().unwrap();
        assert!(out.status.success(), "{name} --version: {:?}", out.status);
        assert!(String::from_utf8_lossy(&out.stdout).starts_with(&format!("{name} ")));
    }
}

/// The controller's answers with `--explain`, checked hour by hour against
/// ARCHITECTURE §5/§7 and against the model and estimator recomputed here.
#[test]
fn recorded_winter_day_is_answered_hour_by_hour() {
    let f = fitted();
    let art = &f.artifact;
    let h = art.horizon;
    let lines = day_lines(&f, std::env::var_os(REGENERATE_ENV).is_some());
    let out = serve(&f.path, &["--explain"], joined(&lines));
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), lines.len(), "one answer per request\n{}", text(&out));

    let t0 = day_start_utc();
    let gain = &art.estimator.gain;
    // The Kalman predictor of ARCHITECTURE §7 / online/src/estimator.rs, redone
    // here: (prior x̂_{t|t−1}, measured air) of the previous hour.
    let mut prev: Option<(Vec<f64>, f64, f64, f64, f64)> = None; // prior, air, heating, solar0, ambient0
    let mut statuses = HashMap::new();
    for (i, (line, a)) in lines.iter().zip(&got).enumerate() {
        let req: Value = serde_json::from_str(line).unwrap();
        let t = t0 + 3600 * i as i64;
        let ctx = format!("hour {i} ({})", format_utc(t));
        assert!(a.get("error").is_none(), "{ctx}: {a}");
        assert_eq!(a["id"], json!(i), "{ctx}: answers out of order");
        let status = a["status"].as_str().unwrap_or_else(|| panic!("{ctx}: status {a}"));
        assert!(
            matches!(status, "optimal" | "soft" | "fallback"),
            "{ctx}: status {status}"
        );
        *statuses.entry(status.to_string()).or_insert(0) += 1;
        let heating_w = num(a, "heating_w");
        assert!((0.0..=art.u_max_w).contains(&heating_w), "{ctx}: heating {heating_w}");
        assert!(num(a, "solve_ms") >= 0.0 && a["iterations"].is_u64(), "{ctx}: {a}");

        let floors = f64s(a, "floors_c");
        let hand: Vec<f64> = (1..=h as i64).map(|k| floor_c(t + 3600 * k)).collect();
        assert_eq!(floors, hand, "{ctx}: floors for hours t+1..t+H");
        let worst = f64s(a, "worst_case_air_c");
        let predicted = f64s(a, "predicted_air_c");
        assert_eq!((worst.len(), predicted.len()), (h, h), "{ctx}");
        if status == "optimal" {
            for k in 0..h {
                assert!(
                    worst[k] >= floors[k] - FLOOR_TOL_K,
                    "{ctx}: worst-case air {} under the floor {} at lead {}",
                    worst[k],
                    floors[k],
                    k + 1
                );
            }
        }

        // The solar forecast the step used: the given one, or Kasten–Czeplak
        // on the given cloud cover for each lead hour at the site.
        let temp_c = f64s(&req["forecast"], "temp_c");
        let ghi_used = f64s(a, "forecast_ghi_w_m2");
        let ghi_want: Vec<f64> = match req["forecast"].get("ghi_w_m2") {
            Some(_) => f64s(&req["forecast"], "ghi_w_m2"),
            None => f64s(&req["forecast"], "cloud_okta")
                .iter()
                .enumerate()
                .map(|(k, &o)| {
                    ghi_from_cloud_w_m2(t + 3600 * k as i64, o, art.site.latitude_deg, art.site.longitude_deg)
                })
                .collect(),
        };
        for (u, w) in ghi_used.iter().zip(&ghi_want) {
            assert!((u - w).abs() <= 1e-9 * w.max(1.0), "{ctx}: GHI used {u}, expected {w}");
        }

        // The state the step planned from.
        let state = f64s(a, "state_c");
        let kind = day_input(i);
        let (prior, air) = if kind.air_only() {
            let air = num(&req, "air_c");
            let estimator = a["estimator"].as_str();
            let prior = match &prev {
                None => {
                    assert_eq!(estimator, Some("initialised"), "{ctx}");
                    vec![air; state.len()]
                }
                Some((p, y, u, s0, a0)) => {
                    assert_eq!(estimator, Some("predicted"), "{ctx}");
                    let mut x = plant_step(art, p, *u, *s0, *a0);
                    for (xi, li) in x.iter_mut().zip(gain) {
                        *xi += li * (y - p[0]);
                    }
                    x
                }
            };
            let mut planned = prior.clone();
            planned[0] = air;
            for (s, p) in state.iter().zip(&planned) {
                assert!(
                    (s - p).abs() <= 1e-9 * p.abs().max(1.0),
                    "{ctx}: state {state:?}, predictor {planned:?}"
                );
            }
            (prior, air)
        } else {
            assert!(a.get("estimator").is_none(), "{ctx}: {a}");
            assert_eq!(state, f64s(&req, "state_c"), "{ctx}");
            (state.clone(), state[0])
        };
        prev = Some((prior, air, heating_w, ghi_used[0], temp_c[0]));

        // Policy: u₀ = h₀ clipped to [0, u_max]; the nominal prediction is the
        // model run with u_k = h_k under the forecast.
        let policy_h = f64s(&a["policy"], "h");
        let m = a["policy"]["M"].as_array().unwrap();
        assert_eq!(policy_h.len(), h, "{ctx}");
        assert_eq!(m.len(), h, "{ctx}");
        assert!(m.iter().all(|row| row.as_array().unwrap().len() == 2 * h), "{ctx}");
        let h0 = policy_h[0].clamp(0.0, art.u_max_w);
        assert!(
            (heating_w - h0).abs() <= 1e-6 * art.u_max_w,
            "{ctx}: heating {heating_w}, h₀ {h0}"
        );
        let mut x = state.clone();
        for k in 0..h {
            x = plant_step(art, &x, policy_h[k], ghi_used[k], temp_c[k]);
            assert!(
                (x[0] - predicted[k]).abs() <= 1e-6,
                "{ctx}: predicted air {} at lead {}, the model gives {}",
                predicted[k],
                k + 1,
                x[0]
            );
        }
    }
    assert!(
        statuses.get("fallback").copied().unwrap_or(0) == 0,
        "the real day should be solved: {statuses:?}"
    );

    // Without --explain: the same decisions and none of the extra keys.
    let plain = serve(&f.path, &[], joined(&lines));
    assert!(plain.status.success(), "{}", text(&plain));
    let plain = answers(&plain);
    assert_eq!(plain.len(), got.len());
    for (i, (p, e)) in plain.iter().zip(&got).enumerate() {
        let mut keys: Vec<&str> = p.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort_unstable();
        let mut want = vec![
            "artifact",
            "heating_w",
            "id",
            "iterations",
            "predicted_air_c",
            "solve_ms",
            "status",
            "worst_case_air_c",
        ];
        if day_input(i).air_only() {
            want.push("estimator");
        }
        if f.artifact.post_processing.is_some() {
            // These requests carry no measurement: the answer says the
            // provider's forecast was used.
            want.push("forecast");
            let note = p["forecast"].as_str().unwrap_or_default();
            assert!(note.starts_with("provider ("), "hour {i}: {note}");
        }
        want.sort_unstable();
        assert_eq!(keys, want, "hour {i}");
        assert!(
            (num(p, "heating_w") - num(e, "heating_w")).abs() <= SAME_HEATING_TOL_W,
            "hour {i}"
        );
        assert_eq!(p["status"], e["status"], "hour {i}");
    }
}

/// The deployed controller plans with exactly the forecast the sets were
/// learned on: a day of requests carrying the provider's forecast and the
/// previous hour's measurements is answered `"forecast": "post-processed"`,
/// and the irradiance the step used is, bit for bit, the post-processed
/// archive `fit` learned the sets on (`work/forecasts-mos.csv`).
#[test]
fn measured_requests_plan_with_the_archive_the_sets_were_learned_on() {
    let f = fitted();
    assert!(f.artifact.post_processing.is_some(), "fit post-processes by default");
    let provider = day_forecasts(&f.work);
    let obs_path = f.work.join("observations.csv");
    let body = std::fs::read_to_string(&obs_path).unwrap();
    let observed: HashMap<i64, (f64, f64)> = body
        .lines()
        .skip(1)
        .map(|line| {
            let c: Vec<&str> = line.split(',').collect();
            (parse_utc(c[0]).unwrap(), (c[1].parse().unwrap(), c[3].parse().unwrap()))
        })
        .collect();
    let mos_path = f.work.join("forecasts-mos.csv");
    let body = std::fs::read_to_string(&mos_path).unwrap();
    let mut lines = body.lines();
    assert_eq!(
        lines.next(),
        Some("issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2")
    );
    let learned: HashMap<(i64, i64), f64> = lines
        .map(|line| {
            let c: Vec<&str> = line.split(',').collect();
            (
                (parse_utc(c[0]).unwrap(), parse_utc(c[1]).unwrap()),
                c[4].parse().unwrap(),
            )
        })
        .collect();
    let h = f.artifact.horizon as i64;
    let requests: Vec<String> = (0..DAY_HOURS as i64)
        .map(|i| {
            let t = day_start_utc() + 3600 * i;
            let lead = |k: i64| provider[&(t, t + 3600 * k)];
            let (last_temp, last_ghi) = observed[&(t - 3600)];
            json!({
                "id": i,
                "time_utc": format_utc(t),
                "state_c": [24.0, 21.0, 8.0, 7.0],
                "forecast": {
                    "temp_c": (0..h).map(|k| lead(k).0).collect::<Vec<f64>>(),
                    "cloud_okta": (0..h).map(|k| lead(k).1).collect::<Vec<f64>>(),
                },
                "measured_ghi_w_m2": last_ghi,
                "measured_temp_c": last_temp,
                "mode": "ddrmpc-lead-cs",
            })
            .to_string()
        })
        .collect();
    let out = serve(&f.path, &["--explain"], joined(&requests));
    assert!(out.status.success(), "{}", text(&out));
    let got = answers(&out);
    assert_eq!(got.len(), DAY_HOURS, "{}", text(&out));
    let mut sunlit = 0;
    for (i, a) in got.iter().enumerate() {
        let t = day_start_utc() + 3600 * i as i64;
        assert_eq!(a["forecast"], json!("post-processed"), "hour {i}: {a}");
        assert_ne!(a["status"], json!("fallback"), "hour {i}");
        let used = f64s(a, "forecast_ghi_w_m2");
        for (k, g) in used.iter().enumerate() {
            let want = learned[&(t, t + 3600 * k as i64)];
            assert_eq!(
                g.to_bits(),
                want.to_bits(),
                "hour {i} lead {k}: {g} against the archive's {want}"
            );
            sunlit += usize::from(*g > 0.0);
        }
    }
    assert!(sunlit > 20, "the day has sun: {sunlit} sunlit leads");
}

/// One hour, four ways: cloud cover or the irradiance it means, full state
/// or an air reading on a fresh controller (all nodes at the air), and the
/// budget set with Ω = 0 (the nominal point only) against CEMPC.
#[test]
fn input_kinds_and_modes_agree_on_one_hour() {
    let f = fitted();
    let art = &f.artifact;
    // Noon local at Chicago, sun in the forecast.
    let t = day_start_utc() + 12 * 3600;
    let forecasts = day_forecasts(&f.work);
    let temp_c: Vec<f64> = (0..art.horizon as i64)
        .map(|k| forecasts[&(t, t + 3600 * k)].0)
        .collect();
    let okta: Vec<f64> = (0..art.horizon as i64)
        .map(|k| forecasts[&(t, t + 3600 * k)].1)
        .collect();
    let ghi: Vec<f64> = okta
        .iter()
        .enumerate()
        .map(|(k, &o)| ghi_from_cloud_w_m2(t + 3600 * k as i64, o, art.site.latitude_deg, art.site.longitude_deg))
        .collect();
    assert!(ghi.iter().any(|&g| g > 50.0), "a sunny hour is needed: {ghi:?}");
    let time = format_utc(t);
    let air = 19.3;
    let state = vec![air; art.model.n_states()];
    let requests = [
        json!({"time_utc": time, "state_c": state, "forecast": {"temp_c": temp_c, "cloud_okta": okta}}),
        json!({"time_utc": time, "state_c": state, "forecast": {"temp_c": temp_c, "ghi_w_m2": ghi}}),
        json!({"time_utc": time, "air_c": air, "forecast": {"temp_c": temp_c, "cloud_okta": okta}}),
        json!({"time_utc": time, "state_c": state, "forecast": {"temp_c": temp_c, "ghi_w_m2": ghi}, "mode": "cempc"}),
        json!({"time_utc": time, "state_c": state, "forecast": {"temp_c": temp_c, "ghi_w_m2": ghi}, "mode": "rmpc", "omega": 0}),
        json!({"time_utc": time, "state_c": state, "forecast": {"temp_c": temp_c, "ghi_w_m2": ghi}, "mode": "rmpc", "omega": 6}),
    ];
    // Each request alone on its own process: no estimator history.
    let alone: Vec<Value> = requests
        .iter()
        .map(|r| {
            let out = serve(&f.path, &[], format!("{r}\n").into_bytes());
            assert!(out.status.success(), "{}", text(&out));
            let a = answers(&out);
            assert_eq!(a.len(), 1, "{}", text(&out));
            assert!(a[0].get("error").is_none(), "{r}: {}", a[0]);
            a[0].clone()
        })
        .collect();
    let heating: Vec<f64> = alone.iter().map(|a| num(a, "heating_w")).collect();
    // Identical LPs agree to SAME_HEATING_TOL_W; RMPC(0) is another LP for
    // the same problem, solved to the interior-point tolerance (1e-6 of u_max).
    let same = |i: usize, j: usize, what: &str| {
        let tol_w = if what.starts_with("RMPC") {
            1e-6 * art.u_max_w
        } else {
            SAME_HEATING_TOL_W
        };
        assert!(
            (heating[i] - heating[j]).abs() <= tol_w,
            "{what}: {} W vs {} W",
            heating[i],
            heating[j]
        );
        assert_eq!(alone[i]["status"], alone[j]["status"], "{what}");
    };
    same(0, 1, "cloud_okta vs the Kasten–Czeplak irradiance it stands for");
    same(
        0,
        2,
        "air_c on a fresh controller vs state_c with every node at that air",
    );
    assert_eq!(alone[2]["estimator"], "initialised");
    same(3, 4, "RMPC with Ω = 0 vs CEMPC");
    // All six in one process at the same hour: each mode's controller is
    // kept, and every answer is the one it gets alone, to the interior-point
    // tolerance (1e-6 of u_max): a kept DDRMPC controller starts piece
    // generation from the slots the request before left, so it reaches the
    // same optimum by another sequence of slot LPs (2.2e-3 W apart at
    // 145 kW with the post-processed artifact).
    let out = serve(
        &f.path,
        &[],
        joined(&requests.iter().map(Value::to_string).collect::<Vec<_>>()),
    );
    assert!(out.status.success(), "{}", text(&out));
    let together = answers(&out);
    assert_eq!(together.len(), requests.len());
    for (i, a) in together.iter().enumerate() {
        assert!(
            (num(a, "heating_w") - heating[i]).abs() <= 1e-6 * art.u_max_w,
            "request {i}: {a} vs alone {}",
            alone[i]
        );
    }
    // The air-only request after two full-state ones at the same hour reuses
    // that hour's record: the state given just before.
    assert_eq!(together[2]["estimator"], "repeated");
}

//! End-to-end tests: `ddrmpc-train` and `ddrmpc-online` run together.
//!
//! The frozen controller is driven as a process through its JSON Lines
//! protocol (ARCHITECTURE §7, `ddrmpc_online::protocol`), with an artifact written
//! by the real `ddrmpc-train fit` on the Chicago O'Hare site (NOAA ISD-Lite):
//! a recorded winter day (`tests/fixtures/`, see its PROVENANCE.md), malformed
//! lines between valid ones, damaged artifacts (the exit codes of
//! `ddrmpc_online::encoding`), closed streams and bad arguments (the exit
//! codes of `online/src/main.rs`).

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use ddrmpc_e2e::soak::plant_step;
use ddrmpc_e2e::{binary, run_with_timeout, wait_or_kill, workspace_root};
use ddrmpc_online::artifact::{Artifact, FORMAT_VERSION};
use ddrmpc_online::encoding::{self, HEADER_BYTES, MAX_PAYLOAD_BYTES};
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

/// Far above any run here (a day of requests takes about a second).
const TIMEOUT: Duration = Duration::from_secs(60);
/// The recorded day, relative to the workspace root.
const DAY_FIXTURE: &str = "tests/fixtures/chicago-2017-01-05.jsonl";
/// 2017-01-05 00:00 local standard time at Chicago (UTC−6).
const DAY_START_UTC: &str = "2017-01-05T06:00:00Z";
const DAY_HOURS: usize = 24;
/// Set to rewrite the day fixture from the fitted site data (see PROVENANCE.md).
const REGENERATE_ENV: &str = "DDRMPC_E2E_REGENERATE";
/// ARCHITECTURE §8: 25 °C when the local standard-time hour is in [6, 22), else 18 °C.
const DAY_FLOOR_C: f64 = 25.0;
const NIGHT_FLOOR_C: f64 = 18.0;
/// Chicago's standard-time offset (data/sites/chicago-ohare.toml).
const UTC_OFFSET_H: i64 = -6;
/// Worst-case air may sit this far under its floor on an `optimal` step
/// (the LP's feasibility tolerance) [K].
const FLOOR_TOL_K: f64 = 1e-6;
/// Heating of the same request answered twice [W]: both answers are exact
/// optima of the same LP, but the controller starts each hour's piece
/// generation from the slots its last hour left, so the interior point may
/// end at another point of the optimal face; 1 mW is 7·10⁻⁹ of these
/// answers (clarabel's tolerances are 10⁻⁸ relative), and any state leaking
/// between modes or hours would move them by watts or more.
const SAME_HEATING_TOL_W: f64 = 1e-3;

#[test]
fn binaries_build_and_answer_version() {
    for name in ["ddrmpc-train", "ddrmpc-online"] {
        let out = Command::new(binary(name)).arg("--version").output().unwrap();
        assert!(out.status.success(), "{name} --version: {:?}", out.status);
        assert!(String::from_utf8_lossy(&out.stdout).starts_with(&format!("{name} ")));
    }
}

// ---------------------------------------------------------------------------
// Shared set-up: a fitted artifact, running the controller, reading answers.

/// An artifact fitted by `ddrmpc-train fit` into a temporary directory, with
/// the observations and forecasts the fit imported into `work`.
struct Fitted {
    _dir: tempfile::TempDir,
    path: PathBuf,
    work: PathBuf,
    artifact: Artifact,
}

fn fitted() -> Fitted {
    let dir = tempfile::tempdir().expect("temp dir");
    let work = dir.path().join("work");
    let path = dir.path().join("chicago.ddrmpc");
    let site = workspace_root().join("data/sites/chicago-ohare.toml");
    let out = Command::new(binary("ddrmpc-train"))
        .arg("fit")
        .arg("--site")
        .arg(&site)
        .args(["--max-train", "300", "--seed", "7", "--work"])
        .arg(&work)
        .arg("-o")
        .arg(&path)
        .current_dir(workspace_root())
        .output()
        .expect("run ddrmpc-train fit");
    assert!(out.status.success(), "fit failed\n{}", text(&out));
    let artifact = encoding::load(&path).expect("the fitted artifact loads");
    Fitted {
        _dir: dir,
        path,
        work,
        artifact,
    }
}

fn text(out: &Output) -> String {
    format!(
        "status: {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn online(args: &[&str]) -> Command {
    let mut cmd = Command::new(binary("ddrmpc-online"));
    cmd.args(args).current_dir(workspace_root());
    cmd
}

/// `ddrmpc-online --artifact PATH EXTRA…` fed `input`.
fn serve(artifact: &Path, extra: &[&str], input: Vec<u8>) -> Output {
    let mut cmd = online(&["--artifact", artifact.to_str().expect("UTF-8 path")]);
    cmd.args(extra);
    run_with_timeout(cmd, input, TIMEOUT)
}

/// Every stdout line as JSON; each line must end in `\n` and be valid JSON.
fn answers(out: &Output) -> Vec<Value> {
    let stdout = std::str::from_utf8(&out.stdout).expect("stdout is UTF-8");
    if stdout.is_empty() {
        return Vec::new();
    }
    assert!(
        stdout.ends_with('\n'),
        "the last answer is not terminated\n{}",
        text(out)
    );
    stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("answer {l:?} is not JSON: {e}")))
        .collect()
}

fn joined(lines: &[String]) -> Vec<u8> {
    lines.iter().flat_map(|l| format!("{l}\n").into_bytes()).collect()
}

fn f64s(v: &Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is not an array in {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("{key} has a non-number in {v}")))
        .collect()
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// ARCHITECTURE §8's floor at the hour starting at `t_utc`, by hand.
fn floor_c(t_utc: i64) -> f64 {
    let local_h = (t_utc / 3600 + UTC_OFFSET_H).rem_euclid(24);
    if (6..22).contains(&local_h) {
        DAY_FLOOR_C
    } else {
        NIGHT_FLOOR_C
    }
}

// ---------------------------------------------------------------------------
// The recorded day: 24 hourly requests for 2017-01-05 at Chicago O'Hare.

/// How hour `i` of the day gives its state and its solar forecast: each six
/// hours another of the four combinations, so the air-only (Kalman) mode
/// runs across a full-state stretch in both directions.
#[derive(Debug, Clone, Copy, PartialEq)]
enum DayInput {
    AirCloud,
    StateGhi,
    AirGhi,
    StateCloud,
}

fn day_input(i: usize) -> DayInput {
    match i / 6 {
        0 => DayInput::AirCloud,
        1 => DayInput::StateGhi,
        2 => DayInput::AirGhi,
        _ => DayInput::StateCloud,
    }
}

impl DayInput {
    fn air_only(self) -> bool {
        matches!(self, DayInput::AirCloud | DayInput::AirGhi)
    }

    fn cloud(self) -> bool {
        matches!(self, DayInput::AirCloud | DayInput::StateCloud)
    }
}

fn day_start_utc() -> i64 {
    parse_utc(DAY_START_UTC).unwrap()
}

/// (temp_c, cloud_okta) of the forecast issued at each day hour, by
/// (issue, valid) time, from the forecast archive `ddrmpc-train fit` wrote.
fn day_forecasts(work: &Path) -> HashMap<(i64, i64), (f64, f64)> {
    let path = work.join("forecasts.csv");
    let body = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = body.lines();
    assert_eq!(
        lines.next(),
        Some("issue_time_utc,valid_time_utc,temp_c,cloud_okta"),
        "{}",
        path.display()
    );
    let (first, last) = (day_start_utc(), day_start_utc() + 3600 * (DAY_HOURS as i64 - 1));
    let mut out = HashMap::new();
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        let issue = parse_utc(f[0]).unwrap();
        if issue < first || issue > last {
            continue;
        }
        let valid = parse_utc(f[1]).unwrap();
        out.insert((issue, valid), (f[2].parse().unwrap(), f[3].parse().unwrap()));
    }
    out
}

/// (temp_c, ghi_w_m2) observed at each hour of the day and the hour after.
fn day_observations(work: &Path) -> HashMap<i64, (f64, f64)> {
    let path = work.join("observations.csv");
    let body = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let (first, last) = (day_start_utc(), day_start_utc() + 3600 * DAY_HOURS as i64);
    body.lines()
        .skip(1)
        .filter_map(|line| {
            let f: Vec<&str> = line.split(',').collect();
            let t = parse_utc(f[0]).unwrap();
            (first..=last)
                .contains(&t)
                .then(|| (t, (f[1].parse().unwrap(), f[3].parse().unwrap())))
        })
        .collect()
}

fn round_01(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// The request for day hour `i` with plant state `x` and the archive's forecast.
fn day_request(i: usize, art: &Artifact, x: &[f64], forecasts: &HashMap<(i64, i64), (f64, f64)>) -> Value {
    let t = day_start_utc() + 3600 * i as i64;
    let h = art.horizon as i64;
    let lead = |k: i64| -> (f64, f64) {
        *forecasts
            .get(&(t, t + 3600 * k))
            .unwrap_or_else(|| panic!("no forecast issued {} for lead {k}", format_utc(t)))
    };
    let temp_c: Vec<f64> = (0..h).map(|k| lead(k).0).collect();
    let okta: Vec<f64> = (0..h).map(|k| lead(k).1).collect();
    let kind = day_input(i);
    let mut req = json!({"id": i, "time_utc": format_utc(t), "forecast": {"temp_c": temp_c}});
    if kind.cloud() {
        req["forecast"]["cloud_okta"] = json!(okta);
    } else {
        let ghi: Vec<f64> = (0..h)
            .map(|k| {
                ghi_from_cloud_w_m2(
                    t + 3600 * k,
                    okta[k as usize],
                    art.site.latitude_deg,
                    art.site.longitude_deg,
                )
            })
            .collect();
        req["forecast"]["ghi_w_m2"] = json!(ghi);
    }
    // Sensors to 0.01 K.
    if kind.air_only() {
        req["air_c"] = json!(round_01(x[0]));
    } else {
        req["state_c"] = json!(x.iter().map(|&v| round_01(v)).collect::<Vec<_>>());
    }
    // The default mode on odd hours, named on even ones.
    if i % 2 == 0 {
        req["mode"] = json!("ddrmpc");
    }
    req
}

/// Record the day in closed loop: the plant (the artifact's model) starts
/// with every node at 20 °C and is driven by the observed weather and the
/// heating `ddrmpc-online` answers, one request at a time.
fn record_day(f: &Fitted) -> Vec<String> {
    let forecasts = day_forecasts(&f.work);
    let observed = day_observations(&f.work);
    let mut child = online(&["--artifact", f.path.to_str().unwrap()])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn ddrmpc-online");
    let mut stdin = child.stdin.take().unwrap();
    let mut stdout = BufReader::new(child.stdout.take().unwrap());
    let mut x = vec![20.0; f.artifact.model.n_states()];
    let mut lines = Vec::new();
    for i in 0..DAY_HOURS {
        let line = day_request(i, &f.artifact, &x, &forecasts).to_string();
        writeln!(stdin, "{line}").unwrap();
        let mut answer = String::new();
        stdout.read_line(&mut answer).unwrap();
        let answer: Value = serde_json::from_str(&answer).unwrap();
        let heating_w = num(&answer, "heating_w");
        let t = day_start_utc() + 3600 * i as i64;
        let (temp_c, ghi_w_m2) = observed[&t];
        x = plant_step(&f.artifact, &x, heating_w, ghi_w_m2, temp_c);
        lines.push(line);
    }
    drop(stdin);
    assert!(wait_or_kill(&mut child, TIMEOUT).success());
    lines
}

/// The committed day; `regenerate` (the day test, when
/// `DDRMPC_E2E_REGENERATE` is set) writes it afresh first. Its times, forecasts and input kinds must be those of the fitted site
/// data; the states are the recording's (they depend on the controller).
fn day_lines(f: &Fitted, regenerate: bool) -> Vec<String> {
    let path = workspace_root().join(DAY_FIXTURE);
    if regenerate {
        std::fs::write(&path, joined(&record_day(f))).unwrap();
    }
    let body = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let lines: Vec<String> = body.lines().map(String::from).collect();
    assert_eq!(lines.len(), DAY_HOURS, "{}", path.display());
    let forecasts = day_forecasts(&f.work);
    for (i, line) in lines.iter().enumerate() {
        let req: Value = serde_json::from_str(line).unwrap();
        let x: Vec<f64> = match &req["state_c"] {
            Value::Array(_) => f64s(&req, "state_c"),
            _ => vec![num(&req, "air_c"); f.artifact.model.n_states()],
        };
        let expected = day_request(i, &f.artifact, &x, &forecasts);
        let kind = day_input(i);
        assert_eq!(req["time_utc"], expected["time_utc"], "{DAY_FIXTURE} line {}", i + 1);
        assert_eq!(req["id"], json!(i));
        assert_eq!(req.get("air_c").is_some(), kind.air_only(), "line {}", i + 1);
        for key in ["temp_c", "cloud_okta", "ghi_w_m2"] {
            let given = !req["forecast"][key].is_null();
            assert_eq!(
                given,
                !expected["forecast"][key].is_null(),
                "{DAY_FIXTURE} line {}: forecast.{key}",
                i + 1
            );
            if !given {
                continue;
            }
            let (got, want) = (f64s(&req["forecast"], key), f64s(&expected["forecast"], key));
            assert_eq!(got.len(), want.len(), "{DAY_FIXTURE} line {}: forecast.{key}", i + 1);
            for (g, w) in got.iter().zip(&want) {
                assert!(
                    (g - w).abs() <= 1e-9 * w.abs().max(1.0),
                    "{DAY_FIXTURE} line {} forecast.{key}: {g} but the site data give {w} \
                     (stale fixture? see tests/fixtures/PROVENANCE.md to regenerate)",
                    i + 1
                );
            }
        }
    }
    lines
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

// ---------------------------------------------------------------------------
// Artifact faults: refused before serving, with encoding.rs's exit codes.

/// One refused artifact: what was done to it, its path, the documented exit
/// code and a word its message must contain.
struct Fault {
    what: String,
    path: PathBuf,
    code: i32,
    says: &'static str,
}

/// The controller must exit with `fault.code`, say why on stderr naming the
/// file, and write nothing on stdout, although a valid request waits on stdin.
fn assert_refused(fault: &Fault, request: &str) {
    let out = serve(&fault.path, &[], format!("{request}\n").into_bytes());
    let ctx = format!("{}: {}", fault.what, text(&out));
    assert_eq!(out.status.code(), Some(fault.code), "{ctx}");
    assert!(out.stdout.is_empty(), "nothing on stdout: {ctx}");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains(&fault.path.display().to_string()),
        "the file is named: {ctx}"
    );
    assert!(
        stderr.to_lowercase().contains(fault.says),
        "the reason {:?} is given: {ctx}",
        fault.says
    );
    assert!(!stderr.contains("panicked"), "{ctx}");
}

/// The header with the payload length replaced and the checksum kept.
fn with_len(bytes: &[u8], len: u64) -> Vec<u8> {
    let mut b = bytes.to_vec();
    b[12..20].copy_from_slice(&len.to_le_bytes());
    b
}

/// encoding.rs's header layout, by hand: the exit code for `bytes` (a valid
/// artifact) with byte `pos` XOR 0x01.
fn flipped_code(bytes: &[u8], pos: usize) -> i32 {
    let payload_len = (bytes.len() - HEADER_BYTES) as u64;
    match pos {
        0..=7 => 13,
        8..=11 => 14,
        12..=19 => {
            let mut len = payload_len.to_le_bytes();
            len[pos - 12] ^= 0x01;
            let len = u64::from_le_bytes(len);
            if len > MAX_PAYLOAD_BYTES {
                15
            } else if len > payload_len {
                12
            } else {
                18
            }
        }
        _ => 16,
    }
}

#[test]
fn damaged_artifacts_exit_with_their_documented_codes() {
    let f = fitted();
    let dir = tempfile::tempdir().unwrap();
    let good = std::fs::read(&f.path).unwrap();
    let request = day_lines(&f, false)[6].clone();
    // The good file is served: the faults below are the only difference.
    let out = serve(&f.path, &[], format!("{request}\n").into_bytes());
    assert!(out.status.success() && answers(&out).len() == 1, "{}", text(&out));

    let mut faults = Vec::new();
    let mut file = |name: &str, bytes: Vec<u8>, code: i32, says: &'static str| {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        faults.push(Fault {
            what: name.to_string(),
            path,
            code,
            says,
        });
    };
    file("empty.ddrmpc", Vec::new(), 11, "empty");
    file("header-cut.ddrmpc", good[..30].to_vec(), 12, "truncated");
    file("payload-cut.ddrmpc", good[..good.len() - 100].to_vec(), 12, "truncated");
    file(
        "site.toml.ddrmpc",
        std::fs::read(workspace_root().join("data/sites/chicago-ohare.toml")).unwrap(),
        13,
        "magic",
    );
    let mut future = good.clone();
    future[8..12].copy_from_slice(&(FORMAT_VERSION + 1).to_le_bytes());
    file("future-version.ddrmpc", future, 14, "version");
    file("oversized.ddrmpc", with_len(&good, MAX_PAYLOAD_BYTES + 1), 15, "limit");
    let mut flipped = good.clone();
    let middle = HEADER_BYTES + (good.len() - HEADER_BYTES) / 2;
    flipped[middle] ^= 0x01;
    file("flipped.ddrmpc", flipped, 16, "checksum");
    // Garbage under a correct checksum: only the decoder can refuse it.
    let garbage = vec![0xff; 64];
    let mut undecodable = good[..HEADER_BYTES].to_vec();
    undecodable[12..20].copy_from_slice(&(garbage.len() as u64).to_le_bytes());
    undecodable[20..52].copy_from_slice(&encoding::sha256(&garbage));
    undecodable.extend_from_slice(&garbage);
    file("undecodable.ddrmpc", undecodable, 17, "decode");
    file(
        "trailing.ddrmpc",
        [good.clone(), b"extra".to_vec()].concat(),
        18,
        "trailing",
    );
    let mut inconsistent = f.artifact.clone();
    inconsistent.rmpc_sigma.pop();
    file("inconsistent.ddrmpc", encoding::encode(&inconsistent), 19, "rmpc_sigma");
    let mut non_finite = f.artifact.clone();
    non_finite.u_max_w = f64::NAN;
    file("non-finite.ddrmpc", encoding::encode(&non_finite), 20, "u_max_w");
    faults.push(Fault {
        what: "missing file".into(),
        path: dir.path().join("missing.ddrmpc"),
        code: 10,
        says: "no such file",
    });
    let sub = dir.path().join("a-directory.ddrmpc");
    std::fs::create_dir(&sub).unwrap();
    faults.push(Fault {
        what: "a directory".into(),
        path: sub,
        code: 10,
        says: "directory",
    });
    let mut codes: Vec<i32> = faults.iter().map(|f| f.code).collect();
    for fault in &faults {
        assert_refused(fault, &request);
    }
    // One code per kind of refusal (10 ... 20), apart from the file-level ones.
    codes.sort_unstable();
    codes.dedup();
    assert_eq!(codes, (10..=20).collect::<Vec<_>>());

    // One flipped bit anywhere: every header byte, and payload bytes spread
    // over the file including the last.
    let payload_positions = (HEADER_BYTES..good.len()).step_by((good.len() - HEADER_BYTES) / 24 + 1);
    for pos in (0..HEADER_BYTES).chain(payload_positions).chain([good.len() - 1]) {
        let mut bytes = good.clone();
        bytes[pos] ^= 0x01;
        let path = dir.path().join(format!("flip-{pos}.ddrmpc"));
        std::fs::write(&path, bytes).unwrap();
        let code = flipped_code(&good, pos);
        let says = match code {
            12 => "truncated",
            13 => "magic",
            14 => "version",
            15 => "limit",
            16 => "checksum",
            _ => "trailing",
        };
        assert_refused(
            &Fault {
                what: format!("byte {pos} flipped"),
                path,
                code,
                says,
            },
            &request,
        );
    }
}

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
// A retraining job killed while it runs.

/// `ddrmpc-train fit` onto an existing artifact, SIGKILLed at points spread
/// over its whole run (import, fit, calibration, the write itself): the
/// artifact at the path is always the previous one or the new one, whole,
/// and loads; the next fit completes normally.
#[test]
fn killed_retrain_leaves_the_previous_artifact_loadable() {
    let f = fitted();
    let old = std::fs::read(&f.path).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let site = workspace_root().join("data/sites/chicago-ohare.toml");
    let fit = |seed: &str, work: &Path, out: &Path| {
        let mut cmd = Command::new(binary("ddrmpc-train"));
        cmd.arg("fit")
            .arg("--site")
            .arg(&site)
            .args(["--max-train", "300", "--seed", seed, "--work"])
            .arg(work)
            .arg("-o")
            .arg(out)
            .current_dir(workspace_root())
            .stdout(Stdio::null())
            .stderr(Stdio::null());
        cmd
    };
    // The artifact the killed job would have written, and how long it takes.
    let reference = dir.path().join("reference.ddrmpc");
    let started = std::time::Instant::now();
    // One work directory for every fit: the artifact records the path of the
    // observations it was fitted on.
    let work = dir.path().join("work");
    let status = fit("8", &work, &reference).status().unwrap();
    let first = started.elapsed();
    assert!(status.success());
    // The kill points are fractions of a full run: take the faster of two
    // runs, so that one run slowed by a busy machine does not push them past
    // the end of the later ones.
    let started = std::time::Instant::now();
    assert!(fit("8", &work, &reference).status().unwrap().success());
    let full = first.min(started.elapsed());
    let new = std::fs::read(&reference).unwrap();
    assert_ne!(old, new, "seed 8 must give another artifact than seed 7");

    let target = dir.path().join("deployed.ddrmpc");
    std::fs::write(&target, &old).unwrap();
    let (mut killed, mut finished) = (0, 0);
    for i in 0..12u32 {
        // 0 %, 9 %, …, 100 % of a full run, then a little beyond.
        let delay = full.mul_f64(f64::from(i) / 11.0 * 1.05);
        let mut child = fit("8", &work, &target).spawn().unwrap();
        std::thread::sleep(delay);
        match child.try_wait().unwrap() {
            Some(status) => {
                assert!(status.success(), "the fit failed on its own: {status:?}");
                finished += 1;
            }
            None => {
                child.kill().unwrap();
                child.wait().unwrap();
                killed += 1;
            }
        }
        let now = std::fs::read(&target).unwrap();
        assert!(
            now == old || now == new,
            "kill {i} after {delay:?}: the artifact is neither the old nor the new one ({} bytes)",
            now.len()
        );
        encoding::load(&target).unwrap_or_else(|e| panic!("kill {i} after {delay:?}: {e}"));
        // Put the old one back for the next kill.
        std::fs::write(&target, &old).unwrap();
    }
    assert!(
        killed >= 6,
        "only {killed} of 12 fits were killed before they ended (full run {full:?})"
    );
    // The job run again after the kills completes and replaces the artifact.
    let status = fit("8", &work, &target).status().unwrap();
    assert!(status.success());
    assert_eq!(std::fs::read(&target).unwrap(), new);
    eprintln!("killed retrain: {killed} killed, {finished} finished on their own, full run {full:?}");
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
            "state_c[2] = 70.01 is outside",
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

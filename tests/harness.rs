//! Shared set-up of the end-to-end tests: an artifact fitted by the real
//! `ddrmpc-train fit` on the Chicago O'Hare site, the controller run as a
//! process, its answers read, and the recorded winter day's requests
//! (`tests/fixtures/`, see its PROVENANCE.md).

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::Duration;

use crate::soak::plant_step;
use crate::{binary, run_with_timeout, wait_or_kill, workspace_root};
use ddrmpc_online::artifact::{Artifact, ValidArtifact};
use ddrmpc_online::encoding;
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

/// Far above any run here (a day of requests takes about a second).
pub const TIMEOUT: Duration = Duration::from_secs(60);
/// The recorded day, relative to the workspace root.
pub const DAY_FIXTURE: &str = "tests/fixtures/chicago-2017-01-05.jsonl";
/// 2017-01-05 00:00 local standard time at Chicago (UTC−6).
pub const DAY_START_UTC: &str = "2017-01-05T06:00:00Z";
pub const DAY_HOURS: usize = 24;
/// Set to rewrite the day fixture from the fitted site data (see PROVENANCE.md).
pub const REGENERATE_ENV: &str = "DDRMPC_E2E_REGENERATE";
/// ARCHITECTURE §8: 25 °C when the local standard-time hour is in [6, 22), else 18 °C.
pub const DAY_FLOOR_C: f64 = 25.0;
pub const NIGHT_FLOOR_C: f64 = 18.0;
/// Chicago's standard-time offset (data/sites/chicago-ohare.toml).
pub const UTC_OFFSET_H: i64 = -6;
/// Worst-case air may sit this far under its floor on an `optimal` step
/// (the LP's feasibility tolerance) [K].
pub const FLOOR_TOL_K: f64 = 1e-6;
/// Heating of the same request answered twice [W]: both answers are exact
/// optima of the same LP, but the controller starts each hour's piece
/// generation from the slots its last hour left, so the interior point may
/// end at another point of the optimal face; 1 mW is 7·10⁻⁹ of these
/// answers (clarabel's tolerances are 10⁻⁸ relative), and any state leaking
/// between modes or hours would move them by watts or more.
pub const SAME_HEATING_TOL_W: f64 = 1e-3;

// ---------------------------------------------------------------------------
// Shared set-up: a fitted artifact, running the controller, reading answers.

/// An artifact fitted by `ddrmpc-train fit` into a temporary directory, with
/// the observations and forecasts the fit imported into `work`.
pub struct Fitted {
    pub _dir: tempfile::TempDir,
    pub path: PathBuf,
    pub work: PathBuf,
    pub artifact: ValidArtifact,
}

pub fn fitted() -> Fitted {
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

pub fn text(out: &Output) -> String {
    format!(
        "status: {:?}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

pub fn online(args: &[&str]) -> Command {
    let mut cmd = Command::new(binary("ddrmpc-online"));
    cmd.args(args).current_dir(workspace_root());
    cmd
}

/// `ddrmpc-online --artifact PATH EXTRA…` fed `input`.
pub fn serve(artifact: &Path, extra: &[&str], input: Vec<u8>) -> Output {
    let mut cmd = online(&["--artifact", artifact.to_str().expect("UTF-8 path")]);
    cmd.args(extra);
    run_with_timeout(cmd, input, TIMEOUT)
}

/// Every stdout line as JSON; each line must end in `\n` and be valid JSON.
pub fn answers(out: &Output) -> Vec<Value> {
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

pub fn joined(lines: &[String]) -> Vec<u8> {
    lines.iter().flat_map(|l| format!("{l}\n").into_bytes()).collect()
}

pub fn f64s(v: &Value, key: &str) -> Vec<f64> {
    v[key]
        .as_array()
        .unwrap_or_else(|| panic!("{key} is not an array in {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap_or_else(|| panic!("{key} has a non-number in {v}")))
        .collect()
}

pub fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

/// ARCHITECTURE §8's floor at the hour starting at `t_utc`, by hand.
pub fn floor_c(t_utc: i64) -> f64 {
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
pub enum DayInput {
    AirCloud,
    StateGhi,
    AirGhi,
    StateCloud,
}

pub fn day_input(i: usize) -> DayInput {
    match i / 6 {
        0 => DayInput::AirCloud,
        1 => DayInput::StateGhi,
        2 => DayInput::AirGhi,
        _ => DayInput::StateCloud,
    }
}

impl DayInput {
    pub fn air_only(self) -> bool {
        matches!(self, DayInput::AirCloud | DayInput::AirGhi)
    }

    pub fn cloud(self) -> bool {
        matches!(self, DayInput::AirCloud | DayInput::StateCloud)
    }
}

pub fn day_start_utc() -> i64 {
    parse_utc(DAY_START_UTC).unwrap()
}

/// (temp_c, cloud_okta) of the forecast issued at each day hour, by
/// (issue, valid) time, from the forecast archive `ddrmpc-train fit` wrote.
pub fn day_forecasts(work: &Path) -> HashMap<(i64, i64), (f64, f64)> {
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
pub fn day_observations(work: &Path) -> HashMap<i64, (f64, f64)> {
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

pub fn round_01(x: f64) -> f64 {
    (x * 100.0).round() / 100.0
}

/// The request for day hour `i` with plant state `x` and the archive's forecast.
pub fn day_request(i: usize, art: &Artifact, x: &[f64], forecasts: &HashMap<(i64, i64), (f64, f64)>) -> Value {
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
pub fn record_day(f: &Fitted) -> Vec<String> {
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

/// The committed day. `regenerate` (the day test, when
/// `DDRMPC_E2E_REGENERATE` is set) records it afresh, writes it and fails:
/// a test that compared the controller with a day it had just recorded from
/// that controller would pass whatever the controller did. Its times,
/// forecasts and input kinds must be those of the fitted site data; the
/// states are the recording's (they depend on the controller).
pub fn day_lines(f: &Fitted, regenerate: bool) -> Vec<String> {
    let path = workspace_root().join(DAY_FIXTURE);
    if regenerate {
        std::fs::write(&path, joined(&record_day(f))).unwrap();
        panic!(
            "{} recorded afresh: review and commit it, then run again without {REGENERATE_ENV}",
            path.display()
        );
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

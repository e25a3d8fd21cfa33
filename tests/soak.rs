//! Soak of the frozen controller: a real season of forecasts replayed hour by
//! hour in closed loop through `ddrmpc-online`'s JSON Lines protocol, in a
//! loop, with malformed lines mixed in. Every valid line must get an answer
//! and every malformed one an error line; the controller's resident memory
//! is sampled from `/proc` as it goes, and every answer's latency (request
//! written → answer read) is recorded.
//!
//! The season comes from the work directory of `ddrmpc-train fit --work DIR`
//! (`observations.csv`, `forecasts.csv`). The plant is the artifact's own
//! model driven by the observed weather and the answered heating. Each pass
//! through the replayed hours is shifted later than the one before by the
//! smallest multiple of 364 days (whole weeks) beyond their span, so time
//! never goes back; the sun at the same hour moves by a day or two.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Instant;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

/// Air temperature the vents hold the replayed greenhouse under [°C]: the
/// data run through summer, when an unvented house would pass 70 °C.
const VENT_C: f64 = 35.0;
/// Passes through the season are shifted by multiples of this [s]: 52 weeks.
const PASS_UNIT_S: i64 = 364 * 86_400;

#[derive(Debug, Clone)]
pub struct SoakOptions {
    /// The `ddrmpc-online` binary.
    pub online: PathBuf,
    pub artifact: PathBuf,
    /// A `ddrmpc-train fit --work` directory.
    pub work: PathBuf,
    /// Lines to send in all (valid and malformed).
    pub requests: usize,
    /// One line in this many is malformed (100: 1 %); 0 for none.
    pub malformed_every: usize,
    /// Modes to rotate through, one per request (`"rmpc:3"` for RMPC with Ω = 3);
    /// empty for the default mode.
    pub modes: Vec<String>,
    /// Resident memory is sampled every this many lines.
    pub rss_every: usize,
    /// Replay only the first N hours of the work directory's data (0: all).
    pub season_hours: usize,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct SoakReport {
    pub requests: usize,
    pub valid: usize,
    pub malformed: usize,
    pub answered: usize,
    pub errors_for_valid: usize,
    pub answers_for_malformed: usize,
    pub statuses: HashMap<String, usize>,
    /// After the first answer [KiB].
    pub rss_start_kib: u64,
    /// After a tenth of the lines, when every controller is built [KiB].
    pub rss_warm_kib: u64,
    pub rss_end_kib: u64,
    pub rss_max_kib: u64,
    pub latency_median_ms: f64,
    pub latency_p99_ms: f64,
    pub latency_max_ms: f64,
    pub wall_s: f64,
    pub exit_ok: bool,
    /// Complete passes through the replayed hours.
    pub passes: i64,
    /// The first error answer to a valid line, if any.
    pub first_error: Option<String>,
}

impl std::fmt::Display for SoakReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "lines {} ({} valid, {} malformed) in {:.1} s",
            self.requests, self.valid, self.malformed, self.wall_s
        )?;
        writeln!(
            f,
            "answers {}; valid lines answered with an error {}; malformed lines answered without one {}",
            self.answered, self.errors_for_valid, self.answers_for_malformed
        )?;
        if let Some(e) = &self.first_error {
            writeln!(f, "first error for a valid line: {e}")?;
        }
        let mut st: Vec<_> = self.statuses.iter().collect();
        st.sort();
        writeln!(f, "statuses {st:?}")?;
        writeln!(
            f,
            "RSS start {} KiB, warm {} KiB, end {} KiB, max {} KiB",
            self.rss_start_kib, self.rss_warm_kib, self.rss_end_kib, self.rss_max_kib
        )?;
        write!(
            f,
            "{} passes; latency median {:.3} ms, p99 {:.3} ms, max {:.3} ms; exit {}",
            self.passes,
            self.latency_median_ms,
            self.latency_p99_ms,
            self.latency_max_ms,
            if self.exit_ok { "0" } else { "non-zero" }
        )
    }
}

/// One decision hour of the season: forecasts and what happened.
struct SeasonHour {
    t_utc: i64,
    temp_c: Vec<f64>,
    cloud_okta: Vec<f64>,
    observed_temp_c: f64,
    observed_ghi_w_m2: f64,
}

fn read_csv(path: &Path) -> Result<Vec<Vec<String>>, String> {
    let body = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(body
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(String::from).collect())
        .collect())
}

fn num(path: &Path, row: usize, field: &str) -> Result<f64, String> {
    field
        .parse()
        .map_err(|e| format!("{}: line {}: {field:?}: {e}", path.display(), row + 2))
}

fn time(path: &Path, row: usize, field: &str) -> Result<i64, String> {
    parse_utc(field).map_err(|e| format!("{}: line {}: {e}", path.display(), row + 2))
}

fn season(work: &Path, h: usize) -> Result<Vec<SeasonHour>, String> {
    let obs_path = work.join("observations.csv");
    let mut observed: HashMap<i64, (f64, f64)> = HashMap::new();
    for (i, f) in read_csv(&obs_path)?.iter().enumerate() {
        observed.insert(
            time(&obs_path, i, &f[0])?,
            (num(&obs_path, i, &f[1])?, num(&obs_path, i, &f[3])?),
        );
    }
    let fc_path = work.join("forecasts.csv");
    let mut leads: HashMap<i64, Vec<(i64, f64, f64)>> = HashMap::new();
    for (i, f) in read_csv(&fc_path)?.iter().enumerate() {
        let issue = time(&fc_path, i, &f[0])?;
        let valid = time(&fc_path, i, &f[1])?;
        leads
            .entry(issue)
            .or_default()
            .push((valid - issue, num(&fc_path, i, &f[2])?, num(&fc_path, i, &f[3])?));
    }
    let mut out: Vec<SeasonHour> = leads
        .into_iter()
        .filter_map(|(t, mut l)| {
            l.sort_by_key(|x| x.0);
            let complete = l.len() >= h && (0..h).all(|k| l[k].0 == 3600 * k as i64);
            let &(temp, ghi) = observed.get(&t)?;
            complete.then(|| SeasonHour {
                t_utc: t,
                temp_c: l[..h].iter().map(|x| x.1).collect(),
                cloud_okta: l[..h].iter().map(|x| x.2).collect(),
                observed_temp_c: temp,
                observed_ghi_w_m2: ghi,
            })
        })
        .collect();
    out.sort_by_key(|s| s.t_utc);
    if out.is_empty() {
        return Err(format!(
            "{}: no hour with {h} forecast leads and an observation",
            work.display()
        ));
    }
    Ok(out)
}

/// x⁺ = A x + B_u u + B_v v written out from the artifact's matrices, v in
/// the model's named order (the ground at the site's ground temperature).
pub fn plant_step(art: &Artifact, x: &[f64], heating_w: f64, solar_w_m2: f64, ambient_c: f64) -> Vec<f64> {
    let m = &art.model;
    let v: Vec<f64> = m
        .disturbances
        .iter()
        .map(|name| match name.as_str() {
            "solar" => solar_w_m2,
            "ambient" => ambient_c,
            _ => art.site.ground_c,
        })
        .collect();
    (0..x.len())
        .map(|i| {
            let ax: f64 = m.a[i].iter().zip(x).map(|(a, x)| a * x).sum();
            let bv: f64 = m.b_v[i].iter().zip(&v).map(|(b, v)| b * v).sum();
            ax + m.b_u[i] * heating_w + bv
        })
        .collect()
}

/// The kinds of malformed line, each answered with an error by the protocol.
fn malformed(kind: usize, t_utc: i64, h: usize) -> Vec<u8> {
    let t = format_utc(t_utc);
    let temps = vec![0.0; h];
    let line = match kind % 10 {
        0 => "{\"time_utc\": \"".to_string() + &t,
        1 => json!({"time_utc": t, "state_c": [20.0], "forecast": {"temp_c": temps, "cloud_okta": temps}}).to_string(),
        2 => json!({"time_utc": t, "air_c": 20.0, "forecast": {"temp_c": vec![0.0; h + 1], "cloud_okta": temps}})
            .to_string(),
        3 => format!("{{\"time_utc\": \"{t}\", \"air_c\": NaN, \"forecast\": {{\"temp_c\": {temps:?}, \"cloud_okta\": {temps:?}}}}}"),
        4 => json!({"time_utc": t, "air_c": -300.0, "forecast": {"temp_c": temps, "cloud_okta": temps}}).to_string(),
        5 => json!({"time_utc": t, "air_c": 20.0, "forecast": {"temp_c": temps, "cloud_okta": vec![20.0; h]}})
            .to_string(),
        6 => json!({"time_utc": format_utc(t_utc - 7 * 86_400), "air_c": 20.0,
                    "forecast": {"temp_c": temps, "cloud_okta": temps}})
        .to_string(),
        7 => json!({"air_c": 20.0, "forecast": {"temp_c": temps, "cloud_okta": temps}}).to_string(),
        8 => json!({"time_utc": t, "air_c": 20.0, "forecast": {"temp_c": temps, "cloud_okta": temps}, "mode": "pid"})
            .to_string(),
        _ => return b"\xff\xfe not text \x00".to_vec(),
    };
    line.into_bytes()
}

fn rss_kib(pid: u32) -> u64 {
    std::fs::read_to_string(format!("/proc/{pid}/status"))
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("VmRSS:"))
                .and_then(|l| l.split_whitespace().nth(1).and_then(|v| v.parse().ok()))
        })
        .unwrap_or(0)
}

fn mode_fields(mode: &str) -> Value {
    match mode.split_once(':') {
        Some((m, omega)) => json!({"mode": m, "omega": omega.parse::<f64>().unwrap_or(0.0)}),
        None => json!({"mode": mode}),
    }
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * p).round() as usize;
    sorted[i]
}

/// Run the soak; an `Err` means the run itself could not go on (no answer, a
/// line that is not JSON), not a counted failure.
pub fn run_soak(opts: &SoakOptions) -> Result<SoakReport, String> {
    let art = ddrmpc_online::encoding::load(&opts.artifact).map_err(|e| e.to_string())?;
    let h = art.horizon;
    let mut hours = season(&opts.work, h)?;
    if opts.season_hours > 0 {
        hours.truncate(opts.season_hours);
    }
    let span_s = hours.last().map_or(0, |l| l.t_utc) - hours[0].t_utc + 3600;
    let pass_shift_s = (span_s + PASS_UNIT_S - 1) / PASS_UNIT_S * PASS_UNIT_S;
    let mut child = Command::new(&opts.online)
        .arg("--artifact")
        .arg(&opts.artifact)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", opts.online.display()))?;
    let pid = child.id();
    let mut stdin = child.stdin.take().expect("piped stdin");
    let mut stdout = BufReader::new(child.stdout.take().expect("piped stdout"));
    let start = Instant::now();
    let mut x: Vec<f64> = vec![20.0; art.model.n_states()];
    let mut latencies = Vec::with_capacity(opts.requests);
    let mut report = SoakReport {
        requests: 0,
        valid: 0,
        malformed: 0,
        answered: 0,
        errors_for_valid: 0,
        answers_for_malformed: 0,
        statuses: HashMap::new(),
        rss_start_kib: 0,
        rss_warm_kib: 0,
        rss_end_kib: 0,
        rss_max_kib: 0,
        latency_median_ms: f64::NAN,
        latency_p99_ms: f64::NAN,
        latency_max_ms: f64::NAN,
        wall_s: 0.0,
        exit_ok: false,
        passes: 0,
        first_error: None,
    };
    let mut answer = String::new();
    let (mut hour_i, mut pass) = (0usize, 0i64);
    for line_no in 0..opts.requests {
        let s = &hours[hour_i];
        let t = s.t_utc + pass * pass_shift_s;
        let bad = opts.malformed_every > 0 && line_no % opts.malformed_every == opts.malformed_every - 1;
        let mut bytes = if bad {
            malformed(line_no / opts.malformed_every, t, h)
        } else {
            let mut req = json!({"id": line_no, "time_utc": format_utc(t),
                                 "forecast": {"temp_c": s.temp_c, "cloud_okta": s.cloud_okta}});
            // Half the days give the full state, half the air only (Kalman).
            if (t / 86_400) % 2 == 0 {
                req["state_c"] = json!(x.iter().map(|v| (v * 100.0).round() / 100.0).collect::<Vec<_>>());
            } else {
                req["air_c"] = json!((x[0] * 100.0).round() / 100.0);
            }
            if !opts.modes.is_empty() {
                let fields = mode_fields(&opts.modes[line_no % opts.modes.len()]);
                for (k, v) in fields.as_object().expect("object") {
                    req[k] = v.clone();
                }
            }
            req.to_string().into_bytes()
        };
        bytes.push(b'\n');
        let sent = Instant::now();
        stdin
            .write_all(&bytes)
            .and_then(|_| stdin.flush())
            .map_err(|e| format!("line {}: cannot write to the controller: {e}", line_no + 1))?;
        answer.clear();
        let n = stdout
            .read_line(&mut answer)
            .map_err(|e| format!("line {}: cannot read the answer: {e}", line_no + 1))?;
        latencies.push(sent.elapsed().as_secs_f64() * 1e3);
        if n == 0 {
            return Err(format!("line {}: the controller closed its output", line_no + 1));
        }
        let v: Value = serde_json::from_str(&answer)
            .map_err(|e| format!("line {}: answer {answer:?} is not JSON: {e}", line_no + 1))?;
        report.requests += 1;
        report.answered += 1;
        let is_error = v.get("error").is_some();
        if bad {
            report.malformed += 1;
            report.answers_for_malformed += usize::from(!is_error);
        } else {
            report.valid += 1;
            let heating = if is_error {
                report.errors_for_valid += 1;
                if report.first_error.is_none() {
                    report.first_error = Some(format!("line {}: {}", line_no + 1, answer.trim()));
                }
                // The hour goes by all the same, unheated.
                0.0
            } else {
                let status = v["status"].as_str().unwrap_or("?").to_string();
                *report.statuses.entry(status).or_default() += 1;
                v["heating_w"].as_f64().unwrap_or(0.0)
            };
            x = plant_step(&art, &x, heating, s.observed_ghi_w_m2, s.observed_temp_c);
            // Vents hold the air at or below VENT_C (ARCHITECTURE §8's plant).
            x[0] = x[0].min(VENT_C);
            hour_i += 1;
            if hour_i == hours.len() {
                hour_i = 0;
                pass += 1;
                x = vec![20.0; art.model.n_states()];
            }
        }
        if line_no == 0 {
            report.rss_start_kib = rss_kib(pid);
        }
        if line_no == opts.requests / 10 {
            report.rss_warm_kib = rss_kib(pid);
        }
        if opts.rss_every > 0 && line_no % opts.rss_every == 0 {
            report.rss_max_kib = report.rss_max_kib.max(rss_kib(pid));
        }
    }
    report.rss_end_kib = rss_kib(pid);
    report.rss_max_kib = report.rss_max_kib.max(report.rss_end_kib);
    drop(stdin);
    let mut rest = String::new();
    let _ = std::io::Read::read_to_string(&mut stdout, &mut rest);
    if !rest.trim().is_empty() {
        return Err(format!("answers beyond the last request: {rest:?}"));
    }
    report.exit_ok = child.wait().map(|s| s.success()).unwrap_or(false);
    report.passes = pass;
    report.wall_s = start.elapsed().as_secs_f64();
    latencies.sort_by(f64::total_cmp);
    report.latency_median_ms = percentile(&latencies, 0.5);
    report.latency_p99_ms = percentile(&latencies, 0.99);
    report.latency_max_ms = latencies.last().copied().unwrap_or(f64::NAN);
    Ok(report)
}

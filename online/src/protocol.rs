//! The controller's JSON Lines protocol (ARCHITECTURE §7): one request per line
//! on the input, one response line per request on the output, flushed.
//!
//! Request (an object; unknown keys are refused):
//! ```text
//! {"time_utc": "2017-01-05T13:00:00Z",          on the hour, never going back
//!  "state_c": [air, floor, roof, wall]  |  "air_c": 12.3,      exactly one
//!  "forecast": {"temp_c": [H], "cloud_okta": [H] | "ghi_w_m2": [H]},
//!  "measured_ghi_w_m2": 312.0,                    optional: mean GHI over [t−1, t)
//!  "measured_temp_c": -3.1,                       optional: ambient reading of t−1
//!  "mode": "ddrmpc" | "ddrmpc-lead" | "ddrmpc-lead-cs" | "ddrmpc-regime"
//!        | "cempc" | "rmpc",                      optional, default "ddrmpc"
//!  "omega": 6,                                    with "rmpc" only, in [0, 100]
//!  "id": anything}                                optional, echoed back
//! ```
//! The six mode names are those of [`crate::mode`]'s table ([`Mode::name`],
//! [`Mode::from_name`]), which this module reads rather than spelling them.
//! With a post-processing in the artifact ([`crate::mos`]) the forecast is
//! the provider's and the step plans with its post-processed version, each
//! variable whose measurement the request gives; the answer's `"forecast"`
//! says which (`"post-processed"`, or which variable stayed the provider's
//! and why).
//! Forecast lead k (0..H−1) is the hour starting at t + k·Δt; with
//! `cloud_okta` its irradiance is Kasten–Czeplak for that hour at the
//! artifact's site. Floors are the artifact's schedule at t + k·Δt, k = 1..H.
//! Ranges: temperatures in [−60, 70] °C, okta in [0, 8], GHI in [0, 1500] W/m².
//!
//! Response: `{"id"?, "heating_w", "status": "optimal"|"soft"|"fallback",
//! "predicted_air_c": [H], "worst_case_air_c": [H], "solve_ms", "iterations",
//! "artifact": {"sha256", "created_at_utc"}}`,
//! plus `"estimator": "initialised"|"predicted"|"repeated"` for `air_c`
//! requests, plus with `--explain` `"policy": {"h": [H] W, "M": H × 2H}`
//! (`M[j][2i]` W per K of ambient error at lead i, `M[j][2i+1]` W per W/m²
//! of solar error) and the `state_c`, `floors_c` and `forecast_ghi_w_m2` the
//! step used. A request that cannot be served gets
//! `{"id"?, "error": "…", "artifact": {…}}` naming the field; the server
//! keeps going.
//!
//! `"artifact"` ([`ArtifactId`]) says which artifact decided: `"sha256"` is
//! the first 16 hex digits of the SHA-256 of the artifact file's bytes
//! (`sha256sum FILE | cut -c1-16`), `"created_at_utc"` its provenance's
//! creation time. Every line carries it, errors included, since a served
//! artifact can be replaced while the server runs ([`crate::reload`]: the
//! binary checks the file's metadata before each request and on SIGHUP,
//! loads and validates a new file completely, and swaps only then; a file it
//! refuses leaves the old artifact answering).
//!
//! State. With `air_c` the other nodes come from the steady-state Kalman
//! predictor of [`crate::estimator`], which needs consecutive hours: a request
//! exactly Δt after the previous one advances it; the same hour again reuses
//! its prediction; any other gap re-initialises it (all nodes = the measured
//! air; logged on stderr, `"estimator": "initialised"`). A `state_c` request
//! gives the filter the exact state. Requests with a time before the latest
//! accepted one are refused whatever they carry.
//!
//! One controller per mode (and per Ω for RMPC) is built on first use and kept,
//! so its LP is built once. A panic inside a step is caught and answered with
//! the safe rule (status `fallback`); that controller is then rebuilt.
//!
//! Lines longer than [`MAX_LINE_BYTES`] are answered with an error and skipped
//! without being held in memory. Blank lines are ignored.

use std::io::{self, BufRead, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};

use serde::Serialize;
use serde_json::{Map, Value};

use crate::artifact::Artifact;
use crate::encoding::{encode, hex, sha256, Loaded};
use crate::estimator::{EstimateKind, StateEstimator};
use crate::mode::Mode;
use crate::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use crate::mos::{Applied, Measured};
use crate::policy::Policy;
use crate::solar::ghi_from_cloud_w_m2;
use crate::step::{Controller, ControllerOptions, StepInput, StepOutput, FALLBACK_MARGIN_K};
use crate::time::{format_utc, parse_utc};

/// Longest request line served [bytes]: an H = 48 request is under 2 KiB.
pub const MAX_LINE_BYTES: usize = 64 * 1024;
/// Accepted temperature range [°C] (air, nodes, forecast ambient).
pub const TEMP_RANGE_C: (f64, f64) = (-60.0, 70.0);
pub const OKTA_RANGE: (f64, f64) = (0.0, 8.0);
pub const GHI_RANGE_W_M2: (f64, f64) = (0.0, 1500.0);
pub const OMEGA_RANGE: (f64, f64) = (0.0, 100.0);
/// Marks a number too large for f64 that [`quote_huge_numbers`] turned into
/// a string, so the field check can say it is out of range. It starts with
/// a control character no JSON text can put into a string unescaped.
const OUT_OF_RANGE_PREFIX: &str = "\u{1}out-of-range number ";

const REQUEST_KEYS: [&str; 9] = [
    "time_utc",
    "state_c",
    "air_c",
    "forecast",
    "measured_ghi_w_m2",
    "measured_temp_c",
    "mode",
    "omega",
    "id",
];
const FORECAST_KEYS: [&str; 3] = ["temp_c", "cloud_okta", "ghi_w_m2"];

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeOptions {
    /// Add the policy and the step's inputs to every response.
    pub explain: bool,
    pub controller: ControllerOptions,
    /// Longest line served [bytes].
    pub max_line_bytes: usize,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions {
            explain: false,
            controller: ControllerOptions::default(),
            max_line_bytes: MAX_LINE_BYTES,
        }
    }
}

/// How serving ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ServeEnd {
    /// End of input.
    Eof,
    /// The reader of the output went away (broken pipe).
    OutputClosed,
}

/// Counts of one serving session.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ServeStats {
    pub answered: u64,
    pub errors: u64,
}

/// A mode as the cache key of its controller: its name, and Ω by its bits
/// (equal Ω, same LP).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct ModeKey(&'static str, u64);

impl ModeKey {
    fn of(mode: Mode) -> ModeKey {
        match mode {
            Mode::Rmpc { omega } => ModeKey(mode.name(), omega.to_bits()),
            _ => ModeKey(mode.name(), 0),
        }
    }
}

/// A validated request.
#[derive(Debug, Clone, PartialEq)]
struct Request {
    time_utc: i64,
    state: StateGiven,
    forecast_ambient_c: Vec<f64>,
    forecast_solar_w_m2: Vec<f64>,
    measured: Measured,
    mode: Mode,
}

#[derive(Debug, Clone, PartialEq)]
enum StateGiven {
    Full(Vec<f64>),
    Air(f64),
}

#[derive(Serialize)]
struct Answer<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<&'a Value>,
    heating_w: f64,
    status: &'static str,
    predicted_air_c: &'a [f64],
    worst_case_air_c: &'a [f64],
    solve_ms: f64,
    iterations: u32,
    /// Which artifact decided.
    artifact: &'a ArtifactId,
    #[serde(skip_serializing_if = "Option::is_none")]
    estimator: Option<&'static str>,
    /// With a post-processing in the artifact: which forecast the step used.
    #[serde(skip_serializing_if = "Option::is_none")]
    forecast: Option<String>,
    /// Mode `ddrmpc-regime`: the decision hour's regime.
    #[serde(skip_serializing_if = "Option::is_none")]
    regime: Option<&'static str>,
    /// Mode `ddrmpc-regime`: "own" when the regime's set decided, "pooled"
    /// when the regime had too few samples for one.
    #[serde(skip_serializing_if = "Option::is_none")]
    regime_set: Option<&'static str>,
    #[serde(skip_serializing_if = "Option::is_none")]
    policy: Option<PolicyAnswer<'a>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    state_c: Option<&'a [f64]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    floors_c: Option<&'a [f64]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    forecast_ghi_w_m2: Option<&'a [f64]>,
}

#[derive(Serialize)]
struct PolicyAnswer<'a> {
    h: &'a [f64],
    #[serde(rename = "M")]
    m: &'a [Vec<f64>],
}

#[derive(Serialize)]
struct ErrorAnswer<'a> {
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<&'a Value>,
    error: &'a str,
    artifact: &'a ArtifactId,
}

/// Hex digits of the file's SHA-256 an answer carries: 64 bits, plenty to
/// tell a site's artifacts apart, short enough to read in a log.
pub const ARTIFACT_ID_HEX: usize = 16;

/// The `"artifact"` of every answer: which artifact decided.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct ArtifactId {
    /// The first [`ARTIFACT_ID_HEX`] hex digits of the SHA-256 of the
    /// artifact file's bytes (header and payload).
    pub sha256: String,
    /// The artifact's `provenance.created_at_utc`.
    pub created_at_utc: String,
}

impl ArtifactId {
    pub fn new(file_sha256: &[u8; 32], artifact: &Artifact) -> ArtifactId {
        let mut sha256 = hex(file_sha256);
        sha256.truncate(ARTIFACT_ID_HEX);
        ArtifactId {
            sha256,
            created_at_utc: artifact.provenance.created_at_utc.clone(),
        }
    }
}

impl std::fmt::Display for ArtifactId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "artifact {} (created {})", self.sha256, self.created_at_utc)
    }
}

/// The controller behind the protocol: the artifact and its id, the
/// controllers built so far, the state estimator and the latest accepted time.
pub struct Server {
    artifact: Artifact,
    file_sha256: [u8; 32],
    id: ArtifactId,
    options: ServeOptions,
    controllers: Vec<(ModeKey, Controller)>,
    estimator: StateEstimator,
    latest_utc: Option<i64>,
    step_s: i64,
}

impl Server {
    /// A server for `artifact` as [`encode`] writes it: its id is the hash of
    /// those bytes, which is the file's when the file was written by
    /// `ddrmpc-train` (or [`encode`]). For a file read from disk use
    /// [`Server::from_loaded`], which hashes the bytes actually read.
    pub fn new(artifact: Artifact, options: ServeOptions) -> Server {
        let file_sha256 = sha256(&encode(&artifact));
        Server::from_loaded(Loaded { artifact, file_sha256 }, options)
    }

    /// A server for an artifact loaded by [`crate::encoding::load_identified`].
    pub fn from_loaded(loaded: Loaded, options: ServeOptions) -> Server {
        let Loaded { artifact, file_sha256 } = loaded;
        let estimator = StateEstimator::new(&artifact);
        let step_s = artifact.model.dt_s.round() as i64;
        Server {
            id: ArtifactId::new(&file_sha256, &artifact),
            artifact,
            file_sha256,
            options,
            controllers: Vec::new(),
            estimator,
            latest_utc: None,
            step_s,
        }
    }

    /// The artifact being served.
    pub fn artifact(&self) -> &Artifact {
        &self.artifact
    }

    /// Which artifact answers (the `"artifact"` of every line).
    pub fn artifact_id(&self) -> &ArtifactId {
        &self.id
    }

    /// The SHA-256 of the served artifact's file bytes.
    pub fn file_sha256(&self) -> &[u8; 32] {
        &self.file_sha256
    }

    pub fn options(&self) -> &ServeOptions {
        &self.options
    }

    /// A server for `new` that can take over from this one, built and
    /// checked before anything is swapped: `new` must keep what the clients'
    /// requests are shaped by (horizon, number of states, time step), and
    /// every controller this server has built — and the default mode's —
    /// must build from it; they are built here, so the first request after a
    /// swap does not find out. The state estimator restarts (the next `air_c`
    /// request initialises it, as at start-up); the latest accepted time
    /// carries over, so time still never goes back. `Err` says why `new`
    /// cannot serve in this one's place.
    pub fn replacement(&self, new: Loaded) -> Result<Server, String> {
        let (old_a, new_a) = (&self.artifact, &new.artifact);
        if new_a.horizon != old_a.horizon {
            return Err(format!(
                "incompatible: horizon H = {} where the serving artifact has H = {}, so the clients' requests \
                 (H forecast values) would all be refused; restart the controller to change the horizon",
                new_a.horizon, old_a.horizon
            ));
        }
        if new_a.model.n_states() != old_a.model.n_states() {
            return Err(format!(
                "incompatible: the model has {} states where the serving artifact's has {} (the length of \
                 state_c); restart the controller to change the model's structure",
                new_a.model.n_states(),
                old_a.model.n_states()
            ));
        }
        if new_a.model.dt_s != old_a.model.dt_s {
            return Err(format!(
                "incompatible: time step {} s where the serving artifact's is {} s; restart the controller \
                 to change it",
                new_a.model.dt_s, old_a.model.dt_s
            ));
        }
        let mut next = Server::from_loaded(new, self.options);
        let default = ModeKey::of(Mode::Ddrmpc);
        let mut modes: Vec<Mode> = vec![Mode::Ddrmpc];
        modes.extend(
            self.controllers
                .iter()
                .filter(|(k, _)| *k != default)
                .map(|(_, c)| c.mode()),
        );
        for mode in modes {
            next.controller_index(ModeKey::of(mode), mode)?;
        }
        next.latest_utc = self.latest_utc;
        Ok(next)
    }

    /// The response line (without newline) to one request line.
    pub fn respond(&mut self, line: &str) -> String {
        self.reply(line).0
    }

    /// The response line and whether it is an error answer.
    fn reply(&mut self, line: &str) -> (String, bool) {
        let value: Value = match serde_json::from_str(line) {
            Ok(v) => v,
            // serde_json refuses numbers beyond f64 (1e999) for the whole
            // line; quote them so the field check below can name the field.
            Err(e) if e.to_string().starts_with("number out of range") => {
                match serde_json::from_str(&quote_huge_numbers(line)) {
                    Ok(v) => v,
                    Err(_) => return (self.error_line(None, &format!("malformed JSON: {e}")), true),
                }
            }
            Err(e) => return (self.error_line(None, &format!("malformed JSON: {e}")), true),
        };
        let id = value.as_object().and_then(|o| o.get("id")).cloned();
        match self.answer(&value, id.as_ref()) {
            Ok(line) => (line, false),
            Err(msg) => (self.error_line(id.as_ref(), &msg), true),
        }
    }

    fn answer(&mut self, value: &Value, id: Option<&Value>) -> Result<String, String> {
        let mut req = parse_request(value, &self.artifact)?;
        let forecast_used = self.artifact.post_processing.as_ref().map(|pp| {
            let site = &self.artifact.site;
            let applied = pp.apply(
                req.time_utc,
                (site.latitude_deg, site.longitude_deg),
                req.measured,
                &mut req.forecast_ambient_c,
                &mut req.forecast_solar_w_m2,
            );
            forecast_note(applied)
        });
        if let Some(latest) = self.latest_utc {
            if req.time_utc < latest {
                return Err(format!(
                    "time_utc {} goes backwards: a request for {} was already served",
                    format_utc(req.time_utc),
                    format_utc(latest)
                ));
            }
        }
        let (x0_c, kind) = match &req.state {
            StateGiven::Full(x) => (x.clone(), None),
            StateGiven::Air(air_c) => {
                let e = self.estimator.estimate(req.time_utc, *air_c);
                if e.kind == EstimateKind::Initialised && self.latest_utc.is_some() {
                    eprintln!(
                        "ddrmpc-online: {}: no estimate for the previous hour, state estimate initialised to the measured air",
                        format_utc(req.time_utc)
                    );
                }
                (e.state_c, Some((e.kind, e.prior_c)))
            }
        };
        let h = self.artifact.horizon;
        let floors_c: Vec<f64> = (1..=h as i64)
            .map(|k| self.artifact.schedule.floor_c(req.time_utc + k * self.step_s))
            .collect();
        let input = StepInput {
            time_utc: req.time_utc,
            x0_c: &x0_c,
            forecast_ambient_c: &req.forecast_ambient_c,
            forecast_solar_w_m2: &req.forecast_solar_w_m2,
            floors_c: &floors_c,
        };
        let out = self.step(req.mode, &input)?;
        let key = ModeKey::of(req.mode);
        let regime = self
            .controllers
            .iter()
            .find(|(k, _)| *k == key)
            .and_then(|(_, c)| c.last_regime());
        let mut v = [0.0; 3];
        v[V_SOLAR] = req.forecast_solar_w_m2[0];
        v[V_AMBIENT] = req.forecast_ambient_c[0];
        v[V_GROUND] = self.artifact.site.ground_c;
        match &kind {
            Some((_, prior_c)) => self
                .estimator
                .record(req.time_utc, prior_c, x0_c[AIR], out.heating_w, v),
            None => self.estimator.record(req.time_utc, &x0_c, x0_c[AIR], out.heating_w, v),
        }
        self.latest_utc = Some(req.time_utc);
        let explain = self.options.explain;
        let answer = Answer {
            id,
            heating_w: out.heating_w,
            status: out.status.as_str(),
            predicted_air_c: &out.predicted_air_c,
            worst_case_air_c: &out.worst_case_air_c,
            solve_ms: out.solve_ms,
            iterations: out.iterations,
            artifact: &self.id,
            estimator: kind.as_ref().map(|(k, _)| k.as_str()),
            forecast: forecast_used,
            regime: regime.map(|(g, _)| g.name()),
            regime_set: regime.map(|(_, own)| if own { "own" } else { "pooled" }),
            policy: explain.then_some(PolicyAnswer {
                h: &out.policy.h_w,
                m: &out.policy.m,
            }),
            state_c: explain.then_some(&x0_c[..]),
            floors_c: explain.then_some(&floors_c[..]),
            forecast_ghi_w_m2: explain.then_some(&req.forecast_solar_w_m2[..]),
        };
        Ok(serde_json::to_string(&answer).expect("a response of numbers and strings serialises"))
    }

    /// One step of the mode's controller, built on first use. A panic inside
    /// it becomes the safe rule's answer and drops that controller.
    fn step(&mut self, mode: Mode, input: &StepInput) -> Result<StepOutput, String> {
        let key = ModeKey::of(mode);
        let idx = self.controller_index(key, mode)?;
        let result = catch_unwind(AssertUnwindSafe(|| self.controllers[idx].1.step(input)));
        match result {
            Ok(out) => Ok(out),
            Err(_) => {
                eprintln!(
                    "ddrmpc-online: the {} step panicked; answering with the safe rule",
                    mode
                );
                self.controllers.remove(idx);
                Ok(self.safe_rule(mode, input))
            }
        }
    }

    fn controller_index(&mut self, key: ModeKey, mode: Mode) -> Result<usize, String> {
        if let Some(i) = self.controllers.iter().position(|(k, _)| *k == key) {
            return Ok(i);
        }
        let built = catch_unwind(AssertUnwindSafe(|| {
            Controller::new(&self.artifact, mode, self.options.controller)
        }));
        match built {
            Ok(Ok(c)) => {
                self.controllers.push((key, c));
                Ok(self.controllers.len() - 1)
            }
            Ok(Err(e)) => Err(format!("cannot build the {} controller from this artifact: {e}", mode)),
            Err(_) => Err(format!("building the {} controller panicked", mode)),
        }
    }

    /// ARCHITECTURE §5's safe rule when the step itself failed: full power if the
    /// air is below its next floor plus the margin, else the CEMPC decision
    /// (full power if that fails too). Predictions are nominal, with the
    /// decision held over the horizon.
    fn safe_rule(&mut self, mode: Mode, input: &StepInput) -> StepOutput {
        let u_max_w = self.artifact.u_max_w;
        let mut heating_w = u_max_w;
        let mut iterations = 0;
        if input.x0_c[AIR] >= input.floors_c[0] + FALLBACK_MARGIN_K && mode != Mode::Cempc {
            if let Ok(out) = self.step(Mode::Cempc, input) {
                heating_w = out.heating_w;
                iterations = out.iterations;
            }
        }
        let h = self.artifact.horizon;
        let mut x = input.x0_c.to_vec();
        let mut predicted_air_c = Vec::with_capacity(h);
        for k in 0..h {
            let mut v = [0.0; 3];
            v[V_SOLAR] = input.forecast_solar_w_m2[k];
            v[V_AMBIENT] = input.forecast_ambient_c[k];
            v[V_GROUND] = self.artifact.site.ground_c;
            x = self.artifact.model.step(&x, heating_w, &v);
            predicted_air_c.push(x[AIR]);
        }
        StepOutput {
            heating_w,
            status: crate::step::Status::Fallback,
            worst_case_air_c: predicted_air_c.clone(),
            predicted_air_c,
            worst_case_ok: false,
            solve_ms: 0.0,
            iterations,
            max_slack_k: f64::NAN,
            objective_kwh: f64::NAN,
            policy: Policy::constant(heating_w, h),
        }
    }
}

impl Server {
    fn error_line(&self, id: Option<&Value>, msg: &str) -> String {
        serde_json::to_string(&ErrorAnswer {
            id,
            error: msg,
            artifact: &self.id,
        })
        .expect("an error answer serialises")
    }
}

/// Serve every line of `reader`, answering on `writer` (flushed per line),
/// until end of input or until the output is closed.
pub fn serve<R: BufRead, W: Write>(server: &mut Server, reader: R, writer: W) -> io::Result<(ServeEnd, ServeStats)> {
    serve_with(server, reader, writer, |_| {})
}

/// [`serve`], calling `before_each` with the server after each line that
/// will be answered has been read and before it is answered (not for blank
/// lines): the place to swap in a new artifact ([`crate::reload`]) between
/// requests without losing one.
pub fn serve_with<R: BufRead, W: Write>(
    server: &mut Server,
    mut reader: R,
    mut writer: W,
    mut before_each: impl FnMut(&mut Server),
) -> io::Result<(ServeEnd, ServeStats)> {
    let mut stats = ServeStats::default();
    let mut buf = Vec::new();
    let mut line_no = 0u64;
    loop {
        let max_line_bytes = server.options.max_line_bytes;
        let line = match read_line_limited(&mut reader, &mut buf, max_line_bytes)? {
            Line::Eof => return Ok((ServeEnd::Eof, stats)),
            Line::TooLong(len) => {
                line_no += 1;
                before_each(server);
                Err(format!(
                    "line {line_no} is {len} bytes long, above the limit of {max_line_bytes} bytes; skipped"
                ))
            }
            Line::Complete => {
                line_no += 1;
                match std::str::from_utf8(&buf) {
                    Ok(text) if text.trim().is_empty() => continue,
                    Ok(text) => {
                        before_each(server);
                        Ok(server.reply(text))
                    }
                    Err(e) => {
                        before_each(server);
                        Err(format!("line {line_no} is not UTF-8: {e}"))
                    }
                }
            }
        };
        let (text, is_error) = line.unwrap_or_else(|msg| (server.error_line(None, &msg), true));
        if is_error {
            stats.errors += 1;
        } else {
            stats.answered += 1;
        }
        let written = writer
            .write_all(text.as_bytes())
            .and_then(|()| writer.write_all(b"\n"))
            .and_then(|()| writer.flush());
        match written {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::BrokenPipe => return Ok((ServeEnd::OutputClosed, stats)),
            Err(e) => return Err(e),
        }
    }
}

enum Line {
    Eof,
    /// `buf` holds the line without its terminator.
    Complete,
    /// The line had this many bytes (terminator excluded); nothing kept.
    TooLong(u64),
}

/// Read one `\n`-terminated line into `buf` (without `\n` or `\r\n`), keeping
/// at most `limit` bytes: a longer line is consumed and dropped as it streams.
/// `line` with every number token outside strings that overflows f64
/// replaced by a string naming it, e.g. `1e999` → `"out-of-range number 1e999"`.
fn quote_huge_numbers(line: &str) -> String {
    let bytes = line.as_bytes();
    let mut out: Vec<u8> = Vec::with_capacity(line.len() + 32);
    let (mut i, mut in_string, mut escaped) = (0, false, false);
    while i < bytes.len() {
        let b = bytes[i];
        if in_string {
            in_string = escaped || b != b'"';
            escaped = !escaped && b == b'\\';
        } else if b == b'"' {
            in_string = true;
        } else if b == b'-' || b.is_ascii_digit() {
            let end = i + bytes[i..]
                .iter()
                .position(|c| !(c.is_ascii_digit() || matches!(c, b'-' | b'+' | b'.' | b'e' | b'E')))
                .unwrap_or(bytes.len() - i);
            let token = &line[i..end];
            if token.parse::<f64>().is_ok_and(|v| v.is_infinite()) {
                // JSON text may not hold a raw control character: escape it.
                out.extend_from_slice(format!("\"\\u0001out-of-range number {token}\"").as_bytes());
            } else {
                out.extend_from_slice(token.as_bytes());
            }
            i = end;
            continue;
        }
        out.push(b);
        i += 1;
    }
    // Only ASCII tokens were replaced, so the bytes stay UTF-8.
    String::from_utf8(out).unwrap_or_else(|_| line.to_string())
}

fn read_line_limited<R: BufRead>(reader: &mut R, buf: &mut Vec<u8>, limit: usize) -> io::Result<Line> {
    buf.clear();
    let mut total: u64 = 0;
    let mut seen_any = false;
    loop {
        let chunk = match reader.fill_buf() {
            Ok(c) => c,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => continue,
            Err(e) => return Err(e),
        };
        if chunk.is_empty() {
            if !seen_any {
                return Ok(Line::Eof);
            }
            break;
        }
        seen_any = true;
        let (part, done) = match chunk.iter().position(|&b| b == b'\n') {
            Some(i) => (&chunk[..i], Some(i + 1)),
            None => (chunk, None),
        };
        total += part.len() as u64;
        // One byte over the limit is kept: it may be the `\r` of a CRLF ending.
        if total as usize <= limit + 1 {
            buf.extend_from_slice(part);
        } else {
            buf.clear();
        }
        let used = done.unwrap_or(chunk.len());
        reader.consume(used);
        if done.is_some() {
            break;
        }
    }
    if buf.last() == Some(&b'\r') && total as usize <= limit + 1 {
        buf.pop();
        total -= 1;
    }
    if total as usize > limit {
        return Ok(Line::TooLong(total));
    }
    Ok(Line::Complete)
}

fn parse_request(value: &Value, artifact: &Artifact) -> Result<Request, String> {
    let obj = value
        .as_object()
        .ok_or_else(|| format!("a request must be a JSON object, got {}", type_name(value)))?;
    if let Some(k) = obj.keys().find(|k| !REQUEST_KEYS.contains(&k.as_str())) {
        return Err(format!("unknown field {k:?} (known: {})", REQUEST_KEYS.join(", ")));
    }
    let time_text = match obj.get("time_utc") {
        Some(Value::String(s)) => s,
        Some(other) => return Err(format!("time_utc must be a string, got {}", type_name(other))),
        None => return Err("missing field time_utc".into()),
    };
    let time_utc = parse_utc(time_text).map_err(|e| format!("time_utc: {e}"))?;
    let step_s = artifact.model.dt_s.round() as i64;
    if time_utc.rem_euclid(step_s) != 0 {
        return Err(format!(
            "time_utc {time_text} is not on the hour (decisions are every {step_s} s)"
        ));
    }
    let n = artifact.model.n_states();
    let state = match (obj.get("state_c"), obj.get("air_c")) {
        (Some(_), Some(_)) => return Err("give either state_c or air_c, not both".into()),
        (None, None) => return Err("missing field state_c (all nodes) or air_c (air only)".into()),
        (Some(s), None) => StateGiven::Full(numbers("state_c", s, n, TEMP_RANGE_C, "°C")?),
        (None, Some(a)) => StateGiven::Air(number("air_c", a, TEMP_RANGE_C, "°C")?),
    };
    let h = artifact.horizon;
    let forecast = match obj.get("forecast") {
        Some(Value::Object(f)) => f,
        Some(other) => return Err(format!("forecast must be an object, got {}", type_name(other))),
        None => return Err("missing field forecast".into()),
    };
    let (forecast_ambient_c, forecast_solar_w_m2) = parse_forecast(forecast, h, time_utc, step_s, artifact)?;
    let mode_text = match obj.get("mode") {
        None => Mode::Ddrmpc.name(),
        Some(Value::String(s)) => s.as_str(),
        Some(other) => return Err(format!("mode must be a string, got {}", type_name(other))),
    };
    let omega = obj.get("omega");
    let mode = match Mode::from_name(mode_text, f64::NAN) {
        None => {
            let names: Vec<String> = Mode::names().map(|n| format!("{n:?}")).collect();
            return Err(format!("mode {mode_text:?} is not one of {}", names.join(", ")));
        }
        Some(Mode::Rmpc { .. }) => match omega {
            Some(o) => Mode::Rmpc {
                omega: number("omega", o, OMEGA_RANGE, "")?,
            },
            None => return Err("mode \"rmpc\" needs omega (the budget Ω, e.g. 6)".into()),
        },
        Some(_) if omega.is_some() => return Err(format!("omega is only used with mode \"rmpc\", not {mode_text:?}")),
        Some(mode) => mode,
    };
    let measured = Measured {
        temp_c: obj
            .get("measured_temp_c")
            .map(|v| number("measured_temp_c", v, TEMP_RANGE_C, "°C"))
            .transpose()?,
        ghi_w_m2: obj
            .get("measured_ghi_w_m2")
            .map(|v| number("measured_ghi_w_m2", v, GHI_RANGE_W_M2, "W/m²"))
            .transpose()?,
    };
    Ok(Request {
        time_utc,
        state,
        forecast_ambient_c,
        forecast_solar_w_m2,
        measured,
        mode,
    })
}

/// The answer's `"forecast"`: what the step planned with. The sets of an
/// artifact with a post-processing were calibrated on post-processed errors,
/// so a provider forecast is said to be one.
fn forecast_note(a: Applied) -> String {
    match (a.temp, a.solar) {
        (true, true) => "post-processed".into(),
        (false, false) => {
            "provider (no measured_temp_c, no measured_ghi_w_m2: the sets were calibrated on post-processed forecasts)"
                .into()
        }
        (true, false) => {
            "post-processed temp_c, provider ghi (no measured_ghi_w_m2: the sets were calibrated on post-processed forecasts)"
                .into()
        }
        (false, true) => {
            "provider temp_c (no measured_temp_c: the sets were calibrated on post-processed forecasts), post-processed ghi"
                .into()
        }
    }
}

fn parse_forecast(
    f: &Map<String, Value>,
    h: usize,
    time_utc: i64,
    step_s: i64,
    artifact: &Artifact,
) -> Result<(Vec<f64>, Vec<f64>), String> {
    if let Some(k) = f.keys().find(|k| !FORECAST_KEYS.contains(&k.as_str())) {
        return Err(format!(
            "unknown field forecast.{k} (known: {})",
            FORECAST_KEYS.join(", ")
        ));
    }
    let temp = f.get("temp_c").ok_or("missing field forecast.temp_c")?;
    let ambient = numbers("forecast.temp_c", temp, h, TEMP_RANGE_C, "°C")?;
    let solar = match (f.get("cloud_okta"), f.get("ghi_w_m2")) {
        (Some(_), Some(_)) => return Err("give either forecast.cloud_okta or forecast.ghi_w_m2, not both".into()),
        (None, None) => return Err("missing field forecast.cloud_okta or forecast.ghi_w_m2".into()),
        (None, Some(g)) => numbers("forecast.ghi_w_m2", g, h, GHI_RANGE_W_M2, "W/m²")?,
        (Some(c), None) => {
            let okta = numbers("forecast.cloud_okta", c, h, OKTA_RANGE, "okta")?;
            let site = &artifact.site;
            okta.iter()
                .enumerate()
                .map(|(k, &o)| {
                    ghi_from_cloud_w_m2(time_utc + k as i64 * step_s, o, site.latitude_deg, site.longitude_deg)
                })
                .collect()
        }
    };
    Ok((ambient, solar))
}

fn numbers(field: &str, v: &Value, len: usize, range: (f64, f64), unit: &str) -> Result<Vec<f64>, String> {
    let items = match v {
        Value::Array(items) => items,
        other => {
            return Err(format!(
                "{field} must be an array of {len} numbers, got {}",
                type_name(other)
            ))
        }
    };
    if items.len() != len {
        return Err(format!("{field} has {} values, expected {len}", items.len()));
    }
    items
        .iter()
        .enumerate()
        .map(|(i, x)| number(&format!("{field}[{i}]"), x, range, unit))
        .collect()
}

fn number(field: &str, v: &Value, (lo, hi): (f64, f64), unit: &str) -> Result<f64, String> {
    let x = match v {
        Value::Number(n) => n
            .as_f64()
            .ok_or_else(|| format!("{field} = {n} is not representable as a number"))?,
        Value::String(s) if s.starts_with(OUT_OF_RANGE_PREFIX) => {
            let token = &s[OUT_OF_RANGE_PREFIX.len()..];
            let unit = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            return Err(format!(
                "{field} = {token} is out of range: outside [{lo}, {hi}]{unit} (and beyond a 64-bit float)"
            ));
        }
        Value::String(s) if s.trim().parse::<f64>().is_ok_and(|x| !x.is_finite()) => {
            return Err(format!(
                "{field} is {s:?}: non-finite values are refused (JSON has no NaN or infinity)"
            ))
        }
        Value::Null => return Err(format!("{field} is null; expected a finite number")),
        other => return Err(format!("{field} must be a number, got {}", type_name(other))),
    };
    if !x.is_finite() {
        return Err(format!("{field} is not finite"));
    }
    if !(lo..=hi).contains(&x) {
        let unit = if unit.is_empty() {
            String::new()
        } else {
            format!(" {unit}")
        };
        return Err(format!("{field} = {x} is outside [{lo}, {hi}]{unit}"));
    }
    Ok(x)
}

fn type_name(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}

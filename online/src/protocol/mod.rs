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
//!  "supervise": true,                             optional: the answer supervises
//!                                                 the climate computer's loop
//!  "id": anything}                                optional, echoed back
//! ```
//! The six mode names are those of [`crate::mode`]'s table
//! ([`Mode::name`](crate::mode::Mode::name),
//! [`Mode::from_name`](crate::mode::Mode::from_name)), which this module
//! reads rather than spelling them.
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
//! plus `"pipe_setpoint_c"` for a pipe-heated model (the plan's water
//! temperature at the end of the coming step, the setpoint of the climate
//! computer's boiler loop when the controller supervises it:
//! [`crate::setpoint`]), plus with `"supervise": true` `"air_margin_k"`
//! (the margin the loop adds to its own for the coming step,
//! [`crate::setpoint::risk_margin_k`]; the plan then holds each step's floor
//! to its end, [`crate::schedule::Schedule::floor_over_step_c`]), plus
//! `"estimator": "initialised"|"predicted"|"repeated"` for `air_c`
//! requests, plus `"forecast"` with a post-processing (above), plus in mode
//! `ddrmpc-regime` `"regime"` (the decision hour's solar regime) and
//! `"regime_set": "own"|"pooled"` (whether that regime's own set decided),
//! plus with `--explain` `"policy": {"h": [H] W, "M": H × 2H}`
//! (`M[j][2i]` W per K of ambient error at lead i, `M[j][2i+1]` W per W/m²
//! of solar error) and the `state_c`, `floors_c` and `forecast_ghi_w_m2` the
//! step used (and `floor_raise_k`, the model-residual δ_k the plan added to
//! `floors_c`, when the artifact has one and the mode is robust). A request that cannot be served gets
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

//!
//! One idea a file, each using only the ones listed before it: `json.rs`
//! (JSON text to checked numbers), `request.rs` (a request's fields),
//! `answer.rs` (what an answer holds, [`ArtifactId`]), `server.rs`
//! ([`Server`]: the artifact, its controllers, the estimator, a
//! replacement), `respond.rs` (a request line to an answer line) and
//! `serve.rs` ([`serve`]: a stream of lines).

mod answer;
mod json;
mod request;
mod respond;
mod serve;
mod server;

pub use answer::{ArtifactId, ARTIFACT_ID_HEX};
pub use request::{GHI_RANGE_W_M2, OKTA_RANGE, OMEGA_RANGE, PIPE_RANGE_C, PIPE_STATE, TEMP_RANGE_C};
pub use serve::{serve, serve_with, ServeEnd, ServeStats};
pub use server::{ServeOptions, Server, MAX_LINE_BYTES};

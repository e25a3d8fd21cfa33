//! A request line's fields, checked (ARCHITECTURE §7): time, state,
//! forecast, measurements and mode, each refusal naming its field.

use serde_json::{Map, Value};

use super::json::{number, numbers, type_name};
use crate::artifact::Artifact;
use crate::mode::Mode;
use crate::mos::Measured;
use crate::solar::ghi_from_cloud_w_m2;
use crate::time::parse_utc;

/// Accepted temperature range [°C] (air, nodes, forecast ambient).
pub const TEMP_RANGE_C: (f64, f64) = (-60.0, 70.0);
pub const OKTA_RANGE: (f64, f64) = (0.0, 8.0);
pub const GHI_RANGE_W_M2: (f64, f64) = (0.0, 1500.0);
pub const OMEGA_RANGE: (f64, f64) = (0.0, 100.0);
/// Accepted pipe-water temperature range [°C] (an open heating circuit).
pub const PIPE_RANGE_C: (f64, f64) = (0.0, 110.0);
/// Name of the pipe-water state of a pipe-heated greenhouse's model.
pub const PIPE_STATE: &str = "pipe";

const REQUEST_KEYS: [&str; 11] = [
    "time_utc",
    "state_c",
    "air_c",
    "pipe_c",
    "forecast",
    "measured_ghi_w_m2",
    "measured_temp_c",
    "mode",
    "omega",
    "supervise",
    "id",
];
const FORECAST_KEYS: [&str; 3] = ["temp_c", "cloud_okta", "ghi_w_m2"];

/// A validated request.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Request {
    pub(super) time_utc: i64,
    pub(super) state: StateGiven,
    /// The measured pipe water with `air_c` (pipe-heated models only):
    /// (its state index, °C).
    pub(super) pipe_c: Option<(usize, f64)>,
    pub(super) forecast_ambient_c: Vec<f64>,
    pub(super) forecast_solar_w_m2: Vec<f64>,
    pub(super) measured: Measured,
    pub(super) mode: Mode,
    /// The answer supervises the climate computer's loop (ARCHITECTURE §7):
    /// floors held over each whole step, `air_margin_k` in the answer.
    pub(super) supervise: bool,
}

#[derive(Debug, Clone, PartialEq)]
pub(super) enum StateGiven {
    Full(Vec<f64>),
    Air(f64),
}

pub(super) fn parse_request(value: &Value, artifact: &Artifact) -> Result<Request, String> {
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
    let state = match (obj.get("state_c"), obj.get("air_c")) {
        (Some(_), Some(_)) => return Err("give either state_c or air_c, not both".into()),
        (None, None) => return Err("missing field state_c (all nodes) or air_c (air only)".into()),
        (Some(s), None) => StateGiven::Full(state_numbers(s, artifact)?),
        (None, Some(a)) => StateGiven::Air(number("air_c", a, TEMP_RANGE_C, "°C")?),
    };
    let pipe_node = artifact.model.states.iter().position(|s| s == PIPE_STATE);
    let pipe_c = match (obj.get("pipe_c"), pipe_node, &state) {
        (None, _, _) => None,
        (Some(_), None, _) => {
            return Err(format!(
                "pipe_c is for pipe-heated greenhouses, and this artifact's model has no pipe state (states: {})",
                artifact.model.states.join(", ")
            ))
        }
        (Some(_), Some(_), StateGiven::Full(_)) => {
            return Err("pipe_c goes with air_c; with state_c the pipe water is one of the nodes".into())
        }
        (Some(v), Some(i), StateGiven::Air(_)) => Some((i, number("pipe_c", v, PIPE_RANGE_C, "°C")?)),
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
    let supervise = match obj.get("supervise") {
        None => false,
        Some(Value::Bool(b)) => *b,
        Some(other) => return Err(format!("supervise must be true or false, got {}", type_name(other))),
    };
    Ok(Request {
        supervise,
        time_utc,
        state,
        pipe_c,
        forecast_ambient_c,
        forecast_solar_w_m2,
        measured,
        mode,
    })
}

/// `state_c`: every node in [`TEMP_RANGE_C`], the pipe water in [`PIPE_RANGE_C`].
fn state_numbers(v: &Value, artifact: &Artifact) -> Result<Vec<f64>, String> {
    let states = &artifact.model.states;
    let wide = (TEMP_RANGE_C.0.min(PIPE_RANGE_C.0), TEMP_RANGE_C.1.max(PIPE_RANGE_C.1));
    let x = numbers("state_c", v, states.len(), wide, "°C")?;
    for (i, (name, &t)) in states.iter().zip(&x).enumerate() {
        let (lo, hi) = if name == PIPE_STATE { PIPE_RANGE_C } else { TEMP_RANGE_C };
        if !(lo..=hi).contains(&t) {
            return Err(format!("state_c[{i}] ({name}) = {t} °C is outside [{lo}, {hi}] °C"));
        }
    }
    Ok(x)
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

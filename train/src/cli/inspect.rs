//! `ddrmpc-train inspect FILE [--json]`: the whole artifact, readable by a
//! person (text) or by tools (JSON with the ARCHITECTURE §6 keys, matrices as arrays
//! of rows, SI units, decision hours as ISO UTC strings).
//!
//! A file the loader refuses exits with the refusal's code (see
//! `ddrmpc_online::encoding`), through the chain of the returned error.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::artifact::{Artifact, ClearSkySet, Estimator, ModelResidual, Provenance, SolarRegimes, SvcSet};
use ddrmpc_online::encoding::{hex, load, sha256};
use ddrmpc_online::model::DiscreteModel;
use ddrmpc_online::mos::PostProcessing;
use ddrmpc_online::time::format_utc;
use serde_json::{json, Value};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The artifact (`*.ddrmpc`).
    #[arg(value_name = "FILE")]
    pub file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let artifact = load(&args.file)?;
    // The loader has checked the size, so reading it again is bounded.
    let bytes = std::fs::read(&args.file).with_context(|| format!("reading {}", args.file.display()))?;
    let file = FileInfo {
        path: args.file.display().to_string(),
        bytes: bytes.len() as u64,
        sha256: hex(&sha256(&bytes)),
    };
    let text = if args.json {
        let mut s = serde_json::to_string_pretty(&to_json(&artifact, &file))?;
        s.push('\n');
        s
    } else {
        to_text(&artifact, &file)
    };
    let mut out = std::io::stdout().lock();
    match out.write_all(text.as_bytes()).and_then(|()| out.flush()) {
        // `inspect FILE | head` is a normal way to look at a file.
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(ExitCode::SUCCESS),
        other => {
            other.context("writing to stdout")?;
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// The file the artifact came from.
pub struct FileInfo {
    pub path: String,
    pub bytes: u64,
    pub sha256: String,
}

/// The artifact as JSON: every field under its own name, decision hours as
/// ISO strings, settings as an object, plus `file` and per-set counts.
pub fn to_json(a: &Artifact, file: &FileInfo) -> Value {
    let mut v = serde_json::to_value(a).expect("an Artifact of finite numbers is representable as JSON");
    for (name, set) in [("ambient", &a.sets.ambient), ("solar", &a.sets.solar)] {
        let s = &mut v["sets"][name];
        s["train_hours_utc"] = iso_hours(&set.train_hours_utc);
        s["calib_hours_utc"] = iso_hours(&set.calib_hours_utc);
        s["n_sv"] = json!(set.support_vectors.len());
    }
    if let Some(cs) = &a.sets.solar_clear_sky {
        let s = &mut v["sets"]["solar_clear_sky"]["set"];
        s["train_hours_utc"] = iso_hours(&cs.set.train_hours_utc);
        s["calib_hours_utc"] = iso_hours(&cs.set.calib_hours_utc);
        s["n_sv"] = json!(cs.set.support_vectors.len());
    }
    if let Some(r) = &a.sets.solar_regimes {
        for (i, g) in r.regimes.iter().enumerate() {
            if let Some(cs) = &g.set {
                let s = &mut v["sets"]["solar_regimes"]["regimes"][i]["set"]["set"];
                s["train_hours_utc"] = iso_hours(&cs.set.train_hours_utc);
                s["calib_hours_utc"] = iso_hours(&cs.set.calib_hours_utc);
                s["n_sv"] = json!(cs.set.support_vectors.len());
            }
        }
    }
    let settings: serde_json::Map<String, Value> = a
        .provenance
        .settings
        .iter()
        .map(|(k, val)| (k.clone(), Value::String(val.clone())))
        .collect();
    v["provenance"]["settings"] = Value::Object(settings);
    if let Some(pp) = &a.post_processing {
        v["post_processing"]["held_out_hours_utc"] = iso_hours(&pp.held_out_hours_utc);
    }
    if let Some(r) = &a.model_residual {
        v["model_residual"]["calib_hours_utc"] = iso_hours(&r.calib_hours_utc);
    }
    v["file"] = json!({ "path": file.path, "bytes": file.bytes, "sha256": file.sha256 });
    v
}

fn iso_hours(hours: &[i64]) -> Value {
    Value::Array(hours.iter().map(|&t| Value::String(format_utc(t))).collect())
}

/// The artifact for a person: a summary first, then every matrix and vector.
pub fn to_text(a: &Artifact, file: &FileInfo) -> String {
    let mut s = String::new();
    let w = &mut s;
    summary_text(w, a, file);
    model_text(w, &a.model);
    sets_text(w, a);
    estimator_text(w, &a.estimator);
    post_processing_text(w, a.post_processing.as_ref());
    model_residual_text(w, a.model_residual.as_ref());
    provenance_text(w, &a.provenance);
    s
}

/// The summary lines: file, format, site, horizon, heater, penalty, schedule.
fn summary_text(w: &mut String, a: &Artifact, file: &FileInfo) {
    let _ = writeln!(
        w,
        "artifact     {} ({} bytes, SHA-256 {})",
        file.path, file.bytes, file.sha256
    );
    let _ = writeln!(w, "format       version {}", a.format_version);
    let site = &a.site;
    let _ = writeln!(
        w,
        "site         {} (latitude {}°, longitude {}° east), ground {} °C",
        site.name,
        g(site.latitude_deg),
        g(site.longitude_deg),
        g(site.ground_c)
    );
    let _ = writeln!(w, "horizon      H = {} steps of dt = {} s", a.horizon, g(a.model.dt_s));
    let limit = a.node_limit.as_ref().map_or(String::new(), |l| {
        format!(", every plan keeps {} <= {} °C", l.state, g(l.max_c))
    });
    let _ = writeln!(w, "heater       u_max = {} W{limit}", g(a.u_max_w));
    let _ = writeln!(
        w,
        "penalty      rho = {} kWh per K of floor slack",
        g(a.cost.penalty_kwh_per_k)
    );
    let sc = &a.schedule;
    let _ = writeln!(
        w,
        "schedule     {} °C from {:02}:00 to {:02}:00 local standard time (UTC{:+}), else {} °C",
        g(sc.day_floor_c),
        sc.day_start_h,
        sc.day_end_h,
        sc.utc_offset_h,
        g(sc.night_floor_c)
    );
}

/// The model's states and disturbances, and its matrices.
fn model_text(w: &mut String, m: &DiscreteModel) {
    let _ = writeln!(
        w,
        "model        {} states ({}); disturbances v = ({}); w = (ambient, solar)",
        m.n_states(),
        m.states.join(", "),
        m.disturbances.join(", ")
    );
    matrix(w, "A", &m.a);
    vector(w, "B_u [K/W]", &m.b_u);
    matrix(w, "B_v (columns solar [K per W/m²], ambient, ground)", &m.b_v);
    matrix(w, "B_w (columns ambient, solar)", &m.b_w);
}

/// Every uncertainty set (pooled, clear-sky, regimes) and the RMPC σ.
fn sets_text(w: &mut String, a: &Artifact) {
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "sets         each holds its error with probability >= 1 − ε with confidence 1 − β; \
         the joint set with >= 1 − 2ε by the union bound"
    );
    for (name, set) in [("ambient [K]", &a.sets.ambient), ("solar [W/m²]", &a.sets.solar)] {
        svc_set(w, name, set);
    }
    clear_sky_text(w, a.sets.solar_clear_sky.as_ref());
    regimes_text(w, a.sets.solar_regimes.as_ref());
    let h = a.horizon.min(a.rmpc_sigma.len());
    vector(w, "RMPC σ ambient [K]", &a.rmpc_sigma[..h]);
    vector(w, "RMPC σ solar [W/m²]", &a.rmpc_sigma[h..]);
}

/// The pooled solar set in clear-sky units, or that it was not fitted.
fn clear_sky_text(w: &mut String, clear_sky: Option<&ClearSkySet>) {
    match clear_sky {
        Some(cs) => {
            svc_set(
                w,
                &format!(
                    "solar in clear-sky units [1]: w_k = max(R0(t + k), {} W/m²) · r_k",
                    g(cs.floor_w_m2)
                ),
                &cs.set,
            );
            vector(w, "  scale σ_r", &cs.scale);
        }
        None => {
            let _ = writeln!(w, "  solar in clear-sky units: not fitted");
        }
    }
}

/// The context-conditioned solar sets: the regime rule, then each regime's
/// set or the reason it falls back to the pooled clear-sky set.
fn regimes_text(w: &mut String, regimes: Option<&SolarRegimes>) {
    let Some(r) = regimes else {
        let _ = writeln!(w, "  solar regimes: not fitted");
        return;
    };
    let _ = writeln!(
        w,
        "  solar regimes (context-conditioned, clear-sky units): dark when R0(t) < {} W/m², \
         else forecast clear when the forecast of hour t >= {} · R0(t), else forecast cloudy",
        g(r.sun_min_w_m2),
        g(r.clear_index_min)
    );
    for reg in &r.regimes {
        match &reg.set {
            Some(cs) => {
                svc_set(
                    w,
                    &format!(
                        "solar regime {} ({} training-season hours) [1]",
                        reg.name, reg.season_hours
                    ),
                    &cs.set,
                );
                vector(w, "  scale σ_r", &cs.scale);
            }
            None => {
                let _ = writeln!(
                    w,
                    "  solar regime {} ({} training-season hours): the pooled clear-sky set ({})",
                    reg.name, reg.season_hours, reg.fallback_reason
                );
            }
        }
    }
}

/// The steady-state Kalman predictor: noise, gain.
fn estimator_text(w: &mut String, e: &Estimator) {
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "estimator    steady-state Kalman predictor on the air temperature; measurement noise {} K²",
        g(e.measurement_noise_k2)
    );
    vector(w, "gain L", &e.gain);
    vector(w, "process noise [K²]", &e.process_noise_k2);
}

/// The forecast's post-processing: features and coefficients per lead.
fn post_processing_text(w: &mut String, post_processing: Option<&PostProcessing>) {
    let _ = writeln!(w);
    let Some(pp) = post_processing else {
        let _ = writeln!(w, "forecast     the provider's, not post-processed");
        return;
    };
    let names = |f: Vec<&str>| f.join(", ");
    let _ = writeln!(
        w,
        "forecast     post-processed per lead (needs measured_temp_c, measured_ghi_w_m2); {} hours held out of its fit",
        pp.held_out_hours_utc.len()
    );
    let _ = writeln!(
        w,
        "  temperature  {}",
        names(pp.temp_features.iter().map(|f| f.name()).collect())
    );
    matrix(w, "  coefficients", &pp.temp_coef);
    let _ = writeln!(
        w,
        "  solar        {}",
        names(pp.solar_features.iter().map(|f| f.name()).collect())
    );
    matrix(w, "  coefficients", &pp.solar_coef);
    for (k, v) in &pp.provenance {
        let _ = writeln!(w, "  {k} = {v}");
    }
}

/// The bound on the model's own error, or that the plan trusts the model.
fn model_residual_text(w: &mut String, residual: Option<&ModelResidual>) {
    let _ = writeln!(w);
    let Some(r) = residual else {
        let _ = writeln!(
            w,
            "model error  not bounded: the plan trusts the model (no --model-log)"
        );
        return;
    };
    let _ = writeln!(
        w,
        "model error  the robust modes raise lead k's floor by δ_k; log {} ({} bytes, SHA-256 {})",
        r.log.path, r.log.bytes, r.log.sha256
    );
    let _ = writeln!(
        w,
        "  score max_k −r_k/σ_k ≤ θ = {} with probability ≥ {} at confidence {} ({}-th of {} calibration hours; σ from {} hours)",
        g(r.theta),
        g(1.0 - r.epsilon),
        g(1.0 - r.beta),
        r.order_statistic_k,
        r.calibration_scores.len(),
        r.n_shape
    );
    vector(w, "σ_k [K]", &r.scale_k);
    vector(w, "δ_k [K]", &r.floor_raise_k);
}

/// Tool, site file, season, seed, inputs and settings the artifact came from.
fn provenance_text(w: &mut String, p: &Provenance) {
    let _ = writeln!(w);
    let _ = writeln!(
        w,
        "provenance   {} {}, created {}",
        p.tool, p.tool_version, p.created_at_utc
    );
    let _ = writeln!(w, "  site file  {}", p.site_file);
    let _ = writeln!(w, "  season     {} .. {}", p.train_season[0], p.train_season[1]);
    let _ = writeln!(w, "  seed       {}", p.seed);
    for input in &p.inputs {
        let _ = writeln!(
            w,
            "  input      {} ({} bytes, SHA-256 {})",
            input.path, input.bytes, input.sha256
        );
    }
    for (k, v) in &p.settings {
        let _ = writeln!(w, "  setting    {k} = {v}");
    }
}

fn svc_set(w: &mut String, name: &str, s: &SvcSet) {
    let _ = writeln!(w, "  {name}");
    let _ = writeln!(
        w,
        "    θ = {}  #SV = {}  #BSV = {}  ν = {}  N_train = {}  N_calib = {}  ε = {}  β = {}  k* = {}",
        g(s.theta),
        s.support_vectors.len(),
        s.n_bsv,
        g(s.nu),
        s.n_train,
        s.n_calib,
        g(s.epsilon),
        g(s.beta),
        s.order_statistic_k
    );
    let _ = writeln!(w, "    training hours     {}", hour_span(&s.train_hours_utc));
    let _ = writeln!(w, "    calibration hours  {}", hour_span(&s.calib_hours_utc));
    vector(w, "  l", &s.l);
    matrix(w, "  Q", &s.q);
    vector(w, "  α", &s.alpha);
    matrix(w, "  support vectors (rows)", &s.support_vectors);
    vector(w, "  calibration scores (ascending)", &s.calibration_scores);
    let _ = writeln!(w, "    calibration hours: {}", iso_list(&s.calib_hours_utc));
}

fn hour_span(hours: &[i64]) -> String {
    match (hours.iter().min(), hours.iter().max()) {
        (Some(&lo), Some(&hi)) => format!("{} hours from {} to {}", hours.len(), format_utc(lo), format_utc(hi)),
        _ => "none".into(),
    }
}

fn iso_list(hours: &[i64]) -> String {
    hours.iter().map(|&t| format_utc(t)).collect::<Vec<_>>().join(" ")
}

fn matrix(w: &mut String, name: &str, m: &[Vec<f64>]) {
    let _ = writeln!(w, "  {name} =");
    for row in m {
        let cells: Vec<String> = row.iter().map(|&v| format!("{:>13}", g(v))).collect();
        let _ = writeln!(w, "    [{} ]", cells.join(""));
    }
}

fn vector(w: &mut String, name: &str, v: &[f64]) {
    let cells: Vec<String> = v.iter().map(|&x| g(x)).collect();
    let _ = writeln!(w, "  {name} = [{}]", cells.join(", "));
}

/// Six significant digits, fixed or scientific, whichever reads better.
fn g(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    let mag = v.abs();
    if (1e-3..1e7).contains(&mag) {
        let decimals = (5 - mag.log10().floor() as i32).max(0) as usize;
        let s = format!("{v:.decimals$}");
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    } else {
        format!("{v:.5e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ddrmpc_online::encoding::fixture::example_artifact;

    fn file() -> FileInfo {
        FileInfo {
            path: "x.ddrmpc".into(),
            bytes: 1,
            sha256: "00".into(),
        }
    }

    #[test]
    fn json_has_the_design_keys_and_iso_hours() {
        let a = example_artifact(3);
        let v = to_json(&a, &file());
        for key in [
            "format_version",
            "horizon",
            "u_max_w",
            "rmpc_sigma",
            "provenance",
            "node_limit",
        ] {
            assert!(v.get(key).is_some(), "missing {key}");
        }
        for key in ["states", "dt_s", "a", "b_u", "b_v", "b_w"] {
            assert!(v["model"].get(key).is_some(), "missing model.{key}");
        }
        for key in [
            "utc_offset_h",
            "day_start_h",
            "day_end_h",
            "day_floor_c",
            "night_floor_c",
        ] {
            assert!(v["schedule"].get(key).is_some(), "missing schedule.{key}");
        }
        for set in ["ambient", "solar"] {
            for key in [
                "q",
                "support_vectors",
                "alpha",
                "theta",
                "nu",
                "l",
                "n_train",
                "n_calib",
                "epsilon",
                "beta",
                "calibration_scores",
                "order_statistic_k",
                "train_hours_utc",
                "calib_hours_utc",
            ] {
                assert!(v["sets"][set].get(key).is_some(), "missing sets.{set}.{key}");
            }
        }
        assert_eq!(v["sets"]["ambient"]["train_hours_utc"][1], "2018-01-01T01:00:00Z");
        assert_eq!(v["model"]["a"][1][2].as_f64().unwrap(), a.model.a[1][2]);
        assert_eq!(v["sets"]["solar"]["theta"].as_f64().unwrap(), a.sets.solar.theta);
        assert_eq!(v["sets"]["solar"]["n_sv"], 25);
        assert_eq!(v["provenance"]["settings"]["nu"], "0.05");
    }

    #[test]
    fn text_names_the_summary_figures() {
        let a = example_artifact(3);
        let t = to_text(&a, &file());
        for needle in [
            "H = 3",
            "u_max = 300000 W",
            "#SV = 25",
            "#BSV = 25",
            "N_calib = 45",
            "k* = 45",
            "air, floor, roof, wall",
        ] {
            assert!(t.contains(needle), "text lacks {needle:?}:\n{t}");
        }
        assert!(t.contains(&format!("θ = {}", g(a.sets.ambient.theta))));
    }

    #[test]
    fn number_format() {
        assert_eq!(g(300000.0), "300000");
        assert_eq!(g(0.05), "0.05");
        assert_eq!(g(-73.98), "-73.98");
        assert_eq!(g(1.234567e-7), "1.23457e-7");
        assert_eq!(g(0.0), "0");
    }
}

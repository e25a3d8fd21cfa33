//! The model's own error, learned from the greenhouse's log and calibrated
//! like the sets (ARCHITECTURE §4.8).
//!
//! The sets bound the forecast error of the weather acting on an exact
//! model. A real greenhouse is not its model, identified or not: this module
//! measures how far the air falls below what the controller's model predicts
//! and turns that into a floor raise δ_k per lead that the robust modes keep.
//!
//! Residuals. Along the log, the controller's own state estimator
//! (`ddrmpc_online::estimator`, the steady-state Kalman predictor the
//! deployed controller runs on `air_c` requests) is fed each hour's measured
//! air, the logged heating and the measured weather, exactly as the online
//! controller records its hours. At decision hour t the plan's starting
//! state is the estimator's prior with the air measured; the model steps it
//! H hours with the logged heating and the measured weather, and the
//! residual of lead k is r_k(t) = y_{t+k} − ŷ_{t+k|t}. A decision hour has a
//! residual vector when every hour t..t+H−1 has heating and weather, every
//! y_{t+1..t+H} is measured and below the vents' `max_air_c` (the model does
//! not know the vents), and the estimator has run `burn_in_h` hours since it
//! last started.
//!
//! Out of sample. When the spec was identified on this same log (its
//! `[identification]` table holds the log's SHA-256), only decision hours
//! from the identification's held-out part are used: the residuals of the
//! hours the parameters were fitted to would be optimistic.
//!
//! Calibration. The residual hours are split like the sets' season with
//! the daily design (`calibrate::split`, `CalibrationDesign::Daily`): one
//! hour every 25 h from a seeded start calibrates (more than 24 h apart, every
//! hour of day alike, and as many as a short log can give: the sets' random
//! draw packs only about three in four days); the hours more than H from every calibration hour
//! shape σ_k, the RMS of r_k. The score of an hour is s = max_k −r_k / σ_k
//! (how far below the prediction the air fell, in units of each lead's
//! spread, at the worst lead); θ is the k*-th smallest calibration score with
//! the sets' k* for (ε, β), and δ_k = max(0, θ σ_k). With exchangeable hours
//! a new decision hour's air is at least ŷ_{t+k|t} − δ_k at every lead with
//! probability ≥ 1 − ε, at confidence ≥ 1 − β over the calibration draw. It
//! is a statement about the model's error given the measured weather; the
//! plan's weather is a forecast, whose error the sets bound, so a robust
//! plan with both holds its floor with probability ≥ 1 − ε_sets − ε_model
//! (the union bound), not 1 − ε.

use ddrmpc_online::artifact::{Artifact, InputFile, ModelResidual};
use ddrmpc_online::encoding::{hex, sha256};
use ddrmpc_online::estimator::{EstimateKind, StateEstimator};
use ddrmpc_online::model::{AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use ddrmpc_online::time::format_utc;

use crate::calibrate::{order_statistic_k, split, CalibrationDesign, CalibrationError};
use crate::formats::log::GreenhouseLog;
use crate::identify::record::IdentificationRecord;

/// How residual hours are cut and calibrated.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ResidualOptions {
    /// Hours after the estimator (re)starts before the first decision hour.
    pub burn_in_h: usize,
    /// Air at or above this is vented: no residual there [°C].
    pub max_air_c: f64,
    pub epsilon: f64,
    pub beta: f64,
    pub seed: u64,
}

impl Default for ResidualOptions {
    fn default() -> Self {
        ResidualOptions {
            burn_in_h: 24,
            max_air_c: 34.5,
            epsilon: 0.05,
            beta: 0.10,
            seed: 1,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum ResidualError {
    #[error(
        "log {log}: {found} decision hours have a complete {horizon}-hour residual{after}, \
         which give {calib} calibration hours (one every 25 h); epsilon = {epsilon} and beta = {beta} \
         need at least {needed} (about {days} days of log after its start)"
    )]
    TooFew {
        log: String,
        found: usize,
        calib: usize,
        needed: usize,
        days: usize,
        epsilon: f64,
        beta: f64,
        horizon: usize,
        after: String,
    },
    #[error("log {log}: calibrating the model residual: {source}")]
    Calibration { log: String, source: CalibrationError },
    #[error("log {log}: lead {lead}'s residuals have no spread (σ = {sigma}); is the log the model itself?")]
    NoSpread { log: String, lead: usize, sigma: f64 },
}

/// One decision hour's residuals r_k, k = 1..H.
#[derive(Debug, Clone, PartialEq)]
pub struct ResidualHour {
    pub time_utc: i64,
    pub r_k: Vec<f64>,
}

/// The residual of every usable decision hour of `log` at or after
/// `from_utc`, for the artifact's model and estimator.
pub fn residual_hours(
    artifact: &Artifact,
    log: &GreenhouseLog,
    from_utc: i64,
    options: &ResidualOptions,
) -> Vec<ResidualHour> {
    let h = artifact.horizon;
    let model = &artifact.model;
    let hours = &log.hours;
    let v_of = |ghi: f64, amb: f64| {
        let mut v = [0.0; 3];
        v[V_SOLAR] = ghi;
        v[V_AMBIENT] = amb;
        v[V_GROUND] = artifact.site.ground_c;
        v
    };
    let mut estimator = StateEstimator::new(artifact);
    let mut since_start = 0usize;
    let mut out = Vec::new();
    for (t, row) in hours.iter().enumerate() {
        let (Some(y), Some((u, ghi, amb))) = (row.air_c, row.inputs()) else {
            // The estimator cannot record this hour: the next one initialises.
            estimator.reset();
            continue;
        };
        let e = estimator.estimate(row.time_utc, y);
        since_start = if e.kind == EstimateKind::Initialised {
            0
        } else {
            since_start + 1
        };
        estimator.record(row.time_utc, &e.prior_c, y, u, v_of(ghi, amb));
        if since_start < options.burn_in_h || row.time_utc < from_utc || y >= options.max_air_c || t + h >= hours.len()
        {
            continue;
        }
        let mut z = e.state_c;
        let mut r_k = Vec::with_capacity(h);
        for k in 0..h {
            let Some((u, ghi, amb)) = hours[t + k].inputs() else {
                break;
            };
            z = model.step(&z, u, &v_of(ghi, amb));
            match hours[t + k + 1].air_c {
                Some(y) if y < options.max_air_c => r_k.push(y - z[AIR]),
                _ => break,
            }
        }
        if r_k.len() == h {
            out.push(ResidualHour {
                time_utc: row.time_utc,
                r_k,
            });
        }
    }
    out
}

/// Where the residual hours start: the identification's held-out part when
/// the spec was identified on this log, else the log's start.
pub fn out_of_sample_start(log_sha256: &str, identification: Option<&IdentificationRecord>) -> Option<i64> {
    let id = identification?;
    if id.log_sha256 != log_sha256 {
        return None;
    }
    ddrmpc_online::time::parse_utc(&id.holdout_start_utc).ok()
}

/// The calibrated floor raise for `artifact` from the log at `log_bytes`.
pub fn fit_model_residual(
    artifact: &Artifact,
    log: &GreenhouseLog,
    log_bytes: &[u8],
    identification: Option<&IdentificationRecord>,
    options: &ResidualOptions,
) -> Result<ModelResidual, ResidualError> {
    let from = out_of_sample_start(&hex(&sha256(log_bytes)), identification);
    recompute(artifact, log, log_bytes, from, options)
}

/// The bound from the residual hours at or after `from` (all when `None`):
/// what [`fit_model_residual`] computes, and what the audit recomputes.
pub fn recompute(
    artifact: &Artifact,
    log: &GreenhouseLog,
    log_bytes: &[u8],
    from: Option<i64>,
    options: &ResidualOptions,
) -> Result<ModelResidual, ResidualError> {
    let name = log.path.display().to_string();
    let digest = hex(&sha256(log_bytes));
    let all = residual_hours(artifact, log, from.unwrap_or(i64::MIN), options);
    let h = artifact.horizon;
    let times: Vec<i64> = all.iter().map(|r| r.time_utc).collect();
    let too_few = |calib: usize| {
        let needed = (options.beta.ln() / (1.0 - options.epsilon).ln()).ceil() as usize;
        ResidualError::TooFew {
            log: name.clone(),
            found: all.len(),
            calib,
            needed,
            days: (needed * 25).div_ceil(24) + 1,
            epsilon: options.epsilon,
            beta: options.beta,
            horizon: h,
            after: from.map_or(String::new(), |t| {
                format!(" after the identification's held-out start {}", format_utc(t))
            }),
        }
    };
    let parts = split(&times, CalibrationDesign::Daily, h, usize::MAX, options.seed).map_err(|e| match e {
        CalibrationError::NotEnoughSpacedSamples { found, .. } => too_few(found),
        CalibrationError::NoTrainingSamples => too_few(0),
        source => ResidualError::Calibration {
            log: name.clone(),
            source,
        },
    })?;
    let k_star = order_statistic_k(parts.calib.len(), options.epsilon, options.beta).map_err(|e| match e {
        CalibrationError::TooFewCalibration { n_calib, .. } => too_few(n_calib),
        source => ResidualError::Calibration {
            log: name.clone(),
            source,
        },
    })?;
    let mut scale_k = Vec::with_capacity(h);
    for k in 0..h {
        let ss: f64 = parts.train.iter().map(|&i| all[i].r_k[k].powi(2)).sum();
        let sigma = (ss / parts.train.len() as f64).sqrt();
        if sigma.is_nan() || sigma <= 1e-9 {
            return Err(ResidualError::NoSpread {
                log: name,
                lead: k + 1,
                sigma,
            });
        }
        scale_k.push(sigma);
    }
    let score = |r: &ResidualHour| {
        r.r_k
            .iter()
            .zip(&scale_k)
            .map(|(r, s)| -r / s)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut scored: Vec<(f64, i64)> = parts.calib.iter().map(|&i| (score(&all[i]), all[i].time_utc)).collect();
    scored.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let theta = scored[k_star - 1].0;
    Ok(ModelResidual {
        floor_raise_k: scale_k.iter().map(|s| (theta * s).max(0.0)).collect(),
        scale_k,
        theta,
        epsilon: options.epsilon,
        beta: options.beta,
        n_shape: parts.train.len(),
        calibration_scores: scored.iter().map(|s| s.0).collect(),
        order_statistic_k: k_star,
        calib_hours_utc: scored.iter().map(|s| s.1).collect(),
        out_of_sample_from_utc: from,
        log: InputFile {
            path: name,
            sha256: digest,
            bytes: log_bytes.len() as u64,
        },
    })
}

/// Whether the air of `hour` stayed at or above ŷ − δ at every lead.
pub fn holds(residual: &ModelResidual, hour: &ResidualHour) -> bool {
    hour.r_k.iter().zip(&residual.floor_raise_k).all(|(r, d)| -r <= *d)
}

/// Share of `hours` whose air stayed at or above ŷ − δ at every lead (the
/// bound's coverage on hours it did not calibrate on).
pub fn coverage(residual: &ModelResidual, hours: &[ResidualHour]) -> f64 {
    if hours.is_empty() {
        return f64::NAN;
    }
    let held = hours.iter().filter(|r| holds(residual, r)).count();
    held as f64 / hours.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::log::{GreenhouseLog, LogReport, LogRow};
    use ddrmpc_online::encoding::fixture::example_artifact;

    /// A log the artifact's own model wrote (no noise), then perturbed.
    fn model_log(artifact: &Artifact, hours: usize, bias: impl Fn(usize) -> f64) -> GreenhouseLog {
        let t0 = 1_483_228_800; // 2017-01-01
        let mut x = vec![15.0; artifact.model.n_states()];
        let mut rows = Vec::new();
        for i in 0..hours {
            let amb = -5.0 + 5.0 * ((i as f64) * std::f64::consts::TAU / 24.0).sin();
            let ghi = (400.0 * (std::f64::consts::PI * ((i % 24) as f64 - 6.0) / 12.0).sin()).max(0.0);
            let u = 60_000.0 + 30_000.0 * ((i * 7 % 11) as f64 / 10.0);
            rows.push(LogRow {
                time_utc: t0 + i as i64 * 3600,
                air_c: Some(x[AIR]),
                heating_w: Some(u),
                temp_c: Some(amb),
                ghi_w_m2: Some(ghi),
                pipe_c: None,
            });
            let mut v = [0.0; 3];
            v[V_SOLAR] = ghi;
            v[V_AMBIENT] = amb;
            v[V_GROUND] = artifact.site.ground_c;
            x = artifact.model.step(&x, u, &v);
            x[AIR] += bias(i);
        }
        GreenhouseLog {
            path: "model.csv".into(),
            start_utc: t0,
            hours: rows,
            report: LogReport::default(),
        }
    }

    #[test]
    fn residuals_of_the_model_itself_vanish_and_a_known_drop_is_found() {
        let a = example_artifact(5);
        let exact = model_log(&a, 24 * 10, |_| 0.0);
        let r = residual_hours(&a, &exact, i64::MIN, &ResidualOptions::default());
        // 10 days, 24 h burn-in, the last H hours have no targets.
        assert_eq!(r.len(), 24 * 10 - 24 - 5);
        let worst = r.iter().flat_map(|r| &r.r_k).fold(0.0f64, |m, e| m.max(e.abs()));
        assert!(worst < 1e-9, "{worst}");
        // The air loses 0.3 K more every hour than the model knows; the
        // estimator carries part of it into the other nodes, so the residual
        // grows with the lead and stays negative.
        let b = -0.3;
        let drifting = model_log(&a, 24 * 10, |_| b);
        let r = residual_hours(&a, &drifting, i64::MIN, &ResidualOptions::default());
        let mid = &r[r.len() / 2];
        let last = &mid.r_k;
        assert!(last.iter().all(|&e| e < 0.0), "{last:?}");
        assert!(last[4] < last[0], "{last:?}");
        // The same residuals from the error recursion alone, without the log:
        // the prior's error e = x − x̂ starts at 0 (the log and the
        // estimator's initialisation both start at 15 °C) and follows
        // e⁺ = A e − L e_air + b·1_air; the plan starts from x̂ with the air
        // measured (error ẽ: e with its air zeroed), so lead k is off by
        // r_k = [Aᵏ ẽ + Σ_{j<k} Aʲ b·1_air]_air.
        let n = a.model.n_states();
        let a_times = |x: &[f64]| a.model.step(x, 0.0, &[0.0; 3]);
        let mut e = vec![0.0; n];
        for _ in 0..(mid.time_utc - drifting.start_utc) / 3600 {
            let e_air = e[AIR];
            e = a_times(&e);
            for (ei, li) in e.iter_mut().zip(&a.estimator.gain) {
                *ei -= li * e_air;
            }
            e[AIR] += b;
        }
        let mut plan_error = e.clone();
        plan_error[AIR] = 0.0;
        let mut bias_sum = vec![0.0; n];
        for (k, &got) in last.iter().enumerate() {
            plan_error = a_times(&plan_error);
            bias_sum = a_times(&bias_sum);
            bias_sum[AIR] += b;
            let want = plan_error[AIR] + bias_sum[AIR];
            assert!(
                (got - want).abs() < 1e-9,
                "lead {}: {got}, by the recursion {want}",
                k + 1
            );
        }
    }

    #[test]
    fn the_bound_is_the_order_statistic_of_the_calibration_scores() {
        let a = example_artifact(5);
        // Pseudo-random hourly drops in [−0.4, 0.2] K.
        let log = model_log(&a, 24 * 80, |i| ((i * 7919 % 613) as f64 / 612.0) * 0.6 - 0.4);
        let bytes = b"not the log's bytes; only digested";
        let opts = ResidualOptions::default();
        let m = fit_model_residual(&a, &log, bytes, None, &opts).unwrap();
        let n = m.calibration_scores.len();
        assert!((70..=76).contains(&n), "{n}");
        let k = order_statistic_k(n, 0.05, 0.10).unwrap();
        assert_eq!(m.order_statistic_k, k);
        assert_eq!(m.theta, m.calibration_scores[k - 1]);
        // By hand: every calibration hour's score recomputed from its residuals.
        let all = residual_hours(&a, &log, i64::MIN, &opts);
        for (s, t) in m.calibration_scores.iter().zip(&m.calib_hours_utc) {
            let r = all.iter().find(|r| r.time_utc == *t).unwrap();
            let by_hand = (0..5)
                .map(|j| -r.r_k[j] / m.scale_k[j])
                .fold(f64::NEG_INFINITY, f64::max);
            assert_eq!(*s, by_hand);
        }
        for j in 0..5 {
            assert!((m.floor_raise_k[j] - (m.theta * m.scale_k[j]).max(0.0)).abs() < 1e-15);
        }
        assert!(m.floor_raise_k.iter().all(|&d| d > 0.0), "{:?}", m.floor_raise_k);
        let cov = coverage(&m, &all);
        assert!(cov > 0.9, "{cov}");
        // A log too short for 45 calibration hours is refused with the numbers.
        let short = model_log(&a, 24 * 30, |_| -0.1);
        let e = fit_model_residual(&a, &short, bytes, None, &opts)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("691 decision hours have a complete 5-hour residual")
                && e.contains("need at least 45 (about 48 days"),
            "{e}"
        );
    }
}

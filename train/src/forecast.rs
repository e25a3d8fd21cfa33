//! The baseline forecaster of ARCHITECTURE §3.3: hourly-issued forecasts of ambient
//! temperature and cloud cover from a diurnal climatology plus a decaying
//! anomaly, T̂(t+k) = c(t+k) + φ^(k+1)·(T(t−1) − c(t−1)).
//!
//! This is a stand-in for a numerical-weather-prediction archive, which cannot
//! be had offline: a real forecaster with real errors on real weather, not
//! injected noise. A user's own archive in the same long format
//! (`issue_time_utc,valid_time_utc,temp_c,cloud_okta`, optionally `ghi_w_m2`)
//! works in its place everywhere an archive is read.
//!
//! Definitions, per variable (temperature, cloud cover) and per issue hour t:
//! - The history is the observations of the hours before t within the
//!   contiguous run of hours ("segment") that holds t, at most the last
//!   [`HISTORY_H`] = 336 h (14 days); shorter at the start of a segment
//!   (a growing window of at least one hour). A gap in the observation file
//!   (e.g. between two seasons) starts a new segment with a fresh history.
//! - c(h) = mean of the history at UTC hour of day h (any fixed time zone
//!   gives the same 24 classes). An hour of day that has no history yet
//!   (the first day of a segment) takes c(t−1), so its forecast is the
//!   decaying anomaly around the climatology of the latest hour.
//! - φ = lag-1 autocorrelation of the anomalies a = x − c(hour of day) over
//!   the history, Σ a_j a_{j+1} / Σ a_j² (the anomalies have zero mean by
//!   construction of c), clipped to [0, 0.99]; φ = 0 when the denominator is
//!   zero (a single hour, or a perfectly periodic history).
//! - Cloud forecasts are clipped to [0, 8] oktas.
//! - Persistence at the first hour t0 of a segment: there is no hour t0−1,
//!   so the only reading available at issue time is the one stamped t0 (an
//!   observation row's value is the reading at the start of its hour, taken
//!   at or just before it), and T̂(t0+k) = T(t0) for every lead k. This is the
//!   one issue of a segment that sees the reading stamped with its own issue
//!   hour; every later issue t sees only hours ≤ t−1.

use std::path::{Path, PathBuf};

use ddrmpc_online::time::{format_utc, HOUR_S};
use thiserror::Error;

use crate::formats::archive::{archive_csv, Numbers};
use crate::formats::{write_file_atomic, ArchiveRow, ObservationRow};

/// Length of the climatology and autocorrelation window [h] (14 days).
pub const HISTORY_H: usize = 336;
/// Default number of leads k = 0..H−1 (ARCHITECTURE §3.4).
pub const DEFAULT_HORIZON: usize = 5;
/// Header of the long-format forecast archive (ARCHITECTURE §3.3).
pub use crate::formats::archive::FORECAST_HEADER;
/// Largest cloud cover [okta].
const MAX_OKTA: f64 = 8.0;
/// Largest anomaly persistence φ.
const MAX_PHI: f64 = 0.99;

/// One observed hour as the forecaster needs it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HourlyWeather {
    /// Start of the hour [Unix s].
    pub time_utc: i64,
    pub temp_c: f64,
    pub cloud_okta: f64,
}

impl From<&ObservationRow> for HourlyWeather {
    fn from(row: &ObservationRow) -> Self {
        HourlyWeather {
            time_utc: row.time_utc,
            temp_c: row.temp_c,
            cloud_okta: row.cloud_okta,
        }
    }
}

/// One archive row: the forecast issued at `issue_time_utc` for the hour
/// starting at `valid_time_utc`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ForecastRow {
    pub issue_time_utc: i64,
    pub valid_time_utc: i64,
    pub temp_c: f64,
    pub cloud_okta: f64,
}

/// Why no forecast archive could be made.
#[derive(Debug, Error)]
pub enum ForecastError {
    #[error("horizon must be at least 1 hour, got {0}")]
    ZeroHorizon(usize),
    #[error("observation {index} ({time}): time is not on the hour")]
    NotOnTheHour { index: usize, time: String },
    #[error("observation {index} ({time}): times must increase strictly (previous {previous})")]
    NotIncreasing {
        index: usize,
        time: String,
        previous: String,
    },
    #[error("observation {index} ({time}): {field} is not finite ({value})")]
    NotFinite {
        index: usize,
        time: String,
        field: &'static str,
        value: f64,
    },
    #[error("cannot write the forecast archive {path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
}

/// The diurnal climatology and anomaly persistence of one variable over one
/// history window.
#[derive(Debug, Clone, PartialEq)]
pub struct AnomalyModel {
    /// c(h) for UTC hour of day h; `None` where the window has no such hour.
    pub climatology: [Option<f64>; 24],
    /// φ, already clipped to [0, 0.99].
    pub phi: f64,
}

fn hour_of_day(t_utc: i64) -> usize {
    (t_utc.rem_euclid(86_400) / HOUR_S) as usize
}

impl AnomalyModel {
    /// Fit on `values[j]` observed at `first_time_utc + j` hours (contiguous, non-empty).
    pub fn fit(first_time_utc: i64, values: &[f64]) -> AnomalyModel {
        let first_hour = hour_of_day(first_time_utc);
        let mut sum = [0.0_f64; 24];
        let mut count = [0_u32; 24];
        for (j, &x) in values.iter().enumerate() {
            let h = (first_hour + j) % 24;
            sum[h] += x;
            count[h] += 1;
        }
        let mut climatology = [None; 24];
        for ((c, &s), &n) in climatology.iter_mut().zip(&sum).zip(&count) {
            if n > 0 {
                *c = Some(s / n as f64);
            }
        }
        let anomaly = |j: usize| values[j] - climatology[(first_hour + j) % 24].unwrap_or(0.0);
        let mut lag0 = 0.0;
        let mut lag1 = 0.0;
        for j in 0..values.len() {
            let a = anomaly(j);
            lag0 += a * a;
            if j + 1 < values.len() {
                lag1 += a * anomaly(j + 1);
            }
        }
        let phi = if lag0 > 0.0 && (lag1 / lag0).is_finite() {
            (lag1 / lag0).clamp(0.0, MAX_PHI)
        } else {
            0.0
        };
        AnomalyModel { climatology, phi }
    }

    /// Forecast for lead k (valid hour `latest_time_utc + 1 + k`) from the
    /// latest value `latest` observed at `latest_time_utc` (the window's last hour).
    pub fn forecast(&self, latest_time_utc: i64, latest: f64, lead: usize) -> f64 {
        let c_latest = self.climatology[hour_of_day(latest_time_utc)].unwrap_or(latest);
        let valid = latest_time_utc + (lead as i64 + 1) * HOUR_S;
        let c_valid = self.climatology[hour_of_day(valid)].unwrap_or(c_latest);
        c_valid + self.phi.powi(lead as i32 + 1) * (latest - c_latest)
    }
}

/// Check that `hours` are on the hour, strictly increasing and finite.
fn validate(hours: &[HourlyWeather]) -> Result<(), ForecastError> {
    for (index, w) in hours.iter().enumerate() {
        let time = || format_utc(w.time_utc);
        if w.time_utc.rem_euclid(HOUR_S) != 0 {
            return Err(ForecastError::NotOnTheHour { index, time: time() });
        }
        if index > 0 && w.time_utc <= hours[index - 1].time_utc {
            return Err(ForecastError::NotIncreasing {
                index,
                time: time(),
                previous: format_utc(hours[index - 1].time_utc),
            });
        }
        for (field, value) in [("temp_c", w.temp_c), ("cloud_okta", w.cloud_okta)] {
            if !value.is_finite() {
                return Err(ForecastError::NotFinite {
                    index,
                    time: time(),
                    field,
                    value,
                });
            }
        }
    }
    Ok(())
}

/// Index ranges of the contiguous hourly runs of `hours` (sorted, validated).
pub fn segments(hours: &[HourlyWeather]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut start = 0;
    for i in 1..=hours.len() {
        if i == hours.len() || hours[i].time_utc != hours[i - 1].time_utc + HOUR_S {
            if i > start {
                out.push(start..i);
            }
            start = i;
        }
    }
    out
}

/// The baseline archive: one issue per observed hour, leads 0..horizon−1,
/// ordered by issue time then valid time.
pub fn baseline_forecasts(hours: &[HourlyWeather], horizon: usize) -> Result<Vec<ForecastRow>, ForecastError> {
    if horizon == 0 {
        return Err(ForecastError::ZeroHorizon(horizon));
    }
    validate(hours)?;
    let mut out = Vec::with_capacity(hours.len() * horizon);
    for seg in segments(hours) {
        let temp: Vec<f64> = hours[seg.clone()].iter().map(|w| w.temp_c).collect();
        let cloud: Vec<f64> = hours[seg.clone()].iter().map(|w| w.cloud_okta).collect();
        let seg_start_utc = hours[seg.start].time_utc;
        for i in 0..seg.len() {
            let issue = seg_start_utc + i as i64 * HOUR_S;
            if i == 0 {
                for k in 0..horizon {
                    out.push(ForecastRow {
                        issue_time_utc: issue,
                        valid_time_utc: issue + k as i64 * HOUR_S,
                        temp_c: temp[0],
                        cloud_okta: cloud[0].clamp(0.0, MAX_OKTA),
                    });
                }
                continue;
            }
            let lo = i.saturating_sub(HISTORY_H);
            let window_start = seg_start_utc + lo as i64 * HOUR_S;
            let latest_time = issue - HOUR_S;
            let temp_model = AnomalyModel::fit(window_start, &temp[lo..i]);
            let cloud_model = AnomalyModel::fit(window_start, &cloud[lo..i]);
            for k in 0..horizon {
                out.push(ForecastRow {
                    issue_time_utc: issue,
                    valid_time_utc: issue + k as i64 * HOUR_S,
                    temp_c: temp_model.forecast(latest_time, temp[i - 1], k),
                    cloud_okta: cloud_model.forecast(latest_time, cloud[i - 1], k).clamp(0.0, MAX_OKTA),
                });
            }
        }
    }
    Ok(out)
}

/// [`baseline_forecasts`] on observation rows.
pub fn forecast_observations(rows: &[ObservationRow], horizon: usize) -> Result<Vec<ForecastRow>, ForecastError> {
    let hours: Vec<HourlyWeather> = rows.iter().map(HourlyWeather::from).collect();
    baseline_forecasts(&hours, horizon)
}

impl From<&ForecastRow> for ArchiveRow {
    fn from(r: &ForecastRow) -> Self {
        ArchiveRow {
            issue_time_utc: r.issue_time_utc,
            valid_time_utc: r.valid_time_utc,
            temp_c: r.temp_c,
            cloud_okta: r.cloud_okta,
            ghi_w_m2: None,
        }
    }
}

/// The archive as CSV text with [`FORECAST_HEADER`] (values at four
/// decimals, [`crate::formats::archive::Numbers::Fixed4`]).
pub fn forecast_csv(rows: &[ForecastRow]) -> String {
    let rows: Vec<ArchiveRow> = rows.iter().map(ArchiveRow::from).collect();
    String::from_utf8(archive_csv(&rows, Numbers::Fixed4)).expect("the archive writer prints UTF-8")
}

/// Write the archive to `path` atomically.
pub fn write_forecast_csv(path: &Path, rows: &[ForecastRow]) -> Result<(), ForecastError> {
    write_file_atomic(path, forecast_csv(rows).as_bytes()).map_err(|source| ForecastError::Write {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_451_606_400; // 2016-01-01T00:00:00Z

    fn series(values: &[(f64, f64)]) -> Vec<HourlyWeather> {
        values
            .iter()
            .enumerate()
            .map(|(j, &(temp_c, cloud_okta))| HourlyWeather {
                time_utc: T0 + j as i64 * HOUR_S,
                temp_c,
                cloud_okta,
            })
            .collect()
    }

    // Hand calculation on 26 h: T = 10 + (hour of day) for 24 h, then 40 at
    // 00:00 and 41 at 01:00 of day 2. Issue at 02:00 of day 2 (i = 26): the
    // window is all 26 h. c(0) = (10 + 40)/2 = 25, c(1) = (11 + 41)/2 = 26,
    // c(h) = 10 + h for h ≥ 2. Anomalies: −15, −15, 0 × 22, +15, +15.
    // Σ a² = 4·225 = 900; Σ a_j a_{j+1} = 225 (hours 0–1) + 225 (24–25) = 450:
    // φ = 0.5. T(t−1) − c(t−1) = 41 − 26 = 15. Lead 0 (02:00): 12 + 0.5·15 =
    // 19.5; lead 1 (03:00): 13 + 0.25·15 = 16.75; lead 2: 14 + 0.125·15 = 15.875.
    #[test]
    fn hand_computed_forecast() {
        let mut v: Vec<(f64, f64)> = (0..24).map(|h| (10.0 + h as f64, 4.0)).collect();
        v.push((40.0, 4.0));
        v.push((41.0, 4.0));
        v.push((0.0, 4.0)); // observed at the issue hour: must not matter
        let hours = series(&v);
        let rows = baseline_forecasts(&hours, 3).unwrap();
        let issue = T0 + 26 * HOUR_S;
        let got: Vec<f64> = rows
            .iter()
            .filter(|r| r.issue_time_utc == issue)
            .map(|r| r.temp_c)
            .collect();
        assert_eq!(got.len(), 3);
        for (g, want) in got.iter().zip([19.5, 16.75, 15.875]) {
            assert!((g - want).abs() < 1e-12, "{got:?}");
        }
        // Constant cloud: zero anomalies, φ = 0, forecast = climatology = 4.
        assert!(rows.iter().all(|r| (r.cloud_okta - 4.0).abs() < 1e-12));
    }

    #[test]
    fn first_hour_is_persistence_and_first_day_follows_latest() {
        let hours = series(&[(5.0, 9.5), (7.0, 2.0), (6.0, 3.0)]);
        let rows = baseline_forecasts(&hours, 2).unwrap();
        assert_eq!(rows.len(), 6);
        // Issue 0: persistence of the reading at t0 (cloud clipped to 8).
        assert_eq!((rows[0].temp_c, rows[0].cloud_okta), (5.0, 8.0));
        assert_eq!(rows[1].valid_time_utc, T0 + HOUR_S);
        // Issue 1: one hour of history, c = T(t0) everywhere: persistence.
        assert_eq!((rows[2].temp_c, rows[3].temp_c), (5.0, 5.0));
        // Issue 2: hours of day without history take c(t−1) = T(t−1) = 7.
        assert_eq!((rows[4].temp_c, rows[5].temp_c), (7.0, 7.0));
    }

    #[test]
    fn gap_starts_a_fresh_segment() {
        let mut hours = series(&[(1.0, 0.0), (2.0, 0.0), (3.0, 0.0)]);
        hours[2].time_utc += 10 * HOUR_S;
        assert_eq!(segments(&hours), vec![0..2, 2..3]);
        let rows = baseline_forecasts(&hours, 1).unwrap();
        // The issue after the gap is persistence of its own reading, not of hour 1.
        assert_eq!(rows[2].issue_time_utc, hours[2].time_utc);
        assert_eq!(rows[2].temp_c, 3.0);
    }

    #[test]
    fn phi_is_clipped() {
        // Day 1 alternates ±1 and day 2 is its negative: c ≡ 0, the anomalies
        // are the values, Σ a_j a_{j+1} = −46 + 1 < 0, so φ is clipped to 0.
        let alt: Vec<f64> = (0..48)
            .map(|j: i32| if (j % 2 == 0) == (j < 24) { 1.0 } else { -1.0 })
            .collect();
        let m = AnomalyModel::fit(T0, &alt);
        assert!(m.climatology.iter().all(|c| c.unwrap().abs() < 1e-15));
        assert_eq!(m.phi, 0.0);
        // A slow trend over 14 days: anomalies strongly persistent, φ ≤ 0.99.
        let trend: Vec<f64> = (0..HISTORY_H).map(|j| j as f64).collect();
        let m = AnomalyModel::fit(T0, &trend);
        assert!(m.phi > 0.9 && m.phi <= MAX_PHI, "{}", m.phi);
    }

    #[test]
    fn rejects_bad_input() {
        let mut hours = series(&[(1.0, 0.0), (2.0, 0.0)]);
        assert!(matches!(
            baseline_forecasts(&hours, 0),
            Err(ForecastError::ZeroHorizon(0))
        ));
        hours[1].time_utc = hours[0].time_utc;
        let e = baseline_forecasts(&hours, 1).unwrap_err();
        assert!(e.to_string().contains("observation 1 (2016-01-01T00:00:00Z)"), "{e}");
        hours[1].time_utc = T0 + 1800;
        assert!(matches!(
            baseline_forecasts(&hours, 1),
            Err(ForecastError::NotOnTheHour { index: 1, .. })
        ));
        hours[1].time_utc = T0 + HOUR_S;
        hours[1].temp_c = f64::NAN;
        assert!(matches!(
            baseline_forecasts(&hours, 1),
            Err(ForecastError::NotFinite { field: "temp_c", .. })
        ));
    }

    #[test]
    fn formatting_is_fixed_and_has_no_negative_zero() {
        use crate::formats::archive::format_fixed4;
        assert_eq!(format_fixed4(-0.00001), "0.0000");
        assert_eq!(format_fixed4(1.23456), "1.2346");
        let rows = [ForecastRow {
            issue_time_utc: T0,
            valid_time_utc: T0 + HOUR_S,
            temp_c: -3.5,
            cloud_okta: 8.0,
        }];
        assert_eq!(
            forecast_csv(&rows),
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2016-01-01T00:00:00Z,2016-01-01T01:00:00Z,-3.5000,8.0000\n"
        );
    }
}

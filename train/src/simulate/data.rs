//! The weather of a closed-loop run: observed disturbances for the plant and
//! the forecasts each decision sees (ARCHITECTURE §3.3, §8).
//!
//! Decision hour t sees the forecast issued at t for hours t..t+H−1. When the
//! archive has no issue at t, the latest issue before t is used (an as-of
//! join, as an operator's controller would); a valid hour that issue does
//! not cover takes its latest covered value (persistence of the forecast).
//! PB's "forecast" is the observed weather for t..t+H−1; past the last
//! observation it repeats the last observed value.

use std::collections::{BTreeMap, HashMap};

use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, HOUR_S};

use crate::formats::{ArchiveRow, ObservationRow};

#[derive(Debug, thiserror::Error)]
pub enum DataError {
    #[error("no observation for the decision hour {time}: the plant needs the true weather of every hour")]
    NoObservation { time: String },
    #[error("no forecast issued at or before the decision hour {time}")]
    NoForecast { time: String },
    #[error("the evaluation window is empty")]
    Empty,
}

/// The weather of a run, one entry per decision hour (H per hour for the
/// look-ahead arrays, row-major: index i·H + k is lead k of hour i).
#[derive(Debug, Clone, PartialEq)]
pub struct EvalWeather {
    pub horizon: usize,
    pub hours_utc: Vec<i64>,
    /// Observed ambient of each decision hour [°C].
    pub ambient_c: Vec<f64>,
    /// Observed GHI of each decision hour [W/m²].
    pub ghi_w_m2: Vec<f64>,
    /// Observed cloud cover of each decision hour [okta] (a plant's sky term).
    pub cloud_okta: Vec<f64>,
    pub forecast_ambient_c: Vec<f64>,
    pub forecast_solar_w_m2: Vec<f64>,
    /// Observed weather of hours t..t+H−1 (PB's forecast).
    pub true_ambient_c: Vec<f64>,
    pub true_solar_w_m2: Vec<f64>,
    /// Hour i has a forecast issued exactly at t and observations for all of
    /// t..t+H−1, so w = true − forecast is a genuine error sample (ARCHITECTURE §3.4).
    pub complete_sample: Vec<bool>,
}

impl EvalWeather {
    pub fn len(&self) -> usize {
        self.hours_utc.len()
    }

    pub fn is_empty(&self) -> bool {
        self.hours_utc.is_empty()
    }

    pub fn lead_range(&self, i: usize) -> std::ops::Range<usize> {
        i * self.horizon..(i + 1) * self.horizon
    }
}

/// Where the forecasts are: latitude and longitude turn forecast cloud into
/// irradiance (Kasten–Czeplak, ARCHITECTURE §3.2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Location {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
}

/// Assemble the weather of `hours` decision hours from `start_utc`.
pub fn eval_weather(
    observations: &[ObservationRow],
    archive: &[ArchiveRow],
    location: Location,
    start_utc: i64,
    hours: usize,
    horizon: usize,
) -> Result<EvalWeather, DataError> {
    if hours == 0 || horizon == 0 {
        return Err(DataError::Empty);
    }
    let end_utc = start_utc + hours as i64 * HOUR_S;
    let obs: HashMap<i64, &ObservationRow> = observations.iter().map(|r| (r.time_utc, r)).collect();
    let mut issues: BTreeMap<i64, Vec<&ArchiveRow>> = BTreeMap::new();
    for r in archive {
        // An issue at or after the window's end is never seen by a decision in it.
        if r.issue_time_utc < end_utc {
            issues.entry(r.issue_time_utc).or_default().push(r);
        }
    }
    for rows in issues.values_mut() {
        rows.sort_by_key(|r| r.valid_time_utc);
    }
    let forecast_solar = |r: &ArchiveRow| -> f64 {
        r.ghi_w_m2.unwrap_or_else(|| {
            ghi_from_cloud_w_m2(
                r.valid_time_utc,
                r.cloud_okta,
                location.latitude_deg,
                location.longitude_deg,
            )
        })
    };
    let mut w = EvalWeather {
        horizon,
        hours_utc: Vec::with_capacity(hours),
        ambient_c: Vec::with_capacity(hours),
        ghi_w_m2: Vec::with_capacity(hours),
        cloud_okta: Vec::with_capacity(hours),
        forecast_ambient_c: Vec::with_capacity(hours * horizon),
        forecast_solar_w_m2: Vec::with_capacity(hours * horizon),
        true_ambient_c: Vec::with_capacity(hours * horizon),
        true_solar_w_m2: Vec::with_capacity(hours * horizon),
        complete_sample: Vec::with_capacity(hours),
    };
    for i in 0..hours {
        let t = start_utc + i as i64 * HOUR_S;
        let now = obs
            .get(&t)
            .ok_or_else(|| DataError::NoObservation { time: format_utc(t) })?;
        w.hours_utc.push(t);
        w.ambient_c.push(now.temp_c);
        w.ghi_w_m2.push(now.ghi_w_m2);
        w.cloud_okta.push(now.cloud_okta);
        let (&issue, rows) = issues
            .range(..=t)
            .next_back()
            .ok_or_else(|| DataError::NoForecast { time: format_utc(t) })?;
        let mut complete = issue == t;
        let mut last_true = (now.temp_c, now.ghi_w_m2);
        for k in 0..horizon {
            let valid = t + k as i64 * HOUR_S;
            let at = rows.partition_point(|r| r.valid_time_utc <= valid);
            let row = rows[at.saturating_sub(1)];
            complete &= row.valid_time_utc == valid;
            w.forecast_ambient_c.push(row.temp_c);
            w.forecast_solar_w_m2.push(forecast_solar(row));
            match obs.get(&valid) {
                Some(o) => last_true = (o.temp_c, o.ghi_w_m2),
                None => complete = false,
            }
            w.true_ambient_c.push(last_true.0);
            w.true_solar_w_m2.push(last_true.1);
        }
        w.complete_sample.push(complete);
    }
    Ok(w)
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_483_228_800; // 2017-01-01T00:00:00Z

    fn obs(i: i64, temp_c: f64, ghi: f64) -> ObservationRow {
        ObservationRow {
            time_utc: T0 + i * HOUR_S,
            temp_c,
            cloud_okta: 4.0,
            ghi_w_m2: ghi,
            temp_filled: false,
            cloud_filled: false,
            ghi_filled: false,
            ghi_from_irradiance: true,
        }
    }

    #[test]
    fn decisions_see_the_issue_at_t_else_the_latest_before() {
        let observations: Vec<ObservationRow> = (0..4).map(|i| obs(i, i as f64, 10.0 * i as f64)).collect();
        let row = |issue: i64, k: i64, temp_c: f64| ArchiveRow {
            issue_time_utc: T0 + issue * HOUR_S,
            valid_time_utc: T0 + (issue + k) * HOUR_S,
            temp_c,
            cloud_okta: 0.0,
            ghi_w_m2: Some(temp_c * 100.0),
        };
        // Issues at hours 0 and 1 only, two leads each.
        let archive = vec![row(0, 0, 0.5), row(0, 1, 1.5), row(1, 0, 1.25), row(1, 1, 2.25)];
        let loc = Location {
            latitude_deg: 41.0,
            longitude_deg: -88.0,
        };
        let w = eval_weather(&observations, &archive, loc, T0, 3, 2).unwrap();
        assert_eq!(w.forecast_ambient_c, [0.5, 1.5, 1.25, 2.25, 2.25, 2.25]);
        assert_eq!(w.forecast_solar_w_m2[1], 150.0);
        assert_eq!(w.complete_sample, [true, true, false]);
        // PB sees the truth; past the last observation (hour 3) it persists.
        assert_eq!(w.true_ambient_c, [0.0, 1.0, 1.0, 2.0, 2.0, 3.0]);
        assert_eq!(w.ambient_c, [0.0, 1.0, 2.0]);
        assert!(eval_weather(&observations, &archive, loc, T0, 5, 2).is_err());
        assert!(eval_weather(&observations, &archive, loc, T0 - HOUR_S, 1, 2).is_err());
    }
}

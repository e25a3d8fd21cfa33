//! Forecast error samples (ARCHITECTURE §3.4): for every decision hour t of a
//! season, w_amb(t) = (T_obs(t+k) − T̂(t+k|t))_{k<H} and w_sol(t) likewise
//! for solar, so that true = forecast + w.
//!
//! T̂(t+k|t) is the latest forecast issued at or before t for the valid hour
//! t+k (a backward as-of join on issue time per valid time, with polars), so
//! an hourly baseline archive and a 6-hourly NWP archive are read the same
//! way. Forecast solar is the archive's `ghi_w_m2` where it has that column,
//! else Kasten–Czeplak on the forecast cloud cover for the valid hour at the
//! site (ARCHITECTURE §3.2); measured solar is the observation file's `ghi_w_m2`.
//!
//! A decision hour is kept only if every lead has a forecast and every hour
//! t..t+H−1 is observed; valid hours may run past the season's end.
//!
//! Both files come in as the values of their readers ([`crate::formats`]),
//! which refuse what their writers would not write and name the file, line
//! and column of what they refuse. On top of those, the archive must have a
//! `cloud_okta` column, a value in every row of its `ghi_w_m2` column when
//! it has one ([`ForecastArchive::check_for_samples`]), times on the hour
//! and no repeated (issue, valid) pair.

mod archive;

use archive::{latest_issue_rows, sorted_forecast_keys};
use std::path::PathBuf;

use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, HOUR_S};
use polars::prelude::{AsofJoinBy, AsofStrategy, Column, DataFrame, PolarsError};
use thiserror::Error;

use crate::formats::{ArchiveRow, ForecastArchive, FormatError, ObservationRow};
use crate::site::{Season, Site};

/// Forecast errors of one season, one row per kept decision hour, in time order.
#[derive(Debug, Clone, PartialEq)]
pub struct ErrorSamples {
    pub horizon: usize,
    /// Decision hours t [Unix s].
    pub decision_hours_utc: Vec<i64>,
    /// w_amb(t) [K], `horizon` entries each: observed − forecast ambient temperature.
    pub ambient: Vec<Vec<f64>>,
    /// w_sol(t) [W/m²]: measured − forecast solar irradiance.
    pub solar: Vec<Vec<f64>>,
    /// T̂(t+k|t) [°C].
    pub forecast_ambient_c: Vec<Vec<f64>>,
    /// Forecast solar irradiance for t+k [W/m²].
    pub forecast_solar_w_m2: Vec<Vec<f64>>,
    /// Issue time of the forecast used for each lead [Unix s] (≤ t).
    pub issue_times_utc: Vec<Vec<i64>>,
}

impl ErrorSamples {
    /// No decision hours yet, `horizon` leads each.
    pub fn empty(horizon: usize) -> Self {
        ErrorSamples {
            horizon,
            decision_hours_utc: Vec::new(),
            ambient: Vec::new(),
            solar: Vec::new(),
            forecast_ambient_c: Vec::new(),
            forecast_solar_w_m2: Vec::new(),
            issue_times_utc: Vec::new(),
        }
    }

    /// Append one decision hour's row (the fields in declaration order).
    fn push(&mut self, t: i64, ambient: Vec<f64>, solar: Vec<f64>, f_amb: Vec<f64>, f_sol: Vec<f64>, issues: Vec<i64>) {
        self.decision_hours_utc.push(t);
        self.ambient.push(ambient);
        self.solar.push(solar);
        self.forecast_ambient_c.push(f_amb);
        self.forecast_solar_w_m2.push(f_sol);
        self.issue_times_utc.push(issues);
    }

    /// The rows whose decision hour `keep` accepts, in order.
    pub fn retain_hours(self, keep: impl Fn(i64) -> bool) -> ErrorSamples {
        let mut out = ErrorSamples::empty(self.horizon);
        let rows = self
            .decision_hours_utc
            .into_iter()
            .zip(self.ambient)
            .zip(self.solar)
            .zip(self.forecast_ambient_c)
            .zip(self.forecast_solar_w_m2)
            .zip(self.issue_times_utc);
        for (((((t, a), s), fa), fs), i) in rows {
            if keep(t) {
                out.push(t, a, s, fa, fs, i);
            }
        }
        out
    }

    /// Number of decision hours.
    pub fn len(&self) -> usize {
        self.decision_hours_utc.len()
    }

    pub fn is_empty(&self) -> bool {
        self.decision_hours_utc.is_empty()
    }

    /// Whether decision hour `i` is a night hour: its solar error is exactly
    /// zero at every lead (no sun in the forecast nor in the measurement).
    pub fn is_night(&self, i: usize) -> bool {
        self.solar[i].iter().all(|&w| w == 0.0)
    }

    /// Fraction of decision hours that are night hours (0 when empty).
    pub fn night_fraction(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        (0..self.len()).filter(|&i| self.is_night(i)).count() as f64 / self.len() as f64
    }
}

/// Why error samples could not be built.
#[derive(Debug, Error)]
pub enum SamplesError {
    #[error("horizon must be at least 1 hour, got {0}")]
    ZeroHorizon(usize),
    #[error("season {start} .. {end} holds no hour")]
    EmptySeason { start: String, end: String },
    /// A file's format, or a row the samples refuse (off the hour, a repeat).
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error("{path}: as-of join: {source}")]
    Polars { path: PathBuf, source: PolarsError },
}

/// Build the error samples of `season` from the observations and a
/// forecast archive (ARCHITECTURE §3.3 formats) for `site`, with `horizon` leads.
pub fn error_samples(
    observations: &[ObservationRow],
    forecasts: &ForecastArchive,
    site: &Site,
    season: &Season,
    horizon: usize,
) -> Result<ErrorSamples, SamplesError> {
    error_samples_at(
        observations,
        forecasts,
        site.latitude_deg,
        site.longitude_deg,
        season,
        horizon,
    )
}

/// [`error_samples`] for a site given by its position only.
pub fn error_samples_at(
    obs: &[ObservationRow],
    forecasts: &ForecastArchive,
    latitude_deg: f64,
    longitude_deg: f64,
    season: &Season,
    horizon: usize,
) -> Result<ErrorSamples, SamplesError> {
    if horizon == 0 {
        return Err(SamplesError::ZeroHorizon(horizon));
    }
    let first = season.start_utc.div_euclid(HOUR_S) * HOUR_S;
    let first = if first < season.start_utc {
        first + HOUR_S
    } else {
        first
    };
    let decision_hours: Vec<i64> = (first..season.end_utc).step_by(HOUR_S as usize).collect();
    if decision_hours.is_empty() {
        return Err(SamplesError::EmptySeason {
            start: format_utc(season.start_utc),
            end: format_utc(season.end_utc),
        });
    }

    // On the hour and strictly increasing: the reader refuses anything else.
    forecasts.check_for_samples()?;
    let archive = forecasts;
    let order = sorted_forecast_keys(archive)?;

    let n = decision_hours.len() * horizon;
    let mut grid_t = Vec::with_capacity(n);
    let mut grid_v = Vec::with_capacity(n);
    for &t in &decision_hours {
        for k in 0..horizon {
            grid_t.push(t);
            grid_v.push(t + k as i64 * HOUR_S);
        }
    }
    let has_ghi = archive.has_ghi();
    let matched = latest_issue_rows(archive.path(), &archive.rows, &order, grid_t, grid_v)?;

    let mut out = ErrorSamples::empty(horizon);
    'hours: for (d, &t) in decision_hours.iter().enumerate() {
        let mut w_amb = Vec::with_capacity(horizon);
        let mut w_sol = Vec::with_capacity(horizon);
        let mut f_amb = Vec::with_capacity(horizon);
        let mut f_sol = Vec::with_capacity(horizon);
        let mut issues = Vec::with_capacity(horizon);
        for k in 0..horizon {
            let v = t + k as i64 * HOUR_S;
            let Some(row) = matched[d * horizon + k] else {
                continue 'hours;
            };
            let Ok(o) = obs.binary_search_by_key(&v, |o| o.time_utc) else {
                continue 'hours;
            };
            let (f, o) = (&archive.rows[row], &obs[o]);
            let fs = match f.ghi_w_m2 {
                Some(g) if has_ghi => g,
                _ => ghi_from_cloud_w_m2(v, f.cloud_okta, latitude_deg, longitude_deg),
            };
            w_amb.push(o.temp_c - f.temp_c);
            w_sol.push(o.ghi_w_m2 - fs);
            f_amb.push(f.temp_c);
            f_sol.push(fs);
            issues.push(f.issue_time_utc);
        }
        out.push(t, w_amb, w_sol, f_amb, f_sol, issues);
    }
    Ok(out)
}

/// Per-lead bias (mean of forecast − true, i.e. −mean w) and RMSE (of w).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LeadSkill {
    pub bias: Vec<f64>,
    pub rmse: Vec<f64>,
}

/// [`LeadSkill`] of error vectors `w` with `horizon` entries each (NaN when empty).
pub fn lead_skill(w: &[Vec<f64>], horizon: usize) -> LeadSkill {
    let n = w.len() as f64;
    let (bias, rmse) = (0..horizon)
        .map(|k| {
            let sum: f64 = w.iter().map(|row| row[k]).sum();
            let sum_sq: f64 = w.iter().map(|row| row[k] * row[k]).sum();
            (-sum / n, (sum_sq / n).sqrt())
        })
        .unzip();
    LeadSkill { bias, rmse }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_483_228_800; // 2017-01-01T00:00:00Z
                                   // New York: 00–04 UTC in January is night.
    const LAT: f64 = 40.64;
    const LON: f64 = -73.78;

    use crate::formats::Observations;
    use std::path::{Path, PathBuf};

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    /// The samples of the two files as the pipeline reads them.
    fn samples_of(
        obs: &Path,
        fc: &Path,
        lat: f64,
        lon: f64,
        season: &Season,
        h: usize,
    ) -> Result<ErrorSamples, SamplesError> {
        let obs = Observations::read(obs)?;
        let fc = ForecastArchive::read(fc)?;
        error_samples_at(&obs.rows, &fc, lat, lon, season, h)
    }

    fn obs_text(temps: &[f64]) -> String {
        let mut s = String::from(crate::formats::observations::OBSERVATIONS_HEADER);
        s.push('\n');
        for (j, t) in temps.iter().enumerate() {
            s.push_str(&format!("{},{t},0,0,0,0,0,cloud\n", format_utc(T0 + j as i64 * HOUR_S)));
        }
        s
    }

    fn fc_line(issue_h: i64, valid_h: i64, temp_c: f64) -> String {
        format!(
            "{},{},{temp_c},0\n",
            format_utc(T0 + issue_h * HOUR_S),
            format_utc(T0 + valid_h * HOUR_S)
        )
    }

    // Observed 0, 1, 2, 3, 4 °C at 00..04. Archive: issue 00 for 00..02 at
    // 10 °C, issue 01 for 01..03 at 20 °C, issue 03 for 03..04 at 30 °C
    // (listed out of order). Horizon 2, season 00..03:
    // t=00: issue 00 for 00, 01 → w = (0−10, 1−10);
    // t=01: issue 01 for 01, 02 (not 00) → w = (1−20, 2−20);
    // t=02: issue 01 for 02, 03 (issue 03 is after t) → w = (2−20, 3−20).
    #[test]
    fn latest_issue_at_or_before_t_and_sign() {
        let dir = tempfile::tempdir().unwrap();
        let obs = write(dir.path(), "obs.csv", &obs_text(&[0.0, 1.0, 2.0, 3.0, 4.0]));
        let mut fc = String::from("issue_time_utc,valid_time_utc,temp_c,cloud_okta\n");
        for (i, v, x) in [(3, 3, 30.0), (0, 0, 10.0), (0, 1, 10.0), (0, 2, 10.0), (1, 1, 20.0)] {
            fc.push_str(&fc_line(i, v, x));
        }
        for (i, v, x) in [(1, 2, 20.0), (1, 3, 20.0), (3, 4, 30.0)] {
            fc.push_str(&fc_line(i, v, x));
        }
        let fc = write(dir.path(), "fc.csv", &fc);
        let season = Season {
            start_utc: T0,
            end_utc: T0 + 3 * HOUR_S,
        };
        let s = samples_of(&obs, &fc, LAT, LON, &season, 2).unwrap();
        assert_eq!(s.decision_hours_utc, vec![T0, T0 + HOUR_S, T0 + 2 * HOUR_S]);
        assert_eq!(
            s.ambient,
            vec![vec![-10.0, -9.0], vec![-19.0, -18.0], vec![-18.0, -17.0]]
        );
        assert_eq!(s.forecast_ambient_c[1], vec![20.0, 20.0]);
        assert_eq!(s.issue_times_utc[2], vec![T0 + HOUR_S, T0 + HOUR_S]);
        // Night: Kasten–Czeplak gives 0 and the measurement is 0.
        assert_eq!(s.night_fraction(), 1.0);
        let skill = lead_skill(&s.ambient, 2);
        assert!((skill.bias[0] - 47.0 / 3.0).abs() < 1e-12);
        assert!((skill.rmse[1] - ((81.0 + 324.0 + 289.0) / 3.0_f64).sqrt()).abs() < 1e-12);

        // Horizon 3: t=00 needs valid 02 (issue 00 has it), t=01 needs 03 (issue 01), t=02
        // needs 04 whose only forecast is issued at 03 > t: dropped.
        let s = samples_of(&obs, &fc, LAT, LON, &season, 3).unwrap();
        assert_eq!(s.decision_hours_utc, vec![T0, T0 + HOUR_S]);
    }

    #[test]
    fn missing_observations_drop_the_hour_and_archive_solar_is_used() {
        let dir = tempfile::tempdir().unwrap();
        let mut text = obs_text(&[0.0, 1.0, 2.0, 3.0]);
        // Remove hour 02: decision hours whose window needs it go.
        let line = format!("{},2,", format_utc(T0 + 2 * HOUR_S));
        text = text
            .lines()
            .filter(|l| !l.starts_with(&line))
            .map(|l| format!("{l}\n"))
            .collect();
        let obs = write(dir.path(), "obs.csv", &text);
        let mut fc = String::from("issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2\n");
        for i in 0..4 {
            for k in 0..2 {
                fc.push_str(&format!(
                    "{},{},5,8,{}\n",
                    format_utc(T0 + i * HOUR_S),
                    format_utc(T0 + (i + k) * HOUR_S),
                    7 + k
                ));
            }
        }
        let fc = write(dir.path(), "fc.csv", &fc);
        let season = Season {
            start_utc: T0,
            end_utc: T0 + 4 * HOUR_S,
        };
        let s = samples_of(&obs, &fc, LAT, LON, &season, 2).unwrap();
        assert_eq!(s.decision_hours_utc, vec![T0]);
        assert_eq!(s.forecast_solar_w_m2[0], vec![7.0, 8.0]);
        assert_eq!(s.solar[0], vec![-7.0, -8.0]);
        assert_eq!(s.night_fraction(), 0.0);
    }

    #[test]
    fn errors_name_file_line_and_column() {
        let dir = tempfile::tempdir().unwrap();
        let obs = write(dir.path(), "obs.csv", &obs_text(&[0.0, 1.0]));
        let season = Season {
            start_utc: T0,
            end_utc: T0 + HOUR_S,
        };
        let bad_time = write(
            dir.path(),
            "fc.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,1,0\n\
             2017-01-01 01:00,2017-01-01T01:00:00Z,1,0\n",
        );
        let e = samples_of(&obs, &bad_time, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc.csv: line 3: column `issue_time_utc`"), "{e}");
        let bad_number = write(
            dir.path(),
            "fc2.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,warm,0\n",
        );
        let e = samples_of(&obs, &bad_number, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc2.csv: line 2: column `temp_c`: \"warm\""), "{e}");
        let missing = write(dir.path(), "fc3.csv", "issue_time_utc,valid_time_utc,temp_c\n");
        let e = samples_of(&obs, &missing, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing column `cloud_okta`"), "{e}");
        let duplicate = write(
            dir.path(),
            "fc4.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,1,0\n\
             2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,2,0\n",
        );
        let e = samples_of(&obs, &duplicate, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc4.csv: line 3: repeats"), "{e}");
        let before_issue = write(
            dir.path(),
            "fc5.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T01:00:00Z,2017-01-01T00:00:00Z,1,0\n",
        );
        let e = samples_of(&obs, &before_issue, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc5.csv: line 2: column `valid_time_utc`: is before"), "{e}");
        // A `ghi_w_m2` column is the forecast solar: a hole in it is refused.
        let ghi_hole = write(
            dir.path(),
            "fc6.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,1,0,5\n\
             2017-01-01T00:00:00Z,2017-01-01T01:00:00Z,1,0,\n",
        );
        let e = samples_of(&obs, &ghi_hole, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fc6.csv: line 3: column `ghi_w_m2`: \"\" is not a finite number"),
            "{e}"
        );
        // Lines are the file's, blank lines counted.
        let off_hour = write(
            dir.path(),
            "fc7.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,1,0\n\n\
             2017-01-01T00:00:00Z,2017-01-01T01:30:00Z,1,0\n",
        );
        let e = samples_of(&obs, &off_hour, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("fc7.csv: line 4: valid_time_utc 2017-01-01T01:30:00Z is not on the hour"),
            "{e}"
        );
        // The observation file is read by its own reader.
        let mut text = obs_text(&[0.0, 1.0]);
        text.push_str("2017-01-01T02:30:00Z,2,0,0,0,0,0,cloud\n");
        let obs_off_hour = write(dir.path(), "obs2.csv", &text);
        let e = samples_of(&obs_off_hour, &duplicate, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("obs2.csv: line 4: column `time_utc`: not on the hour"),
            "{e}"
        );
        let obs_header = write(
            dir.path(),
            "obs3.csv",
            "time_utc,temp_c,ghi_w_m2\n2017-01-01T00:00:00Z,1,0\n",
        );
        assert!(matches!(
            samples_of(&obs_header, &duplicate, LAT, LON, &season, 1),
            Err(SamplesError::Format(FormatError::Header { .. }))
        ));
        assert!(matches!(
            samples_of(&obs, &duplicate, LAT, LON, &season, 0),
            Err(SamplesError::ZeroHorizon(0))
        ));
    }
}

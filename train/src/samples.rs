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

use std::path::{Path, PathBuf};

use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};
use polars::prelude::*;
use thiserror::Error;

use crate::site::{Season, Site};

/// Join keys are i64 milliseconds, polars' datetime resolution.
const MS_PER_S: i64 = 1000;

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
    #[error("{path}: header lacks column `{column}` (found {found:?})")]
    MissingColumn {
        path: PathBuf,
        column: &'static str,
        found: Vec<String>,
    },
    #[error("{path}: line {line}: column `{column}`: {text:?} is not {expected}")]
    BadValue {
        path: PathBuf,
        line: usize,
        column: &'static str,
        text: String,
        expected: &'static str,
    },
    #[error("{path}: line {line}: {reason}")]
    BadRow { path: PathBuf, line: usize, reason: String },
    #[error("{path}: {source}")]
    Polars { path: PathBuf, source: PolarsError },
}

/// What a column must hold.
#[derive(Clone, Copy)]
enum Kind {
    Time,
    Number,
}

/// Read `columns` of the CSV at `path` (lazy scan, every field as text, then
/// parsed), refusing any field that does not parse; `optional` columns are
/// read when present. Columns come back renamed with the prefix `prefix`,
/// times as i64 milliseconds (parsed by [`parse_utc`], which names the
/// offending text), numbers as f64.
fn read_columns(
    path: &Path,
    prefix: &str,
    columns: &[(&'static str, Kind)],
    optional: &[(&'static str, Kind)],
) -> Result<(DataFrame, Vec<&'static str>), SamplesError> {
    let polars_err = |source| SamplesError::Polars {
        path: path.to_path_buf(),
        source,
    };
    let source = PlRefPath::try_from_path(path).map_err(polars_err)?;
    let mut lf = LazyCsvReader::new(source)
        .with_has_header(true)
        .with_infer_schema_length(Some(0))
        .finish()
        .map_err(polars_err)?;
    let schema = lf.collect_schema().map_err(polars_err)?;
    let found: Vec<String> = schema.iter_names().map(|n| n.to_string()).collect();
    let mut present: Vec<(&'static str, Kind)> = Vec::new();
    for &(column, kind) in columns {
        if !found.iter().any(|f| f == column) {
            return Err(SamplesError::MissingColumn {
                path: path.to_path_buf(),
                column,
                found,
            });
        }
        present.push((column, kind));
    }
    present.extend(optional.iter().filter(|(c, _)| found.iter().any(|f| f == c)));
    let mut exprs = Vec::new();
    for &(column, kind) in &present {
        if let Kind::Number = kind {
            exprs.push(col(column).cast(DataType::Float64).alias(format!("{prefix}{column}")));
        }
        exprs.push(col(column).alias(format!("raw_{column}")));
    }
    let mut df = lf.select(exprs).collect().map_err(polars_err)?;
    for &(column, kind) in &present {
        let raw = df.column(&format!("raw_{column}")).map_err(polars_err)?;
        let raw = raw.str().map_err(polars_err)?;
        let bad = |i: usize, text: Option<&str>| SamplesError::BadValue {
            path: path.to_path_buf(),
            line: i + 2,
            column,
            text: text.unwrap_or("").to_string(),
            expected: match kind {
                Kind::Time => "a UTC time YYYY-MM-DDTHH:MM:SSZ",
                Kind::Number => "a finite number",
            },
        };
        match kind {
            Kind::Time => {
                let mut times_ms = Vec::with_capacity(raw.len());
                for (i, text) in raw.iter().enumerate() {
                    match text.map(parse_utc) {
                        Some(Ok(t)) => times_ms.push(t * MS_PER_S),
                        _ => return Err(bad(i, text)),
                    }
                }
                df.with_column(Column::new(format!("{prefix}{column}").into(), times_ms))
                    .map_err(polars_err)?;
            }
            Kind::Number => {
                let parsed = df.column(&format!("{prefix}{column}")).map_err(polars_err)?;
                let parsed = parsed.f64().map_err(polars_err)?;
                if let Some(i) = parsed.iter().position(|x| !x.is_some_and(f64::is_finite)) {
                    return Err(bad(i, raw.get(i)));
                }
            }
        }
    }
    let keep: Vec<String> = present.iter().map(|(c, _)| format!("{prefix}{c}")).collect();
    let df = df.select(keep).map_err(polars_err)?;
    Ok((df, present.iter().map(|(c, _)| *c).collect()))
}

fn i64_values(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<i64>, SamplesError> {
    let polars_err = |source| SamplesError::Polars {
        path: path.to_path_buf(),
        source,
    };
    let c = df.column(name).map_err(polars_err)?;
    Ok(c.i64()
        .map_err(polars_err)?
        .iter()
        .map(|v| v.unwrap_or(i64::MIN))
        .collect())
}

fn f64_values(df: &DataFrame, name: &str, path: &Path) -> Result<Vec<Option<f64>>, SamplesError> {
    let polars_err = |source| SamplesError::Polars {
        path: path.to_path_buf(),
        source,
    };
    let c = df.column(name).map_err(polars_err)?;
    Ok(c.f64().map_err(polars_err)?.iter().collect())
}

/// Refuse times off the hour, and (when `strictly_increasing`) times that do
/// not increase; `times_ms[i]` sits on line i + 2.
fn check_hours(path: &Path, column: &str, times_ms: &[i64], strictly_increasing: bool) -> Result<(), SamplesError> {
    for (i, &t) in times_ms.iter().enumerate() {
        let reason = if t.rem_euclid(HOUR_S * MS_PER_S) != 0 {
            Some(format!("{column} {} is not on the hour", format_utc(t / MS_PER_S)))
        } else if strictly_increasing && i > 0 && t <= times_ms[i - 1] {
            Some(format!(
                "{column} {} is not after the previous row's {}",
                format_utc(t / MS_PER_S),
                format_utc(times_ms[i - 1] / MS_PER_S)
            ))
        } else {
            None
        };
        if let Some(reason) = reason {
            return Err(SamplesError::BadRow {
                path: path.to_path_buf(),
                line: i + 2,
                reason,
            });
        }
    }
    Ok(())
}

/// Build the error samples of `season` from an observation file and a
/// forecast archive (ARCHITECTURE §3.3 formats) for `site`, with `horizon` leads.
pub fn error_samples(
    observations: &Path,
    forecasts: &Path,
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
    observations: &Path,
    forecasts: &Path,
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

    let (obs, _) = read_columns(
        observations,
        "obs_",
        &[
            ("time_utc", Kind::Time),
            ("temp_c", Kind::Number),
            ("ghi_w_m2", Kind::Number),
        ],
        &[],
    )?;
    check_hours(
        observations,
        "time_utc",
        &i64_values(&obs, "obs_time_utc", observations)?,
        true,
    )?;

    let (fc, fc_columns) = read_columns(
        forecasts,
        "fc_",
        &[
            ("issue_time_utc", Kind::Time),
            ("valid_time_utc", Kind::Time),
            ("temp_c", Kind::Number),
            ("cloud_okta", Kind::Number),
        ],
        &[("ghi_w_m2", Kind::Number)],
    )?;
    let has_ghi = fc_columns.contains(&"ghi_w_m2");
    check_forecast_keys(forecasts, &fc)?;

    let n = decision_hours.len() * horizon;
    let mut t_ms = Vec::with_capacity(n);
    let mut lead = Vec::with_capacity(n);
    let mut v_ms = Vec::with_capacity(n);
    for &t in &decision_hours {
        for k in 0..horizon {
            t_ms.push(t * MS_PER_S);
            lead.push(k as i64);
            v_ms.push((t + k as i64 * HOUR_S) * MS_PER_S);
        }
    }
    let polars_err = |source| SamplesError::Polars {
        path: forecasts.to_path_buf(),
        source,
    };
    let grid = DataFrame::new(
        n,
        vec![
            Column::new("t_ms".into(), t_ms),
            Column::new("lead".into(), lead),
            Column::new("v_ms".into(), v_ms),
        ],
    )
    .map_err(polars_err)?;
    let archive = fc.lazy().with_column(col("fc_issue_time_utc").alias("issue_ms")).sort(
        ["fc_issue_time_utc", "fc_valid_time_utc"],
        SortMultipleOptions::default(),
    );
    let asof = JoinType::AsOf(Box::new(AsOfOptions {
        strategy: AsofStrategy::Backward,
        left_by: Some(vec!["v_ms".into()]),
        right_by: Some(vec!["fc_valid_time_utc".into()]),
        allow_eq: true,
        check_sortedness: false,
        ..Default::default()
    }));
    let joined = grid
        .lazy()
        .join_builder()
        .with(archive)
        .left_on([col("t_ms")])
        .right_on([col("fc_issue_time_utc")])
        .how(asof)
        .finish()
        .join(
            obs.lazy(),
            [col("v_ms")],
            [col("obs_time_utc")],
            JoinArgs::new(JoinType::Left),
        )
        .sort(["t_ms", "lead"], SortMultipleOptions::default())
        .collect()
        .map_err(polars_err)?;

    let t_ms = i64_values(&joined, "t_ms", forecasts)?;
    let v_ms = i64_values(&joined, "v_ms", forecasts)?;
    let issue_ms: Vec<Option<i64>> = joined
        .column("issue_ms")
        .map_err(polars_err)?
        .i64()
        .map_err(polars_err)?
        .iter()
        .collect();
    let fc_temp = f64_values(&joined, "fc_temp_c", forecasts)?;
    let fc_cloud = f64_values(&joined, "fc_cloud_okta", forecasts)?;
    let fc_ghi = if has_ghi {
        Some(f64_values(&joined, "fc_ghi_w_m2", forecasts)?)
    } else {
        None
    };
    let obs_temp = f64_values(&joined, "obs_temp_c", forecasts)?;
    let obs_ghi = f64_values(&joined, "obs_ghi_w_m2", forecasts)?;
    if joined.height() != n {
        return Err(SamplesError::BadRow {
            path: observations.to_path_buf(),
            line: 1,
            reason: format!("joining gave {} rows, expected {n} (duplicate times?)", joined.height()),
        });
    }

    let mut out = ErrorSamples {
        horizon,
        decision_hours_utc: Vec::new(),
        ambient: Vec::new(),
        solar: Vec::new(),
        forecast_ambient_c: Vec::new(),
        forecast_solar_w_m2: Vec::new(),
        issue_times_utc: Vec::new(),
    };
    'hours: for (d, &t) in decision_hours.iter().enumerate() {
        let mut w_amb = Vec::with_capacity(horizon);
        let mut w_sol = Vec::with_capacity(horizon);
        let mut f_amb = Vec::with_capacity(horizon);
        let mut f_sol = Vec::with_capacity(horizon);
        let mut issues = Vec::with_capacity(horizon);
        for k in 0..horizon {
            let r = d * horizon + k;
            debug_assert_eq!(t_ms[r], t * MS_PER_S);
            let v = v_ms[r] / MS_PER_S;
            let (Some(issue), Some(ft), Some(ot), Some(og)) = (issue_ms[r], fc_temp[r], obs_temp[r], obs_ghi[r]) else {
                continue 'hours;
            };
            let fs = match &fc_ghi {
                Some(g) => match g[r] {
                    Some(x) => x,
                    None => continue 'hours,
                },
                None => match fc_cloud[r] {
                    Some(c) => ghi_from_cloud_w_m2(v, c, latitude_deg, longitude_deg),
                    None => continue 'hours,
                },
            };
            w_amb.push(ot - ft);
            w_sol.push(og - fs);
            f_amb.push(ft);
            f_sol.push(fs);
            issues.push(issue / MS_PER_S);
        }
        out.decision_hours_utc.push(t);
        out.ambient.push(w_amb);
        out.solar.push(w_sol);
        out.forecast_ambient_c.push(f_amb);
        out.forecast_solar_w_m2.push(f_sol);
        out.issue_times_utc.push(issues);
    }
    Ok(out)
}

/// Refuse forecast rows off the hour, valid before issue, or repeating an
/// (issue, valid) pair (the as-of join would pick one of them arbitrarily).
fn check_forecast_keys(path: &Path, fc: &DataFrame) -> Result<(), SamplesError> {
    let issue = i64_values(fc, "fc_issue_time_utc", path)?;
    let valid = i64_values(fc, "fc_valid_time_utc", path)?;
    check_hours(path, "issue_time_utc", &issue, false)?;
    check_hours(path, "valid_time_utc", &valid, false)?;
    let mut keys: Vec<(i64, i64, usize)> = Vec::with_capacity(issue.len());
    for (i, (&a, &b)) in issue.iter().zip(&valid).enumerate() {
        if b < a {
            return Err(SamplesError::BadRow {
                path: path.to_path_buf(),
                line: i + 2,
                reason: format!(
                    "valid_time_utc {} is before issue_time_utc {}",
                    format_utc(b / MS_PER_S),
                    format_utc(a / MS_PER_S)
                ),
            });
        }
        keys.push((a, b, i));
    }
    keys.sort_unstable();
    for pair in keys.windows(2) {
        if (pair[0].0, pair[0].1) == (pair[1].0, pair[1].1) {
            return Err(SamplesError::BadRow {
                path: path.to_path_buf(),
                line: pair[1].2.max(pair[0].2) + 2,
                reason: format!(
                    "repeats the forecast issued {} for {} (also on line {})",
                    format_utc(pair[0].0 / MS_PER_S),
                    format_utc(pair[0].1 / MS_PER_S),
                    pair[1].2.min(pair[0].2) + 2
                ),
            });
        }
    }
    Ok(())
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

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    fn obs_text(temps: &[f64]) -> String {
        let mut s = String::from(crate::observations::OBSERVATIONS_HEADER);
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
        let s = error_samples_at(&obs, &fc, LAT, LON, &season, 2).unwrap();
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
        let s = error_samples_at(&obs, &fc, LAT, LON, &season, 3).unwrap();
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
        let s = error_samples_at(&obs, &fc, LAT, LON, &season, 2).unwrap();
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
        let e = error_samples_at(&obs, &bad_time, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc.csv: line 3: column `issue_time_utc`"), "{e}");
        let bad_number = write(
            dir.path(),
            "fc2.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,warm,0\n",
        );
        let e = error_samples_at(&obs, &bad_number, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc2.csv: line 2: column `temp_c`: \"warm\""), "{e}");
        let missing = write(dir.path(), "fc3.csv", "issue_time_utc,valid_time_utc,temp_c\n");
        let e = error_samples_at(&obs, &missing, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("lacks column `cloud_okta`"), "{e}");
        let duplicate = write(
            dir.path(),
            "fc4.csv",
            "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,1,0\n\
             2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,2,0\n",
        );
        let e = error_samples_at(&obs, &duplicate, LAT, LON, &season, 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("fc4.csv: line 3: repeats"), "{e}");
        assert!(matches!(
            error_samples_at(&obs, &duplicate, LAT, LON, &season, 0),
            Err(SamplesError::ZeroHorizon(0))
        ));
    }
}

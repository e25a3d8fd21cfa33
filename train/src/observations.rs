//! The hourly observation file (ARCHITECTURE §3.3): one row per UTC hour
//! [t, t + 1 h) of each imported season, sorted, no duplicates.
//!
//! `time_utc,temp_c,cloud_okta,ghi_w_m2,temp_filled,cloud_filled,ghi_filled,ghi_source`
//!
//! Floats are written in Rust's shortest round-trip form, so reading a file
//! back gives bit-identical values and the same rows give byte-identical files.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};
use thiserror::Error;

/// The header line of an observation file (without the line break).
pub const OBSERVATIONS_HEADER: &str =
    "time_utc,temp_c,cloud_okta,ghi_w_m2,temp_filled,cloud_filled,ghi_filled,ghi_source";

const FIELDS: [&str; 8] = [
    "time_utc",
    "temp_c",
    "cloud_okta",
    "ghi_w_m2",
    "temp_filled",
    "cloud_filled",
    "ghi_filled",
    "ghi_source",
];

/// One observed hour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObservationRow {
    /// Start of the hour, Unix seconds (a multiple of 3600).
    pub time_utc: i64,
    /// Air temperature [°C].
    pub temp_c: f64,
    /// Total sky cover [oktas], 0..=8.
    pub cloud_okta: f64,
    /// Measured global horizontal irradiance over the hour [W/m²].
    pub ghi_w_m2: f64,
    pub temp_filled: bool,
    pub cloud_filled: bool,
    pub ghi_filled: bool,
    /// `true`: `ghi_w_m2` is irradiance data (NSRDB); `false`: Kasten–Czeplak on the observed cloud.
    pub ghi_from_irradiance: bool,
}

/// Why an observation file could not be written or read.
#[derive(Debug, Error)]
pub enum ObservationsError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: io::Error },
    #[error("{path}: line 1: header is {found:?}, expected {OBSERVATIONS_HEADER:?}")]
    Header { path: PathBuf, found: String },
    #[error("{path}: line {line}: {found} fields, expected 8 ({OBSERVATIONS_HEADER})")]
    FieldCount { path: PathBuf, line: usize, found: usize },
    #[error("{path}: line {line}: field `{field}`: {reason}")]
    Field {
        path: PathBuf,
        line: usize,
        field: &'static str,
        reason: String,
    },
    #[error("{path}: row {index} (time {time_utc}): {reason}")]
    InvalidRow {
        path: PathBuf,
        index: usize,
        time_utc: i64,
        reason: String,
    },
}

/// Check a row's values: the reader and the writer refuse the same things.
fn row_problem(row: &ObservationRow, previous: Option<i64>) -> Option<(&'static str, String)> {
    if row.time_utc.rem_euclid(HOUR_S) != 0 {
        return Some(("time_utc", "not on the hour".to_string()));
    }
    if let Some(p) = previous {
        if row.time_utc <= p {
            return Some((
                "time_utc",
                format!(
                    "{} is not after the previous row's {}",
                    format_utc(row.time_utc),
                    format_utc(p)
                ),
            ));
        }
    }
    if !row.temp_c.is_finite() {
        return Some(("temp_c", format!("{} is not a finite number", row.temp_c)));
    }
    if !(0.0..=8.0).contains(&row.cloud_okta) {
        return Some(("cloud_okta", format!("{} is outside 0..=8 oktas", row.cloud_okta)));
    }
    if !row.ghi_w_m2.is_finite() || row.ghi_w_m2 < 0.0 {
        return Some((
            "ghi_w_m2",
            format!("{} is not a finite non-negative irradiance", row.ghi_w_m2),
        ));
    }
    None
}

/// The file's text for `rows`.
pub fn observations_csv_string(rows: &[ObservationRow]) -> String {
    let mut out = String::with_capacity(64 * (rows.len() + 1));
    out.push_str(OBSERVATIONS_HEADER);
    out.push('\n');
    let flag = |b: bool| if b { 1 } else { 0 };
    for r in rows {
        let _ = writeln!(
            out,
            "{},{},{},{},{},{},{},{}",
            format_utc(r.time_utc),
            r.temp_c,
            r.cloud_okta,
            r.ghi_w_m2,
            flag(r.temp_filled),
            flag(r.cloud_filled),
            flag(r.ghi_filled),
            if r.ghi_from_irradiance { "irradiance" } else { "cloud" }
        );
    }
    out
}

/// Write `bytes` to `path` atomically (a reader sees the old file or the
/// whole new one, never a half-written file): the controller crate's
/// [`ddrmpc_online::encoding::write_atomic`], shared by every file `train` writes.
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> io::Result<()> {
    ddrmpc_online::encoding::write_atomic(path, bytes)
}

/// Write the observation file atomically. Rows must be sorted, unique, on the
/// hour, with finite values, cloud in 0..=8 and non-negative irradiance.
pub fn write_observations_csv(path: &Path, rows: &[ObservationRow]) -> Result<(), ObservationsError> {
    let mut previous = None;
    for (index, row) in rows.iter().enumerate() {
        if let Some((field, reason)) = row_problem(row, previous) {
            return Err(ObservationsError::InvalidRow {
                path: path.to_path_buf(),
                index,
                time_utc: row.time_utc,
                reason: format!("{field}: {reason}"),
            });
        }
        previous = Some(row.time_utc);
    }
    write_file_atomic(path, observations_csv_string(rows).as_bytes()).map_err(|source| ObservationsError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// Read an observation file, refusing anything the writer would not write.
pub fn read_observations_csv(path: &Path) -> Result<Vec<ObservationRow>, ObservationsError> {
    let text = fs::read_to_string(path).map_err(|source| ObservationsError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    parse_observations_csv(path, &text)
}

/// Parse the text of an observation file; `path` only names it in errors.
pub fn parse_observations_csv(path: &Path, text: &str) -> Result<Vec<ObservationRow>, ObservationsError> {
    let mut lines = text.lines();
    let header = lines.next().unwrap_or("").trim_end_matches('\r');
    if header.trim_start_matches('\u{feff}') != OBSERVATIONS_HEADER {
        return Err(ObservationsError::Header {
            path: path.to_path_buf(),
            found: header.to_string(),
        });
    }
    let mut rows = Vec::new();
    let mut previous = None;
    for (i, raw) in lines.enumerate() {
        let line = i + 2;
        let raw = raw.trim_end_matches('\r');
        if raw.trim().is_empty() {
            continue;
        }
        let parts: Vec<&str> = raw.split(',').collect();
        if parts.len() != FIELDS.len() {
            return Err(ObservationsError::FieldCount {
                path: path.to_path_buf(),
                line,
                found: parts.len(),
            });
        }
        let field_err = |field: &'static str, reason: String| ObservationsError::Field {
            path: path.to_path_buf(),
            line,
            field,
            reason,
        };
        let time_utc = parse_utc(parts[0]).map_err(|e| field_err("time_utc", e.to_string()))?;
        let num = |k: usize| -> Result<f64, ObservationsError> {
            parts[k]
                .trim()
                .parse::<f64>()
                .map_err(|_| field_err(FIELDS[k], format!("{:?} is not a number", parts[k])))
        };
        let flag = |k: usize| -> Result<bool, ObservationsError> {
            match parts[k].trim() {
                "0" => Ok(false),
                "1" => Ok(true),
                other => Err(field_err(FIELDS[k], format!("{other:?} is not 0 or 1"))),
            }
        };
        let ghi_from_irradiance = match parts[7].trim() {
            "irradiance" => true,
            "cloud" => false,
            other => {
                return Err(field_err(
                    "ghi_source",
                    format!("{other:?} is neither `irradiance` nor `cloud`"),
                ))
            }
        };
        let row = ObservationRow {
            time_utc,
            temp_c: num(1)?,
            cloud_okta: num(2)?,
            ghi_w_m2: num(3)?,
            temp_filled: flag(4)?,
            cloud_filled: flag(5)?,
            ghi_filled: flag(6)?,
            ghi_from_irradiance,
        };
        if let Some((field, reason)) = row_problem(&row, previous) {
            return Err(field_err(field, reason));
        }
        previous = Some(time_utc);
        rows.push(row);
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(t: i64) -> ObservationRow {
        ObservationRow {
            time_utc: t,
            temp_c: -3.3333333333333335,
            cloud_okta: 7.5,
            ghi_w_m2: 123.456,
            temp_filled: true,
            cloud_filled: false,
            ghi_filled: true,
            ghi_from_irradiance: t % 7200 == 0,
        }
    }

    #[test]
    fn round_trip_is_exact_and_atomic_write_leaves_no_temp_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("observations.csv");
        let rows: Vec<_> = (0..5).map(|k| row(1_483_228_800 + k * HOUR_S)).collect();
        write_observations_csv(&path, &rows).unwrap();
        assert_eq!(read_observations_csv(&path).unwrap(), rows);
        let text = fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(OBSERVATIONS_HEADER));
        assert!(text.contains("\n2017-01-01T00:00:00Z,-3.3333333333333335,7.5,123.456,1,0,1,irradiance\n"));
        assert_eq!(fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let p = Path::new("obs.csv");
        let good = "2017-01-01T00:00:00Z,1,2,3,0,0,0,cloud";
        let bad_cloud = format!("{OBSERVATIONS_HEADER}\n{good}\n2017-01-01T01:00:00Z,1,9,3,0,0,0,cloud\n");
        let e = parse_observations_csv(p, &bad_cloud).unwrap_err().to_string();
        assert!(
            e.contains("obs.csv") && e.contains("line 3") && e.contains("cloud_okta"),
            "{e}"
        );
        let unsorted = format!("{OBSERVATIONS_HEADER}\n{good}\n{good}\n");
        let e = parse_observations_csv(p, &unsorted).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("time_utc"), "{e}");
        let bad_flag = format!("{OBSERVATIONS_HEADER}\n2017-01-01T00:00:00Z,1,2,3,0,2,0,cloud\n");
        let e = parse_observations_csv(p, &bad_flag).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("cloud_filled"), "{e}");
        let short = format!("{OBSERVATIONS_HEADER}\n2017-01-01T00:00:00Z,1,2\n");
        assert!(matches!(
            parse_observations_csv(p, &short),
            Err(ObservationsError::FieldCount { line: 2, found: 3, .. })
        ));
        assert!(matches!(
            parse_observations_csv(p, "time,temp\n"),
            Err(ObservationsError::Header { .. })
        ));
        let dir = tempfile::tempdir().unwrap();
        let mut rows = vec![row(0), row(3600)];
        rows[1].ghi_w_m2 = f64::NAN;
        assert!(write_observations_csv(&dir.path().join("x.csv"), &rows).is_err());
    }
}

//! The hourly observation file (ARCHITECTURE §3.3): one row per UTC hour
//! [t, t + 1 h) of each imported season, sorted, no duplicates.
//!
//! `time_utc,temp_c,cloud_okta,ghi_w_m2,temp_filled,cloud_filled,ghi_filled,ghi_source`
//!
//! Floats are written in Rust's shortest round-trip form, so reading a file
//! back gives bit-identical values and the same rows give byte-identical files.

use std::path::Path;

use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use super::{FileRecord, FormatError};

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

/// The file's bytes for `rows`.
pub fn observations_csv(rows: &[ObservationRow]) -> Vec<u8> {
    let mut w = super::csv_writer(64 * (rows.len() + 1));
    let flag = |b: bool| if b { "1" } else { "0" };
    let mut write = |fields: &[&str]| w.write_record(fields).expect("writing into memory cannot fail");
    write(&FIELDS);
    for r in rows {
        let (time, temp, cloud, ghi) = (
            format_utc(r.time_utc),
            r.temp_c.to_string(),
            r.cloud_okta.to_string(),
            r.ghi_w_m2.to_string(),
        );
        write(&[
            &time,
            &temp,
            &cloud,
            &ghi,
            flag(r.temp_filled),
            flag(r.cloud_filled),
            flag(r.ghi_filled),
            if r.ghi_from_irradiance { "irradiance" } else { "cloud" },
        ]);
    }
    super::finish(w)
}

/// The observation file in memory, with the record of the file it came from
/// or went to.
#[derive(Debug, Clone, PartialEq)]
pub struct Observations {
    pub file: FileRecord,
    pub rows: Vec<ObservationRow>,
}

impl Observations {
    /// Write `rows` to `path` atomically. Rows must be sorted, unique, on the
    /// hour, with finite values, cloud in 0..=8 and non-negative irradiance.
    pub fn write(path: &Path, rows: Vec<ObservationRow>) -> Result<Observations, FormatError> {
        let mut previous = None;
        for (index, row) in rows.iter().enumerate() {
            if let Some((field, reason)) = row_problem(row, previous) {
                return Err(FormatError::InvalidRow {
                    path: path.to_path_buf(),
                    index,
                    time_utc: row.time_utc,
                    reason: format!("{field}: {reason}"),
                });
            }
            previous = Some(row.time_utc);
        }
        let file = super::write_recorded(path, &observations_csv(&rows))?;
        Ok(Observations { file, rows })
    }

    /// Read an observation file once, refusing anything the writer would not write.
    pub fn read(path: &Path) -> Result<Observations, FormatError> {
        let (bytes, file) = FileRecord::read(path)?;
        Ok(Observations {
            rows: parse_observations(path, &bytes)?,
            file,
        })
    }
}

/// Parse the bytes of an observation file; `path` only names it in errors.
pub fn parse_observations(path: &Path, bytes: &[u8]) -> Result<Vec<ObservationRow>, FormatError> {
    let body = super::csv_body(bytes);
    let mut reader = super::csv_reader(body);
    let header = super::header(path, &mut reader)?;
    if header.join(",") != OBSERVATIONS_HEADER {
        return Err(FormatError::Header {
            path: path.to_path_buf(),
            found: header.join(","),
            expected: OBSERVATIONS_HEADER,
        });
    }
    let mut rows = Vec::new();
    let mut previous = None;
    for record in super::records(path, &mut reader, body) {
        let (line, parts) = record?;
        let row = parse_row(path, line, &parts)?;
        if let Some((field, reason)) = row_problem(&row, previous) {
            return Err(field_error(path, line, field, reason));
        }
        previous = Some(row.time_utc);
        rows.push(row);
    }
    Ok(rows)
}

fn field_error(path: &Path, line: usize, column: &'static str, reason: String) -> FormatError {
    FormatError::Field {
        path: path.to_path_buf(),
        line,
        column,
        reason,
    }
}

/// One record's values (not yet checked against the row before).
fn parse_row(path: &Path, line: usize, parts: &csv::StringRecord) -> Result<ObservationRow, FormatError> {
    if parts.len() != FIELDS.len() {
        return Err(FormatError::FieldCount {
            path: path.to_path_buf(),
            line,
            found: parts.len(),
            expected: FIELDS.len(),
            header: OBSERVATIONS_HEADER.to_string(),
        });
    }
    let err = |k: usize, reason: String| field_error(path, line, FIELDS[k], reason);
    let time_utc = parse_utc(&parts[0]).map_err(|e| err(0, e.to_string()))?;
    let num = |k: usize| -> Result<f64, FormatError> {
        parts[k]
            .trim()
            .parse::<f64>()
            .map_err(|_| err(k, format!("{:?} is not a number", &parts[k])))
    };
    let flag = |k: usize| -> Result<bool, FormatError> {
        match parts[k].trim() {
            "0" => Ok(false),
            "1" => Ok(true),
            other => Err(err(k, format!("{other:?} is not 0 or 1"))),
        }
    };
    let ghi_from_irradiance = match parts[7].trim() {
        "irradiance" => true,
        "cloud" => false,
        other => return Err(err(7, format!("{other:?} is neither `irradiance` nor `cloud`"))),
    };
    Ok(ObservationRow {
        time_utc,
        temp_c: num(1)?,
        cloud_okta: num(2)?,
        ghi_w_m2: num(3)?,
        temp_filled: flag(4)?,
        cloud_filled: flag(5)?,
        ghi_filled: flag(6)?,
        ghi_from_irradiance,
    })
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
        let written = Observations::write(&path, rows.clone()).unwrap();
        let read = Observations::read(&path).unwrap();
        assert_eq!(read.rows, rows);
        assert_eq!(read.file, written.file);
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(text.starts_with(OBSERVATIONS_HEADER));
        assert!(text.contains("\n2017-01-01T00:00:00Z,-3.3333333333333335,7.5,123.456,1,0,1,irradiance\n"));
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let p = Path::new("obs.csv");
        let good = "2017-01-01T00:00:00Z,1,2,3,0,0,0,cloud";
        let bad_cloud = format!("{OBSERVATIONS_HEADER}\n{good}\n2017-01-01T01:00:00Z,1,9,3,0,0,0,cloud\n");
        let e = parse_observations(p, bad_cloud.as_bytes()).unwrap_err().to_string();
        assert!(
            e.contains("obs.csv") && e.contains("line 3") && e.contains("cloud_okta"),
            "{e}"
        );
        let unsorted = format!("{OBSERVATIONS_HEADER}\n{good}\n{good}\n");
        let e = parse_observations(p, unsorted.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("line 3") && e.contains("time_utc"), "{e}");
        let bad_flag = format!("{OBSERVATIONS_HEADER}\n2017-01-01T00:00:00Z,1,2,3,0,2,0,cloud\n");
        let e = parse_observations(p, bad_flag.as_bytes()).unwrap_err().to_string();
        assert!(e.contains("line 2") && e.contains("cloud_filled"), "{e}");
        let short = format!("{OBSERVATIONS_HEADER}\n2017-01-01T00:00:00Z,1,2\n");
        assert!(matches!(
            parse_observations(p, short.as_bytes()),
            Err(FormatError::FieldCount { line: 2, found: 3, .. })
        ));
        assert!(matches!(
            parse_observations(p, b"time,temp\n"),
            Err(FormatError::Header { .. })
        ));
        let dir = tempfile::tempdir().unwrap();
        let mut rows = vec![row(0), row(3600)];
        rows[1].ghi_w_m2 = f64::NAN;
        assert!(Observations::write(&dir.path().join("x.csv"), rows).is_err());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}

//! The greenhouse log: what a grower's climate computer records, one row per
//! UTC hour.
//!
//! ```text
//! time_utc,air_c,heating_w,temp_c,ghi_w_m2
//! 2017-02-01T00:00:00Z,18.42,61234.5,-3.9,0
//! ```
//!
//! - `time_utc`: start of the hour t (`YYYY-MM-DDTHH:MM:SSZ`, on the hour);
//! - `air_c`: greenhouse air temperature measured at t [°C];
//! - `heating_w`: mean heating power delivered over [t, t + 1 h) [W];
//! - `temp_c`, `ghi_w_m2`: outside air temperature [°C] and global horizontal
//!   irradiance [W/m²] over the same hour (the weather station's hourly values);
//! - `pipe_c` (a pipe-heated greenhouse's log, and only its): the pipe
//!   rail's water temperature measured at t [°C], the name of the online
//!   requests' field; `heating_w` is then the boiler's power into the water.
//!
//! Columns are found by name and may come in any order; other columns are
//! allowed and ignored (their names are reported). An empty field is a
//! missing value. Rows must be sorted and on the hour; hours may be missing
//! (a gap). [`LogReport`] counts both kinds of gap. Any other bad field is an
//! error naming the file, the line and the column. Whether the log must have
//! `pipe_c` depends on the spec's heater ([`GreenhouseLog::check_heater`]).

use std::fmt;
use std::path::{Path, PathBuf};

use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use super::{FileRecord, FormatError};

/// The columns every log must have, in the order [`log_csv_string`] writes them.
pub const LOG_COLUMNS: [&str; 5] = ["time_utc", "air_c", "heating_w", "temp_c", "ghi_w_m2"];
/// The measured pipe water's column (pipe-heated greenhouses), written after [`LOG_COLUMNS`].
pub const PIPE_COLUMN: &str = "pipe_c";

/// Plausible ranges: a value outside is a unit or sensor error, refused with its line.
const AIR_RANGE_C: (f64, f64) = (-40.0, 70.0);
const TEMP_RANGE_C: (f64, f64) = (-60.0, 60.0);
const GHI_MAX_W_M2: f64 = 1500.0;
/// The online protocol's range of `pipe_c` (an open heating circuit).
pub const PIPE_RANGE_C: (f64, f64) = (0.0, 110.0);

/// One hour of the log. `None` is a missing value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogRow {
    /// Start of the hour, Unix seconds (a multiple of 3600).
    pub time_utc: i64,
    pub air_c: Option<f64>,
    pub heating_w: Option<f64>,
    pub temp_c: Option<f64>,
    pub ghi_w_m2: Option<f64>,
    /// Pipe water at the start of the hour [°C] (pipe-heated greenhouses).
    pub pipe_c: Option<f64>,
}

impl LogRow {
    /// An hour with every value missing.
    pub fn empty(time_utc: i64) -> LogRow {
        LogRow {
            time_utc,
            air_c: None,
            heating_w: None,
            temp_c: None,
            ghi_w_m2: None,
            pipe_c: None,
        }
    }

    /// Heating, ambient and solar all present: the model can be stepped over this hour.
    pub fn inputs(&self) -> Option<(f64, f64, f64)> {
        Some((self.heating_w?, self.ghi_w_m2?, self.temp_c?))
    }
}

/// A log on its hourly grid: `hours[i]` is the hour `start_utc + i h`; an hour
/// the file did not list is a row with every value missing.
#[derive(Debug, Clone, PartialEq)]
pub struct GreenhouseLog {
    pub path: PathBuf,
    pub start_utc: i64,
    pub hours: Vec<LogRow>,
    pub report: LogReport,
}

/// What the reader found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct LogReport {
    pub rows: usize,
    /// Hours between the first and last row that no row lists.
    pub missing_hours: usize,
    /// Runs of missing hours: (first missing hour, number of hours).
    pub gaps: Vec<(i64, usize)>,
    /// Empty fields per column (`air_c`, `heating_w`, `temp_c`, `ghi_w_m2`).
    pub empty_fields: [usize; 4],
    /// The header has [`PIPE_COLUMN`] (1-based column number).
    pub pipe_column: Option<usize>,
    /// Empty `pipe_c` fields.
    pub empty_pipe_fields: usize,
    /// Columns present but not used.
    pub ignored_columns: Vec<String>,
}

impl fmt::Display for LogReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{} rows, {} missing hours in {} gaps",
            self.rows,
            self.missing_hours,
            self.gaps.len()
        )?;
        for (name, n) in LOG_COLUMNS[1..].iter().zip(self.empty_fields) {
            if n > 0 {
                write!(f, ", {n} empty {name}")?;
            }
        }
        if self.empty_pipe_fields > 0 {
            write!(f, ", {} empty {PIPE_COLUMN}", self.empty_pipe_fields)?;
        }
        if !self.ignored_columns.is_empty() {
            write!(f, "; columns ignored: {}", self.ignored_columns.join(", "))?;
        }
        for (start, n) in self.gaps.iter().take(5) {
            write!(f, "\n  gap: {n} h from {}", format_utc(*start))?;
        }
        if self.gaps.len() > 5 {
            write!(f, "\n  … and {} more gaps", self.gaps.len() - 5)?;
        }
        Ok(())
    }
}

/// Why a log could not be read, or does not fit the spec's heater.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file as a CSV file: unreadable, a missing or repeated column, a bad field.
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error("{path}: the log has no rows")]
    Empty { path: PathBuf },
    #[error(
        "{path}: line 1: the header lacks column `pipe_c`: the spec heats with a pipe rail (heater.kind = \"pipe\"), \
         whose parameters are fitted to the measured pipe water (a pipe-heated greenhouse's log needs {}, pipe_c)",
        LOG_COLUMNS.join(", ")
    )]
    MissingPipeColumn { path: PathBuf },
    #[error(
        "{path}: line 1: column {column} `pipe_c` is the measured water of a pipe rail, and the spec heats the air \
         (heater.kind = \"air\"): identify from the pipe-heated spec, or drop the column"
    )]
    UnexpectedPipeColumn { path: PathBuf, column: usize },
}

/// Read a log file once.
pub fn read_log(path: &Path) -> Result<GreenhouseLog, LogError> {
    let (bytes, _) = FileRecord::read(path)?;
    parse_log(path, &bytes)
}

fn parse_value(
    raw: &str,
    field: &'static str,
    range: (f64, f64),
    err: &dyn Fn(&'static str, String) -> FormatError,
) -> Result<Option<f64>, FormatError> {
    let t = raw.trim();
    if t.is_empty() {
        return Ok(None);
    }
    let v: f64 = t.parse().map_err(|_| err(field, format!("{t:?} is not a number")))?;
    if !v.is_finite() {
        return Err(err(field, format!("{t} is not a finite number")));
    }
    if v < range.0 || v > range.1 {
        return Err(err(
            field,
            format!("{v} is outside the plausible range {} to {}", range.0, range.1),
        ));
    }
    Ok(Some(v))
}

/// Where the columns are: the header's names, the five [`LOG_COLUMNS`]' and `pipe_c`'s indices.
type Columns = (Vec<String>, [usize; 5], Option<usize>);

/// The header's columns; duplicates and a missing required column are refused.
fn header_columns(path: &Path, names: Vec<String>) -> Result<Columns, FormatError> {
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(FormatError::DuplicateColumn {
                path: path.to_path_buf(),
                column: n.clone(),
            });
        }
    }
    let mut col = [0usize; 5];
    for (k, want) in LOG_COLUMNS.iter().enumerate() {
        col[k] = names
            .iter()
            .position(|n| n == want)
            .ok_or_else(|| FormatError::MissingColumn {
                path: path.to_path_buf(),
                column: want,
                found: names.clone(),
                need: "a log needs time_utc, air_c, heating_w, temp_c and ghi_w_m2",
            })?;
    }
    let pipe_col = names.iter().position(|n| n == PIPE_COLUMN);
    Ok((names, col, pipe_col))
}

/// The sorted rows on their hourly grid, the gaps counted in `report`.
fn on_grid(path: &Path, rows: Vec<LogRow>, mut report: LogReport) -> Result<GreenhouseLog, LogError> {
    let (first, last) = match (rows.first(), rows.last()) {
        (Some(f), Some(l)) => (f.time_utc, l.time_utc),
        _ => {
            return Err(LogError::Empty {
                path: path.to_path_buf(),
            })
        }
    };
    report.rows = rows.len();
    let n = ((last - first) / HOUR_S) as usize + 1;
    let mut hours: Vec<LogRow> = (0..n).map(|i| LogRow::empty(first + i as i64 * HOUR_S)).collect();
    for r in &rows {
        hours[((r.time_utc - first) / HOUR_S) as usize] = *r;
    }
    for w in rows.windows(2) {
        let missing = ((w[1].time_utc - w[0].time_utc) / HOUR_S - 1) as usize;
        if missing > 0 {
            report.missing_hours += missing;
            report.gaps.push((w[0].time_utc + HOUR_S, missing));
        }
    }
    Ok(GreenhouseLog {
        path: path.to_path_buf(),
        start_utc: first,
        hours,
        report,
    })
}

/// One record as a row (not yet checked against the row before).
fn parse_row(
    path: &Path,
    line: usize,
    parts: &csv::StringRecord,
    (names, col, pipe_col): &Columns,
) -> Result<LogRow, FormatError> {
    if parts.len() != names.len() {
        return Err(FormatError::FieldCount {
            path: path.to_path_buf(),
            line,
            found: parts.len(),
            expected: names.len(),
            header: names.join(","),
        });
    }
    let err = |column: &'static str, reason: String| FormatError::Field {
        path: path.to_path_buf(),
        line,
        column,
        reason,
    };
    let t_text = parts[col[0]].trim();
    let time_utc = parse_utc(t_text).map_err(|e| err("time_utc", e.to_string()))?;
    if time_utc.rem_euclid(HOUR_S) != 0 {
        return Err(err("time_utc", format!("{t_text} is not on the hour")));
    }
    Ok(LogRow {
        time_utc,
        air_c: parse_value(&parts[col[1]], "air_c", AIR_RANGE_C, &err)?,
        heating_w: parse_value(&parts[col[2]], "heating_w", (0.0, f64::MAX), &err)?,
        temp_c: parse_value(&parts[col[3]], "temp_c", TEMP_RANGE_C, &err)?,
        ghi_w_m2: parse_value(&parts[col[4]], "ghi_w_m2", (0.0, GHI_MAX_W_M2), &err)?,
        pipe_c: match pipe_col {
            Some(c) => parse_value(&parts[*c], PIPE_COLUMN, PIPE_RANGE_C, &err)?,
            None => None,
        },
    })
}

/// Parse the bytes of a log; `path` only names it in errors.
pub fn parse_log(path: &Path, bytes: impl AsRef<[u8]>) -> Result<GreenhouseLog, LogError> {
    let body = super::csv_body(bytes.as_ref());
    let mut reader = super::csv_reader(body);
    let columns = header_columns(path, super::header(path, &mut reader)?)?;
    let (names, _, pipe_col) = &columns;
    let mut report = LogReport {
        ignored_columns: names
            .iter()
            .filter(|n| !LOG_COLUMNS.contains(&n.as_str()) && *n != PIPE_COLUMN)
            .cloned()
            .collect(),
        pipe_column: pipe_col.map(|c| c + 1),
        ..LogReport::default()
    };
    let mut rows: Vec<LogRow> = Vec::new();
    for record in super::records(path, &mut reader, body) {
        let (line, parts) = record?;
        let row = parse_row(path, line, &parts, &columns)?;
        if let Some(prev) = rows.last() {
            if row.time_utc <= prev.time_utc {
                return Err(FormatError::Field {
                    path: path.to_path_buf(),
                    line,
                    column: "time_utc",
                    reason: format!(
                        "{} is not after the previous row's {}",
                        format_utc(row.time_utc),
                        format_utc(prev.time_utc)
                    ),
                }
                .into());
            }
        }
        if pipe_col.is_some() && row.pipe_c.is_none() {
            report.empty_pipe_fields += 1;
        }
        for (k, v) in [row.air_c, row.heating_w, row.temp_c, row.ghi_w_m2].iter().enumerate() {
            if v.is_none() {
                report.empty_fields[k] += 1;
            }
        }
        rows.push(row);
    }
    on_grid(path, rows, report)
}

impl GreenhouseLog {
    /// The log against the spec's heater: a pipe-heated greenhouse's log
    /// must have `pipe_c` (its rail is fitted to it), an air-heated one's
    /// must not (there is no water for it to measure).
    pub fn check_heater(&self, pipe_heated: bool) -> Result<(), LogError> {
        let path = self.path.clone();
        match (pipe_heated, self.report.pipe_column) {
            (true, None) => Err(LogError::MissingPipeColumn { path }),
            (false, Some(column)) => Err(LogError::UnexpectedPipeColumn { path, column }),
            _ => Ok(()),
        }
    }
}

/// The text of a log with the five columns, and `pipe_c` after them when
/// any row has a pipe-water value; missing values are empty fields and
/// hours with every value missing are left out. Floats in Rust's shortest
/// round-trip form.
pub fn log_csv_string(rows: &[LogRow]) -> String {
    let pipe = rows.iter().any(|r| r.pipe_c.is_some());
    let mut w = super::csv_writer(56 * (rows.len() + 1));
    let mut header: Vec<&str> = LOG_COLUMNS.to_vec();
    if pipe {
        header.push(PIPE_COLUMN);
    }
    w.write_record(&header).expect("writing into memory cannot fail");
    let f = |v: Option<f64>| v.map_or(String::new(), |v| format!("{v}"));
    for r in rows {
        let values = [r.air_c, r.heating_w, r.temp_c, r.ghi_w_m2, r.pipe_c];
        if values.iter().all(Option::is_none) {
            continue;
        }
        let mut fields = vec![format_utc(r.time_utc)];
        fields.extend(values[..4].iter().map(|&v| f(v)));
        if pipe {
            fields.push(f(r.pipe_c));
        }
        w.write_record(&fields).expect("writing into memory cannot fail");
    }
    String::from_utf8(super::finish(w)).expect("the log writer prints UTF-8")
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_485_907_200; // 2017-02-01T00:00:00Z

    fn row(i: i64) -> LogRow {
        LogRow {
            time_utc: T0 + i * HOUR_S,
            air_c: Some(18.0 + 0.1 * i as f64),
            heating_w: Some(50_000.0 + i as f64),
            temp_c: Some(-3.25),
            ghi_w_m2: Some(if i % 24 > 12 { 120.5 } else { 0.0 }),
            pipe_c: None,
        }
    }

    #[test]
    fn round_trip_is_exact_and_gaps_are_reported() {
        let mut rows: Vec<LogRow> = (0..10).filter(|i| !(4..7).contains(i)).map(row).collect();
        rows[1].air_c = None;
        let text = log_csv_string(&rows);
        let log = parse_log(Path::new("g.csv"), &text).unwrap();
        assert_eq!(log.hours.len(), 10);
        assert_eq!(log.report.rows, 7);
        assert_eq!(log.report.missing_hours, 3);
        assert_eq!(log.report.gaps, vec![(T0 + 4 * HOUR_S, 3)]);
        assert_eq!(log.report.empty_fields, [1, 0, 0, 0]);
        let back: Vec<LogRow> = log.hours.iter().filter(|r| r.temp_c.is_some()).copied().collect();
        assert_eq!(back, rows);
        assert!(log.hours[5].inputs().is_none());
        let shown = log.report.to_string();
        assert!(
            shown.contains("3 missing hours in 1 gaps") && shown.contains("1 empty air_c"),
            "{shown}"
        );
    }

    #[test]
    fn columns_by_name_extra_columns_reported() {
        let text = "ghi_w_m2,vent_pct,time_utc,temp_c,heating_w,air_c\n0,5,2017-02-01T00:00:00Z,-1,1000,17.5\n";
        let log = parse_log(Path::new("g.csv"), text).unwrap();
        assert_eq!(log.hours[0].air_c, Some(17.5));
        assert_eq!(log.hours[0].heating_w, Some(1000.0));
        assert_eq!(log.report.ignored_columns, vec!["vent_pct".to_string()]);
    }

    #[test]
    fn pipe_column_round_trips_and_must_match_the_heater() {
        let mut rows: Vec<LogRow> = (0..6).map(row).collect();
        for (i, r) in rows.iter_mut().enumerate() {
            r.pipe_c = (i != 2).then_some(40.0 + 2.5 * i as f64);
        }
        let text = log_csv_string(&rows);
        assert!(
            text.starts_with("time_utc,air_c,heating_w,temp_c,ghi_w_m2,pipe_c\n"),
            "{text}"
        );
        let log = parse_log(Path::new("p.csv"), &text).unwrap();
        assert_eq!(log.hours, rows);
        assert_eq!((log.report.pipe_column, log.report.empty_pipe_fields), (Some(6), 1));
        assert!(log.report.ignored_columns.is_empty());
        assert!(log.report.to_string().contains("1 empty pipe_c"));
        log.check_heater(true).unwrap();
        let e = log.check_heater(false).unwrap_err().to_string();
        assert!(
            e.starts_with("p.csv: line 1: column 6 `pipe_c`") && e.contains("heater.kind = \"air\""),
            "{e}"
        );
        // Without pipe values the column is not written, and a pipe spec refuses the log.
        let air = parse_log(
            Path::new("a.csv"),
            log_csv_string(&rows.iter().map(|r| LogRow { pipe_c: None, ..*r }).collect::<Vec<_>>()),
        )
        .unwrap();
        air.check_heater(false).unwrap();
        let e = air.check_heater(true).unwrap_err().to_string();
        assert!(
            e.starts_with("a.csv: line 1: the header lacks column `pipe_c`") && e.contains("heater.kind = \"pipe\""),
            "{e}"
        );
        // A bad water field names its line and column; the range is the online protocol's.
        let head = "time_utc,pipe_c,air_c,heating_w,temp_c,ghi_w_m2\n";
        for (field, want) in [
            ("hot", "is not a number"),
            ("120", "outside the plausible range 0 to 110"),
        ] {
            let e = parse_log(
                Path::new("p.csv"),
                format!("{head}2017-02-01T00:00:00Z,{field},1,0,0,0\n"),
            )
            .unwrap_err()
            .to_string();
            assert!(
                e.starts_with("p.csv: line 2: column `pipe_c`") && e.contains(want),
                "{e}"
            );
        }
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let p = Path::new("g.csv");
        let head = "time_utc,air_c,heating_w,temp_c,ghi_w_m2\n";
        let cases = [
            (
                format!("{head}2017-02-01T00:00:00Z,x,0,0,0\n"),
                "line 2: column `air_c`",
            ),
            (
                format!("{head}2017-02-01T00:00:00Z,1,0,0,0\n2017-02-01T00:30:00Z,1,0,0,0\n"),
                "line 3: column `time_utc`",
            ),
            (
                format!("{head}2017-02-01T01:00:00Z,1,0,0,0\n2017-02-01T00:00:00Z,1,0,0,0\n"),
                "line 3: column `time_utc`",
            ),
            (
                format!("{head}2017-02-01T00:00:00Z,1,-5,0,0\n"),
                "line 2: column `heating_w`",
            ),
            (
                format!("{head}2017-02-01T00:00:00Z,1,0,0,2000\n"),
                "line 2: column `ghi_w_m2`",
            ),
            (
                format!("{head}2017-02-01T00:00:00Z,1,0,NaN,0\n"),
                "line 2: column `temp_c`",
            ),
            (format!("{head}2017-02-01T00:00:00Z,1,0,0\n"), "line 2: 4 fields"),
            (
                "time_utc,air_c,temp_c,ghi_w_m2\n".to_string(),
                "line 1: missing column `heating_w`",
            ),
            ("time_utc,air_c,air_c\n".to_string(), "column `air_c` appears twice"),
            (head.to_string(), "no rows"),
        ];
        for (text, want) in cases {
            let e = parse_log(p, text.as_bytes()).unwrap_err().to_string();
            assert!(e.starts_with("g.csv") && e.contains(want), "{e} (wanted {want})");
        }
    }
}

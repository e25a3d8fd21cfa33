//! The long-format forecast archive (ARCHITECTURE §3.3): one row per
//! (issue hour, valid hour), columns found by name:
//! `issue_time_utc,valid_time_utc,temp_c,cloud_okta[,ghi_w_m2]`.
//!
//! Two writers: the baseline forecaster's archive (`cloud_okta`, values at
//! four decimals) and the post-processed archive (`ghi_w_m2` as well, values
//! in the shortest text that reads back to the same f64). A stage that
//! writes an archive and goes on with it takes the value parsed from the
//! bytes it wrote ([`ForecastArchive::write`]), so what it plans with is what
//! the file holds.

use std::path::Path;

use ddrmpc_online::time::{format_utc, parse_utc};

use super::{FileRecord, FormatError};

/// One row of the long-format forecast archive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArchiveRow {
    pub issue_time_utc: i64,
    pub valid_time_utc: i64,
    pub temp_c: f64,
    /// NaN when the archive has no `cloud_okta` column.
    pub cloud_okta: f64,
    /// Forecast irradiance when the archive carries it [W/m²].
    pub ghi_w_m2: Option<f64>,
}

/// A forecast archive in memory: its header, its rows, the file line of
/// each, and the record of its file.
#[derive(Debug, Clone, PartialEq)]
pub struct ForecastArchive {
    pub file: FileRecord,
    pub rows: Vec<ArchiveRow>,
    /// `lines[i]`: the file line of `rows[i]`.
    pub lines: Vec<usize>,
    /// The header's column names, trimmed.
    pub header: Vec<String>,
}

const NEED: &str = "need issue_time_utc, valid_time_utc, temp_c and cloud_okta or ghi_w_m2";

/// How an archive writer prints its numbers.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Numbers {
    /// `{:.4}` without a negative zero; no `ghi_w_m2` column (the baseline forecaster).
    Fixed4,
    /// The shortest text that reads back to the same f64 (no negative zero),
    /// with a `ghi_w_m2` column (the post-processed archive).
    Exact,
}

/// Header of the baseline forecaster's archive.
pub const FORECAST_HEADER: &str = "issue_time_utc,valid_time_utc,temp_c,cloud_okta";
/// Header of the post-processed archive.
pub const POST_PROCESSED_HEADER: &str = "issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2";
/// The columns of [`POST_PROCESSED_HEADER`]; the first four are [`FORECAST_HEADER`]'s.
const POST_PROCESSED_COLUMNS: [&str; 5] = ["issue_time_utc", "valid_time_utc", "temp_c", "cloud_okta", "ghi_w_m2"];

/// `{:.4}` without a negative zero, so equal values print equal bytes.
pub fn format_fixed4(x: f64) -> String {
    let s = format!("{x:.4}");
    if s == "-0.0000" {
        "0.0000".to_string()
    } else {
        s
    }
}

/// A number as the shortest text that reads back to the same f64 (no
/// negative zero), so the archive holds exactly what the controller computes.
pub fn format_exact(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

/// The archive's bytes for `rows`.
pub fn archive_csv(rows: &[ArchiveRow], numbers: Numbers) -> Vec<u8> {
    let mut w = super::csv_writer(80 * (rows.len() + 1));
    let header: &[&str] = match numbers {
        Numbers::Fixed4 => &POST_PROCESSED_COLUMNS[..4],
        Numbers::Exact => &POST_PROCESSED_COLUMNS,
    };
    let put = |w: &mut csv::Writer<Vec<u8>>, fields: &[String]| {
        w.write_record(fields).expect("writing into memory cannot fail")
    };
    put(&mut w, &header.iter().map(|c| c.to_string()).collect::<Vec<_>>());
    for r in rows {
        let mut fields = vec![format_utc(r.issue_time_utc), format_utc(r.valid_time_utc)];
        match numbers {
            Numbers::Fixed4 => fields.extend([format_fixed4(r.temp_c), format_fixed4(r.cloud_okta)]),
            Numbers::Exact => fields.extend([
                format_exact(r.temp_c),
                format_exact(r.cloud_okta),
                r.ghi_w_m2.map_or_else(String::new, format_exact),
            ]),
        }
        put(&mut w, &fields);
    }
    super::finish(w)
}

/// The column positions of an archive header.
struct Columns {
    issue: usize,
    valid: usize,
    temp: usize,
    cloud: Option<usize>,
    ghi: Option<usize>,
}

fn columns(path: &Path, header: &[String]) -> Result<Columns, FormatError> {
    let col = |name: &str| header.iter().position(|h| h == name);
    let missing = |column| FormatError::MissingColumn {
        path: path.to_path_buf(),
        column,
        found: header.to_vec(),
        need: NEED,
    };
    let c = Columns {
        issue: col("issue_time_utc").ok_or_else(|| missing("issue_time_utc"))?,
        valid: col("valid_time_utc").ok_or_else(|| missing("valid_time_utc"))?,
        temp: col("temp_c").ok_or_else(|| missing("temp_c"))?,
        cloud: col("cloud_okta"),
        ghi: col("ghi_w_m2"),
    };
    if c.cloud.is_none() && c.ghi.is_none() {
        return Err(missing("cloud_okta"));
    }
    Ok(c)
}

/// One record as a row.
fn parse_row(path: &Path, line: usize, c: &Columns, fields: &csv::StringRecord) -> Result<ArchiveRow, FormatError> {
    let err = |column: &'static str, reason: String| FormatError::Field {
        path: path.to_path_buf(),
        line,
        column,
        reason,
    };
    let get = |idx: usize, column: &'static str| -> Result<&str, FormatError> {
        fields
            .get(idx)
            .map(str::trim)
            .ok_or_else(|| err(column, "missing".to_string()))
    };
    let time = |idx: usize, column: &'static str| -> Result<i64, FormatError> {
        parse_utc(get(idx, column)?).map_err(|e| err(column, e.to_string()))
    };
    let num = |idx: usize, column: &'static str| -> Result<f64, FormatError> {
        let s = get(idx, column)?;
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(err(column, format!("{s:?} is not a finite number"))),
        }
    };
    let issue_time_utc = time(c.issue, "issue_time_utc")?;
    let valid_time_utc = time(c.valid, "valid_time_utc")?;
    if valid_time_utc < issue_time_utc {
        return Err(err("valid_time_utc", "is before the issue time".to_string()));
    }
    let temp_c = num(c.temp, "temp_c")?;
    let cloud_okta = match c.cloud {
        Some(i) => num(i, "cloud_okta")?,
        None => f64::NAN,
    };
    let ghi_w_m2 = match c.ghi {
        Some(i) if fields.get(i).is_some_and(|s| !s.trim().is_empty()) => Some(num(i, "ghi_w_m2")?),
        _ => None,
    };
    if ghi_w_m2.is_none() && !cloud_okta.is_finite() {
        return Err(err("cloud_okta", "needed when ghi_w_m2 is empty".to_string()));
    }
    Ok(ArchiveRow {
        issue_time_utc,
        valid_time_utc,
        temp_c,
        cloud_okta,
        ghi_w_m2,
    })
}

impl ForecastArchive {
    /// Read an archive file once.
    pub fn read(path: &Path) -> Result<ForecastArchive, FormatError> {
        let (bytes, file) = FileRecord::read(path)?;
        ForecastArchive::parse(file, &bytes)
    }

    /// Write `bytes` to `path` atomically and take the archive they hold.
    pub fn write(path: &Path, bytes: &[u8]) -> Result<ForecastArchive, FormatError> {
        let file = super::write_recorded(path, bytes)?;
        ForecastArchive::parse(file, bytes)
    }

    /// The archive `bytes` hold, recorded as the content of `path` without
    /// writing it (an archive a run keeps in memory only).
    pub fn in_memory(path: &Path, bytes: &[u8]) -> Result<ForecastArchive, FormatError> {
        ForecastArchive::parse(FileRecord::of(path, bytes), bytes)
    }

    /// Parse `bytes`, the content of `file`.
    pub fn parse(file: FileRecord, bytes: &[u8]) -> Result<ForecastArchive, FormatError> {
        let path = file.path.clone();
        let body = super::csv_body(bytes);
        let mut reader = super::csv_reader(body);
        let header = super::header(&path, &mut reader)?;
        let c = columns(&path, &header)?;
        let (mut rows, mut lines) = (Vec::new(), Vec::new());
        for record in super::records(&path, &mut reader, body) {
            let (line, fields) = record?;
            rows.push(parse_row(&path, line, &c, &fields)?);
            lines.push(line);
        }
        Ok(ForecastArchive {
            file,
            rows,
            lines,
            header,
        })
    }

    pub fn path(&self) -> &Path {
        &self.file.path
    }

    /// Whether the archive has a `cloud_okta` column.
    pub fn has_cloud(&self) -> bool {
        self.header.iter().any(|h| h == "cloud_okta")
    }

    /// Whether the archive has a `ghi_w_m2` column (then the rows' forecast solar).
    pub fn has_ghi(&self) -> bool {
        self.header.iter().any(|h| h == "ghi_w_m2")
    }

    /// What error samples need beyond a readable archive: a `cloud_okta`
    /// column (forecast solar comes from it where there is no `ghi_w_m2`),
    /// and, when there is a `ghi_w_m2` column, a value on every row (the
    /// samples take the column for the forecast solar).
    pub fn check_for_samples(&self) -> Result<(), FormatError> {
        if !self.has_cloud() {
            return Err(FormatError::MissingColumn {
                path: self.file.path.clone(),
                column: "cloud_okta",
                found: self.header.clone(),
                need: "error samples need issue_time_utc, valid_time_utc, temp_c and cloud_okta",
            });
        }
        if self.has_ghi() {
            if let Some(i) = self.rows.iter().position(|r| r.ghi_w_m2.is_none()) {
                return Err(FormatError::Field {
                    path: self.file.path.clone(),
                    line: self.lines[i],
                    column: "ghi_w_m2",
                    reason: "\"\" is not a finite number".to_string(),
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T0: i64 = 1_483_228_800; // 2017-01-01T00:00:00Z

    fn parse(text: &str) -> Result<ForecastArchive, FormatError> {
        ForecastArchive::in_memory(Path::new("f.csv"), text.as_bytes())
    }

    #[test]
    fn archive_parses_by_column_name_and_refuses_bad_fields() {
        let text = "issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2\n\
                    2017-01-01T00:00:00Z,2017-01-01T01:00:00Z,-3.5,8,12.5\n\
                    \n\
                    2017-01-01T00:00:00Z,2017-01-01T02:00:00Z,-3.0,8,\n";
        let a = parse(text).unwrap();
        assert_eq!(a.rows.len(), 2);
        assert_eq!(a.lines, [2, 4]);
        assert_eq!(a.rows[0].valid_time_utc, T0 + 3600);
        assert_eq!(a.rows[0].ghi_w_m2, Some(12.5));
        assert_eq!(a.rows[1].ghi_w_m2, None);
        let e = a.check_for_samples().unwrap_err().to_string();
        assert!(e.contains("f.csv: line 4: column `ghi_w_m2`"), "{e}");
        let bad = "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n2017-01-01T00:00:00Z,2017-01-01T01:00:00Z,x,8\n";
        let e = parse(bad).unwrap_err().to_string();
        assert!(e.contains("f.csv: line 2: column `temp_c`"), "{e}");
        let e = parse("issue_time_utc,temp_c\n").unwrap_err().to_string();
        assert!(e.contains("valid_time_utc"), "{e}");
        // A quoted field is one field (a plain split on commas would see two).
        let quoted = "issue_time_utc,valid_time_utc,temp_c,cloud_okta\n\
                      2017-01-01T00:00:00Z,2017-01-01T01:00:00Z,\"1,5\",8\n";
        let e = parse(quoted).unwrap_err().to_string();
        assert!(e.contains("line 2: column `temp_c`: \"1,5\""), "{e}");
    }

    #[test]
    fn writers_read_back_what_they_print() {
        let rows = vec![
            ArchiveRow {
                issue_time_utc: T0,
                valid_time_utc: T0,
                temp_c: -0.0,
                cloud_okta: 7.123456,
                ghi_w_m2: Some(0.1 + 0.2),
            },
            ArchiveRow {
                issue_time_utc: T0,
                valid_time_utc: T0 + 3600,
                temp_c: -1.0 / 3.0,
                cloud_okta: 8.0,
                ghi_w_m2: Some(0.0),
            },
        ];
        let exact = archive_csv(&rows, Numbers::Exact);
        let text = String::from_utf8(exact.clone()).unwrap();
        assert!(text.starts_with(&format!("{POST_PROCESSED_HEADER}\n")), "{text}");
        assert!(text.contains("2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,0,7.123456,0.30000000000000004\n"));
        let back = parse(&text).unwrap();
        assert_eq!(back.rows[1], rows[1]);
        assert_eq!(back.rows[0].ghi_w_m2, rows[0].ghi_w_m2);
        let fixed = String::from_utf8(archive_csv(&rows, Numbers::Fixed4)).unwrap();
        assert_eq!(
            fixed,
            format!("{FORECAST_HEADER}\n2017-01-01T00:00:00Z,2017-01-01T00:00:00Z,0.0000,7.1235\n2017-01-01T00:00:00Z,2017-01-01T01:00:00Z,-0.3333,8.0000\n")
        );
        assert!(!parse(&fixed).unwrap().has_ghi());
    }
}

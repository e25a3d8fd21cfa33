//! NREL National Solar Radiation Database (PSM v3) CSV downloads.
//!
//! Line 1: metadata names, line 2: their values (`Time Zone` is the offset of
//! the timestamps from UTC, hours), line 3: column header
//! `Year,Month,Day,Hour,Minute,…,GHI,…,Solar Zenith Angle,…`, then one line
//! per half hour in local standard time. NSRDB values are instantaneous at
//! their timestamp (the solar zenith angle column is computed at the
//! timestamp itself; checked against the solar position in
//! `train/tests/import.rs`), so the mean over the hour [h, h + 1) is the
//! trapezoid rule on h:00, h:30 and h+1:00: (g₀ + 2·g₃₀ + g₆₀)/4.

use std::collections::BTreeMap;
use std::path::Path;

use ddrmpc_online::time::{days_in_month, unix_from_civil, HOUR_S};

use super::text::split_csv_line;
use super::{read_text, ImportError};

/// One NSRDB time step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NsrdbRecord {
    pub time_utc: i64,
    pub ghi_w_m2: f64,
    /// `Solar Zenith Angle` [degrees], when the file has the column.
    pub solar_zenith_deg: Option<f64>,
    pub line: usize,
}

/// An NSRDB file's records and metadata.
#[derive(Debug, Clone, PartialEq)]
pub struct NsrdbFile {
    pub records: Vec<NsrdbRecord>,
    pub latitude_deg: Option<f64>,
    pub longitude_deg: Option<f64>,
    /// Offset of the file's timestamps from UTC [h].
    pub time_zone_h: i32,
}

/// Read an NSRDB CSV file.
pub fn read_nsrdb(path: &Path) -> Result<NsrdbFile, ImportError> {
    parse_nsrdb(path, &read_text(path)?)
}

/// Parse NSRDB text; `path` only names the file in errors.
pub fn parse_nsrdb(path: &Path, text: &str) -> Result<NsrdbFile, ImportError> {
    let mut lines = text.lines();
    let meta = Metadata {
        names: header_line(path, 1, lines.next())?,
        values: header_line(path, 2, lines.next())?,
    };
    let time_zone_h = time_zone(path, &meta)?;
    let header = header_line(path, 3, lines.next())?;
    let cols = NsrdbColumns::find(path, &header)?;
    let mut records = Vec::new();
    for (i, raw) in lines.enumerate() {
        let line = i + 4;
        if raw.trim().is_empty() {
            continue;
        }
        records.push(record(path, &header, &cols, time_zone_h, line, raw)?);
    }
    Ok(NsrdbFile {
        records,
        latitude_deg: meta.get("Latitude").and_then(|v| v.parse().ok()),
        longitude_deg: meta.get("Longitude").and_then(|v| v.parse().ok()),
        time_zone_h,
    })
}

/// Line `line` of `path` refused for `reason`.
fn line_err(path: &Path, line: usize, reason: String) -> ImportError {
    ImportError::Line {
        path: path.to_path_buf(),
        line,
        reason,
    }
}

/// The fields of header line `line` (1..=3), which the file must have.
fn header_line(path: &Path, line: usize, s: Option<&str>) -> Result<Vec<String>, ImportError> {
    let s = s.ok_or_else(|| line_err(path, line, "file ends before the header".into()))?;
    split_csv_line(s.trim_start_matches('\u{feff}')).ok_or_else(|| line_err(path, line, "unterminated quote".into()))
}

/// Lines 1 and 2: metadata names and their values.
struct Metadata {
    names: Vec<String>,
    values: Vec<String>,
}

impl Metadata {
    /// The value of metadata `name`, trimmed.
    fn get(&self, name: &str) -> Option<String> {
        self.names
            .iter()
            .position(|n| n.trim() == name)
            .and_then(|k| self.values.get(k))
            .map(|v| v.trim().to_string())
    }
}

/// The `Time Zone` of the metadata: the timestamps' offset from UTC [h].
fn time_zone(path: &Path, meta: &Metadata) -> Result<i32, ImportError> {
    let err = |reason: String| ImportError::Field {
        path: path.to_path_buf(),
        line: 2,
        field: "Time Zone".into(),
        reason,
    };
    let tz_text = meta
        .get("Time Zone")
        .ok_or_else(|| err("metadata has no `Time Zone`: the timestamps' offset from UTC is unknown".into()))?;
    tz_text
        .parse()
        .map_err(|_| err(format!("{tz_text:?} is not a whole-hour offset")))
}

/// Positions of the columns read, in the header of line 3.
struct NsrdbColumns {
    year: usize,
    month: usize,
    day: usize,
    hour: usize,
    minute: usize,
    ghi: usize,
    zenith: Option<usize>,
}

impl NsrdbColumns {
    /// The columns in `header`, refusing a header without a required one.
    fn find(path: &Path, header: &[String]) -> Result<NsrdbColumns, ImportError> {
        let col = |name: &str| header.iter().position(|h| h.trim() == name);
        let need = |name: &str| {
            col(name).ok_or_else(|| ImportError::Field {
                path: path.to_path_buf(),
                line: 3,
                field: name.to_string(),
                reason: "column missing from the header".into(),
            })
        };
        Ok(NsrdbColumns {
            year: need("Year")?,
            month: need("Month")?,
            day: need("Day")?,
            hour: need("Hour")?,
            minute: need("Minute")?,
            ghi: need("GHI")?,
            zenith: col("Solar Zenith Angle"),
        })
    }
}

/// The record of data line `line` (1-based), whose timestamps are
/// `time_zone_h` hours off UTC.
fn record(
    path: &Path,
    header: &[String],
    cols: &NsrdbColumns,
    time_zone_h: i32,
    line: usize,
    raw: &str,
) -> Result<NsrdbRecord, ImportError> {
    let f = split_csv_line(raw).ok_or_else(|| line_err(path, line, "unterminated quote".into()))?;
    if f.len() != header.len() {
        return Err(line_err(
            path,
            line,
            format!("{} fields, the header has {}", f.len(), header.len()),
        ));
    }
    let field_err = |k: usize, reason: String| ImportError::Field {
        path: path.to_path_buf(),
        line,
        field: header[k].trim().to_string(),
        reason,
    };
    let local = local_time(cols, &f, &field_err)?;
    let num = |k: usize| -> Result<f64, ImportError> {
        f[k].trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| field_err(k, format!("{:?} is not a number", f[k])))
    };
    let ghi_w_m2 = num(cols.ghi)?;
    if !(0.0..=1500.0).contains(&ghi_w_m2) {
        return Err(field_err(cols.ghi, format!("{ghi_w_m2} W/m² is outside 0..=1500")));
    }
    let solar_zenith_deg = cols.zenith.map(num).transpose()?;
    Ok(NsrdbRecord {
        time_utc: local - time_zone_h as i64 * HOUR_S,
        ghi_w_m2,
        solar_zenith_deg,
        line,
    })
}

/// The local time of a record's `Year`…`Minute` fields `f`, as Unix seconds
/// as if UTC; `field_err` names the field refused.
fn local_time(
    cols: &NsrdbColumns,
    f: &[String],
    field_err: &dyn Fn(usize, String) -> ImportError,
) -> Result<i64, ImportError> {
    let int = |k: usize| -> Result<u32, ImportError> {
        f[k].trim()
            .parse::<u32>()
            .map_err(|_| field_err(k, format!("{:?} is not a whole number", f[k])))
    };
    let (year, month, day, hour, minute) = (
        int(cols.year)?,
        int(cols.month)?,
        int(cols.day)?,
        int(cols.hour)?,
        int(cols.minute)?,
    );
    if !(1..=12).contains(&month) {
        return Err(field_err(cols.month, format!("{month} is not a month")));
    }
    if day == 0 || day > days_in_month(year as i64, month) {
        return Err(field_err(cols.day, format!("{day} is not a day of {year}-{month:02}")));
    }
    if hour > 23 {
        return Err(field_err(cols.hour, format!("{hour} is not an hour 0..=23")));
    }
    if minute > 59 {
        return Err(field_err(cols.minute, format!("{minute} is not a minute 0..=59")));
    }
    Ok(unix_from_civil(year as i64, month, day, hour, minute, 0))
}

/// Hourly mean GHI [W/m²] for every hour [h, h + 1) (UTC start) whose values
/// at h:00, h:30 and h+1:00 are all present; other hours are absent (the
/// importer fills them from the cloud formula). A timestamp given twice
/// keeps its first value.
pub fn hourly_ghi(records: &[NsrdbRecord]) -> BTreeMap<i64, f64> {
    let mut at: BTreeMap<i64, f64> = BTreeMap::new();
    for r in records {
        at.entry(r.time_utc).or_insert(r.ghi_w_m2);
    }
    at.iter()
        .filter(|(t, _)| t.rem_euclid(HOUR_S) == 0)
        .filter_map(|(&t, &g0)| {
            let g30 = at.get(&(t + HOUR_S / 2))?;
            let g60 = at.get(&(t + HOUR_S))?;
            Some((t, (g0 + 2.0 * g30 + g60) / 4.0))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEAD: &str = "Source,Latitude,Longitude,Time Zone\nNSRDB,40.73,-73.98,-5\n\
                        Year,Month,Day,Hour,Minute,GHI,Solar Zenith Angle\n";

    #[test]
    fn trapezoid_hour_means_in_utc() {
        // GHI and zenith of nsrdb-1245973-2017.csv lines 26–30 (2017-01-01 11:00..13:00 local).
        let text = format!(
            "{HEAD}2017,1,1,11,0,431,65.16\n2017,1,1,11,30,453,64.04\n2017,1,1,12,0,461,63.67\n\
             2017,1,1,12,30,453,64.05\n2017,1,1,13,0,432,65.19\n"
        );
        let f = parse_nsrdb(Path::new("n.csv"), &text).unwrap();
        assert_eq!(f.time_zone_h, -5);
        assert_eq!(f.records[0].solar_zenith_deg, Some(65.16));
        let h = hourly_ghi(&f.records);
        // 11:00 EST = 16:00 UTC = 1483286400.
        assert_eq!(h.len(), 2);
        assert_eq!(h[&1_483_286_400], (431.0 + 2.0 * 453.0 + 461.0) / 4.0);
        assert_eq!(h[&(1_483_286_400 + 3600)], (461.0 + 2.0 * 453.0 + 432.0) / 4.0);
    }

    #[test]
    fn malformed_lines_name_line_and_field() {
        let text = format!("{HEAD}2017,1,1,11,0,300,66.7\n2017,1,1,11,30,abc,65.4\n");
        let e = parse_nsrdb(Path::new("n.csv"), &text).unwrap_err().to_string();
        assert!(
            e.contains("n.csv") && e.contains("line 5") && e.contains("`GHI`"),
            "{e}"
        );
        let text = format!("{HEAD}2017,2,29,11,0,300,66.7\n");
        let e = parse_nsrdb(Path::new("n.csv"), &text).unwrap_err().to_string();
        assert!(e.contains("line 4") && e.contains("`Day`"), "{e}");
        let e = parse_nsrdb(Path::new("n.csv"), "a,b\n1,2\nYear\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("Time Zone"), "{e}");
    }
}

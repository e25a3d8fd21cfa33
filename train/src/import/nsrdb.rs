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
    let line_err = |line: usize, reason: String| ImportError::Line {
        path: path.to_path_buf(),
        line,
        reason,
    };
    let split = |line: usize, s: Option<&str>| -> Result<Vec<String>, ImportError> {
        let s = s.ok_or_else(|| line_err(line, "file ends before the header".into()))?;
        split_csv_line(s.trim_start_matches('\u{feff}')).ok_or_else(|| line_err(line, "unterminated quote".into()))
    };
    let meta_names = split(1, lines.next())?;
    let meta_values = split(2, lines.next())?;
    let meta = |name: &str| {
        meta_names
            .iter()
            .position(|n| n.trim() == name)
            .and_then(|k| meta_values.get(k))
            .map(|v| v.trim().to_string())
    };
    let tz_text = meta("Time Zone").ok_or_else(|| ImportError::Field {
        path: path.to_path_buf(),
        line: 2,
        field: "Time Zone".into(),
        reason: "metadata has no `Time Zone`: the timestamps' offset from UTC is unknown".into(),
    })?;
    let time_zone_h: i32 = tz_text.parse().map_err(|_| ImportError::Field {
        path: path.to_path_buf(),
        line: 2,
        field: "Time Zone".into(),
        reason: format!("{tz_text:?} is not a whole-hour offset"),
    })?;
    let header = split(3, lines.next())?;
    let col = |name: &str| header.iter().position(|h| h.trim() == name);
    let need = |name: &str| {
        col(name).ok_or_else(|| ImportError::Field {
            path: path.to_path_buf(),
            line: 3,
            field: name.to_string(),
            reason: "column missing from the header".into(),
        })
    };
    let (cy, cm, cd, ch, cmin, cghi) = (
        need("Year")?,
        need("Month")?,
        need("Day")?,
        need("Hour")?,
        need("Minute")?,
        need("GHI")?,
    );
    let czen = col("Solar Zenith Angle");
    let mut records = Vec::new();
    for (i, raw) in lines.enumerate() {
        let line = i + 4;
        if raw.trim().is_empty() {
            continue;
        }
        let f = split_csv_line(raw).ok_or_else(|| line_err(line, "unterminated quote".into()))?;
        if f.len() != header.len() {
            return Err(line_err(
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
        let int = |k: usize| -> Result<u32, ImportError> {
            f[k].trim()
                .parse::<u32>()
                .map_err(|_| field_err(k, format!("{:?} is not a whole number", f[k])))
        };
        let (year, month, day, hour, minute) = (int(cy)?, int(cm)?, int(cd)?, int(ch)?, int(cmin)?);
        if !(1..=12).contains(&month) {
            return Err(field_err(cm, format!("{month} is not a month")));
        }
        if day == 0 || day > days_in_month(year as i64, month) {
            return Err(field_err(cd, format!("{day} is not a day of {year}-{month:02}")));
        }
        if hour > 23 {
            return Err(field_err(ch, format!("{hour} is not an hour 0..=23")));
        }
        if minute > 59 {
            return Err(field_err(cmin, format!("{minute} is not a minute 0..=59")));
        }
        let num = |k: usize| -> Result<f64, ImportError> {
            f[k].trim()
                .parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| field_err(k, format!("{:?} is not a number", f[k])))
        };
        let ghi_w_m2 = num(cghi)?;
        if !(0.0..=1500.0).contains(&ghi_w_m2) {
            return Err(field_err(cghi, format!("{ghi_w_m2} W/m² is outside 0..=1500")));
        }
        let solar_zenith_deg = czen.map(num).transpose()?;
        let local = unix_from_civil(year as i64, month, day, hour, minute, 0);
        records.push(NsrdbRecord {
            time_utc: local - time_zone_h as i64 * HOUR_S,
            ghi_w_m2,
            solar_zenith_deg,
            line,
        });
    }
    Ok(NsrdbFile {
        records,
        latitude_deg: meta("Latitude").and_then(|v| v.parse().ok()),
        longitude_deg: meta("Longitude").and_then(|v| v.parse().ok()),
        time_zone_h,
    })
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

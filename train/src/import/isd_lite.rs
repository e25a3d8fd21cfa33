//! NOAA Integrated Surface Database "Lite" hourly files (`.gz` or plain).
//!
//! One line per hour, UTC, whitespace-separated integers (NOAA, *ISD-Lite
//! Technical Document*): year, month, day, hour, air temperature [0.1 °C],
//! dew point [0.1 °C], sea-level pressure [0.1 hPa], wind direction [°],
//! wind speed [0.1 m/s], total sky cover [oktas], precipitation 1 h and 6 h
//! [0.1 mm]; −9999 = missing. Sky cover 9 and 10 mean "sky obscured" and are
//! read as 8 oktas (ARCHITECTURE §3.1).

use std::path::Path;

use ddrmpc_online::time::{days_in_month, unix_from_civil};

use super::{read_text, FileReadings, ImportError, Reading};

const MISSING: i64 = -9999;
const FIELD_NAMES: [&str; 10] = [
    "year",
    "month",
    "day",
    "hour",
    "air_temperature",
    "dew_point",
    "sea_level_pressure",
    "wind_direction",
    "wind_speed",
    "sky_cover",
];

/// Read an ISD-Lite file.
pub fn read_isd_lite(path: &Path) -> Result<FileReadings, ImportError> {
    parse_isd_lite(path, &read_text(path)?)
}

/// Parse ISD-Lite text; `path` only names the file in errors.
pub fn parse_isd_lite(path: &Path, text: &str) -> Result<FileReadings, ImportError> {
    let mut out = FileReadings::default();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        out.lines += 1;
        let err = |field: &str, reason: String| ImportError::Field {
            path: path.to_path_buf(),
            line,
            field: field.to_string(),
            reason,
        };
        let parts: Vec<&str> = raw.split_whitespace().collect();
        if parts.len() < FIELD_NAMES.len() {
            return Err(ImportError::Line {
                path: path.to_path_buf(),
                line,
                reason: format!(
                    "{} fields, expected 12 (at least the first 10: {})",
                    parts.len(),
                    FIELD_NAMES.join(" ")
                ),
            });
        }
        let mut v = [0i64; 10];
        for (k, name) in FIELD_NAMES.iter().enumerate() {
            v[k] = parts[k]
                .parse::<i64>()
                .map_err(|_| err(name, format!("{:?} is not an integer", parts[k])))?;
        }
        let [year, month, day, hour, temp10, .., sky] = v;
        if !(1..=12).contains(&month) {
            return Err(err("month", format!("{month} is not a month")));
        }
        let (month, hour) = (month as u32, hour);
        if day < 1 || day > days_in_month(year, month) as i64 {
            return Err(err("day", format!("{day} is not a day of {year}-{month:02}")));
        }
        if !(0..=23).contains(&hour) {
            return Err(err("hour", format!("{hour} is not an hour 0..=23")));
        }
        let temp_c = match temp10 {
            MISSING => None,
            t if (-900..=600).contains(&t) => Some(t as f64 / 10.0),
            t => return Err(err("air_temperature", format!("{t} (0.1 °C) is outside −90..60 °C"))),
        };
        let cloud_okta = match sky {
            MISSING => None,
            s @ 0..=8 => Some(s as f64),
            9 | 10 => {
                out.repaired += 1;
                Some(8.0)
            }
            s => return Err(err("sky_cover", format!("{s} is not an okta 0..=8 (or 9/10 obscured)"))),
        };
        out.readings.push(Reading {
            time_utc: unix_from_civil(year, month, day as u32, hour as u32, 0, 0),
            temp_c,
            cloud_okta,
            line,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_missing_and_obscured() {
        // First lines of 725300-2016.gz, the second with sky 9 and missing temperature.
        let text = "2016 01 01 00   -44   -83 10256   260    67     4 -9999 -9999\n\
                    2016 01 01 01 -9999   -89 10258   250    62     9     0 -9999\n";
        let r = parse_isd_lite(Path::new("a"), text).unwrap();
        assert_eq!(r.readings[0].temp_c, Some(-4.4));
        assert_eq!(r.readings[0].cloud_okta, Some(4.0));
        // 2016-01-01T00:00:00Z = 1451606400 (`date -u -d 2016-01-01 +%s`).
        assert_eq!(r.readings[0].time_utc, 1_451_606_400);
        assert_eq!(r.readings[1].temp_c, None);
        assert_eq!(r.readings[1].cloud_okta, Some(8.0));
        assert_eq!(r.repaired, 1);
        let bad = "2016 01 01 00   -44   -83 10256   260    67    12 -9999 -9999\n";
        let e = parse_isd_lite(Path::new("a.gz"), bad).unwrap_err().to_string();
        assert!(
            e.contains("a.gz") && e.contains("line 1") && e.contains("sky_cover"),
            "{e}"
        );
    }
}

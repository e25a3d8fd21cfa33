//! NOAA Local Climatological Data (LCD) CSV, in the legacy column names
//! (`DATE` as `YYYY-MM-DD HH:MM`, `REPORTTPYE`, `HOURLYSKYCONDITIONS`,
//! `HOURLYDRYBULBTEMPC` in °C) or the current ones (`DATE` as ISO
//! `YYYY-MM-DDTHH:MM:SS`, `REPORT_TYPE`, `HourlySkyConditions`,
//! `HourlyDryBulbTemperature` in °F or °C depending on the download).
//!
//! Times are local standard time. Only routine hourly reports (`FM-15`) are
//! used: one observed at :51 (some at :45–:59) stands for the next full
//! hour, i.e. a report is assigned to the nearest full hour. Total sky
//! cover is the largest okta among the reported layers (`FEW:02 7 SCT:04 13`
//! = 4 oktas; `CLR`/`SKC` = 0, `VV` vertical visibility = 8); `X` partial
//! obscuration layers say nothing about the cloud above and are skipped.
//! Flag suffixes (`25.6s`, `FEW:02s`, lone `*`) are stripped.

use std::path::Path;

use ddrmpc_online::time::{parse_local, HOUR_S};

use super::text::{split_csv_line, strip_flag};
use super::{read_text, FileReadings, ImportError, Reading, RefusedValue};
use crate::site::TemperatureUnit;

/// Which column names the file uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LcdNames {
    Legacy,
    Current,
}

struct Columns {
    names: LcdNames,
    count: usize,
    date: usize,
    report_type: usize,
    sky: usize,
    temp: usize,
}

fn columns(path: &Path, header: &[String]) -> Result<Columns, ImportError> {
    let find = |name: &str| header.iter().position(|h| h.trim() == name);
    let (names, report_type, sky, temp) = if find("REPORTTPYE").is_some() {
        (
            LcdNames::Legacy,
            "REPORTTPYE",
            "HOURLYSKYCONDITIONS",
            "HOURLYDRYBULBTEMPC",
        )
    } else if find("REPORT_TYPE").is_some() {
        (
            LcdNames::Current,
            "REPORT_TYPE",
            "HourlySkyConditions",
            "HourlyDryBulbTemperature",
        )
    } else {
        return Err(ImportError::Line {
            path: path.to_path_buf(),
            line: 1,
            reason: "header has neither `REPORTTPYE` (legacy LCD) nor `REPORT_TYPE` (current LCD)".into(),
        });
    };
    let need = |name: &str| {
        find(name).ok_or_else(|| ImportError::Field {
            path: path.to_path_buf(),
            line: 1,
            field: name.to_string(),
            reason: "column missing from the header".into(),
        })
    };
    Ok(Columns {
        names,
        count: header.len(),
        date: need("DATE")?,
        report_type: need(report_type)?,
        sky: need(sky)?,
        temp: need(temp)?,
    })
}

/// The full hour nearest to `local`: :51 → the next hour, :05 → this one.
fn nearest_hour(local: i64) -> i64 {
    let into = local.rem_euclid(HOUR_S);
    local - into + if into >= HOUR_S / 2 { HOUR_S } else { 0 }
}

/// A sky-condition value as read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SkyCover {
    /// Largest okta among the layers; `flagged`: a flag suffix was stripped.
    Okta { okta: f64, flagged: bool },
    /// Empty or a lone flag.
    Missing,
    /// Only heights, no layer with a cover (an incomplete report).
    NoLayer,
}

/// Parse an LCD sky-condition string such as `FEW:02 7 SCT:04 13 BKN:07 29`.
pub fn parse_sky(raw: &str) -> Result<SkyCover, String> {
    let mut best: Option<f64> = None;
    let mut flagged = false;
    let mut any = false;
    for token in raw.split_whitespace() {
        let t = strip_flag(token);
        flagged |= t.had_flag;
        if t.value.is_empty() {
            continue;
        }
        any = true;
        match t.value.split_once(':') {
            None => {
                t.value
                    .parse::<f64>()
                    .map_err(|_| format!("token {token:?} is neither a layer `CCC:NN` nor a height"))?;
            }
            Some((code, okta_text)) => {
                let okta: u32 = okta_text
                    .parse()
                    .map_err(|_| format!("layer {token:?}: {okta_text:?} is not an okta number"))?;
                let cover = match code {
                    "CLR" | "SKC" => 0.0,
                    "VV" => 8.0,
                    "X" => continue,
                    "FEW" | "SCT" | "BKN" | "OVC" => match okta {
                        0..=8 => okta as f64,
                        // 9/10: obscured, as in ISD.
                        9 | 10 => 8.0,
                        _ => return Err(format!("layer {token:?}: okta {okta} out of range 0..=10")),
                    },
                    _ => return Err(format!("layer {token:?}: unknown cover code {code:?}")),
                };
                best = Some(best.map_or(cover, |b: f64| b.max(cover)));
            }
        }
    }
    Ok(match best {
        Some(okta) => SkyCover::Okta { okta, flagged },
        None if any => SkyCover::NoLayer,
        None => SkyCover::Missing,
    })
}

/// Read an LCD file whose local standard time is UTC + `utc_offset_h`.
/// `temperature_unit` is required for the current column names.
pub fn read_lcd(
    path: &Path,
    utc_offset_h: i32,
    temperature_unit: Option<TemperatureUnit>,
) -> Result<FileReadings, ImportError> {
    parse_lcd(path, &read_text(path)?, utc_offset_h, temperature_unit)
}

/// The conversion to °C of the file's temperature column.
fn to_celsius(
    path: &Path,
    names: LcdNames,
    temperature_unit: Option<TemperatureUnit>,
) -> Result<fn(f64) -> f64, ImportError> {
    match (names, temperature_unit) {
        (LcdNames::Legacy, _) | (LcdNames::Current, Some(TemperatureUnit::Celsius)) => Ok(|c| c),
        (LcdNames::Current, Some(TemperatureUnit::Fahrenheit)) => Ok(|f| (f - 32.0) * 5.0 / 9.0),
        (LcdNames::Current, None) => Err(ImportError::Option {
            site: path.to_path_buf(),
            key: "weather.temperature_unit".into(),
            reason: format!(
                "{} uses the current LCD names, whose `HourlyDryBulbTemperature` is °F or °C \
                 depending on the download; say which (\"fahrenheit\" or \"celsius\")",
                path.display()
            ),
        }),
    }
}

/// Parse LCD text; `path` only names the file in errors and the report.
pub fn parse_lcd(
    path: &Path,
    text: &str,
    utc_offset_h: i32,
    temperature_unit: Option<TemperatureUnit>,
) -> Result<FileReadings, ImportError> {
    let mut lines = text.lines().enumerate();
    let header_text = lines.next().map(|(_, l)| l).unwrap_or("");
    let header = split_csv_line(header_text.trim_start_matches('\u{feff}')).unwrap_or_default();
    let cols = columns(path, &header)?;
    let file = LcdFile {
        path,
        to_c: to_celsius(path, cols.names, temperature_unit)?,
        temp_name: &header[cols.temp],
        sky_name: &header[cols.sky],
        cols: &cols,
        utc_offset_h,
    };
    let mut out = FileReadings::default();
    for (i, raw) in lines {
        if raw.trim().is_empty() {
            continue;
        }
        out.lines += 1;
        if let Some(reading) = file.data_line(i + 1, raw, &mut out)? {
            out.readings.push(reading);
        }
    }
    Ok(out)
}

/// What the data lines of one LCD file are read with.
struct LcdFile<'a> {
    path: &'a Path,
    cols: &'a Columns,
    to_c: fn(f64) -> f64,
    temp_name: &'a str,
    sky_name: &'a str,
    utc_offset_h: i32,
}

impl LcdFile<'_> {
    /// Field `field` of line `line` refused for `reason`.
    fn field_err(&self, line: usize, field: &str, reason: String) -> ImportError {
        ImportError::Field {
            path: self.path.to_path_buf(),
            line,
            field: field.to_string(),
            reason,
        }
    }

    /// Line `line` refused for `reason`.
    fn line_err(&self, line: usize, reason: String) -> ImportError {
        ImportError::Line {
            path: self.path.to_path_buf(),
            line,
            reason,
        }
    }

    /// The reading of data line `line` (1-based), `None` for a report other
    /// than a routine hourly one; repaired and refused values go to `out`.
    fn data_line(&self, line: usize, raw: &str, out: &mut FileReadings) -> Result<Option<Reading>, ImportError> {
        let cols = self.cols;
        let f = split_csv_line(raw).ok_or_else(|| self.line_err(line, "unterminated quoted field".into()))?;
        if f.len() != cols.count {
            return Err(self.line_err(line, format!("{} fields, the header has {}", f.len(), cols.count)));
        }
        let local = parse_local(f[cols.date].trim()).map_err(|e| self.field_err(line, "DATE", e.to_string()))?;
        if f[cols.report_type].trim() != "FM-15" {
            return Ok(None);
        }
        let time_utc = nearest_hour(local) - self.utc_offset_h as i64 * HOUR_S;
        let temp_c = self.temperature(line, &f[cols.temp], out)?;
        let cloud_okta = self.sky(line, &f[cols.sky], out)?;
        Ok(Some(Reading {
            time_utc,
            temp_c,
            cloud_okta,
            line,
        }))
    }

    /// The temperature [°C] of a `HourlyDryBulb…` value, `None` if empty.
    fn temperature(&self, line: usize, raw: &str, out: &mut FileReadings) -> Result<Option<f64>, ImportError> {
        let t = strip_flag(raw);
        if t.value.is_empty() {
            return Ok(None);
        }
        let v: f64 = t
            .value
            .parse()
            .map_err(|_| self.field_err(line, self.temp_name, format!("{raw:?} is not a temperature")))?;
        let c = (self.to_c)(v);
        if !(-90.0..=60.0).contains(&c) {
            return Err(self.field_err(line, self.temp_name, format!("{c:.1} °C is outside −90..60 °C")));
        }
        if t.had_flag {
            out.repaired += 1;
        }
        Ok(Some(c))
    }

    /// The total sky cover [okta] of a sky-condition value, `None` if unknown.
    fn sky(&self, line: usize, raw: &str, out: &mut FileReadings) -> Result<Option<f64>, ImportError> {
        match parse_sky(raw).map_err(|r| self.field_err(line, self.sky_name, r))? {
            SkyCover::Okta { okta, flagged } => {
                out.repaired += flagged as usize;
                Ok(Some(okta))
            }
            SkyCover::Missing => Ok(None),
            SkyCover::NoLayer => {
                out.refused.push(RefusedValue {
                    file: self.path.to_path_buf(),
                    line,
                    field: self.sky_name.to_string(),
                    value: raw.to_string(),
                    reason: "heights without a cover layer: cover unknown, treated as missing".into(),
                });
                Ok(None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sky_layers_take_the_largest_okta() {
        let ok = |s: &str| match parse_sky(s).unwrap() {
            SkyCover::Okta { okta, .. } => okta,
            other => panic!("{s}: {other:?}"),
        };
        assert_eq!(ok("FEW:02 7 SCT:04 13 BKN:07 29"), 7.0);
        assert_eq!(ok("CLR:00"), 0.0);
        assert_eq!(ok("VV:09 1"), 8.0);
        assert_eq!(ok("X:10 0 SCT:04 12 BKN:07 21"), 7.0);
        assert_eq!(ok("SCT:04 33.53"), 4.0);
        assert_eq!(
            parse_sky("FEW:02s 7s BKN:07s 37s").unwrap(),
            SkyCover::Okta {
                okta: 7.0,
                flagged: true
            }
        );
        assert_eq!(parse_sky("2").unwrap(), SkyCover::NoLayer);
        assert_eq!(parse_sky("").unwrap(), SkyCover::Missing);
        assert!(parse_sky("FEW:xx 7").is_err());
        assert!(parse_sky("ABC:02 7").is_err());
    }

    #[test]
    fn reports_go_to_the_nearest_full_hour() {
        let t = |text: &str| nearest_hour(parse_local(text).unwrap());
        let hour = parse_local("2017-01-01 01:00").unwrap();
        assert_eq!(t("2017-01-01 00:51"), hour);
        assert_eq!(t("2017-01-01T00:30:00"), hour);
        assert_eq!(t("2017-01-01T00:29:59"), hour - HOUR_S);
        assert_eq!(t("2017-01-01 01:05"), hour);
        assert_eq!(t("2017-01-01 01:00"), hour);
    }

    #[test]
    fn a_bad_date_names_file_line_and_field() {
        let text = "DATE,REPORTTPYE,HOURLYSKYCONDITIONS,HOURLYDRYBULBTEMPC\n\
                    2017-01-01 00:51,FM-15,CLR:00,1.0\n2017-02-30 01:51,FM-15,CLR:00,1.0\n";
        let e = parse_lcd(Path::new("l.csv"), text, -5, None).unwrap_err().to_string();
        assert_eq!(
            e,
            "l.csv: line 3: field `DATE`: invalid local time \"2017-02-30 01:51\": day out of range \
             (expected YYYY-MM-DDTHH:MM:SS or YYYY-MM-DD HH:MM)"
        );
        let text = text.replace("2017-02-30 01:51", "01/02/2017 01:51");
        assert!(parse_lcd(Path::new("l.csv"), &text, -5, None).is_err());
    }
}

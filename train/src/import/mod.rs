//! Raw weather files → the hourly UTC observation rows of
//! [`crate::formats::observations`] (ARCHITECTURE §3.1).
//!
//! Each format reader ([`isd_lite`], [`lcd`], [`nsrdb`]) turns one file into
//! timestamped readings, refusing anything malformed with an error that names
//! the file, the line and the field. [`assemble`] then lays the readings on
//! the hourly grid of every season of the site: duplicated hours keep the
//! first reading, unsorted input is sorted, and hours without a reading are
//! filled by linear interpolation in time between the nearest readings (at
//! the ends of the data: the nearest reading), each marked `*_filled`. Runs
//! of filled hours longer than [`LONG_GAP_CLOUD_H`] (cloud) or
//! [`LONG_GAP_TEMP_H`] (temperature) are listed in the [`ImportReport`];
//! with `strict` they are an error.

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::HOUR_S;
use serde::Serialize;
use thiserror::Error;

use crate::formats::{FileRecord, ObservationRow};
use crate::site::{IrradianceFormat, Season, Site, WeatherFormat};

#[doc(hidden)]
pub mod fuzz_checks;
pub mod isd_lite;
pub mod lcd;
pub mod nsrdb;
mod report;
mod text;

pub use report::{FileSummary, FilledHours, ImportReport, LongGap, SeasonSummary};

/// Cloud-cover runs of more filled hours than this are long gaps.
pub const LONG_GAP_CLOUD_H: usize = 6;
/// Temperature runs of more filled hours than this are long gaps.
pub const LONG_GAP_TEMP_H: usize = 3;

/// Why an import failed.
#[derive(Debug, Error)]
pub enum ImportError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: line {line}: field `{field}`: {reason}")]
    Field {
        path: PathBuf,
        line: usize,
        field: String,
        reason: String,
    },
    #[error("{path}: line {line}: {reason}")]
    Line { path: PathBuf, line: usize, reason: String },
    #[error("{path}: no {variable} readings at all; nothing to fill the season from")]
    NoData { path: PathBuf, variable: Variable },
    #[error("{site}: site option `{key}`: {reason}")]
    Option { site: PathBuf, key: String, reason: String },
    #[error("strict import: {} long gap(s): {}", gaps.len(), list_gaps(gaps))]
    LongGaps { gaps: Vec<LongGap> },
}

fn list_gaps(gaps: &[LongGap]) -> String {
    gaps.iter().map(|g| g.to_string()).collect::<Vec<_>>().join("; ")
}

/// An observed variable.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Variable {
    Temperature,
    Cloud,
    Ghi,
}

impl fmt::Display for Variable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Variable::Temperature => "temperature",
            Variable::Cloud => "cloud",
            Variable::Ghi => "ghi",
        })
    }
}

/// One timestamped weather reading; `None` = the file has no usable value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reading {
    /// Start of the hour it stands for, Unix seconds.
    pub time_utc: i64,
    pub temp_c: Option<f64>,
    pub cloud_okta: Option<f64>,
    /// Line of the file it came from (1-based).
    pub line: usize,
}

/// A value the reader could not use (the line is fine, the value is not a
/// reading): it counts as missing and is listed in the report.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RefusedValue {
    pub file: PathBuf,
    pub line: usize,
    pub field: String,
    pub value: String,
    pub reason: String,
}

/// What a format reader got from one file.
#[derive(Debug, Clone, Default)]
pub struct FileReadings {
    pub readings: Vec<Reading>,
    /// Values with a flag suffix (`45s`, `7*`) kept after stripping the flag,
    /// and ISD-Lite sky cover 9/10 (obscured) read as 8 oktas.
    pub repaired: usize,
    pub refused: Vec<RefusedValue>,
    /// Data lines read (header and metadata lines not counted).
    pub lines: usize,
}

/// Import options beyond the site file.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ImportOptions {
    /// Long gaps are an error instead of a report entry.
    pub strict: bool,
}

/// Hourly irradiance [W/m²] keyed by hour start (UTC), with its grid cell.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct HourlyIrradiance {
    pub ghi_w_m2: BTreeMap<i64, f64>,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
}

/// Import every season of `site` from its raw files, each read once: the
/// observation rows, the report, and the record of each raw file (weather,
/// then irradiance, in the site's order).
pub fn import_site(
    site: &Site,
    options: ImportOptions,
) -> Result<(Vec<ObservationRow>, ImportReport, Vec<FileRecord>), ImportError> {
    let mut per_file = Vec::new();
    let mut records = Vec::new();
    for path in &site.weather.files {
        let text = read_recorded(path, &mut records)?;
        let r = match site.weather.format {
            WeatherFormat::IsdLite => isd_lite::parse_isd_lite(path, &text)?,
            WeatherFormat::Lcd => lcd::parse_lcd(path, &text, site.utc_offset_h, site.weather.temperature_unit)
                .map_err(|e| option_context(e, site))?,
        };
        per_file.push((path.clone(), r));
    }
    let irradiance = match &site.irradiance {
        None => None,
        Some(src) => {
            let mut half_hours = Vec::new();
            for path in &src.files {
                let text = read_recorded(path, &mut records)?;
                match src.format {
                    IrradianceFormat::Nsrdb => half_hours.extend(nsrdb::parse_nsrdb(path, &text)?.records),
                }
            }
            Some(HourlyIrradiance {
                ghi_w_m2: nsrdb::hourly_ghi(&half_hours),
                latitude_deg: src.latitude_deg,
                longitude_deg: src.longitude_deg,
            })
        }
    };
    let seasons = site.import_seasons();
    let (rows, mut report) = assemble(
        per_file,
        &seasons,
        site.latitude_deg,
        site.longitude_deg,
        irradiance.as_ref(),
    )?;
    report.site = site.name.clone();
    if options.strict && !report.long_gaps.is_empty() {
        return Err(ImportError::LongGaps {
            gaps: report.long_gaps.clone(),
        });
    }
    Ok((rows, report, records))
}

fn option_context(e: ImportError, site: &Site) -> ImportError {
    match e {
        ImportError::Option { key, reason, .. } => ImportError::Option {
            site: site.path.clone(),
            key,
            reason,
        },
        other => other,
    }
}

/// The value of one variable at every hour of a season, and which were filled.
struct FilledSeries {
    values: Vec<f64>,
    filled: Vec<bool>,
}

/// Fill the hourly grid `start..end` from `known` (sorted by time, unique).
fn fill_series(known: &[(i64, f64)], season: &Season) -> Option<FilledSeries> {
    if known.is_empty() {
        return None;
    }
    let n = season.hours();
    let mut values = Vec::with_capacity(n);
    let mut filled = Vec::with_capacity(n);
    // Index of the first known reading at or after the current hour.
    let mut next = known.partition_point(|&(t, _)| t < season.start_utc);
    for k in 0..n {
        let t = season.start_utc + k as i64 * HOUR_S;
        while next < known.len() && known[next].0 < t {
            next += 1;
        }
        if next < known.len() && known[next].0 == t {
            values.push(known[next].1);
            filled.push(false);
            continue;
        }
        let v = match (next.checked_sub(1).map(|i| known[i]), known.get(next)) {
            (Some((t0, v0)), Some(&(t1, v1))) => v0 + (v1 - v0) * (t - t0) as f64 / (t1 - t0) as f64,
            (Some((_, v0)), None) => v0,
            (None, Some(&(_, v1))) => v1,
            (None, None) => unreachable!("known is not empty"),
        };
        values.push(v);
        filled.push(true);
    }
    Some(FilledSeries { values, filled })
}

/// Runs of `true` in `filled` longer than `limit` hours.
fn long_runs(filled: &[bool], season: &Season, limit: usize, variable: Variable) -> Vec<LongGap> {
    let mut out = Vec::new();
    let mut k = 0;
    while k < filled.len() {
        if !filled[k] {
            k += 1;
            continue;
        }
        let start = k;
        while k < filled.len() && filled[k] {
            k += 1;
        }
        if k - start > limit {
            out.push(LongGap {
                variable,
                start_utc: season.start_utc + start as i64 * HOUR_S,
                end_utc: season.start_utc + k as i64 * HOUR_S,
                hours: k - start,
            });
        }
    }
    out
}

/// Lay the readings of all files on the hourly grid of `seasons` (sorted,
/// disjoint) and fill. Solar: `irradiance` where it has the hour, else
/// Kasten–Czeplak on the hour's cloud at the site (`latitude_deg`, `longitude_deg`).
pub fn assemble(
    files: Vec<(PathBuf, FileReadings)>,
    seasons: &[Season],
    latitude_deg: f64,
    longitude_deg: f64,
    irradiance: Option<&HourlyIrradiance>,
) -> Result<(Vec<ObservationRow>, ImportReport), ImportError> {
    let merged = merge_readings(files);
    let temps: Vec<(i64, f64)> = merged
        .readings
        .iter()
        .filter_map(|r| r.temp_c.map(|v| (r.time_utc, v)))
        .collect();
    let clouds: Vec<(i64, f64)> = merged
        .readings
        .iter()
        .filter_map(|r| r.cloud_okta.map(|v| (r.time_utc, v)))
        .collect();
    let first_path = merged.summaries.first().map(|s| s.path.clone()).unwrap_or_default();
    let solar = Solar {
        irradiance,
        latitude_deg,
        longitude_deg,
    };
    let mut grid = Grid::default();
    for season in seasons {
        let no_data = |variable| ImportError::NoData {
            path: first_path.clone(),
            variable,
        };
        let temp = fill_series(&temps, season).ok_or_else(|| no_data(Variable::Temperature))?;
        let cloud = fill_series(&clouds, season).ok_or_else(|| no_data(Variable::Cloud))?;
        grid.lay_season(season, &temp, &cloud, &solar);
    }
    grid.long_gaps.sort_by_key(|g| (g.start_utc, g.variable as u8));
    let report = ImportReport {
        site: String::new(),
        hours: grid.rows.len(),
        seasons: grid.seasons,
        files: merged.summaries,
        repaired_flagged_values: merged.repaired,
        filled_hours: grid.filled_hours,
        long_gaps: grid.long_gaps,
        duplicates_dropped: merged.duplicates_dropped,
        input_sorted: merged.input_sorted,
        lines_refused: merged.refused.len(),
        refused_values: merged.refused,
        ghi_from_cloud_hours: grid.ghi_from_cloud_hours,
    };
    Ok((grid.rows, report))
}

/// The readings of all files in one time line, and what was found on the way.
struct Merged {
    /// Sorted by time, one per hour: the first met in the input.
    readings: Vec<Reading>,
    summaries: Vec<FileSummary>,
    repaired: usize,
    refused: Vec<RefusedValue>,
    /// Whether the input had to be sorted (a reading earlier than the one
    /// read before it).
    input_sorted: bool,
    duplicates_dropped: usize,
}

/// The readings of `files` in file order, sorted by time, duplicated hours
/// dropped (the first reading of an hour stays).
fn merge_readings(files: Vec<(PathBuf, FileReadings)>) -> Merged {
    let mut all = Vec::new();
    let mut summaries = Vec::new();
    let mut repaired = 0;
    let mut refused = Vec::new();
    for (path, fr) in files {
        summaries.push(FileSummary {
            path: path.clone(),
            lines: fr.lines,
            readings: fr.readings.len(),
        });
        repaired += fr.repaired;
        refused.extend(fr.refused);
        all.extend(fr.readings);
    }
    let input_sorted = all.windows(2).any(|w| w[1].time_utc < w[0].time_utc);
    // Stable: among equal hours the reading met first in the input stays first.
    all.sort_by_key(|r| r.time_utc);
    let before = all.len();
    all.dedup_by_key(|r| r.time_utc);
    Merged {
        duplicates_dropped: before - all.len(),
        readings: all,
        summaries,
        repaired,
        refused,
        input_sorted,
    }
}

/// Where an hour's solar comes from: measured irradiance, or the cloud
/// formula at a position.
struct Solar<'a> {
    irradiance: Option<&'a HourlyIrradiance>,
    latitude_deg: f64,
    longitude_deg: f64,
}

/// The rows of the hourly grid so far, and the tallies of the report.
#[derive(Default)]
struct Grid {
    rows: Vec<ObservationRow>,
    filled_hours: FilledHours,
    long_gaps: Vec<LongGap>,
    ghi_from_cloud_hours: usize,
    seasons: Vec<SeasonSummary>,
}

impl Grid {
    /// Add the hours of `season` with their filled temperature and cloud.
    fn lay_season(&mut self, season: &Season, temp: &FilledSeries, cloud: &FilledSeries, solar: &Solar) {
        self.long_gaps
            .extend(long_runs(&temp.filled, season, LONG_GAP_TEMP_H, Variable::Temperature));
        self.long_gaps
            .extend(long_runs(&cloud.filled, season, LONG_GAP_CLOUD_H, Variable::Cloud));
        self.seasons.push(SeasonSummary {
            start_utc: season.start_utc,
            end_utc: season.end_utc,
            hours: season.hours(),
        });
        for k in 0..season.hours() {
            let t = season.start_utc + k as i64 * HOUR_S;
            let (ghi_w_m2, ghi_filled, ghi_from_irradiance) = self.ghi(t, cloud.values[k], cloud.filled[k], solar);
            self.filled_hours.temp += temp.filled[k] as usize;
            self.filled_hours.cloud += cloud.filled[k] as usize;
            self.filled_hours.ghi += ghi_filled as usize;
            self.rows.push(ObservationRow {
                time_utc: t,
                temp_c: temp.values[k],
                cloud_okta: cloud.values[k],
                ghi_w_m2,
                temp_filled: temp.filled[k],
                cloud_filled: cloud.filled[k],
                ghi_filled,
                ghi_from_irradiance,
            });
        }
    }

    /// GHI of the hour starting at `t` with cloud `cloud_okta` (filled or
    /// not): (W/m², filled, from irradiance).
    fn ghi(&mut self, t: i64, cloud_okta: f64, cloud_filled: bool, solar: &Solar) -> (f64, bool, bool) {
        match solar.irradiance {
            Some(ir) => match ir.ghi_w_m2.get(&t) {
                Some(&g) => (g, false, true),
                None => {
                    self.ghi_from_cloud_hours += 1;
                    let g = ghi_from_cloud_w_m2(t, cloud_okta, ir.latitude_deg, ir.longitude_deg);
                    (g, true, false)
                }
            },
            None => (
                ghi_from_cloud_w_m2(t, cloud_okta, solar.latitude_deg, solar.longitude_deg),
                cloud_filled,
                false,
            ),
        }
    }
}

/// Read a file once as text (see [`decode_text`]) and push its record.
fn read_recorded(path: &Path, records: &mut Vec<FileRecord>) -> Result<String, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    records.push(FileRecord::of(path, &bytes));
    decode_text(path, bytes)
}

/// Read a file's bytes as text, gunzipping when it starts with the gzip magic.
pub(crate) fn read_text(path: &Path) -> Result<String, ImportError> {
    let bytes = std::fs::read(path).map_err(|source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    decode_text(path, bytes)
}

/// A file's bytes as text, gunzipped when they start with the gzip magic.
fn decode_text(path: &Path, bytes: Vec<u8>) -> Result<String, ImportError> {
    use std::io::Read;
    let io = |source| ImportError::Io {
        path: path.to_path_buf(),
        source,
    };
    let bytes = if bytes.starts_with(&[0x1f, 0x8b]) {
        let mut out = Vec::new();
        flate2::read::MultiGzDecoder::new(&bytes[..])
            .read_to_end(&mut out)
            .map_err(io)?;
        out
    } else {
        bytes
    };
    String::from_utf8(bytes).map_err(|e| {
        let line = e.as_bytes()[..e.utf8_error().valid_up_to()]
            .iter()
            .filter(|&&b| b == b'\n')
            .count()
            + 1;
        ImportError::Line {
            path: path.to_path_buf(),
            line,
            reason: "not UTF-8 text".into(),
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn season(start: i64, hours: i64) -> Season {
        Season {
            start_utc: start,
            end_utc: start + hours * HOUR_S,
        }
    }

    #[test]
    fn interpolation_is_linear_in_time_and_edges_take_the_nearest() {
        let h = HOUR_S;
        let known = [(2 * h, 10.0), (6 * h, 2.0)];
        let s = fill_series(&known, &season(0, 9)).unwrap();
        assert_eq!(s.values, vec![10.0, 10.0, 10.0, 8.0, 6.0, 4.0, 2.0, 2.0, 2.0]);
        assert_eq!(s.filled, vec![true, true, false, true, true, true, false, true, true]);
        let gaps = long_runs(&s.filled, &season(0, 9), 2, Variable::Cloud);
        assert_eq!(gaps.len(), 1);
        assert_eq!((gaps[0].start_utc, gaps[0].end_utc, gaps[0].hours), (3 * h, 6 * h, 3));
        assert!(fill_series(&[], &season(0, 3)).is_none());
    }

    #[test]
    fn duplicates_keep_the_first_and_unsorted_input_is_sorted() {
        let h = HOUR_S;
        let r = |t: i64, temp: f64, line| Reading {
            time_utc: t * h,
            temp_c: Some(temp),
            cloud_okta: Some(4.0),
            line,
        };
        let fr = FileReadings {
            readings: vec![r(1, 1.0, 2), r(0, 0.0, 3), r(1, 99.0, 4), r(2, 2.0, 5)],
            ..Default::default()
        };
        let (rows, rep) = assemble(vec![(PathBuf::from("x"), fr)], &[season(0, 3)], 40.0, -74.0, None).unwrap();
        assert_eq!(rows.iter().map(|r| r.temp_c).collect::<Vec<_>>(), vec![0.0, 1.0, 2.0]);
        assert_eq!(rep.duplicates_dropped, 1);
        assert!(rep.input_sorted);
        // Night hours (00..03 UTC at 74° W is evening-night): the formula gives 0.
        assert!(rows.iter().all(|r| r.ghi_w_m2 == 0.0 && !r.ghi_from_irradiance));
    }
}

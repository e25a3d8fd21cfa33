//! Site files (`data/sites/*.toml`): where a site is, its clock, its seasons
//! and which raw weather files to import (ARCHITECTURE §3.1).
//!
//! ```toml
//! name = "nyc-jfk"
//! latitude_deg = 40.6386        # north positive
//! longitude_deg = -73.7622      # east positive
//! utc_offset_h = -5             # local standard time = UTC + offset, all year
//! ground_c = 18.0               # optional, default 18 °C
//! train = { start = "2017-01-01", end = "2017-06-30" }   # local dates, both inclusive
//! eval = { start = "2018-01-01", end = "2018-05-31" }
//!
//! [weather]
//! format = "lcd"                # "isd-lite" | "lcd" (legacy or current LCD column names)
//! # temperature_unit = "fahrenheit"  # "celsius" | "fahrenheit": only for current LCD names
//! files = ["data/nyc/jfk-lcd-2017-2018-jan-jun.csv.gz"]   # `.gz` or plain
//!
//! [irradiance]                  # optional: measured solar from irradiance data
//! format = "nsrdb"
//! latitude_deg = 40.73
//! longitude_deg = -73.98
//! files = ["data/nyc/nsrdb-1245973-2017.csv.gz"]
//! ```
//!
//! Relative data paths are looked up first against the site file's
//! directory, then against the project root (the nearest ancestor directory
//! whose `Cargo.toml` has a `[workspace]` table); the first that exists wins.
//! A relative path may not climb out of the directory it is resolved
//! against (`..` may step back only into it), so a site file names data
//! inside the project; data elsewhere need an absolute path.

use std::fs;
use std::path::{Component, Path, PathBuf};

use ddrmpc_online::time::{parse_date, HOUR_S};
use serde::Deserialize;
use thiserror::Error;

use crate::formats::FileRecord;

/// Ground temperature under the greenhouse when the site file gives none [°C].
pub const DEFAULT_GROUND_C: f64 = 18.0;

/// A span of decision hours, UTC, [start_utc, end_utc).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub struct Season {
    pub start_utc: i64,
    /// Exclusive.
    pub end_utc: i64,
}

impl Season {
    /// Number of hours in the season.
    pub fn hours(&self) -> usize {
        ((self.end_utc - self.start_utc) / HOUR_S).max(0) as usize
    }

    /// Whether the hour starting at `t_utc` belongs to the season.
    pub fn contains(&self, t_utc: i64) -> bool {
        (self.start_utc..self.end_utc).contains(&t_utc)
    }

    /// `spans` sorted, with overlapping or touching ones merged.
    pub fn merge(mut spans: Vec<Season>) -> Vec<Season> {
        spans.sort_by_key(|s| s.start_utc);
        let mut out: Vec<Season> = Vec::new();
        for s in spans {
            match out.last_mut() {
                Some(last) if s.start_utc <= last.end_utc => last.end_utc = last.end_utc.max(s.end_utc),
                _ => out.push(s),
            }
        }
        out
    }
}

/// Raw format of the hourly weather observations.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WeatherFormat {
    /// NOAA ISD-Lite (UTC, fixed columns, `.gz` or plain).
    IsdLite,
    /// NOAA Local Climatological Data CSV, legacy or current column names.
    Lcd,
}

/// Raw format of measured irradiance.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum IrradianceFormat {
    /// NREL NSRDB PSM v3 CSV (half-hourly, local standard time).
    Nsrdb,
}

/// Unit of a temperature column whose file does not say it (current LCD
/// names: NCEI delivers °F in "standard" and °C in "metric" downloads).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TemperatureUnit {
    Celsius,
    Fahrenheit,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WeatherSource {
    pub format: WeatherFormat,
    /// Resolved paths, in the order given.
    pub files: Vec<PathBuf>,
    /// Required for LCD files with the current column names; the legacy
    /// names carry their own °C column.
    pub temperature_unit: Option<TemperatureUnit>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct IrradianceSource {
    pub format: IrradianceFormat,
    pub files: Vec<PathBuf>,
    /// Position of the irradiance grid cell (may differ from the station's).
    pub latitude_deg: f64,
    pub longitude_deg: f64,
}

/// A site, validated, with its data paths resolved.
#[derive(Debug, Clone, PartialEq)]
pub struct Site {
    pub name: String,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Local standard time = UTC + `utc_offset_h` hours (no daylight saving).
    pub utc_offset_h: i32,
    pub ground_c: f64,
    /// The training season of the site file, or for a rolling fit the hull
    /// of its history spans.
    pub train: Season,
    /// The decision hours the sets are trained and calibrated on, sorted and
    /// disjoint: `[train]` for the site file's season, the history rule's
    /// spans for a rolling fit ([`crate::history`]).
    pub train_spans: Vec<Season>,
    pub eval: Season,
    pub weather: WeatherSource,
    pub irradiance: Option<IrradianceSource>,
    /// Hours to import besides the seasons (empty for a site file as it is).
    pub extra_import: Vec<Season>,
    /// The site file this was loaded from.
    pub path: PathBuf,
}

/// Why a site file was refused.
#[derive(Debug, Error)]
pub enum SiteError {
    #[error("cannot read the site file {path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("site file {path}: {source}")]
    Parse { path: PathBuf, source: toml::de::Error },
    #[error("{path}: key `{key}`: {reason}")]
    Invalid { path: PathBuf, key: String, reason: String },
    #[error(
        "{path}: key `{key}`: data path {file:?} leaves the site file's directory and the project root; \
         use an absolute path"
    )]
    PathEscapes { path: PathBuf, key: String, file: PathBuf },
    #[error("{path}: key `{key}`: data file {file:?} not found (tried {tried:?})")]
    FileNotFound {
        path: PathBuf,
        key: String,
        file: PathBuf,
        tried: Vec<PathBuf>,
    },
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSeason {
    start: String,
    end: String,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawWeather {
    format: WeatherFormat,
    files: Vec<PathBuf>,
    temperature_unit: Option<TemperatureUnit>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawIrradiance {
    format: IrradianceFormat,
    files: Vec<PathBuf>,
    latitude_deg: f64,
    longitude_deg: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSite {
    name: String,
    latitude_deg: f64,
    longitude_deg: f64,
    utc_offset_h: i32,
    ground_c: Option<f64>,
    train: RawSeason,
    eval: RawSeason,
    weather: RawWeather,
    irradiance: Option<RawIrradiance>,
}

/// `base.join(rel)` normalised without touching the file system, if it never
/// climbs above `base`.
fn join_within(base: &Path, rel: &Path) -> Option<PathBuf> {
    let mut out = base.to_path_buf();
    let mut depth: i64 = 0;
    for c in rel.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                depth -= 1;
                if depth < 0 || !out.pop() {
                    return None;
                }
            }
            Component::Normal(s) => {
                depth += 1;
                out.push(s);
            }
            Component::RootDir | Component::Prefix(_) => return None,
        }
    }
    Some(out)
}

/// The nearest ancestor of `dir` (itself included) holding a workspace `Cargo.toml`.
fn project_root(dir: &Path) -> Option<PathBuf> {
    dir.ancestors()
        .find(|d| {
            fs::read_to_string(d.join("Cargo.toml"))
                .map(|t| t.lines().any(|l| l.trim() == "[workspace]"))
                .unwrap_or(false)
        })
        .map(Path::to_path_buf)
}

/// Refusals of a site file's keys, naming the file.
struct Keys<'a> {
    path: &'a Path,
}

impl Keys<'_> {
    /// Key `key` refused for `reason`.
    fn invalid(&self, key: &str, reason: String) -> SiteError {
        SiteError::Invalid {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            reason,
        }
    }

    /// `v` must be a latitude [degrees north].
    fn latitude(&self, key: &str, v: f64) -> Result<(), SiteError> {
        if v.is_finite() && (-90.0..=90.0).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{v} is not a latitude in [-90, 90] degrees")))
        }
    }

    /// `v` must be a longitude [degrees east].
    fn longitude(&self, key: &str, v: f64) -> Result<(), SiteError> {
        if v.is_finite() && (-180.0..=180.0).contains(&v) {
            Ok(())
        } else {
            Err(self.invalid(key, format!("{v} is not a longitude in [-180, 180] degrees east")))
        }
    }

    /// The name, position and clock of the site.
    fn place(&self, raw: &RawSite) -> Result<(), SiteError> {
        if raw.name.trim().is_empty() {
            return Err(self.invalid("name", "must not be empty".into()));
        }
        self.latitude("latitude_deg", raw.latitude_deg)?;
        self.longitude("longitude_deg", raw.longitude_deg)?;
        if !(-12..=14).contains(&raw.utc_offset_h) {
            return Err(self.invalid(
                "utc_offset_h",
                format!("{} is not a UTC offset in -12..=14 hours", raw.utc_offset_h),
            ));
        }
        Ok(())
    }

    /// The ground temperature, or the default.
    fn ground_c(&self, ground_c: Option<f64>) -> Result<f64, SiteError> {
        let ground_c = ground_c.unwrap_or(DEFAULT_GROUND_C);
        if !ground_c.is_finite() || !(-50.0..=60.0).contains(&ground_c) {
            return Err(self.invalid(
                "ground_c",
                format!("{ground_c} °C is not a plausible ground temperature"),
            ));
        }
        Ok(ground_c)
    }

    /// The season `key` of local dates, both inclusive, in UTC hours of a
    /// clock `offset_s` seconds ahead of UTC.
    fn season(&self, key: &str, s: &RawSeason, offset_s: i64) -> Result<Season, SiteError> {
        let date =
            |end: &str, text: &str| parse_date(text).map_err(|e| self.invalid(&format!("{key}.{end}"), e.to_string()));
        let start = date("start", &s.start)?;
        let end = date("end", &s.end)?;
        if end < start {
            return Err(self.invalid(
                &format!("{key}.end"),
                format!("{} is before {key}.start {}", s.end, s.start),
            ));
        }
        // Local midnight → UTC: subtract the offset (UTC−5 midnight is 05:00 UTC).
        Ok(Season {
            start_utc: start * 86_400 - offset_s,
            end_utc: (end + 1) * 86_400 - offset_s,
        })
    }
}

/// Where the relative data paths of a site file are looked up.
struct DataPaths<'a> {
    /// The site file.
    path: &'a Path,
    site_dir: PathBuf,
    root: Option<PathBuf>,
}

impl<'a> DataPaths<'a> {
    /// The lookup directories of the site file `path`.
    fn new(path: &'a Path) -> DataPaths<'a> {
        let site_dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let site_dir = fs::canonicalize(&site_dir).unwrap_or(site_dir);
        let root = project_root(&site_dir);
        DataPaths { path, site_dir, root }
    }

    /// The files of key `key` resolved, in the order given.
    fn resolve(&self, key: &str, files: &[PathBuf]) -> Result<Vec<PathBuf>, SiteError> {
        if files.is_empty() {
            return Err(Keys { path: self.path }.invalid(key, "lists no files".into()));
        }
        files.iter().map(|f| self.resolve_one(key, f)).collect()
    }

    /// One file: an absolute path as it is, a relative one against the site
    /// file's directory, then the project root.
    fn resolve_one(&self, key: &str, f: &Path) -> Result<PathBuf, SiteError> {
        let not_found = |tried: Vec<PathBuf>| SiteError::FileNotFound {
            path: self.path.to_path_buf(),
            key: key.to_string(),
            file: f.to_path_buf(),
            tried,
        };
        if f.is_absolute() {
            return if f.is_file() {
                Ok(f.to_path_buf())
            } else {
                Err(not_found(vec![f.to_path_buf()]))
            };
        }
        let mut tried = Vec::new();
        tried.extend(join_within(&self.site_dir, f));
        if let Some(r) = &self.root {
            tried.extend(join_within(r, f));
        }
        if tried.is_empty() {
            return Err(SiteError::PathEscapes {
                path: self.path.to_path_buf(),
                key: key.to_string(),
                file: f.to_path_buf(),
            });
        }
        match tried.iter().find(|p| p.is_file()) {
            Some(p) => Ok(p.clone()),
            None => Err(not_found(tried)),
        }
    }
}

/// The irradiance source of a site file, checked and resolved.
fn irradiance_source(keys: &Keys, paths: &DataPaths, ir: RawIrradiance) -> Result<IrradianceSource, SiteError> {
    keys.latitude("irradiance.latitude_deg", ir.latitude_deg)?;
    keys.longitude("irradiance.longitude_deg", ir.longitude_deg)?;
    Ok(IrradianceSource {
        format: ir.format,
        files: paths.resolve("irradiance.files", &ir.files)?,
        latitude_deg: ir.latitude_deg,
        longitude_deg: ir.longitude_deg,
    })
}

impl Site {
    /// Read, validate and resolve a site file.
    pub fn load(path: &Path) -> Result<Site, SiteError> {
        Ok(Site::load_recorded(path)?.0)
    }

    /// [`Site::load`], and the record of the file (read once).
    pub fn load_recorded(path: &Path) -> Result<(Site, FileRecord), SiteError> {
        let bytes = fs::read(path).map_err(|source| SiteError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let text = std::str::from_utf8(&bytes).map_err(|e| SiteError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
        })?;
        let site = Site::parse(path, text)?;
        Ok((site, FileRecord::of(path, &bytes)))
    }

    /// Validate and resolve the text of the site file at `path`.
    fn parse(path: &Path, text: &str) -> Result<Site, SiteError> {
        let raw: RawSite = toml::from_str(text).map_err(|source| SiteError::Parse {
            path: path.to_path_buf(),
            source,
        })?;
        let keys = Keys { path };
        keys.place(&raw)?;
        let ground_c = keys.ground_c(raw.ground_c)?;
        let offset_s = raw.utc_offset_h as i64 * HOUR_S;
        let train = keys.season("train", &raw.train, offset_s)?;
        let eval = keys.season("eval", &raw.eval, offset_s)?;
        let paths = DataPaths::new(path);
        let weather = WeatherSource {
            format: raw.weather.format,
            files: paths.resolve("weather.files", &raw.weather.files)?,
            temperature_unit: raw.weather.temperature_unit,
        };
        let irradiance = match raw.irradiance {
            None => None,
            Some(ir) => Some(irradiance_source(&keys, &paths, ir)?),
        };
        Ok(Site {
            name: raw.name,
            latitude_deg: raw.latitude_deg,
            longitude_deg: raw.longitude_deg,
            utc_offset_h: raw.utc_offset_h,
            ground_c,
            train,
            train_spans: vec![train],
            eval,
            weather,
            irradiance,
            extra_import: Vec::new(),
            path: path.to_path_buf(),
        })
    }

    /// The site trained on `spans` (sorted, disjoint, not empty) instead of
    /// its training season: a rolling fit.
    pub fn with_train_spans(&self, spans: Vec<Season>) -> Site {
        assert!(!spans.is_empty(), "a site trains on at least one span");
        let hull = Season {
            start_utc: spans[0].start_utc,
            end_utc: spans[spans.len() - 1].end_utc,
        };
        Site {
            train: hull,
            train_spans: spans,
            ..self.clone()
        }
    }

    /// The site with `extra` hours imported besides its seasons (a rolling
    /// evaluation's history before the evaluation season).
    pub fn with_extra_import(&self, extra: Vec<Season>) -> Site {
        Site {
            extra_import: extra,
            ..self.clone()
        }
    }

    /// The seasons whose hours the importer must produce: the training
    /// spans, eval and any extra hours, merged where they overlap or touch, sorted.
    pub fn import_seasons(&self) -> Vec<Season> {
        let mut s = vec![self.eval];
        s.extend(self.train_spans.iter().copied());
        s.extend(self.extra_import.iter().copied());
        Season::merge(s)
    }
}

#[cfg(test)]
mod tests;

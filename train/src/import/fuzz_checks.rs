//! The bodies of the weather-importer fuzz targets (`fuzz/`, cargo-fuzz),
//! replayed over the committed corpus by `cargo test`
//! (`train/tests/fuzz_corpus.rs`). Each panics when a property fails and
//! must return for any input.
//!
//! Properties: a parse either refuses the text with a message naming the
//! file, or returns readings whose values are finite and in range, on the
//! hour and on lines that exist, at most one per line and in line order;
//! ISD-Lite gives exactly one reading per data line (a missing value is a
//! reading without that value), and NSRDB's hourly means lie within their
//! three half-hourly values. Duplicate hours across lines are the
//! importer's to drop (`import::merge_readings`), not the parser's. Each body
//! returns what it found, so that the corpus tests can check that the
//! damage reaches both outcomes.

use std::path::Path;

use super::{isd_lite, lcd, nsrdb, FileReadings, ImportError};
use crate::site::TemperatureUnit;

const NAME: &str = "fuzz-input.csv";

/// What a parser made of one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Not UTF-8 (or empty where a selector byte was needed): no parser ran.
    NotText,
    /// Refused with a message naming the file.
    Refused,
    /// Accepted with this many readings (NSRDB: records).
    Parsed(usize),
}

fn text(data: &[u8]) -> Option<&str> {
    // Non-UTF-8 files are refused by `read_text` before any parser runs.
    std::str::from_utf8(data).ok()
}

fn check_refusal(e: &ImportError) {
    let msg = e.to_string();
    assert!(msg.contains(NAME), "a refusal that does not name the file: {msg}");
}

fn check_readings(r: &FileReadings, text: &str) {
    let lines = text.lines().count();
    for reading in &r.readings {
        assert!(
            reading.line >= 1 && reading.line <= lines,
            "line {} of {lines}",
            reading.line
        );
        if let Some(t) = reading.temp_c {
            assert!(t.is_finite() && (-100.0..=100.0).contains(&t), "temperature {t} °C");
        }
        if let Some(c) = reading.cloud_okta {
            assert!(c.is_finite() && (0.0..=8.0).contains(&c), "cloud {c} okta");
        }
    }
    for w in r.readings.windows(2) {
        assert!(
            w[0].line < w[1].line,
            "readings of lines {} and {} out of line order (or twice from one line)",
            w[0].line,
            w[1].line
        );
    }
    for reading in &r.readings {
        assert_eq!(
            reading.time_utc.rem_euclid(3600),
            0,
            "line {} not on the hour",
            reading.line
        );
    }
    assert!(r.lines <= lines, "{} data lines of {lines}", r.lines);
}

/// ISD-Lite text.
pub fn isd_lite_bytes(data: &[u8]) -> Outcome {
    let Some(text) = text(data) else {
        return Outcome::NotText;
    };
    match isd_lite::parse_isd_lite(Path::new(NAME), text) {
        Ok(r) => {
            check_readings(&r, text);
            // Every non-blank line is an hour: kept whole or the file refused.
            let data_lines = text.lines().filter(|l| !l.trim().is_empty()).count();
            assert_eq!(r.readings.len(), data_lines, "readings of {data_lines} data lines");
            assert_eq!(r.lines, data_lines);
            Outcome::Parsed(r.readings.len())
        }
        Err(e) => refused(&e),
    }
}

fn refused(e: &ImportError) -> Outcome {
    check_refusal(e);
    Outcome::Refused
}

/// LCD CSV, in both the legacy and the current column names; the first
/// byte picks the UTC offset and the temperature unit.
pub fn lcd_bytes(data: &[u8]) -> Outcome {
    let Some((&b, rest)) = data.split_first() else {
        return Outcome::NotText;
    };
    let Some(text) = text(rest) else {
        return Outcome::NotText;
    };
    let offset = i32::from(b % 27) - 13;
    let unit = match b / 27 % 3 {
        0 => None,
        1 => Some(TemperatureUnit::Celsius),
        _ => Some(TemperatureUnit::Fahrenheit),
    };
    match lcd::parse_lcd(Path::new(NAME), text, offset, unit) {
        Ok(r) => {
            check_readings(&r, text);
            Outcome::Parsed(r.readings.len())
        }
        Err(e) => refused(&e),
    }
}

/// NSRDB CSV (two metadata lines, a header, records).
pub fn nsrdb_bytes(data: &[u8]) -> Outcome {
    let Some(text) = text(data) else {
        return Outcome::NotText;
    };
    match nsrdb::parse_nsrdb(Path::new(NAME), text) {
        Ok(f) => {
            let lines = text.lines().count();
            for r in &f.records {
                assert!(r.ghi_w_m2.is_finite() && r.ghi_w_m2 >= 0.0, "GHI {}", r.ghi_w_m2);
                assert!(r.line >= 1 && r.line <= lines, "line {} of {lines}", r.line);
                if let Some(z) = r.solar_zenith_deg {
                    assert!(z.is_finite(), "zenith {z}");
                }
            }
            for w in f.records.windows(2) {
                assert!(
                    w[0].line < w[1].line,
                    "records of lines {} and {}",
                    w[0].line,
                    w[1].line
                );
            }
            // An hour's mean (weights 1/4, 1/2, 1/4) lies within its three
            // values, the first record of each time counting.
            let first = |t: i64| f.records.iter().find(|r| r.time_utc == t).map(|r| r.ghi_w_m2);
            for (t, g) in nsrdb::hourly_ghi(&f.records) {
                assert_eq!(t.rem_euclid(3600), 0, "hour {t} not on the hour");
                let v: Vec<f64> = [0, 1800, 3600].iter().filter_map(|d| first(t + d)).collect();
                assert_eq!(v.len(), 3, "hour {t}: a mean without its three values");
                let (lo, hi) = (
                    v.iter().copied().fold(f64::INFINITY, f64::min),
                    v.iter().copied().fold(0.0, f64::max),
                );
                assert!(
                    g.is_finite() && g >= lo - 1e-9 && g <= hi + 1e-9,
                    "hourly GHI {g} outside {v:?}"
                );
            }
            Outcome::Parsed(f.records.len())
        }
        Err(e) => refused(&e),
    }
}

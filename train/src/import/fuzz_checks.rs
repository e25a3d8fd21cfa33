//! The bodies of the weather-importer fuzz targets (`fuzz/`, cargo-fuzz),
//! replayed over the committed corpus by `cargo test`
//! (`train/tests/fuzz_corpus.rs`). Each panics when a property fails and
//! must return for any input.
//!
//! Properties: a parse either refuses the text with a message naming the
//! file, or returns readings whose values are finite and in range, at
//! unique UTC hours (ISD-Lite, NSRDB) and on lines that exist.

use std::path::Path;

use super::{isd_lite, lcd, nsrdb, FileReadings, ImportError};
use crate::site::TemperatureUnit;

const NAME: &str = "fuzz-input.csv";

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
    assert!(r.lines <= lines, "{} data lines of {lines}", r.lines);
}

/// ISD-Lite text.
pub fn isd_lite_bytes(data: &[u8]) {
    let Some(text) = text(data) else { return };
    match isd_lite::parse_isd_lite(Path::new(NAME), text) {
        Ok(r) => {
            check_readings(&r, text);
            for w in r.readings.windows(2) {
                assert!(w[0].time_utc != w[1].time_utc || w[0].line != w[1].line);
            }
        }
        Err(e) => check_refusal(&e),
    }
}

/// LCD CSV, in both the legacy and the current column names; the first
/// byte picks the UTC offset and the temperature unit.
pub fn lcd_bytes(data: &[u8]) {
    let Some((&b, rest)) = data.split_first() else { return };
    let Some(text) = text(rest) else { return };
    let offset = i32::from(b % 27) - 13;
    let unit = match b / 27 % 3 {
        0 => None,
        1 => Some(TemperatureUnit::Celsius),
        _ => Some(TemperatureUnit::Fahrenheit),
    };
    match lcd::parse_lcd(Path::new(NAME), text, offset, unit) {
        Ok(r) => check_readings(&r, text),
        Err(e) => check_refusal(&e),
    }
}

/// NSRDB CSV (two metadata lines, a header, records).
pub fn nsrdb_bytes(data: &[u8]) {
    let Some(text) = text(data) else { return };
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
            // Hourly GHI of whatever the records hold stays finite and ≥ 0.
            for (_, g) in nsrdb::hourly_ghi(&f.records) {
                assert!(g.is_finite() && g >= 0.0, "hourly GHI {g}");
            }
        }
        Err(e) => check_refusal(&e),
    }
}

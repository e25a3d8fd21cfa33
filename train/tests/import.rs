//! Importers on real data: excerpts in `tests/fixtures/` (see their
//! PROVENANCE.md), the committed Chicago files (`data/noaa/`) and the
//! committed New York files (`data/nyc/`, gzip-compressed).

use std::path::{Path, PathBuf};

use ddrmpc_online::solar::{elevation_deg, ghi_from_cloud_w_m2};
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};
use ddrmpc_train::formats::{ObservationRow, Observations};
use ddrmpc_train::import::lcd::parse_lcd;
use ddrmpc_train::import::{
    assemble, import_site, isd_lite, lcd, nsrdb, FileReadings, HourlyIrradiance, ImportError, ImportOptions,
    ImportReport, Variable,
};
use ddrmpc_train::site::{Season, Site, TemperatureUnit};

fn project() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures").join(name)
}

fn nyc(name: &str) -> PathBuf {
    let p = project().join("data/nyc").join(name);
    assert!(
        p.is_file(),
        "New York data missing: {} (see ARCHITECTURE §3.1)",
        p.display()
    );
    p
}

fn t(s: &str) -> i64 {
    parse_utc(s).unwrap()
}

/// Season of local dates [first 00:00, last+1 00:00) given as UTC instants.
fn season(start_utc: &str, end_utc: &str) -> Season {
    Season {
        start_utc: t(start_utc),
        end_utc: t(end_utc),
    }
}

fn row_at(rows: &[ObservationRow], time: &str) -> ObservationRow {
    let tt = t(time);
    *rows
        .iter()
        .find(|r| r.time_utc == tt)
        .unwrap_or_else(|| panic!("no row at {time}"))
}

fn read_jfk(name: &str) -> FileReadings {
    lcd::read_lcd(&fixture(name), -5, None).unwrap()
}

fn one_file(name: &str, r: FileReadings) -> Vec<(PathBuf, FileReadings)> {
    vec![(fixture(name), r)]
}

/// A site file in a temporary directory pointing at fixtures by absolute path.
fn temp_site(dir: &Path, weather: &str, extra: &str) -> PathBuf {
    let text = format!(
        "name = \"fixture\"\nlatitude_deg = 40.8508\nlongitude_deg = -96.7475\nutc_offset_h = -6\n\
         train = {{ start = \"2023-02-23\", end = \"2023-02-24\" }}\n\
         eval = {{ start = \"2023-02-25\", end = \"2023-02-25\" }}\n\
         [weather]\nformat = \"lcd\"\nfiles = [{weather:?}]\n{extra}"
    );
    let p = dir.join("site.toml");
    std::fs::write(&p, text).unwrap();
    p
}

/// Daytime half-hours of an NSRDB file: max and RMS of (zenith from the
/// solar position at the timestamp + `shift_s`) − (the file's zenith), and
/// their number.
fn zenith_error(f: &nsrdb::NsrdbFile, latitude_deg: f64, longitude_deg: f64, shift_s: i64) -> (f64, f64, usize) {
    let (mut max, mut sum2, mut n) = (0.0f64, 0.0, 0usize);
    for r in &f.records {
        let z = r.solar_zenith_deg.unwrap();
        if z >= 90.0 {
            continue;
        }
        let d = 90.0 - elevation_deg(r.time_utc + shift_s, latitude_deg, longitude_deg) - z;
        max = max.max(d.abs());
        sum2 += d * d;
        n += 1;
    }
    (max, (sum2 / n as f64).sqrt(), n)
}

#[test]
fn solar_elevation_matches_nsrdb_zenith_over_2017() {
    let f = nsrdb::read_nsrdb(&nyc("nsrdb-1245973-2017.csv.gz")).unwrap();
    let stats = |shift_s: i64| zenith_error(&f, 40.73, -73.98, shift_s);
    let (max, rms, n) = stats(0);
    let (max_mid, rms_mid, _) = stats(15 * 60);
    println!("NSRDB 2017 daytime half-hours: {n}; at the timestamp: max |Δzenith| {max:.4}°, RMS {rms:.4}°");
    println!("  at timestamp + 15 min (if it were the interval centre): max {max_mid:.3}°, RMS {rms_mid:.3}°");
    // A year of half-hours: 17520, about half in daylight.
    assert!(n > 8000 && n < 9500, "{n}");
    assert!(max < 0.5, "max {max}");
    // The zenith is the instantaneous value at the timestamp, not at the
    // centre of a 30-min interval (that would be ~2° off near the horizon).
    assert!(max_mid > 1.0 && rms_mid > 10.0 * rms, "{max_mid} {rms_mid}");
}

#[test]
fn nsrdb_columns_are_read_by_name_in_either_order() {
    // New York's files have `Cloud Type` before `Solar Zenith Angle`,
    // Chicago's the other way round; both read the zenith column, checked
    // against the solar position at each file's own grid cell.
    for (path, latitude_deg, longitude_deg, time_zone_h) in [
        (project().join("data/nyc/nsrdb-1245973-2016.csv.gz"), 40.73, -73.98, -5),
        (
            project().join("data/chicago/nsrdb-903523-2016.csv.gz"),
            41.89,
            -87.62,
            -6,
        ),
        (
            project().join("data/chicago/nsrdb-903523-2017.csv.gz"),
            41.89,
            -87.62,
            -6,
        ),
    ] {
        let f = nsrdb::read_nsrdb(&path).unwrap();
        let name = path.display();
        // 365 days of half hours: the 2016 files have no 29 February.
        assert_eq!(f.records.len(), 365 * 48, "{name}");
        assert_eq!(f.time_zone_h, time_zone_h, "{name}");
        assert_eq!(
            (f.latitude_deg, f.longitude_deg),
            (Some(latitude_deg), Some(longitude_deg)),
            "{name}"
        );
        let (max, _, n) = zenith_error(&f, latitude_deg, longitude_deg, 0);
        assert!(
            n > 8000 && n < 9500 && max < 0.5,
            "{name}: {n} daytime half-hours, max {max}°"
        );
        assert!(f.records.iter().all(|r| r.ghi_w_m2 >= 0.0), "{name}");
    }
}

#[test]
fn jfk_site_import_reproduces_the_raw_reports() {
    let site = Site::load(&project().join("data/sites/nyc-jfk.toml")).unwrap();
    assert_eq!(site.eval.hours(), 3624);
    let (rows, report, _) = import_site(&site, ImportOptions::default()).unwrap();
    println!("{report}");
    assert_eq!(report.hours, 4344 + 3624);
    assert_eq!(rows.len(), report.hours);

    // (raw line of jfk-lcd-2017-2018-jan-jun.csv, LST report time, UTC hour it
    // stands for = LST + 1 h + 5 h, HOURLYDRYBULBTEMPC, okta from HOURLYSKYCONDITIONS)
    let picked: [(usize, &str, &str, f64, f64); 20] = [
        (2, "2017-01-01 00:51", "2017-01-01T06:00:00Z", 6.7, 8.0), // OVC:08 60
        (8, "2017-01-01 04:51", "2017-01-01T10:00:00Z", 4.4, 7.0), // BKN:07 60
        (26, "2017-01-01 18:51", "2017-01-02T00:00:00Z", 6.1, 0.0), // CLR:00
        (62, "2017-01-02 17:51", "2017-01-02T23:00:00Z", 5.6, 8.0), // BKN:07 9 BKN:07 21 OVC:08 35
        (123, "2017-01-04 06:51", "2017-01-04T12:00:00Z", 6.1, 8.0), // BKN:07 10 OVC:08 26
        (179, "2017-01-05 20:51", "2017-01-06T02:00:00Z", 1.1, 8.0), // FEW:02 70 BKN:07 95 OVC:08 120
        (238, "2017-01-07 09:51", "2017-01-07T15:00:00Z", -5.6, 8.0), // VV:09 18
        (301, "2017-01-08 22:51", "2017-01-09T04:00:00Z", -7.2, 2.0), // FEW:02 45
        (352, "2017-01-10 11:51", "2017-01-10T17:00:00Z", 0.6, 7.0), // FEW:02 110 SCT:04 170 BKN:07 250
        (411, "2017-01-12 00:51", "2017-01-12T06:00:00Z", 7.8, 8.0), // SCT:04 5 BKN:07 50 OVC:08 85
        (463, "2017-01-13 13:51", "2017-01-13T19:00:00Z", 8.9, 7.0), // FEW:02 70 BKN:07 250
        (531, "2017-01-15 02:51", "2017-01-15T08:00:00Z", 1.1, 8.0), // SCT:04 16 BKN:07 60 OVC:08 80
        (581, "2017-01-16 15:51", "2017-01-16T21:00:00Z", 5.0, 7.0), // FEW:02 80 BKN:07 250
        (640, "2017-01-18 05:51", "2017-01-18T11:00:00Z", 5.6, 8.0), // OVC:08 6
        (701, "2017-01-19 18:51", "2017-01-20T00:00:00Z", 7.8, 7.0), // BKN:07 31
        (760, "2017-01-21 07:51", "2017-01-21T13:00:00Z", 6.1, 8.0), // BKN:07 9 OVC:08 80
        (840, "2017-01-22 20:51", "2017-01-23T02:00:00Z", 9.4, 8.0), // SCT:04 20 OVC:08 29
        (959, "2017-01-25 22:51", "2017-01-26T04:00:00Z", 7.2, 7.0), // FEW:02 85 BKN:07 120
        (1061, "2017-01-29 00:51", "2017-01-29T06:00:00Z", 1.1, 7.0), // SCT:04 75 BKN:07 100 BKN:07 200
        (1144, "2017-01-31 10:51", "2017-01-31T16:00:00Z", -2.8, 8.0), // X:10 0 SCT:04 12 OVC:08 19
    ];
    for (line, lst, utc, temp_c, okta) in picked {
        let r = row_at(&rows, utc);
        assert_eq!(
            (r.temp_c, r.cloud_okta, r.temp_filled, r.cloud_filled),
            (temp_c, okta, false, false),
            "line {line} ({lst} LST)"
        );
        assert!(r.ghi_from_irradiance && !r.ghi_filled, "line {line}");
    }
    // Jan 1 00:00 LST has no report (the file starts at 00:51): it takes the 01:00 value, filled.
    let first = row_at(&rows, "2017-01-01T05:00:00Z");
    assert_eq!((first.temp_c, first.cloud_okta), (6.7, 8.0));
    assert!(first.temp_filled && first.cloud_filled);
    // NSRDB lines 26–28 of nsrdb-1245973-2017.csv: GHI 431, 453, 461 at 11:00, 11:30, 12:00 LST.
    let noon = row_at(&rows, "2017-01-01T16:00:00Z");
    assert_eq!(noon.ghi_w_m2, (431.0 + 2.0 * 453.0 + 461.0) / 4.0);

    // The 87-hour sky gap: last cover 2018-02-22 23:51 LST (OVC:08, hour 02-23 00:00),
    // next 2018-02-26 15:51 LST (… BKN:07 140 = 7 oktas, hour 16:00).
    let gap = report
        .long_gaps
        .iter()
        .find(|g| g.variable == Variable::Cloud && g.hours == 87)
        .expect("87-hour sky gap");
    assert_eq!(
        (format_utc(gap.start_utc), format_utc(gap.end_utc)),
        ("2018-02-23T06:00:00Z".to_string(), "2018-02-26T21:00:00Z".to_string())
    );
    let mid = row_at(&rows, "2018-02-25T01:00:00Z"); // 44 h into the 88-h span
    assert!((mid.cloud_okta - (8.0 - 44.0 / 88.0)).abs() < 1e-12 && mid.cloud_filled);
    // 2018-03-02 22:51 and 22:55 both stand for 23:00 LST: the first is kept.
    assert!(report.duplicates_dropped >= 1);
    assert_eq!(row_at(&rows, "2018-03-03T04:00:00Z").temp_c, 3.0);
    assert!(report.repaired_flagged_values >= 1);
    let strict = import_site(&site, ImportOptions { strict: true })
        .unwrap_err()
        .to_string();
    assert!(strict.contains("cloud 87 h from 2018-02-23T06:00:00Z"), "{strict}");
}

#[test]
fn validation_sites_import_their_earlier_seasons() {
    // (site file, train hours, eval hours, LCD files): train Jan–Jun 2015
    // (181 days) / evaluate Jan–May 2016 (152, a leap year); train Jan–Jun
    // 2016 (182) / evaluate Jan–May 2017 (151).
    for (name, train_h, eval_h, lcd_files) in [
        ("nyc-jfk-2016.toml", 181 * 24, 152 * 24, 1),
        ("nyc-jfk-2017.toml", 182 * 24, 151 * 24, 2),
    ] {
        let site = Site::load(&project().join("data/sites").join(name)).unwrap();
        assert_eq!((site.train.hours(), site.eval.hours()), (train_h, eval_h), "{name}");
        let (rows, report, _) = import_site(&site, ImportOptions { strict: true }).unwrap();
        assert_eq!(rows.len(), train_h + eval_h, "{name}");
        assert_eq!(report.files.len(), lcd_files, "{name}");
        // jfk-lcd-2015-2016-jan-jun.csv: 13,068 lines, the header and 13,067 reports.
        assert_eq!(report.files[0].lines, 13_067, "{name}");
        // FM-15 reports cover nearly every hour, so few are filled.
        let fh = report.filled_hours;
        assert!(fh.temp < 24 && fh.cloud < 48, "{name}: {fh:?}");
        // Solar from NSRDB except where its 2016 file has no 29 February: that
        // local day and the hour before it (UTC−5: from 2016-02-29T04:00Z).
        let from_cloud: Vec<i64> = rows
            .iter()
            .filter(|r| !r.ghi_from_irradiance)
            .map(|r| r.time_utc)
            .collect();
        let expected: Vec<i64> = (0..25).map(|k| t("2016-02-29T04:00:00Z") + k * HOUR_S).collect();
        assert_eq!(from_cloud, expected, "{name}");
    }
}

#[test]
fn chicago_site_import_and_cli() {
    let site_path = project().join("data/sites/chicago-ohare.toml");
    let site = Site::load(&site_path).unwrap();
    let (rows, report, _) = import_site(&site, ImportOptions::default()).unwrap();
    println!("{report}");
    // Jan–Jun 2016 (leap year, 182 days) + Jan–May 2017 (151 days).
    assert_eq!(report.hours, (182 + 151) * 24);
    // Solar from the NSRDB cell (data/chicago/) except where its 2016 file
    // has no 29 February: the 24 hours of that local day and the hour before
    // it, whose mean needs 00:00 of the 29th (Kasten–Czeplak on the cloud).
    let from_cloud: Vec<i64> = rows
        .iter()
        .filter(|r| !r.ghi_from_irradiance)
        .map(|r| r.time_utc)
        .collect();
    let expected: Vec<i64> = (0..25).map(|k| t("2016-02-29T05:00:00Z") + k * HOUR_S).collect();
    assert_eq!(from_cloud, expected);
    assert_eq!(report.ghi_from_cloud_hours, 25);
    for &h in &from_cloud {
        let r = row_at(&rows, &format_utc(h));
        assert!(r.ghi_filled);
        assert_eq!(r.ghi_w_m2, ghi_from_cloud_w_m2(h, r.cloud_okta, 41.89, -87.62));
    }
    // 725300-2016.gz line 7: `2016 01 01 06   -44   -89 10242   250    77     6 …`, the first season hour.
    let r = row_at(&rows, "2016-01-01T06:00:00Z");
    assert_eq!((r.temp_c, r.cloud_okta, r.cloud_filled), (-4.4, 6.0, false));
    // Local midnight: NSRDB's irradiance is 0.
    assert!(r.ghi_from_irradiance && r.ghi_w_m2 == 0.0, "{r:?}");
    // Sky cover is absent at about half of ISD-Lite hours.
    assert!(report.filled_hours.cloud > 1000, "{:?}", report.filled_hours);
    assert!(report
        .long_gaps
        .iter()
        .any(|g| g.variable == Variable::Cloud && format_utc(g.start_utc) == "2016-03-22T19:00:00Z" && g.hours == 23));

    let out = tempfile::tempdir().unwrap();
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_ddrmpc-train"))
        .args(["import", "--site"])
        .arg(&site_path)
        .arg("--out")
        .arg(out.path())
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    assert!(String::from_utf8_lossy(&status.stdout).contains("long gaps"));
    assert_eq!(
        Observations::read(&out.path().join("observations.csv")).unwrap().rows,
        rows
    );
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("import-report.json")).unwrap()).unwrap();
    assert_eq!(json["hours"], report.hours);
    let strict = std::process::Command::new(env!("CARGO_BIN_EXE_ddrmpc-train"))
        .args(["import", "--strict", "--site"])
        .arg(&site_path)
        .arg("--out")
        .arg(out.path().join("strict"))
        .output()
        .unwrap();
    assert!(!strict.status.success());
    assert!(String::from_utf8_lossy(&strict.stderr).contains("2016-03-22T19:00:00Z"));
}

#[test]
fn isd_lite_long_sky_gap_missing_values_and_gzip() {
    let name = "isd-lite-725300-2016-03-21-to-24.txt";
    let text = std::fs::read_to_string(fixture(name)).unwrap();
    // Edit in memory: fixture line 5 (2016 03 21 04, temperature 11) set to missing.
    let edited = text.replacen("2016 03 21 04    11", "2016 03 21 04 -9999", 1);
    assert_ne!(edited, text);
    let r = isd_lite::parse_isd_lite(&fixture(name), &edited).unwrap();
    let s = season("2016-03-21T00:00:00Z", "2016-03-25T00:00:00Z");
    let (rows, rep) = assemble(one_file(name, r), &[s], 41.96, -87.932, None).unwrap();
    // Lines 4 and 6: 03 h 28, 05 h 11 (0.1 °C) → 04 h = 1.95 °C, filled, not a long gap.
    let four = row_at(&rows, "2016-03-21T04:00:00Z");
    assert!((four.temp_c - 1.95).abs() < 1e-12 && four.temp_filled);
    // Sky: 8 at lines 43 (22 18 h) and 67 (23 18 h), none between → a 23-h long gap.
    let gaps: Vec<_> = rep.long_gaps.iter().filter(|g| g.hours > 12).collect();
    assert_eq!(gaps.len(), 1, "{:?}", rep.long_gaps);
    assert_eq!(
        (gaps[0].variable, format_utc(gaps[0].start_utc), gaps[0].hours),
        (Variable::Cloud, "2016-03-22T19:00:00Z".to_string(), 23)
    );
    assert!(rep.long_gaps.iter().all(|g| g.variable == Variable::Cloud));
    assert_eq!(rep.filled_hours.temp, 1);

    let gz = isd_lite::read_isd_lite(&fixture("isd-lite-725300-2016-02-27-to-03-02.gz")).unwrap();
    assert_eq!(gz.readings.len(), 120);
    // First line: `2016 02 27 00     0   -56 10217   250    51     8     0 -9999`.
    assert_eq!(
        (
            gz.readings[0].time_utc,
            gz.readings[0].temp_c,
            gz.readings[0].cloud_okta
        ),
        (t("2016-02-27T00:00:00Z"), Some(0.0), Some(8.0))
    );
    let bad = text.replacen("2016 03 21 04    11", "2016 03 21 04   1x1", 1);
    let e = isd_lite::parse_isd_lite(&fixture(name), &bad).unwrap_err().to_string();
    assert!(
        e.contains(name) && e.contains("line 5") && e.contains("air_temperature"),
        "{e}"
    );
}

#[test]
fn jfk_malformed_lines_are_refused_with_file_line_and_field() {
    let name = "jfk-lcd-2017-01-01.csv";
    let path = fixture(name);
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let with_line = |k: usize, new: String| {
        let mut l: Vec<String> = lines.iter().map(|s| s.to_string()).collect();
        l[k - 1] = new;
        l.join("\n")
    };
    let err = |edited: String| parse_lcd(&path, &edited, -5, None).unwrap_err().to_string();
    // Line 9 (05:51 FM-15): HOURLYDRYBULBTEMPC 5.0 → 5.x.
    let e = err(with_line(9, lines[8].replacen(",41,5.0,", ",41,5.x,", 1)));
    assert!(
        e.contains(name) && e.contains("line 9") && e.contains("HOURLYDRYBULBTEMPC"),
        "{e}"
    );
    // Line 12: the last field dropped.
    let short = lines[11].rsplit_once(',').unwrap().0.to_string();
    let e = err(with_line(12, short));
    assert!(e.contains("line 12") && e.contains("89 fields"), "{e}");
    // Line 5: DATE 2017-01-01 02:51 → 2017-01-32 02:51.
    let e = err(with_line(
        5,
        lines[4].replacen("2017-01-01 02:51", "2017-01-32 02:51", 1),
    ));
    assert!(e.contains("line 5") && e.contains("DATE"), "{e}");
    // Line 10: sky FEW:02 60 → FEW:0x 60.
    let e = err(with_line(10, lines[9].replacen("FEW:02 60", "FEW:0x 60", 1)));
    assert!(e.contains("line 10") && e.contains("HOURLYSKYCONDITIONS"), "{e}");
    // The unedited excerpt reads: 24 FM-15 reports, 00:51 … 23:51.
    assert_eq!(read_jfk(name).readings.len(), 24);
}

#[test]
fn jfk_flagged_and_missing_values() {
    let r = read_jfk("jfk-lcd-2018-05-04-and-06-28.csv");
    let at = |s: &str| *r.readings.iter().find(|x| x.time_utc == t(s)).unwrap();
    // Line 32: 2018-05-04 22:51 LST, temperature `25.6s` → 25.6 (suspect flag stripped).
    assert_eq!(at("2018-05-05T04:00:00Z").temp_c, Some(25.6));
    // Line 52: 2018-06-28 06:51 LST, temperature `*` (missing), sky `FEW:02s 7s BKN:07s 37s` → 7.
    let l52 = at("2018-06-28T12:00:00Z");
    assert_eq!((l52.temp_c, l52.cloud_okta), (None, Some(7.0)));
    // Lines 70, 76: flagged sky `FEW:02s 30s SCT:04s 44s` / `… 50s` → 4.
    assert_eq!(at("2018-06-28T20:00:00Z").cloud_okta, Some(4.0));
    assert_eq!(at("2018-06-28T22:00:00Z").cloud_okta, Some(4.0));
    assert_eq!(r.repaired, 4);
    // The missing temperature is filled between 06:00 LST (line 47: 05:51, 21.1 °C)
    // and 08:00 LST (line 56: 07:51, 21.1 °C).
    let s = season("2018-06-28T05:00:00Z", "2018-06-29T05:00:00Z");
    let (rows, rep) = assemble(one_file("x", r.clone()), &[s], 40.6386, -73.7622, None).unwrap();
    let filled = row_at(&rows, "2018-06-28T12:00:00Z");
    assert!(filled.temp_filled && (filled.temp_c - 21.1).abs() < 1e-12);
    assert_eq!(rep.repaired_flagged_values, 4);
}

#[test]
fn jfk_duplicate_hour_keeps_the_first_routine_report() {
    let r = read_jfk("jfk-lcd-2018-03-02.csv");
    // Lines 45 (22:51, 3.0 °C, BKN:07 60 OVC:08 75) and 46 (22:55, 3.3 °C, no sky)
    // both stand for 23:00 LST = 2018-03-03T04:00Z.
    let s = season("2018-03-02T05:00:00Z", "2018-03-03T05:00:00Z");
    let (rows, rep) = assemble(one_file("x", r), &[s], 40.6386, -73.7622, None).unwrap();
    assert_eq!(rep.duplicates_dropped, 1);
    assert!(!rep.input_sorted);
    let last = row_at(&rows, "2018-03-03T04:00:00Z");
    assert_eq!((last.temp_c, last.cloud_okta, last.temp_filled), (3.0, 8.0, false));
}

#[test]
fn unsorted_input_is_sorted_and_the_first_duplicate_kept() {
    let s = season("2017-01-01T05:00:00Z", "2017-01-02T05:00:00Z");
    let (orig, _) = assemble(
        one_file("a", read_jfk("jfk-lcd-2017-01-01.csv")),
        &[s],
        40.6386,
        -73.7622,
        None,
    )
    .unwrap();
    let (edited, rep) = assemble(
        one_file("b", read_jfk("jfk-lcd-2017-01-01-edited-unsorted.csv")),
        &[s],
        40.6386,
        -73.7622,
        None,
    )
    .unwrap();
    assert!(rep.input_sorted);
    assert_eq!(rep.duplicates_dropped, 1);
    assert_eq!(edited, orig);
    // The appended copy of the 05:51 report says 9.9 °C; the original 5.0 °C stays.
    assert_eq!(row_at(&edited, "2017-01-01T11:00:00Z").temp_c, 5.0);
}

#[test]
fn jfk_february_2018_sky_gap_is_filled_listed_and_refused_when_strict() {
    let dir = tempfile::tempdir().unwrap();
    let file = fixture("jfk-lcd-2018-02-22-to-27.csv");
    let text = format!(
        "name = \"jfk-feb\"\nlatitude_deg = 40.6386\nlongitude_deg = -73.7622\nutc_offset_h = -5\n\
         train = {{ start = \"2018-02-23\", end = \"2018-02-24\" }}\n\
         eval = {{ start = \"2018-02-25\", end = \"2018-02-26\" }}\n\
         [weather]\nformat = \"lcd\"\nfiles = [{:?}]\n",
        file.to_str().unwrap()
    );
    let site_path = dir.path().join("jfk.toml");
    std::fs::write(&site_path, text).unwrap();
    let site = Site::load(&site_path).unwrap();
    // Train and eval touch: one imported span of 4 days.
    assert_eq!(site.import_seasons().len(), 1);
    let (rows, rep, _) = import_site(&site, ImportOptions::default()).unwrap();
    assert_eq!(rows.len(), 96);
    let cloud: Vec<_> = rep.long_gaps.iter().filter(|g| g.variable == Variable::Cloud).collect();
    // Inside the 4 days (from 2018-02-23T05:00Z) the gap's hours are 06:00Z on
    // the 23rd to 20:00Z on the 26th: 87 h.
    assert_eq!(cloud.len(), 1);
    assert_eq!(
        (format_utc(cloud[0].start_utc), cloud[0].hours),
        ("2018-02-23T06:00:00Z".into(), 87)
    );
    // Linear between 8 oktas at 2018-02-23T05:00Z and 7 at 2018-02-26T21:00Z (88 h): 44 h in = 7.5.
    let mid = row_at(&rows, "2018-02-25T01:00:00Z");
    assert!(mid.cloud_filled && (mid.cloud_okta - 7.5).abs() < 1e-12);
    match import_site(&site, ImportOptions { strict: true }) {
        Err(ImportError::LongGaps { gaps }) => assert_eq!(gaps.len(), rep.long_gaps.len()),
        other => panic!("strict import must refuse the long gap: {other:?}"),
    }
}

#[test]
fn current_lcd_names_units_routine_minutes_flags_and_a_gap() {
    let name = "lcd-current-usw00014939-2023-02-23-to-25.csv";
    let celsius = lcd::read_lcd(&fixture(name), -6, Some(TemperatureUnit::Celsius)).unwrap();
    // 72 FM-15 reports: 71 at :54 and one at :51 (line 64, 2023-02-24 05:51), each the next full hour,
    // one per hour with none missing: 2023-02-23 01:00 … 2023-02-25 24:00 LST.
    assert_eq!(celsius.readings.len(), 72);
    for (k, r) in celsius.readings.iter().enumerate() {
        assert_eq!(
            r.time_utc,
            t("2023-02-23T07:00:00Z") + k as i64 * HOUR_S,
            "line {}",
            r.line
        );
    }
    // Line 7: 2023-02-23T00:54:00, HourlyDryBulbTemperature -8.9, sky `SCT:04 3.66 OVC:08 5.79`.
    let r7 = celsius.readings[0];
    assert_eq!((r7.line, r7.temp_c, r7.cloud_okta), (7, Some(-8.9), Some(8.0)));
    let fahrenheit = lcd::read_lcd(&fixture(name), -6, Some(TemperatureUnit::Fahrenheit)).unwrap();
    assert!((fahrenheit.readings[0].temp_c.unwrap() - (-8.9 - 32.0) * 5.0 / 9.0).abs() < 1e-12);
    let e = lcd::read_lcd(&fixture(name), -6, None).unwrap_err().to_string();
    assert!(e.contains("temperature_unit"), "{e}");

    let edited = "lcd-current-usw00014939-2023-02-23-to-25-edited.csv";
    let dir = tempfile::tempdir().unwrap();
    let site = Site::load(&temp_site(
        dir.path(),
        fixture(edited).to_str().unwrap(),
        "temperature_unit = \"celsius\"\n",
    ))
    .unwrap();
    let (rows, rep, _): (Vec<ObservationRow>, ImportReport, _) = import_site(&site, ImportOptions::default()).unwrap();
    assert_eq!(rows.len(), 72);
    // `-8.9s` and `FEW:02s 4.88` repaired; `*` is a missing temperature.
    assert_eq!(rep.repaired_flagged_values, 2);
    assert!(row_at(&rows, "2023-02-23T08:00:00Z").temp_filled);
    // Edited: the reports for 04:00–08:00 LST on 2023-02-24 deleted. Between line 52
    // (02:54, −15.6 °C, hour 03:00) and line 54 (08:54, −15 °C, hour 09:00): 06:00 LST = −15.3 °C.
    let six = row_at(&rows, "2023-02-24T12:00:00Z");
    assert!((six.temp_c - -15.3).abs() < 1e-12 && six.temp_filled && six.cloud_filled);
    let temp_gaps: Vec<_> = rep
        .long_gaps
        .iter()
        .filter(|g| g.variable == Variable::Temperature)
        .collect();
    assert_eq!(temp_gaps.len(), 1);
    assert_eq!(
        (format_utc(temp_gaps[0].start_utc), temp_gaps[0].hours),
        ("2023-02-24T10:00:00Z".into(), 5)
    );
    // Five hours of cloud is within the 6-h limit.
    assert!(rep.long_gaps.iter().all(|g| g.variable == Variable::Temperature));
    let e = import_site(&site, ImportOptions { strict: true })
        .unwrap_err()
        .to_string();
    assert!(e.contains("temperature 5 h from 2023-02-24T10:00:00Z"), "{e}");
}

#[test]
fn nsrdb_missing_february_29_is_filled_from_cloud() {
    // Real NSRDB lines relabelled 2017 → 2016: like NSRDB leap-year files, no Feb 29.
    let f = nsrdb::read_nsrdb(&fixture("nsrdb-1245973-2017-02-27-to-03-02-edited-as-2016.csv")).unwrap();
    let irr = HourlyIrradiance {
        ghi_w_m2: nsrdb::hourly_ghi(&f.records),
        latitude_deg: 40.73,
        longitude_deg: -73.98,
    };
    let isd = isd_lite::read_isd_lite(&fixture("isd-lite-725300-2016-02-27-to-03-02.gz")).unwrap();
    let s = season("2016-02-28T00:00:00Z", "2016-03-02T00:00:00Z");
    let (rows, rep) = assemble(one_file("isd", isd), &[s], 41.96, -87.932, Some(&irr)).unwrap();
    // Missing: every hour that needs a Feb 29 LST value, i.e. Feb 28 23:00 LST
    // (its end point) to Feb 29 23:00 LST = 2016-02-29T04:00Z … 2016-03-01T04:00Z.
    let (lo, hi) = (t("2016-02-29T04:00:00Z"), t("2016-03-01T04:00:00Z"));
    assert_eq!(rep.ghi_from_cloud_hours, 25);
    assert_eq!(rep.filled_hours.ghi, 25);
    for r in &rows {
        let missing = (lo..=hi).contains(&r.time_utc);
        assert_eq!(r.ghi_filled, missing, "{}", format_utc(r.time_utc));
        assert_eq!(r.ghi_from_irradiance, !missing);
        if missing {
            assert_eq!(r.ghi_w_m2, ghi_from_cloud_w_m2(r.time_utc, r.cloud_okta, 40.73, -73.98));
        }
    }
    // Some of the filled hours are daylight, so the fill is not trivially zero.
    assert!(rows.iter().any(|r| r.ghi_filled && r.ghi_w_m2 > 50.0));
}

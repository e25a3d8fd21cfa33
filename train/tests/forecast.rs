//! The baseline forecaster and the error samples on the real data of both
//! sites (ARCHITECTURE §3.3–§3.4): determinism, no look-ahead, the error sign,
//! night hours, and the as-of join on a sparser, NWP-like archive.

use std::path::{Path, PathBuf};

use ddrmpc_online::solar::{elevation_deg, ghi_from_cloud_w_m2};
use ddrmpc_online::time::HOUR_S;
use ddrmpc_train::forecast::{forecast_csv, forecast_observations, write_forecast_csv, ForecastRow};
use ddrmpc_train::formats::{ForecastArchive, ObservationRow, Observations};
use ddrmpc_train::import::{import_site, ImportOptions};
use ddrmpc_train::samples::{error_samples, ErrorSamples, SamplesError};
use ddrmpc_train::site::Site;

/// The error samples of the two files as the pipeline reads them.
fn samples_from(
    observations: &Path,
    forecasts: &Path,
    site: &Site,
    season: &ddrmpc_train::site::Season,
    h: usize,
) -> Result<ErrorSamples, SamplesError> {
    let o = Observations::read(observations)?;
    let f = ForecastArchive::read(forecasts)?;
    error_samples(&o.rows, &f, site, season, h)
}

fn site_file(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../data/sites").join(name)
}

struct Prepared {
    site: Site,
    rows: Vec<ObservationRow>,
    forecasts: Vec<ForecastRow>,
    observations_path: PathBuf,
    forecasts_path: PathBuf,
    _dir: tempfile::TempDir,
}

fn prepare(name: &str) -> Prepared {
    let site = Site::load(&site_file(name)).unwrap();
    let (rows, _, _) = import_site(&site, ImportOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let observations_path = dir.path().join("observations.csv");
    Observations::write(&observations_path, rows.clone()).unwrap();
    let forecasts = forecast_observations(&rows, 5).unwrap();
    let forecasts_path = dir.path().join("forecasts.csv");
    write_forecast_csv(&forecasts_path, &forecasts).unwrap();
    Prepared {
        site,
        rows,
        forecasts,
        observations_path,
        forecasts_path,
        _dir: dir,
    }
}

/// The archive value as written (4 decimals), as the samples read it back.
fn written(x: f64) -> f64 {
    format!("{x:.4}").parse().unwrap()
}

fn bits(s: &ErrorSamples) -> Vec<u64> {
    s.ambient
        .iter()
        .chain(&s.solar)
        .chain(&s.forecast_ambient_c)
        .chain(&s.forecast_solar_w_m2)
        .flatten()
        .map(|x| x.to_bits())
        .collect()
}

#[test]
fn forecaster_and_samples_are_deterministic() {
    let a = prepare("chicago-ohare.toml");
    let again = forecast_observations(&a.rows, 5).unwrap();
    assert_eq!(forecast_csv(&a.forecasts), forecast_csv(&again));
    let second = a.forecasts_path.with_file_name("again.csv");
    write_forecast_csv(&second, &again).unwrap();
    assert_eq!(
        std::fs::read(&a.forecasts_path).unwrap(),
        std::fs::read(&second).unwrap()
    );

    let s1 = samples_from(&a.observations_path, &a.forecasts_path, &a.site, &a.site.train, 5).unwrap();
    let s2 = samples_from(&a.observations_path, &second, &a.site, &a.site.train, 5).unwrap();
    assert!(s1.len() > 4000, "{} samples", s1.len());
    assert_eq!(s1.decision_hours_utc, s2.decision_hours_utc);
    assert_eq!(bits(&s1), bits(&s2));
}

#[test]
fn no_forecast_sees_the_future() {
    let a = prepare("chicago-ohare.toml");
    // An hour well inside the training season's segment.
    let j = 24 * 40 + 7;
    let t = a.rows[j].time_utc;
    assert_eq!(
        t,
        a.rows[0].time_utc + j as i64 * HOUR_S,
        "hour {j} is not in the first segment"
    );
    let mut changed = a.rows.clone();
    changed[j].temp_c += 10.0;
    changed[j].cloud_okta = 8.0 - changed[j].cloud_okta;
    let after = forecast_observations(&changed, 5).unwrap();
    assert_eq!(after.len(), a.forecasts.len());
    let mut differ_later = 0;
    for (x, y) in a.forecasts.iter().zip(&after) {
        assert_eq!(x.issue_time_utc, y.issue_time_utc);
        if x.issue_time_utc <= t {
            assert_eq!(x, y, "forecast issued at or before the changed hour moved");
        } else if x != y {
            differ_later += 1;
        }
    }
    // The next issue uses T(t) as its latest value and the next 14 days use it in c and φ.
    let next: Vec<_> = after.iter().filter(|r| r.issue_time_utc == t + HOUR_S).collect();
    let before: Vec<_> = a.forecasts.iter().filter(|r| r.issue_time_utc == t + HOUR_S).collect();
    assert!(next.iter().zip(&before).all(|(x, y)| x.temp_c != y.temp_c));
    assert!(differ_later >= 336 * 5, "{differ_later} later forecasts changed");
}

#[test]
fn true_is_forecast_plus_error_on_real_rows() {
    for name in ["chicago-ohare.toml", "nyc-jfk.toml"] {
        let a = prepare(name);
        let s = samples_from(&a.observations_path, &a.forecasts_path, &a.site, &a.site.eval, 5).unwrap();
        assert!(s.len() > 3000, "{name}: {} samples", s.len());
        let row_at = |v: i64| {
            let j = a.rows.binary_search_by_key(&v, |r| r.time_utc).unwrap();
            &a.rows[j]
        };
        let fc_at = |issue: i64, valid: i64| {
            let j = a
                .forecasts
                .binary_search_by_key(&(issue, valid), |f| (f.issue_time_utc, f.valid_time_utc))
                .unwrap();
            a.forecasts[j]
        };
        for i in (0..s.len()).step_by(97) {
            let t = s.decision_hours_utc[i];
            assert!(a.site.eval.contains(t));
            for k in 0..5 {
                let v = t + k as i64 * HOUR_S;
                let obs = row_at(v);
                let f = fc_at(t, v);
                assert_eq!(s.issue_times_utc[i][k], t);
                assert_eq!(s.forecast_ambient_c[i][k], written(f.temp_c));
                let solar = ghi_from_cloud_w_m2(v, written(f.cloud_okta), a.site.latitude_deg, a.site.longitude_deg);
                assert_eq!(s.forecast_solar_w_m2[i][k], solar);
                assert!((s.forecast_ambient_c[i][k] + s.ambient[i][k] - obs.temp_c).abs() < 1e-9);
                assert!((s.forecast_solar_w_m2[i][k] + s.solar[i][k] - obs.ghi_w_m2).abs() < 1e-9);
                assert_eq!(s.ambient[i][k], obs.temp_c - s.forecast_ambient_c[i][k]);
            }
        }
    }
}

#[test]
fn night_hours_have_zero_solar_error() {
    for name in ["chicago-ohare.toml", "nyc-jfk.toml"] {
        let a = prepare(name);
        let s = samples_from(&a.observations_path, &a.forecasts_path, &a.site, &a.site.train, 5).unwrap();
        let (lat, lon) = (a.site.latitude_deg, a.site.longitude_deg);
        let mut dark = 0;
        for i in 0..s.len() {
            for k in 0..5 {
                let v = s.decision_hours_utc[i] + k as i64 * HOUR_S;
                if elevation_deg(v, lat, lon) < -1.0 && elevation_deg(v + HOUR_S, lat, lon) < -1.0 {
                    dark += 1;
                    assert_eq!(s.forecast_solar_w_m2[i][k], 0.0, "{name}");
                    assert_eq!(s.solar[i][k], 0.0, "{name}: solar error at night, hour {v}");
                }
            }
        }
        assert!(dark > s.len(), "{name}: only {dark} dark hours");
        let night = s.night_fraction();
        assert!((0.15..0.6).contains(&night), "{name}: night fraction {night}");
    }
}

#[test]
fn join_picks_the_latest_issue_at_or_before_the_decision_hour() {
    let a = prepare("nyc-jfk.toml");
    // A 6-hourly NWP-like archive with 12 leads, from the same forecaster.
    let long = forecast_observations(&a.rows, 12).unwrap();
    let six_hourly: Vec<ForecastRow> = long
        .iter()
        .copied()
        .filter(|r| r.issue_time_utc % (6 * HOUR_S) == 0)
        .collect();
    let mut text = String::from("issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2\n");
    let body = forecast_csv(&six_hourly);
    for (line, r) in body.lines().skip(1).zip(&six_hourly) {
        // Forecast solar carries its lead, so the picked issue shows in it.
        let lead_h = (r.valid_time_utc - r.issue_time_utc) / HOUR_S;
        text.push_str(&format!("{line},{}.0\n", 100 + lead_h));
    }
    let path = a.forecasts_path.with_file_name("nwp.csv");
    std::fs::write(&path, text).unwrap();

    let hourly = samples_from(&a.observations_path, &a.forecasts_path, &a.site, &a.site.train, 5).unwrap();
    let s = samples_from(&a.observations_path, &path, &a.site, &a.site.train, 5).unwrap();
    // Each decision hour t is served by the issue floor₆(t), leads t−issue .. t−issue+4 ≤ 9 < 12
    // (the hours before the first 6-hourly issue of the file have none).
    let first_obs = a.rows[0].time_utc;
    let floor6 = |t: i64| t - t.rem_euclid(6 * HOUR_S);
    let served: Vec<i64> = hourly
        .decision_hours_utc
        .iter()
        .copied()
        .filter(|&t| floor6(t) >= first_obs)
        .collect();
    assert!(served.len() + 6 > hourly.len());
    assert_eq!(s.decision_hours_utc, served);
    for i in 0..s.len() {
        let t = s.decision_hours_utc[i];
        let issue = floor6(t);
        for k in 0..5 {
            let v = t + k as i64 * HOUR_S;
            assert_eq!(s.issue_times_utc[i][k], issue);
            assert_eq!(s.forecast_solar_w_m2[i][k], (100 + (v - issue) / HOUR_S) as f64);
            let want = long
                .iter()
                .find(|r| r.issue_time_utc == issue && r.valid_time_utc == v)
                .unwrap();
            assert_eq!(s.forecast_ambient_c[i][k], written(want.temp_c));
        }
    }

    // With 6 leads, the latest issue ≤ t covers t..t+4 only when t − issue ≤ 1;
    // older issues end even earlier, so only those decision hours remain.
    let short: Vec<ForecastRow> = six_hourly
        .iter()
        .copied()
        .filter(|r| r.valid_time_utc - r.issue_time_utc < 6 * HOUR_S)
        .collect();
    let short_path = a.forecasts_path.with_file_name("nwp-short.csv");
    write_forecast_csv(&short_path, &short).unwrap();
    let s = samples_from(&a.observations_path, &short_path, &a.site, &a.site.train, 5).unwrap();
    assert!(!s.is_empty());
    assert!(s.decision_hours_utc.iter().all(|t| t.rem_euclid(6 * HOUR_S) <= HOUR_S));
    let expected = served.iter().filter(|t| t.rem_euclid(6 * HOUR_S) <= HOUR_S).count();
    assert_eq!(s.len(), expected);
}

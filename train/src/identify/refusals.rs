//! What `identify` refuses before it fits (unit tests of [`super::identify`]).

use super::*;
use crate::formats::log::{LogReport, LogRow};
use crate::spec::default_spec_path;

/// `hours` complete hours, the air at 15 °C (below the vents), from 2017-01-01.
fn log(hours: usize) -> GreenhouseLog {
    let t0 = 1_483_228_800;
    GreenhouseLog {
        path: "short.csv".into(),
        start_utc: t0,
        hours: (0..hours)
            .map(|i| LogRow {
                time_utc: t0 + 3600 * i as i64,
                air_c: Some(15.0),
                heating_w: Some(50_000.0),
                temp_c: Some(-2.0),
                ghi_w_m2: Some(0.0),
                pipe_c: None,
            })
            .collect(),
        report: LogReport::default(),
    }
}

#[test]
fn too_few_windows_are_refused_with_the_count_by_hand() {
    let base = GreenhouseSpec::load(&default_spec_path()).unwrap();
    let options = IdentifyOptions::default();
    // By hand, defaults H = 5, burn-in 24 h, half held out: the fit part
    // ends at round(n/2); decision hour t needs t ≥ 24 and t + 5 < n/2,
    // so n = 100 gives t = 24..=44, 21 windows; 5 parameters need
    // 4 · max(5, 6) = 24.
    for (n, got) in [(100, 21), (104, 23), (40, 0)] {
        match identify(&base, &log(n), &options) {
            Err(IdentifyError::TooFewWindows {
                got: g,
                need,
                horizon,
                burn_in,
                path,
            }) => {
                assert_eq!((g, need, horizon, burn_in), (got, 24, 5, 24), "{n} hours");
                assert_eq!(path, "short.csv");
            }
            other => panic!("{n} hours: {:?}", other.map(|i| i.windows_fit)),
        }
    }
}

#[test]
fn bad_options_are_refused_naming_the_option() {
    let base = GreenhouseSpec::load(&default_spec_path()).unwrap();
    let refused = |change: fn(&mut IdentifyOptions), name: &str, why: &str| {
        let mut o = IdentifyOptions::default();
        change(&mut o);
        match identify(&base, &log(400), &o) {
            Err(e @ IdentifyError::BadOption { .. }) => {
                let msg = e.to_string();
                assert!(
                    msg.starts_with(&format!("option {name} = ")) && msg.ends_with(why),
                    "{msg}"
                );
            }
            other => panic!("{name}: {:?}", other.map(|i| i.windows_fit)),
        }
    };
    refused(|o| o.params.clear(), "params", "name at least one parameter");
    refused(|o| o.params.push(o.params[0]), "params", "named twice");
    refused(|o| o.horizon = 0, "horizon", "must lie in [1, 48] h");
    refused(|o| o.horizon = 49, "horizon", "must lie in [1, 48] h");
    refused(|o| o.holdout_fraction = 0.0, "holdout_fraction", "must lie in (0, 1)");
    refused(|o| o.holdout_fraction = 1.0, "holdout_fraction", "must lie in (0, 1)");
    refused(|o| o.max_air_c = f64::NAN, "max_air_c", "must be a finite temperature");
    refused(|o| o.max_iters = 0, "max_iters", "must be at least 1");
}

#[test]
fn the_rails_parameters_need_a_rail() {
    let base = GreenhouseSpec::load(&default_spec_path()).unwrap();
    assert_eq!(default_params(&base), DEFAULT_PARAMS.to_vec());
    let pipes = GreenhouseSpec::load(&default_spec_path().with_file_name("greenhouse-pipes.toml")).unwrap();
    assert_eq!(default_params(&pipes)[5..], PIPE_PARAMS);
    let options = IdentifyOptions {
        params: vec![Param::EnvelopeUa, Param::PipeCapacity],
        ..IdentifyOptions::default()
    };
    let e = identify(&base, &log(400), &options).map(|i| i.windows_fit).unwrap_err();
    assert!(
        matches!(e, IdentifyError::NotApplicable { param: "pipe_capacity" }),
        "{e}"
    );
    // The pipe spec refuses a log without the water, naming the file and the column.
    let e = identify(&pipes, &log(400), &IdentifyOptions::default())
        .map(|i| i.windows_fit)
        .unwrap_err()
        .to_string();
    assert!(
        e.starts_with("short.csv: line 1: the header lacks column `pipe_c`"),
        "{e}"
    );
}

#[test]
fn a_parameter_is_determined_when_its_relative_error_is_at_most_a_quarter() {
    let e = |value: f64, std: f64| Estimate {
        param: DEFAULT_PARAMS[0],
        spec_value: value,
        value,
        std,
        naive_std: std,
    };
    assert!(e(4.0, 1.0).determined(), "25 % exactly");
    assert!(!e(4.0, 1.01).determined());
    assert!(e(-4.0, 0.5).determined(), "the size of the value counts");
    assert!(!e(4.0, f64::INFINITY).determined());
    assert!(!e(4.0, f64::NAN).determined());
}

//! The post-processing of the provider's forecast (ARCHITECTURE §3.5) on the
//! real Chicago site:
//! - the post-processed archive the sets are fitted on is, bit for bit, what
//!   the controller's [`PostProcessing::apply`] computes from the provider's
//!   forecast and the previous hour's measurement;
//! - no observation of a calibration window enters the fit: changing them
//!   leaves the coefficients unchanged, changing a fitted hour does not;
//! - out of sample (the evaluation season), it beats the provider's
//!   first-hour solar forecast;
//! - a fit carries it into the artifact, and the audit checks the held-out hours.

use std::path::PathBuf;
use std::sync::OnceLock;

use ddrmpc_online::mos::{Measured, PostProcessing};
use ddrmpc_online::time::HOUR_S;
use ddrmpc_train::audit::{audit, AuditSeason};
use ddrmpc_train::fit::{fit, FitInputs, FitOptions, PostProcessed};
use ddrmpc_train::formats::ForecastArchive;
use ddrmpc_train::mos::{fit_post_processing, issues, post_process, PostProcessedSite};
use ddrmpc_train::pipeline::{load_site, prepare_site, SiteData};
use ddrmpc_train::samples::error_samples;
use ddrmpc_train::site::Site;
use ddrmpc_train::spec::{default_spec_path, SpecFile};

struct Fixture {
    site: Site,
    prepared: SiteData,
    mos: PostProcessedSite,
    /// The post-processed archive as a file holds it.
    mos_archive: ForecastArchive,
    _work: tempfile::TempDir,
}

fn fixture() -> &'static Fixture {
    static FIXTURE: OnceLock<Fixture> = OnceLock::new();
    FIXTURE.get_or_init(|| {
        let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/sites/chicago-ohare.toml");
        let (site, site_file) = load_site(&path).expect("Chicago site file");
        let work = tempfile::tempdir().expect("temporary directory");
        let prepared = prepare_site(&site, site_file, work.path(), 5).expect("import and forecast");
        let mos = post_process(
            &site,
            &prepared.observations.rows,
            &prepared.provider,
            &FitOptions::default().mos_options(),
        )
        .expect("post-processing fit");
        let mos_archive = ForecastArchive::write(&work.path().join("forecasts-mos.csv"), &mos.archive_csv)
            .expect("write the archive");
        Fixture {
            site,
            prepared,
            mos,
            mos_archive,
            _work: work,
        }
    })
}

fn location(site: &Site) -> (f64, f64) {
    (site.latitude_deg, site.longitude_deg)
}

#[test]
fn the_archive_is_what_the_controller_computes() {
    let f = fixture();
    let pp = &f.mos.model;
    let written = ForecastArchive::read(f.mos_archive.path()).unwrap().rows;
    let provider = ForecastArchive::read(f.prepared.provider.path()).unwrap().rows;
    assert_eq!(written.len(), provider.len(), "one post-processed row per provider row");
    let obs: std::collections::HashMap<i64, _> =
        f.prepared.observations.rows.iter().map(|o| (o.time_utc, *o)).collect();
    let mut checked = 0;
    for (issue, rows) in provider.chunks(5).zip(written.chunks(5)).step_by(37) {
        let t = issue[0].issue_time_utc;
        let mut temp: Vec<f64> = issue.iter().map(|r| r.temp_c).collect();
        let mut ghi: Vec<f64> = issue
            .iter()
            .map(|r| {
                ddrmpc_online::solar::ghi_from_cloud_w_m2(
                    r.valid_time_utc,
                    r.cloud_okta,
                    f.site.latitude_deg,
                    f.site.longitude_deg,
                )
            })
            .collect();
        let measured = obs.get(&(t - HOUR_S)).map_or_else(Measured::default, |o| Measured {
            temp_c: Some(o.temp_c),
            ghi_w_m2: Some(o.ghi_w_m2),
        });
        pp.apply(t, location(&f.site), measured, &mut temp, &mut ghi);
        for (k, r) in rows.iter().enumerate() {
            assert_eq!(r.issue_time_utc, t);
            assert_eq!(r.temp_c.to_bits(), temp[k].to_bits(), "temp at {t} lead {k}");
            assert_eq!(r.ghi_w_m2.unwrap().to_bits(), ghi[k].to_bits(), "ghi at {t} lead {k}");
        }
        checked += 1;
    }
    assert!(checked > 100, "{checked} issues checked");
}

#[test]
fn calibration_windows_do_not_enter_the_fit() {
    let f = fixture();
    let pp = &f.mos.model;
    let h = 5;
    let options = FitOptions::default().mos_options();
    let archive = &f.prepared.provider.rows;
    let refit = |obs: &[ddrmpc_train::formats::observations::ObservationRow]| -> PostProcessing {
        let all = issues(obs, archive, location(&f.site), h);
        fit_post_processing(
            &all,
            &f.site.train_spans,
            &pp.held_out_hours_utc,
            location(&f.site),
            &options,
        )
        .unwrap()
        .0
    };
    let base = refit(&f.prepared.observations.rows);
    assert_eq!(base, *pp, "the fit is deterministic");
    // Every observation a calibration sample at c uses: c − 1 .. c + H − 1.
    let in_window = |t: i64| {
        pp.held_out_hours_utc
            .iter()
            .any(|&c| t >= c - HOUR_S && t < c + h as i64 * HOUR_S)
    };
    let mut changed = f.prepared.observations.rows.clone();
    let mut n = 0;
    for o in changed.iter_mut().filter(|o| in_window(o.time_utc)) {
        o.temp_c += 7.0;
        o.ghi_w_m2 = 0.5 * o.ghi_w_m2 + 40.0;
        n += 1;
    }
    assert!(n > 400, "{n} observations changed");
    let moved = refit(&changed);
    assert_eq!(moved.temp_coef, base.temp_coef);
    assert_eq!(moved.solar_coef, base.solar_coef);
    // The same change on fitted hours moves the coefficients.
    let mut control = f.prepared.observations.rows.clone();
    for o in control
        .iter_mut()
        .filter(|o| f.site.train.contains(o.time_utc) && !in_window(o.time_utc))
        .step_by(3)
    {
        o.temp_c += 7.0;
        o.ghi_w_m2 = 0.5 * o.ghi_w_m2 + 40.0;
    }
    let control = refit(&control);
    assert_ne!(control.temp_coef, base.temp_coef);
    assert_ne!(control.solar_coef, base.solar_coef);
}

#[test]
fn beats_the_provider_on_the_first_hour_out_of_sample() {
    let f = fixture();
    let rmse0 = |forecasts: &ForecastArchive| {
        let s = error_samples(&f.prepared.observations.rows, forecasts, &f.site, &f.site.eval, 5).unwrap();
        let sq: f64 = s.solar.iter().map(|w| w[0] * w[0]).sum();
        (sq / s.len() as f64).sqrt()
    };
    let (provider, mos) = (rmse0(&f.prepared.provider), rmse0(&f.mos_archive));
    assert!(
        mos < 0.8 * provider,
        "first-hour solar RMSE: post-processed {mos:.1}, provider {provider:.1} W/m²"
    );
}

#[test]
fn a_fit_carries_it_and_the_audit_checks_the_held_out_hours() {
    let f = fixture();
    let spec = SpecFile::read(&default_spec_path()).unwrap();
    let pp = PostProcessed {
        model: f.mos.model.clone(),
        provider_forecasts: f.prepared.provider.file.clone(),
    };
    let inputs = FitInputs {
        site_file: &f.prepared.site_file,
        weather_files: &f.prepared.weather_files,
        observations: &f.prepared.observations,
        forecasts: &f.mos_archive,
        spec: &spec,
        post_processing: Some(&pp),
    };
    let fitted = fit(&f.site, &inputs, &FitOptions::default()).unwrap();
    assert_eq!(fitted.artifact.post_processing.as_ref(), Some(&f.mos.model));
    ddrmpc_online::encoding::validate(fitted.artifact.clone()).unwrap();
    let report = audit(
        &fitted.artifact,
        &f.site,
        &inputs.observations.rows,
        inputs.forecasts,
        AuditSeason::Train,
    )
    .unwrap();
    let check = report
        .checks
        .iter()
        .find(|c| c.name.contains("held out of the post-processing"))
        .expect("the held-out check");
    assert!(check.ok, "{}", check.detail);
    // A post-processing that did not hold those hours out is refused by the fit.
    let mut leaky_pp = pp.clone();
    leaky_pp.model.held_out_hours_utc.clear();
    let leaky = FitInputs {
        post_processing: Some(&leaky_pp),
        ..inputs
    };
    let e = fit(&f.site, &leaky, &FitOptions::default()).unwrap_err().to_string();
    assert!(e.contains("was not held out of the post-processing fit"), "{e}");
}

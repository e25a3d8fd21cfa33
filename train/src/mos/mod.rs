//! Fitting the post-processing of the provider's forecast (model output
//! statistics, ARCHITECTURE §3.5) and the post-processed archive it gives.
//!
//! What is fitted: per lead k and per variable, ordinary least squares of
//! the observed value of hour t + k on the regressors of
//! [`ddrmpc_online::mos`] (the provider's forecast, the previous hour's
//! measurement and clear-sky index, the clear-sky irradiance of the valid
//! hour). Least squares on a handful of regressors needs no optimiser: the
//! normal equations are solved with faer's LU.
//!
//! On which hours: the issues of the training season whose leads are all
//! observed and whose previous hour is measured, **except** every issue
//! within H hours of a calibration hour of either calibration design (the
//! fixed draw of `n_calib` hours with the fit's seed and the daily one), so
//! that no observation of a calibration sample enters the post-processing
//! and the calibration argument of the sets holds for the post-processed
//! errors exactly as for the provider's.
//!
//! Which regressors: each variable has a few candidate sets; each is fitted
//! on the even weeks of the eligible hours (weeks counted from the season's
//! start) and scored by the mean over leads of its RMSE on the odd weeks
//! (solar: on hours whose valid hour has sun). The best set is then refitted
//! on all eligible hours. The choice is made on the training season only.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use ddrmpc_online::mos::{
    clear_sky_of_hour, solar_regressors, temp_regressors, Measured, PostProcessing, SolarFeature, SolarLead,
    TempFeature,
};
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::HOUR_S;
use faer::prelude::*;
use faer::Mat;

use crate::calibrate::{self, CalibrationError};
use crate::formats::{ArchiveRow, ForecastArchive, FormatError, ObservationRow};
use crate::samples::SamplesError;
use crate::site::{Season, Site};

/// Header of a post-processed archive: the long format with irradiance.
mod archive;
mod issues;
mod least_squares;
mod report;

pub use archive::{post_processed_archive, post_processed_rows};
use issues::near_held_out;
pub use issues::{held_out_hours, issues, Issue};
use least_squares::{designs, Design, InFit, ToDesigns, Variable};
pub use report::{CandidateScore, MosReport};

pub use crate::formats::archive::POST_PROCESSED_HEADER;
/// File name of the post-processed archive in a work directory.
pub const POST_PROCESSED_FILE: &str = "forecasts-mos.csv";

/// Candidate temperature regressors, in order of preference on ties.
pub const TEMP_CANDIDATES: [(&str, &[TempFeature]); 3] = [
    ("provider", &[TempFeature::Intercept, TempFeature::Provider]),
    (
        "provider + last reading",
        &[TempFeature::Intercept, TempFeature::Provider, TempFeature::LastTemp],
    ),
    (
        "provider + last reading + clear sky",
        &[
            TempFeature::Intercept,
            TempFeature::Provider,
            TempFeature::LastTemp,
            TempFeature::ClearSkyKw,
        ],
    ),
];

/// Candidate solar regressors, in order of preference on ties.
pub const SOLAR_CANDIDATES: [(&str, &[SolarFeature]); 3] = [
    ("provider", &[SolarFeature::ClearSky, SolarFeature::Provider]),
    (
        "smart persistence",
        &[
            SolarFeature::ClearSky,
            SolarFeature::SmartPersistence,
            SolarFeature::ClearSkyIfDarkBefore,
            SolarFeature::ProviderIfDarkBefore,
        ],
    ),
    (
        "provider + smart persistence",
        &[
            SolarFeature::ClearSky,
            SolarFeature::Provider,
            SolarFeature::SmartPersistence,
            SolarFeature::ClearSkyIfDarkBefore,
        ],
    ),
];

/// Why the post-processing could not be fitted or written.
#[derive(Debug, thiserror::Error)]
pub enum MosError {
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error("training-season error samples: {0}")]
    Samples(#[from] SamplesError),
    #[error("calibration hours to hold out: {0}")]
    Calibration(#[from] CalibrationError),
    #[error("{variable} at lead {lead}: {n} fitting hours for {p} regressors (the training season {season} is too short once the calibration windows are held out)")]
    TooFewHours {
        variable: &'static str,
        lead: usize,
        n: usize,
        p: usize,
        season: String,
    },
    #[error("fitting the post-processing of {provider}: {source}")]
    Fit { provider: PathBuf, source: Box<MosError> },
}

/// How the post-processing is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MosOptions {
    pub horizon: usize,
    /// Clear-sky normaliser floor of the previous hour [W/m²].
    pub floor_w_m2: f64,
    /// The fixed calibration design's sample count, and the seed of both designs.
    pub n_calib: usize,
    pub max_train: usize,
    pub seed: u64,
}

impl Default for MosOptions {
    fn default() -> Self {
        MosOptions {
            horizon: 5,
            floor_w_m2: 50.0,
            n_calib: 45,
            max_train: 1000,
            seed: 1,
        }
    }
}

/// The chosen candidate: its name, its regressors and the coefficients per lead.
struct Chosen<F> {
    name: &'static str,
    features: Vec<F>,
    coef: Vec<Vec<f64>>,
}

fn fit_variable<F: Copy>(
    variable: Variable,
    candidates: &[(&'static str, &'static [F])],
    options: &MosOptions,
    spans: &[Season],
    to_designs: ToDesigns<'_, F>,
    scores: &mut Vec<CandidateScore>,
) -> Result<Chosen<F>, MosError> {
    let week = 7 * 86_400;
    let first = spans.first().map_or(0, |s| s.start_utc);
    let even_week = |t: i64| ((t - first).div_euclid(week)) % 2 == 0;
    let name = if variable == Variable::Temp { "temp" } else { "solar" };
    let clip = variable == Variable::Solar;
    let mut best: Option<(f64, usize)> = None;
    for (c, (cname, features)) in candidates.iter().enumerate() {
        let (fit, val) = to_designs(features, &even_week);
        let mut rmse = Vec::with_capacity(options.horizon);
        for (k, (f, v)) in fit.iter().zip(&val).enumerate() {
            if f.len() < 10 * f.p {
                return Err(MosError::TooFewHours {
                    variable: name,
                    lead: k,
                    n: f.len(),
                    p: f.p,
                    season: spans_text(spans),
                });
            }
            rmse.push(v.rmse(&f.solve(), clip));
        }
        let mean_rmse = rmse.iter().sum::<f64>() / rmse.len() as f64;
        if best.is_none_or(|(b, _)| mean_rmse < b) {
            best = Some((mean_rmse, c));
        }
        scores.push(CandidateScore {
            variable: name,
            name: cname,
            rmse,
            mean_rmse,
        });
    }
    let (_, c) = best.expect("at least one candidate");
    let (cname, features) = candidates[c];
    let (all, _) = to_designs(features, &|_| true);
    Ok(Chosen {
        name: cname,
        features: features.to_vec(),
        coef: all.iter().map(Design::solve).collect(),
    })
}

fn spans_text(spans: &[Season]) -> String {
    crate::history::spans_text(spans)
}

/// Fit the post-processing on the training season's issues (see the module docs).
pub fn fit_post_processing(
    all_issues: &[Issue],
    spans: &[Season],
    held_out: &[i64],
    location: (f64, f64),
    options: &MosOptions,
) -> Result<(PostProcessing, MosReport), MosError> {
    let h = options.horizon;
    let eligible: Vec<&Issue> = all_issues
        .iter()
        .filter(|i| spans.iter().any(|s| s.contains(i.time_utc)) && !near_held_out(i.time_utc, held_out, h))
        .filter(|i| i.truth.is_some() && i.measured.temp_c.is_some() && i.measured.ghi_w_m2.is_some())
        .collect();
    let mut scores = Vec::new();
    let temp_designs =
        |f: &[TempFeature], in_fit: InFit<'_>| designs(&eligible, Variable::Temp, f, &[], options, location, in_fit);
    let solar_designs =
        |f: &[SolarFeature], in_fit: InFit<'_>| designs(&eligible, Variable::Solar, &[], f, options, location, in_fit);
    let temp = fit_variable(
        Variable::Temp,
        &TEMP_CANDIDATES,
        options,
        spans,
        &temp_designs,
        &mut scores,
    )?;
    let solar = fit_variable(
        Variable::Solar,
        &SOLAR_CANDIDATES,
        options,
        spans,
        &solar_designs,
        &mut scores,
    )?;
    let report = MosReport {
        scores,
        temp_choice: temp.name,
        solar_choice: solar.name,
        eligible_issues: eligible.len(),
        held_out_hours: held_out.len(),
        season: spans_text(spans),
    };
    let provenance = vec![
        ("method".to_string(), "ordinary least squares per lead".to_string()),
        ("fitted_on_utc".to_string(), report.season.clone()),
        ("fitting_issues".to_string(), eligible.len().to_string()),
        (
            "held_out".to_string(),
            format!(
                "{} calibration hours (fixed {} and daily, seed {}) with every issue within {h} h of one",
                held_out.len(),
                options.n_calib,
                options.seed
            ),
        ),
        (
            "choice".to_string(),
            "lowest mean validation RMSE over leads, fitted on even weeks, scored on odd weeks".to_string(),
        ),
        ("temp_choice".to_string(), temp.name.to_string()),
        ("solar_choice".to_string(), solar.name.to_string()),
    ]
    .into_iter()
    .chain(report.scores.iter().map(|c| {
        (
            format!("validation_rmse.{}.{}", c.variable, c.name),
            format!("{:.4}", c.mean_rmse),
        )
    }))
    .collect();
    let pp = PostProcessing {
        temp_features: temp.features,
        temp_coef: temp.coef,
        solar_features: solar.features,
        solar_coef: solar.coef,
        floor_w_m2: options.floor_w_m2,
        provenance,
        held_out_hours_utc: held_out.to_vec(),
    };
    Ok((pp, report))
}

/// A fitted post-processing and the archive it gives.
#[derive(Debug, Clone)]
pub struct PostProcessedSite {
    pub model: PostProcessing,
    pub report: MosReport,
    /// The post-processed archive of every issue, as its file's bytes
    /// ([`POST_PROCESSED_FILE`]); the caller writes it or keeps it in memory.
    pub archive_csv: Vec<u8>,
}

/// Fit the post-processing for `site` on its training season from the
/// observations and the provider's archive, holding out the calibration
/// hours a fit with the same seed will draw (`options`), and the
/// post-processed archive of every issue.
pub fn post_process(
    site: &Site,
    observations: &[ObservationRow],
    provider: &ForecastArchive,
    options: &MosOptions,
) -> Result<PostProcessedSite, MosError> {
    let run = || {
        let location = (site.latitude_deg, site.longitude_deg);
        let train = crate::history::training_samples(observations, provider, site, options.horizon)?;
        let held_out = held_out_hours(&train.decision_hours_utc, options)?;
        let all = issues(observations, &provider.rows, location, options.horizon);
        let (model, report) = fit_post_processing(&all, &site.train_spans, &held_out, location, options)?;
        let archive_csv = crate::formats::archive::archive_csv(
            &post_processed_rows(&model, &all, location),
            crate::formats::archive::Numbers::Exact,
        );
        Ok(PostProcessedSite {
            model,
            report,
            archive_csv,
        })
    };
    run().map_err(|e| MosError::Fit {
        provider: provider.path().to_path_buf(),
        source: Box::new(e),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::archive::format_exact as exact;

    #[test]
    fn least_squares_recovers_exact_coefficients() {
        // y = 2 + 3 a − b on a small grid: the normal equations give it back.
        let mut d = Design::new(3);
        for a in 0..5 {
            for b in 0..4 {
                let (a, b) = (a as f64, b as f64 * 0.5);
                d.push(&[1.0, a, b], 2.0 + 3.0 * a - b);
            }
        }
        let beta = d.solve();
        for (got, want) in beta.iter().zip([2.0, 3.0, -1.0]) {
            assert!((got - want).abs() < 1e-8, "{beta:?}");
        }
        assert!(d.rmse(&beta, false) < 1e-8);
    }

    #[test]
    fn held_out_windows_are_h_hours_each_side() {
        let held = [100 * HOUR_S, 200 * HOUR_S];
        assert!(near_held_out(95 * HOUR_S, &held, 5));
        assert!(near_held_out(205 * HOUR_S, &held, 5));
        assert!(!near_held_out(94 * HOUR_S, &held, 5));
        assert!(!near_held_out(150 * HOUR_S, &held, 5));
        assert!(!near_held_out(206 * HOUR_S, &held, 5));
    }

    #[test]
    fn exact_numbers_read_back() {
        for x in [0.1 + 0.2, -3.75e-9, 1234.5678901234, -0.0] {
            let back: f64 = exact(x).parse().unwrap();
            assert_eq!(back, if x == 0.0 { 0.0 } else { x });
        }
        assert_eq!(exact(-0.0), "0");
    }
}

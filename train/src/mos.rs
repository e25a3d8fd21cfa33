//! Fitting the post-processing of the provider's forecast (model output
//! statistics, ARCHITECTURE §3.5) and writing the post-processed archive.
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
use std::path::{Path, PathBuf};

use ddrmpc_online::mos::{
    clear_sky_of_hour, solar_regressors, temp_regressors, Measured, PostProcessing, SolarFeature, SolarLead,
    TempFeature,
};
use ddrmpc_online::solar::ghi_from_cloud_w_m2;
use ddrmpc_online::time::{format_utc, HOUR_S};
use faer::prelude::*;
use faer::Mat;

use crate::calibrate::{self, CalibrationDesign, CalibrationError};
use crate::fit::FitOptions;
use crate::observations::{read_observations_csv, write_file_atomic, ObservationRow, ObservationsError};
use crate::samples::SamplesError;
use crate::simulate::data::{read_forecast_archive, ArchiveRow, DataError};
use crate::site::{Season, Site};

/// Header of a post-processed archive: the long format with irradiance.
pub const POST_PROCESSED_HEADER: &str = "issue_time_utc,valid_time_utc,temp_c,cloud_okta,ghi_w_m2";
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
    Observations(#[from] ObservationsError),
    #[error(transparent)]
    Archive(#[from] DataError),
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
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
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

impl MosOptions {
    /// The options that hold out the calibration hours of a fit with `o`
    /// (and of the daily design with the same seed).
    pub fn for_fit(o: &FitOptions) -> MosOptions {
        MosOptions {
            horizon: o.horizon,
            floor_w_m2: o.clear_sky_floor_w_m2,
            n_calib: match o.calibration {
                CalibrationDesign::Fixed(n) => n,
                CalibrationDesign::Daily => MosOptions::default().n_calib,
            },
            max_train: o.max_train,
            seed: o.seed,
        }
    }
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

/// One decision hour as the post-processing sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Issue {
    pub time_utc: i64,
    pub provider_temp_c: Vec<f64>,
    pub provider_cloud_okta: Vec<f64>,
    pub provider_ghi_w_m2: Vec<f64>,
    /// Observation of hour t − 1.
    pub measured: Measured,
    /// Observed temperature and GHI of t..t+H−1, when all are observed.
    pub truth: Option<(Vec<f64>, Vec<f64>)>,
}

/// Every hour t of `observations` for which the archive has a forecast of
/// each lead issued at or before t (the latest such, per valid hour: the
/// as-of rule of the error samples), with the measurement of t − 1.
pub fn issues(
    observations: &[ObservationRow],
    archive: &[ArchiveRow],
    location: (f64, f64),
    horizon: usize,
) -> Vec<Issue> {
    let obs: HashMap<i64, &ObservationRow> = observations.iter().map(|r| (r.time_utc, r)).collect();
    let mut by_valid: HashMap<i64, Vec<&ArchiveRow>> = HashMap::new();
    for r in archive {
        by_valid.entry(r.valid_time_utc).or_default().push(r);
    }
    for rows in by_valid.values_mut() {
        rows.sort_by_key(|r| r.issue_time_utc);
    }
    let as_of = |valid: i64, t: i64| -> Option<&ArchiveRow> {
        let rows = by_valid.get(&valid)?;
        let at = rows.partition_point(|r| r.issue_time_utc <= t);
        at.checked_sub(1).map(|i| rows[i])
    };
    let mut out = Vec::with_capacity(observations.len());
    'hours: for o in observations {
        let t = o.time_utc;
        let mut issue = Issue {
            time_utc: t,
            provider_temp_c: Vec::with_capacity(horizon),
            provider_cloud_okta: Vec::with_capacity(horizon),
            provider_ghi_w_m2: Vec::with_capacity(horizon),
            measured: obs.get(&(t - HOUR_S)).map_or_else(Measured::default, |p| Measured {
                temp_c: Some(p.temp_c),
                ghi_w_m2: Some(p.ghi_w_m2),
            }),
            truth: None,
        };
        let (mut temp, mut ghi) = (Vec::with_capacity(horizon), Vec::with_capacity(horizon));
        for k in 0..horizon {
            let valid = t + k as i64 * HOUR_S;
            let Some(row) = as_of(valid, t) else {
                continue 'hours;
            };
            issue.provider_temp_c.push(row.temp_c);
            issue.provider_cloud_okta.push(row.cloud_okta);
            issue.provider_ghi_w_m2.push(
                row.ghi_w_m2
                    .unwrap_or_else(|| ghi_from_cloud_w_m2(valid, row.cloud_okta, location.0, location.1)),
            );
            if let Some(v) = obs.get(&valid) {
                temp.push(v.temp_c);
                ghi.push(v.ghi_w_m2);
            }
        }
        if temp.len() == horizon {
            issue.truth = Some((temp, ghi));
        }
        out.push(issue);
    }
    out
}

/// The calibration hours of both calibration designs on the training
/// season's decision hours, sorted: what the post-processing never sees.
pub fn held_out_hours(train_hours_utc: &[i64], options: &MosOptions) -> Result<Vec<i64>, CalibrationError> {
    let mut out = Vec::new();
    for design in [CalibrationDesign::Fixed(options.n_calib), CalibrationDesign::Daily] {
        let split = calibrate::split(
            train_hours_utc,
            design,
            options.horizon,
            options.max_train,
            options.seed,
        )?;
        out.extend(split.calib.iter().map(|&i| train_hours_utc[i]));
    }
    out.sort_unstable();
    out.dedup();
    Ok(out)
}

/// Whether issue `t` is within H hours of a held-out hour (sorted).
fn near_held_out(t: i64, held_out: &[i64], horizon: usize) -> bool {
    let h = horizon as i64 * HOUR_S;
    let p = held_out.partition_point(|&c| c < t);
    (p < held_out.len() && held_out[p] - t <= h) || (p > 0 && t - held_out[p - 1] <= h)
}

/// One variable's least-squares problem at one lead.
#[derive(Default)]
struct Design {
    /// Row-major regressors.
    x: Vec<f64>,
    y: Vec<f64>,
    p: usize,
}

impl Design {
    fn new(p: usize) -> Design {
        Design { p, ..Design::default() }
    }

    fn push(&mut self, x: &[f64], y: f64) {
        self.x.extend_from_slice(x);
        self.y.push(y);
    }

    fn len(&self) -> usize {
        self.y.len()
    }

    /// β minimising ‖Xβ − y‖² from the normal equations (a relative ridge of
    /// 1e-10 of the mean diagonal keeps an all-zero column solvable).
    fn solve(&self) -> Vec<f64> {
        let p = self.p;
        let mut xtx = Mat::<f64>::zeros(p, p);
        let mut xty = Mat::<f64>::zeros(p, 1);
        for (row, &y) in self.x.chunks_exact(p).zip(&self.y) {
            for i in 0..p {
                xty[(i, 0)] += row[i] * y;
                for j in 0..p {
                    xtx[(i, j)] += row[i] * row[j];
                }
            }
        }
        let trace: f64 = (0..p).map(|i| xtx[(i, i)]).sum();
        let ridge = 1e-10 * (trace / p as f64).max(1e-300);
        for i in 0..p {
            xtx[(i, i)] += ridge;
        }
        let beta = xtx.partial_piv_lu().solve(&xty);
        (0..p).map(|i| beta[(i, 0)]).collect()
    }

    fn rmse(&self, beta: &[f64], clip_at_zero: bool) -> f64 {
        if self.y.is_empty() {
            return f64::NAN;
        }
        let sse: f64 = self
            .x
            .chunks_exact(self.p)
            .zip(&self.y)
            .map(|(row, &y)| {
                let f: f64 = row.iter().zip(beta).map(|(a, b)| a * b).sum();
                let f = if clip_at_zero { f.max(0.0) } else { f };
                (y - f).powi(2)
            })
            .sum();
        (sse / self.y.len() as f64).sqrt()
    }
}

/// Which variable a design is for.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Variable {
    Temp,
    Solar,
}

/// Per-lead designs of one variable and candidate, split into fitting and
/// validation hours (`split = None`: everything fits).
fn designs(
    issues: &[&Issue],
    variable: Variable,
    temp: &[TempFeature],
    solar: &[SolarFeature],
    options: &MosOptions,
    location: (f64, f64),
    in_fit: InFit<'_>,
) -> (Vec<Design>, Vec<Design>) {
    let h = options.horizon;
    let p = if variable == Variable::Temp {
        temp.len()
    } else {
        solar.len()
    };
    let mut fit: Vec<Design> = (0..h).map(|_| Design::new(p)).collect();
    let mut val: Vec<Design> = (0..h).map(|_| Design::new(p)).collect();
    let mut x = Vec::with_capacity(p);
    for issue in issues {
        let (Some((t_obs, g_obs)), Some(last_t), Some(last_g)) =
            (&issue.truth, issue.measured.temp_c, issue.measured.ghi_w_m2)
        else {
            continue;
        };
        let t = issue.time_utc;
        let target = if in_fit(t) { &mut fit } else { &mut val };
        for k in 0..h {
            match variable {
                Variable::Temp => {
                    temp_regressors(temp, t, k, issue.provider_temp_c[k], last_t, location, &mut x);
                    target[k].push(&x, t_obs[k]);
                }
                Variable::Solar => {
                    // Hours without sun carry all-zero regressors and a zero
                    // forecast: they neither fit nor score.
                    if clear_sky_of_hour(t + k as i64 * HOUR_S, location.0, location.1) <= 0.0 {
                        continue;
                    }
                    let at = SolarLead {
                        time_utc: t,
                        lead: k,
                        provider_w_m2: issue.provider_ghi_w_m2[k],
                        ghi_before_w_m2: last_g,
                    };
                    solar_regressors(solar, at, location, options.floor_w_m2, &mut x);
                    target[k].push(&x, g_obs[k]);
                }
            }
        }
    }
    (fit, val)
}

/// The validation score of one candidate.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateScore {
    pub variable: &'static str,
    pub name: &'static str,
    /// RMSE per lead on the validation weeks [K or W/m²].
    pub rmse: Vec<f64>,
    pub mean_rmse: f64,
}

/// What the fit chose and measured.
#[derive(Debug, Clone, PartialEq)]
pub struct MosReport {
    pub scores: Vec<CandidateScore>,
    pub temp_choice: &'static str,
    pub solar_choice: &'static str,
    /// Eligible training issues, and of them the ones fitted (all after the choice).
    pub eligible_issues: usize,
    pub held_out_hours: usize,
    pub season: String,
}

impl MosReport {
    pub fn render(&self) -> String {
        let mut s = format!(
            "post-processing fitted on {} training issues of {} ({} calibration hours and their ±H windows held out)\n",
            self.eligible_issues, self.season, self.held_out_hours
        );
        for c in &self.scores {
            let rmse: Vec<String> = c.rmse.iter().map(|r| format!("{r:.3}")).collect();
            let chosen = if (c.variable == "temp" && c.name == self.temp_choice)
                || (c.variable == "solar" && c.name == self.solar_choice)
            {
                "  <- chosen"
            } else {
                ""
            };
            let _ = writeln!(
                s,
                "  {:<5} {:<36} validation RMSE per lead [{}], mean {:.3}{chosen}",
                c.variable,
                c.name,
                rmse.join(", "),
                c.mean_rmse
            );
        }
        s
    }
}

/// Which issues a design fits on (the others validate).
type InFit<'a> = &'a dyn Fn(i64) -> bool;
/// Per-lead fitting and validation designs of one candidate.
type ToDesigns<'a, F> = &'a dyn Fn(&[F], InFit<'_>) -> (Vec<Design>, Vec<Design>);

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

/// `pp` applied to every issue: the post-processed archive's rows (issue t,
/// valid t + k; the provider's cloud cover kept for reference).
pub fn post_processed_rows(pp: &PostProcessing, issues: &[Issue], location: (f64, f64)) -> Vec<ArchiveRow> {
    let mut out = Vec::with_capacity(issues.len() * pp.horizon());
    for issue in issues {
        let mut temp = issue.provider_temp_c.clone();
        let mut ghi = issue.provider_ghi_w_m2.clone();
        pp.apply(issue.time_utc, location, issue.measured, &mut temp, &mut ghi);
        for k in 0..temp.len() {
            out.push(ArchiveRow {
                issue_time_utc: issue.time_utc,
                valid_time_utc: issue.time_utc + k as i64 * HOUR_S,
                temp_c: temp[k],
                cloud_okta: issue.provider_cloud_okta[k],
                ghi_w_m2: Some(ghi[k]),
            });
        }
    }
    out
}

/// A number as the shortest text that reads back to the same f64 (no
/// negative zero), so the archive holds exactly what the controller computes.
fn exact(x: f64) -> String {
    if x == 0.0 {
        "0".into()
    } else {
        format!("{x}")
    }
}

/// The archive as CSV with [`POST_PROCESSED_HEADER`].
pub fn archive_csv(rows: &[ArchiveRow]) -> String {
    let mut s = String::with_capacity(80 * (rows.len() + 1));
    s.push_str(POST_PROCESSED_HEADER);
    s.push('\n');
    for r in rows {
        let _ = writeln!(
            s,
            "{},{},{},{},{}",
            format_utc(r.issue_time_utc),
            format_utc(r.valid_time_utc),
            exact(r.temp_c),
            exact(r.cloud_okta),
            r.ghi_w_m2.map_or_else(String::new, exact)
        );
    }
    s
}

/// Apply `pp` to the provider archive `provider` for the observations at
/// `observations` and write the result to `out` atomically.
pub fn write_post_processed_archive(
    pp: &PostProcessing,
    location: (f64, f64),
    observations: &Path,
    provider: &Path,
    out: &Path,
) -> Result<(), MosError> {
    let rows = read_observations_csv(observations)?;
    let archive = read_forecast_archive(provider)?;
    let issues = issues(&rows, &archive, location, pp.horizon());
    let text = archive_csv(&post_processed_rows(pp, &issues, location));
    write_file_atomic(out, text.as_bytes()).map_err(|source| MosError::Write {
        path: out.to_path_buf(),
        source,
    })
}

/// A fitted post-processing and the archive it wrote.
#[derive(Debug, Clone)]
pub struct PostProcessedSite {
    pub model: PostProcessing,
    pub report: MosReport,
    /// The post-processed archive ([`POST_PROCESSED_FILE`] in the work directory).
    pub forecasts_path: PathBuf,
}

/// Fit the post-processing for `site` on its training season from the
/// observation file and the provider's archive, and write the
/// post-processed archive of every hour into `work`.
pub fn prepare_post_processing(
    site: &Site,
    observations: &Path,
    provider: &Path,
    work: &Path,
    options: &MosOptions,
) -> Result<PostProcessedSite, MosError> {
    let location = (site.latitude_deg, site.longitude_deg);
    let train = crate::history::training_samples(observations, provider, site, options.horizon)?;
    let held_out = held_out_hours(&train.decision_hours_utc, options)?;
    let rows = read_observations_csv(observations)?;
    let archive = read_forecast_archive(provider)?;
    let all = issues(&rows, &archive, location, options.horizon);
    let (model, report) = fit_post_processing(&all, &site.train_spans, &held_out, location, options)?;
    let forecasts_path = work.join(POST_PROCESSED_FILE);
    let text = archive_csv(&post_processed_rows(&model, &all, location));
    write_file_atomic(&forecasts_path, text.as_bytes()).map_err(|source| MosError::Write {
        path: forecasts_path.clone(),
        source,
    })?;
    Ok(PostProcessedSite {
        model,
        report,
        forecasts_path,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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

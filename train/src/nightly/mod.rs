//! Evaluation with nightly retraining (ARCHITECTURE §8.3): at each local
//! midnight of the evaluation season the forecast post-processing and every
//! set (both calibration designs, and so RMPC's σ) are refitted on the
//! hours a rolling fit at that midnight may see ([`crate::history`]), and
//! the closed loop runs the next day with the new artifacts, as a deployed
//! controller that reloads its artifact each night would.
//!
//! Each night also records the scores of the next day's errors under its
//! sets, so the season's coverage of "each night's set on the next day" is
//! measured, and an adaptive calibration can be replayed over them:
//!
//! **Adaptive θ (after Gibbs & Candès 2021, adaptive conformal inference).**
//! Each set's threshold is scaled, θ_d = s_d · θ_d^cal (all of its lead
//! prefixes alike), and after each day log s_{d+1} = log s_d + γ (m_d − ε),
//! where m_d is the fraction of day d's decision hours whose error fell
//! outside the scaled set. Whatever the data, the average daily miss rate
//! over D days then satisfies |(1/D) Σ m_d − ε| ≤ (log s_max − log s_min + γ) / (γ D)
//! as long as s stays inside [s_min, s_max] (Gibbs & Candès, Prop. 4.1: a
//! long-run frequency, not a per-day probability, and not the β-confidence
//! statement of the calibrated set). The clamp [1/4, 4] keeps every set
//! non-empty; the report counts the days spent at it, where the bound does
//! not hold.
//!
//! A night whose history is too short for the calibration rule keeps the
//! previous night's artifact (the first nights: the frozen artifact fitted
//! on the site file's training season), and the report says so.

use std::path::Path;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::Instant;

use ddrmpc_online::artifact::{Artifact, SvcSet};
use ddrmpc_online::time::{format_utc, HOUR_S};
use serde::Serialize;

use crate::calibrate::CalibrationDesign;
use crate::fit::{clear_sky_units, FitOptions};
use crate::formats::{ArchiveRow, ForecastArchive, FormatError};
use crate::history::{rolling_site, HistoryError, HistoryRule};
use crate::mos::post_processed_archive;
use crate::pipeline::{fit_sequence, Forecaster, PipelineError, Sequence, SiteData};
use crate::samples::{error_samples, SamplesError};
use crate::simulate::data::{eval_weather, DataError, EvalWeather, Location};
use crate::simulate::strategies::{strategies, Strategy, StrategyError};
use crate::site::{Season, Site};
use crate::spec::SpecFile;

mod aci;
pub mod report;

pub use aci::{aci_path, aci_scales, scaled, Aci, Scales, ACI_SCALE_MAX, ACI_SCALE_MIN};
pub use report::{report_markdown, season_coverage, SeasonCoverage};

const DAY_S: i64 = 86_400;
/// How the evaluation retrains.
#[derive(Debug, Clone)]
pub struct NightlyOptions {
    pub rule: HistoryRule,
    /// Adaptive rules replayed over the nights (each one more strategy variant).
    pub aci: Vec<Aci>,
    /// The forecast each night learns on and plans with.
    pub forecaster: Forecaster,
    pub threads: usize,
}

/// The scores of one day's errors under one night's set, relative to its
/// calibrated θ (inside when ≤ 1, or ≤ s under an adaptive scale s).
#[derive(Debug, Clone, Default, Serialize)]
pub struct DayScores {
    pub ambient: Vec<f64>,
    pub solar: Vec<f64>,
    pub clear_sky: Vec<f64>,
}

/// One night's retraining.
#[derive(Debug, Clone)]
pub struct Night {
    /// The midnight (UTC) from which its artifacts decide.
    pub start_utc: i64,
    pub artifact: Arc<Artifact>,
    pub wide: Arc<Artifact>,
    pub spans: Vec<Season>,
    /// `Some(reason)`: this night's fit was refused and the previous artifacts kept.
    pub kept_previous: Option<String>,
    pub fit_s: f64,
    /// The day's weather with this night's forecast.
    pub weather: EvalWeather,
    pub scores: DayScores,
}

/// The midnights of the evaluation (local midnight = the season's start + whole days).
pub fn midnights(eval: &Season, hours: usize) -> Vec<(i64, usize)> {
    let end = eval.start_utc + hours as i64 * HOUR_S;
    let mut out = Vec::new();
    let mut m = eval.start_utc;
    while m < end {
        out.push((m, (((end - m) / HOUR_S) as usize).min(24)));
        m += DAY_S;
    }
    out
}

/// Every span any night of the evaluation may learn from (to import).
pub fn history_import(site: &Site, rule: &HistoryRule, nights: &[(i64, usize)], horizon: usize) -> Vec<Season> {
    let spans: Vec<Season> = nights
        .iter()
        .flat_map(|&(m, _)| rule.spans(m, horizon, site.train.start_utc))
        .collect();
    Season::merge(spans)
}

/// Why the nightly evaluation failed.
#[derive(Debug, thiserror::Error)]
pub enum NightlyError {
    #[error(transparent)]
    History(#[from] HistoryError),
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    #[error("the day's error samples")]
    Samples(#[source] SamplesError),
    #[error(transparent)]
    Weather(#[from] DataError),
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error("night {night}")]
    Night {
        night: String,
        #[source]
        source: Box<NightlyError>,
    },
}

/// The inputs every night shares: the site's data read once for the season.
pub struct NightlyInputs<'a> {
    pub site: &'a Site,
    pub data: &'a SiteData,
    pub spec: &'a SpecFile,
    pub options: &'a FitOptions,
    /// What each night's post-processed archive is named after (nothing is
    /// written: `<work>/night-<j>/forecasts-mos.csv` in the nights' provenance).
    pub work: &'a Path,
    /// The frozen artifacts, kept while the history is too short.
    pub frozen: (Arc<Artifact>, Arc<Artifact>),
}

struct Fitted {
    artifact: Arc<Artifact>,
    wide: Arc<Artifact>,
    spans: Vec<Season>,
    forecasts: ForecastArchive,
}

/// Night `m`'s fit: the fit sequence on the rolling site, both designs.
fn fit_night(inp: &NightlyInputs, opts: &NightlyOptions, m: i64, dir: &Path) -> Result<Fitted, NightlyError> {
    let h = inp.options.horizon;
    let gaps = inp.data.import_report.as_ref().map_or(&[][..], |r| &r.long_gaps[..]);
    let site = rolling_site(inp.site, &opts.rule, m, h, gaps)?;
    let options = FitOptions {
        created_at_utc: Some(m),
        history: Some(opts.rule),
        ..inp.options.clone()
    };
    let what = |design: &str| format!("the night {} ({design})", format_utc(m));
    let seq = Sequence {
        forecaster: opts.forecaster,
        options: &options,
        fits: &[
            (options.calibration, what("the paper's calibration")),
            (CalibrationDesign::Daily, what("daily calibration")),
        ],
        dir,
        write: false,
    };
    let mut fits = fit_sequence(&site, inp.data, inp.spec, &seq)?;
    let wide = Arc::new(fits.fitted.pop().expect("two fits").artifact);
    let artifact = Arc::new(fits.fitted.pop().expect("two fits").artifact);
    Ok(Fitted {
        artifact,
        wide,
        spans: site.train_spans.clone(),
        forecasts: fits.forecasts.archive,
    })
}

/// Relative scores (score / θ) of `w` under `set`.
fn relative_scores(set: &SvcSet, w: &[Vec<f64>]) -> Vec<f64> {
    w.iter().map(|u| set.score(u) / set.theta).collect()
}

fn day_scores(
    inp: &NightlyInputs,
    artifact: &Artifact,
    forecasts: &ForecastArchive,
    day: Season,
) -> Result<DayScores, NightlyError> {
    let h = artifact.horizon;
    let s = match error_samples(&inp.data.observations.rows, forecasts, inp.site, &day, h) {
        Ok(s) => s,
        // A day at the end of the data may hold no complete sample.
        Err(SamplesError::EmptySeason { .. }) => return Ok(DayScores::default()),
        Err(e) => return Err(NightlyError::Samples(e)),
    };
    let mut out = DayScores {
        ambient: relative_scores(&artifact.sets.ambient, &s.ambient),
        solar: relative_scores(&artifact.sets.solar, &s.solar),
        clear_sky: Vec::new(),
    };
    if let Some(cs) = &artifact.sets.solar_clear_sky {
        let r = clear_sky_units(
            &s.solar,
            &s.decision_hours_utc,
            artifact.site.latitude_deg,
            artifact.site.longitude_deg,
            cs.floor_w_m2,
        );
        out.clear_sky = relative_scores(&cs.set, &r);
    }
    Ok(out)
}

/// Every night's result, in night order, computed in parallel on
/// `opts.threads`; `on_night(done, total)` reports progress.
fn nights_in_parallel(
    inp: &NightlyInputs,
    opts: &NightlyOptions,
    nights: &[(i64, usize)],
    location: Location,
    on_night: &mut impl FnMut(usize, usize),
) -> Vec<Result<NightResult, NightlyError>> {
    let archive = &inp.data.provider.rows[..];
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(0);
    let mut slots: Vec<Option<Result<NightResult, NightlyError>>> = (0..nights.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let work = || {
            let mut mine = Vec::new();
            loop {
                let j = next.fetch_add(1, Ordering::Relaxed);
                let Some(&(m, hours)) = nights.get(j) else {
                    break;
                };
                let r = one_night(inp, opts, archive, location, j, m, hours);
                mine.push((j, r));
                done.fetch_add(1, Ordering::Relaxed);
            }
            mine
        };
        let handles: Vec<_> = (0..opts.threads.clamp(1, nights.len().max(1)))
            .map(|_| scope.spawn(work))
            .collect();
        while !handles.iter().all(|h| h.is_finished()) {
            on_night(done.load(Ordering::Relaxed), nights.len());
            std::thread::sleep(std::time::Duration::from_millis(250));
        }
        for h in handles {
            match h.join() {
                Ok(mine) => {
                    for (j, r) in mine {
                        slots[j] = Some(r);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    on_night(nights.len(), nights.len());
    slots.into_iter().map(|s| s.expect("every night was taken")).collect()
}

/// Retrain at every midnight of `nights` (in parallel on `opts.threads`),
/// each night's artifacts deciding its day. `on_night(done, total)` reports progress.
pub fn retrain_nightly(
    inp: &NightlyInputs,
    opts: &NightlyOptions,
    nights: &[(i64, usize)],
    mut on_night: impl FnMut(usize, usize),
) -> Result<Vec<Night>, NightlyError> {
    let location = Location {
        latitude_deg: inp.site.latitude_deg,
        longitude_deg: inp.site.longitude_deg,
    };
    let results = nights_in_parallel(inp, opts, nights, location, &mut on_night);
    // In night order: a refused night keeps the previous night's artifacts.
    let mut out: Vec<Night> = Vec::with_capacity(nights.len());
    // The last night whose fit succeeded.
    let mut previous: Option<usize> = None;
    for (j, result) in results.into_iter().enumerate() {
        let (m, _) = nights[j];
        let (fitted, why, fit_s, weather, scores) = result.map_err(|source| NightlyError::Night {
            night: format_utc(m),
            source: Box::new(source),
        })?;
        let (artifact, wide, spans, kept_previous) = match fitted {
            Some(f) => {
                previous = Some(j);
                (f.artifact, f.wide, f.spans, None)
            }
            None => match previous {
                Some(p) => (out[p].artifact.clone(), out[p].wide.clone(), out[p].spans.clone(), why),
                None => (inp.frozen.0.clone(), inp.frozen.1.clone(), vec![inp.site.train], why),
            },
        };
        out.push(Night {
            start_utc: m,
            artifact,
            wide,
            spans,
            kept_previous,
            fit_s,
            weather,
            scores,
        });
    }
    // Refused nights: their day is decided with the kept artifact's forecast.
    // The kept artifact's post-processing is re-applied for those days only.
    let archive = &inp.data.provider.rows[..];
    for (night, &(m, hours)) in out.iter_mut().zip(nights) {
        if night.kept_previous.is_some() {
            let a = night.artifact.clone();
            let (w, sc) = kept_day(inp, &a, archive, location, m, hours)?;
            night.weather = w;
            night.scores = sc;
        }
    }
    Ok(out)
}

/// The weather and scores of a day decided by a kept artifact: its own
/// post-processing applied to the provider's archive.
fn kept_day(
    inp: &NightlyInputs,
    artifact: &Artifact,
    archive: &[ArchiveRow],
    location: Location,
    m: i64,
    hours: usize,
) -> Result<(EvalWeather, DayScores), NightlyError> {
    let day = Season {
        start_utc: m,
        end_utc: m + hours as i64 * HOUR_S,
    };
    let h = inp.options.horizon;
    let observations = &inp.data.observations.rows;
    match &artifact.post_processing {
        None => Ok((
            eval_weather(observations, archive, location, m, hours, h)?,
            day_scores(inp, artifact, &inp.data.provider, day)?,
        )),
        Some(pp) => {
            let bytes = post_processed_archive(
                pp,
                (location.latitude_deg, location.longitude_deg),
                observations,
                archive,
            );
            let kept = ForecastArchive::in_memory(&inp.work.join(format!("kept-{m}.csv")), &bytes)?;
            let w = eval_weather(observations, &kept.rows, location, m, hours, h)?;
            let sc = day_scores(inp, artifact, &kept, day)?;
            Ok((w, sc))
        }
    }
}

type NightResult = (Option<Fitted>, Option<String>, f64, EvalWeather, DayScores);

/// Night `j` (midnight `m`, `hours` decision hours): fit, and the day's
/// weather and error scores with this night's forecast (a refused night:
/// the provider's, replaced later by the kept artifact's).
fn one_night(
    inp: &NightlyInputs,
    opts: &NightlyOptions,
    archive: &[ArchiveRow],
    location: Location,
    j: usize,
    m: i64,
    hours: usize,
) -> Result<NightResult, NightlyError> {
    let dir = inp.work.join(format!("night-{j:03}"));
    let started = Instant::now();
    let fitted = fit_night(inp, opts, m, &dir);
    let fit_s = started.elapsed().as_secs_f64();
    let day = Season {
        start_utc: m,
        end_utc: m + hours as i64 * HOUR_S,
    };
    let (fitted, why) = match fitted {
        Ok(f) => (Some(f), None),
        Err(e) => (None, Some(crate::errors::error_report(&e))),
    };
    // The day's weather and error scores with this night's forecast
    // (a refused night: the frozen artifact's, replaced below by the previous night's).
    let observations = &inp.data.observations.rows;
    let h = inp.options.horizon;
    let (weather, scores) = match &fitted {
        Some(f) => {
            let w = eval_weather(observations, &f.forecasts.rows, location, m, hours, h)?;
            let sc = day_scores(inp, &f.artifact, &f.forecasts, day)?;
            (w, sc)
        }
        None => (
            eval_weather(observations, archive, location, m, hours, h)?,
            DayScores::default(),
        ),
    };
    Ok((fitted, why, fit_s, weather, scores))
}

/// The season's weather: each day's slice with its night's forecast.
pub fn spliced_weather(nights: &[Night]) -> EvalWeather {
    let h = nights.first().map_or(1, |n| n.weather.horizon);
    let mut w = EvalWeather {
        horizon: h,
        hours_utc: Vec::new(),
        ambient_c: Vec::new(),
        ghi_w_m2: Vec::new(),
        cloud_okta: Vec::new(),
        forecast_ambient_c: Vec::new(),
        forecast_solar_w_m2: Vec::new(),
        true_ambient_c: Vec::new(),
        true_solar_w_m2: Vec::new(),
        complete_sample: Vec::new(),
    };
    for n in nights {
        let d = &n.weather;
        w.hours_utc.extend(&d.hours_utc);
        w.ambient_c.extend(&d.ambient_c);
        w.ghi_w_m2.extend(&d.ghi_w_m2);
        w.cloud_okta.extend(&d.cloud_okta);
        w.forecast_ambient_c.extend(&d.forecast_ambient_c);
        w.forecast_solar_w_m2.extend(&d.forecast_solar_w_m2);
        w.true_ambient_c.extend(&d.true_ambient_c);
        w.true_solar_w_m2.extend(&d.true_solar_w_m2);
        w.complete_sample.extend(&d.complete_sample);
    }
    w
}

/// The named strategies, each switching to its night's artifact at midnight.
pub fn nightly_strategies(names: &[String], nights: &[Night]) -> Result<Vec<Strategy>, StrategyError> {
    let per_night: Vec<Vec<Strategy>> = nights
        .iter()
        .map(|n| strategies(names, &n.artifact, Some(&n.wide)))
        .collect::<Result<_, _>>()?;
    let mut out = per_night[0].clone();
    for (j, s) in out.iter_mut().enumerate() {
        s.switches = per_night
            .iter()
            .zip(nights)
            .map(|(list, n)| (n.start_utc, list[j].artifact.clone()))
            .collect();
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn midnights_cover_the_hours_in_days() {
        let eval = Season {
            start_utc: 5 * HOUR_S,
            end_utc: 5 * HOUR_S + 100 * DAY_S,
        };
        let m = midnights(&eval, 50);
        assert_eq!(
            m,
            vec![(5 * HOUR_S, 24), (5 * HOUR_S + DAY_S, 24), (5 * HOUR_S + 2 * DAY_S, 2)]
        );
    }
}

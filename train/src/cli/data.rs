//! `ddrmpc-train data`: import a site, run the baseline forecaster, build the
//! error samples of both seasons and summarise them: hours, filled hours,
//! per-lead bias and RMSE of the ambient and solar forecasts, night fraction,
//! and the skill per lead of the baseline, smart persistence and the
//! post-processed forecast (fitted on the training season).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::mos::{clear_sky_of_hour, PostProcessing};
use ddrmpc_online::time::{format_utc, HOUR_S};
use serde::Serialize;

use crate::fit::FitOptions;
use crate::forecast::DEFAULT_HORIZON;
use crate::formats::{ForecastArchive, ObservationRow};
use crate::import::FilledHours;
use crate::mos::{post_process, post_processed_archive, POST_PROCESSED_FILE};
use crate::pipeline::{load_site, prepare_site, work_dir};
use crate::samples::{error_samples, lead_skill, ErrorSamples, LeadSkill};
use crate::simulate::metrics::percentile;
use crate::site::Season;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Site file (`data/sites/*.toml`).
    #[arg(long)]
    pub site: PathBuf,
    /// Directory for `observations.csv` and `forecasts.csv`
    /// [default: <system temp dir>/ddrmpc-train-data/<site file stem>].
    #[arg(long)]
    pub work: Option<PathBuf>,
    /// Number of leads H.
    #[arg(long, default_value_t = DEFAULT_HORIZON)]
    pub horizon: usize,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn ser_utc<S: serde::Serializer>(t: &i64, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_str(&format_utc(*t))
}

/// The summary of one season.
#[derive(Debug, Clone, Serialize)]
pub struct SeasonData {
    pub name: &'static str,
    #[serde(serialize_with = "ser_utc")]
    pub start_utc: i64,
    #[serde(serialize_with = "ser_utc")]
    pub end_utc: i64,
    /// Hours in the season.
    pub hours: usize,
    /// Observed (imported) hours in the season.
    pub observed_hours: usize,
    /// Hours whose value was filled, per variable.
    pub filled_hours: FilledHours,
    /// Decision hours with a full error sample.
    pub samples: usize,
    /// Fraction of samples whose solar error is zero at every lead.
    pub night_fraction: f64,
    /// Ambient temperature forecast [K]: bias = mean(forecast − observed).
    pub ambient: LeadSkill,
    /// Solar forecast [W/m²].
    pub solar: LeadSkill,
    /// The skill of each forecaster on this season: the baseline, smart
    /// persistence and the post-processing (filled by `run` of `data`).
    pub forecasters: Vec<ForecasterSkill>,
}

/// Skill of one forecaster per lead on one season.
#[derive(Debug, Clone, Serialize)]
pub struct ForecasterSkill {
    pub name: &'static str,
    pub ambient: LeadSkill,
    /// Over every decision hour (night errors are 0).
    pub solar: LeadSkill,
    /// Solar RMSE over hours whose valid hour has sun (R0 > 0) [W/m²].
    pub solar_rmse_sunlit: Vec<f64>,
    /// 1 % and 5 % quantiles of the solar error (true − forecast) over
    /// those hours: the shortfall a robust plan must cover [W/m²].
    pub solar_shortfall_q01: Vec<f64>,
    pub solar_shortfall_q05: Vec<f64>,
}

/// [`ForecasterSkill`] of `s` at the site `(lat, lon)`.
pub fn forecaster_skill(name: &'static str, s: &ErrorSamples, (lat, lon): (f64, f64)) -> ForecasterSkill {
    let h = s.horizon;
    let sunlit = |k: usize| -> Vec<f64> {
        (0..s.len())
            .filter(|&i| clear_sky_of_hour(s.decision_hours_utc[i] + k as i64 * HOUR_S, lat, lon) > 0.0)
            .map(|i| s.solar[i][k])
            .collect()
    };
    let per_lead: Vec<Vec<f64>> = (0..h).map(sunlit).collect();
    ForecasterSkill {
        name,
        ambient: lead_skill(&s.ambient, h),
        solar: lead_skill(&s.solar, h),
        solar_rmse_sunlit: per_lead
            .iter()
            .map(|w| (w.iter().map(|x| x * x).sum::<f64>() / w.len().max(1) as f64).sqrt())
            .collect(),
        solar_shortfall_q01: per_lead.iter().map(|w| percentile(w, 1.0)).collect(),
        solar_shortfall_q05: per_lead.iter().map(|w| percentile(w, 5.0)).collect(),
    }
}

/// Summarise `season` from its observations and error samples.
pub fn season_data(name: &'static str, season: &Season, rows: &[ObservationRow], s: &ErrorSamples) -> SeasonData {
    let inside: Vec<&ObservationRow> = rows.iter().filter(|r| season.contains(r.time_utc)).collect();
    let count = |f: fn(&ObservationRow) -> bool| inside.iter().filter(|&&r| f(r)).count();
    SeasonData {
        name,
        start_utc: season.start_utc,
        end_utc: season.end_utc,
        hours: season.hours(),
        observed_hours: inside.len(),
        filled_hours: FilledHours {
            temp: count(|r| r.temp_filled),
            cloud: count(|r| r.cloud_filled),
            ghi: count(|r| r.ghi_filled),
        },
        samples: s.len(),
        night_fraction: s.night_fraction(),
        ambient: lead_skill(&s.ambient, s.horizon),
        solar: lead_skill(&s.solar, s.horizon),
        forecasters: Vec::new(),
    }
}

#[derive(Debug, Clone, Serialize)]
struct DataSummary {
    site: String,
    latitude_deg: f64,
    longitude_deg: f64,
    horizon: usize,
    observations: PathBuf,
    forecasts: PathBuf,
    seasons: Vec<SeasonData>,
}

fn render(d: &DataSummary) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "site {} ({:.3}°, {:.3}°), horizon {} h\n  observations {}\n  forecasts    {}",
        d.site,
        d.latitude_deg,
        d.longitude_deg,
        d.horizon,
        d.observations.display(),
        d.forecasts.display()
    );
    for season in &d.seasons {
        let f = season.filled_hours;
        let _ = writeln!(
            s,
            "\n{} season {} .. {}: {} h ({} observed), filled: temperature {} h, cloud {} h, solar {} h",
            season.name,
            format_utc(season.start_utc),
            format_utc(season.end_utc),
            season.hours,
            season.observed_hours,
            f.temp,
            f.cloud,
            f.ghi
        );
        let _ = writeln!(
            s,
            "  {} error samples, night (solar error 0 at all leads): {:.1} %",
            season.samples,
            100.0 * season.night_fraction
        );
        let _ = writeln!(
            s,
            "  {:>4}  {:>13}  {:>13}  {:>17}  {:>17}",
            "lead", "temp bias [K]", "temp RMSE [K]", "solar bias [W/m²]", "solar RMSE [W/m²]"
        );
        let (amb, sol) = (&season.ambient, &season.solar);
        let leads = amb.bias.iter().zip(&amb.rmse).zip(sol.bias.iter().zip(&sol.rmse));
        for (k, ((amb_bias, amb_rmse), (sol_bias, sol_rmse))) in leads.enumerate() {
            let _ = writeln!(
                s,
                "  {k:>4}  {amb_bias:>13.3}  {amb_rmse:>13.3}  {sol_bias:>17.2}  {sol_rmse:>17.2}"
            );
        }
        if !season.forecasters.is_empty() {
            let _ = writeln!(
                s,
                "  skill per lead: temperature RMSE [K]; solar RMSE over sunlit hours, 1 % and 5 % quantiles of true − forecast [W/m²]"
            );
            let _ = writeln!(
                s,
                "  {:<18} {:>4}  {:>9}  {:>10}  {:>8}  {:>8}",
                "forecaster", "lead", "temp RMSE", "solar RMSE", "q01", "q05"
            );
            for f in &season.forecasters {
                for k in 0..f.ambient.rmse.len() {
                    let _ = writeln!(
                        s,
                        "  {:<18} {k:>4}  {:>9.3}  {:>10.1}  {:>8.1}  {:>8.1}",
                        f.name,
                        f.ambient.rmse[k],
                        f.solar_rmse_sunlit[k],
                        f.solar_shortfall_q01[k],
                        f.solar_shortfall_q05[k]
                    );
                }
            }
        }
    }
    s.push_str("\nbias = mean(forecast − observed); RMSE of observed − forecast\n");
    s
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let (site, site_file) = load_site(&args.site)?;
    let work = work_dir(&site, args.work.as_deref());
    let prepared = prepare_site(&site, site_file, &work, args.horizon)?;
    let options = FitOptions {
        horizon: args.horizon,
        ..FitOptions::default()
    };
    let location = (site.latitude_deg, site.longitude_deg);
    let obs = &prepared.observations.rows;
    let smart = ForecastArchive::write(
        &work.join("forecasts-smart-persistence.csv"),
        &post_processed_archive(
            &PostProcessing::smart_persistence(args.horizon, options.clear_sky_floor_w_m2),
            location,
            obs,
            &prepared.provider.rows,
        ),
    )?;
    let mos = post_process(&site, obs, &prepared.provider, &options.mos_options())?;
    let post_processed = ForecastArchive::write(&work.join(POST_PROCESSED_FILE), &mos.archive_csv)?;
    let archives = [
        ("baseline", &prepared.provider),
        ("smart persistence", &smart),
        ("post-processed", &post_processed),
    ];
    let mut seasons = Vec::new();
    for (name, season) in [("train", site.train), ("eval", site.eval)] {
        let mut data = None;
        for (forecaster, archive) in &archives {
            let samples = error_samples(obs, archive, &site, &season, args.horizon)
                .with_context(|| format!("error samples of the {name} season ({forecaster})"))?;
            let d = data.get_or_insert_with(|| season_data(name, &season, obs, &samples));
            d.forecasters.push(forecaster_skill(forecaster, &samples, location));
        }
        seasons.extend(data);
    }
    let summary = DataSummary {
        site: site.name.clone(),
        latitude_deg: site.latitude_deg,
        longitude_deg: site.longitude_deg,
        horizon: args.horizon,
        observations: prepared.observations.file.path.clone(),
        forecasts: prepared.provider.file.path.clone(),
        seasons,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", render(&summary));
        print!("\n{}", mos.report.render());
    }
    Ok(ExitCode::SUCCESS)
}

//! `ddrmpc-train fit`: the nightly retraining job. Imports the site (unless
//! observation and forecast files are given), fits and calibrates both
//! uncertainty sets, and writes the artifact atomically.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use ddrmpc_online::encoding::{encode, validate, write_atomic};
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use crate::calibrate::{self, CalibrationDesign};
use crate::cli::data::{prepare_site, work_dir, SiteData};
use ddrmpc_online::artifact::{Artifact, ModelResidual};

use crate::cli::data::Forecaster;
use crate::fit::{fit, FitInputs, FitOptions, PostProcessed, SetSummary};
use crate::history::{parse_window, rolling_site, spans_text, HistoryRule};
use crate::identify::log::read_log;
use crate::mos::{post_process, write_post_processed_archive, POST_PROCESSED_FILE};
use crate::residual::{fit_model_residual, ResidualOptions};
use crate::site::Site;
use crate::spec::{default_spec_path, GreenhouseSpec};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Calibration {
    /// `--n-calib` hours drawn with the seed, at least 24 h apart.
    Fixed,
    /// One hour every 25 h over the whole season (all hours of day alike).
    Daily,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The site and where its data come from.
    #[command(flatten)]
    pub data: SiteData,
    /// SVC outlier fraction bound ν.
    #[arg(long, default_value_t = 0.05)]
    pub nu: f64,
    /// Training samples kept (seeded subsample of the non-calibration hours).
    #[arg(long, default_value_t = 1000)]
    pub max_train: usize,
    /// Calibration samples for `--calibration fixed`.
    #[arg(long, default_value_t = 45)]
    pub n_calib: usize,
    #[arg(long, value_enum, default_value_t = Calibration::Fixed)]
    pub calibration: Calibration,
    /// Each set holds the next error with probability at least 1 − ε ...
    #[arg(long, default_value_t = 0.05)]
    pub epsilon: f64,
    /// ... with confidence at least 1 − β over the calibration draw.
    #[arg(long, default_value_t = 0.10)]
    pub beta: f64,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Prediction horizon H [h].
    #[arg(long, default_value_t = 5)]
    pub horizon: usize,
    /// Creation time to record (`YYYY-MM-DDTHH:MM:SSZ`) [default: the last observation hour].
    #[arg(long)]
    pub created_at: Option<String>,
    /// Greenhouse spec [default: data/greenhouse.toml].
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// The forecast the sets are learned on: the provider's archive as it is,
    /// or post-processed with the previous hour's measurements (fitted on the
    /// training season and carried in the artifact).
    #[arg(long, value_enum, default_value_t = Forecaster::Mos)]
    pub forecaster: Forecaster,
    /// Also fit context-conditioned solar sets, one per regime (dark; sun with
    /// a clear forecast; sun with a cloudy forecast), for mode `ddrmpc-regime`.
    #[arg(long)]
    pub regimes: bool,
    /// Also solve each training QP with clarabel and print how far SMO is from it.
    #[arg(long)]
    pub check_solver: bool,
    /// A rolling fit: train on the hours observed up to this time
    /// (`YYYY-MM-DDTHH:MM:SSZ`, on the hour) by the history rule of
    /// `--window` / `--prior-years`, instead of the site file's training season.
    #[arg(long)]
    pub until: Option<String>,
    /// Rolling fit: the recent window before `--until` (`60d`), or `all`
    /// (every hour from the start of the site file's training season).
    #[arg(long, default_value = "60d", requires = "until")]
    pub window: String,
    /// Rolling fit: also the same calendar weeks of this many earlier years.
    #[arg(long, default_value_t = 0, requires = "until")]
    pub prior_years: u32,
    /// Rolling fit: length of each earlier year's window, centred on the same date.
    #[arg(long, default_value = "60d", requires = "until")]
    pub prior_window: String,
    /// A greenhouse log (`identify`'s format): bound the model's own error
    /// by its residuals, calibrated like the sets, and make the robust modes
    /// keep it (ARCHITECTURE §4.8). With a spec identified on this log, only
    /// its held-out hours are used.
    #[arg(long)]
    pub model_log: Option<PathBuf>,
    /// Artifact to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
}

/// The model residual of `artifact` on the log at `path` (the spec's
/// identification decides which hours are out of sample), and its summary line.
fn model_residual(
    artifact: &Artifact,
    path: &Path,
    spec: &Path,
    options: &FitOptions,
) -> anyhow::Result<(ModelResidual, String)> {
    let log = read_log(path)?;
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let spec = GreenhouseSpec::load(spec)?;
    let opts = ResidualOptions {
        epsilon: options.epsilon,
        beta: options.beta,
        seed: options.seed,
        ..ResidualOptions::default()
    };
    let r = fit_model_residual(artifact, &log, &bytes, spec.identification.as_ref(), &opts)?;
    let raise: Vec<String> = r.floor_raise_k.iter().map(|d| format!("{d:.3}")).collect();
    let line = format!(
        "model residual: θ = {:.4} (k* = {} of {}; σ from {} hours), floor raise δ_k = [{}] K",
        r.theta,
        r.order_statistic_k,
        r.calibration_scores.len(),
        r.n_shape,
        raise.join(", ")
    );
    Ok((r, line))
}

/// A rolling fit's time and history rule, from the arguments.
pub fn rolling_args(args: &Args) -> anyhow::Result<Option<(i64, HistoryRule)>> {
    let Some(text) = &args.until else {
        return Ok(None);
    };
    let until = parse_utc(text).with_context(|| format!("--until {text:?}"))?;
    if until % HOUR_S != 0 {
        anyhow::bail!("--until {text:?}: must be on the hour");
    }
    let recent = parse_window(&args.window)?;
    let prior = if args.prior_years > 0 {
        parse_window(&args.prior_window)?.ok_or_else(|| anyhow::anyhow!("--prior-window must be a number of days"))?
    } else {
        0
    };
    Ok(Some((until, HistoryRule::new(recent, args.prior_years, prior)?)))
}

/// What a fit wrote and what its sets are about.
pub struct FitDone {
    pub artifact: Artifact,
    pub bytes: usize,
    /// The site as trained: the rolling spans for a rolling fit.
    pub site: Site,
    pub observations: PathBuf,
    /// The archive the sets are about (post-processed unless `--forecaster baseline`).
    pub forecasts: PathBuf,
    pub rolling: Option<(i64, HistoryRule)>,
    /// Decision hours the sets were learned from (training and calibration).
    pub samples: usize,
    /// One line per set (SV counts, θ, k*, SMO).
    pub summary: String,
}

/// Observation and forecast files for `site`: the given ones, or imported and
/// forecast into the work directory.
pub fn site_inputs(
    site: &Site,
    observations: Option<&Path>,
    forecasts: Option<&Path>,
    work: Option<&Path>,
    horizon: usize,
) -> anyhow::Result<(PathBuf, PathBuf)> {
    if let (Some(o), Some(f)) = (observations, forecasts) {
        return Ok((o.to_path_buf(), f.to_path_buf()));
    }
    let prepared = prepare_site(site, &work_dir(site, work), horizon)?;
    Ok((prepared.observations_path, prepared.forecasts_path))
}

/// The archive an artifact's sets are about: the provider's archive, or, for
/// an artifact with a post-processing, that post-processing applied to it
/// (written to `work/forecasts-mos.csv`).
pub fn artifact_forecasts(
    artifact: &Artifact,
    site: &Site,
    observations: &Path,
    provider: &Path,
    work: &Path,
) -> anyhow::Result<PathBuf> {
    let Some(pp) = &artifact.post_processing else {
        return Ok(provider.to_path_buf());
    };
    std::fs::create_dir_all(work).with_context(|| format!("creating work directory {}", work.display()))?;
    let out = work.join(POST_PROCESSED_FILE);
    write_post_processed_archive(
        pp,
        (site.latitude_deg, site.longitude_deg),
        observations,
        provider,
        &out,
    )
    .context("applying the artifact's post-processing to the provider's forecasts")?;
    Ok(out)
}

fn summary_line(s: &SetSummary) -> String {
    format!(
        "{:<8} N_train {:>5}  SV {:>4}  BSV {:>4}  outliers {:>4}  theta {:>12.6}  (k* = {} of {} calibration scores; theta_train {:.6}; SMO {} iterations, KKT gap {:.1e})",
        s.name,
        s.n_train,
        s.n_sv,
        s.n_bsv,
        s.n_outliers,
        s.theta,
        s.order_statistic_k,
        s.n_calib,
        s.theta_train,
        s.smo_iterations,
        s.kkt_gap
    ) + &s.clarabel_rel_diff.map_or(String::new(), |d| format!("; SMO vs clarabel objective rel. diff {d:.1e}"))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let done = fit_to_file(&args)?;
    let a = &done.artifact;
    let site = &done.site;
    println!(
        "site {}: {} training samples, seed {}",
        site.name, done.samples, args.seed
    );
    if let Some((until, rule)) = &done.rolling {
        println!(
            "rolling fit up to {}: history {rule}; spans {}",
            format_utc(*until),
            spans_text(&site.train_spans)
        );
    }
    print!("{}", done.summary);
    for (name, s) in [("ambient", &a.sets.ambient), ("solar", &a.sets.solar)] {
        println!(
            "{}",
            calibrate::guarantee_statement(name, s.n_calib, s.order_statistic_k, s.epsilon, s.beta)
        );
    }
    println!(
        "{}",
        calibrate::joint_guarantee_statement(
            a.sets.ambient.epsilon,
            a.sets.solar.epsilon,
            a.sets.ambient.beta,
            a.sets.solar.beta
        )
    );
    println!("wrote {} ({} bytes)", args.output.display(), done.bytes);
    eprintln!("fit took {:.2} s", started.elapsed().as_secs_f64());
    Ok(ExitCode::SUCCESS)
}

/// Fit as `args` say and write the artifact to `args.output` atomically.
pub fn fit_to_file(args: &Args) -> anyhow::Result<FitDone> {
    let site = Site::load(&args.data.site)?;
    let rolling = rolling_args(args)?;
    let created_at_utc = match (&args.created_at, &rolling) {
        (Some(text), _) => Some(parse_utc(text).with_context(|| format!("--created-at {text:?}"))?),
        (None, Some((until, _))) => Some(*until),
        (None, None) => None,
    };
    let options = FitOptions {
        nu: args.nu,
        max_train: args.max_train,
        calibration: match args.calibration {
            Calibration::Fixed => CalibrationDesign::Fixed(args.n_calib),
            Calibration::Daily => CalibrationDesign::Daily,
        },
        epsilon: args.epsilon,
        beta: args.beta,
        seed: args.seed,
        horizon: args.horizon,
        created_at_utc,
        check_solver: args.check_solver,
        regimes: args.regimes,
        history: rolling.map(|(_, rule)| rule),
        ..FitOptions::default()
    };
    options.check()?;
    let (site, observations, forecasts) = match &rolling {
        None => {
            let (o, f) = site_inputs(
                &site,
                args.data.observations.as_deref(),
                args.data.forecasts.as_deref(),
                args.data.work.as_deref(),
                args.horizon,
            )?;
            (site, o, f)
        }
        Some((until, rule)) => {
            let spans = rule.spans(*until, args.horizon, site.train.start_utc);
            let wide = site.with_train_spans(if spans.is_empty() { vec![site.train] } else { spans });
            let (o, f, gaps) = match (args.data.observations.as_deref(), args.data.forecasts.as_deref()) {
                (Some(o), Some(f)) => (o.to_path_buf(), f.to_path_buf(), Vec::new()),
                _ => {
                    let p = prepare_site(&wide, &work_dir(&site, args.data.work.as_deref()), args.horizon)?;
                    (p.observations_path, p.forecasts_path, p.import_report.long_gaps)
                }
            };
            (rolling_site(&site, rule, *until, args.horizon, &gaps)?, o, f)
        }
    };
    let (forecasts, post_processing) = match args.forecaster {
        Forecaster::Baseline => (forecasts, None),
        Forecaster::Mos => {
            let work = work_dir(&site, args.data.work.as_deref());
            let pp = post_process(&site, &observations, &forecasts, &work, &options)?;
            eprint!("{}", pp.report.render());
            (
                pp.forecasts_path,
                Some(PostProcessed {
                    model: pp.model,
                    provider_forecasts: forecasts,
                }),
            )
        }
    };
    let inputs = FitInputs {
        observations,
        forecasts,
        spec: args.spec.clone().unwrap_or_else(default_spec_path),
        post_processing,
    };
    let sets_forecasts = inputs.forecasts.clone();
    let fitted = fit(&site, &inputs, &options).with_context(|| match &rolling {
        Some((until, rule)) => format!(
            "fitting site {} on history {rule} up to {} (spans {})",
            args.data.site.display(),
            format_utc(*until),
            spans_text(&site.train_spans)
        ),
        None => format!("fitting site {}", args.data.site.display()),
    })?;
    let mut fitted = fitted;
    let mut residual_line = None;
    if let Some(path) = &args.model_log {
        let (residual, line) = model_residual(&fitted.artifact, path, &inputs.spec, &options)?;
        fitted.artifact.model_residual = Some(residual);
        residual_line = Some(line);
    }
    validate(&fitted.artifact).context("the fitted artifact does not validate")?;
    let bytes = encode(&fitted.artifact);
    write_atomic(&args.output, &bytes).with_context(|| format!("writing {}", args.output.display()))?;
    let mut summary = String::new();
    for s in [&fitted.ambient, &fitted.solar, &fitted.solar_clear_sky] {
        summary.push_str(&summary_line(s));
        summary.push('\n');
    }
    for (g, s) in &fitted.regimes {
        match s {
            Ok(s) => summary.push_str(&summary_line(s)),
            Err(why) => summary.push_str(&format!("solar regime {}: pooled clear-sky set ({why})", g.name())),
        }
        summary.push('\n');
    }
    if let Some(line) = residual_line {
        summary.push_str(&line);
        summary.push('\n');
    }
    Ok(FitDone {
        samples: fitted.samples,
        artifact: fitted.artifact,
        bytes: bytes.len(),
        site,
        observations: inputs.observations,
        forecasts: sets_forecasts,
        rolling,
        summary,
    })
}

//! `ddrmpc-train fit`: the nightly retraining job. Imports the site (unless
//! observation and forecast files are given), fits and calibrates both
//! uncertainty sets, and writes the artifact atomically.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

use anyhow::Context;
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use crate::calibrate::{self, CalibrationDesign};
use crate::cli::args::{HistoryArgs, SiteData};
use crate::cli::UsageError;
use crate::fit::FitOptions;
use crate::history::{spans_text, HistoryRule};
use crate::pipeline::{fit_to_file, FitJob, Forecaster};
use crate::spec::default_spec_path;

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
    /// Rolling fit: the history before `--until`.
    #[command(flatten)]
    pub history: HistoryArgs,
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

/// A rolling fit's time and history rule, from the arguments.
pub fn rolling_args(args: &Args) -> anyhow::Result<Option<(i64, HistoryRule)>> {
    let Some(text) = &args.until else {
        if let Some(flag) = args.history.given() {
            return Err(UsageError(format!("{flag} is the history of a rolling fit and needs --until")).into());
        }
        return Ok(None);
    };
    let until = parse_utc(text).with_context(|| format!("--until {text:?}"))?;
    if until % HOUR_S != 0 {
        anyhow::bail!("--until {text:?}: must be on the hour");
    }
    Ok(Some((until, args.history.rule()?)))
}

/// The fit `args` ask for.
pub fn job(args: &Args) -> anyhow::Result<FitJob> {
    let created_at_utc = match &args.created_at {
        Some(text) => Some(parse_utc(text).with_context(|| format!("--created-at {text:?}"))?),
        None => None,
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
        ..FitOptions::default()
    };
    Ok(FitJob {
        files: args.data.files(),
        options,
        rolling: rolling_args(args)?,
        forecaster: args.forecaster,
        spec: args.spec.clone().unwrap_or_else(default_spec_path),
        model_log: args.model_log.clone(),
        output: args.output.clone(),
    })
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let done = fit_to_file(&job(&args)?)?;
    if let Some(report) = &done.post_processing_report {
        eprint!("{report}");
    }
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

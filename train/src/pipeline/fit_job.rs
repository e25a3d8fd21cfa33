//! One fit from a site to an artifact on file: the training season's or a
//! rolling history's samples, the post-processing, both sets, the model's
//! own error bound when a greenhouse log is given, then [`save`].

use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::{Artifact, ModelResidual};
use ddrmpc_online::encoding::save;
use ddrmpc_online::time::format_utc;

use super::{
    fit_sequence, load_site, prepare_site, site_inputs, work_dir, Forecaster, PipelineError, Sequence, SiteData,
};
use crate::fit::{FitOptions, SetSummary};
use crate::formats::log::parse_log;
use crate::formats::{FileRecord, ForecastArchive};
use crate::history::{rolling_site, spans_text, HistoryRule};
use crate::residual::{fit_model_residual, ResidualOptions};
use crate::site::Site;
use crate::spec::SpecFile;

/// A site file and where its data come from: the given observation and
/// forecast files, or imported and forecast into the work directory.
#[derive(Debug, Clone)]
pub struct SiteFiles {
    pub site: PathBuf,
    pub observations: Option<PathBuf>,
    pub forecasts: Option<PathBuf>,
    /// [default: [`work_dir`]].
    pub work: Option<PathBuf>,
}

/// What to fit and where to write it.
#[derive(Debug, Clone)]
pub struct FitJob {
    pub files: SiteFiles,
    /// `history` is taken from `rolling`; an unset `created_at_utc` is the
    /// rolling fit's time (else the last observation hour).
    pub options: FitOptions,
    /// A rolling fit: train on the hours up to this time by this rule,
    /// instead of the site file's training season.
    pub rolling: Option<(i64, HistoryRule)>,
    pub forecaster: Forecaster,
    pub spec: PathBuf,
    /// A greenhouse log: bound the model's own error (ARCHITECTURE §4.8).
    pub model_log: Option<PathBuf>,
    pub output: PathBuf,
}

/// What a fit wrote and what its sets are about.
pub struct FitDone {
    pub artifact: Artifact,
    pub bytes: usize,
    /// The site as trained: the rolling spans for a rolling fit.
    pub site: Site,
    /// The site's data as the fit read it.
    pub data: SiteData,
    /// The archive the sets are about (post-processed unless `Forecaster::Baseline`).
    pub forecasts: ForecastArchive,
    pub rolling: Option<(i64, HistoryRule)>,
    /// Decision hours the sets were learned from (training and calibration).
    pub samples: usize,
    /// How the post-processing was chosen (with `Forecaster::Mos`).
    pub post_processing_report: Option<String>,
    /// One line per set (SV counts, θ, k*, SMO), and the model residual's.
    pub summary: String,
}

/// The model residual of `artifact` on the log at `path` (the spec's
/// identification decides which hours are out of sample), and its summary line.
fn model_residual(
    artifact: &Artifact,
    path: &Path,
    spec: &SpecFile,
    options: &FitOptions,
) -> Result<(ModelResidual, String), PipelineError> {
    let read_error = |source| PipelineError::ReadLog {
        path: path.to_path_buf(),
        source,
    };
    let bytes = std::fs::read(path).map_err(read_error)?;
    let log = parse_log(path, &bytes)?;
    let spec = &spec.spec;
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

/// The site as trained and its data: the site file's training season, or
/// for a rolling fit the spans of its history rule (imported over every
/// span, then clipped to the import's long gaps).
fn training_site(
    job: &FitJob,
    site: Site,
    site_file: FileRecord,
    horizon: usize,
) -> Result<(Site, SiteData), PipelineError> {
    let files = &job.files;
    let (obs, fc) = (files.observations.as_deref(), files.forecasts.as_deref());
    let Some((until, rule)) = &job.rolling else {
        let data = site_inputs(&site, site_file, obs, fc, files.work.as_deref(), horizon)?;
        return Ok((site, data));
    };
    let spans = rule.spans(*until, horizon, site.train.start_utc);
    let wide = site.with_train_spans(if spans.is_empty() { vec![site.train] } else { spans });
    let data = match (obs, fc) {
        (Some(_), Some(_)) => site_inputs(&site, site_file, obs, fc, None, horizon)?,
        _ => prepare_site(&wide, site_file, &work_dir(&site, files.work.as_deref()), horizon)?,
    };
    let gaps = data.import_report.as_ref().map_or(&[][..], |r| &r.long_gaps[..]);
    Ok((rolling_site(&site, rule, *until, horizon, gaps)?, data))
}

/// The summary lines of a fit: one per set, and the model residual's.
fn summary_text(fitted: &crate::fit::Fitted, residual_line: Option<String>) -> String {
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
    summary
}

/// Fit as `job` says and write the artifact to `job.output` atomically.
pub fn fit_to_file(job: &FitJob) -> Result<FitDone, PipelineError> {
    let files = &job.files;
    let (site, site_file) = load_site(&files.site)?;
    let rolling = job.rolling;
    let options = FitOptions {
        history: rolling.map(|(_, rule)| rule),
        created_at_utc: job.options.created_at_utc.or(rolling.map(|(until, _)| until)),
        ..job.options.clone()
    };
    options.check().map_err(PipelineError::Options)?;
    let work = work_dir(&site, files.work.as_deref());
    let (site, data) = training_site(job, site, site_file, options.horizon)?;
    let spec = SpecFile::read(&job.spec)?;
    let what = match &rolling {
        Some((until, rule)) => format!(
            "site {} on history {rule} up to {} (spans {})",
            files.site.display(),
            format_utc(*until),
            spans_text(&site.train_spans)
        ),
        None => format!("site {}", files.site.display()),
    };
    let seq = Sequence {
        forecaster: job.forecaster,
        options: &options,
        fits: &[(options.calibration, what)],
        dir: &work,
        write: true,
    };
    let mut fits = fit_sequence(&site, &data, &spec, &seq)?;
    let mut fitted = fits.fitted.pop().expect("one fit");
    let mut residual_line = None;
    if let Some(path) = &job.model_log {
        let (residual, line) = model_residual(&fitted.artifact, path, &spec, &options)?;
        fitted.artifact.model_residual = Some(residual);
        residual_line = Some(line);
    }
    let bytes = save(&job.output, &fitted.artifact)?;
    Ok(FitDone {
        samples: fitted.samples,
        summary: summary_text(&fitted, residual_line),
        artifact: fitted.artifact,
        bytes,
        site,
        data,
        forecasts: fits.forecasts.archive,
        rolling,
        post_processing_report: fits.forecasts.report.map(|r| r.render()),
    })
}

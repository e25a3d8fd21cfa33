//! The offline pipeline the commands share, as a library: a site's weather
//! files → hourly observations and the provider's forecast archive in
//! memory ([`prepare_site`], [`site_inputs`]: a [`SiteData`], each file read
//! or written once), → the fit sequence (the forecaster, then one fit per
//! calibration design: [`fit_sequence`], the one path of `fit`, `run`,
//! `retrain` and the nightly evaluation), → a fitted, validated artifact on
//! file ([`fit_to_file`]); and the archive an existing artifact's sets are
//! about ([`artifact_forecasts`]). Paths appear here and in `cli/` only: the
//! stages take and return values. `cli/` maps arguments onto these and
//! prints; the benches and tests call them directly.
//!
//! Every failure is a [`PipelineError`] naming the step and the file; the
//! step's own error (an import, a forecast, a fit, …) is its source.

use std::path::PathBuf;

use ddrmpc_online::encoding::SaveError;

use crate::fit::FitError;
use crate::forecast::ForecastError;
use crate::formats::log::LogError;
use crate::formats::FormatError;
use crate::history::HistoryError;
use crate::import::ImportError;
use crate::mos::MosError;
use crate::residual::ResidualError;
use crate::site::SiteError;
use crate::spec::SpecError;

mod fit_job;
mod inputs;
mod sequence;

pub use fit_job::{fit_to_file, FitDone, FitJob, SiteFiles};
pub use inputs::{
    artifact_forecasts, artifact_inputs, load_site, prepare_site, site_inputs, work_dir, Forecaster, SiteData,
};
pub use sequence::{fit_sequence, Fits, Sequence, TrainingForecasts};

/// Why a step of the pipeline failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error(transparent)]
    Site(#[from] SiteError),
    #[error("creating work directory {path}")]
    WorkDir {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("importing site {path}")]
    Import {
        path: PathBuf,
        #[source]
        source: ImportError,
    },
    #[error(transparent)]
    Format(#[from] FormatError),
    #[error("forecasting from {path}")]
    Forecast {
        path: PathBuf,
        #[source]
        source: ForecastError,
    },
    #[error(transparent)]
    PostProcessing(#[from] MosError),
    #[error(transparent)]
    History(#[from] HistoryError),
    #[error("fit options")]
    Options(#[source] FitError),
    /// `what` says which fit: the site, and the history for a rolling fit.
    #[error("fitting {what}")]
    Fit {
        what: String,
        #[source]
        source: FitError,
    },
    #[error(transparent)]
    Spec(#[from] SpecError),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("reading {path}")]
    ReadLog {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error(transparent)]
    Residual(#[from] ResidualError),
    #[error(transparent)]
    Save(#[from] SaveError),
}

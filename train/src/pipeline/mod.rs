//! The offline pipeline the commands share, as a library: a site's weather
//! files → hourly observations and the provider's forecast archive
//! ([`prepare_site`]), → the archive an artifact's sets are about
//! ([`artifact_forecasts`]), → a fitted, validated artifact on file
//! ([`fit_to_file`]). `cli/` only maps arguments onto these and prints; the
//! benches and tests call them directly.
//!
//! Every failure is a [`PipelineError`] naming the step and the file; the
//! step's own error (an import, a forecast, a fit, …) is its source.

use std::path::PathBuf;

use ddrmpc_online::encoding::SaveError;

use crate::fit::FitError;
use crate::forecast::ForecastError;
use crate::history::HistoryError;
use crate::identify::log::LogError;
use crate::import::ImportError;
use crate::mos::MosError;
use crate::observations::ObservationsError;
use crate::residual::ResidualError;
use crate::site::SiteError;
use crate::spec::SpecError;

mod fit_job;
mod inputs;

pub use fit_job::{fit_to_file, FitDone, FitJob, SiteFiles};
pub use inputs::{artifact_forecasts, prepare_site, site_inputs, work_dir, Forecaster, PreparedSite};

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
    Observations(#[from] ObservationsError),
    #[error("forecasting from {path}")]
    Forecast {
        path: PathBuf,
        #[source]
        source: ForecastError,
    },
    #[error(transparent)]
    PostProcessing(#[from] MosError),
    #[error("applying the artifact's post-processing to the provider's forecasts {path}")]
    ApplyPostProcessing {
        path: PathBuf,
        #[source]
        source: MosError,
    },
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

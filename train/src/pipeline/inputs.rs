//! The files a fit, an audit or a simulation reads: observations and the
//! provider's archive (imported and forecast into a work directory unless
//! given), and the archive an artifact's sets are about.

use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::Artifact;

use super::PipelineError;
use crate::forecast::{forecast_observations, write_forecast_csv};
use crate::import::{import_site, ImportOptions, ImportReport};
use crate::mos::{write_post_processed_archive, POST_PROCESSED_FILE};
use crate::observations::{write_observations_csv, ObservationRow};
use crate::site::Site;

/// Which forecast the sets are learned on and the controllers plan with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Forecaster {
    /// The provider's archive as it is (the baseline forecaster, or `--forecasts`).
    Baseline,
    /// The provider's archive post-processed per lead with the previous
    /// hour's measurements (model output statistics, fitted on the training season).
    Mos,
}

/// A site's observation file and baseline archive, written to a work directory.
#[derive(Debug, Clone)]
pub struct PreparedSite {
    pub observations_path: PathBuf,
    pub forecasts_path: PathBuf,
    pub observations: Vec<ObservationRow>,
    pub import_report: ImportReport,
}

fn create_work_dir(work: &Path) -> Result<(), PipelineError> {
    std::fs::create_dir_all(work).map_err(|source| PipelineError::WorkDir {
        path: work.to_path_buf(),
        source,
    })
}

/// Import `site` into `work/observations.csv` and forecast it into `work/forecasts.csv`.
pub fn prepare_site(site: &Site, work: &Path, horizon: usize) -> Result<PreparedSite, PipelineError> {
    create_work_dir(work)?;
    let (observations, import_report) =
        import_site(site, ImportOptions::default()).map_err(|source| PipelineError::Import {
            path: site.path.clone(),
            source,
        })?;
    let observations_path = work.join("observations.csv");
    write_observations_csv(&observations_path, &observations)?;
    let forecast_error = |source| PipelineError::Forecast {
        path: observations_path.clone(),
        source,
    };
    let forecasts = forecast_observations(&observations, horizon).map_err(forecast_error)?;
    let forecasts_path = work.join("forecasts.csv");
    write_forecast_csv(&forecasts_path, &forecasts).map_err(forecast_error)?;
    Ok(PreparedSite {
        observations_path,
        forecasts_path,
        observations,
        import_report,
    })
}

/// The given work directory, or <system temp dir>/ddrmpc-train-data/<site file stem>.
pub fn work_dir(site: &Site, work: Option<&Path>) -> PathBuf {
    work.map(Path::to_path_buf).unwrap_or_else(|| {
        let stem = site
            .path
            .file_stem()
            .map_or_else(|| "site".to_string(), |s| s.to_string_lossy().into_owned());
        std::env::temp_dir().join("ddrmpc-train-data").join(stem)
    })
}

/// Observation and forecast files for `site`: the given ones, or imported and
/// forecast into the work directory.
pub fn site_inputs(
    site: &Site,
    observations: Option<&Path>,
    forecasts: Option<&Path>,
    work: Option<&Path>,
    horizon: usize,
) -> Result<(PathBuf, PathBuf), PipelineError> {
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
) -> Result<PathBuf, PipelineError> {
    let Some(pp) = &artifact.post_processing else {
        return Ok(provider.to_path_buf());
    };
    create_work_dir(work)?;
    let out = work.join(POST_PROCESSED_FILE);
    write_post_processed_archive(
        pp,
        (site.latitude_deg, site.longitude_deg),
        observations,
        provider,
        &out,
    )
    .map_err(|source| PipelineError::ApplyPostProcessing {
        path: provider.to_path_buf(),
        source,
    })?;
    Ok(out)
}

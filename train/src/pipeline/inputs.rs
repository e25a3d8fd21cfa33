//! What a fit, an audit or a simulation works on, in memory: the site, its
//! observations and the provider's archive (imported and forecast into a
//! work directory unless given as files), each with the record of its file,
//! and the archive an artifact's sets are about.

use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::Artifact;

use super::PipelineError;
use crate::forecast::{forecast_csv, forecast_observations};
use crate::formats::{FileRecord, ForecastArchive, Observations};
use crate::import::{import_site, ImportOptions, ImportReport};
use crate::mos::{post_processed_archive, POST_PROCESSED_FILE};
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

/// A site file, read once, and its record.
pub fn load_site(path: &Path) -> Result<(Site, FileRecord), PipelineError> {
    Ok(Site::load_recorded(path)?)
}

/// A site's data in memory: each file read or written once.
#[derive(Debug, Clone)]
pub struct SiteData {
    /// The site file's record.
    pub site_file: FileRecord,
    /// The raw weather and irradiance files of the site, in its order.
    pub weather_files: Vec<FileRecord>,
    pub observations: Observations,
    /// The provider's forecast archive.
    pub provider: ForecastArchive,
    /// The import's report (`None` when the observations were given as a file).
    pub import_report: Option<ImportReport>,
}

fn create_work_dir(work: &Path) -> Result<(), PipelineError> {
    std::fs::create_dir_all(work).map_err(|source| PipelineError::WorkDir {
        path: work.to_path_buf(),
        source,
    })
}

/// Import `site` into `work/observations.csv` and forecast it into
/// `work/forecasts.csv`; the values are what the files hold.
pub fn prepare_site(
    site: &Site,
    site_file: FileRecord,
    work: &Path,
    horizon: usize,
) -> Result<SiteData, PipelineError> {
    create_work_dir(work)?;
    let (rows, import_report, weather_files) =
        import_site(site, ImportOptions::default()).map_err(|source| PipelineError::Import {
            path: site.path.clone(),
            source,
        })?;
    let observations = Observations::write(&work.join("observations.csv"), rows)?;
    let forecast_error = |source| PipelineError::Forecast {
        path: observations.file.path.clone(),
        source,
    };
    let forecasts = forecast_observations(&observations.rows, horizon).map_err(forecast_error)?;
    let provider = ForecastArchive::write(&work.join("forecasts.csv"), forecast_csv(&forecasts).as_bytes())?;
    Ok(SiteData {
        site_file,
        weather_files,
        observations,
        provider,
        import_report: Some(import_report),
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

/// The records of the site's raw weather files, each read once (a fit
/// records them when the observations are given as a file).
fn weather_records(site: &Site) -> Result<Vec<FileRecord>, PipelineError> {
    let irradiance = site.irradiance.iter().flat_map(|i| i.files.iter());
    site.weather
        .files
        .iter()
        .chain(irradiance)
        .map(|p| Ok(FileRecord::read(p)?.1))
        .collect()
}

/// The data of `site`: the given observation and forecast files, or
/// imported and forecast into the work directory.
pub fn site_inputs(
    site: &Site,
    site_file: FileRecord,
    observations: Option<&Path>,
    forecasts: Option<&Path>,
    work: Option<&Path>,
    horizon: usize,
) -> Result<SiteData, PipelineError> {
    if let (Some(o), Some(f)) = (observations, forecasts) {
        return Ok(SiteData {
            site_file,
            weather_files: weather_records(site)?,
            observations: Observations::read(o)?,
            provider: ForecastArchive::read(f)?,
            import_report: None,
        });
    }
    prepare_site(site, site_file, &work_dir(site, work), horizon)
}

/// The archive an artifact's sets are about: the provider's archive, or, for
/// an artifact with a post-processing, that post-processing applied to it
/// (written to `work/forecasts-mos.csv`).
pub fn artifact_forecasts(
    artifact: &Artifact,
    site: &Site,
    data: &SiteData,
    work: &Path,
) -> Result<ForecastArchive, PipelineError> {
    let Some(pp) = &artifact.post_processing else {
        return Ok(data.provider.clone());
    };
    create_work_dir(work)?;
    let bytes = post_processed_archive(
        pp,
        (site.latitude_deg, site.longitude_deg),
        &data.observations.rows,
        &data.provider.rows,
    );
    Ok(ForecastArchive::write(&work.join(POST_PROCESSED_FILE), &bytes)?)
}

/// An existing artifact's inputs, as `audit` and `simulate` take them: the
/// site of `files` (with `recorded_spans`, a rolling artifact's site
/// trains on the spans it recorded), its data, and the archive the
/// artifact's sets are about ([`artifact_forecasts`]).
pub fn artifact_inputs(
    artifact: &Artifact,
    files: &super::SiteFiles,
    recorded_spans: bool,
) -> Result<(Site, SiteData, ForecastArchive), PipelineError> {
    let (site, site_file) = load_site(&files.site)?;
    let site = match crate::history::recorded_spans(artifact) {
        Some(spans) if recorded_spans && !spans.is_empty() => site.with_train_spans(spans),
        _ => site,
    };
    let data = site_inputs(
        &site,
        site_file,
        files.observations.as_deref(),
        files.forecasts.as_deref(),
        files.work.as_deref(),
        artifact.horizon,
    )?;
    // An artifact with a post-processing is about the post-processed
    // forecast: apply it to the provider's archive, as the controller does.
    let forecasts = artifact_forecasts(artifact, &site, &data, &work_dir(&site, files.work.as_deref()))?;
    Ok((site, data, forecasts))
}

//! The fit sequence, written once: the forecaster (the provider's archive,
//! or its post-processing fitted on the training season), then one fit per
//! calibration design on the same archive. `fit`, `run`, `retrain` and the
//! nightly evaluation all go through [`fit_sequence`].

use std::path::Path;

use super::{Forecaster, PipelineError, SiteData};
use crate::calibrate::CalibrationDesign;
use crate::fit::{fit, FitInputs, FitOptions, Fitted, PostProcessed};
use crate::formats::ForecastArchive;
use crate::mos::{post_process, MosReport, POST_PROCESSED_FILE};
use crate::site::Site;
use crate::spec::SpecFile;

/// The archive the sets are learned on, and the post-processing it was made with.
#[derive(Debug, Clone)]
pub struct TrainingForecasts {
    pub archive: ForecastArchive,
    pub post_processing: Option<PostProcessed>,
    /// How the post-processing was chosen (with [`Forecaster::Mos`]).
    pub report: Option<MosReport>,
}

/// What a fit sequence gives: its forecasts and one fit per design asked for.
pub struct Fits {
    pub forecasts: TrainingForecasts,
    pub fitted: Vec<Fitted>,
}

/// The forecaster's archive for `site` (its training spans decide what the
/// post-processing is fitted on). The post-processed archive is
/// `dir/forecasts-mos.csv`: written there when `write`, else kept in memory
/// under that name.
fn training_forecasts(
    site: &Site,
    data: &SiteData,
    forecaster: Forecaster,
    options: &FitOptions,
    dir: &Path,
    write: bool,
) -> Result<TrainingForecasts, PipelineError> {
    if forecaster == Forecaster::Baseline {
        return Ok(TrainingForecasts {
            archive: data.provider.clone(),
            post_processing: None,
            report: None,
        });
    }
    let pp = post_process(site, &data.observations.rows, &data.provider, &options.mos_options())?;
    let path = dir.join(POST_PROCESSED_FILE);
    let archive = if write {
        std::fs::create_dir_all(dir).map_err(|source| PipelineError::WorkDir {
            path: dir.to_path_buf(),
            source,
        })?;
        ForecastArchive::write(&path, &pp.archive_csv)?
    } else {
        ForecastArchive::in_memory(&path, &pp.archive_csv)?
    };
    Ok(TrainingForecasts {
        archive,
        post_processing: Some(PostProcessed {
            model: pp.model,
            provider_forecasts: data.provider.file.clone(),
        }),
        report: Some(pp.report),
    })
}

/// How a fit sequence runs.
#[derive(Debug, Clone, Copy)]
pub struct Sequence<'a> {
    pub forecaster: Forecaster,
    /// `calibration` is replaced by each design of `fits`.
    pub options: &'a FitOptions,
    /// One fit per design; the text names the fit in its error.
    pub fits: &'a [(CalibrationDesign, String)],
    /// Where the post-processed archive is (`forecasts-mos.csv`).
    pub dir: &'a Path,
    /// Write the post-processed archive there (else keep it in memory under that name).
    pub write: bool,
}

/// The forecaster, then one fit of `site` per design of `seq.fits`.
pub fn fit_sequence(site: &Site, data: &SiteData, spec: &SpecFile, seq: &Sequence) -> Result<Fits, PipelineError> {
    let forecasts = training_forecasts(site, data, seq.forecaster, seq.options, seq.dir, seq.write)?;
    let inputs = FitInputs {
        site_file: &data.site_file,
        weather_files: &data.weather_files,
        observations: &data.observations,
        forecasts: &forecasts.archive,
        spec,
        post_processing: forecasts.post_processing.as_ref(),
    };
    let fitted = seq
        .fits
        .iter()
        .map(|(calibration, what)| {
            let o = FitOptions {
                calibration: *calibration,
                ..seq.options.clone()
            };
            fit(site, &inputs, &o).map_err(|source| PipelineError::Fit {
                what: what.clone(),
                source,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(Fits { forecasts, fitted })
}

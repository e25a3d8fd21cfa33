//! `ddrmpc-train`: everything offline. The greenhouse RC model and its exact
//! discretization, weather ingestion, the baseline forecaster, error samples,
//! SVC-WGIK uncertainty sets and their calibration, the artifact writer, the
//! audit, and the closed-loop evaluation. Uses `ddrmpc-online` as a library,
//! so the simulated controller is the deployed controller.
#![forbid(unsafe_code)]

pub mod audit;
pub mod calibrate;
pub mod cli;
pub mod discretize;
pub mod errors;
pub mod fit;
pub mod forecast;
pub mod formats;
pub mod history;
pub mod identify;
pub mod import;
pub mod kalman;
pub mod mos;
pub mod nightly;
pub mod pipeline;
pub mod plantlog;
pub mod rc;
pub mod residual;
pub mod samples;
pub mod simulate;
pub mod site;
pub mod spec;
pub mod svc;

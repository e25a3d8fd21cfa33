//! What a fit takes (its options, validated by [`FitOptions::check`], and
//! its inputs in memory) and why it can fail.

use ddrmpc_online::mos::PostProcessing;

use crate::calibrate::{self, CalibrationDesign, CalibrationError};
use crate::discretize::ModelError;
use crate::formats::{FileRecord, ForecastArchive, Observations};
use crate::kalman::{KalmanError, NoiseAssumptions};
use crate::mos::MosOptions;
use crate::samples::SamplesError;
use crate::spec::SpecFile;
use crate::svc::{SmoSettings, SvcError};

/// Options of a fit, validated by [`FitOptions::check`].
#[derive(Debug, Clone, PartialEq)]
pub struct FitOptions {
    /// SVC outlier fraction bound ν (default 0.05).
    pub nu: f64,
    /// Training samples kept after the split (seeded subsample; default 1000).
    pub max_train: usize,
    pub calibration: CalibrationDesign,
    /// 1 − ε is the coverage each set is calibrated for (default 0.05).
    pub epsilon: f64,
    /// Confidence 1 − β of the coverage statement (default 0.10).
    pub beta: f64,
    pub seed: u64,
    /// Prediction horizon H [h] (default 5).
    pub horizon: usize,
    /// Creation time to record; `None` takes the last observation hour.
    pub created_at_utc: Option<i64>,
    pub smo: SmoSettings,
    pub noise: NoiseAssumptions,
    /// Smallest normaliser of the clear-sky-unit solar set [W/m²] (default 50:
    /// above the twilight irradiance measured while the clear-sky model
    /// still says 0, up to 34 W/m² in the NYC NSRDB file of the 2017 training
    /// season).
    pub clear_sky_floor_w_m2: f64,
    /// Also fit the context-conditioned solar sets (`Sets::solar_regimes`,
    /// mode `ddrmpc-regime`; default off: on the 2017 training seasons they
    /// used more energy than the pooled clear-sky sets at equal violations).
    pub regimes: bool,
    /// Context-conditioned solar sets: a sunlit
    /// decision hour is "forecast clear" when the forecast of that hour is at
    /// least this fraction of its clear-sky irradiance (default 0.9, that is
    /// at most 4 eighths of cloud in the Kasten–Czeplak forecast; chosen on
    /// the 2017 training seasons as the widest class that still spans enough
    /// days: NYC 81, Chicago 96 days with such hours, 45 needed for
    /// calibration). The sun threshold is `clear_sky_floor_w_m2`.
    pub regime_clear_index_min: f64,
    /// A regime gets a set of its own only with at least this many training
    /// samples left after its calibration windows are removed (default 100);
    /// else it uses the pooled clear-sky set.
    pub regime_min_train: usize,
    /// Also solve each training QP with clarabel and report the objective
    /// difference (slow for large N: P is dense).
    pub check_solver: bool,
    /// The history rule of a rolling fit (recorded in the provenance; the
    /// spans themselves are the site's `train_spans`).
    pub history: Option<crate::history::HistoryRule>,
}

impl Default for FitOptions {
    fn default() -> Self {
        FitOptions {
            nu: 0.05,
            max_train: 1000,
            calibration: CalibrationDesign::Fixed(45),
            epsilon: 0.05,
            beta: 0.10,
            seed: 1,
            horizon: 5,
            created_at_utc: None,
            smo: SmoSettings::default(),
            noise: NoiseAssumptions::default(),
            clear_sky_floor_w_m2: 50.0,
            regimes: false,
            regime_clear_index_min: 0.9,
            regime_min_train: 100,
            check_solver: false,
            history: None,
        }
    }
}

/// What a fit reads, in memory, each with the record of its file (the
/// artifact's provenance lists them: the site file, the spec, the weather
/// files, the observations, the provider's archive when post-processed, the
/// archive the sets are about).
#[derive(Debug, Clone, Copy)]
pub struct FitInputs<'a> {
    pub site_file: &'a FileRecord,
    /// The raw weather and irradiance files the observations were imported from.
    pub weather_files: &'a [FileRecord],
    pub observations: &'a Observations,
    /// The archive whose errors the sets are fitted on: the provider's, or
    /// the post-processed one of `post_processing`.
    pub forecasts: &'a ForecastArchive,
    pub spec: &'a SpecFile,
    /// The post-processing `forecasts` was made with (carried into the
    /// artifact), and the provider's archive it was applied to.
    pub post_processing: Option<&'a PostProcessed>,
}

/// A post-processing and the provider archive it was fitted on and applied to.
#[derive(Debug, Clone, PartialEq)]
pub struct PostProcessed {
    pub model: PostProcessing,
    pub provider_forecasts: FileRecord,
}

/// Why a fit failed.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error("option {name} = {value}: {why}")]
    BadOption {
        name: &'static str,
        value: String,
        why: &'static str,
    },
    #[error("error samples of the training season")]
    Samples(#[from] SamplesError),
    #[error("calibration")]
    Calibration(#[from] CalibrationError),
    #[error("fitting the {set} set")]
    Svc {
        set: &'static str,
        #[source]
        source: SvcError,
    },
    #[error("building the greenhouse model")]
    Model(#[from] ModelError),
    #[error("computing the Kalman gain")]
    Kalman(#[from] KalmanError),
    #[error("{set} set: the clarabel check of the SMO solution failed: {message}")]
    SolverCheck { set: &'static str, message: String },
    #[error("the training samples of {what} have zero spread: the RMPC σ would be 0")]
    ZeroSigma { what: String },
    #[error("calibration hour {time} was not held out of the post-processing fit (fit it with the same seed, calibration sample count and horizon)")]
    NotHeldOut { time: String },
}

impl FitOptions {
    /// The post-processing options that hold out the calibration hours of
    /// a fit with these options (and of the daily design with the same seed).
    pub fn mos_options(&self) -> MosOptions {
        MosOptions {
            horizon: self.horizon,
            floor_w_m2: self.clear_sky_floor_w_m2,
            n_calib: match self.calibration {
                CalibrationDesign::Fixed(n) => n,
                CalibrationDesign::Daily => MosOptions::default().n_calib,
            },
            max_train: self.max_train,
            seed: self.seed,
        }
    }

    pub fn check(&self) -> Result<(), FitError> {
        let bad = |name, value: String, why| Err(FitError::BadOption { name, value, why });
        if !(self.nu > 0.0 && self.nu <= 1.0) {
            return bad("nu", self.nu.to_string(), "must lie in (0, 1]");
        }
        if self.max_train < 2 {
            return bad("max_train", self.max_train.to_string(), "must be at least 2");
        }
        if !(self.epsilon > 0.0 && self.epsilon < 1.0) {
            return bad("epsilon", self.epsilon.to_string(), "must lie in (0, 1)");
        }
        if !(self.beta > 0.0 && self.beta < 1.0) {
            return bad("beta", self.beta.to_string(), "must lie in (0, 1)");
        }
        if !(self.clear_sky_floor_w_m2.is_finite() && self.clear_sky_floor_w_m2 > 0.0) {
            return bad(
                "clear_sky_floor_w_m2",
                self.clear_sky_floor_w_m2.to_string(),
                "must be a positive number",
            );
        }
        if !(self.regime_clear_index_min > 0.0 && self.regime_clear_index_min <= 1.0) {
            return bad(
                "regime_clear_index_min",
                self.regime_clear_index_min.to_string(),
                "must lie in (0, 1]",
            );
        }
        if self.regime_min_train < 2 {
            return bad(
                "regime_min_train",
                self.regime_min_train.to_string(),
                "must be at least 2",
            );
        }
        if self.horizon == 0 || self.horizon > 24 {
            return bad("horizon", self.horizon.to_string(), "must lie in [1, 24]");
        }
        if let CalibrationDesign::Fixed(n) = self.calibration {
            // Refuse before any work when the rule cannot hold.
            calibrate::order_statistic_k(n, self.epsilon, self.beta)?;
        }
        Ok(())
    }
}

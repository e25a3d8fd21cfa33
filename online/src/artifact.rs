//! The frozen controller artifact (ARCHITECTURE §6): everything the online step
//! needs, plus the provenance an auditor needs to recompute the fit.
//!
//! This file holds the types; [`ValidArtifact`] (an artifact that passed
//! [`crate::encoding::validate`], the only kind a controller is built from)
//! lives beside the checks. Their byte encoding (magic, version, checksum,
//! bincode payload with a byte limit) lives in [`crate::encoding`] only, so the
//! format can move without touching the types' users.

use serde::{Deserialize, Serialize};

use crate::model::DiscreteModel;
use crate::mos::PostProcessing;
use crate::schedule::Schedule;

pub use crate::encoding::ValidArtifact;

/// Version of the artifact layout; bump on any change of the types below.
/// 7: the sampling time once (`model.dt_s`), the optional `node_limit`.
pub const FORMAT_VERSION: u32 = 7;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Artifact {
    pub format_version: u32,
    /// Prediction horizon H [steps of `model.dt_s`, the sampling time].
    pub horizon: usize,
    /// Heater capacity [W].
    pub u_max_w: f64,
    pub model: DiscreteModel,
    pub schedule: Schedule,
    pub site: SiteInfo,
    pub cost: Cost,
    pub sets: Sets,
    /// RMPC budget-set scales σ_m (ARCHITECTURE §4.3), length 2H: ambient leads
    /// 0..H then solar leads 0..H, in the units of w (K, W/m²).
    pub rmpc_sigma: Vec<f64>,
    /// Steady-state Kalman filter for requests that give only air temperature.
    pub estimator: Estimator,
    pub provenance: Provenance,
    /// The post-processing of the provider's forecast the sets were learned
    /// on (`None`: the sets are on the provider's own errors), applied by
    /// the controller before each step (ARCHITECTURE §3.5).
    pub post_processing: Option<PostProcessing>,
    /// The calibrated bound on the model's own error, learned from a
    /// greenhouse log (`None`: the plan trusts the model, ARCHITECTURE §4.8);
    /// the robust modes raise their floors by it.
    pub model_residual: Option<ModelResidual>,
    /// An upper limit on one state that every plan keeps (`None`: none): a
    /// pipe rail's water at the boiler's high limit (ARCHITECTURE §5.1).
    pub node_limit: Option<StateLimit>,
}

/// x_k[state] ≤ `max_c` along the nominal plan, k = 1..H (ARCHITECTURE §5.1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateLimit {
    /// A name of `model.states` (`pipe` for a pipe rail's water).
    pub state: String,
    /// [°C], within the range the protocol accepts for that state.
    pub max_c: f64,
}

/// How far below the model's prediction the greenhouse's air can be at each
/// lead, calibrated on a log's residuals (ARCHITECTURE §4.8).
///
/// The residual of lead k at decision hour t is r_k(t) = y_{t+k} − ŷ_{t+k|t}:
/// the measured air against the model's prediction from the controller's own
/// state estimate, with the logged heating and the measured weather. The
/// score of hour t is s(t) = max_k −r_k(t) / σ_k; θ is the
/// `order_statistic_k`-th smallest of the calibration scores, so that with
/// probability at least 1 − β over the calibration draw a new hour's score is
/// at most θ with probability at least 1 − ε (the sets' rule, ARCHITECTURE §4.2).
/// The floor of lead k is raised by δ_k = max(0, θ σ_k).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelResidual {
    /// δ_k [K], k = 1..H: what each lead's floor is raised by.
    pub floor_raise_k: Vec<f64>,
    /// σ_k [K], k = 1..H: RMS of the shaping hours' residuals.
    pub scale_k: Vec<f64>,
    pub theta: f64,
    pub epsilon: f64,
    pub beta: f64,
    /// Decision hours whose residuals gave σ.
    pub n_shape: usize,
    /// Scores of the calibration hours, ascending.
    pub calibration_scores: Vec<f64>,
    pub order_statistic_k: usize,
    pub calib_hours_utc: Vec<i64>,
    /// Residual hours start here: the held-out part of the identification
    /// that fitted the spec on this log (`None`: the whole log).
    pub out_of_sample_from_utc: Option<i64>,
    /// The log the residuals came from.
    pub log: InputFile,
}

/// Where the greenhouse is: the controller needs it to turn forecast cloud
/// cover into irradiance for the request's hour.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SiteInfo {
    pub name: String,
    pub latitude_deg: f64,
    /// East positive.
    pub longitude_deg: f64,
    /// Ground temperature seen by the floor [°C] (known exactly).
    pub ground_c: f64,
}

/// LP objective: Σ_j h_j·Δt [kWh] + ρ·Σ_k s_k, ρ in kWh per K of floor slack.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cost {
    pub penalty_kwh_per_k: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Sets {
    pub ambient: SvcSet,
    pub solar: SvcSet,
    /// The solar set in clear-sky units (`None` when not fitted), for mode
    /// `ddrmpc-lead-cs`.
    pub solar_clear_sky: Option<ClearSkySet>,
    /// Context-conditioned clear-sky-unit solar sets (`None` when not
    /// fitted), for mode `ddrmpc-regime`.
    pub solar_regimes: Option<SolarRegimes>,
}

/// Mondrian (context-conditioned) solar sets: the decision hours are split
/// into regimes by what is known when the decision is made
/// ([`crate::solar::solar_regime`]: is the sun up in the decision hour, and
/// does the forecast for that hour say clear), and each regime has its own
/// SVC-WGIK set in clear-sky units, fitted and calibrated on that regime's
/// hours only, so its guarantee holds conditionally on the regime:
/// P_D{ P{r ∈ D_g | regime g} ≥ 1 − ε } ≥ 1 − β, per prefix. A regime with
/// too few samples has no set of its own and uses the pooled clear-sky set
/// (`Sets::solar_clear_sky`), whose guarantee is marginal only.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolarRegimes {
    /// The sun is up in the decision hour when its clear-sky irradiance
    /// R0(t) is at least this [W/m²].
    pub sun_min_w_m2: f64,
    /// The forecast of the decision hour is clear when it is at least this
    /// fraction of R0(t).
    pub clear_index_min: f64,
    /// One entry per [`crate::solar::SolarRegime`], in its order.
    pub regimes: Vec<RegimeSet>,
}

/// One regime of [`SolarRegimes`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RegimeSet {
    /// [`crate::solar::SolarRegime::name`].
    pub name: String,
    /// Decision hours of the training season in this regime.
    pub season_hours: usize,
    /// The regime's own set, or `None`: the pooled clear-sky set is used.
    pub set: Option<ClearSkySet>,
    /// Why the regime has no set of its own (empty when it has one).
    pub fallback_reason: String,
}

/// A solar set fitted on errors in clear-sky units: the error of lead k at
/// decision hour t is w_k = n_k(t) · r_k with n_k(t) =
/// max(R0(t + k), `floor_w_m2`), R0 the clear-sky irradiance of that hour
/// ([`crate::solar::clear_sky_normaliser_w_m2`]). The set holds r, so in
/// irradiance it is diag(n(t)) D_r: as wide as the sun can make the error at
/// that hour, and nearly nothing at night. n(t) is a known function of the
/// decision hour, so calibrating the score of r on the calibration samples
/// gives the same guarantee as any other score (ARCHITECTURE §4.2), per prefix.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ClearSkySet {
    /// Smallest normaliser [W/m²] (twilight and night hours).
    pub floor_w_m2: f64,
    /// Standard deviation of r per lead on the training samples (the LP's
    /// coordinate scale), length H.
    pub scale: Vec<f64>,
    /// The set of r, with its lead-aware prefixes.
    pub set: SvcSet,
}

/// One SVC-WGIK uncertainty set D = {u ∈ R^d : f(u) ≤ θ},
/// f(u) = Σ_i α_i ‖Q(u − u⁽ⁱ⁾)‖₁ over the support vectors (ARCHITECTURE §4.1–4.2).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvcSet {
    /// d × d whitening matrix Σ^{-1/2}.
    pub q: Vec<Vec<f64>>,
    /// n_sv × d.
    pub support_vectors: Vec<Vec<f64>>,
    /// n_sv weights, each in (0, 1/(N ν)], summing to at most 1.
    pub alpha: Vec<f64>,
    pub theta: f64,
    pub nu: f64,
    /// WGIK offsets l_k, length d.
    pub l: Vec<f64>,
    pub n_train: usize,
    /// Number of boundary support vectors (0 < α < 1/(Nν)).
    pub n_bsv: usize,
    pub n_calib: usize,
    pub epsilon: f64,
    pub beta: f64,
    /// f at the calibration samples, ascending.
    pub calibration_scores: Vec<f64>,
    /// θ = calibration_scores[order_statistic_k − 1] (1-based k*).
    pub order_statistic_k: usize,
    /// Decision hours (Unix seconds, UTC) of the training samples used.
    pub train_hours_utc: Vec<i64>,
    /// Decision hours (Unix seconds, UTC) of the calibration samples.
    pub calib_hours_utc: Vec<i64>,
    /// Lead-aware sets (empty when not fitted): entry k−1 is the set of the
    /// first k leads, D_k = {u ∈ R^k : Σ_i α_i ‖Q_k(u − u⁽ⁱ⁾_{0:k})‖₁ ≤ θ_k}
    /// with the same support vectors and α, Q_k = Σ_{0:k,0:k}^{-1/2} of the
    /// training samples' first k leads, and θ_k calibrated on the same
    /// calibration samples' first k leads (any score function keeps the
    /// calibration guarantee, so each prefix holds at level ε by itself).
    pub prefixes: Vec<PrefixSet>,
}

/// The calibrated set of the first k leads of a [`SvcSet`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PrefixSet {
    /// k × k whitening matrix of the first k leads.
    pub q: Vec<Vec<f64>>,
    pub theta: f64,
    /// f_k at the calibration samples, ascending.
    pub calibration_scores: Vec<f64>,
    /// θ_k = calibration_scores[order_statistic_k − 1].
    pub order_statistic_k: usize,
}

impl Artifact {
    /// This artifact for a certainty-equivalent controller (mode `cempc`)
    /// of `horizon` steps, e.g. one deciding inside the hour: every set the
    /// set {0} of that dimension, σ of lead k the one of lead k·H/`horizon`,
    /// no clear-sky or regime sets, post-processing or model residual, so
    /// that it validates. The model and everything else are this one's.
    pub fn nominal(&self, horizon: usize) -> Artifact {
        let h = self.horizon;
        let at = |k: usize| k * h / horizon;
        let mut rmpc_sigma: Vec<f64> = (0..horizon).map(|k| self.rmpc_sigma[at(k)]).collect();
        rmpc_sigma.extend((0..horizon).map(|k| self.rmpc_sigma[h + at(k)]));
        let first_hour = self.sets.ambient.train_hours_utc.first().copied().unwrap_or(0);
        Artifact {
            horizon,
            sets: Sets {
                ambient: SvcSet::zero(horizon, &self.sets.ambient, first_hour),
                solar: SvcSet::zero(horizon, &self.sets.solar, first_hour),
                solar_clear_sky: None,
                solar_regimes: None,
            },
            rmpc_sigma,
            post_processing: None,
            model_residual: None,
            ..self.clone()
        }
    }
}

impl SvcSet {
    /// The set {0} of dimension `dim` (one support vector at the origin,
    /// θ = 0), with `like`'s ε and β, calibrated on one sample at `hour_utc`.
    pub fn zero(dim: usize, like: &SvcSet, hour_utc: i64) -> SvcSet {
        SvcSet {
            q: (0..dim)
                .map(|r| (0..dim).map(|c| f64::from(u8::from(r == c))).collect())
                .collect(),
            support_vectors: vec![vec![0.0; dim]],
            alpha: vec![1.0],
            theta: 0.0,
            nu: 1.0,
            l: vec![0.0; dim],
            n_train: 1,
            n_bsv: 0,
            n_calib: 1,
            epsilon: like.epsilon,
            beta: like.beta,
            calibration_scores: vec![0.0],
            order_statistic_k: 1,
            train_hours_utc: vec![hour_utc],
            calib_hours_utc: vec![hour_utc],
            prefixes: Vec::new(),
        }
    }

    pub fn dim(&self) -> usize {
        self.q.len()
    }

    /// The set of the first k leads as a [`SvcSet`] of dimension k
    /// (1 ≤ k ≤ `prefixes.len()`), so every user of a set can use it.
    pub fn prefix_set(&self, k: usize) -> SvcSet {
        let p = &self.prefixes[k - 1];
        SvcSet {
            q: p.q.clone(),
            support_vectors: self.support_vectors.iter().map(|sv| sv[..k].to_vec()).collect(),
            alpha: self.alpha.clone(),
            theta: p.theta,
            nu: self.nu,
            l: self.l[..k.min(self.l.len())].to_vec(),
            n_train: self.n_train,
            n_bsv: self.n_bsv,
            n_calib: self.n_calib,
            epsilon: self.epsilon,
            beta: self.beta,
            calibration_scores: p.calibration_scores.clone(),
            order_statistic_k: p.order_statistic_k,
            train_hours_utc: Vec::new(),
            calib_hours_utc: Vec::new(),
            prefixes: Vec::new(),
        }
    }

    /// f(u) = Σ_i α_i ‖Q(u − u⁽ⁱ⁾)‖₁.
    pub fn score(&self, u: &[f64]) -> f64 {
        let d = self.dim();
        let mut diff = vec![0.0; d];
        let mut total = 0.0;
        for (sv, &a) in self.support_vectors.iter().zip(&self.alpha) {
            for k in 0..d {
                diff[k] = u[k] - sv[k];
            }
            let l1: f64 = self
                .q
                .iter()
                .map(|row| row.iter().zip(&diff).map(|(q, x)| q * x).sum::<f64>().abs())
                .sum();
            total += a * l1;
        }
        total
    }
}

/// x̂⁺ = A x̂ + B_u u + B_v v̂ + L (y − x̂_air), a steady-state Kalman
/// predictor on the air temperature measurement (see `crate::estimator`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Estimator {
    /// Gain L, length n.
    pub gain: Vec<f64>,
    /// Process noise variances per state [K²] assumed when computing L.
    pub process_noise_k2: Vec<f64>,
    /// Air temperature measurement noise variance [K²].
    pub measurement_noise_k2: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub tool: String,
    pub tool_version: String,
    /// Given on the command line or taken from the data, so files are reproducible.
    pub created_at_utc: String,
    pub site_file: String,
    pub inputs: Vec<InputFile>,
    /// [start, end] ISO UTC dates of the training season.
    pub train_season: [String; 2],
    pub seed: u64,
    /// Free-form `key = value` settings of the fit (ν, max_train, …).
    pub settings: Vec<(String, String)>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InputFile {
    pub path: String,
    pub sha256: String,
    pub bytes: u64,
}

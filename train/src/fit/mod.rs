//! The nightly retraining job as a library call: error samples of the
//! training season → seeded training–calibration split → SVC-WGIK per
//! disturbance → θ by the order-statistic rule → model, Kalman gain and RMPC
//! σ → one [`Artifact`] (ARCHITECTURE §4, §6).
//!
//! Deterministic: the same inputs, options and seed give the same
//! artifact, bit for bit (no wall clock, no thread-dependent sums, no hash
//! maps in anything that reaches the payload).
//!
//! Requirements on the problem: the training season yields enough decision
//! hours for N_calib samples 24 h apart plus at least two training samples,
//! and N_calib ≥ log β / log(1 − ε).

mod options;
mod regimes;

pub use options::{FitError, FitInputs, FitOptions, PostProcessed};

use regimes::fit_regimes;
pub use regimes::{regime_set_name, regimes_of};

use ddrmpc_online::artifact::{
    Artifact, ClearSkySet, Cost, PrefixSet, Provenance, RegimeSet, Sets, SiteInfo, SolarRegimes, StateLimit, SvcSet,
    FORMAT_VERSION,
};
use ddrmpc_online::mos::PostProcessing;
use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::solar::{solar_regime, SolarRegime};
use ddrmpc_online::time::{civil_from_unix, format_utc};

use crate::calibrate::{self, CalibrationDesign, Split};
use crate::discretize::greenhouse_model_of;
use crate::kalman::steady_state_estimator;
use crate::rc::NodeResolution;
use crate::samples::ErrorSamples;
use crate::site::{Season, Site};
use crate::svc::{self, fit_svc};

/// A fit's figures for the summary (not part of the artifact).
#[derive(Debug, Clone, PartialEq)]
pub struct SetSummary {
    pub name: &'static str,
    pub n_train: usize,
    pub n_sv: usize,
    pub n_bsv: usize,
    pub n_outliers: usize,
    pub theta: f64,
    pub theta_train: f64,
    pub order_statistic_k: usize,
    pub n_calib: usize,
    pub smo_iterations: usize,
    pub kkt_gap: f64,
    /// |SMO − clarabel| / |clarabel| of the dual objective, when checked.
    pub clarabel_rel_diff: Option<f64>,
}

/// The artifact and the figures of the fit.
#[derive(Debug, Clone)]
pub struct Fitted {
    pub artifact: Artifact,
    pub samples: usize,
    pub ambient: SetSummary,
    pub solar: SetSummary,
    pub solar_clear_sky: SetSummary,
    /// Per regime of `Sets::solar_regimes`: its set's figures, or why it
    /// falls back to the pooled clear-sky set.
    pub regimes: Vec<RegimeSummary>,
}

/// A regime's set figures, or why it falls back to the pooled set.
pub type RegimeSummary = (SolarRegime, Result<SetSummary, String>);

/// The solar errors in clear-sky units, r_k = w_k / n_k(t) with n_k(t) =
/// max(R0(t + k), `floor_w_m2`) ([`ClearSkySet`]), for each decision hour t.
pub fn clear_sky_units(
    solar: &[Vec<f64>],
    decision_hours_utc: &[i64],
    latitude_deg: f64,
    longitude_deg: f64,
    floor_w_m2: f64,
) -> Vec<Vec<f64>> {
    solar
        .iter()
        .zip(decision_hours_utc)
        .map(|(w, &t)| {
            w.iter()
                .enumerate()
                .map(|(k, v)| {
                    v / ddrmpc_online::solar::clear_sky_normaliser_w_m2(
                        t + k as i64 * 3600,
                        latitude_deg,
                        longitude_deg,
                        floor_w_m2,
                    )
                })
                .collect()
        })
        .collect()
}

/// Fit one set on the training rows of `w` and calibrate it on the calibration rows.
pub fn fit_set(
    name: &'static str,
    w: &[Vec<f64>],
    hours_utc: &[i64],
    split: &Split,
    options: &FitOptions,
) -> Result<(SvcSet, SetSummary), FitError> {
    let train: Vec<Vec<f64>> = split.train.iter().map(|&i| w[i].clone()).collect();
    let model = fit_svc(&train, options.nu, options.smo).map_err(|source| FitError::Svc { set: name, source })?;
    let mut set = SvcSet {
        q: model.q.clone(),
        support_vectors: model.support_vectors.clone(),
        alpha: model.alpha.clone(),
        theta: 0.0,
        nu: options.nu,
        l: model.l.clone(),
        n_train: model.n_train,
        n_bsv: model.n_bsv,
        n_calib: split.calib.len(),
        epsilon: options.epsilon,
        beta: options.beta,
        calibration_scores: Vec::new(),
        order_statistic_k: 0,
        train_hours_utc: split.train.iter().map(|&i| hours_utc[i]).collect(),
        calib_hours_utc: split.calib.iter().map(|&i| hours_utc[i]).collect(),
        prefixes: Vec::new(),
    };
    // Scores with the artifact's own f, so an audit recomputes them exactly.
    let mut scores: Vec<f64> = split.calib.iter().map(|&i| set.score(&w[i])).collect();
    scores.sort_by(f64::total_cmp);
    let (theta, k) = calibrate::theta_for(&scores, options.epsilon, options.beta)?;
    set.theta = theta;
    set.order_statistic_k = k;
    set.calibration_scores = scores;
    // Lead-aware prefixes (`SvcSet::prefixes`): the same SVs and α, each
    // prefix whitened on the training samples' first k leads and calibrated
    // on the calibration samples' first k leads at the same (ε, β).
    for lead in 1..=set.dim() {
        let prefix_train: Vec<Vec<f64>> = train.iter().map(|u| u[..lead].to_vec()).collect();
        let q = svc::wgik::whitening(&prefix_train).map_err(|source| FitError::Svc { set: name, source })?;
        set.prefixes.push(PrefixSet {
            q,
            theta: 0.0,
            calibration_scores: Vec::new(),
            order_statistic_k: 0,
        });
        let view = set.prefix_set(lead);
        let mut scores: Vec<f64> = split.calib.iter().map(|&i| view.score(&w[i][..lead])).collect();
        scores.sort_by(f64::total_cmp);
        let (theta_k, k_k) = calibrate::theta_for(&scores, options.epsilon, options.beta)?;
        let p = &mut set.prefixes[lead - 1];
        p.theta = theta_k;
        p.order_statistic_k = k_k;
        p.calibration_scores = scores;
    }
    let summary = SetSummary {
        name,
        n_train: model.n_train,
        n_sv: model.n_sv(),
        n_bsv: model.n_bsv,
        n_outliers: model.n_outliers,
        theta,
        theta_train: model.theta_train,
        order_statistic_k: k,
        n_calib: split.calib.len(),
        smo_iterations: model.iterations,
        kkt_gap: model.kkt_gap,
        clarabel_rel_diff: if options.check_solver {
            Some(clarabel_check(name, &train, &model)?)
        } else {
            None
        },
    };
    Ok((set, summary))
}

/// Relative difference of the SMO dual objective from clarabel's on the same QP.
fn clarabel_check(set: &'static str, train: &[Vec<f64>], model: &svc::SvcModel) -> Result<f64, FitError> {
    let z: Vec<Vec<f64>> = train.iter().map(|u| svc::wgik::apply(&model.q, u)).collect();
    let dist = svc::wgik::distance_matrix(&z);
    let n = train.len();
    let c_box = 1.0 / (n as f64 * model.nu);
    let qp = svc::reference::solve_with_clarabel(&dist, n, c_box, model.l.iter().sum())
        .map_err(|message| FitError::SolverCheck { set, message })?;
    Ok((model.objective - qp.objective).abs() / qp.objective.abs().max(f64::MIN_POSITIVE))
}

/// Sample standard deviation of each column of the selected rows.
fn column_std(w: &[Vec<f64>], rows: &[usize], what: &str) -> Result<Vec<f64>, FitError> {
    let n = rows.len() as f64;
    let d = w[rows[0]].len();
    (0..d)
        .map(|k| {
            let mean = rows.iter().map(|&i| w[i][k]).sum::<f64>() / n;
            let var = rows.iter().map(|&i| (w[i][k] - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
            let s = var.sqrt();
            if s > 0.0 {
                Ok(s)
            } else {
                Err(FitError::ZeroSigma {
                    what: format!("{what} lead {k}"),
                })
            }
        })
        .collect()
}

/// `YYYY-MM-DD` of an instant in local standard time (UTC + `offset_h`).
fn date_local(t_utc: i64, offset_h: i32) -> String {
    let c = civil_from_unix(t_utc + offset_h as i64 * 3600);
    format!("{:04}-{:02}-{:02}", c.year, c.month, c.day)
}

fn season_text(s: &Season) -> String {
    format!("{} .. {}", format_utc(s.start_utc), format_utc(s.end_utc))
}

/// The training season's error samples (the same call the audit makes).
pub fn training_samples(site: &Site, inputs: &FitInputs, horizon: usize) -> Result<ErrorSamples, FitError> {
    Ok(crate::history::training_samples(
        &inputs.observations.rows,
        inputs.forecasts,
        site,
        horizon,
    )?)
}

/// The calibration hours must be among the hours the post-processing held
/// out of its fit, else the calibration samples would not be independent of it.
fn check_held_out(pp: &PostProcessing, hours: &[i64], split: &Split) -> Result<(), FitError> {
    match split
        .calib
        .iter()
        .map(|&i| hours[i])
        .find(|t| pp.held_out_hours_utc.binary_search(t).is_err())
    {
        Some(t) => Err(FitError::NotHeldOut { time: format_utc(t) }),
        None => Ok(()),
    }
}

/// The sets of a fit and their figures.
struct FittedSets {
    sets: Sets,
    ambient: SetSummary,
    solar: SetSummary,
    solar_clear_sky: SetSummary,
    regimes: Vec<RegimeSummary>,
}

/// Every set on the training rows of `split`, calibrated on its calibration rows.
fn fit_sets(site: &Site, samples: &ErrorSamples, split: &Split, options: &FitOptions) -> Result<FittedSets, FitError> {
    let hours = &samples.decision_hours_utc;
    let (ambient, ambient_summary) = fit_set("ambient", &samples.ambient, hours, split, options)?;
    let (solar, solar_summary) = fit_set("solar", &samples.solar, hours, split, options)?;
    let floor = options.clear_sky_floor_w_m2;
    let r = clear_sky_units(&samples.solar, hours, site.latitude_deg, site.longitude_deg, floor);
    let (cs_set, cs_summary) = fit_set("solar (clear-sky units)", &r, hours, split, options)?;
    let solar_clear_sky = ClearSkySet {
        floor_w_m2: floor,
        scale: column_std(&r, &split.train, "solar (clear-sky units)")?,
        set: cs_set,
    };
    let (solar_regimes, regimes) = if options.regimes {
        let (r, s) = fit_regimes(site, samples, &r, options)?;
        (Some(r), s)
    } else {
        (None, Vec::new())
    };
    Ok(FittedSets {
        sets: Sets {
            ambient,
            solar,
            solar_clear_sky: Some(solar_clear_sky),
            solar_regimes,
        },
        ambient: ambient_summary,
        solar: solar_summary,
        solar_clear_sky: cs_summary,
        regimes,
    })
}

/// The fit's settings as the provenance records them.
fn settings(site: &Site, options: &FitOptions, n_samples: usize) -> Vec<(String, String)> {
    let design = match options.calibration {
        CalibrationDesign::Fixed(n) => format!("fixed {n}"),
        CalibrationDesign::Daily => "daily (25 h stride)".to_string(),
    };
    let regimes = if options.regimes {
        format!(
            "on (clear index >= {}, at least {} training samples per regime)",
            options.regime_clear_index_min, options.regime_min_train
        )
    } else {
        "off".into()
    };
    let noise = &options.noise;
    let mut settings: Vec<(String, String)> = [
        ("nu", options.nu.to_string()),
        ("max_train", options.max_train.to_string()),
        ("calibration", design),
        ("epsilon", options.epsilon.to_string()),
        ("beta", options.beta.to_string()),
        ("horizon_h", options.horizon.to_string()),
        ("train_season_utc", season_text(&site.train)),
        ("eval_season_utc", season_text(&site.eval)),
        ("season_samples", n_samples.to_string()),
        ("smo_tol", options.smo.tol.to_string()),
        ("eigenvalue_floor", svc::wgik::EIGENVALUE_FLOOR.to_string()),
        ("wgik_offset_margin", svc::wgik::OFFSET_MARGIN.to_string()),
        ("alpha_tol", svc::ALPHA_TOL.to_string()),
        ("node_resolution", "per-element".into()),
        ("clear_sky_floor_w_m2", options.clear_sky_floor_w_m2.to_string()),
        ("solar_regimes", regimes),
        ("kalman_process_std_air_k", noise.process_std_air_k.to_string()),
        ("kalman_process_std_other_k", noise.process_std_other_k.to_string()),
        ("kalman_measurement_std_k", noise.measurement_std_k.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_string(), v))
    .collect();
    if options.history.is_some() || site.train_spans != [site.train] {
        // A rolling fit (ARCHITECTURE §3.6): the spans it learned from.
        settings.push(("train_spans_utc".into(), crate::history::spans_text(&site.train_spans)));
        if let Some(rule) = &options.history {
            settings.push(("history_rule".into(), rule.to_string()));
        }
    }
    settings
}

/// Where the artifact came from: the tool, its inputs' records, the seasons and settings.
fn provenance(site: &Site, inputs: &FitInputs, options: &FitOptions, n_samples: usize) -> Provenance {
    let created_at_utc = match options.created_at_utc {
        Some(t) => t,
        None => inputs
            .observations
            .rows
            .last()
            .map_or(site.train.end_utc, |r| r.time_utc),
    };
    let mut files = vec![inputs.site_file, &inputs.spec.file];
    files.extend(inputs.weather_files);
    files.push(&inputs.observations.file);
    if let Some(pp) = inputs.post_processing {
        files.push(&pp.provider_forecasts);
    }
    files.push(&inputs.forecasts.file);
    Provenance {
        tool: "ddrmpc-train fit".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        created_at_utc: format_utc(created_at_utc),
        site_file: site.path.display().to_string(),
        inputs: files.iter().map(|f| f.input_file()).collect(),
        train_season: [
            date_local(site.train.start_utc, site.utc_offset_h),
            date_local(site.train.end_utc - 1, site.utc_offset_h),
        ],
        seed: options.seed,
        settings: settings(site, options, n_samples),
    }
}

/// Run the whole fit. See the module docs.
pub fn fit(site: &Site, inputs: &FitInputs, options: &FitOptions) -> Result<Fitted, FitError> {
    options.check()?;
    let h = options.horizon;
    let samples = training_samples(site, inputs, h)?;
    let hours = &samples.decision_hours_utc;
    let split = calibrate::split(hours, options.calibration, h, options.max_train, options.seed)?;
    if let Some(pp) = inputs.post_processing {
        check_held_out(&pp.model, hours, &split)?;
    }
    let fitted = fit_sets(site, &samples, &split, options)?;

    let gm = greenhouse_model_of(inputs.spec, NodeResolution::PerElement)?;
    let node_limit = water_limit(&gm.spec, &gm.discrete);
    let model = gm.discrete;
    let u_max_w = gm.spec.heater.max_power_w;
    let estimator = steady_state_estimator(&model, &options.noise)?;
    let mut rmpc_sigma = column_std(&samples.ambient, &split.train, "ambient")?;
    rmpc_sigma.extend(column_std(&samples.solar, &split.train, "solar")?);
    let dt_s = model.dt_s;
    let artifact = Artifact {
        format_version: FORMAT_VERSION,
        horizon: h,
        u_max_w,
        model,
        schedule: Schedule {
            utc_offset_h: site.utc_offset_h,
            ..Schedule::default()
        },
        site: SiteInfo {
            name: site.name.clone(),
            latitude_deg: site.latitude_deg,
            longitude_deg: site.longitude_deg,
            ground_c: site.ground_c,
        },
        // ρ = 1e3 · u_max · Δt per K (ARCHITECTURE §5), in kWh per K.
        cost: Cost {
            penalty_kwh_per_k: 1e3 * (u_max_w / 1e3) * (dt_s / 3600.0),
        },
        sets: fitted.sets,
        rmpc_sigma,
        estimator,
        post_processing: inputs.post_processing.map(|p| p.model.clone()),
        model_residual: None,
        node_limit,
        provenance: provenance(site, inputs, options, samples.len()),
    };
    Ok(Fitted {
        artifact,
        samples: samples.len(),
        ambient: fitted.ambient,
        solar: fitted.solar,
        solar_clear_sky: fitted.solar_clear_sky,
        regimes: fitted.regimes,
    })
}

/// A pipe spec's boiler limit on the model's water node (`[heater.pipe]`
/// `max_water_c`, ARCHITECTURE §5.1), which every plan of the controller
/// keeps; `None` for an air heater.
fn water_limit(spec: &crate::spec::GreenhouseSpec, model: &ddrmpc_online::model::DiscreteModel) -> Option<StateLimit> {
    let pipe = spec
        .heater
        .pipe
        .as_ref()
        .filter(|_| spec.heater.kind == crate::spec::HeaterKind::Pipe)?;
    model
        .states
        .iter()
        .any(|s| s == crate::rc::PIPE_NODE)
        .then(|| StateLimit {
            state: crate::rc::PIPE_NODE.into(),
            max_c: pipe.max_water_c,
        })
}

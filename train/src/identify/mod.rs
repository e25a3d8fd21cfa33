//! Identification of the greenhouse RC model from its own log.
//!
//! Starting from a spec, [`identify`] moves the physical parameters of
//! [`params`] to minimise the multi-step prediction error of the air
//! temperature on the first part of a log, the unmeasured nodes estimated
//! by the controller's Kalman predictor ([`predict`]):
//!
//!   min_z ½ Σ_t Σ_{k=1..H} e_k(t; z)²
//!
//! over the decision hours t of the fit part whose targets lie in it. The
//! optimiser is argmin's trust region with the Steihaug subproblem on the
//! Gauss–Newton Hessian JᵀJ and gradient Jᵀe (J by central differences in
//! the parameters' unconstrained coordinates), stopped when the quadratic
//! model promises less than [`CONVERGED_REL_DECREASE`] of the cost.
//!
//! Uncertainty. Windows overlap and the residuals of neighbouring hours are
//! correlated, so the naive σ²(JᵀJ)⁻¹ is too small. The covariance of the
//! coordinates is the sandwich (JᵀJ)⁻¹ S (JᵀJ)⁻¹, S the Newey–West estimate
//! (Bartlett weights, lag [`IdentifyOptions::hac_lag_h`]) of the covariance
//! of the windows' score contributions s_t = J_tᵀ e_t; the standard error of
//! a value is |d value / d z| times its coordinate's. A parameter whose
//! relative standard error exceeds [`DETERMINED_REL_STD`] is reported as not
//! determined by the data.
//!
//! The held-out part (the last `holdout_fraction` of the log's hours, its
//! windows starting there) is only evaluated: one-step and H-step RMSE, night
//! and sunlit, for the spec model and the identified one.
//!
//! ## A pipe-heated greenhouse
//!
//! On a spec with a pipe rail (ARCHITECTURE §2.1) the log must carry the
//! measured water (`pipe_c`, [`log`]; an air-heated spec refuses a log that
//! has it), and the rail's conductance and capacity are fitted with the
//! other parameters ([`params::PIPE_PARAMS`], [`default_params`]). The
//! predictor then measures the air and the water ([`predict`]), and the
//! cost adds the water's errors e^p_k:
//!
//!   min_z ½ Σ_t Σ_{k=1..H} [e_k(t)² + w² e^p_k(t)²],  w = √(S_air / S_pipe),
//!
//! S_air and S_pipe the innovation variances of that predictor at the
//! starting spec (`kalman::steady_state_predictor_measuring`). Why a weight:
//! the water moves by tens of kelvin within hours, so its errors are larger
//! than the air's by the nature of the node, not because they say more;
//! unweighted, the water would set every parameter and the air's errors
//! would hardly count. Dividing each output's errors by the standard
//! deviation the predictor expects of its one-step error (process noise and
//! sensor together) puts both in units of their own noise, the weighting of
//! the maximum-likelihood criterion for Gaussian innovations (Ljung, ch. 7),
//! scaled so that the cost stays in the air's K². The weight is held at the
//! starting spec: one that moved with the parameters would let the fit lower
//! the cost by predicting more noise rather than by predicting better (the
//! likelihood's log-determinant term, which least squares leaves out). The
//! reported RMSE tables are unweighted, in K, for the air and the water.
//!
//! Trial values are not held to the rail's design-load check
//! (`GreenhouseModel::without_design_check`): the check asks something of
//! the spec the controllers run on, not of the model, and a fit that met it
//! would stop at its edge rather than at the log's values. `identify`
//! (the command) checks the identified spec before it writes it.
//!
//! ## References
//! L. Ljung, *System Identification: Theory for the User*, 2nd ed.,
//! Prentice Hall, 1999, ch. 7 (prediction-error methods) and 9.
//! W. K. Newey and K. D. West, "A simple, positive semi-definite,
//! heteroskedasticity and autocorrelation consistent covariance matrix",
//! Econometrica 55(3), 1987, 703–708.

use std::sync::Mutex;

use argmin::core::{CostFunction, Executor, Gradient, Hessian, State};
use argmin::solver::trustregion::{Steihaug, TrustRegion};
use faer::Mat;

use crate::discretize::{GreenhouseModel, ModelError};
use crate::kalman::{steady_state_predictor, steady_state_predictor_measuring, KalmanError, NoiseAssumptions};
use crate::rc::NodeResolution;
use crate::spec::GreenhouseSpec;

mod covariance;

pub mod params;
pub mod predict;
mod problem;
pub mod record;
mod solver;

use covariance::{covariances, gram};
use problem::{half_sum_sq, FitProblem};
use solver::GaussNewtonTrustRegion;

use crate::formats::log::{GreenhouseLog, LogError};
use params::{coordinates, spec_at, Param, PIPE_PARAMS};
use predict::{
    lead_rmse, pipe_lead_rmse, plan_windows, predict_windows, Gains, LeadRmse, Window, WindowPlan, WindowRules,
};

/// Stop when the Gauss–Newton model's predicted decrease is below this share of the cost.
pub const CONVERGED_REL_DECREASE: f64 = 1e-9;
/// Relative standard error above which a parameter counts as not determined.
pub const DETERMINED_REL_STD: f64 = 0.25;
/// Central-difference step in the unconstrained coordinates.
const FD_STEP: f64 = 1e-5;

/// The parameters fitted by default: those that two weeks of hourly air
/// temperature determine on the structure-matched test plants.
pub const DEFAULT_PARAMS: [Param; 5] = [
    Param::EnvelopeUa,
    Param::AirCapacity,
    Param::SolarTransmittance,
    Param::SolarToAir,
    Param::FloorCapacity,
];

/// The parameters fitted by default on `spec`: [`DEFAULT_PARAMS`], and the
/// rail's [`PIPE_PARAMS`] on a pipe-heated spec.
pub fn default_params(spec: &GreenhouseSpec) -> Vec<Param> {
    let mut p = DEFAULT_PARAMS.to_vec();
    if spec.heater.pipe.is_some() {
        p.extend(PIPE_PARAMS);
    }
    p
}

#[derive(Debug, Clone, PartialEq)]
pub struct IdentifyOptions {
    pub params: Vec<Param>,
    /// H [h] of the fitted prediction error and the reported H-step RMSE.
    pub horizon: usize,
    /// The last share of the log's hours held out from the fit.
    pub holdout_fraction: f64,
    pub burn_in_h: usize,
    /// Air at or above this is treated as vented [°C].
    pub max_air_c: f64,
    pub noise: NoiseAssumptions,
    pub max_iters: u64,
    /// Newey–West lag of the covariance [h].
    pub hac_lag_h: usize,
}

impl Default for IdentifyOptions {
    fn default() -> Self {
        IdentifyOptions {
            params: DEFAULT_PARAMS.to_vec(),
            horizon: 5,
            holdout_fraction: 0.5,
            burn_in_h: 24,
            max_air_c: 34.5,
            noise: NoiseAssumptions::default(),
            max_iters: 60,
            hac_lag_h: 24,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum IdentifyError {
    #[error("option {name} = {value}: {why}")]
    BadOption {
        name: &'static str,
        value: String,
        why: &'static str,
    },
    #[error(
        "{path}: only {got} usable windows in the fit part (need at least {need}: H = {horizon} h of logged heating, \
         weather and air after a {burn_in} h burn-in)"
    )]
    TooFewWindows {
        path: String,
        got: usize,
        need: usize,
        horizon: usize,
        burn_in: usize,
    },
    #[error("the starting spec gives no model: {0}")]
    Model(#[from] ModelError),
    #[error("the starting spec gives no Kalman predictor: {0}")]
    Kalman(#[from] KalmanError),
    #[error("the optimiser failed: {0}")]
    Optimiser(String),
    #[error(transparent)]
    Log(#[from] LogError),
    #[error("option params: {param} describes a pipe rail, and the spec heats the air (heater.kind = \"air\")")]
    NotApplicable { param: &'static str },
}

/// One fitted parameter.
#[derive(Debug, Clone, PartialEq)]
pub struct Estimate {
    pub param: Param,
    pub spec_value: f64,
    pub value: f64,
    /// Standard error (sandwich covariance) in the value's unit.
    pub std: f64,
    /// Naive σ̂²(JᵀJ)⁻¹ standard error, for comparison.
    pub naive_std: f64,
}

impl Estimate {
    pub fn determined(&self) -> bool {
        self.std.is_finite() && self.std <= DETERMINED_REL_STD * self.value.abs()
    }
}

/// RMSE of one model on one part of the log, at lead 1 and lead H.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PartRmse {
    pub one_step: LeadRmse,
    pub h_step: LeadRmse,
}

/// The validation table: spec and identified model on the fit and held-out parts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Validation {
    pub spec_fit: PartRmse,
    pub spec_holdout: PartRmse,
    pub identified_fit: PartRmse,
    pub identified_holdout: PartRmse,
}

/// What [`identify`] found.
#[derive(Debug, Clone)]
pub struct Identification {
    pub spec: GreenhouseSpec,
    pub estimates: Vec<Estimate>,
    /// Correlation of the estimates (sandwich covariance).
    pub correlation: Vec<Vec<f64>>,
    pub iterations: u64,
    pub termination: String,
    pub cost_start: f64,
    pub cost_end: f64,
    /// Windows (decision hours) in the fit and held-out parts.
    pub windows_fit: usize,
    pub windows_holdout: usize,
    pub fit_start_utc: i64,
    /// First held-out hour.
    pub holdout_start_utc: i64,
    /// One past the last hour of the log.
    pub end_utc: i64,
    pub validation: Validation,
    /// The same table for the pipe water (a pipe-heated greenhouse's log).
    pub pipe_validation: Option<Validation>,
    /// The water errors' weight w in the cost (a pipe-heated greenhouse's log).
    pub pipe_weight: Option<f64>,
    pub options: IdentifyOptions,
}

impl IdentifyOptions {
    pub fn check(&self) -> Result<(), IdentifyError> {
        let bad = |name, value: String, why| Err(IdentifyError::BadOption { name, value, why });
        if self.params.is_empty() {
            return bad("params", String::new(), "name at least one parameter");
        }
        for (i, p) in self.params.iter().enumerate() {
            if self.params[..i].contains(p) {
                return bad("params", p.name().to_string(), "named twice");
            }
        }
        if self.horizon == 0 || self.horizon > 48 {
            return bad("horizon", self.horizon.to_string(), "must lie in [1, 48] h");
        }
        if !(self.holdout_fraction > 0.0 && self.holdout_fraction < 1.0) {
            return bad(
                "holdout_fraction",
                self.holdout_fraction.to_string(),
                "must lie in (0, 1)",
            );
        }
        if !self.max_air_c.is_finite() {
            return bad("max_air_c", self.max_air_c.to_string(), "must be a finite temperature");
        }
        if self.max_iters == 0 {
            return bad("max_iters", "0".into(), "must be at least 1");
        }
        Ok(())
    }

    fn rules(&self, ground_c: f64) -> WindowRules {
        WindowRules {
            horizon: self.horizon,
            burn_in_h: self.burn_in_h,
            max_air_c: self.max_air_c,
            ground_c,
        }
    }
}

/// The model of a spec and its Kalman predictor gain.
pub fn model_and_gain(
    spec: &GreenhouseSpec,
    noise: &NoiseAssumptions,
) -> Result<(GreenhouseModel, Vec<f64>), IdentifyError> {
    let model = GreenhouseModel::from_spec(spec.clone(), NodeResolution::PerElement)?;
    let gain = steady_state_predictor(&model.discrete, noise)?.gain;
    Ok((model, gain))
}

/// A model, its predictor's gains and, measuring the water, the innovation
/// variances (S_air, S_pipe) [K²].
pub type ModelAndGains = (GreenhouseModel, Gains, Option<(f64, f64)>);

/// The model of a spec (not held to the rail's design check) and the
/// predictor's gains: the controller's for the air alone and, when
/// `measure_pipe` and the model has a pipe node, the gain measuring air and
/// water with the innovation variances (S_air, S_pipe) of that predictor.
pub fn model_and_gains(
    spec: &GreenhouseSpec,
    noise: &NoiseAssumptions,
    measure_pipe: bool,
) -> Result<ModelAndGains, IdentifyError> {
    let model = GreenhouseModel::without_design_check(spec.clone(), NodeResolution::PerElement)?;
    let air = steady_state_predictor(&model.discrete, noise)?.gain;
    let mut gains = Gains {
        air,
        air_and_pipe: None,
    };
    let mut innovation = None;
    if let Some(node) = model.network.pipe_node().filter(|_| measure_pipe) {
        let measured = [
            (ddrmpc_online::model::AIR, noise.measurement_std_k),
            (node, noise.pipe_measurement_std_k),
        ];
        let p = steady_state_predictor_measuring(&model.discrete, noise, &measured)?;
        innovation = Some((p.innovation_k2[0][0], p.innovation_k2[1][1]));
        gains.air_and_pipe = Some((node, p.gain));
    }
    Ok((model, gains, innovation))
}

/// The windows of `spec`'s model along `log` (the water measured too when
/// the log has `pipe_c` and the model a pipe node).
pub fn spec_windows(
    spec: &GreenhouseSpec,
    log: &GreenhouseLog,
    rules: &WindowRules,
    plan: &WindowPlan,
    noise: &NoiseAssumptions,
) -> Result<Vec<Window>, IdentifyError> {
    let (model, gains, _) = model_and_gains(spec, noise, log.report.pipe_column.is_some())?;
    Ok(predict_windows(&model, &gains, log, rules, plan))
}

/// Lead-1 and lead-H RMSE of the air over `windows`.
pub fn part_rmse(windows: &[&Window], log: &GreenhouseLog, horizon: usize) -> PartRmse {
    PartRmse {
        one_step: lead_rmse(windows, log, 1),
        h_step: lead_rmse(windows, log, horizon),
    }
}

fn pipe_part_rmse(windows: &[&Window], log: &GreenhouseLog, horizon: usize) -> PartRmse {
    PartRmse {
        one_step: pipe_lead_rmse(windows, log, 1),
        h_step: pipe_lead_rmse(windows, log, horizon),
    }
}

/// The log's windows cut at the split: all, the fit part's (targets before
/// the split) and the held-out part's (decision hours from it).
fn split_plans(log: &GreenhouseLog, rules: &WindowRules, split: usize) -> (WindowPlan, WindowPlan, WindowPlan) {
    let all = plan_windows(log, rules);
    let h = rules.horizon;
    let part = |keep: &dyn Fn(usize) -> bool| WindowPlan {
        windows: all.windows.iter().filter(|w| keep(w.start)).cloned().collect(),
    };
    let fit = part(&|t| t + h < split);
    let holdout = part(&|t| t >= split);
    (all, fit, holdout)
}

/// What `base` and `log` must agree on before a fit: the log's columns and
/// the heater, the parameters and the rail.
fn check_inputs(base: &GreenhouseSpec, log: &GreenhouseLog, options: &IdentifyOptions) -> Result<(), IdentifyError> {
    options.check()?;
    log.check_heater(base.heater.pipe.is_some())?;
    if let Some(p) = options.params.iter().find(|p| !p.applies(base)) {
        return Err(IdentifyError::NotApplicable { param: p.name() });
    }
    // The starting spec must give a model (its rail held to the design check).
    model_and_gain(base, &options.noise)?;
    Ok(())
}

/// The water errors' weight w = √(S_air / S_pipe) at `base` (`None`: the log has no water).
fn pipe_weight(
    base: &GreenhouseSpec,
    log: &GreenhouseLog,
    noise: &NoiseAssumptions,
) -> Result<Option<f64>, IdentifyError> {
    if log.report.pipe_column.is_none() {
        return Ok(None);
    }
    let (_, _, innovation) = model_and_gains(base, noise, true)?;
    Ok(innovation.map(|(air, pipe)| (air / pipe).sqrt()))
}

/// Run argmin from `z0`: the best coordinates, iterations and termination.
fn optimise<'a>(
    problem: FitProblem<'a>,
    z0: &[f64],
    max_iters: u64,
) -> Result<(FitProblem<'a>, Vec<f64>, u64, String), IdentifyError> {
    let solver = GaussNewtonTrustRegion {
        inner: TrustRegion::new(Steihaug::new().with_max_iters(50))
            .with_radius(0.5)
            .and_then(|t| t.with_max_radius(5.0))
            .map_err(|e| IdentifyError::Optimiser(e.to_string()))?,
    };
    let mut result = Executor::new(problem, solver)
        .configure(|s| s.param(z0.to_vec()).max_iters(max_iters))
        .run()
        .map_err(|e| IdentifyError::Optimiser(e.to_string()))?;
    let state = result.state();
    let z = state
        .get_best_param()
        .cloned()
        .ok_or_else(|| IdentifyError::Optimiser("no parameter vector after the run".into()))?;
    let iterations = state.get_iter();
    let termination = state
        .get_termination_reason()
        .map_or_else(|| "not terminated".to_string(), |r| r.text().to_string());
    let problem = result.problem.take_problem().expect("the executor returns the problem");
    Ok((problem, z, iterations, termination))
}

/// The estimates at `z` with their sandwich and naive standard errors, and their correlation.
fn estimates_at(
    base: &GreenhouseSpec,
    spec: &GreenhouseSpec,
    params: &[Param],
    z: &[f64],
    cov: &[Vec<f64>],
    naive: &[Vec<f64>],
) -> (Vec<Estimate>, Vec<Vec<f64>>) {
    let estimates = params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (value, d) = p.from_coordinate(spec, z[i]);
            Estimate {
                param: *p,
                spec_value: p.value(base),
                value,
                std: d.abs() * cov[i][i].sqrt(),
                naive_std: d.abs() * naive[i][i].sqrt(),
            }
        })
        .collect();
    let p = params.len();
    let correlation = (0..p)
        .map(|a| (0..p).map(|b| cov[a][b] / (cov[a][a] * cov[b][b]).sqrt()).collect())
        .collect();
    (estimates, correlation)
}

/// The validation tables of the air and (with `pipe_c`) the water: spec
/// and identified model on the fit and held-out parts.
fn validate_fit(
    base: &GreenhouseSpec,
    spec: &GreenhouseSpec,
    log: &GreenhouseLog,
    rules: &WindowRules,
    all: &WindowPlan,
    split: usize,
    noise: &NoiseAssumptions,
) -> Result<(Validation, Option<Validation>), IdentifyError> {
    let h = rules.horizon;
    let all_spec = spec_windows(base, log, rules, all, noise)?;
    let all_fit = spec_windows(spec, log, rules, all, noise)?;
    let table = |rmse: fn(&[&Window], &GreenhouseLog, usize) -> PartRmse| {
        let part = |ws: &[Window], keep: &dyn Fn(usize) -> bool| -> PartRmse {
            let sel: Vec<&Window> = ws.iter().filter(|w| keep(w.start)).collect();
            rmse(&sel, log, h)
        };
        let in_fit = |t: usize| t + h < split;
        let in_holdout = |t: usize| t >= split;
        Validation {
            spec_fit: part(&all_spec, &in_fit),
            spec_holdout: part(&all_spec, &in_holdout),
            identified_fit: part(&all_fit, &in_fit),
            identified_holdout: part(&all_fit, &in_holdout),
        }
    };
    let pipe = log.report.pipe_column.map(|_| table(pipe_part_rmse));
    Ok((table(part_rmse), pipe))
}

/// Identify `options.params` of `base` from `log`.
pub fn identify(
    base: &GreenhouseSpec,
    log: &GreenhouseLog,
    options: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    check_inputs(base, log, options)?;
    let rules = options.rules(base.ground.temp_c);
    let h = options.horizon;
    let n = log.hours.len();
    let split = ((n as f64) * (1.0 - options.holdout_fraction)).round() as usize;
    let (all, fit_plan, holdout_plan) = split_plans(log, &rules, split);
    let need = 4 * options.params.len().max(6);
    if fit_plan.windows.len() < need {
        return Err(IdentifyError::TooFewWindows {
            path: log.path.display().to_string(),
            got: fit_plan.windows.len(),
            need,
            horizon: h,
            burn_in: options.burn_in_h,
        });
    }
    let weight = pipe_weight(base, log, &options.noise)?;
    let problem = FitProblem {
        base,
        params: &options.params,
        log,
        rules,
        plan: &fit_plan,
        noise: options.noise,
        pipe_weight: weight.unwrap_or(0.0),
        cache: Mutex::new(None),
    };
    let z0 = coordinates(base, &options.params);
    let cost_start = problem.residuals(&z0).map(|r| half_sum_sq(&r))?;
    let (problem, z, iterations, termination) = optimise(problem, &z0, options.max_iters)?;
    let (r, j) = problem.jacobian(&z)?;
    let cost_end = half_sum_sq(&r);
    let block = r.len() / fit_plan.windows.len().max(1);
    let (cov, naive) = covariances(&fit_plan, &r, &j, block, options.hac_lag_h);

    let spec = spec_at(base, &options.params, &z);
    let (estimates, correlation) = estimates_at(base, &spec, &options.params, &z, &cov, &naive);
    let (validation, pipe_validation) = validate_fit(base, &spec, log, &rules, &all, split, &options.noise)?;
    let hour = |i: usize| log.start_utc + i as i64 * ddrmpc_online::time::HOUR_S;
    Ok(Identification {
        spec,
        estimates,
        correlation,
        iterations,
        termination,
        cost_start,
        cost_end,
        windows_fit: fit_plan.windows.len(),
        windows_holdout: holdout_plan.windows.len(),
        fit_start_utc: log.start_utc,
        holdout_start_utc: hour(split),
        end_utc: hour(n),
        validation,
        pipe_validation,
        pipe_weight: weight,
        options: options.clone(),
    })
}

#[cfg(test)]
mod refusals;

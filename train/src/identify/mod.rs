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
//! ## References
//! L. Ljung, *System Identification: Theory for the User*, 2nd ed.,
//! Prentice Hall, 1999, ch. 7 (prediction-error methods) and 9.
//! W. K. Newey and K. D. West, "A simple, positive semi-definite,
//! heteroskedasticity and autocorrelation consistent covariance matrix",
//! Econometrica 55(3), 1987, 703–708.

use std::sync::Mutex;

use argmin::core::{
    CostFunction, Executor, Gradient, Hessian, IterState, Problem, Solver, State, TerminationReason, TerminationStatus,
    KV,
};
use argmin::solver::trustregion::{Steihaug, TrustRegion};
use faer::Mat;

use crate::discretize::{GreenhouseModel, ModelError};
use crate::kalman::{steady_state_predictor, KalmanError, NoiseAssumptions};
use crate::rc::NodeResolution;
use crate::spec::GreenhouseSpec;

pub mod log;
pub mod params;
pub mod predict;
pub mod record;

use log::GreenhouseLog;
use params::{coordinates, spec_at, Param};
use predict::{lead_rmse, plan_windows, predict_windows, LeadRmse, Window, WindowPlan, WindowRules};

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

/// The windows of `spec`'s model along `log`.
pub fn spec_windows(
    spec: &GreenhouseSpec,
    log: &GreenhouseLog,
    rules: &WindowRules,
    plan: &WindowPlan,
    noise: &NoiseAssumptions,
) -> Result<Vec<Window>, IdentifyError> {
    let (model, gain) = model_and_gain(spec, noise)?;
    Ok(predict_windows(&model, &gain, log, rules, plan))
}

/// Lead-1 and lead-H RMSE of `windows`.
pub fn part_rmse(windows: &[&Window], log: &GreenhouseLog, horizon: usize) -> PartRmse {
    PartRmse {
        one_step: lead_rmse(windows, log, 1),
        h_step: lead_rmse(windows, log, horizon),
    }
}

/// The last Jacobian: (z, residuals, J rows).
type JacobianAt = (Vec<f64>, Vec<f64>, Vec<Vec<f64>>);

struct FitProblem<'a> {
    base: &'a GreenhouseSpec,
    params: &'a [Param],
    log: &'a GreenhouseLog,
    rules: WindowRules,
    plan: &'a WindowPlan,
    noise: NoiseAssumptions,
    cache: Mutex<Option<JacobianAt>>,
}

impl FitProblem<'_> {
    /// Residuals, window by window, H per window (0 where a lead has no target).
    fn residuals(&self, z: &[f64]) -> Result<Vec<f64>, IdentifyError> {
        let spec = spec_at(self.base, self.params, z);
        let windows = spec_windows(&spec, self.log, &self.rules, self.plan, &self.noise)?;
        debug_assert_eq!(windows.len(), self.plan.windows.len());
        Ok(windows
            .iter()
            .flat_map(|w| w.errors.iter().map(|e| e.unwrap_or(0.0)))
            .collect())
    }

    /// Residuals and Jacobian rows (one per residual) at `z`.
    fn jacobian(&self, z: &[f64]) -> Result<(Vec<f64>, Vec<Vec<f64>>), IdentifyError> {
        if let Some((cz, r, j)) = &*self.cache.lock().expect("cache lock") {
            if cz.as_slice() == z {
                return Ok((r.clone(), j.clone()));
            }
        }
        let r = self.residuals(z)?;
        let p = z.len();
        let mut j = vec![vec![0.0; p]; r.len()];
        for c in 0..p {
            let mut zp = z.to_vec();
            let mut zm = z.to_vec();
            zp[c] += FD_STEP;
            zm[c] -= FD_STEP;
            let rp = self.residuals(&zp)?;
            let rm = self.residuals(&zm)?;
            for (row, (a, b)) in j.iter_mut().zip(rp.iter().zip(&rm)) {
                row[c] = (a - b) / (2.0 * FD_STEP);
            }
        }
        *self.cache.lock().expect("cache lock") = Some((z.to_vec(), r.clone(), j.clone()));
        Ok((r, j))
    }
}

fn half_sum_sq(r: &[f64]) -> f64 {
    0.5 * r.iter().map(|v| v * v).sum::<f64>()
}

impl CostFunction for FitProblem<'_> {
    type Param = Vec<f64>;
    type Output = f64;

    fn cost(&self, z: &Self::Param) -> Result<f64, argmin::core::Error> {
        // A step into parameters that give no model is a step the trust region rejects.
        Ok(self.residuals(z).map_or(f64::INFINITY, |r| half_sum_sq(&r)))
    }
}

impl Gradient for FitProblem<'_> {
    type Param = Vec<f64>;
    type Gradient = Vec<f64>;

    fn gradient(&self, z: &Self::Param) -> Result<Vec<f64>, argmin::core::Error> {
        let (r, j) = self.jacobian(z)?;
        let mut g = vec![0.0; z.len()];
        for (ri, row) in r.iter().zip(&j) {
            for (gc, jc) in g.iter_mut().zip(row) {
                *gc += jc * ri;
            }
        }
        Ok(g)
    }
}

impl Hessian for FitProblem<'_> {
    type Param = Vec<f64>;
    type Hessian = Vec<Vec<f64>>;

    fn hessian(&self, z: &Self::Param) -> Result<Vec<Vec<f64>>, argmin::core::Error> {
        let (_, j) = self.jacobian(z)?;
        Ok(gram(&j))
    }
}

/// JᵀJ of Jacobian rows.
fn gram(rows: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let p = rows.first().map_or(0, Vec::len);
    let mut h = vec![vec![0.0; p]; p];
    for row in rows {
        for a in 0..p {
            for b in 0..p {
                h[a][b] += row[a] * row[b];
            }
        }
    }
    h
}

/// Inverse of a symmetric positive semi-definite matrix through its
/// eigendecomposition; eigenvalues below 1e-12 × the largest are treated as
/// infinite variance (the returned entries along them are infinite).
fn psd_inverse(m: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let p = m.len();
    let a = Mat::from_fn(p, p, |i, j| 0.5 * (m[i][j] + m[j][i]));
    let Ok(eig) = a.self_adjoint_eigen(faer::Side::Lower) else {
        return vec![vec![f64::INFINITY; p]; p];
    };
    let s = eig.S();
    let u = eig.U();
    let top = (0..p).map(|i| s[i]).fold(0.0f64, f64::max);
    let mut out = vec![vec![0.0; p]; p];
    for k in 0..p {
        let inv = if s[k] > 1e-12 * top { 1.0 / s[k] } else { f64::INFINITY };
        for i in 0..p {
            for j in 0..p {
                let v = u[(i, k)] * u[(j, k)];
                if v != 0.0 {
                    out[i][j] += v * inv;
                }
            }
        }
    }
    out
}

fn mat_mul(a: &[Vec<f64>], b: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let (n, k, m) = (a.len(), b.len(), b.first().map_or(0, Vec::len));
    (0..n)
        .map(|i| (0..m).map(|j| (0..k).map(|l| a[i][l] * b[l][j]).sum()).collect())
        .collect()
}

/// The sandwich covariance of the coordinates: (JᵀJ)⁻¹ S (JᵀJ)⁻¹ with S the
/// Newey–West sum of the windows' score products up to `lag` hours apart.
/// Also returns the naive σ̂²(JᵀJ)⁻¹.
fn covariances(
    plan: &WindowPlan,
    r: &[f64],
    j: &[Vec<f64>],
    horizon: usize,
    lag: usize,
) -> (Vec<Vec<f64>>, Vec<Vec<f64>>) {
    let p = j.first().map_or(0, Vec::len);
    let bread = psd_inverse(&gram(j));
    let scores: Vec<Vec<f64>> = (0..plan.windows.len())
        .map(|w| {
            let mut s = vec![0.0; p];
            for k in 0..horizon {
                let i = w * horizon + k;
                for (sc, jc) in s.iter_mut().zip(&j[i]) {
                    *sc += jc * r[i];
                }
            }
            s
        })
        .collect();
    let mut meat = vec![vec![0.0; p]; p];
    for (a, sa) in scores.iter().enumerate() {
        let ta = plan.windows[a].0;
        for (b, sb) in scores.iter().enumerate().skip(a) {
            let gap = plan.windows[b].0 - ta;
            if gap > lag {
                break;
            }
            let w = 1.0 - gap as f64 / (lag + 1) as f64;
            for x in 0..p {
                for y in 0..p {
                    let v = sa[x] * sb[y];
                    if a == b {
                        meat[x][y] += v;
                    } else {
                        meat[x][y] += w * (v + sb[x] * sa[y]);
                    }
                }
            }
        }
    }
    let sandwich = mat_mul(&mat_mul(&bread, &meat), &bread);
    let n_res = r.iter().filter(|v| **v != 0.0).count();
    let dof = n_res.saturating_sub(p).max(1) as f64;
    let sigma2 = 2.0 * half_sum_sq(r) / dof;
    let naive = bread
        .iter()
        .map(|row| row.iter().map(|v| v * sigma2).collect())
        .collect();
    (sandwich, naive)
}

/// argmin's trust region with a stopping rule on the Gauss–Newton model.
#[derive(Clone)]
struct GaussNewtonTrustRegion {
    inner: TrustRegion<Steihaug<Vec<f64>, f64>, f64>,
}

type FitState = IterState<Vec<f64>, Vec<f64>, (), Vec<Vec<f64>>, (), f64>;

impl<'a> Solver<FitProblem<'a>, FitState> for GaussNewtonTrustRegion {
    fn name(&self) -> &str {
        "trust region (Steihaug) on the Gauss–Newton Hessian"
    }

    fn init(
        &mut self,
        problem: &mut Problem<FitProblem<'a>>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), argmin::core::Error> {
        self.inner.init(problem, state)
    }

    fn next_iter(
        &mut self,
        problem: &mut Problem<FitProblem<'a>>,
        state: FitState,
    ) -> Result<(FitState, Option<KV>), argmin::core::Error> {
        self.inner.next_iter(problem, state)
    }

    fn terminate(&mut self, state: &FitState) -> TerminationStatus {
        let (Some(g), Some(h)) = (state.get_gradient(), state.get_hessian()) else {
            return TerminationStatus::NotTerminated;
        };
        // Predicted decrease of a full Gauss–Newton step: ½ gᵀ H⁺ g.
        let hinv = psd_inverse(h);
        let mut dec = 0.0;
        for (a, ga) in g.iter().enumerate() {
            for (b, gb) in g.iter().enumerate() {
                if hinv[a][b].is_finite() {
                    dec += 0.5 * ga * hinv[a][b] * gb;
                }
            }
        }
        if dec <= CONVERGED_REL_DECREASE * state.get_cost().max(f64::MIN_POSITIVE) {
            TerminationStatus::Terminated(TerminationReason::SolverConverged)
        } else {
            TerminationStatus::NotTerminated
        }
    }
}

/// Identify `options.params` of `base` from `log`.
pub fn identify(
    base: &GreenhouseSpec,
    log: &GreenhouseLog,
    options: &IdentifyOptions,
) -> Result<Identification, IdentifyError> {
    options.check()?;
    let rules = options.rules(base.ground.temp_c);
    let h = options.horizon;
    let n = log.hours.len();
    let split = ((n as f64) * (1.0 - options.holdout_fraction)).round() as usize;
    let all = plan_windows(log, &rules);
    let fit_plan = WindowPlan {
        windows: all.windows.iter().filter(|(t, _)| t + h < split).cloned().collect(),
    };
    let holdout_plan = WindowPlan {
        windows: all.windows.iter().filter(|(t, _)| *t >= split).cloned().collect(),
    };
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
    // The starting spec must give a model.
    model_and_gain(base, &options.noise)?;
    let problem = FitProblem {
        base,
        params: &options.params,
        log,
        rules,
        plan: &fit_plan,
        noise: options.noise,
        cache: Mutex::new(None),
    };
    let z0 = coordinates(base, &options.params);
    let cost_start = problem.residuals(&z0).map(|r| half_sum_sq(&r))?;
    let solver = GaussNewtonTrustRegion {
        inner: TrustRegion::new(Steihaug::new().with_max_iters(50))
            .with_radius(0.5)
            .and_then(|t| t.with_max_radius(5.0))
            .map_err(|e| IdentifyError::Optimiser(e.to_string()))?,
    };
    let result = Executor::new(problem, solver)
        .configure(|s| s.param(z0.clone()).max_iters(options.max_iters))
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
    let problem = result
        .problem
        .problem
        .as_ref()
        .expect("the executor returns the problem");
    let (r, j) = problem.jacobian(&z)?;
    let cost_end = half_sum_sq(&r);
    let (cov, naive) = covariances(&fit_plan, &r, &j, h, options.hac_lag_h);

    let spec = spec_at(base, &options.params, &z);
    let estimates: Vec<Estimate> = options
        .params
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let (value, d) = p.from_coordinate(&spec, z[i]);
            Estimate {
                param: *p,
                spec_value: p.value(base),
                value,
                std: d.abs() * cov[i][i].sqrt(),
                naive_std: d.abs() * naive[i][i].sqrt(),
            }
        })
        .collect();
    let p = options.params.len();
    let correlation = (0..p)
        .map(|a| (0..p).map(|b| cov[a][b] / (cov[a][a] * cov[b][b]).sqrt()).collect())
        .collect();

    let validation = {
        let all_spec = spec_windows(base, log, &rules, &all, &options.noise)?;
        let all_fit = spec_windows(&spec, log, &rules, &all, &options.noise)?;
        let part = |ws: &[Window], keep: &dyn Fn(usize) -> bool| -> PartRmse {
            let sel: Vec<&Window> = ws.iter().filter(|w| keep(w.start)).collect();
            part_rmse(&sel, log, h)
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
        options: options.clone(),
    })
}

//! The strategies of the evaluation (ARCHITECTURE §8) and the closed loop that runs
//! one of them against the plant.
//!
//! Every MPC strategy is the online library's [`Controller`], the deployed
//! code. PB is CEMPC fed the observed weather of t..t+H−1 as its forecast.
//! RBC heats with a fixed C = 60 kW whenever the air at the start of hour t
//! is at or below the floor of that same hour t plus δ = 7 °C (the floor the
//! grower sees on the wall clock when the rule decides).
//!
//! Time convention (ARCHITECTURE §8): x_t is the state at the start of hour t; the
//! decision at t sees x_t and forecasts for t..t+H−1, and the floors of
//! t+1..t+H; u_t and the observed v_t act over [t, t+1).

use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use ddrmpc_online::artifact::{Artifact, SvcSet};
use ddrmpc_online::step::{ControllerOptions, Mode, StepError};
use ddrmpc_online::time::HOUR_S;

use super::climate_computer::LoopSettings;
use super::data::EvalWeather;
pub use super::inside_hour::{initial_state, step_floor_c, substep_artifact, INITIAL_TEMP_C};
pub use super::metrics::Trajectory;
use super::plant::Plant;
use crate::calibrate::theta_for;

/// RBC heating power C [W] (the paper's 60 kW).
pub const RBC_HEATING_W: f64 = 60_000.0;
/// RBC switch-off margin δ above the floor [K].
pub const RBC_DELTA_K: f64 = 7.0;
pub use super::strategy_id::{
    FrontierPoint, SetFamily, StrategyId, SupervisorPlan, FRONTIER_EPSILONS, RMPC_OMEGAS, SUP_MARGIN_K,
};

/// Every strategy name, in report order.
pub fn all_names() -> Vec<String> {
    StrategyId::all().iter().map(ToString::to_string).collect()
}

/// The strategies run when none are named: the bounds and baselines, the
/// RMPC Ω sweep, the paper's DDRMPC, and the lead-aware clear-sky family
/// with its frontier (the project's best sets on the training seasons; the
/// regime family too with `--regimes`); `--strategies all` runs [`all_names`].
pub fn default_names() -> Vec<String> {
    StrategyId::all()
        .into_iter()
        .filter(|s| s.is_default())
        .map(|s| s.to_string())
        .collect()
}

/// Strategies that need artifacts fitted with `--regimes`.
pub fn needs_regimes(name: &str) -> bool {
    StrategyId::parse(name).is_some_and(StrategyId::needs_regimes)
}

/// Strategies that decide inside the hour (PB_sub, CEMPC_15m, the loops):
/// they need a plant with sub-steps.
pub fn decides_inside_the_hour(name: &str) -> bool {
    matches!(
        StrategyId::parse(name),
        Some(StrategyId::Loop { .. } | StrategyId::PbSub | StrategyId::CempcSub | StrategyId::Supervised { .. })
    )
}

/// The climate computer's loops (alone or supervised), which need the
/// training season's tuning.
pub fn needs_loop_tuning(name: &str) -> bool {
    matches!(
        StrategyId::parse(name),
        Some(StrategyId::Loop { .. } | StrategyId::Supervised { .. })
    )
}

/// Strategies that need the daily-calibration artifact.
pub fn needs_wide(name: &str) -> bool {
    StrategyId::parse(name).is_some_and(StrategyId::needs_wide)
}

/// How a strategy decides.
#[derive(Debug, Clone, PartialEq)]
pub enum Kind {
    /// CEMPC with the observed weather as its forecast.
    PerfectForecast,
    /// Heat `heating_w` when air ≤ floor(t) + `delta_k`.
    RuleBased { heating_w: f64, delta_k: f64 },
    /// The online controller in `mode` on the forecast archive.
    Mpc(Mode),
    /// The climate computer's loop (`LOOP`, `LOOP_m<margin>`): deciding at
    /// every plant sub-step; `settings` are the training season's tuning,
    /// filled in by [`super::simulate_strategies`] (`margin_k`: the sweep's
    /// margin instead of the tuned one).
    Loop {
        margin_k: Option<f64>,
        settings: Option<LoopSettings>,
    },
    /// Perfect information deciding every `decision_s` with the floor at
    /// every decision step (`PB_sub`).
    PerfectSub { decision_s: f64 },
    /// CEMPC deciding every `decision_s` on the forecast issued at the hour,
    /// held per hour, the floor at every decision step (`CEMPC_15m`).
    CertaintySub { decision_s: f64 },
    /// An MPC in `mode` supervising the climate computer's loop (`SUP_*`,
    /// ARCHITECTURE §8.5): deciding every `decision_s`, its plan's water
    /// (pipes) or air (air heater) at the decision step's end the loop's
    /// setpoint floor; the loop at `margin_k` with the training season's
    /// gains (`settings`, filled in like LOOP's).
    Supervised {
        mode: Mode,
        decision_s: f64,
        margin_k: f64,
        settings: Option<LoopSettings>,
    },
}

/// CEMPC_15m's decision step [s].
pub const CEMPC_SUB_DECISION_S: f64 = 900.0;

/// PB_sub's decision step [s].
pub const PB_SUB_DECISION_S: f64 = 300.0;

#[derive(Debug, Clone)]
pub struct Strategy {
    pub name: String,
    pub kind: Kind,
    /// The controller's artifact (for RBC: only its schedule is used).
    pub artifact: Arc<Artifact>,
    /// Nightly retraining: from each hour (sorted), the controller is
    /// rebuilt from that artifact; empty for frozen sets.
    pub switches: Vec<(i64, Arc<Artifact>)>,
}

#[derive(Debug, thiserror::Error)]
pub enum StrategyError {
    #[error("unknown strategy `{0}` (known: {known})", known = all_names().join(", "))]
    Unknown(String),
    #[error("strategies DDRMPC_wide, DDRMPC_lead_wide, DDRMPC_lcs_wide and DDRMPC_reg_wide need --artifact-wide (an artifact fitted with daily calibration)")]
    NoWideArtifact,
    #[error("{set} set: {reason}")]
    Theta { set: &'static str, reason: String },
    #[error("strategy {name}: cannot build the controller: {source}")]
    Controller { name: String, source: StepError },
    #[error("strategy {0}: the climate computer's loop is tuned on the training season, which this run was not given")]
    LoopUntuned(String),
    #[error("strategy {name}: {why}")]
    Substep { name: String, why: String },
}

fn retheta(set: &mut SvcSet, name: &'static str, epsilon: f64) -> Result<(), StrategyError> {
    if set.calibration_scores.windows(2).any(|w| w[0] > w[1]) {
        return Err(StrategyError::Theta {
            set: name,
            reason: "calibration_scores are not ascending".into(),
        });
    }
    let (theta, k) = theta_for(&set.calibration_scores, epsilon, set.beta).map_err(|e| StrategyError::Theta {
        set: name,
        reason: e.to_string(),
    })?;
    set.theta = theta;
    set.epsilon = epsilon;
    set.order_statistic_k = k;
    for (i, p) in set.prefixes.iter_mut().enumerate() {
        let (theta, k) = theta_for(&p.calibration_scores, epsilon, set.beta).map_err(|e| StrategyError::Theta {
            set: name,
            reason: format!("prefix {}: {e}", i + 1),
        })?;
        p.theta = theta;
        p.order_statistic_k = k;
    }
    Ok(())
}

/// The artifact with both sets recalibrated to `epsilon` from their stored
/// calibration scores (same fit, same calibration samples, new order statistic).
pub fn with_epsilon(artifact: &Artifact, epsilon: f64) -> Result<Artifact, StrategyError> {
    let mut a = artifact.clone();
    retheta(&mut a.sets.ambient, "ambient", epsilon)?;
    retheta(&mut a.sets.solar, "solar", epsilon)?;
    if let Some(cs) = a.sets.solar_clear_sky.as_mut() {
        retheta(&mut cs.set, "solar (clear-sky units)", epsilon)?;
    }
    if let Some(r) = a.sets.solar_regimes.as_mut() {
        for g in r.regimes.iter_mut() {
            if let Some(cs) = g.set.as_mut() {
                retheta(&mut cs.set, "solar regime (clear-sky units)", epsilon)?;
            }
        }
    }
    Ok(a)
}

/// The named strategies. `wide` is the daily-calibration artifact.
pub fn strategies(
    names: &[String],
    artifact: &Arc<Artifact>,
    wide: Option<&Arc<Artifact>>,
) -> Result<Vec<Strategy>, StrategyError> {
    let mut out = Vec::with_capacity(names.len());
    for name in names {
        let mk = |kind: Kind, artifact: &Arc<Artifact>| Strategy {
            name: name.clone(),
            kind,
            artifact: artifact.clone(),
            switches: Vec::new(),
        };
        let id = StrategyId::parse(name).ok_or_else(|| StrategyError::Unknown(name.clone()))?;
        let wide_artifact = || wide.ok_or(StrategyError::NoWideArtifact);
        let s = match id {
            StrategyId::Pb => mk(Kind::PerfectForecast, artifact),
            StrategyId::Rbc => mk(
                Kind::RuleBased {
                    heating_w: RBC_HEATING_W,
                    delta_k: RBC_DELTA_K,
                },
                artifact,
            ),
            StrategyId::Cempc => mk(Kind::Mpc(Mode::Cempc), artifact),
            StrategyId::Rmpc { omega } => mk(
                Kind::Mpc(Mode::Rmpc {
                    omega: f64::from(omega),
                }),
                artifact,
            ),
            StrategyId::Loop { margin_ck } => mk(
                Kind::Loop {
                    margin_k: margin_ck.map(|c| f64::from(c) / 100.0),
                    settings: None,
                },
                artifact,
            ),
            StrategyId::PbSub => mk(
                Kind::PerfectSub {
                    decision_s: PB_SUB_DECISION_S,
                },
                artifact,
            ),
            StrategyId::CempcSub => mk(
                Kind::CertaintySub {
                    decision_s: CEMPC_SUB_DECISION_S,
                },
                artifact,
            ),
            StrategyId::Ddrmpc { family, point } => {
                let kind = Kind::Mpc(family.mode());
                match point {
                    FrontierPoint::Fitted => mk(kind, artifact),
                    FrontierPoint::Wide => mk(kind, wide_artifact()?),
                    FrontierPoint::Epsilon(eps) => mk(kind, &Arc::new(with_epsilon(artifact, eps)?)),
                }
            }
            StrategyId::Supervised { plan, margin_ck } => {
                let alone = strategies(&[plan.alone().to_string()], artifact, wide)?.remove(0);
                let (mode, decision_s) = match alone.kind {
                    Kind::Mpc(mode) => (mode, HOUR_S as f64),
                    Kind::CertaintySub { decision_s } => (Mode::Cempc, decision_s),
                    _ => unreachable!("a supervisor plan is an MPC"),
                };
                Strategy {
                    kind: Kind::Supervised {
                        mode,
                        decision_s,
                        margin_k: margin_ck.map_or(SUP_MARGIN_K, |c| f64::from(c) / 100.0),
                        settings: None,
                    },
                    ..mk(Kind::PerfectForecast, &alone.artifact)
                }
            }
        };
        out.push(s);
    }
    Ok(out)
}

/// Run `strategy` over every hour of `weather`; `done` counts finished hours.
///
/// Hourly strategies decide at the start of each hour and hold the heating
/// for its sub-steps; `LOOP` decides at every sub-step, `PB_sub` at every
/// `decision_s`. Every sub-step's air is checked against the floor in force
/// at its end (degree-minutes); the hour's end is the checked hour of the
/// paper's metrics.
pub fn run_strategy(
    strategy: &Strategy,
    plant: &Plant,
    weather: &EvalWeather,
    options: ControllerOptions,
    done: &AtomicUsize,
) -> Result<Trajectory, StrategyError> {
    let mut run = run::Run::new(strategy, plant, weather, options)?;
    for i in 0..weather.len() {
        run.hour(i)?;
        done.fetch_add(1, Ordering::Relaxed);
    }
    Ok(run.finish())
}

/// The supervised loop's margin for the coming decision step [K]
/// (ARCHITECTURE §8.5): its base margin plus the plan's
/// [`risk_margin_k`](ddrmpc_online::setpoint::risk_margin_k), the deployed
/// controller's `air_margin_k`.
pub fn supervised_margin_k(base_k: f64, out: &ddrmpc_online::step::StepOutput) -> f64 {
    base_k + ddrmpc_online::setpoint::risk_margin_k(out, ddrmpc_online::setpoint::RISK_GAIN)
}

/// Run all strategies on up to `threads` worker threads; results in input order.
pub fn run_all(
    strategies: &[Strategy],
    plant: &Plant,
    weather: &EvalWeather,
    options: ControllerOptions,
    threads: usize,
    done: &AtomicUsize,
    mut on_tick: impl FnMut(),
) -> Result<Vec<Trajectory>, StrategyError> {
    // Longest first (PB_sub and the SVC modes, then RMPC, then the rest), so that no worker
    // is left alone with a long strategy at the end; results stay in input order.
    let cost = |s: &Strategy| match s.kind {
        Kind::Mpc(Mode::Ddrmpc) | Kind::PerfectSub { .. } | Kind::CertaintySub { .. } => 0,
        Kind::Mpc(Mode::DdrmpcLead | Mode::DdrmpcLeadCs | Mode::DdrmpcRegime) => 1,
        Kind::Mpc(Mode::Rmpc { .. }) => 2,
        _ => 3,
    };
    let mut order: Vec<usize> = (0..strategies.len()).collect();
    order.sort_by_key(|&j| cost(&strategies[j]));
    let next = AtomicUsize::new(0);
    let workers = threads.clamp(1, strategies.len().max(1));
    let mut results: Vec<Option<Result<Trajectory, StrategyError>>> = (0..strategies.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut mine = Vec::new();
                    while let Some(&j) = order.get(next.fetch_add(1, Ordering::Relaxed)) {
                        mine.push((j, run_strategy(&strategies[j], plant, weather, options, done)));
                    }
                    mine
                })
            })
            .collect();
        while !handles.iter().all(|h| h.is_finished()) {
            on_tick();
            std::thread::sleep(std::time::Duration::from_millis(200));
        }
        for h in handles {
            match h.join() {
                Ok(mine) => {
                    for (j, r) in mine {
                        results[j] = Some(r);
                    }
                }
                Err(panic) => std::panic::resume_unwind(panic),
            }
        }
    });
    results
        .into_iter()
        .map(|r| r.expect("every strategy index was taken by a worker"))
        .collect()
}

mod run;

#[cfg(test)]
mod tests;

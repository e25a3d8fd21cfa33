//! One strategy's closed loop over the season ([`super::run_strategy`]):
//! the controller, the climate computer and the state estimator it needs,
//! each hour's decision, the plant's sub-steps and what the hour records.

use std::sync::Arc;
use std::time::Instant;

use ddrmpc_online::artifact::{Artifact, ValidArtifact};
use ddrmpc_online::encoding::validate;
use ddrmpc_online::estimator::StateEstimator;
use ddrmpc_online::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use ddrmpc_online::step::{Controller, ControllerOptions, Mode, StepError, StepInput};
use ddrmpc_online::time::HOUR_S;

use super::super::climate_computer::{ClimateComputer, LoopSettings, Supervision};
use super::super::data::EvalWeather;
use super::super::inside_hour::{climate_computer, supervision, SubPlan};
use super::super::metrics::VIOLATION_TOL_K;
use super::super::plant::Plant;
use super::{
    initial_state, step_floor_c, substep_artifact, supervised_margin_k, Kind, Strategy, StrategyError, Trajectory,
};

/// Per hour: what the plant did over its sub-steps.
#[derive(Debug, Clone, Copy, Default)]
struct HourTally {
    delivered_j: f64,
    vented_j: f64,
    degree_min: f64,
    min_margin_k: f64,
}

/// A strategy running against the plant.
pub(super) struct Run<'a> {
    strategy: &'a Strategy,
    plant: &'a Plant,
    weather: &'a EvalWeather,
    options: ControllerOptions,
    /// The controller's artifact at a decision step inside the hour.
    sub_artifact: Option<Artifact>,
    /// … validated, as every artifact a controller is built from.
    sub_valid: Option<ValidArtifact>,
    controller: Option<Controller>,
    climate: Option<ClimateComputer>,
    /// What the supervisor gave the loop at its last decision.
    plan: Option<Supervision>,
    estimator: StateEstimator,
    estimator_artifact: Arc<Artifact>,
    next_switch: usize,
    traj: Trajectory,
    x: Vec<f64>,
    xc: Vec<f64>,
    floors: Vec<f64>,
    scratch: Vec<f64>,
    sub_plan: SubPlan,
}

impl<'a> Run<'a> {
    pub(super) fn new(
        strategy: &'a Strategy,
        plant: &'a Plant,
        weather: &'a EvalWeather,
        options: ControllerOptions,
    ) -> Result<Run<'a>, StrategyError> {
        let artifact = &*strategy.artifact;
        let sub_err = |why: String| StrategyError::Substep {
            name: strategy.name.clone(),
            why,
        };
        let sub_artifact = match &strategy.kind {
            Kind::PerfectSub { decision_s } | Kind::CertaintySub { decision_s } => {
                Some(substep_artifact(artifact, plant, *decision_s).map_err(sub_err)?)
            }
            Kind::Supervised { decision_s, .. } if *decision_s < HOUR_S as f64 => {
                Some(substep_artifact(artifact, plant, *decision_s).map_err(sub_err)?)
            }
            _ => None,
        };
        let sub_valid = sub_artifact
            .clone()
            .map(validate)
            .transpose()
            .map_err(|e| sub_err(e.to_string()))?;
        let loop_settings = |margin_k: Option<f64>, settings: &Option<LoopSettings>| {
            let settings = settings.ok_or_else(|| StrategyError::LoopUntuned(strategy.name.clone()))?;
            let settings = LoopSettings {
                margin_k: margin_k.unwrap_or(settings.margin_k),
                ..settings
            };
            climate_computer(settings, artifact, plant).map_err(sub_err)
        };
        let climate = match &strategy.kind {
            Kind::Loop { settings, .. } => Some(loop_settings(None, settings)?),
            Kind::Supervised { settings, margin_k, .. } => Some(loop_settings(Some(*margin_k), settings)?),
            _ => None,
        };
        let n = weather.len();
        let h = weather.horizon;
        let sub_plan = SubPlan::new(sub_artifact.as_ref(), plant.substep_s());
        let mut run = Run {
            strategy,
            plant,
            weather,
            options,
            sub_artifact,
            sub_valid,
            controller: None,
            climate,
            plan: None,
            estimator: StateEstimator::new(artifact),
            estimator_artifact: strategy.artifact.clone(),
            next_switch: 0,
            traj: Trajectory {
                name: strategy.name.clone(),
                heating_w: Vec::with_capacity(n),
                air_c: Vec::with_capacity(n),
                degree_min_below: Vec::with_capacity(n),
                min_margin_k: Vec::with_capacity(n),
                vented_j: Vec::with_capacity(n),
                status: Vec::with_capacity(n),
                step_ms: Vec::with_capacity(n),
                final_state_c: Vec::new(),
            },
            x: initial_state(plant, artifact.site.ground_c, weather.ambient_c.first().copied()),
            xc: vec![0.0; plant.map.n_controller()],
            floors: vec![0.0; h],
            scratch: Vec::new(),
            sub_plan,
        };
        run.controller = run.build(artifact)?;
        run.check_horizon()?;
        Ok(run)
    }

    /// The controller of the strategy's kind on `artifact` (none for RBC and LOOP).
    fn build(&self, artifact: &Artifact) -> Result<Option<Controller>, StrategyError> {
        let options = self.options;
        let artifact = &validate(artifact.clone()).map_err(|e| StrategyError::Controller {
            name: self.strategy.name.clone(),
            source: e.into(),
        })?;
        match &self.strategy.kind {
            Kind::PerfectForecast => Some(Controller::new(artifact, Mode::Cempc, options)),
            Kind::PerfectSub { .. } | Kind::CertaintySub { .. } => self
                .sub_valid
                .as_ref()
                .map(|a| Controller::new(a, Mode::Cempc, options)),
            Kind::Mpc(mode) => Some(Controller::new(artifact, *mode, options)),
            // The supervisor's margin reads the plan's worst case (ARCHITECTURE §8.5).
            Kind::Supervised { mode, .. } => Some(Controller::new(
                self.sub_valid.as_ref().unwrap_or(artifact),
                *mode,
                ControllerOptions {
                    worst_case_report: true,
                    ..options
                },
            )),
            Kind::RuleBased { .. } | Kind::Loop { .. } => None,
        }
        .transpose()
        .map_err(|source| StrategyError::Controller {
            name: self.strategy.name.clone(),
            source,
        })
    }

    /// An hourly controller must plan over the weather's horizon.
    fn check_horizon(&self) -> Result<(), StrategyError> {
        let h = self.weather.horizon;
        match (&self.controller, self.sub_artifact.is_some()) {
            (Some(c), false) if c.horizon() != h => Err(StrategyError::Controller {
                name: self.strategy.name.clone(),
                source: StepError::InputLength {
                    field: "forecast horizon",
                    got: h,
                    expected: c.horizon(),
                },
            }),
            _ => Ok(()),
        }
    }

    /// The model the supervisor's plan is made with.
    fn plan_model(&self) -> &DiscreteModel {
        self.sub_artifact
            .as_ref()
            .map_or(&self.strategy.artifact.model, |a| &a.model)
    }

    /// Nightly retraining: from hour `t` on, the last artifact whose switch has come.
    fn switch(&mut self, t: i64) -> Result<(), StrategyError> {
        let mut switched = None;
        while let Some((from, a)) = self.strategy.switches.get(self.next_switch) {
            if *from > t {
                break;
            }
            switched = Some(a.clone());
            self.next_switch += 1;
        }
        if let Some(a) = switched {
            self.controller = self.build(&a)?;
            self.estimator = StateEstimator::new(&a);
            self.estimator_artifact = a;
        }
        Ok(())
    }

    /// Hour `i`: the decision, the plant's sub-steps, what the hour records.
    pub(super) fn hour(&mut self, i: usize) -> Result<(), StrategyError> {
        let t = self.weather.hours_utc[i];
        self.switch(t)?;
        let prior_c = if self.plant.observe_air_only {
            let e = self.estimator.estimate(t, self.x[AIR]);
            self.xc.copy_from_slice(&e.state_c);
            Some(e.prior_c)
        } else {
            self.plant.controller_state(&self.x, &mut self.xc);
            None
        };
        let start = Instant::now();
        let (hour_heating_w, mut status) = self.decide_hour(i, t);
        if !matches!(
            self.strategy.kind,
            Kind::PerfectSub { .. } | Kind::CertaintySub { .. } | Kind::Loop { .. }
        ) {
            self.traj.step_ms.push(start.elapsed().as_secs_f64() * 1e3);
        }
        let tally = self.substeps(i, t, hour_heating_w, &mut status);
        let heating_w = tally.delivered_j / HOUR_S as f64;
        if let Some(prior_c) = &prior_c {
            self.record_estimate(i, t, prior_c, heating_w);
        }
        let traj = &mut self.traj;
        traj.heating_w.push(heating_w);
        traj.air_c.push(self.x[AIR]);
        traj.degree_min_below.push(tally.degree_min);
        traj.min_margin_k.push(tally.min_margin_k);
        traj.vented_j.push(tally.vented_j);
        traj.status.push(status);
        Ok(())
    }

    /// The decision at the start of hour `i` (RBC, the hourly MPCs, a
    /// supervisor deciding hourly); strategies deciding inside the hour return 0.
    fn decide_hour(&mut self, i: usize, t: i64) -> (f64, &'static str) {
        let schedule = &self.strategy.artifact.schedule;
        let weather = self.weather;
        // A supervisor plans for the floor at every minute of each hour (the
        // higher floor where an hour ends on a change, as PB_sub's steps):
        // the loop it feeds holds the floor all the time.
        let supervised = matches!(self.strategy.kind, Kind::Supervised { .. });
        for (k, f) in self.floors.iter_mut().enumerate() {
            let end = t + (k as i64 + 1) * HOUR_S;
            *f = if supervised {
                step_floor_c(schedule, end)
            } else {
                schedule.floor_c(end)
            };
        }
        let leads = weather.lead_range(i);
        match (&self.strategy.kind, self.controller.as_mut()) {
            (Kind::RuleBased { heating_w, delta_k }, _) => {
                let on = self.xc[AIR] <= schedule.floor_c(t) + delta_k;
                (if on { *heating_w } else { 0.0 }, "rule")
            }
            (Kind::Loop { .. }, _) => (0.0, "loop"),
            (Kind::PerfectSub { .. } | Kind::CertaintySub { .. }, _) => (0.0, "optimal"),
            (Kind::Supervised { decision_s, .. }, _) if *decision_s < HOUR_S as f64 => (0.0, "optimal"),
            (kind, Some(c)) => {
                let (amb, sol) = if matches!(kind, Kind::PerfectForecast) {
                    (&weather.true_ambient_c[leads.clone()], &weather.true_solar_w_m2[leads])
                } else {
                    (
                        &weather.forecast_ambient_c[leads.clone()],
                        &weather.forecast_solar_w_m2[leads],
                    )
                };
                let out = c.step(&StepInput {
                    time_utc: t,
                    x0_c: &self.xc,
                    forecast_ambient_c: amb,
                    forecast_solar_w_m2: sol,
                    floors_c: &self.floors,
                });
                if let (Kind::Supervised { margin_k, .. }, Some(cc)) = (kind, self.climate.as_mut()) {
                    cc.set_margin_k(supervised_margin_k(*margin_k, &out));
                    self.plan = Some(supervision(
                        self.plan_model(),
                        (&self.xc, out.heating_w),
                        (weather, i, self.strategy.artifact.site.ground_c),
                        (self.plant, &self.x),
                        (t, t + HOUR_S),
                    ));
                }
                (out.heating_w, out.status.as_str())
            }
            (_, None) => unreachable!("every MPC strategy has a controller"),
        }
    }

    /// The hour's sub-steps: each one's heating, the plant's step, the
    /// floor checked at its end.
    fn substeps(&mut self, i: usize, t: i64, hour_heating_w: f64, status: &mut &'static str) -> HourTally {
        let mut tally = HourTally {
            min_margin_k: f64::INFINITY,
            ..HourTally::default()
        };
        let schedule = &self.strategy.artifact.schedule;
        let weather = self.weather;
        let sub_s = self.plant.substep_s();
        let substeps = self.plant.substeps_per_hour;
        let loop_started = Instant::now();
        for k in 0..substeps {
            let tau = t + (k as f64 * sub_s).round() as i64;
            let heating_w = self.substep_heating(i, k, tau, hour_heating_w, status);
            let s = self.plant.substep(
                &mut self.x,
                &mut self.scratch,
                heating_w,
                weather.ghi_w_m2[i],
                weather.ambient_c[i],
                weather.cloud_okta[i],
            );
            tally.delivered_j += s.delivered_w * sub_s;
            tally.vented_j += s.vented_j;
            let end = t + ((k + 1) as f64 * sub_s).round() as i64;
            let margin = self.x[AIR] - schedule.floor_c(end);
            tally.min_margin_k = tally.min_margin_k.min(margin);
            if -margin > VIOLATION_TOL_K {
                tally.degree_min -= margin * sub_s / 60.0;
            }
        }
        if matches!(self.strategy.kind, Kind::Loop { .. }) {
            self.traj
                .step_ms
                .push(loop_started.elapsed().as_secs_f64() * 1e3 / substeps as f64);
        }
        tally
    }

    /// The heating over sub-step `k` (from `tau`) of hour `i`.
    fn substep_heating(&mut self, i: usize, k: usize, tau: i64, hour_heating_w: f64, status: &mut &'static str) -> f64 {
        let weather = self.weather;
        let sub_s = self.plant.substep_s();
        let water = self.plant.water_limit.map(|w| self.x[w.node]);
        match (&self.strategy.kind, self.climate.as_mut(), self.controller.as_mut()) {
            (Kind::Loop { .. }, Some(cc), _) => cc.control(tau, sub_s, self.x[AIR], water, weather.ambient_c[i]),
            (Kind::Supervised { decision_s, .. }, Some(_), Some(_)) => {
                let decision_s = *decision_s;
                if decision_s < HOUR_S as f64 && self.sub_plan.decides_at(k) {
                    let u = self.sub_decision(i, k, tau, true, status);
                    let end = tau + decision_s.round() as i64;
                    self.plan = Some(supervision(
                        self.plan_model(),
                        (&self.xc, u),
                        (weather, i, self.strategy.artifact.site.ground_c),
                        (self.plant, &self.x),
                        (tau, end),
                    ));
                }
                let cc = self.climate.as_mut().expect("a supervised strategy has its loop");
                cc.control_supervised(
                    tau,
                    sub_s,
                    (self.x[AIR], water, weather.ambient_c[i]),
                    self.plan.as_ref(),
                )
            }
            (Kind::PerfectSub { .. } | Kind::CertaintySub { .. }, _, Some(_)) => {
                let forecast = matches!(self.strategy.kind, Kind::CertaintySub { .. });
                self.sub_decision(i, k, tau, forecast, status)
            }
            _ => hour_heating_w,
        }
    }

    /// Sub-step `k` of hour `i` in a plan inside the hour ([`SubPlan::decide`],
    /// the forecast or, without `forecast`, the observed weather); a status
    /// other than `optimal` becomes the hour's.
    fn sub_decision(&mut self, i: usize, k: usize, tau: i64, forecast: bool, status: &mut &'static str) -> f64 {
        let c = self
            .controller
            .as_mut()
            .expect("a plan inside the hour has its controller");
        let (u, st) = self.sub_plan.decide(
            c,
            k,
            tau,
            (self.plant, &self.x, &mut self.xc),
            (self.weather, i, forecast),
            &self.strategy.artifact.schedule,
            &mut self.traj.step_ms,
        );
        if st != "optimal" {
            *status = st;
        }
        u
    }

    /// What the deployed controller records: the lead-0 weather it planned with.
    fn record_estimate(&mut self, i: usize, t: i64, prior_c: &[f64], heating_w: f64) {
        let weather = self.weather;
        let lead0 = weather.lead_range(i).start;
        let (amb, sol) = if matches!(self.strategy.kind, Kind::PerfectForecast) {
            (weather.true_ambient_c[lead0], weather.true_solar_w_m2[lead0])
        } else {
            (weather.forecast_ambient_c[lead0], weather.forecast_solar_w_m2[lead0])
        };
        let mut v = [0.0; 3];
        v[V_SOLAR] = sol;
        v[V_AMBIENT] = amb;
        v[V_GROUND] = self.estimator_artifact.site.ground_c;
        self.estimator.record(t, prior_c, self.xc[AIR], heating_w, v);
    }

    pub(super) fn finish(mut self) -> Trajectory {
        self.traj.final_state_c = self.x;
        self.traj
    }
}

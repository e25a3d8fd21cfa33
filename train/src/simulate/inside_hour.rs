//! Decisions inside the hour (ARCHITECTURE §8.1, §8.4): the artifact of a
//! controller that decides every few minutes, the plan loop of PB_sub and
//! CEMPC_15m, the climate computer built for a plant, and the state a
//! season starts from.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::model::DiscreteModel;
use ddrmpc_online::schedule::Schedule;
use ddrmpc_online::setpoint::planned_node_c;
use ddrmpc_online::step::{Controller, StepInput};
use ddrmpc_online::time::HOUR_S;
use std::time::Instant;

use super::climate_computer::{ClimateComputer, HeatingCurve, LoopSettings, PipeLoop, PlanSetpoint, Supervision};
use super::data::EvalWeather;
use super::plant::Plant;
use crate::discretize::discretize;

/// Initial temperature of every node on Jan 1 00:00 local [°C] (ARCHITECTURE §8).
pub const INITIAL_TEMP_C: f64 = 20.0;

/// The artifact of a controller deciding every `decision_s` inside the hour (a
/// CEMPC one: [`Artifact::nominal`]):
/// the controllers' continuous model discretized at that step, the horizon
/// the same length of time (H hours).
pub fn substep_artifact(artifact: &Artifact, plant: &Plant, decision_s: f64) -> Result<Artifact, String> {
    let continuous = plant.controller_continuous.as_ref().ok_or(
        "the plant carries no continuous model of the controllers (a custom plant runs hourly strategies only)",
    )?;
    let per_hour = artifact.model.dt_s / decision_s;
    let sub = plant.substep_s();
    let ratio = decision_s / sub;
    if per_hour < 1.0 || (per_hour - per_hour.round()).abs() > 1e-9 || (ratio - ratio.round()).abs() > 1e-9 {
        return Err(format!(
            "a decision step of {decision_s} s must divide the hour and be a whole number of plant sub-steps ({sub} s)"
        ));
    }
    let mut a = artifact.nominal(artifact.horizon * per_hour.round() as usize);
    a.model = discretize(continuous, decision_s);
    a.model.states.clone_from(&artifact.model.states);
    Ok(a)
}

/// The state at the start of the season: every node at [`INITIAL_TEMP_C`];
/// a pipe rail's water at the heating curve's temperature for that air at
/// the first hour's outside temperature (a boiler that has been running,
/// not a cold rail), within [`INITIAL_TEMP_C`, its limit].
pub fn initial_state(plant: &Plant, ground_c: f64, first_ambient_c: Option<f64>) -> Vec<f64> {
    let mut x = vec![INITIAL_TEMP_C; plant.n_states()];
    if let (Some(lim), Some(cont), Some(out)) = (plant.water_limit, &plant.controller_continuous, first_ambient_c) {
        if let Some(pipe) = cont.states.iter().position(|s| s == crate::rc::PIPE_NODE) {
            let curve = HeatingCurve::from_model(cont, pipe, ground_c);
            x[lim.node] = curve.water_c(INITIAL_TEMP_C, out).clamp(INITIAL_TEMP_C, lim.max_c);
        }
    }
    x
}

/// The floor a decision step ending at `end_utc` must hold: the higher of
/// the floor in force just before its end and the one from its end on, so
/// that every sub-step inside it is covered (the floors change on the hour).
pub fn step_floor_c(schedule: &Schedule, end_utc: i64) -> f64 {
    schedule.floor_over_step_c(end_utc)
}

/// The climate computer for `plant` with the artifact's schedule and heater.
pub(super) fn climate_computer(
    settings: LoopSettings,
    artifact: &Artifact,
    plant: &Plant,
) -> Result<ClimateComputer, String> {
    let pipe = match (plant.water_limit, settings.water) {
        (None, None) => None,
        (Some(lim), Some(_)) => {
            let continuous = plant
                .controller_continuous
                .as_ref()
                .ok_or("a pipe plant needs the controllers' continuous model for the heating curve")?;
            Some(PipeLoop {
                node: lim.node,
                max_water_c: lim.max_c,
                curve: HeatingCurve::from_model(continuous, lim.node, artifact.site.ground_c),
            })
        }
        (Some(_), None) => return Err("the loop has no water loop but the plant is pipe-heated".into()),
        (None, Some(_)) => return Err("the loop has a water loop but the plant has no pipe".into()),
    };
    Ok(ClimateComputer::new(
        settings,
        artifact.schedule.clone(),
        artifact.u_max_w,
        pipe,
    ))
}

/// What the supervisor gives the loop for the decision step from
/// `start_utc` to `end_utc` (ARCHITECTURE §8.5): on a pipe plant the plan's
/// nominal water at its end ([`planned_node_c`], the deployed controller's
/// `pipe_setpoint_c`) ramped from the water now; with an air heater the
/// plan's power.
pub(super) fn supervision(
    model: &DiscreteModel,
    (xc, heating_w): (&[f64], f64),
    (weather, i, ground_c): (&EvalWeather, usize, f64),
    (plant, x): (&Plant, &[f64]),
    (start_utc, end_utc): (i64, i64),
) -> Supervision {
    let Some(w) = plant.water_limit else {
        return Supervision::Power(heating_w);
    };
    let pipe = model
        .states
        .iter()
        .position(|s| s == crate::rc::PIPE_NODE)
        .expect("a pipe plant's controllers model the pipe");
    let lead0 = weather.lead_range(i).start;
    let v = (
        weather.forecast_ambient_c[lead0],
        weather.forecast_solar_w_m2[lead0],
        ground_c,
    );
    Supervision::Water(PlanSetpoint {
        start_utc,
        end_utc,
        from_c: x[w.node],
        to_c: planned_node_c(model, xc, heating_w, v, pipe),
    })
}

/// PB_sub's plan inside the hour: a decision every `every` sub-steps.
pub(super) struct SubPlan {
    every: usize,
    h: usize,
    per_hour: usize,
    heating_w: f64,
    ambient: Vec<f64>,
    solar: Vec<f64>,
    floors: Vec<f64>,
    decision_s: f64,
}

impl SubPlan {
    pub(super) fn new(artifact: Option<&Artifact>, sub_s: f64) -> SubPlan {
        let (h, decision_s) = artifact.map_or((0, sub_s), |a| (a.horizon, a.model.dt_s));
        SubPlan {
            every: ((decision_s / sub_s).round() as usize).max(1),
            h,
            per_hour: (HOUR_S as f64 / decision_s).round() as usize,
            heating_w: 0.0,
            ambient: vec![0.0; h],
            solar: vec![0.0; h],
            floors: vec![0.0; h],
            decision_s,
        }
    }

    /// Whether sub-step `k` of the hour makes a new decision.
    pub(super) fn decides_at(&self, k: usize) -> bool {
        k % self.every == 0
    }

    /// At sub-step `k` of hour `i`: a new decision every `every` sub-steps on
    /// the observed weather held per hour (`forecast`: the forecast issued
    /// at the hour, held per hour, its last lead past the horizon), the
    /// floors at every decision step.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn decide(
        &mut self,
        c: &mut Controller,
        k: usize,
        tau: i64,
        (plant, x, xc): (&Plant, &[f64], &mut [f64]),
        (weather, i, forecast): (&EvalWeather, usize, bool),
        schedule: &Schedule,
        step_ms: &mut Vec<f64>,
    ) -> (f64, &'static str) {
        if k % self.every != 0 {
            return (self.heating_w, "optimal");
        }
        let j0 = k / self.every;
        let last = weather.len() - 1;
        let leads = weather.lead_range(i);
        for m in 0..self.h {
            let ahead = (j0 + m) / self.per_hour;
            if forecast {
                let lead = leads.start + ahead.min(weather.horizon - 1);
                self.ambient[m] = weather.forecast_ambient_c[lead];
                self.solar[m] = weather.forecast_solar_w_m2[lead];
            } else {
                let hour = (i + ahead).min(last);
                self.ambient[m] = weather.ambient_c[hour];
                self.solar[m] = weather.ghi_w_m2[hour];
            }
            self.floors[m] = step_floor_c(schedule, tau + ((m + 1) as f64 * self.decision_s).round() as i64);
        }
        plant.controller_state(x, xc);
        let start = Instant::now();
        let out = c.step(&StepInput {
            time_utc: tau,
            x0_c: xc,
            forecast_ambient_c: &self.ambient,
            forecast_solar_w_m2: &self.solar,
            floors_c: &self.floors,
        });
        step_ms.push(start.elapsed().as_secs_f64() * 1e3);
        self.heating_w = out.heating_w;
        (out.heating_w, out.status.as_str())
    }
}

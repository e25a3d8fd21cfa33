//! The simulated greenhouse (ARCHITECTURE §8): x_{t+1} = A x_t + B_u u_t + B_v v_t
//! driven by the observed weather, then ventilation.
//!
//! Ventilation. After each hour's linear update the vents remove heat from
//! the air node so that it ends at most at `max_air_c` (35 °C), limited by a
//! capacity of `air_changes_per_h` (30) air changes per hour at the current
//! inside–outside difference. The exchange conductance is
//! G_v = ρ c V · ACH / 3600 [W/K] (it moves air, not the internal mass lumped
//! with it, exactly like infiltration in the RC builder), acting on the air
//! node's capacity C_air = m · ρ c V (m the internal-mass multiplier, the RC
//! builder's continuous C of the air node).
//!
//! How far can that capacity cool the air in one step of Δt? Holding the
//! exchange at the post-update difference for the whole hour would remove
//! G_v Δt (T − T_out) = (ACH / m) · C_air (T − T_out): with ACH = 30 and m = 3
//! that is ten times the difference, i.e. it would cool the air far below
//! the outside air, which no vent can do. The difference shrinks as the air
//! cools: C_air dT/ds = −G_v (T − T_out) over s ∈ [0, Δt] (the removal is
//! fast next to the other nodes, which are held, and ambient is the hour's
//! observed value) gives T(Δt) = T_out + (T − T_out) e^{−G_v Δt / C_air}, so
//! the capacity is the drop
//!
//!   ΔT_cap = (T − T_out) · (1 − e^{−G_v Δt / C_air})   (0 when T ≤ T_out),
//!
//! and the vents remove min(T − max_air_c, ΔT_cap) kelvin, i.e. C_air times
//! that in joules (the vented energy). With the default spec the factor is
//! 1 − e^{−10} ≈ 0.99995: the vents hold 35 °C whenever the outside is
//! cooler; heat they cannot remove (outside near or above 35 °C) stays.
//!
//! Finer plant. With n nodes per layer the plant has more states than the
//! controller's 4-node model. The controller is given, for each element, the
//! capacity-weighted mean of that element's nodes (the temperature that
//! holds the same heat; for the single-layer elements of the default spec,
//! whose slices have equal capacity, this is the plain average). The air
//! node is the same node in both.

use ddrmpc_online::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR};

use crate::discretize::{discretize, GreenhouseModel};
use crate::rc::ContinuousModel;

const KELVIN: f64 = 273.15;

/// Air temperature the vents hold [°C] (ARCHITECTURE §8).
pub const DEFAULT_MAX_AIR_C: f64 = 35.0;
/// Ventilation capacity [air changes per hour] (ARCHITECTURE §8).
pub const DEFAULT_VENT_AIR_CHANGES_PER_H: f64 = 30.0;

/// The vents: how hot the air may get and how much heat they can carry out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ventilation {
    /// Air temperature the vents hold [°C].
    pub max_air_c: f64,
    /// G_v = ρ c V · ACH / 3600 [W/K].
    pub exchange_w_per_k: f64,
    /// C_air, the air node's capacity including the internal mass [J/K].
    pub air_capacity_j_per_k: f64,
}

/// What the vents did in one step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vented {
    /// Air temperature after venting [°C].
    pub air_c: f64,
    /// Heat removed [J].
    pub removed_j: f64,
}

impl Ventilation {
    /// The ARCHITECTURE §8 vents (35 °C, 30 air changes per hour) for a model built
    /// from a spec: ρ c V from the spec, C_air from the continuous model.
    pub fn for_model(model: &GreenhouseModel) -> Ventilation {
        let air = &model.spec.air;
        let rho_c_v = air.density_kg_per_m3 * air.specific_heat_j_per_kgk * model.spec.geometry.volume_m3();
        Ventilation {
            max_air_c: DEFAULT_MAX_AIR_C,
            exchange_w_per_k: rho_c_v * DEFAULT_VENT_AIR_CHANGES_PER_H / 3600.0,
            air_capacity_j_per_k: model.continuous.capacities_j_per_k[AIR],
        }
    }

    /// ΔT_cap [K]: the largest drop of the air node the vents can make in
    /// `dt_s` at the difference `air_c − ambient_c` (module docs).
    pub fn capacity_drop_k(&self, air_c: f64, ambient_c: f64, dt_s: f64) -> f64 {
        let diff_k = air_c - ambient_c;
        if diff_k <= 0.0 {
            return 0.0;
        }
        diff_k * -(-self.exchange_w_per_k * dt_s / self.air_capacity_j_per_k).exp_m1()
    }

    /// Vent the air node after an update to `air_c`.
    pub fn apply(&self, air_c: f64, ambient_c: f64, dt_s: f64) -> Vented {
        let excess_k = air_c - self.max_air_c;
        if excess_k <= 0.0 {
            return Vented { air_c, removed_j: 0.0 };
        }
        let cap_k = self.capacity_drop_k(air_c, ambient_c, dt_s);
        if cap_k >= excess_k {
            Vented {
                air_c: self.max_air_c,
                removed_j: excess_k * self.air_capacity_j_per_k,
            }
        } else {
            Vented {
                air_c: air_c - cap_k,
                removed_j: cap_k * self.air_capacity_j_per_k,
            }
        }
    }
}

/// Sky temperature [°C] for air `ambient_c` and cloud cover `cloud_okta`.
pub fn sky_temp_c(ambient_c: f64, cloud_okta: f64) -> f64 {
    let ta = ambient_c + KELVIN;
    let clear = 0.0552 * ta.powf(1.5);
    let c = (cloud_okta / 8.0).clamp(0.0, 1.0);
    ((1.0 - c) * clear.powi(4) + c * ta.powi(4)).powf(0.25) - KELVIN
}

/// Averages plant nodes into the controller's states.
#[derive(Debug, Clone, PartialEq)]
pub struct StateMap {
    /// For each controller state, (plant node, weight) with weights summing to 1.
    groups: Vec<Vec<(usize, f64)>>,
    n_plant: usize,
}

/// Why a plant could not be put together with the controllers' model.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    #[error("controller state `{0}` has no node in the plant model (plant states: {1})")]
    NoNodes(String, String),
    #[error("plant node `{0}` belongs to no controller state")]
    Orphan(String),
    #[error("plant state vector has {got} entries, expected {expected}")]
    Length { got: usize, expected: usize },
    #[error("plant and controller sample times differ: {plant_s} s vs {controller_s} s")]
    SampleTime { plant_s: f64, controller_s: f64 },
    #[error("the plant model is invalid: {0}")]
    Invalid(String),
    #[error("--substep-s {substep_s}: the sub-step must divide the hour ({hour_s} s) into whole steps")]
    Substep { substep_s: f64, hour_s: f64 },
}

impl StateMap {
    /// Node `name` or `name_<i>` of the plant belongs to controller state `name`.
    pub fn new(
        plant_states: &[String],
        capacities_j_per_k: &[f64],
        controller_states: &[String],
    ) -> Result<Self, PlantError> {
        let element_of = |plant: &str| -> Option<usize> {
            controller_states.iter().position(|c| {
                plant == c
                    || plant
                        .strip_prefix(c.as_str())
                        .and_then(|rest| rest.strip_prefix('_'))
                        .is_some_and(|i| !i.is_empty() && i.bytes().all(|b| b.is_ascii_digit()))
            })
        };
        let mut groups: Vec<Vec<(usize, f64)>> = vec![Vec::new(); controller_states.len()];
        for (i, name) in plant_states.iter().enumerate() {
            let c = element_of(name).ok_or_else(|| PlantError::Orphan(name.clone()))?;
            groups[c].push((i, capacities_j_per_k[i]));
        }
        for (c, g) in groups.iter_mut().enumerate() {
            let total: f64 = g.iter().map(|(_, w)| w).sum();
            if g.is_empty() || total.is_nan() || total <= 0.0 {
                return Err(PlantError::NoNodes(
                    controller_states[c].clone(),
                    plant_states.join(", "),
                ));
            }
            for (_, w) in g.iter_mut() {
                *w /= total;
            }
        }
        Ok(StateMap {
            groups,
            n_plant: plant_states.len(),
        })
    }

    /// Like [`StateMap::new`] for a plant with nodes the controller's model
    /// lacks (`ignored`, e.g. a crop node): they belong to no controller state.
    pub fn ignoring(
        plant_states: &[String],
        capacities_j_per_k: &[f64],
        controller_states: &[String],
        ignored: &[&str],
    ) -> Result<Self, PlantError> {
        let kept: Vec<usize> = (0..plant_states.len())
            .filter(|&i| !ignored.contains(&plant_states[i].as_str()))
            .collect();
        let states: Vec<String> = kept.iter().map(|&i| plant_states[i].clone()).collect();
        let caps: Vec<f64> = kept.iter().map(|&i| capacities_j_per_k[i]).collect();
        let mut map = StateMap::new(&states, &caps, controller_states)?;
        for g in map.groups.iter_mut() {
            for (i, _) in g.iter_mut() {
                *i = kept[*i];
            }
        }
        map.n_plant = plant_states.len();
        Ok(map)
    }

    /// The identity map of an n-state model.
    pub fn identity(n: usize) -> StateMap {
        StateMap {
            groups: (0..n).map(|i| vec![(i, 1.0)]).collect(),
            n_plant: n,
        }
    }

    pub fn apply(&self, plant_x_c: &[f64], out_c: &mut [f64]) {
        for (o, g) in out_c.iter_mut().zip(&self.groups) {
            *o = g.iter().map(|&(i, w)| w * plant_x_c[i]).sum();
        }
    }

    pub fn n_controller(&self) -> usize {
        self.groups.len()
    }
}

/// One hour of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantStep {
    /// Heat the vents removed this hour [J].
    pub vented_j: f64,
    /// Air temperature before the last venting [°C].
    pub unvented_air_c: f64,
    /// Heat the heater delivered [J] (less than asked where the boiler's
    /// high limit held the water at its maximum).
    pub delivered_j: f64,
}

/// One sub-step of the plant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubStep {
    /// Heat the vents removed [J].
    pub vented_j: f64,
    /// Air temperature before venting [°C].
    pub unvented_air_c: f64,
    /// Heating power delivered over the sub-step [W].
    pub delivered_w: f64,
}

/// The boiler's high limit: the heated node (the pipe water) never ends a
/// sub-step above `max_c`; the boiler delivers at most what keeps it there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WaterLimit {
    pub node: usize,
    pub max_c: f64,
}

/// The simulated greenhouse.
///
/// Sub-steps (ARCHITECTURE §8.1): the plant advances in `substeps_per_hour`
/// steps of the exact ZOH of its continuous model at Δt / substeps, the
/// hour's observed weather held over the hour, the vents and the boiler's
/// high limit acting at every sub-step. Held inputs make the composition of
/// the sub-steps equal to the hourly ZOH, so a strategy that holds its
/// heating for the hour sees the same linear plant as with one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Plant {
    /// The hourly model (the controllers' sample time).
    pub model: DiscreteModel,
    /// The model of one sub-step (`model` itself with one sub-step per hour).
    pub substep_model: DiscreteModel,
    pub substeps_per_hour: usize,
    pub ventilation: Option<Ventilation>,
    pub ground_c: f64,
    pub map: StateMap,
    /// A plant with a radiative sky term (`plantlog::SkyTerm`): the column
    /// of B for the sky temperature, which follows the observed ambient and
    /// cloud cover (hourly plants only).
    pub sky_b: Option<Vec<f64>>,
    /// The controllers see the air temperature only and estimate the other
    /// nodes with their artifact's Kalman predictor, as the deployed
    /// controller does on `air_c` requests (false: the full state, mapped).
    pub observe_air_only: bool,
    /// A pipe-heated plant's water limit.
    pub water_limit: Option<WaterLimit>,
    /// The controllers' continuous model (decisions inside the hour and the
    /// climate computer's heating curve discretize it at their own step).
    pub controller_continuous: Option<ContinuousModel>,
}

impl Plant {
    pub fn new(
        model: DiscreteModel,
        capacities_j_per_k: &[f64],
        controller_states: &[String],
        controller_dt_s: f64,
        ventilation: Option<Ventilation>,
        ground_c: f64,
    ) -> Result<Plant, PlantError> {
        model.check().map_err(PlantError::Invalid)?;
        if (model.dt_s - controller_dt_s).abs() > 1e-9 * controller_dt_s {
            return Err(PlantError::SampleTime {
                plant_s: model.dt_s,
                controller_s: controller_dt_s,
            });
        }
        let map = if model.states == controller_states {
            StateMap::identity(model.n_states())
        } else {
            StateMap::new(&model.states, capacities_j_per_k, controller_states)?
        };
        Ok(Plant {
            substep_model: model.clone(),
            substeps_per_hour: 1,
            model,
            ventilation,
            ground_c,
            map,
            sky_b: None,
            observe_air_only: false,
            water_limit: None,
            controller_continuous: None,
        })
    }

    /// Advance in sub-steps of `substep_s` (dividing the hour), the exact
    /// ZOH of `continuous`, the plant's own continuous model.
    pub fn with_substep(mut self, continuous: &ContinuousModel, substep_s: f64) -> Result<Plant, PlantError> {
        let per_hour = self.model.dt_s / substep_s;
        if !(substep_s.is_finite() && substep_s > 0.0) || (per_hour - per_hour.round()).abs() > 1e-9 || per_hour < 0.5 {
            return Err(PlantError::Substep {
                substep_s,
                hour_s: self.model.dt_s,
            });
        }
        if self.sky_b.is_some() && per_hour.round() as usize != 1 {
            return Err(PlantError::Invalid(
                "a plant with a sky term runs in hourly steps only".into(),
            ));
        }
        if continuous.states != self.model.states {
            return Err(PlantError::Invalid(
                "the continuous model's states are not the plant's".into(),
            ));
        }
        self.substeps_per_hour = per_hour.round() as usize;
        self.substep_model = if self.substeps_per_hour == 1 {
            self.model.clone()
        } else {
            discretize(continuous, substep_s)
        };
        Ok(self)
    }

    pub fn n_states(&self) -> usize {
        self.model.n_states()
    }

    /// Length of a sub-step [s].
    pub fn substep_s(&self) -> f64 {
        self.substep_model.dt_s
    }

    /// Advance `x_c` by one sub-step in place under `heating_w` (cut by the
    /// water limit) and the hour's observed solar and ambient, then vent.
    pub fn substep(
        &self,
        x_c: &mut [f64],
        scratch: &mut Vec<f64>,
        heating_w: f64,
        ghi_w_m2: f64,
        ambient_c: f64,
        cloud_okta: f64,
    ) -> SubStep {
        let m = &self.substep_model;
        let n = m.n_states();
        let mut v = [0.0; 3];
        v[V_SOLAR] = ghi_w_m2;
        v[V_AMBIENT] = ambient_c;
        v[V_GROUND] = self.ground_c;
        scratch.clear();
        for (a_row, bv_row) in m.a.iter().zip(&m.b_v).take(n) {
            let ax: f64 = a_row.iter().zip(x_c.iter()).map(|(a, x)| a * x).sum();
            let bv: f64 = bv_row.iter().zip(&v).map(|(b, v)| b * v).sum();
            scratch.push(ax + bv);
        }
        if let Some(sky) = &self.sky_b {
            let t_sky = sky_temp_c(ambient_c, cloud_okta);
            for (x, b) in scratch.iter_mut().zip(sky) {
                *x += b * t_sky;
            }
        }
        let mut delivered_w = heating_w;
        if let Some(lim) = self.water_limit {
            let gain = m.b_u[lim.node];
            if gain > 0.0 {
                let cap_w = ((lim.max_c - scratch[lim.node]) / gain).max(0.0);
                delivered_w = delivered_w.min(cap_w);
            }
        }
        for (x, bu) in scratch.iter_mut().zip(&m.b_u) {
            *x += bu * delivered_w;
        }
        x_c.copy_from_slice(scratch);
        let unvented_air_c = x_c[AIR];
        let vented_j = match &self.ventilation {
            Some(vent) => {
                let out = vent.apply(x_c[AIR], ambient_c, m.dt_s);
                x_c[AIR] = out.air_c;
                out.removed_j
            }
            None => 0.0,
        };
        SubStep {
            vented_j,
            unvented_air_c,
            delivered_w,
        }
    }

    /// Advance `x_c` by one hour (all sub-steps) under a constant `heating_w`.
    pub fn step(
        &self,
        x_c: &mut [f64],
        scratch: &mut Vec<f64>,
        heating_w: f64,
        ghi_w_m2: f64,
        ambient_c: f64,
        cloud_okta: f64,
    ) -> PlantStep {
        let mut out = PlantStep {
            vented_j: 0.0,
            unvented_air_c: x_c[AIR],
            delivered_j: 0.0,
        };
        for _ in 0..self.substeps_per_hour {
            let s = self.substep(x_c, scratch, heating_w, ghi_w_m2, ambient_c, cloud_okta);
            out.vented_j += s.vented_j;
            out.unvented_air_c = s.unvented_air_c;
            out.delivered_j += s.delivered_w * self.substep_s();
        }
        out
    }

    /// The controller's view of the plant state.
    pub fn controller_state(&self, plant_x_c: &[f64], out_c: &mut [f64]) {
        self.map.apply(plant_x_c, out_c);
    }

    pub fn check_state(&self, x_c: &[f64]) -> Result<(), PlantError> {
        if x_c.len() != self.map.n_plant {
            return Err(PlantError::Length {
                got: x_c.len(),
                expected: self.map.n_plant,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;

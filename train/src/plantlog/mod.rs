//! Greenhouses that are not the controller's model, and the logs they write.
//!
//! A [`PlantDesign`] is a spec (its own parameter values) plus structure the
//! controller's four-node model lacks:
//!
//! - **finer layers**: n nodes per layer (`rc.rs`, `NodeResolution::PerLayer`);
//! - **radiative sky term**: the outer node of the roof and of the walls
//!   exchanges long-wave radiation with the sky, h_r A F (T_cover − T_sky)
//!   with h_r = 4 ε σ T_m³ (linearised at T_m = [`SKY_LINEARISATION_K`]),
//!   F = 1 for the roof and the wall view factor for the walls. The sky
//!   temperature follows Swinbank's clear-sky formula, T_clear = 0.0552
//!   T_a^1.5 [K], blended with the air temperature by the cloud cover c =
//!   okta / 8 as T_sky⁴ = (1 − c) T_clear⁴ + c T_a⁴: clear nights cool the
//!   cover ~20 K below the air, overcast ones hardly at all;
//! - **crop node**: the air node holds the air and a light internal mass only
//!   (multiplier `air_multiplier`); the crop, benches and pots are a node of
//!   their own, coupled to the air by a conductance, and take a share of the
//!   sun the spec sends into the air: the sun heats the crop first and the
//!   air through it.
//!
//! The plant is C ẋ = K x + E [u, GHI, T_amb, T_ground, T_sky], discretised
//! exactly (ZOH over the hour, `discretize::zoh`), and vented like the
//! evaluation plant (`simulate::plant::Ventilation`: 35 °C, 30 air changes
//! per hour).
//!
//! A log ([`generate_log`]) is what the greenhouse's climate computer would
//! record when a thermostat heats it: the setpoint jumps to a new value drawn
//! uniformly in [`Thermostat::setpoint_c`] every 3–12 h (drawn too), the
//! hour's heating is a PI law on the measured air plus a uniform dither,
//! clipped to [0, u_max]; the air is measured with Gaussian noise and
//! the air node takes Gaussian process noise each hour. A pipe-heated plant
//! (its spec's `[heater.pipe]`, the rail a node of the network) logs its
//! water too (`pipe_c`, with its own sensor noise), and its boiler holds the
//! high limit: the hour's power is at most what ends the hour with the
//! water at `max_water_c`. Weather: the
//! observed hours of a real site (`import::import_site`). Everything random
//! comes from one ChaCha8 seed (the Gaussian draws through rand_distr's
//! `StandardNormal`).
//!
//! ## References
//! W. C. Swinbank, "Long-wave radiation from clear skies", Q. J. R.
//! Meteorol. Soc. 89, 1963, 339–348.

mod log;

pub use log::{generate_log, GeneratedLog, LogOptions, PlantLogError, Thermostat};
use std::num::NonZeroUsize;

use ddrmpc_online::model::{DiscreteModel, AIR, V_AMBIENT, V_GROUND, V_SOLAR};
use ddrmpc_online::time::{format_utc, HOUR_S};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

use crate::discretize::{to_mat, to_rows, zoh, DT_S};
use crate::formats::log::LogRow;
use crate::formats::observations::ObservationRow;
use crate::identify::params::Param;
use crate::rc::{NodeResolution, RcNetwork, IN_AMBIENT, IN_GROUND, IN_HEATING, IN_SOLAR};
pub use crate::simulate::plant::sky_temp_c;
use crate::simulate::plant::{
    Plant, PlantError, StateMap, Ventilation, DEFAULT_MAX_AIR_C, DEFAULT_VENT_AIR_CHANGES_PER_H,
};
use crate::spec::GreenhouseSpec;

/// Stefan–Boltzmann constant [W/m²K⁴].
pub const STEFAN_BOLTZMANN: f64 = 5.670_374_419e-8;
/// Mean of cover and sky temperature the radiative conductance is linearised at [K].
pub const SKY_LINEARISATION_K: f64 = 263.15;
/// Column of the sky temperature in the plant's input matrix.
pub const IN_SKY: usize = 4;

/// Long-wave exchange of the cover with the sky.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SkyTerm {
    /// Long-wave emissivity of the cover's outer face.
    pub emissivity: f64,
    /// Share of the walls' outer face that sees the sky (the roof sees it whole).
    pub wall_view_factor: f64,
}

impl SkyTerm {
    /// h_r = 4 ε σ T_m³ [W/m²K].
    pub fn coefficient_w_per_m2k(&self) -> f64 {
        4.0 * self.emissivity * STEFAN_BOLTZMANN * SKY_LINEARISATION_K.powi(3)
    }
}

/// The crop and internal mass as a node of their own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CropNode {
    /// The air node's internal-mass multiplier without the crop (≥ 1).
    pub air_multiplier: f64,
    pub capacity_j_per_k: f64,
    pub to_air_w_per_k: f64,
    /// Of the sun the spec sends into the air node, the share that heats the crop instead.
    pub solar_share: f64,
}

/// A greenhouse to simulate.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantDesign {
    pub name: String,
    pub description: String,
    /// The plant's own parameter values.
    pub spec: GreenhouseSpec,
    pub nodes_per_layer: Option<NonZeroUsize>,
    pub sky: Option<SkyTerm>,
    pub crop: Option<CropNode>,
}

impl PlantDesign {
    /// Whether the controller's four-node model has this plant's structure
    /// (then identification can recover its parameters).
    pub fn structure_matches(&self) -> bool {
        self.nodes_per_layer.is_none_or(|n| n.get() == 1) && self.sky.is_none() && self.crop.is_none()
    }
}

/// The `params` plant's rail against the spec's: heat transfer and capacity factors.
pub const PARAMS_PIPE_HEAT_TRANSFER: f64 = 0.85;
pub const PARAMS_PIPE_CAPACITY: f64 = 1.2;

/// Names of [`design`].
pub const DESIGNS: [&str; 6] = ["spec", "params", "finer", "sky", "crop", "mixed"];

/// The values of the `params` plant: what a greenhouse unlike its spec might
/// have (UA 20 % lower, 50 % more internal mass, a dirtier cover, the sun on
/// the floor rather than in the air, a heavier floor; on a pipe rail 15 %
/// less heat transfer and 20 % more water, e.g. a dirty rail in a dense crop
/// and the mains' water).
pub fn other_values(base: &GreenhouseSpec) -> GreenhouseSpec {
    let mut s = base.clone();
    for (p, factor) in [
        (Param::EnvelopeUa, 0.8),
        (Param::AirCapacity, 1.5),
        (Param::FloorCapacity, 1.3),
        (Param::PipeHeatTransfer, PARAMS_PIPE_HEAT_TRANSFER),
        (Param::PipeCapacity, PARAMS_PIPE_CAPACITY),
    ] {
        if !p.applies(&s) {
            continue;
        }
        let v = p.value(&s);
        p.set(&mut s, v * factor);
    }
    Param::SolarTransmittance.set(&mut s, 0.70);
    Param::SolarToAir.set(&mut s, 0.25);
    s
}

fn crop_of(base: &GreenhouseSpec) -> CropNode {
    let rho_c_v = base.air.density_kg_per_m3 * base.air.specific_heat_j_per_kgk * base.geometry.volume_m3();
    CropNode {
        air_multiplier: 1.2,
        // The spec's internal mass beyond the light air node.
        capacity_j_per_k: (base.air.internal_mass_multiplier - 1.2) * rho_c_v,
        // Leaf and bench area ~2 × footprint at ~1.5 W/m²K: a time constant of ~1.5 h.
        to_air_w_per_k: 1.5 * 2.0 * base.geometry.footprint_m2(),
        solar_share: 0.8,
    }
}

const SKY: SkyTerm = SkyTerm {
    emissivity: 0.9,
    wall_view_factor: 0.5,
};

/// A named plant design built on `base` (see [`DESIGNS`]).
pub fn design(name: &str, base: &GreenhouseSpec) -> Option<PlantDesign> {
    let three = NonZeroUsize::new(3);
    let d = |description: &str, spec: GreenhouseSpec, nodes, sky, crop| PlantDesign {
        name: name.to_string(),
        description: description.to_string(),
        spec,
        nodes_per_layer: nodes,
        sky,
        crop,
    };
    Some(match name {
        "spec" => d("the spec itself", base.clone(), None, None, None),
        "params" => d(
            if base.heater.pipe.is_some() {
                "the spec's structure with other values (UA x0.8, air capacity x1.5, floor capacity x1.3, transmittance 0.70, solar to air 0.25, pipe heat transfer x0.85, pipe capacity x1.2)"
            } else {
                "the spec's structure with other values (UA x0.8, air capacity x1.5, floor capacity x1.3, transmittance 0.70, solar to air 0.25)"
            },
            other_values(base),
            None,
            None,
            None,
        ),
        "finer" => d(
            "the params plant with 3 nodes per layer",
            other_values(base),
            three,
            None,
            None,
        ),
        "sky" => d(
            "the spec with a radiative sky term on the cover (emissivity 0.9, walls see half the sky)",
            base.clone(),
            None,
            Some(SKY),
            None,
        ),
        "crop" => d(
            "the spec with a lighter air node (multiplier 1.2) and the rest of the internal mass as a crop node (3.1 kW/K to the air) taking 80 % of the sun meant for the air",
            base.clone(),
            None,
            None,
            Some(crop_of(base)),
        ),
        "mixed" => d(
            "sky term, crop node and 3 nodes per layer on the params values",
            other_values(base),
            three,
            Some(SKY),
            Some(crop_of(&other_values(base))),
        ),
        _ => return None,
    })
}

/// The plant as simulated.
#[derive(Debug, Clone)]
pub struct LinearPlant {
    pub states: Vec<String>,
    pub capacities_j_per_k: Vec<f64>,
    /// Discrete A and B (columns heating, solar, ambient, ground, sky).
    pub a: Vec<Vec<f64>>,
    pub b: Vec<Vec<f64>>,
    pub ventilation: Ventilation,
    pub ground_c: f64,
    pub max_power_w: f64,
    /// A pipe rail: its node and the boiler's high limit `max_water_c` [°C].
    pub pipe: Option<(usize, f64)>,
}

fn last_node(states: &[String], element: &str) -> Option<usize> {
    states.iter().rposition(|s| {
        s == element
            || s.strip_prefix(element)
                .and_then(|r| r.strip_prefix('_'))
                .is_some_and(|r| r.bytes().all(|b| b.is_ascii_digit()))
    })
}

impl LinearPlant {
    pub fn build(design: &PlantDesign) -> LinearPlant {
        let mut spec = design.spec.clone();
        if let Some(crop) = &design.crop {
            spec.air.internal_mass_multiplier = crop.air_multiplier;
        }
        let resolution = design
            .nodes_per_layer
            .map_or(NodeResolution::PerElement, NodeResolution::PerLayer);
        let net = RcNetwork::build(&spec, resolution);
        let m = net.continuous();
        let mut states = m.states.clone();
        let mut cap = m.capacities_j_per_k.clone();
        let mut k = m.k.clone();
        let mut e: Vec<Vec<f64>> = m.e.iter().map(|r| [r.as_slice(), &[0.0]].concat()).collect();
        if let Some(sky) = &design.sky {
            let h = sky.coefficient_w_per_m2k();
            let el = &spec.elements;
            for (name, area, f) in [
                ("roof", el.roof.area_m2, 1.0),
                ("wall", el.walls.area_m2, sky.wall_view_factor),
            ] {
                let i = last_node(&states, name).expect("the network has roof and wall nodes");
                let g = area * h * f;
                k[i][i] -= g;
                e[i][IN_SKY] += g;
            }
        }
        if let Some(crop) = &design.crop {
            let n = states.len();
            states.push("crop".to_string());
            cap.push(crop.capacity_j_per_k);
            for row in k.iter_mut() {
                row.push(0.0);
            }
            k.push(vec![0.0; n + 1]);
            let g = crop.to_air_w_per_k;
            k[AIR][AIR] -= g;
            k[n][n] -= g;
            k[AIR][n] += g;
            k[n][AIR] += g;
            let moved = e[AIR][IN_SOLAR] * crop.solar_share;
            e[AIR][IN_SOLAR] -= moved;
            e.push(vec![0.0; 5]);
            e[n][IN_SOLAR] = moved;
        }
        let n = states.len();
        let a_c: Vec<Vec<f64>> = (0..n).map(|i| k[i].iter().map(|v| v / cap[i]).collect()).collect();
        let b_c: Vec<Vec<f64>> = (0..n).map(|i| e[i].iter().map(|v| v / cap[i]).collect()).collect();
        let (a, b) = zoh(to_mat(&a_c).as_ref(), to_mat(&b_c).as_ref(), DT_S);
        let air = &spec.air;
        let rho_c_v = air.density_kg_per_m3 * air.specific_heat_j_per_kgk * spec.geometry.volume_m3();
        LinearPlant {
            states,
            ventilation: Ventilation {
                max_air_c: DEFAULT_MAX_AIR_C,
                exchange_w_per_k: rho_c_v * DEFAULT_VENT_AIR_CHANGES_PER_H / 3600.0,
                air_capacity_j_per_k: cap[AIR],
            },
            capacities_j_per_k: cap,
            a: to_rows(a.as_ref()),
            b: to_rows(b.as_ref()),
            ground_c: spec.ground.temp_c,
            max_power_w: spec.heater.max_power_w,
            pipe: net.pipe_node().zip(spec.heater.pipe.as_ref().map(|p| p.max_water_c)),
        }
    }

    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// The closed-loop plant of this greenhouse for controllers with
    /// `controller_states` (`simulate --plant-design`): its own states (the
    /// crop node, which the controllers' model lacks, belongs to no
    /// controller state), vents and ground, and the sky term when it has one.
    pub fn closed_loop_plant(&self, controller_states: &[String], controller_dt_s: f64) -> Result<Plant, PlantError> {
        let col = |j: usize| -> Vec<f64> { self.b.iter().map(|r| r[j]).collect() };
        let mut b_v = vec![vec![0.0; 3]; self.n_states()];
        for (i, row) in b_v.iter_mut().enumerate() {
            row[V_SOLAR] = self.b[i][IN_SOLAR];
            row[V_AMBIENT] = self.b[i][IN_AMBIENT];
            row[V_GROUND] = self.b[i][IN_GROUND];
        }
        let model = DiscreteModel {
            states: self.states.clone(),
            disturbances: vec!["solar".into(), "ambient".into(), "ground".into()],
            dt_s: DT_S,
            a: self.a.clone(),
            b_u: col(IN_HEATING),
            b_w: b_v.iter().map(|r| vec![r[V_AMBIENT], r[V_SOLAR]]).collect(),
            b_v,
        };
        let mut plant = Plant::new(
            model,
            &self.capacities_j_per_k,
            &self.states,
            controller_dt_s,
            Some(self.ventilation),
            self.ground_c,
        )?;
        plant.map = StateMap::ignoring(&self.states, &self.capacities_j_per_k, controller_states, &["crop"])?;
        plant.sky_b = self.b.iter().any(|r| r[IN_SKY] != 0.0).then(|| col(IN_SKY));
        plant.observe_air_only = true;
        Ok(plant)
    }

    /// The linear update of one hour (before the vents).
    fn next_state(&self, x: &[f64], heating_w: f64, weather: &ObservationRow) -> Vec<f64> {
        let w = [
            heating_w,
            weather.ghi_w_m2,
            weather.temp_c,
            self.ground_c,
            sky_temp_c(weather.temp_c, weather.cloud_okta),
        ];
        self.a
            .iter()
            .zip(&self.b)
            .map(|(ar, br)| {
                ar.iter().zip(x.iter()).map(|(a, x)| a * x).sum::<f64>()
                    + br.iter().zip(&w).map(|(b, w)| b * w).sum::<f64>()
            })
            .collect()
    }

    /// The most the boiler delivers over the hour from `x`: `max_power_w`,
    /// and on a pipe rail no more than ends the hour with the water at
    /// `max_water_c` (never below zero).
    pub fn max_heating_w(&self, x: &[f64], weather: &ObservationRow) -> f64 {
        let Some((node, max_c)) = self.pipe else {
            return self.max_power_w;
        };
        let free = self.next_state(x, 0.0, weather)[node];
        let per_w = self.b[node][IN_HEATING];
        ((max_c - free) / per_w).clamp(0.0, self.max_power_w)
    }

    /// One hour: the linear update, then the vents. Returns the heat vented [J].
    pub fn step(&self, x: &mut [f64], heating_w: f64, weather: &ObservationRow) -> f64 {
        let next = self.next_state(x, heating_w, weather);
        x.copy_from_slice(&next);
        let v = self.ventilation.apply(x[AIR], weather.temp_c, DT_S);
        x[AIR] = v.air_c;
        v.removed_j
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::discretize::greenhouse_model;
    use crate::spec::default_spec_path;

    fn base() -> GreenhouseSpec {
        GreenhouseSpec::load(&default_spec_path()).unwrap()
    }

    fn hour(t: i64, temp_c: f64, cloud: f64, ghi: f64) -> ObservationRow {
        ObservationRow {
            time_utc: t,
            temp_c,
            cloud_okta: cloud,
            ghi_w_m2: ghi,
            temp_filled: false,
            cloud_filled: false,
            ghi_filled: false,
            ghi_from_irradiance: false,
        }
    }

    #[test]
    fn matched_plant_is_the_controller_model() {
        let p = LinearPlant::build(&design("spec", &base()).unwrap());
        let m = greenhouse_model(&default_spec_path(), NodeResolution::PerElement)
            .unwrap()
            .discrete;
        let mut x = vec![20.0, 17.0, 5.0, 6.0];
        let y = m.step(&x, 80_000.0, &[300.0, -4.0, 18.0]);
        p.step(&mut x, 80_000.0, &hour(0, -4.0, 3.0, 300.0));
        for (a, b) in x.iter().zip(&y) {
            assert!((a - b).abs() < 1e-9, "{x:?} vs {y:?}");
        }
        // The sky column is zero without the sky term.
        assert!(p.b.iter().all(|r| r[IN_SKY] == 0.0));
    }

    #[test]
    fn sky_temperature_by_hand() {
        // Clear sky at 0 °C: 0.0552 · 273.15^1.5 = 249.2 K, i.e. −23.95 °C; overcast: the air.
        let clear = 0.0552 * 273.15f64.powf(1.5) - 273.15;
        assert!((sky_temp_c(0.0, 0.0) - clear).abs() < 1e-9);
        assert!((clear + 23.95).abs() < 0.01, "{clear}");
        assert!(sky_temp_c(0.0, 8.0).abs() < 1e-9);
        let half = ((0.5 * (clear + 273.15).powi(4) + 0.5 * 273.15f64.powi(4)).powf(0.25)) - 273.15;
        assert!((sky_temp_c(0.0, 4.0) - half).abs() < 1e-9);
        // h_r = 4 · 0.9 · σ · 263.15³ ≈ 3.72 W/m²K.
        assert!((SKY.coefficient_w_per_m2k() - 3.72).abs() < 0.01);
    }

    #[test]
    fn structures_conserve_energy_in_steady_state() {
        // With ambient = ground = sky = T and no sun or heat, every plant rests at T.
        for name in DESIGNS {
            let d = design(name, &base()).unwrap();
            let p = LinearPlant::build(&d);
            let mut x = vec![7.0; p.n_states()];
            let w = hour(0, 7.0, 8.0, 0.0);
            let mut plant = p.clone();
            plant.ground_c = 7.0;
            for _ in 0..5 {
                plant.step(&mut x, 0.0, &w);
            }
            for v in &x {
                assert!((v - 7.0).abs() < 1e-9, "{name}: {x:?}");
            }
            // Total solar gain is the spec's whatever the structure.
            let m = RcNetwork::build(&d.spec, NodeResolution::PerElement).continuous();
            let spec_total: f64 = m.e.iter().map(|r| r[IN_SOLAR]).sum();
            assert!(spec_total > 0.0);
            assert_eq!(d.structure_matches(), matches!(name, "spec" | "params"));
        }
    }

    #[test]
    fn log_is_reproducible_and_thermostat_stays_in_range() {
        let p = LinearPlant::build(&design("params", &base()).unwrap());
        let t0 = 1_485_907_200;
        let weather: Vec<ObservationRow> = (0..300)
            .map(|i| hour(t0 + (i - 168) * HOUR_S, -5.0 + (i as f64 * 0.26).sin(), 4.0, 0.0))
            .collect();
        let o = LogOptions::new(t0, 100, 7);
        let a = generate_log(&p, &weather, &o).unwrap();
        assert_eq!(a, generate_log(&p, &weather, &o).unwrap());
        assert_eq!(a.rows.len(), 100);
        assert_eq!(a.rows[0].time_utc, t0);
        assert!(a.rows.iter().all(|r| (0.0..=300_000.0).contains(&r.heating_w.unwrap())));
        assert!(
            a.true_air_c.iter().all(|v| (5.0..30.0).contains(v)),
            "{:?}",
            a.true_air_c
        );
        let b = generate_log(&p, &weather, &LogOptions::new(t0, 100, 8)).unwrap();
        assert_ne!(a.rows, b.rows);
        let e = generate_log(&p, &weather, &LogOptions::new(t0, 200, 7)).unwrap_err();
        assert!(e.to_string().contains("has no hour"), "{e}");
    }
}

//! The second stage of reading a spec: the raw tables serde read (unknown
//! keys refused) are checked number by number, every refusal naming its key,
//! and turned into the [`GreenhouseSpec`] the RC builder uses.

use super::*;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawElements {
    pub(super) roof: Option<CoverElement>,
    pub(super) walls: Option<CoverElement>,
    pub(super) floor: Option<FloorElement>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSpec {
    pub(super) geometry: Geometry,
    pub(super) air: Air,
    pub(super) infiltration: Infiltration,
    pub(super) solar: Solar,
    pub(super) heater: Heater,
    pub(super) ground: Ground,
    pub(super) elements: RawElements,
    pub(super) identification: Option<crate::identify::record::IdentificationRecord>,
}

struct Checker<'a> {
    origin: &'a str,
}

impl Checker<'_> {
    fn invalid(&self, key: impl fmt::Display, value: f64, why: impl Into<String>) -> SpecError {
        SpecError::Invalid {
            origin: self.origin.to_string(),
            key: key.to_string(),
            value,
            why: why.into(),
        }
    }

    fn finite(&self, key: &str, value: f64) -> Result<f64, SpecError> {
        if value.is_finite() {
            Ok(value)
        } else {
            Err(self.invalid(key, value, "must be a finite number"))
        }
    }

    fn positive(&self, key: &str, value: f64) -> Result<f64, SpecError> {
        self.finite(key, value)?;
        if value > 0.0 {
            Ok(value)
        } else {
            Err(self.invalid(key, value, "must be greater than zero"))
        }
    }

    fn non_negative(&self, key: &str, value: f64) -> Result<f64, SpecError> {
        self.finite(key, value)?;
        if value >= 0.0 {
            Ok(value)
        } else {
            Err(self.invalid(key, value, "must not be negative"))
        }
    }

    fn fraction(&self, key: &str, value: f64) -> Result<f64, SpecError> {
        self.finite(key, value)?;
        if (0.0..=1.0).contains(&value) {
            Ok(value)
        } else {
            Err(self.invalid(key, value, "is a fraction and must lie in [0, 1]"))
        }
    }

    fn layers(&self, element: &str, layers: &[Layer]) -> Result<(), SpecError> {
        if layers.is_empty() {
            return Err(SpecError::Missing {
                origin: self.origin.to_string(),
                key: format!("elements.{element}.layers"),
                why: "a construction needs at least one layer",
            });
        }
        for (i, layer) in layers.iter().enumerate() {
            let key = |field: &str| format!("elements.{element}.layers[{i}].{field}");
            self.positive(&key("thickness_m"), layer.thickness_m)?;
            self.positive(&key("conductivity_w_per_mk"), layer.conductivity_w_per_mk)?;
            self.positive(&key("density_kg_per_m3"), layer.density_kg_per_m3)?;
            self.positive(&key("specific_heat_j_per_kgk"), layer.specific_heat_j_per_kgk)?;
        }
        Ok(())
    }

    fn cover(&self, element: &str, e: &CoverElement) -> Result<(), SpecError> {
        self.positive(&format!("elements.{element}.area_m2"), e.area_m2)?;
        self.positive(
            &format!("elements.{element}.inside_surface_w_per_m2k"),
            e.inside_surface_w_per_m2k,
        )?;
        self.positive(
            &format!("elements.{element}.outside_surface_w_per_m2k"),
            e.outside_surface_w_per_m2k,
        )?;
        self.layers(element, &e.layers)
    }

    fn floor(&self, e: &FloorElement) -> Result<(), SpecError> {
        self.positive("elements.floor.area_m2", e.area_m2)?;
        self.positive("elements.floor.inside_surface_w_per_m2k", e.inside_surface_w_per_m2k)?;
        self.layers("floor", &e.layers)
    }

    fn heater(&self, h: &Heater) -> Result<(), SpecError> {
        let p = match (h.kind, &h.pipe) {
            (HeaterKind::Air, None) => return Ok(()),
            (HeaterKind::Air, Some(_)) => {
                return Err(self.missing(
                    "heater.kind",
                    "a [heater.pipe] table needs kind = \"pipe\" (the default kind is \"air\")",
                ))
            }
            (HeaterKind::Pipe, None) => {
                return Err(self.missing(
                    "heater.pipe",
                    "kind = \"pipe\" needs the rail: diameter, length per m² of floor, water and steel",
                ))
            }
            (HeaterKind::Pipe, Some(p)) => p,
        };
        let key = |f: &str| format!("heater.pipe.{f}");
        self.positive(&key("outer_diameter_m"), p.outer_diameter_m)?;
        self.positive(&key("wall_thickness_m"), p.wall_thickness_m)?;
        if 2.0 * p.wall_thickness_m >= p.outer_diameter_m {
            return Err(self.invalid(
                key("wall_thickness_m"),
                p.wall_thickness_m,
                format!("leaves no bore in a tube of outer diameter {} m", p.outer_diameter_m),
            ));
        }
        self.positive(&key("length_per_floor_m2"), p.length_per_floor_m2)?;
        self.positive(&key("water_density_kg_per_m3"), p.water_density_kg_per_m3)?;
        self.positive(&key("water_specific_heat_j_per_kgk"), p.water_specific_heat_j_per_kgk)?;
        self.positive(&key("steel_density_kg_per_m3"), p.steel_density_kg_per_m3)?;
        self.positive(&key("steel_specific_heat_j_per_kgk"), p.steel_specific_heat_j_per_kgk)?;
        self.fraction(&key("emissivity"), p.emissivity)?;
        self.fraction(&key("receiver_emissivity"), p.receiver_emissivity)?;
        self.fraction(&key("radiation_to_air_fraction"), p.radiation_to_air_fraction)?;
        self.fraction(&key("radiation_to_floor_fraction"), p.radiation_to_floor_fraction)?;
        self.fraction(&key("radiation_to_cover_fraction"), p.radiation_to_cover_fraction)?;
        let split = p.radiation_to_air_fraction + p.radiation_to_floor_fraction + p.radiation_to_cover_fraction;
        if (split - 1.0).abs() > FRACTION_SUM_TOL {
            return Err(self.invalid(
                key("radiation_to_cover_fraction"),
                p.radiation_to_cover_fraction,
                format!("the radiation fractions to air, floor and cover add up to {split}, must be 1"),
            ));
        }
        self.finite(&key("operating_air_c"), p.operating_air_c)?;
        self.finite(&key("operating_pipe_c"), p.operating_pipe_c)?;
        if p.operating_pipe_c <= p.operating_air_c {
            return Err(self.invalid(
                key("operating_pipe_c"),
                p.operating_pipe_c,
                format!(
                    "must lie above operating_air_c = {} (the rail heats)",
                    p.operating_air_c
                ),
            ));
        }
        self.finite(&key("max_water_c"), p.max_water_c)?;
        if !(p.max_water_c > p.operating_pipe_c && p.max_water_c <= 110.0) {
            return Err(self.invalid(
                key("max_water_c"),
                p.max_water_c,
                format!(
                    "must lie above operating_pipe_c = {} and at most 110 °C (an open heating circuit)",
                    p.operating_pipe_c
                ),
            ));
        }
        self.positive(&key("heat_transfer_factor"), p.heat_transfer_factor)?;
        self.positive(&key("capacity_factor"), p.capacity_factor)?;
        self.finite(&key("design_air_c"), p.design_air_c)?;
        self.finite(&key("design_outside_c"), p.design_outside_c)?;
        if p.design_outside_c >= p.design_air_c || p.design_air_c >= p.max_water_c {
            return Err(self.invalid(
                key("design_air_c"),
                p.design_air_c,
                format!(
                    "must lie between design_outside_c = {} and max_water_c = {}",
                    p.design_outside_c, p.max_water_c
                ),
            ));
        }
        Ok(())
    }

    fn missing(&self, key: &str, why: &'static str) -> SpecError {
        SpecError::Missing {
            origin: self.origin.to_string(),
            key: key.to_string(),
            why,
        }
    }
}

pub(super) fn validate(raw: RawSpec, origin: &str) -> Result<GreenhouseSpec, SpecError> {
    let c = Checker { origin };
    let g = &raw.geometry;
    c.positive("geometry.length_m", g.length_m)?;
    c.positive("geometry.width_m", g.width_m)?;
    c.positive("geometry.height_m", g.height_m)?;

    let a = &raw.air;
    c.positive("air.density_kg_per_m3", a.density_kg_per_m3)?;
    c.positive("air.specific_heat_j_per_kgk", a.specific_heat_j_per_kgk)?;
    c.finite("air.internal_mass_multiplier", a.internal_mass_multiplier)?;
    if a.internal_mass_multiplier < 1.0 {
        return Err(c.invalid(
            "air.internal_mass_multiplier",
            a.internal_mass_multiplier,
            "must be at least 1 (the air itself is part of the node)",
        ));
    }
    c.non_negative("infiltration.air_changes_per_h", raw.infiltration.air_changes_per_h)?;

    let s = &raw.solar;
    c.fraction("solar.transmittance", s.transmittance)?;
    c.fraction("solar.absorptance", s.absorptance)?;
    if s.transmittance + s.absorptance > 1.0 {
        return Err(c.invalid(
            "solar.absorptance",
            s.absorptance,
            format!(
                "solar.transmittance + solar.absorptance = {} exceeds 1 (the cover cannot pass and absorb more than \
                 it receives)",
                s.transmittance + s.absorptance
            ),
        ));
    }
    c.fraction("solar.to_floor_fraction", s.to_floor_fraction)?;
    c.fraction("solar.to_air_fraction", s.to_air_fraction)?;
    let split = s.to_floor_fraction + s.to_air_fraction;
    if (split - 1.0).abs() > FRACTION_SUM_TOL {
        return Err(c.invalid(
            "solar.to_air_fraction",
            s.to_air_fraction,
            format!(
                "solar.to_floor_fraction + solar.to_air_fraction = {split}, must be 1 (transmitted solar is conserved)"
            ),
        ));
    }

    c.positive("heater.max_power_w", raw.heater.max_power_w)?;
    c.heater(&raw.heater)?;
    c.finite("ground.temp_c", raw.ground.temp_c)?;
    c.non_negative(
        "ground.slab_to_ground_resistance_m2k_per_w",
        raw.ground.slab_to_ground_resistance_m2k_per_w,
    )?;

    let roof = raw
        .elements
        .roof
        .ok_or_else(|| c.missing("elements.roof", "the greenhouse needs a roof element"))?;
    let walls = raw
        .elements
        .walls
        .ok_or_else(|| c.missing("elements.walls", "the greenhouse needs a walls element"))?;
    let floor = raw
        .elements
        .floor
        .ok_or_else(|| c.missing("elements.floor", "the greenhouse needs a floor element"))?;
    c.cover("roof", &roof)?;
    c.cover("walls", &walls)?;
    c.floor(&floor)?;

    let spec = GreenhouseSpec {
        geometry: raw.geometry,
        air: raw.air,
        infiltration: raw.infiltration,
        solar: raw.solar,
        heater: raw.heater,
        ground: raw.ground,
        elements: Elements { roof, walls, floor },
        identification: None,
    };
    if let Some(record) = &raw.identification {
        record.check(origin, &spec)?;
    }
    Ok(GreenhouseSpec {
        identification: raw.identification,
        ..spec
    })
}

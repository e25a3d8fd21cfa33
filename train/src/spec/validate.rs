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

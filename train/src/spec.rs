//! The greenhouse spec file (`data/greenhouse.toml`, ARCHITECTURE §2.1): geometry,
//! building elements as constructions of layers (BRCM style), surface
//! coefficients, infiltration, solar split, heater and ground.
//!
//! Parsing is two-stage: serde reads the TOML into raw tables that refuse
//! unknown keys, then [`validate`] checks every number and builds the
//! [`GreenhouseSpec`] the RC builder uses. Every refusal names the key.

use std::fmt;
use std::path::{Path, PathBuf};

use serde::Deserialize;

/// Relative to the current directory, then to the workspace root.
pub const DEFAULT_SPEC_RELATIVE: &str = "data/greenhouse.toml";

/// Transmitted-solar fractions to floor and air must add up to one within this.
const FRACTION_SUM_TOL: f64 = 1e-9;

#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("{path}: cannot read the greenhouse spec: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("{origin}: `{key}` is missing: {why}")]
    Missing {
        origin: String,
        key: String,
        why: &'static str,
    },
    #[error("{origin}: `{key}` = {value}: {why}")]
    Invalid {
        origin: String,
        key: String,
        value: f64,
        why: String,
    },
}

impl SpecError {
    /// The offending key, where one key is to blame.
    pub fn key(&self) -> Option<&str> {
        match self {
            SpecError::Missing { key, .. } | SpecError::Invalid { key, .. } => Some(key),
            SpecError::Read { .. } | SpecError::Parse { .. } => None,
        }
    }
}

/// One homogeneous material layer of a construction.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Layer {
    pub material: String,
    pub thickness_m: f64,
    pub conductivity_w_per_mk: f64,
    pub density_kg_per_m3: f64,
    pub specific_heat_j_per_kgk: f64,
}

/// Roof or walls: air inside, ambient outside.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CoverElement {
    pub construction: String,
    pub area_m2: f64,
    pub inside_surface_w_per_m2k: f64,
    pub outside_surface_w_per_m2k: f64,
    /// Inside (air side) first.
    pub layers: Vec<Layer>,
}

/// Floor: air above, ground (through `ground.slab_to_ground_resistance_m2k_per_w`) below.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorElement {
    pub construction: String,
    pub area_m2: f64,
    pub inside_surface_w_per_m2k: f64,
    /// Top (air side) first.
    pub layers: Vec<Layer>,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    pub length_m: f64,
    pub width_m: f64,
    pub height_m: f64,
}

impl Geometry {
    /// Solar aperture: GHI × footprint is what the cover intercepts.
    pub fn footprint_m2(&self) -> f64 {
        self.length_m * self.width_m
    }

    pub fn volume_m3(&self) -> f64 {
        self.length_m * self.width_m * self.height_m
    }
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Air {
    pub density_kg_per_m3: f64,
    pub specific_heat_j_per_kgk: f64,
    /// Plants, benches, … lumped with the air: capacity = multiplier × ρ c V.
    pub internal_mass_multiplier: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Infiltration {
    pub air_changes_per_h: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Solar {
    /// Of GHI × footprint, the share the cover lets through.
    pub transmittance: f64,
    /// Of GHI × footprint, the share the cover (roof) absorbs.
    pub absorptance: f64,
    /// Of the transmitted share, the part reaching the floor.
    pub to_floor_fraction: f64,
    /// Of the transmitted share, the part heating the air node directly.
    pub to_air_fraction: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heater {
    pub max_power_w: f64,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ground {
    pub temp_c: f64,
    pub slab_to_ground_resistance_m2k_per_w: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Elements {
    pub roof: CoverElement,
    pub walls: CoverElement,
    pub floor: FloorElement,
}

/// A validated greenhouse description: all sizes positive, all numbers finite,
/// fractions consistent.
#[derive(Debug, Clone, PartialEq)]
pub struct GreenhouseSpec {
    pub geometry: Geometry,
    pub air: Air,
    pub infiltration: Infiltration,
    pub solar: Solar,
    pub heater: Heater,
    pub ground: Ground,
    pub elements: Elements,
    /// Written by `ddrmpc-train identify`: where the fitted values came from
    /// (`crate::identify::record`); checked against the values above.
    pub identification: Option<crate::identify::record::IdentificationRecord>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawElements {
    roof: Option<CoverElement>,
    walls: Option<CoverElement>,
    floor: Option<FloorElement>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    geometry: Geometry,
    air: Air,
    infiltration: Infiltration,
    solar: Solar,
    heater: Heater,
    ground: Ground,
    elements: RawElements,
    identification: Option<crate::identify::record::IdentificationRecord>,
}

impl GreenhouseSpec {
    /// Read and validate a spec file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<GreenhouseSpec, SpecError> {
        let text = std::fs::read_to_string(path).map_err(|source| SpecError::Read {
            path: path.to_path_buf(),
            source,
        })?;
        GreenhouseSpec::parse(&text, &path.display().to_string())
    }

    /// Parse and validate TOML text; `origin` names the source in errors.
    pub fn parse(text: &str, origin: &str) -> Result<GreenhouseSpec, SpecError> {
        let raw: RawSpec = toml::from_str(text).map_err(|e| SpecError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim_end().to_string(),
        })?;
        validate(raw, origin)
    }
}

/// `data/greenhouse.toml` under the current directory if it exists there,
/// else under the workspace root of this checkout.
pub fn default_spec_path() -> PathBuf {
    let local = PathBuf::from(DEFAULT_SPEC_RELATIVE);
    if local.is_file() {
        return local;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(DEFAULT_SPEC_RELATIVE)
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

fn validate(raw: RawSpec, origin: &str) -> Result<GreenhouseSpec, SpecError> {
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

#[cfg(test)]
mod tests {
    use super::*;

    fn default_text() -> String {
        std::fs::read_to_string(default_spec_path()).expect("data/greenhouse.toml is readable")
    }

    /// The default spec with the first line starting `key =` after `[table]` replaced.
    fn with_value(table: &str, key: &str, value: &str) -> String {
        let text = default_text();
        let mut out = String::new();
        let mut in_table = false;
        let mut done = false;
        for line in text.lines() {
            let t = line.trim();
            if t.starts_with('[') {
                in_table = t == table;
            }
            if in_table && !done && t.starts_with(&format!("{key} =")) {
                out.push_str(&format!("{key} = {value}\n"));
                done = true;
            } else {
                out.push_str(line);
                out.push('\n');
            }
        }
        assert!(done, "{table} {key} not found in the default spec");
        out
    }

    fn refused(text: &str) -> SpecError {
        GreenhouseSpec::parse(text, "test.toml").expect_err("the spec must be refused")
    }

    fn assert_names(err: &SpecError, key: &str) {
        let msg = err.to_string();
        assert!(msg.contains(key), "message `{msg}` does not name `{key}`");
        assert!(msg.starts_with("test.toml"), "message `{msg}` does not name the file");
    }

    #[test]
    fn default_spec_parses_with_paper_figures() {
        let spec = GreenhouseSpec::load(&default_spec_path()).unwrap();
        assert_eq!(spec.geometry.footprint_m2(), 520.0);
        assert_eq!(spec.geometry.volume_m3(), 2080.0);
        assert_eq!(spec.elements.roof.area_m2, 520.0);
        assert_eq!(spec.elements.walls.area_m2, 424.0);
        assert_eq!(spec.elements.floor.area_m2, 520.0);
        assert_eq!(spec.heater.max_power_w, 300_000.0);
        assert_eq!(spec.ground.temp_c, 18.0);
        assert_eq!(spec.infiltration.air_changes_per_h, 0.75);
        let l = &spec.elements.roof.layers[0];
        // Areal mass 1.7 kg/m² and U ≈ 3.0 W/m²K incl. films (data sheets).
        assert!((l.density_kg_per_m3 * l.thickness_m - 1.7).abs() < 1e-12);
        let u = 1.0
            / (1.0 / spec.elements.roof.inside_surface_w_per_m2k
                + l.thickness_m / l.conductivity_w_per_mk
                + 1.0 / spec.elements.roof.outside_surface_w_per_m2k);
        assert!((u - 3.0).abs() < 0.02, "U = {u}");
    }

    #[test]
    fn refuses_unknown_key() {
        let text = default_text().replace("[elements.roof]\n", "[elements.roof]\ncolour_rgb = 3\n");
        let e = refused(&text);
        assert!(e.to_string().contains("colour_rgb"), "{e}");
        assert!(e.to_string().contains("unknown field"), "{e}");
    }

    #[test]
    fn refuses_unknown_element() {
        let text = format!("{}\n[elements.door]\narea_m2 = 2.0\n", default_text());
        let e = refused(&text);
        assert!(e.to_string().contains("door"), "{e}");
    }

    #[test]
    fn refuses_unknown_top_level_table() {
        let text = format!("{}\n[ventilation]\nrate = 1.0\n", default_text());
        let e = refused(&text);
        assert!(e.to_string().contains("ventilation"), "{e}");
    }

    #[test]
    fn refuses_missing_elements() {
        for element in ["roof", "walls", "floor"] {
            let text = default_text();
            // Drop the element table and its layers.
            let start = text.find(&format!("[elements.{element}]")).unwrap();
            let rest = &text[start + 1..];
            let next = ["[elements.roof]", "[elements.walls]", "[elements.floor]"]
                .iter()
                .filter_map(|t| rest.find(t).map(|p| p + start + 1))
                .min()
                .unwrap_or(text.len());
            let cut = format!("{}{}", &text[..start], &text[next..]);
            let e = refused(&cut);
            assert_names(&e, &format!("elements.{element}"));
            assert_eq!(e.key(), Some(format!("elements.{element}").as_str()));
        }
    }

    #[test]
    fn refuses_non_positive_layer_figures() {
        for (element, field) in [
            ("roof", "thickness_m"),
            ("roof", "conductivity_w_per_mk"),
            ("walls", "density_kg_per_m3"),
            ("floor", "thickness_m"),
            ("floor", "specific_heat_j_per_kgk"),
            ("floor", "conductivity_w_per_mk"),
        ] {
            for bad in ["0.0", "-0.01"] {
                let text = with_value(&format!("[[elements.{element}.layers]]"), field, bad);
                let e = refused(&text);
                let key = format!("elements.{element}.layers[0].{field}");
                assert_names(&e, &key);
                assert_eq!(e.key(), Some(key.as_str()));
            }
        }
    }

    #[test]
    fn refuses_empty_construction() {
        let text = default_text();
        let start = text.find("[[elements.walls.layers]]").unwrap();
        let end = text.find("[elements.floor]").unwrap();
        let cut = format!("{}layers = []\n{}", &text[..start], &text[end..]);
        let e = refused(&cut);
        assert_names(&e, "elements.walls.layers");
    }

    #[test]
    fn refuses_non_positive_sizes_and_areas() {
        for (table, key, full) in [
            ("[geometry]", "length_m", "geometry.length_m"),
            ("[geometry]", "width_m", "geometry.width_m"),
            ("[geometry]", "height_m", "geometry.height_m"),
            ("[elements.roof]", "area_m2", "elements.roof.area_m2"),
            ("[elements.walls]", "area_m2", "elements.walls.area_m2"),
            ("[elements.floor]", "area_m2", "elements.floor.area_m2"),
            (
                "[elements.roof]",
                "inside_surface_w_per_m2k",
                "elements.roof.inside_surface_w_per_m2k",
            ),
            (
                "[elements.walls]",
                "outside_surface_w_per_m2k",
                "elements.walls.outside_surface_w_per_m2k",
            ),
            (
                "[elements.floor]",
                "inside_surface_w_per_m2k",
                "elements.floor.inside_surface_w_per_m2k",
            ),
            ("[air]", "density_kg_per_m3", "air.density_kg_per_m3"),
            ("[air]", "specific_heat_j_per_kgk", "air.specific_heat_j_per_kgk"),
        ] {
            for bad in ["0.0", "-1.0"] {
                let e = refused(&with_value(table, key, bad));
                assert_names(&e, full);
                assert_eq!(e.key(), Some(full));
            }
        }
    }

    #[test]
    fn refuses_negative_rates_and_resistances() {
        let e = refused(&with_value("[infiltration]", "air_changes_per_h", "-0.5"));
        assert_names(&e, "infiltration.air_changes_per_h");
        let e = refused(&with_value("[ground]", "slab_to_ground_resistance_m2k_per_w", "-0.1"));
        assert_names(&e, "ground.slab_to_ground_resistance_m2k_per_w");
        let e = refused(&with_value("[air]", "internal_mass_multiplier", "0.5"));
        assert_names(&e, "air.internal_mass_multiplier");
    }

    #[test]
    fn refuses_zero_heater() {
        let e = refused(&with_value("[heater]", "max_power_w", "0.0"));
        assert_names(&e, "heater.max_power_w");
        let e = refused(&with_value("[heater]", "max_power_w", "-300000.0"));
        assert_names(&e, "heater.max_power_w");
    }

    #[test]
    fn refuses_cover_passing_and_absorbing_more_than_it_receives() {
        let e = refused(&with_value("[solar]", "absorptance", "0.25"));
        assert_names(&e, "solar.absorptance");
        assert!(e.to_string().contains("solar.transmittance + solar.absorptance"), "{e}");
    }

    #[test]
    fn refuses_fractions_outside_unit_interval() {
        for (key, bad) in [
            ("transmittance", "1.2"),
            ("transmittance", "-0.1"),
            ("absorptance", "-0.05"),
            ("to_floor_fraction", "1.5"),
            ("to_air_fraction", "-0.4"),
        ] {
            let e = refused(&with_value("[solar]", key, bad));
            assert_names(&e, &format!("solar.{key}"));
        }
    }

    #[test]
    fn refuses_solar_split_not_summing_to_one() {
        let e = refused(&with_value("[solar]", "to_air_fraction", "0.30"));
        assert_names(&e, "solar.to_air_fraction");
        assert!(
            e.to_string()
                .contains("solar.to_floor_fraction + solar.to_air_fraction"),
            "{e}"
        );
    }

    #[test]
    fn refuses_non_finite_numbers() {
        for (table, key, full, bad) in [
            ("[ground]", "temp_c", "ground.temp_c", "nan"),
            ("[geometry]", "length_m", "geometry.length_m", "inf"),
            (
                "[[elements.floor.layers]]",
                "density_kg_per_m3",
                "elements.floor.layers[0].density_kg_per_m3",
                "nan",
            ),
            ("[solar]", "transmittance", "solar.transmittance", "nan"),
            (
                "[air]",
                "internal_mass_multiplier",
                "air.internal_mass_multiplier",
                "inf",
            ),
        ] {
            let e = refused(&with_value(table, key, bad));
            assert_names(&e, full);
            assert!(e.to_string().contains("finite"), "{e}");
        }
    }

    #[test]
    fn refuses_missing_field_naming_it() {
        let text = default_text().replace("height_m = 4.0\n", "");
        let e = refused(&text);
        assert!(e.to_string().contains("height_m"), "{e}");
    }

    #[test]
    fn names_the_file_it_cannot_read() {
        let e = GreenhouseSpec::load(Path::new("/nonexistent/greenhouse.toml")).unwrap_err();
        assert!(e.to_string().contains("/nonexistent/greenhouse.toml"), "{e}");
    }
}

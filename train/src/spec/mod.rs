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

mod validate;

use validate::{validate, RawSpec};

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

#[cfg(test)]
mod tests;

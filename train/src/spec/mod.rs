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

/// `data/greenhouse-pipes.toml`: the same greenhouse heated by a pipe rail.
pub const PIPES_SPEC_RELATIVE: &str = "data/greenhouse-pipes.toml";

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

/// How the heat reaches the greenhouse (ARCHITECTURE §2.1).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeaterKind {
    /// An air heater: `max_power_w` straight into the air node.
    #[default]
    Air,
    /// A boiler heating the water of a pipe rail (a fifth node, `[heater.pipe]`),
    /// which gives its heat to the air by convection and to the air (canopy),
    /// floor and cover by radiation.
    Pipe,
}

#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Heater {
    /// `air` (default) or `pipe`.
    #[serde(default)]
    pub kind: HeaterKind,
    /// Air heater: power into the air. Pipe: the boiler's power into the water.
    pub max_power_w: f64,
    /// The pipe rail, required with `kind = "pipe"`.
    pub pipe: Option<PipeRail>,
}

/// A hot-water heating rail (ARCHITECTURE §2.1): steel tubes filled with
/// water, laid along the floor. Its heat exchange is linearised around an
/// operating point (the secant through zero of the nonlinear laws at
/// `operating_pipe_c` against `operating_air_c`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PipeRail {
    pub outer_diameter_m: f64,
    pub wall_thickness_m: f64,
    /// Metres of tube per m² of floor.
    pub length_per_floor_m2: f64,
    pub water_density_kg_per_m3: f64,
    pub water_specific_heat_j_per_kgk: f64,
    pub steel_density_kg_per_m3: f64,
    pub steel_specific_heat_j_per_kgk: f64,
    /// Long-wave emissivity of the painted tube.
    pub emissivity: f64,
    /// Long-wave emissivity of what the tube sees (canopy, floor, cover).
    pub receiver_emissivity: f64,
    /// Of the tube's long-wave exchange, the share to the canopy (lumped
    /// with the air node), to the floor and to the cover (roof and walls, by area).
    pub radiation_to_air_fraction: f64,
    pub radiation_to_floor_fraction: f64,
    pub radiation_to_cover_fraction: f64,
    /// Linearisation point: water and air temperatures [°C].
    pub operating_pipe_c: f64,
    pub operating_air_c: f64,
    /// The boiler's high limit: the water never exceeds it [°C].
    pub max_water_c: f64,
    /// Design condition the rail must carry at `max_water_c` in steady state:
    /// this air temperature at this outside temperature, no sun [°C].
    pub design_air_c: f64,
    pub design_outside_c: f64,
    /// Every conductance of the rail (convection and radiation) is the
    /// laws' value at the operating point times this [1]; 1 unless
    /// identified from a log (`ddrmpc-train identify`, `pipe_heat_transfer`).
    #[serde(default = "unit_factor")]
    pub heat_transfer_factor: f64,
    /// The rail's heat capacity is the tube's water and steel times this
    /// [1] (more: the circuit's water outside the rail, headers, boiler);
    /// 1 unless identified from a log (`pipe_capacity`).
    #[serde(default = "unit_factor")]
    pub capacity_factor: f64,
}

fn unit_factor() -> f64 {
    1.0
}

/// Natural convection of a horizontal heating pipe to air, De Zwart (1996)
/// as used by Vanthoor (2011): 1.99 |ΔT|^0.32 W per m² of tube surface and K.
pub const PIPE_CONVECTION_COEFF: f64 = 1.99;
pub const PIPE_CONVECTION_EXPONENT: f64 = 0.32;
/// Stefan–Boltzmann constant [W/m²K⁴].
pub const STEFAN_BOLTZMANN: f64 = 5.670_374_419e-8;

impl PipeRail {
    /// Tube surface per m² of floor [m²/m²]: π φ l.
    pub fn surface_per_floor_m2(&self) -> f64 {
        std::f64::consts::PI * self.outer_diameter_m * self.length_per_floor_m2
    }

    /// Heat capacity of the tube's water and steel per m² of floor [J/K per
    /// m²] (the model's is this times [`PipeRail::capacity_factor`]).
    pub fn capacity_per_floor_m2(&self) -> f64 {
        let outer = self.outer_diameter_m;
        let inner = outer - 2.0 * self.wall_thickness_m;
        let quarter_pi = std::f64::consts::FRAC_PI_4;
        let water = quarter_pi * inner * inner * self.water_density_kg_per_m3 * self.water_specific_heat_j_per_kgk;
        let steel = quarter_pi
            * (outer * outer - inner * inner)
            * self.steel_density_kg_per_m3
            * self.steel_specific_heat_j_per_kgk;
        (water + steel) * self.length_per_floor_m2
    }

    /// Convective coefficient at the operating point [W/m²K of tube surface]:
    /// the secant 1.99 ΔT^0.32 (De Zwart 1996).
    pub fn convection_w_per_m2k(&self) -> f64 {
        let dt = (self.operating_pipe_c - self.operating_air_c).abs();
        PIPE_CONVECTION_COEFF * dt.powf(PIPE_CONVECTION_EXPONENT)
    }

    /// Radiative coefficient at the operating point [W/m²K of tube surface]:
    /// ε_p ε_r σ (T_p² + T_a²)(T_p + T_a), the secant of ε_p ε_r σ (T_p⁴ − T_a⁴).
    pub fn radiation_w_per_m2k(&self) -> f64 {
        let tp = self.operating_pipe_c + 273.15;
        let ta = self.operating_air_c + 273.15;
        self.emissivity * self.receiver_emissivity * STEFAN_BOLTZMANN * (tp * tp + ta * ta) * (tp + ta)
    }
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

/// A spec as read from its file, with the file's record (for the artifact's provenance).
#[derive(Debug, Clone, PartialEq)]
pub struct SpecFile {
    pub spec: GreenhouseSpec,
    pub file: crate::formats::FileRecord,
}

impl SpecFile {
    /// Read the file once and validate the spec; errors name the file and the key.
    pub fn read(path: &Path) -> Result<SpecFile, SpecError> {
        let read_error = |source| SpecError::Read {
            path: path.to_path_buf(),
            source,
        };
        let bytes = std::fs::read(path).map_err(read_error)?;
        let text = std::str::from_utf8(&bytes)
            .map_err(|e| read_error(std::io::Error::new(std::io::ErrorKind::InvalidData, e)))?;
        Ok(SpecFile {
            spec: GreenhouseSpec::parse(text, &path.display().to_string())?,
            file: crate::formats::FileRecord::of(path, &bytes),
        })
    }
}

impl GreenhouseSpec {
    /// Read and validate a spec file; errors name the file and the key.
    pub fn load(path: &Path) -> Result<GreenhouseSpec, SpecError> {
        Ok(SpecFile::read(path)?.spec)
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

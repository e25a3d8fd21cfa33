//! The physical parameters identification can move, how each is read from
//! and written into a [`GreenhouseSpec`], and the unconstrained coordinate
//! the optimiser works in.
//!
//! | parameter | spec keys written | value | coordinate |
//! |---|---|---|---|
//! | `envelope_ua` | every film coefficient and layer conductivity of roof and walls, and `infiltration.air_changes_per_h`, all scaled by one factor | UA [W/K] | ln UA |
//! | `air_capacity` | `air.internal_mass_multiplier` | C_air [J/K] | ln(C_air − ρcV) |
//! | `solar_transmittance` | `solar.transmittance` | τ | logit(τ / (1 − absorptance)) |
//! | `solar_to_air` | `solar.to_air_fraction` (`to_floor_fraction` = 1 − it) | φ_air | logit φ_air |
//! | `floor_capacity` | `density_kg_per_m3` of every floor layer, scaled by one factor | C_floor [J/K] | ln C_floor |
//! | `floor_film` | `elements.floor.inside_surface_w_per_m2k` | h [W/m²K] | ln h |
//! | `ground_resistance` | `ground.slab_to_ground_resistance_m2k_per_w` | R [m²K/W] | ln R |
//!
//! Why one envelope parameter: the roof and wall nodes have time constants of
//! minutes, so over an hour the cover is a conductance from the air to the
//! ambient in series with its films, exactly like infiltration. Hourly air
//! temperatures determine their sum (UA), not the split; scaling both by one
//! factor keeps the spec's split and moves UA, which is linear in the factor.

use crate::rc::{NodeResolution, RcNetwork};
use crate::spec::GreenhouseSpec;

/// One identifiable parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, clap::ValueEnum)]
pub enum Param {
    EnvelopeUa,
    AirCapacity,
    SolarTransmittance,
    SolarToAir,
    FloorCapacity,
    FloorFilm,
    GroundResistance,
}

/// Every parameter, in report order.
pub const ALL: [Param; 7] = [
    Param::EnvelopeUa,
    Param::AirCapacity,
    Param::SolarTransmittance,
    Param::SolarToAir,
    Param::FloorCapacity,
    Param::FloorFilm,
    Param::GroundResistance,
];

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn rho_c_v(spec: &GreenhouseSpec) -> f64 {
    spec.air.density_kg_per_m3 * spec.air.specific_heat_j_per_kgk * spec.geometry.volume_m3()
}

/// UA of the spec's one-node-per-element model [W/K] (cover plus infiltration).
pub fn envelope_ua_w_per_k(spec: &GreenhouseSpec) -> f64 {
    RcNetwork::build(spec, NodeResolution::PerElement).ua_w_per_k()
}

impl Param {
    /// The name used on the command line and in the spec's `[identification]` table.
    pub fn name(self) -> &'static str {
        match self {
            Param::EnvelopeUa => "envelope_ua",
            Param::AirCapacity => "air_capacity",
            Param::SolarTransmittance => "solar_transmittance",
            Param::SolarToAir => "solar_to_air",
            Param::FloorCapacity => "floor_capacity",
            Param::FloorFilm => "floor_film",
            Param::GroundResistance => "ground_resistance",
        }
    }

    pub fn from_name(name: &str) -> Option<Param> {
        ALL.into_iter().find(|p| p.name() == name)
    }

    pub fn unit(self) -> &'static str {
        match self {
            Param::EnvelopeUa => "W/K",
            Param::AirCapacity | Param::FloorCapacity => "J/K",
            Param::SolarTransmittance | Param::SolarToAir => "1",
            Param::FloorFilm => "W/m2K",
            Param::GroundResistance => "m2K/W",
        }
    }

    /// The spec keys the parameter writes.
    pub fn spec_keys(self) -> &'static str {
        match self {
            Param::EnvelopeUa => {
                "elements.{roof,walls}.{inside,outside}_surface_w_per_m2k, elements.{roof,walls}.layers[*].conductivity_w_per_mk, infiltration.air_changes_per_h (one factor)"
            }
            Param::AirCapacity => "air.internal_mass_multiplier",
            Param::SolarTransmittance => "solar.transmittance",
            Param::SolarToAir => "solar.to_air_fraction, solar.to_floor_fraction",
            Param::FloorCapacity => "elements.floor.layers[*].density_kg_per_m3 (one factor)",
            Param::FloorFilm => "elements.floor.inside_surface_w_per_m2k",
            Param::GroundResistance => "ground.slab_to_ground_resistance_m2k_per_w",
        }
    }

    /// The parameter's value in `spec`, in [`Param::unit`].
    pub fn value(self, spec: &GreenhouseSpec) -> f64 {
        match self {
            Param::EnvelopeUa => envelope_ua_w_per_k(spec),
            Param::AirCapacity => spec.air.internal_mass_multiplier * rho_c_v(spec),
            Param::SolarTransmittance => spec.solar.transmittance,
            Param::SolarToAir => spec.solar.to_air_fraction,
            Param::FloorCapacity => {
                let f = &spec.elements.floor;
                f.area_m2
                    * f.layers
                        .iter()
                        .map(|l| l.density_kg_per_m3 * l.specific_heat_j_per_kgk * l.thickness_m)
                        .sum::<f64>()
            }
            Param::FloorFilm => spec.elements.floor.inside_surface_w_per_m2k,
            Param::GroundResistance => spec.ground.slab_to_ground_resistance_m2k_per_w,
        }
    }

    /// Write `value` into `spec` (the keys of [`Param::spec_keys`]).
    pub fn set(self, spec: &mut GreenhouseSpec, value: f64) {
        match self {
            Param::EnvelopeUa => {
                let f = value / envelope_ua_w_per_k(spec);
                for e in [&mut spec.elements.roof, &mut spec.elements.walls] {
                    e.inside_surface_w_per_m2k *= f;
                    e.outside_surface_w_per_m2k *= f;
                    for l in &mut e.layers {
                        l.conductivity_w_per_mk *= f;
                    }
                }
                spec.infiltration.air_changes_per_h *= f;
            }
            Param::AirCapacity => spec.air.internal_mass_multiplier = value / rho_c_v(spec),
            Param::SolarTransmittance => spec.solar.transmittance = value,
            Param::SolarToAir => {
                spec.solar.to_air_fraction = value;
                spec.solar.to_floor_fraction = 1.0 - value;
            }
            Param::FloorCapacity => {
                let f = value / Param::FloorCapacity.value(spec);
                for l in &mut spec.elements.floor.layers {
                    l.density_kg_per_m3 *= f;
                }
            }
            Param::FloorFilm => spec.elements.floor.inside_surface_w_per_m2k = value,
            Param::GroundResistance => spec.ground.slab_to_ground_resistance_m2k_per_w = value,
        }
    }

    /// The unconstrained coordinate of `value` (for `spec`'s fixed figures).
    pub fn to_coordinate(self, spec: &GreenhouseSpec, value: f64) -> f64 {
        match self {
            Param::EnvelopeUa | Param::FloorCapacity | Param::FloorFilm | Param::GroundResistance => value.ln(),
            Param::AirCapacity => (value - rho_c_v(spec)).ln(),
            Param::SolarTransmittance => logit(value / (1.0 - spec.solar.absorptance)),
            Param::SolarToAir => logit(value),
        }
    }

    /// The value at coordinate `z`, and d value / d z there.
    pub fn from_coordinate(self, spec: &GreenhouseSpec, z: f64) -> (f64, f64) {
        match self {
            Param::EnvelopeUa | Param::FloorCapacity | Param::FloorFilm | Param::GroundResistance => (z.exp(), z.exp()),
            Param::AirCapacity => (rho_c_v(spec) + z.exp(), z.exp()),
            Param::SolarTransmittance => {
                let top = 1.0 - spec.solar.absorptance;
                let s = sigmoid(z);
                (top * s, top * s * (1.0 - s))
            }
            Param::SolarToAir => {
                let s = sigmoid(z);
                (s, s * (1.0 - s))
            }
        }
    }
}

/// `base` with each of `params` set from its coordinate in `z`.
pub fn spec_at(base: &GreenhouseSpec, params: &[Param], z: &[f64]) -> GreenhouseSpec {
    let mut spec = base.clone();
    for (p, &zi) in params.iter().zip(z) {
        let (v, _) = p.from_coordinate(&spec, zi);
        p.set(&mut spec, v);
    }
    spec
}

/// The coordinates of `spec`'s own values.
pub fn coordinates(spec: &GreenhouseSpec, params: &[Param]) -> Vec<f64> {
    params.iter().map(|p| p.to_coordinate(spec, p.value(spec))).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::spec::default_spec_path;

    fn spec() -> GreenhouseSpec {
        GreenhouseSpec::load(&default_spec_path()).unwrap()
    }

    #[test]
    fn hand_calculated_values_of_the_default_spec() {
        let s = spec();
        // UA by hand: each cover element A / (1/7.7 + 0.010/0.0612 + 1/25), infiltration ρcV·0.75/3600.
        let u = 1.0 / (1.0 / 7.7 + 0.010 / 0.0612 + 1.0 / 25.0);
        let ua = u * (520.0 + 424.0) + 1.2 * 1006.0 * 2080.0 * 0.75 / 3600.0;
        assert!((Param::EnvelopeUa.value(&s) - ua).abs() < 1e-9 * ua);
        assert!((Param::AirCapacity.value(&s) - 3.0 * 1.2 * 1006.0 * 2080.0).abs() < 1e-6);
        assert!((Param::FloorCapacity.value(&s) - 2300.0 * 880.0 * 0.15 * 520.0).abs() < 1e-3);
        assert_eq!(Param::SolarToAir.value(&s), 0.40);
        assert_eq!(Param::FloorFilm.value(&s), 5.0);
        assert_eq!(Param::GroundResistance.value(&s), 0.5);
    }

    #[test]
    fn set_then_value_round_trips_and_coordinates_invert() {
        let base = spec();
        let targets = [2500.0, 1.5e7, 0.7, 0.25, 2.0e8, 8.0, 0.9];
        let mut s = base.clone();
        for (p, v) in ALL.iter().zip(targets) {
            p.set(&mut s, v);
        }
        for (p, v) in ALL.iter().zip(targets) {
            assert!(
                (p.value(&s) - v).abs() < 1e-9 * v,
                "{}: {} vs {v}",
                p.name(),
                p.value(&s)
            );
            let z = p.to_coordinate(&s, v);
            let (back, d) = p.from_coordinate(&s, z);
            assert!((back - v).abs() < 1e-9 * v, "{}", p.name());
            // Derivative against a central difference.
            let h = 1e-6;
            let fd = (p.from_coordinate(&s, z + h).0 - p.from_coordinate(&s, z - h).0) / (2.0 * h);
            assert!((d - fd).abs() < 1e-6 * d.abs().max(1e-12), "{}: {d} vs {fd}", p.name());
        }
        // Only the keys of each parameter moved: UA scaling keeps the cover/infiltration split.
        let ach_ratio = s.infiltration.air_changes_per_h / base.infiltration.air_changes_per_h;
        let film_ratio = s.elements.roof.outside_surface_w_per_m2k / base.elements.roof.outside_surface_w_per_m2k;
        assert!((ach_ratio - film_ratio).abs() < 1e-12);
        assert!((ach_ratio - 2500.0 / Param::EnvelopeUa.value(&base)).abs() < 1e-12);
        assert_eq!(
            s.elements.floor.layers[0].thickness_m,
            base.elements.floor.layers[0].thickness_m
        );
        assert_eq!(s.solar.to_floor_fraction, 0.75);
        let again = spec_at(&base, &ALL, &coordinates(&base, &ALL));
        let m = again.air.internal_mass_multiplier;
        assert!((m - base.air.internal_mass_multiplier).abs() < 1e-12 * m, "{m}");
    }
}

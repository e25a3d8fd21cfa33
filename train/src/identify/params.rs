//! The physical parameters identification can move, how each is read from
//! and written into a [`GreenhouseSpec`], and the unconstrained coordinate
//! the optimiser works in.
//!
//! | parameter | spec keys written | value | coordinate |
//! |---|---|---|---|
//! | `envelope_ua` | every film coefficient and layer conductivity of roof and walls, and `infiltration.air_changes_per_h`, all scaled by one factor | UA [W/K] (without a pipe rail) | ln UA |
//! | `air_capacity` | `air.internal_mass_multiplier` | C_air [J/K] | ln(C_air − ρcV) |
//! | `solar_transmittance` | `solar.transmittance` | τ | logit(τ / (1 − absorptance)) |
//! | `solar_to_air` | `solar.to_air_fraction` (`to_floor_fraction` = 1 − it) | φ_air | logit φ_air |
//! | `floor_capacity` | `density_kg_per_m3` of every floor layer, scaled by one factor | C_floor [J/K] | ln C_floor |
//! | `floor_film` | `elements.floor.inside_surface_w_per_m2k` | h [W/m²K] | ln h |
//! | `ground_resistance` | `ground.slab_to_ground_resistance_m2k_per_w` | R [m²K/W] | ln R |
//! | `pipe_heat_transfer` | `heater.pipe.heat_transfer_factor` | G_pipe [W/K] | ln G_pipe |
//! | `pipe_capacity` | `heater.pipe.capacity_factor` | C_pipe [J/K] | ln C_pipe |
//!
//! Why one envelope parameter: the roof and wall nodes have time constants of
//! minutes, so over an hour the cover is a conductance from the air to the
//! ambient in series with its films, exactly like infiltration. Hourly air
//! temperatures determine their sum (UA), not the split; scaling both by one
//! factor keeps the spec's split and moves UA, which is linear in the factor.
//!
//! The pipe rail (pipe-heated specs only, [`Param::applies`]). G_pipe is the
//! sum of the rail's conductances, convection to the air and radiation to
//! canopy, floor and cover: one factor scales them all and keeps the split
//! of the spec's view factors, for the reason of the envelope's: hourly air
//! and water temperatures see how much heat leaves the water per kelvin,
//! hardly where it lands (the floor's and the cover's share reach the air
//! within the hour too). The factor stands for what the linearised laws get
//! wrong: De Zwart's coefficient, the paint's emissivity, the crop around
//! the rail. C_pipe is the water and steel of the tube times a factor; more
//! than the tube holds is the circuit's water outside the greenhouse
//! (mains, headers, the boiler). Both keys default to 1, the spec's laws.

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
    PipeHeatTransfer,
    PipeCapacity,
}

/// Every parameter, in report order.
pub const ALL: [Param; 9] = [
    Param::EnvelopeUa,
    Param::AirCapacity,
    Param::SolarTransmittance,
    Param::SolarToAir,
    Param::FloorCapacity,
    Param::FloorFilm,
    Param::GroundResistance,
    Param::PipeHeatTransfer,
    Param::PipeCapacity,
];

/// The pipe rail's parameters, fitted by default on a pipe-heated spec.
pub const PIPE_PARAMS: [Param; 2] = [Param::PipeHeatTransfer, Param::PipeCapacity];

fn logit(p: f64) -> f64 {
    (p / (1.0 - p)).ln()
}

fn sigmoid(x: f64) -> f64 {
    1.0 / (1.0 + (-x).exp())
}

fn rho_c_v(spec: &GreenhouseSpec) -> f64 {
    spec.air.density_kg_per_m3 * spec.air.specific_heat_j_per_kgk * spec.geometry.volume_m3()
}

/// UA of the spec's one-node-per-element model [W/K] (cover plus
/// infiltration). A pipe rail is left out: it is a heater, not envelope,
/// and with it UA would count the path from the air through the water to
/// the cover and move with the rail's own parameters.
pub fn envelope_ua_w_per_k(spec: &GreenhouseSpec) -> f64 {
    if spec.heater.pipe.is_none() {
        return RcNetwork::build(spec, NodeResolution::PerElement).ua_w_per_k();
    }
    let mut house = spec.clone();
    house.heater.kind = crate::spec::HeaterKind::Air;
    house.heater.pipe = None;
    RcNetwork::build(&house, NodeResolution::PerElement).ua_w_per_k()
}

/// The rail's conductance and capacity at factor 1 (the laws' and the tube's) [W/K], [J/K].
fn pipe_unit_values(spec: &GreenhouseSpec) -> Option<(f64, f64)> {
    let p = spec.heater.pipe.as_ref()?;
    let floor_m2 = spec.elements.floor.area_m2;
    let g = (p.convection_w_per_m2k() + p.radiation_w_per_m2k()) * p.surface_per_floor_m2() * floor_m2;
    Some((g, p.capacity_per_floor_m2() * floor_m2))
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
            Param::PipeHeatTransfer => "pipe_heat_transfer",
            Param::PipeCapacity => "pipe_capacity",
        }
    }

    pub fn from_name(name: &str) -> Option<Param> {
        ALL.into_iter().find(|p| p.name() == name)
    }

    /// Whether `spec` has what the parameter describes (the pipe
    /// parameters need a pipe rail; the others apply to every spec).
    pub fn applies(self, spec: &GreenhouseSpec) -> bool {
        !PIPE_PARAMS.contains(&self) || spec.heater.pipe.is_some()
    }

    pub fn unit(self) -> &'static str {
        match self {
            Param::EnvelopeUa => "W/K",
            Param::AirCapacity | Param::FloorCapacity | Param::PipeCapacity => "J/K",
            Param::SolarTransmittance | Param::SolarToAir => "1",
            Param::FloorFilm => "W/m2K",
            Param::GroundResistance => "m2K/W",
            Param::PipeHeatTransfer => "W/K",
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
            Param::PipeHeatTransfer => "heater.pipe.heat_transfer_factor",
            Param::PipeCapacity => "heater.pipe.capacity_factor",
        }
    }

    /// The parameter's value in `spec`, in [`Param::unit`] (NaN where it
    /// does not [apply](Param::applies)).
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
            Param::PipeHeatTransfer => match (pipe_unit_values(spec), &spec.heater.pipe) {
                (Some((g, _)), Some(p)) => g * p.heat_transfer_factor,
                _ => f64::NAN,
            },
            Param::PipeCapacity => match (pipe_unit_values(spec), &spec.heater.pipe) {
                (Some((_, c)), Some(p)) => c * p.capacity_factor,
                _ => f64::NAN,
            },
        }
    }

    /// Write `value` into `spec` (the keys of [`Param::spec_keys`]; nothing
    /// where the parameter does not apply).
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
            Param::PipeHeatTransfer | Param::PipeCapacity => {
                let Some((g, c)) = pipe_unit_values(spec) else { return };
                let Some(p) = spec.heater.pipe.as_mut() else { return };
                if self == Param::PipeHeatTransfer {
                    p.heat_transfer_factor = value / g;
                } else {
                    p.capacity_factor = value / c;
                }
            }
        }
    }

    /// The unconstrained coordinate of `value` (for `spec`'s fixed figures).
    pub fn to_coordinate(self, spec: &GreenhouseSpec, value: f64) -> f64 {
        match self {
            Param::EnvelopeUa
            | Param::FloorCapacity
            | Param::FloorFilm
            | Param::GroundResistance
            | Param::PipeHeatTransfer
            | Param::PipeCapacity => value.ln(),
            Param::AirCapacity => (value - rho_c_v(spec)).ln(),
            Param::SolarTransmittance => logit(value / (1.0 - spec.solar.absorptance)),
            Param::SolarToAir => logit(value),
        }
    }

    /// The value at coordinate `z`, and d value / d z there.
    pub fn from_coordinate(self, spec: &GreenhouseSpec, z: f64) -> (f64, f64) {
        match self {
            Param::EnvelopeUa
            | Param::FloorCapacity
            | Param::FloorFilm
            | Param::GroundResistance
            | Param::PipeHeatTransfer
            | Param::PipeCapacity => (z.exp(), z.exp()),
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

    /// The parameters of an air-heated spec.
    const DEFAULT: [Param; 7] = [
        Param::EnvelopeUa,
        Param::AirCapacity,
        Param::SolarTransmittance,
        Param::SolarToAir,
        Param::FloorCapacity,
        Param::FloorFilm,
        Param::GroundResistance,
    ];

    #[test]
    fn the_pipe_parameters_by_hand_and_their_factors() {
        let path = default_spec_path().with_file_name("greenhouse-pipes.toml");
        let base = GreenhouseSpec::load(&path).unwrap();
        let net = RcNetwork::build(&base, NodeResolution::PerElement);
        let node = net.pipe_node().unwrap();
        // G_pipe is the sum of the rail's links, C_pipe its node's capacity.
        let g: f64 = net
            .links
            .iter()
            .filter(|l| l.from == node)
            .map(|l| l.conductance_w_per_k)
            .sum();
        let g_value = Param::PipeHeatTransfer.value(&base);
        assert!((g_value - g).abs() < 1e-9 * g, "{g_value} vs {g}");
        let c_value = Param::PipeCapacity.value(&base);
        assert!((c_value - net.capacities_j_per_k[node]).abs() < 1e-9 * c_value);
        assert!(PIPE_PARAMS.iter().all(|p| p.applies(&base)));
        let mut s = base.clone();
        Param::PipeHeatTransfer.set(&mut s, 0.85 * g);
        Param::PipeCapacity.set(&mut s, 1.2 * c_value);
        let p = s.heater.pipe.as_ref().unwrap();
        assert!((p.heat_transfer_factor - 0.85).abs() < 1e-12 && (p.capacity_factor - 1.2).abs() < 1e-12);
        // The network follows: every link of the rail × 0.85 (the split kept), its capacity × 1.2.
        let scaled = RcNetwork::build(&s, NodeResolution::PerElement);
        for (a, b) in net.links.iter().zip(&scaled.links) {
            let f = if a.from == node { 0.85 } else { 1.0 };
            assert!((b.conductance_w_per_k - f * a.conductance_w_per_k).abs() < 1e-9 * a.conductance_w_per_k);
        }
        let c1 = scaled.capacities_j_per_k[node];
        assert!((c1 - 1.2 * net.capacities_j_per_k[node]).abs() < 1e-9 * c1);
        // The rail is no part of the envelope: UA does not move with it.
        assert_eq!(Param::EnvelopeUa.value(&s), Param::EnvelopeUa.value(&base));
        let z = coordinates(&s, &PIPE_PARAMS);
        assert!((z[0] - (0.85 * g).ln()).abs() < 1e-12);
        let back = spec_at(&base, &PIPE_PARAMS, &z);
        let q = back.heater.pipe.as_ref().unwrap();
        assert!((q.heat_transfer_factor - 0.85).abs() < 1e-12 && (q.capacity_factor - 1.2).abs() < 1e-12);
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
        // The pipe parameters do not apply to an air-heated spec and leave it alone.
        for p in PIPE_PARAMS {
            assert!(!p.applies(&s) && p.value(&s).is_nan());
            let before = s.clone();
            p.set(&mut s, 1.0);
            assert_eq!(s, before);
        }
        let again = spec_at(&base, &DEFAULT, &coordinates(&base, &DEFAULT));
        let m = again.air.internal_mass_multiplier;
        assert!((m - base.air.internal_mass_multiplier).abs() < 1e-12 * m, "{m}");
    }
}

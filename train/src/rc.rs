//! The greenhouse RC network: C ẋ = K x + E_u u + E_v v (ARCHITECTURE §2.2).
//!
//! Elements become chains of nodes. By default each element is one node
//! (states `air`, `floor`, `roof`, `wall`); [`NodeResolution::PerLayer`]
//! splits every layer into n slices, as BRCM does, for a finer plant model.
//! A node sits at the thermal centre of its slice, so conductances are series
//! resistances of half-slices and surface films. The air node couples to
//! ambient through infiltration (ρ c V · ACH / 3600) and carries the heater;
//! the floor's bottom node couples to the ground through the slab-to-ground
//! resistance.
//!
//! Inputs, in the column order of E and B_c: heating u [W], solar GHI
//! [W/m²], ambient [°C], ground [°C].

use std::num::NonZeroUsize;

use crate::spec::{Elements, GreenhouseSpec, HeaterKind, Layer, PipeRail};

/// Name of the pipe-water node of a pipe-heated greenhouse.
pub const PIPE_NODE: &str = "pipe";

/// Column names of E and B_c.
pub const INPUTS: [&str; 4] = ["heating", "solar", "ambient", "ground"];
pub const IN_HEATING: usize = 0;
pub const IN_SOLAR: usize = 1;
pub const IN_AMBIENT: usize = 2;
pub const IN_GROUND: usize = 3;

/// How finely elements are split into nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NodeResolution {
    /// One node per element: all its layers lumped (the controller model).
    #[default]
    PerElement,
    /// n nodes per layer (a plant model).
    PerLayer(NonZeroUsize),
}

/// What a node exchanges heat with through a [`Link`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Endpoint {
    Node(usize),
    Ambient,
    Ground,
}

/// A thermal conductance between node `from` and `to` [W/K].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    pub from: usize,
    pub to: Endpoint,
    pub conductance_w_per_k: f64,
}

/// The network as built: capacities, conductances and sources. `K`, `E` and
/// the continuous model are derived from it.
#[derive(Debug, Clone, PartialEq)]
pub struct RcNetwork {
    /// State names, air first, then floor, roof, wall nodes (inside first).
    pub states: Vec<String>,
    /// [J/K].
    pub capacities_j_per_k: Vec<f64>,
    pub links: Vec<Link>,
    /// Heat into each node per W of heating [W/W].
    pub heater_share: Vec<f64>,
    /// Heat into each node per W/m² of GHI [W per W/m²].
    pub solar_gain_m2: Vec<f64>,
    /// Range of state indices of the roof and wall nodes (the cover).
    pub cover_nodes: std::ops::Range<usize>,
}

/// ẋ = A_c x + B_c [u; solar; ambient; ground], and the energy-balance form it came from.
#[derive(Debug, Clone, PartialEq)]
pub struct ContinuousModel {
    pub states: Vec<String>,
    pub inputs: Vec<String>,
    /// C, [J/K].
    pub capacities_j_per_k: Vec<f64>,
    /// K [W/K], n × n.
    pub k: Vec<Vec<f64>>,
    /// E = [E_u E_v], n × 4, [W per input unit].
    pub e: Vec<Vec<f64>>,
    /// A_c = C⁻¹ K [1/s].
    pub a_c: Vec<Vec<f64>>,
    /// B_c = C⁻¹ E [K/s per input unit].
    pub b_c: Vec<Vec<f64>>,
}

/// One node of a chain: capacity per m² and the half-resistances either side [m²K/W].
struct Slice {
    capacity_j_per_m2k: f64,
    r_inner_m2k_per_w: f64,
    r_outer_m2k_per_w: f64,
}

fn slices(layers: &[Layer], resolution: NodeResolution) -> Vec<Slice> {
    match resolution {
        NodeResolution::PerElement => {
            let r: f64 = layers.iter().map(|l| l.thickness_m / l.conductivity_w_per_mk).sum();
            let c: f64 = layers
                .iter()
                .map(|l| l.density_kg_per_m3 * l.specific_heat_j_per_kgk * l.thickness_m)
                .sum();
            vec![Slice {
                capacity_j_per_m2k: c,
                r_inner_m2k_per_w: r / 2.0,
                r_outer_m2k_per_w: r / 2.0,
            }]
        }
        NodeResolution::PerLayer(n) => {
            let n = n.get();
            let mut out = Vec::with_capacity(layers.len() * n);
            for l in layers {
                let d = l.thickness_m / n as f64;
                let half_r = d / l.conductivity_w_per_mk / 2.0;
                for _ in 0..n {
                    out.push(Slice {
                        capacity_j_per_m2k: l.density_kg_per_m3 * l.specific_heat_j_per_kgk * d,
                        r_inner_m2k_per_w: half_r,
                        r_outer_m2k_per_w: half_r,
                    });
                }
            }
            out
        }
    }
}

struct Builder {
    net: RcNetwork,
}

impl Builder {
    /// Adds a chain from the air node (inside film `r_in`) to `outside`
    /// (outer resistance `r_out`); returns the chain's state indices.
    fn chain(
        &mut self,
        name: &str,
        area_m2: f64,
        slices: &[Slice],
        r_in: f64,
        r_out: f64,
        outside: Endpoint,
    ) -> std::ops::Range<usize> {
        let first = self.net.states.len();
        for (i, s) in slices.iter().enumerate() {
            let idx = first + i;
            self.net.states.push(if slices.len() == 1 {
                name.to_string()
            } else {
                format!("{name}_{}", i + 1)
            });
            self.net.capacities_j_per_k.push(s.capacity_j_per_m2k * area_m2);
            self.net.heater_share.push(0.0);
            self.net.solar_gain_m2.push(0.0);
            let (from, r) = if i == 0 {
                (AIR, r_in + s.r_inner_m2k_per_w)
            } else {
                (idx - 1, slices[i - 1].r_outer_m2k_per_w + s.r_inner_m2k_per_w)
            };
            self.net.links.push(Link {
                from,
                to: Endpoint::Node(idx),
                conductance_w_per_k: area_m2 / r,
            });
        }
        let last = first + slices.len() - 1;
        let r = slices[slices.len() - 1].r_outer_m2k_per_w + r_out;
        self.net.links.push(Link {
            from: last,
            to: outside,
            conductance_w_per_k: area_m2 / r,
        });
        first..last + 1
    }
}

/// Index of the air node.
pub const AIR: usize = 0;

impl RcNetwork {
    /// Build the network of a validated spec.
    pub fn build(spec: &GreenhouseSpec, resolution: NodeResolution) -> RcNetwork {
        let air = &spec.air;
        let rho_c_v = air.density_kg_per_m3 * air.specific_heat_j_per_kgk * spec.geometry.volume_m3();
        let mut b = Builder {
            net: RcNetwork {
                states: vec!["air".to_string()],
                capacities_j_per_k: vec![air.internal_mass_multiplier * rho_c_v],
                links: vec![Link {
                    from: AIR,
                    to: Endpoint::Ambient,
                    // Infiltration exchanges the air only, not the lumped internal mass.
                    conductance_w_per_k: rho_c_v * spec.infiltration.air_changes_per_h / 3600.0,
                }],
                heater_share: vec![1.0],
                solar_gain_m2: vec![0.0],
                cover_nodes: 0..0,
            },
        };
        let e = &spec.elements;
        let floor = b.chain(
            "floor",
            e.floor.area_m2,
            &slices(&e.floor.layers, resolution),
            1.0 / e.floor.inside_surface_w_per_m2k,
            spec.ground.slab_to_ground_resistance_m2k_per_w,
            Endpoint::Ground,
        );
        let roof = b.chain(
            "roof",
            e.roof.area_m2,
            &slices(&e.roof.layers, resolution),
            1.0 / e.roof.inside_surface_w_per_m2k,
            1.0 / e.roof.outside_surface_w_per_m2k,
            Endpoint::Ambient,
        );
        let wall = b.chain(
            "wall",
            e.walls.area_m2,
            &slices(&e.walls.layers, resolution),
            1.0 / e.walls.inside_surface_w_per_m2k,
            1.0 / e.walls.outside_surface_w_per_m2k,
            Endpoint::Ambient,
        );
        let mut net = b.net;
        net.cover_nodes = roof.start..wall.end;
        if let (HeaterKind::Pipe, Some(pipe)) = (spec.heater.kind, &spec.heater.pipe) {
            net.add_pipe(pipe, e, floor.start, roof.start, wall.start);
        }

        let s = &spec.solar;
        let intercepted_m2 = spec.geometry.footprint_m2();
        net.solar_gain_m2[AIR] = intercepted_m2 * s.transmittance * s.to_air_fraction;
        // Transmitted light lands on the floor surface, i.e. its top node.
        net.solar_gain_m2[floor.start] = intercepted_m2 * s.transmittance * s.to_floor_fraction;
        // The sheet absorbs through its thickness: share by heat capacity.
        let roof_c: f64 = net.capacities_j_per_k[roof.clone()].iter().sum();
        for i in roof {
            net.solar_gain_m2[i] = intercepted_m2 * s.absorptance * net.capacities_j_per_k[i] / roof_c;
        }
        net
    }

    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// The pipe rail as the last node: water and steel capacity over the
    /// floor area (times the spec's `capacity_factor`; every conductance
    /// times its `heat_transfer_factor`), convection and the canopy's share of radiation to the
    /// air node, radiation to the top node of the floor and to the inner
    /// nodes of roof and walls (by area); the boiler heats this node only.
    fn add_pipe(&mut self, pipe: &PipeRail, e: &Elements, floor_top: usize, roof_in: usize, wall_in: usize) {
        let floor_m2 = e.floor.area_m2;
        let surface_m2 = pipe.surface_per_floor_m2() * floor_m2;
        let conv = pipe.convection_w_per_m2k() * surface_m2 * pipe.heat_transfer_factor;
        let rad = pipe.radiation_w_per_m2k() * surface_m2 * pipe.heat_transfer_factor;
        let idx = self.states.len();
        self.states.push(PIPE_NODE.to_string());
        self.capacities_j_per_k
            .push(pipe.capacity_per_floor_m2() * floor_m2 * pipe.capacity_factor);
        self.heater_share.iter_mut().for_each(|s| *s = 0.0);
        self.heater_share.push(1.0);
        self.solar_gain_m2.push(0.0);
        let cover_m2 = e.roof.area_m2 + e.walls.area_m2;
        for (to, g) in [
            (AIR, conv + rad * pipe.radiation_to_air_fraction),
            (floor_top, rad * pipe.radiation_to_floor_fraction),
            (
                roof_in,
                rad * pipe.radiation_to_cover_fraction * e.roof.area_m2 / cover_m2,
            ),
            (
                wall_in,
                rad * pipe.radiation_to_cover_fraction * e.walls.area_m2 / cover_m2,
            ),
        ] {
            if g > 0.0 {
                self.links.push(Link {
                    from: idx,
                    to: Endpoint::Node(to),
                    conductance_w_per_k: g,
                });
            }
        }
    }

    /// Index of the pipe-water node, if the greenhouse has one.
    pub fn pipe_node(&self) -> Option<usize> {
        self.states.iter().position(|s| s == PIPE_NODE)
    }

    /// C ẋ = K x + E [u; solar; ambient; ground], then A_c = C⁻¹K, B_c = C⁻¹E.
    pub fn continuous(&self) -> ContinuousModel {
        let n = self.n_states();
        let mut k = vec![vec![0.0; n]; n];
        let mut e = vec![vec![0.0; 4]; n];
        for link in &self.links {
            let (i, g) = (link.from, link.conductance_w_per_k);
            k[i][i] -= g;
            match link.to {
                Endpoint::Node(j) => {
                    k[j][j] -= g;
                    k[i][j] += g;
                    k[j][i] += g;
                }
                Endpoint::Ambient => e[i][IN_AMBIENT] += g,
                Endpoint::Ground => e[i][IN_GROUND] += g,
            }
        }
        for (i, row) in e.iter_mut().enumerate() {
            row[IN_HEATING] = self.heater_share[i];
            row[IN_SOLAR] = self.solar_gain_m2[i];
        }
        let c = &self.capacities_j_per_k;
        let a_c = (0..n).map(|i| k[i].iter().map(|v| v / c[i]).collect()).collect();
        let b_c = (0..n).map(|i| e[i].iter().map(|v| v / c[i]).collect()).collect();
        ContinuousModel {
            states: self.states.clone(),
            inputs: INPUTS.iter().map(|s| s.to_string()).collect(),
            capacities_j_per_k: c.clone(),
            k,
            e,
            a_c,
            b_c,
        }
    }

    /// Total conductance seen by each node divided into its capacity:
    /// τ_i = C_i / Σ_j G_ij = −1 / A_c[i][i] [s].
    pub fn node_time_constants_s(&self) -> Vec<f64> {
        let mut g_sum = vec![0.0; self.n_states()];
        for link in &self.links {
            g_sum[link.from] += link.conductance_w_per_k;
            if let Endpoint::Node(j) = link.to {
                g_sum[j] += link.conductance_w_per_k;
            }
        }
        self.capacities_j_per_k.iter().zip(&g_sum).map(|(c, g)| c / g).collect()
    }

    /// Envelope conductance UA [W/K]: the steady heat leaving the air node
    /// per kelvin of air-to-ambient difference, with the ground held at the
    /// air temperature (so the floor carries nothing) and no sun. For the
    /// one-node-per-element model this is Σ_cover A / (R_si + R_layers + R_se)
    /// plus infiltration ρ c V · ACH / 3600.
    pub fn ua_w_per_k(&self) -> f64 {
        let n = self.n_states();
        let m = self.continuous();
        // Air fixed at 1 K, ambient 0 K, ground 1 K: solve K_oo x_o = −(K_oa + E_o,ground).
        let others: Vec<usize> = (1..n).collect();
        let k_oo: Vec<Vec<f64>> = others
            .iter()
            .map(|&i| others.iter().map(|&j| m.k[i][j]).collect())
            .collect();
        let rhs: Vec<f64> = others.iter().map(|&i| -(m.k[i][AIR] + m.e[i][IN_GROUND])).collect();
        let x_o = solve_dense(k_oo, rhs);
        let into_air: f64 =
            m.k[AIR][AIR] + others.iter().zip(&x_o).map(|(&j, x)| m.k[AIR][j] * x).sum::<f64>() + m.e[AIR][IN_GROUND];
        -into_air
    }
}

impl ContinuousModel {
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// Steady state of C ẋ = K x + E w for constant inputs w = (heating, solar, ambient, ground):
    /// x = −K⁻¹ E w.
    pub fn steady_state(&self, inputs: &[f64; 4]) -> Vec<f64> {
        let rhs = self
            .e
            .iter()
            .map(|row| -row.iter().zip(inputs).map(|(e, w)| e * w).sum::<f64>())
            .collect();
        solve_dense(self.k.clone(), rhs)
    }

    /// The constant heating power [W] that holds the air at `air_c` in steady state.
    pub fn steady_heating_w(&self, air_c: f64, solar_w_m2: f64, ambient_c: f64, ground_c: f64) -> f64 {
        // The air temperature is affine in u: air(u) = air(0) + u · ∂air/∂u.
        let free = self.steady_state(&[0.0, solar_w_m2, ambient_c, ground_c])[AIR];
        let per_w = self.steady_state(&[1.0, 0.0, 0.0, 0.0])[AIR];
        (air_c - free) / per_w
    }
}

/// Gaussian elimination with partial pivoting for the small, well-conditioned
/// (diagonally dominant) conductance blocks of the network.
#[allow(clippy::needless_range_loop)] // elimination reads rows r and col of the same matrix
fn solve_dense(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for col in 0..n {
        let p = (col..n)
            .max_by(|&i, &j| a[i][col].abs().total_cmp(&a[j][col].abs()))
            .unwrap_or(col);
        a.swap(col, p);
        b.swap(col, p);
        for r in col + 1..n {
            let f = a[r][col] / a[col][col];
            if f != 0.0 {
                for c in col..n {
                    a[r][c] -= f * a[col][c];
                }
                b[r] -= f * b[col];
            }
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|c| a[r][c] * x[c]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    x
}

#[cfg(test)]
#[allow(clippy::needless_range_loop)] // index loops mirror the matrix formulas
mod tests {
    use super::*;
    use crate::spec::default_spec_path;

    fn spec() -> GreenhouseSpec {
        GreenhouseSpec::load(&default_spec_path()).unwrap()
    }

    #[test]
    fn default_model_has_four_states_in_order() {
        let net = RcNetwork::build(&spec(), NodeResolution::PerElement);
        assert_eq!(net.states, ["air", "floor", "roof", "wall"]);
        let one = RcNetwork::build(&spec(), NodeResolution::PerLayer(NonZeroUsize::new(1).unwrap()));
        assert_eq!(
            one, net,
            "one node per layer of single-layer elements is the per-element model"
        );
    }

    #[test]
    fn finer_model_names_nodes_from_inside() {
        let net = RcNetwork::build(&spec(), NodeResolution::PerLayer(NonZeroUsize::new(3).unwrap()));
        assert_eq!(
            net.states,
            ["air", "floor_1", "floor_2", "floor_3", "roof_1", "roof_2", "roof_3", "wall_1", "wall_2", "wall_3"]
        );
        assert_eq!(net.cover_nodes, 4..10);
        // Capacities do not depend on the resolution.
        let coarse = RcNetwork::build(&spec(), NodeResolution::PerElement);
        let sum = |net: &RcNetwork, r: std::ops::Range<usize>| -> f64 { net.capacities_j_per_k[r].iter().sum() };
        assert!((sum(&net, 1..4) - coarse.capacities_j_per_k[1]).abs() < 1e-6 * coarse.capacities_j_per_k[1]);
        assert!((sum(&net, 4..7) - coarse.capacities_j_per_k[2]).abs() < 1e-9 * coarse.capacities_j_per_k[2]);
        let solar_total: f64 = net.solar_gain_m2.iter().sum();
        let coarse_total: f64 = coarse.solar_gain_m2.iter().sum();
        assert!((solar_total - coarse_total).abs() < 1e-9 * coarse_total);
    }

    #[test]
    fn hand_calculated_capacities_and_conductances() {
        let net = RcNetwork::build(&spec(), NodeResolution::PerElement);
        // Air: 3 × 1.2 × 1006 × 2080; floor: 2300 × 880 × 0.15 × 520; roof: 1.7 × 1250 × 520.
        let c = &net.capacities_j_per_k;
        assert!((c[0] - 3.0 * 1.2 * 1006.0 * 2080.0).abs() < 1e-6);
        assert!((c[1] - 2300.0 * 880.0 * 0.15 * 520.0).abs() < 1e-3);
        assert!((c[2] - 1.7 * 1250.0 * 520.0).abs() < 1e-6);
        assert!((c[3] - 1.7 * 1250.0 * 424.0).abs() < 1e-6);
        let m = net.continuous();
        // Floor to ground: 520 / (0.15/1.4/2 + 0.5).
        let g_ground = 520.0 / (0.15 / 1.4 / 2.0 + 0.5);
        assert!((m.e[1][IN_GROUND] - g_ground).abs() < 1e-9 * g_ground);
        // Air to floor: 520 / (1/5 + 0.15/1.4/2).
        let g_af = 520.0 / (0.2 + 0.15 / 1.4 / 2.0);
        assert!((m.k[0][1] - g_af).abs() < 1e-9 * g_af);
        // Solar: 520 × 0.8 × (0.4 air, 0.6 floor), 520 × 0.05 roof.
        assert!((m.e[0][IN_SOLAR] - 166.4).abs() < 1e-9);
        assert!((m.e[1][IN_SOLAR] - 249.6).abs() < 1e-9);
        assert!((m.e[2][IN_SOLAR] - 26.0).abs() < 1e-9);
        assert_eq!(m.e[3][IN_SOLAR], 0.0);
        assert_eq!(m.e[0][IN_HEATING], 1.0);
        // K is symmetric and its rows plus boundary conductances sum to zero.
        for i in 0..4 {
            for j in 0..4 {
                assert_eq!(m.k[i][j], m.k[j][i]);
            }
            let row: f64 = m.k[i].iter().sum::<f64>() + m.e[i][IN_AMBIENT] + m.e[i][IN_GROUND];
            assert!(row.abs() < 1e-9 * m.k[i][i].abs());
        }
    }

    #[test]
    fn time_constants_are_minus_inverse_diagonal() {
        for res in [
            NodeResolution::PerElement,
            NodeResolution::PerLayer(NonZeroUsize::new(3).unwrap()),
        ] {
            let net = RcNetwork::build(&spec(), res);
            let m = net.continuous();
            for (i, tau) in net.node_time_constants_s().iter().enumerate() {
                assert!((tau + 1.0 / m.a_c[i][i]).abs() < 1e-9 * tau);
            }
        }
    }

    #[test]
    fn ua_does_not_depend_on_resolution() {
        let coarse = RcNetwork::build(&spec(), NodeResolution::PerElement).ua_w_per_k();
        let fine = RcNetwork::build(&spec(), NodeResolution::PerLayer(NonZeroUsize::new(4).unwrap())).ua_w_per_k();
        assert!((coarse - fine).abs() < 1e-9 * coarse, "{coarse} vs {fine}");
    }
}

//! `ddrmpc-train model`: build the greenhouse RC model from its spec and print
//! the exact hourly discretization, for people or (with `--json`) for tools.

use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context;
use serde::Serialize;

use crate::discretize::{greenhouse_model, spectral_radius, GreenhouseModel};
use crate::rc::NodeResolution;
use crate::spec::default_spec_path;

/// Steady-state design condition of ARCHITECTURE §6: 25 °C air, −5 °C ambient, no sun.
const DESIGN_AIR_C: f64 = 25.0;
const DESIGN_AMBIENT_C: f64 = -5.0;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Greenhouse spec [default: data/greenhouse.toml in the current
    /// directory, else in this checkout's workspace root].
    #[arg(long, value_name = "FILE")]
    pub spec: Option<PathBuf>,
    /// Split every layer into N nodes (a finer plant model); without it each
    /// element is one node (states air, floor, roof, wall).
    #[arg(long, value_name = "N")]
    pub nodes_per_layer: Option<NonZeroUsize>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
}

#[derive(Debug, Serialize)]
struct ModelReport<'a> {
    spec: String,
    states: &'a [String],
    disturbances: &'a [String],
    inputs: &'a [String],
    dt_s: f64,
    a: &'a [Vec<f64>],
    b_u: &'a [f64],
    b_v: &'a [Vec<f64>],
    b_w: &'a [Vec<f64>],
    w_order: [&'static str; 2],
    a_c: &'a [Vec<f64>],
    b_c: &'a [Vec<f64>],
    capacities_j_per_k: &'a [f64],
    node_time_constants_s: Vec<f64>,
    ua_w_per_k: f64,
    steady_heating_w: f64,
    steady_condition: SteadyCondition,
    spectral_radius: f64,
    u_max_w: f64,
    ground_c: f64,
    /// A pipe-heated greenhouse: the rail and its design check.
    pipe: Option<PipeReport>,
}

#[derive(Debug, Serialize)]
struct PipeReport {
    capacity_j_per_k: f64,
    /// Sum of the rail's conductances to air, floor and cover [W/K].
    conductance_w_per_k: f64,
    time_constant_s: f64,
    max_water_c: f64,
    design_air_c: f64,
    design_outside_c: f64,
    /// Steady boiler power holding the design air at the design outside temperature, no sun.
    design_load_w: f64,
    /// The water temperature that load needs.
    design_water_c: f64,
}

#[derive(Debug, Serialize)]
struct SteadyCondition {
    air_c: f64,
    ambient_c: f64,
    ground_c: f64,
    solar_w_m2: f64,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec_path = args.spec.unwrap_or_else(default_spec_path);
    let resolution = args
        .nodes_per_layer
        .map_or(NodeResolution::PerElement, NodeResolution::PerLayer);
    let model = greenhouse_model(&spec_path, resolution)
        .with_context(|| format!("building the greenhouse model from {}", spec_path.display()))?;
    let report = report(&model, spec_path.display().to_string())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print_text(&report);
    }
    Ok(ExitCode::SUCCESS)
}

fn report(model: &GreenhouseModel, spec: String) -> anyhow::Result<ModelReport<'_>> {
    let d = &model.discrete;
    let c = &model.continuous;
    let ground_c = model.spec.ground.temp_c;
    Ok(ModelReport {
        spec,
        states: &d.states,
        disturbances: &d.disturbances,
        inputs: &c.inputs,
        dt_s: d.dt_s,
        a: &d.a,
        b_u: &d.b_u,
        b_v: &d.b_v,
        b_w: &d.b_w,
        w_order: ["ambient", "solar"],
        a_c: &c.a_c,
        b_c: &c.b_c,
        capacities_j_per_k: &c.capacities_j_per_k,
        node_time_constants_s: model.network.node_time_constants_s(),
        ua_w_per_k: model.network.ua_w_per_k(),
        steady_heating_w: c.steady_heating_w(DESIGN_AIR_C, 0.0, DESIGN_AMBIENT_C, ground_c),
        steady_condition: SteadyCondition {
            air_c: DESIGN_AIR_C,
            ambient_c: DESIGN_AMBIENT_C,
            ground_c,
            solar_w_m2: 0.0,
        },
        spectral_radius: spectral_radius(&d.a)?,
        u_max_w: model.spec.heater.max_power_w,
        ground_c,
        pipe: pipe_report(model),
    })
}

fn pipe_report(model: &GreenhouseModel) -> Option<PipeReport> {
    let p = model.spec.heater.pipe.as_ref()?;
    let node = model.network.pipe_node()?;
    let c = &model.continuous;
    let ground = model.spec.ground.temp_c;
    let load = c.steady_heating_w(p.design_air_c, 0.0, p.design_outside_c, ground);
    Some(PipeReport {
        capacity_j_per_k: c.capacities_j_per_k[node],
        conductance_w_per_k: -c.k[node][node],
        time_constant_s: model.network.node_time_constants_s()[node],
        max_water_c: p.max_water_c,
        design_air_c: p.design_air_c,
        design_outside_c: p.design_outside_c,
        design_load_w: load,
        design_water_c: c.steady_state(&[load, 0.0, p.design_outside_c, ground])[node],
    })
}

fn print_matrix(title: &str, rows: &[String], cols: &[String], m: &[Vec<f64>]) {
    println!("{title}");
    print!("{:>10}", "");
    for c in cols {
        print!(" {c:>12}");
    }
    println!();
    for (name, row) in rows.iter().zip(m) {
        print!("{name:>10}");
        for v in row {
            print!(" {v:>12.5e}");
        }
        println!();
    }
    println!();
}

fn print_text(r: &ModelReport) {
    let names = |s: &[&str]| s.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    println!(
        "greenhouse model from {}: {} states, dt = {} s (exact ZOH)\n",
        r.spec,
        r.states.len(),
        r.dt_s
    );
    print_matrix("A", r.states, r.states, r.a);
    let b_u: Vec<Vec<f64>> = r.b_u.iter().map(|v| vec![*v]).collect();
    print_matrix("B_u [K per W]", r.states, &names(&["heating"]), &b_u);
    print_matrix("B_v [K per unit: W/m², °C, °C]", r.states, r.disturbances, r.b_v);
    print_matrix("B_w [w = (ambient, solar)]", r.states, &names(&r.w_order), r.b_w);
    println!("node time constants (C_i / sum of conductances at node i):");
    for (name, tau) in r.states.iter().zip(&r.node_time_constants_s) {
        println!("  {name:>10}: {tau:>12.1} s = {:>8.3} h", tau / 3600.0);
    }
    println!();
    println!("UA (envelope conductance to ambient): {:.1} W/K", r.ua_w_per_k);
    println!(
        "steady heating for {} °C air at {} °C ambient, ground {} °C, no sun: {:.1} W = {:.2} kW (heater max {:.0} kW)",
        r.steady_condition.air_c,
        r.steady_condition.ambient_c,
        r.steady_condition.ground_c,
        r.steady_heating_w,
        r.steady_heating_w / 1000.0,
        r.u_max_w / 1000.0
    );
    println!("spectral radius of A: {:.6}", r.spectral_radius);
    if let Some(p) = &r.pipe {
        println!(
            "pipe rail: {:.2} MJ/K, {:.0} W/K to air, floor and cover, time constant {:.1} min; the design load \
             ({} °C air at {} °C outside, no sun) is {:.1} kW and needs {:.1} °C water (limit {} °C)",
            p.capacity_j_per_k / 1e6,
            p.conductance_w_per_k,
            p.time_constant_s / 60.0,
            p.design_air_c,
            p.design_outside_c,
            p.design_load_w / 1e3,
            p.design_water_c,
            p.max_water_c
        );
    }
}

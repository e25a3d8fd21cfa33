//! Closed-loop evaluation (ARCHITECTURE §8): every strategy drives the simulated
//! greenhouse hour by hour over the evaluation season, the plant driven by
//! the observed weather and the controllers by the forecast archive.
//!
//! - [`data`]: the observed weather and the forecasts each decision sees;
//! - [`plant`]: the plant step and its ventilation;
//! - [`strategies`]: PB, RBC and the online controller's modes, the closed loop;
//! - [`metrics`]: energy, violations, vented heat, step times;
//! - [`progress`]: the progress line on stderr;
//! - [`report`]: Tables I–III, trajectories, `summary.json`, the plots.

use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::sync::atomic::AtomicUsize;
use std::sync::Arc;

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::step::{ControllerOptions, NodeLimit};

pub mod climate_computer;
pub mod data;
mod inside_hour;
pub mod metrics;
pub mod plant;
pub mod progress;
pub mod report;
pub mod strategies;
pub mod strategy_id;

use crate::discretize::{greenhouse_model_of, ModelError};
use crate::rc::NodeResolution;
use crate::spec::SpecFile;
use climate_computer::{Candidate, LoopSettings, Tuning};
use data::EvalWeather;
use metrics::StrategyMetrics;
use plant::{Plant, PlantError, Ventilation, WaterLimit};
use strategies::{Kind, Strategy, StrategyError, Trajectory};

/// Largest relative difference tolerated between the artifact's model and
/// the one rebuilt from the spec before the plant refuses to run.
const MODEL_MATCH_REL_TOL: f64 = 1e-9;

#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error("greenhouse spec {path}: {source}")]
    Model { path: PathBuf, source: ModelError },
    #[error(
        "the artifact's model differs from the one built from {path} (largest difference {diff:e} in {field}); \
         pass the spec the artifact was fitted with"
    )]
    ModelMismatch {
        path: PathBuf,
        field: &'static str,
        diff: f64,
    },
    #[error(transparent)]
    Plant(#[from] PlantError),
    #[error(transparent)]
    Strategy(#[from] StrategyError),
    #[error(transparent)]
    Data(#[from] data::DataError),
    #[error("no strategies to run")]
    NoStrategies,
}

/// How to run the evaluation.
#[derive(Debug, Clone, PartialEq)]
pub struct SimulateConfig {
    /// Strategy names, see [`strategies::all_names`].
    pub strategies: Vec<String>,
    /// ARCHITECTURE §8 vents at 35 °C (false: the paper's plant).
    pub ventilation: bool,
    /// ARCHITECTURE §4.4 physical bound on solar errors for every robust strategy.
    pub physical_bounds: bool,
    /// `Some(n)`: the plant has n nodes per layer, the controllers keep the 4-node model.
    pub plant_nodes_per_layer: Option<NonZeroUsize>,
    /// A plant built by the caller (`plantlog`'s greenhouses that are not
    /// the controllers' model), run as it is instead of the artifact's.
    pub custom_plant: Option<Plant>,
    /// The controllers see the air temperature only (their Kalman predictor
    /// estimates the rest), as on `air_c` requests.
    pub observe_air_only: bool,
    /// Greenhouse spec the artifact was fitted with, as read from its file.
    pub spec: SpecFile,
    /// Worker threads (strategies run in parallel).
    pub threads: usize,
    /// The plant's sub-step [s] (ARCHITECTURE §8.1; 3600: the hourly plant).
    pub substep_s: f64,
    /// The climate computer's settings tuned on the training season
    /// ([`tune_loop`]); `LOOP` strategies need them.
    pub loop_settings: Option<LoopSettings>,
    /// Tune LOOP on the first this many hours of the training season only.
    pub loop_tuning_hours: Option<usize>,
}

/// The plant's default sub-step [s]: a minute, the climate computer's cycle.
pub const DEFAULT_SUBSTEP_S: f64 = 60.0;

/// A finished evaluation.
#[derive(Debug, Clone)]
pub struct Simulation {
    pub weather: EvalWeather,
    pub trajectories: Vec<Trajectory>,
    pub metrics: Vec<StrategyMetrics>,
    pub config: SimulateConfig,
    /// Plant state names (the finer model's when one is used).
    pub plant_states: Vec<String>,
}

fn max_rel_diff(a: &[f64], b: &[f64]) -> f64 {
    let scale = a
        .iter()
        .chain(b)
        .fold(0.0f64, |m, v| m.max(v.abs()))
        .max(f64::MIN_POSITIVE);
    a.iter()
        .zip(b)
        .fold(if a.len() == b.len() { 0.0 } else { f64::INFINITY }, |m, (x, y)| {
            m.max((x - y).abs() / scale)
        })
}

/// The plant for `artifact`: its own model (or the spec's finer model) plus vents.
pub fn build_plant(artifact: &Artifact, config: &SimulateConfig) -> Result<Plant, SimulateError> {
    let path = &config.spec.file.path;
    let model_err = |source| SimulateError::Model {
        path: path.clone(),
        source,
    };
    let coarse = greenhouse_model_of(&config.spec, NodeResolution::PerElement).map_err(model_err)?;
    let m = &artifact.model;
    let flat = |rows: &[Vec<f64>]| rows.concat();
    for (field, diff) in [
        ("a", max_rel_diff(&flat(&m.a), &flat(&coarse.discrete.a))),
        ("b_u", max_rel_diff(&m.b_u, &coarse.discrete.b_u)),
        ("b_v", max_rel_diff(&flat(&m.b_v), &flat(&coarse.discrete.b_v))),
    ] {
        if diff.is_nan() || diff > MODEL_MATCH_REL_TOL {
            return Err(SimulateError::ModelMismatch {
                path: path.clone(),
                field,
                diff,
            });
        }
    }
    let ground_c = artifact.site.ground_c;
    if let Some(plant) = &config.custom_plant {
        let mut plant = plant.clone();
        if !config.ventilation {
            plant.ventilation = None;
        }
        return Ok(plant);
    }
    let water = |states: &[String]| {
        let pipe = coarse.spec.heater.pipe.as_ref()?;
        Some(WaterLimit {
            node: states.iter().position(|s| s == crate::rc::PIPE_NODE)?,
            max_c: pipe.max_water_c,
        })
    };
    let mut plant = match config.plant_nodes_per_layer {
        None => {
            let vent = config.ventilation.then(|| Ventilation::for_model(&coarse));
            let mut p = Plant::new(
                m.clone(),
                &coarse.continuous.capacities_j_per_k,
                &m.states,
                m.dt_s,
                vent,
                ground_c,
            )?
            .with_substep(&coarse.continuous, config.substep_s)?;
            p.water_limit = water(&m.states);
            p
        }
        Some(n) => {
            let fine = greenhouse_model_of(&config.spec, NodeResolution::PerLayer(n)).map_err(model_err)?;
            let vent = config.ventilation.then(|| Ventilation::for_model(&fine));
            let mut p = Plant::new(
                fine.discrete.clone(),
                &fine.continuous.capacities_j_per_k,
                &m.states,
                m.dt_s,
                vent,
                ground_c,
            )?
            .with_substep(&fine.continuous, config.substep_s)?;
            p.water_limit = water(&fine.discrete.states);
            p
        }
    };
    plant.controller_continuous = Some(coarse.continuous.clone());
    plant.observe_air_only = config.observe_air_only;
    Ok(plant)
}

/// The closed loop's controller options: no worst-case report (it applies
/// the heating only), and on a pipe plant the water limit in every plan.
fn controller_options(artifact: &Artifact, plant: &Plant, config: &SimulateConfig) -> ControllerOptions {
    let node_limit = plant.water_limit.and_then(|w| {
        Some(NodeLimit {
            node: artifact.model.states.iter().position(|s| s == crate::rc::PIPE_NODE)?,
            max_c: w.max_c,
        })
    });
    ControllerOptions {
        physical_bounds: config.physical_bounds,
        worst_case_report: false,
        node_limit,
    }
}

/// Tune the climate computer's loop on `train` (the training season's
/// observed weather): see [`climate_computer::tune`].
pub fn tune_loop(
    artifact: &Arc<Artifact>,
    train: &EvalWeather,
    config: &SimulateConfig,
) -> Result<Tuning, SimulateError> {
    let plant = build_plant(artifact, config)?;
    let days = train.len() as f64 / 24.0;
    let options = controller_options(artifact, &plant, config);
    let mut failed = None;
    let tuning = climate_computer::tune(plant.water_limit.is_some(), days, |list| {
        let strategies: Vec<Strategy> = list
            .iter()
            .map(|s| Strategy {
                name: format!("LOOP tuning {s:?}"),
                kind: Kind::Loop {
                    margin_k: None,
                    settings: Some(*s),
                },
                artifact: artifact.clone(),
                switches: Vec::new(),
            })
            .collect();
        let done = AtomicUsize::new(0);
        match strategies::run_all(&strategies, &plant, train, options, config.threads, &done, || {}) {
            Ok(trajs) => trajs
                .iter()
                .zip(list)
                .map(|(t, s)| {
                    let m = metrics::metrics(t, &train.hours_utc, &artifact.schedule, artifact.model.dt_s);
                    Candidate {
                        settings: *s,
                        energy_mwh: m.total.energy_mwh,
                        violation_hours: m.total.violation_hours,
                        degree_minutes: m.total.degree_minutes_below,
                    }
                })
                .collect(),
            Err(e) => {
                failed = Some(e);
                list.iter()
                    .map(|s| Candidate {
                        settings: *s,
                        energy_mwh: f64::INFINITY,
                        violation_hours: usize::MAX,
                        degree_minutes: f64::INFINITY,
                    })
                    .collect()
            }
        }
    });
    match failed {
        Some(e) => Err(e.into()),
        None => Ok(tuning),
    }
}

/// Run the configured strategies over `weather`. `on_tick(done_steps,
/// total_steps)` is called from the calling thread while the workers run.
pub fn simulate(
    artifact: &Arc<Artifact>,
    wide: Option<&Arc<Artifact>>,
    weather: EvalWeather,
    config: &SimulateConfig,
    on_tick: impl FnMut(usize, usize),
) -> Result<Simulation, SimulateError> {
    if config.strategies.is_empty() {
        return Err(SimulateError::NoStrategies);
    }
    let list: Vec<Strategy> = strategies::strategies(&config.strategies, artifact, wide)?;
    simulate_strategies(artifact, list, weather, config, on_tick)
}

/// Run the given strategies (built already, e.g. with nightly switches) over
/// `weather`; `artifact` gives the plant's model, the schedule and Δt.
pub fn simulate_strategies(
    artifact: &Arc<Artifact>,
    list: Vec<Strategy>,
    weather: EvalWeather,
    config: &SimulateConfig,
    mut on_tick: impl FnMut(usize, usize),
) -> Result<Simulation, SimulateError> {
    if list.is_empty() {
        return Err(SimulateError::NoStrategies);
    }
    let mut list = list;
    for s in &mut list {
        match &mut s.kind {
            Kind::Loop { margin_k, settings } => {
                *settings = config.loop_settings.map(|tuned| LoopSettings {
                    margin_k: margin_k.unwrap_or(tuned.margin_k),
                    ..tuned
                });
            }
            // The supervised loop's own margin is set when run (its name's).
            Kind::Supervised { settings, .. } => *settings = config.loop_settings,
            _ => {}
        }
    }
    let plant = build_plant(artifact, config)?;
    // The closed loop applies the heating only: no worst-case report.
    let options = controller_options(artifact, &plant, config);
    let done = AtomicUsize::new(0);
    let total = list.len() * weather.len();
    let trajectories = strategies::run_all(&list, &plant, &weather, options, config.threads, &done, || {
        on_tick(done.load(std::sync::atomic::Ordering::Relaxed), total)
    })?;
    on_tick(total, total);
    let dt_s = artifact.model.dt_s;
    let metrics = trajectories
        .iter()
        .map(|t| metrics::metrics(t, &weather.hours_utc, &artifact.schedule, dt_s))
        .collect();
    Ok(Simulation {
        weather,
        trajectories,
        metrics,
        config: config.clone(),
        plant_states: plant.model.states.clone(),
    })
}

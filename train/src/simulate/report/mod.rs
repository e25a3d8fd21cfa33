//! The evaluation's outputs (ARCHITECTURE §8), all written atomically into one
//! directory:
//! - `tables.md` (Tables I–III and the frontier comparison), and each table
//!   as `table1_energy.{md,csv}`, `table2_violation.{md,csv}`,
//!   `table3_totals.{md,csv}`, `frontier.{md,csv}`;
//! - `trajectories.csv`, long format, one row per strategy and decision hour:
//!   `strategy,time_utc,checked_time_utc,floor_c,air_c,heating_w,vented_kwh,ambient_c,ghi_w_m2,status`
//!   (`air_c` is x_{t+1} after venting, checked against `floor_c` of hour t+1;
//!   `heating_w` acts over [t, t+1); floats in shortest round-trip form);
//! - `summary.json` with the keys ARCHITECTURE §8 lists;
//! - `fig3_january.{svg,png}` (the paper's Fig. 3) and
//!   `energy_vs_violation.{svg,png}` (the frontier plot), see [`plot`];
//!   the latter only when PB ran (extra energy is relative to PB).
//!
//! Step times are wall-clock measurements and appear only in Table III and
//! the summary; everything else is deterministic.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::{Artifact, SvcSet};
use ddrmpc_online::time::{format_utc, HOUR_S};
use serde_json::{json, Map, Value};

use super::data::EvalWeather;
use super::metrics::{extra_energy_pct, Totals};
use super::Simulation;
use crate::formats::write_file_atomic;

pub mod plot;
pub mod png;
pub mod tables;
pub mod typeset;

#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    #[error("cannot create the report directory {path}: {source}")]
    Dir { path: PathBuf, source: std::io::Error },
    #[error("cannot write {path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
}

/// What the summary says about the run besides the metrics.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportContext {
    pub site: String,
    /// [start, end] as given by the artifact's provenance.
    pub train_season: [String; 2],
    /// [first decision hour, end of the last] ISO UTC.
    pub eval_season: [String; 2],
}

/// One set's line in the summary.
#[derive(Debug, Clone, PartialEq)]
pub struct SetSummary {
    pub n_train: usize,
    pub n_calib: usize,
    pub n_sv: usize,
    pub n_bsv: usize,
    pub nu: f64,
    pub theta: f64,
    /// Share of the evaluation season's error samples inside the set, `None` if it has none.
    pub coverage_eval: Option<f64>,
    pub n_eval_samples: usize,
}

/// Coverage of the artifact's sets on the evaluation weather: the hours with
/// a forecast issued at t and observations for t..t+H−1 give w = true − forecast.
pub fn set_summaries(artifact: &Artifact, weather: &EvalWeather) -> [(&'static str, SetSummary); 2] {
    let summary = |set: &SvcSet, pick: &dyn Fn(usize) -> Vec<f64>| -> SetSummary {
        let samples: Vec<Vec<f64>> = (0..weather.len())
            .filter(|&i| weather.complete_sample[i])
            .map(pick)
            .collect();
        let inside = samples.iter().filter(|w| set.score(w) <= set.theta).count();
        SetSummary {
            n_train: set.n_train,
            n_calib: set.n_calib,
            n_sv: set.support_vectors.len(),
            n_bsv: set.n_bsv,
            nu: set.nu,
            theta: set.theta,
            coverage_eval: (!samples.is_empty()).then(|| inside as f64 / samples.len() as f64),
            n_eval_samples: samples.len(),
        }
    };
    let error = |truth: &[f64], forecast: &[f64], i: usize| -> Vec<f64> {
        weather.lead_range(i).map(|j| truth[j] - forecast[j]).collect()
    };
    [
        (
            "ambient",
            summary(&artifact.sets.ambient, &|i| {
                error(&weather.true_ambient_c, &weather.forecast_ambient_c, i)
            }),
        ),
        (
            "solar",
            summary(&artifact.sets.solar, &|i| {
                error(&weather.true_solar_w_m2, &weather.forecast_solar_w_m2, i)
            }),
        ),
    ]
}

fn num(x: f64) -> Value {
    serde_json::Number::from_f64(x).map_or(Value::Null, Value::Number)
}

fn totals_json(t: &Totals, pb: Option<f64>) -> Value {
    json!({
        "energy_mwh": num(t.energy_mwh),
        "extra_energy_pct": pb.map_or(Value::Null, |pb| num(extra_energy_pct(t.energy_mwh, pb))),
        "violation_pct": num(t.violation_pct()),
        "violation_kh": num(t.violation_kh),
        "violation_hours": t.violation_hours,
        "degree_minutes_below": num(t.degree_minutes_below),
    })
}

/// The `summary.json` value (ARCHITECTURE §8 keys).
pub fn summary_json(sim: &Simulation, ctx: &ReportContext, sets: &[(&'static str, SetSummary)]) -> Value {
    let pb_total = sim
        .metrics
        .iter()
        .find(|m| m.name == "PB")
        .map(|m| m.total.energy_mwh)
        .filter(|e| *e > 0.0);
    let mut strategies = Map::new();
    for m in &sim.metrics {
        let mut months = Map::new();
        for (k, t) in &m.months {
            let pb_month = sim
                .metrics
                .iter()
                .find(|p| p.name == "PB")
                .and_then(|p| p.months.iter().find(|(pk, _)| pk == k))
                .map(|(_, t)| t.energy_mwh)
                .filter(|e| *e > 0.0);
            months.insert(k.clone(), totals_json(t, pb_month));
        }
        let mut s = match totals_json(&m.total, pb_total) {
            Value::Object(o) => o,
            _ => unreachable!("totals_json builds an object"),
        };
        s.insert("vented_mwh".into(), num(m.total.vented_mwh));
        s.insert("months".into(), Value::Object(months));
        s.insert("step_ms_p50".into(), num(m.step_ms_p50));
        s.insert("step_ms_p99".into(), num(m.step_ms_p99));
        strategies.insert(m.name.clone(), Value::Object(s));
    }
    let mut set_map = Map::new();
    for (name, s) in sets {
        set_map.insert(
            name.to_string(),
            json!({
                "n_train": s.n_train,
                "n_calib": s.n_calib,
                "n_sv": s.n_sv,
                "n_bsv": s.n_bsv,
                "nu": num(s.nu),
                "theta": num(s.theta),
                "coverage_eval": s.coverage_eval.map_or(Value::Null, num),
            }),
        );
    }
    json!({
        "site": ctx.site,
        "train_season": ctx.train_season,
        "eval_season": ctx.eval_season,
        "hours": sim.weather.len(),
        "sets": Value::Object(set_map),
        "strategies": Value::Object(strategies),
    })
}

/// The long-format trajectory CSV.
pub fn trajectories_csv(sim: &Simulation, floor_of: impl Fn(i64) -> f64) -> String {
    let w = &sim.weather;
    let mut s = String::with_capacity(96 * w.len() * sim.trajectories.len() + 128);
    s.push_str("strategy,time_utc,checked_time_utc,floor_c,air_c,heating_w,vented_kwh,ambient_c,ghi_w_m2,status,degree_min_below,min_margin_k\n");
    for traj in &sim.trajectories {
        for (i, &t) in w.hours_utc.iter().enumerate() {
            let _ = writeln!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{}",
                traj.name,
                format_utc(t),
                format_utc(t + HOUR_S),
                floor_of(t + HOUR_S),
                traj.air_c[i],
                traj.heating_w[i],
                traj.vented_j[i] / 3.6e6,
                w.ambient_c[i],
                w.ghi_w_m2[i],
                traj.status[i],
                traj.degree_min_below[i],
                traj.min_margin_k[i],
            );
        }
    }
    s
}

/// The files written, for the caller to print.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    pub files: Vec<PathBuf>,
    pub tables_markdown: String,
}

/// Write every report file into `dir` (created if missing).
pub fn write_reports(
    dir: &Path,
    sim: &Simulation,
    artifact: &Artifact,
    ctx: &ReportContext,
) -> Result<Written, ReportError> {
    std::fs::create_dir_all(dir).map_err(|source| ReportError::Dir {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut out = ReportDir { dir, files: Vec::new() };
    let tables = write_tables(&mut out, sim)?;
    let sets = set_summaries(artifact, &sim.weather);
    let preamble = tables_preamble(sim, ctx, &sets);
    let [t1, t2, t3, tf] = &tables;
    let md = tables::tables_markdown(&preamble, &[t1, t2, t3, tf]);
    out.put("tables.md", md.as_bytes())?;
    let schedule = &artifact.schedule;
    out.put(
        "trajectories.csv",
        trajectories_csv(sim, |t| schedule.floor_c(t)).as_bytes(),
    )?;
    let summary = summary_json(sim, ctx, &sets);
    let mut text = serde_json::to_string_pretty(&summary).expect("a JSON value always serializes");
    text.push('\n');
    out.put("summary.json", text.as_bytes())?;
    for (name, bytes) in plot::plot_files(
        &ctx.site,
        &sim.weather.hours_utc,
        &sim.trajectories,
        &sim.metrics,
        schedule,
    )? {
        out.put(name, &bytes)?;
    }
    Ok(Written {
        files: out.files,
        tables_markdown: md,
    })
}

/// The report directory and the files written into it so far.
struct ReportDir<'a> {
    dir: &'a Path,
    files: Vec<PathBuf>,
}

impl ReportDir<'_> {
    /// Write `bytes` atomically as `name` in the directory and record the path.
    fn put(&mut self, name: &str, bytes: &[u8]) -> Result<(), ReportError> {
        let path = self.dir.join(name);
        write_file_atomic(&path, bytes).map_err(|source| ReportError::Write {
            path: path.clone(),
            source,
        })?;
        self.files.push(path);
        Ok(())
    }
}

/// Tables I–III and the frontier comparison, each written as `.md` and
/// `.csv`; returned in that order.
fn write_tables(out: &mut ReportDir, sim: &Simulation) -> Result<[tables::Table; 4], ReportError> {
    let t1 = tables::table_energy(&sim.metrics);
    let t2 = tables::table_violation(&sim.metrics);
    let t3 = tables::table_totals(&sim.metrics);
    let tf = tables::table_frontier(&tables::frontier(&sim.metrics));
    for (stem, t) in [
        ("table1_energy", &t1),
        ("table2_violation", &t2),
        ("table3_totals", &t3),
        ("frontier", &tf),
    ] {
        out.put(
            &format!("{stem}.md"),
            format!("# {}\n\n{}", t.title, t.markdown).as_bytes(),
        )?;
        out.put(&format!("{stem}.csv"), t.csv.as_bytes())?;
    }
    Ok([t1, t2, t3, tf])
}

/// The preamble of `tables.md`: the run's seasons, plant and sets, with
/// each set's evaluation coverage.
fn tables_preamble(sim: &Simulation, ctx: &ReportContext, sets: &[(&'static str, SetSummary)]) -> String {
    let c = &sim.config;
    let mut preamble = format!(
        "# Closed-loop evaluation: {}\n\nEvaluation {} to {} ({} decision hours), training season {} to {}.\n\
         Plant: {}, {}; robust sets {}.\n",
        ctx.site,
        ctx.eval_season[0],
        ctx.eval_season[1],
        sim.weather.len(),
        ctx.train_season[0],
        ctx.train_season[1],
        match c.plant_nodes_per_layer {
            Some(n) => format!(
                "{n} nodes per layer ({} states; controllers use the 4-node model)",
                sim.plant_states.len()
            ),
            None => "the controllers' 4-node model".to_string(),
        },
        if c.ventilation {
            "vents hold the air at or below 35 °C (30 air changes per hour)"
        } else {
            "no ventilation"
        },
        if c.physical_bounds {
            "with the physical bound w_sol ≥ −v̂_sol"
        } else {
            "without physical bounds"
        },
    );
    for (name, s) in sets {
        let _ = write!(
            preamble,
            "\n{name} set: {} support vectors ({} boundary), N_train {}, N_calib {}, ν {}, θ {:.6}",
            s.n_sv, s.n_bsv, s.n_train, s.n_calib, s.nu, s.theta
        );
        if let Some(cov) = s.coverage_eval {
            let _ = write!(
                preamble,
                ", evaluation coverage {:.1} % of {} samples",
                100.0 * cov,
                s.n_eval_samples
            );
        }
        preamble.push('.');
    }
    preamble.push_str(
        "\n\nEach set holds the next error with probability ≥ 1 − ε (confidence 1 − β); the joint set \
         D_amb × D_sol holds with probability ≥ 1 − 2ε by the union bound.\n",
    );
    preamble
}

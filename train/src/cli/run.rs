//! `ddrmpc-train run --site FILE --out DIR`: the main job. Import → forecast →
//! fit (the paper's artifact and the daily-calibration "wide" one) → audit →
//! simulate → report, everything into DIR:
//! `observations.csv`, `forecasts.csv` (and with `--forecaster mos`,
//! the default, `forecasts-mos.csv` and `post-processing.txt`), `artifact.ddrmpc`,
//! `artifact-wide.ddrmpc`, `audit.txt`, `audit.json`, and the reports of
//! `simulate` (tables, trajectories, `summary.json`).

use std::num::NonZeroUsize;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use ddrmpc_online::encoding::{encode, validate, write_atomic};

use crate::audit::{audit, AuditSeason};
use crate::calibrate::CalibrationDesign;
use crate::cli::data::{prepare_site, Forecaster};
use crate::cli::fit::post_process;
use crate::cli::simulate::{default_threads, evaluate, strategy_names, EvalRequest};
use crate::fit::{fit, FitInputs, FitOptions, PostProcessed};
use crate::observations::write_file_atomic;
use crate::simulate::SimulateConfig;
use crate::site::Site;
use crate::spec::default_spec_path;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Site file (`data/sites/*.toml`).
    #[arg(long)]
    pub site: PathBuf,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Simulate only the first N hours of the evaluation season (the fit uses the whole training season).
    #[arg(long)]
    pub hours: Option<usize>,
    /// Seed of the training–calibration split.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// The paper's plant: no vents.
    #[arg(long)]
    pub no_ventilation: bool,
    /// The paper's literal sets, without w_sol ≥ −v̂_sol.
    #[arg(long)]
    pub no_physical_bounds: bool,
    /// Plant with n nodes per layer (the controllers keep the 4-node model).
    #[arg(long)]
    pub plant_nodes_per_layer: Option<NonZeroUsize>,
    /// Greenhouse spec [default: data/greenhouse.toml].
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Also fit the context-conditioned solar sets into both artifacts and
    /// evaluate the DDRMPC_reg family (its audit is part of audit.txt).
    #[arg(long)]
    pub regimes: bool,
    /// The forecast the controllers plan with and the sets are learned on:
    /// the baseline forecaster's archive, or its post-processing with the
    /// previous hour's measured temperature and irradiance.
    #[arg(long, value_enum, default_value_t = Forecaster::Mos)]
    pub forecaster: Forecaster,
    /// Comma-separated strategy names to simulate [default: all].
    #[arg(long, value_delimiter = ',')]
    pub strategies: Vec<String>,
    /// Worker threads for the simulation [default: available cores].
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    let site = Site::load(&args.site)?;
    let out = &args.out;
    let spec = args.spec.clone().unwrap_or_else(default_spec_path);
    let options = FitOptions {
        seed: args.seed,
        regimes: args.regimes,
        ..FitOptions::default()
    };
    options.check()?;

    let prepared = prepare_site(&site, out, options.horizon)?;
    eprintln!(
        "imported {} observation hours into {}",
        prepared.observations.len(),
        prepared.observations_path.display()
    );
    let (forecasts, post_processing) = match args.forecaster {
        Forecaster::Baseline => (prepared.forecasts_path.clone(), None),
        Forecaster::Mos => {
            let pp = post_process(
                &site,
                &prepared.observations_path,
                &prepared.forecasts_path,
                out,
                &options,
            )?;
            let text = pp.report.render();
            eprint!("{text}");
            let path = out.join("post-processing.txt");
            write_file_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
            (
                pp.forecasts_path,
                Some(PostProcessed {
                    model: pp.model,
                    provider_forecasts: prepared.forecasts_path.clone(),
                }),
            )
        }
    };
    let inputs = FitInputs {
        observations: prepared.observations_path.clone(),
        forecasts: forecasts.clone(),
        spec: spec.clone(),
        post_processing,
    };
    let mut artifacts = Vec::new();
    for (file, calibration) in [
        ("artifact.ddrmpc", options.calibration),
        ("artifact-wide.ddrmpc", CalibrationDesign::Daily),
    ] {
        let opts = FitOptions {
            calibration,
            ..options.clone()
        };
        let fitted = fit(&site, &inputs, &opts).with_context(|| format!("fitting {file}"))?;
        validate(&fitted.artifact).with_context(|| format!("the fitted {file} does not validate"))?;
        let path = out.join(file);
        write_atomic(&path, &encode(&fitted.artifact)).with_context(|| format!("writing {}", path.display()))?;
        eprintln!(
            "wrote {}: ambient {} SV θ {:.4}, solar {} SV θ {:.4} ({} calibration samples)",
            path.display(),
            fitted.ambient.n_sv,
            fitted.ambient.theta,
            fitted.solar.n_sv,
            fitted.solar.theta,
            fitted.artifact.sets.ambient.n_calib
        );
        artifacts.push(Arc::new(fitted.artifact));
    }
    let (artifact, wide) = (&artifacts[0], &artifacts[1]);

    let report = audit(
        artifact,
        &site,
        &prepared.observations_path,
        &forecasts,
        AuditSeason::Eval,
    )
    .context("auditing artifact.ddrmpc on the evaluation season")?;
    let audit_txt = out.join("audit.txt");
    write_file_atomic(&audit_txt, report.to_string().as_bytes())
        .with_context(|| format!("writing {}", audit_txt.display()))?;
    let audit_json = out.join("audit.json");
    let mut json = serde_json::to_string_pretty(&report)?;
    json.push('\n');
    write_file_atomic(&audit_json, json.as_bytes()).with_context(|| format!("writing {}", audit_json.display()))?;
    if !report.passed {
        eprintln!(
            "warning: the audit of artifact.ddrmpc has failed checks (see {})",
            audit_txt.display()
        );
    }

    let req = EvalRequest {
        site: &site,
        observations: &prepared.observations_path,
        forecasts: &forecasts,
        season: site.eval,
        hours: args.hours,
        config: SimulateConfig {
            strategies: strategy_names(&args.strategies, true, args.regimes),
            ventilation: !args.no_ventilation,
            physical_bounds: !args.no_physical_bounds,
            plant_nodes_per_layer: args.plant_nodes_per_layer,
            spec_path: spec,
            threads: args.threads.map_or_else(default_threads, NonZeroUsize::get),
        },
        out,
    };
    let (_, written) = evaluate(&req, artifact, Some(wide))?;
    print!("{}", written.tables_markdown);
    eprintln!(
        "run took {:.1} s; reports in {}",
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

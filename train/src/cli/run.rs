//! `ddrmpc-train run --site FILE --out DIR`: the main job. Import → forecast →
//! fit (the paper's artifact and the daily-calibration "wide" one) → audit →
//! simulate → report, everything into DIR:
//! `observations.csv`, `forecasts.csv` (and with `--forecaster mos`,
//! the default, `forecasts-mos.csv` and `post-processing.txt`), `artifact.ddrmpc`,
//! `artifact-wide.ddrmpc`, `audit.txt`, `audit.json`, and the reports of
//! `simulate` (tables, trajectories, `summary.json`).

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::save;

use crate::audit::{audit, AuditSeason};
use crate::calibrate::CalibrationDesign;
use crate::cli::args::{HistoryArgs, PlantArgs};
use crate::cli::simulate::{default_threads, evaluate, strategy_names, EvalRequest};
use crate::cli::UsageError;
use crate::fit::FitOptions;
use crate::formats::{write_file_atomic, ForecastArchive};
use crate::history::{spans_text, HistoryRule};
use crate::nightly::{
    aci_scales, history_import, midnights, nightly_strategies, report_markdown, retrain_nightly, scaled,
    season_coverage, spliced_weather, Aci, Night, NightlyInputs, NightlyOptions, Scales, SeasonCoverage,
};
use crate::pipeline::{fit_sequence, load_site, prepare_site, Forecaster, Sequence, SiteData};
use crate::simulate::progress::Progress;
use crate::simulate::report::{write_reports, ReportContext};
use crate::simulate::simulate_strategies;
use crate::simulate::strategies::{Strategy, StrategyError, StrategyId};
use crate::simulate::SimulateConfig;
use crate::site::Site;
use crate::spec::{default_spec_path, SpecFile};
use ddrmpc_online::time::{format_utc, HOUR_S};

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
    /// The plant: vents, physical bounds, nodes per layer.
    #[command(flatten)]
    pub plant: PlantArgs,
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
    /// Comma-separated strategy names to simulate [default: PB, RBC, CEMPC,
    /// RMPC_0..6, DDRMPC and the DDRMPC_lcs family; `all`: every strategy].
    #[arg(long, value_delimiter = ',')]
    pub strategies: Vec<String>,
    /// Worker threads for the simulation [default: available cores].
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
    /// `nightly`: refit the post-processing and every set at each local
    /// midnight of the evaluation season on the history rule below, and let
    /// each night's artifacts decide the next day (ARCHITECTURE §8.3).
    #[arg(long, value_enum, default_value_t = Retrain::Frozen)]
    pub retrain: Retrain,
    /// Nightly retraining: the history each night learns from.
    #[command(flatten)]
    pub history: HistoryArgs,
    /// Nightly retraining: also run DDRMPC, DDRMPC_lead and DDRMPC_lcs (those
    /// given) with each set's θ steered by the realized misses of the days
    /// before, one variant `<name>_aci<γ>` per adaptive step γ (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub aci_gamma: Vec<f64>,
}

/// The strategies `--aci-gamma` runs adapted: the ε = 0.05 points of each
/// family on the 45-sample artifact (the `_e10` … points recalibrate θ
/// from the stored scores, the `_wide` ones use the daily artifact).
const ADAPTED: [&str; 3] = ["DDRMPC", "DDRMPC_lead", "DDRMPC_lcs"];

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Retrain {
    /// The sets fitted once on the training season decide the whole season.
    Frozen,
    /// Refit every night on the history rule.
    Nightly,
}

/// Refuse an unknown strategy name before the fit and the retraining, not after them.
fn check_strategy_names(names: &[String]) -> anyhow::Result<()> {
    match names
        .iter()
        .map(|s| s.trim())
        .find(|s| !s.is_empty() && *s != "all" && StrategyId::parse(s).is_none())
    {
        Some(bad) => Err(StrategyError::Unknown(bad.to_string()).into()),
        None => Ok(()),
    }
}

/// A nightly evaluation's history rule and its nights (midnight, hours).
type NightlyPlan = (HistoryRule, Vec<(i64, usize)>);

/// An adaptive rule, its scales per night and the season coverage under them.
type Adapted = (Aci, Scales, Vec<SeasonCoverage>);

/// With `--retrain nightly`: the history rule and the nights of the
/// evaluation; without it, refuse the options that only mean something with it.
fn nightly_plan(args: &Args, site: &Site) -> anyhow::Result<Option<NightlyPlan>> {
    match args.retrain {
        Retrain::Frozen => {
            if let Some(flag) = args.history.given().or(args.aci_gamma.first().map(|_| "--aci-gamma")) {
                return Err(UsageError(format!(
                    "{flag} is about nightly retraining and needs --retrain nightly"
                ))
                .into());
            }
            Ok(None)
        }
        Retrain::Nightly => {
            let rule = args.history.rule()?;
            if let Some(g) = args.aci_gamma.iter().find(|g| !(g.is_finite() && **g > 0.0)) {
                anyhow::bail!("--aci-gamma {g}: must be a positive number");
            }
            let season_hours = site.eval.hours();
            let nights = midnights(&site.eval, args.hours.unwrap_or(season_hours).min(season_hours));
            Ok(Some((rule, nights)))
        }
    }
}

/// The fit sequence with both calibration designs into `out`: the
/// post-processing report (printed and written), both artifacts written.
fn fit_artifacts(
    args: &Args,
    site: &Site,
    data: &SiteData,
    spec: &SpecFile,
    options: &FitOptions,
) -> anyhow::Result<(ForecastArchive, [Arc<Artifact>; 2])> {
    let out = &args.out;
    let files = [
        ("artifact.ddrmpc", options.calibration),
        ("artifact-wide.ddrmpc", CalibrationDesign::Daily),
    ];
    let seq = Sequence {
        forecaster: args.forecaster,
        options,
        fits: &files.map(|(file, design)| (design, file.to_string())),
        dir: out,
        write: true,
    };
    let fits = fit_sequence(site, data, spec, &seq)?;
    if let Some(report) = &fits.forecasts.report {
        let text = report.render();
        eprint!("{text}");
        let path = out.join("post-processing.txt");
        write_file_atomic(&path, text.as_bytes()).with_context(|| format!("writing {}", path.display()))?;
    }
    let mut artifacts = Vec::new();
    for ((file, _), fitted) in files.iter().zip(fits.fitted) {
        let path = out.join(file);
        save(&path, &fitted.artifact)?;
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
    let wide = artifacts.pop().expect("two fits");
    let artifact = artifacts.pop().expect("two fits");
    Ok((fits.forecasts.archive, [artifact, wide]))
}

/// Audit `artifact` on the evaluation season into `audit.txt` and `audit.json`.
fn write_audit(
    out: &Path,
    artifact: &Artifact,
    site: &Site,
    data: &SiteData,
    forecasts: &ForecastArchive,
) -> anyhow::Result<()> {
    let report = audit(artifact, site, &data.observations.rows, forecasts, AuditSeason::Eval)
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
    Ok(())
}

/// The simulation's configuration from the arguments.
fn simulate_config(args: &Args, spec: &SpecFile) -> SimulateConfig {
    let mut config = SimulateConfig {
        strategies: strategy_names(&args.strategies, true, args.regimes),
        ventilation: !args.plant.no_ventilation,
        physical_bounds: !args.plant.no_physical_bounds,
        plant_nodes_per_layer: args.plant.plant_nodes_per_layer,
        custom_plant: None,
        observe_air_only: false,
        spec: spec.clone(),
        threads: args.threads.map_or_else(default_threads, NonZeroUsize::get),
        substep_s: args.plant.substep_s,
        loop_settings: None,
        loop_tuning_hours: args.plant.loop_tuning_days.map(|d| d.get() * 24),
    };
    crate::cli::simulate::hourly_defaults(&mut config, &args.strategies);
    config
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let started = Instant::now();
    check_strategy_names(&args.strategies)?;
    let (site, site_file) = load_site(&args.site)?;
    let out = &args.out;
    let spec = SpecFile::read(&args.spec.clone().unwrap_or_else(default_spec_path))?;
    let options = FitOptions {
        seed: args.seed,
        regimes: args.regimes,
        ..FitOptions::default()
    };
    options.check()?;
    let nightly = nightly_plan(&args, &site)?;
    let site = match &nightly {
        Some((rule, nights)) => site.with_extra_import(history_import(&site, rule, nights, options.horizon)),
        None => site,
    };
    let data = prepare_site(&site, site_file, out, options.horizon)?;
    eprintln!(
        "imported {} observation hours into {}",
        data.observations.rows.len(),
        data.observations.file.path.display()
    );
    let (forecasts, [artifact, wide]) = fit_artifacts(&args, &site, &data, &spec, &options)?;
    write_audit(out, &artifact, &site, &data, &forecasts)?;
    let config = simulate_config(&args, &spec);
    if let Some((rule, nights)) = nightly {
        let inputs = NightlyInputs {
            site: &site,
            data: &data,
            spec: &spec,
            options: &options,
            work: &out.join("nights"),
            frozen: (artifact.clone(), wide.clone()),
        };
        let opts = NightlyOptions {
            rule,
            aci: args
                .aci_gamma
                .iter()
                .map(|&gamma| Aci {
                    gamma,
                    target: options.epsilon,
                })
                .collect(),
            forecaster: args.forecaster,
            threads: config.threads,
        };
        return run_nightly(&inputs, &opts, &nights, &config, out, started);
    }
    let req = EvalRequest {
        site: &site,
        observations: &data.observations,
        forecasts: &forecasts,
        season: site.eval,
        hours: args.hours,
        config,
        out,
    };
    let (_, written) = evaluate(&req, &artifact, Some(&wide))?;
    print!("{}", written.tables_markdown);
    eprintln!(
        "run took {:.1} s; reports in {}",
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

/// The strategies of the nightly evaluation: each named strategy switching
/// to its night's artifact (the climate computer's loop does not retrain:
/// it runs in the frozen evaluation), and per adaptive rule the adapted
/// variants `<name>_aci<γ>` with the rule's scales and season coverage.
fn nightly_strategy_list(
    retrained: &[Night],
    opts: &NightlyOptions,
    config: &SimulateConfig,
    epsilon: f64,
) -> anyhow::Result<(Vec<Strategy>, Vec<Adapted>)> {
    let names: Vec<String> = config
        .strategies
        .iter()
        .filter(|n| !crate::simulate::strategies::needs_loop_tuning(n))
        .cloned()
        .collect();
    let mut list = nightly_strategies(&names, retrained)?;
    let mut adapted = Vec::new();
    for aci in &opts.aci {
        let scales = aci_scales(retrained, aci);
        let cov = season_coverage(retrained, Some(&scales), epsilon);
        let nights: Vec<_> = retrained
            .iter()
            .enumerate()
            .map(|(j, n)| {
                let mut n = n.clone();
                n.artifact = Arc::new(scaled(
                    &n.artifact,
                    scales.ambient[j],
                    scales.solar[j],
                    scales.clear_sky[j],
                ));
                n
            })
            .collect();
        let names: Vec<String> = config
            .strategies
            .iter()
            .filter(|n| ADAPTED.contains(&n.as_str()))
            .cloned()
            .collect();
        if !names.is_empty() {
            for mut s in nightly_strategies(&names, &nights)? {
                s.name = format!("{}_aci{}", s.name, aci.gamma);
                list.push(s);
            }
        }
        adapted.push((*aci, scales, cov));
    }
    Ok((list, adapted))
}

/// `nightly.md` and `nightly.json`: the nights, their coverage and the adaptive rules.
fn write_nightly_reports(
    out: &Path,
    retrained: &[Night],
    rule: &HistoryRule,
    coverage: &[SeasonCoverage],
    adapted: &[Adapted],
) -> anyhow::Result<String> {
    let md = report_markdown(retrained, rule, coverage, adapted);
    let md_path = out.join("nightly.md");
    write_file_atomic(&md_path, md.as_bytes()).with_context(|| format!("writing {}", md_path.display()))?;
    let json = serde_json::json!({
        "history_rule": rule.to_string(),
        "aci": adapted.iter().map(|(a, s, c)| serde_json::json!({"rule": a, "scales": s, "coverage": c})).collect::<Vec<_>>(),
        "coverage": coverage,
        "nights": retrained.iter().map(|n| serde_json::json!({
            "start_utc": format_utc(n.start_utc),
            "fit_s": n.fit_s,
            "spans": spans_text(&n.spans),
            "kept_previous": n.kept_previous,
        })).collect::<Vec<_>>(),
    });
    let json_path = out.join("nightly.json");
    write_file_atomic(&json_path, format!("{json:#}\n").as_bytes())
        .with_context(|| format!("writing {}", json_path.display()))?;
    Ok(md)
}

/// The evaluation with nightly retraining: retrain, simulate with the
/// nights' artifacts, write the usual reports plus `nightly.md` / `nightly.json`.
fn run_nightly(
    inputs: &NightlyInputs,
    opts: &NightlyOptions,
    nights: &[(i64, usize)],
    config: &SimulateConfig,
    out: &Path,
    started: Instant,
) -> anyhow::Result<ExitCode> {
    let t0 = Instant::now();
    let mut last = usize::MAX;
    let retrained = retrain_nightly(inputs, opts, nights, |done, total| {
        if done != last && (done % 10 == 0 || done == total) {
            eprintln!("retrained {done}/{total} nights");
            last = done;
        }
    })?;
    eprintln!("nightly retraining took {:.1} s", t0.elapsed().as_secs_f64());
    let epsilon = inputs.options.epsilon;
    let coverage = season_coverage(&retrained, None, epsilon);
    let (list, adapted) = nightly_strategy_list(&retrained, opts, config, epsilon)?;
    let weather = spliced_weather(&retrained);
    let reference = retrained[0].artifact.clone();
    let mut progress = Progress::stderr(list.len(), weather.len());
    let sim = simulate_strategies(&reference, list, weather, config, |done, _| progress.tick(done))?;
    progress.finish();
    let site = inputs.site;
    let end = nights
        .last()
        .map_or(site.eval.start_utc, |&(m, h)| m + h as i64 * HOUR_S);
    let ctx = ReportContext {
        site: site.name.clone(),
        train_season: [
            format!("nightly: {}", opts.rule),
            format_utc(nights.first().map_or(site.eval.start_utc, |n| n.0)),
        ],
        eval_season: [format_utc(site.eval.start_utc), format_utc(end)],
    };
    let written = write_reports(out, &sim, &reference, &ctx)
        .with_context(|| format!("writing the reports into {}", out.display()))?;
    let md = write_nightly_reports(out, &retrained, &opts.rule, &coverage, &adapted)?;
    print!("{}", written.tables_markdown);
    print!("\n{md}");
    eprintln!(
        "run took {:.1} s; reports in {}",
        started.elapsed().as_secs_f64(),
        out.display()
    );
    Ok(ExitCode::SUCCESS)
}

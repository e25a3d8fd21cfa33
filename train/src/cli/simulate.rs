//! `ddrmpc-train simulate`: the closed-loop evaluation (ARCHITECTURE §8) of every
//! strategy over a season, and its reports.

use std::num::NonZeroUsize;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::load;
use ddrmpc_online::time::{format_utc, HOUR_S};

use crate::cli::args::{PlantArgs, SiteData};
use crate::formats::{ForecastArchive, Observations};
use crate::pipeline::artifact_inputs;
use crate::plantlog::{design, LinearPlant, PlantDesign, DESIGNS};
use crate::simulate::climate_computer::{LoopSettings, Tuning};
use crate::simulate::data::{eval_weather, Location};
use crate::simulate::progress::Progress;
use crate::simulate::report::{write_reports, ReportContext, Written};
use crate::simulate::strategies::{all_names, decides_inside_the_hour, default_names, needs_loop_tuning};
use crate::simulate::{simulate, tune_loop, SimulateConfig, Simulation};
use crate::site::{Season, Site};
use crate::spec::{default_spec_path, GreenhouseSpec, SpecFile};

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SeasonArg {
    Eval,
    Train,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The site and where its data come from.
    #[command(flatten)]
    pub data: SiteData,
    /// Artifact (`*.ddrmpc`) of the paper's setting (ε = 0.05, 45 calibration samples).
    #[arg(long)]
    pub artifact: PathBuf,
    /// Artifact fitted with daily calibration (`fit --calibration daily`), for DDRMPC_wide.
    #[arg(long)]
    pub artifact_wide: Option<PathBuf>,
    /// Season to run over.
    #[arg(long, value_enum, default_value_t = SeasonArg::Eval)]
    pub season: SeasonArg,
    /// Only the first N decision hours of the season.
    #[arg(long)]
    pub hours: Option<usize>,
    /// Comma-separated strategy names [default: PB, RBC, CEMPC, RMPC_0..6, DDRMPC and the
    /// DDRMPC_lcs family; `all`: every strategy; the `_wide` ones only with --artifact-wide].
    #[arg(long, value_delimiter = ',')]
    pub strategies: Vec<String>,
    /// The plant: vents, physical bounds, nodes per layer.
    #[command(flatten)]
    pub plant: PlantArgs,
    /// A greenhouse that is not the controllers' model, built on
    /// `--plant-spec` (`spec`, `params`, `finer`, `sky`, `crop`, `mixed`, as
    /// for `log --plant`); the controllers then see its air temperature only.
    #[arg(long, conflicts_with = "plant_nodes_per_layer")]
    pub plant_design: Option<String>,
    /// The spec the `--plant-design` plant is built on [default: data/greenhouse.toml].
    #[arg(long, requires = "plant_design")]
    pub plant_spec: Option<PathBuf>,
    /// The controllers see the air temperature only and estimate the other
    /// nodes with the artifact's Kalman predictor (always with --plant-design).
    #[arg(long)]
    pub observe_air_only: bool,
    /// Greenhouse spec the artifact was fitted with [default: data/greenhouse.toml].
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Worker threads [default: available cores].
    #[arg(long)]
    pub threads: Option<NonZeroUsize>,
    /// Report directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Everything a run of the evaluation needs besides the artifacts.
#[derive(Debug, Clone)]
pub struct EvalRequest<'a> {
    pub site: &'a Site,
    pub observations: &'a Observations,
    /// The archive the artifact plans with.
    pub forecasts: &'a ForecastArchive,
    pub season: Season,
    pub hours: Option<usize>,
    pub config: SimulateConfig,
    pub out: &'a Path,
}

/// Default worker count: the machine's cores.
pub fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, NonZeroUsize::get)
}

/// The strategy list: the given names; none given, the default set
/// ([`default_names`]); `all`, every strategy (the `_wide` ones only with a
/// wide artifact, the `DDRMPC_reg` family only with regimes).
pub fn strategy_names(given: &[String], have_wide: bool, have_regimes: bool) -> Vec<String> {
    let listed = if given.iter().any(|s| s == "all") {
        all_names()
    } else if given.is_empty() {
        default_names()
    } else {
        Vec::new()
    };
    if !listed.is_empty() {
        listed
            .into_iter()
            .filter(|n| have_wide || !crate::simulate::strategies::needs_wide(n))
            .filter(|n| have_regimes || !crate::simulate::strategies::needs_regimes(n))
            .collect()
    } else {
        given
            .iter()
            .map(|s| s.trim().to_string())
            .filter(|s| !s.is_empty())
            .collect()
    }
}

/// Tune the climate computer's loop on the training season when a strategy
/// needs it and the configuration does not carry tuned settings.
fn tune_if_needed(
    req: &EvalRequest,
    artifact: &Arc<Artifact>,
    config: &mut SimulateConfig,
) -> anyhow::Result<Option<crate::simulate::climate_computer::Tuning>> {
    if config.loop_settings.is_some() || !config.strategies.iter().any(|n| needs_loop_tuning(n)) {
        return Ok(None);
    }
    let site = req.site;
    let started = Instant::now();
    let train = eval_weather(
        &req.observations.rows,
        &req.forecasts.rows,
        Location {
            latitude_deg: site.latitude_deg,
            longitude_deg: site.longitude_deg,
        },
        site.train.start_utc,
        config
            .loop_tuning_hours
            .map_or(site.train.hours(), |h| h.min(site.train.hours())),
        artifact.horizon,
    )
    .with_context(|| {
        format!(
            "the training season's weather for tuning LOOP, from {}",
            req.observations.file.path.display()
        )
    })?;
    let tuning = tune_loop(artifact, &train, config)?;
    eprintln!(
        "tuned LOOP on the training season ({} settings) in {:.1} s: {}",
        tuning.candidates.len(),
        started.elapsed().as_secs_f64(),
        describe(&tuning.chosen)
    );
    config.loop_settings = Some(tuning.chosen);
    Ok(Some(tuning))
}

/// Simulate and write the reports; prints progress on a terminal.
pub fn evaluate(
    req: &EvalRequest,
    artifact: &Arc<Artifact>,
    wide: Option<&Arc<Artifact>>,
) -> anyhow::Result<(Simulation, Written)> {
    let site = req.site;
    if artifact.schedule.utc_offset_h != site.utc_offset_h {
        anyhow::bail!(
            "the artifact's schedule is for UTC{:+} but site {} is at UTC{:+}",
            artifact.schedule.utc_offset_h,
            site.path.display(),
            site.utc_offset_h
        );
    }
    let observations = &req.observations.rows;
    let archive = &req.forecasts.rows;
    let season_hours = req.season.hours();
    let hours = match req.hours {
        Some(n) if n > season_hours => {
            anyhow::bail!("--hours {n} is longer than the season ({season_hours} hours)")
        }
        Some(n) => n,
        None => season_hours,
    };
    let location = Location {
        latitude_deg: site.latitude_deg,
        longitude_deg: site.longitude_deg,
    };
    let weather = eval_weather(
        observations,
        archive,
        location,
        req.season.start_utc,
        hours,
        artifact.horizon,
    )
    .with_context(|| {
        format!(
            "weather of {} and {}",
            req.observations.file.path.display(),
            req.forecasts.path().display()
        )
    })?;
    let mut config = req.config.clone();
    let tuning = tune_if_needed(req, artifact, &mut config)?;
    let started = Instant::now();
    let mut progress = Progress::stderr(config.strategies.len(), weather.len());
    let sim = simulate(artifact, wide, weather, &config, |done, _total| progress.tick(done))?;
    progress.finish();
    eprintln!(
        "simulated {} strategies × {} hours in {:.1} s",
        sim.trajectories.len(),
        sim.weather.len(),
        started.elapsed().as_secs_f64()
    );
    let end = req.season.start_utc + hours as i64 * HOUR_S;
    let ctx = ReportContext {
        site: site.name.clone(),
        train_season: [format_utc(site.train.start_utc), format_utc(site.train.end_utc)],
        eval_season: [format_utc(req.season.start_utc), format_utc(end)],
    };
    let mut written = write_reports(req.out, &sim, artifact, &ctx)
        .with_context(|| format!("writing the reports into {}", req.out.display()))?;
    if let Some(t) = &tuning {
        let path = req.out.join("loop_tuning.md");
        crate::formats::write_file_atomic(&path, tuning_markdown(t).as_bytes())
            .with_context(|| format!("writing {}", path.display()))?;
        written.files.push(path);
    }
    Ok((sim, written))
}

/// On an hourly plant (`--substep-s 3600`, or a `--plant-design` plant) the
/// strategies that decide inside the hour are left out of the default set
/// (and of `all`); named, they are refused with the reason.
pub fn hourly_defaults(config: &mut SimulateConfig, given: &[String]) {
    let listed = given.is_empty() || given.iter().any(|s| s == "all");
    if listed && config.substep_s >= 3600.0 {
        config.strategies.retain(|n| !decides_inside_the_hour(n));
    }
}

/// One line of a loop's settings.
pub fn describe(s: &LoopSettings) -> String {
    let mut out = format!(
        "margin {:.2} K, air loop K_p {} T_i {:.0} min",
        s.margin_k,
        s.air.kp,
        s.air.ti_s / 60.0
    );
    if let Some(w) = s.water {
        out.push_str(&format!(
            " (K of water per K), water loop K_p {:.0} W/K T_i {:.0} min, heating curve {}",
            w.kp,
            w.ti_s / 60.0,
            if s.heating_curve { "on" } else { "off" }
        ));
    } else {
        out.push_str(" (W/K)");
    }
    out.push_str(&format!(
        ", day setpoint reached {:.0} min before the floor rises after a {:.0}-min ramp",
        s.lead_s / 60.0,
        s.ramp_s / 60.0
    ));
    out
}

/// `loop_tuning.md`: the tuning rule, the chosen settings, every candidate.
pub fn tuning_markdown(t: &Tuning) -> String {
    use std::fmt::Write as _;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# LOOP tuned on the training season ({:.0} days)
",
        t.train_days
    );
    let _ = writeln!(
        s,
        "Rule: every gain setting at every margin of the sweep; LOOP is the least energy with no checked hour below \
         the floor and at most {} K·min below the floor per day of the training season.\n",
        crate::simulate::climate_computer::TUNING_DEGREE_MIN_PER_DAY
    );
    let _ = writeln!(
        s,
        "LOOP: {}
",
        describe(&t.chosen)
    );
    let all: Vec<&crate::simulate::climate_computer::Candidate> = t.candidates.iter().collect();
    for (title, list) in [
        ("The tuned gains at every margin", t.margin_sweep()),
        ("Every candidate", all),
    ] {
        let _ = writeln!(
            s,
            "## {title}
"
        );
        let _ = writeln!(
            s,
            "| settings | energy [MWh] | violation hours | below floor [K·min] | safe |"
        );
        let _ = writeln!(s, "|---|---|---|---|---|");
        for c in list {
            let _ = writeln!(
                s,
                "| {} | {:.2} | {} | {:.1} | {} |",
                describe(&c.settings),
                c.energy_mwh,
                c.violation_hours,
                c.degree_minutes,
                if c.safe(t.train_days) { "yes" } else { "no" }
            );
        }
        let _ = writeln!(s);
    }
    s
}

/// The named plant design on `spec` (default: data/greenhouse.toml).
pub fn plant_design(name: &str, spec: Option<&Path>) -> anyhow::Result<PlantDesign> {
    let path = spec.map_or_else(default_spec_path, Path::to_path_buf);
    let base = GreenhouseSpec::load(&path)?;
    design(name, &base)
        .ok_or_else(|| anyhow::anyhow!("--plant-design {name:?}: unknown (known: {})", DESIGNS.join(", ")))
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let artifact = Arc::new(load(&args.artifact)?.into_inner());
    let wide = match &args.artifact_wide {
        Some(p) => Some(Arc::new(load(p)?.into_inner())),
        None => None,
    };
    let (site, data, forecasts) = artifact_inputs(&artifact, &args.data.files(), false)?;
    if let Some(w) = &wide {
        if w.post_processing != artifact.post_processing {
            anyhow::bail!("--artifact-wide has another post-processing than --artifact: the strategies would plan with different forecasts");
        }
    }
    let config = SimulateConfig {
        strategies: strategy_names(
            &args.strategies,
            wide.is_some(),
            artifact.sets.solar_regimes.is_some() && wide.as_ref().is_none_or(|w| w.sets.solar_regimes.is_some()),
        ),
        ventilation: !args.plant.no_ventilation,
        physical_bounds: !args.plant.no_physical_bounds,
        plant_nodes_per_layer: args.plant.plant_nodes_per_layer,
        observe_air_only: args.observe_air_only || args.plant_design.is_some(),
        custom_plant: match &args.plant_design {
            None => None,
            Some(name) => Some(
                LinearPlant::build(&plant_design(name, args.plant_spec.as_deref())?)
                    .closed_loop_plant(&artifact.model.states, artifact.model.dt_s)
                    .with_context(|| format!("--plant-design {name}"))?,
            ),
        },
        spec: SpecFile::read(&args.spec.clone().unwrap_or_else(default_spec_path))?,
        threads: args.threads.map_or_else(default_threads, NonZeroUsize::get),
        substep_s: args.plant.substep_s,
        loop_settings: None,
        loop_tuning_hours: args.plant.loop_tuning_days.map(|d| d.get() * 24),
    };
    let mut config = config;
    if config.custom_plant.is_some() {
        // A --plant-design plant steps hourly (its sky term is hourly).
        config.substep_s = 3600.0;
    }
    hourly_defaults(&mut config, &args.strategies);
    let req = EvalRequest {
        site: &site,
        observations: &data.observations,
        forecasts: &forecasts,
        season: match args.season {
            SeasonArg::Eval => site.eval,
            SeasonArg::Train => site.train,
        },
        hours: args.hours,
        config,
        out: &args.out,
    };
    let (_, written) = evaluate(&req, &artifact, wide.as_ref())?;
    print!("{}", written.tables_markdown);
    for f in &written.files {
        eprintln!("wrote {}", f.display());
    }
    Ok(ExitCode::SUCCESS)
}

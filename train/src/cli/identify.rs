//! `ddrmpc-train identify`: fit the RC model's physical parameters to a
//! greenhouse log (`formats/log.rs`), validate on its held-out part, write
//! the identified spec. On a pipe-heated spec the log carries the measured
//! water (`pipe_c`) and the rail's conductance and capacity are fitted too;
//! the identified spec must still pass the rail's design-load check
//! (`discretize::GreenhouseModel::from_spec`), or nothing is written.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context;
use ddrmpc_online::encoding::{hex, sha256, write_atomic};
use ddrmpc_online::time::format_utc;

use crate::discretize::GreenhouseModel;
use crate::formats::log::read_log;
use crate::identify::params::Param;
use crate::identify::record::{spec_toml, IdentificationRecord, Notes, ParameterRecord, RmseRecord};
use crate::identify::{default_params, identify, Identification, IdentifyOptions, PartRmse, Validation};
use crate::rc::NodeResolution;
use crate::spec::{default_spec_path, GreenhouseSpec};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Greenhouse log CSV (`time_utc,air_c,heating_w,temp_c,ghi_w_m2`, hourly UTC;
    /// with `pipe_c`, the measured pipe water, on a pipe-heated spec).
    #[arg(long)]
    pub log: PathBuf,
    /// Spec to start from [default: data/greenhouse.toml].
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// Identified spec to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Prediction horizon H [h] of the fitted error and the reported H-step RMSE.
    #[arg(long, default_value_t = 5)]
    pub horizon: usize,
    /// Share of the log's hours, at its end, held out from the fit.
    #[arg(long, default_value_t = 0.5)]
    pub holdout_fraction: f64,
    /// Parameters to fit (comma-separated) [default: envelope-ua,air-capacity,
    /// solar-transmittance,solar-to-air,floor-capacity, and on a pipe-heated
    /// spec pipe-heat-transfer,pipe-capacity].
    #[arg(long, value_enum, value_delimiter = ',')]
    pub params: Vec<Param>,
    /// Air at or above this is taken as vented and not predicted [°C].
    #[arg(long, default_value_t = 34.5)]
    pub max_air_c: f64,
    /// Hours at the start of the log (and after a gap in heating or weather) before the first window.
    #[arg(long, default_value_t = 24)]
    pub burn_in_h: usize,
}

fn rmse_records(output: Option<&str>, model: &str, part: &str, r: &PartRmse, horizon: usize) -> [RmseRecord; 2] {
    let finite = |v: f64| v.is_finite().then_some(v);
    [(1, &r.one_step), (horizon, &r.h_step)].map(|(lead, l)| RmseRecord {
        output: output.map(str::to_string),
        model: model.to_string(),
        part: part.to_string(),
        lead_h: lead,
        n_all: l.n_all,
        n_night: l.n_night,
        n_sunlit: l.n_sunlit,
        all_k: finite(l.all_k),
        night_k: finite(l.night_k),
        sunlit_k: finite(l.sunlit_k),
    })
}

/// The `[identification]` table of `id`.
pub fn record(id: &Identification, log: &Path, start_spec: &Path) -> anyhow::Result<IdentificationRecord> {
    let digest = |p: &Path| -> anyhow::Result<String> {
        Ok(hex(&sha256(&std::fs::read(p).with_context(|| {
            format!("reading {} to record its SHA-256", p.display())
        })?)))
    };
    let o = &id.options;
    let mut rmse = Vec::new();
    for (output, v) in [
        (None, Some(&id.validation)),
        (Some("pipe"), id.pipe_validation.as_ref()),
    ] {
        let Some(v) = v else { continue };
        for (model, part, r) in [
            ("spec", "fit", &v.spec_fit),
            ("identified", "fit", &v.identified_fit),
            ("spec", "holdout", &v.spec_holdout),
            ("identified", "holdout", &v.identified_holdout),
        ] {
            rmse.extend(rmse_records(output, model, part, r, o.horizon));
        }
    }
    Ok(IdentificationRecord {
        log: log.display().to_string(),
        log_sha256: digest(log)?,
        start_spec: start_spec.display().to_string(),
        start_spec_sha256: digest(start_spec)?,
        horizon_h: o.horizon,
        fit_start_utc: format_utc(id.fit_start_utc),
        holdout_start_utc: format_utc(id.holdout_start_utc),
        end_utc: format_utc(id.end_utc),
        windows_fit: id.windows_fit,
        windows_holdout: id.windows_holdout,
        optimiser: "argmin trust region (Steihaug) on the Gauss-Newton Hessian, central-difference Jacobian".into(),
        iterations: id.iterations,
        termination: id.termination.clone(),
        cost_start: id.cost_start,
        cost_end: id.cost_end,
        process_std_air_k: o.noise.process_std_air_k,
        process_std_other_k: o.noise.process_std_other_k,
        measurement_std_k: o.noise.measurement_std_k,
        pipe_measurement_std_k: id.pipe_weight.map(|_| o.noise.pipe_measurement_std_k),
        pipe_residual_weight: id.pipe_weight,
        parameters: id
            .estimates
            .iter()
            .map(|e| ParameterRecord {
                name: e.param.name().to_string(),
                unit: e.param.unit().to_string(),
                spec_value: e.spec_value,
                value: e.value,
                std: e.std.is_finite().then_some(e.std),
                determined: e.determined(),
            })
            .collect(),
        rmse,
    })
}

/// Comments before the keys each fitted parameter wrote.
fn notes(id: &Identification) -> Notes {
    let mut n = Notes::new();
    for e in &id.estimates {
        let what = format!(
            "identified: {} = {} ± {} {} (start spec {}){}",
            e.param.name(),
            sig(e.value),
            sig(e.std),
            e.param.unit(),
            sig(e.spec_value),
            if e.determined() {
                ""
            } else {
                "; NOT determined by the data"
            }
        );
        let keys: &[&str] = match e.param {
            Param::EnvelopeUa => &[
                "infiltration.air_changes_per_h",
                "elements.roof.inside_surface_w_per_m2k",
                "elements.walls.inside_surface_w_per_m2k",
            ],
            Param::AirCapacity => &["air.internal_mass_multiplier"],
            Param::SolarTransmittance => &["solar.transmittance"],
            Param::SolarToAir => &["solar.to_air_fraction"],
            Param::FloorCapacity => &["elements.floor.layers[0].density_kg_per_m3"],
            Param::FloorFilm => &["elements.floor.inside_surface_w_per_m2k"],
            Param::GroundResistance => &["ground.slab_to_ground_resistance_m2k_per_w"],
            Param::PipeHeatTransfer => &["heater.pipe.heat_transfer_factor"],
            Param::PipeCapacity => &["heater.pipe.capacity_factor"],
        };
        let scaled = matches!(e.param, Param::EnvelopeUa | Param::FloorCapacity);
        for k in keys {
            let text = if scaled {
                format!(
                    "{what}\n(scaled by {:.4} with the other keys of {})",
                    e.value / e.spec_value,
                    e.param.name()
                )
            } else {
                what.clone()
            };
            n.insert(k.to_string(), text);
        }
    }
    n
}

/// Four significant digits.
pub fn sig(v: f64) -> String {
    if !v.is_finite() {
        return format!("{v}");
    }
    if v == 0.0 {
        return "0".into();
    }
    let digits = (3 - v.abs().log10().floor() as i32).max(0) as usize;
    format!("{v:.digits$}")
}

fn rmse_cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3}")
    } else {
        "—".into()
    }
}

/// The estimates and the RMSE table as text (Markdown tables).
pub fn report_text(id: &Identification) -> String {
    let mut s = String::new();
    let h = id.options.horizon;
    let _ = writeln!(
        s,
        "fit part {} to {} ({} windows), held out {} to {} ({} windows); H = {h} h",
        format_utc(id.fit_start_utc),
        format_utc(id.holdout_start_utc),
        id.windows_fit,
        format_utc(id.holdout_start_utc),
        format_utc(id.end_utc),
        id.windows_holdout
    );
    let _ = writeln!(
        s,
        "optimiser: {} iterations, {}; cost ½Σe² {} → {} K²\n",
        id.iterations,
        id.termination,
        sig(id.cost_start),
        sig(id.cost_end)
    );
    let _ = writeln!(s, "| parameter | unit | start spec | identified | std | determined |");
    let _ = writeln!(s, "|---|---|---:|---:|---:|---|");
    for e in &id.estimates {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} |",
            e.param.name(),
            e.param.unit(),
            sig(e.spec_value),
            sig(e.value),
            sig(e.std),
            if e.determined() { "yes" } else { "no" }
        );
    }
    rmse_table(&mut s, "air temperature", &id.validation, h);
    if let (Some(v), Some(w)) = (&id.pipe_validation, id.pipe_weight) {
        let _ = writeln!(
            s,
            "\npipe water: its errors weigh {w:.3} against the air's in the cost (the ratio of the two \
             predicted innovation stds at the start spec)"
        );
        rmse_table(&mut s, "pipe water", v, h);
    }
    s
}

/// One RMSE table (Markdown) of `what`.
fn rmse_table(s: &mut String, what: &str, v: &Validation, h: usize) {
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "| {what} RMSE [K] | part | 1-step all / night / sunlit | {h}-step all / night / sunlit |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for (model, part, r) in [
        ("spec", "fit", &v.spec_fit),
        ("identified", "fit", &v.identified_fit),
        ("spec", "held out", &v.spec_holdout),
        ("identified", "held out", &v.identified_holdout),
    ] {
        let l = |x: &crate::identify::predict::LeadRmse| {
            format!(
                "{} / {} / {}",
                rmse_cell(x.all_k),
                rmse_cell(x.night_k),
                rmse_cell(x.sunlit_k)
            )
        };
        let _ = writeln!(s, "| {model} | {part} | {} | {} |", l(&r.one_step), l(&r.h_step));
    }
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec_path = args.spec.clone().unwrap_or_else(default_spec_path);
    let base = GreenhouseSpec::load(&spec_path)?;
    let log = read_log(&args.log)?;
    eprintln!("{}: {}", args.log.display(), log.report);
    let options = IdentifyOptions {
        params: if args.params.is_empty() {
            default_params(&base)
        } else {
            args.params.clone()
        },
        horizon: args.horizon,
        holdout_fraction: args.holdout_fraction,
        burn_in_h: args.burn_in_h,
        max_air_c: args.max_air_c,
        ..IdentifyOptions::default()
    };
    let id = identify(&base, &log, &options).with_context(|| format!("identifying from {}", args.log.display()))?;
    if let Err(e) = GreenhouseModel::from_spec(id.spec.clone(), NodeResolution::PerElement) {
        print!("{}", report_text(&id));
        anyhow::bail!(
            "the identified spec is refused, so {} is not written: {e}\n(the log's greenhouse, as identified, \
             fails the spec's check; the table above has its values)",
            args.output.display()
        );
    }
    let rec = record(&id, &args.log, &spec_path)?;
    let header = format!(
        "Greenhouse spec identified by `ddrmpc-train identify` from the log {}\n\
         (hours {} to {}, held out from {}), starting from {}.\n\
         Fitted keys carry a comment with the value, its standard error and the start value;\n\
         the [identification] table at the end records the fit and its validation.",
        args.log.display(),
        format_utc(id.fit_start_utc),
        format_utc(id.end_utc),
        format_utc(id.holdout_start_utc),
        spec_path.display()
    );
    let text = spec_toml(&id.spec, &header, &notes(&id), Some(&rec));
    // What is written must be a spec the toolchain reads, with this record.
    let origin = args.output.display().to_string();
    let back = GreenhouseSpec::parse(&text, &origin).context("the identified spec does not read back")?;
    anyhow::ensure!(
        back.identification.as_ref() == Some(&rec),
        "the identified spec's record does not read back"
    );
    write_atomic(&args.output, text.as_bytes()).with_context(|| format!("writing {}", args.output.display()))?;
    print!("{}", report_text(&id));
    println!("wrote {}", args.output.display());
    Ok(ExitCode::SUCCESS)
}

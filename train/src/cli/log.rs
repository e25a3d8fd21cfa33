//! `ddrmpc-train log`: the log a greenhouse that is not the model would
//! write (`plantlog.rs`), heated by a thermostat with a random setpoint
//! schedule over a site's real observed weather. A pipe-heated spec's plant
//! logs its water too (`pipe_c`).

use std::fmt::Write as _;
use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Context};
use ddrmpc_online::encoding::write_atomic;
use ddrmpc_online::time::{format_utc, parse_utc, HOUR_S};

use crate::cli::identify::sig;
use crate::formats::log::log_csv_string;
use crate::identify::params::ALL;
use crate::identify::record::{spec_toml, Notes};
use crate::import::{import_site, ImportOptions};
use crate::plantlog::{design, generate_log, LinearPlant, LogOptions, PlantDesign, DESIGNS};
use crate::site::Site;
use crate::spec::{default_spec_path, GreenhouseSpec};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Plant: spec, params, finer, sky, crop or mixed (see `plantlog.rs`).
    #[arg(long)]
    pub plant: String,
    /// Site whose observed weather drives the plant (`data/sites/*.toml`).
    #[arg(long)]
    pub site: PathBuf,
    /// Spec the plant is built on [default: data/greenhouse.toml].
    #[arg(long)]
    pub spec: Option<PathBuf>,
    /// First logged hour, `YYYY-MM-DD` (00:00 UTC) or `YYYY-MM-DDTHH:MM:SSZ`;
    /// the log and its 7-day warm-up must lie in the site's imported seasons.
    #[arg(long)]
    pub start: String,
    /// Logged days.
    #[arg(long, default_value_t = 14)]
    pub days: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Log CSV to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Also write the plant's own parameter values as a spec (for a plant of
    /// the model's structure, the values identification should recover).
    #[arg(long)]
    pub truth: Option<PathBuf>,
}

/// The plant's figures as text: structure and the value of every parameter.
pub fn describe(d: &PlantDesign) -> String {
    let mut s = format!("plant {}: {}\n", d.name, d.description);
    let p = LinearPlant::build(d);
    let _ = writeln!(s, "states: {}", p.states.join(", "));
    let _ = writeln!(
        s,
        "structure {} the controller's model",
        if d.structure_matches() {
            "matches"
        } else {
            "differs from"
        }
    );
    for param in ALL.into_iter().filter(|p| p.applies(&d.spec)) {
        let _ = writeln!(
            s,
            "  {:<20} {:>12} {}",
            param.name(),
            sig(param.value(&d.spec)),
            param.unit()
        );
    }
    s
}

pub fn parse_start(text: &str) -> anyhow::Result<i64> {
    let full = if text.len() == 10 {
        format!("{text}T00:00:00Z")
    } else {
        text.to_string()
    };
    let t = parse_utc(&full).with_context(|| format!("--start {text:?}"))?;
    if t % HOUR_S != 0 {
        bail!("--start {text:?} is not on the hour");
    }
    Ok(t)
}

pub fn run(args: Args) -> anyhow::Result<ExitCode> {
    let spec_path = args.spec.clone().unwrap_or_else(default_spec_path);
    let base = GreenhouseSpec::load(&spec_path)?;
    let Some(d) = design(&args.plant, &base) else {
        bail!(
            "--plant {:?}: unknown plant (known: {})",
            args.plant,
            DESIGNS.join(", ")
        );
    };
    if args.days == 0 {
        bail!("--days must be at least 1");
    }
    let start = parse_start(&args.start)?;
    let site = Site::load(&args.site)?;
    let (weather, _, _) = import_site(&site, ImportOptions::default())
        .with_context(|| format!("importing site {}", args.site.display()))?;
    let plant = LinearPlant::build(&d);
    let options = LogOptions::new(start, args.days * 24, args.seed);
    let log = generate_log(&plant, &weather, &options).with_context(|| format!("site {}", args.site.display()))?;
    write_atomic(&args.output, log_csv_string(&log.rows).as_bytes())
        .with_context(|| format!("writing {}", args.output.display()))?;
    print!("{}", describe(&d));
    println!(
        "logged {} h from {} ({} vented{}), seed {}; wrote {}",
        log.rows.len(),
        format_utc(start),
        log.vented_hours,
        if plant.pipe.is_some() {
            format!(
                ", {} at the boiler's high limit; with the pipe water, pipe_c",
                log.water_limited_hours
            )
        } else {
            String::new()
        },
        args.seed,
        args.output.display()
    );
    if let Some(truth) = &args.truth {
        let header = format!(
            "The parameter values of plant `{}` ({}), built on {}.{}",
            d.name,
            d.description,
            spec_path.display(),
            if d.structure_matches() {
                ""
            } else {
                "\nIts structure differs from the controller's model: these values are not a model of it."
            }
        );
        write_atomic(truth, spec_toml(&d.spec, &header, &Notes::new(), None).as_bytes())
            .with_context(|| format!("writing {}", truth.display()))?;
        println!("wrote {}", truth.display());
    }
    Ok(ExitCode::SUCCESS)
}

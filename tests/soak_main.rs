//! `ddrmpc-soak`: the long soak of the frozen controller (see `soak.rs`).
//!
//! ```text
//! ddrmpc-soak --artifact FILE --work DIR [--requests N] [--malformed-every K]
//!             [--modes ddrmpc,rmpc:3,...] [--season-hours N] [--online BIN] [--json]
//! ```
//! `--online` defaults to the `ddrmpc-online` beside this binary (the same
//! profile directory). Exit 0 when every valid line was answered, every
//! malformed line got an error and the controller exited 0; 1 otherwise;
//! 2 for bad arguments.
#![forbid(unsafe_code)]

use std::path::PathBuf;
use std::process::ExitCode;

use ddrmpc_e2e::soak::{run_soak, SoakOptions};

const USAGE: &str = "usage: ddrmpc-soak --artifact FILE --work DIR [--requests N] [--malformed-every K] \
                     [--modes ddrmpc,rmpc:3,...] [--season-hours N] [--online BIN] [--json]";

fn parse() -> Result<(SoakOptions, bool), String> {
    let exe = std::env::current_exe().map_err(|e| e.to_string())?;
    let mut opts = SoakOptions {
        online: exe.with_file_name(format!("ddrmpc-online{}", std::env::consts::EXE_SUFFIX)),
        artifact: PathBuf::new(),
        work: PathBuf::new(),
        requests: 100_000,
        malformed_every: 100,
        modes: Vec::new(),
        rss_every: 1000,
        season_hours: 0,
    };
    let mut json = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--artifact" => opts.artifact = value("--artifact")?.into(),
            "--work" => opts.work = value("--work")?.into(),
            "--online" => opts.online = value("--online")?.into(),
            "--requests" => opts.requests = value("--requests")?.parse().map_err(|e| format!("--requests: {e}"))?,
            "--malformed-every" => {
                opts.malformed_every = value("--malformed-every")?
                    .parse()
                    .map_err(|e| format!("--malformed-every: {e}"))?
            }
            "--season-hours" => {
                opts.season_hours = value("--season-hours")?
                    .parse()
                    .map_err(|e| format!("--season-hours: {e}"))?
            }
            "--modes" => opts.modes = value("--modes")?.split(',').map(String::from).collect(),
            "--json" => json = true,
            other => return Err(format!("unknown argument {other:?}")),
        }
    }
    if opts.artifact.as_os_str().is_empty() || opts.work.as_os_str().is_empty() {
        return Err("--artifact and --work are required".into());
    }
    Ok((opts, json))
}

fn main() -> ExitCode {
    let (opts, json) = match parse() {
        Ok(p) => p,
        Err(e) => {
            eprintln!("ddrmpc-soak: {e}\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    match run_soak(&opts) {
        Ok(r) => {
            if json {
                println!("{}", serde_json::to_string_pretty(&r).expect("report as JSON"));
            } else {
                println!("{r}");
            }
            let ok = r.errors_for_valid == 0 && r.answers_for_malformed == 0 && r.exit_ok;
            if ok {
                ExitCode::SUCCESS
            } else {
                ExitCode::from(1)
            }
        }
        Err(e) => {
            eprintln!("ddrmpc-soak: {e}");
            ExitCode::from(1)
        }
    }
}

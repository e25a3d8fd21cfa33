//! `ddrmpc-online --artifact FILE [--explain] [--no-physical-bounds]`: the
//! frozen controller. JSON Lines on stdin, one answer per line on stdout
//! (`ddrmpc_online::protocol`), logs on stderr.
//!
//! Exit codes: 0 at end of input or when stdout is closed (broken pipe);
//! 1 an I/O error on stdin/stdout; 2 bad arguments; 10–20 an unusable
//! artifact (the refusal's code, `ddrmpc_online::encoding`).
#![forbid(unsafe_code)]

use std::io::{self, BufReader};
use std::path::PathBuf;
use std::process::ExitCode;

use ddrmpc_online::encoding::load;
use ddrmpc_online::protocol::{serve, ServeEnd, ServeOptions, Server};

const USAGE: &str = "usage: ddrmpc-online --artifact FILE [--explain] [--no-physical-bounds]

Reads JSON Lines requests on stdin and answers each with one JSON line on stdout.
  --artifact FILE         the controller artifact (*.ddrmpc) written by `ddrmpc-train fit`
  --explain               add the policy (h, M) and the step's inputs to every answer
  --no-physical-bounds    drop the sunshine-is-never-negative bound (the paper's formulation)";

struct Options {
    artifact: PathBuf,
    serve: ServeOptions,
}

enum Parsed {
    Run(Options),
    Exit(String),
}

fn parse_args(args: impl Iterator<Item = String>) -> Result<Parsed, String> {
    let mut artifact = None;
    let mut serve = ServeOptions::default();
    let mut args = args.peekable();
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--artifact" => match args.next() {
                Some(v) if !v.starts_with("--") => artifact = Some(PathBuf::from(v)),
                _ => return Err("--artifact needs a FILE".into()),
            },
            s if s.starts_with("--artifact=") => artifact = Some(PathBuf::from(&s["--artifact=".len()..])),
            "--explain" => serve.explain = true,
            "--no-physical-bounds" => serve.controller.physical_bounds = false,
            "-h" | "--help" => return Ok(Parsed::Exit(USAGE.into())),
            "-V" | "--version" => return Ok(Parsed::Exit(format!("ddrmpc-online {}", env!("CARGO_PKG_VERSION")))),
            other => return Err(format!("unexpected argument {other:?}")),
        }
    }
    let artifact = artifact.ok_or("missing --artifact FILE")?;
    Ok(Parsed::Run(Options { artifact, serve }))
}

fn main() -> ExitCode {
    let options = match parse_args(std::env::args().skip(1)) {
        Ok(Parsed::Run(o)) => o,
        Ok(Parsed::Exit(text)) => {
            println!("{text}");
            return ExitCode::SUCCESS;
        }
        Err(msg) => {
            eprintln!("ddrmpc-online: error: {msg}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    let artifact = match load(&options.artifact) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("ddrmpc-online: error: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    eprintln!(
        "ddrmpc-online: serving {} (site {}, H = {}, created {})",
        options.artifact.display(),
        artifact.site.name,
        artifact.horizon,
        artifact.provenance.created_at_utc
    );
    let mut server = Server::new(artifact, options.serve);
    let stdin = io::stdin().lock();
    let stdout = io::stdout().lock();
    // stdout's own line buffering is bypassed by the per-line flush.
    match serve(&mut server, BufReader::new(stdin), stdout) {
        Ok((end, stats)) => {
            let how = match end {
                ServeEnd::Eof => "end of input",
                ServeEnd::OutputClosed => "output closed",
            };
            eprintln!(
                "ddrmpc-online: {how}: {} answers, {} errors",
                stats.answered, stats.errors
            );
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("ddrmpc-online: error: I/O: {e}");
            ExitCode::from(1)
        }
    }
}

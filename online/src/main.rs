//! `ddrmpc-online --artifact FILE [--explain] [--no-physical-bounds] [--no-reload]`:
//! the frozen controller. JSON Lines on stdin, one answer per line on stdout
//! (`ddrmpc_online::protocol`), logs on stderr.
//!
//! A new artifact written over FILE (or any change of FILE, and a SIGHUP) is
//! picked up before the next request, once it has loaded and validated; a
//! file it refuses leaves the old artifact answering (`ddrmpc_online::reload`).
//! `--no-reload` pins the artifact loaded at start-up.
//!
//! Exit codes: 0 at end of input or when stdout is closed (broken pipe);
//! 1 an I/O error on stdin/stdout; 2 bad arguments; 10–20 an unusable
//! artifact (the refusal's code, `ddrmpc_online::encoding`).
#![forbid(unsafe_code)]

use std::io::{self, BufReader};
use std::path::PathBuf;
use std::process::ExitCode;

use ddrmpc_online::protocol::{serve_with, ServeEnd, ServeOptions, Server};
use ddrmpc_online::reload::Reloader;

const USAGE: &str = "usage: ddrmpc-online --artifact FILE [--explain] [--no-physical-bounds] [--no-reload]

Reads JSON Lines requests on stdin and answers each with one JSON line on stdout.
  --artifact FILE         the controller artifact (*.ddrmpc) written by `ddrmpc-train fit`;
                          a new FILE (or SIGHUP) is loaded before the next request, and
                          swapped in only if it loads, validates and fits the running one
  --explain               add the policy (h, M) and the step's inputs to every answer
  --no-physical-bounds    drop the sunshine-is-never-negative bound (the paper's formulation)
  --no-reload             keep the artifact loaded at start-up whatever happens to FILE";

struct Options {
    artifact: PathBuf,
    serve: ServeOptions,
    reload: bool,
}

enum Parsed {
    Run(Options),
    Exit(String),
}

fn parse_args(args: impl Iterator<Item = String>) -> Result<Parsed, String> {
    let mut artifact = None;
    let mut serve = ServeOptions::default();
    let mut reload = true;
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
            "--no-reload" => reload = false,
            "-h" | "--help" => return Ok(Parsed::Exit(USAGE.into())),
            "-V" | "--version" => return Ok(Parsed::Exit(format!("ddrmpc-online {}", env!("CARGO_PKG_VERSION")))),
            other => return Err(format!("unexpected argument {other:?}")),
        }
    }
    let artifact = artifact.ok_or("missing --artifact FILE")?;
    Ok(Parsed::Run(Options {
        artifact,
        serve,
        reload,
    }))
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
    let (loaded, mut reloader) = match Reloader::start(&options.artifact, options.reload) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("ddrmpc-online: error: {e}");
            return ExitCode::from(e.exit_code());
        }
    };
    let mut server = Server::from_loaded(loaded, options.serve);
    let hup = watch_sighup(&reloader);
    let a = server.artifact();
    eprintln!(
        "ddrmpc-online: serving {} ({}, site {}, H = {}; {})",
        options.artifact.display(),
        server.artifact_id(),
        a.site.name,
        a.horizon,
        match (options.reload, hup) {
            (false, _) => "pinned by --no-reload",
            (true, true) => "reloaded when the file changes or on SIGHUP",
            (true, false) => "reloaded when the file changes",
        }
    );
    let stdin = io::stdin().lock();
    let stdout = io::stdout().lock();
    // stdout's own line buffering is bypassed by the per-line flush.
    let served = serve_with(&mut server, BufReader::new(stdin), stdout, |server| {
        if let Some(note) = reloader.check(server) {
            eprintln!("ddrmpc-online: {note}");
        }
    });
    match served {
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

/// SIGHUP sets the reloader's flag (and no longer ends the process, which is
/// its default action); `false` when the handler could not be registered.
#[cfg(unix)]
fn watch_sighup(reloader: &Reloader) -> bool {
    match signal_hook::flag::register(signal_hook::consts::SIGHUP, reloader.hup_flag()) {
        Ok(_) => true,
        Err(e) => {
            eprintln!("ddrmpc-online: cannot handle SIGHUP ({e}); the artifact is reloaded on file changes only");
            false
        }
    }
}

#[cfg(not(unix))]
fn watch_sighup(_reloader: &Reloader) -> bool {
    false
}

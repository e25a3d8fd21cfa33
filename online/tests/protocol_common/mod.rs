//! The example artifact, requests and a serving loop the protocol tests
//! (`protocol.rs`, `protocol_errors.rs`) share.
#![allow(dead_code)] // each test binary uses its own part of these helpers

use std::io::{self, Cursor, Write};

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, hex, sha256};
use ddrmpc_online::protocol::{serve, ServeEnd, ServeOptions, Server};
use ddrmpc_online::time::{format_utc, parse_utc};
use serde_json::{json, Value};

pub const H: usize = 6;

pub fn artifact() -> Artifact {
    example_artifact(H)
}

/// 05:00 local standard time in New York: the day floor starts at t + 1 h.
pub fn t0() -> i64 {
    parse_utc("2018-01-05T10:00:00Z").unwrap()
}

pub fn request(t: i64, mode: &str) -> Value {
    let mut r = json!({
        "time_utc": format_utc(t),
        "state_c": [15.0, 14.0, 5.0, 4.0],
        "forecast": {"temp_c": [-5.0, -4.5, -4.0, -3.0, -2.0, -1.0], "cloud_okta": [8.0, 7.0, 5.0, 3.0, 2.0, 2.0]},
        "mode": mode,
    });
    if mode == "rmpc" {
        r["omega"] = json!(6);
    }
    r
}

pub fn run(server: &mut Server, lines: &[String]) -> Vec<Value> {
    let input = lines.join("\n") + "\n";
    let mut out = Vec::new();
    let (end, _) = serve(server, Cursor::new(input.into_bytes()), &mut out).unwrap();
    assert_eq!(end, ServeEnd::Eof);
    let text = String::from_utf8(out).unwrap();
    text.lines()
        .map(|l| serde_json::from_str(l).expect("every output line is JSON"))
        .collect()
}

pub fn explaining() -> Server {
    Server::new(
        ddrmpc_online::encoding::validate(artifact()).unwrap(),
        ServeOptions {
            explain: true,
            ..ServeOptions::default()
        },
    )
}

pub fn floats(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(|x| x.as_f64().unwrap()).collect()
}

/// A writer whose reader has gone away.
pub struct ClosedPipe;

impl Write for ClosedPipe {
    fn write(&mut self, _: &[u8]) -> io::Result<usize> {
        Err(io::Error::from(io::ErrorKind::BrokenPipe))
    }
    fn flush(&mut self) -> io::Result<()> {
        Ok(())
    }
}

/// `"artifact"` of an answer from `a` as written by `encode`.
pub fn expected_id(a: &Artifact) -> Value {
    json!({
        "sha256": hex(&sha256(&encode(a)))[..16],
        "created_at_utc": a.provenance.created_at_utc,
    })
}

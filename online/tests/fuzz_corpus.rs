//! The fuzz targets' checks (`ddrmpc_online::fuzz_checks`) replayed without
//! a fuzzer: over the committed seeds and regressions (`fuzz/seeds/`,
//! `fuzz/regressions/`), and over deterministic damage of valid inputs
//! (every header byte changed, truncations, payload bit flips under a valid
//! checksum, request lines cut at every byte).
//!
//! `DDRMPC_WRITE_FUZZ_SEEDS=1 cargo test -p ddrmpc-online --test fuzz_corpus`
//! rewrites the generated seeds in `fuzz/seeds/` (see fuzz/README.md) and
//! then fails, so that a rewrite is never taken for a check.

use std::path::{Path, PathBuf};

use ddrmpc_online::artifact::FORMAT_VERSION;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{decode, encode, sha256, HEADER_BYTES, MAGIC};
use ddrmpc_online::fuzz_checks::{artifact_bytes, protocol_bytes, PROTOCOL_FUZZ_HORIZON};
use ddrmpc_online::protocol::{ServeOptions, Server};
use serde_json::json;

const WRITE_SEEDS_ENV: &str = "DDRMPC_WRITE_FUZZ_SEEDS";

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../fuzz")
}

/// Run `check` on every file of the target's seeds and regressions; returns
/// how many seeds there were.
fn replay(target: &str, check: fn(&[u8])) -> usize {
    let mut seeds = 0;
    for (kind, dir) in [
        ("seeds", fuzz_dir().join("seeds").join(target)),
        ("regressions", fuzz_dir().join("regressions").join(target)),
    ] {
        let Ok(entries) = std::fs::read_dir(&dir) else {
            assert_eq!(kind, "regressions", "{} is missing", dir.display());
            continue;
        };
        let mut paths: Vec<PathBuf> = entries.map(|e| e.unwrap().path()).filter(|p| p.is_file()).collect();
        paths.sort();
        for p in paths {
            if p.extension().is_some_and(|e| e == "md") {
                continue;
            }
            let bytes = std::fs::read(&p).unwrap();
            eprintln!("{target}: {}", p.display());
            check(&bytes);
            if kind == "seeds" {
                seeds += 1;
            }
        }
    }
    seeds
}

fn artifact_seeds() -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    for h in [1, 3, 6] {
        let file = encode(&example_artifact(h));
        let mut whole = vec![1u8];
        whole.extend_from_slice(&file);
        out.push((format!("example-h{h}-file.bin"), whole));
        let mut payload = vec![0u8];
        payload.extend_from_slice(&file[HEADER_BYTES..]);
        out.push((format!("example-h{h}-payload.bin"), payload));
    }
    out
}

fn request_lines() -> Vec<String> {
    let h = PROTOCOL_FUZZ_HORIZON;
    let t = |i: i64| ddrmpc_online::time::format_utc(1_515_585_600 + 3600 * i);
    let temps: Vec<f64> = (0..h).map(|k| -4.0 + k as f64).collect();
    let okta = vec![6.0; h];
    let ghi: Vec<f64> = (0..h).map(|k| 50.0 * k as f64).collect();
    vec![
        json!({"id": 1, "time_utc": t(0), "state_c": [14.0, 12.0, 3.0, 4.0], "forecast": {"temp_c": temps, "cloud_okta": okta}}),
        json!({"id": 2, "time_utc": t(1), "air_c": 15.5, "forecast": {"temp_c": temps, "ghi_w_m2": ghi}}),
        json!({"id": "x", "time_utc": t(2), "air_c": 16.0, "forecast": {"temp_c": temps, "cloud_okta": okta}, "mode": "rmpc", "omega": 3}),
        json!({"time_utc": t(3), "air_c": 17.0, "forecast": {"temp_c": temps, "cloud_okta": okta}, "mode": "cempc"}),
        json!({"time_utc": t(3), "state_c": [18.0, 12.0, 3.0, 4.0], "forecast": {"temp_c": temps, "ghi_w_m2": ghi}, "mode": "ddrmpc-lead"}),
        json!({"time_utc": t(5), "air_c": 19.0, "forecast": {"temp_c": temps, "cloud_okta": okta}, "mode": "ddrmpc"}),
    ]
    .into_iter()
    .map(|v| v.to_string())
    .collect()
}

fn protocol_seeds() -> Vec<(String, Vec<u8>)> {
    let lines = request_lines();
    let mut out = vec![("day.jsonl".to_string(), (lines.join("\n") + "\n").into_bytes())];
    for (i, l) in lines.iter().enumerate() {
        out.push((format!("line-{i}.jsonl"), l.clone().into_bytes()));
    }
    out.push((
        "crlf-blank.jsonl".into(),
        format!("\r\n  \n{}\r\n", lines[0]).into_bytes(),
    ));
    out
}

fn write_seeds(target: &str, seeds: &[(String, Vec<u8>)]) {
    let dir = fuzz_dir().join("seeds").join(target);
    std::fs::create_dir_all(&dir).unwrap();
    for (name, bytes) in seeds {
        ddrmpc_online::encoding::write_atomic(dir.join(name), bytes).unwrap();
    }
}

#[test]
fn committed_seeds_are_the_generated_ones() {
    let targets = [("artifact", artifact_seeds()), ("protocol", protocol_seeds())];
    if std::env::var_os(WRITE_SEEDS_ENV).is_some() {
        for (target, seeds) in &targets {
            write_seeds(target, seeds);
        }
        // Never a pass: what was just written would be compared with itself.
        panic!("seeds written under fuzz/seeds/: commit them and run again without {WRITE_SEEDS_ENV}");
    }
    for (target, seeds) in targets {
        for (name, bytes) in &seeds {
            let path = fuzz_dir().join("seeds").join(target).join(name);
            let committed = std::fs::read(&path)
                .unwrap_or_else(|e| panic!("{}: {e} (write the seeds with {WRITE_SEEDS_ENV}=1)", path.display()));
            assert!(
                &committed == bytes,
                "{} is stale: rewrite with {WRITE_SEEDS_ENV}=1 (format change?)",
                path.display()
            );
        }
    }
}

#[test]
fn artifact_corpus_replays() {
    assert_eq!(replay("artifact", artifact_bytes), artifact_seeds().len());
}

#[test]
fn protocol_corpus_replays() {
    assert_eq!(replay("protocol", protocol_bytes), protocol_seeds().len());
}

/// The artifact contract (ARCHITECTURE §6): the header guards the whole
/// file, so no damaged header or cut file may load.
fn assert_refused(file: &[u8], what: &str) {
    match decode(file) {
        Ok(_) => panic!("{what}: a damaged file loaded"),
        Err(e) => assert!(
            (10..=20).contains(&e.exit_code()),
            "{what}: exit code {}",
            e.exit_code()
        ),
    }
}

#[test]
fn damaged_artifacts_pass_the_artifact_checks() {
    let file = encode(&example_artifact(3));
    assert!(decode(&file).is_ok(), "the undamaged file loads");
    // Every header byte changed, as a whole file.
    for i in 0..HEADER_BYTES {
        let mut f = file.clone();
        f[i] ^= 0xa5;
        assert_refused(&f, &format!("header byte {i} changed"));
        let mut input = vec![1u8];
        input.extend_from_slice(&f);
        artifact_bytes(&input);
    }
    // Truncations of the file, and of the payload under a valid checksum
    // (bincode must find the end of the data).
    let payload = &file[HEADER_BYTES..];
    for k in 0..40 {
        let cut = file.len() * k / 40;
        assert_refused(&file[..cut], &format!("file cut at {cut} of {} bytes", file.len()));
        let mut input = vec![1u8];
        input.extend_from_slice(&file[..cut]);
        artifact_bytes(&input);
        let cut = payload.len() * k / 40;
        let mut input = vec![0u8];
        input.extend_from_slice(&payload[..cut]);
        assert_refused(
            &wrapped(&payload[..cut]),
            &format!("payload cut at {cut} under a valid checksum"),
        );
        artifact_bytes(&input);
    }
    // Bit flips and byte changes inside the payload with a valid checksum:
    // bincode and validation must refuse or accept, never panic.
    let mut state = 0x9e37_79b9_7f4a_7c15_u64;
    for _ in 0..400 {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let pos = (state % payload.len() as u64) as usize;
        let mut p = payload.to_vec();
        p[pos] = match state >> 60 {
            0..=7 => p[pos] ^ (1 << ((state >> 32) % 8)),
            8..=11 => 0xff,
            _ => 0x00,
        };
        let mut input = vec![0u8];
        input.extend_from_slice(&p);
        artifact_bytes(&input);
    }
}

/// `payload` under a correct header (what `artifact_bytes` does for an even first byte).
fn wrapped(payload: &[u8]) -> Vec<u8> {
    let mut f = Vec::with_capacity(HEADER_BYTES + payload.len());
    f.extend_from_slice(&MAGIC);
    f.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    f.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    f.extend_from_slice(&sha256(payload));
    f.extend_from_slice(payload);
    f
}

#[test]
fn request_lines_cut_at_every_byte_pass_the_protocol_checks() {
    let lines = request_lines();
    let whole = (lines.join("\n") + "\n").into_bytes();
    protocol_bytes(&whole);
    // The seed requests are served, not refused: the fuzzer starts from
    // inputs that reach the estimator and every mode's step.
    let mut server = Server::new(
        ddrmpc_online::encoding::validate(example_artifact(PROTOCOL_FUZZ_HORIZON)).unwrap(),
        ServeOptions::default(),
    );
    for l in &lines {
        let answer: serde_json::Value = serde_json::from_str(&server.respond(l)).unwrap();
        assert!(answer.get("heating_w").is_some(), "{l}\n→ {answer}");
    }
    // A valid line, the second request cut at each byte, a valid line (the
    // outer ones CEMPC and hours apart, so each case stays cheap).
    let cempc_at = |hour: &str| {
        lines[3]
            .replace("2018-01-10T15:00:00Z", hour)
            .replace("\"air_c\":17.0", "\"state_c\":[17.0,12.0,3.0,4.0]")
    };
    let (a, b, c) = (
        &cempc_at("2018-01-10T11:00:00Z"),
        &lines[1],
        &cempc_at("2018-01-11T00:00:00Z"),
    );
    assert!(
        a.contains("11:00") && a.contains("state_c") && c.contains("01-11"),
        "{a}\n{c}"
    );
    for cut in 0..=b.len() {
        let input = format!("{a}\n{}\n{c}\n", &b[..cut]);
        protocol_bytes(input.as_bytes());
    }
    // Bytes that are not text, NUL, lone CR, and a line beyond the limit.
    protocol_bytes(b"\xff\xfe\x00\n\r\n\x00\n");
    let long = "x".repeat(ddrmpc_online::fuzz_checks::PROTOCOL_FUZZ_LINE_BYTES + 1);
    protocol_bytes(format!("{long}\n{a}\n{long}\r\n").as_bytes());
}

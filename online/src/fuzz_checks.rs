//! The bodies of the fuzz targets (`fuzz/`, cargo-fuzz), kept here so that
//! `cargo test` replays the committed corpus through exactly the same checks
//! (`online/tests/fuzz_corpus.rs`). Each function panics when a property
//! fails; for any input it must return without panicking.

use crate::encoding::{self, HEADER_BYTES, MAGIC};
use crate::protocol::{serve, ServeEnd, ServeOptions, Server};

/// Longest line in the protocol target [bytes]: small, so that the fuzzer
/// reaches the line limit, and memory per run stays bounded.
pub const PROTOCOL_FUZZ_LINE_BYTES: usize = 4096;
/// The example artifact's horizon in the protocol target.
pub const PROTOCOL_FUZZ_HORIZON: usize = 3;

/// The artifact loader on arbitrary bytes. The first byte chooses what the
/// rest is: odd, a whole file (header and payload as given); even, a
/// payload, wrapped in a correct header (magic, version, length, SHA-256)
/// so that the fuzzer gets past the checksum into bincode and validation.
/// A refusal must name itself and its exit code; an accepted artifact must
/// validate and survive encode → decode unchanged.
pub fn artifact_bytes(data: &[u8]) {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let file = if mode % 2 == 1 {
        rest.to_vec()
    } else {
        let mut f = Vec::with_capacity(HEADER_BYTES + rest.len());
        f.extend_from_slice(&MAGIC);
        f.extend_from_slice(&crate::artifact::FORMAT_VERSION.to_le_bytes());
        f.extend_from_slice(&(rest.len() as u64).to_le_bytes());
        f.extend_from_slice(&encoding::sha256(rest));
        f.extend_from_slice(rest);
        f
    };
    match encoding::decode(&file) {
        Ok(a) => {
            let a = encoding::validate(a.into_inner()).expect("decode returned an artifact that does not validate");
            let again = encoding::decode(&encoding::encode(&a)).expect("a decoded artifact re-encodes");
            assert!(again == a, "encode → decode changed a decoded artifact");
        }
        Err(e) => {
            assert!(!e.to_string().is_empty(), "a refusal without a message");
            assert!(
                (10..=20).contains(&e.exit_code()),
                "exit code {} outside 10..=20",
                e.exit_code()
            );
        }
    }
}

/// The JSON Lines server (parser, validator, estimator, every mode's step)
/// on arbitrary input, with the example artifact: one answer line per
/// non-blank input line, each a JSON object with either `error` or a
/// heating power within [0, u_max].
pub fn protocol_bytes(data: &[u8]) {
    let artifact = encoding::fixture::example_valid(PROTOCOL_FUZZ_HORIZON);
    let u_max = artifact.u_max_w;
    let mut server = Server::new(
        artifact,
        ServeOptions {
            max_line_bytes: PROTOCOL_FUZZ_LINE_BYTES,
            ..ServeOptions::default()
        },
    );
    let mut out = Vec::new();
    let (end, stats) = serve(&mut server, data, &mut out).expect("serving into memory cannot fail");
    assert_eq!(end, ServeEnd::Eof);
    // Lines the server must answer, counted here independently of it.
    let newlines = data.iter().filter(|&&b| b == b'\n').count();
    let expected = data
        .split(|&b| b == b'\n')
        .enumerate()
        // The piece after the last newline is a line only if it has bytes.
        .filter(|(i, line)| !(*i == newlines && line.is_empty()))
        .filter(|(_, line)| {
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            line.len() > PROTOCOL_FUZZ_LINE_BYTES || !std::str::from_utf8(line).is_ok_and(|t| t.trim().is_empty())
        })
        .count();
    let text = std::str::from_utf8(&out).expect("answers are UTF-8");
    let answers: Vec<&str> = text.lines().collect();
    assert_eq!(answers.len(), expected, "answers for {expected} non-blank lines");
    assert_eq!((stats.answered + stats.errors) as usize, expected);
    assert!(
        out.is_empty() || out.ends_with(b"\n"),
        "the last answer is not terminated"
    );
    for a in answers {
        let v: serde_json::Value = serde_json::from_str(a).expect("an answer is JSON");
        let obj = v.as_object().expect("an answer is an object");
        if let Some(e) = obj.get("error") {
            assert!(e.as_str().is_some_and(|m| !m.is_empty()), "empty error: {a}");
        } else {
            let u = obj["heating_w"].as_f64().expect("heating_w is a number");
            assert!((0.0..=u_max).contains(&u), "heating {u} W outside [0, {u_max}]");
            assert!(obj["status"].is_string(), "no status: {a}");
        }
    }
}

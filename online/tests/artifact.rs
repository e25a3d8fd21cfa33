//! The artifact file format: round trips and every refusal, with its exit code.

use ddrmpc_online::artifact::{Artifact, FORMAT_VERSION};
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{
    decode, encode, load, sha256, validate, write_atomic, ArtifactError, HEADER_BYTES, MAGIC, MAX_PAYLOAD_BYTES,
};
use proptest::prelude::*;

fn bytes_with_payload(version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = MAGIC.to_vec();
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&sha256(payload));
    out.extend_from_slice(payload);
    out
}

/// A file whose header is right for `artifact`, whatever its contents: the
/// loader must then find the problem in the contents.
fn encode_unchecked(artifact: &Artifact) -> Vec<u8> {
    encode(artifact)
}

fn refusal(bytes: &[u8]) -> ArtifactError {
    match decode(bytes) {
        Ok(_) => panic!("decode accepted {} bytes it should refuse", bytes.len()),
        Err(e) => e,
    }
}

#[test]
fn round_trip_is_exact_and_deterministic() {
    for h in [1, 6, 12] {
        let a = example_artifact(h);
        validate(a.clone()).unwrap();
        let bytes = encode(&a);
        assert_eq!(&bytes[..8], &MAGIC);
        assert_eq!(u32::from_le_bytes(bytes[8..12].try_into().unwrap()), FORMAT_VERSION);
        assert_eq!(
            u64::from_le_bytes(bytes[12..20].try_into().unwrap()),
            (bytes.len() - HEADER_BYTES) as u64
        );
        assert_eq!(&bytes[20..52], &sha256(&bytes[52..]));
        assert_eq!(decode(&bytes).unwrap(), a);
        assert_eq!(
            encode(&a),
            bytes,
            "encoding must be byte-identical for the same artifact"
        );
    }
}

#[test]
fn write_atomic_then_load() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.ddrmpc");
    let a = example_artifact(6);
    write_atomic(&path, &encode(&a)).unwrap();
    // Overwriting replaces the file whole.
    let b = example_artifact(3);
    write_atomic(&path, &encode(&b)).unwrap();
    assert_eq!(load(&path).unwrap(), b);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(
        names,
        vec![std::ffi::OsString::from("x.ddrmpc")],
        "no temporary file may remain"
    );
}

#[test]
fn missing_file_is_an_io_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("absent.ddrmpc");
    let e = load(&path).unwrap_err();
    assert!(matches!(e, ArtifactError::Io { .. }), "{e:?}");
    assert_eq!(e.exit_code(), 10);
    assert!(e.to_string().contains("absent.ddrmpc"), "{e}");
    // A directory is not an artifact either.
    assert_eq!(load(dir.path()).unwrap_err().exit_code(), 10);
}

#[test]
fn empty_file() {
    let e = refusal(&[]);
    assert!(matches!(e, ArtifactError::Empty));
    assert_eq!(e.exit_code(), 11);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("empty.ddrmpc");
    std::fs::write(&path, b"").unwrap();
    let e = load(&path).unwrap_err();
    assert_eq!(e.exit_code(), 11);
    assert!(
        e.to_string().contains("empty.ddrmpc") && e.to_string().contains("empty"),
        "{e}"
    );
}

#[test]
fn every_truncation_is_refused_as_such() {
    let bytes = encode(&example_artifact(2));
    for len in 1..bytes.len() {
        let e = refusal(&bytes[..len]);
        let part = if len < HEADER_BYTES { "header" } else { "payload" };
        match e {
            ArtifactError::Truncated { part: p, actual, .. } => {
                assert_eq!(p, part, "at {len} bytes");
                let expected_actual = if len < HEADER_BYTES { len } else { len - HEADER_BYTES };
                assert_eq!(actual, expected_actual as u64);
            }
            other => panic!("{len} bytes: expected truncation, got {other}"),
        }
    }
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("cut.ddrmpc");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
    assert_eq!(load(&path).unwrap_err().exit_code(), 12);
}

#[test]
fn wrong_magic() {
    let mut bytes = encode(&example_artifact(2));
    bytes[0] = b'P';
    let e = refusal(&bytes);
    assert_eq!(e.exit_code(), 13);
    assert!(e.to_string().contains("not a DDRMPC artifact"), "{e}");
    // A text file, even a short one.
    assert_eq!(refusal(b"{\"a\": 1}\n").exit_code(), 13);
    assert_eq!(refusal(b"x").exit_code(), 13);
}

#[test]
fn unknown_version_says_which() {
    let payload = bincode_payload(&example_artifact(2));
    let e = refusal(&bytes_with_payload(FORMAT_VERSION + 98, &payload));
    assert_eq!(e.exit_code(), 14);
    let msg = e.to_string();
    assert!(
        msg.contains(&format!("{}", FORMAT_VERSION + 98)) && msg.contains(&format!("reads version {FORMAT_VERSION}")),
        "{msg}"
    );
}

#[test]
fn oversized_length_is_refused_before_reading() {
    let mut bytes = encode(&example_artifact(2));
    bytes[12..20].copy_from_slice(&u64::MAX.to_le_bytes());
    let e = refusal(&bytes);
    assert!(
        matches!(
            e,
            ArtifactError::Oversized {
                declared: u64::MAX,
                limit: MAX_PAYLOAD_BYTES
            }
        ),
        "{e:?}"
    );
    assert_eq!(e.exit_code(), 15);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("big.ddrmpc");
    std::fs::write(&path, &bytes).unwrap();
    assert_eq!(load(&path).unwrap_err().exit_code(), 15);
    // Just above the limit is refused, the limit itself is only truncated.
    bytes[12..20].copy_from_slice(&(MAX_PAYLOAD_BYTES + 1).to_le_bytes());
    assert_eq!(refusal(&bytes).exit_code(), 15);
    bytes[12..20].copy_from_slice(&MAX_PAYLOAD_BYTES.to_le_bytes());
    assert_eq!(refusal(&bytes).exit_code(), 12);
}

#[test]
fn any_flipped_payload_byte_fails_the_checksum() {
    let bytes = encode(&example_artifact(2));
    for i in HEADER_BYTES..bytes.len() {
        let mut damaged = bytes.clone();
        damaged[i] ^= 0x10;
        let e = refusal(&damaged);
        assert!(matches!(e, ArtifactError::Checksum { .. }), "byte {i}: {e}");
        assert_eq!(e.exit_code(), 16);
    }
    // A flipped checksum byte too.
    let mut damaged = bytes.clone();
    damaged[30] ^= 1;
    assert_eq!(refusal(&damaged).exit_code(), 16);
}

#[test]
fn undecodable_payload_names_bincode_and_the_limit() {
    let e = refusal(&bytes_with_payload(FORMAT_VERSION, &[0xff; 40]));
    assert_eq!(e.exit_code(), 17);
    assert!(
        e.to_string().contains("bincode") && e.to_string().contains(&MAX_PAYLOAD_BYTES.to_string()),
        "{e}"
    );
    // A huge declared string length inside the payload hits the byte limit
    // instead of allocating: format_version 1, horizon 1, dt_s, u_max_w, then
    // the first state name's length as a varint u64 marker (0xfd) + u64::MAX/2.
    let mut payload = vec![1u8, 1];
    payload.extend_from_slice(&3600f64.to_le_bytes());
    payload.extend_from_slice(&3e5f64.to_le_bytes());
    payload.push(0xfd);
    payload.extend_from_slice(&(u64::MAX / 2).to_le_bytes());
    let e = refusal(&bytes_with_payload(FORMAT_VERSION, &payload));
    assert_eq!(e.exit_code(), 17, "{e}");
}

#[test]
fn trailing_bytes_are_refused() {
    let mut bytes = encode(&example_artifact(2));
    bytes.extend_from_slice(b"\0\0\0");
    let e = refusal(&bytes);
    assert!(matches!(e, ArtifactError::TrailingBytes { extra: 3, .. }), "{e:?}");
    assert_eq!(e.exit_code(), 18);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("long.ddrmpc");
    std::fs::write(&path, &bytes).unwrap();
    let e = load(&path).unwrap_err();
    assert!(
        matches!(e.kind(), ArtifactError::TrailingBytes { extra: 3, .. }),
        "{e:?}"
    );
    // Inside a checksummed payload: the artifact ends before the payload does.
    let mut payload = bincode_payload(&example_artifact(2));
    payload.push(7);
    let e = refusal(&bytes_with_payload(FORMAT_VERSION, &payload));
    assert!(matches!(e, ArtifactError::TrailingBytes { extra: 1, .. }), "{e:?}");
}

fn bincode_payload(a: &Artifact) -> Vec<u8> {
    encode(a)[HEADER_BYTES..].to_vec()
}

fn inconsistent(change: impl FnOnce(&mut Artifact), field: &str) {
    let mut a = example_artifact(4);
    change(&mut a);
    let e = refusal(&encode_unchecked(&a));
    assert!(matches!(e, ArtifactError::Inconsistent(_)), "{field}: {e:?}");
    assert_eq!(e.exit_code(), 19);
    assert!(e.to_string().contains(field), "message should name {field}: {e}");
}

#[test]
fn inconsistent_dimensions_are_named() {
    inconsistent(|a| a.rmpc_sigma.pop().map(drop).unwrap(), "rmpc_sigma");
    inconsistent(
        |a| a.post_processing.as_mut().unwrap().solar_coef[0].push(0.0),
        "post_processing.solar_coef[0]",
    );
    inconsistent(
        |a| a.post_processing.as_mut().unwrap().temp_coef.pop().map(drop).unwrap(),
        "post_processing.temp_coef",
    );
    inconsistent(|a| a.estimator.gain.push(0.1), "estimator.gain");
    inconsistent(|a| a.estimator.process_noise_k2.clear(), "estimator.process_noise_k2");
    inconsistent(|a| a.model.a[2].push(0.0), "model.a[2]");
    inconsistent(|a| a.model.b_u.pop().map(drop).unwrap(), "model.b_u");
    inconsistent(|a| a.model.b_w.pop().map(drop).unwrap(), "model.b_w");
    inconsistent(|a| a.horizon = 5, "sets.ambient.q");
    inconsistent(|a| a.horizon = 0, "horizon");
    inconsistent(
        |a| a.sets.solar.support_vectors[1].pop().map(drop).unwrap(),
        "sets.solar.support_vectors[1]",
    );
    inconsistent(|a| a.sets.ambient.alpha.pop().map(drop).unwrap(), "sets.ambient.alpha");
    inconsistent(|a| a.sets.ambient.l.push(1.0), "sets.ambient.l");
    inconsistent(
        |a| a.sets.solar.calibration_scores.reverse(),
        "sets.solar.calibration_scores",
    );
    inconsistent(|a| a.sets.solar.order_statistic_k = 0, "sets.solar.order_statistic_k");
    inconsistent(|a| a.sets.solar.theta *= 1.5, "sets.solar.theta");
    inconsistent(|a| a.sets.ambient.n_calib += 1, "sets.ambient");
    inconsistent(|a| a.sets.ambient.nu = 0.0, "sets.ambient.nu");
    inconsistent(|a| a.model.dt_s = 0.0, "model.dt_s");
    inconsistent(|a| a.u_max_w = 0.0, "u_max_w");
    inconsistent(|a| a.schedule.day_start_h = 23, "schedule");
    inconsistent(|a| a.format_version = 6, "format_version");
    inconsistent(|a| a.model.disturbances.pop().map(drop).unwrap(), "model.disturbances");
}

/// The range checks of validate.rs, one field at a time, each named in the
/// refusal (exit code 19): the documented contract of ARCHITECTURE §6.
#[test]
fn out_of_range_fields_are_named() {
    inconsistent(
        |a| a.site.latitude_deg = 90.5,
        "site.latitude_deg = 90.5 is outside [-90, 90]",
    );
    inconsistent(|a| a.site.latitude_deg = -91.0, "site.latitude_deg");
    inconsistent(
        |a| a.site.longitude_deg = 180.5,
        "site.longitude_deg = 180.5 is outside [-180, 180]",
    );
    inconsistent(|a| a.site.longitude_deg = -181.0, "site.longitude_deg");
    inconsistent(
        |a| a.cost.penalty_kwh_per_k = 0.0,
        "cost.penalty_kwh_per_k = 0 is not positive",
    );
    inconsistent(|a| a.cost.penalty_kwh_per_k = -1.0, "cost.penalty_kwh_per_k");
    inconsistent(|a| a.rmpc_sigma[5] = 0.0, "rmpc_sigma[5] = 0 is not positive");
    inconsistent(|a| a.rmpc_sigma[0] = -0.1, "rmpc_sigma[0]");
    inconsistent(
        |a| a.estimator.process_noise_k2[2] = -0.01,
        "estimator.process_noise_k2[2] is negative",
    );
    inconsistent(
        |a| a.estimator.measurement_noise_k2 = -1e-3,
        "estimator.measurement_noise_k2 is negative",
    );
    inconsistent(
        |a| a.sets.ambient.epsilon = 1.0,
        "sets.ambient.epsilon = 1 is outside (0, 1)",
    );
    inconsistent(|a| a.sets.solar.beta = 0.0, "sets.solar.beta = 0 is outside (0, 1)");
    inconsistent(
        |a| a.sets.ambient.alpha[0] = 0.0,
        "sets.ambient.alpha[0] = 0 is not positive",
    );
    // The boundaries themselves are valid.
    for change in [
        (|a: &mut Artifact| a.site.latitude_deg = 90.0) as fn(&mut Artifact),
        |a| a.site.longitude_deg = -180.0,
        |a| a.estimator.measurement_noise_k2 = 0.0,
        |a| a.estimator.process_noise_k2[0] = 0.0,
    ] {
        let mut a = example_artifact(4);
        change(&mut a);
        decode(&encode_unchecked(&a)).expect("a boundary value is valid");
    }
}

fn clear_sky(a: &mut Artifact) -> &mut ddrmpc_online::artifact::ClearSkySet {
    a.sets.solar_clear_sky.as_mut().unwrap()
}

fn regimes(a: &mut Artifact) -> &mut ddrmpc_online::artifact::SolarRegimes {
    a.sets.solar_regimes.as_mut().unwrap()
}

#[test]
fn clear_sky_and_regime_sets_and_prefixes_are_checked() {
    // The clear-sky-unit set.
    inconsistent(
        |a| clear_sky(a).floor_w_m2 = 0.0,
        "sets.solar_clear_sky.floor_w_m2 = 0 is not positive",
    );
    inconsistent(
        |a| clear_sky(a).scale.push(1.0),
        "sets.solar_clear_sky.scale has 5 entries, expected horizon = 4",
    );
    inconsistent(
        |a| clear_sky(a).scale[3] = 0.0,
        "sets.solar_clear_sky.scale[3] = 0 is not positive",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes.clear(),
        "sets.solar_clear_sky.set.prefixes has 0 entries",
    );
    inconsistent(
        |a| clear_sky(a).set.alpha.pop().map(drop).unwrap(),
        "sets.solar_clear_sky.set.alpha",
    );
    // Prefixes: their q's size, scores, k* and θ.
    inconsistent(
        |a| clear_sky(a).set.prefixes.pop().map(drop).unwrap(),
        "sets.solar_clear_sky.set.prefixes has 3 entries",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes[1].q.push(vec![0.0; 2]),
        "sets.solar_clear_sky.set.prefixes[1].q",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes[2].calibration_scores.reverse(),
        "sets.solar_clear_sky.set.prefixes[2].calibration_scores are not ascending",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes[0].calibration_scores.pop().map(drop).unwrap(),
        "sets.solar_clear_sky.set.prefixes[0].calibration_scores has",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes[0].order_statistic_k = 0,
        "sets.solar_clear_sky.set.prefixes[0].order_statistic_k = 0",
    );
    inconsistent(
        |a| clear_sky(a).set.prefixes[3].theta *= 2.0,
        "sets.solar_clear_sky.set.prefixes[3].theta",
    );
    // The regimes.
    inconsistent(
        |a| a.sets.solar_clear_sky = None,
        "sets.solar_regimes is present but sets.solar_clear_sky",
    );
    inconsistent(
        |a| regimes(a).sun_min_w_m2 = 0.0,
        "sets.solar_regimes.sun_min_w_m2 = 0 is not positive",
    );
    inconsistent(
        |a| regimes(a).clear_index_min = 1.5,
        "sets.solar_regimes.clear_index_min = 1.5 is outside (0, 1]",
    );
    inconsistent(
        |a| regimes(a).clear_index_min = 0.0,
        "sets.solar_regimes.clear_index_min",
    );
    inconsistent(
        |a| regimes(a).regimes.pop().map(drop).unwrap(),
        "sets.solar_regimes.regimes has 2 entries, expected 3",
    );
    inconsistent(|a| regimes(a).regimes.swap(0, 2), "sets.solar_regimes.regimes[0].name");
    inconsistent(
        |a| regimes(a).regimes[1].fallback_reason.clear(),
        "sets.solar_regimes.regimes[1] has neither a set nor a fallback reason",
    );
    inconsistent(
        |a| regimes(a).regimes[2].set.as_mut().unwrap().scale[0] = -1.0,
        "sets.solar_regimes.regimes[2].set.scale[0]",
    );
    inconsistent(
        |a| regimes(a).regimes[0].set.as_mut().unwrap().set.theta *= 3.0,
        "sets.solar_regimes.regimes[0].set.set.theta",
    );
}

fn non_finite(change: impl FnOnce(&mut Artifact), field: &str) {
    let mut a = example_artifact(4);
    change(&mut a);
    let e = refusal(&encode_unchecked(&a));
    assert!(matches!(e, ArtifactError::NonFinite { .. }), "{field}: {e:?}");
    assert_eq!(e.exit_code(), 20);
    assert!(e.to_string().contains(field), "message should name {field}: {e}");
}

#[test]
fn non_finite_numbers_are_named() {
    non_finite(|a| a.model.a[1][3] = f64::NAN, "model.a[1][3]");
    non_finite(|a| a.model.b_u[0] = f64::INFINITY, "model.b_u[0]");
    non_finite(
        |a| a.sets.solar.support_vectors[3][2] = f64::NAN,
        "sets.solar.support_vectors[3][2]",
    );
    non_finite(|a| a.sets.ambient.theta = f64::NEG_INFINITY, "sets.ambient.theta");
    non_finite(|a| a.sets.ambient.q[0][0] = f64::NAN, "sets.ambient.q[0][0]");
    non_finite(|a| a.rmpc_sigma[5] = f64::INFINITY, "rmpc_sigma[5]");
    non_finite(|a| a.estimator.gain[2] = f64::NAN, "estimator.gain[2]");
    non_finite(|a| a.site.ground_c = f64::NAN, "site.ground_c");
    non_finite(|a| a.schedule.day_floor_c = f64::INFINITY, "schedule.day_floor_c");
    non_finite(|a| a.cost.penalty_kwh_per_k = f64::NAN, "cost.penalty_kwh_per_k");
}

#[test]
fn load_names_the_file_and_keeps_the_code() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.ddrmpc");
    let mut bytes = encode(&example_artifact(2));
    let last = bytes.len() - 1;
    bytes[last] ^= 0xff;
    std::fs::write(&path, &bytes).unwrap();
    let e = load(&path).unwrap_err();
    assert_eq!(e.exit_code(), 16);
    assert!(matches!(e.kind(), ArtifactError::Checksum { .. }));
    let msg = e.to_string();
    assert!(msg.contains("bad.ddrmpc") && msg.contains("checksum"), "{msg}");
}

/// Every refusal has its own exit code.
#[test]
fn exit_codes_are_distinct() {
    let io = ArtifactError::Io {
        path: "p".into(),
        source: std::io::Error::from(std::io::ErrorKind::NotFound),
    };
    let all = [
        io,
        ArtifactError::Empty,
        ArtifactError::Truncated {
            part: "header",
            expected: 52,
            actual: 1,
        },
        ArtifactError::BadMagic {
            found: String::new(),
            expected: String::new(),
        },
        ArtifactError::UnsupportedVersion { found: 2, supported: 1 },
        ArtifactError::Oversized { declared: 1, limit: 0 },
        ArtifactError::Checksum {
            expected: String::new(),
            actual: String::new(),
        },
        ArtifactError::Decode {
            limit: 0,
            message: String::new(),
        },
        ArtifactError::TrailingBytes {
            part: "payload",
            extra: 1,
        },
        ArtifactError::Inconsistent(String::new()),
        ArtifactError::NonFinite {
            field: String::new(),
            value: f64::NAN,
        },
    ];
    let mut codes: Vec<u8> = all.iter().map(ArtifactError::exit_code).collect();
    assert!(codes.iter().all(|&c| c >= 10 && c != 2));
    codes.sort_unstable();
    codes.dedup();
    assert_eq!(codes.len(), all.len());
}

fn finite() -> impl Strategy<Value = f64> {
    -1e6..1e6f64
}

proptest! {
    // The same 48 cases on every run and machine: a fixed seed (the default
    // draws one per run), and failures persisted beside this file
    // (proptest-regressions/) to be committed.
    #![proptest_config(ProptestConfig {
        cases: 48,
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0002),
        ..ProptestConfig::default()
    })]

    /// Random valid contents (numbers, names, sizes) survive the round trip exactly.
    #[test]
    fn random_valid_artifacts_round_trip(
        h in 1usize..6,
        a_entries in proptest::collection::vec(finite(), 16),
        sv_shift in finite(),
        alpha_scale in 0.01..1.0f64,
        name in "\\PC{0,40}",
        seed in any::<u64>(),
        ground_c in -20.0..30.0f64,
        settings in proptest::collection::vec(("[a-z_]{1,10}", "\\PC{0,12}"), 0..5),
        extra_hours in proptest::collection::vec(any::<i64>(), 0..5),
    ) {
        let mut a = example_artifact(h);
        for (i, row) in a.model.a.iter_mut().enumerate() {
            for (j, v) in row.iter_mut().enumerate() {
                *v = a_entries[4 * i + j];
            }
        }
        for sv in &mut a.sets.solar.support_vectors {
            sv[0] += sv_shift;
        }
        for al in &mut a.sets.ambient.alpha {
            *al *= alpha_scale;
        }
        a.site.name = name;
        a.provenance.seed = seed;
        a.provenance.settings = settings;
        a.site.ground_c = ground_c;
        a.sets.ambient.train_hours_utc.extend(&extra_hours);
        a.sets.ambient.n_train += extra_hours.len();
        let bytes = encode(&a);
        prop_assert_eq!(decode(&bytes).unwrap(), a);
    }
}

//! One validation for every artifact (ARCHITECTURE §6): the state limit's
//! checks, a file of the previous format version refused by name, and an
//! artifact built in memory refused exactly as the same artifact decoded.

use ddrmpc_online::artifact::{Artifact, StateLimit, FORMAT_VERSION};
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{decode, encode, save, validate, ArtifactError, SaveError};

/// The example artifact with a limit on `state`.
fn limited(state: &str, max_c: f64) -> Artifact {
    let mut a = example_artifact(4);
    a.node_limit = Some(StateLimit {
        state: state.into(),
        max_c,
    });
    a
}

/// A change of an artifact and the field its refusal names.
type Damage = (&'static str, fn(&mut Artifact));

/// `a`'s refusal by [`validate`], which must be decode's too.
fn refused(a: Artifact) -> ArtifactError {
    let decoded = decode(&encode(&a)).expect_err("decode accepted it");
    let e = validate(a).expect_err("validate accepted it");
    assert_eq!(e.to_string(), decoded.to_string(), "in memory and decoded alike");
    assert_eq!(e.exit_code(), decoded.exit_code());
    e
}

#[test]
fn a_state_limit_round_trips() {
    let a = limited("floor", 30.0);
    let v = validate(a.clone()).expect("a limit on a state of the model");
    assert_eq!(v.node_limit(), Some((1, 30.0)));
    assert_eq!(decode(&encode(&a)).unwrap(), a);
    assert_eq!(validate(example_artifact(4)).unwrap().node_limit(), None);
}

#[test]
fn a_bad_state_limit_is_refused_naming_the_field() {
    let e = refused(limited("pipe", 90.0));
    assert_eq!(e.exit_code(), 19);
    let m = e.to_string();
    assert!(m.contains("node_limit.state") && m.contains("\"pipe\""), "{m}");
    assert!(m.contains("air, floor, roof, wall"), "names the model's states: {m}");
    // Outside the protocol's range for the state: [-60, 70] °C for a node
    // other than the pipe water.
    let m = refused(limited("floor", 80.0)).to_string();
    assert!(m.contains("node_limit.max_c = 80") && m.contains("[-60, 70]"), "{m}");
    let e = refused(limited("floor", f64::NAN));
    assert!(
        matches!(e, ArtifactError::NonFinite { ref field, .. } if field == "node_limit.max_c"),
        "{e}"
    );
    assert_eq!(e.exit_code(), 20);
    // The pipe water's own range, [0, 110] °C.
    let mut pipe = limited("pipe", 120.0);
    pipe.model.states[3] = "pipe".into();
    let m = refused(pipe.clone()).to_string();
    assert!(m.contains("node_limit.max_c = 120") && m.contains("[0, 110]"), "{m}");
    pipe.node_limit.as_mut().unwrap().max_c = 95.0;
    assert_eq!(validate(pipe).unwrap().node_limit(), Some((3, 95.0)));
}

#[test]
fn a_file_of_format_version_6_is_refused_with_what_to_do() {
    assert_eq!(FORMAT_VERSION, 7);
    let mut bytes = encode(&example_artifact(4));
    bytes[8..12].copy_from_slice(&6u32.to_le_bytes());
    let e = decode(&bytes).expect_err("a version 6 header");
    assert!(
        matches!(e, ArtifactError::UnsupportedVersion { found: 6, supported: 7 }),
        "{e:?}"
    );
    assert_eq!(e.exit_code(), 14);
    let m = e.to_string();
    assert!(m.contains("version 6") && m.contains("reads version 7"), "{m}");
    assert!(m.contains("refit"), "{m}");
    bytes[8..12].copy_from_slice(&8u32.to_le_bytes());
    let m = decode(&bytes).unwrap_err().to_string();
    assert!(m.contains("version 8") && m.contains("newer"), "{m}");
}

#[test]
fn an_artifact_built_in_memory_meets_the_decoders_checks() {
    // Each kind of refusal: a dimension, a range, a number, a version.
    let changes: [Damage; 4] = [
        ("rmpc_sigma", |a| {
            a.rmpc_sigma.pop();
        }),
        ("model.dt_s", |a| a.model.dt_s = -1.0),
        ("site.ground_c", |a| a.site.ground_c = f64::INFINITY),
        ("format_version", |a| a.format_version = 6),
    ];
    let dir = tempfile::tempdir().unwrap();
    for (field, change) in changes {
        let mut a = example_artifact(3);
        change(&mut a);
        let e = refused(a.clone());
        assert!(e.to_string().contains(field), "{field}: {e}");
        // The writer refuses it with the same reason and writes nothing.
        let path = dir.path().join("a.ddrmpc");
        match save(&path, &a) {
            Err(SaveError::Invalid { source, .. }) => assert_eq!(source.to_string(), e.to_string()),
            other => panic!("{field}: save gave {other:?}"),
        }
        assert!(!path.exists(), "{field}");
    }
}

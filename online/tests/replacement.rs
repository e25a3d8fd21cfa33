//! `Server::replacement`, the hand-over to a new artifact (main.rs, "a new
//! FILE … swapped in only if it loads, validates and fits the running
//! one"): the clients' requests carry H forecast values and `state_c` of
//! the model's length, stepped every `dt_s`, so an artifact with another
//! horizon, state count or time step is refused with the reason, and one
//! of the same structure takes over.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, validate, Loaded};
use ddrmpc_online::protocol::{ServeOptions, Server};

fn loaded(a: Artifact) -> Loaded {
    validate(&a).expect("the replacement itself is a valid artifact");
    let file_sha256 = ddrmpc_online::encoding::sha256(&encode(&a));
    Loaded {
        artifact: a,
        file_sha256,
    }
}

fn refusal(server: &Server, a: Artifact) -> String {
    match server.replacement(loaded(a)) {
        Ok(_) => panic!("an incompatible artifact took over"),
        Err(reason) => reason,
    }
}

/// The example artifact without its last state node: a valid 3-node model.
fn three_nodes() -> Artifact {
    let mut a = example_artifact(6);
    let m = &mut a.model;
    m.states.pop();
    m.a.pop();
    for row in &mut m.a {
        row.pop();
    }
    m.b_u.pop();
    m.b_v.pop();
    m.b_w.pop();
    a.estimator.gain.pop();
    a.estimator.process_noise_k2.pop();
    a
}

#[test]
fn another_structure_is_refused_and_the_same_taken() {
    let server = Server::new(example_artifact(6), ServeOptions::default());
    let e = refusal(&server, example_artifact(3));
    assert!(
        e.starts_with("incompatible: horizon H = 3 where the serving artifact has H = 6"),
        "{e}"
    );
    let e = refusal(&server, three_nodes());
    assert!(
        e.starts_with("incompatible: the model has 3 states where the serving artifact's has 4"),
        "{e}"
    );
    let mut half_hourly = example_artifact(6);
    half_hourly.dt_s = 1800.0;
    half_hourly.model.dt_s = 1800.0;
    let e = refusal(&server, half_hourly);
    assert!(
        e.starts_with("incompatible: time step 1800 s where the serving artifact's is 3600 s"),
        "{e}"
    );
    // Same structure, other contents: it takes over.
    let mut newer = example_artifact(6);
    newer.provenance.created_at_utc = "2018-05-01T00:00:00Z".into();
    newer.site.ground_c = 12.0;
    let next = server
        .replacement(loaded(newer.clone()))
        .expect("a compatible artifact");
    assert_eq!(next.artifact(), &newer);
}

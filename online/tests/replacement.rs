//! `Server::replacement`, the hand-over to a new artifact (main.rs, "a new
//! FILE … swapped in only if it loads, validates and fits the running
//! one"): the clients' requests carry H forecast values and `state_c` of
//! the model's length, stepped every `dt_s`, so an artifact with another
//! horizon, state count or time step is refused with the reason, and one
//! of the same structure takes over. The state estimator restarts with the
//! new artifact (ARCHITECTURE §7, "Hot reload"): its model may differ, so
//! the old one's prior is not carried into it.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::{encode, validate, Loaded};
use ddrmpc_online::protocol::{ServeOptions, Server};

fn loaded(a: Artifact) -> Loaded {
    let file_sha256 = ddrmpc_online::encoding::sha256(&encode(&a));
    Loaded {
        artifact: validate(a).expect("the replacement itself is a valid artifact"),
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
    let server = Server::new(validate(example_artifact(6)).unwrap(), ServeOptions::default());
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

/// An `air_c` request for hour `i` after 2018-01-05T10:00Z.
fn air_only(i: i64) -> String {
    let t = ddrmpc_online::time::parse_utc("2018-01-05T10:00:00Z").unwrap() + 3600 * i;
    serde_json::json!({
        "time_utc": ddrmpc_online::time::format_utc(t),
        "air_c": 15.0 + 0.2 * i as f64,
        "forecast": {"temp_c": [-5.0, -4.5, -4.0, -3.0, -2.0, -1.0], "cloud_okta": [8.0, 7.0, 5.0, 3.0, 2.0, 2.0]},
    })
    .to_string()
}

fn estimator_of(answer: &str) -> String {
    let v: serde_json::Value = serde_json::from_str(answer).unwrap();
    v["estimator"]
        .as_str()
        .unwrap_or_else(|| panic!("no estimator in {answer}"))
        .to_string()
}

#[test]
fn the_estimator_restarts_with_the_replacement_and_time_carries_over() {
    let mut server = Server::new(validate(example_artifact(6)).unwrap(), ServeOptions::default());
    assert_eq!(estimator_of(&server.respond(&air_only(0))), "initialised");
    assert_eq!(estimator_of(&server.respond(&air_only(1))), "predicted");
    let mut newer = example_artifact(6);
    newer.provenance.created_at_utc = "2018-05-01T00:00:00Z".into();
    let mut server = server.replacement(loaded(newer)).unwrap();
    // The next hour: a server that had kept the prior would predict.
    assert_eq!(estimator_of(&server.respond(&air_only(2))), "initialised");
    assert_eq!(estimator_of(&server.respond(&air_only(3))), "predicted");
    // The latest accepted time carried over: an earlier hour is refused.
    let back: serde_json::Value = serde_json::from_str(&server.respond(&air_only(1))).unwrap();
    assert!(
        back["error"].as_str().is_some_and(|e| e.contains("goes backwards")),
        "{back}"
    );
}

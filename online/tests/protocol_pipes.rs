//! Requests of a pipe-heated greenhouse (ARCHITECTURE §7): a measured
//! pipe-water temperature `pipe_c` beside `air_c` replaces the estimate of
//! that node, the water may be hotter than any other node, and what does not
//! fit is refused naming the field.

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::protocol::{ServeOptions, Server};
use serde_json::{json, Value};

mod protocol_common;
use protocol_common::*;

/// The example artifact with its last state named as a pipe rail's water.
fn pipe_artifact() -> Artifact {
    let mut a = artifact();
    let n = a.model.states.len();
    a.model.states[n - 1] = "pipe".into();
    a
}

fn answer(a: Artifact, req: Value) -> Value {
    let mut server = Server::new(ddrmpc_online::encoding::validate(a).unwrap(), ServeOptions::default());
    let out = run(&mut server, &[req.to_string()]);
    assert_eq!(out.len(), 1);
    out.into_iter().next().unwrap()
}

fn air_request(pipe_c: Option<f64>) -> Value {
    let mut r = request(t0(), "cempc");
    r.as_object_mut().unwrap().remove("state_c");
    r["air_c"] = json!(15.0);
    if let Some(p) = pipe_c {
        r["pipe_c"] = json!(p);
    }
    r
}

#[test]
fn a_measured_pipe_temperature_is_the_pipe_node_of_the_state() {
    // A first request initialises every node at the measured air; pipe_c
    // then replaces the pipe node: the same plan as the full state given.
    let measured = answer(pipe_artifact(), air_request(Some(60.0)));
    let mut full = request(t0(), "cempc");
    full["state_c"] = json!([15.0, 15.0, 15.0, 60.0]);
    let given = answer(pipe_artifact(), full);
    assert!(measured.get("error").is_none(), "{measured}");
    assert_eq!(measured["heating_w"], given["heating_w"], "{measured} vs {given}");
    assert_eq!(measured["predicted_air_c"], given["predicted_air_c"]);
    // And the measurement matters: cold water asks for more heat than hot.
    let cold = answer(pipe_artifact(), air_request(Some(20.0)));
    assert!(
        cold["heating_w"].as_f64().unwrap() > measured["heating_w"].as_f64().unwrap(),
        "{cold} vs {measured}"
    );
}

#[test]
fn pipe_requests_that_do_not_fit_are_refused_naming_the_field() {
    let refused = |a: Artifact, r: Value, needle: &str| {
        let out = answer(a, r);
        let err = out["error"].as_str().unwrap_or_else(|| panic!("accepted: {out}"));
        assert!(err.contains(needle), "{err}");
    };
    refused(pipe_artifact(), air_request(Some(150.0)), "pipe_c");
    refused(pipe_artifact(), air_request(Some(-5.0)), "pipe_c");
    // An artifact without a pipe state has no use for pipe_c.
    refused(artifact(), air_request(Some(60.0)), "pipe_c");
    // With state_c the water is one of the nodes already.
    let mut both = request(t0(), "cempc");
    both["pipe_c"] = json!(60.0);
    refused(pipe_artifact(), both, "pipe_c goes with air_c");
    // Hot water in state_c is accepted for the pipe node only.
    let mut hot = request(t0(), "cempc");
    hot["state_c"] = json!([15.0, 14.0, 5.0, 85.0]);
    assert!(answer(pipe_artifact(), hot.clone()).get("error").is_none());
    refused(artifact(), hot, "state_c[3]");
    // Without pipe_c an air-only request is served as before.
    assert!(answer(pipe_artifact(), air_request(None)).get("error").is_none());
}

//! The state limit of a plan (`ControllerOptions::node_limit`, the pipe
//! water's high limit, ARCHITECTURE §5.1): the nominal plan, rolled out by
//! the model independently of the LP, keeps the limited state at or below
//! its limit at every step, and the limit is what changes the plan.

use ddrmpc_online::artifact::{Artifact, StateLimit};
use ddrmpc_online::encoding::fixture::example_artifact;
use ddrmpc_online::encoding::validate;
use ddrmpc_online::model::{V_AMBIENT, V_GROUND, V_SOLAR};
use ddrmpc_online::step::{Controller, ControllerOptions, Mode, NodeLimit, StepInput};

/// The limited state along the plan h (w = 0), by the model's own step.
fn rollout(art: &Artifact, x0: &[f64], h_w: &[f64], ambient: &[f64], solar: &[f64], node: usize) -> Vec<f64> {
    let mut x = x0.to_vec();
    let mut out = Vec::new();
    for k in 0..h_w.len() {
        let mut v = [0.0; 3];
        v[V_SOLAR] = solar[k];
        v[V_AMBIENT] = ambient[k];
        v[V_GROUND] = art.site.ground_c;
        x = art.model.step(&x, h_w[k], &v);
        out.push(x[node]);
    }
    out
}

/// The planned node stays at or below `max_c` at every step and reaches it at one.
fn assert_held_and_binding(mode: Mode, slab: &[f64], max_c: f64) {
    for (k, t) in slab.iter().enumerate() {
        assert!(*t <= max_c + 1e-6, "{mode:?}: step {} at {t} above {max_c}", k + 1);
    }
    assert!(
        slab.iter().any(|t| (t - max_c).abs() < 1e-3),
        "{mode:?}: the limit binds somewhere: {slab:?}"
    );
}

#[test]
fn the_plan_keeps_the_limited_state_below_its_limit() {
    let h = 5;
    let art = example_artifact(h);
    let x0 = [18.0, 17.0, 5.0, 5.0];
    let ambient = vec![-8.0; h];
    let solar = vec![0.0; h];
    let floors = vec![25.0; h];
    let input = StepInput {
        time_utc: 1_515_000_000,
        x0_c: &x0,
        forecast_ambient_c: &ambient,
        forecast_solar_w_m2: &solar,
        floors_c: &floors,
    };
    let node = 1; // the floor slab: heated through the air
    for mode in [Mode::Cempc, Mode::Rmpc { omega: 2.0 }, Mode::Ddrmpc] {
        let free = Controller::new(&validate(art.clone()).unwrap(), mode, ControllerOptions::default()).unwrap();
        let mut free = free;
        let unlimited = free.step(&input);
        let slab = rollout(&art, &x0, &unlimited.policy.h_w, &ambient, &solar, node);
        let peak = slab.iter().copied().fold(f64::MIN, f64::max);
        // A limit the unlimited plan breaks.
        let max_c = peak - 0.3;
        assert!(max_c > x0[node], "{mode:?}: {slab:?}");
        let opts = ControllerOptions {
            node_limit: Some(NodeLimit { node, max_c }),
            ..ControllerOptions::default()
        };
        let mut limited = Controller::new(&validate(art.clone()).unwrap(), mode, opts).unwrap();
        let out = limited.step(&input);
        // The limit is hard, the floors soft: the plan is solved, with slack where the limit costs a floor.
        assert!(
            ["optimal", "soft"].contains(&out.status.as_str()),
            "{mode:?}: {}",
            out.status.as_str()
        );
        assert_held_and_binding(
            mode,
            &rollout(&art, &x0, &out.policy.h_w, &ambient, &solar, node),
            max_c,
        );
    }
    // A node that is not a state is refused.
    let bad = ControllerOptions {
        node_limit: Some(NodeLimit { node: 9, max_c: 90.0 }),
        ..ControllerOptions::default()
    };
    assert!(Controller::new(&validate(art.clone()).unwrap(), Mode::Cempc, bad).is_err());
}

/// An artifact that carries the limit (ARCHITECTURE §5.1, `node_limit`)
/// gets it in every plan without options: the planned state never above it,
/// and the same plan as the limit given in the options; the options'
/// limit overrides the artifact's.
#[test]
fn the_artifacts_limit_holds_without_options() {
    let h = 5;
    let plain = example_artifact(h);
    let x0 = [18.0, 17.0, 5.0, 5.0];
    let (ambient, solar, floors) = (vec![-8.0; h], vec![0.0; h], vec![25.0; h]);
    let input = StepInput {
        time_utc: 1_515_000_000,
        x0_c: &x0,
        forecast_ambient_c: &ambient,
        forecast_solar_w_m2: &solar,
        floors_c: &floors,
    };
    let node = 1;
    for mode in [Mode::Cempc, Mode::Ddrmpc, Mode::DdrmpcRegime] {
        let valid = validate(plain.clone()).unwrap();
        let unlimited = Controller::new(&valid, mode, ControllerOptions::default())
            .unwrap()
            .step(&input);
        let slab = rollout(&plain, &x0, &unlimited.policy.h_w, &ambient, &solar, node);
        let max_c = slab.iter().copied().fold(f64::MIN, f64::max) - 0.3;
        let mut art = plain.clone();
        art.node_limit = Some(StateLimit {
            state: "floor".into(),
            max_c,
        });
        let art = validate(art).unwrap();
        let out = Controller::new(&art, mode, ControllerOptions::default())
            .unwrap()
            .step(&input);
        assert_held_and_binding(
            mode,
            &rollout(&art, &x0, &out.policy.h_w, &ambient, &solar, node),
            max_c,
        );
        let given = ControllerOptions {
            node_limit: Some(NodeLimit { node, max_c }),
            ..ControllerOptions::default()
        };
        let by_options = Controller::new(&valid, mode, given).unwrap().step(&input);
        assert_eq!(out.policy.h_w, by_options.policy.h_w, "{mode:?}");
        // A looser limit in the options replaces the artifact's.
        let looser = ControllerOptions {
            node_limit: Some(NodeLimit { node, max_c: 60.0 }),
            ..ControllerOptions::default()
        };
        let freed = Controller::new(&art, mode, looser).unwrap().step(&input);
        let slab = rollout(&art, &x0, &freed.policy.h_w, &ambient, &solar, node);
        assert!(slab.iter().any(|t| *t > max_c + 1e-3), "{mode:?}: {slab:?}");
    }
}

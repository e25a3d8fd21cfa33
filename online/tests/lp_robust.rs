//! Solved policies are robust: their predicted air matches the model, and
//! no point of the set (checked by the independent worst case) takes the air
//! below the floor, for the joint, lead-aware and budget sets.

use ddrmpc_online::artifact::{Artifact, SvcSet};
use ddrmpc_online::lp::Formulation;
use ddrmpc_online::model::{W_AMBIENT, W_SOLAR};
use ddrmpc_online::step::{oracle_set, Controller, ControllerOptions, Mode, Status};
use ddrmpc_online::worst_case::{WorstCase, WorstCaseReport};

mod lp_common;
use ddrmpc_online::encoding::validate;
use lp_common::*;

#[test]
fn predicted_air_matches_model_simulation() {
    let art = artifact(1, 5, 20);
    let mut ctl = Controller::new(
        &validate(art.clone()).unwrap(),
        Mode::Cempc,
        ControllerOptions::default(),
    )
    .expect("controller");
    let mut rng = Rng::new(2);
    for _ in 0..5 {
        let c = case(&mut rng, 5);
        let out = ctl.step(&c.input());
        assert_eq!(out.status, Status::Optimal);
        let mut x = c.x0.clone();
        for k in 0..5 {
            x = art
                .model
                .step(&x, out.policy.h_w[k], &[c.sol[k], c.amb[k], art.site.ground_c]);
            assert!((x[0] - out.predicted_air_c[k]).abs() < 1e-9, "lead {k}");
            // CEMPC worst case is over {0}.
            assert!((out.worst_case_air_c[k] - out.predicted_air_c[k]).abs() < 1e-9);
            assert!(out.predicted_air_c[k] >= c.floors[k] - 1e-6);
        }
    }
}

fn check_robust(art: &Artifact, mode: Mode, physical_bounds: bool, seed: u64) {
    let h = art.horizon;
    let opts = ControllerOptions {
        physical_bounds,
        ..ControllerOptions::default()
    };
    let mut ctl = Controller::new(&validate(art.clone()).unwrap(), mode, opts).expect("controller");
    let set = oracle_set(art, mode);
    let mut oracle =
        WorstCase::new(&art.model, h, art.site.ground_c, art.u_max_w, set, physical_bounds).expect("oracle");
    let mut rng = Rng::new(seed);
    let mut report = WorstCaseReport {
        air_min_c: vec![],
        u_min_w: vec![],
        u_max_w: vec![],
    };
    for _ in 0..4 {
        let c = case(&mut rng, h);
        let out = ctl.step(&c.input());
        assert!(
            matches!(out.status, Status::Optimal | Status::Soft),
            "{mode:?}: {:?}",
            out.status
        );
        oracle
            .evaluate(&c.x0, &c.amb, &c.sol, &out.policy, true, &mut report)
            .expect("worst case");
        // With slack in use the ρ-weighted objective dominates clarabel's
        // relative tolerances, so soft steps are checked to 1e-5 K.
        let tol = if out.status == Status::Optimal { 1e-6 } else { 1e-5 };
        for k in 0..h {
            // Slack is per floor; the LP's max slack bounds each of them.
            assert!(
                report.air_min_c[k] + out.max_slack_k >= c.floors[k] - tol,
                "{mode:?} k={}: worst air {} + slack {} < floor {}",
                k + 1,
                report.air_min_c[k],
                out.max_slack_k,
                c.floors[k]
            );
            assert!((report.air_min_c[k] - out.worst_case_air_c[k]).abs() < 1e-6);
            assert!(
                report.u_min_w[k] >= -1e-6 * art.u_max_w,
                "{mode:?} u_{k} min {}",
                report.u_min_w[k]
            );
            assert!(
                report.u_max_w[k] <= art.u_max_w * (1.0 + 1e-6),
                "{mode:?} u_{k} max {}",
                report.u_max_w[k]
            );
        }
    }
}

#[test]
fn ddrmpc_policies_are_robust_over_the_svc_sets() {
    let art = artifact(3, 5, 30);
    check_robust(&art, Mode::Ddrmpc, true, 4);
    check_robust(&art, Mode::Ddrmpc, false, 5);
}

#[test]
fn lead_aware_policies_are_robust_over_the_prefix_sets() {
    let art = artifact(21, 5, 30);
    check_robust(&art, Mode::DdrmpcLead, true, 22);
    check_robust(&art, Mode::DdrmpcLead, false, 23);
}

/// The one-lead set {u : Σ_i α_i |q (u − u_i)| ≤ θ₁} is an interval; its ends by bisection.
fn interval(set: &SvcSet) -> (f64, f64) {
    let view = set.prefix_set(1);
    let f = |u: f64| view.score(&[u]);
    let centre = view.support_vectors.iter().map(|v| v[0]).sum::<f64>() / view.support_vectors.len() as f64;
    assert!(f(centre) <= view.theta, "the mean of the SVs lies in the set");
    let end = |dir: f64| {
        let (mut inside, mut outside) = (centre, centre + dir);
        while f(outside) <= view.theta {
            outside = centre + 2.0 * (outside - centre);
        }
        for _ in 0..200 {
            let mid = 0.5 * (inside + outside);
            if f(mid) <= view.theta {
                inside = mid;
            } else {
                outside = mid;
            }
        }
        inside
    };
    (end(-1.0), end(1.0))
}

#[test]
fn lead_aware_first_hour_worst_case_is_the_one_lead_interval() {
    // air_1 = nominal + b_amb w_amb,0 + b_sol w_sol,0: its minimum over the
    // first-lead sets is at an end of each interval (solar clipped at −v̂₀).
    let art = artifact(24, 5, 30);
    let (a_lo, a_hi) = interval(&art.sets.ambient);
    let (s_lo, s_hi) = interval(&art.sets.solar);
    let b = &art.model.b_w[0];
    let mut ctl = Controller::new(
        &validate(art.clone()).unwrap(),
        Mode::DdrmpcLead,
        ControllerOptions::default(),
    )
    .expect("controller");
    let mut rng = Rng::new(25);
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let out = ctl.step(&c.input());
        assert!(out.status != Status::Fallback);
        let lo_s = s_lo.max(-c.sol[0].max(0.0));
        let expect = out.predicted_air_c[0]
            + (b[W_AMBIENT] * a_lo).min(b[W_AMBIENT] * a_hi)
            + (b[W_SOLAR] * lo_s).min(b[W_SOLAR] * s_hi);
        assert!(
            (out.worst_case_air_c[0] - expect).abs() < 1e-6,
            "worst air_1 {} vs interval {expect}",
            out.worst_case_air_c[0]
        );
    }
}

#[test]
fn lead_aware_formulations_have_the_plain_optimum() {
    let art = artifact(26, 5, 25);
    let mut rng = Rng::new(27);
    let opts = ControllerOptions::default();
    let build = |f| {
        Controller::with_formulation(&validate(art.clone()).unwrap(), Mode::DdrmpcLead, opts, f).expect("controller")
    };
    let mut plain = build(Formulation::Plain);
    let mut fast = [build(Formulation::Knapsack), build(Formulation::Generated)];
    let mut joint = Controller::new(&validate(art.clone()).unwrap(), Mode::Ddrmpc, opts).expect("joint");
    assert!(fast[1].lp_dims().0 < joint.lp_dims().0, "prefix sets are smaller");
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let a = plain.step(&c.input());
        assert!(a.status != Status::Fallback);
        for f in fast.iter_mut() {
            let b = f.step(&c.input());
            assert!(
                rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-6,
                "{} vs {}",
                a.objective_kwh,
                b.objective_kwh
            );
        }
        let _ = joint.step(&c.input());
    }
}

#[test]
fn rmpc_policies_are_robust_over_the_budget_set() {
    let art = artifact(6, 5, 10);
    check_robust(&art, Mode::Rmpc { omega: 3.0 }, true, 7);
    check_robust(&art, Mode::Rmpc { omega: 6.0 }, false, 8);
}

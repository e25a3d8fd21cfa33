//! The LP's support functions against brute force and against each other:
//! the dual of an SVC polytope and of the budget set, the greedy budget
//! support, and the closed-form worst-case reports against the primal oracle
//! (seeded hand-made sets; helpers in `lp_common`).

use ddrmpc_online::artifact::Artifact;
use ddrmpc_online::lp::robust::{dual_support, DualForm};
use ddrmpc_online::sets::{BudgetSet, SvcPolytope, WScale};
use ddrmpc_online::step::{oracle_set, Controller, ControllerOptions, Mode, Policy};
use ddrmpc_online::worst_case::{budget_support, svc_support, WorstCase, WorstCaseReport};

mod lp_common;
use ddrmpc_online::encoding::validate;
use lp_common::*;

#[test]
fn support_function_matches_brute_force_on_tiny_sets() {
    let mut rng = Rng::new(7);
    for trial in 0..6 {
        let svs: Vec<Vec<f64>> = (0..4).map(|_| vec![rng.normal(), 2.0 * rng.normal()]).collect();
        let q = vec![vec![1.0, 0.3 * rng.normal()], vec![0.2 * rng.normal(), 0.5]];
        let mut set = svc_set(&svs, &svs, &[1.0, 1.0]);
        set.q = q.clone();
        set.alpha = vec![0.4, 0.3, 0.2, 0.1];
        let centre: Vec<f64> = (0..2).map(|c| svs.iter().map(|u| u[c]).sum::<f64>() / 4.0).collect();
        set.theta = set.score(&centre) + 0.5 + rng.uniform();
        let lines: Vec<([f64; 2], f64)> = svs
            .iter()
            .flat_map(|u| q.iter().map(move |r| ([r[0], r[1]], r[0] * u[0] + r[1] * u[1])))
            .collect();
        // The bound cuts through the set: its corner is near the centre.
        let lower = if trial % 2 == 0 {
            None
        } else {
            Some([centre[0] - 0.3, centre[1] - 0.5])
        };
        let poly = SvcPolytope::new("test", &set, &[1.0, 1.0]).expect("valid set");
        for _ in 0..4 {
            let c = [rng.normal(), rng.normal()];
            let brute = brute_support_2d(&|w| set.score(w), set.theta, &lines, lower, c);
            let primal = svc_support(&set, &c, lower.as_ref().map(|l| &l[..])).expect("primal LP");
            let v_hat = lower.map(|l| [-l[0], -l[1]]);
            let plain =
                dual_support(DualForm::SvcPlain(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("plain dual");
            let subst =
                dual_support(DualForm::SvcSubstituted(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("substituted");
            assert!(
                (primal - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "primal {primal} vs brute force {brute}"
            );
            assert!(
                (plain - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "plain dual {plain} vs brute force {brute}"
            );
            assert!(
                (subst - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "substituted {subst} vs brute force {brute}"
            );
            let knap =
                dual_support(DualForm::SvcKnapsack(&poly), &c, v_hat.as_ref().map(|v| &v[..])).expect("knapsack");
            assert!(
                (knap - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "knapsack {knap} vs brute force {brute}"
            );
        }
    }
}

#[test]
fn budget_support_matches_brute_force_and_dual() {
    let mut rng = Rng::new(11);
    // H = 1: w = (ambient, solar), both components of the budget set.
    for trial in 0..6 {
        let sigma = [0.5 + rng.uniform(), 20.0 + 50.0 * rng.uniform()];
        let omega = 0.5 + 2.0 * rng.uniform();
        let lower = if trial % 2 == 0 {
            None
        } else {
            Some(-10.0 * rng.uniform())
        };
        let f = |w: &[f64]| w[0].abs() / sigma[0] + w[1].abs() / sigma[1];
        let lines = [([1.0, 0.0], 0.0), ([0.0, 1.0], 0.0)];
        let set = BudgetSet::new(&sigma, &WScale::unit(2), omega).expect("valid budget");
        for _ in 0..4 {
            let c = [rng.normal(), 0.05 * rng.normal()];
            let brute = brute_support_2d(&f, omega, &lines, lower.map(|l| [-1e9, l]), c);
            let lo = lower.map(|l| vec![l]);
            let primal = budget_support(&sigma, omega, &c, lo.as_deref()).expect("primal LP");
            let v_hat = lower.map(|l| vec![-l]);
            let dual = dual_support(DualForm::Budget(&set), &c, v_hat.as_deref()).expect("dual");
            assert!(
                (primal - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "primal {primal} vs brute {brute}"
            );
            assert!(
                (dual - brute).abs() <= 1e-6 * (1.0 + brute.abs()),
                "dual {dual} vs brute {brute}"
            );
        }
    }
}
#[test]
fn greedy_budget_support_matches_the_budget_lp() {
    use ddrmpc_online::worst_case::budget_support_greedy;
    let mut rng = Rng::new(41);
    let mut buf = Vec::new();
    for case in 0..200 {
        let h = 1 + case % 6;
        let sigma: Vec<f64> = (0..2 * h)
            .map(|_| {
                if rng.uniform() < 0.15 {
                    0.0
                } else {
                    0.1 + 3.0 * rng.uniform()
                }
            })
            .collect();
        let omega = if case % 10 == 0 { 0.0 } else { 6.0 * rng.uniform() };
        let c: Vec<f64> = (0..2 * h)
            .map(|_| if rng.uniform() < 0.2 { 0.0 } else { rng.normal() })
            .collect();
        let bounded = case % 2 == 0;
        let lower: Vec<f64> = (0..h).map(|_| -2.0 * rng.uniform()).collect();
        let mut room = vec![f64::INFINITY; 2 * h];
        if bounded {
            for t in 0..h {
                room[h + t] = -lower[t];
            }
        }
        let greedy = budget_support_greedy(&sigma, omega, &c, &room, &mut buf);
        let neg: Vec<f64> = c.iter().map(|v| -v).collect();
        let lp = -budget_support(&sigma, omega, &neg, bounded.then_some(&lower[..])).unwrap();
        assert!(
            rel_diff(greedy, lp) <= 1e-6,
            "case {case}: greedy {greedy} against the LP {lp} (σ {sigma:?}, Ω {omega}, c {c:?})"
        );
    }
}

/// The worst-case evaluator of `mode` with the primal lifted LPs and with the
/// controller's method (closed forms, knapsack duals), in that order.
fn primal_and_fast_oracles(art: &Artifact, mode: Mode, bound: bool) -> Vec<WorstCase> {
    use ddrmpc_online::worst_case::Method;
    [Method::Primal, Method::Knapsack]
        .into_iter()
        .map(|m| {
            WorstCase::with_method(
                &art.model,
                5,
                art.site.ground_c,
                art.u_max_w,
                oracle_set(art, mode),
                bound,
                m,
            )
            .unwrap()
        })
        .collect()
}

/// Every oracle's report (inputs included) for one policy at one case.
fn evaluate_all(oracles: &mut [WorstCase], c: &Case, policy: &Policy) -> Vec<WorstCaseReport> {
    oracles
        .iter_mut()
        .map(|o| {
            let mut r = WorstCaseReport {
                air_min_c: vec![],
                u_min_w: vec![],
                u_max_w: vec![],
            };
            o.evaluate(&c.x0, &c.amb, &c.sol, policy, true, &mut r).unwrap();
            r
        })
        .collect()
}

#[test]
fn rmpc_report_by_greedy_equals_the_primal_oracle() {
    let art = artifact(43, 5, 30);
    let mut rng = Rng::new(44);
    for omega in [0.0, 1.5, 6.0] {
        let mode = Mode::Rmpc { omega };
        let mut ctl = Controller::new(&validate(art.clone()).unwrap(), mode, ControllerOptions::default()).unwrap();
        let mut oracles = primal_and_fast_oracles(&art, mode, true);
        for _ in 0..6 {
            let c = case(&mut rng, 5);
            let out = ctl.step(&c.input());
            let reports = evaluate_all(&mut oracles, &c, &out.policy);
            for k in 0..5 {
                assert!(
                    (reports[0].air_min_c[k] - reports[1].air_min_c[k]).abs() <= 1e-6,
                    "Ω {omega} k {k}: primal {} greedy {}",
                    reports[0].air_min_c[k],
                    reports[1].air_min_c[k]
                );
                let tol_w = 1e-7 * art.u_max_w;
                assert!(
                    (reports[0].u_min_w[k] - reports[1].u_min_w[k]).abs() <= tol_w,
                    "Ω {omega} k {k}"
                );
                assert!(
                    (reports[0].u_max_w[k] - reports[1].u_max_w[k]).abs() <= tol_w,
                    "Ω {omega} k {k}"
                );
                // The controller's own report is the greedy one.
                assert!(
                    (out.worst_case_air_c[k] - reports[1].air_min_c[k]).abs() <= 1e-9,
                    "Ω {omega} k {k}"
                );
            }
        }
    }
}

#[test]
fn svc_report_in_closed_form_equals_the_primal_oracle() {
    // Without the physical bound both blocks take the separable closed form
    // (`Method::Knapsack`); with it the ambient block does and the solar
    // block keeps the knapsack LP. Both against the primal lifted LPs.
    let art = artifact(45, 5, 30);
    let mut rng = Rng::new(46);
    for bound in [false, true] {
        let opts = ControllerOptions {
            physical_bounds: bound,
            ..ControllerOptions::default()
        };
        let mut ctl = Controller::new(&validate(art.clone()).unwrap(), Mode::Ddrmpc, opts).unwrap();
        let mut oracles = primal_and_fast_oracles(&art, Mode::Ddrmpc, bound);
        for _ in 0..6 {
            let c = case(&mut rng, 5);
            let out = ctl.step(&c.input());
            let reports = evaluate_all(&mut oracles, &c, &out.policy);
            let tol_w = 1e-7 * art.u_max_w;
            for k in 0..5 {
                assert!(
                    (reports[0].air_min_c[k] - reports[1].air_min_c[k]).abs() <= 1e-6,
                    "bound {bound} k {k}: primal {} closed form {}",
                    reports[0].air_min_c[k],
                    reports[1].air_min_c[k]
                );
                assert!(
                    (reports[0].u_min_w[k] - reports[1].u_min_w[k]).abs() <= tol_w,
                    "bound {bound} k {k}: u min {} vs {}",
                    reports[0].u_min_w[k],
                    reports[1].u_min_w[k]
                );
                assert!(
                    (reports[0].u_max_w[k] - reports[1].u_max_w[k]).abs() <= tol_w,
                    "bound {bound} k {k}: u max {} vs {}",
                    reports[0].u_max_w[k],
                    reports[1].u_max_w[k]
                );
                // The controller's own report: the same closed form, exactly,
                // without the bound; with it the solar knapsack LP, whose slots
                // keep each oracle's history (solver accuracy).
                let tol = if bound { 1e-7 } else { 1e-9 };
                assert!(
                    (out.worst_case_air_c[k] - reports[1].air_min_c[k]).abs() <= tol,
                    "bound {bound} k {k}: {} vs {}",
                    out.worst_case_air_c[k],
                    reports[1].air_min_c[k]
                );
            }
        }
    }
}

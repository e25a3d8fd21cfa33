//! The LP's forms and modes agree: every formulation has the plain optimum,
//! CEMPC and RMPC(0) are DDRMPC with the set shrunk to zero, the data-update
//! path equals a fresh build, robust modes cost more, bad input and the
//! fallback rule, and the worst-case report changes nothing else.

use ddrmpc_online::lp::Formulation;
use ddrmpc_online::step::{Controller, ControllerOptions, Mode, Status};

mod lp_common;
use ddrmpc_online::encoding::validate;
use lp_common::*;

#[test]
fn every_formulation_has_the_plain_optimum() {
    let art = artifact(9, 5, 25);
    let mut rng = Rng::new(10);
    for pb in [true, false] {
        let opts = ControllerOptions {
            physical_bounds: pb,
            ..ControllerOptions::default()
        };
        let build = |f| {
            Controller::with_formulation(&validate(art.clone()).unwrap(), Mode::Ddrmpc, opts, f).expect("controller")
        };
        let mut plain = build(Formulation::Plain);
        let mut others = [
            build(Formulation::Substituted),
            build(Formulation::Knapsack),
            build(Formulation::Generated),
        ];
        let dims: Vec<usize> = others.iter().map(|c| c.lp_dims().0).collect();
        assert!(plain.lp_dims().0 > dims[0] && dims[0] > dims[1], "{dims:?}");
        assert_eq!(dims[1], dims[2], "generated = knapsack variables");
        assert!(
            others[2].lp_dims().1 < others[1].lp_dims().1 / 2,
            "slots hold few pieces: {:?} vs {:?}",
            others[2].lp_dims(),
            others[1].lp_dims()
        );
        let mut exact_rounds = 0;
        for _ in 0..4 {
            let c = case(&mut rng, 5);
            let a = plain.step(&c.input());
            assert!(a.status != Status::Fallback);
            for other in others.iter_mut() {
                let b = other.step(&c.input());
                assert!(b.status != Status::Fallback);
                assert!(
                    rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-6,
                    "{} vs {}",
                    a.objective_kwh,
                    b.objective_kwh
                );
            }
            let (rounds, used_full) = others[2].piece_generation().expect("generated form");
            assert!(rounds >= 1);
            if !used_full {
                exact_rounds += 1;
            }
        }
        assert!(
            exact_rounds >= 3,
            "piece generation converged in only {exact_rounds} of 4 steps"
        );
    }
}

#[test]
fn cempc_equals_ddrmpc_with_the_set_shrunk_to_zero_and_rmpc_with_zero_budget() {
    let mut art = artifact(12, 5, 10);
    for set in [&mut art.sets.ambient, &mut art.sets.solar] {
        set.support_vectors = vec![vec![0.0; 5]];
        set.alpha = vec![1.0];
        set.n_bsv = 1;
        // θ = 0: every calibration score at zero too, so that the set validates.
        set.calibration_scores.iter_mut().for_each(|s| *s = 0.0);
        set.theta = 0.0;
        for p in &mut set.prefixes {
            p.calibration_scores.iter_mut().for_each(|s| *s = 0.0);
            p.theta = 0.0;
        }
    }
    let art = validate(art).unwrap();
    let opts = ControllerOptions::default();
    let mut cempc = Controller::new(&art, Mode::Cempc, opts).expect("cempc");
    let mut ddr = Controller::new(&art, Mode::Ddrmpc, opts).expect("ddrmpc");
    let mut rmpc0 = Controller::new(&art, Mode::Rmpc { omega: 0.0 }, opts).expect("rmpc");
    let mut rng = Rng::new(13);
    for _ in 0..4 {
        let c = case(&mut rng, 5);
        let a = cempc.step(&c.input());
        let b = ddr.step(&c.input());
        let r = rmpc0.step(&c.input());
        for o in [&b, &r] {
            assert!(o.status != Status::Fallback);
            assert!(
                rel_diff(a.objective_kwh, o.objective_kwh) <= 1e-6,
                "{} vs {}",
                a.objective_kwh,
                o.objective_kwh
            );
            assert!((a.heating_w - o.heating_w).abs() <= 1e-4 * art.u_max_w);
        }
    }
}

#[test]
fn data_update_path_equals_a_fresh_build() {
    let art = artifact(14, 5, 20);
    let mut rng = Rng::new(15);
    for mode in [Mode::Ddrmpc, Mode::Rmpc { omega: 2.0 }, Mode::Cempc] {
        let mut warm =
            Controller::new(&validate(art.clone()).unwrap(), mode, ControllerOptions::default()).expect("controller");
        for _ in 0..3 {
            let c = case(&mut rng, 5);
            let a = warm.step(&c.input());
            let b = Controller::new(&validate(art.clone()).unwrap(), mode, ControllerOptions::default())
                .expect("fresh")
                .step(&c.input());
            assert_eq!(a.status, b.status);
            assert!(
                rel_diff(a.objective_kwh, b.objective_kwh) <= 1e-7,
                "{mode:?}: {} vs {}",
                a.objective_kwh,
                b.objective_kwh
            );
        }
    }
}

#[test]
fn robust_modes_cost_more_and_infeasible_floors_go_soft() {
    let art = artifact(16, 5, 20);
    let opts = ControllerOptions::default();
    let mut rng = Rng::new(17);
    let c = case(&mut rng, 5);
    let e: Vec<f64> = [Mode::Cempc, Mode::Rmpc { omega: 1.0 }, Mode::Rmpc { omega: 4.0 }]
        .iter()
        .map(|&m| {
            Controller::new(&validate(art.clone()).unwrap(), m, opts)
                .expect("controller")
                .step(&c.input())
                .objective_kwh
        })
        .collect();
    assert!(
        e[0] <= e[1] + 1e-6 && e[1] <= e[2] + 1e-6,
        "energy not monotone in Ω: {e:?}"
    );
    let hot = Case {
        floors: vec![60.0; 5],
        ..c
    };
    let out = Controller::new(&validate(art.clone()).unwrap(), Mode::Ddrmpc, opts)
        .expect("controller")
        .step(&hot.input());
    assert_eq!(out.status, Status::Soft);
    assert!(out.max_slack_k > 1.0);
    assert!(
        (out.heating_w - art.u_max_w).abs() <= 1e-3 * art.u_max_w,
        "full power against an unreachable floor"
    );
}

#[test]
fn invalid_input_and_fallback_rule() {
    let art = artifact(18, 5, 10);
    let mut ctl = Controller::new(
        &validate(art.clone()).unwrap(),
        Mode::Ddrmpc,
        ControllerOptions::default(),
    )
    .expect("controller");
    let mut rng = Rng::new(19);
    let mut c = case(&mut rng, 5);
    c.amb[2] = f64::NAN;
    let out = ctl.step(&c.input());
    assert_eq!(out.status, Status::Fallback);
    assert_eq!(out.heating_w, art.u_max_w);
    assert!(ctl.try_step(&c.input()).is_err());
    c.amb[2] = 0.0;
    // Cold air: full power. Warm air: the CEMPC plan.
    c.x0 = vec![c.floors[0] + 0.5, c.floors[0]];
    let (p, _) = ctl.fallback(&c.input());
    assert_eq!(p.h_w[0], art.u_max_w);
    c.x0 = vec![c.floors[0] + 5.0, c.floors[0]];
    let (p, _) = ctl.fallback(&c.input());
    let cempc = Controller::new(
        &validate(art.clone()).unwrap(),
        Mode::Cempc,
        ControllerOptions::default(),
    )
    .expect("cempc")
    .step(&c.input());
    assert!((p.h_w[0] - cempc.heating_w).abs() <= 1e-3 * art.u_max_w);
}

#[test]
fn switching_the_worst_case_report_off_changes_nothing_else() {
    let art = artifact(31, 5, 40);
    let mut rng = Rng::new(32);
    let off = ControllerOptions {
        worst_case_report: false,
        ..ControllerOptions::default()
    };
    for mode in [Mode::Ddrmpc, Mode::DdrmpcLead, Mode::Rmpc { omega: 3.0 }, Mode::Cempc] {
        let mut with = Controller::new(&validate(art.clone()).unwrap(), mode, ControllerOptions::default()).unwrap();
        let mut without = Controller::new(&validate(art.clone()).unwrap(), mode, off).unwrap();
        for _ in 0..4 {
            let c = case(&mut rng, 5);
            let (a, b) = (with.step(&c.input()), without.step(&c.input()));
            assert_eq!(a.heating_w, b.heating_w, "{mode:?}");
            assert_eq!(a.policy, b.policy, "{mode:?}");
            assert_eq!(a.status, b.status, "{mode:?}");
            assert_eq!(b.worst_case_air_c, b.predicted_air_c, "{mode:?}");
            assert!(!b.worst_case_ok, "{mode:?}");
            if mode != Mode::Cempc {
                assert!(a.worst_case_ok, "{mode:?}");
                // A robust plan's worst case is below its nominal prediction.
                assert!(
                    a.worst_case_air_c
                        .iter()
                        .zip(&a.predicted_air_c)
                        .all(|(w, p)| *w <= p + 1e-9),
                    "{mode:?}"
                );
            }
        }
    }
}

/// The per-step solar scale rewrites the knapsack form's equalities: the
/// plain and substituted forms refuse mode `ddrmpc-lead-cs` with an error
/// (not a panic); the knapsack and generated forms build.
#[test]
fn clear_sky_mode_needs_the_knapsack_forms() {
    let art = ddrmpc_online::encoding::fixture::example_artifact(5);
    let opts = ControllerOptions::default();
    for f in [Formulation::Plain, Formulation::Substituted] {
        match Controller::with_formulation(&validate(art.clone()).unwrap(), Mode::DdrmpcLeadCs, opts, f) {
            Err(e) => assert!(e.to_string().contains("knapsack or generated"), "{e}"),
            Ok(_) => panic!("{f:?} accepted mode ddrmpc-lead-cs"),
        }
    }
    for f in [Formulation::Knapsack, Formulation::Generated] {
        Controller::with_formulation(&validate(art.clone()).unwrap(), Mode::DdrmpcLeadCs, opts, f)
            .expect("knapsack forms build");
    }
}

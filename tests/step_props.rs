//! Property tests of the robust step on a REAL fitted artifact (Chicago
//! O'Hare, `ddrmpc-train fit`): for random states, forecasts and floors
//! within the physical envelope a greenhouse controller can meet, every mode
//! returns a finite heating power within [0, u_max], a status, a worst case
//! for every lead; whenever the status is `optimal`, the reported worst case
//! and the independent primal worst case (the test oracle) both meet every
//! floor to 1e-6 K.

use std::cell::RefCell;

use ddrmpc_e2e::{fit_quick, workspace_root};
use ddrmpc_online::artifact::ValidArtifact;
use ddrmpc_online::step::{oracle_set, Controller, ControllerOptions, Mode, Status, StepInput};
use ddrmpc_online::worst_case::{WorstCase, WorstCaseReport};
use proptest::prelude::*;
use proptest::test_runner::{Config, TestRunner};

const FLOOR_TOL_K: f64 = 1e-6;

fn fitted_chicago(dir: &std::path::Path) -> ValidArtifact {
    let (out, _) = fit_quick(&workspace_root().join("data/sites/chicago-ohare.toml"), dir);
    ddrmpc_online::encoding::load(&out).expect("the fitted artifact loads")
}

/// One hour's random data: node temperatures, ambient forecast (a level and
/// an hourly drift), solar forecast per lead, and day/night floors.
#[derive(Debug, Clone)]
struct Hour {
    x0_c: Vec<f64>,
    ambient_c: Vec<f64>,
    solar_w_m2: Vec<f64>,
    floors_c: Vec<f64>,
}

fn hour(n_states: usize, h: usize) -> impl Strategy<Value = Hour> {
    (
        // Greenhouse nodes between a cold night after a failure and a warm
        // afternoon; the air first.
        proptest::collection::vec(0.0..38.0f64, n_states),
        // Chicago winter to spring: −30 °C to +30 °C, drifting ≤ 3 K per hour.
        -30.0..30.0f64,
        -3.0..3.0f64,
        proptest::collection::vec(prop_oneof![Just(0.0), 0.0..950.0f64], h),
        proptest::collection::vec(prop_oneof![Just(18.0), Just(25.0)], h),
    )
        .prop_map(move |(x0_c, level, drift, solar_w_m2, floors_c)| Hour {
            x0_c,
            ambient_c: (0..h).map(|k| level + drift * k as f64).collect(),
            solar_w_m2,
            floors_c,
        })
}

#[test]
fn random_hours_give_bounded_heating_and_robust_optimal_plans() {
    let dir = tempfile::tempdir().expect("temp dir");
    let art = fitted_chicago(dir.path());
    let h = art.horizon;
    let n = art.model.n_states();
    let opts = ControllerOptions::default();
    let modes = [
        Mode::Ddrmpc,
        Mode::DdrmpcLead,
        Mode::Rmpc { omega: 0.0 },
        Mode::Rmpc { omega: 2.5 },
        Mode::Rmpc { omega: 6.0 },
        Mode::Cempc,
    ];
    let controllers: RefCell<Vec<Controller>> = RefCell::new(
        modes
            .iter()
            .map(|&m| Controller::new(&art, m, opts).expect("controller"))
            .collect(),
    );
    let oracles: RefCell<Vec<WorstCase>> = RefCell::new(
        modes
            .iter()
            .map(|&m| {
                WorstCase::new(&art.model, h, art.site.ground_c, art.u_max_w, oracle_set(&art, m), true)
                    .expect("oracle")
            })
            .collect(),
    );
    let counts = RefCell::new([0usize; 3]);
    let mut runner = TestRunner::new(Config {
        cases: 40,
        // Deterministic: the same cases on every run and machine (a fixed
        // seed; the default draws one per run). A failure names its case and
        // reruns the same, so nothing is persisted.
        rng_algorithm: proptest::test_runner::RngAlgorithm::ChaCha,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5eed_0001),
        failure_persistence: None,
        ..Config::default()
    });
    runner
        .run(&hour(n, h), |hr| {
            let input = StepInput {
                // 2018-01-15T17:00:00Z: the generated hours are winter hours.
                time_utc: 1_516_035_600,
                x0_c: &hr.x0_c,
                forecast_ambient_c: &hr.ambient_c,
                forecast_solar_w_m2: &hr.solar_w_m2,
                floors_c: &hr.floors_c,
            };
            let mut ctls = controllers.borrow_mut();
            let mut ors = oracles.borrow_mut();
            let mut report = WorstCaseReport {
                air_min_c: vec![],
                u_min_w: vec![],
                u_max_w: vec![],
            };
            for (mode, (ctl, oracle)) in modes.iter().zip(ctls.iter_mut().zip(ors.iter_mut())) {
                let out = ctl.step(&input);
                prop_assert!(
                    out.heating_w.is_finite() && (0.0..=art.u_max_w).contains(&out.heating_w),
                    "{mode:?}: heating {} outside [0, {}]",
                    out.heating_w,
                    art.u_max_w
                );
                prop_assert_eq!(out.worst_case_air_c.len(), h);
                prop_assert_eq!(out.predicted_air_c.len(), h);
                counts.borrow_mut()[match out.status {
                    Status::Optimal => 0,
                    Status::Soft => 1,
                    Status::Fallback => 2,
                }] += 1;
                if out.status != Status::Optimal {
                    continue;
                }
                prop_assert!(out.worst_case_ok, "{mode:?}: optimal without a worst case");
                oracle
                    .evaluate(&hr.x0_c, &hr.ambient_c, &hr.solar_w_m2, &out.policy, true, &mut report)
                    .expect("oracle worst case");
                for k in 0..h {
                    prop_assert!(
                        out.worst_case_air_c[k] >= hr.floors_c[k] - FLOOR_TOL_K,
                        "{mode:?} lead {k}: reported worst air {} under floor {}",
                        out.worst_case_air_c[k],
                        hr.floors_c[k]
                    );
                    prop_assert!(
                        report.air_min_c[k] >= hr.floors_c[k] - FLOOR_TOL_K,
                        "{mode:?} lead {k}: oracle worst air {} under floor {}",
                        report.air_min_c[k],
                        hr.floors_c[k]
                    );
                }
                for j in 0..h {
                    prop_assert!(
                        report.u_min_w[j] >= -1e-6 * art.u_max_w && report.u_max_w[j] <= art.u_max_w * (1.0 + 1e-6),
                        "{mode:?} input {j}: worst case [{}, {}] outside [0, {}]",
                        report.u_min_w[j],
                        report.u_max_w[j],
                        art.u_max_w
                    );
                }
            }
            Ok(())
        })
        .unwrap_or_else(|e| panic!("{e}"));
    let [optimal, soft, fallback] = *counts.borrow();
    eprintln!("step properties: {optimal} optimal, {soft} soft, {fallback} fallback steps");
    // Every case reached every mode, and within the envelope the solver
    // never failed (no fallback).
    assert_eq!(optimal + soft + fallback, 40 * modes.len());
    assert_eq!(fallback, 0, "the solver failed inside the physical envelope");
    assert!(optimal > 0);
}
